"""Flight metrics against closed forms on synthetic Datasets, and the closest-approach search."""

import math

import numpy as np
import pytest
import xarray as xr
from scipy.spatial.distance import pdist

from wingwatch.errors import ScenarioError
from wingwatch.flight.metrics import (closest_approach, flight_metrics, paper_control_comparison,
                                      paper_control_rows, settling_time)


def synthetic(times, error_f1, u_f1, separation=50.0):
    """Two UAVs: L on the X axis, F1 'separation' m to its left with slot error error_f1 along X."""
    n = times.size
    pos_x = np.column_stack([20.0 * times, 20.0 * times - error_f1])
    pos_y = np.column_stack([np.zeros(n), np.full(n, separation)])
    zero = np.zeros(n)
    data = {
        "pos_x": (("time", "agent"), pos_x), "pos_y": (("time", "agent"), pos_y),
        "slot_error_x": (("time", "agent"), np.column_stack([zero, error_f1])),
        "slot_error_y": (("time", "agent"), np.zeros((n, 2))),
        "u_cmd": (("time", "agent", "input"), np.column_stack([zero, u_f1])[..., None]),
    }
    return xr.Dataset(data, coords={"time": times, "agent": ["L", "F1"], "input": ["u1"]})


def test_settling_rmse_and_convergence_match_closed_forms():
    t = np.arange(0.0, 200.0, 0.001)
    error = 10.0 * np.exp(-t / 5.0)  # settles into 2 m at 5 ln 5 s
    u = 1.0 + 5.0 * np.exp(-t / 10.0)  # 5 % band of the 5 m/s^2 excursion: 10 ln 20 s
    m = flight_metrics(synthetic(t, error, u), settle_tolerance=2.0)
    f1 = m["agents"]["F1"]
    assert f1["settling_time_s"] == pytest.approx(5.0 * math.log(5.0), abs=2e-3)
    rmse = math.sqrt(100.0 * 2.5 * (1.0 - math.exp(-2.0 * 200.0 / 5.0)) / 200.0)  # integral of e^2 over T
    assert f1["slot_rmse_m"] == pytest.approx(rmse, rel=5e-4)  # sample mean vs integral: O(dt) apart
    assert f1["peak_control_mps2"] == pytest.approx(6.0)
    u_final = 1.0 + 5.0 * np.exp(-t[t >= 180.0] / 10.0).mean()
    band = 0.05 * (6.0 - u_final)
    assert f1["control_convergence_time_s"] == pytest.approx(-10.0 * math.log(band / 5.0), abs=2e-3)
    assert m["closest_approach"]["distance_m"] == pytest.approx(50.0, rel=1e-9)  # once F1 is on its slot
    assert m["closest_approach"]["pair"] == ("L", "F1") and m["closest_approach"]["time_s"] > 50.0


def test_settling_time_edge_cases():
    t = np.arange(4.0)
    assert settling_time(t, np.array([0.1, 0.2, 0.0, 0.1]), 1.0) == 0.0
    assert settling_time(t, np.array([0.1, 0.2, 0.0, 3.0]), 1.0) == np.inf


def test_a_settling_must_last_the_hold_before_the_record_ends():
    """paper_wind's leader 'settled' at 399.73 s of a 400 s run: inside the band for its last samples only."""
    t = np.arange(0.0, 100.0, 0.01)
    for enters, settles in ((97.0, False), (94.0, True)):  # 3 s and 6 s inside before the end, hold 5 s
        error = np.where(t < enters, 3.0, 1.0)
        u = np.where(t < enters, 4.0 * np.sin(t), 0.0)
        f1 = flight_metrics(synthetic(t, error, u), settle_tolerance=2.0, settle_hold=5.0,
                            final_window=0.02)["agents"]["F1"]  # the final level: u over the last 2 s
        expected = enters if settles else math.inf
        assert f1["settling_time_s"] == pytest.approx(expected, abs=1e-9)
        assert f1["control_convergence_time_s"] == pytest.approx(expected, abs=1e-9)
        without_hold = flight_metrics(synthetic(t, error, u), settle_hold=0.0)["agents"]["F1"]
        assert without_hold["settling_time_s"] == pytest.approx(enters, abs=1e-9)
    with pytest.raises(ScenarioError, match="settle_hold"):
        flight_metrics(synthetic(t, error, u), settle_hold=-1.0)


