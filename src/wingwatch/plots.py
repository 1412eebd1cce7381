"""Publication figures of a simulation, in the layout of the paper's Figs. 9-18.

Every function takes the xarray Dataset returned by
:meth:`wingwatch.simulate.Simulation.run` and returns a
:class:`matplotlib.figure.Figure`. Figures are built on an explicit Agg
canvas, never through :mod:`matplotlib.pyplot`: nothing is displayed, the
global backend is left alone and no figure is kept alive by a pyplot
registry (the writers additionally clear each figure after saving it).

Figure files
------------
:func:`write_run_figures` and :func:`write_paper_figures` save each figure as
PNG (300 dpi) and PDF under a name that carries the number of the matching
figure of Shen et al. (2021), Section 3 (:func:`figure_settings`: page or
column width, the PNG's dpi, titles or none, the text then in ``NAME.txt``):

=====================================  ==========================================  ===========
file name (without extension)          content                                     paper
=====================================  ==========================================  ===========
``fig09_states_X``                     X and its estimate, one panel per UAV       Fig. 9
``fig10_states_Y``                     Y and its estimate                          Fig. 10
``fig11_states_omega``                 heading rate omega and its estimate         Fig. 11
``fig12_states_psi``                   heading angle psi and its estimate          Fig. 12
``fig13_disturbance_comparison``       d without and with wind, per UAV            Fig. 13
``fig14_faults``                       f and f_hat per UAV, run without wind       Fig. 14
``fig15_faults``                       f and f_hat per UAV, run with wind          Fig. 15
``fig14_faults_zoom``, ``fig15_...``   the same around the fault onsets (paper)    Figs. 14-15
``fig16_fault_error_comparison``       f - f_hat of follower 1, without/with wind  Fig. 16
``fig17_control_inputs``               applied input u per UAV, without wind       Fig. 17
``fig18_control_inputs``               applied input u per UAV, with wind          Fig. 18
``health_timeline``                    health state of every UAV (health monitor)  -
``detection_statistic``                J(t) against J_th per UAV (health monitor)  -
=====================================  ==========================================  ===========

A figure none of whose panels draws data (:func:`draws_data`: the fault
figure of a run without faults whose estimates are round-off) is not
written; the writers return its name in :attr:`FigureFiles.skipped`. Of
results recorded with fewer variables (``Simulation.run(variables=...)``),
the writers draw the figures they can and return the others, each with the
variables it lacks, in :attr:`FigureFiles.left_out`, and warn of them
(:class:`FiguresLeftOutWarning`).

The paper calls psi a "pitch angle"; in the planar model it is the heading
angle (see docs/math.md), and the figures say so. A run counts
as "with wind" when its Dataset has a ``wind_speed`` variable, and every
title of :func:`run_figure_jobs` names the case. Models with
several fault, input or disturbance channels get one file per channel, with
the channel name appended (``fig14_faults_f2``).

Batches
-------
A batch Dataset (leading ``run`` dimension) is drawn for one run, selected
by position with ``run=k`` (default: the first run), or, with
``run="band"``, as the mean over runs with a shaded 5-95 % percentile band.
The figure title states the seed and which (:func:`one_run`). Every
function also takes ``window=(t0, t1)`` to draw only that time interval (s):
the full 400 s runs are dense because the disturbances are held random
samples. A dense reference (more than :data:`DENSE_REVERSALS` reversals) is
drawn as a thin line over its translucent estimate.

Events
------
Vertical lines mark each UAV's fault onset (variable ``fault_onset``, inf =
none, dashed grey) and detection (dash-dotted, reddish purple, a triangle
at the top) on that UAV's panel, and the other events of
:func:`event_times` on every panel: the entries of ``ds.attrs["events"]``
(a time in s, a ``(time, label)`` pair or a mapping with keys ``time`` and
``label``) and the rows of the simulator's event table (``event_time``,
``event_kind``, ``event_agent``, ``event_run``) whose kind is in
:data:`MARKED_EVENTS`, for the drawn run; a band marks the events common
to all its runs, and its title says which runs have others. Each event is
labelled once, on its UAV's panel (a formation event on the first panel),
by one rule (:func:`_label_marks`): just after its line, else just before
it where it would run past the axes, or where another mark's line (even
one a fraction of a second away) would lie between the label and its
line or nearer to the label than its own, else as
a number at its line whose key ("① F3 link restored (140 s)") ends the
legend; labels that would overlap are moved down a row. On the health
timeline, a UAV's own marks (onset, detection) lie over its row's bar
with a white edge, and their labels beside the detection's triangle, in
the gap above the row. A UAV's panels are shaded from its
``departure_time`` on ("left"). Values below :data:`NUMERICAL_ZERO` are
drawn as a flat zero, and every panel spans at least
:data:`MIN_RELATIVE_SPAN` of its figure's largest span, so that round-off
is not drawn as a signal.

Shared with the other figure modules
------------------------------------
:mod:`wingwatch.flight.plots` and :mod:`wingwatch.campaign.summary` build
their figures with the helpers here, and nothing here imports them: a
figure starts with :func:`new_figure` and ends with :func:`finish_figure`
(legend, title and provenance caption), is written by
:func:`save_and_clear`; one run of a batch is selected by :func:`one_run`,
and the events of one instant are labelled by :func:`event_label`.
"""

from __future__ import annotations

import ast
import contextlib
import itertools
import json
import math
import multiprocessing
import re
import signal
import textwrap
import tomllib
import warnings
import weakref
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import matplotlib
import numpy as np
import xarray as xr
from matplotlib import patheffects
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, MaxNLocator

from wingwatch.errors import ScenarioError, WingwatchWarning, caller_stacklevel, require_variables, seconds
from wingwatch.events import FORMATION_AGENT, FORMATION_EVENT_KINDS, collided_with
from wingwatch.formatting import counted
from wingwatch.results import (agent_fault_onsets, completed_file, fault_onsets, recorded_agents_view,
                               write_completed_text)

__all__ = [
    "style", "plot_states", "plot_disturbance_comparison", "plot_faults",
    "plot_fault_error_comparison", "plot_control_inputs", "plot_health_timeline", "plot_detection_statistic",
    "plot_health_overview",
    "write_run_figures", "write_paper_figures", "event_times", "equivalent_fault", "detection_statistic",
    "shown_agents", "shown_note", "selected_run", "agent_title", "scenario_section", "MAX_AGENT_PANELS",
    "state_title", "paper_states", "equivalent_label", "onset_window", "save_figure", "PNG_DPI", "PNG_COMPRESSION",
    "lay_out", "FigureJob",
    "write_figures", "run_figure_jobs", "paper_figure_jobs", "one_run", "event_table", "marked_events", "event_label",
    "new_figure", "finish_figure", "save_and_clear", "mark_times", "without_round_off", "note_round_off",
    "NUMERICAL_ZERO", "shows_signal", "report_data", "draws_data", "save_drawn", "FigureFiles", "FIGURE_VARIABLES",
    "drawable_jobs", "left_out_notes", "FiguresLeftOutWarning", "FigureSettings", "figure_settings",
    "current_settings", "agent_colour", "AGENT_COLOURS", "agent_dash", "agent_index", "AGENT_DASHES",
    "agent_style_number", "TOL_MUTED", "CASE_COLOURS",
    "ESTIMATE_COLOUR", "FIGURE_WIDTHS", "title_characters", "case_labels", "WIND_CASES", "CASE_ROLES",
    "peak_ratio_definition",
]

RunSelection = int | Literal["band"]
TimeWindow = tuple[float, float]

#: Resolution of the saved PNG files (dots per inch), unless :func:`figure_settings` says otherwise: journals ask
#: for 300 dpi at least (600 for line art).
PNG_DPI = 300

#: zlib level of the PNG files (0-9; Pillow's default 6): the same pixels, compressed in 60 % of the time of level 6
#: into a file 15 % larger (a 12-panel figure of 2100 x 4140 pixels: 0.28 s, 2.1 MB, where level 6 took 0.47 s for
#: 1.8 MB and level 9 3.4 s for 1.7 MB).
PNG_COMPRESSION = 3

#: Figure width (inches) of each figure size of :func:`figure_settings`: a double-column page (178 mm) and a
#: single journal column (89 mm).
FIGURE_WIDTHS = {"page": 7.0, "column": 3.5}

#: Fewest figures per drawing process of :func:`write_figures` (each costs about a second to start).
FIGURES_PER_PROCESS = 3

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

#: Display name, symbol (TeX) and unit of the paper's states x = [X, Y, omega, psi] (eq. 3).
STATE_INFO = {
    "X": ("lateral position", "X", "m"),
    "Y": ("longitudinal position", "Y", "m"),
    "omega": ("heading rate", r"\omega", "rad/s"),
    "psi": ("heading angle", r"\psi", "rad"),
}

#: Paper figure numbers of the state figures (Figs. 9-12).
STATE_FIGURE_NUMBER = {"X": 9, "Y": 10, "omega": 11, "psi": 12}

#: The state figures' caption note for the paper's model (eq. 29): what its units mean (docs/math.md, "Units"). No
#: file path: a figure is read away from the repository.
PAPER_STATE_NOTE = "eq. 29's postulated linear model: units as the paper labels them, not the flown aircraft's"

_STYLE = {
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

#: What a single-column figure changes of :data:`_STYLE`: no text below 7 pt at print size (the figure is drawn at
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
_AGENT_PANEL_SIZE = (7.0, 4.6)  # inches: a double-column figure with 2 x 2 panels
_COLUMN_PANEL_HEIGHT = 1.3  # inches: a panel of a single-column figure of one panel per agent, one above another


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


_SETTINGS = [FigureSettings()]  # the settings in force: the last of the stack


def current_settings() -> FigureSettings:
    """The :class:`FigureSettings` in force (:func:`figure_settings`; default page size, 300 dpi, titles)."""
    return _SETTINGS[-1]


@contextlib.contextmanager
def figure_settings(settings: FigureSettings | None = None, **changes) -> Iterator[FigureSettings]:
    """Draw and save the figures made inside with other :class:`FigureSettings`: size, dpi, titles.

    Every figure of :mod:`wingwatch.plots`, :mod:`wingwatch.flight.plots` and the campaign summary follows
    them; :func:`write_figures` hands them to its drawing processes.

    Parameters
    ----------
    settings : FigureSettings, optional
        The settings; default those in force.
    **changes
        Fields to change (``size="column"``, ``dpi=600``, ``titles=False``).

    Examples
    --------
    >>> with figure_settings(size="column", dpi=600) as settings:
    ...     float(new_figure((7.0, 3.0)).get_figwidth()), current_settings().dpi
    (3.5, 600)
    >>> current_settings().size
    'page'
    """
    chosen = replace(settings or current_settings(), **changes)
    _SETTINGS.append(chosen)
    try:
        yield chosen
    finally:
        _SETTINGS.pop()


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
    rc = {**_STYLE, **(_COLUMN_STYLE if settings.column else {}), "savefig.dpi": settings.dpi}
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

    A figure of a large formation draws 12 of its UAVs (:func:`shown_agents`): by their labels, F1 and F43 (of
    the 42 pairs of colour and dash) looked alike. Their places among the UAVs shown differ, and every figure of
    a run shows the same UAVs, so that a UAV keeps its marks from figure to figure. Where every UAV is shown,
    the place of ``Fk`` is k, as its label's number.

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


# ---------------------------------------------------------------------------
# input checks and data access
# ---------------------------------------------------------------------------
def _require(ds: xr.Dataset, names: Sequence[str], purpose: str, time_dim: str = "time") -> None:
    """Raise ScenarioError unless ``ds`` is a Dataset with ``names`` over ``time_dim`` and agent; one that lacks
    some of ``names`` (not recorded), MissingVariableError (a ScenarioError too)."""
    if not isinstance(ds, xr.Dataset):
        raise ScenarioError(f"{purpose} needs an xarray Dataset from Simulation.run(), got {type(ds).__name__}")
    require_variables(ds.data_vars, names, purpose)
    for name in names:
        absent = [dim for dim in (time_dim, "agent") if dim not in ds[name].dims]
        if absent:
            raise ScenarioError(f"variable {name} has dims {ds[name].dims}, lacks {', '.join(absent)}")


def _select_run(ds: xr.Dataset, run: RunSelection, window: TimeWindow | None = None,
                limit_agents: bool = True, marks_events: bool = True, named: bool = True) -> tuple[xr.Dataset, str]:
    """One run of a batch (by position) or the batch for ``run="band"``, cut to ``window``, its agents limited
    to those shown (:func:`shown_agents`, with ``limit_agents``); and a caption (naming the scenario, with
    ``named``: :func:`one_run`), which for a band whose runs differ in their events says so (with
    ``marks_events``: the figure marks them)."""
    ds, caption = one_run(_cut(ds, window), run, band=True, named=named)
    if marks_events and "run" in ds.dims:
        caption = "; ".join(filter(None, (caption, _band_events_note(ds))))
    return _limit_agents(ds, caption, shown_agents(ds)) if limit_agents else (ds, caption)


def one_run(ds: xr.Dataset, run: RunSelection, band: bool = False, named: bool = True) -> tuple[xr.Dataset, str]:
    """Run ``run`` (a position) of a batch, or ``ds`` itself for a single run; and the caption of its provenance.

    The figures of :mod:`wingwatch.plots` and :mod:`wingwatch.flight.plots`
    select their run here, so that a bad run gets the same error everywhere.

    Parameters
    ----------
    ds : xarray.Dataset
        Results of one run, or a batch (leading ``run`` dimension).
    run : int or "band"
        Position in the batch (negative from the end, as for a sequence);
        with ``band``, also ``"band"``: the whole batch, for mean and spread.
    band : bool
        Whether the caller draws a band over the runs.
    named : bool
        Whether the caption names the scenario run; a comparison of two
        cases names both scenarios itself, once.

    Returns
    -------
    (xarray.Dataset, str)
        The run (a batch's ``isel(run=k)``, which keeps the run number as a
        scalar coordinate: :func:`selected_run`), and "seed 3", "seed 3, run 2
        of 5" (the run number, as the seed's streams are; "run 7 (position 0
        of 2)" when it is not the position), "seed 3, run 2" for one run taken
        from a batch (run 0 draws what a single run of the seed draws, and is
        "seed 3"), or "seed 3, mean and 5-95 % band over 5 runs" ("" without a
        seed), after the name of the scenario run, if it has one and
        ``named`` ("comf_follower2, seed 2021"): the title of every figure names it.

    Raises
    ------
    ScenarioError
        If ``ds`` is a batch and ``run`` is not a position in it (nor "band", with ``band``);
        if ``ds`` is one run and ``run`` is not 0 (or -1, or "band" with ``band``).

    Examples
    --------
    >>> batch = xr.Dataset({"f": (("run", "time"), np.zeros((3, 2)))}, attrs={"seed": 7})
    >>> one_run(batch, -1)[1]
    'seed 7, run 2 of 3'
    >>> named = batch.assign_attrs(scenario_name="collision")
    >>> one_run(named, 0)[1], one_run(named, 0, named=False)[1]
    ('collision, seed 7, run 0 of 3', 'seed 7, run 0 of 3')
    """
    source = ", ".join(filter(None, (_scenario_name(ds) if named else "",
                                     f"seed {ds.attrs['seed']}" if "seed" in ds.attrs else "")))
    if "run" not in ds.dims:
        if isinstance(run, bool) or not (isinstance(run, (int, np.integer)) and run in (0, -1)
                                         or band and isinstance(run, str) and run == "band"):
            choices = "0" + (" or 'band'" if band else "")
            raise ScenarioError(f"run must be {choices} for the results of one run, got {run!r}")
        number = selected_run(ds)  # one run taken from a batch: its streams are (seed, number); run 0's are a
        return ds, ", ".join(filter(None, (source, f"run {number}" if number else None)))  # single run's
    n_runs = ds.sizes["run"]
    if band and isinstance(run, str) and run == "band":
        band_of = f"mean and 5-95 % band over {n_runs} run{'s' if n_runs > 1 else ''}"
        return ds, ", ".join(filter(None, (source, band_of)))
    if isinstance(run, bool) or not isinstance(run, (int, np.integer)) or not -n_runs <= run < n_runs:
        choices = f"0..{n_runs - 1} in the batch" + (" or 'band'" if band else "")
        unsupported = "; this figure draws one run, not a band" if not band and run == "band" else ""
        raise ScenarioError(f"run must be a position {choices}, got {run!r}{unsupported}")
    position = int(run) % n_runs
    number = int(ds["run"].values[position]) if "run" in ds.coords else position
    which = f"run {number} of {n_runs}" if number == position else f"run {number} (position {position} of {n_runs})"
    return ds.isel(run=position), ", ".join(filter(None, (source, which)))


def _scenario_name(ds: xr.Dataset) -> str:
    """The name of the scenario whose results ``ds`` are ("" for results of no scenario file).

    Examples
    --------
    >>> _scenario_name(xr.Dataset(attrs={"scenario_name": "collision"})), _scenario_name(xr.Dataset())
    ('collision', '')
    """
    return str(ds.attrs.get("scenario_name") or "")


def shown_agents(ds: xr.Dataset, limit: int | None = None) -> list[str]:
    """The agents drawn as panels (or timeline rows): all of them up to ``limit`` (``MAX_AGENT_PANELS``).

    Beyond, the leader and the agents with a fault onset, a departure or an
    event come first, then the others by index, up to ``limit``; they are
    listed in index order. A hundred stacked panels are neither readable nor
    quick to draw (about two seconds each).

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> labels = ["L"] + [f"F{k}" for k in range(1, 20)]
    >>> onsets = np.full(20, np.inf); onsets[15] = 10.0
    >>> shown_agents(xr.Dataset({"fault_onset": ("agent", onsets)}, coords={"agent": labels}), limit=4)
    ['L', 'F1', 'F2', 'F15']
    """
    limit = MAX_AGENT_PANELS if limit is None else limit
    ds = recorded_agents_view(ds)  # of the UAVs whose trajectories are drawn ([simulation] record_agents)
    labels = [str(a) for a in ds["agent"].values]
    if len(labels) <= limit:
        return labels
    notable = {labels[0]}
    for name in ("fault_onset", "departure_time"):
        if name in ds:
            finite = np.isfinite(np.asarray(ds[name].transpose(..., "agent").values, dtype=float))
            notable |= {label for label, hit in zip(labels, finite.reshape(-1, len(labels)).any(axis=0)) if hit}
    if "event_agent" in ds:
        events = ds["event_agent"].values.astype(str)
        if (run := selected_run(ds)) is not None and "event_run" in ds:
            events = events[ds["event_run"].values == run]
        notable |= set(events) & set(labels)
    chosen = [label for label in labels if label in notable][:limit]
    chosen += [label for label in labels if label not in notable][:limit - len(chosen)]
    return [label for label in labels if label in set(chosen)]


def _limit_agents(ds: xr.Dataset, caption: str, shown: Sequence[str]) -> tuple[xr.Dataset, str]:
    """``ds`` with only the ``shown`` agents, and the caption saying so when some are left out."""
    note = shown_note(len(shown), ds.sizes["agent"])
    if not note:
        return ds, caption
    return ds.sel(agent=list(shown)), f"{caption}; {note}" if caption else note


def shown_note(n_shown: int, n_agents: int) -> str:
    """What a figure's caption says when it draws only ``n_shown`` of the ``n_agents`` UAVs (:func:`shown_agents`),
    so that a reader does not take 12 UAVs for the formation; "" when it draws all of them.

    Examples
    --------
    >>> shown_note(12, 300)
    '12 of 300 UAVs: the leader, those with faults or events, then by index'
    >>> shown_note(4, 4)
    ''
    """
    return "" if n_shown >= n_agents else (f"{n_shown} of {n_agents} UAVs: the leader, those with faults or events, "
                                          f"then by index")


def _cut(ds: xr.Dataset, window: TimeWindow | None) -> xr.Dataset:
    """The records with window[0] <= time <= window[1] (all of them for None)."""
    if window is None:
        return ds
    try:
        start, end = (float(v) for v in window)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"window must be a pair (start, end) of times in s, got {window!r}") from exc
    if not start < end:
        raise ScenarioError(f"window start {start} s must be before its end {end} s")
    cut = ds.sel(time=slice(start, end))
    if cut.sizes["time"] < 2:
        raise ScenarioError(f"window ({start}, {end}) s holds fewer than 2 records of the run "
                            f"({seconds(float(ds.time[0]), float(ds.time[-1]))})")
    return cut


