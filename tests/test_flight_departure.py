"""Leaving the formation: escape manoeuvre to the ground station, slot reassignment, per-run independence."""

import itertools
import math

import numpy as np
import pytest

from wingwatch.actuators import ActuatorBank
from wingwatch.comms import CommunicationFailure
from wingwatch.errors import ScenarioError, SimulationError
from wingwatch.flight import FlightConfig, load_flight_config
from wingwatch.flight.formation import assign_slots, slot_offsets
from wingwatch.flight.source import CollisionGeometryWarning, _track_clearance
from wingwatch.presets import paper_estimator
from wingwatch.signals import DisturbanceModel, FaultSchedule
from wingwatch.simulate import Simulation
from wingwatch.topology import Topology

DT = 0.01


def start(config: FlightConfig, n_agents: int, seeds: list[int]):
    flight = config.build(n_agents)
    flight.reset(len(seeds), n_agents, 1, ActuatorBank({}, len(seeds), n_agents, 1),
                 [np.random.default_rng(seed) for seed in seeds])
    return flight


def fly_span(flight, t0: float, t1: float):
    """Fly [t0, t1) in one block; return (times, extra)."""
    times = t0 + np.arange(int(round((t1 - t0) / DT))) * DT
    block = flight.advance(times, DT, None)
    return times, block


def fly_departure(config: FlightConfig, n_agents: int, agent: int, t_depart: float, t_end: float):
    """Fly one run from 0 s in which UAV ``agent`` leaves at ``t_depart`` (s); return the flight and
    :func:`fly_span`'s (times, block) of [t_depart, t_end)."""
    flight = start(config, n_agents, [0])
    fly_span(flight, 0.0, t_depart)
    flight.depart(0, agent, t_depart)
    return (flight, *fly_span(flight, t_depart, t_end))


def test_departed_uav_flies_to_the_ground_station_in_the_expected_time():
    station = np.array([-1500.0, -800.0])
    config = FlightConfig(formation={"shape": "v", "spacing": 30.0}, ground_station=tuple(station))
    flight, times, block = fly_departure(config, 5, 1, 20.0, 200.0)
    x, y = block.extra["pos_x"][:, 0, 1], block.extra["pos_y"][:, 0, 1]
    distance = np.hypot(x - station[0], y - station[1])
    escape = config.escape
    t_exit = 20.0 + escape.distance / escape.speed
    # bound: exit track, a half turn at the turn-rate limit, then straight at airspeed to the tangent point of
    # the loiter circle (the tangent length), plus the lateral displacement of that half turn (two turn radii);
    # it joins the circle tangentially, so it counts as arrived within 1 m of it
    rate = min(config.max_turn_rate, config.max_lateral_accel / config.airspeed)
    radius = config.airspeed / rate
    at_exit = distance[np.searchsorted(times, t_exit)]
    arrival = times[np.argmax(distance <= escape.loiter_radius + 1.0)]
    assert distance.min() <= escape.loiter_radius
    tangent = math.sqrt(at_exit ** 2 - escape.loiter_radius ** 2)
    assert arrival <= t_exit + math.pi / rate + (tangent + 2 * radius) / config.airspeed
    assert arrival >= t_exit + (at_exit - 2 * radius - escape.loiter_radius) / config.airspeed
    homing = (times >= t_exit + math.pi / rate) & (times < arrival)
    assert np.all(np.diff(distance[homing]) < 0)
    assert flight.modes[0, 1] == "loiter"
    circling = distance[times >= arrival + 30.0]
    assert circling.min() > 0.8 * escape.loiter_radius and circling.max() < 1.05 * escape.loiter_radius
    assert np.all(np.isnan(block.extra["slot_error_x"][:, 0, 1]))  # no slot any more


