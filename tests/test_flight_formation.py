"""Formation shapes and the validation of bad flight definitions."""

import math
import warnings

import numpy as np
import pytest

from wingwatch.errors import ScenarioError
from wingwatch.flight import FlightConfig, load_flight_config
from wingwatch.flight import formation
from wingwatch.flight.config import TURN_COURSES, PathWind, TurnSpeedWarning, steady_turn_demand
from wingwatch.flight.formation import slot_offsets


def test_paper_diamond():
    offsets = slot_offsets("paper", 4, spacing=30.0)
    assert offsets.tolist() == [[0, 0], [-30, 30], [-30, -30], [-60, 0]]


def test_v_is_mirror_symmetric_with_spacing_along_arms():
    offsets = slot_offsets("v", 9, spacing=25.0, angle_deg=60.0)
    left, right = offsets[1::2], offsets[2::2]
    assert np.allclose(left * [1, -1], right)
    arm = np.vstack([[0, 0], left])
    assert np.allclose(np.hypot(*np.diff(arm, axis=0).T), 25.0)
    assert np.allclose(np.degrees(np.arctan2(left[:, 1], -left[:, 0])), 60.0)


def test_echelon_line_and_column():
    right = slot_offsets("echelon", 4, spacing=10.0, angle_deg=45.0, side="right")
    assert np.all(right[1:, 1] < 0) and np.allclose(right[1:, 0], right[1:, 1])
    line = slot_offsets("line", 5, spacing=10.0)
    assert line[:, 0].tolist() == [0] * 5 and sorted(line[:, 1].tolist()) == [-20, -10, 0, 10, 20]
    column = slot_offsets("column", 3, spacing=10.0)
    assert column.tolist() == [[0, 0], [-10, 0], [-20, 0]]


def test_large_formation_builds():
    """10,000 UAVs in a V (default sweep 45 deg): follower k flies on the left arm for odd k, the right for even k,
    ceil(k / 2) spacings back along its arm, (-r s cos 45 deg, +/- r s sin 45 deg)."""
    flight = FlightConfig(formation={"shape": "v", "spacing": 10.0}).build(10_000)
    expected = [(0.0, 0.0)] + [(-math.ceil(k / 2) * 10.0 * math.cos(math.pi / 4),
                                (1 if k % 2 else -1) * math.ceil(k / 2) * 10.0 * math.sin(math.pi / 4))
                               for k in range(1, 10_000)]
    np.testing.assert_allclose(flight.offsets, expected, rtol=1e-12, atol=1e-9)


def _error(data):
    with pytest.raises(ScenarioError) as info:
        load_flight_config(data).build(4)
    return str(info.value)


def test_overlapping_slots_are_refused():
    message = _error({"formation": {"shape": "explicit", "offsets": [[-20, 10], [-20, -10], [-21, 9]]}})
    assert "agents 1 and 3" in message and "overlap" in message
    assert "agents 0 and 1" in _error({"formation": {"shape": "explicit", "offsets": [[0, 1], [-20, -10], [-40, 0]]}})
    with pytest.raises(ScenarioError, match="overlap"):
        FlightConfig(formation={"shape": "v", "spacing": 3.0}).build(5)


