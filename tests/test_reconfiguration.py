"""Leaving the formation: eq. 20 -> eq. 21 in a running simulation, gains re-verified, estimators bounded."""

import math
import re
import warnings

import networkx as nx
import numpy as np
import pytest
import xarray as xr

from wingwatch.comms import CommunicationFailure
from wingwatch.design import SpectrumRegion, synthesize_gains
from wingwatch.errors import ScenarioError, SimulationError, TopologyError
from wingwatch.estimator import IntermediateEstimator
from wingwatch.presets import paper_estimator, paper_model
from wingwatch.reconfigure import (CutOffByDepartureWarning, CutOffByRadioFailureWarning, FormationGraph,
                                   JoinedByRewiringWarning)
from wingwatch.scenario import load_scenario
from wingwatch.signals import DisturbanceModel, FaultSchedule, Step
from wingwatch.simulate import Simulation
from wingwatch.supervision import GainGuard, Supervisor
from wingwatch.topology import Topology

EQ21 = [[0, 1, 0], [1, 0, 1], [0, 1, 0]]


def _events(ds, kind=None):
    rows = zip(ds.event_time.values, ds.event_agent.values.astype(str), ds.event_kind.values.astype(str),
               ds.event_detail.values.astype(str))
    return [(float(t), a, k, d) for t, a, k, d in rows if kind is None or k == kind]


def test_formation_graph_keeps_both_numberings():
    graph = FormationGraph(Topology.paper_fig4())
    added = graph.remove(2)
    assert added == [(3, 1)]  # original numbering: follower 3 links to follower 1
    assert np.array_equal(graph.current.adjacency, EQ21)
    full = graph.full().adjacency
    assert full[2].sum() == 0 and full[:, 2].sum() == 0  # the departed UAV is isolated
    assert full[3, 1] == full[1, 3] == 1 and full[3, 2] == 0
    with pytest.raises(TopologyError, match="agent F2 has already left the formation"):
        graph.remove(2)



def test_on_a_directed_graph_new_links_are_both_ways_and_named_so():
    """A directed chain L -> F1 -> F2 -> F3 loses F2: F3 is linked to F1, in both directions (Topology.remove_agent
    sets both entries, directed or not), so ``F3-F1`` is right where the removed links have a direction."""
    chain = Topology.from_edges(4, [(1, 0), (2, 1), (3, 2)], directed=True)  # (i, j): i receives j
    graph = FormationGraph(chain)
    added = graph.remove(2)
    full = graph.full().adjacency
    assert added == [(3, 1)] and full[3, 1] == full[1, 3] == 1
    assert (graph.added_links, graph.removed_links) == (["F3-F1"], ["F1->F2", "F2->F3"])  # stored alike
    assert graph.describe() == "new links: F3-F1; removed links: F1->F2, F2->F3; 3 UAVs remain: L, F1, F3"


def _fig4_simulation(duration=12.0, **kwargs):
    """Fig. 4's graph, F2's radio lost at 5 s (F3 cut off without rewiring: the warning is tested elsewhere)."""
    faults = FaultSchedule(4, 1, {1: [(0, Step(2.0, 2.0))]})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CutOffByDepartureWarning)
        return Simulation(paper_estimator(), Topology.paper_fig4(), faults, DisturbanceModel(1), duration=duration,
                          dt=0.01, communication=[CommunicationFailure(2, "transceiver", 5.0)], **kwargs)


def test_follower2_leaves_and_the_graph_becomes_eq21():
    ds = _fig4_simulation().run()
    assert ds.departure_time.values.tolist() == [math.inf, math.inf, 5.0, math.inf]
    kinds = [k for _, _, k, _ in _events(ds) if k != "fault_onset"]
    assert kinds == ["link_loss", "departure", "reconfiguration", "gains_reverified"]
    (_, agent, _, detail), = _events(ds, "reconfiguration")
    assert agent == "F2"
    assert detail == "new links: F3-F1; removed links: F2-L, F2-F1, F2-F3; 3 UAVs remain: L, F1, F3"


def test_without_rewiring_the_cut_off_follower_is_named_with_given_gains_as_with_designed_ones():
    """Fig. 4 with rewire = "none": F2 leaves and F3, whose only link was F2, no longer hears the leader. The
    re-verification of the printed gains says so, as still_certified does for designed gains."""
    ds = _fig4_simulation(rewire="none").run()
    (_, _, _, detail), = _events(ds, "gains_reverified")
    assert detail.startswith("warning: agent F3 no longer receives the leader's information; Hurwitz on")
    (_, _, _, detail), = _events(_fig4_simulation().run(), "gains_reverified")
    assert "no longer receive" not in detail  # eq. 21's rewiring keeps F3 reached


def test_every_follower_can_leave_and_the_leader_flies_on_alone():
    """No link is left after the last departure: the distributed term is zero and the leader's estimate goes on."""
    faults = FaultSchedule(4, 1, {0: [(0, Step(2.0, 1.0))]})
    leaving = [CommunicationFailure(agent, "transceiver", start) for agent, start in ((1, 2.0), (2, 2.0), (3, 3.0))]
    ds = Simulation(paper_estimator(), Topology.paper_both_way(), faults, DisturbanceModel(1), duration=8.0,
                    dt=0.01, communication=leaving).run()
    assert ds.departure_time.values.tolist() == [math.inf, 2.0, 2.0, 3.0]
    assert _events(ds, "reconfiguration")[-1][3] == "new links: none; removed links: F3-L; 1 UAV remains: L"
    leader = ds.f_hat.sel(agent="L", fault="f1").values
    assert np.isfinite(ds.f_hat.values).all()
    # No disturbance and zero initial errors: after the step (df/dt = 0) the error decays like
    # exp(alpha t), alpha the slowest pole of the error system on each graph it flies on (the
    # both-way graph, then the leader alone: mode lambda = 0), about -6.67 1/s. 7 s after the onset
    # the transient is below 2 exp(-46) ~ 1e-20; what is left is rounding (as in
    # tests/test_simulate.py::test_step_fault_estimate_converges_exactly).
    from wingwatch.estimator import ErrorSystem

    estimator = paper_estimator()
    alpha = max(ErrorSystem(estimator, Topology.paper_both_way()).spectral_abscissa(),
                ErrorSystem(estimator, eigenvalues=[0.0]).spectral_abscissa())
    last = float(ds.time.values[-1])
    assert 2.0 * np.exp(alpha * (last - 1.0)) < 1e-15
    assert abs(leader[ds.time.values.searchsorted(1.1)] - 2.0) > 1e-2  # a real transient after the onset
    assert abs(leader[-1] - 2.0) < 1e-10  # the estimate of the leader's step fault, to rounding


def _radio_events(communication, duration=10.0):
    faults = FaultSchedule(4, 1)
    ds = Simulation(paper_estimator(), Topology.paper_both_way(), faults, DisturbanceModel(1), duration=duration,
                    dt=0.01, communication=communication).run()
    return [(t, agent, kind) for t, agent, kind, _ in _events(ds) if kind in ("link_loss", "link_restored",
                                                                              "departure")]


def test_a_radio_works_again_only_when_no_failure_of_it_is_left():
    """Overlapping windows 2-6 s and 4-8 s: the transceiver works again at 8 s, not at 6 s; a receiver
    failure ending under a transmitter failure does bring the receiver back."""
    overlapping = [CommunicationFailure(1, "transceiver", 2.0, 6.0), CommunicationFailure(1, "transceiver", 4.0, 8.0)]
    assert _radio_events(overlapping) == [(2.0, "F1", "link_loss"), (4.0, "F1", "link_loss"),
                                          (8.0, "F1", "link_restored")]
    sides = [CommunicationFailure(2, "transmitter", 1.0, 9.0), CommunicationFailure(2, "receiver", 2.0, 3.0)]
    assert _radio_events(sides) == [(1.0, "F2", "link_loss"), (2.0, "F2", "link_loss"),
                                    (3.0, "F2", "link_restored"), (9.0, "F2", "link_restored")]


def test_a_uav_that_has_left_has_no_more_radio_events():
    from wingwatch.errors import UnusedSettingWarning

    left = [CommunicationFailure(1, "transceiver", 2.0), CommunicationFailure(1, "receiver", 5.0, 7.0)]
    with pytest.warns(UnusedSettingWarning, match=r"^communication\[1\] \(F1's receiver from 5 s\) is not used"):
        assert _radio_events(left) == [(2.0, "F1", "link_loss"), (2.0, "F1", "departure")]


