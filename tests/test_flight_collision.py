"""Collision reward (eq. 22), avoidance and contact detection of the flight layer."""

import warnings

import numpy as np
import pytest
from scipy.spatial import cKDTree

from _flight_helpers import fly
from wingwatch.errors import ScenarioError
from wingwatch.flight import FlightConfig, load_flight_config
from wingwatch.flight.collision import collision_reward
from wingwatch.flight.kernel import BRUTE_FORCE_AGENTS
from wingwatch.flight.source import CollisionGeometryWarning

R_MIN, R_DESIRE, R_MAX = 10.0, 25.0, 40.0


def test_reward_takes_the_papers_values_at_the_break_points():
    r = np.array([0.0, R_MIN - 1e-9, R_MIN, R_DESIRE, R_MAX, R_MAX + 1e-9, 1e6])
    assert collision_reward(r, R_MIN, R_DESIRE, R_MAX).tolist() == [-1.0, -1.0, -1.0, 0.0, 1.0, 1.0, 1.0]


def test_reward_is_monotone_and_inside_the_open_ranges():
    r = np.linspace(0.0, 60.0, 6001)
    reward = collision_reward(r, R_MIN, R_DESIRE, R_MAX)
    assert np.all(np.diff(reward) >= 0)
    inside = (r > R_MIN) & (r < R_MAX)
    assert np.all(np.diff(reward[inside]) > 0)  # strictly increasing between r_min and r_max
    assert np.all((reward > -1) & (reward < 0) | ~((r > R_MIN) & (r < R_DESIRE)))
    assert np.all((reward > 0) & (reward < 1) | ~((r > R_DESIRE) & (r < R_MAX)))
    # independent form: linear interpolation through (r_min, -1), (r_desire, 0), (r_max, 1), clamped
    np.testing.assert_allclose(reward, np.interp(r, [R_MIN, R_DESIRE, R_MAX], [-1.0, 0.0, 1.0]), atol=1e-12)


def converging(gain: float, **extra) -> FlightConfig:
    """F1 and F2 cross the leader's track to slots 40 m apart, nearly head-on (scenarios/collision.toml)."""
    return FlightConfig(formation={"shape": "explicit", "offsets": [[-30, 20], [-30, -20]]},
                        initial_offsets=[[1.0, -40.0], [-1.0, 40.0]],
                        collision={"enabled": True, "r_min": R_MIN, "r_desire": R_DESIRE, "r_max": R_MAX,
                                   "avoidance_gain": gain, "radius": 1.5}, **extra)


def pair_distance(extra, a=1, b=2):
    return np.hypot(extra["pos_x"][:, 0, a] - extra["pos_x"][:, 0, b],
                    extra["pos_y"][:, 0, a] - extra["pos_y"][:, 0, b])


def test_without_avoidance_the_followers_collide_once_at_the_right_time():
    flight, _, _, extra, times = fly(converging(0.0), 3, duration=30.0, blocks=9)
    distance = pair_distance(extra)
    contact = distance < 3.0
    assert contact.any()
    first = int(np.argmax(contact))
    assert np.count_nonzero(np.diff(contact.astype(int)) == 1) == 1  # one contact interval
    hits = flight.pop_collisions()
    assert len(hits) == 1  # once per contact, although the contact spans several steps and blocks
    t, run, i, j, d = hits[0]
    assert (run, i, j) == (0, 1, 2)
    assert t == pytest.approx(times[first], abs=1e-9)
    assert d == pytest.approx(distance[first], abs=1e-9)
    assert flight.pop_collisions() == []
    np.testing.assert_allclose(extra["nearest_distance"][first, 0, 1], distance[first])
    assert extra["reward"][first, 0, 1] == -1.0


def test_avoidance_keeps_converging_followers_apart_and_they_reach_their_slots():
    flight, _, _, extra, times = fly(converging(30.0), 3, duration=60.0)
    distance = pair_distance(extra)
    assert distance.min() > 3.0
    assert flight.pop_collisions() == []
    error = np.hypot(extra["slot_error_x"], extra["slot_error_y"])[times >= 50.0, 0]
    assert error.max() < 0.01


