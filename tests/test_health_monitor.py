"""Health monitor: detection delay, no false alarm, isolation, accommodation."""

import numpy as np
import pytest

from wingwatch.errors import DesignError
from wingwatch.health import HEALTH_STATES, HealthMonitor
from wingwatch.scenario import load_scenario, parse_scenario
from wingwatch.supervision import Supervisor


def _events(ds, kind):
    return [(float(t), str(a)) for t, a, k in zip(ds.event_time.values, ds.event_agent.values, ds.event_kind.values)
            if k == kind]


def test_detection_of_follower1_step_without_disturbance():
    """Disturbance-free: F1's step at 10 s is detected within confirm x period + window fill, with no alarm before."""
    scenario = load_scenario("paper_no_wind").with_overrides(
        simulation={"duration": 30.0}, disturbances={"damage": {"enabled": False}},
        control={"source": "zero"}, health={"enabled": True, "confirm": 3, "period": 0.1})
    ds = scenario.build().run()
    detections = _events(ds, "detection")
    assert detections and detections[0][1] == "F1"
    t_detect = detections[0][0]
    # stated delay: at most confirm evaluations after the first exceedance, and the
    # estimate settles within 1 s (slowest error pole -6.67 1/s): delay <= 1.0 s
    assert 10.0 < t_detect <= 11.0
    assert all(t >= 10.0 for t, _ in detections)  # no alarm before any onset
    assert ("F1" in [a for _, a in _events(ds, "isolation")])


def test_no_alarm_with_damage_disturbance_before_onset():
    scenario = load_scenario("paper_no_wind").with_overrides(
        simulation={"duration": 9.9}, control={"source": "zero"}, health={"enabled": True})
    ds = scenario.build().run()
    assert _events(ds, "detection") == []
    assert set(np.unique(ds.health.values)) <= {HEALTH_STATES["nominal"], HEALTH_STATES["degraded"]}


def _accommodation_case(accommodate: bool):
    data = {
        "name": "accommodation", "seed": 3, "simulation": {"duration": 60.0},
        "model": {"A": [[-3.5, 7.0, 0.0, -3.5], [3.5, -7.0, 3.5, 0.0], [0.0, 3.5, -3.5, 0.0], [3.5, 0.0, 3.5, -3.5]],
                  "B": [[0.0], [3.5], [3.5], [3.5]],
                  "C": [[7.0, 3.5, 0.0, -7.0], [3.5, 1.75, 0.0, 3.5], [0.0, 0.0, 0.0, 3.5]],
                  "E": [[3.5], [3.5], [3.5], [3.5]], "F": [[0.0], [3.5], [3.5], [3.5]]},
        "estimator": {"gains": "design"},
        "actuator_failures": [{"agent": "F1", "kind": "loss_of_effectiveness", "onset": 30.0, "effectiveness": 0.3}],
        "control": {"source": "flight"},
        "flight": {"leader_path": {"kind": "turn", "turn_rate_deg_s": 3.0, "turn_start": 20.0}},
        "health": {"enabled": True, "accommodate": accommodate},
    }
    ds = parse_scenario(data).build().run()
    t = ds.time.values
    error = np.hypot(ds.slot_error_x.sel(agent="F1"), ds.slot_error_y.sel(agent="F1")).values
    return ds, float(np.sqrt(np.mean(error[t > 30] ** 2)))


def test_accommodation_reduces_the_slot_error_of_an_actuator_fault():
    without, rms_without = _accommodation_case(False)
    with_acc, rms_with = _accommodation_case(True)
    assert rms_without > 2.0  # the fault visibly degrades station keeping in the turn
    assert rms_with < 0.2 * rms_without
    assert [a for _, a in _events(with_acc, "accommodation")] == ["F1"]
    assert _events(without, "accommodation") == []


def test_bad_monitor_settings():
    from wingwatch.health import DetectionThreshold

    threshold = DetectionThreshold(1.0, "rms", 2.0, "test")
    with pytest.raises(DesignError, match="confirm"):
        HealthMonitor(threshold, 0.1, confirm=0)
    with pytest.raises(DesignError, match="crosstalk_fraction"):
        HealthMonitor(threshold, 0.1, crosstalk_fraction=1.5)


