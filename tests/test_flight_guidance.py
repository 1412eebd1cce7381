"""PNG law, leader path and unicycle step against hand computations and independent methods."""

import math

import numpy as np
import pytest

from wingwatch.errors import ScenarioError
from wingwatch.flight.guidance import LeaderPath, png_acceleration
from wingwatch.flight.kinematics import (SERIES_ANGLE, rotation, slot_state, small_turn, speed_step, turn_factors,
                                         unicycle_step)


def los_angle_rate_numeric(p, v, target, target_v, h=1e-6):
    """LOS rate by central differences of atan2 of the LOS vector (independent of the law's formula)."""
    def angle(t):
        r = (np.asarray(target) + t * np.asarray(target_v)) - (np.asarray(p) + t * np.asarray(v))
        return math.atan2(r[1], r[0])
    return (angle(h) - angle(-h)) / (2 * h)


@pytest.mark.parametrize("sigma_deg, range_m", [(30.0, 100.0), (-90.0, 50.0), (5.0, 400.0), (150.0, 80.0)])
def test_pure_pursuit_geometry_matches_paper_form(sigma_deg, range_m):
    """Stationary target at angle sigma off the velocity: u = N V^2 sin(sigma) / R (eq. 2), by hand."""
    speed, gain, sigma = 20.0, 3.0, math.radians(sigma_deg)
    heading = 0.7  # arbitrary heading: the law depends only on the relative geometry
    v = (speed * math.cos(heading), speed * math.sin(heading))
    r = (range_m * math.cos(heading + sigma), range_m * math.sin(heading + sigma))
    expected = gain * speed ** 2 * math.sin(sigma) / range_m
    for relative in (False, True):  # both LOS rates agree for a stationary target
        assert png_acceleration(*r, *v, 0.0, 0.0, speed, gain, relative) == pytest.approx(expected, rel=1e-12)


def test_hand_computed_case():
    """V = 20 m/s along +X, target at (80, 60) m: R = 100 m, sin(sigma) = 0.6, u = 3 * 400 * 0.6 / 100 = 7.2."""
    assert png_acceleration(80.0, 60.0, 20.0, 0.0, 0.0, 0.0, 20.0, 3.0, False) == pytest.approx(7.2, rel=1e-14)


def test_relative_los_rate_matches_finite_difference():
    """Moving target: the 'relative' law is N V times the LOS rate from differencing atan2."""
    p, v = (10.0, -5.0), (18.0, 6.0)
    target, target_v = (200.0, 90.0), (-4.0, 15.0)
    rate = los_angle_rate_numeric(p, v, target, target_v)
    speed = math.hypot(*v)
    r = np.subtract(target, p)
    u = png_acceleration(r[0], r[1], *v, *target_v, speed, 4.0, True)
    assert u == pytest.approx(4.0 * speed * rate, rel=1e-7)


def test_parallel_matched_flight_gives_no_true_pn_command():
    """Why the default law uses the own-motion rate: at matched parallel velocity the true LOS rate is 0."""
    v = (20.0, 0.0)
    r = (60.0, -5.0)  # slot target 60 m ahead, UAV 5 m to its left
    assert png_acceleration(*r, *v, *v, 20.0, 3.0, True) == 0.0
    own = png_acceleration(*r, *v, *v, 20.0, 3.0, False)
    assert own == pytest.approx(3.0 * 400.0 * math.sin(math.atan2(-5.0, 60.0)) / math.hypot(60.0, 5.0))
    assert own < 0  # steers right, back towards the slot line


def test_zero_range_gives_zero_command():
    assert png_acceleration(0.0, 0.0, 20.0, 0.0, 0.0, 0.0, 20.0, 3.0, False) == 0.0


def test_turn_reference_lies_on_circle():
    path = LeaderPath("turn", speed=20.0, heading_deg=30.0, turn_rate_deg_s=4.0, turn_start=10.0)
    rate, radius = math.radians(4.0), 20.0 / math.radians(4.0)
    x1, y1 = 200.0 * math.cos(math.radians(30)), 200.0 * math.sin(math.radians(30))
    assert path.reference(10.0)[:2] == pytest.approx((x1, y1), abs=1e-9)
    centre = np.array([x1, y1]) + radius * np.array([-math.sin(math.radians(30)), math.cos(math.radians(30))])
    for t in (12.0, 50.0, 133.0):
        x, y, vx, vy, ax, ay = path.reference(t)
        assert math.hypot(x - centre[0], y - centre[1]) == pytest.approx(radius, rel=1e-12)
        assert math.hypot(vx, vy) == pytest.approx(20.0)
        assert math.hypot(ax, ay) == pytest.approx(20.0 * rate)  # centripetal V omega
        assert (centre[0] - x) * ax + (centre[1] - y) * ay > 0  # pointing at the centre


def test_waypoint_loop_returns_to_start():
    points = [(0.0, 0.0), (300.0, 0.0), (300.0, 400.0)]
    path = LeaderPath("waypoints", speed=10.0, waypoints=points, loop=True)
    perimeter = 300.0 + 400.0 + 500.0
    assert path.reference(perimeter / 10.0 + 1.0)[:2] == pytest.approx((10.0, 0.0), abs=1e-9)
    x, y, vx, vy, _, _ = path.reference((300.0 + 400.0 + 250.0) / 10.0)  # middle of the closing leg
    assert (x, y) == pytest.approx((150.0, 200.0))
    assert (vx, vy) == pytest.approx((-6.0, -8.0))
    open_path = LeaderPath("waypoints", speed=10.0, waypoints=points)
    assert open_path.reference(80.0)[:2] == pytest.approx((300.0, 500.0))  # extends the last leg