@pytest.mark.parametrize("path", [{"kind": "straight"}, {"kind": "turn", "turn_rate_deg_s": 5.0, "turn_start": 5.0}])
def test_no_neighbour_inside_r_desire_leaves_the_flight_unchanged(path):
    """Slots at least r_desire apart: no avoidance shift, on a straight leg or in a turn, so the slots the turn
    checks saw are the ones flown (docs/flight.md, section 3)."""
    base = dict(formation={"shape": "v", "spacing": 30.0}, initial_offset=(-10.0, 5.0), leader_path=path)
    collision = {"enabled": True, "r_min": 5.0, "r_desire": 12.0, "r_max": 40.0, "avoidance_gain": 20.0}
    plain = fly(FlightConfig(**base), 5, duration=20.0)
    guarded = fly(FlightConfig(**base, collision=collision), 5, duration=20.0)
    np.testing.assert_array_equal(plain[1], guarded[1])
    assert set(guarded[3]) - set(plain[3]) == {"reward", "nearest_distance"}
    assert plain[0].pop_collisions() == []


def test_grid_neighbour_search_matches_a_kd_tree():
    """A formation above the brute-force size uses the cell grid; compare with scipy's k-d tree."""
    n = BRUTE_FORCE_AGENTS + 22
    config = FlightConfig(formation={"shape": "line", "spacing": 12.0}, initial_position_spread=15.0,
                          collision={"enabled": True, "r_min": 4.0, "r_desire": 10.0, "r_max": 20.0,
                                     "avoidance_gain": 0.0, "radius": 2.0})
    flight, _, _, extra, _ = fly(config, n, duration=2.0, n_runs=2)
    for k in (0, 50, 199):
        for run in range(2):
            points = np.column_stack([extra["pos_x"][k, run], extra["pos_y"][k, run]])
            distance, _ = cKDTree(points).query(points, k=2)
            nearest = np.where(distance[:, 1] <= 20.0, distance[:, 1], np.inf)
            np.testing.assert_allclose(extra["nearest_distance"][k, run], nearest, rtol=1e-12)
            expected = np.where(np.isinf(nearest), 1.0, collision_reward(nearest, 4.0, 10.0, 20.0))
            np.testing.assert_allclose(extra["reward"][k, run], expected, atol=1e-12)
    hits = flight.pop_collisions()
    first = {}
    for t, run, i, j, d in hits:
        first.setdefault((run, i, j), (t, d))
    assert len(first) == len(hits)  # each contact reported once in this short flight
    # every pair closer than 4 m at the first step is reported at t = 0
    points = np.column_stack([extra["pos_x"][0, 0], extra["pos_y"][0, 0]])
    close = {tuple(p) for p in cKDTree(points).query_pairs(4.0, output_type="ndarray")}
    assert close == {(i, j) for (run, i, j), (t, _) in first.items() if run == 0 and t == 0.0}


@pytest.mark.parametrize("collision, field", [
    ({"r_min": 20.0, "r_desire": 15.0}, "flight.collision"),
    ({"r_min": 15.0, "r_desire": 15.0}, "flight.collision"),
    ({"radius": -1.0}, "flight.collision.radius"),
    ({"r_max": 10.0}, "flight.collision"),
    ({"avoidance_gain": -1.0}, "flight.collision.avoidance_gain"),
])
def test_bad_collision_config_is_refused_naming_the_field(collision, field):
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        load_flight_config({"collision": {"enabled": True, **collision}})


def test_r_desire_wider_than_the_slots_is_refused():
    config = FlightConfig(formation={"shape": "v", "spacing": 10.0}, collision={"enabled": True})
    with pytest.raises(ScenarioError, match="r_desire = 15.0 m exceeds the distance between the slots"):
        config.build(5)


