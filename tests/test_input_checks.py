"""Input checks from a user test: nonsense refused, or warned of where a campaign sweep can produce it, by field."""

import dataclasses
import json
import re
import tomllib
import tracemalloc
import warnings

import numpy as np
import pytest
from typer.testing import CliRunner

from wingwatch.actuators import ActuatorBank, ActuatorFailure
from wingwatch.cli import app
from wingwatch.comms import CommunicationFailure
from wingwatch.design.options import DesignOptions
from wingwatch.errors import ConfigurationError, ModelError, ScenarioError
from wingwatch.flight.config import FlightConfig
from wingwatch.health import PartialAccommodationWarning
from wingwatch.model import LinearModel
from wingwatch.presets import paper_estimator, paper_model
from wingwatch.reconfigure import FormationGraph
from wingwatch.scenario import (WEIGHT_DEFAULTS, AliasedSignalWarning, BelowThresholdWarning, EstimatorSection,
                                IneffectiveAccommodationWarning, RenamedKeyWarning, ShortRunWarning,
                                UnusedSettingWarning, builtin_scenario_path, load_scenario, parse_scenario)
from wingwatch.signals import ComponentDamage, DisturbanceModel, Exponential, FaultSchedule, Sinusoid, Step
from wingwatch.simulate import Simulation
from wingwatch.topology import Topology

runner = CliRunner()

#: A model of other sizes than the paper's (n = 2, q = 1, p = 2), as in docs/scenarios.md.
SMALL_MODEL = {"A": [[-1.0, 0.0], [0.0, -2.0]], "B": [[1.0], [0.0]], "C": [[1.0, 0.0], [0.0, 1.0]],
               "E": [[0.0], [1.0]], "F": [[1.0], [0.0]]}


def _data(name="paper_no_wind", **changes):
    data = tomllib.loads(builtin_scenario_path(name).read_text())
    data.update(changes)
    return data


def _said(result) -> str:
    """A command's output on one line (the console wraps long messages)."""
    return " ".join(result.output.split())


# 1. accommodation through actuators that ignore the command ------------------------------------------
@pytest.mark.parametrize("kind, settings", [("lock_in_place", {}), ("hard_over", {"value": 2.0}),
                                            ("floating", {})])
def test_accommodation_through_an_actuator_that_ignores_the_command_is_warned_of(kind, settings):
    failures = [{"agent": "F1", "kind": "loss_of_effectiveness", "onset": 30.0, "effectiveness": 0.3},
                {"agent": "F3", "kind": kind, "onset": 20.0, **settings}]
    scenario = parse_scenario(_data("multi_fault", actuator_failures=failures, communication_failures=[]))
    with pytest.warns(IneffectiveAccommodationWarning) as caught:
        scenario.build()
    message, = [str(w.message) for w in caught if w.category is IneffectiveAccommodationWarning]
    assert message.startswith(f"health.accommodate = true with actuator_failures[1] (F3, {kind}):")
    assert "F1" not in message  # the loss of effectiveness is one accommodation can compensate
    assert issubclass(IneffectiveAccommodationWarning, PartialAccommodationWarning)


def test_no_accommodation_warning_without_accommodation_or_for_a_loss_of_effectiveness():
    locked = [{"agent": "F1", "kind": "lock_in_place", "onset": 30.0}]
    for data in (_data("multi_fault", communication_failures=[]),  # its loss of effectiveness
                 _data("multi_fault", communication_failures=[], actuator_failures=locked,
                       health={"accommodate": False})):
        with warnings.catch_warnings():
            warnings.simplefilter("error", IneffectiveAccommodationWarning)
            parse_scenario(data).build()