def _channel(ds: xr.Dataset, name: str, dim: str, channel: str | None) -> tuple[xr.DataArray, str]:
    """Variable ``name`` with its channel dimension ``dim`` removed (the one channel, or ``channel``)."""
    da = ds[name]
    if dim not in da.dims:
        return da, ""
    labels = [str(v) for v in ds[dim].values]
    if channel is None:
        if len(labels) != 1:
            raise ScenarioError(f"{name} has {len(labels)} {dim} channels {labels}; choose one with channel=")
        channel = labels[0]
    if channel not in labels:
        raise ScenarioError(f"{dim} channel {channel!r} not in the dataset; it has {labels}")
    return da.isel({dim: labels.index(channel)}), channel


def agent_title(label: str) -> str:
    """'L' -> 'Leader', 'F3' -> 'Follower 3'; other labels unchanged."""
    if label == "L":
        return "Leader"
    if label.startswith("F") and label[1:].isdigit():
        return f"Follower {label[1:]}"
    return label


def _symbol(letter: str, channel: str, n_channels: int) -> str:
    """TeX symbol of a channel: ``f`` for a model's only fault channel 'f1', ``f_{2}`` for channel 'f2', the name
    as written for a channel the model names (``LinearModel.fault_names``: 'flap' is no f_{lap},
    :func:`_literal_symbol`)."""
    number = channel[len(letter):] if channel.startswith(letter) else ""
    if not channel or (n_channels <= 1 and number == "1"):
        return letter
    return f"{letter}_{{{number}}}" if number.isdigit() else _literal_symbol(channel)


def _estimate_symbol(symbol: str) -> str:
    r"""Mathtext of the estimate of the quantity of TeX ``symbol`` (:func:`_symbol`): the hat on its letter,
    ``\hat{f}_{2}`` as the paper writes it, and a wide hat over a channel's name, which ``\hat`` puts on its
    last letter alone.

    >>> _estimate_symbol("f"), _estimate_symbol("x_{3}"), _estimate_symbol(r"\omega"), _estimate_symbol(r"\text{flap}")
    ('\\hat{f}', '\\hat{x}_{3}', '\\hat{\\omega}', '\\widehat{\\text{flap}}')
    """
    letter, _, subscript = symbol.partition("_")
    one_letter = re.fullmatch(r"[A-Za-z]|\\[A-Za-z]+", letter)  # f, or a Greek letter's command; \text{...} is not
    if one_letter and (not subscript or re.fullmatch(r"\{\d+\}", subscript)):
        return rf"\hat{{{letter}}}" + (f"_{subscript}" if subscript else "")
    return rf"\widehat{{{symbol}}}"


def _literal_symbol(name: str) -> str:
    r"""Mathtext that draws a user's channel ``name`` as written, for the places a TeX symbol goes.

    A model's own names are no TeX: 'x_dot' is no x with subscript d, and
    'f_$1' would end the math at its '$'. The name goes into ``\text{}``
    (upright, every character literal) with the four characters that
    mathtext still reads there escaped: backslash, braces and dollar.

    Examples
    --------
    >>> print(_literal_symbol("x_dot"), _literal_symbol("f_$1"))
    \text{x_dot} \text{f_\$1}
    """
    return r"\text{" + re.sub(r"([\\{}$])", r"\\\1", name) + "}"


def _units(da: xr.DataArray, default: str) -> str:
    """The axis label's unit of ``da``: its ``units`` attribute (powers as mathtext, m/s^2 as m/s$^2$), or
    ``default`` (mathtext already) without one."""
    if "units" not in da.attrs:
        return default
    return re.sub(r"\^([-+]?\w+)", lambda power: f"$^{{{power[1]}}}$" if len(power[1]) > 1 else f"$^{power[1]}$",
                  str(da.attrs["units"]))


def event_times(ds: xr.Dataset, run: int | None = None) -> list[tuple[float, str]]:
    """Formation-wide event times (s) and labels from ``attrs["events"]`` and the event table.

    The event table is the simulator's (``event_time``, ``event_kind``,
    ``event_agent``, ``event_run``); fault onsets and routine gain checks are
    left out (fault onsets are per agent and come from ``fault_onset``).
    ``run`` selects one run's events (default: the selected run of a batch,
    else, for a whole batch, the events common to all its runs, else the
    one run whose events the table holds: :func:`event_table`).
    An attribute that was turned into text by a netCDF round trip (as
    :func:`wingwatch.results.write_results` does with lists) is read back.
    Events of the whole formation (:data:`FORMATION_EVENTS`) are labelled
    with their kind, the others with their agent and kind; the events of
    one instant share a label (:func:`event_label`).

    Examples
    --------
    >>> ds = xr.Dataset(attrs={"events": [12.5, (30.0, "link F1-F2 lost")]})
    >>> event_times(ds)
    [(12.5, ''), (30.0, 'link F1-F2 lost')]
    >>> event_times(xr.Dataset(attrs={"events": "[12.5, (30.0, 'link F1-F2 lost')]"})) == event_times(ds)
    True
    """
    merged: dict[float, list[tuple[str | None, str]]] = {}
    for time, agent, text in marked_events(ds, run):
        merged.setdefault(time, []).append((agent, text))
    return [(t, event_label(events)) for t, events in merged.items()]


def event_label(events: Iterable[tuple[str | None, str]]) -> str:
    """One label for the (agent, what) events of one instant, as every figure module writes it.

    The agent is written once when it is the same for all ("F2 link loss,
    departure"), else before each kind, and once for the agents with the
    same kind ("F1, F3 fault, F2 link loss"; of more than :data:`LABEL_AGENTS`
    agents, the first and how many more); an event of no agent (None,
    the whole formation) is its text alone. Events without text are left out.

    Parameters
    ----------
    events : iterable of (str or None, str)
        Agent label (or None) and what happened; the kinds are written in
        the order they first appear, each with its agents.

    Examples
    --------
    >>> event_label([("F2", "link loss"), ("F2", "departure")])
    'F2 link loss, departure'
    >>> event_label([("F1", "fault"), ("F3", "fault"), ("F2", "link loss"), (None, "redesign")])
    'F1, F3 fault, F2 link loss, redesign'
    >>> event_label([(f"F{k}", "departure") for k in range(1, 19)] + [("F40", "collision")])
    'F1, F2, F3 and 15 more departure, F40 collision'
    """
    events = list(dict.fromkeys((agent or None, text) for agent, text in events if text))
    agents = {agent for agent, _ in events}
    if len(agents) == 1 and None not in agents:
        return f"{events[0][0]} {', '.join(text for _, text in events)}"
    by_text: dict[str, list[str]] = {}
    for agent, text in events:
        by_text.setdefault(text, []).extend([agent] if agent else [])
    return ", ".join(f"{_some_agents(names)} {text}" if names else text for text, names in by_text.items())


#: Most agents an event label names for one kind of event ("F1, F2, F3 and 15 more departure").
LABEL_AGENTS = 4


def _some_agents(names: Sequence[str]) -> str:
    """``names`` joined, or the first of more than :data:`LABEL_AGENTS` and how many more: 18 UAVs that left at
    one instant made a label wider than the figure."""
    if len(names) <= LABEL_AGENTS:
        return ", ".join(names)
    return f"{', '.join(names[:LABEL_AGENTS - 1])} and {len(names) - LABEL_AGENTS + 1} more"


#: Event kinds drawn as vertical lines (fault onsets have their own per-agent marks;
#: isolation, reconfiguration and routine gain checks coincide with the events listed).
MARKED_EVENTS = frozenset({"link_loss", "link_restored", "departure", "collision", "detection", "redesign",
                           "gains_uncertified"})

#: Event kinds of the whole formation (``event_agent`` FORMATION_AGENT; earlier files put them under the leader,
#: which :func:`wingwatch.results.load_results` mends).
FORMATION_EVENTS = FORMATION_EVENT_KINDS

#: Event kinds that concern only their own UAV's estimate, drawn on its panel alone; the
#: others change the communication graph, hence every UAV's estimate, and are drawn on every panel.
OWN_PANEL_EVENTS = frozenset({"detection", "collision"})


@dataclass(frozen=True)
class _Mark:
    """One instant marked on a time axis: a fault onset, a detection or another event."""

    time: float
    kind: str  # a key of MARK_STYLE
    text: str  # what happened ('' for an unlabelled mark)
    agent: str | None = None  # the UAV it concerns; None for the whole formation
    own_panel: bool = False  # drawn only on the panel (or row) of its agent
    joins: bool = True  # its label joins the other labels at the same instant
    partner: str | None = None  # the other UAV of a collision, recorded as two rows: one for each UAV

    @property
    def label(self) -> str:
        return f"{self.agent} {self.text}" if self.agent and self.text else self.text


def selected_run(ds: xr.Dataset) -> int | None:
    """The run number (as in the event table's ``event_run``) of one run selected from a batch; else None.

    ``ds.isel(run=k)`` keeps the whole event table and the run's number as a
    scalar ``run`` coordinate: the figures of that run read their events by it.
    """
    return int(ds["run"]) if "run" in ds.coords and ds["run"].ndim == 0 else None


def event_table(ds: xr.Dataset, run: int | None = None) -> list[tuple[float, str, str]]:
    """(time s, kind, agent) of the rows of the simulator's event table for one run, in order.

    The run is ``run`` (a run number, as in ``event_run``), else the selected
    one (:func:`selected_run`); for a whole batch (a ``run`` dimension, drawn
    as a band), the rows that all its runs share (same time, kind and agent);
    else the table's first run (a single run's results).

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``event_time``, ``event_kind``, ``event_agent`` and
        optionally ``event_run``; none without them.
    run : int, optional
        Run number.

    Examples
    --------
    >>> table = {"event_time": ("event", [5.0, 5.0, 9.0]), "event_kind": ("event", ["link_loss"] * 3),
    ...          "event_agent": ("event", ["F2", "F2", "F3"]), "event_run": ("event", [0, 1, 1])}
    >>> event_table(xr.Dataset(table, coords={"run": [0, 1]}))
    [(5.0, 'link_loss', 'F2')]
    """
    return [row[:3] for row in _run_rows(ds, run)]


def _run_rows(ds: xr.Dataset, run: int | None = None) -> list[tuple[float, str, str, str]]:
    """(time s, kind, agent, detail) of the rows of the run :func:`event_table` chooses; of a whole batch, the rows
    all its runs share, each with its first run's detail."""
    rows = _table_rows(ds)
    if not rows:
        return []
    chosen = next((r for r in (run, selected_run(ds)) if r is not None), None)
    if chosen is None and "run" in ds.dims:
        return _common_rows(rows, [int(r) for r in ds["run"].values])
    if chosen is None:
        held = sorted({row[3] for row in rows})
        if len(held) > 1:  # a run taken from a batch without its run coordinate (isel(run=k, drop=True))
            raise ScenarioError(f"the results hold the events of runs {', '.join(map(str, held))} but no run "
                                "is selected: take a run with ds.isel(run=k), which keeps its run number, or pass "
                                "the run's position to the figure")
        chosen = held[0]
    return [(t, kind, agent, detail) for t, kind, agent, r, detail in rows if r == chosen]


def _table_rows(ds: xr.Dataset) -> list[tuple[float, str, str, int, str]]:
    """(time s, kind, agent, run number, detail) of every row of the event table ("" details without
    ``event_detail``)."""
    if "event_time" not in ds.variables or not ds["event_time"].size:
        return []
    kinds = ds["event_kind"].values.astype(str).tolist()
    runs = ds["event_run"].values if "event_run" in ds.variables else np.zeros(len(kinds), dtype=int)
    details = ds["event_detail"].values.astype(str).tolist() if "event_detail" in ds.variables else [""] * len(kinds)
    return [(float(t), kind, agent, int(r), detail) for t, kind, agent, r, detail in
            zip(ds["event_time"].values, kinds, ds["event_agent"].values.astype(str).tolist(), runs, details)]


def _common_rows(rows: Sequence[tuple[float, str, str, int, str]], runs: Sequence[int]
                 ) -> list[tuple[float, str, str, str]]:
    """The (time, kind, agent) rows that every run of ``runs`` has, in the order of the first run's, each once and
    with the first run's detail: (time, kind, agent, detail)."""
    per_run = [[row for row in rows if row[3] == r] for r in runs]
    if not per_run:
        return []
    shared = set.intersection(*({row[:3] for row in found} for found in per_run))
    first: dict[tuple, tuple[float, str, str, str]] = {}
    for t, kind, agent, _, detail in per_run[0]:
        first.setdefault((t, kind, agent), (t, kind, agent, detail))
    return [row for key, row in first.items() if key in shared]


def _band_events_note(batch: xr.Dataset) -> str:
    """For a band over the runs of ``batch``: the marked events inside its time span that not every run shares.

    "" when the runs agree. Else, e.g. "not marked, as not shared by every
    run: F1 detection (at 2 different times, 10.3-10.6 s), F2 departure at
    60 s (in 1 of 3 runs)":
    what is left out, not which runs differ (when one run lacks an event, every
    other run differs from the shared set).
    """
    start, end = _time(batch)[[0, -1]]
    rows = [row for row in _table_rows(batch) if row[1] in MARKED_EVENTS and start <= row[0] <= end]
    runs = [int(r) for r in batch["run"].values]
    common = {row[:3] for row in _common_rows(rows, runs)}
    left_out: dict[tuple[str, str], list[tuple[float, int]]] = {}
    for t, kind, agent, run, _ in rows:
        if (t, kind, agent) not in common:
            left_out.setdefault((agent, kind), []).append((t, run))
    items = []
    for (agent, kind), found in left_out.items():
        having, times = {run for _, run in found}, sorted({t for t, _ in found})
        what = " ".join(filter(None, ("" if agent == FORMATION_AGENT else agent, kind.replace("_", " "))))
        when = f" at {times[0]:g} s" if len(times) == 1 else ""
        share = f"in {len(having)} of {len(runs)} runs" if len(having) < len(runs) else ""
        spread = f"at {len(times)} different times, {times[0]:g}-{times[-1]:g} s" if len(times) > 1 else ""
        items.append(f"{what}{when} ({', '.join(filter(None, (share, spread)))})")
    if not items:
        return ""
    shown = items if len(items) <= 4 else [*items[:3], f"{len(items) - 3} more"]
    return f"not marked, as not shared by every run: {', '.join(shown)}"


def marked_events(ds: xr.Dataset, run: int | None = None) -> list[tuple[float, str | None, str]]:
    """(time s, agent, what) of the events the figures mark, for one run (:func:`event_table`), in order.

    The entries of ``attrs["events"]`` (no agent) and the rows of the event
    table of a kind in :data:`MARKED_EVENTS` (no agent for one of the whole
    formation, :data:`FORMATION_EVENTS`), with a finite time.

    Parameters
    ----------
    ds : xarray.Dataset
        Results.
    run : int, optional
        Run number.
    """
    return [(mark.time, mark.agent, mark.text) for mark in _event_rows(ds, run)]


def _event_rows(ds: xr.Dataset, run: int | None = None) -> list[_Mark]:
    """The events of ``attrs["events"]`` and of the event table's kinds in MARKED_EVENTS, for one run, in order."""
    found = [_Mark(time, "event", text)
             for time, text in map(_parse_event, _attribute_events(ds.attrs.get("events", [])))]
    found += [_Mark(t, "detection" if kind == "detection" else "event", kind.replace("_", " "),
                    None if kind in FORMATION_EVENTS or agent == FORMATION_AGENT else agent, kind in OWN_PANEL_EVENTS,
                    partner=collided_with(detail) if kind == "collision" else None)
              for t, kind, agent, detail in _run_rows(ds, run) if kind in MARKED_EVENTS]
    return [mark for mark in found if math.isfinite(mark.time)]


def _attribute_events(raw) -> list:
    """The entries of an ``events`` attribute: a sequence, one entry, or their text form."""
    if isinstance(raw, str):
        try:
            raw = ast.literal_eval(raw)
        except (ValueError, SyntaxError):  # numpy's text form, "[ 5.  12.5]"
            raw = raw.strip("[]").replace(",", " ").split()
    if isinstance(raw, (tuple, list)) and len(raw) == 2 and isinstance(raw[1], str):
        return [raw]
    if isinstance(raw, (Mapping, str)) or not isinstance(raw, (tuple, list, np.ndarray)):
        return [raw]
    return list(np.ravel(raw)) if isinstance(raw, np.ndarray) else list(raw)


def _parse_event(item) -> tuple[float, str]:
    try:
        if isinstance(item, Mapping):
            return float(item["time"]), str(item.get("label", ""))
        if isinstance(item, (tuple, list, np.ndarray)) and len(item) == 2:
            return float(item[0]), str(item[1])
        return float(item), ""
    except (KeyError, TypeError, ValueError) as exc:
        raise ScenarioError(f"events entry {item!r} is not a time, (time, label) or {{'time', 'label'}}") from exc


def _marks(ds: xr.Dataset, agents: Sequence[str], span: tuple[float, float] | None = None,
           channel: str | None = None) -> list[_Mark]:
    """Fault onsets of ``agents`` (on fault channel ``channel`` only, when given) and the events of ``ds``, inside
    ``span`` (s; default the records' time span)."""
    marks = [_Mark(onset, "fault onset", "", agent, own_panel=True) for agent in agents
             for onset in _fault_onsets(ds, agent, channel)]
    marks += _event_rows(ds)
    start, end = _time(ds)[[0, -1]] if span is None else span
    return [mark for mark in marks if start <= mark.time <= end]


def _fault_onsets(ds: xr.Dataset, agent: str, channel: str | None = None) -> list[float]:
    """The distinct fault onsets of ``agent`` in ``ds`` (s, sorted; none without ``fault_onset``): those of fault
    channel ``channel`` (a label) when given, else of any of its channels.

    Results of older versions hold one onset per agent, the earliest of its channels: it serves every channel
    (:func:`wingwatch.results.fault_onsets`).
    """
    if "fault_onset" not in ds.variables:
        return []
    ds = recorded_agents_view(ds)  # of the UAVs whose trajectories are drawn ([simulation] record_agents)
    onset = (fault_onsets(ds) if "fault" in ds.dims else ds["fault_onset"]).sel(agent=agent)
    if channel is not None and "fault" in onset.dims:
        onset = onset.sel(fault=channel)
    return sorted({float(value) for value in np.ravel(onset.values) if math.isfinite(value)})


