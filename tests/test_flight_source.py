"""FormationFlight driven block by block: convergence, wind, saturation, faults, coupling, bad input."""

import math
import warnings

import numpy as np
import pytest

from _flight_helpers import fly, slot_error
from wingwatch.actuators import ActuatorBank, ActuatorFailure
from wingwatch.errors import ScenarioError, SimulationError
from wingwatch.flight import FlightConfig
from wingwatch.flight.kinematics import SERIES_ANGLE

#: Slot-error tolerance (m) that every follower must be within after the transient.
TOLERANCE = 0.01


@pytest.mark.parametrize("formation, n_agents, path", [
    ({"shape": "paper"}, 4, {}),
    ({"shape": "v", "spacing": 25.0}, 7, {"kind": "turn", "turn_rate_deg_s": 2.0}),
    ({"shape": "echelon", "side": "right"}, 5, {"kind": "turn", "turn_rate_deg_s": -1.5, "turn_start": 10.0}),
    ({"shape": "line", "spacing": 40.0}, 4, {"heading_deg": 135.0}),
])
def test_slot_errors_converge_from_offset_start(formation, n_agents, path):
    """No faults, no wind: every |e_F| falls below 0.01 m within 60 s from a 47 m, 20 degree offset start."""
    config = FlightConfig(formation=formation, leader_path=path, initial_offset=(-40.0, 25.0),
                          initial_heading_error_deg=20.0)
    _, _, _, extra, times = fly(config, n_agents, duration=90.0)
    error = slot_error(extra)[:, 0]
    assert np.all(error[0, 1:] == pytest.approx(math.hypot(40.0, 25.0)))
    assert np.all(error[times >= 60.0] < TOLERANCE)


def test_small_offset_follows_linearised_guidance_dynamics():
    """Linearising PPN toward a virtual target L ahead: e'' + (N V / L) e' + (N V^2 / L^2) e = 0.

    omega_n = sqrt(N) V / L, zeta = sqrt(N) / 2 (docs/flight.md); the simulated
    cross-track error from a 0.5 m lateral start follows the closed-form
    solution to 0.5 % of the initial offset.
    """
    config = FlightConfig(initial_offset=(0.0, 0.5))
    _, _, _, extra, t = fly(config, 4, duration=30.0)
    n, v, lookahead = config.png_gain, config.airspeed, config.lookahead
    wn, zeta = math.sqrt(n) * v / lookahead, math.sqrt(n) / 2.0
    wd = wn * math.sqrt(1.0 - zeta ** 2)
    expected = np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    for follower in (1, 2, 3):
        cross = extra["slot_error_cross"][:, 0, follower]
        assert np.max(np.abs(cross / cross[0] - expected)) < 5e-3


def test_block_boundaries_do_not_change_the_flight():
    config = FlightConfig(initial_offset=(-30.0, 10.0), leader_path={"kind": "turn", "turn_rate_deg_s": 3.0})
    one = fly(config, 4, duration=20.0, blocks=1)
    many = fly(config, 4, duration=20.0, blocks=7)
    for a, b in zip(one[1:3], many[1:3]):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(one[3]["pos_x"], many[3]["pos_x"])


def test_small_turn_fast_path_equals_the_general_kinematics():
    """Turn-rate limits of 60 and 400 deg/s select the series-only and the general turn factors (0.0105 and
    0.07 rad per step against SERIES_ANGLE = 0.05). With |u| <= 5 m/s^2 neither limit binds (omega <= 5/14
    rad/s), so the two flights, three batched runs each, are bit-identical."""
    def flown(max_turn_rate):
        config = FlightConfig(initial_offset=(-60.0, 40.0), initial_heading_error_deg=45.0, max_lateral_accel=5.0,
                              max_turn_rate_deg_s=max_turn_rate, initial_position_spread=5.0,
                              leader_path={"kind": "turn", "turn_rate_deg_s": 6.0})
        return fly(config, 4, duration=30.0, n_runs=3, wind=(2.0, -1.0))
    fast, general = flown(60.0), flown(400.0)
    assert math.radians(60.0) * 0.01 < SERIES_ANGLE < math.radians(400.0) * 0.01
    np.testing.assert_array_equal(fast[1], general[1])
    for name in ("pos_x", "pos_y", "heading", "speed", "turn_rate"):
        np.testing.assert_array_equal(fast[3][name], general[3][name])
    assert np.abs(fast[1]).max() == pytest.approx(5.0)  # the flights do turn hard


def test_constant_shared_wind_shifts_an_air_frame_flight_by_w_t():
    """Path planned in the air mass, same wind everywhere: every track is the no-wind track plus w t."""
    config = FlightConfig(initial_offset=(-30.0, 20.0),
                          leader_path={"kind": "turn", "turn_rate_deg_s": 3.0, "frame": "air"})
    wind = np.array([3.0, -4.0])
    _, u0, _, calm, t = fly(config, 4, duration=60.0)
    _, u1, _, windy, _ = fly(config, 4, duration=60.0, wind=wind)
    np.testing.assert_allclose(windy["pos_x"], calm["pos_x"] + wind[0] * t[:, None, None], atol=1e-6)
    np.testing.assert_allclose(windy["pos_y"], calm["pos_y"] + wind[1] * t[:, None, None], atol=1e-6)
    np.testing.assert_allclose(u1, u0, atol=1e-9)


