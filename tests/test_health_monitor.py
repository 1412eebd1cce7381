"""Health monitor: detection delay, no false alarm, isolation, accommodation."""

import dataclasses
import re
import warnings

import numpy as np
import pytest

from _doc_examples import run_example
from _error_system import mode_by_hand
from wingwatch.errors import DesignError
from wingwatch.formatting import distinct_numbers
from wingwatch.health import HEALTH_STATES, HealthMonitor, RecomputedThresholdWarning
from wingwatch.scenario import UnusedSettingWarning, load_scenario, parse_scenario
from wingwatch.signals import DisturbanceModel
from wingwatch.supervision import Supervisor


def _events(ds, kind):
    return [(float(t), str(a)) for t, a, k in zip(ds.event_time.values, ds.event_agent.values, ds.event_kind.values)
            if k == kind]


def test_detection_of_follower1_step_without_disturbance():
    """Disturbance-free: F1's step at 10 s is detected within confirm x period + window fill, with no alarm before."""
    scenario = load_scenario("paper_no_wind").with_overrides(
        simulation={"duration": 30.0}, disturbances={"damage": {"enabled": False}},
        control={"source": "zero"}, flight=None, health={"enabled": True, "confirm": 3, "period": 0.1})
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
        simulation={"duration": 9.9}, control={"source": "zero"}, flight=None, health={"enabled": True})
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
    start = _events(with_acc, "accommodation")[0][0]  # and never ended: the failure lasts
    instants = _recorded_instants(with_acc)
    law = -(np.linalg.pinv(with_acc["B"].values) @ with_acc["F"].values)[0, 0] * with_acc.f_hat.sel(
        agent="F1", fault="f1").sel(time=instants, method="nearest").values
    np.testing.assert_allclose(with_acc["accommodation"].sel(agent="F1", input="u1")[:instants.size].values,
                               np.where(instants >= start - 1e-9, law, 0.0), rtol=0, atol=1e-12)


def _recorded_instants(ds):
    """The monitor's instants (s) that are record times too: all but the one at the end of the run."""
    return ds.health_time.values[ds.health_time.values <= ds.time.values[-1] + 1e-9]


def test_bad_monitor_settings():
    from wingwatch.health import DetectionThreshold

    threshold = DetectionThreshold(1.0, "rms", 2.0, "test")
    with pytest.raises(DesignError, match="confirm"):
        HealthMonitor(threshold, 0.1, confirm=0)
    with pytest.raises(DesignError, match="crosstalk_fraction"):
        HealthMonitor(threshold, 0.1, crosstalk_fraction=1.5)
    for agents in (1, -2, 2.5, True):
        with pytest.raises(DesignError, match=r"common_cause_agents must be a whole number of UAVs >= 2, or 0 to "
                                              rf"raise no common_cause_suspected event; got {agents!r}"):
            HealthMonitor(threshold, 0.1, common_cause_agents=agents)


@pytest.mark.parametrize("setting, value, message", [
    ("threshold", 1.0, r"HealthMonitor threshold must be a DetectionThreshold \(DetectionThreshold\.from_error_system "
                       r"or \.empirical\), got 1\.0"),
    ("accommodate", "no", r"accommodate must be True or False, got 'no'"),
    ("accommodate", 1, r"accommodate must be True or False, got 1"),
    ("confirm", 2.5, r"confirm must be a whole number of evaluations >= 1, got 2\.5"),
    ("confirm", 0, r"confirm must be a whole number of evaluations >= 1, got 0"),
    ("confirm", True, r"confirm must be a whole number of evaluations >= 1, got True"),
    ("recovery_fraction", "0.5", r"recovery_fraction must be a number in \(0, 1\] \(of J_th\), got '0\.5'"),
    ("recovery_fraction", np.nan, r"recovery_fraction must be a number in \(0, 1\] \(of J_th\), got nan"),
    ("degraded_fraction", 0.0, r"degraded_fraction must be a number in \(0, 1\] \(of J_th\), got 0\.0"),
    ("crosstalk_fraction", "x", r"crosstalk_fraction must be a number in \[0, 1\), got 'x'"),
    ("crosstalk_fraction", 1.0, r"crosstalk_fraction must be a number in \[0, 1\), got 1\.0"),
])
def test_monitor_settings_of_the_wrong_kind_are_refused_at_construction(setting, value, message):
    """accommodate="no" switched accommodation on, confirm=2.5 was taken, a float threshold failed only in run()
    ('float' object has no attribute 'method'), and a fraction given as text raised a bare TypeError of '<'."""
    from wingwatch.health import DetectionThreshold

    threshold = DetectionThreshold(1.0, "rms", 2.0, "test")
    with pytest.raises(DesignError, match=rf"^{message}$"):
        HealthMonitor(**{"threshold": threshold, "period": 0.1, setting: value})
    assert HealthMonitor(threshold, accommodate=np.bool_(True), confirm=np.int64(2)).accommodates  # numpy's stay valid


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


def test_the_crosstalk_bound_against_shortest_walks_through_the_graph():
    """The bound at UAV i is max over j of c ** d x worst_j, d the fewest links (>= 1) by which i hears j,
    over the hops that can matter (c ** d x max(worst) > 1); computed here with scipy's shortest paths."""
    from scipy.sparse.csgraph import shortest_path

    from _graphs import random_topologies
    from wingwatch.health import DetectionThreshold

    c = 0.1
    for rng, topology in random_topologies(seed=1, trials=30, max_agents=20, edges_per_agent=2):
        n = topology.n_agents
        monitor = HealthMonitor(DetectionThreshold(1.0, "peak", 0.0, "test"), 0.1, crosstalk_fraction=c,
                                topology=topology)
        worst = 10.0 ** rng.uniform(-2.0, 4.0, size=(2, n))  # up to 1e4 J_th: up to 4 hops matter
        A = topology.adjacency
        hops = max(1, int(np.ceil(np.log10(worst.max()))))
        paths = shortest_path(A != 0, unweighted=True, directed=True)  # paths[i, j]: links from i to j
        walks = np.array([[min([1 + paths[k, j] for k in range(n) if A[i, k]] + [np.inf]) for j in range(n)]
                          for i in range(n)])  # the fewest links >= 1 by which i hears j
        powers = np.where(walks <= hops, c ** np.minimum(walks, 50), 0.0)
        expected = np.maximum((powers[None] * worst[:, None, :]).max(axis=-1), c * worst)  # c x its own: no matter
        np.testing.assert_allclose(monitor.crosstalk_bound(worst), expected, rtol=1e-12, atol=0)


def test_the_crosstalk_bound_follows_only_the_hops_that_can_matter(monkeypatch):
    """Nothing above J_th: one pass over the graph, as the one-hop rule made (the first multi-hop version
    made N - 1 at every evaluation: minutes for 10,000 UAVs). Largest 2000 J_th, c = 0.1: 4 hops."""
    from wingwatch.health import DetectionThreshold
    from wingwatch.topology import Topology

    monitor = HealthMonitor(DetectionThreshold(1.0, "peak", 0.0, "test"), 0.1,
                            topology=Topology.from_edges(50, [(k, k + 1) for k in range(49)]))
    passes = []
    original = monitor._neighbourhood_max
    monkeypatch.setattr(monitor, "_neighbourhood_max", lambda J, links=None: passes.append(1) or original(J, links))
    worst = np.full((1, 50), 0.5)
    monitor.crosstalk_bound(worst)
    assert len(passes) == 1
    passes.clear()
    worst[0, 10] = 2000.0
    monitor.crosstalk_bound(worst)
    assert len(passes) == 4
    passes.clear()
    worst[0, 20] = np.inf  # a diverged estimate: as far as the finite values reach
    assert monitor.crosstalk_bound(worst)[0, 24] == np.inf and len(passes) == 4


def test_a_large_fault_does_not_get_the_uavs_two_links_away_declared_faulty():
    """A star (L hears F1..F5, each hears L), a fault of 1445 J_th on F2: L shows 13 J_th of it, and F3
    and F5 1.4 and 1.3 J_th (about 10 % of L's). Comparing with their neighbour L alone declared them
    faulty (a user's 6-UAV star with designed gains, a step of 100 on F2); F2's fault reaches them
    through two links, so c ** 2 x 1445 = 14.45 J_th is crosstalk. A second fault of its own, 5 J_th on
    F4 of a line, five links from a fault of 1000 J_th, is still found."""
    from wingwatch.health import DetectionThreshold
    from wingwatch.topology import Topology

    star = Topology.from_edges(6, [(0, k) for k in range(1, 6)])
    monitor = HealthMonitor(DetectionThreshold(1.0, "peak", 0.0, "test"), 0.1, topology=star)
    worst = np.array([[13.0, 0.5, 1445.0, 1.4, 0.9, 1.3]])
    bound = monitor.crosstalk_bound(worst)
    assert ((worst > 1.0) & (worst >= bound)).tolist() == [[False, False, True, False, False, False]]
    np.testing.assert_allclose(bound[0, [3, 5]], 0.01 * 1445.0)  # two links from F2
    one_hop = 0.1 * monitor._neighbourhood_max(worst)  # the rule before: F3 and F5 above it
    assert ((worst > 1.0) & (worst >= one_hop)).tolist() == [[False, False, True, True, False, True]]
    line = Topology.from_edges(6, [(k, k + 1) for k in range(5)])
    monitor = HealthMonitor(DetectionThreshold(1.0, "peak", 0.0, "test"), 0.1, topology=line)
    worst = np.array([[1000.0, 90.0, 9.0, 0.9, 0.1, 5.0]])  # each just below c of the one before
    assert ((worst > 1.0) & (worst >= monitor.crosstalk_bound(worst))).tolist() == [
        [True, False, False, False, False, True]]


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


def test_the_window_is_counted_in_the_simulation_s_supervisor_period():
    """A copy of paper_no_wind evaluated every 0.5 s counted its 2 s window as 2 / 0.1 = 20 evaluations (10 s):
    F1's step at 10 s was detected at 12.0 s. J of the detection, rebuilt from the recorded f_hat at the last
    2 s / 0.5 s = 4 instants, and the instant of the third evaluation in a row above J_th, by hand."""
    import dataclasses
    import re

    sim = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 14.0, "record_dt": 0.1}).build()
    ds = dataclasses.replace(sim, supervisor_period=0.5).run()
    assert np.allclose(np.diff(ds.health_time.values), 0.5)
    j_th = ds.health.attrs["threshold"]
    f_hat = ds.f_hat.sel(agent="F1").values[:, 0]
    instants = np.arange(1, 28) * 0.5  # the monitor's to 13.5 s, all recorded (record_dt = 0.1 s; none at 14 s)
    rows = np.round(instants / 0.1).astype(int)
    J = np.array([np.sqrt(np.mean(f_hat[rows[max(0, k - 3):k + 1]] ** 2)) for k in range(rows.size)])
    above = J > j_th
    third = next(k for k in range(2, above.size) if above[k - 2:k + 1].all())
    ((t, detail),) = [(float(t), str(d)) for t, a, k, d in zip(ds.event_time.values, ds.event_agent.values,
                                                               ds.event_kind.values, ds.event_detail.values)
                      if k == "detection"]
    assert t == pytest.approx(instants[third]) and 10.0 < t < 12.0
    assert float(re.match(r"J = (\S+) ", detail).group(1)) == pytest.approx(J[third], rel=1e-3)


