"""The paper's figures of the estimation (Shen et al. 2021, Figs. 9-18): the states and their estimates, the
disturbance without and with wind, the faults and their estimates, one UAV's fault estimation error in two
cases, and the control inputs.

Each takes the Dataset returned by :meth:`wingwatch.simulate.Simulation.run` (two, for a comparison) and returns
a :class:`matplotlib.figure.Figure`. Apart from the health monitor's figures
(:mod:`wingwatch.plots.health_figures`), which draw its verdicts rather than the estimates.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Mapping, Sequence

import matplotlib
import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from wingwatch.errors import ScenarioError
from wingwatch.plots.appearance import TIME_LABEL, current_settings, style
from wingwatch.plots.data import (MAX_AGENT_PANELS, RunSelection, TimeWindow, agent_title, axis_unit, channel_symbol,
                                  channel_variable, cut_to_window, estimate_symbol, keep_shown_agents, literal_symbol,
                                  one_run, require_figure_variables, scenario_name_of, shown_agents, time_values)
from wingwatch.plots.drawing import agent_axes, agent_figure, draw_role, in_first_column, new_figure, overlay_styles
from wingwatch.plots.events import band_events_note, case_marks, departure_times, fault_onset_times, figure_marks
from wingwatch.plots.finishing import finish_figure
from wingwatch.plots.marks import MarkedPanel, decorate_panels
from wingwatch.plots.readback import equivalent_fault, paper_states, recorded_model

__all__ = ["STATE_INFO", "PAPER_STATE_NOTE", "CASE_ROLES", "WIND_CASES", "PEAK_RATIO_DEFINITION", "plot_states",
           "state_title", "plot_disturbance_comparison", "peak_ratio_definition", "case_labels", "plot_faults",
           "equivalent_label", "plot_fault_error_comparison", "plot_control_inputs"]


#: Display name, symbol (TeX) and unit of the paper's states x = [X, Y, omega, psi] (eq. 3).
STATE_INFO = {
    "X": ("lateral position", "X", "m"),
    "Y": ("longitudinal position", "Y", "m"),
    "omega": ("heading rate", r"\omega", "rad/s"),
    "psi": ("heading angle", r"\psi", "rad"),
}

#: The state figures' caption note for the paper's model (eq. 29): what its units mean (docs/math.md, "Units"). No
#: file path: a figure is read away from the repository.
PAPER_STATE_NOTE = "eq. 29's postulated linear model: units as the paper labels them, not the flown aircraft's"


def _select_run(ds: xr.Dataset, run: RunSelection, window: TimeWindow | None = None,
                limit_agents: bool = True, marks_events: bool = True, named: bool = True) -> tuple[xr.Dataset, str]:
    """One run of a batch (by position) or the batch for ``run="band"``, cut to ``window``, its agents limited
    to those shown (:func:`shown_agents`, with ``limit_agents``); and a caption (naming the scenario, with
    ``named``: :func:`one_run`), which for a band whose runs differ in their events says so (with
    ``marks_events``: the figure marks them)."""
    ds, caption = one_run(cut_to_window(ds, window), run, band=True, named=named)
    if marks_events and "run" in ds.dims:
        caption = "; ".join(filter(None, (caption, band_events_note(ds))))
    return keep_shown_agents(ds, caption, shown_agents(ds)) if limit_agents else (ds, caption)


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
    require_figure_variables(ds, ("x", "x_hat"), "plot_states")
    states = [str(s) for s in ds["state"].values]
    if state is not None and state not in states:
        raise ScenarioError(f"state {state!r} not in the dataset; it has {states}")
    ds, caption = _select_run(ds, run, window)
    paper = paper_states(ds)
    caption = "; ".join(filter(None, (caption, PAPER_STATE_NOTE if paper else "")))
    agents = [str(a) for a in ds["agent"].values]
    shown = states if state is None else [state]
    overlay = overlay_styles(ds["x"].sel(agent=agent, state=name) for agent in agents for name in shown)
    with style():
        if state is not None:
            fig = agent_figure(len(agents))
            axes = agent_axes(fig, len(agents))
            for ax, agent in zip(axes, agents):
                _state_panel(ax, ds, agent, state, overlay, paper)
                ax.set_title(agent_title(agent))
            decorate_panels([MarkedPanel(ax, agent) for ax, agent in zip(axes, agents)], ds)
            return finish_figure(fig, axes, title or state_title(state, paper), caption)
        return _states_grid(ds, states, agents, overlay, paper, title, caption)


def _states_grid(ds: xr.Dataset, states: list[str], agents: list[str], overlay, paper: bool, title: str | None,
                 caption: str) -> Figure:
    """:func:`plot_states`' grid: a row per state, a column per UAV. Page-wide, or a column wide
    (:func:`~wingwatch.plots.figure_settings`), its rows then sharing one y axis, labelled once at the left, and
    three time ticks a panel, so that four panels fit a row of 3.5 in."""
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
        panels.append(MarkedPanel(ax, agent, labelled=row == 0))
        if row == 0:
            ax.set_title(agent_title(agent))
        if col > 0:
            ax.set_ylabel("")
        if row == len(states) - 1:
            ax.set_xlabel(TIME_LABEL)
    for row in range(len(states)):  # spans and marks compared within a state's row
        decorate_panels(panels[row * len(agents):(row + 1) * len(agents)], ds)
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
    return STATE_INFO[state][1] if paper and state in STATE_INFO else literal_symbol(state)


def _paper_unit(ds: xr.Dataset, unit: str) -> str:
    """The unit an axis of results ``ds`` whose variable gives none shows: the paper's ``unit`` (mathtext) for the
    paper's model (:func:`paper_states`), else "model units"."""
    return unit if paper_states(ds) else "model units"


