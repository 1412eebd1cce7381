"""Recording the trajectories of some UAVs only (``Simulation(record_agents=...)``, ``[simulation] record_agents``).

The references are full-record runs of the same scenarios: the recorded UAVs' trajectories must be theirs bit for
bit, and what covers the whole formation (health timeline, events, departures, onsets, graph) must be the full
run's, since every UAV is still simulated and supervised.
"""

import dataclasses
import json
import tomllib
import warnings

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from wingwatch.cli import app
from wingwatch.detection import detection_metrics
from wingwatch.errors import ScenarioError
from wingwatch.metrics import fault_estimation_metrics, fault_estimation_spread
from wingwatch.provenance import topology_from_results
from wingwatch.results import formation_view, open_results, recorded_agents_view, write_results
from wingwatch.scenario import load_scenario, parse_scenario
from wingwatch.simulate import RESULT_VARIABLES, recorded_agent_indices

runner = CliRunner()

#: (scenario, runs, duration in s, UAVs recorded): flight and wind; health with accommodation and an actuator
#: failure (f_equivalent); a UAV that leaves the formation (comf_follower2's F2).
CASES = {
    "flight and wind, two runs, F1 and F3": ("paper_wind", 2, 12.0, ["F1", "F3"]),
    "health and an actuator failure, the leader and F1": ("multi_fault", 1, 40.0, ["L", 1]),
    "a UAV leaves, F2 recorded": ("comf_follower2", 1, 70.0, ["F2"]),
}


def _simulation(name: str, duration: float, **simulation):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the shortened runs' late onsets
        return load_scenario(name).with_overrides(simulation={"duration": duration, "record_dt": 0.05,
                                                              **simulation}).build()


@pytest.fixture(scope="module", params=list(CASES))
def full_and_some(request):
    name, runs, duration, agents = CASES[request.param]
    full = _simulation(name, duration)
    some = _simulation(name, duration, record_agents=agents)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return full.run(runs), some.run(runs), some


def test_the_recorded_uavs_trajectories_are_those_of_the_full_record_bit_for_bit(full_and_some):
    full, some, simulation = full_and_some
    labels = [simulation.topology.labels[k] for k in simulation.recorded_agent_indices]
    assert some["agent"].values.tolist() == labels
    trajectories = [name for name in full.data_vars if "time" in full[name].dims]
    assert set(RESULT_VARIABLES) & set(trajectories) and set(trajectories) <= set(some.data_vars)
    for name in trajectories:
        expected = full[name].sel(agent=labels)
        assert some[name].dims == expected.dims, name
        assert some[name].values.tobytes() == expected.values.tobytes(), name  # bit for bit, NaN after a departure


def test_what_covers_the_formation_is_the_full_runs_along_formation_agent(full_and_some):
    full, some, _ = full_and_some
    assert some["formation_agent"].values.tolist() == full["agent"].values.tolist()
    for name in full.data_vars:
        if "agent" in full[name].dims and "time" not in full[name].dims:  # health, departure_time, fault_onset, ...
            assert some[name].dims == tuple("formation_agent" if d == "agent" else d for d in full[name].dims), name
            np.testing.assert_array_equal(some[name].values, full[name].values, err_msg=name)
    for name in ("event_time", "event_agent", "event_kind", "event_detail"):
        np.testing.assert_array_equal(some[name].values, full[name].values, err_msg=name)


def test_the_views_are_the_full_run_selected_and_the_formation(full_and_some):
    full, some, _ = full_and_some
    labels = some["agent"].values.tolist()
    view = recorded_agents_view(some)
    for name in view.data_vars:
        if "agent" in view[name].dims:
            np.testing.assert_array_equal(view[name].values, full[name].sel(agent=labels).values, err_msg=name)
    assert "formation_agent" not in view.dims
    whole = formation_view(some)
    for name in whole.data_vars:
        if "agent" in whole[name].dims:
            np.testing.assert_array_equal(whole[name].values, full[name].values, err_msg=name)
    assert recorded_agents_view(full) is full and formation_view(full) is full
    assert topology_from_results(some).adjacency_sparse.toarray().tolist() == \
        topology_from_results(full).adjacency_sparse.toarray().tolist()


def test_the_metrics_are_the_full_runs_of_the_recorded_uavs(full_and_some):
    full, some, _ = full_and_some
    labels = some["agent"].values.tolist()
    one = (lambda ds: ds.isel(run=0)) if "run" in full.dims else (lambda ds: ds)
    everyone = fault_estimation_metrics(one(full))
    np.testing.assert_equal(fault_estimation_metrics(one(some)), {label: everyone[label] for label in labels})
    if "run" in full.dims:
        spread = fault_estimation_spread(full)
        np.testing.assert_equal(fault_estimation_spread(some), {label: spread[label] for label in labels})
    if "health" in full:  # the monitor judged every UAV: detection is the full run's
        np.testing.assert_equal(detection_metrics(one(some)), detection_metrics(one(full)))


