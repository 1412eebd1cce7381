"""The figures of the commands that write them: the options of ``run`` and ``campaign summarize`` (their size,
resolution and titles, :class:`wingwatch.plots.FigureSettings`), declared once for every command, and the record
``run`` keeps of the figure files it wrote in a directory (:data:`FIGURE_RECORD`), by which a later run into the
same OUT removes them and nothing else (:func:`earlier_figures`)."""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Annotated

import typer

from wingwatch.errors import WingwatchError

__all__ = ["FigureSizeOption", "DpiOption", "TitlesOption", "figure_options", "FIGURE_RECORD", "figure_files",
           "write_recorded", "drawn_files", "earlier_figures", "OLDER_FIGURE_NAME", "made_by_wingwatch"]

#: The options of the figures' size, resolution and titles, of every command that writes figures
#: (:class:`wingwatch.plots.FigureSettings`).
FigureSizeOption = Annotated[str, typer.Option(
    "--figure-size", help="figure width: 'page' (178 mm, a double column) or 'column' (89 mm, one journal column, "
    "text of 7-8 pt)", show_default=True)]
DpiOption = Annotated[float, typer.Option("--dpi", help="resolution of the PNG figures (journals ask 300, 600 for "
                                          "line art)", min=10, max=2400)]
TitlesOption = Annotated[bool, typer.Option(
    "--titles/--no-titles", help="draw each figure's title (what, and the scenario and seed); without, the text "
    "goes to NAME.txt beside the figure and to its PDF and PNG metadata, for the article's caption")]


@contextmanager
def figure_options(figures: bool, size: str, dpi: float, titles: bool):
    """The figures of the command drawn with ``size``, ``dpi`` and ``titles`` (:func:`wingwatch.plots.figure_settings`),
    checked first; nothing (no matplotlib import) when it writes no ``figures``.

    Raises
    ------
    WingwatchError
        An unknown size, naming those there are.
    """
    if not figures:
        yield
        return
    from wingwatch.plots import FIGURE_WIDTHS, figure_settings

    if size not in FIGURE_WIDTHS:
        raise WingwatchError(f"--figure-size {size!r} is not one of {', '.join(FIGURE_WIDTHS)}")
    with figure_settings(size=size, dpi=dpi, titles=titles):
        yield


#: The record a command writes beside the figures it saved in a directory (their file names): what a later run
#: into the same OUT removes, with the figures an older wingwatch wrote there without it (:func:`earlier_figures`).
FIGURE_RECORD = "figures.json"

#: The names of the figure files wingwatch writes (:func:`wingwatch.plots.run_figure_jobs`,
#: :func:`~wingwatch.plots.paper_figure_jobs`, :func:`wingwatch.flight.plots.flight_figure_jobs`; a channel's,
#: the zoom's and a case's suffix after the name), PNG and PDF: a file so named that no record lists is an older
#: wingwatch's when its metadata say wingwatch made it (:func:`made_by_wingwatch`), a name alone being no proof.
OLDER_FIGURE_NAME = re.compile(r"(fig(09|10|11|12)?_states_.+|fig1[45]_faults(_.+)?|fig1[78]_control_inputs(_.+)?"
                               r"|fig13_disturbance_comparison(_.+)?|fig16_fault_error_comparison(_.+)?"
                               r"|(health_timeline|detection_statistic)(_no_wind|_wind)?"
                               r"|flight_(trajectories|slot_errors|separation))\.(png|pdf)")


def figure_files(name: str) -> tuple[str, ...]:
    """The files a figure ``name`` may be saved as (:func:`wingwatch.plots.save_figure`): PNG, PDF, caption."""
    return tuple(f"{name}{suffix}" for suffix in (".png", ".pdf", ".txt"))


def write_recorded(jobs: list, datasets: Mapping, workers: int):
    """Draw and save the figure ``jobs`` (:func:`wingwatch.plots.write_figures`) and record the files written in
    each of their directories (:data:`FIGURE_RECORD`); the files (:class:`~wingwatch.plots.FigureFiles`).

    Where the writing stops (a Ctrl-C, an error: a full disk, a figure that fails), the files of the figures
    that exist are recorded all the same (:func:`drawn_files`), a PNG whose PDF was never begun too: the
    record lists every file written, for a later run to remove. (A record that cannot be written then, on a
    full disk, leaves the error that stopped the figures to be raised, not its own.)
    """
    from wingwatch.plots import write_figures

    try:
        files = write_figures(jobs, datasets, workers)
    except BaseException:
        with suppress(OSError):
            _record_figures(drawn_files(jobs))
        raise
    _record_figures(files)
    return files


