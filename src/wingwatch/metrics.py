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

__all__ = ["fault_estimation_metrics", "fault_metrics_of_arrays", "disturbance_ratio",
           "disturbance_ratio_of_arrays", "REQUIRED_VARIABLES"]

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
    after = t >= start
    outside = np.nonzero(after & (np.abs(error) >= tolerance))[0]
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last + 1 >= t.size:
        return math.nan
    return float(t[last + 1] - start)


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


def fault_metrics_of_arrays(t: np.ndarray, f: np.ndarray, f_hat: np.ndarray, onsets: np.ndarray, agents: list,
                            faults: list, settle: float = 5.0, tolerance_fraction: float = 0.05) -> dict:
    """:func:`fault_estimation_metrics` of plain arrays, for callers that hold many runs in one array.

    ``t`` (T,) record times (s); ``f`` and ``f_hat`` (T, N, q) injected and
    estimated faults; ``onsets`` (N,) earliest fault onset per agent (s, inf:
    none); ``agents`` and ``faults`` the N and q labels.
    """
    _finite("f", f)
    _finite("f_hat", f_hat)
    result: dict = {}
    for a, agent in enumerate(agents):
        onset = float(onsets[a])
        start = (onset if math.isfinite(onset) else 0.0) + settle
        window = t >= start
        per_fault = {}
        for c, fault in enumerate(faults):
            fc = f[:, a, c]
            err = fc - f_hat[:, a, c]
            if not np.any(window):
                raise SimulationError(f"settling window starts at {start} s, after the end of the run")
            e = err[window]
            scale = float(np.max(np.abs(fc[window])))
            tol = tolerance_fraction * scale if scale > 0 else tolerance_fraction
            metrics = {
                "window_start": float(start),
                "rmse": float(np.sqrt(np.mean(e ** 2))),
                "max_abs_error": float(np.max(np.abs(e))),
                "mean_abs_error": float(np.mean(np.abs(e))),
                "mean_error": float(np.mean(e)),
                "fault_scale": scale,
                "relative_mean_abs_error_pct": 100.0 * float(np.mean(np.abs(e))) / scale if scale > 0 else math.nan,
                "relative_mean_error_pct": 100.0 * abs(float(np.mean(e))) / scale if scale > 0 else math.nan,
                "convergence_tolerance": float(tol),
                "convergence_time": convergence_time(t, err, onset if math.isfinite(onset) else 0.0, tol),
            }
            per_fault[fault] = metrics
        result[agent] = per_fault
    return result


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
    _finite("d", d_without)
    _finite("d", d_with)
    d0, d1 = np.abs(d_without), np.abs(d_with)
    if d0.shape != d1.shape:
        raise SimulationError(f"the two runs have different shapes {d0.shape} and {d1.shape}")
    peak0 = float(d0.max())
    mask = d0 > floor_fraction * peak0
    pointwise = float(np.max(d1[mask] / d0[mask])) if np.any(mask) else math.nan
    width = max(1, int(round(1.0 / float(t[1] - t[0])))) if t.size > 1 else 1
    n_windows = d0.shape[0] // width
    env0 = d0[: n_windows * width].reshape(n_windows, width, -1).max(axis=1)
    env1 = d1[: n_windows * width].reshape(n_windows, width, -1).max(axis=1)
    valid = env0 > floor_fraction * peak0
    return {
        "peak_ratio": float(d1.max()) / peak0 if peak0 > 0 else math.nan,
        "pointwise_max_ratio": pointwise,
        "envelope_ratio_max": float(np.max(env1[valid] / env0[valid])) if np.any(valid) else math.nan,
        "floor_fraction": floor_fraction,
    }