# 2. designing the file a scenario refers to --------------------------------------------------------
def test_design_writes_the_file_its_scenario_refers_to(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(builtin_scenario_path("paper_no_wind").read_text().replace(
        'gains = "paper"', 'gains = "file"\nfile = "g.json"').replace("rho1 = 0.5\n", "").replace(
        "rho2 = 0.5\n", "").replace("mu = 1.2\n", ""))
    assert "estimator.file" in _said(runner.invoke(app, ["check", str(scenario)]))  # no file yet
    result = runner.invoke(app, ["design", "--scenario", str(scenario), "--json", str(tmp_path / "g.json")])
    assert result.exit_code == 0, result.output
    said = _said(result)
    assert (f"note: the scenario's own gains are not compared: estimator.file {tmp_path / 'g.json'} does not "
            "exist (yet)") in said
    assert "scenario (file)" not in said
    assert json.loads((tmp_path / "g.json").read_text())
    assert runner.invoke(app, ["check", str(scenario)]).exit_code == 0
    again = runner.invoke(app, ["design", "--scenario", str(scenario)])  # now it exists: compared
    assert again.exit_code == 0 and "scenario (file)" in again.output and "not compared" not in again.output


# 3. the paper's gains on another model --------------------------------------------------------------
def test_the_paper_gains_on_a_model_of_other_sizes_are_refused_with_what_to_do():
    scenario = parse_scenario({"model": SMALL_MODEL})
    with pytest.raises(ScenarioError) as error:
        scenario.build()
    message = str(error.value)
    assert message.startswith("invalid scenario:\n  estimator.gains = 'paper' (the default): the paper's printed "
                              "gains (eq. 30) fit only the paper's model (eq. 29: n = 4 states, q = 1 fault, p = 3 "
                              "outputs), and this model has n = 2, q = 1, p = 2; set gains = 'design'")
    assert "K1" not in message.split(";")[0]  # not "K1 has shape (4, 3)": the user wrote no K1
    explicit = parse_scenario({"model": SMALL_MODEL, "estimator": {"gains": "paper"}})
    with pytest.raises(ScenarioError, match=r"^invalid scenario:\n  estimator.gains = 'paper': the paper's printed "
                                            r"gains"):
        explicit.build()


def test_design_for_a_model_the_paper_gains_do_not_fit_skips_them(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text("[model]\n" + "".join(f"{k} = {v}\n" for k, v in SMALL_MODEL.items()))
    result = runner.invoke(app, ["design", "--scenario", str(scenario), "--no-compare"])
    assert result.exit_code == 0, result.output
    assert "note: the scenario's own gains are not compared: estimator.gains = 'paper' (the default)" in _said(result)


# 4. reconfiguration events ---------------------------------------------------------------------------
def test_a_departure_is_described_by_the_links_it_removes_not_the_whole_matrix():
    graph = FormationGraph(Topology.family("complete", 100))
    graph.remove(5)
    detail = graph.describe()
    assert detail == ("new links: none; removed links: F5-L, F5-F1, F5-F2, F5-F3, F5-F4, F5-F6, F5-F7, F5-F8 "
                      "and 91 more; 99 UAVs remain")  # the others stay linked to each other: no new link
    fig4 = FormationGraph(Topology.paper_fig4())
    assert fig4.describe() == "no UAV has left; 4 UAVs remain: L, F1, F2, F3"
    fig4.remove(2)
    assert fig4.describe() == "new links: F3-F1; removed links: F2-L, F2-F1, F2-F3; 3 UAVs remain: L, F1, F3"


def test_one_way_links_are_described_with_their_direction():
    # 1 receives 0, 2 receives 1, 2 and 3 receive each other
    graph = FormationGraph(Topology.from_edges(4, [(1, 0), (2, 1), (3, 2), (2, 3)], directed=True))
    graph.remove(2)
    assert graph.describe() == "new links: F3-F1; removed links: F1->F2, F2-F3; 3 UAVs remain: L, F1, F3"


def test_the_reconfiguration_event_of_a_large_formation_is_short():
    n = 100
    topology = Topology.family("line", n)
    simulation = Simulation(paper_estimator(), topology, FaultSchedule(n, 1, {}), DisturbanceModel(1),
                            duration=0.2, dt=0.01, record_dt=0.1,
                            communication=[CommunicationFailure(50, "transceiver", 0.1)])
    simulation.gain_guard.policy = "continue"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the printed gains on a 100-UAV line: not the point here
        ds = simulation.run()
    kinds = ds["event_kind"].values.astype(str)
    detail, = ds["event_detail"].values.astype(str)[kinds == "reconfiguration"]
    assert detail == "new links: F51-F49; removed links: F50-F49, F50-F51; 99 UAVs remain"
    assert ds["event_detail"].dtype.itemsize < 4 * 200  # not <U20216


# 5. silently accepted nonsense ------------------------------------------------------------------------
def test_faults_and_failures_at_or_after_the_end_of_the_run_are_warned_of():
    data = _data(simulation={"duration": 20.0, "dt": 0.01, "record_dt": 0.1},
                 actuator_failures=[{"agent": "F2", "kind": "lock_in_place", "onset": 25.0}],
                 communication_failures=[{"agent": "F2", "kind": "transceiver", "start": 20.0}])
    with pytest.warns(ShortRunWarning) as caught:
        parse_scenario(data).build()
    message, = [str(w.message) for w in caught if w.category is ShortRunWarning]
    assert message == ("faults[0].onset = 20 s, faults[2].onset = 20 s, actuator_failures[0].onset = 25 s, "
                       "communication_failures[0].start = 20 s: at or after the end of the run "
                       "(simulation.duration = 20 s), so they never act")  # faults[1] (10 s) acts


def test_a_switched_off_late_fault_is_not_warned_of():
    data = _data(simulation={"duration": 15.0})
    for entry in data["faults"]:
        entry["enabled"] = entry["onset"] < 15.0
    with warnings.catch_warnings():
        warnings.simplefilter("error", ShortRunWarning)
        parse_scenario(data).build()


@pytest.mark.parametrize("health", [{"period": 2.0, "window": 2.0}, {"period": 2.0}])
def test_a_health_period_longer_than_the_run_is_refused(health):
    """Refused whatever the window: with the default window of 2 s and a period of 500 s (multi_fault, a run of
    200 s) the window was blamed, for being no whole number of periods."""
    data = _data(simulation={"duration": 1.0}, health=health, faults=[])
    with pytest.raises(ScenarioError, match=r"^invalid scenario:\n  health\.period: 2 s is longer than the run "
                                            r"\(simulation\.duration = 1 s\): the monitor .* would never evaluate"):
        parse_scenario(data)
    with pytest.raises(ScenarioError, match=r"health\.period: 500 s is longer than the run \(simulation\.duration "
                                            r"= 200 s\)"):
        parse_scenario(_data("multi_fault", health={"period": 500.0, "accommodate": True}))
    data["health"]["enabled"] = False  # a monitor switched off never evaluates anyway
    parse_scenario(data)


def test_a_health_window_longer_than_the_run_is_warned_of_or_refused_for_the_empirical_threshold():
    data = _data(simulation={"duration": 1.0}, health={}, faults=[])
    with pytest.warns(ShortRunWarning, match=r"^health\.window \(2 s, the default\) is longer than the run "
                                             r"\(simulation\.duration = 1 s\): J is never the RMS of a whole window"):
        parse_scenario(data).build()
    data["health"] = {"threshold": "empirical", "window": 1.5, "period": 0.5}
    with pytest.raises(ScenarioError, match=r"^invalid scenario:\n  health\.window \(1\.5 s\) is longer than the run"):
        parse_scenario(data).build()
    data["health"] = {"threshold": "peak", "period": 0.5, "confirm": 2}  # no window; an alarm in 2 evaluations
    with warnings.catch_warnings():
        warnings.simplefilter("error", ShortRunWarning)
        parse_scenario(data).build()


@pytest.mark.parametrize("record_dt", [2.0, 1.0])
def test_a_record_period_not_shorter_than_the_run_is_refused(record_dt):
    with pytest.raises(ScenarioError, match=rf"simulation: record_dt \({record_dt:g} s\) must be shorter than "
                                            r"duration \(1 s\)"):
        parse_scenario({"simulation": {"duration": 1.0, "record_dt": record_dt}})


def test_hard_over_needs_its_value():
    with pytest.raises(ScenarioError, match=r"actuator_failures\[0\]: kind = 'hard_over' needs value"):
        parse_scenario(_data(actuator_failures=[{"agent": "F1", "kind": "hard_over", "onset": 5.0}]))
    with pytest.raises(ScenarioError, match=r"kind = 'hard_over' needs value"):
        ActuatorFailure("hard_over", 5.0)
    assert ActuatorFailure("hard_over", 5.0, value=0.0).value == 0.0  # a stop at 0, said so


def test_loss_of_effectiveness_needs_its_effectiveness():
    with pytest.raises(ScenarioError, match=r"actuator_failures\[0\]: kind = 'loss_of_effectiveness' needs "
                                            r"effectiveness"):
        parse_scenario(_data(actuator_failures=[{"agent": "F1", "kind": "loss_of_effectiveness", "onset": 5.0}]))
    with pytest.raises(ScenarioError, match=r"kind = 'loss_of_effectiveness' needs effectiveness"):
        ActuatorFailure("loss_of_effectiveness", 5.0)
    assert ActuatorFailure("loss_of_effectiveness", 5.0, effectiveness=0.0).effectiveness == 0.0


@pytest.mark.parametrize("kind, setting, value", [
    ("lock_in_place", "effectiveness", 0.5), ("lock_in_place", "value", 1.0), ("hard_over", "effectiveness", 0.5),
    ("floating", "effectiveness", 0.5), ("loss_of_effectiveness", "value", 3.0)])
def test_settings_the_failure_kind_does_not_read_are_warned_of_in_a_scenario_and_refused_in_python(kind, setting,
                                                                                                    value):
    """A scenario warns and drops them (a campaign may sweep the kind over a base that sets them); the
    Python API, where nothing is swept, refuses them."""
    entry = {"agent": "F1", "kind": kind, "onset": 5.0, setting: value}
    if kind == "hard_over":
        entry["value"] = 1.0
    if kind == "loss_of_effectiveness":
        entry["effectiveness"] = 0.5
    scenario = parse_scenario(_data(actuator_failures=[entry]))
    with pytest.warns(UnusedSettingWarning, match=rf"actuator_failures\[0\]: {setting} = {value} is not used by "
                                                  rf"kind = '{kind}' \(.*\)"):
        (failure,) = scenario.build().actuator_failures[1]
    assert getattr(failure, setting) is None and failure.kind == kind
    with pytest.raises(ScenarioError, match=rf"^{setting} = {value} is not used by kind = '{kind}'"):
        ActuatorFailure(**{key: v for key, v in entry.items() if key != "agent"})


def test_each_failure_kind_takes_its_own_settings():
    entries = [{"agent": "F1", "kind": "lock_in_place", "onset": 5.0},
               {"agent": "F2", "kind": "hard_over", "onset": 5.0, "value": -3.0},
               {"agent": "F3", "kind": "floating", "onset": 5.0},
               {"agent": "L", "kind": "loss_of_effectiveness", "onset": 5.0, "effectiveness": 0.4}]
    failures = parse_scenario(_data(actuator_failures=entries)).build().actuator_failures
    assert [(f.kind, f.value, f.effectiveness) for agent in (1, 2, 3, 0) for f in failures[agent]] == [
        ("lock_in_place", None, None), ("hard_over", -3.0, None), ("floating", None, None),
        ("loss_of_effectiveness", None, 0.4)]


def test_a_sinusoid_with_a_negative_frequency_is_refused():
    with pytest.raises(ScenarioError, match=r"Sinusoid angular_frequency must be a finite number >= 0, got -1"):
        Sinusoid(0.5, -1.0)
    data = _data()
    data["faults"][0]["angular_frequency"] = -1.0
    with pytest.raises(ScenarioError, match=r"^invalid scenario:\n  faults\[0\]: Sinusoid angular_frequency must be a "
                                            r"finite number >= 0"):
        parse_scenario(data).build()


def test_a_sinusoid_at_or_above_the_nyquist_rate_of_the_step_is_warned_of():
    data = _data()
    data["faults"][0]["angular_frequency"] = 400.0  # dt = 0.01 s: pi / dt = 314 rad/s
    with pytest.warns(AliasedSignalWarning, match=r"^faults\[0\]\.angular_frequency = 400 rad/s is at or above the "
                                                  r"Nyquist rate pi / simulation\.dt = 314\.2 rad/s"):
        parse_scenario(data).build()
    data["faults"][0]["angular_frequency"] = 300.0
    with warnings.catch_warnings():
        warnings.simplefilter("error", AliasedSignalWarning)
        parse_scenario(data).build()


def _with_disturbance(name: str, **settings):
    """paper_no_wind without flight, with [disturbances.<name>] switched on and given ``settings``."""
    data = _data(control={"source": "zero"})
    del data["flight"]
    data["disturbances"][name] = {**data["disturbances"].get(name, {}), "enabled": True, **settings}
    return parse_scenario(data)


def test_a_wind_gust_at_or_above_the_nyquist_rate_of_the_step_is_warned_of_as_a_sinusoid():
    """80 Hz at dt = 0.01 s (Nyquist 50 Hz) passed without a word, where a sinusoidal fault above pi / dt warns."""
    with pytest.warns(AliasedSignalWarning, match=r"^disturbances\.wind\.gust_frequency_hz = 80 Hz is at or above the "
                                                  r"Nyquist rate 1 / \(2 simulation\.dt\) = 50 Hz: steps of 0\.01 s "
                                                  r"cannot resolve the gust"):
        _with_disturbance("wind", gust_frequency_hz=80.0).check_run_length()
    with warnings.catch_warnings():
        warnings.simplefilter("error", AliasedSignalWarning)
        _with_disturbance("wind", gust_frequency_hz=49.0).check_run_length()
        _with_disturbance("wind", gust_frequency_hz=80.0, enabled=False).check_run_length()


@pytest.mark.parametrize("name, period, message", [
    ("damage", 0.001, r"disturbances\.damage\.sample_period = 0\.001 s is shorter than simulation\.dt = 0\.01 s: the "
                      r"run reads one sample per step and skips those in between"),
    ("damage", 0.015, r"disturbances\.damage\.sample_period = 0\.015 s is no whole number of steps of simulation\.dt "
                      r"= 0\.01 s: .* unequal times \(1 or 2 steps\)"),
    ("wind", 0.005, r"disturbances\.wind\.sample_period = 0\.005 s is shorter than simulation\.dt"),
    ("wind", 0.025, r"disturbances\.wind\.sample_period = 0\.025 s is no whole number .* \(2 or 3 steps\)"),
])
def test_a_held_sample_period_shorter_than_the_step_or_between_steps_is_warned_of(name, period, message):
    """Accepted silently: a period below dt skips samples, one between steps holds them for unequal times."""
    from wingwatch.scenario import SamplePeriodWarning

    with pytest.warns(SamplePeriodWarning, match=rf"^{message}"):
        _with_disturbance(name, sample_period=period).check_run_length()
    with warnings.catch_warnings():
        warnings.simplefilter("error", SamplePeriodWarning)
        for whole in (0.01, 0.03, 0.1):
            _with_disturbance(name, sample_period=whole).check_run_length()
        _with_disturbance(name, sample_period=period, enabled=False).check_run_length()


@pytest.mark.parametrize("where, edit, message", [
    ("damage", lambda d: d["disturbances"]["damage"].update(shared="yes"),
     r"disturbances\.damage\.shared: got 'yes'; a switch takes true or false"),
    ("damage", lambda d: d["disturbances"]["damage"].update(enabled=1),
     r"disturbances\.damage\.enabled: got 1; a switch takes true or false"),
    ("faults", lambda d: d["faults"][0].update(enabled="false"),
     r"faults\[0\]\.enabled: got 'false'; a switch takes true or false"),
    ("health", lambda d: d.update(health={"accommodate": 1}), r"health\.accommodate: got 1; a switch"),
    ("comms", lambda d: d.update(communication_failures=[{"agent": "F1", "kind": "receiver", "start": 1.0,
                                                          "leave": 0}]),
     r"communication_failures\[0\]\.leave: got 0; a switch takes true or false"),
    ("flight", lambda d: d.update(flight={"leader_path": {"kind": "turn", "loop": "no"}}),
     r"flight\.leader_path\.loop: got 'no'; a switch takes true or false"),
])
def test_switches_take_only_true_or_false(where, edit, message):
    data = _data()
    edit(data)
    with pytest.raises(ScenarioError, match=message):
        parse_scenario(data)


def test_switches_take_python_and_numpy_booleans():
    data = _data()
    data["disturbances"]["damage"]["shared"] = np.True_
    data["faults"][0]["enabled"] = False
    scenario = parse_scenario(data)
    assert scenario.disturbances.damage.shared is True and scenario.faults[0].enabled is False


def test_an_exponential_fault_with_a_negative_rate_is_refused():
    with pytest.raises(ScenarioError, match=r"^Exponential rate_constant must be >= 0 1/s, got -0\.5: "
                                            r".* grows without bound"):
        Exponential(1.0, -0.5)
    data = _data()
    data["faults"][2]["rate_constant"] = -0.2
    with pytest.raises(ScenarioError, match=r"^invalid scenario:\n  faults\[2\]: Exponential rate_constant must be "
                                            r">= 0"):
        parse_scenario(data).build()
    assert Exponential(1.0, 0.0).value(np.array([5.0])).tolist() == [1.0]  # rate 0: a constant


def test_the_old_key_rate_of_an_exponential_fault_gives_the_same_signal_with_a_warning():
    """paper_no_wind's faults[2] is Table 1's follower 3, -2 exp(-0.2 t) from 20 s: given as rate_constant (the
    field of Exponential) or by its old name rate, the same signal; only the old name warns, and only once."""
    table_1 = [(0, Exponential(-2.0, 0.2, 20.0))]
    new = _data()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RenamedKeyWarning)
        assert parse_scenario(new).build().faults.faults[3] == table_1
    old = _data()
    old["faults"][2]["rate"] = old["faults"][2].pop("rate_constant")
    with pytest.warns(RenamedKeyWarning, match=r"^faults\[2\]\.rate is now called rate_constant \(as in "
                                               r"wingwatch\.signals\.Exponential\)"):
        scenario = parse_scenario(old)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RenamedKeyWarning)
        assert scenario.build().faults.faults[3] == table_1
        assert scenario.with_overrides(seed=1).faults[2].rate_constant == 0.2  # stored under the new name
    old["faults"][2]["rate_constant"] = 0.3
    with pytest.raises(ScenarioError, match=r"faults\[2\] gives both rate and rate_constant; rate is the old name"):
        parse_scenario(old)


