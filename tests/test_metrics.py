"""Metrics against closed forms on synthetic datasets."""

import math
import re

import numpy as np
import pytest
import xarray as xr

from _metric_definitions import reference_metrics as _reference_metrics

from wingwatch.errors import MissingVariableError, ScenarioError, SimulationError
from wingwatch.metrics import disturbance_ratio, fault_estimation_metrics
from wingwatch.plots import plot_faults
from wingwatch.timing import ShortRunWarning, decimal_multiples


def _dataset(t, f, f_hat, onset, d=None):
    ds = xr.Dataset(
        {"f": (("time", "agent", "fault"), f[:, None, None]),
         "f_hat": (("time", "agent", "fault"), f_hat[:, None, None]),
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
    # The band is 5 % of 2.0 = 0.1, and |e| reaches it at every peak (t = k + 0.25, k + 0.75: to
    # rounding, 0.1 or a few 1e-17 above). Reaching the band counts as outside (|e| >= band), so the
    # last record outside is the last peak, 99.75 s; the error is inside from 99.76 s, 0.23 s before
    # the record ends at 99.99 s: less than hold = 5 s, so no convergence time (docs/metrics.md).
    assert m["convergence_tolerance"] == pytest.approx(0.1)
    outside = np.flatnonzero((t >= 10) & (np.abs(error) >= 0.1 - 1e-15))
    assert t[outside[-1]] == pytest.approx(99.75)
    assert math.isnan(m["convergence_time"])
    # without the hold rule the same definition gives the time from the onset to the last entry
    no_hold = fault_estimation_metrics(_dataset(t, f, f - error, 10.0), settle=5.0, hold=0.0)["F1"]["f1"]
    assert no_hold["convergence_time"] == pytest.approx(99.76 - 10.0, abs=1e-9)


def test_the_mean_absolute_fault_tells_a_persisting_fault_from_a_decayed_one():
    """fault_mean_abs, mean |f| over the window, against closed forms: 0.5 cos t (Table 1's leader) over whole
    periods is 2/pi of its max 0.5; -2 exp(-0.2 t) from 20 s in absolute time (follower 3) averages
    10 (exp(-5) - exp(-80)) / 375 over its window [25, 400) s, 1.3 % of its max 2 exp(-5) there."""
    t = np.linspace(0.0, 2 * np.pi * 60, 600_001)[:-1]  # 60 whole periods
    leader = 0.5 * np.cos(t)
    cosine = fault_estimation_metrics(_dataset(t, leader, leader, 0.0), settle=0.0)["F1"]["f1"]
    assert cosine["fault_mean_abs"] == pytest.approx(0.5 * 2 / np.pi, rel=1e-6)
    assert cosine["fault_scale"] == 0.5
    t = np.arange(0, 400_000) * 0.001
    follower = np.where(t >= 20, -2.0 * np.exp(-0.2 * t), 0.0)
    decayed = fault_estimation_metrics(_dataset(t, follower, follower, 20.0), settle=5.0)["F1"]["f1"]
    assert decayed["fault_mean_abs"] == pytest.approx(10 * (np.exp(-5) - np.exp(-80)) / 375, rel=1e-3)
    assert decayed["fault_mean_abs"] / decayed["fault_scale"] == pytest.approx(5 * (1 - np.exp(-75)) / 375,
                                                                               rel=1e-3)


def test_an_error_exactly_at_the_band_is_outside_it():
    """|e_f| = band exactly (0.25 of a fault of 1.0, all exact in binary) counts as outside: `>=`."""
    t = np.arange(0, 400) * 0.125  # 0 .. 49.875 s, exact in binary
    f = np.where(t >= 10, 1.0, 0.0)
    error = np.where(t < 20, 0.25, 0.125)  # at the band until 20 s, then half of it
    m = fault_estimation_metrics(_dataset(t, f, f - error, 10.0), tolerance_fraction=0.25)["F1"]["f1"]
    assert m["convergence_tolerance"] == 0.25 and np.all(np.abs(f - (f - error)) == error)
    assert m["convergence_time"] == 10.0  # from the onset (10 s) to 20 s, the first record inside


def test_the_convergence_time_is_the_decimal_time_from_the_onset_without_float_noise():
    """The error enters the band at the record 11.9 s of a fault from 10 s: 1.9 s, the float nearest the decimal;
    11.9 - 10.0 in floats is 1.9000000000000004 (the recorded 11.9 is off by its own rounding)."""
    t = decimal_multiples(np.arange(400), 0.1)  # the recorded times a simulation writes: 11.9, not 119 * 0.1
    f = np.where(t >= 10, 1.0, 0.0)
    error = np.where(t < 11.9, 0.5, 0.0)
    m = fault_estimation_metrics(_dataset(t, f, f - error, 10.0))["F1"]["f1"]
    assert t[119] == 11.9 and t[119] - 10.0 != 1.9
    assert m["convergence_time"] == 1.9 and repr(m["convergence_time"]) == "1.9"


def test_convergence_time_of_exponential_error():
    t = np.arange(0, 50, 0.01)
    f = np.where(t >= 10, 2.0, 0.0)
    error = np.where(t >= 10, 2.0 * np.exp(-(t - 10)), 0.0)
    m = fault_estimation_metrics(_dataset(t, f, f - error, 10.0))["F1"]["f1"]
    # 2 e^{-tau} < 0.1  <=>  tau > ln 20
    assert m["convergence_time"] == pytest.approx(math.log(20), abs=0.011)


def test_convergence_needs_the_error_to_stay_in_the_band_for_hold_seconds():
    """Noise above the band that falls inside it only in the last 3 s: no convergence time unless hold < 3 s."""
    t = np.arange(0, 40, 0.1)
    f = np.where(t >= 10, 2.0, 0.0)
    error = np.where(t < 37.0 - 1e-9, 0.3 * np.cos(np.pi * np.arange(t.size)), 0.01)  # +-0.3, then 0.01 < 0.1
    ds = _dataset(t, f, f - error, 10.0)
    assert math.isnan(fault_estimation_metrics(ds)["F1"]["f1"]["convergence_time"])  # hold = 5 s by default
    shorter = fault_estimation_metrics(ds, hold=2.0)["F1"]["f1"]["convergence_time"]
    assert shorter == pytest.approx(27.0, abs=1e-9)  # from the onset at 10 s to 37 s
    assert fault_estimation_metrics(ds, hold=2.9)["F1"]["f1"]["convergence_time"] == pytest.approx(27.0, abs=1e-9)
    assert math.isnan(fault_estimation_metrics(ds, hold=3.0)["F1"]["f1"]["convergence_time"])  # 37 .. 39.9: 2.9 s
    for bad in (-1.0, math.nan):
        with pytest.raises(SimulationError, match="hold must be a finite number of seconds >= 0"):
            fault_estimation_metrics(ds, hold=bad)
    with pytest.raises(SimulationError, match=r"tolerance_fraction must be in \(0, 1\)"):
        fault_estimation_metrics(ds, tolerance_fraction=0.0)


def test_missing_variable_and_nan_are_named():
    t = np.arange(0, 10, 0.1)
    ds = _dataset(t, np.ones_like(t), np.ones_like(t), 0.0)
    with pytest.raises(MissingVariableError, match=r"disturbance_ratio \(without wind\) needs variable\(s\) d, "
                       "which the results lack"):
        disturbance_ratio(ds, ds)
    bad = ds.copy()
    bad["f_hat"][3] = np.nan
    with pytest.raises(SimulationError, match="f_hat contains NaN"):
        fault_estimation_metrics(bad)


def test_a_metric_and_a_figure_refuse_results_without_a_variable_with_one_error_class():
    """f_hat not recorded: fault_estimation_metrics and plot_faults both raise MissingVariableError naming it
    and themselves, caught as SimulationError (what the metrics raised) and as ScenarioError (the figures')."""
    t = np.arange(0, 10, 0.1)
    slim = _dataset(t, np.ones_like(t), np.ones_like(t), 0.0).drop_vars("f_hat")
    for call, needed_by in ((fault_estimation_metrics, "fault_estimation_metrics"), (plot_faults, "plot_faults")):
        with pytest.raises(MissingVariableError, match=rf"^{needed_by} needs variable\(s\) f_hat, which the "
                           r"results lack \(not recorded") as caught:
            call(slim)
        assert (caught.value.variables, caught.value.needed_by) == (("f_hat",), needed_by)
        assert isinstance(caught.value, SimulationError) and isinstance(caught.value, ScenarioError)


def test_disturbance_ratio_closed_form():
    t = np.arange(0, 10, 0.1)
    d0 = np.sin(t) + 2.0
    ds0 = _dataset(t, t * 0, t * 0, math.inf, d=d0)
    ds1 = _dataset(t, t * 0, t * 0, math.inf, d=3.0 * d0)
    r = disturbance_ratio(ds0, ds1)
    assert r["peak_ratio"] == pytest.approx(3.0)
    assert r["pointwise_max_ratio"] == pytest.approx(3.0)
    assert r["envelope_ratio_max"] == pytest.approx(3.0)



def test_the_peak_ratio_is_the_largest_of_the_uavs_own_as_fig_13_s_panels_give_them():
    """comparison.md gave the ratio of the overall peaks (18.94) where Fig. 13's panels give each UAV's (up to
    18.96): the peak ratio is now the largest of the UAVs' own, a maximum as the paper's "up to 60.99"."""
    from wingwatch.metrics import disturbance_ratio_of_arrays

    t = np.arange(0, 10, 0.1)
    calm = np.stack([2.0 * np.sin(t), 1.0 * np.cos(t), np.zeros_like(t)], axis=1)[..., None]  # (T, agent, channel)
    windy = calm * np.array([3.0, 5.0, 1.0])[None, :, None] + np.array([0.0, 0.0, 4.0])[None, :, None]
    ratio = disturbance_ratio_of_arrays(t, calm, windy)["peak_ratio"]
    # UAV 0: 6 / 2, UAV 1: 5 / 1, UAV 2 has no disturbance without wind (left out); overall peaks: 6 / 2
    assert ratio == pytest.approx(5.0)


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


def test_metrics_of_many_runs_equal_the_definitions_per_channel_and_do_not_depend_on_the_other_runs():
    from wingwatch.metrics import fault_metrics_of_runs

    rng = np.random.default_rng(7)
    t = np.arange(0, 40, 0.1)
    onsets = np.array([10.0, math.inf, 25.0])
    n_runs = 5
    f = np.where(t[None, :, None, None] >= onsets[None, None, :, None], 1.0 + rng.random((n_runs, 1, 3, 2)), 0.0)
    decay = np.exp(-np.clip(t - 10.0, 0.0, None))[None, :, None, None]
    f_hat = f - decay * rng.normal(size=(n_runs, 1, 3, 2)) - 0.01 * rng.normal(size=(n_runs, t.size, 3, 2))
    f[:, :, 1, 0] = 0.0  # no fault at all: relative errors NaN, tolerance = tolerance_fraction itself
    f_hat[3, -1, 2, 1] = f[3, -1, 2, 1] + 5.0  # outside the band at the last record: never converges
    f_hat[1, -30:, 0, 0] = f[1, -30:, 0, 0]  # in the band for the last 2.9 s only: less than hold = 5 s
    f_hat[1, -31, 0, 0] = f[1, -31, 0, 0] + 5.0
    together = fault_metrics_of_runs(t, f, f_hat, onsets, settle=5.0, tolerance_fraction=0.05, hold=5.0)
    for r in range(n_runs):
        alone = fault_metrics_of_runs(t, f[r:r + 1], f_hat[r:r + 1], onsets, settle=5.0, tolerance_fraction=0.05,
                                      hold=5.0)
        for name, values in together.items():
            np.testing.assert_array_equal(values[r], alone[name][0], err_msg=name)
        for a in range(3):
            for c in range(2):
                expected = _reference_metrics(t, f[r, :, a, c], f_hat[r, :, a, c], onsets[a], 5.0, 0.05, 5.0)
                for name, value in expected.items():
                    np.testing.assert_allclose(together[name][r, a, c], value, rtol=1e-12, atol=1e-15,
                                               err_msg=f"{name} run {r} agent {a} fault {c}")
    assert np.isnan(together["convergence_time"][3, 2, 1]) and np.isnan(together["convergence_time"][1, 0, 0])
    assert np.isnan(together["relative_mean_error_pct"][:, 1, 0]).all()
    late_onsets = np.array([[10.0, math.inf], [40.0, 36.0], [25.0, 25.0]])  # F2's windows begin after the run
    with pytest.warns(ShortRunWarning, match=r"the fault metrics' window of agent F2, fault channel 0, starts at "
                                             r"45 s \(its fault onset 40 s \+ settle 5 s\) \(and of 1 other "
                                             r"channel\), after the end of the run \(last record 39.9 s\): their "
                                             r"metrics are NaN; lengthen the run, or lower settle"):
        partly = fault_metrics_of_runs(t, f, f_hat, late_onsets, settle=5.0, agents=["F1", "F2", "F3"])
    for name, values in partly.items():
        if name != "window_start":
            assert np.isnan(values[:, 1]).all(), name  # no record to score
    for r, a, c in [(0, 0, 0), (2, 0, 1), (4, 2, 0), (1, 2, 1)]:  # the others: as their definitions
        expected = _reference_metrics(t, f[r, :, a, c], f_hat[r, :, a, c], late_onsets[a, c], 5.0, 0.05, 5.0)
        for name, value in expected.items():
            np.testing.assert_allclose(partly[name][r, a, c], value, rtol=1e-12, atol=1e-15, err_msg=name)
    with pytest.warns(ShortRunWarning, match=r"agent 0, fault channel 0, starts at 50 s \(settle = 50 s\)"):
        assert np.isnan(fault_metrics_of_runs(t, f, f_hat, np.full(3, math.inf), settle=50.0)["rmse"]).all()


def test_an_agents_window_ends_when_it_leaves():
    """Per (run, agent) departures: the metrics are the definitions on the records before the departure, and
    NaN for an agent that left before its window began; a batch's run equals it alone."""
    from wingwatch.metrics import fault_metrics_of_runs

    rng = np.random.default_rng(3)
    t = np.arange(0, 40, 0.1)
    onsets = np.array([10.0, math.inf])
    f = np.where(t[None, :, None, None] >= onsets[None, None, :, None], 1.5, 0.0) * np.ones((3, 1, 2, 1))
    f_hat = f - np.exp(-np.clip(t - 10.0, 0.0, None))[None, :, None, None] - 0.02 * rng.normal(size=f.shape)
    ends = np.array([[30.0, np.inf], [12.0, 33.35], [np.inf, 2.0]])  # 12 s: before F1's window (15 s)
    together = fault_metrics_of_runs(t, f, f_hat, onsets, settle=5.0, ends=ends)
    for r in range(3):
        alone = fault_metrics_of_runs(t, f[r:r + 1], f_hat[r:r + 1], onsets, settle=5.0, ends=ends[r:r + 1])
        for name, values in together.items():
            np.testing.assert_array_equal(values[r], alone[name][0], err_msg=name)
        for a in range(2):
            kept = t < ends[r, a]
            if t[kept][-1] < 5.0 + (onsets[a] if math.isfinite(onsets[a]) else 0.0):
                assert np.isnan([together[name][r, a, 0] for name in ("rmse", "max_abs_error", "fault_scale",
                                                                      "convergence_time")]).all()
                continue
            expected = _reference_metrics(t[kept], f[r, kept, a, 0], f_hat[r, kept, a, 0], onsets[a], 5.0, 0.05, 5.0)
            for name, value in expected.items():
                np.testing.assert_allclose(together[name][r, a, 0], value, rtol=1e-12, atol=1e-15,
                                           err_msg=f"{name} run {r} agent {a}")
    assert together["rmse"][0, 0, 0] != fault_metrics_of_runs(t, f, f_hat, onsets, settle=5.0)["rmse"][0, 0, 0]
    with pytest.raises(SimulationError, match=r"window ends must be \(runs, agents\) = \(3, 2\)"):
        fault_metrics_of_runs(t, f, f_hat, onsets, ends=np.zeros(2))


def test_the_metrics_of_a_uav_that_left_stop_at_its_departure():
    """comf_follower2: F2 leaves at 60 s; its metrics are those of the records before, computed by hand."""
    from wingwatch.scenario import load_scenario

    ds = load_scenario("comf_follower2").with_overrides(simulation={"duration": 80.0}).build().run()
    left = float(ds.departure_time.sel(agent="F2"))
    assert left == pytest.approx(60.0)
    metrics = fault_estimation_metrics(ds)["F2"]["f1"]
    window = ds.sel(agent="F2", fault="f1").where((ds.time >= 5.0) & (ds.time < left), drop=True)
    error = (window.f - window.f_hat).values
    assert metrics["rmse"] == pytest.approx(np.sqrt(np.mean(error ** 2)), rel=1e-12)
    assert metrics["max_abs_error"] == pytest.approx(np.abs(error).max(), rel=1e-12)


def test_disturbance_ratios_of_many_runs_equal_the_definitions():
    from wingwatch.metrics import disturbance_ratios_of_runs

    rng = np.random.default_rng(3)
    t = np.arange(0, 20, 0.1)
    calm = rng.normal(size=(4, t.size, 3, 1))
    windy = calm * (1 + 3 * rng.random((4, t.size, 3, 1))) + 0.1
    calm[2] = 0.0  # a run without disturbance: every reading undefined
    got = disturbance_ratios_of_runs(t, calm, windy, floor_fraction=0.05)
    for r in range(4):
        d0, d1 = np.abs(calm[r]), np.abs(windy[r])
        peak = d0.max()
        if peak == 0:
            assert all(np.isnan(got[name][r]) for name in got)
            continue
        above = d0 > 0.05 * peak
        envelope0 = np.array([d0[10 * w:10 * w + 10].max(axis=0) for w in range(t.size // 10)])
        envelope1 = np.array([d1[10 * w:10 * w + 10].max(axis=0) for w in range(t.size // 10)])
        valid = envelope0 > 0.05 * peak
        lanes0, lanes1 = d0.max(axis=0), d1.max(axis=0)  # each UAV's (and channel's) peak
        assert got["peak_ratio"][r] == pytest.approx((lanes1 / lanes0).max(), rel=1e-14)
        assert got["pointwise_max_ratio"][r] == pytest.approx((d1[above] / d0[above]).max(), rel=1e-14)
        assert got["envelope_ratio_max"][r] == pytest.approx((envelope1[valid] / envelope0[valid]).max(), rel=1e-14)


def test_metrics_of_many_runs_refuse_bad_shapes_and_name_the_runs_that_are_not_finite():
    from wingwatch.metrics import disturbance_ratios_of_runs, fault_metrics_of_runs

    t = np.arange(0, 20, 0.1)
    f = np.ones((3, t.size, 2, 1))
    with pytest.raises(SimulationError, match=r"f must have shape \(runs, 200, agent, fault\); got \(3, 200, 2\)"):
        fault_metrics_of_runs(t, f[..., 0], f[..., 0], np.array([1.0, 2.0]))
    with pytest.raises(SimulationError, match=r"f_hat must have shape \(3, 200, 2, 1\); got \(3, 199, 2, 1\)"):
        fault_metrics_of_runs(t, f, f[:, 1:], np.array([1.0, 2.0]))
    with pytest.raises(SimulationError, match=r"onsets must have one value per agent and fault channel, shape "
                                              r"\(2, 1\), or one per agent, \(2,\); got \(3,\)"):
        fault_metrics_of_runs(t, f, f, np.zeros(3))
    with pytest.raises(SimulationError, match=r"shape \(2, 1\), or one per agent, \(2,\); got \(2, 2\)"):
        fault_metrics_of_runs(t, f, f, np.zeros((2, 2)))
    f_hat = f.copy()
    f_hat[2, 7, 1, 0] = np.inf
    with pytest.raises(SimulationError, match=r"f_hat contains NaN or infinite values \(run\(s\) 2\)"):
        fault_metrics_of_runs(t, f, f_hat, np.array([1.0, 2.0]))
    d = np.ones((3, t.size, 2, 1))
    d[0, 3, 0, 0] = np.nan
    with pytest.raises(SimulationError, match=r"d contains NaN or infinite values \(run\(s\) 0\)"):
        disturbance_ratios_of_runs(t, np.ones_like(d), d)


def test_runs_known_to_be_finite_give_the_same_metrics_and_keep_the_shape_checks():
    """known_finite (a campaign batch has selected its finite runs) skips only the second pass for NaN."""
    from wingwatch.metrics import disturbance_ratios_of_runs, fault_metrics_of_runs

    rng = np.random.default_rng(5)
    t = np.arange(0, 20, 0.1)
    f = np.where(t[None, :, None, None] >= 3.0, 1.0, 0.0) * np.ones((4, t.size, 2, 1))
    f_hat = f + 0.01 * rng.standard_normal(f.shape)
    d_without, d_with = rng.random((4, t.size, 2, 2)), rng.random((4, t.size, 2, 2))
    for known in (False, True):  # each against the metrics of every run alone, checked
        faults = fault_metrics_of_runs(t, f, f_hat, np.array([3.0, 3.0]), known_finite=known)
        ratios = disturbance_ratios_of_runs(t, d_without, d_with, known_finite=known)
        for r in range(4):
            alone = fault_metrics_of_runs(t, f[r:r + 1], f_hat[r:r + 1], np.array([3.0, 3.0]))
            assert all(np.array_equal(faults[name][r], alone[name][0], equal_nan=True) for name in alone)
            ratio = disturbance_ratios_of_runs(t, d_without[r:r + 1], d_with[r:r + 1])
            assert all(np.array_equal(ratios[name][r], ratio[name][0], equal_nan=True) for name in ratio)
    with pytest.raises(SimulationError, match=r"f_hat must have shape \(4, 200, 2, 1\); got \(4, 199, 2, 1\)"):
        fault_metrics_of_runs(t, f, f_hat[:, 1:], np.array([3.0, 3.0]), known_finite=True)
    with pytest.raises(SimulationError, match=r"d must have shape \(4, 200, 2, 2\); got \(4, 200, 2, 1\)"):
        disturbance_ratios_of_runs(t, d_without, d_with[..., :1], known_finite=True)


def test_nan_or_minus_inf_onsets_and_bad_record_times_are_refused():
    """Only +inf means "no fault"; the time axis must be non-empty, finite and strictly increasing."""
    from wingwatch.metrics import disturbance_ratios_of_runs, fault_metrics_of_arrays, fault_metrics_of_runs

    t = np.arange(0, 20, 0.1)
    f = np.ones((1, t.size, 2, 1))
    for onset in (np.nan, -np.inf):
        with pytest.raises(SimulationError, match=f"fault onset of agent 1 is {onset}; .* or inf for no fault"):
            fault_metrics_of_runs(t, f, f, np.array([np.inf, onset]))
    with pytest.raises(SimulationError, match="fault onset of agent F2 is nan"):
        fault_metrics_of_arrays(t, f[0], f[0], np.array([1.0, np.nan]), ["F1", "F2"], ["f1"])
    with pytest.raises(SimulationError, match=r"record times must be a non-empty 1-D array; got shape \(0,\)"):
        fault_metrics_of_runs(t[:0], f[:, :0], f[:, :0], np.array([np.inf, 1.0]))
    for k, value in ((5, t[3]), (5, np.nan), (199, np.inf)):
        bad = t.copy()
        bad[k] = value
        with pytest.raises(SimulationError, match=f"finite and strictly increasing \\(at record {k}: "):
            fault_metrics_of_runs(bad, f, f, np.array([np.inf, 1.0]))
        with pytest.raises(SimulationError, match="finite and strictly increasing"):
            disturbance_ratios_of_runs(bad, f, f)


@pytest.mark.parametrize("given, kind", [(np.zeros(3), "ndarray"), ({}, "dict"), (None, "NoneType"),
                                         (xr.DataArray([1.0]), r"DataArray \(convert it with \.to_dataset")])
def test_metrics_of_what_is_no_results_dataset_name_the_argument_and_its_type(given, kind):
    """An array or a dict failed with AttributeError ('... has no attribute dims') inside recorded_agents_view."""
    from wingwatch.metrics import fault_estimation_spread

    t = np.arange(0, 10, 0.1)
    ds = _dataset(t, np.ones_like(t), np.ones_like(t), 0.0, d=np.ones_like(t))
    for call, name in ((lambda: fault_estimation_metrics(given), "fault_estimation_metrics: ds"),
                       (lambda: fault_estimation_spread(given), "fault_estimation_spread: ds"),
                       (lambda: disturbance_ratio(given, ds), "disturbance_ratio: without_wind"),
                       (lambda: disturbance_ratio(ds, given), "disturbance_ratio: with_wind")):
        with pytest.raises(SimulationError, match=rf"^{name} must be an xarray\.Dataset of results, got {kind}"):
            call()


def test_labels_that_do_not_match_the_arrays_agents_or_channels_are_refused():
    """agents=["a"] for data of two UAVs gave the metrics of one of them, silently."""
    from wingwatch.metrics import fault_metrics_of_arrays, fault_metrics_of_runs

    t = np.arange(0, 20, 0.1)
    f = np.ones((t.size, 2, 1))
    with pytest.raises(SimulationError, match=r"agents must be one label per agent of f \(2\); got 1: \['a'\]"):
        fault_metrics_of_arrays(t, f, f, np.zeros(2), ["a"], ["f1"])
    with pytest.raises(SimulationError, match=r"agents must be one label per agent of f \(2\); got 3"):
        fault_metrics_of_runs(t, f[None], f[None], np.zeros(2), agents=["a", "b", "c"])
    with pytest.raises(SimulationError, match=r"faults must be one label per fault channel of f \(1\); got 2"):
        fault_metrics_of_arrays(t, f, f, np.zeros(2), ["a", "b"], ["f1", "f2"])
    assert set(fault_metrics_of_arrays(t, f, f, np.zeros(2), ["a", "b"], ["f1"])) == {"a", "b"}


@pytest.mark.parametrize("name, value, message", [
    ("hold", "5", r"hold must be a finite number of seconds >= 0, got '5'"),
    ("settle", None, r"settle must be a finite number of seconds >= 0, got None"),
    ("tolerance_fraction", "0.05", r"tolerance_fraction must be in \(0, 1\), got '0\.05'"),
])
def test_a_window_setting_that_is_no_number_is_named(name, value, message):
    """hold="5" failed with math.isfinite's TypeError ('must be real number, not str'), which names no parameter."""
    t = np.arange(0, 10, 0.1)
    with pytest.raises(SimulationError, match=message):
        fault_estimation_metrics(_dataset(t, np.ones_like(t), np.ones_like(t), 0.0), **{name: value})


@pytest.mark.parametrize("floor_fraction", [-1, -0.01, 1.0, 2.5, math.nan, "0.05", None])
def test_a_disturbance_ratio_floor_outside_0_to_1_is_refused(floor_fraction):
    t = np.arange(0, 10, 0.1)
    ds = _dataset(t, t * 0, t * 0, math.inf, d=np.sin(t) + 2.0)
    with pytest.raises(SimulationError, match=rf"floor_fraction must be a number in \[0, 1\) .*, got "
                                              rf"{re.escape(repr(floor_fraction))}$"):
        disturbance_ratio(ds, ds, floor_fraction=floor_fraction)
    assert disturbance_ratio(ds, ds, floor_fraction=0.0)["peak_ratio"] == pytest.approx(1.0)


def test_an_actuator_failure_is_scored_against_the_equivalent_fault_the_estimator_sees():
    """multi_fault: F1's actuator keeps 30 % of its effectiveness from 30 s, and no additive fault acts on it.
    The estimator is told u_cmd, so it estimates the equivalent fault f + F^+ B (u - u_cmd) (F = B here:
    exactly u - u_cmd). The results carry it (checked against a least-squares solve per sample), and F1's
    error against it is that of the agents without any failure; against f alone it would be ten times larger."""
    import warnings

    from wingwatch.metrics import fault_reference
    from wingwatch.scenario import load_scenario

    scenario = load_scenario("multi_fault")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        ds = scenario.with_overrides(simulation={**scenario.simulation.model_dump(), "duration": 60.0}).build().run()
    model = scenario.build_model()
    input_error = (ds["u"] - ds["u_cmd"]).values  # (time, agent, input)
    solved = np.linalg.lstsq(model.F, np.einsum("nm,tam->nta", model.B, input_error).reshape(model.n_states, -1),
                             rcond=None)[0].reshape(model.n_faults, *input_error.shape[:2])
    np.testing.assert_allclose(ds["f_equivalent"].values, ds["f"].values + np.moveaxis(solved, 0, -1), atol=1e-12)
    assert fault_reference(ds).identical(ds["f_equivalent"])
    assert np.abs(ds["f_equivalent"].sel(agent="F1", time=slice(35, 60))).min() > 1
    metrics = fault_estimation_metrics(ds)
    healthy = metrics["F2"]["f1"]["rmse"]
    assert metrics["F1"]["f1"]["rmse"] < 1.5 * healthy
    against_f = np.sqrt(np.mean((ds["f"] - ds["f_hat"]).sel(agent="F1", time=slice(35, 60)).values ** 2))
    assert against_f > 10 * healthy
    plain = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 30.0}, control={"source": "zero"},
                                                          flight=None, health=None).build().run()
    assert "f_equivalent" not in plain and fault_reference(plain).identical(plain["f"])
