"""The fault-estimation metrics' definitions (docs/metrics.md), written out plainly for the tests to compare with."""

import math

import numpy as np


def reference_metrics(t, f, f_hat, onset, settle, tolerance_fraction, hold):
    """The definitions of one (agent, fault) channel whose fault starts at ``onset`` (s, inf: none), plainly."""
    origin = onset if math.isfinite(onset) else 0.0
    inside = t >= origin + settle
    error = f - f_hat
    e = error[inside]
    scale = np.abs(f[inside]).max()
    tolerance = tolerance_fraction * scale if scale > 0 else tolerance_fraction
    outside = [k for k in range(t.size) if t[k] >= origin and abs(error[k]) >= tolerance]
    if not outside:
        converged = 0.0
    elif outside[-1] == t.size - 1:
        converged = math.nan
    else:
        converged = t[outside[-1] + 1] - origin
    if t[-1] - (origin + converged) < hold - 1e-9:  # in the band for less than hold before the end
        converged = math.nan
    return {"window_start": origin + settle, "rmse": math.sqrt(np.mean(e ** 2)), "max_abs_error": np.abs(e).max(),
            "mean_abs_error": np.mean(np.abs(e)), "mean_error": np.mean(e), "fault_scale": scale,
            "fault_mean_abs": np.mean(np.abs(f[inside])),
            "relative_mean_abs_error_pct": 100 * np.mean(np.abs(e)) / scale if scale > 0 else math.nan,
            "relative_mean_error_pct": 100 * abs(np.mean(e)) / scale if scale > 0 else math.nan,
            "convergence_tolerance": tolerance, "convergence_time": converged}
