"""Benchmark: the figures ``wingwatch run`` draws of a large formation (100 UAVs by default), seconds per figure.

The run's figures as the command draws them in one process: the results
opened lazily from a results.nc (as ``wingwatch run`` reads them back), the
per-run figures (states, faults, inputs, health) and the flight figures, each
drawn and then saved as PNG and PDF (:func:`wingwatch.plots.save_drawn`).
Prints, per figure, the seconds to draw it and to save it, and the total.

The results come from ``--results`` (any results.nc), or else are simulated
once, here, from the scenario of :func:`scenario_text` (paper_no_wind, 400 s
recorded every step, flown by ``--uavs`` UAVs in a V on a line graph with
designed gains); its results.nc is kept in ``--work``, so that a second
invocation draws at once.

Two versions of the code compared (a change's effect on the figures' time
and on what they show), alternating, each in a fresh process:

    PYTHONPATH=src python benchmarks/bench_figures.py --against /path/to/old/src --repeat 2

draws every figure ``--repeat`` times with each code (old, new, old, new,
...), prints the best per figure of each (to draw, to save, both) and the
ratio of both, and compares the PNGs the two wrote pixel by pixel (the
largest difference of any channel, in 0-1, and the share of pixels that
differ) and the PDFs byte by byte (but for their Creator, the version).
``--profile FILE`` draws once under cProfile and writes its statistics to
FILE (``python -m pstats FILE``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: Where the simulated results and the figures go unless ``--work`` says otherwise.
DEFAULT_WORK = Path(tempfile.gettempdir()) / "wingwatch_bench_figures"


def scenario_text(n_agents: int) -> str:
    """The shipped paper_no_wind scenario (Table 1 faults, component damage, health monitor, 400 s recorded every
    10 ms) flown by ``n_agents`` UAVs in a V on a line graph with designed gains: a point of
    campaigns/formation_size.toml, larger."""
    from importlib.resources import files

    text = files("wingwatch.scenarios").joinpath("paper_no_wind.toml").read_text()
    for old, new in (('name = "paper_no_wind"', f'name = "big{n_agents}"'),
                     ('preset = "paper_both_way"', f'family = "line"\nn_agents = {n_agents}'),
                     ('gains = "paper"', 'gains = "design"'), ('shape = "paper"', 'shape = "v"')):
        if old not in text:
            raise SystemExit(f"paper_no_wind.toml no longer holds {old!r}: update bench_figures.scenario_text")
        text = text.replace(old, new)
    return text


def simulated_results(work: Path, n_agents: int) -> Path:
    """The results.nc of :func:`scenario_text`'s run in ``work``, simulated (without figures) if not there yet."""
    out = work / f"big{n_agents}"
    results = out / "results.nc"
    if not results.exists():
        out.mkdir(parents=True, exist_ok=True)
        scenario = out / "scenario.toml"
        scenario.write_text(scenario_text(n_agents))
        print(f"simulating {scenario} into {out} (once) ...", flush=True)
        subprocess.run([sys.executable, "-m", "wingwatch", "run", str(scenario), "--out", str(out), "--no-figures",
                        "--quiet"], check=True)
    return results


def draw(results: Path, out_dir: Path, profile: str | None = None) -> dict[str, tuple[float, float]]:
    """Draw and save every figure of ``results`` into ``out_dir``, as ``wingwatch run`` does; the seconds to draw
    and to save each, by figure name."""
    from wingwatch.flight.plots import flight_figure_jobs
    from wingwatch.plots import drawable_jobs, run_figure_jobs, save_drawn
    from wingwatch.results import open_results, recorded_agents_view

    seconds = {}
    with open_results(results) as stored:
        ds = recorded_agents_view(stored.isel(run=0) if "run" in stored.dims else stored)
        jobs = run_figure_jobs(ds, "run", out_dir, wind="wind_speed" in ds) + flight_figure_jobs("run", out_dir,
                                                                                                  dataset=ds)
        jobs, _ = drawable_jobs(jobs, {"run": ds})
        profiler = None
        if profile:
            import cProfile

            profiler = cProfile.Profile()
            profiler.enable()
        for job in jobs:
            started = time.perf_counter()
            fig = job.plot(ds, **job.options)
            drawn = time.perf_counter()
            save_drawn(fig, job.directory, job.name)
            seconds[job.name] = (drawn - started, time.perf_counter() - drawn)
        if profiler is not None:
            profiler.disable()
            profiler.dump_stats(profile)
    return seconds