def _case_marks(cases: Sequence[tuple[str, xr.Dataset, str]], agent: str, channel: str | None = None
                ) -> list[_Mark]:
    """The marks of ``agent`` (its onsets on fault channel ``channel``, when given) in every case; a mark found in
    only some cases names them, e.g. "(without wind)".

    For bands (batches) a case's marks are those all its runs share, so a
    mark of one case only reads "(every run without wind)": the other case's
    runs may have it at other times.
    """
    found: dict[_Mark, list[str]] = {}
    for role, ds, _ in cases:
        for mark in _marks(ds, [agent], channel=channel):
            found.setdefault(mark, []).append(role)
    every = "every run " if any("run" in ds.dims for _, ds, _ in cases) else ""
    return [mark if len(roles) == len(cases) else
            replace(mark, text=f"{mark.text or mark.kind} ({every}{', '.join(roles)})")
            for mark, roles in found.items()]


def _cases_caption(cases: Sequence[tuple[str, xr.Dataset, str]]) -> str:
    """One caption for the cases of a comparison: the first's, and each case's band note named by its role."""
    provenance = [caption.split("; ", 1) for _, _, caption in cases]
    notes = [f"{role}: {parts[1]}" for (role, _, _), parts in zip(cases, provenance) if len(parts) > 1]
    return "; ".join([provenance[0][0], *notes])


def _departures(ds: xr.Dataset) -> dict[str, float]:
    """When each UAV left the formation (s), for those that did.

    For a batch (a band), only the UAVs that left in every run, from the
    time the last of them left: a band marks what all its runs share, and
    the band note names a departure that some runs lack.
    """
    if "departure_time" not in ds.variables:
        return {}
    ds = recorded_agents_view(ds)  # of the UAVs whose trajectories are drawn ([simulation] record_agents)
    times = ds["departure_time"]
    if "run" in times.dims:
        times = times.max("run")
    return {str(agent): float(t) for agent, t in zip(ds["agent"].values, times.values) if math.isfinite(t)}


# ---------------------------------------------------------------------------
# model, scenario and detection statistic read back from the results
# ---------------------------------------------------------------------------
def scenario_section(ds: xr.Dataset, name: str) -> dict | None:
    """Table ``name`` of the scenario stored in ``attrs["scenario"]`` ({} if absent there); None without a scenario.

    The attribute holds the scenario file's TOML text, or the TOML rendering
    of a scenario built without one or changed since (:meth:`wingwatch.scenario.Scenario.to_toml`; files of
    wingwatch before 2026-12 hold a JSON rendering, read too).
    """
    text = ds.attrs.get("scenario")
    if not isinstance(text, str) or not text.strip():
        return None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        try:
            data = json.loads(text)
        except ValueError:
            return None
    section = data.get(name) if isinstance(data, Mapping) else None
    return dict(section) if isinstance(section, Mapping) else {}


def _fault_input_gain(ds: xr.Dataset, model) -> np.ndarray:
    """F^+ B (q x m) of ``model`` (:meth:`~wingwatch.model.LinearModel.fault_input_gain`), checked against the
    results' channels."""
    gain = np.atleast_2d(model.fault_input_gain())
    sizes = (ds.sizes.get("fault", 1), ds.sizes.get("input", 1))
    if gain.shape != sizes:
        raise ScenarioError(f"a model of {gain.shape[0]} fault and {gain.shape[1]} input channel(s) does not match "
                            f"the results' {sizes[0]} and {sizes[1]}")
    return gain


def equivalent_fault(ds: xr.Dataset, model=None) -> xr.DataArray:
    """The fault the estimator can see: f + F^+ B (u - u_cmd), over the dimensions of ``f``.

    The estimator is told the commanded input u_cmd while the plant receives
    u, so an actuator failure adds B (u - u_cmd) to the plant like a fault.
    Its part in the range of F, F F^+ B (u - u_cmd), is indistinguishable
    from a fault F^+ B (u - u_cmd), and f_hat tracks the sum; the rest,
    (I - F F^+) B (u - u_cmd), is not a fault the estimator can represent. The
    equivalent fault is therefore exact only when B (u - u_cmd) lies in the
    range of F (for example F = B).

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``f`` and, for an input error, ``u`` and ``u_cmd``.
    model : LinearModel, optional
        The agent model (its ``B`` and ``F``), for results that do not hold
        ``f_equivalent``; without it, the simulator's ``f_equivalent`` is
        used (:func:`wingwatch.metrics.fault_reference`).

    Returns
    -------
    xarray.DataArray
        ``f`` itself where there is no input error: no ``u_cmd``, u = u_cmd,
        or an estimator told the applied input (``attrs["estimator_input"]``).

    Raises
    ------
    ScenarioError
        If u differs from u_cmd and the results hold no ``f_equivalent`` and no ``model`` is given.
    """
    _require(ds, ("f",), "equivalent_fault")
    if model is None and "f_equivalent" in ds.data_vars:
        return ds["f_equivalent"]
    f = ds["f"]
    if ds.attrs.get("estimator_input", "commanded") != "commanded" or not {"u", "u_cmd"} <= set(ds.data_vars):
        return f
    input_error = ds["u"] - ds["u_cmd"]
    if not np.any(input_error.values):
        return f
    if model is None:
        raise ScenarioError("the equivalent actuator fault F^+ B (u - u_cmd) needs the model's B and F: the "
                            "results hold no f_equivalent; pass model=")
    gain = xr.DataArray(_fault_input_gain(ds, model), dims=("fault", "input"))
    if "input" not in input_error.dims:
        input_error = input_error.expand_dims("input", axis=-1)
    shift = xr.dot(gain, input_error.drop_vars("input", errors="ignore"), dim="input")
    if "fault" not in f.dims:
        shift = shift.isel(fault=0, drop=True)
    equivalent = (f + shift).transpose(*f.dims)
    equivalent.attrs = {"long_name": "equivalent fault f + F^+ B (u - u_cmd)", **{
        key: value for key, value in f.attrs.items() if key == "units"}}
    return equivalent


def detection_statistic(ds: xr.Dataset, run: int = 0) -> xr.DataArray:
    """The health monitor's detection statistic J at its evaluation instants, recomputed from f_hat.

    The monitor (:class:`wingwatch.health.HealthMonitor`) does not record J:
    it is recomputed here by :func:`wingwatch.health.windowed_rms` from the
    recorded f_hat at the instants ``health_time`` (the RMS over the last
    window / period evaluations, as the monitor sums it), or as |f_hat| for
    the ``peak`` method, and is the largest over the fault channels. The
    window comes from the ``[health]`` table of the scenario stored with the
    results (the default, 2 s, without one: then ``attrs["window_source"]`` says so).
    Where the evaluation instants are not all recorded (an evaluation period
    finer than the records), J is evaluated on the records instead, with the
    same window length.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``f_hat`` and the ``health`` timeline (its attributes
        ``threshold`` and ``threshold_method``).
    run : int
        Batch only: run position.

    Returns
    -------
    xarray.DataArray
        J over (``health_time``, ``agent``), with attributes ``threshold``
        (J_th), ``threshold_method``, ``window`` (s), ``window_source`` and ``evaluated_on``.
    """
    _require(ds, ("f_hat",), "detection_statistic")
    _require(ds, ("health",), "detection_statistic", time_dim="health_time")
    ds = one_run(ds, run)[0]
    health, t = ds["health"], _time(ds)
    instants = np.asarray(ds["health_time"].values, dtype=float)
    method = str(health.attrs.get("threshold_method", "rms"))
    window, source = _evaluation_window(ds)
    f_hat = ds["f_hat"].transpose("time", "agent", ...).values.reshape(t.size, ds.sizes["agent"], -1)
    rows, evaluated_on = _evaluation_rows(t, instants)
    times = instants[rows >= 0] if evaluated_on == "evaluation instants" else t
    samples = f_hat[rows[rows >= 0]] if evaluated_on == "evaluation instants" else f_hat
    if method == "peak":
        statistic = np.abs(samples)
    else:
        from wingwatch.health import windowed_rms

        period = float(np.median(np.diff(times))) if times.size > 1 else float(ds.attrs.get("record_dt", 0.1))
        statistic = windowed_rms(samples, max(1, int(round(window / period))) if window > 0 else 1)
    return xr.DataArray(statistic.max(axis=-1), dims=("health_time", "agent"),
                        coords={"health_time": times, "agent": ds["agent"].values},
                        attrs={"long_name": "detection statistic J", "threshold": float(health.attrs["threshold"]),
                               "threshold_method": method, "window": window, "window_source": source,
                               "evaluated_on": evaluated_on})


def _evaluations_within(health, records: xr.Dataset, window: TimeWindow | None):
    """``health`` (over ``health_time``) at the monitor's evaluations within the time span of ``records``, the
    results cut to ``window``; a clear error when there is none."""
    inside = health.sel(health_time=slice(*_time(records)[[0, -1]]))
    if inside.sizes["health_time"] == 0:
        raise ScenarioError(f"window {window} s holds no evaluation instant of the health monitor; widen it")
    return inside


def _evaluation_window(ds: xr.Dataset) -> tuple[float, str]:
    """The monitor's RMS window (s) from the stored scenario's ``[health]`` table, and where it came from."""
    from wingwatch.scenario import DEFAULT_WINDOW, HealthSection

    section = scenario_section(ds, "health")
    if section is not None:
        try:
            return HealthSection.model_validate(section).evaluation_window, "scenario"
        except ValueError:
            pass
    return DEFAULT_WINDOW, "default (no scenario stored with the results)"


def _evaluation_rows(t: np.ndarray, instants: np.ndarray) -> tuple[np.ndarray, str]:
    """Record index of each evaluation instant (-1 after the last record), and what J is evaluated on.

    "evaluation instants" when every instant within the records is a record
    time (to a quarter of the finer of the two periods), else "records".
    """
    finest = min(np.min(np.diff(t)) if t.size > 1 else math.inf, np.min(np.diff(instants)) if instants.size > 1
                 else math.inf)
    tolerance = 0.25 * finest if math.isfinite(finest) else 1e-9
    index = np.clip(np.searchsorted(t, instants - tolerance), 0, t.size - 1)
    matched = np.abs(t[index] - instants) <= tolerance
    inside = instants <= t[-1] + tolerance
    if np.all(matched[inside]):
        return np.where(matched, index, -1), "evaluation instants"
    return np.full(instants.size, -1), "records"


# ---------------------------------------------------------------------------
# drawing primitives
# ---------------------------------------------------------------------------
#: Vertical marks on the time axes, in their fixed legend order after the plotted data. A
#: detection has its own colour and a triangle at the top, apart from the fault onset before it.
MARK_STYLE = {
    "fault onset": {"color": "#555555", "linestyle": "--", "linewidth": 0.9},
    "detection": {"color": OKABE_ITO[3], "linestyle": "-.", "linewidth": 1.0, "marker": "v", "markevery": [1],
                  "markersize": 4.5},
    "event": {"color": "#888888", "linestyle": ":", "linewidth": 0.9},
}

#: Legend label and look of the shading over a UAV's panels from its departure on.
LEFT_LABEL = "left the formation"
LEFT_STYLE = {"facecolor": "#BDBDBD", "alpha": 0.55, "linewidth": 0.0, "zorder": 4.0}

#: Legend order of the marks, after the plotted data.
MARK_ORDER = (*MARK_STYLE, LEFT_LABEL)

#: Values below this (in the variable's unit) are round-off: a panel of them is drawn as a flat zero.
NUMERICAL_ZERO = 1e-9

#: Smallest y-span of a panel, as a fraction of the largest span in its figure.
MIN_RELATIVE_SPAN = 1e-3

#: Most agents a figure draws as panels or timeline rows (:func:`shown_agents` picks them beyond).
MAX_AGENT_PANELS = 12

#: A line with more direction reversals than this is "dense": its reference is drawn thin, on top.
DENSE_REVERSALS = 100

#: Line properties replacing a role's for dense traces: a thin reference over a translucent estimate.
DENSE_REFERENCE = {"linewidth": 0.5, "zorder": 2.7}
DENSE_ESTIMATE = {"linewidth": 1.1, "alpha": 0.7}

_EVENT_FONT_SIZE = 7.0
_EVENT_ROW_HEIGHT = 9.0  # points between staggered rows of event labels


@dataclass(frozen=True)
class _Panel:
    """An axes and the UAV it shows (None: all of them, one row each as given by ``rows``).

    ``labelled``: whether event labels go on it (the top row of a grid of panels).
    """

    ax: Axes
    agent: str | None
    labelled: bool = True
    rows: Mapping[str, int] = field(default_factory=dict)

    def shows(self, mark: _Mark) -> bool:
        return not mark.own_panel or self.agent is None or mark.agent == self.agent


def new_figure(size: tuple[float, float], layout: str = "constrained",
               column: tuple[float, float] | None = None) -> Figure:
    """An empty figure of ``size`` (width, height in inches) on its own Agg canvas; every figure module's start.

    No pyplot: nothing is displayed, the global backend is left alone and
    no registry keeps the figure alive, so that figures can be drawn in
    worker processes.

    Parameters
    ----------
    size : (float, float)
        Width and height in inches of the page-wide figure.
    layout : str
        matplotlib's layout engine: "none" for a fixed layout (an
        animation's, which would be solved again per frame).
    column : (float, float), optional
        Width and height of the figure when single-column figures are
        drawn (:func:`figure_settings`); default a column wide and
        :data:`COLUMN_HEIGHT` of ``size``'s height (the text shrinks less
        than the width).

    Returns
    -------
    matplotlib.figure.Figure
    """
    settings = current_settings()
    if settings.column:
        size = column or (settings.width, COLUMN_HEIGHT * size[1])
    fig = Figure(figsize=size, layout=layout)
    FigureCanvasAgg(fig)
    return fig


#: Height of a single-column figure, as a share of the page-wide one's, where its module gives none.
COLUMN_HEIGHT = 0.8


def _agent_figure(n_agents: int) -> Figure:
    """An empty figure for one panel per agent (:func:`_agent_axes`): 2 x 2 panels in ``_AGENT_PANEL_SIZE``,
    taller by as much per row beyond two, so that twelve panels (six rows) are not squeezed into one
    double-column height, where their y labels ran into each other; a column wide, ``_COLUMN_PANEL_HEIGHT``
    per row and the room of the title and legend."""
    rows, _ = _agent_grid(n_agents)
    width, height = _AGENT_PANEL_SIZE
    titles = 0.45 if current_settings().titles else 0.0
    return new_figure((width, height * max(rows, 2) / 2),
                      column=(current_settings().width, _COLUMN_PANEL_HEIGHT * rows + 0.75 + titles))


def _agent_grid(n_agents: int) -> tuple[int, int]:
    """Rows and columns of one panel per agent: two columns, one for a single agent, and for up to four in a
    single-column figure (panels 1.5 in wide left too little room beside their y labels)."""
    n_cols = 1 if n_agents == 1 or (current_settings().column and n_agents <= 4) else 2
    return math.ceil(n_agents / n_cols), n_cols


def _agent_axes(fig: Figure, n_agents: int, share_y: bool = False) -> list[Axes]:
    """One panel per agent on a grid of :func:`_agent_grid`, sharing the time axis (and y with ``share_y``)."""
    n_rows, n_cols = _agent_grid(n_agents)
    grid = fig.subplots(n_rows, n_cols, sharex=True, sharey=share_y, squeeze=False)
    axes = list(grid.ravel())
    for ax in axes[n_agents:]:
        ax.remove()
    for ax in axes[:n_agents][-n_cols:]:
        ax.xaxis.set_tick_params(labelbottom=True)
        ax.set_xlabel(TIME_LABEL)
    return axes[:n_agents]


def _first_column(ax: Axes) -> bool:
    """Whether ``ax`` is in the first column of its grid (where a shared y-axis is labelled)."""
    return ax.get_subplotspec().is_first_col()


def _draw(ax: Axes, time: np.ndarray, da: xr.DataArray, role: str, label: str, data: bool = True,
          **overrides) -> bool:
    """Plot ``da`` over ``time`` with the ``role``'s line (``overrides`` replacing some): the line, or mean and band.

    Returns whether the line shows data (:func:`shows_signal`), as reported on ``ax`` (:func:`report_data`);
    never for a line that is no data (``data`` False: the zero fault of a UAV without one).
    """
    kw = {**ROLE[role], **overrides}
    if "run" in da.dims:
        values = da.transpose("run", "time").values
        low, high = np.percentile(values, [5.0, 95.0], axis=0)
        if not np.array_equal(low, high):  # no band for a signal equal in every run (the injected fault)
            ax.fill_between(time, low, high, color=kw["color"], alpha=0.22, linewidth=0, zorder=kw["zorder"] - 0.1,
                            label=f"{label}, 5-95 %")
        ax.plot(time, values.mean(axis=0), label=label, **kw)
    else:
        values = da.transpose("time").values
        ax.plot(time, values, label=label, **kw)
    return report_data(ax, data and shows_signal(values))


def shows_signal(values) -> bool:
    """Whether a line of ``values`` shows data: it has a finite value, and is not round-off (values all below
    :data:`NUMERICAL_ZERO` in magnitude, not all zero).

    An exact zero is a value: the input of a run without input, drawn in
    its inputs figure. Values of 1e-13 are the round-off of one (the fault
    estimates of the ``collision`` scenario), which :func:`_floor_spans`
    draws as a flat zero, not as a signal.

    Examples
    --------
    >>> shows_signal(np.zeros(3)), shows_signal(np.array([0.0, -3e-13])), shows_signal(np.array([np.nan, 2.0]))
    (True, False, True)
    """
    values = np.asarray(values, dtype=float)
    finite = np.abs(values[np.isfinite(values)])
    return bool(finite.size) and bool(finite.max() >= NUMERICAL_ZERO or not finite.any())


#: What the plotting helpers reported of each axes (:func:`report_data`): whether they drew data on it.
_DATA_DRAWN: weakref.WeakKeyDictionary[Axes, bool] = weakref.WeakKeyDictionary()


def report_data(ax: Axes, drawn: bool) -> bool:
    """Record that a plotting helper drew data on ``ax`` (``drawn``: a line or points of the results), or drew
    none (an empty panel); return ``drawn``.

    An axes on which any helper drew data keeps it. :func:`draws_data` reads the records of a figure's axes;
    every figure module's helpers report here (a campaign panel without values, J below its axis: none).
    """
    _DATA_DRAWN[ax] = _DATA_DRAWN.get(ax, False) or bool(drawn)
    return drawn


def draws_data(fig: Figure) -> bool:
    """Whether ``fig`` shows data: False when its helpers reported on its axes (:func:`report_data`) and drew
    data on none.

    The writers do not save a figure that draws no data (:func:`save_drawn`): the fault figure of the
    ``collision`` scenario, which has no fault and whose estimates are round-off, was four empty panels. A
    figure whose helpers report nothing (the health timeline, the flight figures) draws data.
    """
    reports = [_DATA_DRAWN[ax] for ax in fig.get_axes() if ax in _DATA_DRAWN]
    return not reports or any(reports)