def _state_unit(ds: xr.Dataset, state: str, paper: bool) -> str:
    """The axis label's unit of ``state``: the results' ``state_units`` where they give one (as :func:`axis_unit`),
    else the paper's unit of a state of its model (``paper``), else "model units"."""
    default = STATE_INFO[state][2] if paper and state in STATE_INFO else "model units"
    unit = str(ds["state_units"].sel(state=state).values) if "state_units" in ds.coords else ""
    return axis_unit(xr.DataArray(0.0, attrs={"units": unit}), default) if unit else default


def _state_panel(ax: Axes, ds: xr.Dataset, agent: str, state: str, overlay: tuple[dict, dict], paper: bool,
                 generic_labels: bool = False) -> None:
    """True state and estimate of one agent, with the figure's ``overlay`` (:func:`overlay_styles`); legend labels name
    the state unless ``generic_labels``; ``paper``: the states are the paper's (:func:`paper_states`)."""
    unit = _state_unit(ds, state, paper)
    symbol = _state_symbol(state, paper)
    true_label, estimate_label = ("true state $x$", r"estimate $\hat x$") if generic_labels else (
        f"true ${symbol}$", rf"estimate ${estimate_symbol(symbol)}$")
    reference_kw, estimate_kw = overlay
    draw_role(ax, time_values(ds), ds["x"].sel(agent=agent, state=state), "true", true_label, **reference_kw)
    draw_role(ax, time_values(ds), ds["x_hat"].sel(agent=agent, state=state), "estimate", estimate_label, **estimate_kw)
    ax.set_ylabel(f"${symbol}$ ({unit})")