@pytest.mark.parametrize("data, field", [
    ({"airspeed": 0.0}, "flight.airspeed"),
    ({"min_speed": 0.0}, "flight.min_speed"),
    ({"max_lateral_accel": -1.0}, "flight.max_lateral_accel"),
    ({"max_turn_rate_deg_s": -5.0}, "flight.max_turn_rate_deg_s"),
    ({"max_longitudinal_accel": 0.0}, "flight.max_longitudinal_accel"),
    ({"speed_gain": -0.1}, "flight.speed_gain"),
    ({"png_gain": 0.0}, "flight.png_gain"),
    ({"lookahead": -10.0}, "flight.lookahead"),
    ({"lookahead": math.nan}, "flight.lookahead"),
    ({"formation": {"spacing": 0.0}}, "flight.formation.spacing"),
    ({"formation": {"angle_deg": 180.0}}, "flight.formation.angle_deg"),
    ({"formation": {"shape": "explicit"}}, "offsets"),
    ({"formation": {"shape": "star"}}, "flight.formation.shape"),
    ({"leader_path": {"kind": "turn"}}, "turn_rate"),
    ({"leader_path": {"kind": "straight", "turn_rate_deg_s": 3.0}}, "turn_rate_deg_s not used with kind 'straight'"),
    ({"formation": {"shape": "line", "side": "right"}}, "formation.side is not used with shape 'line'"),
    ({"formation": {"shape": "paper", "angle_deg": 30.0}}, "formation.angle_deg is not used with shape 'paper'"),
    ({"formation": {"shape": "explicit", "spacing": 9.0, "offsets": [[-9, 0]] * 3}}, "formation.spacing"),
    ({"leader_path": {"kind": "waypoints", "waypoints": [[0, 0], [0, 0]]}}, "coincide"),
    ({"airspeed": 30.0}, "min_speed <= airspeed <= max_speed"),
    ({"airspeed": 1e300, "max_speed": 1e301}, "flight.airspeed: Input should be less than 1000"),
    ({"max_speed": 1e301}, "flight.max_speed: Input should be less than 1000"),
    ({"max_lateral_accel": 1e300}, "flight.max_lateral_accel: Input should be less than 1000"),
    ({"escape": {"speed": 2e3}}, "flight.escape.speed"),
    ({"pn_gain": 3.0}, "flight.pn_gain"),  # misspelt key: extra fields are forbidden
])
def test_bad_values_are_refused_naming_the_field(data, field):
    assert field in _error(data)


def test_wrong_number_of_explicit_offsets_and_paper_size():
    assert "3 followers" in _error({"formation": {"shape": "explicit", "offsets": [[-20, 10]]}})
    with pytest.raises(ScenarioError, match="4 UAVs"):
        FlightConfig().build(5)


def test_paper_preset_defaults():
    config = FlightConfig()
    assert config.png_gain == 3.0 and config.formation.shape == "paper"


@pytest.mark.parametrize("n_points", [2, 7, 300])
def test_nearest_neighbours_match_a_k_d_tree(n_points, monkeypatch):
    """Both branches (every pair; the k-d tree above DIRECT_NEIGHBOUR_POINTS, forced here) against scipy's
    cKDTree queried directly, on random points (no ties)."""
    from scipy.spatial import cKDTree

    points = np.random.default_rng(n_points).uniform(-100.0, 100.0, size=(n_points, 2))
    expected_distance, expected_index = cKDTree(points).query(points, k=2)
    for threshold in (formation.DIRECT_NEIGHBOUR_POINTS, 1):
        monkeypatch.setattr(formation, "DIRECT_NEIGHBOUR_POINTS", threshold)
        distance, index = formation.nearest_neighbours(points)
        np.testing.assert_allclose(distance, expected_distance[:, 1], rtol=1e-14)
        np.testing.assert_array_equal(index, expected_index[:, 1])


def test_coincident_slots_are_each_others_nearest():
    distance, index = formation.nearest_neighbours(np.array([[0.0, 0.0], [5.0, 5.0], [5.0, 5.0]]))
    assert distance.tolist()[1:] == [0.0, 0.0] and index.tolist()[1:] == [2, 1]


#: A turn of 20 deg/s at the default 20 m/s: the leader's circle has radius V / omega = 57.3 m.
_TURN_RATE_DEG_S, _AIRSPEED = 20.0, 20.0


def _turning(max_lateral_accel, rate_deg_s=_TURN_RATE_DEG_S, offsets=None, **settings):
    """A turning formation (a column unless ``offsets``); ``max_speed`` 40 m/s unless set, above every slot's
    airspeed in the lateral tests, so that those are not warned of."""
    formation = {"shape": "explicit", "offsets": offsets} if offsets else {"shape": "column", "spacing": 30.0}
    return load_flight_config({"leader_path": {"kind": "turn", "turn_rate_deg_s": rate_deg_s},
                               "formation": formation, "max_lateral_accel": max_lateral_accel,
                               "max_speed": 40.0, **settings})