def test_crosswind_on_a_ground_path_crabs_the_formation():
    """Ground-fixed straight path east at V0, crosswind w north: the leader holds the track.

    Steady state by hand: ground velocity (V0, 0) = air velocity + (0, w), so the
    airspeed is sqrt(V0^2 + w^2) and the heading -atan(w / V0); the slots,
    fixed in the leader's frame, rotate by that crab angle, so follower i's
    ground position moves by (R(psi) - I) o_i from its no-wind position.
    """
    config = FlightConfig()
    v0, w = config.airspeed, 5.0
    _, _, _, calm, _ = fly(config, 4, duration=80.0)
    _, _, _, windy, _ = fly(config, 4, duration=80.0, wind=(0.0, w))
    psi = -math.atan(w / v0)
    assert windy["heading"][-1, 0, 0] == pytest.approx(psi, abs=1e-6)
    assert windy["speed"][-1, 0, 0] == pytest.approx(math.hypot(v0, w), abs=1e-5)
    assert windy["pos_y"][-1, 0, 0] == pytest.approx(0.0, abs=1e-5)  # on the planned track
    offsets = config.build(4).offsets
    rotation = np.array([[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]])
    expected_shift = offsets @ (rotation - np.eye(2)).T
    shift = np.column_stack([windy["pos_x"][-1, 0] - calm["pos_x"][-1, 0],
                             windy["pos_y"][-1, 0] - calm["pos_y"][-1, 0]])
    np.testing.assert_allclose(shift, expected_shift, atol=1e-4)


def test_a_gusty_wind_along_a_ground_track_needs_no_lateral_command_and_across_it_does():
    """The paper scenarios' wind blows along the leader's straight path (comparison.md, Fig. 18 row): one
    gusting field for the formation changes only the ground speed there, which the speed control takes up, so
    no UAV turns; the same gusts across the track make the leader crab against each one."""
    def gusts(direction):
        def wind(times):
            speed = 3.0 + 5.0 * np.sin(2 * np.pi * times) + 4.0 * np.sign(np.sin(0.7 * times))
            return np.broadcast_to((speed[:, None] * direction)[:, None, None, :], (times.size, 1, 4, 2)).copy()
        return wind

    config = FlightConfig(initial_offset=(-20.0, 10.0))
    _, along, _, _, t = fly(config, 4, duration=60.0, wind=gusts(np.array([1.0, 0.0])))
    _, across, _, _, _ = fly(config, 4, duration=60.0, wind=gusts(np.array([0.0, 1.0])))
    assert np.abs(along[:, 0, 0]).max() < 1e-9  # the leader, on its path from the start
    assert np.abs(along[t >= 30.0, 0]).max() < 1e-5  # every UAV once the followers have joined their slots
    assert np.abs(across[t >= 30.0, 0, 0]).max() > 1.0


def test_paper_winds_straight_leg_commands_are_the_joins_tail_as_docs_flight_md_says():
    """docs/flight.md, section 6: paper_wind (seed 2021, wind along the track) after the join: the largest |u_cmd|
    from 15 s, 0.00105 m/s^2 at 16.9 s, above 0.001 m/s^2 from 16.49 to 17.37 s alone (records every step), below
    0.0001 from 25 s;
    the join peaks at 1.85 m/s^2 (24/13) at t = 0. The straight leg runs on to the turn at 200 s; 40 s of it here."""
    from wingwatch.scenario import load_scenario

    scenario = load_scenario("paper_wind")
    simulation = {**scenario.simulation.model_dump(exclude_unset=True), "duration": 40.0}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the health monitor's faults below its threshold: not what is tested
        ds = scenario.with_overrides(simulation=simulation).build().run(variables=("u_cmd",))
    size = np.abs(ds.u_cmd.isel(input=0).transpose("time", "agent").values).max(axis=1)
    t = ds.time.values
    assert size[0] == pytest.approx(24.0 / 13.0, rel=1e-9) and size.max() == size[0]
    after_join = t >= 15.0
    assert size[after_join].max() == pytest.approx(0.00105, abs=5e-6)
    assert t[after_join][np.argmax(size[after_join])] == pytest.approx(16.9)
    above = t[after_join & (size > 0.001)]
    assert (above.min(), above.max()) == pytest.approx((16.49, 17.37))
    assert size[t >= 25.0].max() < 1e-4


def test_differential_wind_is_compensated():
    """Each UAV meets its own constant wind: followers still settle on their slots (no drift)."""
    winds = np.array([[0.0, 2.0], [4.0, -3.0], [-2.0, 0.0], [1.0, 5.0]])
    _, _, _, extra, times = fly(FlightConfig(initial_offset=(-20.0, 10.0)), 4, duration=120.0, wind=winds)
    assert np.all(slot_error(extra)[times >= 90.0, 0] < TOLERANCE)


