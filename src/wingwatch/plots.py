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
PNG (200 dpi) and PDF under a name that carries the number of the matching
figure of Shen et al. (2021), Section 3:

=================================  ==========================================  ===========
file name (without extension)      content                                     paper
=================================  ==========================================  ===========
``fig09_states_X``                 X and its estimate, one panel per UAV       Fig. 9
``fig10_states_Y``                 Y and its estimate                          Fig. 10
``fig11_states_omega``             heading rate omega and its estimate         Fig. 11
``fig12_states_psi``               heading angle psi and its estimate          Fig. 12
``fig13_disturbance_comparison``   d without and with wind, per UAV            Fig. 13
``fig14_faults``                   f and f_hat per UAV, run without wind       Fig. 14
``fig15_faults``                   f and f_hat per UAV, run with wind          Fig. 15
``fig16_fault_error_comparison``   f - f_hat of follower 1, without/with wind  Fig. 16
``fig17_control_inputs``           applied input u per UAV, without wind       Fig. 17
``fig18_control_inputs``           applied input u per UAV, with wind          Fig. 18
=================================  ==========================================  ===========

The paper calls psi a "pitch angle"; in the planar model it is the heading
angle (see docs/math.md), and the figures say so. A run counts
as "with wind" when its Dataset has a ``wind_speed`` variable. Models with
several fault, input or disturbance channels get one file per channel, with
the channel name appended (``fig14_faults_f2``).

Batches
-------
A batch Dataset (leading ``run`` dimension) is drawn for one run, selected
by position with ``run=k`` (default: the first run), or, with
``run="band"``, as the mean over runs with a shaded 5-95 % percentile band.
The figure title states which (or the seed of a single run). Every
function also takes ``window=(t0, t1)`` to draw only that time interval (s):
the full 400 s runs are dense because the disturbances are held random
samples.

