"""Flight through the simulator end to end: recorded variables, metrics and the CLI (figures: test_flight_plots)."""

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from wingwatch.actuators import ActuatorFailure
from wingwatch.cli_flight import register
from wingwatch.errors import ScenarioError
from wingwatch.flight import FlightConfig, FormationFlight
from wingwatch.flight.metrics import flight_metrics
from wingwatch.presets import paper_estimator
from wingwatch.signals import DisturbanceModel, FaultSchedule, WindModel
from wingwatch.simulate import Simulation
from wingwatch.topology import Topology


def simulation(wind=None, failures=None, duration=60.0, seed=0, **flight):
    config = FlightConfig(initial_offset=(-20.0, 10.0), **flight)
    return Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1),
                      DisturbanceModel(1, wind=wind), actuator_failures=failures or {},
                      control=config.build(4), duration=duration, dt=0.01, record_dt=0.1, seed=seed)


@pytest.fixture(scope="module")
def faulty_results():
    """F1's actuator locks at 30 s on the straight leg; the leader starts turning at 40 s."""
    return simulation(failures={1: [ActuatorFailure("lock_in_place", onset=30.0)]},
                      leader_path={"kind": "turn", "turn_rate_deg_s": 3.0, "turn_start": 40.0}).run()


def test_flight_variables_are_recorded_with_units(faulty_results):
    ds = faulty_results
    for name, unit in FormationFlight.extra_variables.items():
        assert ds[name].dims == ("time", "agent") and ds[name].attrs["units"] == unit
    assert ds["fault_onset"].sel(fault="f1").values.tolist() == [np.inf, 30.0, np.inf, np.inf]
    # what the airframe flies is the applied input (not turn-rate limited here), the estimator's is the command
    np.testing.assert_allclose(ds["lateral_accel"].values, ds["u"].isel(input=0).values, atol=1e-12)
    locked = ds["u"].sel(agent="F1", time=slice(30.0, None)).values
    assert np.all(locked == locked[0]) and not np.allclose(ds["u_cmd"].sel(agent="F1", time=slice(30.0, None)), locked)


def test_batch_run_matches_single_run_with_seeded_spread():
    sim = simulation(duration=5.0, seed=4, initial_position_spread=3.0)
    batch = sim.run(3)
    alone = simulation(duration=5.0, seed=4, initial_position_spread=3.0).run(np.array([2]))
    assert batch["pos_x"].dims == ("run", "time", "agent")
    np.testing.assert_array_equal(batch["pos_x"].isel(run=2).values, alone["pos_x"].values)
    assert not np.allclose(batch["pos_x"].isel(run=0, time=0), batch["pos_x"].isel(run=1, time=0))


def test_shared_wind_from_the_simulator_reaches_the_flight():
    """The simulator's wind speed along direction_deg = 90 moves every UAV: dY = V sin(psi) dt + w dt per step."""
    sim = simulation(wind=WindModel(direction_deg=90.0), duration=10.0, seed=2)
    sim.record_dt, sim.record_every = 0.01, 1
    ds = sim.run()
    wind = ds["wind_speed"].values[:-1]
    dx, dy = np.diff(ds["pos_x"].values, axis=0), np.diff(ds["pos_y"].values, axis=0)
    psi_mid = ds["heading"].values[:-1] + 0.5 * ds["turn_rate"].values[:-1] * 0.01
    speed_mid = 0.5 * (ds["speed"].values[1:] + ds["speed"].values[:-1])
    assert np.abs(wind).max() > 1.0
    np.testing.assert_allclose(dy - speed_mid * np.sin(psi_mid) * 0.01, wind * 0.01, atol=1e-5)
    np.testing.assert_allclose(dx - speed_mid * np.cos(psi_mid) * 0.01, 0.0, atol=1e-5)