def test_a_monitor_set_for_another_period_or_a_window_of_no_whole_periods_is_refused():
    """HealthMonitor(threshold, period=0.1) in a Simulation called every 0.5 s evaluated a 10 s window silently."""
    import dataclasses

    from wingwatch.errors import ScenarioError
    from wingwatch.health import DetectionThreshold

    sim = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 4.0}).build()
    with pytest.raises(ScenarioError, match=r"^HealthMonitor\.period = 0\.1 s, but the simulation calls its "
                                            r"supervisors every supervisor_period = 0\.5 s"):
        dataclasses.replace(sim, supervisors=[HealthMonitor(_threshold(), period=0.1)], supervisor_period=0.5)
    with pytest.raises(ScenarioError, match=r"the rms window 2 s must be a whole number >= 1 of the evaluation "
                                            r"period, supervisor_period = 0\.3 s"):
        dataclasses.replace(sim, supervisors=[HealthMonitor(_threshold())], supervisor_period=0.3)
    peak = HealthMonitor(DetectionThreshold(1.0, "peak", 0.0, "test"))  # no window: any period
    assert dataclasses.replace(sim, supervisors=[peak], supervisor_period=0.3).supervisor_period == 0.3
    with pytest.raises(DesignError, match="period must be a number of seconds > 0, or None"):
        HealthMonitor(_threshold(), period=0.0)
    from wingwatch.errors import SimulationError

    with pytest.raises(SimulationError, match=r"_ConstructedView gives no period \(s\) to count the RMS window in, "
                                              r"and the monitor has none"):
        HealthMonitor(_threshold()).reset(_ConstructedView())  # driven by hand, without a simulation


def _threshold():
    from wingwatch.health import DetectionThreshold

    return DetectionThreshold(1.0, "rms", 2.0, "test")


def test_windowed_rms_over_chunks_against_a_direct_window():
    """J over chunks of 1, 7, 30 and 37 samples equals sqrt(mean(f_hat^2)) over the last `window` samples."""

    class View:
        n_runs, n_agents, labels = 2, 3, ("L", "F1", "F2")

        class estimator:
            class model:
                n_faults, B, F, fault_names, fault_units = 2, np.eye(2), np.eye(2), ("f1", "f2"), ("", "")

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


# ---------------------------------------------------------------------------
# the documented case (docs/failures.md): paper gains, damage on, J_th = margin x gamma_d x RMS bound
# ---------------------------------------------------------------------------
def _swept_gain(A, B, C) -> float:
    """max over omega of |C (j omega I - A)^-1 B| (one input, one output): a dense grid, then refined.

    No Hamiltonian, no wingwatch call: a log grid to 100 x the fastest pole, and a bounded scalar
    search between the neighbours of the grid's peak.
    """
    import scipy.optimize

    A, B, C = (np.asarray(M, dtype=complex) for M in (A, B, C))
    I = np.eye(A.shape[0])

    def gain(w):
        return float(np.abs(C @ np.linalg.solve(1j * w * I - A, B))[0, 0])

    grid = np.concatenate([[0.0], np.logspace(-3, np.log10(100 * np.abs(np.linalg.eigvals(A)).max()), 6000)])
    values = np.array([gain(w) for w in grid])
    k = int(np.argmax(values))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    best = scipy.optimize.minimize_scalar(lambda w: -gain(w), bounds=(lo, hi), method="bounded",
                                          options={"xatol": 1e-10})
    return max(values.max(), -best.fun)


def test_documented_detection_of_follower1_with_the_damage_disturbance():
    """paper_no_wind, shortened to 20 s (the L and F3 faults start at 20 s, after the last record):
    J_th = 1.2 x gamma_d x 0.5 x 2 / sqrt(3), no alarm before F1's onset at 10 s, then F1 detected
    within a delay bounded below from the window, the period and the confirm count, and isolated."""
    import scipy.signal

    from wingwatch.estimator import ErrorSystem
    from wingwatch.presets import paper_gains, paper_model

    scenario = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 20.0})
    health = scenario.health
    assert (health.margin, health.window, health.period, health.confirm) == (1.2, 2.0, 0.1, 3)
    sim = scenario.build()
    ds = sim.run()

    # the threshold: gamma_d by a frequency sweep over the Laplacian's modes, computed here
    model, gains = paper_model(), paper_gains()
    laplacian = np.diag(sim.topology.adjacency.sum(axis=1)) - sim.topology.adjacency
    modes = [mode_by_hand(model, gains, lam) for lam in np.linalg.eigvalsh(laplacian)]
    gamma_d = max(_swept_gain(A, E1[:, :1], Cf) for A, E1, Cf in modes)
    rms_bound = 0.5 * 2.0 / np.sqrt(3.0)  # scale 0.5 x RMS of rand[-2, 2] (uniform: 2 / sqrt 3)
    j_th = 1.2 * gamma_d * rms_bound
    assert ds.health.attrs["threshold"] == pytest.approx(j_th, rel=1e-6)
    assert ds.health.attrs["threshold"] == pytest.approx(0.60, abs=0.005)  # docs/failures.md: J_th = 0.60

    detections = _events(ds, "detection")
    assert [a for _, a in detections] == ["F1"]  # no alarm before the onset, none for another UAV
    t_detect = detections[0][0]
    health_time = ds.health_time.values
    assert (ds.health.values[health_time < 10.0] < HEALTH_STATES["faulty"]).all()

    # Delay bound. With zero initial errors, e_f of UAV 1 is the stacked error system's response
    # to d (|d| <= 0.5 x 2 = 1: the envelope e^(-3/t) <= 1) plus 2 h(t - 10), h its impulse
    # response from F1's df/dt (the step's derivative is 2 delta). So for t >= 10 + tau,
    #   |f_hat - 2| <= P + eps,  P = sum_j int |h_(1, d_j)| (peak-to-peak bound of UAV 1),
    #   eps = sup_(s >= tau) 2 |h(s)|,
    # and every such sample has |f_hat| >= a = 2 - P - eps. J^2 is the mean of the window's
    # W = window / period squared samples, so J > J_th once m > W (J_th / a)^2 of them are such
    # samples, and stays so; detection follows confirm - 1 evaluations later.
    A, B, C = ErrorSystem(sim.estimator, sim.topology).stacked_matrices()
    t = np.linspace(0.0, 6.0, 60_001)  # the slowest pole, -6.67 1/s, has decayed by e^-40 at 6 s
    h_d = [scipy.signal.impulse((A, B[:, [2 * j]], C[[1]], np.zeros((1, 1))), T=t)[1] for j in range(4)]
    P = sum(float(np.trapezoid(np.abs(h), t)) for h in h_d)
    h_f = np.abs(scipy.signal.impulse((A, B[:, [3]], C[[1]], np.zeros((1, 1))), T=t)[1])
    tail = np.maximum.accumulate((2.0 * h_f)[::-1])[::-1]  # sup over s >= t of 2 |h(s)|
    tau = float(t[np.argmax(tail <= 0.05)])
    a = 2.0 - P - 0.05
    W, period, confirm = 20, 0.1, 3
    m = int(np.floor(W * (j_th / a) ** 2)) + 1
    first = np.ceil((10.0 + tau) / period - 1e-9) * period  # first evaluation with t - 10 >= tau
    bound = first + (m - 1) * period + (confirm - 1) * period
    assert 1.0 < P < 1.2 and tau < 1.0 and m < W  # the bound is not vacuous
    assert 10.0 < t_detect <= bound + 1e-9, (t_detect, bound)
    assert t_detect == pytest.approx(10.3, abs=1e-6)  # docs/failures.md: "detected at 10.3 s"

    isolation = [(str(a), str(d)) for a, k, d in zip(ds.event_agent.values, ds.event_kind.values,
                                                     ds.event_detail.values) if k == "isolation"]
    assert len(isolation) == 1 and isolation[0][0] == "F1"
    assert isolation[0][1].startswith("actuator fault on channel f1 ")


class _ConstructedView:
    """A one-run view that hands the monitor a prescribed f_hat (R = 1, q = 1) and records events."""

    n_runs, n_agents, labels = 1, 4, ("L", "F1", "F2", "F3")

    class estimator:
        class model:
            n_faults, B, F, fault_names, fault_units = 1, np.eye(1), np.eye(1), ("f1",), ("",)

    def __init__(self):
        self.departed = np.zeros((1, 4), dtype=bool)
        self.events, self.current, self.block = [], None, None

    def communication_failed(self):
        return np.zeros((1, 4), dtype=bool)

    def fault_estimate(self):
        return self.current

    def fault_estimates(self):
        return self.block

    def emit(self, t, run, agent, kind, detail=""):
        self.events.append((round(t, 9), self.labels[agent], kind, detail))


def _rules_case():
    """f_hat per UAV (L, F1, F2, F3) over three 1 s phases, J_th = 1 and a one-sample window (J = |f_hat|).

    Graph: the line L - F1 - F2 - F3, so F1 hears L and F2, F3 hears only F2.
    """
    levels = np.array([[0.4, 20.0, 1.5, 1.5],    # 0.1 .. 1.0 s
                       [0.6, 0.85, 0.3, 0.3],    # 1.1 .. 2.0 s
                       [0.3, 0.79, 0.3, 0.3]])   # 2.1 .. 3.0 s
    signs = np.array([1.0, -1.0, 1.0, -1.0])  # J is an RMS: the sign of f_hat does not matter
    f_hat = np.repeat(levels, 10, axis=0) * signs
    times = 0.1 * np.arange(1, 31)
    return times, f_hat