def test_rewiring_reads_the_graph_without_the_temporary_radio_failure_and_the_event_says_who_is_cut_off():
    """An 8-UAV line L-F1-...-F7; F3's receiver fails 3-8 s, F6 leaves at 5 s (docs/math.md, Graph).

    Without the failure the leader reaches F5 (L-F1-...-F5), F6's lowest follower neighbour, so F7 links to
    F5; read on the graph in force (F3 hearing no one) F5 would be cut off and F7 linked to the leader. F7
    then hears the leader again only when F3's receiver works, at 8 s, and the events say so meanwhile.
    """
    line = Topology.family("line", 8)
    failures = [CommunicationFailure(3, "receiver", 3.0, 8.0), CommunicationFailure(6, "transceiver", 5.0)]
    with pytest.warns(CutOffByRadioFailureWarning, match=r"F3's receiver failure from 3 s to 8 s .*: agents F4, F5, "
                                                          r"F6, F7 no longer receive the leader's information"):
        sim = Simulation(paper_estimator(), line, FaultSchedule(8, 1), DisturbanceModel(1), duration=9.0, dt=0.01,
                         communication=failures)
    ds = sim.run()
    (_, _, _, detail), = _events(ds, "reconfiguration")
    assert detail.startswith("new links: F7-F5;")
    checks = {t: d for t, _, _, d in _events(ds, "gains_reverified")}
    cut_off = "warning: agents {} no longer receive the leader's information"
    assert checks[3.0].startswith(cut_off.format("F3, F4, F5, F6, F7"))
    assert checks[5.0].startswith(cut_off.format("F3, F4, F5, F7")) and "warning" not in checks[8.0]


def test_the_agents_cut_off_from_the_leader_are_named_as_the_reconfiguration_names_links_with_the_rest_counted():
    """On a line of 20 F1 hears only the leader: with its receiver lost, no follower hears of the leader (a path
    from the leader to each one needs F1's receiver), so 19 agents are cut off; 8 are named, 11 counted."""
    n = 20
    line = Topology.family("line", n)
    failure = CommunicationFailure(1, "receiver", 1.0, 2.0)
    with pytest.warns(CutOffByRadioFailureWarning, match=r"agents F2, F3, F4, F5, F6, F7, F8, F9 and 10 more no "):
        sim = Simulation(paper_estimator(), line, FaultSchedule(n, 1), DisturbanceModel(1), duration=3.0, dt=0.01,
                         communication=[failure])
    ds = sim.run()
    checks = {t: d for t, _, _, d in _events(ds, "gains_reverified")}
    cut_off = [f"F{k}" for k in range(1, n)]
    heard = nx.DiGraph([(j, i) for i, j in zip(*line.adjacency_sparse.nonzero()) if i != 1])  # j -> i: i hears j
    assert sorted(set(range(n)) - nx.descendants(heard, 0) - {0}) == list(range(1, n))  # networkx agrees: 19
    names = ", ".join(cut_off[:FormationGraph.DESCRIBE_LIMIT])
    assert checks[1.0].startswith(f"warning: agents {names} and {n - 1 - FormationGraph.DESCRIBE_LIMIT} more no "
                                  "longer receive the leader's information; ")
    assert "F9" not in checks[1.0].split(";")[0] and "warning" not in checks[2.0]


def test_uncertified_gains_stop_the_run_with_a_message():
    sim = _fig4_simulation()
    sim.gain_guard = GainGuard(sim.estimator, sim.topology, "stop", certified_gamma=0.5)
    with pytest.raises(SimulationError, match="at t = 5 s the estimator gains are no longer certified"):
        sim.run()
    sim.gain_guard = GainGuard(sim.estimator, sim.topology, "continue", certified_gamma=0.5)
    ds = sim.run()
    assert [k for _, _, k, _ in _events(ds, "gains_uncertified")] == ["gains_uncertified"]


def test_designed_gains_flagged_when_the_new_spectrum_leaves_the_certified_interval():
    model = paper_model()
    result = synthesize_gains(model, SpectrumRegion.interval(0.0, 4.0))
    estimator = IntermediateEstimator(model, result.gains)
    guard = GainGuard(estimator, Topology.paper_both_way(), certificate=result)
    inside, reason_inside = guard.check(estimator, [Topology.paper_fig4().remove_agent(2)[0]])
    assert inside and "lie in the certified interval" in reason_inside
    star = Topology.from_edges(6, [(0, k) for k in range(1, 6)])  # eigenvalue 6 > 4
    _, reason = guard.check(estimator, [star])
    assert "outside the certified" in reason


def test_estimators_stay_bounded_through_reconfiguration_with_active_coupling():
    scenario = load_scenario("comf_follower2").with_overrides(estimator={"gains": "design"})
    scenario = scenario.with_overrides(simulation={"duration": 100.0, "dt": 0.01, "record_dt": 0.1})
    ds = scenario.build().run()
    assert np.all(np.isfinite(ds.f_hat.values)) and np.all(np.isfinite(ds.x_hat.values))
    error = np.abs((ds.f - ds.f_hat).sel(agent=["L", "F1", "F3"]).values[..., 0])
    t = ds.time.values
    before = error[(t > 40) & (t < 60)].max()
    after = error[(t > 62) & (t < 100)].max()
    assert after < 2.0 * before  # no growth after the reconfiguration
    assert ds.health.sel(agent="F2").values[-1] == 3  # "left" in the health timeline


def test_collision_scenario_records_the_collision_and_the_departures():
    scenario = load_scenario("collision").with_overrides(simulation={"duration": 20.0, "dt": 0.01, "record_dt": 0.1})
    avoided = scenario.build().run()
    assert _events(avoided, "collision") == []  # avoidance on (the shipped scenario)
    flight = dict(scenario.flight)
    flight["collision"] = dict(flight["collision"], avoidance_gain=0.0)
    ds = scenario.with_overrides(flight=flight).build().run()
    collisions = _events(ds, "collision")
    assert sorted(a for _, a, _, _ in collisions) == ["F1", "F2"]
    t_contact = collisions[0][0]
    departures = _events(ds, "departure")
    assert sorted(a for _, a, _, _ in departures) == ["F1", "F2"]
    assert all(t_contact <= t <= t_contact + 0.1 + 1e-9 for t, _, _, _ in departures)  # next supervisor instant
    assert np.isfinite(ds.departure_time.sel(agent=["F1", "F2"]).values).all()
    assert np.isinf(ds.departure_time.sel(agent=["L", "F3"]).values).all()


def test_collisions_section_needs_flight_detection():
    scenario = load_scenario("collision")
    flight = dict(scenario.flight)
    flight.pop("collision")
    with pytest.raises(ScenarioError, match=r"collisions: contacts are detected by the flight layer"):
        scenario.with_overrides(flight=flight).build()


def test_redesign_policy_replaces_the_gains_and_the_run_goes_on():
    model = paper_model()
    designed = synthesize_gains(model, Topology.paper_fig4())
    calls = []

    def redesign(topologies):
        calls.append([t.labels for t in topologies])
        return synthesize_gains(model, topologies[0]).gains

    sim = _fig4_simulation()
    sim.estimator = IntermediateEstimator(model, designed.gains)
    # a certified gamma below what the gains achieve forces the "uncertified" branch
    sim.gain_guard = GainGuard(sim.estimator, sim.topology, "redesign", certified_gamma=1e-3, redesign=redesign)
    ds = sim.run()
    rows = [(a, k) for _, a, k, _ in _events(ds) if k in ("gains_uncertified", "redesign")]
    assert rows == [("formation", "gains_uncertified"), ("formation", "redesign")]
    assert calls == [[("L", "F1", "F3")]]  # redesigned for the re-indexed eq. 21 graph
    assert np.all(np.isfinite(ds.f_hat.values))


def test_flight_metrics_of_a_departed_uav_cover_its_time_in_formation():
    from wingwatch.flight.metrics import flight_metrics

    ds = load_scenario("comf_follower2").with_overrides(simulation={"duration": 80.0}).build().run()
    assert np.isnan(ds.slot_error_x.sel(agent="F2").values[-1])  # no slot after leaving at 60 s
    metrics = flight_metrics(ds)["agents"]["F2"]
    error = np.hypot(ds.slot_error_x.sel(agent="F2"), ds.slot_error_y.sel(agent="F2")).values
    in_formation = np.isfinite(error)
    assert in_formation[ds.time.values < 60].all()
    assert metrics["slot_rmse_m"] == pytest.approx(float(np.sqrt(np.mean(error[in_formation] ** 2))), rel=1e-9)


def test_gain_guard_computes_its_reference_norm_only_when_first_needed(monkeypatch):
    """Building a simulation does not analyse the nominal error system (minutes at N = 10,000)."""
    import wingwatch.supervision as supervision
    from wingwatch.estimator import ErrorSystem
    from wingwatch.topology import Topology

    calls = []
    real = ErrorSystem.hinf_norm
    monkeypatch.setattr(supervision.ErrorSystem, "hinf_norm", lambda self: calls.append(1) or real(self))
    estimator, topology = paper_estimator(), Topology.paper_both_way()
    guard = supervision.GainGuard(estimator, topology)
    assert calls == []
    assert guard.reference == pytest.approx(real(ErrorSystem(estimator, topology)), rel=1e-12)
    assert guard.reference == guard.reference and len(calls) == 1  # computed once