def _overlay(references: Iterable[xr.DataArray]) -> tuple[dict, dict]:
    """Line overrides (reference, estimate) for drawing estimates against ``references``: none unless one is dense.

    One figure's references (a quantity's line in every panel) share one
    style, the dense one if any of them is dense, so that the legend's
    single entry for the quantity shows how each panel draws it.
    """
    dense = any(_is_dense(reference) for reference in references)
    return (dict(DENSE_REFERENCE), dict(DENSE_ESTIMATE)) if dense else ({}, {})


def _is_dense(reference: xr.DataArray) -> bool:
    """Whether ``reference`` (the mean of a batch's runs) reverses its direction more than DENSE_REVERSALS times."""
    values = reference.mean("run") if "run" in reference.dims else reference
    steps = np.sign(np.diff(values.values))
    steps = steps[steps != 0]
    return np.count_nonzero(steps[1:] != steps[:-1]) > DENSE_REVERSALS


def _decorate(panels: Sequence[_Panel], ds: xr.Dataset, marks: Sequence[_Mark] | None = None,
              departures: Mapping[str, float] | None = None, floor: bool = True) -> None:
    """Finish the data panels: a minimum y-span (with ``floor``), the marks (default: those of ``ds``), and
    each departed UAV's panels shaded from its departure on, labelled "left"."""
    if floor:
        _floor_spans([panel.ax for panel in panels])
    agents = [panel.agent for panel in panels if panel.agent is not None]
    departures = _departures(ds) if departures is None else departures
    start, end = (float(t) for t in _time(ds)[[0, -1]])
    left = [_Mark(t, "event", "left", agent, own_panel=True, joins=False) for agent, t in departures.items()
            if agent in agents and start <= t < end]  # a departure before a window's start: shaded, not marked
    _mark_events(panels, [*(_marks(ds, agents) if marks is None else marks), *left])
    _shade_departures(panels, departures, start, end)


def _y_groups(axes: Sequence[Axes]) -> list[list[Axes]]:
    """The axes grouped by shared y-axis, in order (each axes alone when none is shared)."""
    groups: dict[frozenset, list[Axes]] = {}
    for ax in axes:
        key = frozenset(id(a) for a in ax.get_shared_y_axes().get_siblings(ax))
        groups.setdefault(key, []).append(ax)
    return list(groups.values())


def _floor_spans(axes: Sequence[Axes]) -> None:
    """Give every panel a y-span of at least MIN_RELATIVE_SPAN of the figure's largest, and round-off a flat zero.

    A panel whose values all lie below NUMERICAL_ZERO (an estimate that is
    zero up to round-off) gets the figure's largest span around 0, or
    (-1, 1) when every panel is zero, and says so.
    """
    groups = [(group, _data_range(group)) for group in _y_groups(axes)]
    spans = [high - low for _, (low, high) in groups if math.isfinite(high - low)]
    largest = max(spans, default=0.0)
    for group, (low, high) in groups:
        if not math.isfinite(high - low):
            continue
        if max(abs(low), abs(high)) < NUMERICAL_ZERO:
            half = 0.5 * largest if largest >= NUMERICAL_ZERO else 1.0
            group[0].set_ylim(-half, half)
            for ax in group:
                note_round_off(ax)
        elif high - low < MIN_RELATIVE_SPAN * largest:
            centre = 0.5 * (low + high)
            group[0].set_ylim(centre - 0.5 * MIN_RELATIVE_SPAN * largest, centre + 0.5 * MIN_RELATIVE_SPAN * largest)


def without_round_off(values: np.ndarray, floor: float = NUMERICAL_ZERO) -> np.ndarray:
    """``values`` with those of magnitude below ``floor`` (round-off, default :data:`NUMERICAL_ZERO`) as NaN.

    The rule of the fault panels for a line of its own, on a logarithmic
    axis (the flight slot errors): round-off is not drawn as a signal.

    Examples
    --------
    >>> without_round_off(np.array([2.0, 3e-10, 0.0, -1e-3]))
    array([ 2.e+00,     nan,     nan, -1.e-03])
    """
    values = np.asarray(values, dtype=float)
    return np.where(np.abs(values) < floor, np.nan, values)


def note_round_off(ax: Axes, who: Sequence[str] = (), floor: float = NUMERICAL_ZERO) -> None:
    """Say at the bottom left of ``ax`` that its values (those of the lines ``who``, say "L") below ``floor`` are
    zero to round-off, and so not drawn as a signal (:func:`_floor_spans`, :func:`without_round_off`).

    The note lies in the white box of the event labels, over the mark lines (of events at 10 and 20 s, say).
    """
    prefix = f"{', '.join(who)}: " if who else ""
    ax.text(0.01, 0.03, f"{prefix}zero to round-off (all |values| < {floor:.0e})",
            transform=ax.transAxes, fontsize=_EVENT_FONT_SIZE, color="#555555", zorder=6, bbox=_LABEL_BOX)


def _data_range(axes: Sequence[Axes]) -> tuple[float, float]:
    """Smallest and largest y of the data drawn on ``axes`` (inf, -inf for none)."""
    lows = [ax.dataLim.y0 for ax in axes if np.isfinite(ax.dataLim.y0)]
    highs = [ax.dataLim.y1 for ax in axes if np.isfinite(ax.dataLim.y1)]
    return min(lows, default=math.inf), max(highs, default=-math.inf)


def _mark_events(panels: Sequence[_Panel], marks: Sequence[_Mark], drawn_agents: Collection[str] = ()) -> None:
    """Draw the marks on the panels that show them, and label each event once.

    An agent's fault onset and detection go on its own panel only (its own
    row of a timeline); the other events on every panel. An event is
    labelled on its agent's panel, or, for one of the whole formation or of
    an agent without a panel, on the first labelled panel, by the one rule
    of :func:`_label_marks`; the plot gets headroom for the labels. Of more
    than :data:`MAX_EVENT_LABELS` instants to label, the most important keep
    their labels and lines (:func:`_most_important`: those of the UAVs drawn,
    the panels' and the rows' and any in ``drawn_agents``, first), the others
    are ticks at the top (:func:`_minor_tick`), which the legend counts.
    """
    shown = {panel.agent for panel in panels}
    first = next((panel for panel in panels if panel.labelled), None)
    drawn = {panel.ax: [mark for mark in marks if panel.shows(mark)] for panel in panels}
    labelled = {panel.ax: [mark for mark in drawn[panel.ax] if mark.text and panel.labelled and (
        panel.agent is None or mark.agent == panel.agent or (mark.agent not in shown and panel is first))]
        for panel in panels}
    drawn_agents = {*drawn_agents, *(agent for panel in panels for agent in (panel.agent, *panel.rows) if agent)}
    dropped, unlabelled = _most_important(labelled, drawn_agents)
    lines = {}
    for panel in panels:
        at: dict[tuple, list[_Mark]] = {}
        for mark in drawn[panel.ax]:
            at.setdefault((mark.time, mark.kind, panel.rows.get(mark.agent)), []).append(mark)
        minor = {key for key, group in at.items() if all(_event_key(mark) in dropped for mark in group)}
        for key, group in at.items():  # one line for the events of a kind at one instant
            (_minor_tick if key in minor else _mark_line)(panel, group[0])
        lines[panel.ax] = sorted({(key[0], _mark_row(panel, group[0])) for key, group in at.items()
                                  if key not in minor}, key=lambda line: (line[0], -1 if line[1] is None else line[1]))
    if any(labelled.values()):  # lay the figure out first: the labels are placed by the panels' drawn widths
        panels[0].ax.get_figure().get_layout_engine().execute(panels[0].ax.get_figure())
    _add_headroom({panel.ax: _label_marks(panel, labelled[panel.ax], lines[panel.ax]) for panel in panels})
    if dropped:  # after the numbered marks' keys, the last entry of the legend (_legend_entries)
        panels[-1].ax.plot([], [], linestyle="none", gid=EVENT_KEY, label=unlabelled_note(unlabelled),
                           **_MINOR_KEY)


#: Most instants a figure labels (beside their lines, or numbered with a key in the legend): a run of 200 UAVs
#: with 68 collisions and 48 departures numbered 48 of them, a legend taller than the figure, whose layout then
#: collapsed; the others' lines are drawn unlabelled (:func:`_most_important`).
MAX_EVENT_LABELS = 8

#: Rank of the events that keep their labels where there are more than :data:`MAX_EVENT_LABELS` (lowest first, then
#: the earliest), by their text; a fault onset and a detection come first, by their kind, and an event of
#: ``attrs["events"]`` (a text of its own) after the gain redesigns.
EVENT_RANK = {"redesign": 1, "gains uncertified": 1, "link loss": 3, "link restored": 3, "left": 4, "departure": 5,
              "collision": 6}


def _event_rank(mark: _Mark) -> int:
    return {"fault onset": -1, "detection": 0}.get(mark.kind, EVENT_RANK.get(mark.text, 2))


def _most_important(labelled: dict[Axes, list[_Mark]], drawn_agents: Collection[str]) -> tuple[set[tuple], int]:
    """Keep in ``labelled`` (the marks to label on each panel) the labels of the :data:`MAX_EVENT_LABELS` most
    important instants of the figure, each the marks one label joins (:func:`_label_marks`).

    Those of the UAVs drawn (``drawn_agents``) and of the whole formation come first, then by
    :data:`EVENT_RANK`, then the earliest. Returns the events whose labels are dropped (:func:`_event_key`), drawn
    as ticks (:func:`_minor_tick`), and how many events they are (:func:`_one_event`: a collision's two rows
    are one), which the legend counts (:func:`unlabelled_note`).
    """
    groups: dict[tuple, list[_Mark]] = {}
    for ax, marks in labelled.items():
        for k, mark in enumerate(marks):
            groups.setdefault((ax, mark.time, -1 if mark.joins else k), []).append(mark)
    if len(groups) <= MAX_EVENT_LABELS:
        return set(), 0

    def importance(key) -> tuple:
        group = groups[key]
        drawn = any(mark.agent is None or mark.agent in drawn_agents for mark in group)
        return not drawn, min(map(_event_rank, group)), key[1]

    kept = {id(mark) for key in sorted(groups, key=importance)[:MAX_EVENT_LABELS] for mark in groups[key]}
    unlabelled = [mark for marks in labelled.values() for mark in marks if id(mark) not in kept]
    for ax, marks in labelled.items():
        labelled[ax] = [mark for mark in marks if id(mark) in kept]
    return {_event_key(mark) for mark in unlabelled}, len({_one_event(mark) for mark in unlabelled})


def _event_key(mark: _Mark) -> tuple:
    """One event row, whichever panels draw it: its time, agent and text."""
    return mark.time, mark.agent, mark.text


def _one_event(mark: _Mark) -> tuple:
    """What the legend counts as one event: :func:`_event_key`, but the two rows of a collision (one for each UAV,
    each naming the other) are one."""
    return _event_key(mark) if mark.partner is None else (mark.time, frozenset((mark.agent, mark.partner)),
                                                          mark.text)


#: An event whose label is dropped (:data:`MAX_EVENT_LABELS`): a tick this share of the axes' height down from its
#: top (of a timeline row: across the gap above the row), not a line across the data; and its legend entry's look.
MINOR_TICK = 0.035
_MINOR_KEY = {"marker": "|", "markersize": 6, "color": MARK_STYLE["event"]["color"]}


def _minor_tick(panel: _Panel, mark: _Mark) -> None:
    """The tick of an event whose label is dropped: at the top of the axes, or in the gap above its timeline row."""
    row, look = _mark_row(panel, mark), {"color": _MINOR_KEY["color"], "linewidth": 0.9, "gid": "unlabelled event"}
    if row is None:
        panel.ax.plot([mark.time, mark.time], [1.0 - MINOR_TICK, 1.0], transform=panel.ax.get_xaxis_transform(),
                      zorder=_MARK_ZORDER, **look)
    else:
        panel.ax.plot([mark.time, mark.time], [row - _BAR_HALF, row - _LANE], zorder=_TIMELINE_MARK_ZORDER, **look)


def unlabelled_note(count: int) -> str:
    """The legend's entry for the events whose lines a figure draws unlabelled (:data:`MAX_EVENT_LABELS`).

    Examples
    --------
    >>> unlabelled_note(38)
    '... and 38 more events, ticks at the top (see the event table in results.nc)'
    """
    return f"... and {counted(count, 'more event')}, ticks at the top (see the event table in results.nc)"


def mark_times(axes: Sequence[Axes], ds: xr.Dataset, labelled: Sequence[Axes] = (), shown: Sequence[str] = ()
               ) -> None:
    """Mark one run's fault onsets and events on time axes that each show every UAV (a flight figure's panels).

    The lines and labels of the paper figures (:data:`MARK_STYLE`, labels
    placed by :func:`_label_marks`, headroom above the data); an onset is
    labelled "F1 fault", since no panel is a single UAV's. Labels go on the
    axes in ``labelled`` only.

    Parameters
    ----------
    axes : sequence of matplotlib Axes
        Panels with time (s) on x, of a figure with a layout engine.
    ds : xarray.Dataset
        Results of one run (:func:`one_run`).
    labelled : sequence of matplotlib Axes
        Those of ``axes`` that carry the labels (the top panel, say).
    shown : sequence of str
        The UAVs whose lines the panels draw, whose events keep their labels first where there are more
        than :data:`MAX_EVENT_LABELS` (:func:`_most_important`).
    """
    agents = [str(agent) for agent in ds["agent"].values] if "agent" in ds.coords else []
    marks = [replace(mark, text="fault") if mark.kind == "fault onset" else mark for mark in _marks(ds, agents)]
    _mark_events([_Panel(ax, None, labelled=any(ax is other for other in labelled)) for ax in axes], marks, shown)


def _mark_row(panel: _Panel, mark: _Mark) -> int | None:
    """The timeline row a mark is drawn on (its agent's, for a mark of its own row), or None: across the axes."""
    return panel.rows.get(mark.agent) if mark.agent is not None else None


#: Points added to the width of a timeline's mark lines by their white edge (:class:`_Halo`).
MARK_HALO = 1.4
_MARK_ZORDER = 2.0  # matplotlib's of a line: over the data lines drawn before at that zorder
_TIMELINE_MARK_ZORDER = 4.5  # above the bars (zorder 1) and the grid

#: Raise of a fault onset's line over the other marks: a detection follows its onset by tenths of a second, under a
#: pixel on a 400 s axis, and its line hid the onset's; the detection stays recognisable by its triangle.
ONSET_RAISE = 0.1


class _Halo(patheffects.AbstractPathEffect):
    """A solid white edge under a (dashed) line and its markers, drawn first: the line stays visible on bars of any
    colour and along the border of two (a dashed white stroke, ``patheffects.withStroke``, frays the dashes)."""

    def __init__(self, width: float):
        super().__init__()
        self.width = width

    def draw_path(self, renderer, gc, tpath, affine, rgbFace=None):
        edge = renderer.new_gc()
        edge.copy_properties(gc)
        edge.set_dashes(0, None)
        edge.set_foreground("white")
        edge.set_linewidth(gc.get_linewidth() + self.width)
        renderer.draw_path(edge, tpath, affine, None if rgbFace is None else (1.0, 1.0, 1.0, 1.0))
        edge.restore()


def _mark_line(panel: _Panel, mark: _Mark) -> None:
    """A vertical line at the mark: across the axes, or across its agent's row of a timeline, its detection
    triangle at the row's top, in the gap above the bar where its label goes (:func:`_label_marks`).

    On a timeline the lines lie over the bars, with a white edge: a state changes at an onset or a
    detection, so that its line runs along the border of two bars. A fault onset lies over the other marks
    (:data:`ONSET_RAISE`)."""
    style = dict(MARK_STYLE[mark.kind])
    row = _mark_row(panel, mark)
    zorder = _TIMELINE_MARK_ZORDER if panel.rows else _MARK_ZORDER
    style["zorder"] = zorder + (ONSET_RAISE if mark.kind == "fault onset" else 0.0)
    if panel.rows:
        style["path_effects"] = [_Halo(MARK_HALO), patheffects.Normal()]
    if row is None:
        panel.ax.axvline(mark.time, label=mark.kind, clip_on=False, **style)
    else:  # the top of a row is its smaller y: timelines are drawn with the first row on top
        panel.ax.plot([mark.time, mark.time], [row + 0.45, row - _LANE], label=mark.kind, **style)


#: Half a timeline bar's height (rows are 1 apart), and where above its row's centre a row's labels go.
_BAR_HALF = 0.35
_LANE = 0.5

#: Points between a mark (its line, or its detection triangle) and its label.
_LABEL_GAP = 1.5
_LABEL_PAD = 0.1  # of the font size: the white box round a label
#: The white box round a label or a note, which the mark lines and data it lies on do not strike through.
_LABEL_BOX = {"boxstyle": f"square,pad={_LABEL_PAD}", "facecolor": "white", "edgecolor": "none", "alpha": 0.85}
_TAG_FONT_SIZE = 9.0  # the number of a numbered mark
_LABEL_SPACING = 6.0  # points between two labels of a row, so that each reads as its own

#: Tag of the key entries of numbered marks in the legend (:func:`_label_marks`).
EVENT_KEY = "event key"