Events
------
Vertical lines mark, on each UAV's panels, that UAV's fault onset (variable
``fault_onset``, inf = none) and, on every panel, the formation events of
:func:`event_times`: the entries of ``ds.attrs["events"]`` (a time in s, a
``(time, label)`` pair or a mapping with keys ``time`` and ``label``) and
the rows of the simulator's event table (``event_time``, ``event_kind``,
``event_agent``, ``event_run``) whose kind is in :data:`MARKED_EVENTS`,
for the first run in the table, labelled with the agent and the kind.
"""

from __future__ import annotations

import ast
import contextlib
import itertools
import math
import multiprocessing
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import matplotlib
import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import wingwatch
from wingwatch.errors import ScenarioError

__all__ = [
    "style", "plot_states", "plot_disturbance_comparison", "plot_faults",
    "plot_fault_error_comparison", "plot_control_inputs", "write_run_figures",
    "write_paper_figures", "event_times", "save_figure", "PNG_DPI", "FigureJob", "write_figures",
    "run_figure_jobs", "paper_figure_jobs",
]

RunSelection = int | Literal["band"]
TimeWindow = tuple[float, float]

#: Resolution of the saved PNG files (dots per inch).
PNG_DPI = 200

#: Fewest figures per drawing process of :func:`write_figures` (each costs about a second to start).
FIGURES_PER_PROCESS = 3

#: Okabe & Ito (2008) palette, distinguishable with the common colour-vision deficiencies.
OKABE_ITO = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442")

#: Line properties per role. A true state is a thick black line under its estimate (a thin
#: coloured core shows where they agree); a smooth reference (the injected fault) is drawn
#: over its noisy estimate; the larger case (with wind) is drawn under the smaller one.
ROLE = {
    "true": {"color": "#000000", "linewidth": 1.7, "zorder": 2.0},
    "estimate": {"color": OKABE_ITO[1], "linewidth": 0.7, "zorder": 2.5},
    "reference": {"color": "#000000", "linewidth": 1.4, "zorder": 3.0},
    "noisy estimate": {"color": OKABE_ITO[1], "linewidth": 0.7, "zorder": 2.5},
    "without wind": {"color": OKABE_ITO[0], "linewidth": 0.8, "zorder": 3.0},
    "with wind": {"color": OKABE_ITO[1], "linewidth": 0.8, "zorder": 2.0},
    "commanded": {"color": OKABE_ITO[2], "linewidth": 0.8, "linestyle": "--", "zorder": 3.0},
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

TIME_LABEL = "time t (s)"
_AGENT_PANEL_SIZE = (7.0, 4.6)  # inches: a double-column figure with 2 x 2 panels


@contextlib.contextmanager
def style() -> Iterator[None]:
    """Temporarily apply the project's figure style (fonts, lines, colours, grid).

    Examples
    --------
    >>> import matplotlib
    >>> with style():
    ...     matplotlib.rcParams["axes.grid"]
    True
    """
    with matplotlib.rc_context(_STYLE):
        yield


# ---------------------------------------------------------------------------
# input checks and data access
# ---------------------------------------------------------------------------
def _require(ds: xr.Dataset, names: Sequence[str], purpose: str, time_dim: str = "time") -> None:
    """Raise ScenarioError unless ``ds`` is a Dataset with ``names`` over ``time_dim`` and agent."""
    if not isinstance(ds, xr.Dataset):
        raise ScenarioError(f"{purpose} needs an xarray Dataset from Simulation.run(), got {type(ds).__name__}")
    missing = [name for name in names if name not in ds.data_vars]
    if missing:
        raise ScenarioError(f"{purpose} needs variable(s) {', '.join(missing)}, missing from the dataset")
    for name in names:
        absent = [dim for dim in (time_dim, "agent") if dim not in ds[name].dims]
        if absent:
            raise ScenarioError(f"variable {name} has dims {ds[name].dims}, lacks {', '.join(absent)}")


def _select_run(ds: xr.Dataset, run: RunSelection, window: TimeWindow | None = None) -> tuple[xr.Dataset, str]:
    """One run of a batch (by position) or the batch for ``run="band"``, cut to ``window``; and a caption."""
    ds = _cut(ds, window)
    if "run" not in ds.dims:
        return ds, f"seed {ds.attrs['seed']}" if "seed" in ds.attrs else ""
    n_runs = ds.sizes["run"]
    if run == "band":
        return ds, f"mean and 5-95 % band over {n_runs} runs"
    if isinstance(run, bool) or not isinstance(run, (int, np.integer)) or not -n_runs <= run < n_runs:
        raise ScenarioError(f"run must be a position 0..{n_runs - 1} in the batch or 'band', got {run!r}")
    return ds.isel(run=int(run)), f"run {int(run) % n_runs} of {n_runs}"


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
                            f"({float(ds.time[0])}..{float(ds.time[-1])} s)")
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


def _agent_title(label: str) -> str:
    """'L' -> 'Leader', 'F3' -> 'Follower 3'; other labels unchanged."""
    if label == "L":
        return "Leader"
    if label.startswith("F") and label[1:].isdigit():
        return f"Follower {label[1:]}"
    return label


def _symbol(letter: str, channel: str, n_channels: int) -> str:
    """TeX symbol of a channel: ``f`` for a model's only fault channel, ``f_{2}`` for channel 'f2'."""
    if n_channels <= 1 or not channel:
        return letter
    return f"{letter}_{{{channel[len(letter):]}}}" if channel.startswith(letter) else rf"\mathrm{{{channel}}}"


def _units(da: xr.DataArray, default: str) -> str:
    return str(da.attrs.get("units", default))