def _expected_rules():
    """The rules of docs/failures.md applied by hand to _rules_case (confirm = 3 evaluations).

    - F1 (J = 20) exceeds J_th from 0.1 s: detected at 0.3 s, isolated on f1.
    - F2 (J = 1.5 > J_th) hears F1 (J = 20): 1.5 < 10 % of 20, crosstalk, not a fault; degraded (> 0.5 J_th).
    - F3 has the same J = 1.5 but hears only F2 (1.5): a fault, detected at 0.3 s.
    - L: 0.4 (nominal), then 0.6 > 0.5 J_th (degraded), then 0.3 (nominal).
    - 1.1 .. 2.0 s: F3 at 0.3 < 0.8 J_th recovers at 1.3 s. F1 at 0.85 is below J_th but not
      below 0.8 J_th: it stays faulty (no recovery), and now F2 (0.3) is nowhere near a detection.
    - from 2.1 s: F1 at 0.79 < 0.8 J_th recovers at 2.3 s; degraded afterwards (0.79 > 0.5).
    """
    nominal, degraded, faulty = HEALTH_STATES["nominal"], HEALTH_STATES["degraded"], HEALTH_STATES["faulty"]
    timeline = np.empty((30, 4), dtype=int)
    timeline[:10, 0], timeline[10:20, 0], timeline[20:, 0] = nominal, degraded, nominal
    timeline[:2, 1], timeline[2:22, 1], timeline[22:, 1] = degraded, faulty, degraded  # 20 > 0.5 before 0.3 s
    timeline[:10, 2], timeline[10:, 2] = degraded, nominal
    timeline[:2, 3], timeline[2:12, 3], timeline[12:, 3] = degraded, faulty, nominal
    kinds = [(0.3, "F1", "detection"), (0.3, "F1", "isolation"), (0.3, "F3", "detection"),
             (0.3, "F3", "isolation"), (1.3, "F3", "recovery"), (2.3, "F1", "recovery")]
    return timeline, kinds


@pytest.mark.parametrize("blocks", [False, True])
def test_crosstalk_recovery_and_degraded_rules_on_a_constructed_residual(blocks):
    """Detection, crosstalk, recovery below 0.8 J_th and degraded above 0.5 J_th, end to end through
    the monitor (update instant by instant, or watch over blocks), against the rules applied by hand."""
    from wingwatch.health import DetectionThreshold
    from wingwatch.topology import Topology

    line = Topology.from_edges(4, [(0, 1), (1, 2), (2, 3)])
    monitor = HealthMonitor(DetectionThreshold(1.0, "rms", 0.1, "test"), 0.1, confirm=3, topology=line)
    view = _ConstructedView()
    monitor.reset(view)
    times, f_hat = _rules_case()
    _feed(monitor, view, times, f_hat, ((0, 7), (7, 8), (8, 30)) if blocks else None)
    timeline, kinds = _expected_rules()
    health = monitor.outputs()["health"]
    np.testing.assert_array_equal(health.values, timeline)
    assert [(t, a, k) for t, a, k, _ in view.events] == kinds
    assert [d for _, a, k, d in view.events if k == "isolation"] == [
        "actuator fault on channel f1 (J / J_th = 20)", "actuator fault on channel f1 (J / J_th = 1.5)"]
    np.testing.assert_allclose(monitor.outputs()["health_time"].values, times, rtol=0, atol=1e-12)


def _feed(monitor, view, times, f_hat, blocks=None):
    """Give ``monitor`` the constructed f_hat (times x agents) at ``times``: one instant at a time (update), or in
    the blocks of rows ``blocks`` gives ((first, stop), ...: watch)."""
    if blocks:
        for a, b in blocks:
            view.block = f_hat[a:b, None, :, None]
            monitor.watch(times[a:b], view)
        return
    for t, sample in zip(times, f_hat):
        view.current = sample[None, :, None]
        monitor.update(float(t), view)


@pytest.mark.parametrize("blocks", [False, True])
def test_a_detection_the_crosstalk_rule_held_says_how_long_and_from_which_uav(blocks):
    """The fixed rule on the line L - F1 - F2 - F3 (J_th = 1, J = |f_hat|): F1 at 300 J_th leaks up to 0.1 ** 2 x
    300 = 3 J_th into F3, two links away; F3 at 2.5 J_th from 0.1 s passes J_th alone at 0.3 s but is held until
    it shows 4 J_th from 0.6 s, and is detected at 0.8 s: held 0.5 s by F1. F1's own detection is not held. In
    blocks, the last held evaluation (0.5 s) is in the block before the detection's."""
    from wingwatch.health import DetectionThreshold
    from wingwatch.topology import Topology

    line = Topology.from_edges(4, [(0, 1), (1, 2), (2, 3)])
    monitor = HealthMonitor(DetectionThreshold(1.0, "rms", 0.1, "test"), 0.1, confirm=3, topology=line)
    view = _ConstructedView()
    monitor.reset(view)
    times = 0.1 * np.arange(1, 11)
    f_hat = np.tile([0.1, 300.0, 0.5, 2.5], (10, 1))
    f_hat[5:, 3] = 4.0
    _feed(monitor, view, times, f_hat, ((0, 5), (5, 10)) if blocks else None)
    assert [(t, a, d) for t, a, k, d in view.events if k == "detection"] == [
        (0.3, "F1", "J = 300 > J_th = 1 (rms, 3 evaluations)"),
        (0.8, "F3", "J = 4 > J_th = 1 (rms, 3 evaluations); held 0.5 s by crosstalk from F1: J had to exceed "
                    "0.01 J_F1")]


def _confirmed_alone_reference(plain, below, times, confirm):
    """Since when the test alone confirmed each UAV (P, R, N), from its definition, UAV by UAV, instant by
    instant: confirmed at the ``confirm``-th instant in a row above J_th (unless already), cleared at the
    ``confirm``-th in a row below the recovery level."""
    out = np.full(plain.shape, np.nan)
    for r in range(plain.shape[1]):
        for a in range(plain.shape[2]):
            above_run = below_run = 0
            since = np.nan
            for k, t in enumerate(times):
                above_run = above_run + 1 if plain[k, r, a] else 0
                below_run = below_run + 1 if below[k, r, a] else 0
                if below_run >= confirm:
                    since = np.nan
                if above_run >= confirm and np.isnan(since):
                    since = t
                out[k, r, a] = since
    return out


@pytest.mark.parametrize("cuts", [(), (1,), (7, 8, 30)])
def test_the_test_alone_s_confirmations_follow_their_definition_across_blocks(cuts):
    """CrosstalkHolds.observe in blocks cut at ``cuts`` gives, for random evaluations of 3 runs of 4 UAVs, the
    instants the definition gives for the whole sequence at once: the counts and instants carry over."""
    from wingwatch.health import CrosstalkHolds

    rng = np.random.default_rng(7)
    times = 0.1 * np.arange(1, 61)
    worst = rng.choice([0.05, 0.5, 2.0], size=(60, 3, 4), p=[0.3, 0.2, 0.5])
    below = worst < 0.1
    expected = _confirmed_alone_reference(worst > 1.0, below, times, 3)
    assert np.isfinite(expected).any() and np.isnan(expected).any()  # some confirmed, some not, at some instant
    holds = CrosstalkHolds(3, 3, 4, ("L", "F1", "F2", "F3"))
    got = []
    for start, end in zip((0,) + cuts, cuts + (60,)):
        holds.observe(times[start:end], worst[start:end], np.zeros((end - start, 3, 4), bool), below[start:end],
                      lambda run, agent: (np.zeros(4), True))
        got.append(holds._block[2])
    np.testing.assert_array_equal(np.concatenate(got), expected)


def test_a_held_detection_names_the_largest_leak_and_counts_the_others_that_matter():
    """Leak gains sum the others' leaks: F1 adds 5 of 6.2 J_th, F2 1 (a tenth or more), F3 0.2 (less): F1 is
    named with its gain, and one other UAV; the fixed rule takes the largest alone and counts none."""
    from wingwatch.health import CrosstalkHolds

    holds = CrosstalkHolds(3, 1, 4, ("L", "F1", "F2", "F3"))
    leaked, gains = np.array([0.0, 5.0, 1.0, 0.2]), np.array([0.0, 0.05, 0.02, 0.01])
    assert holds._source_text(leaked, True, gains) == "F1: J had to exceed 0.05 J_F1 and what 1 other UAV(s) leak"
    assert holds._source_text(leaked, False, gains) == "F1: J had to exceed 0.05 J_F1"


def _recorded_j(ds, window: int) -> np.ndarray:
    """J of every UAV (time, agent) from the recorded f_hat of one run: the RMS of the last ``window`` samples
    (fewer at the start), its largest over the fault channels."""
    squares = ds["f_hat"].values ** 2  # (time, agent, fault)
    sums = np.cumsum(squares, axis=0)
    sums[window:] = sums[window:] - sums[:-window]
    counts = np.minimum(np.arange(1, squares.shape[0] + 1), window)[:, None, None]
    return np.sqrt(sums / counts).max(axis=-1)


@pytest.fixture(scope="module")
def held_by_a_neighbour():
    """multi_fault's designed gains, no wind, F1's step of 100 and F2's of 3 at 10 s, for 14 s: (results, J
    (time, agent) recomputed from the recorded f_hat at the evaluations' instants, those instants (s), J_th,
    the instant F2's J was first above J_th at 3 consecutive evaluations: when the test alone detects it)."""
    base = load_scenario("multi_fault")
    ds = _two_faults("multi_fault", [_step("F1", 100.0, 10.0), _step("F2", 3.0, 10.0)], 14.0,
                     disturbances={**base.disturbances.model_dump(), "wind": {"enabled": False}})
    j_th, period = ds["health"].attrs["threshold"], 0.1
    recorded = ds.isel(time=slice(1, None))  # the record's instants 0.1 s, 0.2 s, ...: the evaluations' (from 0.1 s)
    times = recorded["time"].values
    np.testing.assert_allclose(ds["health_time"].values[:times.size], times, rtol=0, atol=1e-9)
    J = _recorded_j(recorded, round(2.0 / period))  # the default window, 2 s
    above = J[:, 2] > j_th
    confirmed = np.flatnonzero(above[2:] & above[1:-1] & above[:-2]) + 2  # the test alone, 3 evaluations
    return ds, J, times, j_th, float(times[confirmed[0]])


def _detection_events(ds) -> dict[str, tuple[float, str]]:
    """Agent -> (time, detail) of its detection event (the last, if several)."""
    return {agent: (t, detail) for t, agent, kind, detail in zip(
        ds.event_time.values.tolist(), ds.event_agent.values.astype(str), ds.event_kind.values.astype(str),
        ds.event_detail.values.astype(str)) if kind == "detection"}


def test_a_neighbour_s_leak_holds_a_detection_as_long_as_the_recorded_j_says(held_by_a_neighbour):
    """multi_fault's designed gains, no wind: F1's step of 100 and F2's of 3 at 10 s. F2's J passes J_th alone at
    once, but F1's J leaks up to 0.03 of it into F2's estimate: F2 is detected only once its J exceeds that, 2 s
    later. The event says so; the hold, from the first instant F2's recorded J was above J_th at 3 consecutive
    evaluations to the detection, and the leak the rule compared it with, from the recorded J of both."""
    from wingwatch.health import fault_leak_gains

    ds, J, times, j_th, alone = held_by_a_neighbour
    sim = load_scenario("multi_fault").build()
    gain = fault_leak_gains(sim.estimator, sim.topology)[2, 1]  # F1 into F2
    detections = _detection_events(ds)
    t_detect, detail = detections["F2"]
    assert 10.0 < alone < 10.5 and t_detect - alone > 1.0
    k = int(np.argmin(np.abs(times - t_detect)))
    assert J[k - 3, 2] < gain * J[k - 3, 1]  # the last evaluation held: F2's J below what F1's can leak
    assert detail == (f"J = {J[k, 2]:.4g} > J_th = {j_th:.4g} (rms, 3 evaluations); held {t_detect - alone:.3g} s "
                      f"by crosstalk from F1: J had to exceed {gain:.2g} J_F1")
    assert detections["F1"][1] == f"J = {J[int(np.argmin(np.abs(times - detections['F1'][0]))), 1]:.4g} > " \
                                  f"J_th = {j_th:.4g} (rms, 3 evaluations)"


