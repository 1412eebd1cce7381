"""Fault onsets per agent and fault channel: each channel's metric window and convergence clock start from its own
fault's onset (docs/metrics.md), in the results, the metrics, the figures and older results files."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import xarray as xr
from _detection_definitions import detection_by_hand
from _metric_definitions import reference_metrics
from _scenario_texts import shortened_file

from wingwatch.detection import detection_metrics
from wingwatch.errors import SimulationError
from wingwatch.metrics import fault_estimation_metrics, fault_metrics_of_runs
from wingwatch.results import fault_onsets, load_results, write_results
from wingwatch.scenario import load_scenario
from wingwatch.timing import ShortRunWarning

SETTLE, TOLERANCE, HOLD = 5.0, 0.05, 5.0  # the metrics' defaults

#: The user's reproducer: a two-state model with two fault channels (F = I), a line of four UAVs, designed gains;
#: F1's channel 0 steps at 2 s, its channel 1 at 12 s.
TWO_CHANNELS = """
name = "two_channels"
seed = 3

[simulation]
duration = 40.0
dt = 0.01
record_dt = 0.1

[model]
A = [[-1.0, 0.5], [0.0, -2.0]]
B = [[1.0, 0.0], [0.0, 1.0]]
C = [[1.0, 0.0], [0.0, 1.0]]
E = [[1.0], [1.0]]
F = [[1.0, 0.0], [0.0, 1.0]]

[topology]
family = "line"
n_agents = 4

[estimator]
gains = "design"

[[faults]]
agent = "F1"
kind = "step"
amplitude = 1.0
onset = {first}
channel = 0

[[faults]]
agent = "F1"
kind = "step"
amplitude = 1.0
onset = {second}
channel = 1
"""


def _run(tmp_path_factory, first: float, second: float) -> xr.Dataset:
    path = tmp_path_factory.mktemp("scenario") / "two_channels.toml"
    path.write_text(TWO_CHANNELS.format(first=first, second=second))
    return load_scenario(path).build().run()


@pytest.fixture(scope="module")
def two_onsets(tmp_path_factory) -> xr.Dataset:
    return _run(tmp_path_factory, 2.0, 12.0)


def _expected(ds: xr.Dataset, agent: str, channel: str, onset: float) -> dict:
    """The definitions applied to the recorded f and f_hat of one channel, from the onset the scenario gives it."""
    return reference_metrics(ds["time"].values, ds["f"].sel(agent=agent, fault=channel).values,
                             ds["f_hat"].sel(agent=agent, fault=channel).values, onset, SETTLE, TOLERANCE, HOLD)


def _assert_metrics(found: dict, expected: dict, where: str) -> None:
    for name, value in expected.items():
        np.testing.assert_allclose(found[name], value, rtol=1e-9, atol=1e-15, err_msg=f"{where} {name}")


def test_each_channel_is_scored_from_its_own_onset(two_onsets):
    ds = two_onsets
    assert ds["fault_onset"].dims == ("agent", "fault")
    np.testing.assert_array_equal(ds["fault_onset"].values,
                                  [[math.inf, math.inf], [2.0, 12.0], [math.inf, math.inf], [math.inf, math.inf]])
    metrics = fault_estimation_metrics(ds)
    assert metrics["F1"]["f1"]["window_start"] == 7.0 and metrics["F1"]["f2"]["window_start"] == 17.0
    _assert_metrics(metrics["F1"]["f1"], _expected(ds, "F1", "f1", 2.0), "F1 f1")
    _assert_metrics(metrics["F1"]["f2"], _expected(ds, "F1", "f2", 12.0), "F1 f2")
    # The second channel's own onset transient (|e_f| = 1 at 12 s) is outside its window, and its clock starts at
    # 12 s: scored from the first channel's 2 s, as before, the window would hold that transient.
    from_first_onset = _expected(ds, "F1", "f2", 2.0)
    assert from_first_onset["max_abs_error"] > 0.5 > 10 * metrics["F1"]["f2"]["max_abs_error"]
    assert metrics["F1"]["f2"]["convergence_time"] < from_first_onset["convergence_time"] - 9.0
    for agent in ("L", "F2", "F3"):  # no fault on either channel: the window from settle, the clock from t = 0
        for channel in ("f1", "f2"):
            assert metrics[agent][channel]["window_start"] == SETTLE
            _assert_metrics(metrics[agent][channel], _expected(ds, agent, channel, math.inf), f"{agent} {channel}")


def test_a_fault_on_every_channel_at_one_onset_is_scored_as_one_onset_per_agent(tmp_path_factory):
    """Both channels from 2 s: the per-channel onsets are the agent's, and the metrics those of one per agent."""
    ds = _run(tmp_path_factory, 2.0, 2.0)
    np.testing.assert_array_equal(ds["fault_onset"].sel(agent="F1").values, [2.0, 2.0])
    per_agent = np.array([math.inf, 2.0, math.inf, math.inf])
    t = ds["time"].values
    f, f_hat = (ds[name].transpose("time", "agent", "fault").values[None] for name in ("f", "f_hat"))
    by_agent = fault_metrics_of_runs(t, f, f_hat, per_agent)
    by_channel = fault_metrics_of_runs(t, f, f_hat, ds["fault_onset"].values)
    for name, values in by_channel.items():
        np.testing.assert_array_equal(values, by_agent[name], err_msg=name)
    for channel in ("f1", "f2"):
        _assert_metrics(fault_estimation_metrics(ds)["F1"][channel], _expected(ds, "F1", channel, 2.0), channel)