def test_saturation_limits_are_never_exceeded():
    config = FlightConfig(initial_offset=(-300.0, 200.0), initial_heading_error_deg=150.0,
                          max_lateral_accel=6.0, max_turn_rate_deg_s=15.0, max_longitudinal_accel=1.5,
                          leader_path={"kind": "turn", "turn_rate_deg_s": 8.0})
    rng = np.random.default_rng(7)

    def gusts(t):
        return rng.uniform(-8.0, 8.0, size=(t.size, 1, 4, 2))

    failures = {2: [ActuatorFailure("hard_over", onset=30.0, value=40.0)]}
    _, u_cmd, u_app, extra, _ = fly(config, 4, duration=120.0, dt=0.01, wind=gusts, failures=failures)
    rate_limit, eps = math.radians(15.0), 1e-12
    assert np.abs(u_cmd).max() <= 6.0 + eps
    assert np.all(np.abs(u_cmd) <= extra["speed"] * rate_limit + eps)
    assert np.abs(extra["turn_rate"]).max() <= rate_limit + eps  # even under the 40 m/s^2 hard-over
    assert np.abs(u_app).max() == pytest.approx(40.0)  # the actuator output is not clipped ...
    assert np.all(np.abs(extra["lateral_accel"]) <= extra["speed"] * rate_limit + eps)  # ... the airframe is
    assert extra["speed"].min() >= config.min_speed - eps and extra["speed"].max() <= config.max_speed + eps
    assert np.abs(np.diff(extra["speed"], axis=0)).max() <= 1.5 * 0.01 + eps
    assert np.abs(u_cmd[:, 0, 1:]).max() == pytest.approx(6.0)  # the test does reach the limit


def test_actuator_fault_on_one_follower_changes_only_that_follower():
    config = FlightConfig(initial_offset=(-20.0, 10.0), leader_path={"kind": "turn", "turn_rate_deg_s": 2.0})
    _, u0, a0, healthy, t = fly(config, 4, duration=100.0)
    failures = {2: [ActuatorFailure("loss_of_effectiveness", onset=20.0, effectiveness=0.3)]}
    _, u1, a1, faulty, _ = fly(config, 4, duration=100.0, failures=failures)
    others = [0, 1, 3]
    for name in ("pos_x", "pos_y", "heading"):
        np.testing.assert_array_equal(faulty[name][:, 0, others], healthy[name][:, 0, others])
    np.testing.assert_array_equal(u1[:, 0, others], u0[:, 0, others])
    after = t >= 20.0
    np.testing.assert_array_equal(u1[~after], u0[~after])
    np.testing.assert_allclose(a1[after, 0, 2], 0.3 * u1[after, 0, 2])  # eq. 17 with LOE
    track_change = np.hypot(faulty["pos_x"] - healthy["pos_x"], faulty["pos_y"] - healthy["pos_y"])[:, 0, 2]
    assert track_change.max() > 1.0
    effort = lambda u: np.sqrt(np.mean(u[after, 0, 2] ** 2))
    assert effort(u1) > 1.05 * effort(u0)  # more command needed for the same turn


def test_leader_fault_reaches_followers_only_through_the_leader():
    """Leader at 40 % effectiveness: it falls off its turning path, the followers still hold their slots on it."""
    config = FlightConfig(leader_path={"kind": "turn", "turn_rate_deg_s": 3.0, "turn_start": 30.0})
    _, _, _, healthy, t = fly(config, 4, duration=120.0)
    failures = {0: [ActuatorFailure("loss_of_effectiveness", onset=10.0, effectiveness=0.4)]}
    _, _, _, faulty, _ = fly(config, 4, duration=120.0, failures=failures)
    error = slot_error(faulty)[:, 0]
    assert error[-1, 0] > 1.0 > slot_error(healthy)[-1, 0, 0]  # the leader's path error
    moved = np.hypot(faulty["pos_x"] - healthy["pos_x"], faulty["pos_y"] - healthy["pos_y"])[-1, 0]
    assert np.all(moved[1:] > 1.0)  # the followers' tracks move with the leader ...
    assert np.all(error[t >= 100.0, 1:] < TOLERANCE)  # ... and stay on their slots


def test_dead_reckoning_when_the_leader_link_is_cut():
    """Without the leader's broadcast a follower predicts it: exact on a straight leg, drifting in a turn."""
    config = FlightConfig(leader_path={"kind": "turn", "turn_rate_deg_s": 4.0, "turn_start": 20.0})
    flight = config.build(4)
    flight.reset(1, 4, 1, ActuatorBank({}, 1, 4, 1), [np.random.default_rng(0)])
    flight.advance(np.arange(1000) * 0.01, 0.01, None)
    flight.leader_link[0, 1] = False
    block = flight.advance(10.0 + np.arange(1000) * 0.01, 0.01, None)
    error = np.hypot(block.extra["slot_error_x"], block.extra["slot_error_y"])[:, 0]
    assert error[:, 1].max() < 1e-9  # straight: the prediction is exact
    block = flight.advance(20.0 + np.arange(2000) * 0.01, 0.01, None)
    true_slot_gap = _true_slot_distance(flight, block, follower=1)
    assert true_slot_gap > 5.0  # F1 kept flying the predicted straight line
    assert np.hypot(block.extra["slot_error_x"], block.extra["slot_error_y"])[-1, 0, 2] < 0.5


