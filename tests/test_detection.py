"""Detection metrics (detection delay, missed detections, false alarms) against the recorded events."""

import math

import numpy as np
import pytest
import xarray as xr

from _detection_definitions import detection_by_hand as _by_hand

from wingwatch.detection import (DETECTION_METRICS, FORMATION_DETECTION_METRICS, detection_metrics,
                                 detection_metrics_over_runs)
from wingwatch.errors import SimulationError
from wingwatch.scenario import BelowThresholdWarning, load_scenario, parse_scenario
from wingwatch.supervision import Supervisor


def _assert_matches(got: dict, expected: dict):
    assert set(got["agents"]) == set(expected)
    for agent, values in expected.items():
        for name, value in values.items():
            assert got["agents"][agent][name] == pytest.approx(value, nan_ok=True, abs=1e-12), (agent, name)
    faulty = [agent for agent, values in expected.items() if values["faulty"]]
    assert got["formation"] == {"faulty_agents": len(faulty),
                                "missed_detections": sum(not expected[agent]["detected"] for agent in faulty),
                                "false_alarms": sum(values["false_alarms"] for values in expected.values()),
                                "wrong_isolations": sum(values["wrong_isolations"] for values in expected.values())}


def test_paper_no_wind_detects_follower1_after_0_3_s_and_misses_the_faults_below_the_threshold():
    """F1's step at 10 s is detected at 10.3 s; L's and F3's faults (20 s) stay below J_th: missed."""
    scenario = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 40.0})
    with pytest.warns(BelowThresholdWarning, match=r"faults\[0\] \(L.*faults\[2\] \(F3"):
        simulation = scenario.build()
    ds = simulation.run()
    got = detection_metrics(ds)
    _assert_matches(got, _by_hand(ds))
    assert got["agents"]["F1"]["detection_delay"] == pytest.approx(0.3, abs=1e-9)
    assert got["agents"]["F1"]["isolated"] and not got["agents"]["F1"]["false_alarms"]
    assert [agent for agent, values in got["agents"].items() if values["faulty"] and not values["detected"]] == \
        ["L", "F3"]
    assert got["formation"] == {"faulty_agents": 3, "missed_detections": 2, "false_alarms": 0, "wrong_isolations": 0}


def test_a_low_disturbance_bound_gives_false_alarms_of_the_uav_without_a_fault():
    """A bound of 0.2 instead of 0.577 for d lowers J_th below the damage disturbance's share: F2 (no fault)
    is detected, recovers and is detected again; L and F3 are now detected."""
    scenario = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 30.0},
                                                             health={"disturbance_bound": 0.2})
    ds = scenario.build().run()
    got = detection_metrics(ds)
    expected = _by_hand(ds)
    _assert_matches(got, expected)
    assert expected["F2"]["false_alarms"] >= 2 and not expected["F2"]["faulty"]
    assert got["formation"]["false_alarms"] >= 2 and got["formation"]["missed_detections"] == 0


def _line_with_a_leaving_f2() -> dict:
    """L <- F1 <- F2 <- F3, F2's transceiver fails at 3 s and F2 leaves; its fault starts at 6 s, after it left."""
    return {"name": "line", "seed": 1, "simulation": {"duration": 20.0, "dt": 0.01, "record_dt": 0.1},
            "topology": {"n_agents": 4, "edges": [[1, 0], [2, 1], [3, 2]]}, "estimator": {"gains": "paper"},
            "faults": [{"agent": "F2", "kind": "step", "amplitude": 200.0, "onset": 6.0},
                       {"agent": "F1", "kind": "step", "amplitude": 20.0, "onset": 10.0}],
            "disturbances": {"damage": {"enabled": True}},
            "communication_failures": [{"agent": "F2", "kind": "transceiver", "start": 3.0}],
            "reconfiguration": {"on_uncertified": "continue"}, "health": {"enabled": True}}


def test_a_uav_that_left_before_its_fault_has_no_fault_to_detect():
    ds = parse_scenario(_line_with_a_leaving_f2()).build().run()
    assert float(ds["departure_time"].sel(agent="F2")) == 3.0
    got = detection_metrics(ds)
    _assert_matches(got, _by_hand(ds))
    assert not got["agents"]["F2"]["faulty"] and got["agents"]["F1"]["detected"]


