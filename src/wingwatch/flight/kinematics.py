"""Planar kinematics of eq. 1 with wind, speed dynamics and the slot geometry.

Each UAV is a planar unicycle moving through an air mass that itself moves
with the wind w (m/s) over the ground:

    X' = V cos(psi) + w_x,   Y' = V sin(psi) + w_y,   psi' = omega,   omega = a / V,

with V the airspeed, psi the heading (rad from +X towards +Y), omega the
turn rate and a the lateral acceleration actually flown (coordinated turn,
a = V omega). Eq. 1 is the case w = 0.

Over one step of length dt the turn rate and the wind are held; the heading
is then integrated exactly, the airspeed follows a first-order response with
a rate limit, and the position advances along the exact circular arc at the
step's mean airspeed (second-order accurate in dt when V changes, exact when
it does not). The kernel carries (cos psi, sin psi) with the heading and
rotates them by the step's turn angle, so a step costs two trigonometric
calls per UAV.

Examples
--------
A quarter circle of radius 100 m at 10 m/s (omega = 0.1 rad/s for pi/2 / 0.1 s):

>>> x, y, c, s = unicycle_step(0.0, 0.0, 1.0, 0.0, 10.0, 0.1, 0.0, 0.0, math.pi / 0.2)
>>> round(x, 9), round(y, 9), round(c, 9), round(s, 9)
(100.0, 100.0, 0.0, 1.0)
"""

from __future__ import annotations

import math

import numba

__all__ = ["unicycle_step", "arc_step", "turn_factors", "small_turn", "speed_step", "slot_state", "rotation"]


#: Below this turn angle (rad) per step the trigonometric factors come from their Taylor series,
#: truncated where the next term is under 1e-17: 0.05 rad is 5 rad/s at dt = 0.01 s.
SERIES_ANGLE = 0.05


@numba.njit(cache=True, nogil=True)
def _series(t2):
    """(sin theta / theta, (1 - cos theta) / theta^2) from t2 = theta^2, Taylor series to the t^8 term."""
    return (1.0 - t2 * (1.0 / 6.0 - t2 * (1.0 / 120.0 - t2 * (1.0 / 5040.0 - t2 / 362880.0))),
            0.5 - t2 * (1.0 / 24.0 - t2 * (1.0 / 720.0 - t2 / 40320.0)))


@numba.njit(cache=True, nogil=True)
def small_turn(theta):
    """(cos, sin, sin / theta, (1 - cos) / theta) of a turn angle below ``SERIES_ANGLE`` (rad), by Taylor series.

    No trigonometric call and no division, so a loop of them vectorises;
    the error is below 1e-17.
    """
    t2 = theta * theta
    sine, versine = _series(t2)
    return 1.0 - t2 * versine, theta * sine, sine, theta * versine


@numba.njit(cache=True, nogil=True)
def turn_factors(theta):
    """(cos, sin, sin / theta, (1 - cos) / theta) of the turn angle ``theta`` (rad), exact at theta = 0."""
    if abs(theta) < SERIES_ANGLE:
        return small_turn(theta)
    ct, st = math.cos(theta), math.sin(theta)
    return ct, st, st / theta, (1.0 - ct) / theta


@numba.njit(cache=True, nogil=True)
def rotation(theta):
    """(cos theta, sin theta); Taylor series below ``SERIES_ANGLE`` (error < 1e-17), where most steps are."""
    ct, st, _, _ = turn_factors(theta)
    return ct, st


@numba.njit(cache=True, nogil=True)
def arc_step(x, y, c, s, speed, wind_x, wind_y, dt, factors):
    """Position (m) and (cos, sin) of the heading after ``dt`` along the arc of the turn ``factors``.

    ``factors`` = (cos theta, sin theta, S, C) of the step's turn angle
    theta (:func:`turn_factors`). The arc is X += V dt [c S - s C],
    Y += V dt [s S + c C] with S = sin(theta)/theta and C = (1 - cos theta)/theta.
    """
    ct, st, along, across = factors
    step = speed * dt
    x_new = x + step * (c * along - s * across) + wind_x * dt
    y_new = y + step * (s * along + c * across) + wind_y * dt
    c_new, s_new = c * ct - s * st, s * ct + c * st
    # back onto the unit circle against rounding drift: one Newton step for
    # 1 / sqrt(n2), exact to O((n2 - 1)^2) (n2 - 1 is a few ulp here)
    n2 = c_new * c_new + s_new * s_new
    scale = 1.5 - 0.5 * n2
    return x_new, y_new, c_new * scale, s_new * scale


@numba.njit(cache=True, nogil=True)
def unicycle_step(x, y, c, s, speed, omega, wind_x, wind_y, dt):
    """Position (m) and (cos, sin) of the heading after ``dt`` at constant ``speed``, ``omega`` and wind.

    The turn angle is theta = omega dt; Taylor series for small theta, so
    straight flight is exact too and the common step needs no division
    (:func:`turn_factors`, :func:`arc_step`).
    """
    return arc_step(x, y, c, s, speed, wind_x, wind_y, dt, turn_factors(omega * dt))


@numba.njit(cache=True, nogil=True)
def speed_step(speed, speed_cmd, response, max_change):
    """Airspeed after one step: first-order lag towards ``speed_cmd``, change limited to ``max_change``.

    ``response`` = 1 - exp(-dt / tau) for the time constant tau, ``max_change``
    = (|dV/dt| limit) dt.
    """
    change = (speed_cmd - speed) * response
    if change > max_change:
        change = max_change
    elif change < -max_change:
        change = -max_change
    return speed + change


@numba.njit(cache=True, nogil=True)
def slot_state(x_l, y_l, c, s, speed_l, omega_l, vx_l, vy_l, forward, left):
    """Position, ground velocity and acceleration of the slot (forward, left) of a leader.

    (c, s) = (cos psi_L, sin psi_L); (vx_l, vy_l) is the leader's ground velocity.

    The slot is rigidly attached to the leader's heading frame: with
    o = R(psi_L) (forward, left), P = P_L + o, P' = v_L + omega_L J o and
    P'' = a_L - omega_L^2 o, where J rotates by +90 degrees and the leader's
    acceleration a_L = V_L omega_L J (cos psi_L, sin psi_L) is its lateral
    acceleration (speed changes and wind changes are not fed forward).

    Returns
    -------
    tuple of float
        x, y (m), vx, vy (m/s), ax, ay (m/s^2).
    """
    ox = forward * c - left * s
    oy = forward * s + left * c
    lateral = speed_l * omega_l
    return (x_l + ox, y_l + oy, vx_l - omega_l * oy, vy_l + omega_l * ox,
            -lateral * s - omega_l * omega_l * ox, lateral * c - omega_l * omega_l * oy)