@pytest.mark.parametrize("kwargs, message", [
    (dict(kind="turn"), "turn_rate"),
    (dict(kind="waypoints"), "waypoints"),
    (dict(kind="waypoints", waypoints=[(0, 0), (0, 0), (1, 1)]), "coincide"),
    (dict(kind="waypoints", waypoints=[(0, 0)]), "at least two"),
    (dict(speed=0.0), "speed"),
    (dict(kind="spiral"), "unknown"),
    (dict(kind="straight", turn_rate_deg_s=3.0), "turn_rate_deg_s not used with kind 'straight'"),
    (dict(kind="straight", turn_start=5.0, loop=True), "turn_start, loop not used"),
    (dict(kind="turn", turn_rate_deg_s=3.0, waypoints=[(0, 0), (1, 0)]), "waypoints not used"),
    (dict(kind="waypoints", waypoints=[(0, 0), (1, 0)], heading_deg=30.0), "heading_deg not used"),
])
def test_bad_paths_are_refused(kwargs, message):
    with pytest.raises(ScenarioError, match=message):
        LeaderPath(**kwargs)


@pytest.mark.parametrize("omega", [0.3, 1e-7, 0.0, -2.0])
def test_unicycle_step_is_exact_for_constant_rate(omega):
    """One step equals 1000 sub-steps and the closed-form arc; wind adds w dt."""
    psi0, speed, dt, wind = 0.4, 17.0, 2.0, (1.5, -0.5)
    one = unicycle_step(3.0, -2.0, math.cos(psi0), math.sin(psi0), speed, omega, *wind, dt)
    x, y, c, s = 3.0, -2.0, math.cos(psi0), math.sin(psi0)
    for _ in range(1000):
        x, y, c, s = unicycle_step(x, y, c, s, speed, omega, *wind, dt / 1000)
    assert one == pytest.approx((x, y, c, s), abs=1e-9)
    psi1 = psi0 + omega * dt
    if abs(omega) < 1e-3:
        return  # the closed form below cancels catastrophically; the sub-step check covers it
    if omega != 0.0:
        arc = (speed * (math.sin(psi1) - math.sin(psi0)) / omega, speed * (math.cos(psi0) - math.cos(psi1)) / omega)
    else:
        arc = (speed * dt * math.cos(psi0), speed * dt * math.sin(psi0))
    expected = (3.0 + arc[0] + wind[0] * dt, -2.0 + arc[1] + wind[1] * dt, math.cos(psi1), math.sin(psi1))
    assert one == pytest.approx(expected, abs=1e-8)


def test_rotation_series_matches_trigonometry():
    for theta in (0.0, 1e-6, -0.01, 0.049, 0.051, 1.0):
        assert rotation(theta) == pytest.approx((math.cos(theta), math.sin(theta)), abs=1e-16)


@pytest.mark.parametrize("theta", [1e-9, -1e-4, 0.003, -0.02, 0.0499])
def test_small_turn_series_matches_trigonometry(theta):
    """cos, sin, sin/theta and (1 - cos)/theta = 2 sin^2(theta/2)/theta (no cancellation) to a few ulp."""
    expected = (math.cos(theta), math.sin(theta), math.sin(theta) / theta, 2.0 * math.sin(0.5 * theta) ** 2 / theta)
    assert small_turn(theta) == pytest.approx(expected, rel=4e-16, abs=1e-300)
    assert turn_factors(theta) == small_turn(theta)  # the general form takes the series below SERIES_ANGLE
    big = 1.5 * SERIES_ANGLE
    assert turn_factors(big) == pytest.approx((math.cos(big), math.sin(big), math.sin(big) / big,
                                               2.0 * math.sin(0.5 * big) ** 2 / big), rel=4e-16)


def test_speed_step_is_rate_limited_first_order():
    response = 1.0 - math.exp(-0.5)
    assert speed_step(20.0, 21.0, response, 100.0) == pytest.approx(21.0 - math.exp(-0.5))
    assert speed_step(20.0, 30.0, response, 1.0) == pytest.approx(21.0)  # limited to 2 m/s^2 * 0.5 s


def test_slot_state_rigid_body_velocity_matches_finite_difference():
    """Slot velocity of a turning leader, compared with differencing the slot position along the arc."""
    speed, omega, psi0, offset = 20.0, 0.1, 0.3, (-30.0, 25.0)

    def leader(t):
        psi = psi0 + omega * t
        x = speed * (math.sin(psi) - math.sin(psi0)) / omega
        y = speed * (math.cos(psi0) - math.cos(psi)) / omega
        return x, y, psi, speed * math.cos(psi), speed * math.sin(psi)

    def slot(t):
        x, y, psi, vx, vy = leader(t)
        return np.array(slot_state(x, y, math.cos(psi), math.sin(psi), speed, omega, vx, vy, *offset))

    h = 1e-4
    numeric_v = (slot(h)[:2] - slot(-h)[:2]) / (2 * h)
    numeric_a = (slot(h)[:2] - 2 * slot(0.0)[:2] + slot(-h)[:2]) / h ** 2
    assert slot(0.0)[2:4] == pytest.approx(numeric_v, rel=1e-7)
    assert slot(0.0)[4:6] == pytest.approx(numeric_a, rel=1e-4)