def test_the_detection_metrics_say_how_much_of_the_delay_the_crosstalk_rule_held(held_by_a_neighbour):
    """F2's detection delay of about 2.4 s after its onset at 10 s silently held the 2 s the crosstalk rule held
    it back: crosstalk_hold is that hold, recomputed here from the recorded J and J_th (from the instant the test
    alone would have detected F2 to its detection), and the rest of the delay is the test alone's; F1's detection,
    not held, has none. The printed table shows both."""
    from rich.console import Console

    from wingwatch.cli import _detection_table
    from wingwatch.detection import detection_metrics

    ds, _, _, _, alone = held_by_a_neighbour
    t_detect = _detection_events(ds)["F2"][0]
    metrics = detection_metrics(ds)["agents"]
    assert t_detect - alone > 1.0  # a hold worth the name
    assert metrics["F2"]["crosstalk_hold"] == pytest.approx(t_detect - alone, abs=1e-6)
    assert metrics["F2"]["detection_delay"] - metrics["F2"]["crosstalk_hold"] == pytest.approx(alone - 10.0, abs=1e-6)
    assert metrics["F1"]["detected"] and metrics["F1"]["crosstalk_hold"] == 0.0
    assert np.isnan(metrics["F3"]["crosstalk_hold"]) and not metrics["F3"]["detected"]
    console = Console(width=200, record=True)
    console.print(_detection_table("held", {"detection": detection_metrics(ds)}))
    text = console.export_text()
    (row,) = [line.split() for line in text.splitlines() if line.split()[:2] == ["│", "F2"]]
    assert "held [s]" in text
    assert row[3:6] == [f"{metrics['F2']['detection_delay']:.3g}", "│", f"{t_detect - alone:.3g}"]


def _line_with_a_leaving_f2(faults: list[dict], gains: str) -> dict:
    """L <- F1 <- F2 <- F3 (each hears the one before), F2's transceiver fails at 3 s and F2 leaves: F3 is
    rewired to F1 (lowest_follower)."""
    return {"name": "line", "seed": 1, "simulation": {"duration": 20.0, "dt": 0.01, "record_dt": 0.1},
            "topology": {"n_agents": 4, "edges": [[1, 0], [2, 1], [3, 2]]}, "estimator": {"gains": gains},
            "faults": faults, "disturbances": {"damage": {"enabled": True}},
            "communication_failures": [{"agent": "F2", "kind": "transceiver", "start": 3.0}],
            "reconfiguration": {"on_uncertified": "continue"}, "health": {"enabled": True}}


def test_a_uav_that_left_no_longer_hides_its_former_neighbours_faults():
    """F2's fault of 200 before it leaves; F1's of 2 at 10 s, after: F1 hears no one that is faulty any more,
    and is detected as it is without F2's fault (the crosstalk rule read the starting graph, where F1 heard
    F2's J of 150 J_th, and never detected F1)."""
    f1 = {"agent": "F1", "kind": "step", "amplitude": 2.0, "onset": 10.0}
    f2 = {"agent": "F2", "kind": "step", "amplitude": 200.0, "onset": 2.0}
    times = {}
    for name, faults in (("both", [f2, f1]), ("F1 alone", [f1])):
        ds = parse_scenario(_line_with_a_leaving_f2(faults, "paper")).build().run()
        times[name] = [t for t, agent in _events(ds, "detection") if agent == "F1"]
    assert times["both"] == times["F1 alone"] and len(times["both"]) == 1 and 10.0 < times["both"][0] < 11.0


def test_a_uav_a_rewiring_linked_to_a_faulty_one_is_not_declared_faulty_for_its_crosstalk():
    """F3, rewired to F1 at 3 s, shows about 3 J_th of F1's fault of 20 (designed gains leak): compared with
    F1 over the new link, it is not isolated (on the starting graph F1 was two links away, and F3 was)."""
    ds = parse_scenario(_line_with_a_leaving_f2([{"agent": "F1", "kind": "step", "amplitude": 20.0,
                                                  "onset": 10.0}], "design")).build().run()
    assert "new links: F3-F1" in " ".join(ds.event_detail.values.astype(str))
    assert [agent for _, agent in _events(ds, "isolation")] == ["F1"]


def test_the_neighbourhood_maximum_reads_each_runs_links():
    """Two runs of a 3-UAV ring, run 1 with the link F1 hears F2 down: against a numpy loop over the runs."""
    from wingwatch.health import DetectionThreshold
    from wingwatch.topology import Topology

    ring = Topology.from_edges(3, [(0, 1), (1, 2), (2, 0)], directed=True)  # i hears the next
    gamma = ring.adjacency_sparse
    linked = np.ones((2, gamma.indices.size), dtype=bool)
    linked[1, gamma.indptr[1]:gamma.indptr[2]] = False  # F1 hears nobody in run 1
    monitor = HealthMonitor(DetectionThreshold(1.0, "peak", 0.0, "test"), 0.1, topology=ring)
    J = np.random.default_rng(0).random((4, 2, 3))  # (instants, runs, UAVs)
    got = monitor._neighbourhood_max(J, (gamma.indptr.astype(np.int64), gamma.indices.astype(np.int64), linked))
    expected = J.copy()
    for r in range(2):
        for i in range(3):
            for position in range(gamma.indptr[i], gamma.indptr[i + 1]):
                if linked[r, position]:
                    expected[:, r, i] = np.maximum(expected[:, r, i], J[:, r, gamma.indices[position]])
    np.testing.assert_array_equal(got, expected)
    assert (got[:, 1, 1] == J[:, 1, 1]).all() and (got[:, 0, 1] == np.maximum(J[:, 0, 1], J[:, 0, 2])).all()


@pytest.mark.parametrize("monitor_class", [HealthMonitor, _Acting])
def test_supervisor_instants_are_the_decimal_multiples_of_the_period(monitor_class):
    """Instant k is the float nearest to k x 0.1 s (0.3, not 3 x 0.1 = 0.30000000000000004), in long blocks
    (passive) and in blocks cut at every instant (acting); as many instants as periods in the run, as before."""
    import dataclasses
    from fractions import Fraction

    from wingwatch.health import DetectionThreshold

    sim = load_scenario("paper_no_wind").with_overrides(
        simulation={"duration": 12.0, "dt": 0.01}, control={"source": "zero"}, flight=None,
        disturbances={"damage": {"enabled": False}}, health={"enabled": True, "period": 0.1}).build()
    monitor = monitor_class(DetectionThreshold(0.5, "rms", 1.0, "test"), 0.1, topology=sim.topology)
    ds = dataclasses.replace(sim, supervisors=[monitor]).run()
    exact = [float(Fraction(k) * Fraction("0.1")) for k in range(1, 121)]
    assert 3 * 0.1 != exact[2]  # the noise the instants carried
    assert ds.health_time.values.tolist() == exact
    detected = ds.event_time.values[ds.event_kind.values == "detection"].tolist()
    assert detected and all(t in exact for t in detected)


def _unflown_fault_case(faults, accommodate: bool):
    """multi_fault (F = B, flight source) without its actuator and radio failures, 30 s, with ``faults``."""
    base = load_scenario("multi_fault")
    scenario = base.with_overrides(faults=faults, actuator_failures=[], communication_failures=[],
                                   health={**base.health.model_dump(), "accommodate": accommodate},
                                   simulation={**base.simulation.model_dump(), "duration": 30.0})
    return scenario


def test_an_additive_fault_the_flight_does_not_feel_is_not_accommodated():
    """Under a flight source an additive fault never reaches the aircraft (docs/flight.md section 6): correcting
    F1's flight command by B^+ F f_hat pushed it 7 m off its slot. F1 is now detected, not accommodated, and flies
    exactly as without any fault; the build names F1 and why."""
    from wingwatch.scenario import UnflownFaultAccommodationWarning

    step = [{"agent": "F1", "kind": "step", "amplitude": 2.0, "onset": 10.0}]
    with pytest.warns(UnflownFaultAccommodationWarning, match=r"additive faults of F1 \(faults\[0\]\)"):
        faulty = _unflown_fault_case(step, True).build().run()
    calm = _unflown_fault_case([], True).build().run()
    assert [a for _, a in _events(faulty, "detection")] == ["F1"]
    assert _events(faulty, "accommodation") == []
    for axis in ("pos_x", "pos_y"):  # the flown positions, as without the fault
        np.testing.assert_allclose(faulty[axis].sel(agent="F1").values, calm[axis].sel(agent="F1").values,
                                   rtol=0, atol=1e-6)


def test_only_the_uavs_without_additive_faults_are_compensable_under_a_flight_source():
    """An actuator failure acts on the flown input and stays accommodated; a UAV with an additive fault does not,
    and under the zero source (where eq. 3 is the plant F f acts on) every UAV stays compensable."""
    import warnings

    from wingwatch.scenario import UnflownFaultAccommodationWarning

    base = load_scenario("multi_fault")
    mixed = base.with_overrides(faults=[{"agent": "F2", "kind": "step", "amplitude": 1.0, "onset": 10.0}])
    with pytest.warns(UnflownFaultAccommodationWarning, match=r"F2 \(faults\[0\]\)"):
        monitor = mixed.build().supervisors[0]
    np.testing.assert_array_equal(monitor.compensable, [True, True, False, True])
    assert not monitor.passive
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnflownFaultAccommodationWarning)
        assert base.build().supervisors[0].compensable is None  # its actuator failure alone: every UAV
        zero = mixed.with_overrides(control={"source": "zero"}, flight=None, collisions=None)
        assert zero.build().supervisors[0].compensable is None


def test_a_monitor_that_may_compensate_no_uav_is_passive():
    from wingwatch.health import DetectionThreshold

    threshold = DetectionThreshold(1.0, "rms", 2.0, "test")
    assert HealthMonitor(threshold, 0.1, accommodate=True, compensable=np.zeros(4, bool)).passive
    assert not HealthMonitor(threshold, 0.1, accommodate=True, compensable=np.eye(4, dtype=bool)[1]).passive
    with pytest.raises(DesignError, match="one bool per UAV"):
        HealthMonitor(threshold, 0.1, accommodate=True, compensable=np.zeros((2, 2), bool))