def test_gain_guard_samples_the_spectrum_interval_of_a_large_graph(monkeypatch):
    """Above DENSE_SPECTRUM_LIMIT agents the guard sweeps [0, lambda_max] instead of every mode; the sweep
    covers the spectrum, so its norm bounds the exact worst mode from above and its abscissa too."""
    import wingwatch.supervision as supervision
    from wingwatch.estimator import ErrorSystem

    nominal = Topology.family("random", 60, mean_degree=4.0, seed=2)
    design = synthesize_gains(paper_model(), nominal)
    estimator = IntermediateEstimator(paper_model(), design.gains)
    after, _ = nominal.remove_agent(17)
    exact = ErrorSystem(estimator, after)
    monkeypatch.setattr(supervision, "DENSE_SPECTRUM_LIMIT", 20)
    hurwitz, abscissa, norm, checked = GainGuard.mode_check(estimator, after)
    lo, hi = after.spectrum_interval()
    assert "points of" in checked and f"{hi:.4g}" in checked
    assert exact.hinf_norm() * (1 - 1e-9) <= norm <= 1.05 * exact.hinf_norm()
    assert hurwitz and exact.spectral_abscissa() - 1e-9 <= abscissa < 0
    ok, reason = GainGuard(estimator, nominal, tolerance=0.5).check(estimator, [after])
    assert ok and "points of" in reason


def test_the_gain_check_of_a_large_graph_sweeps_the_points_verify_gains_checks_on_its_region(monkeypatch):
    """Above DENSE_SPECTRUM_LIMIT agents the check after a reconfiguration (and J_th) takes the sweep verify_gains
    makes of the region holding the spectrum, corners included, and says so in the same words: the interval's
    ends and 62 points evenly spaced between them."""
    import wingwatch.supervision as supervision
    from wingwatch.design import verify_gains

    graph = Topology.family("random", 60, mean_degree=4.0, seed=2)
    monkeypatch.setattr(supervision, "DENSE_SPECTRUM_LIMIT", 20)
    errors, checked = supervision.graph_error_system(paper_estimator(), graph)
    verification = verify_gains(paper_estimator(), SpectrumRegion.from_topology(graph))
    assert checked == verification.checked
    np.testing.assert_array_equal(errors.eigenvalues, verification.eigenvalues)
    top = graph.spectrum_interval()[1]
    assert checked == f"66 points of the interval [0, {top:.6g}] of the eigenvalues of L"  # 2 corners, 64 samples
    np.testing.assert_allclose(np.sort(errors.eigenvalues.real), np.arange(64) * top / 63, rtol=1e-12, atol=0)
    assert not errors.eigenvalues.imag.any()


def test_each_graph_s_error_system_is_built_once_for_the_gain_guard_and_the_health_monitor(monkeypatch):
    """After F2 leaves (2 s), then F3 (3 s), the guard checks the gains on each new graph and the monitor computes
    J_th and its leak gains on it (gains whose distributed term couples the estimators, K2 = 0.2 K1): each error
    system, with its dense spectrum, was built three times per graph (four with the step check; 10 builds in
    this run). Now each graph's is built once in the run, and none for the starting graph, built with the
    simulation. The verdicts, J_th and leak gains are those computed here on error systems of their own."""
    from wingwatch.estimator import ErrorSystem
    from wingwatch.health import fault_leak_gains

    gains = paper_estimator().gains
    coupling = {"gains": "inline", "K1": gains.K1.tolist(), "K2": (0.2 * gains.K1).tolist(),
                "K3": gains.K3.tolist(), "K4": (0.2 * gains.K3).tolist()}
    scenario = load_scenario("comf_follower2").with_overrides(
        simulation={"duration": 4.0}, estimator=coupling, control={"source": "zero"}, flight=None,
        communication_failures=[{"agent": "F2", "kind": "transceiver", "start": 2.0},
                                {"agent": "F3", "kind": "transceiver", "start": 3.0}])
    simulation = scenario.build()
    estimator, monitor = simulation.estimator, simulation.supervisors[0]
    assert estimator.couples_estimators and monitor.topology is not None
    built = []
    real = ErrorSystem.__init__
    monkeypatch.setattr(ErrorSystem, "__init__", lambda errors, estimator, topology=None, **kwargs: built.append(
        topology.labels) or real(errors, estimator, topology, **kwargs))
    ds = simulation.run()
    assert built == [("L", "F1", "F3"), ("L", "F1")]  # the graphs after each departure, once each
    monkeypatch.setattr(ErrorSystem, "__init__", real)
    first = Topology.paper_fig4().remove_agent(2)[0]  # F3 takes F2's links to F1 (eq. 21)
    graphs = [first, first.remove_agent(2)[0]]
    events = {kind: [str(d) for d, k in zip(ds.event_detail.values, ds.event_kind.values.astype(str)) if k == kind]
              for kind in ("gains_reverified", "threshold_updated")}
    guard = GainGuard(estimator, simulation.topology)
    assert events["gains_reverified"] == [guard.check(estimator, [graph])[1] for graph in graphs]
    level = monitor.threshold.on(ErrorSystem(estimator, graphs[0]))  # one window (2 s) after the change
    changed = not math.isclose(level.value, monitor.threshold.value, rel_tol=1e-9)  # the same to rounding: no update
    assert events["threshold_updated"] == ([f"J_th {monitor.threshold.value:.4g} -> {level.value:.4g} from t = 4 s: "
                                            f"{level.explanation}"] if changed else [])
    leak = np.zeros((4, 4))
    leak[:2, :2] = fault_leak_gains(estimator, graphs[1])  # F2 and F3, gone, leak nothing
    np.testing.assert_array_equal(monitor._leaks[0], leak)
    assert leak[0, 1] > 0


def test_the_error_system_cache_keeps_one_per_graph_and_estimator_and_forgets_the_least_recently_used(monkeypatch):
    """The same graph in another Topology object (or with other pinning gains, which eq. 14 does not use) is met
    again; another estimator (a redesign) is not; beyond ``size`` entries the one unused longest is built again."""
    import wingwatch.supervision as supervision

    estimator, redesigned = paper_estimator(), IntermediateEstimator(paper_model(), paper_estimator().gains)
    graphs = {"fig4": Topology.paper_fig4(), "both way": Topology.paper_both_way()}
    names = {id(estimator): "paper", id(redesigned): "redesigned"}
    made = []
    build = supervision.graph_error_system
    monkeypatch.setattr(supervision, "graph_error_system", lambda est, topology: made.append(names[id(est)]) or build(
        est, topology))
    cache = supervision.ErrorSystemCache(size=2)
    errors, checked = cache(estimator, graphs["fig4"])
    assert checked == "every mode" and errors.estimator is estimator and errors.topology is graphs["fig4"]
    again = Topology(graphs["fig4"].adjacency, pinning=[1.0, 1.0, 0.0, 0.0])
    assert cache(estimator, again) == (errors, checked)
    assert cache(redesigned, graphs["fig4"])[0].estimator is redesigned  # a second entry
    assert cache(estimator, graphs["fig4"])[0] is errors  # used last now: (redesigned, fig4) is the oldest
    cache(estimator, graphs["both way"])  # a third entry: (redesigned, fig4) is forgotten
    assert cache(estimator, graphs["fig4"])[0] is errors
    cache(redesigned, graphs["fig4"])
    assert made == ["paper", "redesigned", "paper", "redesigned"]


def _leader_faulty_fig4(**kwargs):
    """Fig. 4 with a step fault on the leader at 2 s as well: the leader has an event of its own."""
    sim = _fig4_simulation(**kwargs)
    sim.faults = FaultSchedule(4, 1, {0: [(0, Step(1.0, 2.0))], 1: [(0, Step(2.0, 2.0))]})
    return sim


def test_a_departure_re_verifies_the_gains_of_the_whole_formation_not_the_leaders(tmp_path):
    """F2 leaves at 5 s: the re-verification is the formation's, in the Dataset and in the written file;
    the leader keeps exactly its own event (the fault onset of the schedule above) and nothing else."""
    from wingwatch.results import write_results
    import xarray as xr

    ds = _leader_faulty_fig4().run()
    path = write_results(ds, tmp_path / "r.nc")
    with xr.open_dataset(path, engine="h5netcdf") as written:  # an independent reader, no normalisation
        for results in (ds, written.load()):
            assert [(t, a) for t, a, _, _ in _events(results, "gains_reverified")] == [(5.0, "formation")]
            assert [(t, k) for t, a, k, _ in _events(results) if a == "L"] == [(2.0, "fault_onset")]


def test_a_uav_labelled_as_the_formation_is_refused():
    fig4 = Topology.paper_fig4()
    for label in ("formation", "Formation", " FORMATION "):
        with pytest.raises(TopologyError, match=rf"labels: {label!r} is too close to 'formation', the name the "
                                                "results give the whole formation"):
            Topology(fig4.adjacency_sparse, fig4.directed, fig4.pinning, ("L", "F1", label, "F3"))
    scenario = load_scenario("paper_no_wind")
    topology = dict(scenario.topology.model_dump(), labels=["L", "F1", "formation", "F3"])
    with pytest.raises(ScenarioError, match=r"^invalid scenario:\n  topology: labels: 'formation' is too close"):
        scenario.with_overrides(topology=topology).build()