def test_numpy_real_scalars_are_accepted_by_the_signals_failures_and_scenarios():
    step, sine = Step(np.float32(2.0), np.float32(1.0)), Sinusoid(np.float32(0.5), np.float32(1.0))
    assert step.onset == 1.0 and sine.value(np.array([0.0]))[0] == pytest.approx(0.5)
    ActuatorFailure("hard_over", np.float32(1.0), value=np.float32(2.0))
    CommunicationFailure(np.int64(1), "receiver", np.float32(1.0), np.float32(2.0))
    scenario = parse_scenario({"simulation": {"duration": np.float32(10.0), "record_dt": np.float64(0.1)}})
    assert scenario.build().duration == 10.0


def test_a_numpy_float32_duration_is_accepted_by_the_simulation():
    simulation = Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1), DisturbanceModel(1),
                            duration=np.float32(10.0))
    assert simulation.duration == 10.0


# 6. `wingwatch check` counts every kind of fault --------------------------------------------------------
def test_check_counts_actuator_and_communication_failures():
    result = runner.invoke(app, ["check", "multi_fault"])
    assert result.exit_code == 0, result.output
    assert ("ok: multi_fault: 4 agents, 0 additive fault(s), 1 actuator failure(s), 1 communication failure(s), "
            "200 s at dt = 0.01 s") in _said(result)