def _two_faults(name: str, faults: list[dict], duration: float, **overrides):
    """Scenario ``name`` with only ``faults`` (no actuator or radio failures, no accommodation) for ``duration`` s,
    run once."""
    base = load_scenario(name)
    scenario = base.with_overrides(faults=faults, actuator_failures=[], communication_failures=[],
                                   health={**base.health.model_dump(), "accommodate": False},
                                   simulation={**base.simulation.model_dump(), "duration": duration}, **overrides)
    return scenario.build().run()


def _step(agent: str, amplitude: float, onset: float) -> dict:
    return {"agent": agent, "kind": "step", "amplitude": amplitude, "onset": onset}


def test_the_paper_gains_leak_nothing_so_a_large_neighbouring_fault_masks_no_fault():
    """K2 C = 0 (the paper's gains): no estimate hears another's fault, so F2's step of 1.5 is detected beside F1's
    of 20 (the fixed 10 % allowance took 2 J_th of F1's 33 J_th as crosstalk and never detected F2)."""
    from wingwatch.health import fault_leak_gains

    sim = load_scenario("paper_no_wind").build()
    assert not sim.estimator.couples_estimators
    assert not fault_leak_gains(sim.estimator, sim.topology).any()
    ds = _two_faults("paper_no_wind", [_step("F1", 20.0, 10.0), _step("F2", 1.5, 10.0)], 20.0)
    assert sorted(agent for _, agent in _events(ds, "detection")) == ["F1", "F2"]


def test_the_leak_gains_bound_a_simulated_leak_and_match_an_impulse_response_by_scipy():
    """Designed gains (multi_fault): the leak of F1's step of 10 into the other estimates, simulated without any
    disturbance, stays below 10 x their leak gains; the gains are the L1 norms of the impulse responses of
    s G_ij(s), here from scipy.signal (another integration)."""
    import scipy.signal

    from wingwatch.estimator import ErrorSystem
    from wingwatch.health import fault_leak_gains

    sim = load_scenario("multi_fault").build()
    gains = fault_leak_gains(sim.estimator, sim.topology)
    A, B, C = ErrorSystem(sim.estimator, sim.topology).stacked_matrices(inputs=slice(1, 2))
    times = np.linspace(0.0, 40.0, 400001)
    _, response = scipy.signal.impulse((A, B[:, 1:2], C @ A, np.zeros((4, 1))), T=times)
    np.testing.assert_allclose(gains[[0, 2, 3], 1], np.trapezoid(np.abs(response), times, axis=0)[[0, 2, 3]],
                               rtol=1e-3)
    assert np.all(np.diag(gains) == 0)
    ds = _two_faults("multi_fault", [_step("F1", 10.0, 10.0)], 25.0, disturbances={})
    leak = np.abs(ds.f_hat.isel(fault=0).sel(agent=["L", "F2", "F3"])).max("time").values
    assert np.all(leak > 0.01) and np.all(leak <= 10.0 * gains[[0, 2, 3], 1])


def test_a_fault_beside_a_large_one_is_detected_with_the_leak_of_the_designed_gains():
    """Designed gains in wind (multi_fault): F2's step of 1.0 (1.1 J_th) beside F1's of 10 (14 J_th) is detected
    (F2 heard F1's fault leak 1.3 %, the fixed allowance took 10 %); F1's step of 100 alone leaks above J_th into
    its neighbours, which the leak gains still explain: only F1 is detected."""
    ds = _two_faults("multi_fault", [_step("F1", 10.0, 20.0), _step("F2", 1.0, 20.0)], 30.0)
    assert sorted(agent for _, agent in _events(ds, "detection")) == ["F1", "F2"]
    ds = _two_faults("multi_fault", [_step("F1", 100.0, 20.0)], 30.0)
    ratio = np.abs(ds.f_hat.isel(fault=0).sel(agent=["L", "F2", "F3"])).max() / ds.health.attrs["threshold"]
    assert ratio > 1.0  # the neighbours' estimates do cross J_th
    assert [agent for _, agent in _events(ds, "detection")] == ["F1"]


def _unit_step_detections(**health) -> list[float]:
    """Detection times of a unit step on F1 at 10 s (paper_no_wind, damage, zero source, 11 s, peak threshold)."""
    base = load_scenario("paper_no_wind")
    scenario = base.with_overrides(faults=[_step("F1", 1.0, 10.0)], control={"source": "zero"}, flight=None,
                                   simulation={**base.simulation.model_dump(), "duration": 11.0},
                                   health={**base.health.model_dump(), "threshold": "peak", "window": None, **health})
    return [t for t, agent in _events(scenario.build().run(), "detection") if agent == "F1"]


def test_a_unit_steps_overshoot_is_caught_by_peak_only_with_confirm_evaluations_inside_it():
    """docs/failures.md: |f_hat| of a unit step is above the peak J_th (1.28) for about 0.055 s of overshoot, less
    than confirm = 3 evaluations at 0.1 s: never detected with the defaults, detected within 0.15 s of the onset
    at period 0.01 s (3 evaluations in 0.03 s)."""
    base = load_scenario("paper_no_wind")
    calm = base.with_overrides(faults=[_step("F1", 1.0, 10.0)], disturbances={"damage": {"enabled": False}},
                               control={"source": "zero"}, flight=None, health=None,
                               simulation={"duration": 10.5, "dt": 0.001, "record_dt": 0.001}).build().run()
    f_hat = calm.f_hat.sel(agent="F1").isel(fault=0)
    threshold = base.with_overrides(health={**base.health.model_dump(), "threshold": "peak", "window": None}).build()
    above = f_hat.time.values[f_hat.values > threshold.supervisors[0].threshold.value]
    assert 0.04 < above.max() - above.min() < 0.1 < 3 * 0.1
    assert _unit_step_detections() == []
    (t,) = _unit_step_detections(period=0.01)[:1]
    assert 10.0 < t < 10.15


@pytest.mark.parametrize("damaged, state", [(False, "faulty"), (True, "left")])
def test_a_collision_shows_in_the_health_timeline_at_the_instant_that_reports_it(damaged, state):
    """Scenario collision without avoidance: F1 and F2 touch at 2.94 s. The first evaluation after the contact
    (3.0 s) shows F1 faulty, or, damaged, gone (left, which supersedes faulty: it leaves at that instant); the
    health monitor acted before the collision supervisor, and showed it one period late (3.1 s)."""
    import copy

    base = load_scenario("collision")
    flight = copy.deepcopy(base.flight)
    flight["collision"]["avoidance_gain"] = 0.0
    ds = base.with_overrides(flight=flight, collisions={**base.collisions.model_dump(), "damaged": damaged},
                             simulation={**base.simulation.model_dump(), "duration": 4.0}).build().run()
    contact = min(t for t, agent in _events(ds, "collision") if agent == "F1")
    times, health = ds.health_time.values, ds.health.sel(agent="F1").values
    first = np.searchsorted(times, contact)  # the first evaluation at or after the contact
    assert 0 < times[first] - contact <= base.health.period + 1e-9
    assert np.all(health[:first] == HEALTH_STATES["nominal"])
    assert health[first] == HEALTH_STATES[state] and np.all(health[first:] == HEALTH_STATES[state])


def _calm_air_monitor_in_the_paper_s_wind(**health):
    """paper_wind for 5 s, 2 runs, without its faults, its monitor's J_th made for the damage alone (the RMS bound
    0.577 of paper_no_wind): the shared wind raises every UAV's J above it."""
    base = load_scenario("paper_wind")
    return base.with_overrides(faults=[], simulation={**base.simulation.model_dump(), "duration": 5.0},
                               health={**base.health.model_dump(), "disturbance_bound": 0.577, **health}
                               ).build().run(2)


def _rows(ds, kinds):
    return [(float(t), int(r), str(a), str(k), str(d)) for t, r, a, k, d in zip(
        ds.event_time.values, ds.event_run.values, ds.event_agent.values, ds.event_kind.values,
        ds.event_detail.values) if k in kinds]


def test_a_shared_wind_s_coincident_alarms_raise_a_common_cause_hint_without_changing_the_alarms():
    """Every UAV alarms at one instant with f_hat of one sign (read from the recorded f_hat): one
    common_cause_suspected event per run names them all (default: 3 of 4 UAVs). With common_cause_agents = 0
    (off) there is none, without a warning, and the per-UAV events are the same."""
    ds = _calm_air_monitor_in_the_paper_s_wind()
    per_uav = ("detection", "isolation", "recovery")
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnusedSettingWarning)
        no_hint = _calm_air_monitor_in_the_paper_s_wind(common_cause_agents=0)
    assert _rows(no_hint, ("common_cause_suspected",)) == []
    assert len(_rows(no_hint, ("detection",))) == 8  # all four UAVs of both runs still alarm, together
    assert _rows(ds, per_uav) == _rows(no_hint, per_uav)
    hints = _rows(ds, ("common_cause_suspected",))
    assert [(r, a) for _, r, a, _, _ in hints] == [(0, "formation"), (1, "formation")]
    for t, run, _, _, detail in hints:
        alarms = [(a, float(np.sign(ds.f_hat.sel(run=run, agent=a).sel(time=at, method="nearest").item())))
                  for at, r, a, k, _ in _rows(ds, ("detection",)) if r == run and t - 2.0 <= at <= t]
        signs = {sign for _, sign in alarms}
        assert len(alarms) == 4 and len(signs) == 1
        assert detail.startswith(f"4 UAVs alarmed within 2 s with {'+' if signs == {1.0} else '-'}f_hat on channel "
                                 "f1 (L, F1, F2, F3): a common cause such as wind is possible")


def test_one_faulty_uav_raises_no_common_cause_hint():
    scenario = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 12.0})
    ds = scenario.build().run()
    assert [a for _, a in _events(ds, "detection")] == ["F1"] and _events(ds, "common_cause_suspected") == []


class _EventList:
    """A view that only records the events emitted to it: (t, run, agent, kind, detail)."""

    def __init__(self):
        self.events = []

    def emit(self, t, run, agent, kind, detail=""):
        self.events.append((t, run, agent, kind, detail))