def _label_marks(panel: _Panel, marks: Sequence[_Mark], lines: Sequence[tuple[float, int | None]]) -> float:
    """Label the ``marks`` of a panel; return the share of its height the labels take at the top.

    The rule, the same in every figure: a label is written beside its
    mark, starting just after the line (left-aligned; after the detection
    triangle); where it would run past the right edge of the axes, or
    where another mark's line (of another instant, however close: an onset
    and its detection 0.3 s later) would lie between the label and its own
    line, under the label, or nearer to its far end than its own line is
    to its near end (:func:`_label_side`), it ends just before its line
    (right-aligned) instead; where that fails too, the line gets a number at its top and
    the label goes, numbered, into the figure's legend. Labels go at the
    top of the axes, staggered down a row where they would overlap, or,
    for a mark on one row of a timeline, in the gap above that row, beside
    its triangle. Marks at the same time share one label ("F2 link loss,
    departure").

    Parameters
    ----------
    panel : _Panel
        The panel, laid out (the labels are measured).
    marks : sequence of _Mark
        Those to label.
    lines : sequence of (float, int or None)
        Every mark line drawn on the panel: its time and its timeline row (None: across the axes).
    """
    ax = panel.ax
    groups: dict[tuple[float, int], list[_Mark]] = {}
    for k, mark in enumerate(marks):
        groups.setdefault((mark.time, -1) if mark.joins else (mark.time, k), []).append(mark)
    if not groups:
        return 0.0
    x0, x1 = ax.get_xlim()
    renderer = ax.get_figure().canvas.get_renderer()
    box = ax.get_window_extent(renderer)
    pixels = renderer.points_to_pixels(1.0) / box.width  # one point in axes fraction
    rows: list[list[tuple[float, float]]] = []  # the labels' extents in each row at the top
    lanes: dict[int, list[tuple[float, float]]] = {}  # and in each timeline row's gap
    for key in sorted(groups):
        time, group = key[0], groups[key]
        text = event_label((mark.agent, mark.text) for mark in group)
        lane = _mark_row(panel, group[0]) if len({_mark_row(panel, mark) for mark in group}) == 1 else None
        x = (time - x0) / (x1 - x0)
        detection = all(mark.kind == "detection" for mark in group)
        colour = MARK_STYLE["detection"]["color"] if detection else "#444444"
        reach = (MARK_STYLE["detection"]["markersize"] if detection else MARK_STYLE[group[0].kind]["linewidth"]) / 2
        gap = (reach + _LABEL_GAP + _LABEL_PAD * _EVENT_FONT_SIZE) * pixels  # line centre to text
        size = _EVENT_FONT_SIZE
        width = _text_width(ax, text, renderer) / box.width
        others = [(t - x0) / (x1 - x0) for t, row in lines if (row is None or row == lane) and t != time]
        side = _label_side(x, width, gap, others)
        if side is None:  # numbered, the number's key in the legend
            number = 1 + sum(line.get_gid() == EVENT_KEY for other in ax.get_figure().axes for line in other.lines)
            tag = chr(0x2460 + number - 1) if number <= 10 else f"({number})"  # circled digits: DejaVu Sans
            ax.plot([], [], linestyle="none", gid=EVENT_KEY, label=f"{tag} {text} ({time:g} s)")
            text, size, side = tag, _TAG_FONT_SIZE, 0
            width = _text_width(ax, tag, renderer, size) / box.width
        start = {1: x + gap, -1: x - gap - width, 0: x - width / 2}[side]
        margin = (_LABEL_PAD * _EVENT_FONT_SIZE + _LABEL_SPACING / 2) * pixels  # labels this far apart at least
        extent = (start - margin, start + width + margin)
        kw = {"ha": {1: "left", -1: "right", 0: "center"}[side], "fontsize": size, "zorder": 6,
              "color": colour, "annotation_clip": False, "textcoords": "offset points",
              "bbox": _LABEL_BOX}
        offset = side * gap / pixels  # points from the line to the text
        if lane is not None:
            lanes.setdefault(lane, []).append(extent)
            ax.annotate(text, (time, lane - _LANE), xycoords="data",
                        xytext=(offset, 0.0), va="center", **kw)
            continue
        row = next((k for k, taken in enumerate(rows) if not any(a < extent[1] and extent[0] < b for a, b in taken)),
                   len(rows))
        rows[row:row + 1] = [[*(rows[row] if row < len(rows) else []), extent]]
        ax.annotate(text, (time, 1.0), xycoords=ax.get_xaxis_transform(),
                    xytext=(offset, -2.0 - _EVENT_ROW_HEIGHT * row), va="top", **kw)
    height_pt = box.height / renderer.points_to_pixels(1.0)
    return min(0.45, (len(rows) * _EVENT_ROW_HEIGHT + 4.0) / height_pt) if rows else 0.0


def _label_side(x: float, width: float, gap: float, lines: Sequence[float]) -> int | None:
    """Where a label of ``width`` goes for its line at ``x`` (axes fractions): 1 after the line, -1 before it,
    None when neither fits inside the axes with its own line the nearest.

    A side fits when no other of ``lines`` (those of other instants; one
    just beside ``x`` counts) lies between the line and the label, under
    it, or within ``gap`` (the label's distance from its own line) of its
    far end: the label never reads as another line's.

    Examples
    --------
    >>> [_label_side(x, 0.3, 0.01, []) for x in (0.2, 0.9, 0.5)]
    [1, -1, 1]
    >>> _label_side(0.8, 0.3, 0.01, [0.6]), _label_side(0.5, 0.3, 0.01, [0.1, 0.7]), _label_side(0.5, 0.95, 0.01, [])
    (None, -1, None)
    >>> [_label_side(x, 0.05, 0.01, [line]) for x, line in ((0.1, 0.103), (0.103, 0.1), (0.1, 0.165))]
    [-1, 1, -1]
    """
    for side, start in ((1, x + gap), (-1, x - gap - width)):
        end = start + width
        near, far = (x, end + gap) if side == 1 else (start - gap, x)
        if start >= 0.0 and end <= 1.0 and not any(near < line < far for line in lines):
            return side
    return None


def _text_width(ax: Axes, text: str, renderer, size: float = _EVENT_FONT_SIZE) -> float:
    """Width in pixels of ``text`` written in the event labels' font (of ``size`` points)."""
    probe = ax.text(0.0, 0.0, text, fontsize=size, transform=ax.transAxes)
    width = probe.get_window_extent(renderer).width
    probe.remove()
    return width


def _add_headroom(shares: Mapping[Axes, float]) -> None:
    """Raise the top of each (shared) y-axis so that the labels take ``shares`` of the height above the data."""
    for group in _y_groups(list(shares)):
        share = max(shares[ax] for ax in group)
        if share <= 0:
            continue
        ax = group[0]
        low, high = ax.get_ylim()
        if ax.get_yscale() == "log":
            ax.set_ylim(low, low * (high / low) ** (1.0 / (1.0 - share)))
        else:
            ax.set_ylim(low, low + (high - low) / (1.0 - share))


def _shade_departures(panels: Sequence[_Panel], departures: Mapping[str, float], start: float, end: float) -> None:
    """Shade each departed UAV's panels from its departure (or ``start``, if later) to ``end`` (s)."""
    for panel in panels:
        departure = departures.get(panel.agent) if panel.agent is not None else None
        if departure is None or departure >= end:
            continue
        panel.ax.axvspan(max(departure, start), end, label=LEFT_LABEL, **LEFT_STYLE)


#: Characters of the figure title (the page style's figure.titlesize) across one inch of figure width.
TITLE_CHARACTERS_PER_INCH = 12


def finish_figure(fig: Figure, axes: Sequence[Axes], title: str, caption: str = "", extra: Sequence = (), *,
                  legend_axes: Axes | None = None, columns: int = 5,
                  mark_order: Sequence[str] = MARK_ORDER) -> Figure:
    """One legend for the whole figure and a title with the provenance of its data; every figure module's end.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (:func:`new_figure`).
    axes : sequence of Axes
        The panels whose labelled artists the legend lists, each label once:
        the plotted data in an order that keeps every panel's, then the
        ``extra`` handles, then the marks of times in the fixed order ``mark_order``.
    title : str
        What the figure shows.
    caption : str
        Where the data come from ("seed 3, run 2 of 5", :func:`one_run`);
        the title reads "title (caption)", wrapped to the figure's width
        (title lines, then the caption's) when longer.
    extra : sequence of Artist
        Legend entries drawn nowhere (a status marker, a definition), by their labels.
    legend_axes : Axes, optional
        A spare panel to centre the legend in; default under the panels.
    columns : int
        Most legend columns; fewer when the legend would be wider than the
        figure (or than ``legend_axes``).
    mark_order : sequence of str
        Labels of the marks of times, listed last in this order.

    Returns
    -------
    matplotlib.figure.Figure
        ``fig``.
    """
    _fitted_panel_titles(fig, axes)
    labels, handles = _legend_entries(axes, extra, mark_order)
    if labels:
        _fitted_legend(fig, legend_axes, handles, labels, min(len(labels), columns))
    _TITLES[fig] = (title, caption)
    if current_settings().titles:
        fig.suptitle(_title_text(title, caption, title_characters(fig.get_figwidth())))
    return fig


#: The title and caption of each finished figure (:func:`finish_figure`), which :func:`save_figure` writes into
#: the files' metadata (and, for a figure without its title, beside it).
_TITLES: weakref.WeakKeyDictionary[Figure, tuple[str, str]] = weakref.WeakKeyDictionary()


def title_characters(width: float) -> int:
    """Characters of a figure title in the current style's font (figure.titlesize) across ``width`` inches.

    Examples
    --------
    >>> with style():
    ...     title_characters(7.0)
    84
    """
    size = FontProperties(size=matplotlib.rcParams["figure.titlesize"]).get_size_in_points()
    return int(TITLE_CHARACTERS_PER_INCH * width * _STYLE["figure.titlesize"] / size)


def _fitted_legend(fig: Figure, legend_axes: Axes | None, handles: list, labels: list[str], ncols: int) -> None:
    """The legend with the most columns, up to ``ncols``, that fits under the panels (or in its panel), measured.

    A figure's legend is centred under the figure; it must not reach past the panels' left or right edge (the
    y labels make the panels sit off centre), where an entry would read as belonging to no panel. A legend
    taller than :data:`LEGEND_SHARE` of the figure makes the figure taller by the rest.
    """
    renderer = fig.canvas.get_renderer()
    room = legend_axes.bbox.width if legend_axes is not None else _room_under_panels(fig)
    for columns in range(ncols, 0, -1):
        legend = (fig.legend(handles, labels, loc="outside lower center", ncols=columns) if legend_axes is None
                  else legend_axes.legend(handles, labels, loc="center", ncols=columns))
        if columns == 1 or legend.get_window_extent(renderer).width <= room:
            break
        legend.remove()
    if legend_axes is None:  # a legend taller than the figure left for it: the figure grows by the rest
        extra = legend.get_window_extent(renderer).height / fig.dpi - LEGEND_SHARE * fig.get_figheight()
        if extra > 0:
            fig.set_figheight(fig.get_figheight() + extra)


def _fitted_panel_titles(fig: Figure, axes: Sequence[Axes]) -> None:
    """Wrap each panel title wider than its panel onto as few lines as fit (up to three), measured.

    A long channel name ("Follower 1: elev_fault = 0.08 at onset (35 s)") ran past the right-hand panel's
    edge and out of the figure. Titles that clearly fit (under 0.8 of a grid cell's width) are not measured
    against the laid-out panels, which would solve the layout once more for every figure.
    """
    renderer = fig.canvas.get_renderer()
    long = [ax for ax in axes if ax.get_title() and ax.title.get_window_extent(renderer).width
            > 0.8 * fig.bbox.width / _grid_columns(ax)]
    if not long:
        return
    if fig.get_layout_engine() is not None:
        fig.get_layout_engine().execute(fig)
    for ax in long:
        text, room = ax.get_title(), ax.bbox.width
        for width in range(len(text), 9, -1):  # characters per line, fewer until every line fits
            lines = _wrap(text, width)
            ax.set_title(lines)
            if lines.count("\n") >= 2 or ax.title.get_window_extent(renderer).width <= room:
                break


def _grid_columns(ax: Axes) -> int:
    """Columns of the grid ``ax`` is a panel of (1 for a panel placed by hand)."""
    spec = ax.get_subplotspec()
    return spec.get_gridspec().ncols if spec is not None else 1


#: Share of a figure's height its legend takes before the figure grows (:func:`_fitted_legend`): the numbered
#: events' keys of a run of many events made a legend of 450 px in a figure of 540, whose layout collapsed.
LEGEND_SHARE = 0.2


def _room_under_panels(fig: Figure) -> float:
    """Width (pixels) of the widest box centred on the figure that stays within the panels' horizontal extent
    (the figure's width without panels), the figure laid out first."""
    axes = [ax for ax in fig.axes if ax.get_visible() and ax.axison]
    if not axes:
        return fig.bbox.width
    if fig.get_layout_engine() is not None:
        fig.get_layout_engine().execute(fig)
    left, right = min(ax.bbox.x0 for ax in axes), max(ax.bbox.x1 for ax in axes)
    centre = fig.bbox.width / 2
    return max(0.0, 2 * min(centre - left, right - centre))


def _legend_entries(axes: Sequence[Axes], extra: Sequence, mark_order: Sequence[str]) -> tuple[list[str], list]:
    """Labels and handles of a figure's legend: the data in merged panel order, ``extra``, the marks, then the
    key of the numbered marks (:func:`_label_marks`)."""
    handles, panels = {}, []
    for ax in axes:
        entries = dict(zip(*reversed(ax.get_legend_handles_labels())))
        handles.update({label: handle for label, handle in entries.items() if label not in handles})
        panels.append([label for label in entries if label not in mark_order and not _is_key(entries[label])])
    added = [handle.get_label() for handle in extra]
    for handle in extra:
        handles.setdefault(handle.get_label(), handle)
    keys = [label for label, handle in handles.items() if _is_key(handle)]
    order = list(dict.fromkeys([*_merged_order(panels), *(label for label in added if label not in mark_order),
                                *(label for label in mark_order if label in handles), *keys]))
    return order, [handles[label] for label in order]


def _is_key(handle) -> bool:
    """Whether a legend handle is the key of a numbered mark (containers, an errorbar's, have no gid)."""
    return getattr(handle, "get_gid", lambda: None)() == EVENT_KEY


def _title_text(title: str, caption: str, width: int) -> str:
    """The title line "title (caption)" if it fits in ``width`` characters, else the title's lines, then the caption's.

    Words are not broken, nor a TeX formula between $ signs.

    Examples
    --------
    >>> _title_text("Disturbance $d = d_D + d_w$", "seed 3, run 2 of 5", 30)
    'Disturbance $d = d_D + d_w$\\n(seed 3, run 2 of 5)'
    """
    line = f"{title} ({caption})" if caption else title
    if len(line) <= width:
        return line
    return "\n".join(_wrap(text, width) for text in (title, f"({caption})" if caption else "") if text)


def _wrap(text: str, width: int) -> str:
    """``text`` in lines of at most ``width`` characters (longer words alone), not breaking a formula in $ signs."""
    kept = "$".join(part.replace(" ", "\x00") if k % 2 else part for k, part in enumerate(text.split("$")))
    return "\n".join(textwrap.wrap(kept, width, break_long_words=False)).replace("\x00", " ")


def _merged_order(sequences: Sequence[Sequence[str]]) -> list[str]:
    """The labels of all ``sequences`` in an order that keeps each one's, whichever comes first.

    Examples
    --------
    >>> _merged_order([["f", "f_hat"], ["f", "f_eq", "f_hat"]])
    ['f', 'f_eq', 'f_hat']
    """
    before: dict[str, set[str]] = {}
    for sequence in sequences:
        for k, label in enumerate(sequence):
            before.setdefault(label, set()).update(sequence[:k])
    order: list[str] = []
    while len(order) < len(before):
        waiting = [label for label in before if label not in order]
        order.append(next((label for label in waiting if before[label] <= set(order)), waiting[0]))
    return order


def _time(ds: xr.Dataset) -> np.ndarray:
    return np.asarray(ds["time"].values, dtype=float)


# ---------------------------------------------------------------------------
# the figures
# ---------------------------------------------------------------------------
def plot_states(ds: xr.Dataset, state: str | None = None, *, title: str | None = None, run: RunSelection = 0,
                window: TimeWindow | None = None) -> Figure:
    """True states x and estimates x_hat of every UAV (paper Figs. 9-12).

    Parameters
    ----------
    ds : xarray.Dataset
        Results with variables ``x`` and ``x_hat`` over (time, agent, state).
    state : str, optional
        One state label (``"X"``, ``"Y"``, ``"omega"``, ``"psi"``): a figure
        with one panel per UAV, as in the paper. None: a grid with one row
        per state and one column per UAV.
    title : str, optional
        Figure title, e.g. "Heading angle $\\psi$ and its estimate without
        wind"; default the state's name (or "States and their estimates").
    run : int or "band"
        Batch only: run position to draw, or ``"band"`` for mean and 5-95 %.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.

    Returns
    -------
    matplotlib.figure.Figure
    """
    _require(ds, ("x", "x_hat"), "plot_states")
    states = [str(s) for s in ds["state"].values]
    if state is not None and state not in states:
        raise ScenarioError(f"state {state!r} not in the dataset; it has {states}")
    ds, caption = _select_run(ds, run, window)
    paper = paper_states(ds)
    caption = "; ".join(filter(None, (caption, PAPER_STATE_NOTE if paper else "")))
    agents = [str(a) for a in ds["agent"].values]
    shown = states if state is None else [state]
    overlay = _overlay(ds["x"].sel(agent=agent, state=name) for agent in agents for name in shown)
    with style():
        if state is not None:
            fig = _agent_figure(len(agents))
            axes = _agent_axes(fig, len(agents))
            for ax, agent in zip(axes, agents):
                _state_panel(ax, ds, agent, state, overlay, paper)
                ax.set_title(agent_title(agent))
            _decorate([_Panel(ax, agent) for ax, agent in zip(axes, agents)], ds)
            return finish_figure(fig, axes, title or state_title(state, paper), caption)
        return _states_grid(ds, states, agents, overlay, paper, title, caption)


def _states_grid(ds: xr.Dataset, states: list[str], agents: list[str], overlay, paper: bool, title: str | None,
                 caption: str) -> Figure:
    """:func:`plot_states`' grid: a row per state, a column per UAV. Page-wide, or a column wide
    (:func:`figure_settings`), its rows then sharing one y axis, labelled once at the left, and three time
    ticks a panel, so that four panels fit a row of 3.5 in."""
    column = current_settings().column
    fig = new_figure((max(7.0, 2.0 * len(agents)), 1.7 * len(states) + 0.9),
                     column=(current_settings().width, 1.25 * len(states) + 1.0))
    grid = fig.subplots(len(states), len(agents), sharex=True, sharey="row" if column else False, squeeze=False)
    if column:
        from matplotlib.ticker import MaxNLocator

        grid[0, 0].xaxis.set_major_locator(MaxNLocator(3, steps=[1, 2, 5, 10]))
    panels = []
    for (row, name), (col, agent) in itertools.product(enumerate(states), enumerate(agents)):
        ax = grid[row, col]
        _state_panel(ax, ds, agent, name, overlay, paper, generic_labels=True)
        panels.append(_Panel(ax, agent, labelled=row == 0))
        if row == 0:
            ax.set_title(agent_title(agent))
        if col > 0:
            ax.set_ylabel("")
        if row == len(states) - 1:
            ax.set_xlabel(TIME_LABEL)
    for row in range(len(states)):  # spans and marks compared within a state's row
        _decorate(panels[row * len(agents):(row + 1) * len(agents)], ds)
    return finish_figure(fig, list(grid.ravel()), title or "States and their estimates", caption)


def state_title(state: str, paper: bool = False) -> str:
    r"""Default title of a state figure: "Lateral position $X$ and its estimate", "x_dot and its estimate".

    Parameters
    ----------
    state : str
        State label (``"X"``, ``"Y"``, ``"omega"``, ``"psi"``, or a model's own).
    paper : bool
        Whether the state is one of the paper's model (eq. 29, as :func:`paper_states` tells of the results): only
        then is its meaning (:data:`STATE_INFO`) the title's; another model's state is named as written, once.

    Examples
    --------
    >>> print(state_title("psi", paper=True))
    Heading angle $\psi$ and its estimate
    >>> print(state_title("p"))
    $\text{p}$ and its estimate
    """
    symbol = f"${_state_symbol(state, paper)}$"
    if not (paper and state in STATE_INFO):
        return f"{symbol} and its estimate"
    name = STATE_INFO[state][0]
    return f"{name[0].upper()}{name[1:]} {symbol} and its estimate"


def _state_symbol(state: str, paper: bool) -> str:
    """TeX symbol of ``state``: the paper's (:data:`STATE_INFO`) for a state of its model, else the name as written."""
    return STATE_INFO[state][1] if paper and state in STATE_INFO else _literal_symbol(state)


def _recorded_model(ds: xr.Dataset):
    """The agent model recorded in ``ds`` (:func:`wingwatch.provenance.model_from_results`), or None without one."""
    from wingwatch.errors import WingwatchError
    from wingwatch.provenance import model_from_results

    try:
        return model_from_results(ds)
    except WingwatchError:
        return None


