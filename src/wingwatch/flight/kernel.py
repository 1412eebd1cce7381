"""The compiled time loop of the flight layer: one call per block of steps, all lanes.

A lane is one UAV of one run, ordered run-major (lane = r N + i, agent 0 of
each run is its leader), the order of :class:`wingwatch.actuators.ActuatorBank`.

Per step, for every lane: reference point (the planned path for a leader,
the slot for a follower), virtual target ahead of it, PNG command, speed
command; then the actuator model of eqs. 17-18 (the one shared
implementation), then the kinematics of eq. 1. Followers read the leader's
state from ``known`` (refreshed each step where ``link`` is True, predicted
by dead reckoning otherwise), so a communication model can withhold it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from wingwatch.actuators import actuator_step
from wingwatch.flight.guidance import path_reference, png_acceleration
from wingwatch.flight.kinematics import rotation, slot_state, speed_step, unicycle_step

__all__ = ["fly_block", "EXTRA_VARIABLES", "GUIDANCE_PARAMETERS", "KNOWN_FIELDS"]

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

#: Columns of the leader state known to each lane (ground velocity vx, vy).
KNOWN_FIELDS = ("x", "y", "psi", "cos_psi", "sin_psi", "speed", "omega", "vx", "vy")


@numba.njit(cache=True)
def _clip(value, low, high):
    return min(max(value, low), high)


@numba.njit(cache=True)
def _guide(sx, sy, svx, svy, sax, say, fx, fy, wx, wy, x, y, c, s, speed, gp):
    """PNG command (before compensation and limits) and speed command of one UAV toward its reference.

    (sx, sy), (svx, svy), (sax, say): reference point position, ground velocity
    and acceleration; (fx, fy): velocity of the frame the reference is carried
    by (0 for a ground-fixed path, the leader's wind for a slot), in which the
    lookahead direction and the LOS angle are measured; (wx, wy): the UAV's
    own wind; (x, y, c, s, speed): its position, cos/sin of heading, airspeed.
    Returns u (m/s^2), V_cmd (m/s) and the slot error (ex, ey, along, cross) in m.
    """
    lookahead = gp[1]
    rel_x, rel_y = svx - fx, svy - fy
    slot_speed = math.sqrt(rel_x * rel_x + rel_y * rel_y)
    if slot_speed > 1e-9:
        ux, uy = rel_x / slot_speed, rel_y / slot_speed
        course_rate = (ux * say - uy * sax) / slot_speed  # turn rate of the slot's direction of motion
    else:
        ux, uy, course_rate = c, s, 0.0
    vx, vy = speed * c + wx - fx, speed * s + wy - fy
    u = png_acceleration(sx + lookahead * ux - x, sy + lookahead * uy - y, vx, vy,
                         rel_x - lookahead * course_rate * uy, rel_y + lookahead * course_rate * ux,
                         speed, gp[0], gp[2] != 0.0)
    if gp[3] != 0.0:
        u += c * say - s * sax
    ex, ey = sx - x, sy - y
    along = ex * ux + ey * uy
    airspeed_needed = math.sqrt((svx - wx) ** 2 + (svy - wy) ** 2)
    speed_cmd = _clip(airspeed_needed + gp[4] * along, gp[6], gp[7])
    return u, speed_cmd, ex, ey, along, ey * ux - ex * uy


@numba.njit(cache=True)
def _broadcast(out, leader, x, y, psi, c, s, speed, omega_filtered, vx, vy):
    """The leader's state as broadcast to its followers (turn rate low-passed)."""
    out[0], out[1], out[2], out[3], out[4] = x[leader], y[leader], psi[leader], c[leader], s[leader]
    out[5], out[6], out[7], out[8] = speed[leader], omega_filtered, vx, vy


@numba.njit(cache=True)
def _dead_reckon(state, dt):
    """Predict a leader state (columns ``KNOWN_FIELDS``) one step ahead at constant turn rate and speed."""
    ct, st = rotation(state[6] * dt)
    state[0] += state[7] * dt
    state[1] += state[8] * dt
    state[2] += state[6] * dt
    c, s, vx, vy = state[3], state[4], state[7], state[8]
    state[3], state[4] = c * ct - s * st, s * ct + c * st
    state[7], state[8] = vx * ct - vy * st, vy * ct + vx * st


@numba.njit(cache=True)
def fly_block(times, dt, wind, has_wind, compensation, has_compensation,
              x, y, psi, c, s, speed, omega, omega_filtered, known, link, drift, offsets,
              path_kind, path_params, waypoints, arc, gp,
              act_onset, act_kind, act_value, act_effectiveness, act_held, act_is_held,
              u_cmd, u_applied, extra, record_slot):
    """Fly ``times.size`` steps of length ``dt`` for every lane, updating the state in place.

    Parameters
    ----------
    times : (K,) step start times (s).
    wind : (K, R, N, 2) wind velocity (m/s), read only when ``has_wind``.
    compensation : (R * N,) subtracted from the PNG command when ``has_compensation``.
    x, y, psi, c, s, speed, omega : (R * N,) lane states: position (m), heading
        (rad) with its cosine and sine, airspeed (m/s), turn rate (rad/s).
    omega_filtered : (R,) the leaders' low-passed turn rate (time constant
        ``leader_rate_filter``, 0: none), which they broadcast.
    known : (R * N, 9) leader state, columns ``KNOWN_FIELDS``, predicted by
        each lane that does not receive the broadcast; on return, every
        follower's row holds the prediction of the last broadcast to the next
        step, so a link cut between blocks starts from it.
    link : (R * N,) bool, whether the lane receives the leader's broadcast.
    drift : (R, 2) wind drift of an air-frame path (m).
    offsets : (N, 2) slots (forward, left), m.
    gp : guidance parameters in the order of ``GUIDANCE_PARAMETERS``.
    act_* : flat ActuatorBank arrays.
    u_cmd, u_applied : (K, R * N) outputs (m/s^2).
    extra : (len(EXTRA_VARIABLES), n_records, R * N) outputs.
    record_slot : (K,) int, row of ``extra`` written at each step, -1 for none.
    """
    n_agents = offsets.shape[0]
    n_runs = drift.shape[0]
    lanes = n_runs * n_agents
    speed_cmd = np.empty(lanes)
    accel_limit, rate_limit, air = gp[9], gp[10], gp[11] != 0.0
    filter_gain = 1.0 if gp[12] <= 0.0 else 1.0 - math.exp(-dt / gp[12])
    response, max_change = 1.0 - math.exp(-dt / gp[5]), gp[8] * dt
    info = np.empty((n_runs, len(KNOWN_FIELDS)))
    for k in range(times.shape[0]):
        px, py, pvx, pvy, pax, pay = path_reference(times[k], path_kind, path_params, waypoints, arc)
        for r in range(n_runs):
            leader = r * n_agents
            wlx = wind[k, r, 0, 0] if has_wind else 0.0
            wly = wind[k, r, 0, 1] if has_wind else 0.0
            omega_filtered[r] += filter_gain * (omega[leader] - omega_filtered[r])
            _broadcast(info[r], leader, x, y, psi, c, s, speed, omega_filtered[r],
                       speed[leader] * c[leader] + wlx, speed[leader] * s[leader] + wly)
            for i in range(n_agents):
                lane = leader + i
                wx = wind[k, r, i, 0] if has_wind else 0.0
                wy = wind[k, r, i, 1] if has_wind else 0.0
                if i == 0:
                    sx, sy, sax, say = px + drift[r, 0], py + drift[r, 1], pax, pay
                    fx, fy = (wlx, wly) if air else (0.0, 0.0)
                    svx, svy = pvx + fx, pvy + fy
                else:
                    lead = info[r] if link[lane] else known[lane]
                    sx, sy, svx, svy, sax, say = slot_state(lead[0], lead[1], lead[3], lead[4], lead[5], lead[6],
                                                            lead[7], lead[8], offsets[i, 0], offsets[i, 1])
                    # the slot is carried by the air mass around the leader: its wind w_L
                    fx, fy = lead[7] - lead[5] * lead[3], lead[8] - lead[5] * lead[4]
                u, v_cmd, ex, ey, along, cross = _guide(sx, sy, svx, svy, sax, say, fx, fy, wx, wy,
                                                        x[lane], y[lane], c[lane], s[lane], speed[lane], gp)
                if has_compensation:
                    u -= compensation[lane]
                limit = min(accel_limit, speed[lane] * rate_limit)
                u_cmd[k, lane] = _clip(u, -limit, limit)
                speed_cmd[lane] = v_cmd
                j = record_slot[k]
                if j >= 0:
                    extra[_X, j, lane], extra[_Y, j, lane] = x[lane], y[lane]
                    extra[_PSI, j, lane], extra[_V, j, lane], extra[_VCMD, j, lane] = psi[lane], speed[lane], v_cmd
                    extra[_EX, j, lane], extra[_EY, j, lane] = ex, ey
                    extra[_EA, j, lane], extra[_EC, j, lane] = along, cross
        u_applied[k] = actuator_step(u_cmd[k], times[k], act_onset, act_kind, act_value, act_effectiveness,
                                     act_held, act_is_held)
        for r in range(n_runs):
            if air and has_wind:
                drift[r, 0] += wind[k, r, 0, 0] * dt
                drift[r, 1] += wind[k, r, 0, 1] * dt
            for i in range(n_agents):
                lane = r * n_agents + i
                wx = wind[k, r, i, 0] if has_wind else 0.0
                wy = wind[k, r, i, 1] if has_wind else 0.0
                omega[lane] = _clip(u_applied[k, lane] / speed[lane], -rate_limit, rate_limit)
                if record_slot[k] >= 0:
                    j = record_slot[k]
                    extra[_OMEGA, j, lane], extra[_ALAT, j, lane] = omega[lane], omega[lane] * speed[lane]
                new_speed = _clip(speed_step(speed[lane], speed_cmd[lane], response, max_change), gp[6], gp[7])
                x[lane], y[lane], c[lane], s[lane] = unicycle_step(
                    x[lane], y[lane], c[lane], s[lane], 0.5 * (speed[lane] + new_speed), omega[lane], wx, wy, dt)
                psi[lane] += omega[lane] * dt
                speed[lane] = new_speed
                if i > 0 and not link[lane]:
                    _dead_reckon(known[lane], dt)
    if times.shape[0] > 0:
        for r in range(n_runs):
            _dead_reckon(info[r], dt)
            for i in range(1, n_agents):
                lane = r * n_agents + i
                if link[lane]:
                    known[lane] = info[r]