def test_the_common_cause_watch_groups_alarms_by_window_channel_and_sign_run_by_run():
    """3 UAVs needed within 2 s: alarms of opposite signs, or on another channel, or in another run, or more than
    2 s apart do not add up; a group that fell below 3 as the window slid raises a new hint."""
    from wingwatch.health import CommonCauseWatch

    watch, view = CommonCauseWatch(3, 2.0, 2, ("L", "F1", "F2", "F3", "F4"), ("f1", "f2")), _EventList()
    watch.alarms(1.0, 0, [(0, 0, 1), (1, 0, -1), (2, 1, 1)], view)  # L +f1, F1 -f1, F2 +f2
    watch.alarms(1.5, 1, [(3, 0, 1), (4, 0, 1)], view)  # run 1
    watch.alarms(3.1, 0, [(3, 0, 1), (4, 0, 1)], view)  # L's +f1 is 2.1 s old
    assert view.events == []
    watch.alarms(4.0, 0, [(1, 0, 1)], view)  # F1 +f1 beside F3 and F4
    watch.alarms(4.5, 0, [(2, 0, 1)], view)  # a fourth: the group is still above 3, no new hint
    watch.alarms(9.0, 0, [(0, 0, 1), (1, 0, 1)], view)
    watch.alarms(9.2, 0, [(2, 0, 1)], view)  # the earlier ones are gone: a new group of three
    assert [(t, run, agent, kind) for t, run, agent, kind, _ in view.events] == [
        (4.0, 0, None, "common_cause_suspected"), (9.2, 0, None, "common_cause_suspected")]
    assert view.events[0][4].startswith("3 UAVs alarmed within 2 s with +f_hat on channel f1 (F1, F3, F4)")
    assert "(L, F1, F2)" in view.events[1][4]


def test_a_monitor_told_to_accommodate_where_no_uav_is_compensable_watches_without_error():
    """multi_fault with an additive fault on every UAV under its flight source: no UAV may be compensated, so the
    monitor is passive; it set a compensation at its first detection, which a passive supervisor may not."""
    import warnings

    base = load_scenario("multi_fault")
    faults = [_step(agent, 2.0, 10.0) for agent in ("L", "F1", "F2", "F3")]
    scenario = base.with_overrides(faults=faults, actuator_failures=[], communication_failures=[],
                                   simulation={**base.simulation.model_dump(), "duration": 12.0})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the build names every UAV as not accommodated
        simulation = scenario.build()
    assert simulation.supervisors[0].passive
    ds = simulation.run()
    assert _events(ds, "detection") and _events(ds, "accommodation") == []


def _accommodated_line(accommodate: bool):
    """A two-channel model (B = F = I, inputs in m/s^2) on a line of four UAVs, designed gains, damage, an open-loop
    input (sin t, cos t): F1's f1 decays from 10 at 5 s (exp(-(t - 5))), F2's f2 steps by 5 at 5 s and F2 leaves
    when its transceiver fails at 8 s. Results with the monitor accommodating, or only watching."""
    import dataclasses

    from wingwatch.inputs import SignalInput

    data = {"name": "accommodated", "seed": 5, "simulation": {"duration": 15.0, "dt": 0.01, "record_dt": 0.1},
            "model": {"A": [[-1.0, 0.5], [0.0, -2.0]], "B": [[1.0, 0.0], [0.0, 1.0]], "C": [[1.0, 0.0], [0.0, 1.0]],
                      "E": [[1.0], [1.0]], "F": [[1.0, 0.0], [0.0, 1.0]], "input_units": ["m/s^2", "m/s^2"]},
            "topology": {"family": "line", "n_agents": 4}, "estimator": {"gains": "design"},
            "faults": [{"agent": "F1", "kind": "exponential", "amplitude": 10.0, "rate_constant": 1.0, "onset": 5.0,
                        "time_origin": "onset", "channel": 0}, {**_step("F2", 5.0, 5.0), "channel": 1}],
            "disturbances": {"damage": {"enabled": True}},
            "communication_failures": [{"agent": "F2", "kind": "transceiver", "start": 8.0}],
            "reconfiguration": {"on_uncertified": "continue"}, "health": {"enabled": True, "accommodate": accommodate}}
    simulation = parse_scenario(data).build()
    signal = SignalInput(lambda t: np.stack([np.sin(t), np.cos(t)], axis=-1))
    return dataclasses.replace(simulation, control=signal).run()


@pytest.fixture(scope="module")
def accommodated_line():
    return _accommodated_line(True), _accommodated_line(False)


def test_accommodation_ends_with_its_uav_s_recovery_or_departure(accommodated_line):
    """F1's decaying fault recovers: its accommodation ends at the recovery; F2's ends at the monitor's first
    evaluation after it left (8 s), the first where its command is no longer corrected."""
    ds, _ = accommodated_line
    recoveries = {a: t for t, a in _events(ds, "recovery")}
    assert _events(ds, "accommodation") == _events(ds, "detection") == [(5.5, "F1"), (5.6, "F2")]
    after_departure = ds.health_time.values[ds.health_time.values > float(ds.departure_time.sel(agent="F2"))][0]
    ended = [(float(t), str(a), str(d)) for t, a, k, d in zip(ds.event_time.values, ds.event_agent.values,
                                                              ds.event_kind.values, ds.event_detail.values)
             if k == "accommodation_ended"]
    assert ended == [(pytest.approx(after_departure), "F2", "left the formation"),
                     (recoveries["F1"], "F1", "recovered (J below 0.8 J_th for 3 evaluations)")]


def test_the_recorded_accommodation_is_the_law_and_the_difference_it_makes_to_the_input(accommodated_line):
    """accommodation (health_time, agent, input) is -B^+ F f_hat of the recorded f_hat while a UAV is accommodated
    (from its accommodation event to before its accommodation_ended) and 0 otherwise; it is the difference between
    the commands of the run with accommodation and the run without, instant by instant; its unit is the input's."""
    ds, watched = accommodated_line
    added = ds["accommodation"]
    assert added.dims == ("health_time", "agent", "input") and added.attrs["units"] == "m/s^2"
    assert "accommodation" not in watched
    instants = _recorded_instants(ds)
    added = added[:instants.size]
    f_hat = ds.f_hat.sel(time=instants, method="nearest").transpose("time", "agent", "fault").values
    law = -f_hat @ (np.linalg.pinv(ds["B"].values) @ ds["F"].values).T
    spans = {a: [t, np.inf] for t, a in _events(ds, "accommodation")}
    for t, a in _events(ds, "accommodation_ended"):
        spans[a][1] = t
    for i, agent in enumerate(ds.agent.values.tolist()):
        start, end = spans.get(agent, (np.inf, np.inf))
        on = (instants >= start - 1e-9) & (instants < end - 1e-9)
        np.testing.assert_allclose(added.values[:, i], np.where(on[:, None], law[:, i], 0.0), rtol=0, atol=1e-12)
    assert np.abs(added.sel(agent=["F1", "F2"])).max() > 1.0
    difference = (ds.u_cmd - watched.u_cmd).sel(time=instants, method="nearest").transpose("time", "agent", "input")
    np.testing.assert_allclose(difference.values, added.values, rtol=0, atol=1e-12)


def _designed(scenario):
    return scenario.with_overrides(estimator={"gains": "design"})


def test_a_copy_with_other_gains_or_graph_gets_their_threshold_and_leaves_the_original_alone():
    """dataclasses.replace(sim, estimator=...) or topology=...: J_th and its explanation are those of a scenario
    built with the new gains or graph; the original simulation's monitor is unchanged (it was shared before)."""
    import dataclasses

    from wingwatch.estimator import IntermediateEstimator

    base = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 2.0}, faults=[])
    sim = base.build()
    before = sim.supervisors[0].threshold
    designed = _designed(base).build()
    with warnings.catch_warnings():  # the documented way to compare estimators: recomputed without a warning
        warnings.simplefilter("error", RecomputedThresholdWarning)
        other = dataclasses.replace(sim, estimator=IntermediateEstimator(sim.estimator.model,
                                                                         designed.estimator.gains))
    wanted = designed.supervisors[0].threshold
    assert wanted.value < before.value / 5  # the designed gains' gamma_d is far below the printed gains'
    got = other.supervisors[0].threshold
    assert got.value == pytest.approx(wanted.value, rel=1e-9) and got.explanation == wanted.explanation
    assert other.supervisors[0] is not sim.supervisors[0] and sim.supervisors[0].threshold is before
    assert other.run().health.attrs["threshold"] == pytest.approx(wanted.value, rel=1e-9)
    assert sim.run().health.attrs["threshold"] == before.value
    # another starting graph: designed gains on eq. 28's graph moved to Fig. 4's, in a copy too without a word;
    # the same monitor passed by hand to a simulation of theirs says it
    fig4 = _designed(base).with_overrides(topology={"preset": "paper_fig4"}).build()
    said = _recomputed_warning("other gains and another graph", designed.supervisors[0].threshold.value,
                               fig4.supervisors[0].threshold.value)
    with pytest.warns(RecomputedThresholdWarning, match=f"^{re.escape(said)}$"):
        dataclasses.replace(fig4, supervisors=list(designed.supervisors))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RecomputedThresholdWarning)
        moved = dataclasses.replace(designed, topology=fig4.topology,
                                    estimator=IntermediateEstimator(sim.estimator.model, fig4.estimator.gains))
    assert moved.supervisors[0].threshold.value == pytest.approx(fig4.supervisors[0].threshold.value, rel=1e-9)
    assert moved.supervisors[0].topology is fig4.topology and designed.supervisors[0].topology is designed.topology
    same = dataclasses.replace(sim, duration=1.0)  # the same gains and graph: the same monitor
    assert same.supervisors[0] is sim.supervisors[0]


def _sweep_gamma_d(model, gains, eigenvalues, r):
    """max over the modes and a dense frequency grid of the largest singular value of Cf (jw - A_lambda)^-1 E1[:, :r],
    from the matrices assembled by hand: a lower bound of gamma_d, within a fraction of a percent of it."""
    peak = 0.0
    for lam in eigenvalues:
        A_lam, E1, Cf = mode_by_hand(model, gains, lam)
        for w in np.concatenate([[0.0], np.logspace(-2, 3, 4000)]):
            H = Cf @ np.linalg.solve(1j * w * np.eye(A_lam.shape[0]) - A_lam, E1[:, :r])
            peak = max(peak, np.linalg.svd(H, compute_uv=False)[0])
    return peak


def _recomputed_warning(other: str, given: float, used: float) -> str:
    """The RecomputedThresholdWarning of an rms J_th ``given`` computed for ``other`` than the simulation's, which
    supervises with ``used``, written out from the values as the user reads them."""
    before, after = distinct_numbers(given, used)
    return (f"this health monitor's rms detection threshold J_th = {before} was computed for {other} than the "
            f"simulation's; it supervises with J_th = {after}, recomputed for the simulation's gains and graph (a "
            "threshold from their ErrorSystem(estimator, topology) is their own)")