@pytest.mark.filterwarnings("ignore::wingwatch.flight.source.CollisionGeometryWarning")  # r_min 2 m < 2 x 1.5 m
@pytest.mark.parametrize("per_uav_wind", [False, True])
@pytest.mark.parametrize("collision", [False, True])
def test_in_formation_pass_equals_the_general_reference_pass(per_uav_wind, collision):
    """A block in which every UAV flies in formation and hears its leader takes the kernel's branch-free
    reference pass; one cut link sends the whole batch through the general pass. Runs 0 and 1, untouched,
    must fly bit-identically either way (runs of a batch are independent), in shared and per-UAV wind, with
    and without collision handling (UAVs starting up to 6 m off their slots 10 m apart, r_desire = 8 m: the
    avoidance shifts act)."""
    config = FlightConfig(formation={"shape": "v", "spacing": 10.0}, initial_offset=(-20.0, 10.0),
                          initial_position_spread=6.0, leader_path={"kind": "turn", "turn_rate_deg_s": 3.0},
                          collision={"enabled": collision, "r_min": 2.0, "r_desire": 8.0, "r_max": 12.0})
    rng = np.random.default_rng(5)
    wind = rng.normal(size=(3, 5 if per_uav_wind else 1, 2)) * 2.0

    def flown(cut):
        flight = config.build(5)
        flight.reset(3, 5, 1, ActuatorBank({}, 3, 5, 1), [np.random.default_rng(r) for r in range(3)])
        if cut:
            flight.leader_link[2, 3] = False
        blocks = []
        for b in range(4):
            times = b * 5.0 + np.arange(500) * 0.01
            w = np.broadcast_to(wind * (1.0 + np.sin(times))[:, None, None, None], (500, 3, 5, 2))
            blocks.append(flight.advance(times, 0.01, w))
        return blocks

    regular, general = flown(False), flown(True)
    for a, b in zip(regular, general):
        np.testing.assert_array_equal(a.u_cmd[:, :2], b.u_cmd[:, :2])
        for name in ("pos_x", "pos_y", "speed", "slot_error_x", "slot_error_y"):
            np.testing.assert_array_equal(a.extra[name][:, :2], b.extra[name][:, :2])
    assert not np.array_equal(regular[-1].u_cmd[:, 2], general[-1].u_cmd[:, 2])  # the cut link did act
    if collision:
        assert regular[0].extra["reward"][:, :2].min() < 0.0  # UAVs inside r_desire: pushed apart


def _slot_errors_of_eq_1(flight, block) -> tuple[np.ndarray, np.ndarray]:
    """e_F = P_L + R(psi_L) o_i - P_i (m, ground x and y) of every UAV from the recorded positions and headings."""
    x, y, psi = (block.extra[name] for name in ("pos_x", "pos_y", "heading"))  # (time, run, agent)
    forward, left = flight.offsets[:, 0], flight.offsets[:, 1]
    c, s = np.cos(psi[..., :1]), np.sin(psi[..., :1])
    return x[..., :1] + forward * c - left * s - x, y[..., :1] + forward * s + left * c - y


@pytest.mark.filterwarnings("ignore::wingwatch.flight.source.CollisionGeometryWarning")  # r_min 2 m < 2 x 1.5 m
@pytest.mark.parametrize("case", ["link cut in a turn", "collision avoidance", "nominal"])
def test_the_recorded_slot_error_is_eq_1_s_against_the_leader_s_true_state(case):
    """A follower that lost its leader's broadcast steers to a predicted slot, and one avoiding a neighbour to a
    shifted one; what is recorded is still e_F of eq. 1, the error to its slot of the leader as it really flies
    (it was the error to the point steered to: small through a link loss, then a jump of many metres when the
    broadcast came back)."""
    collision = case == "collision avoidance"
    config = FlightConfig(formation={"shape": "v", "spacing": 10.0}, initial_offset=(-20.0, 10.0),
                          initial_position_spread=6.0 if collision else 0.0,
                          leader_path={"kind": "turn", "turn_rate_deg_s": 4.0, "turn_start": 5.0},
                          collision={"enabled": collision, "r_min": 2.0, "r_desire": 8.0, "r_max": 12.0})
    flight = config.build(5)
    flight.reset(2, 5, 1, ActuatorBank({}, 2, 5, 1), [np.random.default_rng(r) for r in range(2)])
    start = flight.advance(np.arange(300) * 0.01, 0.01, None)  # the UAVs closing on their slots, 6 m apart
    if case == "link cut in a turn":
        flight.leader_link[1, 3] = False
    for block in (start, flight.advance(3.0 + np.arange(3000) * 0.01, 0.01, None)):
        ex, ey = _slot_errors_of_eq_1(flight, block)
        np.testing.assert_allclose(block.extra["slot_error_x"][..., 1:], ex[..., 1:], rtol=0, atol=1e-9)
        np.testing.assert_allclose(block.extra["slot_error_y"][..., 1:], ey[..., 1:], rtol=0, atol=1e-9)
        along, cross = block.extra["slot_error_along"], block.extra["slot_error_cross"]
        np.testing.assert_allclose(np.hypot(along, cross)[..., 1:], np.hypot(ex, ey)[..., 1:], rtol=0, atol=1e-9)
    drift = np.hypot(ex, ey)[-1, 1, 3]
    assert drift > 5.0 if case == "link cut in a turn" else drift < 1.0  # F3 of run 1 flew on its prediction


def _true_slot_distance(flight, block, follower):
    s = flight.state()
    psi = s["heading"][0, 0]
    f, l = flight.offsets[follower]
    slot = np.array([s["pos_x"][0, 0] + f * math.cos(psi) - l * math.sin(psi),
                     s["pos_y"][0, 0] + f * math.sin(psi) + l * math.cos(psi)])
    return float(np.hypot(*(slot - [s["pos_x"][0, follower], s["pos_y"][0, follower]])))


def test_batch_runs_draw_their_own_start_spread():
    config = FlightConfig(initial_position_spread=5.0)
    _, _, _, extra, _ = fly(config, 4, duration=1.0, n_runs=3)
    starts = extra["pos_x"][0, :, 1]
    assert len(set(np.round(starts, 9))) == 3