def test_results_of_earlier_versions_with_formation_events_under_the_leader_load_and_plot(tmp_path):
    """Files written before the formation had its own event_agent filed gains_reverified, gains_uncertified
    and redesign under the leader ("L"). load_results files them under the formation; the figures read them
    as formation events either way; the leader's own events stay the leader's."""
    import xarray as xr

    from wingwatch import plots
    from wingwatch.results import load_results, write_results
    from wingwatch.supervision import FORMATION_EVENT_KINDS

    sim = _leader_faulty_fig4()
    sim.gain_guard = GainGuard(sim.estimator, sim.topology, "continue", certified_gamma=0.5)
    new = sim.run()
    kinds = new.event_kind.values.astype(str)
    old_agents = np.where(np.isin(kinds, list(FORMATION_EVENT_KINDS)), "L", new.event_agent.values.astype(str))
    old = write_results(new.assign(event_agent=("event", old_agents)), tmp_path / "old.nc")
    loaded = load_results(old)
    assert loaded.event_agent.values.astype(str).tolist() == new.event_agent.values.astype(str).tolist()
    assert [(t, k) for t, a, k, _ in _events(loaded) if a == "L"] == [(2.0, "fault_onset")]
    expected = [(5.0, "F2 link loss, F2 departure, gains uncertified")]
    raw = xr.load_dataset(old)
    onsets = {a: t for t, a, k, _ in _events(new) if k == "fault_onset"}
    assert onsets == {"L": 2.0, "F1": 2.0}
    for results in (new, loaded, raw):
        assert plots.event_times(results) == expected
        fig = plots.plot_faults(results, "f")
        # each panel: its agent's fault onset, and the events at 5 s; the formation's as the formation's
        assert [[float(line.get_xdata()[0]) for line in ax.get_lines() if line.get_label() in ("fault onset", "event")]
                for ax in fig.get_axes()] == [[onsets[agent], 5.0] if agent in onsets else [5.0]
                                              for agent in new.agent.values.astype(str)]
        texts = [text.get_text() for ax in fig.get_axes() for text in ax.texts]
        assert "gains uncertified" in texts and "F2 link loss, departure" in texts


class _LeavesInOneRun(Supervisor):
    """Makes F2 leave at ``t_leave`` in the run with index ``run_index`` only (an active supervisor)."""

    def __init__(self, run_index: int, t_leave: float = 5.0) -> None:
        self.run_index, self.t_leave = run_index, t_leave

    def update(self, t, view):
        if abs(t - self.t_leave) < 1e-9:
            for position in np.flatnonzero(view.run_indices == self.run_index):
                view.depart(t, int(position), 2, "told to leave")


def _parting_simulation(guard_policy=None, run_index=1):
    faults = FaultSchedule(4, 1, {1: [(0, Step(2.0, 2.0))]})
    sim = Simulation(paper_estimator(), Topology.paper_fig4(), faults, DisturbanceModel(1), duration=8.0, dt=0.01,
                     supervisors=[_LeavesInOneRun(run_index)], supervisor_period=0.5)
    if guard_policy is not None:
        model = paper_model()
        designed = synthesize_gains(model, Topology.paper_fig4())
        sim.estimator = IntermediateEstimator(model, designed.gains)
        sim.gain_guard = GainGuard(sim.estimator, sim.topology, guard_policy, certified_gamma=1e-3,
                                   redesign=lambda topologies: synthesize_gains(model, topologies[0]).gains)
    return sim


def _run_rows(ds, run):
    return sorted((float(t), str(a), str(k), str(d)) for t, r, a, k, d in
                  zip(ds.event_time.values, ds.event_run.values, ds.event_agent.values, ds.event_kind.values,
                      ds.event_detail.values) if r == run)


def test_a_departure_in_one_run_of_a_batch_re_verifies_that_run_only_as_if_it_ran_alone():
    sim = _parting_simulation()
    batch = sim.run(3)
    for run in range(3):
        alone = sim.run([run])
        assert _run_rows(batch, run) == _run_rows(alone, run)
        assert np.array_equal(batch.f_hat.sel(run=run).values, alone.f_hat.values)
    checks = [(run, k) for t, run, k in zip(batch.event_time.values, batch.event_run.values,
                                            batch.event_kind.values.astype(str)) if k.startswith("gains_")]
    assert checks == [(1, "gains_reverified")]  # before: one check, filed under run 0 whichever run changed


def test_uncertified_gains_under_stop_name_the_run_whose_graph_changed():
    with pytest.raises(SimulationError, match=r"no longer certified after the reconfiguration \(run 2\)"):
        _parting_simulation("stop", run_index=2).run(3)


def test_a_redesign_for_some_runs_of_a_batch_is_refused_and_each_run_alone_is_redesigned_on_its_own_graph():
    from wingwatch.errors import BatchCouplingError

    sim = _parting_simulation("redesign")
    with pytest.raises(BatchCouplingError, match=r"redesigned for run 1, whose graph now differs"):
        sim.run(2)
    assert [k for _, _, k, _ in _run_rows(sim.run([0]), 0) if k != "fault_onset"] == []
    kinds = [k for _, _, k, _ in _run_rows(sim.run([1]), 1)]
    assert kinds.count("gains_uncertified") == 1 and kinds.count("redesign") == 1


def test_a_campaign_batch_whose_graphs_part_falls_back_to_runs_alone_with_identical_results():
    from wingwatch.campaign.batch import _simulate

    sim = _parting_simulation("redesign")
    chunks, errors = _simulate(sim, np.array([0, 1, 2]))
    assert errors == {} and [chunk.run.values.tolist() for chunk in chunks] == [[0], [1], [2]]
    for chunk in chunks:
        run = int(chunk.run.values[0])
        assert np.array_equal(chunk.f_hat.values[0], sim.run([run]).f_hat.values)


class _LeavesAt(Supervisor):
    """Makes F2 leave at the time ``times[run index]`` (runs without a time keep it)."""

    def __init__(self, times: dict) -> None:
        self.times = times

    def update(self, t, view):
        for position, run in enumerate(view.run_indices):
            if abs(t - self.times.get(int(run), -1.0)) < 1e-9:
                view.depart(t, position, 2, "told to leave")


def test_a_graph_met_again_in_another_run_is_not_checked_again():
    faults = FaultSchedule(4, 1, {1: [(0, Step(2.0, 2.0))]})
    sim = Simulation(paper_estimator(), Topology.paper_fig4(), faults, DisturbanceModel(1), duration=8.0, dt=0.01,
                     supervisors=[_LeavesAt({0: 5.0, 2: 6.5})], supervisor_period=0.5)
    checked = []
    check = sim.gain_guard.check
    sim.gain_guard.check = lambda estimator, topologies, *shared: checked.append(topologies) or check(
        estimator, topologies, *shared)
    ds = sim.run(3)
    assert len(checked) == 1  # run 2 meets at 6.5 s the graph run 0 met at 5 s
    rows = [(float(t), int(r)) for t, r, k in zip(ds.event_time.values, ds.event_run.values,
                                                  ds.event_kind.values.astype(str)) if k == "gains_reverified"]
    assert rows == [(5.0, 0), (6.5, 2)]


def test_departures_of_several_runs_at_one_instant_are_checked_together_and_redesigned_once():
    """F2 leaves at 5 s in both runs: the graphs are the same again once every supervisor has acted, so the batch
    redesigns once, as each run alone does (checking after each departure saw run 1's graph still whole and
    refused the redesign as coupling the runs)."""
    faults = FaultSchedule(4, 1, {1: [(0, Step(2.0, 2.0))]})
    sim = Simulation(paper_estimator(), Topology.paper_fig4(), faults, DisturbanceModel(1), duration=8.0, dt=0.01,
                     supervisors=[_LeavesAt({0: 5.0, 1: 5.0})], supervisor_period=0.5)
    model = paper_model()
    sim.estimator = IntermediateEstimator(model, synthesize_gains(model, Topology.paper_fig4()).gains)
    sim.gain_guard = GainGuard(sim.estimator, sim.topology, "redesign", certified_gamma=1e-3,
                               redesign=lambda topologies: synthesize_gains(model, topologies[0]).gains)
    batch = sim.run(2)
    for run in range(2):
        alone = sim.run([run])
        assert _run_rows(batch, run) == _run_rows(alone, run)
        assert [k for _, _, k, _ in _run_rows(alone, run)].count("redesign") == 1
        np.testing.assert_array_equal(batch.f_hat.sel(run=run).values, alone.f_hat.values)


class _FilesItsOwnRedesign(Supervisor):
    """A user's supervisor that records a "redesign" of its own for F1 at 2 s."""

    def update(self, t, view):
        if abs(t - 2.0) < 1e-9:
            view.emit(t, 0, 1, "redesign", "F1's own controller retuned")


