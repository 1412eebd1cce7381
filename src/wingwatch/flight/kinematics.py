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
it does not).

Examples
--------
A quarter circle of radius 100 m at 10 m/s (omega = 0.1 rad/s for pi/2 / 0.1 s):

>>> x, y, psi = unicycle_step(0.0, 0.0, 0.0, 10.0, 0.1, 0.0, 0.0, math.pi / 0.2)
>>> round(x, 9), round(y, 9), round(psi, 9)
(100.0, 100.0, 1.570796327)
"""

from __future__ import annotations

import math

import numba

__all__ = ["unicycle_step", "speed_step", "slot_state"]


@numba.njit(cache=True)
def unicycle_step(x, y, psi, speed, omega, wind_x, wind_y, dt):
    """Position (m) and heading (rad) after ``dt`` at constant ``speed``, ``omega`` and wind."""
    turn = omega * dt
    if abs(turn) > 1e-9:
        x_new = x + speed * (math.sin(psi + turn) - math.sin(psi)) / omega
        y_new = y + speed * (math.cos(psi) - math.cos(psi + turn)) / omega
    else:
        mid = psi + 0.5 * turn
        x_new = x + speed * math.cos(mid) * dt
        y_new = y + speed * math.sin(mid) * dt
    return x_new + wind_x * dt, y_new + wind_y * dt, psi + turn


@numba.njit(cache=True)
def speed_step(speed, speed_cmd, time_constant, max_accel, dt):
    """Airspeed after ``dt``: first-order lag towards ``speed_cmd``, |dV/dt| <= ``max_accel``."""
    change = (speed_cmd - speed) * (1.0 - math.exp(-dt / time_constant))
    limit = max_accel * dt
    if change > limit:
        change = limit
    elif change < -limit:
        change = -limit
    return speed + change


@numba.njit(cache=True)
def slot_state(x_l, y_l, psi_l, speed_l, omega_l, vx_l, vy_l, forward, left):
    """Position, ground velocity and acceleration of the slot (forward, left) of a leader.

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
    c, s = math.cos(psi_l), math.sin(psi_l)
    ox = forward * c - left * s
    oy = forward * s + left * c
    lateral = speed_l * omega_l
    return (x_l + ox, y_l + oy, vx_l - omega_l * oy, vy_l + omega_l * ox,
            -lateral * s - omega_l * omega_l * ox, lateral * c - omega_l * omega_l * oy)
