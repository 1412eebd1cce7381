"""What a figure draws of the results: its input checked, one run of a batch (or the batch, for a band), the time
window, the UAVs shown, a variable's channel, and the names, symbols and units on its axes.

These read the Dataset and draw nothing. Every figure module (and :mod:`wingwatch.flight.plots`) selects its data
here, so that a bad run, window or channel gets the same error in every figure.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Literal

import numpy as np
import xarray as xr

from wingwatch.errors import ScenarioError, require_variables, seconds
from wingwatch.results import recorded_agents_view

__all__ = ["RunSelection", "TimeWindow", "MAX_AGENT_PANELS", "one_run", "selected_run", "shown_agents",
           "shown_note", "agent_title",
           "channel_variable", "cut_to_window", "estimate_symbol", "keep_shown_agents", "literal_symbol",
           "require_figure_variables", "scenario_name_of", "channel_symbol", "time_values", "axis_unit"]


RunSelection = int | Literal["band"]
TimeWindow = tuple[float, float]

#: Most agents a figure draws as panels or timeline rows (:func:`shown_agents` picks them beyond).
MAX_AGENT_PANELS = 12


def require_figure_variables(ds: xr.Dataset, names: Sequence[str], purpose: str, time_dim: str = "time") -> None:
    """Raise ScenarioError unless ``ds`` is a Dataset with ``names`` over ``time_dim`` and agent; one that lacks
    some of ``names`` (not recorded), MissingVariableError (a ScenarioError too)."""
    if not isinstance(ds, xr.Dataset):
        raise ScenarioError(f"{purpose} needs an xarray Dataset from Simulation.run(), got {type(ds).__name__}")
    require_variables(ds.data_vars, names, purpose)
    for name in names:
        absent = [dim for dim in (time_dim, "agent") if dim not in ds[name].dims]
        if absent:
            raise ScenarioError(f"variable {name} has dims {ds[name].dims}, lacks {', '.join(absent)}")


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
    source = ", ".join(filter(None, (scenario_name_of(ds) if named else "",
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


def selected_run(ds: xr.Dataset) -> int | None:
    """The run number (as in the event table's ``event_run``) of one run selected from a batch; else None.

    ``ds.isel(run=k)`` keeps the whole event table and the run's number as a
    scalar ``run`` coordinate: the figures of that run read their events by it.
    """
    return int(ds["run"]) if "run" in ds.coords and ds["run"].ndim == 0 else None


def scenario_name_of(ds: xr.Dataset) -> str:
    """The name of the scenario whose results ``ds`` are ("" for results of no scenario file).

    Examples
    --------
    >>> scenario_name_of(xr.Dataset(attrs={"scenario_name": "collision"})), scenario_name_of(xr.Dataset())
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


def keep_shown_agents(ds: xr.Dataset, caption: str, shown: Sequence[str]) -> tuple[xr.Dataset, str]:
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


def cut_to_window(ds: xr.Dataset, window: TimeWindow | None) -> xr.Dataset:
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


def channel_variable(ds: xr.Dataset, name: str, dim: str, channel: str | None) -> tuple[xr.DataArray, str]:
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


def channel_symbol(letter: str, channel: str, n_channels: int) -> str:
    """TeX symbol of a channel: ``f`` for a model's only fault channel 'f1', ``f_{2}`` for channel 'f2', the name
    as written for a channel the model names (``LinearModel.fault_names``: 'flap' is no f_{lap},
    :func:`literal_symbol`)."""
    number = channel[len(letter):] if channel.startswith(letter) else ""
    if not channel or (n_channels <= 1 and number == "1"):
        return letter
    return f"{letter}_{{{number}}}" if number.isdigit() else literal_symbol(channel)


def estimate_symbol(symbol: str) -> str:
    r"""Mathtext of the estimate of the quantity of TeX ``symbol`` (:func:`channel_symbol`): the hat on its letter,
    ``\hat{f}_{2}`` as the paper writes it, and a wide hat over a channel's name, which ``\hat`` puts on its
    last letter alone.

    >>> estimate_symbol("f"), estimate_symbol("x_{3}"), estimate_symbol(r"\omega"), estimate_symbol(r"\text{flap}")
    ('\\hat{f}', '\\hat{x}_{3}', '\\hat{\\omega}', '\\widehat{\\text{flap}}')
    """
    letter, _, subscript = symbol.partition("_")
    one_letter = re.fullmatch(r"[A-Za-z]|\\[A-Za-z]+", letter)  # f, or a Greek letter's command; \text{...} is not
    if one_letter and (not subscript or re.fullmatch(r"\{\d+\}", subscript)):
        return rf"\hat{{{letter}}}" + (f"_{subscript}" if subscript else "")
    return rf"\widehat{{{symbol}}}"


def literal_symbol(name: str) -> str:
    r"""Mathtext that draws a user's channel ``name`` as written, for the places a TeX symbol goes.

    A model's own names are no TeX: 'x_dot' is no x with subscript d, and
    'f_$1' would end the math at its '$'. The name goes into ``\text{}``
    (upright, every character literal) with the four characters that
    mathtext still reads there escaped: backslash, braces and dollar.

    Examples
    --------
    >>> print(literal_symbol("x_dot"), literal_symbol("f_$1"))
    \text{x_dot} \text{f_\$1}
    """
    return r"\text{" + re.sub(r"([\\{}$])", r"\\\1", name) + "}"


def axis_unit(da: xr.DataArray, default: str) -> str:
    """The axis label's unit of ``da``: its ``units`` attribute (powers as mathtext, m/s^2 as m/s$^2$), or
    ``default`` (mathtext already) without one."""
    if "units" not in da.attrs:
        return default
    return re.sub(r"\^([-+]?\w+)", lambda power: f"$^{{{power[1]}}}$" if len(power[1]) > 1 else f"$^{power[1]}$",
                  str(da.attrs["units"]))


def time_values(ds: xr.Dataset) -> np.ndarray:
    """The record times of ``ds`` (s) as floats: the x values of every line drawn over time."""
    return np.asarray(ds["time"].values, dtype=float)