def test_the_estimate_counts_the_recorded_uavs_as_the_returned_arrays_hold_them(full_and_some):
    _, some, simulation = full_and_some
    runs = some.sizes.get("run", 1)
    estimate = simulation.memory_estimate(runs)
    assert {name: int(some[name].nbytes) for name in estimate.variables} == dict(estimate.variables)


def test_a_file_of_some_uavs_reads_back_with_its_metrics(full_and_some, tmp_path):
    _, some, _ = full_and_some
    one = some.isel(run=0) if "run" in some.dims else some
    path = write_results(one, tmp_path / "some.nc")
    with open_results(path) as stored:
        np.testing.assert_equal(fault_estimation_metrics(stored), fault_estimation_metrics(one))
        assert stored["fault_onset"].dims == ("formation_agent", "fault")


def test_every_uav_named_records_as_the_default():
    everyone = _simulation("paper_no_wind", 4.0, record_agents=["L", "F1", "F2", "F3"])
    assert not everyone.records_some_agents
    default = _simulation("paper_no_wind", 4.0)
    xr.testing.assert_equal(everyone.run(), default.run())


@pytest.mark.parametrize("agents, message", [
    (["L", "F9", 7], "record_agents: unknown agents 'F9', 7; agents are L, F1, F2, F3 (indices 0..3)"),
    (["F1", 1], "record_agents names F1 more than once"),
    (["F2", "L"], "record_agents must list the UAVs in the formation's order, as the results hold them: L, F2, "
                  "not F2, L"),
    ([], "record_agents is empty"),
    ([True], "record_agents: unknown agent True (a bool: an index is an integer, a label a string)"),
])
def test_a_list_of_uavs_the_run_cannot_record_is_refused_naming_them(agents, message):
    with pytest.raises(ScenarioError) as raised:
        recorded_agent_indices(["L", "F1", "F2", "F3"], agents)
    assert message in str(raised.value)


def test_the_scenario_key_is_checked_against_the_formation_naming_the_key():
    text = ('name = "few"\n[simulation]\nduration = 4.0\nrecord_agents = ["F1", "F12"]\n')
    with pytest.raises(ScenarioError) as raised:
        parse_scenario(tomllib.loads(text)).build()
    assert "simulation: record_agents: unknown agent 'F12'; agents are L, F1, F2, F3" in str(raised.value)
    with pytest.raises(ScenarioError, match="record_agents"):
        parse_scenario(tomllib.loads(text.replace('"F12"', "1.5")))


def test_a_copy_records_other_uavs_and_the_memory_shrinks_with_them():
    simulation = _simulation("paper_no_wind", 4.0)
    one = dataclasses.replace(simulation, record_agents=["F2"])
    assert one.record_agents == ("F2",) and one.recorded_agent_indices.tolist() == [2]
    trajectories = [name for name in simulation.recorded_channels()]  # the health monitor's log covers all UAVs
    assert [4 * one.memory_estimate().variables[name] for name in trajectories] == \
        [simulation.memory_estimate().variables[name] for name in trajectories]
    assert one.records_phrase(1) == f"{one.n_records} records x 1 run(s) x 1 of 4 UAVs"


def test_the_command_draws_the_recorded_uavs_and_skips_the_flight_layers_with_a_note(tmp_path):
    path = tmp_path / "few.toml"
    path.write_text('name = "few"\n[simulation]\nduration = 20.0\nrecord_dt = 0.05\nrecord_agents = ["L", "F2"]\n'
                    '[[faults]]\nagent = "F2"\nkind = "step"\namplitude = 2.0\nonset = 5.0\n'
                    '[disturbances.wind]\n[health]\n[control]\nsource = "flight"\n')
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    said = " ".join(result.output.split())
    assert result.exit_code == 0, result.output
    assert ("note: skipped the flight metrics and figures: they judge the formation as a whole (the separation of "
            "every pair of UAVs), of whose 4 UAVs [simulation] record_agents records 2") in said
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["recorded_agents"] == ["L", "F2"] and list(metrics["fault_estimation"]) == ["L", "F2"]
    assert "flight" not in metrics and any("record_agents" in item for item in metrics["skipped"])
    assert set(metrics["detection"]["agents"]) == {"L", "F1", "F2", "F3"}  # the monitor judged them all
    drawn = {p.stem for p in (tmp_path / "out" / "figures").glob("*.png")}
    assert {"fig15_faults", "health_timeline", "fig09_states_X"} <= drawn
    with open_results(tmp_path / "out" / "results.nc") as stored:
        assert stored["agent"].values.tolist() == ["L", "F2"] and stored.sizes["formation_agent"] == 4