def test_synthetic_channels_with_their_own_onsets_equal_the_definitions():
    """Three agents, two channels each: onsets that differ between the channels of an agent, one channel without."""
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 50.0, 0.1)
    onsets = np.array([[3.0, 20.0], [math.inf, 8.0], [15.0, 15.0]])
    f = np.where(t[:, None, None] >= onsets[None], 1.0 + rng.random((1, 3, 2)), 0.0)
    started = np.where(np.isfinite(onsets), onsets, 0.0)[None]
    decay = np.exp(-np.clip(t[:, None, None] - started, 0.0, None))
    f_hat = f - np.where(t[:, None, None] >= started, decay, 0.0) * rng.normal(size=(1, 3, 2)) \
        - 0.01 * rng.normal(size=(t.size, 3, 2))
    found = fault_metrics_of_runs(t, f[None], f_hat[None], onsets)
    for a in range(3):
        for c in range(2):
            expected = reference_metrics(t, f[:, a, c], f_hat[:, a, c], onsets[a, c], SETTLE, TOLERANCE, HOLD)
            _assert_metrics({name: values[0, a, c] for name, values in found.items()}, expected, f"agent {a} {c}")


def test_results_of_older_versions_give_the_agents_onset_to_each_channel(two_onsets, tmp_path):
    """A file whose fault_onset is per agent (the earliest of its channels) reads as that onset on every channel."""
    earliest = two_onsets["fault_onset"].min("fault")
    old = two_onsets.drop_vars("fault_onset").assign(fault_onset=earliest)
    assert old["fault_onset"].dims == ("agent",)
    loaded = load_results(write_results(old, tmp_path / "old.nc"))
    assert loaded["fault_onset"].dims == ("agent", "fault")
    np.testing.assert_array_equal(loaded["fault_onset"].sel(agent="F1").values, [2.0, 2.0])
    np.testing.assert_array_equal(loaded["fault_onset"].sel(agent="F3").values, [math.inf, math.inf])
    metrics = fault_estimation_metrics(loaded)
    for channel in ("f1", "f2"):  # as those versions scored them: both channels from F1's 2 s
        _assert_metrics(metrics["F1"][channel], _expected(two_onsets, "F1", channel, 2.0), channel)
    np.testing.assert_equal(fault_estimation_metrics(old), metrics)  # in memory too (NaN equal to NaN)
    new = load_results(write_results(two_onsets, tmp_path / "new.nc"))
    np.testing.assert_array_equal(new["fault_onset"].values, two_onsets["fault_onset"].values)