def test_check_leaves_switched_off_faults_out_of_the_count(tmp_path):
    text = builtin_scenario_path("comf_follower2").read_text()
    data = tomllib.loads(text)
    assert len(data["faults"]) == 3 and len(data["communication_failures"]) == 1
    path = tmp_path / "s.toml"
    path.write_text(text.replace("[[communication_failures]]", "[[communication_failures]]\nenabled = false"))
    result = runner.invoke(app, ["check", str(path)])
    assert "3 additive fault(s), 0 actuator failure(s), 0 communication failure(s)" in _said(result), result.output


@pytest.mark.parametrize("section, key, text", [("simulation", "duration", "30"), ("simulation", "runs", "3"),
                                                ("estimator", "mu", "1.2")])
def test_a_number_in_quotes_is_refused_where_only_a_number_is_wanted(section, key, text):
    """Lax validation read "30" as 30; a campaign file refuses it, so does a scenario now."""
    data = load_scenario("paper_no_wind").model_dump()
    data[section][key] = text
    with pytest.raises(ScenarioError, match=rf"{section}\.{key}: '{text}' is a number in quotes; write it without"):
        parse_scenario(data)


# 7. settings given twice, and runs too long to check or simulate ----------------------------------------
#: The keys both [estimator] and [estimator.design] accept: the weights of the design.
SHARED_ESTIMATOR_KEYS = sorted(set(EstimatorSection.model_fields) & {f.name for f in dataclasses.fields(DesignOptions)})


@pytest.mark.parametrize("weight", SHARED_ESTIMATOR_KEYS)
def test_a_weight_given_in_estimator_and_in_its_design_table_with_two_values_is_refused(weight):
    """[estimator.design]'s value silently won: rho1 = 0.5 with design.rho1 = 0.9 designed for 0.9."""
    estimator = {"gains": "design", weight: 0.5, "design": {weight: 0.9}}
    with pytest.raises(ScenarioError, match=rf"estimator: {weight} = 0\.5 and design\.{weight} = 0\.9 differ: "
                                            r"both are a weight the design uses"):
        parse_scenario(_data(estimator=estimator))
    estimator["design"][weight] = 0.5  # the same value twice says one thing
    assert parse_scenario(_data(estimator=estimator)).estimator.design == {weight: 0.5}


def test_the_shared_estimator_keys_are_the_weights():
    assert SHARED_ESTIMATOR_KEYS == sorted(WEIGHT_DEFAULTS)


@pytest.mark.parametrize("duration, dt, steps", [(1e12, 0.01, "1e+14"), (400.0, 1e-9, "4e+11")])
def test_a_run_of_more_steps_than_a_run_can_take_is_refused_naming_duration_dt_and_steps(duration, dt, steps):
    """check allocated the whole grid (728 TiB for 1e12 s) and died of a MemoryError instead."""
    message = re.escape(f"duration = {duration:g} s at dt = {dt:g} s is {steps} steps; a run takes at most 2**32")
    with pytest.raises(ScenarioError, match=rf"simulation: {message}"):
        parse_scenario(_data(simulation={"duration": duration, "dt": dt, "record_dt": 0.1}))
    with pytest.raises(ScenarioError, match=rf"^{message}"):
        Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1), DisturbanceModel(1),
                   duration=duration, dt=dt)
    parse_scenario(_data(simulation={"duration": 4e7, "dt": 0.01}))  # 4e9 steps: long, but a run


def _long_run(duration: float = 1e5, **simulation) -> dict:
    """paper_no_wind without flight for ``duration`` s (1e7 steps of 0.01 s), plus a sinusoid of period 62,832 s."""
    data = _data(simulation={"duration": duration, **simulation}, control={"source": "zero"})
    del data["flight"]
    data["faults"].append({"agent": "F2", "kind": "sinusoid", "amplitude": 0.5, "angular_frequency": 1e-4})
    return data


def _peak_traced_memory(action) -> float:
    """The peak memory (MB) that numpy and Python allocate while ``action()`` runs."""
    tracemalloc.start()
    try:
        action()
        return tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()


def test_the_faults_below_the_threshold_of_a_long_run_are_found_from_a_bounded_sample():
    """The peak |f| was taken on all 1e7 steps of the run (250 MB here, 24 GB for 1e7 s); the advice is the same."""
    scenario = parse_scenario(_long_run())
    with pytest.warns(BelowThresholdWarning) as caught:
        assert _peak_traced_memory(scenario.build) < 50
    message, = [str(w.message) for w in caught if w.category is BelowThresholdWarning]
    assert message.startswith(f"health: faults[0] (L, peak |f| 0.5), faults[2] (F3, peak |f| {2 * np.exp(-4):.3g}), "
                              "faults[3] (F2, peak |f| 0.5) stay below")  # F2's period is longer than 1e5 steps


def test_check_of_a_long_run_allocates_neither_its_steps_nor_its_records(tmp_path):
    path = tmp_path / "long.toml"  # 1e7 steps, and as many records: 160 MB of record times
    path.write_text(builtin_scenario_path("paper_no_wind").read_text().replace(
        "duration = 400.0", "duration = 1e5").replace("record_dt = 0.1 ", "record_dt = 0.01 "))
    results = []
    assert _peak_traced_memory(lambda: results.append(runner.invoke(app, ["check", str(path)]))) < 50
    assert results[0].exit_code == 0, results[0].output


# 8. names of the model's channels, references of switched-off entries ---------------------------------
@pytest.mark.parametrize("names, labels, message", [
    ("state_names", ("X", "X", "omega", "psi"), "state_names must be unique; 'X' names several states"),
    ("output_names", ("y", "y", "y"), "output_names must be unique; 'y' names several outputs"),
    ("state_names", ("X", "X", "w", "w"), "state_names must be unique; 'X', 'w' name several states"),
    ("state_names", ("X", "Y", "w"), "state_names has 3 names for 4 states"),
    ("state_names", ("X", "Y", " ", "w"), "state_names must be non-empty strings, got ' '"),
    ("output_names", ("y", 2, "z"), "output_names must be non-empty strings, got 2"),
    ("state_names", ("X", "Y", "w/s", "psi"), r"state_names: 'w/s' holds a '/', a '\\' or a NUL character; labels "
                                              r"name figure files \(fig09_states_X.png\), where these break the path"),
    ("fault_names", ("a\\b",), r"fault_names: 'a\\\\b' holds a '/'.*")])
def test_a_name_given_to_two_channels_of_the_model_is_refused(names, labels, message):
    """Two states named X were accepted, and `run` failed drawing the figures (the results' state coordinate)."""
    base = paper_model()
    with pytest.raises(ModelError, match=rf"^{message}$"):
        LinearModel(**{name: getattr(base, name) for name in "ABCEF"}, **{names: labels})


@pytest.mark.parametrize("names, given", [("state_names", "xyzw"), ("output_names", "abc")])
def test_the_model_s_names_given_as_one_string_are_refused_as_a_topology_s_labels_are(names, given):
    """state_names = 'xyzw' was split into the names x, y, z, w."""
    base = paper_model()
    count = {"state_names": 4, "output_names": 3}[names]
    with pytest.raises(ModelError, match=rf"^{names} must be a sequence of {count} names, not the single string "
                                         rf"'{given}'$"):
        LinearModel(**{name: getattr(base, name) for name in "ABCEF"}, **{names: given})