def _synthetic(events, onsets, departures, runs=None, faults=("f1",)):
    """Results of UAVs L, F1, F2 with a health timeline and the given events (time, run, agent, kind[, detail]).

    ``onsets`` (3, q) per UAV and channel of ``faults`` (or (3,) with one channel); an isolation event without
    a detail names the first channel.
    """
    rows = [event if len(event) == 5 else event + (_isolation(faults[0]) if event[3] == "isolation" else "",)
            for event in events]
    times, event_runs, agents, kinds, details = zip(*rows) if rows else ((), (), (), (), ())
    run_dims = ("run",) if runs is not None else ()
    ds = xr.Dataset({
        "event_time": ("event", np.array(times, dtype=float)), "event_run": ("event", np.array(event_runs, dtype=int)),
        "event_agent": ("event", np.array(agents, dtype=str)), "event_kind": ("event", np.array(kinds, dtype=str)),
        "event_detail": ("event", np.array(details, dtype=str)),
        "fault_onset": (("agent", "fault"), np.array(onsets, dtype=float).reshape(3, len(faults))),
        "departure_time": (run_dims + ("agent",), np.array(departures, dtype=float)),
        "health": (("health_time",) + run_dims + ("agent",), np.zeros((100,) + np.shape(departures), dtype=np.int8)),
    }, coords={"agent": ["L", "F1", "F2"], "fault": list(faults), "health_time": np.arange(1, 101) * 0.1})
    return ds if runs is None else ds.assign_coords(run=runs)


def _isolation(channel: str) -> str:
    return f"actuator fault on channel {channel} (J / J_th = 2)"


EVENTS = [
    (1.0, 4, "F2", "detection"), (1.0, 4, "F2", "isolation"),  # F2 has no fault: false alarms
    (2.0, 4, "F1", "detection"),  # before F1's onset: a false alarm; no isolation
    (3.0, 4, "formation", "gains_reverified"), (3.0, 4, "F2", "recovery"), (3.5, 4, "F1", "recovery"),
    (4.0, 4, "F2", "detection"), (4.0, 4, "F2", "isolation"),
    (5.5, 4, "F1", "detection"), (5.5, 4, "F2", "isolation"),  # F1 detected, isolation names F2
    (5.8, 4, "F1", "recovery"), (6.0, 4, "F1", "detection"), (6.0, 4, "F1", "isolation"),  # a second detection
    (7.0, 4, "L", "detection"), (7.0, 4, "L", "isolation"),  # after L left at 6 s: not counted
    (2.0, 9, "L", "detection"), (2.0, 9, "L", "isolation"),  # run 9: L detected 1 s after its onset
    (5.0, 9, "F1", "detection"), (5.0, 9, "F1", "isolation"),  # at F1's onset: a detection, with no delay
    (0.5, 11, "L", "detection"), (1.0, 11, "L", "recovery"),  # run 11: a false alarm of L ending at its onset
    (1.7, 11, "L", "detection"), (1.7, 11, "L", "isolation"),
    (4.0, 11, "F1", "detection"), (4.0, 11, "F1", "isolation"),  # a false alarm still in force at F1's onset
]
RUNS = [4, 9, 11]


def _batch():
    infinite = [math.inf] * 3
    return _synthetic(EVENTS, onsets=[1.0, 5.0, math.inf], departures=[[6.0, math.inf, math.inf], infinite, infinite],
                      runs=RUNS)


def _single(got: xr.Dataset, run: int) -> dict:
    """Run ``run`` of detection_metrics_over_runs as detection_metrics gives one run."""
    return {"agents": {agent: {name: got[name].sel(run=run, agent=agent).item() for name in DETECTION_METRICS}
                       for agent in got["agent"].values.tolist()},
            "formation": {name: got[f"formation_{name}"].sel(run=run).item() for name in FORMATION_DETECTION_METRICS}}


def test_hand_written_events_of_three_runs():
    """Runs 4, 9 and 11 of a batch, each against the definitions written out for it."""
    ds = _batch()
    got = detection_metrics_over_runs(ds)
    for run in RUNS:
        _assert_matches(_single(got, run), _by_hand(ds, run))
    run4 = got.sel(run=4)
    assert run4["false_alarms"].values.tolist() == [0, 1, 2] and run4["first_false_alarm"].values[1:].tolist() == \
        [2.0, 1.0]
    assert run4["detection_delay"].values[1] == 0.5 and not run4["isolated"].values[1]
    assert not run4["detected"].values[0] and run4["formation_missed_detections"] == 1  # L left before detection
    assert got["detection_delay"].sel(run=9, agent="L") == 1.0 and got["isolated"].sel(run=9, agent="L")
    assert got["detection_delay"].sel(run=9, agent="F1") == 0.0 and got["false_alarms"].sel(run=9).sum() == 0