def test_the_detection_table_lists_every_uav_its_counts_cover(tmp_path):
    """With record_agents = ["L", "F1"] the caption said "3 of 3 faulty UAVs missed" over a table of L and F1: the
    health monitor judges every UAV, so the table lists them all, its caption says so, and its counts are its
    rows'."""
    path = tmp_path / "few.toml"
    path.write_text('name = "few"\n[simulation]\nduration = 20.0\nruns = 2\nrecord = ["f", "f_hat"]\n'
                    'record_agents = ["L", "F1"]\n[[faults]]\nagent = "F1"\nkind = "step"\namplitude = 40.0\n'
                    'onset = 5.0\n[[faults]]\nagent = "F3"\nkind = "step"\namplitude = 0.01\nonset = 5.0\n'
                    '[health]\n')
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out"), "--no-figures"])
    assert result.exit_code == 0, result.output
    table = result.output[result.output.index("few: fault detection"):]
    table = table[:table.index("└")]
    rows = {cells[0]: cells[1] for cells in ([cell.strip() for cell in line.split("│")[1:-1]]
                                             for line in table.splitlines() if line.startswith("│"))}
    assert list(rows) == ["L", "F1", "F2", "F3"]
    assert ("rows and counts of every UAV: the health monitor judges F2, F3 too, whose trajectories [simulation] "
            "record_agents leaves out") in " ".join(table.split())
    missed = [agent for agent, delay in rows.items() if delay == "missed"]
    detected = [agent for agent, delay in rows.items() if delay not in ("missed", "-")]
    assert sorted(missed + detected) == ["F1", "F3"]  # the faulty UAVs, and only they, by the scenario
    assert f"{len(missed)} of 2 faulty UAVs missed" in " ".join(table.split())
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())["detection"]
    assert metrics["formation"]["missed_detections"] == len(missed) and metrics["formation"]["faulty_agents"] == 2


def test_a_campaign_records_every_uav_whatever_the_scenario_records(tmp_path):
    from wingwatch.campaign import parse_campaign, plan_campaign

    path = tmp_path / "few.toml"
    path.write_text('name = "few"\n[simulation]\nduration = 4.0\nrecord_agents = ["F1"]\n')
    campaign = parse_campaign({"scenario": str(path), "runs": 2})
    assert campaign.scenario.simulation.record_agents == ["F1"]
    point = plan_campaign(campaign).points[0].scenario
    assert point.simulation.record_agents is None  # its metrics and stored trajectories cover the formation


def test_the_status_of_the_recorded_uavs_is_that_of_the_full_record(full_and_some):
    """The flight figures and the animation read the status of the UAVs they draw: the full record's, at them."""
    from wingwatch.flight.plots import uav_status

    full, some, _ = full_and_some
    labels = some["agent"].values.tolist()
    for run in range(full.sizes.get("run", 1)):
        expected = uav_status(full, run=run).sel(agent=labels)
        xr.testing.assert_equal(uav_status(some, run=run), expected)


def test_a_run_of_some_uavs_animates_and_draws_them(full_and_some, tmp_path):
    from wingwatch.flight.plots import animate, plot_slot_errors, plot_trajectories

    _, some, _ = full_and_some
    labels = some["agent"].values.tolist()
    assert animate(some, tmp_path / "some.gif", max_frames=3).stat().st_size > 0
    slot_errors = plot_slot_errors(some)
    drawn = {line.get_label().split(":")[0] for ax in slot_errors.get_axes() for line in ax.get_lines()}
    assert drawn >= set(labels) and not drawn & ({"L", "F1", "F2", "F3"} - set(labels))
    assert f"{len(labels)} of 4 UAVs recorded" in " ".join(t.get_text() for t in slot_errors.texts)
    if labels[0] == "L":
        plot_trajectories(some)
    else:  # the formation panels are drawn in the leader's frame
        with pytest.raises(ScenarioError, match=r"in the leader's frame, need the leader's trajectories, which "
                                                r"\[simulation\] record_agents left out .*: add 'L' to record_agents"):
            plot_trajectories(some)


def test_a_flight_without_collision_handling_is_told_so_by_the_separation_figure(full_and_some):
    from wingwatch.flight.plots import plot_separation

    _, some, _ = full_and_some
    with pytest.raises(ScenarioError, match=r"this flight have no \['nearest_distance', 'reward'\] only a flight "
                                            r"with collision handling records \(\[flight.collision\]\)"):
        plot_separation(some)


def test_the_flight_metrics_of_some_uavs_are_refused_as_the_command_skips_them(full_and_some):
    """Their closest approach and the followers' settling would be of the recorded UAVs alone."""
    from wingwatch.flight.metrics import flight_metrics

    full, some, _ = full_and_some
    assert flight_metrics(full)
    with pytest.raises(ScenarioError, match=r"judge the formation as a whole .* of whose 4 UAVs these results "
                                            rf"record {some.sizes['agent']} \(\[simulation\] record_agents\)"):
        flight_metrics(some)