def test_a_scenario_whose_model_names_two_states_alike_is_refused_by_check(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(builtin_scenario_path("multi_fault").read_text().replace(
        'state_names = ["X", "Y"', 'state_names = ["X", "X"'))
    result = runner.invoke(app, ["check", str(path)])
    said = f"error: {path}: invalid scenario: model: state_names must be unique; 'X' names several states"
    assert result.exit_code == 2 and said in _said(result), result.output


def test_state_names_given_with_the_paper_preset_name_its_states():
    """[model] state_names beside the preset (or without matrices) were ignored without a word."""
    from wingwatch.scenario import parse_scenario

    for model in ({"state_names": ["x", "y", "w", "p"]}, {"preset": "paper", "state_names": ["x", "y", "w", "p"]}):
        built = parse_scenario({"name": "named", "model": model}).build_model()
        assert built.state_names == ("x", "y", "w", "p")
        np.testing.assert_array_equal(built.A, paper_model().A)
    with pytest.raises(ScenarioError, match="state_names must be unique; 'x' names several states"):
        parse_scenario({"name": "named", "model": {"state_names": ["x", "x", "w", "p"]}}).build_model()


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["faults"][1].update(agent="F9"), r"faults\[1\]\.agent: unknown agent 'F9'; agents are"),
    (lambda d: d["faults"][1].update(channel=1), r"faults\[1\]\.channel: 1 outside 0\.\.0: the model has 1 fault "
                                                 r"channel$"),
    (lambda d: d.update(actuator_failures=[{"agent": 4, "kind": "lock_in_place", "onset": 5.0}]),
     r"actuator_failures\[0\]\.agent: unknown agent 4; agents are L, F1, F2, F3 \(indices 0\.\.3\)$"),
    (lambda d: d.update(actuator_failures=[{"agent": "F1", "kind": "floating", "onset": 5.0, "channel": 2}]),
     r"actuator_failures\[0\]\.channel: 2 outside 0\.\.0: the model has 1 input$"),
    (lambda d: d.update(communication_failures=[{"agent": "F9", "kind": "receiver", "start": 5.0}]),
     r"communication_failures\[0\]\.agent: unknown agent 'F9'"),
    (lambda d: d["disturbances"]["damage"].update(channel=1), r"disturbances\.damage\.channel: 1 outside 0\.\.0"),
    (lambda d: d["disturbances"]["wind"].update(channel=1), r"disturbances\.wind\.channel: 1 outside 0\.\.0"),
])
def test_the_references_of_a_switched_off_entry_are_checked(edit, message):
    """A fault of agent F9 switched off passed, and failed only at the campaign sweep point that switched it on."""
    data = _data()
    edit(data)
    for enabled in (False, True):  # the same message either way
        for entry in [data["faults"][1], *data.get("actuator_failures", []),
                      *data.get("communication_failures", []), *data["disturbances"].values()]:
            entry["enabled"] = enabled
        with pytest.raises(ScenarioError, match=rf"^invalid scenario:\n  {message}"):
            parse_scenario(data).build()


def test_check_refuses_a_switched_off_fault_of_an_unknown_agent(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(builtin_scenario_path("paper_no_wind").read_text().replace(
        'agent = "F1"\nkind = "step"', 'agent = "F9"\nkind = "step"\nenabled = false'))
    result = runner.invoke(app, ["check", str(path)])
    assert result.exit_code == 2, result.output
    said = (f"error: {path}: invalid scenario: faults[1].agent: unknown agent 'F9'; agents are L, F1, F2, F3 "
            "(indices 0..3)")
    assert said in _said(result)


# 9. times in messages ---------------------------------------------------------------------------------
def test_a_window_outside_the_run_names_the_run_s_times_without_float_noise():
    """The last record of a 400 s run at 0.1 s was at 3999 * 0.1 s: it read "(0.0..399.90000000000003 s)". The
    record times are decimal multiples now; results of earlier versions keep the noisy ones."""
    from wingwatch import plots

    ds = Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1), DisturbanceModel(1)).run()
    assert float(ds.time[-1]) == 399.9
    noisy = ds.assign_coords(time=np.arange(ds.sizes["time"]) * 0.1)  # as earlier versions recorded them
    assert float(noisy.time[-1]) == 3999 * 0.1 != 399.9
    with pytest.raises(ScenarioError, match=r"window \(500\.0, 600\.0\) s holds fewer than 2 records of the run "
                                            r"\(0\.\.399\.9 s\)$"):
        plots.plot_faults(noisy, "f", window=(500.0, 600.0))


@pytest.mark.parametrize("grid, message", [
    ({"duration": 0.1 + 0.2, "dt": 0.07}, "duration 0.3 s is not a multiple of dt 0.07 s"),
    ({"duration": 1.0, "dt": 0.01, "record_dt": 0.1 + 0.2 + 0.005},
     "record_dt 0.305 s must be a multiple of dt 0.01 s"),
])
def test_the_time_grid_s_errors_print_its_times_without_float_noise(grid, message):
    with pytest.raises(ScenarioError, match=rf"^{re.escape(message)}$"):
        Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1), DisturbanceModel(1), **grid)


# 10. errors name the file and the key as the user wrote it -------------------------------------------------
@pytest.mark.parametrize("topology, message", [
    ({"n_agents": 4, "edges": [[0, 1], [2, 3]]}, "topology.edges: agents F2, F3 are not connected to the leader L"),
    ({"n_agents": 4, "edges": []}, "topology.edges: agents F1, F2, F3 are not connected to the leader L"),
    ({"n_agents": 3, "edges": [[1, 0], [1, 2]], "directed": True},
     "topology.edges: agent F2 is not reachable from the leader L"),
    ({"n_agents": 3, "edges": [[0, 1], [0, 2]], "directed": True},
     "topology.edges: agents F1, F2 are not reachable from the leader L"),
    ({"adjacency": [[0, 1, 0], [1, 0, 0], [0, 0, 0]]}, "topology.adjacency: agent F2 is not connected"),
])
def test_a_graph_the_leader_does_not_reach_is_refused_under_the_key_that_gives_it_when_flying(topology, message):
    """It was filed under `simulation:`, found when the Simulation was built. The paper's scenarios fly the
    formation, whose slots need the leader's broadcast: the message says so."""
    scenario = parse_scenario(_data(topology=topology, faults=[], communication_failures=[]))
    assert scenario.control.source == "flight"
    with pytest.raises(ScenarioError, match=rf"^invalid scenario:\n  {re.escape(message)}.*: the flight layer flies "
                                            r"each follower to its slot in the leader's frame, computed from the "
                                            r"leader's broadcast"):
        scenario.build_topology()


def test_without_the_flight_layer_a_follower_the_leader_does_not_reach_is_simulated_with_a_warning():
    """F3 hears no one (edges are [receiver, sender]); F2 hears F1 and F3. Without the flight layer nothing
    needs the leader: the scenario builds, warning of F3 alone, and runs."""
    from wingwatch.topology import CutOffAtStartWarning

    data = _data(topology={"n_agents": 5, "edges": [[1, 0], [2, 1], [2, 3], [4, 2]], "directed": True},
                 faults=[], communication_failures=[], control={"source": "zero"})
    data.pop("flight")
    data["simulation"]["duration"] = 2.0
    with pytest.warns(CutOffAtStartWarning, match=r"^agent F3 is not reachable from the leader L in the starting "
                                                  r"graph, and simulated so"):
        simulation = parse_scenario(data).build()
    assert simulation.topology.unreachable_from_leader() == [3]
    assert np.isfinite(simulation.run(variables=["f_hat"]).f_hat.values).all()