def event_times(ds: xr.Dataset, run: int | None = None) -> list[tuple[float, str]]:
    """Formation-wide event times (s) and labels from ``attrs["events"]`` and the event table.

    The event table is the simulator's (``event_time``, ``event_kind``,
    ``event_agent``, ``event_run``); fault onsets and routine gain checks are
    left out (fault onsets are per agent and come from ``fault_onset``).
    ``run`` selects one run's events (default: the first run in the table).
    An attribute that was turned into text by a netCDF round trip (as
    :func:`wingwatch.results.write_results` does with lists) is read back.

    Examples
    --------
    >>> ds = xr.Dataset(attrs={"events": [12.5, (30.0, "link F1-F2 lost")]})
    >>> event_times(ds)
    [(12.5, ''), (30.0, 'link F1-F2 lost')]
    >>> event_times(xr.Dataset(attrs={"events": "[12.5, (30.0, 'link F1-F2 lost')]"})) == event_times(ds)
    True
    """
    raw = _attribute_events(ds.attrs.get("events", []))
    found = [_parse_event(item) for item in raw]
    if "event_time" in ds.variables and ds["event_time"].size:
        kinds = ds["event_kind"].values.astype(str)
        agents = ds["event_agent"].values.astype(str)
        runs = ds["event_run"].values if "event_run" in ds.variables else np.zeros(kinds.size, dtype=int)
        chosen = runs[0] if run is None else run
        for t, kind, agent, r in zip(ds["event_time"].values, kinds, agents, runs):
            if r == chosen and kind in MARKED_EVENTS:
                found.append((float(t), f"{agent} {kind.replace('_', ' ')}"))
    merged: dict[float, list[str]] = {}
    for t, label in found:
        if math.isfinite(t):
            labels = merged.setdefault(t, [])
            if label and label not in labels:
                labels.append(label)
    return [(t, ", ".join(labels)) for t, labels in merged.items()]


#: Event kinds drawn as vertical lines (fault onsets have their own per-agent marks;
#: isolation, reconfiguration and routine gain checks coincide with the events listed).
MARKED_EVENTS = frozenset({"link_loss", "link_restored", "departure", "collision", "detection", "redesign",
                           "gains_uncertified"})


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


# ---------------------------------------------------------------------------
# drawing primitives
# ---------------------------------------------------------------------------
def _new_figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _agent_axes(fig: Figure, n_agents: int) -> list[Axes]:
    """One panel per agent on a grid with two columns, sharing the time axis."""
    n_cols = 1 if n_agents == 1 else 2
    n_rows = math.ceil(n_agents / n_cols)
    grid = fig.subplots(n_rows, n_cols, sharex=True, squeeze=False)
    axes = list(grid.ravel())
    for ax in axes[n_agents:]:
        ax.remove()
    for ax in axes[:n_agents][-n_cols:]:
        ax.xaxis.set_tick_params(labelbottom=True)
        ax.set_xlabel(TIME_LABEL)
    return axes[:n_agents]


def _draw(ax: Axes, time: np.ndarray, da: xr.DataArray, role: str, label: str) -> None:
    """Plot ``da`` over ``time``: the line itself, or mean and 5-95 % band over ``run``."""
    kw = ROLE[role]
    if "run" in da.dims:
        values = da.transpose("run", "time").values
        low, high = np.percentile(values, [5.0, 95.0], axis=0)
        if not np.array_equal(low, high):  # no band for a signal equal in every run (the injected fault)
            ax.fill_between(time, low, high, color=kw["color"], alpha=0.22, linewidth=0, zorder=kw["zorder"] - 0.1,
                            label=f"{label}, 5-95 %")
        ax.plot(time, values.mean(axis=0), label=label, **kw)
    else:
        ax.plot(time, da.transpose("time").values, label=label, **kw)


def _mark_events(ax: Axes, ds: xr.Dataset, agent: str | None) -> None:
    """Dashed line at the agent's fault onset, dotted lines at formation events."""
    if agent is not None and "fault_onset" in ds.variables:
        onset = float(ds["fault_onset"].sel(agent=agent))
        if math.isfinite(onset):
            ax.axvline(onset, color="#555555", linestyle="--", linewidth=0.9, label="fault onset")
    for t, text in event_times(ds):
        ax.axvline(t, color="#888888", linestyle=":", linewidth=0.9, label="event")
        if text:
            ax.annotate(text, (t, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -2),
                        textcoords="offset points", fontsize=7, va="top", color="#555555")


def _finish(fig: Figure, axes: Sequence[Axes], title: str, caption: str) -> Figure:
    """One legend for the whole figure and a title with the run's provenance."""
    handles = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    if handles:
        fig.legend(list(handles.values()), list(handles.keys()), loc="outside lower center",
                   ncols=min(len(handles), 5))
    fig.suptitle(f"{title} ({caption})" if caption else title)
    return fig


def _time(ds: xr.Dataset) -> np.ndarray:
    return np.asarray(ds["time"].values, dtype=float)