#: The :data:`~wingwatch.plots.appearance.ROLE` of the first and second case of a comparison figure.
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
        fig = agent_figure(len(agents))
        axes = agent_axes(fig, len(agents))
        for ax, agent in zip(axes, agents):
            peaks = []
            for (label, ds, _), role in zip(cases, CASE_ROLES):
                d, name = channel_variable(ds, "d", "disturbance", channel)
                draw_role(ax, time_values(ds), d.sel(agent=agent), role, label)
                peaks.append(np.abs(d.sel(agent=agent)).max([dim for dim in d.dims if dim not in ("run", "agent")]))
            ax.set_title(f"{agent_title(agent)}{_peak_ratio_text(*peaks)}")
            symbol = channel_symbol("d", name, cases[0][1].sizes.get("disturbance", 1))
            ax.set_ylabel(f"${symbol}$ ({axis_unit(cases[0][1]['d'], _paper_unit(cases[0][1], 'm/s'))})")
        decorate_panels([MarkedPanel(ax, agent) for ax, agent in zip(axes, agents)], cases[1][1], marks=[],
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
        for agent, t in departure_times(ds).items():
            found[agent] = min(t, found.get(agent, math.inf))
    return found


def _has_wind(ds: xr.Dataset) -> bool:
    """Whether results are of a run with wind: they have ``wind_speed`` (as
    :func:`~wingwatch.plots.run_figure_jobs` reads it)."""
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
    scenarios = " and ".join(dict.fromkeys(filter(None, (scenario_name_of(ds_a), scenario_name_of(ds_b)))))
    for role, ds in zip(labels, (ds_a, ds_b)):
        require_figure_variables(ds, variables, f"{purpose} ({role})")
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
    return [(role, *keep_shown_agents(ds, caption, shown)) for role, ds, caption in cases]


def _cases_caption(cases: Sequence[tuple[str, xr.Dataset, str]]) -> str:
    """One caption for the cases of a comparison: the first's, and each case's band note named by its role."""
    provenance = [caption.split("; ", 1) for _, _, caption in cases]
    notes = [f"{role}: {parts[1]}" for (role, _, _), parts in zip(cases, provenance) if len(parts) > 1]
    return "; ".join([provenance[0][0], *notes])


def plot_faults(ds: xr.Dataset, title: str = "Faults and their estimates", *, channel: str | None = None,
                run: RunSelection = 0, window: TimeWindow | None = None, model=None) -> Figure:
    """Injected fault f and estimate f_hat of every UAV, onsets marked (paper Figs. 14, 15).

    Where an actuator failure makes the applied input u differ from the
    command u_cmd told to the estimator, the panel also shows, dashed, the
    equivalent fault f + F^+ B (u - u_cmd) (:func:`equivalent_fault`): the
    reference f_hat should be compared with. A panel title gives the value
    of the injected fault at its onset (small ones, such as follower 3's
    -2 exp(-0.2 t) at 20 s, are hard to see at full scale). A dense fault
    (more than :data:`~wingwatch.plots.drawing.DENSE_REVERSALS` reversals: the leader's 0.5 cos t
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
    require_figure_variables(ds, ("f", "f_hat"), "plot_faults")
    ds, caption = _select_run(ds, run, window)
    f, name = channel_variable(ds, "f", "fault", channel)
    f_hat, _ = channel_variable(ds, "f_hat", "fault", channel)
    equivalent, missing = _equivalent_reference(ds, channel, model)
    unit = axis_unit(ds["f"], "model units")
    symbol = channel_symbol("f", name, ds.sizes.get("fault", 1))
    agents = [str(a) for a in ds["agent"].values]
    shifted = [agent for agent in agents if equivalent is not None
               and not np.array_equal(equivalent.sel(agent=agent).values, f.sel(agent=agent).values)]
    # a dense fault (0.5 cos t over 400 s) in any panel: every f thin, over f_hat
    reference_kw, estimate_kw = overlay_styles([*(f.sel(agent=agent) for agent in agents),
                                                *(equivalent.sel(agent=agent) for agent in shifted)])
    with style():
        fig = agent_figure(len(agents))
        axes = agent_axes(fig, len(agents))
        for ax, agent in zip(axes, agents):
            fault = f.sel(agent=agent)
            # f = 0 throughout is no fault (the panel's title says "no fault injected"), not data; f_hat = 0 is
            draw_role(ax, time_values(ds), fault, "reference", f"fault ${symbol}$", data=bool(np.any(fault.values)),
                      **reference_kw)
            if agent in shifted:
                draw_role(ax, time_values(ds), equivalent.sel(agent=agent), "reference", equivalent_label(symbol),
                          **{"linestyle": "--", "linewidth": 1.1, **reference_kw})
            draw_role(ax, time_values(ds), f_hat.sel(agent=agent), "noisy estimate",
                      rf"estimate ${estimate_symbol(symbol)}$", **estimate_kw)
            ax.set_title(_fault_panel_title(ds, agent, fault, symbol, agent in shifted, name or None))
            ax.set_ylabel(f"${symbol}$ ({unit})")
        decorate_panels([MarkedPanel(ax, agent) for ax, agent in zip(axes, agents)], ds,
                        figure_marks(ds, agents, channel=name or None))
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
    with the results (:func:`recorded_model`): results of a run that did
    not record ``f_equivalent`` still get it drawn, and those of a model
    whose B lies outside the range of F say so. The reason is one short
    clause without parentheses: the caption is drawn in them.
    """
    if model is None and "f_equivalent" not in ds.data_vars:
        model = recorded_model(ds)
    if model is not None and not model.input_errors_are_faults():
        return None, "B is outside the range of F"
    try:
        equivalent = equivalent_fault(ds, model)
    except ScenarioError:
        if model is not None:  # a model that does not fit the results: said, not drawn as "no model"
            raise
        return None, "the results record no model"
    return channel_variable(ds.assign(f=equivalent), "f", "fault", channel)[0], ""


def _has_input_error(ds: xr.Dataset, agent: str) -> bool:
    return {"u", "u_cmd"} <= set(ds.data_vars) and not np.array_equal(ds["u"].sel(agent=agent).values,
                                                                       ds["u_cmd"].sel(agent=agent).values)


def _fault_panel_title(ds: xr.Dataset, agent: str, fault: xr.DataArray, symbol: str, shifted: bool,
                       channel: str | None) -> str:
    """The agent's name, and what its fault on the drawn ``channel`` is at onset (or that it has none)."""
    title = agent_title(agent)
    if "fault_onset" not in ds.variables:
        return title
    onset = min(fault_onset_times(ds, agent, channel), default=math.inf)
    if not math.isfinite(onset):
        return f"{title} (no fault injected)"
    values = fault.mean("run") if "run" in fault.dims else fault
    after = values.values[time_values(ds) >= onset]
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
        :data:`~wingwatch.plots.CASE_COLOURS` (black over grey).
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
            f, name = channel_variable(ds, "f", "fault", channel)
            f_hat, _ = channel_variable(ds, "f_hat", "fault", channel)
            error = (f - f_hat).sel(agent=agent)
            draw_role(ax, time_values(ds), error, role,
                      f"{label}{_rms_legend(ds, f.sel(agent=agent), f_hat.sel(agent=agent))}")
        ax.axhline(0.0, color="#555555", linewidth=0.6, zorder=3.5)
        symbol = channel_symbol("f", name, cases[0][1].sizes.get("fault", 1))
        ax.set_ylabel(rf"$e_f = {symbol} - {estimate_symbol(symbol)}$ ({axis_unit(cases[0][1]['f'], 'model units')})")
        ax.set_title(agent_title(agent))
        ax.set_xlabel(TIME_LABEL)
        decorate_panels([MarkedPanel(ax, agent)], cases[0][1], marks=case_marks(cases, agent, name or None),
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
    onset = min(fault_onset_times(ds, agent, channel), default=math.inf)
    runs = [f.transpose("run", "time").values, f_hat.transpose("run", "time").values] if "run" in f.dims else [
        f.values[None], f_hat.values[None]]
    ends = window_ends(ds.sel(agent=[agent])) if "departure_time" in ds else None
    ends = None if ends is None else np.asarray(ends, dtype=float).reshape(runs[0].shape[0], 1)
    t = time_values(ds)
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
    require_figure_variables(ds, ("u",), "plot_control_inputs")
    ds, caption = _select_run(ds, run, window)
    u, name = channel_variable(ds, "u", "input", channel)
    u_cmd = channel_variable(ds, "u_cmd", "input", channel)[0] if "u_cmd" in ds.data_vars else None
    symbol = channel_symbol("u", name, ds.sizes.get("input", 1))
    agents = [str(a) for a in ds["agent"].values]
    applied_kw, _ = overlay_styles(u.sel(agent=agent) for agent in agents)
    with style():
        fig = agent_figure(len(agents))
        axes = agent_axes(fig, len(agents), share_y=True)
        drawn = {}
        for ax, agent in zip(axes, agents):
            applied = u.sel(agent=agent)
            drawn[agent] = [applied]
            draw_role(ax, time_values(ds), applied, "true", f"applied ${symbol}$", **applied_kw)
            if u_cmd is not None and not np.array_equal(u_cmd.sel(agent=agent).values, applied.values):
                drawn[agent].append(u_cmd.sel(agent=agent))
                draw_role(ax, time_values(ds), u_cmd.sel(agent=agent), "commanded",
                          rf"commanded ${symbol}_\mathrm{{cmd}}$")
            idle = "" if np.any(applied.values) else f" (${symbol}$ = 0 throughout)"
            ax.set_title(f"{agent_title(agent)}{idle}")
            if in_first_column(ax):
                ax.set_ylabel(f"${symbol}$ ({axis_unit(ds['u'], _paper_unit(ds, 'm/s$^2$'))})")
        unit = axis_unit(ds["u"], _paper_unit(ds, "m/s$^2$"))
        clipped = _fit_to_formation(axes[0], time_values(ds), drawn, departure_times(ds))
        notes = [f"{agent}: ${symbol}$ after it left, {low:.3g} to {high:.3g} {unit}, clipped"
                 for agent, (low, high) in clipped.items()]
        caption = "; ".join([caption, *notes] if caption else notes)
        decorate_panels([MarkedPanel(ax, agent) for ax, agent in zip(axes, agents)], ds)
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