def test_remaining_followers_close_up_a_column_and_keep_formation():
    """A column loses its second UAV: the ones behind move up one place, after the leaver is clear."""
    config = FlightConfig(formation={"shape": "column", "spacing": 30.0}, leader_path={"kind": "turn",
                          "turn_rate_deg_s": 1.0, "turn_start": 30.0})
    t_clear = 20.0 + config.escape.distance / config.escape.speed
    flight, _, _ = fly_departure(config, 5, 2, 20.0, t_clear)
    np.testing.assert_array_equal(flight.slots[0], slot_offsets("column", 5, 30.0))  # not yet in force
    times, block = fly_span(flight, t_clear, t_clear + 60.0)
    expected = np.array([[0.0, 0.0], [-30.0, 0.0], [-60.0, 0.0], [-60.0, 0.0], [-90.0, 0.0]])
    expected[2] = [-60.0, 0.0]  # the leaver's entry is not used
    np.testing.assert_array_equal(flight.slots[0, [0, 1, 3, 4]], expected[[0, 1, 3, 4]])
    # independent check: positions in the leader's frame at the end equal the new slots
    px, py = block.extra["pos_x"][-1, 0], block.extra["pos_y"][-1, 0]
    psi = block.extra["heading"][-1, 0, 0]
    c, s = math.cos(psi), math.sin(psi)
    forward = c * (px - px[0]) + s * (py - py[0])
    left = -s * (px - px[0]) + c * (py - py[0])
    for agent in (1, 3, 4):
        assert forward[agent] == pytest.approx(expected[agent, 0], abs=0.05)
        assert left[agent] == pytest.approx(expected[agent, 1], abs=0.05)


def test_departure_keeps_clear_of_the_formation():
    config = FlightConfig(formation={"shape": "v", "spacing": 30.0}, ground_station=(-2000.0, 1000.0))
    _, _, block = fly_departure(config, 7, 2, 20.0, 120.0)
    px, py = block.extra["pos_x"][:, 0], block.extra["pos_y"][:, 0]
    gap = np.hypot(px[:, [2]] - px, py[:, [2]] - py)
    gap[:, 2] = np.inf
    assert gap.min() > 10.0



def fly_collided_pair(station_bearing_deg: float, duration: float):
    """The collision scenario without avoidance, its ground station 3 km away at ``station_bearing_deg``.

    F1 and F2 touch while crossing the leader's track from opposite sides,
    and both leave at the next supervisor instant (3 s). Returns the
    dataset, the station (x, y m), the contact distance (m) and the F1-F2
    distance at each recorded time (m).
    """
    from wingwatch.scenario import load_scenario

    base = load_scenario("collision")
    bearing = math.radians(station_bearing_deg)
    station = 3000.0 * np.array([math.cos(bearing), math.sin(bearing)])
    flight = {**base.flight, "ground_station": station.tolist(),
              "collision": {**base.flight["collision"], "avoidance_gain": 0.0}}
    scenario = base.with_overrides(simulation={**base.simulation.model_dump(), "duration": duration}, flight=flight)
    ds = scenario.build().run()
    departed = ds["departure_time"].sel(agent=["F1", "F2"]).values
    np.testing.assert_array_equal(departed.ravel(), [3.0, 3.0])  # both left after their contact
    separation = np.hypot(ds["pos_x"].sel(agent="F1").values - ds["pos_x"].sel(agent="F2").values,
                          ds["pos_y"].sel(agent="F1").values - ds["pos_y"].sel(agent="F2").values)
    return ds, station, 2.0 * base.flight["collision"]["radius"], separation


def assert_apart_once_separated(times: np.ndarray, separation: np.ndarray, contact: float) -> None:
    """After their contact ends (within 0.5 s of leaving at 3 s) the pair never comes within ``contact`` again."""
    touching = (times >= 3.0) & (separation < contact)
    assert times[touching].max() < 3.5
    apart = times > times[touching].max()  # from when they first got apart after leaving
    assert separation[apart].min() > contact