def test_a_false_alarm_in_force_at_the_onset_is_the_fault_s_detection_at_delay_0_and_a_false_alarm():
    """Run 11: F1's alarm of 4 s stands at its onset (5 s): detected at delay 0, isolated by that alarm's isolation,
    and counted as a false alarm. L's false alarm ends at its onset (a recovery at 1 s): L waits for 1.7 s."""
    got = detection_metrics_over_runs(_batch()).sel(run=11)
    assert got["detected"].sel(agent="F1") and got["detection_delay"].sel(agent="F1") == 0.0
    assert got["isolated"].sel(agent="F1") and got["false_alarms"].sel(agent="F1") == 1
    assert got["detection_delay"].sel(agent="L") == pytest.approx(0.7) and got["false_alarms"].sel(agent="L") == 1
    assert got["formation_missed_detections"] == 0 and got["formation_false_alarms"] == 2


def test_a_single_run_of_a_batch_reads_only_its_own_events():
    single = _batch().isel(run=1)
    got = detection_metrics(single)
    _assert_matches(got, _by_hand(_batch(), 9))
    assert got["formation"] == {"faulty_agents": 2, "missed_detections": 0, "false_alarms": 0, "wrong_isolations": 0}


#: Two fault channels: F1's fault is on f2 alone (from 5 s), F2's on f1 from 5 s and f2 from 7 s; L has none.
TWO_CHANNEL_ONSETS = [[math.inf, math.inf], [math.inf, 5.0], [5.0, 7.0]]


def _two_channel_run(named_by_f1: list[str], f2_events: list[tuple]) -> xr.Dataset:
    """One run: F1 detected at 5.3 s with isolations naming ``named_by_f1``, and F2's events ``f2_events``."""
    events = [(5.3, 0, "F1", "detection")] + [(5.3, 0, "F1", "isolation", _isolation(name)) for name in named_by_f1]
    return _synthetic(events + f2_events, TWO_CHANNEL_ONSETS, [math.inf] * 3, faults=("f1", "f2"))


@pytest.mark.parametrize("named, isolated, wrong", [(["f2"], True, 0), (["f1"], False, 1), (["f2", "f1"], False, 1),
                                                    ([], False, 0)])
def test_isolation_is_judged_against_the_channels_whose_fault_has_started(named, isolated, wrong):
    """F1's fault is on f2: naming f2 isolates it; naming f1 (alone or beside f2) is a wrong isolation; naming
    nothing neither."""
    ds = _two_channel_run(named, [])
    got = detection_metrics(ds)
    _assert_matches(got, _by_hand(ds))
    assert got["agents"]["F1"]["detected"] and got["agents"]["F1"]["isolated"] is isolated
    assert got["agents"]["F1"]["wrong_isolations"] == wrong and got["formation"]["wrong_isolations"] == wrong


def test_a_channel_whose_fault_has_not_started_yet_is_not_expected_of_the_isolation():
    """F2's f1 starts at 5 s, f2 at 7 s: naming f1 at 5.2 s isolates it; after a recovery, naming f1 alone at 8 s
    leaves out f2 (not isolated, not wrong), naming f2 and f1 at 9 s is right; no wrong isolation."""
    f2_events = [(5.2, 0, "F2", "detection"), (5.2, 0, "F2", "isolation", _isolation("f1")),
                 (6.0, 0, "F2", "recovery"), (8.0, 0, "F2", "detection"), (8.0, 0, "F2", "isolation", _isolation("f1")),
                 (8.5, 0, "F2", "recovery"), (9.0, 0, "F2", "detection"), (9.0, 0, "F2", "isolation", _isolation("f2")),
                 (9.0, 0, "F2", "isolation", _isolation("f1"))]
    ds = _two_channel_run(["f2"], f2_events)
    got = detection_metrics(ds)
    _assert_matches(got, _by_hand(ds))
    assert got["agents"]["F2"]["isolated"] and got["agents"]["F2"]["wrong_isolations"] == 0


def test_results_without_a_health_monitor_are_refused_naming_how_to_enable_it():
    ds = _synthetic([], onsets=[1.0, 5.0, math.inf], departures=[math.inf] * 3).drop_vars(["health", "health_time"])
    with pytest.raises(SimulationError, match=r"\[health\] enabled = true"):
        detection_metrics(ds)


class _FirstExceedance(Supervisor):
    """A user's monitor without a health timeline: a detection event when a UAV's |f_hat| first exceeds 1."""

    passive = True

    def reset(self, view):
        self.seen = np.zeros((view.n_runs, view.n_agents), dtype=bool)

    def update(self, t, view):
        new = (np.abs(view.fault_estimate()).max(axis=-1) > 1.0) & ~self.seen
        for run, agent in zip(*np.nonzero(new)):
            view.emit(t, int(run), int(agent), "detection", "|f_hat| > 1")
        self.seen |= new


def _watched_by_a_monitor_of_ones_own(faults):
    from wingwatch.presets import paper_estimator
    from wingwatch.signals import DisturbanceModel
    from wingwatch.simulate import Simulation
    from wingwatch.topology import Topology

    return Simulation(paper_estimator(), Topology.paper_both_way(), faults, DisturbanceModel(1), duration=6.0,
                      supervisors=[_FirstExceedance()], supervisor_period=0.1).run()