def test_cli_animate(faulty_results, tmp_path):
    results = tmp_path / "results.nc"
    faulty_results.to_netcdf(results, engine="h5netcdf")
    app = typer.Typer()
    register(app)

    @app.command()
    def noop() -> None:  # a second command keeps typer in multi-command mode, as in the real app
        pass

    runner = CliRunner()
    out = tmp_path / "anim.gif"
    result = runner.invoke(app, ["animate", str(results), "--out", str(out), "--max-frames", "3"])
    assert result.exit_code == 0, result.output
    assert out.is_file()
    missing = runner.invoke(app, ["animate", str(tmp_path / "nope.nc"), "--out", str(out)])
    assert missing.exit_code == 2 and "does not exist" in missing.output
    bad = runner.invoke(app, ["animate", str(results), "--out", str(out), "--trail", "inf"])
    assert bad.exit_code == 2 and "a finite trail >= 0 s" in bad.output, bad.output
    for option, value in (("--trail", "-1"), ("--trail", "nan"), ("--fps", "0"), ("--max-frames", "1")):  # named
        bad = runner.invoke(app, ["animate", str(results), "--out", str(out), option, value])
        assert bad.exit_code == 2 and f"Invalid value for '{option}'" in bad.output, bad.output


def test_metrics_on_simulated_flight(faulty_results):
    m = flight_metrics(faulty_results)
    assert m["agents"]["F2"]["settling_time_s"] < 50.0  # healthy followers settle into 2 m
    assert m["agents"]["F1"]["settling_time_s"] == np.inf  # the locked one never does
    # closest approach against scipy's pairwise distances of the recorded positions, sample by sample
    from scipy.spatial.distance import pdist

    ds = faulty_results
    positions = np.stack([ds["pos_x"].transpose("time", "agent").values,
                          ds["pos_y"].transpose("time", "agent").values], axis=-1)  # (T, N, 2)
    distances = np.array([pdist(p) for p in positions])  # (T, N (N - 1) / 2), pairs (0, 1), (0, 2), ...
    k, pair = np.unravel_index(np.argmin(distances), distances.shape)
    pairs = [(a, b) for a in range(4) for b in range(a + 1, 4)]
    names = [str(a) for a in ds["agent"].values]
    closest = m["closest_approach"]
    assert closest["distance_m"] == pytest.approx(distances.min(), rel=1e-12)
    assert closest["time_s"] == pytest.approx(float(ds["time"].values[k]), abs=1e-9)
    assert tuple(closest["pair"]) == (names[pairs[pair][0]], names[pairs[pair][1]])
    assert 0 < closest["distance_m"] < np.sort(distances.min(axis=0))[1]  # one pair comes closest, clearly


SCENARIO = """
name = "flight_e2e"
seed = 5
[simulation]
duration = 30.0
dt = 0.01
record_dt = 0.1
[model]
preset = "paper"
[topology]
preset = "paper_both_way"
[estimator]
gains = "paper"
[[actuator_failures]]
agent = "F2"
kind = "lock_in_place"
onset = 10.0
[control]
source = "flight"
[flight]
initial_offset = [-20.0, 10.0]
[flight.leader_path]
kind = "turn"
turn_rate_deg_s = 3.0
turn_start = 15.0
"""


def test_scenario_file_through_wingwatch_run_and_animate(tmp_path):
    """[flight] table -> wingwatch run (results, metrics, flight figures) -> wingwatch animate."""
    import json

    from wingwatch.cli import app

    scenario = tmp_path / "flight.toml"
    scenario.write_text(SCENARIO, encoding="utf-8")
    runner = CliRunner()
    result = runner.invoke(app, ["run", str(scenario), "--out", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["flight"]["agents"]["F2"]["settling_time_s"] == "inf"  # locked, then the turn (standard JSON)
    assert metrics["flight"]["agents"]["F1"]["settling_time_s"] < 30.0
    assert (tmp_path / "out" / "figures" / "flight_trajectories.png").is_file()
    gif = tmp_path / "out" / "flight.gif"
    result = runner.invoke(app, ["animate", str(tmp_path / "out" / "results.nc"), "--out", str(gif),
                                 "--max-frames", "3"])
    assert result.exit_code == 0, result.output
    assert gif.is_file()


def test_bad_flight_table_is_reported_by_the_scenario_loader(tmp_path):
    from wingwatch.scenario import load_scenario

    scenario = tmp_path / "bad.toml"
    scenario.write_text(SCENARIO.replace("initial_offset = [-20.0, 10.0]", "airspeed = 0.0"), encoding="utf-8")
    with pytest.raises(ScenarioError, match="airspeed"):
        load_scenario(scenario).build()