def test_compensation_is_subtracted_before_the_limit():
    flight = FlightConfig().build(4)
    flight.reset(1, 4, 1, ActuatorBank({}, 1, 4, 1), [np.random.default_rng(0)])
    block = flight.advance(np.zeros(1), 0.01, None, compensation=np.full((1, 4, 1), 1.5))
    np.testing.assert_allclose(block.u_cmd[0, 0, :, 0], -1.5)


def test_bad_reset_and_wind_are_refused():
    flight = FlightConfig().build(4)
    with pytest.raises(ScenarioError, match="built for 4 UAVs"):
        flight.reset(1, 5, 1, ActuatorBank({}, 1, 5, 1), [np.random.default_rng(0)])
    with pytest.raises(ScenarioError, match="one input"):
        flight.reset(1, 4, 2, ActuatorBank({}, 1, 4, 2), [np.random.default_rng(0)])
    flight.reset(1, 4, 1, ActuatorBank({}, 1, 4, 1), [np.random.default_rng(0)])
    with pytest.raises(SimulationError, match="wind_velocity must have shape"):
        flight.advance(np.zeros(3), 0.01, np.zeros((3, 1, 4)))


def test_record_mask_returns_only_the_recorded_steps():
    config = FlightConfig(initial_offset=(-10.0, 5.0))
    flights = []
    for record in (None, np.arange(50) % 10 == 0):
        flight = config.build(4)
        flight.reset(1, 4, 1, ActuatorBank({}, 1, 4, 1), [np.random.default_rng(0)])
        flights.append(flight.advance(np.arange(50) * 0.01, 0.01, None, record=record))
    full, decimated = flights
    np.testing.assert_array_equal(full.u_cmd, decimated.u_cmd)
    for name in full.extra:
        assert decimated.extra[name].shape == (5, 1, 4)
        np.testing.assert_array_equal(decimated.extra[name], full.extra[name][::10])


def test_a_non_finite_wind_is_named_as_such_not_as_the_flight_diverging():
    """A wind model giving NaN from 25 s: the flight's positions turn NaN, and the error says the wind did it."""
    import dataclasses
    import warnings

    from wingwatch.errors import SimulationError
    from wingwatch.scenario import load_scenario
    from wingwatch.signals import DisturbanceModel, WindField

    class NanAfter25(WindField):
        def draw(self, seed, run_indices, n_agents):
            return lambda t: np.where(t[:, None, None] > 25.0, np.nan, 1.0) * np.ones((1, len(run_indices), 1))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = load_scenario("paper_wind").with_overrides(simulation={"duration": 40.0}, health=None).build()
    sim = dataclasses.replace(sim, disturbances=DisturbanceModel(1, wind=NanAfter25()))
    with pytest.raises(SimulationError, match=r"the wind velocity the formation flies in is not finite \(nan, nan "
                                              r"m/s\) from t = 25.01 s \(run position 0, UAV index 0\): check the "
                                              r"wind model's speed and direction; the flight did not diverge"):
        sim.run()


def test_a_simulation_the_flight_layer_cannot_drive_is_refused_when_built():
    """`wingwatch check` builds the simulation and runs nothing: a formation or model the flight layer cannot drive
    must be refused there, not at the first run's reset."""
    from wingwatch.estimator import IntermediateEstimator
    from wingwatch.model import LinearModel
    from wingwatch.presets import paper_estimator, paper_gains, paper_model
    from wingwatch.signals import DisturbanceModel, FaultSchedule
    from wingwatch.simulate import Simulation
    from wingwatch.topology import Topology

    def simulation(estimator, topology):
        n_agents = topology.n_agents
        return Simulation(estimator, topology, FaultSchedule(n_agents, 1, {}), DisturbanceModel(1), duration=1.0,
                          control=FlightConfig().build(4))

    paper = paper_model()
    two_inputs = LinearModel(paper.A, np.hstack([paper.B, paper.B]), paper.C, E=paper.E, F=paper.F)
    with pytest.raises(ScenarioError, match="the flight layer produces one input .* the model has 2 inputs"):
        simulation(IntermediateEstimator(two_inputs, paper_gains()), Topology.paper_both_way())
    with pytest.raises(ScenarioError, match="built for 4 UAVs; the simulation has 5"):
        simulation(paper_estimator(), Topology.family("line", 5))


@pytest.mark.parametrize("margin, held", [(1.1, True), (0.99, False)])
def test_a_follower_short_of_its_slots_lateral_demand_loses_the_formation(margin, held, monkeypatch):
    """Why FlightConfig refuses such a turn (check bypassed here): a slot 20 m outside a 20 deg/s turn at
    20 m/s needs omega^2 (V / omega + 20) = 9.42 m/s^2. With 10 % more the follower holds it to a centimetre
    from 30 s on; with 1 % less it never comes back (more than 10 m off all along, and drifting further)."""
    omega = math.radians(20.0)
    demand = omega ** 2 * (20.0 / omega + 20.0)
    monkeypatch.setattr(FlightConfig, "refuse_unflyable_slots", lambda self, offsets, wind=None: None)
    config = FlightConfig(formation={"shape": "explicit", "offsets": [[0.0, -20.0]]},
                          max_lateral_accel=margin * demand, leader_path={"kind": "turn", "turn_rate_deg_s": 20.0})
    _, _, _, extra, _ = fly(config, 2, duration=120.0)
    error = np.hypot(extra["slot_error_along"], extra["slot_error_cross"])[3000:, 0, 1]
    if held:
        assert error.max() < TOLERANCE
    else:
        assert error.min() > 10.0 and error[-1000:].max() > 2 * error[:1000].max()