def test_a_file_written_now_keeps_its_events_agents_as_recorded(tmp_path):
    """Only files of earlier versions (whose event_agent does not describe the formation's label) are converted:
    a user's "redesign" of F1 written today reads back as F1's."""
    from wingwatch.results import load_results, write_results

    faults = FaultSchedule(4, 1, {1: [(0, Step(2.0, 2.0))]})
    sim = Simulation(paper_estimator(), Topology.paper_fig4(), faults, DisturbanceModel(1), duration=3.0, dt=0.01,
                     supervisors=[_FilesItsOwnRedesign()], supervisor_period=0.5)
    loaded = load_results(write_results(sim.run(), tmp_path / "now.nc"))
    assert [(t, a) for t, a, k, _ in _events(loaded, "redesign")] == [(2.0, "F1")]


class _ActsOnce(Supervisor):
    """A user's supervisor that calls ``act(t, view)`` once, at 1 s."""

    def __init__(self, act) -> None:
        self.act = act

    def update(self, t, view):
        if abs(t - 1.0) < 1e-9:
            self.act(t, view)


def _acting_once(act) -> Simulation:
    return Simulation(paper_estimator(), Topology.paper_fig4(), FaultSchedule(4, 1), DisturbanceModel(1),
                      duration=2.0, dt=0.01, supervisors=[_ActsOnce(act)], supervisor_period=0.5)


@pytest.mark.parametrize("act, message", [
    (lambda t, view: view.depart(t, 0, -1, "told to leave"),
     r"^SupervisorView\.depart: agent -1 is no UAV index of the formation; use 0\.\.3 \(L\.\.F3\)$"),
    (lambda t, view: view.depart(t, 0, 7, "told to leave"),
     r"^SupervisorView\.depart: agent 7 is no UAV index of the formation; use 0\.\.3 \(L\.\.F3\)$"),
    (lambda t, view: view.depart(t, 0, 1.0, "told to leave"), r"^SupervisorView\.depart: agent 1\.0 is no UAV"),
    (lambda t, view: view.depart(t, 1, 2, "told to leave"),
     r"^SupervisorView\.depart: run 1 is no position in the batch; use 0\.\.0 \(positions, not run indices"),
    (lambda t, view: view.emit(t, 0, 9, "note", "x"),
     r"^SupervisorView\.emit: agent 9 is no UAV index of the formation; use 0\.\.3 \(L\.\.F3\) or None for the "
     r"whole formation$"),
    (lambda t, view: view.emit(t, -1, None, "note", "x"), r"^SupervisorView\.emit: run -1 is no position"),
])
def test_a_supervisor_s_run_or_uav_out_of_the_batch_is_refused_naming_the_method_and_the_range(act, message):
    """-1 wrapped around to F3 ("F3 has already left"), 7 was a bare IndexError, and an event of UAV 9 was kept
    until the event table failed at the end of the run."""
    with pytest.raises(SimulationError, match=message):
        _acting_once(act).run()


def test_an_event_of_the_whole_formation_from_a_supervisor_is_kept():
    ds = _acting_once(lambda t, view: view.emit(t, 0, None, "note", "all well")).run()
    assert [(t, a, d) for t, a, k, d in _events(ds, "note")] == [(1.0, "formation", "all well")]


@pytest.mark.parametrize("values, message", [
    (np.full((1, 4, 2), 0.1), r"^compensation must have shape \(R, N, m\) = \(1, 4, 1\), got \(1, 4, 2\)$"),
    (np.where(np.arange(4)[None, :, None] >= 2, np.nan, 0.0),
     r"^compensation must be finite; it holds 2 non-finite value\(s\) of 4, the first nan for run 0, UAV F2, "
     r"input u1$"),
])
def test_a_compensation_of_the_wrong_shape_or_with_non_finite_values_says_which(values, message):
    """Both said "compensation must be finite with shape (1, 4, 1), got (1, 4, 1)"."""
    with pytest.raises(SimulationError, match=message):
        _acting_once(lambda t, view: view.set_compensation(values)).run()


def test_on_a_directed_graph_the_gain_check_says_gamma_holds_per_mode_and_gives_the_coupled_norm():
    """A directed chain of 6 designed with rho1 = 0.1, rho2 = 5: gamma 0.2687 bounds each mode, while the coupled
    formation's norm is 0.354 (0.345 once F5 has left); the messages said "gamma still holds" and nothing more."""
    from wingwatch.design import DesignOptions, synthesize_gains
    from wingwatch.estimator import ErrorSystem
    from wingwatch.presets import paper_model
    from wingwatch.supervision import GainGuard
    from wingwatch.topology import Topology

    chain = Topology.from_edges(6, [(i + 1, i) for i in range(5)], directed=True)
    design = synthesize_gains(paper_model(), chain, DesignOptions(rho1=0.1, rho2=5.0))
    coupled = ErrorSystem(design.estimator, chain).hinf_norm()
    assert coupled > 1.2 * design.gamma
    assert any(f"above gamma = {design.gamma:.4g}, which therefore holds per mode only" in warning
               for warning in design.verification.warnings)
    reduced, _ = chain.remove_agent(5)
    ok, reason = GainGuard(design.estimator, chain, certificate=design).check(design.estimator, [reduced])
    assert ok and f"gamma = {design.gamma:.6g} per mode (on a directed graph the coupled formation's norm may " \
        "exceed it) still holds" in reason
    assert reason.endswith(f"the coupled formation's H-infinity norm on it is "
                           f"{ErrorSystem(design.estimator, reduced).hinf_norm():.6g}")
    assert f"coupled formation (stacked system, directed graph): |T_wef|_inf = {coupled:.4g}" in \
        ErrorSystem(design.estimator, chain).report()


def test_the_reconfiguration_names_at_most_8_new_links_and_counts_the_rest():
    """A hub F1 with 10 leaves leaves: 10 new links (each leaf to the leader), 8 named, as the removed ones."""
    from wingwatch.reconfigure import FormationGraph
    from wingwatch.topology import Topology

    hub = Topology.from_edges(12, [(0, 1)] + [(1, k) for k in range(2, 12)])
    graph = FormationGraph(hub, "leader")
    added = graph.remove(1)
    text = graph.describe()
    assert len(added) == 10
    assert text.startswith("new links: F2-L, F3-L, F4-L, F5-L, F6-L, F7-L, F8-L, F9-L and 2 more; removed links: ")
    assert "and 3 more; 11 UAVs remain" in text


def test_a_gain_check_without_a_certificate_names_the_starting_graphs_norm_not_a_certified_one():
    """Inline gains have no certificate: their reference is the starting graph's norm ("above the certified"
    was said). The worst mode of the starting graph is lambda = 0 (norm 0.1234); the complete graph of 20 UAVs adds
    the eigenvalue 20, whose norm 0.1245 is above it (each mode's norm by a frequency sweep of the mode assembled
    by hand from the model, eqs. 14-16, not by wingwatch's ErrorSystem)."""
    from _error_system import mode_by_hand, swept_norm

    from wingwatch.design import synthesize_gains
    from wingwatch.presets import paper_model
    from wingwatch.supervision import GainGuard
    from wingwatch.topology import Topology

    estimator = synthesize_gains(paper_model(), Topology.paper_both_way()).estimator
    complete = Topology.family("complete", 20)
    mode_norm = {lam: swept_norm(*mode_by_hand(paper_model(), estimator.gains, lam)) for lam in (0.0, 2.0, 4.0, 20.0)}
    start = max(mode_norm[lam] for lam in np.linalg.eigvalsh(Topology.paper_both_way().laplacian()).round(9))
    assert start == mode_norm[0.0] and mode_norm[20.0] > start  # L's eigenvalues 0, 2, 2, 4; K_20's 0 and 20
    ok, reason = GainGuard(estimator, Topology.paper_both_way(), tolerance=0.0).check(estimator, [complete])
    assert not ok and (f"rose to {mode_norm[20.0]:.4g}, above the starting graph's norm {start:.4g} (+0% allowed)"
                       in reason)
    ok, reason = GainGuard(estimator, Topology.paper_both_way(), tolerance=0.0, certified_gamma=0.1).check(
        estimator, [complete])
    assert not ok and "above the certified gamma 0.1 (+0% allowed)" in reason


class _Calls(Supervisor):
    """An active supervisor that calls ``act(t, view)`` at every instant and records what the view shows."""

    passive = False

    def __init__(self, act=None, outputs=None) -> None:
        self.act, self._outputs, self.seen = act, outputs, {}

    def update(self, t, view):
        self.seen[round(t, 6)] = view.fault_estimate().copy()
        if self.act is not None:
            self.act(t, view)

    def outputs(self):
        return {} if self._outputs is None else self._outputs


def _supervised(supervisor, duration=3.0):
    from wingwatch.signals import ComponentDamage, DisturbanceModel, FaultSchedule, Step
    from wingwatch.simulate import Simulation
    from wingwatch.topology import Topology

    return Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1, {1: [(0, Step(2.0, 1.0))]}),
                      DisturbanceModel(1, damage=ComponentDamage()), duration=duration, seed=3,
                      supervisors=[supervisor], supervisor_period=0.5)