@pytest.mark.parametrize("changes, message", [
    ({"initial_state": [1.0, 2.0]}, "initial_state: must be 4 numbers (a state of the model, the same for every "
                                    "UAV) or 4 rows of 4 (one state per UAV); got 2 numbers"),
    ({"initial_state": [[0.0] * 4] * 4, "topology": {"family": "line", "n_agents": 3}},
     "initial_state: must be 4 numbers (a state of the model, the same for every UAV) or 3 rows of 4 (one state per "
     "UAV); got 4 rows of 4"),
    ({"initial_state": [[0.0] * 4] * 4, "model": SMALL_MODEL, "estimator": {"gains": "design"}},
     "initial_state: must be 2 numbers (a state of the model, the same for every UAV) or 4 rows of 2"),
])
def test_an_initial_state_of_the_wrong_shape_is_refused_when_the_file_is_read(changes, message):
    """It was found when the Simulation was built: `simulation: initial_state must have shape (4,) or (4, 4)`."""
    data = _data(**changes)
    data.pop("flight")
    data["control"] = {"source": "zero"}
    with pytest.raises(ScenarioError, match=rf"^invalid scenario:\n  {re.escape(message)}"):
        parse_scenario(data)


def test_an_initial_state_of_either_right_shape_is_accepted():
    """One state (n,) is every UAV's; (N, n) gives each UAV its own row."""
    shared = parse_scenario(_data(initial_state=[1.0, 0.0, 0.0, 0.0])).build().initial_state
    assert shared.tolist() == [[1.0, 0.0, 0.0, 0.0]] * 4
    rows = [[1.0, 0.0, 0.0, 0.0], [0.0, 2.0, 0.0, 0.0], [0.0, 0.0, 3.0, 0.0], [0.0, 0.0, 0.0, 4.0]]
    assert parse_scenario(_data(initial_state=rows)).build().initial_state.tolist() == rows


@pytest.mark.parametrize("changes, message", [
    ({"health": {"period": 0.015, "window": 0.03}}, "health.period: 0.015 s must be a whole number >= 1 of steps of "
                                                    "simulation.dt = 0.01 s"),
    ({"health": {"period": 0.005}}, "health.period: 0.005 s must be a whole number >= 1 of steps"),
    ({"health": {}, "simulation": {"duration": 3.0, "dt": 0.03, "record_dt": 0.3}},
     "health.period: 0.1 s (the default) must be a whole number >= 1 of steps of simulation.dt = 0.03 s"),
    ({"health": None, "collisions": {}, "simulation": {"duration": 3.0, "dt": 0.03, "record_dt": 0.3}},
     "collisions: the collision supervisor's period, 0.1 s without a health monitor, must be a whole number"),
])
def test_a_supervisor_period_between_steps_is_refused_naming_health_period(changes, message):
    """It was `simulation: supervisor_period 0.015 s must be a multiple of dt 0.01 s`, an internal name."""
    with pytest.raises(ScenarioError, match=rf"^invalid scenario:\n  {re.escape(message)}"):
        parse_scenario(_data(**changes))
    unsupervised = {**changes, "health": {**(changes["health"] or {}), "enabled": False}, "collisions": None}
    assert parse_scenario(_data(**unsupervised)).supervisor_period is None  # no supervisor: no period to check


def test_a_period_between_steps_is_told_before_the_default_window_it_does_not_divide():
    """It said only "health.window: 2 s must be a whole number ... of evaluation periods" until the window was
    changed, and then the period's error."""
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(_data(health={"period": 0.015}))
    assert str(caught.value) == ("invalid scenario:\n  health.period: 0.015 s must be a whole number >= 1 of steps "
                                 "of simulation.dt = 0.01 s: the supervisors are called at steps of the run")


def _file(tmp_path, text: str, name: str = "s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, message", [
    ('name = "x"\n[simulation]\nduraton = 3.0\n', "invalid scenario: simulation.duraton: unknown key 'duraton'; "
                                                  "keys are duration, dt, record_dt, estimator_input, runs, record, "
                                                  "record_agents (did you mean 'duration'?)"),
    ('[simulation]\nduration = 20.0\n[control]\nsource = "flight"\n[topology]\nn_agents = 4\n'
     'edges = [[0, 1], [2, 3]]\n', "invalid scenario: topology.edges: agents F2, F3 are not connected to the leader "
                                   "L: the flight layer flies each follower"),
    ('initial_state = [1.0, 2.0]\n[simulation]\nduration = 20.0\n', "invalid scenario: initial_state: must be 4"),
    ('[simulation]\nduration = 20.0\n[health]\nperiod = 0.015\nwindow = 0.03\n', "invalid scenario: health.period:"),
])
@pytest.mark.parametrize("command", ["check", "run"])
def test_check_and_run_name_the_file_before_the_key(tmp_path, monkeypatch, command, text, message):
    """Only a TOML syntax error named the file; `invalid scenario: simulation.duraton: ...` did not."""
    monkeypatch.chdir(tmp_path)
    _file(tmp_path, text, "typo_key.toml")
    result = runner.invoke(app, [command, "typo_key.toml", "--out", "out"][:2 if command == "check" else 4])
    assert result.exit_code == 2, result.output
    assert _said(result).startswith(f"error: typo_key.toml: {message}"), result.output
    assert "simulation: " not in result.output


def test_load_scenario_names_the_file_as_given_and_a_built_in_by_name(tmp_path):
    path = _file(tmp_path, 'seed = -1\n')
    with pytest.raises(ScenarioError, match=rf"^{re.escape(str(path))}: invalid scenario:\n  seed: Input should be"):
        load_scenario(path)
    from wingwatch.tomlfiles import file_label

    assert file_label("paper_wind", "scenario", ["paper_wind"]) == "built-in scenario paper_wind"
    assert load_scenario("paper_wind").source_file == "built-in scenario paper_wind"
    assert load_scenario("paper_wind").with_overrides(seed=4).source_file == "built-in scenario paper_wind"
    assert parse_scenario({}).source_file == ""  # not from a file: the errors name no file


def test_a_campaign_names_its_file_as_given_and_then_its_base_scenario(tmp_path, monkeypatch):
    from wingwatch.campaign import load_campaign

    monkeypatch.chdir(tmp_path)
    _file(tmp_path, 'scenario = "paper_wind"\nruns = 1\n[sampling]\nruns = 3\n', "c.toml")
    with pytest.raises(ScenarioError, match=r"^c\.toml: invalid campaign:\n  sampling\.runs: unknown key 'runs'; "
                                            r"keys are points, seed \(runs is a top-level key: top-level keys must "
                                            r"come before the first \[table\]\)"):
        load_campaign("c.toml")
    _file(tmp_path, '[simulation]\nduraton = 3.0\n', "base.toml")
    _file(tmp_path, 'scenario = "base.toml"\nruns = 1\n', "c.toml")
    with pytest.raises(ScenarioError, match=rf"^c\.toml: scenario: {re.escape(str(tmp_path / 'base.toml'))}: "
                                            r"invalid scenario:\n  simulation\.duraton"):
        load_campaign("c.toml")