def test_a_departed_uav_settles_within_its_time_in_formation():
    """NaN slot errors after a departure are no record: the hold ends at the last one, not at the run's end."""
    t = np.arange(0.0, 20.0, 0.5)
    error = np.where(t < 4.0, 3.0, 0.5)
    left = np.where(t < 12.0, error, np.nan)  # in its slot from 4 s, left at 12 s: 7.5 s inside
    assert settling_time(t, left, 1.0, hold=5.0) == 4.0
    assert settling_time(t, np.where(t < 7.0, error, np.nan), 1.0, hold=5.0) == np.inf  # 2.5 s inside
    assert settling_time(t, np.full(t.size, np.nan), 1.0) == np.inf  # never recorded


def test_closest_approach_kd_tree_matches_brute_force():
    rng = np.random.default_rng(3)
    for n_agents in (7, 250):  # brute-force and k-d tree branches
        x, y = rng.uniform(0, 1000, (5, n_agents)), rng.uniform(0, 1000, (5, n_agents))
        expected = min(pdist(np.column_stack([x[k], y[k]])).min() for k in range(5))
        distance, k, a, b = closest_approach(x, y)
        assert distance == pytest.approx(expected, rel=1e-12)
        assert math.hypot(x[k, a] - x[k, b], y[k, a] - y[k, b]) == pytest.approx(distance)


def test_batches_give_one_entry_per_run_and_missing_variables_are_named():
    t = np.arange(0.0, 10.0, 0.1)
    ds = xr.concat([synthetic(t, np.exp(-t), np.exp(-t)), synthetic(t, 3 * np.exp(-t), np.exp(-t))], dim="run")
    m = flight_metrics(ds)
    assert len(m["runs"]) == 2
    assert m["runs"][1]["agents"]["F1"]["slot_rmse_m"] == pytest.approx(3 * m["runs"][0]["agents"]["F1"]["slot_rmse_m"])
    with pytest.raises(ScenarioError, match="pos_x"):
        flight_metrics(ds.drop_vars("pos_x"))


def test_paper_comparison_table():
    t = np.arange(0.0, 10.0, 0.1)
    m = flight_metrics(synthetic(t, np.exp(-t), 2.0 * np.exp(-t)))
    table = paper_control_comparison(m, m)
    assert "below 7 m/s^2" in table and "2.00 m/s^2" in table and "nearly 150 s" in table


def test_paper_control_rows_for_comparison_md():
    t = np.arange(0.0, 10.0, 0.1)
    calm, windy = synthetic(t, np.exp(-t), 2.0 * np.exp(-t)), synthetic(t, np.exp(-t), 13.0 * np.exp(-t))
    rows = paper_control_rows(calm, windy)
    assert [r.paper for r in rows[:3]] == ["below 7 m/s^2", "above 12 m/s^2", "nearly 150 s"]
    assert rows[0].ours == "2 m/s^2 (F1)" and rows[1].ours == "13 m/s^2 (F1)"


FAULTS_LEAVE_U = ("the paper's inputs react to the faults of Table 1 (\"leader and followers 1 and 3 need the PNG "
                  "controller to be acting more\"); here those faults enter eq. 3 through F only and never change u, "
                  "for the paper defines no path from the faulty states to the guidance (docs/flight.md, section 6)")


def test_the_control_rows_say_why_they_differ_from_the_paper():
    """comparison.md's three control-input rows gave no reason for their difference from the paper: the no-wind
    peak is the join transient at t = 0 (when and whose, from the run), no row moves with Table 1's faults, and a
    command that never settles with wind is eq. 25's gust, which lasts the whole run."""
    t = np.arange(0.0, 10.0, 0.1)
    calm, windy = synthetic(t, np.exp(-t), 2.0 * np.exp(-t)), synthetic(t, np.exp(-t), 13.0 * np.sin(5.0 * t))
    rows = paper_control_rows(calm, windy)
    assert rows[0].remark == ("PNG lateral acceleration; the peak is the join transient at t = 0 s: the first command "
                              "of F1, toward its slot, which depends on the start geometry and path the paper does "
                              f"not give; {FAULTS_LEAVE_U}")
    assert FAULTS_LEAVE_U not in rows[1].remark + rows[2].remark  # said once, in the first control row
    assert rows[2].ours == "never (F1)"  # L's zero command settles at once
    assert rows[2].definition.endswith("the band held for at least 5 s before the record ends (docs/flight.md); "
                                       "largest over the UAVs")
    assert rows[2].remark == ("never: with the wind, the command of F1 never stays within the band for 5 s or more "
                              "to the end of the record, for eq. 25's gust, V_dmax rand(-1, 1) sin(2 pi t) + "
                              "U(-pi, pi) with V_dmax drawn once for the whole run, never dies out as eq. 24's ramp "
                              "does at t2, and the commands answer it once the headings turn across the wind "
                              "(docs/flight.md, section 12); the paper's inputs settle within about 150 s")
    gusty = windy.copy(deep=True)
    gusty["u_cmd"].loc[{"agent": "L"}] = 5.0 * np.sin(3.0 * t)[:, None]
    everyone = paper_control_rows(calm, gusty)[2]
    assert everyone.ours == "never (all UAVs)"  # it named L, the first of two UAVs that never settle
    assert everyone.remark.startswith("never: with the wind, the command of every UAV never stays within the band")
    settled = paper_control_rows(calm, calm)[2]
    assert settled.ours == f"{flight_metrics(calm)['agents']['F1']['control_convergence_time_s']:.3g} s (F1)"
    assert settled.remark == "the paper's inputs settle within about 150 s"
    both = xr.concat([calm, calm.assign_coords(agent=["F2", "F3"])], dim="agent")  # F1 and F3 peak alike at t = 0
    assert "the first command of F1 and F3 alike, toward their slots" in paper_control_rows(both, windy)[0].remark
    later = synthetic(t, np.exp(-t), 2.0 * np.sin(t))
    assert paper_control_rows(later, windy)[0].remark.startswith(
        f"PNG lateral acceleration; the peak comes at t = {t[np.argmax(np.abs(np.sin(t)))]:.4g} s (F1), which")


