"""Writing a finished figure to its files: PNG and PDF from one layout, the title and caption in their metadata
(and beside a figure drawn without its title), each file complete under its name or not there at all.

Apart from the drawing: every figure module writes its figures here (:func:`save_and_clear`), so that the files'
format and resolution are decided in one place.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib
from matplotlib.figure import Figure

from wingwatch.plots.appearance import current_settings, style
from wingwatch.plots.drawing import draws_data
from wingwatch.plots.finishing import FIGURE_TITLES
from wingwatch.results import completed_file, write_completed_text

__all__ = ["PNG_COMPRESSION", "save_figure", "lay_out", "save_drawn", "FigureFiles", "save_and_clear"]


#: zlib level of the PNG files (0-9; Pillow's default 6): the same pixels, compressed in 60 % of the time of level 6
#: into a file 15 % larger (a 12-panel figure of 2100 x 4140 pixels: 0.28 s, 2.1 MB, where level 6 took 0.47 s for
#: 1.8 MB and level 9 3.4 s for 1.7 MB).
PNG_COMPRESSION = 3


def save_figure(fig: Figure, out_dir: str | Path, name: str, dpi: float | None = None) -> list[Path]:
    """Write ``fig`` as ``name``.png (at ``dpi``) and ``name``.pdf in ``out_dir`` (created); return the paths.

    The layout is solved once, at the PNG's resolution (:func:`lay_out`),
    and both files keep it: solving a constrained layout again costs as
    much as half a draw, and each file is drawn once. The figure's layout
    stays fixed afterwards. The PNG is compressed at zlib level
    :data:`PNG_COMPRESSION`. The PDF has no creation date, so the same
    figure gives the same file. Both are written in :func:`style`:
    matplotlib reads some settings only when saving (``pdf.fonttype``, so
    that the PDF embeds TrueType fonts, which journals require, instead of
    Type 3), after the plotting function's style has ended.

    The title and caption of :func:`~wingwatch.plots.finish_figure` go into both files' metadata (PDF Title and
    Subject, PNG Title and Description); for a figure drawn without its title
    (:func:`~wingwatch.plots.figure_settings`), also into ``name``.txt, the third path returned: the text for the
    figure's caption in an article.

    Each file is written to a temporary name beside it (:func:`~wingwatch.results.completed_file`) and renamed
    once complete, the PDF last: a file exists under its name only when complete, and a figure's PDF only once
    its other files do.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A finished figure.
    out_dir : str or Path
        Directory, created if needed.
    name : str
        File name without extension.
    dpi : float, optional
        Resolution of the PNG; default that of :func:`current_settings` (:data:`~wingwatch.plots.PNG_DPI`).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{name}.png", out_dir / f"{name}.pdf"]
    from wingwatch.provenance import code_version  # here: the plotting modules import without the simulation stack

    creator = f"wingwatch {code_version()}"  # as every netCDF file says it (provenance.file_attrs)
    title, caption = FIGURE_TITLES.get(fig, ("", ""))
    described = {key: value for key, value in (("Title", title), ("Description", caption)) if value}
    dpi = current_settings().dpi if dpi is None else dpi
    with style():
        lay_out(fig, dpi)
        with completed_file(paths[0]) as partial:
            fig.savefig(partial, format="png", dpi=dpi, metadata={"Software": creator, **described},
                        pil_kwargs={"compress_level": PNG_COMPRESSION})
        if title and not current_settings().titles:  # before the PDF, written last
            paths.append(out_dir / f"{name}.txt")
            write_completed_text(paths[-1], "\n".join(filter(None, (title, caption))) + "\n")
        with completed_file(paths[1]) as partial:
            fig.savefig(partial, format="pdf", metadata={"Creator": creator, "CreationDate": None,
                                                         **({"Subject": caption} if caption else {}),
                                                         **({"Title": title} if title else {})})
    return paths


def lay_out(fig: Figure, dpi: float) -> None:
    """Solve ``fig``'s layout (its layout engine's, if any) as drawn at ``dpi``, then fix it: no layout engine.

    ``savefig`` of a figure with a layout engine, even the placeholder that
    ``set_layout_engine("none")`` leaves, first draws the whole figure
    without rendering it (every line, tick and text) to lay it out, then
    draws it: a figure without one is drawn once. Laid out here at the
    file's resolution, as savefig would, the file is the same.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A finished figure.
    dpi : float
        Resolution (dots per inch) of the file to be drawn, at which its text is measured.
    """
    engine = fig.get_layout_engine()
    if engine is not None and fig.axes:  # as Figure.draw: a figure without axes is not laid out
        drawn_at = fig.dpi
        fig.dpi = dpi  # text is measured at the resolution drawn (hinting makes its extents not scale exactly)
        try:
            engine.execute(fig)
        finally:
            fig.dpi = drawn_at
    with matplotlib.rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
        fig.set_layout_engine(None)  # None, not "none": no engine, where the rc settings would choose one


def save_drawn(fig: Figure, out_dir: str | Path, name: str) -> list[Path]:
    """:func:`save_and_clear` ``fig`` when it draws data (:func:`draws_data`); else clear it and write nothing.

    Returns the PNG and the PDF, or no files: a figure of empty panels is not written.
    """
    if draws_data(fig):
        return save_and_clear(fig, out_dir, name)
    fig.clear()
    return []


class FigureFiles(list):
    """The files a writer saved, in its figures' order (a list of Paths), :attr:`skipped`: the names of its
    figures that draw no data (:func:`draws_data`), not written, and :attr:`left_out`: those not drawn, as they
    draw variables the results lack (not recorded), each with those variables (:func:`~wingwatch.plots.drawable_jobs`).

    Examples
    --------
    >>> files = FigureFiles()
    >>> files.add("fig09_states_X", [Path("fig09_states_X.png")]); files.add("fig14_faults", [])
    >>> files == [Path("fig09_states_X.png")], files.skipped, files.left_out
    (True, ['fig14_faults'], {})
    """

    def __init__(self) -> None:
        super().__init__()
        self.skipped: list[str] = []
        self.left_out: dict[str, list[str]] = {}

    def add(self, name: str, files: Sequence[Path]) -> None:
        """The ``files`` saved of figure ``name`` (:func:`save_drawn`): none when it draws no data, skipped."""
        self.extend(files)
        if not files:
            self.skipped.append(name)


def save_and_clear(fig: Figure, out_dir: str | Path, name: str) -> list[Path]:
    """:func:`save_figure`, then clear the figure to free its artists; how every figure module writes its files.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A finished figure, not drawn again afterwards.
    out_dir : str or Path
        Directory, created if needed.
    name : str
        File name without extension.

    Returns
    -------
    list of Path
        The PNG and the PDF (and the caption text of a figure without its title, :func:`save_figure`).
    """
    paths = save_figure(fig, out_dir, name)
    fig.clear()
    return paths