@pytest.mark.parametrize("data, message", [
    ({"seed": "3"}, "seed: '3' is a number in quotes; write it without them"),
    ({"simulation": {"duration": "10"}}, "simulation.duration: '10' is a number in quotes; write it without them"),
    ({"simulation": {"duration": 20.0, "seed": 3}}, "simulation.seed: unknown key 'seed'; keys are duration, dt, "
                                                     "record_dt, estimator_input, runs, record, record_agents (seed "
                                                     "is a top-level key: top-level keys must come before the first "
                                                     "[table])"),
    ({"control": {"source": "flight"}, "flight": {"name": "x"}}, f"flight.name: unknown key 'name'; keys are "
                                                                 f"{', '.join(FlightConfig.model_fields)} (name is "
                                                                 "a top-level key: top-level keys must come before "
                                                                 "the first [table])"),
    ({"colour": "red"}, "colour: unknown key 'colour'; keys are name, description, seed, simulation, model, topology, "
                        "estimator, initial_state, faults, actuator_failures, disturbances, control, flight, "
                        "communication_failures, reconfiguration, health, collisions"),
    ({"simulation": {"duraton": 3.0, "dtt": 0.1}}, "simulation.duraton: unknown key 'duraton'; keys are duration, dt, "
                                                   "record_dt, estimator_input, runs, record, record_agents (did you "
                                                   "mean 'duration'?)\n  simulation.dtt: unknown key 'dtt'; keys are "
                                                   "duration, dt, record_dt, estimator_input, runs, record, "
                                                   "record_agents (did you mean 'dt'?)"),
    ({"faults": [{"agent": 1, "kind": "exponential", "amplitude": 1.0, "rate_constant": 0.1, "phase": 0.0}]},
     "faults[0].phase: unknown key 'phase'; keys are agent, channel, onset, enabled, kind, amplitude, rate_constant, "
     "time_origin"),  # the keys of its kind (a sinusoid has a phase): none close
])
def test_errors_are_located_by_the_dotted_key(data, message):
    """`seed = "3"` was located at `(file)`, a quoted number at `simulation: duration = '10'`; a key written after
    a [table] header, which TOML puts in that table, is told where top-level keys go. An unknown key was "Extra
    inputs are not permitted": it is told the keys of its table (of a fault, those of its kind) and the closest,
    each unknown key of a table on its line."""
    with pytest.raises(ScenarioError, match=rf"^invalid scenario:\n  {re.escape(message)}$"):
        parse_scenario(data)


# 11. entries that can never act ---------------------------------------------------------------------------
def _radio_failures(*failures: dict):
    """paper_no_wind without flight or health, with these communication failures (F2's, by default)."""
    data = _data(control={"source": "zero"}, health=None)
    del data["flight"]
    data["communication_failures"] = [{"agent": "F2", "kind": "transceiver", **failure} for failure in failures]
    return parse_scenario(data)


@pytest.mark.parametrize("failures, unused", [
    ([{"start": 5.0}, {"start": 10.0}], ["communication_failures[1] (F2's transceiver from 10 s) is not used: F2 has "
                                         "left the formation at 5 s (communication_failures[0]), so its radio is shut "
                                         "down and the failure never acts"]),
    ([{"start": 10.0, "end": 12.0}, {"start": 5.0}], ["communication_failures[0] (F2's transceiver from 10 s) is not "
                                                      "used: F2 has left the formation at 5 s (communication_failures"
                                                      "[1])"]),
    ([{"start": 5.0}, {"start": 5.0, "kind": "receiver"}], ["communication_failures[1] (F2's receiver from 5 s) is not "
                                                            "used: F2 has left the formation at 5 s"]),
    ([{"start": 5.0}, {"start": 8.0}, {"start": 9.0, "agent": "F1"}], ["communication_failures[1] (F2's transceiver "
                                                                       "from 8 s)"]),
])
def test_a_radio_failure_of_a_uav_that_has_left_by_its_start_is_warned_of(failures, unused):
    """F2 failing for good at 5 s, and again at 10 s: the second was dropped without an event or a warning."""
    with pytest.warns(UnusedSettingWarning) as caught:
        _radio_failures(*failures).build()
    said = [str(w.message) for w in caught if w.category is UnusedSettingWarning]
    assert len(said) == len(unused) and all(text.startswith(start) for text, start in zip(said, unused)), said


@pytest.mark.parametrize("failures", [
    [{"start": 5.0, "end": 8.0}, {"start": 10.0}],  # the first ends: F2 stays until 10 s
    [{"start": 5.0, "leave": False}, {"start": 10.0}],  # the first keeps F2 in the formation
    [{"start": 5.0}, {"start": 10.0, "enabled": False}],
])
def test_radio_failures_that_act_are_not_warned_of(failures):
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnusedSettingWarning)
        _radio_failures(*failures).build()


def _health_warnings(health: dict, duration: float = 5.0) -> list[str]:
    """The messages of the UnusedSettingWarnings and ShortRunWarnings of building paper_no_wind, shortened and
    without its faults (whose onsets a short run would warn of)."""
    from wingwatch.scenario import UnusedSettingWarning
    from wingwatch.timing import ShortRunWarning

    data = _data(health=health, faults=[])
    data["simulation"] = {"duration": duration}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parse_scenario(data).build()
    return [str(w.message) for w in caught if w.category in (UnusedSettingWarning, ShortRunWarning)]


def test_more_common_cause_agents_than_uavs_is_warned_of():
    """common_cause_agents = 10 on 4 UAVs was accepted silently: no event can ever be raised."""
    assert _health_warnings({"common_cause_agents": 10}) == [
        "health.common_cause_agents (10 is more than the formation's 4 UAVs, so no common_cause_suspected event can "
        "be raised; give at most 4, 0 to switch the event off, or leave it out for the default) is not used"]
    assert _health_warnings({"common_cause_agents": 4}) == []
    assert _health_warnings({"common_cause_agents": 0}) == []  # off, said so: nothing to warn of


def test_one_common_cause_agent_is_refused():
    """1 is neither a group of UAVs nor the off value 0."""
    with pytest.raises(ScenarioError, match=r"health.common_cause_agents: 1 UAV alarming alone is no common cause: "
                                            "give at least 2 UAVs, or 0 to raise no common_cause_suspected event"):
        parse_scenario(_data(health={"common_cause_agents": 1}))


def test_a_confirm_count_beyond_the_run_s_evaluations_is_warned_of():
    """confirm = 100000 in a 5 s run was accepted silently: 5 s / 0.1 s = 50 evaluations, never 100000 in a row."""
    assert _health_warnings({"confirm": 100000}) == [
        "health.confirm = 100000 is more than the 50 evaluations of the run (simulation.duration = 5 s, "
        "health.period = 0.1 s): no alarm can be confirmed, so the monitor never raises one; lower confirm or "
        "lengthen the run"]
    assert _health_warnings({"confirm": 50}) == []  # an alarm at the last evaluation is still possible
    assert _health_warnings({"period": 2.0}) == [
        "health.confirm = 3 (the default) is more than the 2 evaluations of the run (simulation.duration = 5 s, "
        "health.period = 2 s): no alarm can be confirmed, so the monitor never raises one; lower confirm or "
        "lengthen the run"]


@pytest.mark.parametrize("rate", [1e6, -46.0])
def test_a_leader_turn_faster_than_the_turn_rate_limit_is_refused(rate):
    from wingwatch.flight import load_flight_config

    with pytest.raises(ScenarioError) as caught:
        load_flight_config({"leader_path": {"kind": "turn", "turn_rate_deg_s": rate}})
    assert str(caught.value) == (
        f"invalid [flight] table: flight.leader_path.turn_rate_deg_s: {rate:g} deg/s turns faster than "
        "max_turn_rate_deg_s = 45 deg/s, the UAVs' limit, so no UAV can fly the path; lower the turn rate or raise "
        "the limit")
    assert load_flight_config({"leader_path": {"kind": "turn", "turn_rate_deg_s": -45.0}}).leader_path.kind == "turn"


