"""What the figures compute from the results instead of drawing it as recorded: a table of the scenario stored
with them, whether their model is the paper's, the equivalent fault f + F^+ B (u - u_cmd) and the health
monitor's detection statistic J, which the monitor does not record.

Apart from the figures, which draw these, so that the quantities are had (and tested) without drawing:
:func:`equivalent_fault` and :func:`detection_statistic` are public, and the flight figures read the scenario here.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping

import numpy as np
import xarray as xr

from wingwatch.errors import ScenarioError
from wingwatch.plots.data import TimeWindow, one_run, require_figure_variables, time_values

__all__ = ["scenario_section", "equivalent_fault", "detection_statistic", "paper_states",
           "evaluations_within", "recorded_model"]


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
    require_figure_variables(ds, ("f",), "equivalent_fault")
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
    require_figure_variables(ds, ("f_hat",), "detection_statistic")
    require_figure_variables(ds, ("health",), "detection_statistic", time_dim="health_time")
    ds = one_run(ds, run)[0]
    health, t = ds["health"], time_values(ds)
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


def evaluations_within(health, records: xr.Dataset, window: TimeWindow | None):
    """``health`` (over ``health_time``) at the monitor's evaluations within the time span of ``records``, the
    results cut to ``window``; a clear error when there is none."""
    inside = health.sel(health_time=slice(*time_values(records)[[0, -1]]))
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


def recorded_model(ds: xr.Dataset):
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

    model = recorded_model(ds)
    return model is not None and not paper_model_differences(model) and \
        model.state_names == paper_model().state_names