def test_a_collided_pair_does_not_meet_again_on_its_way_out():
    """Both UAVs of a contact leave at once; their exit tracks must take them apart, not across each other.

    With the station ahead and to the left, the second to choose its track
    ignored the first and crossed it (2.2 m apart at 6.8 s).
    """
    ds, _, contact, separation = fly_collided_pair(30.0, 200.0)
    assert_apart_once_separated(ds["time"].values, separation, contact)


def test_a_pair_sent_to_one_station_circles_it_on_two_circles():
    """With the station straight ahead the pair homed together and shared the loiter circle (0.7 m apart at
    146 s). Now each joins its own circle: the radii flown in the last minute differ by more than the exit
    clearance, and the two never come within the contact distance again."""
    ds, station, contact, separation = fly_collided_pair(0.0, 240.0)
    times = ds["time"].values
    assert_apart_once_separated(times, separation, contact)
    last_minute = times >= times[-1] - 60.0
    radius = {agent: np.hypot(ds["pos_x"].sel(agent=agent).values[last_minute] - station[0],
                              ds["pos_y"].sel(agent=agent).values[last_minute] - station[1])
              for agent in ("F1", "F2")}
    escape = FlightConfig().escape
    assert radius["F1"].max() < escape.loiter_radius  # the first to leave: pure pursuit circles inside
    assert radius["F2"].min() - radius["F1"].max() > escape.clearance


@pytest.mark.slow
@pytest.mark.parametrize("bearing", range(0, 360, 30))
def test_a_collided_pair_keeps_apart_on_its_way_home_and_circling(bearing):
    """The station in twelve directions; 300 s include at least two minutes of loitering for both."""
    ds, _, contact, separation = fly_collided_pair(float(bearing), 300.0)
    assert_apart_once_separated(ds["time"].values, separation, contact)


def test_each_uav_that_leaves_homes_along_the_tangent_to_its_own_circle():
    """Three UAVs leave one after another: the k-th (from 0) circles at loiter_radius + k loiter_spacing, and
    its course home, measured from its recorded positions, runs along a tangent of that circle, the station
    to its left (counter-clockwise)."""
    station = np.array([-1500.0, -800.0])
    config = FlightConfig(formation={"shape": "v", "spacing": 30.0}, ground_station=tuple(station))
    escape = config.escape
    flight = start(config, 5, [0])
    fly_span(flight, 0.0, 20.0)
    order = (3, 1, 4)
    for k, agent in enumerate(order):
        flight.depart(0, agent, 20.0 + 10.0 * k)
        fly_span(flight, 20.0 + 10.0 * k, 30.0 + 10.0 * k)
    times, block = fly_span(flight, 50.0, 300.0)
    for k, agent in enumerate(order):
        circle = escape.loiter_radius + k * escape.loiter_spacing
        x, y = block.extra["pos_x"][:, 0, agent], block.extra["pos_y"][:, 0, agent]
        distance = np.hypot(x - station[0], y - station[1])
        course = np.arctan2(np.diff(y), np.diff(x))
        # the station's distance from the line of the course, + when it lies to the left
        offset = np.cos(course) * (station[1] - y[:-1]) - np.sin(course) * (station[0] - x[:-1])
        homing = (distance[:-1] < 1000.0) & (distance[:-1] > circle + 2.0 * config.lookahead)
        assert homing.sum() > 1000
        np.testing.assert_allclose(offset[homing], circle, atol=0.5)
        flown = distance[times >= 240.0]
        assert circle - 8.0 < flown.min() and flown.max() < circle


