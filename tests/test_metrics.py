"""Metrics against closed forms on synthetic datasets."""

import math

import numpy as np
import pytest
import xarray as xr

from wingwatch.errors import SimulationError
from wingwatch.metrics import disturbance_ratio, fault_estimation_metrics


def _dataset(t, f, f_hat, onset, d=None):
    ds = xr.Dataset(
        {"f": (("time", "agent", "fault"), f[:, None, None]), "f_hat": (("time", "agent", "fault"), f_hat[:, None, None]),
         "fault_onset": (("agent",), [onset])},
        coords={"time": t, "agent": ["F1"], "fault": ["f1"]})
    if d is not None:
        ds["d"] = (("time", "agent", "disturbance"), d[:, None, None])
    return ds


def test_step_fault_with_sinusoidal_error_closed_form():
    t = np.arange(0, 100, 0.01)
    f = np.where(t >= 10, 2.0, 0.0)
    error = 0.1 * np.sin(2 * np.pi * t)  # one period per second: zero mean over whole periods
    m = fault_estimation_metrics(_dataset(t, f, f - error, 10.0), settle=5.0)["F1"]["f1"]
    assert m["window_start"] == 15.0
    assert m["rmse"] == pytest.approx(0.1 / math.sqrt(2), rel=1e-3)
    assert m["mean_abs_error"] == pytest.approx(0.2 / math.pi, rel=1e-3)
    assert m["max_abs_error"] == pytest.approx(0.1, rel=1e-6)
    assert abs(m["mean_error"]) < 1e-6
    assert m["relative_mean_abs_error_pct"] == pytest.approx(100 * 0.2 / math.pi / 2.0, rel=1e-3)
    # |e| never stays below 5 % of 2.0 = 0.1 strictly... it does: max is 0.1 exactly at peaks -> touches band
    assert m["convergence_tolerance"] == pytest.approx(0.1)


def test_convergence_time_of_exponential_error():
    t = np.arange(0, 50, 0.01)
    f = np.where(t >= 10, 2.0, 0.0)
    error = np.where(t >= 10, 2.0 * np.exp(-(t - 10)), 0.0)
    m = fault_estimation_metrics(_dataset(t, f, f - error, 10.0))["F1"]["f1"]
    # 2 e^{-tau} < 0.1  <=>  tau > ln 20
    assert m["convergence_time"] == pytest.approx(math.log(20), abs=0.011)


def test_missing_variable_and_nan_are_named():
    t = np.arange(0, 10, 0.1)
    ds = _dataset(t, np.ones_like(t), np.ones_like(t), 0.0)
    with pytest.raises(SimulationError, match="lack variable\\(s\\) d"):
        disturbance_ratio(ds, ds)
    bad = ds.copy()
    bad["f_hat"][3] = np.nan
    with pytest.raises(SimulationError, match="f_hat contains NaN"):
        fault_estimation_metrics(bad)


def test_disturbance_ratio_closed_form():
    t = np.arange(0, 10, 0.1)
    d0 = np.sin(t) + 2.0
    ds0 = _dataset(t, t * 0, t * 0, math.inf, d=d0)
    ds1 = _dataset(t, t * 0, t * 0, math.inf, d=3.0 * d0)
    r = disturbance_ratio(ds0, ds1)
    assert r["peak_ratio"] == pytest.approx(3.0)
    assert r["pointwise_max_ratio"] == pytest.approx(3.0)
    assert r["envelope_ratio_max"] == pytest.approx(3.0)



def test_lagging_estimate_closed_form():
    """f_hat holds 0 for 2 s after a step of 2.0, then sits 0.05 above f: the metrics of that error."""
    from wingwatch.metrics import fault_metrics_of_arrays

    t = np.arange(0, 60, 0.1)
    f = np.where(t >= 10, 2.0, 0.0)
    f_hat = np.where((t >= 10) & (t < 12 - 1e-9), 0.0, f + 0.05)
    m = fault_metrics_of_arrays(t, f[:, None, None], f_hat[:, None, None], np.array([10.0]), ["F1"], ["f1"])["F1"]["f1"]
    assert m["rmse"] == pytest.approx(0.05, rel=1e-12) and m["mean_error"] == pytest.approx(-0.05, rel=1e-12)
    assert m["fault_scale"] == 2.0 and m["convergence_tolerance"] == pytest.approx(0.1)
    assert m["convergence_time"] == pytest.approx(2.0, abs=1e-9)  # |e| = 2 until 12 s, then 0.05 < 0.1
    assert m["relative_mean_error_pct"] == pytest.approx(2.5, rel=1e-12)
    no_fault = fault_metrics_of_arrays(t, 0 * f[:, None, None], f_hat[:, None, None], np.array([10.0]), ["F1"], ["f1"])
    assert np.isnan(no_fault["F1"]["f1"]["relative_mean_error_pct"])