def paper_states(ds: xr.Dataset) -> bool:
    """Whether the states of ``ds`` are the paper's: its recorded model has eq. 29's matrices and state names.

    Only then do the figures give a state the paper's meaning, symbol and
    (where the results give none) unit: a model of one's own that names a
    state "omega" keeps its own meaning, and results that record no model
    are not guessed at.
    """
    from wingwatch.presets import paper_model, paper_model_differences

    model = _recorded_model(ds)
    return model is not None and not paper_model_differences(model) and \
        model.state_names == paper_model().state_names


def _paper_unit(ds: xr.Dataset, unit: str) -> str:
    """The unit an axis of results ``ds`` whose variable gives none shows: the paper's ``unit`` (mathtext) for the
    paper's model (:func:`paper_states`), else "model units"."""
    return unit if paper_states(ds) else "model units"


def _state_unit(ds: xr.Dataset, state: str, paper: bool) -> str:
    """The axis label's unit of ``state``: the results' ``state_units`` where they give one (as :func:`_units`),
    else the paper's unit of a state of its model (``paper``), else "model units"."""
    default = STATE_INFO[state][2] if paper and state in STATE_INFO else "model units"
    unit = str(ds["state_units"].sel(state=state).values) if "state_units" in ds.coords else ""
    return _units(xr.DataArray(0.0, attrs={"units": unit}), default) if unit else default


def _state_panel(ax: Axes, ds: xr.Dataset, agent: str, state: str, overlay: tuple[dict, dict], paper: bool,
                 generic_labels: bool = False) -> None:
    """True state and estimate of one agent, with the figure's ``overlay`` (:func:`_overlay`); legend labels name
    the state unless ``generic_labels``; ``paper``: the states are the paper's (:func:`paper_states`)."""
    unit = _state_unit(ds, state, paper)
    symbol = _state_symbol(state, paper)
    true_label, estimate_label = ("true state $x$", r"estimate $\hat x$") if generic_labels else (
        f"true ${symbol}$", rf"estimate ${_estimate_symbol(symbol)}$")
    reference_kw, estimate_kw = overlay
    _draw(ax, _time(ds), ds["x"].sel(agent=agent, state=state), "true", true_label, **reference_kw)
    _draw(ax, _time(ds), ds["x_hat"].sel(agent=agent, state=state), "estimate", estimate_label, **estimate_kw)
    ax.set_ylabel(f"${symbol}$ ({unit})")


#: The :data:`ROLE` of the first and second case of a comparison figure.
CASE_ROLES = ("first case", "second case")

#: The labels of a comparison of a case without wind (first) and one with wind.
WIND_CASES = ("without wind", "with wind")


#: Legend entry defining the peak ratio in the panel titles of Fig. 13 (the largest is comparison.md's "peaks").
PEAK_RATIO_DEFINITION = "peak ratio = max|d| with wind / max|d| without wind, per UAV"  # peak_ratio_definition()


def plot_disturbance_comparison(ds_without: xr.Dataset, ds_with: xr.Dataset, *, channel: str | None = None,
                                run: RunSelection = 0, window: TimeWindow | None = None,
                                labels: Sequence[str] | None = None) -> Figure:
    """Disturbance d of every UAV without and with wind (paper Fig. 13), or in any two cases.

    Each panel title gives the ratio of the peak magnitudes, max|d| with wind
    over max|d| without wind (second case over first, over the drawn
    records), to compare with the paper's "amplitude ratio ... up to 60.99";
    the legend states the definition. Fault onsets and detections are not
    marked (d does not depend on them); departed UAVs are shaded.

    Parameters
    ----------
    ds_without, ds_with : xarray.Dataset
        Results of the two cases (first, second), each with variable ``d`` (m/s).
    channel : str, optional
        Disturbance channel label; needed only when there are several.
    run : int or "band"
        Batch only: run position, or ``"band"`` for mean and 5-95 %.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    labels : (str, str), optional
        What the two cases are, for the legend, the title and the peak ratio's definition ("gains A",
        "gains B"): the same rule as :func:`plot_fault_error_comparison`'s (:func:`case_labels`). Default,
        for one dataset with wind (``wind_speed``) and one without: "without wind" and "with wind"; two
        datasets that do not differ in wind need them (ScenarioError).
    """
    purpose = "plot_disturbance_comparison"
    names = case_labels(ds_without, ds_with, labels, purpose)
    cases = _comparison_cases(ds_without, ds_with, ("d",), purpose, run, window, marks_events=False, labels=names)
    agents = [str(a) for a in cases[0][1]["agent"].values]
    with style():
        fig = _agent_figure(len(agents))
        axes = _agent_axes(fig, len(agents))
        for ax, agent in zip(axes, agents):
            peaks = []
            for (label, ds, _), role in zip(cases, CASE_ROLES):
                d, name = _channel(ds, "d", "disturbance", channel)
                _draw(ax, _time(ds), d.sel(agent=agent), role, label)
                peaks.append(np.abs(d.sel(agent=agent)).max([dim for dim in d.dims if dim not in ("run", "agent")]))
            ax.set_title(f"{agent_title(agent)}{_peak_ratio_text(*peaks)}")
            symbol = _symbol("d", name, cases[0][1].sizes.get("disturbance", 1))
            ax.set_ylabel(f"${symbol}$ ({_units(cases[0][1]['d'], _paper_unit(cases[0][1], 'm/s'))})")
        _decorate([_Panel(ax, agent) for ax, agent in zip(axes, agents)], cases[1][1], marks=[],
                  departures=_earliest_departures(cases))
        definition = Line2D([], [], linestyle="none", label=peak_ratio_definition(names))
        return finish_figure(fig, axes, _comparison_title(r"Disturbance $d = d_D + d_w$", names),
                             _cases_caption(cases), [definition])


def peak_ratio_definition(labels: Sequence[str] = WIND_CASES) -> str:
    """The legend entry defining the peak ratio of :func:`plot_disturbance_comparison`'s panel titles.

    Parameters
    ----------
    labels : (str, str)
        The two cases (first, second), as :func:`case_labels` gives them.

    Examples
    --------
    >>> peak_ratio_definition() == PEAK_RATIO_DEFINITION
    True
    >>> peak_ratio_definition(("gains A", "gains B"))
    'peak ratio = max|d| gains B / max|d| gains A, per UAV'
    """
    return f"peak ratio = max|d| {labels[1]} / max|d| {labels[0]}, per UAV"


def _comparison_title(subject: str, labels: Sequence[str]) -> str:
    """"SUBJECT without and with wind" for the wind cases in their order, else "SUBJECT: FIRST and SECOND"."""
    return f"{subject} without and with wind" if tuple(labels) == WIND_CASES else \
        f"{subject}: {labels[0]} and {labels[1]}"


def _peak_ratio_text(without: xr.DataArray, with_wind: xr.DataArray) -> str:
    """": peak ratio 19.3" of one run's peaks; for bands, the mean of the runs' own ratios (the paper's is per run)."""
    if "run" not in without.dims:
        return f": peak ratio {float(with_wind) / float(without):.1f}" if float(without) > 0 else ""
    ratios = (with_wind / without.where(without > 0)).values
    return f": mean peak ratio over runs {np.nanmean(ratios):.1f}" if np.isfinite(ratios).any() else ""


def _earliest_departures(cases) -> dict[str, float]:
    """Each UAV's earliest departure over the cases."""
    found: dict[str, float] = {}
    for _, ds, _ in cases:
        for agent, t in _departures(ds).items():
            found[agent] = min(t, found.get(agent, math.inf))
    return found


def _has_wind(ds: xr.Dataset) -> bool:
    """Whether results are of a run with wind: they have ``wind_speed`` (as :func:`run_figure_jobs` reads it)."""
    return "wind_speed" in ds.data_vars


def case_labels(ds_a: xr.Dataset, ds_b: xr.Dataset, labels: Sequence[str] | None, purpose: str) -> tuple[str, str]:
    """The legend labels of the two cases of a comparison figure: ``labels``, checked, or, without them,
    "without wind" and "with wind" in the order of the datasets when exactly one has wind (``wind_speed``).

    Raises
    ------
    ScenarioError
        No ``labels`` for two datasets that do not differ in wind (two gain sets, two seeds: a figure labelled
        "without wind" / "with wind" would be wrong), or ``labels`` not two distinct non-empty texts.
    """
    if labels is None:
        wind = (_has_wind(ds_a), _has_wind(ds_b))
        if wind[0] == wind[1]:
            both = "with" if wind[0] else "without"
            raise ScenarioError(f"{purpose}: both datasets are runs {both} wind (wind_speed in "
                                f"{'both' if wind[0] else 'neither'}), so their cases cannot be named \"without wind\" "
                                "and \"with wind\"; pass labels=(first, second) naming what they compare, e.g. "
                                "labels=(\"gains A\", \"gains B\")")
        return WIND_CASES if wind[1] else WIND_CASES[::-1]
    if isinstance(labels, str) or len(labels) != 2 or not all(isinstance(x, str) and x.strip() for x in labels) \
            or labels[0] == labels[1]:
        raise ScenarioError(f"{purpose}: labels must be two different non-empty texts (first, second), got {labels!r}")
    return str(labels[0]), str(labels[1])


def _comparison_cases(ds_a, ds_b, variables, purpose, run, window, limit_agents: bool = True,
                      marks_events: bool = True, labels: Sequence[str] = WIND_CASES):
    """[(label, dataset, caption)] of the two cases, checked, run-selected and cut to ``window``, with the
    agents shown in either case (with ``limit_agents``); ``marks_events``: whether the figure marks events."""
    cases = []
    scenarios = " and ".join(dict.fromkeys(filter(None, (_scenario_name(ds_a), _scenario_name(ds_b)))))
    for role, ds in zip(labels, (ds_a, ds_b)):
        _require(ds, variables, f"{purpose} ({role})")
        selected, caption = _select_run(ds, run, window, limit_agents=False, marks_events=marks_events,
                                        named=False)  # each caption names both cases' scenarios
        cases.append((role, selected, ", ".join(filter(None, (scenarios, caption)))))
    agents = [[str(a) for a in ds["agent"].values] for _, ds, _ in cases]
    if agents[0] != agents[1]:
        raise ScenarioError(f"{purpose}: the two datasets have different agents {agents[0]} and {agents[1]}")
    if not limit_agents:
        return cases
    shown = sorted(set(shown_agents(cases[0][1])) | set(shown_agents(cases[1][1])), key=agents[0].index)
    shown = shown_agents(cases[0][1].sel(agent=shown)) if len(shown) > MAX_AGENT_PANELS else shown
    return [(role, *_limit_agents(ds, caption, shown)) for role, ds, caption in cases]


def plot_faults(ds: xr.Dataset, title: str = "Faults and their estimates", *, channel: str | None = None,
                run: RunSelection = 0, window: TimeWindow | None = None, model=None) -> Figure:
    """Injected fault f and estimate f_hat of every UAV, onsets marked (paper Figs. 14, 15).

    Where an actuator failure makes the applied input u differ from the
    command u_cmd told to the estimator, the panel also shows, dashed, the
    equivalent fault f + F^+ B (u - u_cmd) (:func:`equivalent_fault`): the
    reference f_hat should be compared with. A panel title gives the value
    of the injected fault at its onset (small ones, such as follower 3's
    -2 exp(-0.2 t) at 20 s, are hard to see at full scale). A dense fault
    (more than :data:`DENSE_REVERSALS` reversals: the leader's 0.5 cos t
    over 400 s) is drawn as a thin line over its translucent estimate, as
    a dense reference is everywhere, and then so is every panel's fault,
    so that the legend's entry fits them all; a figure of smooth ones (a
    step, or the sinusoid of a window of seconds) keeps the thick black
    reference line, over its estimate.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``f``, ``f_hat`` over (time, agent, fault) and ``fault_onset``.
    title : str
        Figure title, e.g. "Faults and their estimates without wind".
    channel : str, optional
        Fault channel label; needed only when there are several.
    run : int or "band"
        Batch only: run position, or ``"band"`` for mean and 5-95 %.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    model : LinearModel, optional
        Agent model giving B and F for the equivalent fault; default: the
        results' ``f_equivalent``, else the model recorded with them
        (:func:`wingwatch.provenance.model_from_results`). Where B lies
        outside the range of F, or the results record neither, the caption
        names the UAVs whose u differs from u_cmd and says why they have no
        equivalent fault drawn ("no equivalent fault for F3: B is outside
        the range of F").
    """
    _require(ds, ("f", "f_hat"), "plot_faults")
    ds, caption = _select_run(ds, run, window)
    f, name = _channel(ds, "f", "fault", channel)
    f_hat, _ = _channel(ds, "f_hat", "fault", channel)
    equivalent, missing = _equivalent_reference(ds, channel, model)
    unit = _units(ds["f"], "model units")
    symbol = _symbol("f", name, ds.sizes.get("fault", 1))
    agents = [str(a) for a in ds["agent"].values]
    shifted = [agent for agent in agents if equivalent is not None
               and not np.array_equal(equivalent.sel(agent=agent).values, f.sel(agent=agent).values)]
    # a dense fault (0.5 cos t over 400 s) in any panel: every f thin, over f_hat
    reference_kw, estimate_kw = _overlay([*(f.sel(agent=agent) for agent in agents),
                                          *(equivalent.sel(agent=agent) for agent in shifted)])
    with style():
        fig = _agent_figure(len(agents))
        axes = _agent_axes(fig, len(agents))
        for ax, agent in zip(axes, agents):
            fault = f.sel(agent=agent)
            # f = 0 throughout is no fault (the panel's title says "no fault injected"), not data; f_hat = 0 is
            _draw(ax, _time(ds), fault, "reference", f"fault ${symbol}$", data=bool(np.any(fault.values)),
                  **reference_kw)
            if agent in shifted:
                _draw(ax, _time(ds), equivalent.sel(agent=agent), "reference", equivalent_label(symbol),
                      **{"linestyle": "--", "linewidth": 1.1, **reference_kw})
            _draw(ax, _time(ds), f_hat.sel(agent=agent), "noisy estimate", rf"estimate ${_estimate_symbol(symbol)}$",
                  **estimate_kw)
            ax.set_title(_fault_panel_title(ds, agent, fault, symbol, agent in shifted, name or None))
            ax.set_ylabel(f"${symbol}$ ({unit})")
        _decorate([_Panel(ax, agent) for ax, agent in zip(axes, agents)], ds, _marks(ds, agents, channel=name or None))
        noted = [agent for agent in agents if missing and _has_input_error(ds, agent)]
        if noted:  # in the figure's caption: a second line in a panel title ran into the panel beside it
            caption = "; ".join(filter(None, (caption, f"no equivalent fault for {', '.join(noted)}: {missing}")))
        return finish_figure(fig, axes, title, caption)


def equivalent_label(symbol: str = "f") -> str:
    """Legend label of the equivalent-fault reference line of :func:`plot_faults`.

    Parameters
    ----------
    symbol : str
        TeX symbol of the fault channel (``"f"``, ``"f_{2}"``).

    Examples
    --------
    >>> equivalent_label()
    '$f$ + equivalent actuator fault $F^+ B\\\\,(u - u_\\\\mathrm{cmd})$'
    """
    return rf"${symbol}$ + equivalent actuator fault $F^+ B\,(u - u_\mathrm{{cmd}})$"


def _equivalent_reference(ds: xr.Dataset, channel: str | None, model) -> tuple[xr.DataArray | None, str]:
    """The equivalent fault of the drawn channel, or None and why not (for the figure's caption).

    Without ``model`` and a recorded ``f_equivalent``, the model recorded
    with the results (:func:`_recorded_model`): results of a run that did
    not record ``f_equivalent`` still get it drawn, and those of a model
    whose B lies outside the range of F say so. The reason is one short
    clause without parentheses: the caption is drawn in them.
    """
    if model is None and "f_equivalent" not in ds.data_vars:
        model = _recorded_model(ds)
    if model is not None and not model.input_errors_are_faults():
        return None, "B is outside the range of F"
    try:
        equivalent = equivalent_fault(ds, model)
    except ScenarioError:
        if model is not None:  # a model that does not fit the results: said, not drawn as "no model"
            raise
        return None, "the results record no model"
    return _channel(ds.assign(f=equivalent), "f", "fault", channel)[0], ""


def _has_input_error(ds: xr.Dataset, agent: str) -> bool:
    return {"u", "u_cmd"} <= set(ds.data_vars) and not np.array_equal(ds["u"].sel(agent=agent).values,
                                                                       ds["u_cmd"].sel(agent=agent).values)


def _fault_panel_title(ds: xr.Dataset, agent: str, fault: xr.DataArray, symbol: str, shifted: bool,
                       channel: str | None) -> str:
    """The agent's name, and what its fault on the drawn ``channel`` is at onset (or that it has none)."""
    title = agent_title(agent)
    if "fault_onset" not in ds.variables:
        return title
    onset = min(_fault_onsets(ds, agent, channel), default=math.inf)
    if not math.isfinite(onset):
        return f"{title} (no fault injected)"
    values = fault.mean("run") if "run" in fault.dims else fault
    after = values.values[_time(ds) >= onset]
    if after.size and after[0] != 0:
        return f"{title}: ${symbol}$ = {after[0]:.3g} at onset ({onset:g} s)"
    return f"{title}: actuator failure at {onset:g} s" if shifted else f"{title}: onset {onset:g} s"


def plot_fault_error_comparison(ds_a: xr.Dataset, ds_b: xr.Dataset, agent: str = "F1", *,
                                channel: str | None = None, run: RunSelection = 0,
                                window: TimeWindow | None = None, labels: Sequence[str] | None = None) -> Figure:
    """Fault estimation error f - f_hat of one UAV in two cases: without and with wind (paper Fig. 16), or any two.

    The legend gives the root-mean-square error of each case over the
    interval it names, "RMS for 15 s ≤ t ≤ 400 s": from the agent's fault
    onset plus the metrics' settling time (:mod:`wingwatch.metrics`, its
    ``rmse``) to the last drawn record (or the UAV's departure), so that it
    is the RMS of what is drawn; over a whole run, the ``rmse`` of
    ``metrics.json``. A ``window`` that ends earlier gives that of the
    window, which says so, rather than a value of records it does not show.
    For a band, the mean of the runs' RMS. The marks of both cases are
    drawn; one found in only one case names it.

    Parameters
    ----------
    ds_a, ds_b : xarray.Dataset
        Results of the two cases, each with ``f`` and ``f_hat``; drawn in the first and second
        :data:`CASE_COLOURS` (black over grey).
    agent : str
        Agent label (default follower 1, as in the paper).
    channel : str, optional
        Fault channel label; needed only when there are several.
    run : int or "band"
        Batch only: run position, or ``"band"`` for mean and 5-95 %.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    labels : (str, str), optional
        What the two cases are, for the legend and title ("gains A", "gains B"). Default, for one
        dataset with wind (``wind_speed``) and one without: "without wind" and "with wind"
        (:func:`case_labels`); two datasets that do not differ in wind need them (ScenarioError).
    """
    purpose = "plot_fault_error_comparison"
    names = case_labels(ds_a, ds_b, labels, purpose)
    cases = _comparison_cases(ds_a, ds_b, ("f", "f_hat"), purpose, run, window, limit_agents=False, labels=names)
    agents = [str(a) for a in cases[0][1]["agent"].values]
    if agent not in agents:
        raise ScenarioError(f"agent {agent!r} not in the dataset; it has {agents}")
    with style():
        fig = new_figure((7.0, 3.2), column=(current_settings().width, 3.0))
        ax = fig.subplots()
        for (label, ds, _), role in zip(cases, CASE_ROLES):
            f, name = _channel(ds, "f", "fault", channel)
            f_hat, _ = _channel(ds, "f_hat", "fault", channel)
            error = (f - f_hat).sel(agent=agent)
            _draw(ax, _time(ds), error, role, f"{label}{_rms_legend(ds, f.sel(agent=agent), f_hat.sel(agent=agent))}")
        ax.axhline(0.0, color="#555555", linewidth=0.6, zorder=3.5)
        symbol = _symbol("f", name, cases[0][1].sizes.get("fault", 1))
        ax.set_ylabel(rf"$e_f = {symbol} - {_estimate_symbol(symbol)}$ ({_units(cases[0][1]['f'], 'model units')})")
        ax.set_title(agent_title(agent))
        ax.set_xlabel(TIME_LABEL)
        _decorate([_Panel(ax, agent)], cases[0][1], marks=_case_marks(cases, agent, name or None),
                  departures=_earliest_departures(cases))
        return finish_figure(fig, [ax], _comparison_title("Fault estimation error", names), _cases_caption(cases))