def _exit_by_brute_force(flight, agent: int, earlier: dict[int, np.ndarray]) -> tuple[int, np.ndarray, np.ndarray]:
    """The exit direction docs/flight.md section 8 prescribes for ``agent`` leaving now, from the flight's state
    alone: every candidate track sampled every 5 mm against every obstacle moved along with it.

    The leader flies straight east, so the track's frame is the leader's position with heading 0; every UAV
    counts where its velocity relative to the leader takes it in the reaction time; those of ``earlier``
    (agent: direction) slide along their own exit tracks, begun at the same instant. Returns the index of
    the direction, whether each clears everything, and each one's closest approach to what it does not clear.
    """
    config, n = flight.config, flight.n_agents
    escape, state = config.escape, flight.state()
    x, y, psi, v = (state[name][0] for name in ("pos_x", "pos_y", "heading", "speed"))
    relative_velocity = np.column_stack([v * np.cos(psi) - v[0], v * np.sin(psi)])
    reaction = 1.0 / min(config.max_turn_rate, config.max_lateral_accel / config.airspeed)
    ahead = np.column_stack([x - x[0], y - y[0]]) + reaction * relative_velocity
    s = np.linspace(0.0, escape.distance / escape.speed, 12001)[:, None]  # time along the track, s
    obstacles = [np.broadcast_to(point, s.shape[:1] + (2,)) for j in range(n) if j != agent and j not in earlier
                 for point in ([ahead[j], flight.offsets[j]] if j else [ahead[j]])]  # a UAV in formation, its slot
    obstacles += [ahead[j] + escape.speed * s * d for j, d in earlier.items()]
    obstacles = np.array(obstacles)  # (P, S, 2)
    angles = 2.0 * math.pi * np.arange(escape.directions) / escape.directions
    clear, closest = [], []
    for angle in angles:
        track = ahead[agent] + escape.speed * s * np.array([math.cos(angle), math.sin(angle)])
        distance = np.hypot(*(track - obstacles).transpose(2, 0, 1))  # (P, S)
        cleared = ((distance.min(axis=1) >= np.minimum(distance[:, 0], escape.clearance) - 1e-9)
                   & (distance[:, -1] >= escape.clearance))
        clear.append(cleared.all())
        closest.append(distance[~cleared].min(initial=np.inf))
    clear, closest = np.array(clear), np.array(closest)
    station = -np.array([x[0], y[0]]) - ahead[agent]  # the ground station, (0, 0), in the frame
    off_bearing = np.abs(np.angle(np.exp(1j * (angles - math.atan2(station[1], station[0])))))
    chosen = clear if clear.any() else closest == closest.max()
    return int(np.argmin(np.where(chosen, off_bearing, np.inf))), clear, closest


def test_a_pair_colliding_inside_a_column_leaves_it_as_the_rule_says_and_hits_nobody():
    """F3 and F4 of a 10 m column start 1.5 m apart and leave at the first supervisor instant (0.1 s).

    No track of the second clears everything (a 20 m clearance), so it takes the largest closest approach
    to what it does not clear. Counted over everything, its partner (1.6 m off at the start of every track)
    made the tracks tie and the first to reach it won: 15 degrees off straight ahead here, and straight
    ahead along the column in a 70-UAV column, a track that touched five UAVs in turn. The chosen
    directions are checked against a brute-force sampling of every candidate track, and nobody touches
    anybody after the pair's own contact at t = 0.
    """
    offsets = [(1.4, 3.3), (1.3, -5.2), (-4.4, 1.0), (4.6, -0.1), (1.5, 1.2), (0.1, 2.2), (-2.9, -0.7)]
    config = FlightConfig(formation={"shape": "column", "spacing": 10.0}, initial_offsets=offsets,
                          escape={"clearance": 20.0}, collision={"enabled": True, "r_min": 4.0, "r_desire": 8.0,
                                                                 "r_max": 20.0, "avoidance_gain": 0.0})
    with pytest.warns(CollisionGeometryWarning, match="followers 3 and 4 start 1.49 m apart"):
        flight = start(config, 8, [0])
    fly_span(flight, 0.0, 0.1)
    assert [hit[2:4] for hit in flight.pop_collisions()] == [(3, 4)]
    earlier = {}
    for agent in (3, 4):
        best, clear, closest = _exit_by_brute_force(flight, agent, earlier)
        flight.depart(0, agent, 0.1)
        angle = 2.0 * math.pi * best / config.escape.directions
        direction = flight._escape[agent, 2:4]
        np.testing.assert_allclose(direction, [math.cos(angle), math.sin(angle)], atol=1e-12)
        earlier[agent] = direction.copy()
    assert not clear.any() and np.sort(closest)[-2] < closest.max() - 1.0  # the fallback, no near tie
    assert np.all(closest[:3] < 2.0)  # straight ahead (and near it) would pass within 2 m of somebody
    fly_span(flight, 0.1, 60.0)
    assert flight.pop_collisions() == []