# 12. the least formation of a graph, an empty scenario, the built-in files ----------------------------------
@pytest.mark.parametrize("family", ["line", "star", "ring", "complete", "random"])
def test_too_few_agents_for_a_family_are_refused_when_read_naming_the_least_it_builds(family):
    """n_agents = 0 said "greater than or equal to 1", and then 1 was refused when built: "a line graph needs at
    least 2 agents". The least is the family's own, as Topology.family builds it."""
    from wingwatch.errors import TopologyError

    least = next(n for n in range(1, 10) if _builds(family, n))
    with pytest.raises(TopologyError):
        Topology.family(family, least - 1)
    for n in (least - 1, 0):
        with pytest.raises(ScenarioError) as refused:
            parse_scenario({"topology": {"family": family, "n_agents": n}})
        assert str(refused.value) == (f"invalid scenario:\n  topology.n_agents: {n}, but a {family} graph needs at "
                                      f"least {least} agents")
    built = parse_scenario({"topology": {"family": family, "n_agents": least}}).topology.build()
    assert built.n_agents == least
    with pytest.raises(ScenarioError, match=r"topology\.n_agents: 0, but a graph of edges needs at least 1 agent"):
        parse_scenario({"topology": {"edges": [], "n_agents": 0}})
    assert parse_scenario({"topology": {"edges": [], "n_agents": 1}}).topology.build().n_agents == 1


def _builds(family: str, n_agents: int) -> bool:
    """Whether Topology.family builds a graph of ``family`` over ``n_agents``."""
    from wingwatch.errors import TopologyError

    try:
        Topology.family(family, n_agents)
    except TopologyError:
        return False
    return True


@pytest.mark.parametrize("text", ["", "# saved before anything was written\n\n"])
@pytest.mark.parametrize("command", [["check"], ["run", "--quiet", "--out", "out"]])
def test_an_empty_scenario_file_is_told_to_set_every_setting_to_its_default(tmp_path, monkeypatch, text, command):
    """An empty file passed check with exit code 0 and would have run the 400 s default without a word."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("wingwatch.cli._run_one", lambda *args: None)  # what run does with it is not the point
    _file(tmp_path, text, "empty.toml")
    result = runner.invoke(app, [command[0], "empty.toml", *command[1:]])
    assert result.exit_code == 0, result.output
    notes = [line for line in result.output.splitlines() if line.startswith("note:")]
    assert notes == ["note: empty.toml gives no setting (it is empty, or comments only): every setting is its "
                     "default, a 400 s run at dt = 0.01 s (docs/scenarios.md)"]
    _file(tmp_path, "# a name only\nname = 'x'\n", "named.toml")
    assert "note:" not in runner.invoke(app, [command[0], "named.toml", *command[1:]]).output


def test_list_prints_every_shipped_scenario_and_campaign_with_its_description():
    """No command listed the built-in scenarios and campaigns: their names were in error messages and docs only.
    The listing is compared with the files shipped in the package's folders, read here with tomllib."""
    from pathlib import Path

    import wingwatch

    result = runner.invoke(app, ["list"])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    package = Path(wingwatch.__file__).parent
    for folder, uses in (("scenarios", "(for run and check; run also takes 'paper', both of the paper's cases):"),
                         ("campaigns", "(for campaign run and campaign check):")):
        shipped = sorted(package.glob(f"{folder}/*.toml"))
        start = lines.index(f"built-in {folder} {uses}")
        listed_lines = lines[start + 1:start + 1 + len(shipped)]
        assert len(shipped) >= 2 and len(listed_lines) == len(shipped)
        for path, line in zip(shipped, listed_lines):
            name, description = line.split(maxsplit=1)
            assert (name, description) == (path.stem, tomllib.loads(path.read_text())["description"])
            assert line.startswith("  ")
    assert len(lines) == 2 + len(list(package.glob("scenarios/*.toml"))) + len(list(package.glob("campaigns/*.toml")))


# 13. index ranges in messages, and the class of an error of what Python gives ------------------------------
@pytest.mark.parametrize("build, message", [
    (lambda: FaultSchedule(4, 1, {1: [(1, Step(1.0, onset=1.0))]}),
     "FaultSchedule faults[1][0]: fault on channel 1; the model has 1 fault channel, numbered 0 (a channel is an "
     "integer index)"),
    (lambda: FaultSchedule(4, 3, {1: [(3, Step(1.0, onset=1.0))]}),
     "FaultSchedule faults[1][0]: fault on channel 3; the model has 3 fault channels, numbered 0 to 2 (a channel is "
     "an integer index)"),
    (lambda: FaultSchedule(4, 1, {4: [(0, Step(1.0, onset=1.0))]}),
     "fault assigned to agent 4; the formation has 4 agents, numbered 0 to 3 (an agent is its index or its label, "
     "a string)"),
    (lambda: DisturbanceModel(1, ComponentDamage(channel=1)),
     "ComponentDamage acts on disturbance channel 1; the model has 1 disturbance channel, numbered 0 (a channel is "
     "an integer index)"),
    (lambda: ActuatorBank({1: [ActuatorFailure("floating", 1.0, channel=1)]}, 1, 4, 1),
     "actuator failure on input 1; the model has 1 input, numbered 0"),
    (lambda: ActuatorBank({5: [ActuatorFailure("floating", 1.0)]}, 1, 4, 1),
     "actuator failure names agent 5; the formation has 4 agents, numbered 0 to 3"),
])
def test_an_index_out_of_range_is_told_with_the_indices_there_are(build, message):
    """"fault on channel 1; the model has 1 fault channels" said neither that channels are numbered from 0 nor
    in good grammar; each such message names the valid range (and the class of the Python API's errors)."""
    with pytest.raises(ConfigurationError) as caught:
        build()
    assert str(caught.value) == message and type(caught.value) is ConfigurationError


def test_the_python_api_raises_configuration_errors_that_scenario_code_still_catches(tmp_path):
    """Simulation(...) and FaultSchedule(...) raised ScenarioError with no scenario file involved: they raise
    ConfigurationError, a ScenarioError too (code catching that still does), and a scenario file's error stays a
    plain ScenarioError naming its key."""
    import wingwatch

    assert wingwatch.ConfigurationError is ConfigurationError and issubclass(ConfigurationError, ScenarioError)
    with pytest.raises(ConfigurationError) as caught:
        Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1), DisturbanceModel(1),
                   duration=10.0, dt=0.01, record_dt=0.1, seed=-1)
    assert type(caught.value) is ConfigurationError
    assert str(caught.value) == "seed must be an integer in 0 .. 2**63 - 1, got -1"
    with pytest.raises(ScenarioError) as caught:
        FaultSchedule(4, 1, {1: [(1, Step(1.0, onset=1.0))]})
    assert type(caught.value) is ConfigurationError
    data = _data()
    data["faults"][1]["channel"] = 1
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(data).build()
    assert type(caught.value) is ScenarioError  # the file's key, whatever class its cause had
    told = str(caught.value).splitlines()[-1].strip()
    assert told == "faults[1].channel: 1 outside 0..0: the model has 1 fault channel"


def test_a_fault_of_an_unknown_label_is_told_as_every_error_of_a_scenario_s_fields(tmp_path, monkeypatch):
    """`agent = "2"` (no such label) said `error: bad6.toml: faults[1].agent: unknown agent '2' ...` on one line,
    found when the scenario is built; `agent = true`, found when the file is read, `invalid scenario:` above an
    indented list, as docs/scenarios.md shows: both come in that format."""
    monkeypatch.chdir(tmp_path)
    text = builtin_scenario_path("paper_no_wind").read_text()
    assert text.count('agent = "F1"') == 1
    for name, agent, told in (
            ("bad6.toml", '"2"', "unknown agent '2' (a string, read as a label; the index 2 is the integer 2); "
                                 "agents are L, F1, F2, F3 (indices 0..3)"),
            ("bad7.toml", "true", "true is a boolean where a number or a name is wanted")):
        (tmp_path / name).write_text(text.replace('agent = "F1"', f"agent = {agent}"))
        result = runner.invoke(app, ["check", name])
        assert result.exit_code == 2, result.output
        assert result.output == f"error: {name}: invalid scenario:\n  faults[1].agent: {told}\n"