def test_an_active_supervisor_sees_exactly_the_recorded_fault_estimates():
    """The current state was a transposed view, summed in another order: 1.8e-15 off the recorded f_hat."""
    watcher = _Calls()
    ds = _supervised(watcher).run()
    for t in (0.5, 1.0, 1.5, 2.0, 2.5):
        np.testing.assert_array_equal(watcher.seen[t][0], ds.f_hat.sel(time=t).values)


@pytest.mark.parametrize("act, message", [
    (lambda t, view: view.depart(float("nan"), 0, 2, "x"), r"SupervisorView.depart: t must be the instant \(s\)"),
    (lambda t, view: view.depart(t, 0, 0, "x"), r"SupervisorView.depart: the leader \(agent 0\) cannot leave"),
    (lambda t, view: view.emit(float("nan"), 0, 1, "mine"), r"SupervisorView.emit: t must be a finite time"),
    (lambda t, view: view.emit(t, 0, 1, 5, None), r"SupervisorView.emit: kind must be a non-empty string"),
])
def test_a_supervisors_bad_calls_are_refused_naming_the_method(act, message):
    with pytest.raises(SimulationError, match=message):
        _supervised(_Calls(act)).run()


@pytest.mark.parametrize("outputs, message", [
    ({"x": None}, r"_Calls.outputs names x, already in the results: give its outputs names of their own"),
    ({"event_time": None}, r"_Calls.outputs names event_time, already in the results"),
    ([], r"_Calls.outputs must return a dict of name -> xarray.Variable, got list"),
])
def test_a_supervisors_outputs_may_not_replace_the_results(outputs, message):
    """An output named x replaced the recorded plant state without a word."""
    with pytest.raises(SimulationError, match=message):
        _supervised(_Calls(outputs=outputs)).run()


class _PeakLog(Supervisor):
    """A user's passive supervisor: the largest |f_hat| of each UAV at each instant, one (instants, runs, UAVs)
    array in a batch and alone."""

    passive = True

    def reset(self, view):
        self.times, self.peaks = [], []

    def update(self, t, view):
        self.times.append(t)
        self.peaks.append(np.abs(view.fault_estimate()).max(axis=-1))

    def outputs(self):
        return {"peak": xr.Variable(("peak_time", "run", "agent"), np.array(self.peaks)),
                "peak_time": xr.Variable(("peak_time",), np.array(self.times))}


def test_a_supervisors_output_along_run_is_kept_in_a_batch_and_dropped_alone():
    """A run dimension of length 1 in a single-run simulation failed after the whole run, in xarray ("dimension
    'run' already exists as a scalar variable"). The values are those of the recorded f_hat at the instants."""
    alone = _supervised(_PeakLog()).run()
    assert alone.peak.dims == ("peak_time", "agent") and alone.peak_time.size == 6
    recorded = np.abs(alone.f_hat.sel(time=alone.peak_time.values[:-1])).max("fault")  # 3.0 s: after the records
    np.testing.assert_array_equal(alone.peak.values[:-1], recorded.values)
    batch = _supervised(_PeakLog()).run([0, 5])
    assert batch.peak.dims == ("peak_time", "run", "agent")
    np.testing.assert_array_equal(batch.peak.sel(run=0).values, alone.peak.values)


class _BadOutputs(Supervisor):
    """A passive supervisor whose outputs() are ``make()``."""

    passive = True

    def __init__(self, make) -> None:
        self.make = make

    def update(self, t, view):
        pass

    def outputs(self):
        return self.make()


@pytest.mark.parametrize("make, message", [
    (lambda: {"mine": xr.Variable(("run", "agent"), np.zeros((2, 4)))},
     r"_BadOutputs.outputs\(\)\['mine'\] has 2 along 'run', in a single-run simulation: its run dimension must "
     r"have length 1"),
    (lambda: {"mine": xr.Variable(("agent",), np.zeros(3))},
     r"_BadOutputs.outputs\(\)\['mine'\] has 3 along 'agent', where the results have 4"),
    (lambda: {"mine": xr.Variable(("mine_time",), np.zeros(3)), "other": xr.Variable(("mine_time",), np.zeros(2))},
     r"\['other'\] has 2 along 'mine_time', where the results have 3"),
    (lambda: {}["missing"], r"_BadOutputs.outputs raised KeyError: 'missing'"),
])
def test_a_supervisors_refused_outputs_name_it_and_keep_the_finished_run(make, message):
    """The docs promise a long run loses no finished work: the error's partial holds every record and event."""
    with pytest.raises(SimulationError, match=message) as caught:
        _supervised(_BadOutputs(make)).run()
    kept = caught.value.partial.dataset()
    assert kept.time.size == 30 and "mine" not in kept and "other" not in kept
    assert (kept.attrs["simulated_until"], kept.attrs["complete"]) == (3.0, 0)
    assert "fault_onset" in kept.event_kind.values


def test_a_simulation_copied_with_another_graph_gets_a_guard_for_that_graph():
    """dataclasses.replace(sim, topology=...) kept the guard of the first graph, whose reference norm it cached."""
    import dataclasses

    from wingwatch.supervision import GainGuard
    from wingwatch.topology import Topology

    base = _supervised(_Calls())
    base = dataclasses.replace(base, gain_guard=GainGuard(base.estimator, base.topology, "continue", 0.05))
    assert base.gain_guard.for_start(base.estimator, base.topology) is base.gain_guard
    star = Topology.family("star", 4)
    copy = dataclasses.replace(base, topology=star)
    guard = copy.gain_guard
    assert guard is not base.gain_guard and guard.for_start(copy.estimator, star) is guard
    assert (guard.policy, guard.tolerance) == ("continue", 0.05)
    assert base.gain_guard.for_start(base.estimator, base.topology) is base.gain_guard


def test_a_guard_given_other_gains_than_its_design_s_holds_them_to_their_own_norm_not_the_certified_gamma():
    """A designed scenario's guard (certified gamma 0.148) given the printed gains (norm 0.87 on the starting graph)
    held them to that gamma: the first reconfiguration stopped the run for a norm 'above the certified gamma'."""
    from wingwatch.estimator import ErrorSystem

    designed = load_scenario("paper_no_wind").with_overrides(estimator={"gains": "design"}, faults=[],
                                                             simulation={"duration": 2.0}).build()
    guard = designed.gain_guard
    certified = guard.reference
    assert certified == pytest.approx(designed.attrs["design_gamma"])
    printed = paper_estimator()
    other = guard.for_start(printed, designed.topology)
    own = ErrorSystem(printed, designed.topology).hinf_norm()
    assert other.reference == pytest.approx(own, rel=1e-9) and own > 5 * certified
    assert other.check(printed, [designed.topology])[0]  # the starting graph passes against its own norm
    assert guard.reference == certified  # the original guard is unchanged
    moved = guard.for_start(designed.estimator, Topology.paper_fig4())  # the design's gains on another graph
    assert moved.reference == certified


def _redesigned_comf(threshold: str, duration: float, faults):
    """comf_follower2 (F2 leaves at 60 s) with ``faults``, its gains redesigned then for the graph left; also
    the redesigned (gains, graph), once the run has made them."""
    import dataclasses

    base = load_scenario("comf_follower2")
    scenario = base.with_overrides(faults=faults, simulation={**base.simulation.model_dump(), "duration": duration},
                                   health={**base.health.model_dump(), "threshold": threshold,
                                           **({"calibration_runs": 1} if threshold == "empirical" else {})})
    sim = scenario.build()
    made = []

    def redesign(topologies):
        made.append((synthesize_gains(sim.estimator.model, topologies[0]).gains, topologies[0]))
        return made[-1][0]

    guard = GainGuard(sim.estimator, sim.topology, "redesign", certified_gamma=1e-3, redesign=redesign)
    return dataclasses.replace(sim, gain_guard=guard), made


def test_the_threshold_is_recomputed_for_the_redesigned_gains_on_the_new_graph():
    """After the redesign at 60 s the monitor held the old gains' J_th (0.598) while the new gains' was 0.040: F3's
    fault of 10 times that went undetected. J_th is now 1.2 x gamma_d of the new error system x the RMS bound of the
    damage, recomputed here from the new gains and graph, from one window (2 s) after the change, and recorded at
    every evaluation; a step of 0.4 on F3 at 65 s is detected."""
    from wingwatch.estimator import ErrorSystem

    sim, made = _redesigned_comf("rms", 70.0, [{"agent": "F3", "kind": "step", "amplitude": 0.4, "onset": 65.0}])
    old = sim.supervisors[0].threshold.value
    ds = sim.run()
    (gains, graph), = made
    gamma = ErrorSystem(IntermediateEstimator(sim.estimator.model, gains), graph).hinf_norm(inputs=slice(0, 1))
    damage = load_scenario("comf_follower2").disturbances.damage
    rms_bound = damage.scale * math.sqrt((damage.low ** 2 + damage.low * damage.high + damage.high ** 2) / 3)
    new = 1.2 * gamma * rms_bound
    assert new < 0.1 * old
    (t, agent, _, detail), = _events(ds, "threshold_updated")
    assert (t, agent) == (60.0, "formation") and f"{old:.4g} -> {new:.4g} from t = 62 s" in detail
    level, times = ds.health_threshold.values, ds.health_time.values
    assert np.all(level[times < 62.0 - 1e-9] == old)
    np.testing.assert_allclose(level[times >= 62.0 - 1e-9], new, rtol=1e-9)
    assert ds.health.attrs["threshold"] == old and "health_threshold" in ds.health.attrs["threshold_note"]
    assert [(a, t > 65.0) for t, a, _, _ in _events(ds, "detection")] == [("F3", True)]
    from wingwatch import plots

    ax = plots.plot_detection_statistic(ds).get_axes()[0]  # the figure draws the threshold in force
    drawn, = [line for line in ax.get_lines() if line.get_label().startswith("threshold")]
    np.testing.assert_array_equal(drawn.get_ydata(), ds.health_threshold.sel(health_time=drawn.get_xdata()).values)
    assert "recomputed after graph changes" in drawn.get_label()


