"""The metrics are computed on the records: recorded every step they are the simulation's own, checked against an
independent simulation of the error system (eq. 14); records too coarse for the error's fastest mode are warned of
(wingwatch.timing.CoarseRecordWarning), the shipped scenarios record every step."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import scipy.linalg
from _error_system import mode_by_hand
from stacked_reference import scaled_gains

from wingwatch.estimator import DegenerateGainWarning, IntermediateEstimator
from wingwatch.metrics import fault_estimation_metrics
from wingwatch.presets import paper_gains, paper_model
from wingwatch.scenario import BUILTIN_SCENARIOS, load_scenario
from wingwatch.signals import ComponentDamage, DisturbanceModel, FaultSchedule, Step
from wingwatch.simulate import Simulation
from wingwatch.timing import CoarseRecordWarning, fastest_oscillation
from wingwatch.topology import Topology

DT, ONSET, AMPLITUDE, SETTLE = 0.01, 1.0, 2.0, 5.0


def _run(record_dt: float):
    """F1 of the paper's formation with a step of 2 from 1 s and the damage of eq. 31, 8 s at dt = 0.01 s; the
    gains the paper's centralized K1, K3 without the distributed term (K2 = K4 = 0), so that every UAV's error
    is its own eq. 14 mode and zero-order hold is exact."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DegenerateGainWarning)  # the inactive distributed term: wanted here
        sim = Simulation(IntermediateEstimator(paper_model(), scaled_gains(0.0)), Topology.paper_both_way(),
                         FaultSchedule(4, 1, {1: [(0, Step(AMPLITUDE, onset=ONSET))]}),
                         DisturbanceModel(1, ComponentDamage()), duration=8.0, dt=DT, record_dt=record_dt, seed=5)
    return sim.run()


def _error_by_hand(d: np.ndarray) -> np.ndarray:
    """F1's e_f at every step from eq. 14 assembled by hand, the damage d (T, 1) held over each step and the step
    fault's jump of f added to the error at its onset (e_f = f - f_hat jumps with f)."""
    A, E1, Cf = mode_by_hand(paper_model(), scaled_gains(0.0), 0.0)
    n, r = A.shape[0], d.shape[1]
    held = scipy.linalg.expm(np.block([[A, E1[:, :r]], [np.zeros((r, n + r))]]) * DT)
    Phi, Gamma = held[:n, :n], held[:n, n:]
    xi, errors = np.zeros(n), np.empty(len(d))
    for k in range(len(d)):
        if k == round(ONSET / DT):
            xi[-1] += AMPLITUDE  # e_eta = e_f - S e_x: e_x is continuous, so e_eta jumps as e_f does
        errors[k] = (Cf @ xi)[0]
        xi = Phi @ xi + Gamma @ d[k]
    return errors


def test_the_metrics_of_a_run_recorded_every_step_equal_those_of_an_independent_simulation_of_the_error():
    ds = _run(DT)
    e = _error_by_hand(ds["d"].sel(agent="F1").values)
    window = e[round((ONSET + SETTLE) / DT):]
    metrics = fault_estimation_metrics(ds)["F1"]["f1"]
    assert metrics["rmse"] == pytest.approx(math.sqrt(np.mean(window ** 2)), rel=1e-10)
    assert metrics["max_abs_error"] == pytest.approx(np.max(np.abs(window)), rel=1e-10)
    assert metrics["mean_abs_error"] == pytest.approx(np.mean(np.abs(window)), rel=1e-10)
    assert metrics["relative_mean_abs_error_pct"] == pytest.approx(100 * np.mean(np.abs(window)) / AMPLITUDE,
                                                                   rel=1e-10)


def test_records_every_0_1_s_score_only_the_steps_they_hold_and_miss_the_peaks_between_them():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoarseRecordWarning)
        coarse = _run(0.1)
    e = _error_by_hand(_run(DT)["d"].sel(agent="F1").values)  # the damage's draws do not depend on record_dt
    window = e[round((ONSET + SETTLE) / DT):]
    metrics = fault_estimation_metrics(coarse)["F1"]["f1"]
    assert metrics["max_abs_error"] == pytest.approx(np.max(np.abs(window[::10])), rel=1e-10)
    assert metrics["max_abs_error"] < 0.9 * np.max(np.abs(window))  # the peaks fall between the records
    assert metrics["rmse"] < math.sqrt(np.mean(window ** 2))


def _coarse_messages(build) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        build()
    return [str(w.message) for w in caught if w.category is CoarseRecordWarning]


def test_the_warning_names_the_error_mode_the_records_nyquist_rate_and_the_fix():
    A, _, _ = mode_by_hand(paper_model(), paper_gains(), 0.0)
    omega = np.max(np.abs(np.linalg.eigvals(A).imag))  # 33.24 rad/s, above pi / 0.1 s = 31.4 rad/s
    assert math.pi / 0.1 < omega < math.pi / 0.05
    messages = _coarse_messages(lambda: load_scenario("paper_wind").with_overrides(
        simulation={"duration": 2.0, "dt": 0.01, "record_dt": 0.1}).build())
    assert messages == [
        "record_dt = 0.1 s is too coarse for the fault-estimation metrics: the estimation error has a mode at "
        f"{omega:.4g} rad/s (poles -6.67 ± {omega:.4g}j of eq. 14), at or above the records' Nyquist rate "
        f"pi / record_dt = {math.pi / 0.1:.4g} rad/s, so its peaks fall between the records and the metrics computed "
        "on them (rmse, max_abs_error, the relative errors) understate the error; record every step, "
        "record_dt = dt = 0.01 s"]


@pytest.mark.parametrize("record_dt", [0.01, 0.05])
def test_records_every_step_or_above_the_nyquist_rate_of_the_error_mode_are_not_warned_of(record_dt):
    assert _coarse_messages(lambda: load_scenario("paper_no_wind").with_overrides(
        simulation={"duration": 2.0, "dt": 0.01, "record_dt": record_dt}).build()) == []


def test_an_error_without_an_oscillatory_mode_and_records_without_f_hat_are_not_warned_of():
    designed = load_scenario("multi_fault").build()  # LMI gains: real poles only
    errors = designed.error_systems(designed.estimator, designed.topology)[0]
    assert fastest_oscillation(errors.mode_poles()) == (0.0, None) and designed.record_dt == 0.1
    assert _coarse_messages(lambda: load_scenario("multi_fault").build()) == []
    assert _coarse_messages(lambda: load_scenario("paper_no_wind").with_overrides(
        simulation={"duration": 2.0, "record_dt": 0.1, "record": ["x", "d"]}).build()) == []


@pytest.mark.parametrize("name", sorted(BUILTIN_SCENARIOS))
def test_no_shipped_scenario_records_too_coarsely_for_its_metrics(name):
    assert _coarse_messages(lambda: load_scenario(name).build()) == []