def _rms_legend(ds: xr.Dataset, f: xr.DataArray, f_hat: xr.DataArray) -> str:
    """" (RMS for 15 s ≤ t ≤ 60 s: 0.194)": wingwatch.metrics' rmse of one agent's channel over the drawn records,
    from its window's start (onset + settle) to the last drawn record before the UAV left.

    For a batch, the mean of the runs' RMS ("... up to each run's departure" when the runs' windows end
    apart). Empty when the metrics' window starts after the drawn records end, or a run is not finite.
    """
    from wingwatch.errors import SimulationError
    from wingwatch.metrics import fault_metrics_of_runs
    from wingwatch.results import window_ends
    from wingwatch.timing import ShortRunWarning

    agent = f["agent"].item()
    channel = str(f["fault"].item()) if "fault" in f.coords else None
    onset = min(_fault_onsets(ds, agent, channel), default=math.inf)
    runs = [f.transpose("run", "time").values, f_hat.transpose("run", "time").values] if "run" in f.dims else [
        f.values[None], f_hat.values[None]]
    ends = window_ends(ds.sel(agent=[agent])) if "departure_time" in ds else None
    ends = None if ends is None else np.asarray(ends, dtype=float).reshape(runs[0].shape[0], 1)
    t = _time(ds)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ShortRunWarning)  # a window after the drawn records: no legend
            metrics = fault_metrics_of_runs(t, runs[0][..., None, None], runs[1][..., None, None], [onset],
                                            ends=ends)
    except SimulationError:
        return ""
    if np.isnan(metrics["rmse"]).all():
        return ""
    start = float(metrics["window_start"].ravel()[0])
    last = {float(t[t < end][-1]) if np.any(t < end) else float(t[-1])
            for end in (np.full(runs[0].shape[0], np.inf) if ends is None else ends.ravel())}
    until = f" ≤ {max(last):g} s" if len(last) == 1 else f" ≤ {max(last):g} s or each run's departure"
    mean = "mean over runs of the " if "run" in f.dims else ""
    return f" ({mean}RMS for {start:g} s ≤ t{until}: {float(np.mean(metrics['rmse'])):.3f})"


def plot_control_inputs(ds: xr.Dataset, *, title: str = "Control inputs", channel: str | None = None,
                        run: RunSelection = 0, window: TimeWindow | None = None) -> Figure:
    """Control input u applied to every UAV, in m/s^2 (paper Figs. 17, 18).

    The commanded input ``u_cmd`` is drawn too (dashed) where it differs from
    the applied one, i.e. where an actuator failure acts. The panels share
    their y-axis, so that the UAVs' inputs compare at a glance, fitted to
    the inputs of the UAVs while in the formation: a departed UAV's, flying
    home, may be larger (comf_follower2's follower 2, +/-15 m/s^2, made the
    others' responses flat); they are clipped, and the caption says so.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``u`` (and optionally ``u_cmd``) over (time, agent, input).
    title : str
        Figure title, e.g. "Control inputs without wind".
    channel : str, optional
        Input channel label; needed only when there are several.
    run : int or "band"
        Batch only: run position, or ``"band"`` for mean and 5-95 %.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    """
    _require(ds, ("u",), "plot_control_inputs")
    ds, caption = _select_run(ds, run, window)
    u, name = _channel(ds, "u", "input", channel)
    u_cmd = _channel(ds, "u_cmd", "input", channel)[0] if "u_cmd" in ds.data_vars else None
    symbol = _symbol("u", name, ds.sizes.get("input", 1))
    agents = [str(a) for a in ds["agent"].values]
    applied_kw, _ = _overlay(u.sel(agent=agent) for agent in agents)
    with style():
        fig = _agent_figure(len(agents))
        axes = _agent_axes(fig, len(agents), share_y=True)
        drawn = {}
        for ax, agent in zip(axes, agents):
            applied = u.sel(agent=agent)
            drawn[agent] = [applied]
            _draw(ax, _time(ds), applied, "true", f"applied ${symbol}$", **applied_kw)
            if u_cmd is not None and not np.array_equal(u_cmd.sel(agent=agent).values, applied.values):
                drawn[agent].append(u_cmd.sel(agent=agent))
                _draw(ax, _time(ds), u_cmd.sel(agent=agent), "commanded", rf"commanded ${symbol}_\mathrm{{cmd}}$")
            idle = "" if np.any(applied.values) else f" (${symbol}$ = 0 throughout)"
            ax.set_title(f"{agent_title(agent)}{idle}")
            if _first_column(ax):
                ax.set_ylabel(f"${symbol}$ ({_units(ds['u'], _paper_unit(ds, 'm/s$^2$'))})")
        unit = _units(ds["u"], _paper_unit(ds, "m/s$^2$"))
        clipped = _fit_to_formation(axes[0], _time(ds), drawn, _departures(ds))
        notes = [f"{agent}: ${symbol}$ after it left, {low:.3g} to {high:.3g} {unit}, clipped"
                 for agent, (low, high) in clipped.items()]
        caption = "; ".join([caption, *notes] if caption else notes)
        _decorate([_Panel(ax, agent) for ax, agent in zip(axes, agents)], ds)
        return finish_figure(fig, axes, title, caption)


def _fit_to_formation(ax: Axes, time: np.ndarray, drawn: Mapping[str, Sequence[xr.DataArray]],
                      departures: Mapping[str, float]) -> dict[str, tuple[float, float]]:
    """Fit the (shared) y-axis of ``ax`` to the lines ``drawn`` of each UAV before its departure, where those after
    it reach beyond; return the range of each UAV's values it clips so.

    The margins are matplotlib's (``axes.ymargin``); nothing changes when no departed UAV's values lie outside.
    """
    inside, after = [], {}
    for agent, lines in drawn.items():
        stays = time < departures.get(agent, math.inf)
        values = np.concatenate([line.transpose(..., "time").values.reshape(-1, time.size) for line in lines])
        inside.append(values[:, stays].ravel())
        if not stays.all():
            after[agent] = values[:, ~stays].ravel()
    kept = np.concatenate(inside)
    kept = kept[np.isfinite(kept)]
    if not kept.size or kept.min() == kept.max():  # nothing to fit to: the axis spans every value
        return {}
    low, high = float(kept.min()), float(kept.max())
    clipped = {agent: (float(np.nanmin(values)), float(np.nanmax(values))) for agent, values in after.items()
               if np.nanmin(values, initial=math.inf) < low or np.nanmax(values, initial=-math.inf) > high}
    if clipped:
        margin = matplotlib.rcParams["axes.ymargin"] * (high - low)
        ax.set_ylim(low - margin, high + margin)
    return clipped


#: Health states of the timeline, by the ``flag_meanings`` of the health variable: light to dark
#: (nominal, degraded, faulty; apart in grayscale and for colour-vision deficiencies), and
#: hatched for a UAV that left.
HEALTH_STYLE = {
    "nominal": {"facecolor": "#C6DBEF"},
    "degraded": {"facecolor": "#E08214"},
    "faulty": {"facecolor": "#7F3B08"},
    "left": {"facecolor": "white", "edgecolor": "#777777", "hatch": "////", "linewidth": 0.0},
}


def plot_health_timeline(ds: xr.Dataset, *, title: str = "Health timeline", run: int = 0,
                         window: TimeWindow | None = None) -> Figure:
    """The health state of every UAV over time (nominal, degraded, faulty, left), with events.

    Needs the ``health`` variable written by the health monitor. Each UAV's
    row is a bar in the colour of its state (:data:`HEALTH_STYLE`), each
    evaluation's over the period it judges, from the evaluation before it to
    its own instant (the bars span the run, from 0 to its end); its fault
    onset and detection are marked on its own row. The legend lists every
    state.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``health`` over (health_time, agent).
    title : str
        Figure title, e.g. "Health timeline without wind".
    run : int
        Batch only: run position.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    """
    ds, caption, period, meanings = _health_of_one_run(ds, "plot_health_timeline", run, window)
    ds, caption = _limit_agents(ds, caption, shown_agents(ds))
    health = ds["health"]
    agents = [str(a) for a in ds["agent"].values]
    t = np.asarray(ds["health_time"].values, dtype=float)
    with style():
        fig = new_figure((7.0, 1.2 + 0.55 * len(agents)), column=(current_settings().width, 1.5 + 0.5 * len(agents)))
        ax = fig.subplots()
        for row, agent in enumerate(agents):
            for code, spans in _state_spans(t, health.sel(agent=agent).values.astype(int), period).items():
                meaning = meanings[code] if 0 <= code < len(meanings) else str(code)
                ax.broken_barh(spans, (row - _BAR_HALF, 2 * _BAR_HALF), zorder=1.0,
                               **HEALTH_STYLE.get(meaning, {"facecolor": "#999999"}))
        ax.set_yticks(range(len(agents)), [agent_title(a) for a in agents])
        ax.set_ylim(len(agents) - 0.5, -0.75)  # room above the first row for its labels
        ax.set_xlabel(TIME_LABEL)
        ax.grid(False, axis="y")
        _mark_events([_Panel(ax, None, rows={agent: row for row, agent in enumerate(agents)})],
                     _marks(ds, agents, (t[0] - period, t[-1])))
        states = [Patch(**HEALTH_STYLE.get(meaning, {"facecolor": "#999999"}), label=_health_label(meaning, health))
                  for meaning in meanings]
        return finish_figure(fig, [ax], title, caption, states)


def _health_of_one_run(ds: xr.Dataset, figure: str, run: int, window: TimeWindow | None
                       ) -> tuple[xr.Dataset, str, float, list[str]]:
    """What both health figures draw: run ``run`` of ``ds`` within ``window``, its caption, the monitor's
    evaluation period (s, from the whole record) and the meaning of each ``health`` code (``flag_meanings``)."""
    _require(ds, ("health",), figure, time_dim="health_time")
    period = _evaluation_period(np.asarray(ds["health_time"].values, dtype=float))
    ds, caption = one_run(ds, run)
    ds = _cut(ds, window)
    if window is not None:
        ds = _evaluations_within(ds, ds, window)
    meanings = str(ds["health"].attrs.get("flag_meanings", " ".join(HEALTH_STYLE))).split()
    return ds, caption, period, meanings


#: What a health state of the monitor's timeline means, for the legend: ``{fraction}`` the ``degraded_fraction``
#: attribute of the ``health`` variable (wingwatch.health.HEALTH_STATE_RULES).
#: J and J_th in math text, as the detection statistic's legend writes them (a literal "J_th" read as TeX source).
_HEALTH_LABELS = {"degraded": "degraded: $J$ > {fraction:g} $J_{{th}}$ or radio lost",
                  "faulty": "faulty: detected or collided"}


def _health_label(meaning: str, health: xr.DataArray) -> str:
    """The legend's label of the health state ``meaning``: what puts a UAV in it, where the results say (results
    written before the ``degraded_fraction`` attribute give the state's name alone)."""
    if meaning not in _HEALTH_LABELS or "degraded_fraction" not in health.attrs:
        return meaning
    return _HEALTH_LABELS[meaning].format(fraction=float(health.attrs["degraded_fraction"]))


#: Colour of each health state in the formation's overview (:func:`plot_health_overview`), an image, which cannot
#: hatch a cell: those of :data:`HEALTH_STYLE`, and for "left" the grey that shades a departed UAV's panels.
OVERVIEW_COLOURS = {**{state: look["facecolor"] for state, look in HEALTH_STYLE.items()},
                    "left": LEFT_STYLE["facecolor"]}


def plot_health_overview(ds: xr.Dataset, *, title: str = "Health of every UAV", run: int = 0,
                         window: TimeWindow | None = None) -> Figure:
    """The health state of every UAV of the formation over time, as one image: a row per UAV, by index.

    The other figures draw 12 UAVs of a large formation (:func:`shown_agents`); this one draws all of them, the
    recorded ``health`` codes as they are (a cell per evaluation, over the period it judges, (t - period, t], as
    in :func:`plot_health_timeline`), in the colours of :data:`OVERVIEW_COLOURS`, with each UAV's fault onset
    marked on its row. ``wingwatch run`` writes it for more than :data:`MAX_AGENT_PANELS` UAVs.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``health`` over (health_time, agent).
    title : str
        Figure title, e.g. "Health of every UAV with wind".
    run : int
        Batch only: run position.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    """
    ds, caption, period, meanings = _health_of_one_run(ds, "plot_health_overview", run, window)
    health = ds["health"].transpose("agent", "health_time")
    t, agents = np.asarray(ds["health_time"].values, dtype=float), [str(a) for a in ds["agent"].values]
    colours = ListedColormap([OVERVIEW_COLOURS.get(m, "#999999") for m in meanings])
    with style():
        fig = new_figure((7.0, 4.2), column=(current_settings().width, 3.4))
        ax = fig.subplots()
        ax.imshow(health.values.astype(int), cmap=colours, vmin=-0.5, vmax=len(meanings) - 0.5, aspect="auto",
                  interpolation="nearest", extent=(t[0] - period, t[-1], len(agents) - 0.5, -0.5), gid="health")
        _mark_onsets(ax, ds, t[0] - period, t[-1])
        ax.yaxis.set_major_locator(MaxNLocator(nbins=8, integer=True))
        ax.yaxis.set_major_formatter(FuncFormatter(
            lambda row, _: agents[int(row)] if 0 <= int(row) < len(agents) else ""))
        ax.set(xlabel=TIME_LABEL, ylabel=f"UAV ({len(agents)}, by index)")
        ax.grid(False)
        states = [Patch(facecolor=OVERVIEW_COLOURS.get(m, "#999999"), label=m) for m in meanings]
        onset = Line2D([], [], linestyle="none", marker="|", markersize=8, color="k", label="fault onset")
        return finish_figure(fig, [ax], title, caption, [*states, onset])


def _mark_onsets(ax: Axes, ds: xr.Dataset, start: float, end: float) -> None:
    """A tick on each UAV's row (its position in ``ds``) at its fault onset (the earliest of its channels,
    :func:`~wingwatch.results.agent_fault_onsets`) between ``start`` and ``end`` (s)."""
    onsets = np.asarray(agent_fault_onsets(ds).values if "fault_onset" in ds else [], dtype=float).reshape(-1)
    rows = np.flatnonzero((onsets >= start) & (onsets <= end))
    ax.scatter(onsets[rows], rows, marker="|", s=40, color="k", linewidths=1.2, zorder=3, gid="fault onsets")


def _evaluation_period(instants: np.ndarray) -> float:
    """The health monitor's period (s) from all its evaluation ``instants``: their spacing, or the first instant
    of a run it evaluated once (its first evaluation is at t = period)."""
    return float(np.median(np.diff(instants))) if instants.size > 1 else float(instants[0])


def _state_spans(t: np.ndarray, codes: np.ndarray, period: float) -> dict[int, list[tuple[float, float]]]:
    """(start, duration) in s of each stretch of equal state, by state.

    The monitor's evaluation at t judges the records up to t (J over the
    window ending at t), the last ``period`` s of them first: its state is
    drawn over (t - period, t], from the evaluation before it (the first from
    t - ``period``), so that the bars end with the run, not a period after.
    """
    starts = np.append(t[0] - period, t[:-1])
    change = np.flatnonzero(np.diff(codes)) + 1
    spans: dict[int, list[tuple[float, float]]] = {}
    for first, last in zip(np.append(0, change), np.append(change, codes.size) - 1):
        spans.setdefault(int(codes[first]), []).append((float(starts[first]), float(t[last] - starts[first])))
    return spans


def plot_detection_statistic(ds: xr.Dataset, *, title: str = "Detection statistic and threshold", run: int = 0,
                             window: TimeWindow | None = None) -> Figure:
    """The health monitor's detection statistic J(t) against its threshold J_th, one panel per UAV.

    J is recomputed from f_hat by :func:`detection_statistic` (the monitor
    does not record it) and drawn on a logarithmic axis, with each UAV's
    fault onset and detection marked and departed UAVs shaded.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``f_hat`` and the health monitor's ``health`` variable.
    title : str
        Figure title, e.g. "Detection statistic and threshold without wind".
    run : int
        Batch only: run position.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    """
    _require(ds, ("f_hat",), "plot_detection_statistic")
    _require(ds, ("health",), "plot_detection_statistic", time_dim="health_time")
    records, caption = one_run(ds, run)
    records = _cut(records, window)
    records, caption = _limit_agents(records, caption, shown_agents(records))
    shown = records["agent"].values
    statistic = detection_statistic(ds.sel(agent=shown), run)  # of the UAVs shown: J is each UAV's own
    ds = records
    statistic = _evaluations_within(statistic, ds, window).sel(agent=shown)
    threshold = statistic.attrs["threshold"]
    agents = [str(a) for a in ds["agent"].values]
    times = np.asarray(statistic["health_time"].values, dtype=float)
    levels = _threshold_levels(ds, times)
    highest = threshold if levels is None else max(threshold, float(np.nanmax(levels)))
    with style():
        fig = _agent_figure(len(agents))
        axes = _agent_axes(fig, len(agents), share_y=True)
        for ax, agent in zip(axes, agents):
            ax.plot(times, statistic.sel(agent=agent).values, color=ESTIMATE_COLOUR, linewidth=0.9, zorder=2.5,
                    label=_statistic_label(statistic))
            _draw_threshold(ax, threshold, levels, times, statistic.attrs["threshold_method"])
            ax.set_yscale("log")
            ax.set_title(agent_title(agent))
            if _first_column(ax):
                ax.set_ylabel(f"$J$ ({_units(ds['f_hat'], 'model units')})")
        low = _log_floor(statistic.values, threshold if levels is None else float(np.nanmin(levels)))
        axes[0].set_ylim(0.7 * low, 1.6 * max(float(statistic.max()), highest))
        bottom = axes[0].get_ylim()[0]
        for ax, agent in zip(axes, agents):
            largest = float(statistic.sel(agent=agent).max())
            if not report_data(ax, largest >= bottom):  # the points of J at or above the axis' bottom are drawn
                ax.text(0.01, 0.03, f"J below the axis throughout (max {largest:.1e})", transform=ax.transAxes,
                        fontsize=_EVENT_FONT_SIZE, color="#555555", zorder=6)
        _decorate([_Panel(ax, agent) for ax, agent in zip(axes, agents)], ds, floor=False)
        return finish_figure(fig, axes, title, caption)