def test_grid_candidates_hold_every_close_pair_exactly_once():
    """Crowded cells (about eight UAVs each): each pair closer than the cell size is a candidate, and no
    pair is listed twice, against scipy's k-d tree."""
    from wingwatch.flight.kernel import LANE_ROWS, _grid_pairs

    rng = np.random.default_rng(4)
    n, h, base = 300, 8.0, 300  # the second run of two: lanes 300..599
    lanes = np.zeros((LANE_ROWS, 2 * n))
    lanes[0, base:], lanes[1, base:] = rng.uniform(-25, 25, n), rng.uniform(-25, 25, n)
    count, pairs = _grid_pairs(lanes, base, n, h, np.empty((4, 2), dtype=np.int64))  # a buffer that must grow
    listed = [tuple(sorted(p)) for p in (pairs[:count] - base).tolist()]
    assert len(listed) == len(set(listed))
    points = np.column_stack([lanes[0, base:], lanes[1, base:]])
    close = {tuple(p) for p in cKDTree(points).query_pairs(h, output_type="ndarray")}
    assert close <= set(listed) and len(close) > 1000


def test_a_contact_distance_reaching_r_max_is_refused_naming_the_radius():
    """radius = 25 m (contact below 50 m, beyond r_max = 40 m) was accepted: contacts were recorded while
    nearest_distance was inf."""
    with pytest.raises(ScenarioError) as caught:
        load_flight_config({"collision": {"enabled": True, "radius": 25.0}})
    assert str(caught.value) == (
        "invalid [flight] table: flight.collision.radius: 25 m makes the contact distance 2 x radius = 50 m reach "
        "r_max = 40 m, beyond the neighbour search: contacts would be recorded while nearest_distance says no UAV "
        "is within r_max (inf), and UAVs would touch before the reward reaches -1 (r_min = 5 m); lower radius to at "
        "most r_min / 2 = 2.5 m")


def test_a_contact_distance_beyond_r_min_is_warned_of_and_one_of_r_min_is_not():
    wide = FlightConfig(collision={"enabled": True, "radius": 3.0})
    with pytest.warns(CollisionGeometryWarning) as caught:
        wide.build(4)
    assert [str(w.message) for w in caught] == [
        "flight.collision.radius = 3 m: the contact distance 2 x radius = 6 m lies beyond r_min = 5 m, so two UAVs "
        "touch before the reward reaches -1 (full avoidance); lower radius to at most r_min / 2 = 2.5 m, or raise "
        "r_min"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", CollisionGeometryWarning)
        FlightConfig(collision={"enabled": True, "radius": 2.5}).build(4)  # the paper slots are 30 m apart


def test_uavs_starting_in_contact_are_warned_of_and_their_contact_is_recorded_at_t0():
    # F1's slot (-30, 20) plus its offset (28, -20) puts it at (-2, 0): 2 m behind the leader, inside 2 x 1.5 m
    config = FlightConfig(formation={"shape": "explicit", "offsets": [[-30, 20], [-30, -20], [-60, 0]]},
                          initial_offsets=[[28.0, -20.0], [0.0, 0.0], [0.0, 0.0]], collision={"enabled": True})
    with pytest.warns(CollisionGeometryWarning) as caught:
        flight, *_ = fly(config, 4, duration=0.02)
    assert [str(w.message) for w in caught] == [
        "flight.collision.radius = 1.5 m: the leader and follower 1 start 2 m apart, within the contact distance "
        "2 x radius = 3 m (2 of the 4 UAVs start in contact): their contact is recorded at t = 0 (and, with "
        "[collisions] damaged = true, they leave the formation at once); lower radius, or widen the spacing or the "
        "initial offsets"]
    assert [(t, i, j) for t, _, i, j, _ in flight.pop_collisions()] == [(0.0, 0, 1)]


def test_uavs_starting_apart_are_not_warned_of():
    config = FlightConfig(collision={"enabled": True})
    with warnings.catch_warnings():
        warnings.simplefilter("error", CollisionGeometryWarning)
        config.build(4)