def test_neighbourhood_max_against_a_loop_over_the_adjacency():
    """The crosstalk test's max of J over each UAV and the UAVs it hears, on random graphs with isolated UAVs."""
    from _graphs import random_topologies

    from wingwatch.health import DetectionThreshold

    for rng, topology in random_topologies(seed=0, trials=30, max_agents=25, edges_per_agent=3):
        n = topology.n_agents
        monitor = HealthMonitor(DetectionThreshold(1.0, "peak", 0.0, "test"), 0.1, topology=topology)
        J = rng.normal(size=(3, n))
        A = topology.adjacency
        expected = [[max([J[r, i]] + [J[r, j] for j in range(n) if A[i, j]]) for i in range(n)] for r in range(3)]
        np.testing.assert_array_equal(monitor._neighbourhood_max(J), expected)


class _Acting(HealthMonitor):
    """The health monitor as an active supervisor: the simulator then ends a block at every instant."""

    passive = False


def _monitored_simulation(monitor_class, **health):
    """The shipped paper_wind (flight, wind, health monitor), 40 s, monitored by ``monitor_class``."""
    from wingwatch.health import DetectionThreshold

    scenario = load_scenario("paper_wind").with_overrides(simulation={"duration": 40.0})
    sim = scenario.build()
    source = next(s for s in sim.supervisors if isinstance(s, HealthMonitor))
    # a threshold far below the shipped one (16 in the wind), so that UAVs are detected, degraded and recover
    threshold = DetectionThreshold(1.5, source.threshold.method, source.threshold.window, "test")
    monitor = monitor_class(threshold, source.period, topology=source.topology, **health)
    import dataclasses

    return dataclasses.replace(sim, supervisors=[monitor])


def test_a_passive_monitor_sees_the_same_instants_as_with_a_block_cut_at_each():
    """Long blocks with the instants inside them sampled: the same timeline, events and estimates as cut blocks."""
    passive = _monitored_simulation(HealthMonitor).run(3)
    cut = _monitored_simulation(_Acting).run(3)
    assert HealthMonitor(_threshold(), 0.1).passive and not HealthMonitor(_threshold(), 0.1, accommodate=True).passive
    assert passive.health.shape[0] == 400
    assert {"detection", "recovery"} <= set(passive.event_kind.values.tolist())
    assert {HEALTH_STATES["faulty"], HEALTH_STATES["degraded"]} <= set(np.unique(passive.health.values).tolist())
    for name in ("health", "health_time", "event_time", "event_kind", "event_agent", "event_detail", "f_hat", "x"):
        np.testing.assert_array_equal(passive[name].values, cut[name].values, err_msg=name)


def _threshold():
    from wingwatch.health import DetectionThreshold

    return DetectionThreshold(1.0, "rms", 2.0, "test")


def test_windowed_rms_over_chunks_against_a_direct_window():
    """J over chunks of 1, 7, 30 and 37 samples equals sqrt(mean(f_hat^2)) over the last `window` samples."""

    class View:
        n_runs, n_agents, labels = 2, 3, ("L", "F1", "F2")

        class estimator:
            class model:
                n_faults, B, F = 2, np.eye(2), np.eye(2)

    for window_s, method in ((2.0, "rms"), (0.0, "rms"), (0.2, "rms"), (2.0, "peak")):
        from wingwatch.health import DetectionThreshold

        monitor = HealthMonitor(DetectionThreshold(1.0, method, window_s, "test"), 0.1)
        monitor.reset(View)
        W = max(1, int(round(window_s / 0.1))) if window_s > 0 else 1
        samples = np.random.default_rng(1).normal(size=(75, 2, 3, 2))
        J = np.concatenate([monitor.evaluate(samples[a:b]) for a, b in ((0, 1), (1, 8), (8, 38), (38, 75))])
        for k in range(75):
            window = samples[max(0, k - W + 1):k + 1]
            expected = np.abs(samples[k]) if method == "peak" else np.sqrt(np.mean(window ** 2, axis=0))
            np.testing.assert_allclose(J[k], expected, rtol=1e-14, atol=0)
    from wingwatch.errors import SimulationError

    with pytest.raises(SimulationError, match=r"shape \(P, 2, 3, 2\)"):
        monitor.evaluate(samples[0])  # one sample without its instant axis