def drawn_files(jobs: Iterable) -> list[Path]:
    """The files of the figure ``jobs`` that exist (PNG, PDF, caption), complete, as
    :func:`~wingwatch.plots.save_figure` writes each under a temporary name and renames it once complete; those
    temporary files a figure stopped while saving left are removed first."""
    from wingwatch.results import partial_file

    paths = [job.directory / name for job in jobs for name in figure_files(job.name)]
    for path in paths:
        partial_file(path).unlink(missing_ok=True)
    return [path for path in paths if path.is_file()]


def _record_figures(files: Iterable[Path]) -> None:
    """Write, in each directory of the figure ``files`` saved (PNG, PDF, captions), :data:`FIGURE_RECORD`
    naming those it holds, atomically (:func:`~wingwatch.results.completed_file`), as the figures are."""
    from wingwatch.results import write_completed_text

    by_folder: dict[Path, list[str]] = {}
    for path in map(Path, files):
        by_folder.setdefault(path.parent, []).append(path.name)
    for folder, names in by_folder.items():
        record = {"written_by": "wingwatch", "files": sorted(names)}
        write_completed_text(folder / FIGURE_RECORD, json.dumps(record, indent=1) + "\n")


def earlier_figures(folder: Path) -> tuple[list[Path], list[Path]]:
    """The figure files an earlier command wrote in ``folder``: those its :data:`FIGURE_RECORD` lists that are
    still there, with the record; and those of an older wingwatch, which kept no record: named as
    :data:`OLDER_FIGURE_NAME` and made by wingwatch (:func:`made_by_wingwatch`), with their captions.

    Nothing else of ``folder``: a file of the user's is kept whatever its name.
    """
    record = folder / FIGURE_RECORD
    try:
        names = json.loads(record.read_text(encoding="utf-8"))["files"]
    except (OSError, ValueError, KeyError, TypeError):
        names = None
    if not isinstance(names, list):
        return [], _older_figures(folder, set())
    plain = {name for name in names if isinstance(name, str) and name and Path(name).name == name}
    recorded = [folder / name for name in sorted(plain) if (folder / name).is_file()] + [record]
    return recorded, _older_figures(folder, plain)


def _older_figures(folder: Path, recorded: set[str]) -> list[Path]:
    """The figures in ``folder`` that no record lists (not among the names ``recorded``) and an older wingwatch
    wrote, before it recorded them: named as wingwatch names its figures (:data:`OLDER_FIGURE_NAME`) and made by
    wingwatch as their metadata say (:func:`made_by_wingwatch`); and the caption beside such a figure,
    ``NAME.txt``, when it holds the title and caption of the figure's PNG."""
    if not folder.is_dir():
        return []
    older = sorted(path for path in folder.iterdir() if path.name not in recorded and path.is_file()
                   and OLDER_FIGURE_NAME.fullmatch(path.name) and made_by_wingwatch(path))
    captions = [path.with_suffix(".txt") for path in older if path.suffix == ".png"]
    return older + [path for path in captions if path.name not in recorded and _holds_caption(path)]


def made_by_wingwatch(path: Path) -> bool:
    """Whether the figure file ``path`` says wingwatch made it: a PNG's ``Software``, a PDF's ``Creator``
    (``wingwatch VERSION``, which every wingwatch has written into its figures)."""
    if path.suffix == ".png":
        return _png_text(path).get("Software", "").startswith("wingwatch ")
    try:
        return re.search(rb"/Creator \(wingwatch ", path.read_bytes()) is not None
    except OSError:
        return False


def _png_text(path: Path) -> dict:
    """The text entries of the PNG file ``path`` (before its image data, where matplotlib writes them); none for
    a file that is no PNG."""
    from PIL import Image

    try:
        with Image.open(path, formats=["PNG"]) as image:
            return {key: value for key, value in image.info.items() if isinstance(value, str)}
    except (OSError, ValueError):  # PIL's UnidentifiedImageError is an OSError
        return {}


def _holds_caption(path: Path) -> bool:
    """Whether ``path`` (NAME.txt) holds what :func:`~wingwatch.plots.save_figure` writes there: the title and
    caption in the metadata of NAME.png."""
    described = _png_text(path.with_suffix(".png"))
    expected = "\n".join(filter(None, (described.get("Title"), described.get("Description"))))
    try:
        return bool(expected) and path.read_text(encoding="utf-8") == expected + "\n"
    except (OSError, UnicodeDecodeError):
        return False