def test_track_clearance_against_the_geometry_of_point_and_segment():
    """Closest approaches worked out by hand (point to segment), and the rule for a point already close."""
    start = np.array([1.0, 2.0])
    tracks = np.array([[[10.0, 0.0], [0.0, 0.0], [-3.0, 4.0]]])  # the same three tracks for both points
    points = np.array([[5.0, 5.0], [-2.0, 6.0]])  # 3-4-5 triangles from the start
    clear, closest = _track_clearance(start, np.broadcast_to(tracks, (2, 3, 2)), points, 1.0)
    # track 0 passes 3 m below (5, 5) and starts 5 m from (-2, 6), which lies behind it; track 1 (empty) is
    # its start, 5 m from both; track 2 runs at right angles to (5, 5) and ends at (-2, 6)
    # (the closest approach counts only the points a track does not clear: none for the first two)
    np.testing.assert_array_equal(clear, [True, True, False])
    np.testing.assert_allclose(closest, [np.inf, np.inf, 0.0], atol=1e-12)
    # a point 2 m off the start, inside a clearance of 10 m: a track straight away from it that ends 10 m off
    # clears it; one sideways (ending sqrt(40) m off), one away ending 8 m off, or one towards it, does not
    point = np.array([[1.0, 0.0]])
    tracks = np.array([[[0.0, 8.0], [6.0, 0.0], [0.0, 6.0], [3.0, -4.0]]])
    clear, closest = _track_clearance(start, tracks, point, 10.0)
    np.testing.assert_array_equal(clear, [True, False, False, False])
    np.testing.assert_allclose(closest, [np.inf, 2.0, 2.0, 1.2], atol=1e-12)  # (-0.96, -0.72) off the last one


def test_assignment_minimises_the_sum_of_squared_distances():
    rng = np.random.default_rng(3)
    for n, m in ((5, 5), (4, 6), (6, 6)):
        current, candidates = rng.normal(0, 30, (n, 2)), rng.normal(0, 30, (m, 2))
        chosen = assign_slots(current, candidates)
        cost = ((current - candidates[chosen]) ** 2).sum()
        best = min(((current - candidates[list(p)]) ** 2).sum() for p in itertools.permutations(range(m), n))
        assert len(set(chosen.tolist())) == n
        assert cost == pytest.approx(best, rel=1e-12)
        # the sparse matching of large formations, forced here: a valid assignment, never cheaper than the optimum
        sparse = assign_slots(current, candidates, neighbours=3, dense_limit=0)
        assert len(set(sparse.tolist())) == n
        assert ((current - candidates[sparse]) ** 2).sum() >= best * (1 - 1e-12)


def _side_changes(current: np.ndarray, assigned: np.ndarray) -> int:
    """Followers whose new slot is across the leader's track (the other sign of the lateral offset)."""
    return int(np.sum(np.sign(current[:, 1]) != np.sign(assigned[:, 1])))