def test_the_faults_of_table_1_leave_the_paper_s_commands_unchanged():
    """What the control rows say (FAULTS_LEAVE_U): paper_no_wind flown with and without its Table 1 faults
    commands the same u to the last bit."""
    import warnings

    from wingwatch.scenario import load_scenario

    base = load_scenario("paper_no_wind")
    short = {**base.simulation.model_dump(), "duration": 30.0}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        faulty = base.with_overrides(simulation=short).build().run()
        healthy = base.with_overrides(simulation=short, faults=[]).build().run()
    assert np.any(faulty["f"].values != 0) and not np.any(healthy["f"].values)
    np.testing.assert_array_equal(faulty["u_cmd"].values, healthy["u_cmd"].values)
    np.testing.assert_array_equal(faulty["u"].values, healthy["u"].values)


def test_the_with_wind_row_states_the_wind_direction_against_the_path_and_the_straight_leg_commands():
    """The direction and the path come from the arguments (the scenario), the peaks before the turn and the
    peak's time from the runs, each recomputed here; along or across the track decides the explanation."""
    from wingwatch.flight.config import LeaderPathConfig
    from wingwatch.flight.metrics import wind_to_track

    t = np.arange(0.0, 10.0, 0.1)
    calm = synthetic(t, np.exp(-t), 2.0 * np.exp(-t))
    windy = synthetic(t, np.exp(-t), np.where(t < 6.0, 3.0, 13.0) * np.sin(t))
    path = LeaderPathConfig(kind="turn", heading_deg=30.0, turn_rate_deg_s=3.0, turn_start=6.0)
    before = np.abs(np.where(t < 6.0, 3.0, 13.0) * np.sin(t))[t < 6.0].max()
    k = np.argmax(np.abs(np.where(t < 6.0, 3.0, 13.0) * np.sin(t)))
    along = paper_control_rows(calm, windy, 210.0, path)[1].remark
    assert along.startswith("the paper gives the wind as a speed (eqs. 23-26), not its direction: the scenario's "
                            "wind blows toward 210°, along the track of the leader's path (heading 30°) until its "
                            f"turn at 6 s; before the turn the peak |u_cmd| is {before:.3g} m/s^2 with wind and 2 "
                            "without")  # it read "until its turn at 6 s, where the peak ...", as if at the turn
    assert "changes only the ground speed" in along and f"the peak comes at t = {t[k]:.4g} s (F1)" in along
    straight = LeaderPathConfig(kind="straight", heading_deg=30.0)
    whole = np.abs(np.where(t < 6.0, 3.0, 13.0) * np.sin(t)).max()
    assert (f"(heading 30°); along it the peak |u_cmd| is {whole:.3g} m/s^2 with wind and 2 without"
            in paper_control_rows(calm, windy, 210.0, straight)[1].remark)
    across = paper_control_rows(calm, windy, -60.0, path)[1].remark
    assert "across the track" in across and "crabs against every gust" in across
    oblique = paper_control_rows(calm, windy, 75.0, path)[1].remark
    assert "at 45° to the track" in oblique and "ground speed" not in oblique and "crabs" not in oblique
    assert "toward" not in paper_control_rows(calm, windy)[1].remark  # no direction given: none stated
    assert [wind_to_track(d, 0.0) for d in (9.0, 171.0, 81.0, -99.0, 50.0)] == [
        "along the track", "along the track", "across the track", "across the track", "at 50° to the track"]