def test_a_monitor_given_a_threshold_of_another_graph_warns_naming_the_old_and_the_new_j_th():
    """A J_th made for eq. 28's graph, given with its monitor to a simulation on a line of 4 UAVs: the
    simulation supervises with the line's J_th (1.2 x gamma_d there, checked by a frequency sweep) and says so;
    on its own graph nothing is said, nor in a copy of that simulation on the line (the README's way to compare
    estimators), which supervises with the same J_th."""
    import dataclasses

    from wingwatch.estimator import ErrorSystem, EstimatorGains, IntermediateEstimator
    from wingwatch.health import DetectionThreshold
    from wingwatch.presets import paper_gains, paper_model
    from wingwatch.signals import DisturbanceModel, FaultSchedule
    from wingwatch.simulate import Simulation
    from wingwatch.topology import Topology

    g = paper_gains()  # K2 = -K1 / 10, K4 = -K3 / 10: gamma_d is the mode of the largest eigenvalue's
    gains = EstimatorGains(g.K1, -0.1 * g.K1, g.K3, -0.1 * g.K3, rho1=g.rho1, rho2=g.rho2, mu=g.mu)
    estimator = IntermediateEstimator(paper_model(), gains)
    both_way = Topology.paper_both_way()  # eigenvalues 0, 2, 4, 4
    line = Topology.from_edges(4, [(1, 0), (2, 1), (3, 2)])  # 0, 2 - sqrt 2, 2, 2 + sqrt 2
    made = DetectionThreshold.from_error_system(ErrorSystem(estimator, both_way), disturbance_bound=1.0)
    swept = 1.2 * _sweep_gamma_d(paper_model(), gains, np.linalg.eigvalsh(line.laplacian()), 1)
    assert swept < 0.95 * made.value  # the graphs' thresholds differ
    with pytest.warns(RecomputedThresholdWarning, match=rf"J_th = {made.value:.4g} was computed for another graph "
                                                        rf"than the simulation's; it supervises with J_th = "
                                                        rf"{swept:.3g}"):
        sim = Simulation(estimator, line, FaultSchedule(4, 1), DisturbanceModel(1), duration=1.0,
                         supervisors=[HealthMonitor(made)])
    assert sim.supervisors[0].threshold.value == pytest.approx(swept, rel=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RecomputedThresholdWarning)
        own = Simulation(estimator, both_way, FaultSchedule(4, 1), DisturbanceModel(1), duration=1.0,
                         supervisors=[HealthMonitor(made)])
        assert own.supervisors[0].threshold is made
    with warnings.catch_warnings():
        warnings.simplefilter("error", RecomputedThresholdWarning)
        copied = dataclasses.replace(own, topology=line)
    assert copied.supervisors[0].threshold.value == pytest.approx(swept, rel=1e-3)


def test_a_monitor_passed_by_hand_to_a_second_simulation_on_another_graph_warns_as_a_fresh_one_does():
    """One HealthMonitor, built for eq. 28's graph and used there, then passed to an unrelated Simulation on a
    line of 4 UAVs: the line's J_th is recomputed and said, with the words and values a monitor new to the line
    gets; the value is that of a threshold computed on the line directly, and within the sweep's 0.1% of
    1.2 x gamma_d there. Before, a monitor that had supervised once was recomputed for any later simulation
    without a word."""
    from wingwatch.estimator import ErrorSystem, EstimatorGains, IntermediateEstimator
    from wingwatch.health import DetectionThreshold
    from wingwatch.presets import paper_gains, paper_model
    from wingwatch.signals import DisturbanceModel, FaultSchedule
    from wingwatch.simulate import Simulation
    from wingwatch.topology import Topology

    g = paper_gains()
    gains = EstimatorGains(g.K1, -0.1 * g.K1, g.K3, -0.1 * g.K3, rho1=g.rho1, rho2=g.rho2, mu=g.mu)
    estimator = IntermediateEstimator(paper_model(), gains)
    both_way = Topology.paper_both_way()
    line = Topology.from_edges(4, [(1, 0), (2, 1), (3, 2)])
    made = DetectionThreshold.from_error_system(ErrorSystem(estimator, both_way), disturbance_bound=1.0)
    on_line = DetectionThreshold.from_error_system(ErrorSystem(estimator, line), disturbance_bound=1.0)
    monitor = HealthMonitor(made)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RecomputedThresholdWarning)
        first = Simulation(estimator, both_way, FaultSchedule(4, 1), DisturbanceModel(1), duration=1.0,
                           supervisors=[monitor])
    assert first.supervisors[0] is monitor
    said = _recomputed_warning("another graph", made.value, on_line.value)
    with pytest.warns(RecomputedThresholdWarning, match=f"^{re.escape(said)}$") as reused:
        second = Simulation(estimator, line, FaultSchedule(4, 1), DisturbanceModel(1), duration=1.0,
                            supervisors=[monitor])
    with pytest.warns(RecomputedThresholdWarning) as fresh:
        Simulation(estimator, line, FaultSchedule(4, 1), DisturbanceModel(1), duration=1.0,
                   supervisors=[HealthMonitor(made)])
    assert [str(w.message) for w in reused] == [str(w.message) for w in fresh]
    assert reused[0].filename == __file__  # the user's line, as for every warning of the package
    used = second.supervisors[0].threshold
    assert used.value == pytest.approx(on_line.value, rel=1e-12) and used.explanation == on_line.explanation
    swept = 1.2 * _sweep_gamma_d(paper_model(), gains, np.linalg.eigvalsh(line.laplacian()), 1)
    assert used.value == pytest.approx(swept, rel=1e-3) and monitor.threshold is made  # the user's left alone


def test_a_copy_with_other_gains_warns_of_an_empirical_threshold_and_the_collision_supervisor_follows():
    import dataclasses

    from wingwatch.collisions import CollisionMonitor
    from wingwatch.estimator import IntermediateEstimator
    from wingwatch.health import DetectionThreshold, StaleThresholdWarning
    from wingwatch.presets import paper_gains

    sim = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 2.0}, faults=[], health=None).build()
    calibrated = DetectionThreshold.empirical(np.full((40, 1, 4, 2), 0.1), 0.1, 1.0, estimator=sim.estimator,
                                              topology=sim.topology)
    monitor = HealthMonitor(calibrated)
    collisions = CollisionMonitor(True, monitor)
    sim = dataclasses.replace(sim, supervisors=[collisions, monitor])
    assert sim.supervisors == [collisions, monitor]  # made for this simulation: kept
    gains = dataclasses.replace(paper_gains(), rho1=0.6, rho2=0.4)
    with pytest.warns(StaleThresholdWarning, match="calibrated on other gains"):
        other = dataclasses.replace(sim, estimator=IntermediateEstimator(sim.estimator.model, gains))
    copied_collisions, copied_monitor = other.supervisors
    assert copied_monitor is not monitor and copied_collisions.health is copied_monitor
    assert collisions.health is monitor and monitor.threshold is calibrated
    assert copied_monitor.threshold.value == calibrated.value
    assert "other gains" in copied_monitor.threshold.explanation


def test_a_python_user_s_monitor_warns_once_of_the_faults_below_its_threshold():
    """Built in Python (no scenario), the monitor's J_th for |d| <= 1 with the paper's gains is 1.2 x 0.8625 =
    1.035 (README.md's gamma_d): F3's step of 0.5 (peak 0.5) and F1's ramp of 0.01 /s from 10 s to 20 s (peak
    0.1) stay below it, L's step of 2 does not, and F2's step from 20 s starts at the end of the run (never acts);
    each is named by its signal, in the order given. Before, only a scenario's build said so."""
    from _error_system import mode_by_hand, swept_norm

    from wingwatch.estimator import ErrorSystem
    from wingwatch.health import BelowThresholdWarning, DetectionThreshold
    from wingwatch.presets import paper_estimator
    from wingwatch.signals import DisturbanceModel, FaultSchedule, Ramp, Step
    from wingwatch.simulate import Simulation
    from wingwatch.topology import Topology

    estimator, topology = paper_estimator(), Topology.paper_both_way()
    threshold = DetectionThreshold.from_error_system(ErrorSystem(estimator, topology), disturbance_bound=1.0)
    # gamma_d by a frequency sweep of each graph mode d -> e_f, assembled by hand from the model (eqs. 14-16)
    r = estimator.model.n_disturbances
    gamma_d = max(swept_norm(A_mode, E1[:, :r], Cf) for A_mode, E1, Cf in
                  (mode_by_hand(estimator.model, estimator.gains, lam) for lam in (0.0, 2.0, 4.0)))
    assert gamma_d == pytest.approx(0.8625, abs=5e-5)  # README.md and docs/design.md: gamma_d = 0.8625
    assert threshold.value == pytest.approx(1.2 * gamma_d * 1.0, rel=1e-6)
    step, ramp = Step(0.5, onset=10.0), Ramp(0.01, onset=10.0)
    faults = FaultSchedule(4, 1, {3: [(0, step)], 0: [(0, Step(2.0, onset=10.0))], 1: [(0, ramp)],
                                  2: [(0, Step(0.1, onset=20.0))]})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        simulation = Simulation(estimator, topology, faults, DisturbanceModel(1), duration=20.0,
                                supervisors=[HealthMonitor(threshold)])
    told = [str(w.message) for w in caught if w.category is BelowThresholdWarning]
    assert told == [f"health: {step!r} (F3, peak |f| 0.5), {ramp!r} (F1, peak |f| 0.1) stay below the detection "
                    f"threshold J_th = {threshold.value:.3g}: such a fault is unlikely to raise an alarm on its own "
                    "(only the estimate's transient overshoot, or the disturbance's share of J, can); "
                    f"{threshold.explanation}"]
    with warnings.catch_warnings(record=True) as caught:  # once per Simulation built: a copy is built anew
        warnings.simplefilter("always")
        dataclasses.replace(simulation, seed=1)
    assert [str(w.message) for w in caught if w.category is BelowThresholdWarning] == told


def test_a_fault_schedule_s_names_must_name_each_signal_of_their_agent():
    from wingwatch.errors import ScenarioError
    from wingwatch.signals import FaultSchedule, Step

    faults = {1: [(0, Step(1.0, onset=1.0)), (0, Step(2.0, onset=2.0))]}
    assert FaultSchedule(4, 1, faults, {1: ["first", "second"]}).signal_names(1) == ["first", "second"]
    assert FaultSchedule(4, 1, faults).signal_names(1) == [repr(Step(1.0, onset=1.0)), repr(Step(2.0, onset=2.0))]
    with pytest.raises(ScenarioError, match=r"names\[1\] must be a list of one name per signal of faults\[1\] \(2\)"):
        FaultSchedule(4, 1, faults, {1: ["first"]})



@pytest.mark.parametrize("method, damage, sine, uniform", [
    ("rms", 0.5 * 2.0 / np.sqrt(3.0), 15.0 / np.sqrt(6.0), np.pi / np.sqrt(3.0)),
    ("peak", 1.0, 15.0, np.pi)])
