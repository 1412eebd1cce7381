"""The compiled time loop of the flight layer: one call per block of steps, all lanes.

A lane is one UAV of one run, ordered run-major (lane = r N + i, agent 0 of
each run is its leader), the order of :class:`wingwatch.actuators.ActuatorBank`.

Per step, for every lane: reference point (the planned path for a leader,
the slot for a follower), virtual target ahead of it, PNG command, speed
command; then the actuator model of eqs. 17-18 (the one shared
implementation), then the kinematics of eq. 1. Followers read the leader's
state from ``known`` (refreshed each step where ``link`` is True, dead
reckoned otherwise), so a communication model can withhold it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from wingwatch.actuators import actuator_step
from wingwatch.flight.guidance import path_reference, png_acceleration
from wingwatch.flight.kinematics import slot_state, speed_step, unicycle_step

__all__ = ["fly_block", "EXTRA_VARIABLES", "GUIDANCE_PARAMETERS"]

#: Per-step variables written by :func:`fly_block`, in the order of its ``extra`` output.
EXTRA_VARIABLES = {
    "pos_x": "m", "pos_y": "m", "heading": "rad", "speed": "m/s", "speed_cmd": "m/s",
    "turn_rate": "rad/s", "lateral_accel": "m/s^2",
    "slot_error_x": "m", "slot_error_y": "m", "slot_error_along": "m", "slot_error_cross": "m",
}
(_X, _Y, _PSI, _V, _VCMD, _OMEGA, _ALAT, _EX, _EY, _EA, _EC) = range(len(EXTRA_VARIABLES))

#: Order of the guidance and limit parameters in the kernel's ``gp`` array.
GUIDANCE_PARAMETERS = ("png_gain", "lookahead", "relative_los", "feedforward", "speed_gain",
                       "speed_time_constant", "min_speed", "max_speed", "max_longitudinal_accel",
                       "max_lateral_accel", "max_turn_rate", "air_frame_path", "leader_rate_filter")


@numba.njit(cache=True)
def _clip(value, low, high):
    return min(max(value, low), high)


@numba.njit(cache=True)
def _guide_lane(lane, sx, sy, svx, svy, sax, say, wx, wy, fx, fy, x, y, psi, speed, gp):
    """PNG command (before compensation) and speed command of one lane toward its reference.

    (sx, sy), (svx, svy), (sax, say): reference point position, ground velocity
    and acceleration; (wx, wy): the lane's own wind; (fx, fy): velocity of the
    frame the reference is carried by (0 for a ground-fixed path, the leader's
    wind for a slot). The lookahead direction and the LOS angle are measured
    in that frame. Returns u (m/s^2), V_cmd (m/s) and the slot error
    (ex, ey, along, cross) in m.
    """
    lookahead = gp[1]
    rel_x, rel_y = svx - fx, svy - fy
    slot_speed = math.hypot(rel_x, rel_y)
    if slot_speed > 1e-9:
        ux, uy = rel_x / slot_speed, rel_y / slot_speed
    else:
        ux, uy = math.cos(psi[lane]), math.sin(psi[lane])
    # rotation rate of the slot's direction of motion, for the target velocity
    course_rate = (ux * say - uy * sax) / slot_speed if slot_speed > 1e-9 else 0.0
    tvx = svx - lookahead * course_rate * uy
    tvy = svy + lookahead * course_rate * ux
    c, s = math.cos(psi[lane]), math.sin(psi[lane])
    vx, vy = speed[lane] * c + wx - fx, speed[lane] * s + wy - fy
    rx = sx + lookahead * ux - x[lane]
    ry = sy + lookahead * uy - y[lane]
    u = png_acceleration(rx, ry, vx, vy, tvx - fx, tvy - fy, speed[lane], gp[0], gp[2] != 0.0)
    if gp[3] != 0.0:
        u += -s * sax + c * say
    ex, ey = sx - x[lane], sy - y[lane]
    along = ex * ux + ey * uy
    cross = -ex * uy + ey * ux
    speed_cmd = _clip(math.hypot(svx - wx, svy - wy) + gp[4] * along, gp[6], gp[7])
    return u, speed_cmd, ex, ey, along, cross


@numba.njit(cache=True)
def fly_block(times, dt, wind, has_wind, compensation, has_compensation,
              x, y, psi, speed, omega, known, link, drift, offsets,
              path_kind, path_params, waypoints, arc, gp,
              act_onset, act_kind, act_value, act_effectiveness, act_held, act_is_held,
              u_cmd, u_applied, extra):
    """Fly ``times.size`` steps of length ``dt`` for every lane, updating the state in place.

    Parameters
    ----------
    times : (K,) step start times (s).
    wind : (K, R, N, 2) wind velocity (m/s), read only when ``has_wind``.
    compensation : (R * N,) subtracted from the PNG command when ``has_compensation``.
    x, y, psi, speed, omega : (R * N,) lane states (m, m, rad, m/s, rad/s).
    known : (R * N, 7) leader state known to each lane: x, y, psi, V, omega, vx, vy (ground);
        omega is low-passed with time constant ``leader_rate_filter`` (0: none).
    link : (R * N,) bool, whether the lane receives the leader's state this block.
    drift : (R, 2) wind drift of an air-frame path (m).
    offsets : (N, 2) slots (forward, left), m.
    gp : guidance parameters in the order of ``GUIDANCE_PARAMETERS``.
    act_* : flat ActuatorBank arrays.
    u_cmd, u_applied : (K, R * N) outputs (m/s^2).
    extra : (len(EXTRA_VARIABLES), K, R * N) outputs.
    """
    n_agents = offsets.shape[0]
    n_runs = drift.shape[0]
    lanes = n_runs * n_agents
    speed_cmd = np.empty(lanes)
    accel_limit, rate_limit = gp[9], gp[10]
    filter_gain = 1.0 if gp[12] <= 0.0 else 1.0 - math.exp(-dt / gp[12])
    for k in range(times.shape[0]):
        t = times[k]
        px, py, pvx, pvy, pax, pay = path_reference(t, path_kind, path_params, waypoints, arc)
        for r in range(n_runs):
            leader = r * n_agents
            wlx = wind[k, r, 0, 0] if has_wind else 0.0
            wly = wind[k, r, 0, 1] if has_wind else 0.0
            vlx = speed[leader] * math.cos(psi[leader]) + wlx
            vly = speed[leader] * math.sin(psi[leader]) + wly
            for i in range(n_agents):
                lane = leader + i
                wx = wind[k, r, i, 0] if has_wind else 0.0
                wy = wind[k, r, i, 1] if has_wind else 0.0
                if i == 0:
                    air = gp[11] != 0.0
                    sx, sy = px + drift[r, 0], py + drift[r, 1]
                    svx, svy = pvx + (wlx if air else 0.0), pvy + (wly if air else 0.0)
                    sax, say = pax, pay
                    fx, fy = (wlx, wly) if air else (0.0, 0.0)
                else:
                    if link[lane]:
                        known[lane, 0] = x[leader]
                        known[lane, 1] = y[leader]
                        known[lane, 2] = psi[leader]
                        known[lane, 3] = speed[leader]
                        known[lane, 4] += filter_gain * (omega[leader] - known[lane, 4])
                        known[lane, 5] = vlx
                        known[lane, 6] = vly
                    sx, sy, svx, svy, sax, say = slot_state(
                        known[lane, 0], known[lane, 1], known[lane, 2], known[lane, 3], known[lane, 4],
                        known[lane, 5], known[lane, 6], offsets[i, 0], offsets[i, 1])
                    # the slot is carried by the air mass around the leader: its wind w_L
                    fx = known[lane, 5] - known[lane, 3] * math.cos(known[lane, 2])
                    fy = known[lane, 6] - known[lane, 3] * math.sin(known[lane, 2])
                u, v_cmd, ex, ey, along, cross = _guide_lane(
                    lane, sx, sy, svx, svy, sax, say, wx, wy, fx, fy, x, y, psi, speed, gp)
                speed_cmd[lane] = v_cmd
                if has_compensation:
                    u -= compensation[lane]
                limit = min(accel_limit, speed[lane] * rate_limit)
                u_cmd[k, lane] = _clip(u, -limit, limit)
                extra[_X, k, lane], extra[_Y, k, lane] = x[lane], y[lane]
                extra[_PSI, k, lane], extra[_V, k, lane] = psi[lane], speed[lane]
                extra[_VCMD, k, lane] = speed_cmd[lane]
                extra[_EX, k, lane], extra[_EY, k, lane] = ex, ey
                extra[_EA, k, lane], extra[_EC, k, lane] = along, cross
        u_applied[k] = actuator_step(u_cmd[k], t, act_onset, act_kind, act_value, act_effectiveness,
                                     act_held, act_is_held)
        for r in range(n_runs):
            if gp[11] != 0.0 and has_wind:
                drift[r, 0] += wind[k, r, 0, 0] * dt
                drift[r, 1] += wind[k, r, 0, 1] * dt
            for i in range(n_agents):
                lane = r * n_agents + i
                wx = wind[k, r, i, 0] if has_wind else 0.0
                wy = wind[k, r, i, 1] if has_wind else 0.0
                omega[lane] = _clip(u_applied[k, lane] / speed[lane], -rate_limit, rate_limit)
                extra[_OMEGA, k, lane] = omega[lane]
                extra[_ALAT, k, lane] = omega[lane] * speed[lane]
                new_speed = _clip(speed_step(speed[lane], speed_cmd[lane], gp[5], gp[8], dt), gp[6], gp[7])
                x[lane], y[lane], psi[lane] = unicycle_step(x[lane], y[lane], psi[lane],
                                                            0.5 * (speed[lane] + new_speed), omega[lane],
                                                            wx, wy, dt)
                speed[lane] = new_speed
                if i > 0:  # predict to the next step; overwritten there if the link is up
                    _dead_reckon(known, lane, dt)


@numba.njit(cache=True)
def _dead_reckon(known, lane, dt):
    """Propagate a lane's last known leader state by a constant-turn-rate prediction."""
    turn = known[lane, 4] * dt
    known[lane, 0] += known[lane, 5] * dt
    known[lane, 1] += known[lane, 6] * dt
    known[lane, 2] += turn
    c, s = math.cos(turn), math.sin(turn)
    vx, vy = known[lane, 5], known[lane, 6]
    known[lane, 5], known[lane, 6] = c * vx - s * vy, s * vx + c * vy