def test_a_threshold_recomputed_equal_to_rounding_is_no_update(monkeypatch):
    """A J_th recomputed after a graph change that differs from the one in force only in its last digits was
    logged as "J_th 0.5975 -> 0.5975" and recorded as a new threshold."""
    from wingwatch.health import HealthMonitor

    sim, _ = _redesigned_comf("rms", 62.0, [])
    kept = sim.supervisors[0].threshold.value
    rounded = kept * (1 + 4e-16)
    assert rounded != kept  # a different float: the test can fail
    monkeypatch.setattr(HealthMonitor, "_level_on", lambda self, view, topology: (rounded, "the same to rounding"))
    ds = sim.run()
    assert _events(ds, "threshold_updated") == [] and "health_threshold" not in ds


def test_a_threshold_recomputed_a_little_apart_shows_the_change_in_its_event(monkeypatch):
    """A J_th that changed by less than four digits show (collision with avoidance_gain = 0) was logged as
    "J_th 0.001035 -> 0.001035": both are printed to the fewest digits, from four, that tell them apart."""
    from wingwatch.health import HealthMonitor

    sim, _ = _redesigned_comf("rms", 62.0, [])
    kept = sim.supervisors[0].threshold.value
    moved = kept * (1 + 2e-6)
    assert f"{kept:.4g}" == f"{moved:.4g}"  # four digits hide the change: the test can fail
    monkeypatch.setattr(HealthMonitor, "_level_on", lambda self, view, topology: (moved, "a little apart"))
    (_, _, _, detail), = _events(sim.run(), "threshold_updated")
    before, after = re.match(r"J_th (\S+) -> (\S+) from t = 62 s: a little apart$", detail).groups()
    digits = len(before.lstrip("0.").replace(".", ""))
    assert before != after and (before, after) == (f"{kept:.{digits}g}", f"{moved:.{digits}g}")
    assert f"{kept:.{digits - 1}g}" == f"{moved:.{digits - 1}g}"  # no digit more than needed


def test_an_empirical_threshold_is_kept_after_a_redesign_with_a_warning():
    from wingwatch.health import StaleThresholdWarning

    sim, _ = _redesigned_comf("empirical", 62.0, [])
    kept = sim.supervisors[0].threshold.value
    with pytest.warns(StaleThresholdWarning, match=r"at t = 60 s .* empirical detection threshold J_th = .* is kept"):
        ds = sim.run()
    assert _events(ds, "threshold_updated") == [] and "health_threshold" not in ds
    assert ds.health.attrs["threshold"] == kept


def test_a_python_simulation_of_designed_gains_is_checked_against_the_certificate_given_to_its_guard():
    """Simulation(result.estimator, ...) built a guard without the certificate, and its event read 'H-infinity norm
    0.1234 <= 0.1246', 1.01 x the starting graph's norm, unexplained. The default guard's event now names that
    reference (computed here independently as the largest mode norm on the starting graph); a guard given the
    DesignResult holds the gains to its certified gamma and reports the certificate's check."""
    from wingwatch.design import verify_gains

    result = synthesize_gains(paper_model(), Topology.paper_fig4())
    plain = _fig4_simulation(duration=6.0)
    plain = Simulation(result.estimator, plain.topology, plain.faults, plain.disturbances, duration=6.0, dt=0.01,
                       communication=plain.communication)
    (_, _, _, detail), = _events(plain.run(), "gains_reverified")
    start = verify_gains(result.estimator, Topology.paper_fig4()).hinf_norm
    new = verify_gains(result.estimator, Topology(EQ21)).hinf_norm
    assert detail.endswith(f"; H-infinity norm {new:.4g} <= {start * 1.01:.4g}, the starting graph's norm "
                           f"{start:.4g} (+1% allowed)")
    guard = GainGuard(result.estimator, Topology.paper_fig4(), certificate=result)
    assert guard.reference == result.gamma  # the certificate's gamma, without certified_gamma=
    certified = Simulation(result.estimator, plain.topology, plain.faults, plain.disturbances, duration=6.0,
                           dt=0.01, communication=plain.communication, gain_guard=guard)
    (_, _, _, detail), = _events(certified.run(), "gains_reverified")
    assert detail.startswith("all 3 eigenvalues lie in the certified interval [0, ")
    assert f"gamma = {result.gamma:.6g} still holds" in detail
    # other gains on that guard keep their own norm as the reference (GainGuard.for_start)
    other = guard.for_start(paper_estimator(), Topology.paper_fig4())
    assert other.reference == pytest.approx(verify_gains(paper_estimator(), Topology.paper_fig4()).hinf_norm)


def test_a_simulation_given_a_design_result_says_to_pass_its_estimator():
    result = synthesize_gains(paper_model(), Topology.paper_fig4())
    sim = _fig4_simulation(duration=1.0)
    with pytest.raises(ScenarioError) as caught:
        Simulation(result, sim.topology, sim.faults, sim.disturbances, duration=1.0)
    assert str(caught.value) == (
        "Simulation estimator must be an IntermediateEstimator, got DesignResult; pass result.estimator, and "
        "gain_guard=GainGuard(result.estimator, topology, certificate=result) to check reconfigurations against "
        "the design's certificate")
    with pytest.raises(ScenarioError, match=r"^Simulation topology must be a Topology, got str$"):
        Simulation(result.estimator, "fig4", sim.faults, sim.disturbances, duration=1.0)


def test_a_guard_refuses_a_certificate_for_the_pinned_laplacian_as_a_scenario_does(tmp_path):
    """docs/design.md: the simulator runs eq. 10 on L, so gains certified for L + G are refused by a scenario;
    from Python the guard given such a certificate (the design's, or a design file's) refuses it alike."""
    import warnings

    from wingwatch.design import (DesignOptions, PinnedDesignWarning, load_design_certificate, load_design_file,
                                  write_design_file)
    from wingwatch.errors import DesignError
    from wingwatch.topology import PINNED_NOT_SIMULATED

    pinned = synthesize_gains(paper_model(), Topology.paper_fig4(), DesignOptions(pinned=True))
    expected = ("GainGuard certificate certifies the leader-pinned L + G (" + pinned.info.region.describe() + "): "
                + PINNED_NOT_SIMULATED)
    with pytest.raises(ScenarioError) as caught:
        GainGuard(pinned.estimator, Topology.paper_fig4(), certificate=pinned)
    assert str(caught.value) == expected
    path = write_design_file(pinned, tmp_path / "pinned.json")
    with pytest.warns(PinnedDesignWarning) as caught:
        gains = load_design_file(path)
    assert str(caught[0].message) == (
        f"design file {path} certifies the leader-pinned L + G, so a scenario refuses its gains: "
        f"{PINNED_NOT_SIMULATED}. Pass for_laplacian=True to refuse such a file for a simulation, or "
        "for_laplacian=False to load it for analysis without this warning")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(load_design_file(path, for_laplacian=False).K1, gains.K1)
    with pytest.raises(DesignError, match=r"certifies the leader-pinned L \+ G: the simulated estimator"):
        load_design_file(path, for_laplacian=True)
    estimator = IntermediateEstimator(paper_model(), gains)
    with pytest.raises(ScenarioError) as caught:
        GainGuard(estimator, Topology.paper_fig4(), certificate=load_design_certificate(path, estimator))
    assert str(caught.value) == expected


PLACED_POLES = [-10.0, -12.0, -15.0, -8 + 6j, -8 - 6j]


