"""How the figures look, and at which size and resolution they are drawn: the palettes, the lines of each role, the
matplotlib style and the :class:`FigureSettings` in force.

Every figure module (those of :mod:`wingwatch.plots`, :mod:`wingwatch.flight.plots`, the campaign summary) draws
in these colours and this style, at the settings a writer was given (:func:`figure_settings`). They are apart from
the drawing so that a figure's look changes in one place, and so that the settings can be handed to the processes
that draw figures (:func:`wingwatch.plots.jobs.write_figures`).
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace

import matplotlib

from wingwatch.errors import ScenarioError

__all__ = [
    "PNG_DPI", "FIGURE_WIDTHS", "OKABE_ITO", "TOL_MUTED", "AGENT_COLOURS", "AGENT_DASHES", "SERIES_COLOURS",
    "ESTIMATE_COLOUR", "CASE_COLOURS", "ROLE", "TIME_LABEL", "FigureSettings", "current_settings",
    "figure_settings", "style", "agent_index", "agent_style_number", "agent_colour", "agent_dash",
    "EVENT_FONT_SIZE", "LABEL_BOX", "LABEL_PAD", "SETTINGS_STACK", "BASE_STYLE",
]


#: Resolution of the saved PNG files (dots per inch), unless :func:`figure_settings` says otherwise: journals ask
#: for 300 dpi at least (600 for line art).
PNG_DPI = 300

#: Figure width (inches) of each figure size of :func:`figure_settings`: a double-column page (178 mm) and a
#: single journal column (89 mm).
FIGURE_WIDTHS = {"page": 7.0, "column": 3.5}

#: Okabe & Ito (2008) palette, distinguishable with the common colour-vision deficiencies.
OKABE_ITO = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442")

#: Paul Tol's "muted" qualitative scheme, in his order (rose, indigo, sand, green, cyan, wine, teal, olive,
#: purple), distinguishable with the common colour-vision deficiencies and on white: P. Tol, "Colour schemes",
#: SRON technical note SRON/EPS/TN/09-002 (2021), https://personal.sron.nl/~pault/#sec:qualitative.
TOL_MUTED = ("#CC6677", "#332288", "#DDCC77", "#117733", "#88CCEE", "#882255", "#44AA99", "#999933", "#AA4499")

#: Colour of each UAV in turn, leader first, wherever UAVs are told apart by colour (the flight figures and the
#: animation; :func:`agent_colour`): black, then seven of Tol's muted colours (:data:`TOL_MUTED`), the dark ones
#: first: indigo, teal, wine, olive, cyan, green, sand, so that eight UAVs have eight colours. Its rose and purple
#: are left out, near the Okabe-Ito vermillion and reddish purple kept for roles (the estimate and what is
#: computed from it, the detection mark), so that a line of a role never reads as a UAV's. From F8 on the
#: colours repeat, each time with another dash pattern (:func:`agent_dash`).
AGENT_COLOURS = ("#000000", *(TOL_MUTED[k] for k in (1, 6, 5, 7, 4, 3, 2)))

#: Dash pattern of each agent in turn (:func:`agent_dash`). Six, against the followers' seven colours, so that
#: colour and dash pair differently for 42 agents; lines that coincide stay distinguishable.
AGENT_DASHES = ("-", (0, (6, 2)), (0, (5, 1.5, 1.2, 1.5)), (0, (1.2, 1.2)), (0, (8, 2, 1.2, 2, 1.2, 2)), (0, (3, 3)))

#: Colours of the series of a figure that are neither UAVs nor roles (a campaign's sweep points), in turn: the
#: Okabe-Ito palette without its yellow, too pale on white.
SERIES_COLOURS = tuple(colour for colour in OKABE_ITO if colour != "#F0E442")

#: Colour of the estimate, and of what is computed from it (the detection statistic J): a role, no UAV's.
ESTIMATE_COLOUR = OKABE_ITO[1]

#: Colours of the two cases of a comparison figure (Figs. 13, 16; the campaign figures of a wind / no-wind pair):
#: black and grey, no UAV's hue (a comparison panel is one UAV's, and blue and orange read as F1 and F2).
CASE_COLOURS = ("#000000", "#9A9A9A")

#: Line properties per role. A true state is a thick black line under its estimate (a thin
#: coloured core shows where they agree); a smooth reference (the injected fault) is drawn
#: over its noisy estimate; the larger case (with wind) is drawn under the smaller one.
ROLE = {
    "true": {"color": "#000000", "linewidth": 1.7, "zorder": 2.0},
    "estimate": {"color": ESTIMATE_COLOUR, "linewidth": 0.7, "zorder": 2.5},
    "reference": {"color": "#000000", "linewidth": 1.4, "zorder": 3.0},
    "noisy estimate": {"color": ESTIMATE_COLOUR, "linewidth": 0.7, "zorder": 2.5},
    "first case": {"color": CASE_COLOURS[0], "linewidth": 0.8, "zorder": 3.0},
    "second case": {"color": CASE_COLOURS[1], "linewidth": 0.8, "zorder": 2.0},
    "commanded": {"color": ESTIMATE_COLOUR, "linewidth": 0.8, "linestyle": "--", "zorder": 3.0},
}

BASE_STYLE = {
    "font.size": 9.0,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "legend.fontsize": 8.0,
    "figure.titlesize": 10.5,
    "lines.linewidth": 1.2,
    "axes.linewidth": 0.7,
    "axes.grid": True,
    "grid.linewidth": 0.5,
    "grid.alpha": 0.45,
    "grid.linestyle": ":",
    "axes.prop_cycle": matplotlib.cycler(color=list(OKABE_ITO)),
    "legend.frameon": False,
    "mathtext.fontset": "dejavuserif",
    "pdf.fonttype": 42,
    "savefig.dpi": PNG_DPI,
}

#: What a single-column figure changes of :data:`BASE_STYLE`: no text below 7 pt at print size (the figure is drawn at
#: the size it is printed), thinner lines, tighter legend spacing.
_COLUMN_STYLE = {
    "font.size": 7.5,
    "axes.titlesize": 7.5,
    "axes.labelsize": 7.5,
    "xtick.labelsize": 7.0,
    "ytick.labelsize": 7.0,
    "legend.fontsize": 7.0,
    "figure.titlesize": 8.0,
    "axes.linewidth": 0.6,
    "xtick.major.size": 2.5,
    "ytick.major.size": 2.5,
    "xtick.major.pad": 2.0,
    "ytick.major.pad": 2.0,
    "legend.handlelength": 1.6,
    "legend.columnspacing": 1.0,
    "legend.borderaxespad": 0.3,
    "figure.constrained_layout.w_pad": 0.02,
    "figure.constrained_layout.h_pad": 0.02,
}

TIME_LABEL = "time t (s)"

#: Font size (points) of the event labels and of the notes on a panel (:mod:`wingwatch.plots.marks`).
EVENT_FONT_SIZE = 7.0
LABEL_PAD = 0.1  # of the font size: the white box round a label
#: The white box round a label or a note, which the mark lines and data it lies on do not strike through.
LABEL_BOX = {"boxstyle": f"square,pad={LABEL_PAD}", "facecolor": "white", "edgecolor": "none", "alpha": 0.85}


@dataclass(frozen=True)
class FigureSettings:
    """How the figures are drawn and saved: their ``size`` (a key of :data:`FIGURE_WIDTHS`), the PNG resolution
    ``dpi`` and whether they carry their ``titles``; set by :func:`figure_settings`.

    Without titles, the title and its provenance caption ("paper_wind, seed 2021; ...") are written into the
    PDF's and PNG's metadata (Title, Subject / Description) and, for a caption, into ``name.txt`` beside the
    figure: a journal figure is captioned by the article's text, not in its image.
    """

    size: str = "page"
    dpi: float = PNG_DPI
    titles: bool = True

    def __post_init__(self) -> None:
        if self.size not in FIGURE_WIDTHS:
            raise ScenarioError(f"figure size {self.size!r} is not one of {', '.join(FIGURE_WIDTHS)}")
        if not (isinstance(self.dpi, (int, float)) and not isinstance(self.dpi, bool) and 10 <= self.dpi <= 2400):
            raise ScenarioError(f"figure dpi must be a number from 10 to 2400, got {self.dpi!r}")

    @property
    def width(self) -> float:
        """Figure width in inches."""
        return FIGURE_WIDTHS[self.size]

    @property
    def column(self) -> bool:
        """Whether the figures are single-column ones."""
        return self.size == "column"


SETTINGS_STACK = [FigureSettings()]  # the settings in force: the last of the stack


def current_settings() -> FigureSettings:
    """The :class:`FigureSettings` in force (:func:`figure_settings`; default page size, 300 dpi, titles)."""
    return SETTINGS_STACK[-1]


@contextlib.contextmanager
def figure_settings(settings: FigureSettings | None = None, **changes) -> Iterator[FigureSettings]:
    """Draw and save the figures made inside with other :class:`FigureSettings`: size, dpi, titles.

    Every figure of :mod:`wingwatch.plots`, :mod:`wingwatch.flight.plots` and the campaign summary follows
    them; :func:`~wingwatch.plots.write_figures` hands them to its drawing processes.

    Parameters
    ----------
    settings : FigureSettings, optional
        The settings; default those in force.
    **changes
        Fields to change (``size="column"``, ``dpi=600``, ``titles=False``).

    Examples
    --------
    >>> from wingwatch.plots.drawing import new_figure
    >>> with figure_settings(size="column", dpi=600) as settings:
    ...     float(new_figure((7.0, 3.0)).get_figwidth()), current_settings().dpi
    (3.5, 600)
    >>> current_settings().size
    'page'
    """
    chosen = replace(settings or current_settings(), **changes)
    SETTINGS_STACK.append(chosen)
    try:
        yield chosen
    finally:
        SETTINGS_STACK.pop()


@contextlib.contextmanager
def style() -> Iterator[None]:
    """Temporarily apply the project's figure style (fonts, lines, colours, grid), for the figure size in force.

    Examples
    --------
    >>> import matplotlib
    >>> with style():
    ...     matplotlib.rcParams["axes.grid"]
    True
    >>> with figure_settings(size="column"), style():
    ...     matplotlib.rcParams["xtick.labelsize"]
    7.0
    """
    settings = current_settings()
    rc = {**BASE_STYLE, **(_COLUMN_STYLE if settings.column else {}), "savefig.dpi": settings.dpi}
    with matplotlib.rc_context(rc):
        yield


def agent_index(agent: str, position: int = 0) -> int:
    """The number of a UAV's label: 0 for the leader ``L``, k for follower ``Fk``; for another label, its
    ``position`` (0 the leader's).

    Examples
    --------
    >>> agent_index("L", 3), agent_index("F12"), agent_index("x", 2)
    (0, 12, 2)
    """
    match = re.fullmatch(r"F(\d+)", str(agent))
    return 0 if str(agent) == "L" else int(match.group(1)) if match else position


def agent_style_number(agent: str, position: int = 0, shown: Sequence[str] | None = None) -> int:
    """The number that chooses a UAV's colour (:func:`agent_colour`) and dash pattern (:func:`agent_dash`): its
    place among the UAVs ``shown`` (the leader first), else its label's number (:func:`agent_index`).

    A figure of a large formation draws 12 of its UAVs (:func:`~wingwatch.plots.shown_agents`): by their labels,
    F1 and F43 (of the 42 pairs of colour and dash) looked alike. Their places among the UAVs shown differ, and
    every figure of a run shows the same UAVs, so that a UAV keeps its marks from figure to figure. Where every
    UAV is shown, the place of ``Fk`` is k, as its label's number.

    Examples
    --------
    >>> agent_style_number("F43"), agent_style_number("F43", shown=["L", "F1", "F43"])
    (43, 2)
    """
    if shown is None:
        return agent_index(agent, position)
    names = [str(name) for name in shown]
    if str(agent) not in names:
        raise ScenarioError(f"UAV {agent} is not among the UAVs shown ({', '.join(names)}): it has no style of "
                            f"its own; draw it in the grey of the UAVs not shown, or add it to those shown")
    return names.index(str(agent))


def agent_colour(agent: str, position: int = 0, shown: Sequence[str] | None = None) -> str:
    """The colour of a UAV wherever UAVs are told apart by colour (:data:`AGENT_COLOURS`), by its number
    (:func:`agent_style_number`: its place among the UAVs ``shown``, else its label's): the leader black, the
    next seven each its own, then again (with another dash pattern, :func:`agent_dash`).

    Examples
    --------
    >>> agent_colour("L"), agent_colour("F1"), agent_colour("F8") == agent_colour("F1"), agent_colour("x", 2)
    ('#000000', '#332288', True, '#44AA99')
    >>> agent_colour("F295", shown=["L", "F1", "F295"]) == agent_colour("F2")
    True
    """
    index = agent_style_number(agent, position, shown)
    return AGENT_COLOURS[0] if index == 0 else AGENT_COLOURS[1 + (index - 1) % (len(AGENT_COLOURS) - 1)]


def agent_dash(agent: str, position: int = 0, shown: Sequence[str] | None = None):
    """The dash pattern of a UAV's lines (:data:`AGENT_DASHES`), by its number (:func:`agent_style_number`):
    with its colour (:func:`agent_colour`), no two of the first 43 numbers look the same, so no two of the 12
    UAVs a figure shows.

    Examples
    --------
    >>> agent_dash("L"), agent_dash("F8") != agent_dash("F1"), agent_dash("F6") == agent_dash("L")
    ('-', True, True)
    """
    return AGENT_DASHES[agent_style_number(agent, position, shown) % len(AGENT_DASHES)]