@pytest.mark.parametrize("rate_deg_s", [_TURN_RATE_DEG_S, -_TURN_RATE_DEG_S])
def test_a_turn_beyond_the_leaders_lateral_limit_is_refused(rate_deg_s):
    """The leader's steady turn needs V omega (closed form): a limit just above is accepted, just below refused
    with V, omega, V omega and the limit in the message."""
    omega = math.radians(abs(rate_deg_s))
    demand = _AIRSPEED * omega
    assert _turning(demand * (1 + 1e-6), rate_deg_s).max_lateral_accel == demand * (1 + 1e-6)
    limit = demand * (1 - 1e-6)
    with pytest.raises(ScenarioError) as info:
        _turning(limit, rate_deg_s)
    assert (f"flight.leader_path.turn_rate_deg_s: {rate_deg_s:g} deg/s at airspeed 20 m/s makes the leader fly the "
            f"turn at V = 20 m/s and omega = {omega:.4g} rad/s, needing a lateral acceleration V omega = "
            f"{demand:.4g} m/s^2, more than max_lateral_accel = {limit:g} m/s^2") in str(info.value)


def test_a_slot_outside_the_turn_needs_more_than_the_leader():
    """A slot 30 m behind and 20 m right of a leader turning left lies on a circle of radius
    r = hypot(30, V / omega + 20) about the turn's centre; holding it needs omega^2 r (> V omega). A limit just
    above is accepted, one just below refused naming the slot. A limit between V omega and that demand refuses it
    too, while the same slot in a right turn is inside (radius hypot(30, V / omega - 20), needing less than the
    leader) and is accepted."""
    omega = math.radians(_TURN_RATE_DEG_S)
    offsets = [[-30.0, -20.0]]
    demand = omega ** 2 * math.hypot(30.0, _AIRSPEED / omega + 20.0)
    inside = omega ** 2 * math.hypot(30.0, _AIRSPEED / omega - 20.0)
    assert inside < _AIRSPEED * omega < demand
    assert _turning(demand * (1 + 1e-6), offsets=offsets).build(2).offsets.tolist() == [[0, 0], *offsets]
    config = _turning(demand * (1 - 1e-6), offsets=offsets)  # the leader alone is within the limit
    with pytest.raises(ScenarioError) as info:
        config.build(2)
    speed = demand / omega
    assert (f"makes agent 1 in its slot (-30, -20) m fly the turn at V = {speed:.4g} m/s and omega = {omega:.4g} "
            f"rad/s, needing a lateral acceleration V omega = {demand:.4g} m/s^2, more than max_lateral_accel = "
            f"{demand * (1 - 1e-6):g} m/s^2") in str(info.value)
    between = (_AIRSPEED * omega + demand) / 2
    with pytest.raises(ScenarioError, match="agent 1"):
        _turning(between, offsets=offsets).build(2)
    assert _turning(between, -_TURN_RATE_DEG_S, offsets).build(2).n_agents == 2


def _speed_messages(config, n_agents=2):
    """The TurnSpeedWarning messages of building ``config`` (every other warning an error)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("error")
        warnings.simplefilter("always", TurnSpeedWarning)
        config.build(n_agents).check_wind(None, 100.0)
    return [str(w.message) for w in caught]


@pytest.mark.parametrize("side", ["outside", "inside"])
def test_a_slot_s_airspeed_in_the_turn_is_checked_against_the_speed_limits(side):
    """A slot d = 30 m right (outside) of a leader turning left lies on a circle of radius V / omega + d, so it
    moves at omega (V / omega + d) = V + omega d (closed form); one d left (inside) at V - omega d. A limit just
    beyond is accepted without a warning, one just short warned of, naming the slot, the speed needed and the
    limit, and the circle |V_i - limit| / omega m inside (outside) the slot's on which its follower flies."""
    omega = math.radians(_TURN_RATE_DEG_S)
    if side == "outside":
        offsets, needed, name, key = [[0.0, -30.0]], _AIRSPEED + omega * 30.0, "max_speed", "max_speed"
        within, short, more, circle, fix = needed * (1 + 1e-6), needed * (1 - 1e-3), "more", "inside", (
            "lower the airspeed or the turn rate", "raise")
    else:
        offsets, needed, name, key = [[0.0, 30.0]], _AIRSPEED - omega * 30.0, "min_speed", "min_speed"
        within, short, more, circle, fix = needed * (1 - 1e-6), needed * (1 + 1e-3), "less", "outside", (
            "raise the airspeed or lower the turn rate", "lower")
    assert _speed_messages(_turning(20.0, offsets=offsets, **{key: within})) == []
    messages = _speed_messages(_turning(20.0, offsets=offsets, **{key: short}))
    assert messages == [
        f"flight.{name}: 20 deg/s at airspeed 20 m/s makes agent 1 in its slot ({offsets[0][0]:g}, "
        f"{offsets[0][1]:g}) m need an airspeed of {needed:.4g} m/s, {more} than {name} = {short:g} m/s: it flies at "
        f"{name}, on a circle {abs(needed - short) / omega:.2g} m {circle} the slot's, a steady distance off it; "
        f"{fix[0]}, move the slot toward the turn's {circle}, or {fix[1]} {name}"]