def test_onsets_per_agent_without_fault_channels_are_refused_by_name():
    ds = xr.Dataset({"fault_onset": ("agent", [1.0, math.inf])}, coords={"agent": ["L", "F1"]})
    with pytest.raises(SimulationError, match=r"fault_onset over \('agent',\) and no fault dimension"):
        fault_onsets(ds)
    with pytest.raises(SimulationError, match=r"fault_onsets needs variable\(s\) fault_onset, which the results lack"):
        fault_onsets(ds.drop_vars("fault_onset"))


def _vertical_lines_at(ax, time: float) -> list:
    return [ln for ln in ax.get_lines() if ln.get_label() == "fault onset" and list(ln.get_xdata()) == [time, time]]


def test_fault_figures_title_and_mark_the_drawn_channels_onset(two_onsets):
    from wingwatch import plots

    for channel, onset, other in (("f1", 2.0, 12.0), ("f2", 12.0, 2.0)):
        axes = plots.plot_faults(two_onsets, "f", channel=channel).get_axes()
        titles = [ax.get_title() for ax in axes]
        assert titles[1] == f"Follower 1: $f_{{{channel[1]}}}$ = 1 at onset ({onset:g} s)"
        assert titles[0] == "Leader (no fault injected)" and titles[3] == "Follower 3 (no fault injected)"
        assert len(_vertical_lines_at(axes[1], onset)) == 1 and not _vertical_lines_at(axes[1], other)
    ax = plots.plot_fault_error_comparison(two_onsets, two_onsets, "F1", channel="f2",
                                           labels=("a", "b")).get_axes()[0]
    rmse = _expected(two_onsets, "F1", "f2", 12.0)["rmse"]
    end = float(two_onsets["time"].values[-1])
    assert ax.get_legend_handles_labels()[1][0] == f"a (RMS for 17 s ≤ t ≤ {end:g} s: {rmse:.3f})"
    assert _expected(two_onsets, "F1", "f2", 2.0)["rmse"] > rmse + 0.001  # from the first onset: another number
    assert len(_vertical_lines_at(ax, 12.0)) == 1 and not _vertical_lines_at(ax, 2.0)


def _with_a_hard_over_of_f2_input_1(tmp_path, second: float, onset: float):
    """TWO_CHANNELS (channel 1's fault from ``second`` s) with F2's input 1 hard over at 1 m/s^2 from ``onset`` s
    (it acts under the zero command; a lock in place would hold 0 and never act)."""
    path = tmp_path / "failure.toml"
    path.write_text(TWO_CHANNELS.format(first=2.0, second=second) + f"""
[[actuator_failures]]
agent = "F2"
kind = "hard_over"
value = 1.0
onset = {onset}
channel = 1
""")
    return path


def test_an_actuator_failure_starts_the_channels_its_equivalent_fault_reaches(tmp_path):
    """F = B = I: a failure of input 1 is the fault F^+ B du on channel 1 alone; with B outside the range of F, no
    equivalent fault says which channels it reaches, and it starts every channel of its agent."""
    from wingwatch.model import LinearModel
    from wingwatch.simulate import _fault_channels_reached

    path = _with_a_hard_over_of_f2_input_1(tmp_path, second=12.0, onset=20.0)
    onsets = load_scenario(path).build().fault_onsets()
    np.testing.assert_array_equal(onsets[1:3], [[2.0, 12.0], [math.inf, 20.0]])
    outside = LinearModel(-np.eye(3), np.array([[0.0], [0.0], [1.0]]), np.eye(3), E=np.ones((3, 1)),
                          F=np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]))
    assert not outside.input_errors_are_faults()
    np.testing.assert_array_equal(_fault_channels_reached(outside), [[True], [True]])


