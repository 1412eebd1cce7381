"""Fault-estimation metrics of a results Dataset.

Definitions (e_f = f - f_hat, per agent and fault channel; the *window* is
t >= onset + settle, or t >= settle for an agent without a fault):

- ``rmse``: sqrt(mean(e_f^2)) over the window;
- ``max_abs_error``, ``mean_abs_error``: max and mean of |e_f| over the window;
- ``mean_error``: the signed mean of e_f over the window (the estimator's bias);
- ``fault_scale``: max |f| over the window, the normalisation of relative errors;
- ``relative_mean_abs_error_pct`` = 100 mean|e_f| / fault_scale;
- ``relative_mean_error_pct`` = 100 |mean e_f| / fault_scale: the relative
  *average* error. This is the definition used for the paper's "maximum
  average fault estimation error" of follower 1 (0.26 % / 0.51 %): averaging
  the signed error cancels the zero-mean random part of the disturbance, and
  it is the only one of these definitions that can be as small as the
  paper's numbers with the paper's disturbance levels (see docs/metrics.md);
- ``convergence_time``: time after onset until |e_f| stays below
  ``tolerance`` (absolute, default 5 % of fault_scale) for the rest of the
  run; NaN if it never does.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from wingwatch.errors import SimulationError

__all__ = ["fault_estimation_metrics", "fault_metrics_of_arrays", "fault_metrics_of_runs", "disturbance_ratio",
           "disturbance_ratio_of_arrays", "disturbance_ratio_of_runs", "REQUIRED_VARIABLES", "FAULT_METRIC_NAMES"]

REQUIRED_VARIABLES = ("f", "f_hat", "fault_onset")


def _require(ds: xr.Dataset, names) -> None:
    missing = [name for name in names if name not in ds]
    if missing:
        raise SimulationError(f"results lack variable(s) {', '.join(missing)}")


def _finite(name: str, values: np.ndarray) -> None:
    if not np.isfinite(values).all():
        raise SimulationError(f"results variable {name} contains NaN or infinite values")


def convergence_time(t: np.ndarray, error: np.ndarray, start: float, tolerance: float) -> float:
    """Time after ``start`` from which |error| stays below ``tolerance``; NaN if never."""
    return float(_convergence_times(t, np.asarray(error)[None], start, np.array([tolerance]))[0])


def fault_estimation_metrics(ds: xr.Dataset, settle: float = 5.0, tolerance_fraction: float = 0.05) -> dict:
    """Per-agent, per-fault-channel metrics of a single-run Dataset (see module docstring).

    Parameters
    ----------
    ds : xarray.Dataset
        Results of :meth:`Simulation.run` for one run.
    settle : float
        Seconds after a fault's onset excluded from the window (transient).
    tolerance_fraction : float
        Convergence band as a fraction of the fault scale (0.05 = 5 %).

    Returns
    -------
    dict
        ``{agent_label: {fault_label: {metric: value}}}`` with plain floats.
    """
    _require(ds, REQUIRED_VARIABLES)
    if "run" in ds.dims:
        raise SimulationError("fault_estimation_metrics takes one run; select one with ds.isel(run=k)")
    return fault_metrics_of_arrays(ds["time"].values, ds["f"].values, ds["f_hat"].values, ds["fault_onset"].values,
                                   ds["agent"].values.tolist(), ds["fault"].values.tolist(), settle,
                                   tolerance_fraction)


#: The per-agent, per-fault metrics (module docstring), in the order of :func:`fault_metrics_of_runs`.
FAULT_METRIC_NAMES = ("window_start", "rmse", "max_abs_error", "mean_abs_error", "mean_error", "fault_scale",
                      "relative_mean_abs_error_pct", "relative_mean_error_pct", "convergence_tolerance",
                      "convergence_time")


def fault_metrics_of_arrays(t: np.ndarray, f: np.ndarray, f_hat: np.ndarray, onsets: np.ndarray, agents: list,
                            faults: list, settle: float = 5.0, tolerance_fraction: float = 0.05) -> dict:
    """:func:`fault_estimation_metrics` of plain arrays of one run.

    ``t`` (T,) record times (s); ``f`` and ``f_hat`` (T, N, q) injected and
    estimated faults; ``onsets`` (N,) earliest fault onset per agent (s, inf:
    none); ``agents`` and ``faults`` the N and q labels.
    """
    values = fault_metrics_of_runs(t, f[None], f_hat[None], onsets, settle, tolerance_fraction)
    return {agent: {fault: {name: float(values[name][0, a, c]) for name in FAULT_METRIC_NAMES}
                    for c, fault in enumerate(faults)} for a, agent in enumerate(agents)}


def fault_metrics_of_runs(t: np.ndarray, f: np.ndarray, f_hat: np.ndarray, onsets: np.ndarray, settle: float = 5.0,
                          tolerance_fraction: float = 0.05) -> dict[str, np.ndarray]:
    """The metrics of R runs at once: ``f``, ``f_hat`` (R, T, N, q) -> {metric: (R, N, q)}.

    ``t`` (T,) record times (s) and ``onsets`` (N,) are shared by the runs.
    Every reduction runs over one run's samples laid out contiguously, so a
    run's metrics do not depend on the other runs of the call.
    """
    _finite("f", f)
    _finite("f_hat", f_hat)
    R, _, N, q = f.shape
    out = {name: np.empty((R, N, q)) for name in FAULT_METRIC_NAMES}
    for a in range(N):
        onset = float(onsets[a])
        origin = onset if math.isfinite(onset) else 0.0
        start = origin + settle
        window = t >= start
        if not np.any(window):
            raise SimulationError(f"settling window starts at {start} s, after the end of the run")
        # (R, q, T) with time contiguous: the means are then one pairwise sum per run and channel, as for
        # a single run's 1-D array, whatever R
        fa = np.ascontiguousarray(np.moveaxis(f[:, :, a, :], 1, -1))
        err = fa - np.ascontiguousarray(np.moveaxis(f_hat[:, :, a, :], 1, -1))
        e = np.ascontiguousarray(err[..., window])
        scale = np.max(np.abs(fa[..., window]), axis=-1)
        tolerance = np.where(scale > 0, tolerance_fraction * scale, tolerance_fraction)
        mean_abs, mean = np.mean(np.abs(e), axis=-1), np.mean(e, axis=-1)
        positive = np.where(scale > 0, scale, np.nan)
        for name, value in (("window_start", start), ("rmse", np.sqrt(np.mean(e ** 2, axis=-1))),
                            ("max_abs_error", np.max(np.abs(e), axis=-1)), ("mean_abs_error", mean_abs),
                            ("mean_error", mean), ("fault_scale", scale),
                            ("relative_mean_abs_error_pct", 100.0 * mean_abs / positive),
                            ("relative_mean_error_pct", 100.0 * np.abs(mean) / positive),
                            ("convergence_tolerance", tolerance),
                            ("convergence_time", _convergence_times(t, err, origin, tolerance))):
            out[name][:, a] = value
    return out


def _convergence_times(t: np.ndarray, error: np.ndarray, start: float, tolerance: np.ndarray) -> np.ndarray:
    """:func:`convergence_time` of every row of ``error`` (..., T) with its own ``tolerance`` (...)."""
    outside = (t >= start) & (np.abs(error) >= tolerance[..., None])
    last = t.size - 1 - np.argmax(outside[..., ::-1], axis=-1)
    after = t[np.minimum(last + 1, t.size - 1)] - start
    return np.where(~outside.any(axis=-1), 0.0, np.where(last + 1 >= t.size, np.nan, after))


def disturbance_ratio(without_wind: xr.Dataset, with_wind: xr.Dataset, floor_fraction: float = 0.05) -> dict:
    """How much larger the disturbance is with wind than without (paper Fig. 13: "up to 60.99").

    Returns three readings of "amplitude ratio":

    - ``peak_ratio``: max|d_with| / max|d_without| over the run and agents;
    - ``pointwise_max_ratio``: max over time and agents of |d_with| / |d_without|,
      counting only instants where |d_without| exceeds ``floor_fraction`` of
      its peak (otherwise the ratio is unbounded near zero crossings);
    - ``envelope_ratio_max``: max over 1 s windows of the ratio of the windows'
      peak |d| with and without wind.
    """
    _require(without_wind, ("d",))
    _require(with_wind, ("d",))
    return disturbance_ratio_of_arrays(without_wind["time"].values, without_wind["d"].values, with_wind["d"].values,
                                       floor_fraction)


def disturbance_ratio_of_arrays(t: np.ndarray, d_without: np.ndarray, d_with: np.ndarray,
                                floor_fraction: float = 0.05) -> dict:
    """:func:`disturbance_ratio` of plain arrays: record times ``t`` (T,) s and the two d, (T, ...) each."""
    if np.shape(d_without) != np.shape(d_with):
        raise SimulationError(f"the two runs have different shapes {np.shape(d_without)} and {np.shape(d_with)}")
    ratios = disturbance_ratio_of_runs(t, np.asarray(d_without)[None], np.asarray(d_with)[None], floor_fraction)
    return {name: float(value[0]) for name, value in ratios.items()} | {"floor_fraction": floor_fraction}


def disturbance_ratio_of_runs(t: np.ndarray, d_without: np.ndarray, d_with: np.ndarray,
                              floor_fraction: float = 0.05) -> dict[str, np.ndarray]:
    """:func:`disturbance_ratio` of R runs at once: the two d (R, T, ...) -> {ratio: (R,)} (NaN where undefined)."""
    _finite("d", d_without)
    _finite("d", d_with)
    if d_without.shape != d_with.shape:
        raise SimulationError(f"the runs have different shapes {d_without.shape} and {d_with.shape}")
    R, T = d_without.shape[:2]
    d0, d1 = np.abs(d_without).reshape(R, T, -1), np.abs(d_with).reshape(R, T, -1)
    peak0 = d0.max(axis=(1, 2))
    floor = floor_fraction * peak0[:, None, None]
    width = max(1, int(round(1.0 / float(t[1] - t[0])))) if t.size > 1 else 1
    n_windows = T // width
    env0 = d0[:, :n_windows * width].reshape(R, n_windows, width, -1).max(axis=2)
    env1 = d1[:, :n_windows * width].reshape(R, n_windows, width, -1).max(axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        return {
            "peak_ratio": np.where(peak0 > 0, d1.max(axis=(1, 2)) / np.where(peak0 > 0, peak0, 1.0), np.nan),
            "pointwise_max_ratio": _masked_max(d1 / d0, d0 > floor),
            "envelope_ratio_max": _masked_max(env1 / env0, env0 > floor),
        }


def _masked_max(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Per run (first axis), the max of ``values`` where ``mask``; NaN where the mask is empty."""
    flat_values, flat_mask = values.reshape(values.shape[0], -1), mask.reshape(mask.shape[0], -1)
    return np.where(flat_mask.any(axis=1), np.max(np.where(flat_mask, flat_values, -np.inf), axis=1), np.nan)