def test_every_slot_beyond_a_speed_limit_is_counted_and_the_worst_named():
    """Two slots outside the turn beyond max_speed: the one further out (faster, V + omega d) is named and both
    counted; a straight path is never warned of."""
    omega = math.radians(_TURN_RATE_DEG_S)
    offsets = [[0.0, -30.0], [0.0, -40.0], [0.0, 10.0]]
    (message,) = _speed_messages(_turning(20.0, offsets=offsets, max_speed=25.0), 4)
    assert (f"makes agent 2 in its slot (0, -40) m need an airspeed of {_AIRSPEED + omega * 40.0:.4g} m/s, more "
            "than max_speed = 25 m/s (2 slots in all)") in message
    straight = load_flight_config({"formation": {"shape": "explicit", "offsets": offsets}, "max_speed": 25.0})
    assert _speed_messages(straight, 4) == []


def test_the_leader_s_turn_in_a_steady_wind_matches_the_closed_form():
    """On a ground circle at omega R = V in a steady wind W the air velocity V t_hat - W runs from V - W to V + W
    (flying down and into the wind), and the lateral acceleration V_a psi' = omega (v_g . e_psi) peaks at
    omega V, as in still air. Exact: those courses are among the TURN_COURSES evaluated."""
    omega = math.radians(_TURN_RATE_DEG_S)
    for wind in (0.0, 3.0, 12.5):
        demand = steady_turn_demand(_AIRSPEED, omega, np.zeros((1, 2)), wind)
        np.testing.assert_allclose([demand.slowest[0], demand.fastest[0], demand.lateral[0]],
                                   [_AIRSPEED - wind, _AIRSPEED + wind, _AIRSPEED * omega], rtol=1e-13)


def _slots_by_finite_differences(speed, turn_rate, offsets, wind, steps=200_000):
    """Airspeed range and peak lateral acceleration of slots in a ground-fixed turn in a wind toward +x, from the
    slot positions alone: the leader on its ground circle, its heading that of its air velocity (crabbing), each
    slot fixed in the heading frame; velocities and accelerations by central differences of the positions."""
    t = np.linspace(0.0, 2.0 * np.pi / abs(turn_rate), steps + 1)
    course = turn_rate * t
    radius = speed / turn_rate
    leader = np.stack([radius * np.sin(course), radius * (1.0 - np.cos(course))], axis=1)
    heading = np.arctan2(speed * np.sin(course), speed * np.cos(course) - wind)
    out = []
    for forward, left in offsets:
        slot = leader + np.stack([forward * np.cos(heading) - left * np.sin(heading),
                                  forward * np.sin(heading) + left * np.cos(heading)], axis=1)
        velocity = np.gradient(slot, t, axis=0)[2:-2]
        accel = np.gradient(np.gradient(slot, t, axis=0), t, axis=0)[2:-2]
        air = velocity - np.array([wind, 0.0])
        airspeed = np.hypot(air[:, 0], air[:, 1])
        out.append((airspeed.min(), airspeed.max(),
                    np.max(np.abs(air[:, 0] * accel[:, 1] - air[:, 1] * accel[:, 0]) / airspeed)))
    return np.array(out).T