@pytest.mark.parametrize("margin", [1.01, 0.99])
def test_a_follower_short_of_its_slots_airspeed_flies_a_circle_at_max_speed(margin):
    """A slot 30 m outside a 20 deg/s turn at 20 m/s moves at V_i = V + omega 30 = 30.47 m/s (closed form). With
    max_speed 1 % above, the follower holds it to a centimetre from 30 s on, and nothing is warned of; 1 % below,
    it is warned of (TurnSpeedWarning) and the follower, at max_speed and still turning at omega, flies the
    circle of radius max_speed / omega round the turn's centre (to 1 mm), a steady distance off its slot."""
    from wingwatch.flight.config import TurnSpeedWarning

    omega = math.radians(20.0)
    needed = 20.0 + omega * 30.0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TurnSpeedWarning)
        config = FlightConfig(formation={"shape": "explicit", "offsets": [[0.0, -30.0]]}, max_speed=margin * needed,
                              max_longitudinal_accel=10.0, leader_path={"kind": "turn", "turn_rate_deg_s": 20.0})
        _, _, _, extra, times = fly(config, 2, duration=50.0)
    warned = [w for w in caught if w.category is TurnSpeedWarning]
    after = times >= 30.0
    error = np.hypot(extra["slot_error_along"], extra["slot_error_cross"])[after, 0, 1]
    radius = np.hypot(extra["pos_x"][after, 0, 1], extra["pos_y"][after, 0, 1] - 20.0 / omega)  # centre (0, V / omega)
    if margin > 1:
        assert not warned and error.max() < TOLERANCE
    else:
        assert len(warned) == 1 and "need an airspeed of 30.47 m/s, more than max_speed" in str(warned[0].message)
        np.testing.assert_allclose(radius, margin * needed / omega, atol=1e-3)
        assert error.min() > 1.0 and np.ptp(error) < 0.01


def test_a_slot_short_of_its_lateral_demand_in_wind_loses_the_formation_and_is_refused():
    """A slot 20 m outside a 20 deg/s turn needs 9.42 m/s^2 in still air and 11.95 m/s^2 at its worst round a
    ground-fixed turn in a steady 6 m/s wind (the leader's heading swings as it crabs). A 10 m/s^2 limit passes the
    still-air check, but in that wind the follower falls hundreds of metres off: the simulation's wind check
    refuses it. 5 % above the worst case it stays within 3 m (the demand varies round the turn)."""
    from wingwatch.flight.config import steady_turn_demand
    from wingwatch.signals import SteadyWind

    omega = math.radians(20.0)
    worst = steady_turn_demand(20.0, omega, np.array([[0.0, -20.0]]), 6.0).lateral[0]
    for limit, lost in ((10.0, True), (1.05 * worst, False)):
        config = FlightConfig(formation={"shape": "explicit", "offsets": [[0.0, -20.0]]}, max_lateral_accel=limit,
                              max_speed=40.0, leader_path={"kind": "turn", "turn_rate_deg_s": 20.0})
        flight, _, _, extra, _ = fly(config, 2, duration=90.0, wind=[6.0, 0.0])
        error = np.hypot(extra["slot_error_along"], extra["slot_error_cross"])[3000:, 0, 1]
        if lost:
            assert error.max() > 100.0
            with pytest.raises(ScenarioError, match=r"agent 1 in its slot \(0, -20\) m need a lateral acceleration "
                                                    rf"of up to {worst:.4g} m/s\^2 round the turn"):
                flight.check_wind(SteadyWind(6.0), 90.0)
        else:
            assert error.max() < 3.0
            flight.check_wind(SteadyWind(6.0), 90.0)


def test_a_simulation_checks_the_turn_in_its_wind_when_built():
    """The 10 m/s^2 slot above is refused when a simulation in a steady 6 m/s wind is built (as `wingwatch check`
    does), accepted in calm air, and accepted when the turn starts at or after the end of the run."""
    from wingwatch.presets import paper_estimator
    from wingwatch.signals import DisturbanceModel, FaultSchedule, SteadyWind
    from wingwatch.simulate import Simulation
    from wingwatch.topology import Topology

    def simulation(wind, turn_start=0.0):
        config = FlightConfig(formation={"shape": "explicit", "offsets": [[0.0, -20.0], [0.0, 20.0], [-20.0, 10.0]]},
                              max_lateral_accel=10.0, min_speed=5.0, max_speed=40.0, leader_path={
                                  "kind": "turn", "turn_rate_deg_s": 20.0, "turn_start": turn_start})
        return Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1, {}),
                          DisturbanceModel(1, wind=wind), duration=10.0, control=config.build(4))

    assert simulation(None).duration == 10.0
    with pytest.raises(ScenarioError, match=r"round the turn at omega = 0.3491 rad/s in a steady wind of up to 6 m/s"):
        simulation(SteadyWind(6.0))
    assert simulation(SteadyWind(6.0), turn_start=10.0).duration == 10.0