# ---------------------------------------------------------------------------
# the figures
# ---------------------------------------------------------------------------
def plot_states(ds: xr.Dataset, state: str | None = None, *, run: RunSelection = 0,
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
    agents = [str(a) for a in ds["agent"].values]
    with style():
        if state is not None:
            fig = _new_figure(_AGENT_PANEL_SIZE)
            axes = _agent_axes(fig, len(agents))
            for ax, agent in zip(axes, agents):
                _state_panel(ax, ds, agent, state)
                ax.set_title(_agent_title(agent))
            name = STATE_INFO.get(state, (state,))[0]
            return _finish(fig, axes, f"{name[0].upper()}{name[1:]} ${_state_symbol(state)}$ and its estimate",
                           caption)
        fig = _new_figure((max(7.0, 2.0 * len(agents)), 1.7 * len(states) + 0.9))
        grid = fig.subplots(len(states), len(agents), sharex=True, squeeze=False)
        for (row, name), (col, agent) in itertools.product(enumerate(states), enumerate(agents)):
            ax = grid[row, col]
            _state_panel(ax, ds, agent, name, generic_labels=True)
            if row == 0:
                ax.set_title(_agent_title(agent))
            if col > 0:
                ax.set_ylabel("")
            if row == len(states) - 1:
                ax.set_xlabel(TIME_LABEL)
        return _finish(fig, list(grid.ravel()), "States and their estimates", caption)


def _state_symbol(state: str) -> str:
    return STATE_INFO[state][1] if state in STATE_INFO else rf"\mathrm{{{state}}}"


def _state_panel(ax: Axes, ds: xr.Dataset, agent: str, state: str, generic_labels: bool = False) -> None:
    """True state and estimate of one agent; legend labels name the state unless ``generic_labels``."""
    unit = STATE_INFO[state][2] if state in STATE_INFO else "model units"
    symbol = _state_symbol(state)
    true_label, estimate_label = ("true state $x$", r"estimate $\hat x$") if generic_labels else (
        f"true ${symbol}$", rf"estimate $\hat{{{symbol}}}$")
    _draw(ax, _time(ds), ds["x"].sel(agent=agent, state=state), "true", true_label)
    _draw(ax, _time(ds), ds["x_hat"].sel(agent=agent, state=state), "estimate", estimate_label)
    _mark_events(ax, ds, agent)
    ax.set_ylabel(f"${symbol}$ ({unit})")


def plot_disturbance_comparison(ds_without: xr.Dataset, ds_with: xr.Dataset, *, channel: str | None = None,
                                run: RunSelection = 0, window: TimeWindow | None = None) -> Figure:
    """Disturbance d of every UAV without and with wind (paper Fig. 13).

    Each panel title gives the ratio of the peak magnitudes, max|d| with wind
    over max|d| without wind (over the drawn records), to compare with the
    paper's "amplitude ratio ... up to 60.99".

    Parameters
    ----------
    ds_without, ds_with : xarray.Dataset
        Results of the two cases, each with variable ``d`` (m/s).
    channel : str, optional
        Disturbance channel label; needed only when there are several.
    run : int or "band"
        Batch only: run position, or ``"band"`` for mean and 5-95 %.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    """
    cases = _comparison_cases(ds_without, ds_with, ("d",), "plot_disturbance_comparison", run, window)
    agents = [str(a) for a in cases[0][1]["agent"].values]
    with style():
        fig = _new_figure(_AGENT_PANEL_SIZE)
        axes = _agent_axes(fig, len(agents))
        for ax, agent in zip(axes, agents):
            peaks = []
            for role, ds, _ in cases:
                d, name = _channel(ds, "d", "disturbance", channel)
                _draw(ax, _time(ds), d.sel(agent=agent), role, role)
                peaks.append(float(np.max(np.abs(d.sel(agent=agent).values))))
            ratio = f", peak ratio {peaks[1] / peaks[0]:.1f}" if peaks[0] > 0 else ""
            _mark_events(ax, cases[1][1], agent)
            ax.set_title(f"{_agent_title(agent)}{ratio}")
            symbol = _symbol("d", name, cases[0][1].sizes.get("disturbance", 1))
            ax.set_ylabel(f"${symbol}$ ({_units(cases[0][1]['d'], 'm/s')})")
        return _finish(fig, axes, r"Disturbance $d = d_D + d_w$ without and with wind", cases[0][2])


def _comparison_cases(ds_without, ds_with, variables, purpose, run, window):
    """[(role, dataset, caption)] of the two cases, checked, run-selected and cut to ``window``."""
    cases = []
    for role, ds in (("without wind", ds_without), ("with wind", ds_with)):
        _require(ds, variables, f"{purpose} ({role})")
        selected, caption = _select_run(ds, run, window)
        cases.append((role, selected, caption))
    agents = [[str(a) for a in ds["agent"].values] for _, ds, _ in cases]
    if agents[0] != agents[1]:
        raise ScenarioError(f"{purpose}: the two datasets have different agents {agents[0]} and {agents[1]}")
    return cases


def plot_faults(ds: xr.Dataset, title: str = "Faults and their estimates", *, channel: str | None = None,
                run: RunSelection = 0, window: TimeWindow | None = None) -> Figure:
    """Injected fault f and estimate f_hat of every UAV, onsets marked (paper Figs. 14, 15).

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``f``, ``f_hat`` over (time, agent, fault) and ``fault_onset``.
    title : str
        Figure title, e.g. "Faults and their estimates (without wind)".
    channel : str, optional
        Fault channel label; needed only when there are several.
    run : int or "band"
        Batch only: run position, or ``"band"`` for mean and 5-95 %.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    """
    _require(ds, ("f", "f_hat"), "plot_faults")
    ds, caption = _select_run(ds, run, window)
    f, name = _channel(ds, "f", "fault", channel)
    f_hat, _ = _channel(ds, "f_hat", "fault", channel)
    unit = _units(ds["f"], "model units")
    symbol = _symbol("f", name, ds.sizes.get("fault", 1))
    agents = [str(a) for a in ds["agent"].values]
    with style():
        fig = _new_figure(_AGENT_PANEL_SIZE)
        axes = _agent_axes(fig, len(agents))
        for ax, agent in zip(axes, agents):
            _draw(ax, _time(ds), f.sel(agent=agent), "reference", f"fault ${symbol}$")
            _draw(ax, _time(ds), f_hat.sel(agent=agent), "noisy estimate", rf"estimate $\hat{{{symbol}}}$")
            _mark_events(ax, ds, agent)
            title_agent = _agent_title(agent)
            if "fault_onset" in ds.variables and not math.isfinite(float(ds["fault_onset"].sel(agent=agent))):
                title_agent += " (no fault injected)"
            ax.set_title(title_agent)
            ax.set_ylabel(f"${symbol}$ ({unit})")
        return _finish(fig, axes, title, caption)


def plot_fault_error_comparison(ds_without: xr.Dataset, ds_with: xr.Dataset, agent: str = "F1", *,
                                channel: str | None = None, run: RunSelection = 0,
                                window: TimeWindow | None = None) -> Figure:
    """Fault estimation error f - f_hat of one UAV, without and with wind (paper Fig. 16).

    The legend gives the root-mean-square error over the drawn records from
    the agent's fault onset on (over all of them when it has no fault).

    Parameters
    ----------
    ds_without, ds_with : xarray.Dataset
        Results of the two cases, each with ``f`` and ``f_hat``.
    agent : str
        Agent label (default follower 1, as in the paper).
    channel : str, optional
        Fault channel label; needed only when there are several.
    run : int or "band"
        Batch only: run position, or ``"band"`` for mean and 5-95 %.
    window : (float, float), optional
        Time interval to draw (s); default the whole run.
    """
    cases = _comparison_cases(ds_without, ds_with, ("f", "f_hat"), "plot_fault_error_comparison", run, window)
    agents = [str(a) for a in cases[0][1]["agent"].values]
    if agent not in agents:
        raise ScenarioError(f"agent {agent!r} not in the dataset; it has {agents}")
    with style():
        fig = _new_figure((7.0, 3.2))
        ax = fig.subplots()
        for role, ds, _ in cases:
            f, name = _channel(ds, "f", "fault", channel)
            f_hat, _ = _channel(ds, "f_hat", "fault", channel)
            error = (f - f_hat).sel(agent=agent)
            _draw(ax, _time(ds), error, role, f"{role} (RMS after onset {_rms_after_onset(ds, error, agent):.3f})")
        _mark_events(ax, cases[0][1], agent)
        ax.axhline(0.0, color="#555555", linewidth=0.6, zorder=3.5)
        symbol = _symbol("f", name, cases[0][1].sizes.get("fault", 1))
        ax.set_ylabel(rf"$e_f = {symbol} - \hat{{{symbol}}}$ ({_units(cases[0][1]['f'], 'model units')})")
        ax.set_title(_agent_title(agent))
        ax.set_xlabel(TIME_LABEL)
        return _finish(fig, [ax], "Fault estimation error without and with wind", cases[0][2])


def _rms_after_onset(ds: xr.Dataset, error: xr.DataArray, agent: str) -> float:
    """RMS of ``error`` (of its mean over runs, for a band) for t >= the agent's fault onset."""
    values = error.mean("run") if "run" in error.dims else error
    onset = float(ds["fault_onset"].sel(agent=agent)) if "fault_onset" in ds.variables else -math.inf
    after = values.values[values["time"].values >= onset] if math.isfinite(onset) else values.values
    return float(np.sqrt(np.mean(after ** 2))) if after.size else math.nan


def plot_control_inputs(ds: xr.Dataset, *, channel: str | None = None, run: RunSelection = 0,
                        window: TimeWindow | None = None) -> Figure:
    """Control input u applied to every UAV, in m/s^2 (paper Figs. 17, 18).

    The commanded input ``u_cmd`` is drawn too (dashed) where it differs from
    the applied one, i.e. where an actuator failure acts.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with ``u`` (and optionally ``u_cmd``) over (time, agent, input).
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
    with style():
        fig = _new_figure(_AGENT_PANEL_SIZE)
        axes = _agent_axes(fig, len(agents))
        for ax, agent in zip(axes, agents):
            applied = u.sel(agent=agent)
            _draw(ax, _time(ds), applied, "true", f"applied ${symbol}$")
            if u_cmd is not None and not np.array_equal(u_cmd.sel(agent=agent).values, applied.values):
                _draw(ax, _time(ds), u_cmd.sel(agent=agent), "commanded", rf"commanded ${symbol}_\mathrm{{cmd}}$")
            _mark_events(ax, ds, agent)
            idle = "" if np.any(applied.values) else f" (${symbol}$ = 0 throughout)"
            ax.set_title(f"{_agent_title(agent)}{idle}")
            ax.set_ylabel(f"${symbol}$ ({_units(ds['u'], 'm/s$^2$')})")
        return _finish(fig, axes, "Control inputs", caption)


# ---------------------------------------------------------------------------
# writing files
# ---------------------------------------------------------------------------
def plot_health_timeline(ds: xr.Dataset, *, run: int = 0) -> Figure:
    """The health state of every UAV over time (nominal, degraded, faulty, left), with events.

    Needs the ``health`` variable written by the health monitor.
    """
    _require(ds, ("health",), "plot_health_timeline", time_dim="health_time")
    health = ds["health"]
    if "run" in health.dims:
        health = health.isel(run=run)
    meanings = str(health.attrs.get("flag_meanings", "nominal degraded faulty left")).split()
    agents = [str(a) for a in ds["agent"].values]
    fig = _new_figure((7.0, 1.0 + 0.55 * len(agents)))
    with style():
        ax = fig.subplots()
        colours = ["#009E73", "#E69F00", "#D55E00", "#7F7F7F"]
        t = np.asarray(ds["health_time"].values, dtype=float)
        for k, agent in enumerate(agents):
            codes = health.sel(agent=agent).values.astype(int)
            for code, colour in enumerate(colours):
                mask = codes == code
                if np.any(mask):
                    ax.scatter(t[mask], np.full(mask.sum(), k), marker="s", s=6, color=colour, linewidths=0,
                               label=meanings[code] if code < len(meanings) else str(code))
        ax.set_yticks(range(len(agents)), [_agent_title(a) for a in agents])
        ax.set_ylim(-0.6, len(agents) - 0.4)
        ax.invert_yaxis()
        ax.set_xlabel(TIME_LABEL)
        _mark_events(ax, ds, None)
        ax.grid(True, axis="x")
    seed = ds.attrs.get("seed")
    return _finish(fig, [ax], "Health timeline", f"seed {seed}" if seed is not None else "")


def save_figure(fig: Figure, out_dir: str | Path, name: str, dpi: float = PNG_DPI) -> list[Path]:
    """Write ``fig`` as ``name``.png (at ``dpi``) and ``name``.pdf in ``out_dir`` (created); return both paths.

    The layout is solved once, by the PNG's draw, and the PDF keeps it:
    solving a constrained layout again costs as much as half a draw. The
    figure's layout stays fixed afterwards. The PDF has no creation date, so
    the same figure gives the same file.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{name}.png", out_dir / f"{name}.pdf"]
    creator = f"wingwatch {wingwatch.__version__}"
    fig.savefig(paths[0], dpi=dpi, metadata={"Software": creator})
    fig.set_layout_engine("none")
    fig.savefig(paths[1], metadata={"Creator": creator, "CreationDate": None})
    return paths


def _save(fig: Figure, out_dir: Path, name: str) -> list[Path]:
    """:func:`save_figure`, then clear the figure to free its artists."""
    paths = save_figure(fig, out_dir, name)
    fig.clear()
    return paths


@dataclass(frozen=True)
class FigureJob:
    """One figure to draw and save: ``plot(*(datasets[key] for key in data), **options)`` as ``name``.

    ``plot`` is a module-level plotting function (so that a job can be sent
    to another process), ``data`` names the datasets it draws from (keys of
    the mapping given to :func:`write_figures`), ``directory`` and ``name``
    where :func:`save_figure` writes it.
    """

    plot: Callable[..., Figure]
    data: tuple[str, ...]
    directory: Path
    name: str
    options: Mapping = field(default_factory=dict)


def write_figures(jobs: Iterable[FigureJob], datasets: Mapping[str, xr.Dataset], workers: int = 1) -> list[Path]:
    """Draw and save every job (PNG and PDF), in ``workers`` processes; return the files in the jobs' order.

    Drawing is most of the time of ``wingwatch run`` (matplotlib's layout,
    ticks and text, about a second per figure), and figures are independent:
    with ``workers`` > 1 a pool of fresh (spawned) processes draws them, each
    receiving the datasets once, at most one process per
    ``FIGURES_PER_PROCESS`` figures (a process takes about a second to start). The files are the same either way. A script
    calling this with ``workers`` > 1 must guard its top level with
    ``if __name__ == "__main__":``, as for any spawned process. Where
    processes cannot be started, or one dies, the figures are drawn here
    instead (errors of the plotting itself are raised as they are).
    """
    jobs = list(jobs)
    processes = min(workers, len(jobs) // FIGURES_PER_PROCESS)
    if processes > 1:
        try:
            with ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("spawn"),
                                     initializer=_receive_datasets, initargs=(dict(datasets),)) as pool:
                return [path for paths in pool.map(_draw_received, jobs) for path in paths]
        except (BrokenProcessPool, OSError):
            pass
    return [path for job in jobs for path in _draw_job(job, datasets)]


def _draw_job(job: FigureJob, datasets: Mapping[str, xr.Dataset]) -> list[Path]:
    return _save(job.plot(*(datasets[key] for key in job.data), **job.options), job.directory, job.name)


_RECEIVED: dict[str, xr.Dataset] = {}


def _receive_datasets(datasets: dict[str, xr.Dataset]) -> None:
    """Pool initializer: keep the datasets every job of this process draws from."""
    _RECEIVED.update(datasets)


def _draw_received(job: FigureJob) -> list[Path]:
    return _draw_job(job, _RECEIVED)


def _channel_names(ds: xr.Dataset, dim: str) -> list[tuple[str | None, str]]:
    """(channel argument, file-name suffix) per channel: no suffix when there is only one."""
    labels = [str(v) for v in ds[dim].values] if dim in ds.coords else []
    return [(None, "")] if len(labels) <= 1 else [(label, f"_{label}") for label in labels]


def write_run_figures(ds: xr.Dataset, out_dir: str | Path, stem: str = "", *, wind: bool | None = None,
                      run: RunSelection = 0, window: TimeWindow | None = None, workers: int = 1) -> list[Path]:
    """Write every per-run figure (paper Figs. 9-12, 14 or 15, 17 or 18) as PNG and PDF.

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
    list of Path
        The files written, PNG and PDF for each figure.
    """
    return write_figures(run_figure_jobs(ds, "run", out_dir, stem, wind=wind, run=run, window=window), {"run": ds},
                         workers)


def run_figure_jobs(ds: xr.Dataset, key: str, out_dir: str | Path, stem: str = "", *, wind: bool | None = None,
                    run: RunSelection = 0, window: TimeWindow | None = None) -> list[FigureJob]:
    """The jobs of :func:`write_run_figures` for ``ds``, which :func:`write_figures` will find under ``key``."""
    _require(ds, ("x", "x_hat", "f", "f_hat", "u"), "write_run_figures")
    out_dir = Path(out_dir)
    wind = "wind_speed" in ds.data_vars if wind is None else bool(wind)
    case = "with wind" if wind else "without wind"
    window_and_run = {"run": run, "window": window}
    jobs = []
    for state in map(str, ds["state"].values):
        number = STATE_FIGURE_NUMBER.get(state)
        prefix = f"fig{number:02d}" if number else "fig"
        jobs.append(FigureJob(plot_states, (key,), out_dir, f"{prefix}_states_{state}{stem}",
                              {"state": state, **window_and_run}))
    for channel, suffix in _channel_names(ds, "fault"):
        jobs.append(FigureJob(plot_faults, (key,), out_dir, f"fig{15 if wind else 14}_faults{suffix}{stem}",
                              {"title": f"Faults and their estimates ({case})", "channel": channel, **window_and_run}))
    for channel, suffix in _channel_names(ds, "input"):
        jobs.append(FigureJob(plot_control_inputs, (key,), out_dir,
                              f"fig{18 if wind else 17}_control_inputs{suffix}{stem}",
                              {"channel": channel, **window_and_run}))
    if "health" in ds.data_vars:
        jobs.append(FigureJob(plot_health_timeline, (key,), out_dir, f"health_timeline{stem}",
                              {"run": run if isinstance(run, int) else 0}))
    return jobs


def write_paper_figures(ds_without: xr.Dataset, ds_with: xr.Dataset, out_dir: str | Path, *,
                        agent: str = "F1", run: RunSelection = 0, window: TimeWindow | None = None,
                        workers: int = 1) -> list[Path]:
    """Write the paper's Figs. 9-18 for a case without and a case with wind.

    The comparison figures are ``fig13_disturbance_comparison`` and
    ``fig16_fault_error_comparison``; the per-run figures of each case
    (:func:`write_run_figures`) get the suffix ``_no_wind`` or ``_wind``.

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
    list of Path
        The files written, PNG and PDF for each figure.
    """
    return write_figures(paper_figure_jobs(ds_without, ds_with, out_dir, agent=agent, run=run, window=window),
                         {"without": ds_without, "with": ds_with}, workers)


def paper_figure_jobs(ds_without: xr.Dataset, ds_with: xr.Dataset, out_dir: str | Path, *, agent: str = "F1",
                      run: RunSelection = 0, window: TimeWindow | None = None) -> list[FigureJob]:
    """The jobs of :func:`write_paper_figures`; :func:`write_figures` finds the cases as "without" and "with"."""
    out_dir = Path(out_dir)
    window_and_run = {"run": run, "window": window}
    jobs = [FigureJob(plot_disturbance_comparison, ("without", "with"), out_dir,
                      f"fig13_disturbance_comparison{suffix}", {"channel": channel, **window_and_run})
            for channel, suffix in _channel_names(ds_without, "disturbance")]
    jobs += [FigureJob(plot_fault_error_comparison, ("without", "with"), out_dir,
                       f"fig16_fault_error_comparison{suffix}", {"agent": agent, "channel": channel, **window_and_run})
             for channel, suffix in _channel_names(ds_without, "fault")]
    for ds, key, stem, wind in ((ds_without, "without", "_no_wind", False), (ds_with, "with", "_wind", True)):
        jobs += run_figure_jobs(ds, key, out_dir, stem, wind=wind, run=run, window=window)
    return jobs