def test_slots_in_a_steady_wind_match_their_flown_geometry():
    """The slots ride on the leader's heading, which swings as it crabs round a ground-fixed turn: their demand in
    wind (analytic derivatives at TURN_COURSES courses) against central differences of the slot positions. An outer
    slot needs more lateral acceleration than in still air (omega^2 r), and its airspeed is not omega r + W."""
    omega = math.radians(_TURN_RATE_DEG_S)
    offsets = np.array([[0.0, 0.0], [0.0, -20.0], [-30.0, -20.0], [0.0, 20.0], [15.0, 5.0]])
    for wind in (3.0, 6.0):
        demand = steady_turn_demand(_AIRSPEED, omega, offsets, wind)
        expected = _slots_by_finite_differences(_AIRSPEED, omega, offsets, wind)
        np.testing.assert_allclose(np.array(demand), expected, rtol=1e-5)
    still = steady_turn_demand(_AIRSPEED, omega, offsets[1:2]).lateral[0]
    assert demand.lateral[1] > 1.2 * still
    assert demand.fastest[1] < omega * (_AIRSPEED / omega + 20.0) + 6.0 - 1.0
    assert TURN_COURSES % 2 == 0  # the course straight into the wind is evaluated


def test_a_turn_in_wind_is_checked_at_its_worst_and_an_air_frame_turn_as_in_still_air():
    """A slot 20 m outside a 20 deg/s turn: 9.42 m/s^2 in still air, 11.95 in a steady 6 m/s wind (the geometry
    above). A 10 m/s^2 limit passes in still air and is refused in the wind, with the demand and the wind named;
    an air-frame turn drifts with the wind and is checked as in still air."""
    omega = math.radians(_TURN_RATE_DEG_S)
    offsets = np.array([[0.0, 0.0], [0.0, -20.0]])
    demand = steady_turn_demand(_AIRSPEED, omega, offsets, 6.0).lateral[1]
    config = _turning(10.0, offsets=offsets[1:].tolist())
    config.check_slots(offsets)
    with pytest.raises(ScenarioError) as info:
        config.check_slots(offsets, PathWind((6.0,)))
    assert str(info.value) == (
        f"flight.leader_path.turn_rate_deg_s: 20 deg/s at airspeed 20 m/s makes agent 1 in its slot (0, -20) m need "
        f"a lateral acceleration of up to {demand:.4g} m/s^2 round the turn at omega = {omega:.4g} rad/s in a steady "
        "wind of up to 6 m/s, more than max_lateral_accel = 10 m/s^2, so it cannot hold its place in the turn; lower "
        "the turn rate or the airspeed, bring the slot closer to the inside of the turn, or raise the limit")
    air = _turning(10.0, offsets=offsets[1:].tolist(), leader_path={"kind": "turn", "turn_rate_deg_s": 20.0,
                                                                    "frame": "air"})
    air.check_slots(offsets, PathWind((6.0,)))
    with pytest.raises(ScenarioError, match=r"^flight.leader_path.frame: a ground-fixed turn in a steady wind of up "
                                            r"to 20 m/s, at least the airspeed 20 m/s, cannot be flown"):
        _turning(20.0).check_slots(np.zeros((1, 2)), PathWind((20.0,)))


@pytest.mark.parametrize("shape", ["v", "echelon", "line", "column"])
def test_a_smaller_formation_s_slots_are_the_first_of_the_larger(shape):
    """A departure re-forms the shape with one UAV fewer (slot_reassignment = "compact"): those slots must be slots
    the turn checks saw when the formation was built, so that no reassignment makes a slot unflyable."""
    larger = slot_offsets(shape, 12, 25.0, 60.0)
    for n_agents in range(1, 12):
        np.testing.assert_array_equal(slot_offsets(shape, n_agents, 25.0, 60.0), larger[:n_agents])


def _leg_closed_form(speed, wind, angle):
    """Least and largest airspeed |V t_hat - w| (m/s) of a ground leg at ``angle`` (rad) to a wind w of any speed
    from -W to W along its direction: sqrt(V^2 -+ 2 V W |cos| + W^2), the least V |sin| once W >= V |cos|."""
    along = speed * abs(math.cos(angle))
    slowest = speed * abs(math.sin(angle)) if wind >= along else math.sqrt(speed ** 2 - 2 * along * wind + wind ** 2)
    return slowest, math.sqrt(speed ** 2 + 2 * along * wind + wind ** 2)