def test_a_fault_starting_at_the_end_of_the_run_counts_as_no_fault_with_one_warning(tmp_path):
    """paper_no_wind cut to 20 s: L's and F3's faults start at 20 s and never act. They were stored with onset 20 s,
    warned of a second time (a metric window from 25 s, 'lengthen the run') and scored as missed detections and
    NaN metrics; they are channels without a fault: onset inf, scored from settle, no detection to miss."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = load_scenario(shortened_file(tmp_path, "paper_no_wind", 20.0)).build().run()
        metrics = fault_estimation_metrics(ds)
    assert [str(w.message) for w in caught] == [
        "faults[0].onset = 20 s, faults[2].onset = 20 s: at or after the end of the run (simulation.duration = 20 s), "
        "so they never act"]
    np.testing.assert_array_equal(ds["fault_onset"].sel(fault="f1").values, [math.inf, 10.0, math.inf, math.inf])
    for agent in ("L", "F3"):
        assert metrics[agent]["f1"]["window_start"] == SETTLE
        _assert_metrics(metrics[agent]["f1"], _expected(ds, agent, "f1", math.inf), agent)
    detection, by_hand = detection_metrics(ds)["agents"], detection_by_hand(ds)
    assert [detection[agent]["faulty"] for agent in ("L", "F1", "F2", "F3")] == [False, True, False, False]
    for agent in ("L", "F3"):
        assert {name: detection[agent][name] for name in ("faulty", "detected", "false_alarms")} == \
            {name: by_hand[agent][name] for name in ("faulty", "detected", "false_alarms")}


def test_an_actuator_failure_at_the_end_of_the_run_starts_no_channel(tmp_path):
    path = _with_a_hard_over_of_f2_input_1(tmp_path, second=40.0, onset=40.0)
    with pytest.warns(ShortRunWarning, match=r"^faults\[1\]\.onset = 40 s, actuator_failures\[0\]\.onset = 40 s: "
                                             r"at or after the end of the run"):
        onsets = load_scenario(path).build().fault_onsets()
    np.testing.assert_array_equal(onsets[1:3], [[2.0, math.inf], [math.inf, math.inf]])


def _paper_simulation_with(failure, control=None, accommodate=False):
    """The paper's gains on the both-way graph, no additive fault, ``failure`` on F2's input from 5 s, a health
    monitor watching (J_th for |d| <= 1), 20 s; ``control`` None: the default ZeroInput."""
    from wingwatch.estimator import ErrorSystem
    from wingwatch.health import DetectionThreshold, HealthMonitor
    from wingwatch.presets import paper_estimator
    from wingwatch.signals import ComponentDamage, DisturbanceModel, FaultSchedule
    from wingwatch.simulate import Simulation
    from wingwatch.topology import Topology

    estimator, topology = paper_estimator(), Topology.paper_both_way()
    threshold = DetectionThreshold.from_error_system(ErrorSystem(estimator, topology), disturbance_bound=1.0)
    given = {} if control is None else {"control": control}
    return Simulation(estimator, topology, FaultSchedule(4, 1), DisturbanceModel(1, damage=ComponentDamage()),
                      actuator_failures={2: [failure]}, duration=20.0,
                      supervisors=[HealthMonitor(threshold, accommodate=accommodate)], **given)


def _built_warning_free_of_others(build):
    """``build()`` and the IdleActuatorFailureWarnings it raised."""
    from wingwatch.actuators import IdleActuatorFailureWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        built = build()
    return built, [str(w.message) for w in caught if w.category is IdleActuatorFailureWarning]


def _idle_failures():
    from wingwatch.actuators import ActuatorFailure

    return [ActuatorFailure("lock_in_place", onset=5.0), ActuatorFailure("loss_of_effectiveness", onset=5.0,
                                                                          effectiveness=0.3),
            ActuatorFailure("floating", onset=5.0), ActuatorFailure("hard_over", onset=5.0, value=0.0)]


@pytest.mark.parametrize("index", range(4), ids=["lock_in_place", "loss_of_effectiveness", "floating_at_0",
                                                 "hard_over_at_0"])
def test_an_actuator_failure_under_a_zero_command_never_acts_and_counts_as_no_fault_with_one_warning(index):
    """eq. 18 with u_in = 0 throughout: a lock holds 0, a loss of effectiveness delivers 0.3 x 0, floating and
    hard over at 0 deliver 0: u = u_cmd = 0, the healthy actuator's output. The failure was recorded as a fault
    onset and scored as a missed detection; it is no fault: no faulty UAV, no detection to miss."""
    failure = _idle_failures()[index]
    simulation, told = _built_warning_free_of_others(lambda: _paper_simulation_with(failure))
    assert len(told) == 1 and told[0].startswith(f"F2: {failure!r}: the control source (ZeroInput) commands u = 0")
    assert simulation.idle_actuator_failures() == [(2, failure)]
    ds = simulation.run()
    assert float(np.abs(ds["u"] - ds["u_cmd"]).max()) == 0.0 and float(np.abs(ds["u"]).max()) == 0.0
    np.testing.assert_array_equal(ds["fault_onset"].values, np.full((4, 1), math.inf))
    assert "fault_onset" not in ds["event_kind"].values.astype(str).tolist()
    detection, by_hand = detection_metrics(ds), detection_by_hand(ds)
    assert not any(by_hand[agent]["faulty"] for agent in by_hand)  # the definitions read from the event table
    assert (detection["formation"]["faulty_agents"], detection["formation"]["missed_detections"]) == (0, 0)
    assert all(not detection["agents"][agent]["faulty"] for agent in ("L", "F1", "F2", "F3"))


@pytest.mark.parametrize("kind", ["hard_over", "floating"])
def test_a_failure_at_a_nonzero_value_acts_under_a_zero_command_and_counts_as_a_fault(kind):
    """hard_over and floating at 0.5 deliver 0.5 whatever the command (eq. 18): u - u_cmd = 0.5 from 5 s on F2."""
    from wingwatch.actuators import ActuatorFailure

    simulation, told = _built_warning_free_of_others(
        lambda: _paper_simulation_with(ActuatorFailure(kind, onset=5.0, value=0.5)))
    assert told == [] and simulation.idle_actuator_failures() == []
    ds = simulation.run()
    assert float(np.abs(ds["u"] - ds["u_cmd"]).sel(agent="F2").max()) == pytest.approx(0.5)
    np.testing.assert_array_equal(ds["fault_onset"].values.reshape(-1), [math.inf, math.inf, 5.0, math.inf])
    assert detection_metrics(ds)["formation"]["faulty_agents"] == 1 and detection_by_hand(ds)["F2"]["faulty"]


def test_a_zero_command_that_is_not_certain_leaves_an_actuator_failure_counted():
    """A SignalInput's function is the user's (zeros here, but not known before it runs), and an accommodating
    monitor sets a compensation that changes the command: neither claims u = 0 throughout."""
    from wingwatch.inputs import SignalInput

    failure = _idle_failures()[1]
    for build in (lambda: _paper_simulation_with(failure, control=SignalInput(np.zeros_like)),
                  lambda: _paper_simulation_with(failure, accommodate=True)):
        simulation, told = _built_warning_free_of_others(build)
        assert told == [] and simulation.idle_actuator_failures() == []
        np.testing.assert_array_equal(simulation.fault_onsets().reshape(-1), [math.inf, math.inf, 5.0, math.inf])


@pytest.mark.parametrize("value", [None, 0.0, -2.5])
def test_a_failure_s_output_under_a_zero_command_is_what_the_actuator_kernel_delivers(value):
    """ActuatorFailure.output_under_zero_command against the simulator's own actuator step (eq. 18) at u_cmd = 0,
    before the onset and at 3 steps after it."""
    from wingwatch.actuators import ActuatorBank, ActuatorFailure

    failures = [ActuatorFailure("lock_in_place", onset=1.0), ActuatorFailure("loss_of_effectiveness", onset=1.0,
                                                                              effectiveness=0.25)]
    failures += [ActuatorFailure("floating", onset=1.0, value=value)]
    failures += [] if value is None else [ActuatorFailure("hard_over", onset=1.0, value=value)]
    for failure in failures:
        bank = ActuatorBank({0: [failure]}, 1, 1, 1)
        applied = bank.apply_block(np.array([0.5, 1.0, 1.5, 2.0]), np.zeros((4, 1, 1, 1))).reshape(-1)
        np.testing.assert_array_equal(applied, [0.0] + [failure.output_under_zero_command()] * 3)
    assert ActuatorFailure("hard_over", onset=1.0, value=-2.5).output_under_zero_command() == -2.5
