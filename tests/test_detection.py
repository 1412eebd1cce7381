"""Detection metrics (detection delay, missed detections, false alarms) against the recorded events."""

import math

import numpy as np
import pytest
import xarray as xr

from wingwatch.detection import DETECTION_METRICS, detection_metrics, detection_metrics_over_runs
from wingwatch.errors import SimulationError
from wingwatch.scenario import BelowThresholdWarning, load_scenario, parse_scenario
from wingwatch.supervision import Supervisor


def _by_hand(ds, run=0):
    """The metrics of one run written out from the event table: each UAV's detection times while in formation."""
    events = [(float(t), str(a), str(k)) for t, r, a, k in zip(ds.event_time.values, ds.event_run.values,
                                                              ds.event_agent.values, ds.event_kind.values)
              if int(r) == run]
    departures = ds["departure_time"].sel(run=run) if "run" in ds["departure_time"].dims else ds["departure_time"]
    last = float(ds["health_time"].values[-1]) if "health_time" in ds else ds.attrs["duration"]
    out = {}
    for agent, end in zip(ds["agent"].values.tolist(), departures.values.tolist()):
        onset = min(ds["fault_onset"].sel(agent=agent).values.reshape(-1).tolist())
        times = sorted(t for t, a, k in events if a == agent and k == "detection" and t < end)
        true = [t for t in times if t >= onset]
        false = [t for t in times if t < onset]
        isolations = [t for t, a, k in events if a == agent and k == "isolation"]
        out[agent] = {"faulty": onset < end and onset <= last, "detected": bool(true),
                      "detection_delay": true[0] - onset if true else math.nan,
                      "isolated": bool(true) and true[0] in isolations,
                      "false_alarms": len(false), "first_false_alarm": false[0] if false else math.nan}
    return out


def _assert_matches(got: dict, expected: dict):
    assert set(got["agents"]) == set(expected)
    for agent, values in expected.items():
        for name, value in values.items():
            assert got["agents"][agent][name] == pytest.approx(value, nan_ok=True, abs=1e-12), (agent, name)
    faulty = [agent for agent, values in expected.items() if values["faulty"]]
    assert got["formation"] == {"faulty_agents": len(faulty),
                                "missed_detections": sum(not expected[agent]["detected"] for agent in faulty),
                                "false_alarms": sum(values["false_alarms"] for values in expected.values())}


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
    assert got["formation"] == {"faulty_agents": 3, "missed_detections": 2, "false_alarms": 0}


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


def _synthetic(events, onsets, departures, runs=None):
    """Results of UAVs L, F1, F2 with a health timeline and the given events (time, run, agent, kind)."""
    times, event_runs, agents, kinds = zip(*events) if events else ((), (), (), ())
    run_dims = ("run",) if runs is not None else ()
    ds = xr.Dataset({
        "event_time": ("event", np.array(times, dtype=float)), "event_run": ("event", np.array(event_runs, dtype=int)),
        "event_agent": ("event", np.array(agents, dtype=str)), "event_kind": ("event", np.array(kinds, dtype=str)),
        "fault_onset": (("agent", "fault"), np.array(onsets, dtype=float)[:, None]),
        "departure_time": (run_dims + ("agent",), np.array(departures, dtype=float)),
        "health": (("health_time",) + run_dims + ("agent",), np.zeros((100,) + np.shape(departures), dtype=np.int8)),
    }, coords={"agent": ["L", "F1", "F2"], "fault": ["f1"], "health_time": np.arange(1, 101) * 0.1})
    return ds if runs is None else ds.assign_coords(run=runs)


EVENTS = [
    (1.0, 4, "F2", "detection"), (1.0, 4, "F2", "isolation"),  # F2 has no fault: false alarms
    (2.0, 4, "F1", "detection"),  # before F1's onset: a false alarm; no isolation
    (3.0, 4, "formation", "gains_reverified"),
    (4.0, 4, "F2", "detection"), (4.0, 4, "F2", "isolation"),
    (5.5, 4, "F1", "detection"), (5.5, 4, "F2", "isolation"),  # F1 detected, isolation names F2
    (6.0, 4, "F1", "detection"), (6.0, 4, "F1", "isolation"),  # a second detection: no false alarm
    (7.0, 4, "L", "detection"), (7.0, 4, "L", "isolation"),  # after L left at 6 s: not counted
    (2.0, 9, "L", "detection"), (2.0, 9, "L", "isolation"),  # run 9: L detected 1 s after its onset
    (5.0, 9, "F1", "detection"), (5.0, 9, "F1", "isolation"),  # at F1's onset: a detection, with no delay
]


def test_hand_written_events_of_two_runs():
    """Run 4 and run 9 of a batch, each against the definitions written out for it."""
    ds = _synthetic(EVENTS, onsets=[1.0, 5.0, math.inf], departures=[[6.0, math.inf, math.inf], [math.inf] * 3],
                    runs=[4, 9])
    got = detection_metrics_over_runs(ds)
    for run in (4, 9):
        single = {"agents": {agent: {name: got[name].sel(run=run, agent=agent).item() for name in DETECTION_METRICS}
                             for agent in ("L", "F1", "F2")},
                  "formation": {name: got[f"formation_{name}"].sel(run=run).item()
                                for name in ("faulty_agents", "missed_detections", "false_alarms")}}
        _assert_matches(single, _by_hand(ds, run))
    run4 = got.sel(run=4)
    assert run4["false_alarms"].values.tolist() == [0, 1, 2] and run4["first_false_alarm"].values[1:].tolist() == \
        [2.0, 1.0]
    assert run4["detection_delay"].values[1] == 0.5 and not run4["isolated"].values[1]
    assert not run4["detected"].values[0] and run4["formation_missed_detections"] == 1  # L left before detection
    assert got["detection_delay"].sel(run=9, agent="L") == 1.0 and got["isolated"].sel(run=9, agent="L")
    assert got["detection_delay"].sel(run=9, agent="F1") == 0.0 and got["false_alarms"].sel(run=9).sum() == 0


def test_a_single_run_of_a_batch_reads_only_its_own_events():
    ds = _synthetic(EVENTS, onsets=[1.0, 5.0, math.inf], departures=[[6.0, math.inf, math.inf], [math.inf] * 3],
                    runs=[4, 9])
    single = ds.isel(run=1)
    got = detection_metrics(single)
    _assert_matches(got, _by_hand(ds, 9))
    assert got["formation"] == {"faulty_agents": 2, "missed_detections": 0, "false_alarms": 0}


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
    assert got["formation"] == {"faulty_agents": 2, "missed_detections": 1, "false_alarms": 0}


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
    with pytest.raises(SimulationError, match=r"no run coordinate but hold events of runs \[4, 9\]"):
        detection_metrics(_synthetic(EVENTS, onsets, departures))