@pytest.mark.parametrize("angle_deg, wind", [(0.0, 9.0), (60.0, 5.0), (90.0, 9.0), (135.0, 17.0), (80.0, 12.0)])
def test_a_straight_leg_in_a_steady_wind_needs_the_closed_form_airspeeds(angle_deg, wind):
    """On a ground-fixed leg every slot moves with the leader's ground velocity V t_hat (its heading, crabbed, does
    not turn), so each UAV needs the airspeed |V t_hat - w|, whatever its slot and whether the wind is shared (the
    path's check of a leg in either): the closed form over w from -W to W (the bound is on the steady wind's
    size), no lateral acceleration."""
    offsets = np.array([[0.0, 0.0], [-30.0, 30.0], [-30.0, -30.0], [-60.0, 0.0]])
    demand = steady_turn_demand(_AIRSPEED, 0.0, offsets, wind, np.radians([angle_deg]), own_wind=True)
    expected = np.repeat([_leg_closed_form(_AIRSPEED, wind, math.radians(angle_deg))], 4, axis=0).T
    np.testing.assert_allclose([demand.slowest, demand.fastest], expected, rtol=1e-12)
    np.testing.assert_array_equal(demand.lateral, 0.0)
    config = FlightConfig(leader_path={"kind": "straight", "heading_deg": angle_deg}, min_speed=1.0, max_speed=40.0)
    for own in (False, True):
        cases = config._demands(offsets, PathWind((wind,), 0.0, own))
        np.testing.assert_allclose([cases[0].demand.slowest, cases[0].demand.fastest], expected, rtol=1e-12)


def test_straight_legs_in_wind_are_checked_against_the_speed_limits_and_not_in_still_air():
    """A straight path (heading 0) at 20 m/s in a wind of up to 9 m/s along it: every UAV needs 29 m/s against the
    wind and 11 m/s with it (V +- W), both beyond the default limits 14 .. 28 m/s: two warnings naming the leader
    and the four slots; across the path (90 deg) sqrt(20^2 + 9^2) = 21.93 m/s at most and 20 at least, within
    them. Still air asks the nominal airspeed only: nothing."""
    config = FlightConfig(leader_path={"kind": "straight"})
    offsets = config.formation.offsets_for(4)
    assert config.beyond_speed_limits(offsets) == []
    fast, slow = config.beyond_speed_limits(offsets, PathWind((9.0,), 0.0))
    assert fast == ("flight.max_speed: airspeed 20 m/s makes the leader need an airspeed of 29 m/s on the straight "
                    "path in a steady wind of up to 9 m/s either way along 0 deg, more than max_speed = 28 m/s "
                    "(4 slots in all): it flies at max_speed, falling behind its path at up to 1 m/s while it flies "
                    "the leg; lower the airspeed, fly the path in the air mass (leader_path.frame = 'air'), or raise "
                    "max_speed")
    assert slow.startswith("flight.min_speed: airspeed 20 m/s makes the leader need an airspeed of 11 m/s on the "
                           "straight path") and "running ahead of its path at up to 3 m/s" in slow
    assert config.beyond_speed_limits(offsets, PathWind((9.0,), 90.0)) == []
    tight = FlightConfig(leader_path={"kind": "straight"}, max_speed=21.9)
    (message,) = tight.beyond_speed_limits(offsets, PathWind((9.0,), 90.0))
    assert f"need an airspeed of {math.hypot(20.0, 9.0):.4g} m/s" in message
    air = FlightConfig(leader_path={"kind": "straight", "frame": "air"})
    assert air.beyond_speed_limits(offsets, PathWind((9.0,), 0.0)) == []