def test_a_v_that_loses_a_right_arm_uav_sends_one_follower_across_the_nearest_to_the_leader():
    """The tester's six.toml: F4 (right arm, rank 2) leaves a 5-follower V (30 m, 45 deg), leaving three
    followers on the left for the two left slots of a 4-follower V: one must cross the leader's track. In
    closed form, with s = 30 / sqrt(2) m (a slot's forward and lateral step): F1 crossing to the right arm's
    first slot, (2 s)^2, as F2 drops back one place and F3, F5 move up one, 2 s^2 each, costs 10 s^2 =
    4500 m^2; F5 crossing from the tail to F4's old slot alone costs s^2 + (5 s)^2 = 26 s^2 = 11700 m^2.
    The rule takes the first: the fewest crossings the counts allow, then the shortest moves."""
    s2 = (30.0 / math.sqrt(2.0)) ** 2
    current = np.delete(slot_offsets("v", 6, 30.0, 45.0)[1:], 3, axis=0)  # F1, F2, F3, F5
    candidates = slot_offsets("v", 5, 30.0, 45.0)[1:]  # L1, R1, L2, R2
    chosen = assign_slots(current, candidates)
    np.testing.assert_array_equal(chosen, [1, 3, 0, 2])  # F1 -> R1, F2 -> R2, F3 -> L1, F5 -> L2
    assert ((current - candidates[chosen]) ** 2).sum() == pytest.approx(10 * s2, rel=1e-12)
    tail_crossing = ((current - candidates) ** 2).sum()  # F1, F2, F3 stay; F5 -> R2
    assert tail_crossing == pytest.approx(26 * s2, rel=1e-12)
    assert _side_changes(current, candidates[chosen]) == 1


@pytest.mark.parametrize("shape, angles", [("v", (10.0, 30.0, 45.0, 60.0, 80.0)), ("line", (45.0,))])
def test_after_any_departure_only_as_many_followers_change_sides_as_the_counts_force(shape, angles):
    """docs/flight.md rejects index-order assignment for sending followers across the leader's wake: the rule
    sends across only the excess of one arm over its new slots (|left followers - left slots|), for every
    single departure from V and line formations of 2 to 30 followers."""
    for angle in angles:
        for n in range(2, 31):
            slots = slot_offsets(shape, n + 1, 30.0, angle)[1:]
            candidates = slot_offsets(shape, n, 30.0, angle)[1:]
            for leaver in range(n):
                current = np.delete(slots, leaver, axis=0)
                forced = abs(int(np.sum(current[:, 1] > 0)) - int(np.sum(candidates[:, 1] > 0)))
                assert _side_changes(current, candidates[assign_slots(current, candidates)]) == forced, \
                    (shape, angle, n, leaver)


def test_sparse_assignment_is_exact_when_everyone_moves_up_one_place():
    """A 3,000-UAV column closing up (sparse path): the optimum is everyone behind the gap moving up."""
    current = slot_offsets("column", 3001, 10.0)[1:]
    current = np.delete(current, 100, axis=0)
    candidates = slot_offsets("column", 3000, 10.0)[1:]
    np.testing.assert_array_equal(assign_slots(current, candidates), np.arange(2999))


def test_departures_in_one_run_leave_the_other_runs_bit_identical():
    config = FlightConfig(formation={"shape": "v", "spacing": 30.0}, initial_position_spread=5.0,
                          leader_path={"kind": "turn", "turn_rate_deg_s": 2.0, "turn_start": 10.0})
    seeds = [11, 12, 13]
    batch = start(config, 5, seeds)
    fly_span(batch, 0.0, 15.0)
    batch.depart(1, 3, 15.0)
    _, together = fly_span(batch, 15.0, 40.0)
    for run, seed in enumerate(seeds):
        alone = start(config, 5, [seed])
        fly_span(alone, 0.0, 15.0)
        if run == 1:
            alone.depart(0, 3, 15.0)
        _, single = fly_span(alone, 15.0, 40.0)
        np.testing.assert_array_equal(together.u_cmd[:, run], single.u_cmd[:, 0])
        for name in ("pos_x", "pos_y"):
            np.testing.assert_array_equal(together.extra[name][:, run], single.extra[name][:, 0])
    assert batch.departed.tolist() == [[False] * 5, [False, False, False, True, False], [False] * 5]