class _Recorder(Supervisor):  # a plain passive supervisor, with the default watch()
    passive = True

    def reset(self, view):
        self.times, self.f_hat = [], []

    def update(self, t, view):
        self.times.append(t)
        self.f_hat.append(view.fault_estimate())


def test_default_watch_calls_update_at_every_instant_with_the_sampled_state():
    """Instants at every multiple of the period; f_hat there equals the recorder's f_hat at the same times
    (exactly: supervisors and the recorder compute f_hat the same way)."""
    import dataclasses

    sim = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 12.0}).build()
    recorder = _Recorder()
    ds = dataclasses.replace(sim, supervisors=[recorder], supervisor_period=0.5).run(2)
    np.testing.assert_allclose(recorder.times, 0.5 * np.arange(1, 25), rtol=0, atol=1e-12)
    recorded = ds.f_hat.sel(time=np.array(recorder.times[:-1]), method="nearest").transpose("time", "run", "agent",
                                                                                          "fault").values
    np.testing.assert_array_equal(np.stack(recorder.f_hat[:-1]), recorded)


class _Meddling(Supervisor):
    passive = True

    def update(self, t, view):
        view.depart(t, 0, 1, "test")


def test_a_passive_supervisor_that_acts_is_refused():
    import dataclasses

    from wingwatch.errors import SimulationError

    sim = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 1.0}).build()
    with pytest.raises(SimulationError, match="passive supervisor"):
        dataclasses.replace(sim, supervisors=[_Meddling()]).run()


def test_confirmed_transitions_over_chunks_against_an_instant_by_instant_count():
    """Detections after `confirm` consecutive instants above, recoveries after `confirm` below, carried across calls."""
    from wingwatch.health import _confirm

    rng = np.random.default_rng(11)
    n_instants, n_runs, n_agents, confirm = 200, 3, 5, 3
    level = rng.random((n_instants, n_runs, n_agents))
    above, below = level > 0.45, level < 0.35  # runs of both lengths, never both at once
    departed = np.zeros((n_runs, n_agents), dtype=bool)
    departed[1, 2] = True
    expected_states, expected_transitions = [], []
    count_above, count_below = np.zeros((n_runs, n_agents), int), np.zeros((n_runs, n_agents), int)
    detected = np.zeros((n_runs, n_agents), dtype=bool)
    for k in range(n_instants):
        count_above = np.where(above[k], count_above + 1, 0)
        count_below = np.where(below[k], count_below + 1, 0)
        for run, agent in zip(*np.nonzero((count_above >= confirm) & ~detected & ~departed)):
            detected[run, agent] = True
            expected_transitions.append((k, run, agent, False))
        for run, agent in zip(*np.nonzero((count_below >= confirm) & detected & ~departed)):
            detected[run, agent] = False
            expected_transitions.append((k, run, agent, True))
        expected_states.append(detected.copy())
    carried = [np.zeros((n_runs, n_agents), dtype=np.int64), np.zeros((n_runs, n_agents), dtype=np.int64),
               np.zeros((n_runs, n_agents), dtype=bool)]
    states, transitions, first = [], [], 0
    for size in (1, 7, 50, 2, 140):
        chunk_states, chunk_transitions = _confirm(above[first:first + size], below[first:first + size], confirm,
                                                   departed, *carried)
        states.append(chunk_states)
        transitions += [(first + k, run, agent, recovered) for k, run, agent, recovered in chunk_transitions]
        first += size
    assert first == n_instants and len(expected_transitions) > 20
    assert {recovered for *_, recovered in expected_transitions} == {False, True}
    np.testing.assert_array_equal(np.concatenate(states), np.stack(expected_states))
    assert transitions == expected_transitions
    assert not any(run == 1 and agent == 2 for _, run, agent, _ in transitions)