def test_the_threshold_of_a_phase_gust_leaves_out_the_uniform_speed(method, damage, sine, uniform):
    """paper_wind with gust_form = "phase": J_th = margin x gain x bound of d, the gain (gamma_d or ||h||_1) that of
    the additive form, the bound of d without U(-pi, pi)'s ``uniform`` share (a phase, not a speed): the damage's
    bound, plus 2 + 5 for the static wind, plus the gust's sine term V_dmax rand(-1, 1) sin(...)."""
    base = load_scenario("paper_wind")
    values = {}
    for form in ("additive", "phase"):
        disturbances = base.disturbances.model_dump()
        disturbances["wind"]["gust_form"] = form
        health = {**base.health.model_dump(exclude_unset=True), "threshold": method}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the faults below the threshold: not what is tested here
            sim = base.with_overrides(disturbances=disturbances, health=health).build()
        values[form] = sim.supervisors[0].threshold.value
    phase_bound = damage + 2.0 + 5.0 + sine
    assert values["phase"] / values["additive"] == pytest.approx(phase_bound / (phase_bound + uniform), rel=1e-12)


#: docs/failures.md's gust of amplitude U(1, 2) m/s: |d_w| <= 2, its RMS <= 2 / sqrt(2).
_Gust = run_example("failures.md", "A wind model of your own")["DrydenLikeGust"]


class _UnboundedGust(_Gust):
    def bound(self, method):
        raise NotImplementedError("_UnboundedGust gives no bound")


#: The RMS bound of d with the paper's damage (0.5 x the RMS 2 / sqrt(3) of U(-2, 2)) and _Gust's wind.
GUST_RMS_BOUND = 0.5 * 2.0 / np.sqrt(3.0) + 2.0 / np.sqrt(2.0)


def _in_gust(sim, wind=None):
    return DisturbanceModel(1, damage=sim.disturbances.damage, wind=_Gust() if wind is None else wind)


def test_a_copy_in_another_wind_supervises_with_j_th_of_that_wind_s_bound():
    """dataclasses.replace(sim, disturbances=...) with a wind of the scenario's disturbance_bound = "auto": J_th is
    1.2 x gamma_d (a frequency sweep of the modes) x the new RMS bound of d (the closed form), without a word in
    the copy and with a RecomputedThresholdWarning for the monitor passed by hand; the run and its recorded
    explanation use it. Before, the copy kept the old wind's J_th unsaid."""
    from wingwatch.presets import paper_model

    sim = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 2.0}, faults=[]).build()
    before = sim.supervisors[0].threshold
    swept = 1.2 * _sweep_gamma_d(paper_model(), sim.estimator.gains,
                                 np.linalg.eigvalsh(sim.topology.laplacian()), 1)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RecomputedThresholdWarning)
        gusty = dataclasses.replace(sim, disturbances=_in_gust(sim))
    used = gusty.supervisors[0].threshold
    assert used.value == pytest.approx(swept * GUST_RMS_BOUND, rel=1e-3)
    assert before.value == pytest.approx(swept * 0.5 * 2.0 / np.sqrt(3.0), rel=1e-3)  # the damage's alone
    assert sim.supervisors[0].threshold is before and gusty.supervisors[0] is not sim.supervisors[0]
    ds = gusty.run()
    assert ds.health.attrs["threshold"] == used.value
    assert f"RMS bound {GUST_RMS_BOUND:g} of d" in ds.health.attrs["threshold_explanation"]
    said = (f"J_th = {distinct_numbers(before.value, used.value)[0]} was computed for other disturbances than the "
            "simulation's; it supervises with J_th = ")
    with pytest.warns(RecomputedThresholdWarning, match=re.escape(said)) as caught:
        dataclasses.replace(sim, disturbances=_in_gust(sim), supervisors=list(sim.supervisors))
    (recomputed,) = [str(w.message) for w in caught if issubclass(w.category, RecomputedThresholdWarning)]
    assert f"bound of d is {distinct_numbers(GUST_RMS_BOUND, 0.5 * 2 / np.sqrt(3))[0]}" in recomputed


def test_a_wind_without_a_bound_is_refused_where_j_th_scales_one_and_a_given_bound_is_kept():
    """An "auto" bound cannot be derived for a wind whose bound() raises: the copy is refused, naming the wind and
    what to do, rather than supervise with the old wind's J_th; a bound given in the scenario (a number) is the
    user's and is kept, and an empirical J_th calibrated in the old disturbances is kept with a warning."""
    from wingwatch.errors import ConfigurationError
    from wingwatch.health import DetectionThreshold, StaleThresholdWarning

    base = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 2.0}, faults=[])
    sim = base.build()
    with pytest.raises(ConfigurationError, match=r"rms detection threshold J_th = 0\.5976 scales the rms bound "
                                                 r"0\.5774 of d of other disturbances .*_UnboundedGust gives no "
                                                 r"bound\. Give the wind model a bound\(method\)"):
        dataclasses.replace(sim, disturbances=_in_gust(sim, _UnboundedGust()))
    given = base.with_overrides(health={"disturbance_bound": 1.0}).build()
    for wind in (_Gust(), _UnboundedGust()):
        assert dataclasses.replace(given, disturbances=_in_gust(given, wind)).supervisors[0] is given.supervisors[0]
    calibrated = DetectionThreshold.empirical(np.full((40, 1, 4, 2), 0.1), 0.1, 1.0, estimator=sim.estimator,
                                              topology=sim.topology, disturbances=sim.disturbances)
    own = dataclasses.replace(sim, supervisors=[HealthMonitor(calibrated)])
    assert own.supervisors[0].threshold is calibrated
    with pytest.warns(StaleThresholdWarning, match="calibrated on other disturbances than the simulation's"):
        kept = dataclasses.replace(own, disturbances=_in_gust(sim)).supervisors[0].threshold
    assert kept.value == calibrated.value


def test_after_a_departure_in_another_wind_j_th_is_recomputed_with_that_wind_s_bound():
    """comf_follower2 (the paper's gains) with F2 leaving at 1 s, flown in _Gust: the threshold_updated event of the
    departure goes from 1.2 x gamma_d x the new bound on Fig. 4's graph to the same on eq. 21's, each gamma_d by a
    frequency sweep; before, it scaled the replaced wind's bound."""
    from wingwatch.presets import paper_model
    from wingwatch.topology import Topology

    scenario = load_scenario("comf_follower2").with_overrides(
        simulation={"duration": 3.0}, faults=[],
        communication_failures=[{"agent": "F2", "kind": "transceiver", "start": 1.0}])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = scenario.build()
        ds = dataclasses.replace(sim, disturbances=_in_gust(sim)).run()
    gains = sim.estimator.gains
    after, _ = Topology.paper_fig4().remove_agent("F2")
    levels = [1.2 * GUST_RMS_BOUND * _sweep_gamma_d(paper_model(), gains, np.linalg.eigvalsh(graph.laplacian()), 1)
              for graph in (Topology.paper_fig4(), after)]
    detail = [str(d) for d, k in zip(ds.event_detail.values, ds.event_kind.values) if k == "threshold_updated"]
    assert len(detail) == 1
    old, new = (float(x) for x in re.match(r"J_th ([0-9.e+-]+) -> ([0-9.e+-]+) from", detail[0]).groups())
    assert old == pytest.approx(levels[0], rel=1e-3) and new == pytest.approx(levels[1], rel=1e-3)
    assert f"RMS bound {GUST_RMS_BOUND:g} of d" in detail[0]


def test_multi_fault_in_the_documented_gust_supervises_with_the_j_th_docs_failures_md_gives():
    """docs/failures.md (A wind model of your own): multi_fault's RMS bound of d falls from 11.43 to 1.992 in the
    documented gust, and J_th in the same ratio (the same gains and graph), 0.7155 -> 0.1246."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = load_scenario("multi_fault").build()
    damage = sim.disturbances.damage
    assert damage.low == -2.0 and damage.high == 2.0 and damage.scale == 0.5
    before = sim.supervisors[0].threshold
    used = dataclasses.replace(sim, disturbances=_in_gust(sim)).supervisors[0].threshold
    assert (round(before.disturbance_bound, 2), round(GUST_RMS_BOUND, 3)) == (11.43, 1.992)
    assert used.value == pytest.approx(before.value * GUST_RMS_BOUND / before.disturbance_bound, rel=1e-9)
    assert (round(before.value, 4), round(used.value, 4)) == (0.7155, 0.1246)


def test_an_accommodated_loss_of_effectiveness_recovers_once_its_uav_commands_no_input():
    """docs/failures.md: a loss of effectiveness shows only while its UAV commands input. _accommodated_line's model
    (B = F = I), no additive fault, F1's first actuator at 30 % from 2 s, commanded 2 m/s^2 until 8 s and nothing
    after (a straight leg): the fault the estimator sees, u - u_cmd (recorded), is -0.7 u_cmd, so it vanishes with
    the command; F1 is detected and accommodated while it commands, and its accommodation ends with its recovery
    after 8 s, not at the end of the run."""
    from wingwatch.inputs import SignalInput

    data = {"name": "idle_loss", "seed": 5, "simulation": {"duration": 16.0, "dt": 0.01, "record_dt": 0.1},
            "model": {"A": [[-1.0, 0.5], [0.0, -2.0]], "B": [[1.0, 0.0], [0.0, 1.0]], "C": [[1.0, 0.0], [0.0, 1.0]],
                      "E": [[1.0], [1.0]], "F": [[1.0, 0.0], [0.0, 1.0]], "input_units": ["m/s^2", "m/s^2"]},
            "topology": {"family": "line", "n_agents": 4}, "estimator": {"gains": "design"},
            "actuator_failures": [{"agent": "F1", "kind": "loss_of_effectiveness", "onset": 2.0,
                                   "effectiveness": 0.3, "channel": 0}],
            "disturbances": {"damage": {"enabled": True}}, "health": {"enabled": True, "accommodate": True}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulation = parse_scenario(data).build()
    command = SignalInput(lambda t: np.stack([np.where(t < 8.0, 2.0, 0.0), np.zeros_like(t)], axis=-1))
    ds = dataclasses.replace(simulation, control=command).run()
    f1 = ds.sel(agent="F1")
    seen = (f1.u - f1.u_cmd).values  # the discrepancy through B = F: the fault the estimator tracks
    after_onset = ds.time.values >= 2.0
    np.testing.assert_allclose(seen[after_onset, 0], -0.7 * f1.u_cmd.values[after_onset, 0], atol=1e-12)
    assert np.abs(seen[ds.time.values < 2.0]).max() == 0.0 and np.abs(seen[:, 1]).max() == 0.0
    detected, = [t for t, a in _events(ds, "detection") if a == "F1"]
    ended = [(float(t), str(d)) for t, a, k, d in zip(ds.event_time.values, ds.event_agent.values,
                                                      ds.event_kind.values, ds.event_detail.values)
             if k == "accommodation_ended" and a == "F1"]
    assert 2.0 < detected < 8.0 and len(ended) == 1
    assert 8.0 < ended[0][0] < 16.0 and ended[0][1].startswith("recovered")
    assert np.abs(seen[ds.time.values > ended[0][0]]).max() < 0.8 * ds.health.attrs["threshold"]