def test_followers_ignore_a_departed_leader():
    config = FlightConfig(formation={"shape": "v", "spacing": 30.0}, ground_station=(-3000.0, 0.0))
    _, _, block = fly_departure(config, 3, 0, 10.0, 60.0)
    # the leader flew straight along +X before leaving; dead reckoning keeps the slots on that line
    np.testing.assert_allclose(block.extra["heading"][-1, 0, 1:], 0.0, atol=1e-6)
    assert np.nanmax(np.abs(block.extra["slot_error_cross"][:, 0, 1:])) < 1e-6
    assert block.extra["pos_x"][-1, 0, 0] < block.extra["pos_x"][0, 0, 0]  # the leader turned home


def test_simulation_departure_on_a_permanent_communication_failure():
    flight = FlightConfig(ground_station=(-2000.0, 0.0)).build(4)
    sim = Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1), DisturbanceModel(1),
                     control=flight, duration=40.0, dt=DT, record_dt=0.1,
                     communication=[CommunicationFailure(agent=3, kind="transceiver", start=10.0)])
    ds = sim.run()
    assert float(ds["departure_time"].sel(agent="F3")) == 10.0
    assert flight.modes[0].tolist() == ["formation", "formation", "formation", "homing"]
    x = ds["pos_x"].sel(agent="F3").values
    assert x[-1] < x[100]  # flying back towards the station behind the formation


@pytest.mark.parametrize("data, field", [
    ({"ground_station": [float("nan"), 0.0]}, "flight.ground_station"),
    ({"escape": {"speed": 0.0}}, "flight.escape.speed"),
    ({"escape": {"loiter_radius": -5.0}}, "flight.escape.loiter_radius"),
    ({"slot_reassignment": "shuffle"}, "flight.slot_reassignment"),
])
def test_bad_departure_config_is_refused_naming_the_field(data, field):
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        load_flight_config(data)


def test_bad_depart_call_is_refused():
    flight = start(FlightConfig(), 4, [0])
    with pytest.raises(SimulationError, match="run must be a batch position in 0..0"):
        flight.depart(1, 2, 0.0)
    with pytest.raises(SimulationError, match="agent must be in 0..3"):
        flight.depart(0, 4, 0.0)


def test_a_uav_leaving_a_long_column_keeps_clear_of_it_until_the_column_has_passed_its_circle():
    """F20 of a 12 m column of 30 leaves at 2 s, its ground station 5 m right of the leader's path: its exit track
    ends inside its loiter circle (100 m), which the column's last 130 m have still to fly through. Circling at
    once, it flew across the path into F21 (0.3 m at 17.6 s); it now holds the end of its track alongside the column
    until the column is past its circle. Its distance to every other UAV, recomputed from the recorded positions,
    stays above escape.clearance from its departure to the end, circling included."""
    config = FlightConfig(formation={"shape": "column", "spacing": 12.0}, ground_station=(0.0, -5.0))
    flight, times, block = fly_departure(config, 30, 20, 2.0, 80.0)
    x, y = block.extra["pos_x"][:, 0], block.extra["pos_y"][:, 0]
    gap = np.hypot(x[:, [20]] - x, y[:, [20]] - y)
    gap[:, 20] = np.inf
    assert gap.min() > config.escape.clearance
    release = flight._escape[20, 7]
    tail = np.hypot(x[:, 29], y[:, 29] + 5.0)  # the last UAV's distance from the station
    assert tail[times >= release].min() > config.escape.loiter_radius  # released only once the column is past
    assert flight.modes[0, 20] == "loiter"
    assert np.all(np.abs(np.hypot(x[-500:, 20], y[-500:, 20] + 5.0) - 97.0) < 6.0)  # and on its circle by 80 s