def test_placed_poles_under_redesign_are_re_verified_at_a_departure_and_hold_on_the_new_graph():
    """gains = "poles" with on_uncertified = "redesign" (refused before): the scenario says that there is nothing
    to redesign, F2's departure re-verifies the placed gains, and on the eq. 21 graph the stacked eq. 14 system,
    assembled here from one mode by hand, has the requested poles once per UAV."""
    import tomllib

    from _error_system import mode_by_hand
    from wingwatch.design import place_estimator_poles
    from wingwatch.scenario import UnusedSettingWarning, parse_scenario

    data = tomllib.loads("""
        name = "poles_departure"
        [simulation]
        duration = 4.0
        dt = 0.01
        record_dt = 0.1
        [topology]
        preset = "paper_fig4"
        [estimator]
        gains = "poles"
        poles = [-10, -12, -15, "-8+6j", "-8-6j"]
        [[communication_failures]]
        agent = "F2"
        kind = "transceiver"
        start = 2.0
        [reconfiguration]
        on_uncertified = "redesign"
        """)
    with pytest.warns(UnusedSettingWarning) as caught:
        sim = parse_scenario(data).build()
    assert str(caught[0].message).startswith(
        "reconfiguration.on_uncertified = 'redesign' has nothing to do with estimator.gains = 'poles': the placed "
        "gains are the decentralised estimator's (rho2 = 0), so every graph mode is the placed A1 - rho1 [K1; K3] "
        "C1 and the poles hold whatever the graph;")
    ds = sim.run()
    kinds = [k for _, _, k, _ in _events(ds) if k in ("gains_reverified", "gains_uncertified", "redesign")]
    assert kinds == ["gains_reverified"]
    model, gains = paper_model(), sim.estimator.gains
    direct = place_estimator_poles(model, PLACED_POLES)
    for name in ("K1", "K2", "K3", "K4"):
        np.testing.assert_array_equal(getattr(gains, name), getattr(direct, name))
    eq21 = Topology(np.array(EQ21, dtype=float))
    assert sim.gain_guard.redesign([eq21]) is gains  # re-placing the poles: the same gains on any graph
    laplacian = np.diag(eq21.adjacency.sum(axis=1)) - eq21.adjacency
    own, coupling = mode_by_hand(model, gains, 0.0)[0], mode_by_hand(model, gains, 1.0)[0] - mode_by_hand(
        model, gains, 0.0)[0]
    stacked = np.kron(np.eye(3), own) + np.kron(laplacian, coupling)
    got = np.sort_complex(np.round(np.linalg.eigvals(stacked), 6))
    want = np.sort_complex(np.round(np.repeat(PLACED_POLES, 3), 6))
    np.testing.assert_allclose(got, want, atol=1e-6)


def test_a_rewiring_that_joins_a_group_cut_off_from_the_start_says_so_and_its_estimators_use_the_new_graph():
    """L-F1-F2-F3, and F4-F5 apart from them (cut off from the start); F2 leaves at 1 s with the paper's rule,
    which links every group the leader no longer reaches: F3 (cut off by the departure) and F4-F5 (cut off
    from the start), both to F1. networkx gives the reach of the starting graph and of the graph after it (built
    by hand: F2's links gone, F3-F1 and F4-F1 added); the reconfiguration event names the UAVs it joined to the
    leader, which had said nothing of them. With a distributed term that acts (K2 C != 0), the estimates of F4
    and F5 follow the stacked closed loop (tests/stacked_reference.py) on the starting graph until 1 s and on
    the new one after, to the O(dt) of the held zeta2, not the loop on the starting graph throughout: F1's
    fault at 1.2 s reaches them through the new link."""
    from stacked_reference import scaled_gains, stacked_closed_loop, stacked_inputs

    from wingwatch.topology import CutOffAtStartWarning

    model, gains, dt = paper_model(), scaled_gains(0.5), 0.002
    before = nx.Graph([("L", "F1"), ("F1", "F2"), ("F2", "F3"), ("F4", "F5")])
    after = nx.Graph([("L", "F1"), ("F1", "F3"), ("F1", "F4"), ("F4", "F5")])
    after.add_node("F2")  # gone: no links
    joined = (set(before) - nx.descendants(before, "L") - {"L"}) & nx.descendants(after, "L")
    without_f2 = before.subgraph(set(before) - {"F2"})
    assert joined == {"F4", "F5"} and nx.descendants(before, "L") - nx.descendants(without_f2, "L") == {"F2", "F3"}
    start = Topology.from_networkx(before, leader="L")
    faults = FaultSchedule(6, 1, {1: [(0, Step(1.0, onset=1.2))], 5: [(0, Step(0.5, onset=0.2))]})
    with (pytest.warns(CutOffAtStartWarning, match=r"^agents F4, F5 are not connected to the leader L in the "),
          pytest.warns(JoinedByRewiringWarning, match=r"also join F4, F5 \(cut off from the start\)")):
        sim = Simulation(IntermediateEstimator(model, gains), start, faults, DisturbanceModel(1), duration=2.0, dt=dt,
                         record_dt=dt, communication=[CommunicationFailure("F2", "transceiver", 1.0)])
    ds = sim.run()
    (_, agent, _, detail), = _events(ds, "reconfiguration")
    assert (agent, detail) == ("F2", "new links: F3-F1, F4-F1; removed links: F2-F1, F2-F3; the leader's information "
                                     "now reaches F4, F5 (cut off from the start); 5 UAVs remain: L, F1, F3, F4, F5")
    (_, _, _, detail), = _events(ds, "gains_reverified")
    assert "receive" not in detail  # the leader reaches every UAV after the rewiring

    def laplacian(graph):
        return nx.laplacian_matrix(graph, nodelist=list(start.labels)).toarray().astype(float)

    times, inputs = ds.time.values, stacked_inputs(ds.u.values, ds.u_cmd.values, ds.f.values, ds.d.values)
    switch = int(np.searchsorted(times, 1.0 - 1e-9))

    def reference_f_hat(later):
        """f_hat of the stacked loop on ``before`` until 1 s, then on the graph ``later``."""
        first, second = (stacked_closed_loop(model, gains, laplacian(g)) for g in (before, later))
        head = first.lsim(inputs[:switch + 1], times[:switch + 1], np.zeros(first.A.shape[0]))
        tail = second.lsim(inputs[switch:], times[switch:] - times[switch], head[-1])
        _, x_hat, eta_hat = first.split(np.concatenate([head, tail[1:]]))
        return eta_hat + np.einsum("qn,kin->kiq", gains.mu * model.F.T, x_hat)

    rewired, kept = reference_f_hat(after), reference_f_hat(before)
    group = [start.labels.index(label) for label in ("F4", "F5")]
    simulated = ds.f_hat.values[switch + 1:, group]
    off_new = np.abs(simulated - rewired[switch + 1:, group]).max(axis=(0, 2))
    graphs_differ = np.abs(kept - rewired)[switch + 1:, group].max(axis=(0, 2))
    assert np.all(graphs_differ > 0.01)  # F1's fault reaches the group only through the new link
    assert np.all(off_new < 0.05 * graphs_differ)


@pytest.mark.parametrize("rewire", ["none", "lowest_follower", "leader"])
@pytest.mark.parametrize("edges, directed, leaving, unwired, rewired", [
    # F3 cut off by the departure, F4 - F5 from the start
    ([("L", "F1"), ("F1", "F2"), ("F2", "F3"), ("F4", "F5")], False, "F2", ({"F3"}, set()), (set(), {"F4", "F5"})),
    # F4 cut off from the start, and alone once F5 leaves
    ([("L", "F1"), ("F1", "F2"), ("F2", "F3"), ("F4", "F5")], False, "F5", (set(), set()), (set(), {"F4"})),
    # docs/math.md, Graph: F3 heard by F2 alone
    ([("L", "F1"), ("F1", "F2"), ("F3", "F2"), ("F2", "F4")], True, "F4", (set(), set()), (set(), {"F3"})),
    # F3 also hears F4 <- F5, cut off from the start: linking F5 reaches F3 again through them
    ([("L", "F1"), ("F1", "F2"), ("F2", "F3"), ("F4", "F3"), ("F5", "F4")], True, "F2", ({"F3"}, set()),
     (set(), {"F4", "F5"})),
])
def test_the_formation_graph_names_whom_a_departure_cuts_off_and_whom_its_rewiring_joins(edges, directed, leaving,
                                                                                         unwired, rewired, rewire):
    """FormationGraph.cut_off and .joined against networkx's reach (nx.descendants of the leader, information
    flowing along the edges) of the starting graph and of the graph after the departure: cut off, the UAVs the
    leader reached before and no longer reaches; joined, those it did not reach before and reaches now. They are
    also those worked out by hand (``unwired`` for rewire = "none", ``rewired`` for the rules, which link every
    group the leader does not reach)."""
    before = (nx.DiGraph if directed else nx.Graph)(edges)
    graph = FormationGraph(Topology.from_networkx(before, leader="L"), rewire)
    graph.remove(graph.nominal.labels.index(leaving))
    after = nx.relabel_nodes(graph.current.graph(), dict(enumerate(graph.current.labels)))  # nodes by label
    reached_before, reached_after = nx.descendants(before, "L"), nx.descendants(after, "L")
    remaining = set(after) - {"L"}
    assert set(graph.cut_off) == (reached_before & remaining) - reached_after
    assert set(graph.joined) == (remaining - reached_before) & reached_after
    assert (set(graph.cut_off), set(graph.joined)) == (unwired if rewire == "none" else rewired)