@pytest.mark.parametrize("wind, warned", [(4.7, True), (3.0, False)])
def test_an_inner_slot_below_min_speed_in_wind_is_warned_of_when_its_follower_reaches_it(wind, warned):
    """The paper's diamond in a ground-fixed 3 deg/s turn: F1, inside the turn, needs 13.4 m/s at its slowest in a
    steady 4.7 m/s wind (below min_speed = 14) and 15.3 m/s in 3 m/s. The wind check warns in the first only, and
    only there does F1 fly at min_speed and fall several metres off its slot (the others stay within 1.3 m)."""
    from wingwatch.flight.config import TurnSpeedWarning
    from wingwatch.signals import SteadyWind

    config = FlightConfig(leader_path={"kind": "turn", "turn_rate_deg_s": 3.0})
    flight, _, _, extra, times = fly(config, 4, duration=260.0, wind=[wind, 0.0])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TurnSpeedWarning)
        flight.check_wind(SteadyWind(wind), 260.0)
    messages = [str(w.message) for w in caught if w.category is TurnSpeedWarning]
    after = times >= 120.0  # a full turn (120 s) after the entry's transient
    slowest = extra["speed"][after, 0, 1].min()
    error = np.hypot(extra["slot_error_along"], extra["slot_error_cross"])[after, 0]
    if warned:
        assert len(messages) == 1 and messages[0].startswith("flight.min_speed: 3 deg/s at airspeed 20 m/s makes "
                                                             "agent 1 in its slot (-30, 30) m need an airspeed of 13.4")
        assert slowest == pytest.approx(config.min_speed, abs=1e-9) and error[:, 1].max() > 5.0
    else:
        assert messages == [] and slowest > config.min_speed + 1.0 and error[:, 1].max() < 1.0
    assert error[:, [0, 2, 3]].max() < 1.3


@pytest.mark.parametrize("max_speed, warned", [(28.0, True), (29.5, False)])
def test_a_straight_leg_against_the_wind_beyond_max_speed_is_warned_of_when_the_formation_reaches_it(max_speed,
                                                                                                     warned):
    """A straight path at 20 m/s against a steady 9 m/s wind needs V + W = 29 m/s of every UAV (closed form).
    At max_speed 28 the wind check warns (once, for max_speed), and the leader flies at 28 m/s, falling behind
    its path at 1 m/s, while the followers, in the same wind and at the same speed, hold the steady distance
    off their slots that they took on the way up; at 29.5 nothing is warned of and the formation holds its path
    and slots from 70 s on (min_speed 10 covers the same wind from behind, 11 m/s)."""
    from wingwatch.flight.config import TurnSpeedWarning
    from wingwatch.signals import SteadyWind

    config = FlightConfig(leader_path={"kind": "straight"}, min_speed=10.0, max_speed=max_speed)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TurnSpeedWarning)
        config.build(4).check_wind(SteadyWind(-9.0), 90.0)
        _, _, _, extra, times = fly(config, 4, duration=90.0, wind=[-9.0, 0.0])
    messages = [str(w.message) for w in caught if w.category is TurnSpeedWarning]
    after = times >= 70.0
    behind = extra["slot_error_along"][after, 0, 0]
    followers = np.hypot(extra["slot_error_along"], extra["slot_error_cross"])[after, 0, 1:]
    if warned:
        assert len(messages) == 1 and "need an airspeed of 29 m/s on the straight path" in messages[0]
        np.testing.assert_allclose(extra["speed"][after, 0], 28.0, atol=1e-9)
        slope = np.polyfit(times[after], behind, 1)[0]
        assert slope == pytest.approx(1.0, rel=1e-6) and np.ptp(followers, axis=0).max() < 1e-6
    else:
        assert messages == [] and np.abs(behind).max() < TOLERANCE and followers.max() < TOLERANCE


def test_a_waypoint_leg_is_checked_in_the_wind_from_when_it_is_flown():
    """Waypoints (0, 0), (400, 0), (400, 1000) at 20 m/s in a steady 9 m/s wind toward 90 deg: the first leg,
    across the wind, needs 20 .. 21.93 m/s (sqrt(V^2 + W^2)), the second, entered at 20 s, 11 .. 29 m/s (V -+ W).
    A run of 60 s is warned of for the second leg only; one that ends at 20 s never flies it."""
    from wingwatch.flight.config import TurnSpeedWarning
    from wingwatch.signals import SteadyWind

    config = FlightConfig(leader_path={"kind": "waypoints", "waypoints": [[0, 0], [400, 0], [400, 1000]]},
                          min_speed=10.0, max_speed=28.0)
    def messages(duration):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", TurnSpeedWarning)
            config.build(4).check_wind(SteadyWind(9.0, direction_deg=90.0), duration)
        return [str(w.message) for w in caught if w.category is TurnSpeedWarning]

    (message,) = messages(60.0)
    assert ("makes the leader need an airspeed of 29 m/s on the leg from waypoint 1 to 2 in a steady wind of up to "
            "9 m/s either way along 90 deg, more than max_speed = 28 m/s (4 slots in all)") in message
    assert messages(20.0) == []