def _threshold_levels(ds: xr.Dataset, times: np.ndarray) -> np.ndarray | None:
    """J_th at each drawn evaluation instant ``times`` (s) where the monitor recomputed it after a change of the
    graph or gains (``health_threshold``), else None: the threshold is the ``health`` attribute throughout."""
    if "health_threshold" not in ds:
        return None
    return ds["health_threshold"].sel(health_time=times).values.astype(float)


def _draw_threshold(ax, threshold: float, levels: np.ndarray | None, times: np.ndarray, method: str) -> None:
    """J_th on a panel: a horizontal line, or the recomputed levels as steps from the instants they hold."""
    line = {"color": "#000000", "linestyle": (0, (5, 2)), "linewidth": 1.1, "zorder": 3.0}
    if levels is None:
        ax.axhline(threshold, label=f"threshold $J_{{th}}$ = {threshold:.3g} ({method})", **line)
    else:
        ax.step(times, levels, where="post", label=f"threshold $J_{{th}}$ ({method}; {threshold:.3g} at the start, "
                f"recomputed after graph changes)", **line)


def _log_floor(values: np.ndarray, threshold: float) -> float:
    """Bottom of J's log axis: its smallest positive value, but at most three decades below J_th."""
    positive = values[values > 0]
    return max(float(positive.min()) if positive.size else threshold, 1e-3 * threshold)


def _statistic_label(statistic: xr.DataArray) -> str:
    """Legend label of J: what it is, for the threshold method in force."""
    if statistic.attrs["threshold_method"] == "peak":
        what = r"$J = |\hat f|$"
    else:
        what = rf"$J$ = RMS of $\hat f$ over the last {statistic.attrs['window']:g} s"
    return what if statistic.attrs["window_source"] == "scenario" else f"{what} (default window)"


# ---------------------------------------------------------------------------
# writing files
# ---------------------------------------------------------------------------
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

    The title and caption of :func:`finish_figure` go into both files' metadata (PDF Title and Subject, PNG
    Title and Description); for a figure drawn without its title (:func:`figure_settings`), also into
    ``name``.txt, the third path returned: the text for the figure's caption in an article.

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
        Resolution of the PNG; default that of :func:`current_settings` (:data:`PNG_DPI`).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{name}.png", out_dir / f"{name}.pdf"]
    from wingwatch.provenance import code_version  # here: the plotting modules import without the simulation stack

    creator = f"wingwatch {code_version()}"  # as every netCDF file says it (provenance.file_attrs)
    title, caption = _TITLES.get(fig, ("", ""))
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
    draw variables the results lack (not recorded), each with those variables (:func:`drawable_jobs`).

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


@dataclass(frozen=True)
class FigureJob:
    """One figure to draw and save: ``plot(*(datasets[key] for key in data), **options)`` as ``name``.

    ``plot`` is a module-level plotting function (so that a job can be sent
    to another process), ``data`` names the datasets it draws from (keys of
    the mapping given to :func:`write_figures`), ``directory`` and ``name``
    where :func:`save_figure` writes it; ``needs``, the variables it draws
    from each (:data:`FIGURE_VARIABLES` of its ``plot``, unless given).
    """

    plot: Callable[..., Figure]
    data: tuple[str, ...]
    directory: Path
    name: str
    options: Mapping = field(default_factory=dict)
    needs: tuple[str, ...] | None = None

    def missing(self, datasets: Mapping[str, xr.Dataset]) -> list[str]:
        """The variables this figure draws that its datasets (among ``datasets``) lack, each once."""
        needs = FIGURE_VARIABLES.get(self.plot, ()) if self.needs is None else self.needs
        lacking = [name for key in self.data for name in needs if name not in datasets[key].data_vars]
        return list(dict.fromkeys(lacking))


def drawable_jobs(jobs: Iterable[FigureJob], datasets: Mapping[str, xr.Dataset]
                  ) -> tuple[list[FigureJob], list[tuple[FigureJob, list[str]]]]:
    """The ``jobs`` whose variables ``datasets`` hold, and the others, each with the variables it lacks.

    For results recorded with fewer variables (``[simulation] record``,
    ``Simulation.run(variables=...)``): :func:`write_figures`, and so
    ``wingwatch run``, draws the figures it can and names the others
    (:func:`left_out_notes`).
    """
    drawable, left_out = [], []
    for job in jobs:
        lacking = job.missing(datasets)
        if lacking:
            left_out.append((job, lacking))
        else:
            drawable.append(job)
    return drawable, left_out


class FiguresLeftOutWarning(WingwatchWarning):
    """Figures a writer did not draw, as they draw variables the results lack (not recorded); it drew the others,
    and returns those left out as :attr:`FigureFiles.left_out`."""


def left_out_notes(left_out: Iterable[tuple[FigureJob, Sequence[str]]]) -> list[str]:
    """What :func:`drawable_jobs` left out, a note per figure: ``figure fig09_states_X: it draws x, x_hat``."""
    return [f"figure {job.name}: it draws {', '.join(lacking)}" for job, lacking in left_out]


def write_figures(jobs: Iterable[FigureJob], datasets: Mapping[str, xr.Dataset], workers: int = 1) -> FigureFiles:
    """Draw and save every job whose variables ``datasets`` hold (PNG and PDF), in ``workers`` processes; return
    the files in the jobs' order, as :attr:`FigureFiles.skipped` the names of the figures not written, as they
    draw no data (:func:`save_drawn`), and as :attr:`FigureFiles.left_out` those not drawn, as they draw
    variables the datasets lack (:func:`drawable_jobs`), of which a :class:`FiguresLeftOutWarning` tells.

    Drawing is most of the time of ``wingwatch run`` (matplotlib's layout,
    ticks and text, 1-5 s per figure: docs/figures.md), and figures are independent:
    with ``workers`` > 1 a pool of fresh (spawned) processes draws them, each
    receiving the datasets once, at most one process per
    ``FIGURES_PER_PROCESS`` figures (a process takes about a second to
    start). The files are the same either way. A script
    calling this with ``workers`` > 1 must guard its top level with
    ``if __name__ == "__main__":``, as for any spawned process. Where
    processes cannot be started, or one dies, the figures are drawn here
    instead (errors of the plotting itself are raised as they are).

    A dataset opened lazily from its file (:func:`wingwatch.results.open_results`)
    is sent as what to read, not as its values: each process then reads
    from the file what its figures draw (the UAVs shown, of the run drawn),
    and the results of a large formation are neither copied for the
    processes nor held by each. An in-memory dataset is sent whole, a copy
    in every process. The processes draw with the :func:`figure_settings` in force here.
    """
    jobs, left_out = drawable_jobs(jobs, datasets)
    if left_out:
        warnings.warn(f"{counted(len(left_out), 'figure')} not drawn, as the results lack variables they draw "
                      f"(not recorded: Simulation.run(variables=...), [simulation] record): "
                      f"{'; '.join(left_out_notes(left_out))}", FiguresLeftOutWarning,
                      stacklevel=caller_stacklevel())
    files = _draw_in_pool(jobs, datasets, min(workers, len(jobs) // FIGURES_PER_PROCESS))
    if files is None:
        files = [_draw_job(job, datasets) for job in jobs]
    written = FigureFiles()
    for job, paths in zip(jobs, files):
        written.add(job.name, paths)
    written.left_out = {job.name: lacking for job, lacking in left_out}
    return written


def _draw_in_pool(jobs: list[FigureJob], datasets: Mapping[str, xr.Dataset], processes: int) -> list | None:
    """Each job's files, drawn by a pool of ``processes`` spawned processes; None for fewer than two processes,
    or where they cannot be started or one dies."""
    if processes < 2:
        return None
    try:
        with ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_receive_datasets, initargs=(dict(datasets), current_settings())) as pool:
            try:
                return list(pool.map(_draw_received, jobs))
            except KeyboardInterrupt:
                _stop_pool(pool)
                raise
    except (BrokenProcessPool, OSError):
        return None


#: Seconds a figure process is given to end once told to (SIGTERM) before it is killed.
POOL_STOP_SECONDS = 2.0


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel the figures ``pool`` has not begun and end its processes now, for a Ctrl-C while they draw.

    Leaving the block of the pool would wait for every figure, and a process
    idle on its queue is joined at Python's exit for good: the command
    printed ``interrupted`` and never ended. The file a process was saving
    is left under its temporary name (:func:`~wingwatch.results.partial_file`), never its own.
    The pool's managing thread is waited for too: at Python's exit, waking
    it while it closed its pipe printed a traceback (``OSError: [Errno 9]
    Bad file descriptor``, Python 3.11).
    """
    # the executor has no public handle on its processes, nor on its thread
    processes = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(POOL_STOP_SECONDS)
        if process.is_alive():
            process.kill()
            process.join()
    if manager is not None:
        manager.join(POOL_STOP_SECONDS)


def _draw_job(job: FigureJob, datasets: Mapping[str, xr.Dataset]) -> list[Path]:
    """Draw one job and save it (:func:`save_drawn`): its files, none for a figure that draws no data."""
    return save_drawn(job.plot(*(datasets[key] for key in job.data), **job.options), job.directory, job.name)


_RECEIVED: dict[str, xr.Dataset] = {}


def _receive_datasets(datasets: dict[str, xr.Dataset], settings: FigureSettings) -> None:
    """Pool initializer: keep the datasets every job of this process draws from, and draw with the caller's
    figure ``settings`` (:func:`figure_settings`).

    A Ctrl-C is ignored here: the command's process, which a terminal
    interrupts too, ends the pool (:func:`_stop_pool`); a figure process
    interrupted besides it printed its traceback, and the pool's closing one.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _RECEIVED.update(datasets)
    _SETTINGS.append(settings)


def _draw_received(job: FigureJob) -> list[Path]:
    return _draw_job(job, _RECEIVED)


#: The variables each figure of this module draws, from each dataset it is given.
FIGURE_VARIABLES: dict[Callable[..., Figure], tuple[str, ...]] = {
    plot_states: ("x", "x_hat"),
    plot_faults: ("f", "f_hat"),
    plot_control_inputs: ("u",),
    plot_health_timeline: ("health",),
    plot_health_overview: ("health",),
    plot_detection_statistic: ("f_hat", "health"),
    plot_disturbance_comparison: ("d",),
    plot_fault_error_comparison: ("f", "f_hat"),
}


def _channel_names(ds: xr.Dataset, dim: str) -> list[tuple[str | None, str]]:
    """(channel argument, file-name suffix) per channel: no suffix when there is only one."""
    labels = [str(v) for v in ds[dim].values] if dim in ds.coords else []
    return [(None, "")] if len(labels) <= 1 else [(label, f"_{label}") for label in labels]


def write_run_figures(ds: xr.Dataset, out_dir: str | Path, stem: str = "", *, wind: bool | None = None,
                      run: RunSelection = 0, window: TimeWindow | None = None, workers: int = 1) -> FigureFiles:
    """Write every per-run figure (paper Figs. 9-12, 14 or 15, 17 or 18; health figures) as PNG and PDF.

    Parameters
    ----------
    ds : xarray.Dataset
        Results of one run, or a batch (see ``run``).
    out_dir : str or Path
        Directory, created if needed.
    stem : str
        Appended to every file name: ``stem="_wind"`` gives ``fig09_states_X_wind.png``.
    wind : bool, optional
        Whether the run has wind, which picks the paper numbers 15/18 (wind)
        or 14/17 (no wind); default: whether ``ds`` has ``wind_speed``.
    run : int or "band"
        Batch only: run position, or ``"band"`` for mean and 5-95 %.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    workers : int
        Processes drawing the figures (:func:`write_figures`).

    Returns
    -------
    FigureFiles
        The files written, PNG and PDF for each figure, and the names of
        those not written, as they draw no data (:attr:`FigureFiles.skipped`).
    """
    return write_figures(run_figure_jobs(ds, "run", out_dir, stem, wind=wind, run=run, window=window), {"run": ds},
                         workers)


def run_figure_jobs(ds: xr.Dataset, key: str, out_dir: str | Path, stem: str = "", *, wind: bool | None = None,
                    run: RunSelection = 0, window: TimeWindow | None = None, zoom: bool = False) -> list[FigureJob]:
    """The jobs of :func:`write_run_figures` for ``ds``, which :func:`write_figures` will find under ``key``.

    Every title names the case ("without wind" or "with wind"). With a
    health monitor's ``health`` variable, the health timeline and the
    detection statistic (:func:`plot_detection_statistic`) are added; with
    ``zoom``, a companion of each fault figure over :func:`onset_window`,
    named with ``_zoom`` before the stem (``fig14_faults_zoom_no_wind``).
    """
    out_dir = Path(out_dir)
    wind = "wind_speed" in ds.data_vars if wind is None else bool(wind)
    case = "with wind" if wind else "without wind"
    window_and_run = {"run": run, "window": window}
    jobs = []
    paper = paper_states(ds)
    for state in map(str, ds["state"].values):
        number = STATE_FIGURE_NUMBER.get(state) if paper else None
        prefix = f"fig{number:02d}" if number else "fig"
        jobs.append(FigureJob(plot_states, (key,), out_dir, f"{prefix}_states_{state}{stem}",
                              {"state": state, "title": f"{state_title(state, paper)} {case}", **window_and_run}))
    zoomed = onset_window(ds) if zoom else None
    for channel, suffix in _channel_names(ds, "fault"):
        name = f"fig{15 if wind else 14}_faults{suffix}"
        options = {"title": f"Faults and their estimates {case}", "channel": channel, **window_and_run}
        jobs.append(FigureJob(plot_faults, (key,), out_dir, f"{name}{stem}", options))
        if zoomed is not None:
            jobs.append(FigureJob(plot_faults, (key,), out_dir, f"{name}_zoom{stem}", {
                **options, "title": f"Faults and their estimates {case}, around the onsets", "window": zoomed}))
    for channel, suffix in _channel_names(ds, "input"):
        jobs.append(FigureJob(plot_control_inputs, (key,), out_dir,
                              f"fig{18 if wind else 17}_control_inputs{suffix}{stem}",
                              {"title": f"Control inputs {case}", "channel": channel, **window_and_run}))
    if "health" in ds.data_vars:
        position = run if isinstance(run, (int, np.integer)) and not isinstance(run, bool) else 0  # "band": run 0
        jobs.append(FigureJob(plot_health_timeline, (key,), out_dir, f"health_timeline{stem}",
                              {"title": f"Health timeline {case}", "run": position, "window": window}))
        jobs.append(FigureJob(plot_detection_statistic, (key,), out_dir, f"detection_statistic{stem}",
                              {"title": f"Detection statistic and threshold {case}", "run": position,
                               "window": window}))
        if ds.sizes["agent"] > MAX_AGENT_PANELS:  # the others draw 12 of its UAVs: one figure of all of them
            jobs.append(FigureJob(plot_health_overview, (key,), out_dir, f"health_overview{stem}",
                                  {"title": f"Health of every UAV {case}", "run": position, "window": window}))
    return jobs


#: Seconds of a zoomed fault figure before the first fault onset and after the last.
ZOOM_MARGINS = (10.0, 40.0)


def onset_window(ds: xr.Dataset) -> TimeWindow | None:
    """The interval around the fault onsets drawn by the zoomed fault figures (s); None without an onset.

    From ZOOM_MARGINS before the first onset to after the last, within the
    records: (0, 60) for the paper's onsets at 10 and 20 s.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``fault_onset`` (s, inf for none) and the record times.

    Examples
    --------
    >>> ds = xr.Dataset({"fault_onset": ("agent", [20.0, 10.0, np.inf])}, coords={"time": np.arange(0.0, 400.0)})
    >>> onset_window(ds)
    (0.0, 60.0)
    """
    onsets = ds["fault_onset"].values if "fault_onset" in ds.variables else np.array([])
    onsets = onsets[np.isfinite(onsets)]
    if not onsets.size:
        return None
    t = _time(ds)
    start, end = max(float(t[0]), float(onsets.min()) - ZOOM_MARGINS[0]), min(float(t[-1]),
                                                                               float(onsets.max()) + ZOOM_MARGINS[1])
    return (start, end) if np.count_nonzero((t >= start) & (t <= end)) >= 2 else None


def write_paper_figures(ds_without: xr.Dataset, ds_with: xr.Dataset, out_dir: str | Path, *,
                        agent: str = "F1", run: RunSelection = 0, window: TimeWindow | None = None,
                        workers: int = 1) -> FigureFiles:
    """Write the paper's Figs. 9-18 for a case without and a case with wind.

    The comparison figures are ``fig13_disturbance_comparison`` and
    ``fig16_fault_error_comparison``; the per-run figures of each case
    (:func:`write_run_figures`) get the suffix ``_no_wind`` or ``_wind``,
    and each fault figure a zoomed companion over :func:`onset_window`
    (``fig14_faults_zoom_no_wind``, ``fig15_faults_zoom_wind``).

    Parameters
    ----------
    ds_without, ds_with : xarray.Dataset
        Results without and with wind (same formation).
    out_dir : str or Path
        Directory, created if needed.
    agent : str
        UAV of the fault-error comparison (the paper shows follower 1).
    run : int or "band"
        Batch only: run position, or ``"band"`` for mean and 5-95 %.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    workers : int
        Processes drawing the figures (:func:`write_figures`).

    Returns
    -------
    FigureFiles
        The files written, PNG and PDF for each figure, and the names of
        those not written, as they draw no data (:attr:`FigureFiles.skipped`).
    """
    return write_figures(paper_figure_jobs(ds_without, ds_with, out_dir, agent=agent, run=run, window=window),
                         {"without": ds_without, "with": ds_with}, workers)


def paper_figure_jobs(ds_without: xr.Dataset, ds_with: xr.Dataset, out_dir: str | Path, *, agent: str = "F1",
                      run: RunSelection = 0, window: TimeWindow | None = None) -> list[FigureJob]:
    """The jobs of :func:`write_paper_figures`; :func:`write_figures` finds the cases as "without" and "with"."""
    out_dir = Path(out_dir)
    window_and_run = {"run": run, "window": window}
    jobs = [FigureJob(plot_disturbance_comparison, ("without", "with"), out_dir,
                      f"fig13_disturbance_comparison{suffix}",
                      {"channel": channel, "labels": WIND_CASES, **window_and_run})
            for channel, suffix in _channel_names(ds_without, "disturbance")]
    jobs += [FigureJob(plot_fault_error_comparison, ("without", "with"), out_dir,
                       f"fig16_fault_error_comparison{suffix}",
                       {"agent": agent, "channel": channel, "labels": WIND_CASES, **window_and_run})
             for channel, suffix in _channel_names(ds_without, "fault")]
    for ds, key, stem, wind in ((ds_without, "without", "_no_wind", False), (ds_with, "with", "_wind", True)):
        jobs += run_figure_jobs(ds, key, out_dir, stem, wind=wind, run=run, window=window, zoom=True)
    return jobs