def test_the_path_s_parts_are_its_turn_and_legs_with_the_times_they_are_flown():
    """A turn after 30 s is a leg (heading 30 deg, 0 .. 30 s) and the turn (30 s on); waypoints (0, 0), (400, 0),
    (400, 300) at 20 m/s are legs at 0 and 90 deg entered at 0 and 20 s, the last flown on (an open polyline
    goes on along it); closed, the legs repeat, and the closing leg back to (0, 0) runs at atan2(-300, -400)."""
    turn = FlightConfig(leader_path={"kind": "turn", "turn_rate_deg_s": 3.0, "turn_start": 30.0, "heading_deg": 30.0})
    assert [(part.turn_rate, part.course, part.start, part.end) for part in turn.path_parts()] == [
        (0.0, math.radians(30.0), 0.0, 30.0), (math.radians(3.0), None, 30.0, math.inf)]
    points = [[0.0, 0.0], [400.0, 0.0], [400.0, 300.0]]
    legs = FlightConfig(leader_path={"kind": "waypoints", "waypoints": points}).path_parts()
    assert [(part.name, part.course, part.start, part.end) for part in legs] == [
        ("on the leg from waypoint 0 to 1", 0.0, 0.0, 20.0), ("on the leg from waypoint 1 to 2", math.pi / 2, 20.0,
                                                               math.inf)]
    loop = FlightConfig(leader_path={"kind": "waypoints", "waypoints": points, "loop": True}).path_parts()
    assert [part.start for part in loop] == [0.0, 20.0, 35.0] and {part.end for part in loop} == {math.inf}
    assert loop[2].name == "on the leg from waypoint 2 to 0" and loop[2].course == math.atan2(-300.0, -400.0)


def _own_winds_by_finite_differences(speed, turn_rate, offsets, leader_winds, follower_winds, steps=20_000):
    """Airspeed range and peak lateral acceleration of slots whose followers fly in winds of their own: the leader
    crabbing in each of ``leader_winds`` (toward +x), each follower's air velocity its slot's ground velocity (central
    differences of its positions) less each of ``follower_winds``; the extremes over all."""
    t = np.linspace(0.0, 2.0 * np.pi / abs(turn_rate), steps + 1)
    course = turn_rate * t
    leader = np.stack([speed / turn_rate * np.sin(course), speed / turn_rate * (1.0 - np.cos(course))], axis=1)
    out = np.full((3, len(offsets)), [[np.inf], [-np.inf], [-np.inf]])
    for leader_wind in leader_winds:
        heading = np.arctan2(speed * np.sin(course), speed * np.cos(course) - leader_wind)
        for j, (forward, left) in enumerate(offsets):
            slot = leader + np.stack([forward * np.cos(heading) - left * np.sin(heading),
                                      forward * np.sin(heading) + left * np.cos(heading)], axis=1)
            velocity = np.gradient(slot, t, axis=0)[2:-2]
            accel = np.gradient(np.gradient(slot, t, axis=0), t, axis=0)[2:-2]
            for wind in follower_winds:
                air = velocity - np.array([wind, 0.0])
                airspeed = np.hypot(air[:, 0], air[:, 1])
                lateral = np.abs(air[:, 0] * accel[:, 1] - air[:, 1] * accel[:, 0]) / airspeed
                out[:, j] = [min(out[0, j], airspeed.min()), max(out[1, j], airspeed.max()),
                             max(out[2, j], lateral.max())]
    return out


def test_per_uav_winds_of_the_same_bound_are_checked_at_each_uav_s_worst():
    """Each UAV in a steady wind of its own, of up to 6 m/s either way (WindModel(shared=False)): a slot rides on
    the leader's heading, crabbed in the leader's wind, and its follower flies in another. The bound is then
    wider than the shared wind's (a slot 20 m outside a 20 deg/s turn: up to 36.0 m/s, not 31.4): against
    central differences of the slot positions over the leader's winds 0, 3, 6 m/s and 25 follower winds -6 .. 6,
    the bound is at least as wide and as wide to 1e-4 (the extremes lie at the ends of both ranges)."""
    omega = math.radians(_TURN_RATE_DEG_S)
    offsets = np.array([[0.0, 0.0], [0.0, -20.0], [-30.0, -20.0], [0.0, 20.0]])
    own = np.array(steady_turn_demand(_AIRSPEED, omega, offsets, 6.0, own_wind=True))
    brute = _own_winds_by_finite_differences(_AIRSPEED, omega, offsets, [0.0, 3.0, 6.0], np.linspace(-6.0, 6.0, 25))
    assert np.all(own[0] <= brute[0] * (1 + 1e-5)) and np.all(own[1:] >= brute[1:] * (1 - 1e-5))
    np.testing.assert_allclose(own, brute, rtol=1e-4)
    shared = steady_turn_demand(_AIRSPEED, omega, offsets, 6.0)
    assert own[1, 1] > shared.fastest[1] + 4.0