def test_a_slot_beyond_max_speed_in_still_air_and_in_wind_draws_one_warning_naming_the_worst():
    """A slot 30 m outside a 20 deg/s turn needs 30.47 m/s in still air (V + omega 30, closed form) and more round
    the turn in a steady 6 m/s wind (central differences of its flown geometry). With max_speed 30 the flight
    warns once, when the wind is known: the wind's need, and the still-air one beyond the limit too; a reset
    afterwards adds nothing. Flown on its own (no wind check), the still-air warning comes at the first reset."""
    from test_flight_formation import _slots_by_finite_differences
    from wingwatch.flight.config import TurnSpeedWarning
    from wingwatch.signals import SteadyWind

    omega = math.radians(20.0)
    offsets = [[0.0, -30.0]]
    worst = _slots_by_finite_differences(20.0, omega, np.array(offsets), 6.0)[1][0]
    config = FlightConfig(formation={"shape": "explicit", "offsets": offsets}, max_speed=30.0, max_lateral_accel=30.0,
                          leader_path={"kind": "turn", "turn_rate_deg_s": 20.0})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TurnSpeedWarning)
        flight = config.build(2)
        flight.check_wind(SteadyWind(6.0), 60.0)
        flight.reset(1, 2, 1, ActuatorBank({}, 1, 2, 1), [np.random.default_rng(0)])
    (message,) = [str(w.message) for w in caught if w.category is TurnSpeedWarning]
    assert message.startswith(f"flight.max_speed: 20 deg/s at airspeed 20 m/s makes agent 1 in its slot (0, -30) m "
                              f"need an airspeed of {worst:.4g} m/s round the turn in a steady wind of up to 6 m/s "
                              f"({20.0 + omega * 30.0:.4g} m/s in still air, beyond it too), more than max_speed")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TurnSpeedWarning)
        flight = config.build(2)
        assert caught == []
        flight.reset(1, 2, 1, ActuatorBank({}, 1, 2, 1), [np.random.default_rng(0)])
    (message,) = [str(w.message) for w in caught]
    assert "need an airspeed of 30.47 m/s, more than max_speed = 30 m/s" in message


def test_a_wind_model_without_steady_speed_is_warned_of_once_and_the_path_checked_in_still_air():
    """A wind model of one's own that gives no steady_speed: the ground-fixed path is checked in still air, and
    one StillAirCheckWarning names the model's class and the method to define; an air-frame path, which drifts
    with the wind, needs none, and a model with steady_speed draws none."""
    from wingwatch.flight.source import StillAirCheckWarning
    from wingwatch.signals import SteadyWind, WindField

    class GustOnly(WindField):
        def draw(self, seed, run_indices, n_agents):
            return lambda times: np.zeros((np.size(times), len(run_indices), 1))

    def caught_messages(frame, wind):
        config = FlightConfig(leader_path={"kind": "turn", "turn_rate_deg_s": 3.0, "frame": frame})
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("error")
            warnings.simplefilter("always", StillAirCheckWarning)
            config.build(4).check_wind(wind, 60.0)
        return [str(w.message) for w in caught]

    (message,) = caught_messages("ground", GustOnly())
    assert message.startswith("GustOnly gives no steady_speed, so the slots of the leader's path were checked "
                              "against the flight limits (max_lateral_accel, min_speed, max_speed) in still air only; "
                              "define GustOnly.steady_speed(start, end)")
    assert caught_messages("air", GustOnly()) == [] and caught_messages("ground", SteadyWind(3.0)) == []


def test_a_per_uav_wind_model_is_checked_with_each_uav_s_own_wind():
    """WindModel(shared=False) draws each UAV's wind: the flight's check bounds each on its own (PathWind.own), a
    shared one and SteadyWind together; the bound is the model's steady_speed over the span each part is flown."""
    from wingwatch.signals import SteadyWind, WindModel

    flight = FlightConfig(leader_path={"kind": "turn", "turn_rate_deg_s": 3.0, "turn_start": 10.0}).build(4)
    own, shared = WindModel(shared=False), WindModel()
    assert flight.path_wind(own, 300.0) == (
        (own.steady_speed(0.0, 10.0), own.steady_speed(10.0, 300.0)), 0.0, True)
    assert flight.path_wind(shared, 300.0).own is False and flight.path_wind(SteadyWind(2.0), 300.0).own is False
    assert flight.path_wind(shared, 5.0).speeds == (shared.steady_speed(0.0, 5.0), 0.0)


def test_the_documented_wind_of_your_own_is_flown_with_its_slots_checked_in_its_steady_wind():
    """docs/failures.md's DrydenLikeGust defines steady_speed: a flight run in it draws no StillAirCheckWarning, and
    the same class without it draws one naming the class; its gust reaches the records as E d (0 <= |d_w| <= 2)."""
    import dataclasses

    from _doc_examples import run_example
    from wingwatch.flight.source import StillAirCheckWarning
    from wingwatch.scenario import load_scenario
    from wingwatch.signals import DisturbanceModel

    gust = run_example("failures.md", "A wind model of your own")["DrydenLikeGust"]
    without_steady_speed = type("GustOfUnknownSteadyWind", (gust,), {"steady_speed": gust.__base__.steady_speed})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        base = load_scenario("paper_wind").with_overrides(simulation={"duration": 4.0}, health=None).build()
    for model, warned in ((gust, False), (without_steady_speed, True)):
        with warnings.catch_warnings(record=True) as caught:  # checked when the simulation is built
            warnings.simplefilter("always")
            ds = dataclasses.replace(base, disturbances=DisturbanceModel(1, wind=model())).run()
        still_air = [str(w.message) for w in caught if issubclass(w.category, StillAirCheckWarning)]
        assert bool(still_air) == warned, still_air
        assert all(text.startswith("GustOfUnknownSteadyWind gives no steady_speed") for text in still_air)
        wind = ds.d.values  # (run, time, agent, disturbance): the gust alone, on its one channel
        assert np.isfinite(wind).all() and 0 < np.abs(wind).max() <= 2.0