def test_a_monitor_of_ones_own_is_scored_from_its_detection_events():
    """Its results hold detection events but no health timeline: they were refused ("enable it with [health]
    enabled = true"). A fault up to the end of the run counts, F3's at 5 s among them."""
    from wingwatch.signals import FaultSchedule, Step

    ds = _watched_by_a_monitor_of_ones_own(FaultSchedule(4, 1, {1: [(0, Step(2.0, onset=2.0))],
                                                                3: [(0, Step(0.5, onset=5.0))]}))
    assert "health_time" not in ds
    got = detection_metrics(ds)
    _assert_matches(got, _by_hand(ds))
    assert 0 < got["agents"]["F1"]["detection_delay"] < 1.0 and not got["agents"]["F1"]["isolated"]
    assert got["formation"] == {"faulty_agents": 2, "missed_detections": 1, "false_alarms": 0, "wrong_isolations": 0}


def test_results_of_no_monitor_name_the_way_for_a_monitor_of_ones_own():
    from wingwatch.signals import FaultSchedule

    ds = _watched_by_a_monitor_of_ones_own(FaultSchedule(4, 1))  # no fault, so no detection event either
    with pytest.raises(SimulationError, match=r"no health timeline \(health, health_time\) and no detection event:.*"
                                              r"\[health\] enabled = true.*emit 'detection' events "
                                              r"\(SupervisorView.emit\) or give its events to "
                                              r"detection_metrics_of_events"):
        detection_metrics(ds)


def test_a_detection_of_an_unknown_uav_and_a_batch_given_as_one_run_are_refused():
    onsets, departures = [1.0, 5.0, math.inf], [math.inf] * 3
    with pytest.raises(SimulationError, match="names 'F7', no UAV of the results"):
        detection_metrics(_synthetic([(2.0, 0, "F7", "detection")], onsets, departures))
    with pytest.raises(SimulationError, match="takes one run"):
        detection_metrics(_synthetic(EVENTS, onsets, [departures, departures], runs=[4, 9]))
    with pytest.raises(SimulationError, match=r"no run coordinate but hold events of runs \[4, 9, 11\]"):
        detection_metrics(_synthetic(EVENTS, onsets, departures))


def _step_on_the_second_channel(amplitude: float) -> xr.Dataset:
    """A two-channel model (F = B = C = I), a line of four UAVs, designed gains, damage: F1's second channel (f2)
    steps by ``amplitude`` at 5 s, its first has no fault."""
    return parse_scenario({
        "name": "two_channels", "seed": 3, "simulation": {"duration": 10.0, "dt": 0.01, "record_dt": 0.1},
        "model": {"A": [[-1.0, 0.5], [0.0, -2.0]], "B": [[1.0, 0.0], [0.0, 1.0]], "C": [[1.0, 0.0], [0.0, 1.0]],
                  "E": [[1.0], [1.0]], "F": [[1.0, 0.0], [0.0, 1.0]]},
        "topology": {"family": "line", "n_agents": 4}, "estimator": {"gains": "design"},
        "faults": [{"agent": "F1", "kind": "step", "amplitude": amplitude, "onset": 5.0, "channel": 1}],
        "disturbances": {"damage": {"enabled": True}}, "health": {"enabled": True}}).build().run()


@pytest.mark.parametrize("amplitude, named", [(3.0, ["f2"]), (20.0, ["f2", "f1"])])
def test_a_fault_on_the_second_channel_is_isolated_there_unless_its_transient_spills_into_the_first(amplitude, named):
    """A step of 3 (J of f2 at 1.43 J_th at its detection, 5.8 s) is isolated on f2 alone. A step of 20 leaks into
    F1's estimate of f1 while the estimator converges (at the detection, 5.4 s, J of f2 at 4.31 J_th and of f1, which
    has no fault, at 1.38 J_th): the monitor names f1 too, a wrong isolation the metrics count."""
    ds = _step_on_the_second_channel(amplitude)
    isolations = [(str(a), str(d)) for a, k, d in zip(ds.event_agent.values, ds.event_kind.values,
                                                     ds.event_detail.values) if k == "isolation"]
    assert [a for a, _ in isolations] == ["F1"] * len(named)
    assert [d.split(" (")[0].removeprefix("actuator fault on channel ") for _, d in isolations] == named
    got = detection_metrics(ds)
    _assert_matches(got, _by_hand(ds))
    assert got["agents"]["F1"]["detected"] and got["agents"]["F1"]["isolated"] is (named == ["f2"])
    assert got["formation"]["wrong_isolations"] == (0 if named == ["f2"] else 1)