def _draw_in_fresh_process(src: str, results: Path, out_dir: Path) -> dict[str, tuple[float, float]]:
    """:func:`draw` by the code in ``src`` (a src directory), in a fresh process."""
    env = {**os.environ, "PYTHONPATH": src, "MPLBACKEND": "Agg"}
    done = subprocess.run([sys.executable, __file__, "--results", str(results), "--out", str(out_dir), "--json"],
                          env=env, check=True, capture_output=True, text=True)
    return json.loads(done.stdout.splitlines()[-1])


def png_difference(a: Path, b: Path) -> tuple[float, float]:
    """The largest difference of any channel between the PNGs ``a`` and ``b`` (0-1; inf for different sizes) and
    the share of their pixels that differ."""
    from matplotlib.image import imread

    first, second = imread(a), imread(b)
    if first.shape != second.shape:
        return float("inf"), 1.0
    difference = abs(first.astype(float) - second.astype(float))
    return float(difference.max()), float((difference.max(axis=-1) > 0).mean())


def same_pdf(a: Path, b: Path) -> bool:
    """Whether the PDFs ``a`` and ``b`` are the same bytes but for their Creator (the code's version)."""
    import re

    creator = re.compile(rb"/Creator \((?:[^()\\]|\\.)*\)")
    return creator.sub(b"", a.read_bytes()) == creator.sub(b"", b.read_bytes())


def _print_table(best: dict[str, dict[str, list[float]]], labels: list[str]) -> None:
    """Per figure and in total, the best seconds of each code to draw, to save and for both (``best[label][name]``:
    draw, save, draw + save), and with two codes the ratio of the first's to the second's draw + save."""
    names = list(best[labels[0]])
    width = max(map(len, names + ["total"]))
    parts = [f"{label} {part}" for label in labels for part in ("draw", "save", "both")]
    heading = "  ".join(f"{part:>9}" for part in parts) + ("   ratio" if len(labels) == 2 else "")
    print(f"{'figure':<{width}}  {heading}")
    for name in names + ["total"]:
        values = [[sum(best[label][figure][k] for figure in names) for k in range(3)] if name == "total"
                  else best[label][name] for label in labels]
        ratio = f"  {values[0][2] / values[1][2]:6.2f}x" if len(labels) == 2 else ""
        print(f"{name:<{width}}  " + "  ".join(f"{value:9.2f}" for row in values for value in row) + ratio)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--uavs", type=int, default=100, help="UAVs of the simulated formation (default 100)")
    parser.add_argument("--results", type=Path, help="results.nc to draw (default: simulate the formation)")
    parser.add_argument("--work", type=Path, default=DEFAULT_WORK, help=f"work directory (default {DEFAULT_WORK})")
    parser.add_argument("--out", type=Path, help="directory of the figures (default WORK/figures)")
    parser.add_argument("--against", help="src directory of the code to compare with, e.g. /path/to/old/src")
    parser.add_argument("--repeat", type=int, default=1, help="draws of every figure by each code (default 1)")
    parser.add_argument("--profile", help="draw once under cProfile, statistics into this file")
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # one draw's seconds, for --against
    args = parser.parse_args()
    results = args.results or simulated_results(args.work, args.uavs)
    out = args.out or args.work / "figures"
    if args.json or args.profile:
        seconds = draw(results, out, args.profile)
        print(json.dumps(seconds) if args.json else f"profile written to {args.profile}")
        return
    here = str(Path(__file__).resolve().parents[1] / "src")
    codes = {"old": args.against, "new": here} if args.against else {"this": here}
    best: dict[str, dict[str, list[float]]] = {label: {} for label in codes}
    for _ in range(args.repeat):
        for label, src in codes.items():
            seconds = _draw_in_fresh_process(src, results, out / label)
            for name, (drawing, saving) in seconds.items():
                so_far = best[label].get(name, [math.inf] * 3)
                best[label][name] = [min(a, b) for a, b in zip(so_far, (drawing, saving, drawing + saving))]
    print(f"figures of {results}: seconds to draw, to save (PNG and PDF) and both, best of {args.repeat} each; "
          f"load average {os.getloadavg()[0]:.2f}")
    _print_table(best, list(codes))
    if args.against:
        print("PNG difference old/new (largest of any channel, 0-1; share of pixels differing); PDF:")
        for png in sorted((out / "old").glob("*.png")):
            peak, share = png_difference(png, out / "new" / png.name)
            pdf = png.with_suffix(".pdf")
            same = same_pdf(pdf, out / "new" / pdf.name) if pdf.exists() else None
            print(f"  {png.stem}: {peak:.4f}, {share:.2e}; PDF "
                  + {True: "the same but for its Creator", False: "differs", None: "not written"}[same])
    print("command: PYTHONPATH=src python benchmarks/bench_figures.py " + " ".join(sys.argv[1:]))


if __name__ == "__main__":
    main()
