"""Command-line commands of the flight layer; :func:`register` adds them to the ``wingwatch`` app.

``wingwatch animate RESULTS --out FILE.gif`` draws the formation flying from
a results file (netCDF written by ``wingwatch run``); ``.mp4`` needs ffmpeg.
"""

from __future__ import annotations

from pathlib import Path

import typer

from wingwatch.errors import WingwatchError

__all__ = ["register"]


def animate_command(
    results: Path = typer.Argument(..., help="Results file (netCDF) written by `wingwatch run`."),
    out: Path = typer.Option(..., "--out", "-o", help="Output animation, .gif (or .mp4 with ffmpeg)."),
    run: int = typer.Option(0, help="Run of a batch to show."),
    fps: int = typer.Option(15, min=1, help="Frames per second."),
    max_frames: int = typer.Option(200, min=2, help="Largest number of frames."),
    trail: float = typer.Option(20.0, min=0.0, help="Track length drawn behind each UAV, s."),
) -> None:
    """Animate the formation flight of RESULTS; each UAV keeps its colour, its marker tells its status (faulty
    from its fault onset, link lost, departed)."""
    from wingwatch.cli import _check_writable, _user_errors
    from wingwatch.flight.plots import animate
    from wingwatch.results import load_results

    with _user_errors():
        dataset = load_results(results)
        n_runs = dataset.sizes.get("run", 1)
        if not 0 <= run < n_runs:
            raise WingwatchError(f"--run {run} is not in {results}: it holds {n_runs} run(s), 0..{n_runs - 1}")
        path = animate(dataset, _check_writable(out), run=run, fps=fps, max_frames=max_frames, trail=trail)
    typer.echo(f"wrote {path}")


def register(app: typer.Typer) -> None:
    """Add the flight commands (``animate``) to ``app``."""
    app.command("animate")(animate_command)
