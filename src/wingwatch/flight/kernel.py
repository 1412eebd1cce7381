"""The compiled time loop of the flight layer: one call per block of steps, all lanes.

A lane is one UAV of one run, ordered run-major (lane = r N + i, agent 0 of
each run is its leader), the order of :class:`wingwatch.actuators.ActuatorBank`.

Per step, for every lane: reference point (the planned path for a leader,
the slot for a follower), virtual target ahead of it, PNG command, speed
command; then the actuator model of eqs. 17-18 (the one shared
implementation), then the kinematics of eq. 1. Followers read the leader's
state from ``known`` (refreshed each step where ``link`` is True, predicted
by dead reckoning otherwise), so a communication model can withhold it.

Lanes also carry a flight mode (``MODES``): a UAV that has left the
formation flies its exit track, then to the ground station, then circles
it (docs/flight.md, section 8). When collision handling is on, a neighbour
pass per run and step (brute force for small formations, a uniform grid of
cells of size r_max otherwise) computes the eq. 22 rewards, the avoidance
shift of each follower's reference point and the contacts.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from wingwatch.actuators import actuator_step
from wingwatch.flight.collision import collision_reward
from wingwatch.flight.guidance import path_reference, png_acceleration
from wingwatch.flight.kinematics import rotation, slot_state, speed_step, unicycle_step

__all__ = ["fly_block", "EXTRA_VARIABLES", "COLLISION_VARIABLES", "GUIDANCE_PARAMETERS", "KNOWN_FIELDS",
           "ESCAPE_PARAMETERS", "COLLISION_PARAMETERS", "MODES"]

#: Per-step variables written by :func:`fly_block`, in the order of its ``extra`` output.
EXTRA_VARIABLES = {
    "pos_x": "m", "pos_y": "m", "heading": "rad", "speed": "m/s", "speed_cmd": "m/s",
    "turn_rate": "rad/s", "lateral_accel": "m/s^2",
    "slot_error_x": "m", "slot_error_y": "m", "slot_error_along": "m", "slot_error_cross": "m",
}
(_X, _Y, _PSI, _V, _VCMD, _OMEGA, _ALAT, _EX, _EY, _EA, _EC) = range(len(EXTRA_VARIABLES))

#: Extra variables written after ``EXTRA_VARIABLES`` when collision handling is on.
COLLISION_VARIABLES = {"reward": "1", "nearest_distance": "m"}
_REWARD, _NEAREST = len(EXTRA_VARIABLES), len(EXTRA_VARIABLES) + 1

#: Flight modes of a lane: in the formation, on the exit track, flying home, circling the ground station.
MODES = ("formation", "exit", "homing", "loiter")
_FORMATION, _EXIT, _HOMING, _LOITER = range(len(MODES))

#: Order of the escape parameters in the kernel's ``ep`` array.
ESCAPE_PARAMETERS = ("exit_speed", "exit_distance", "station_x", "station_y", "loiter_radius", "airspeed")

#: Order of the collision parameters in the kernel's ``cp`` array (contact distance = 2 radius).
COLLISION_PARAMETERS = ("enabled", "r_min", "r_desire", "r_max", "avoidance_gain", "contact_distance",
                        "search_distance")

#: Formations up to this size use the brute-force pair loop; larger ones the grid.
BRUTE_FORCE_AGENTS = 48

#: Columns of a lane's ``escape`` row: exit track start (forward, left) m, direction, start time s.
ESCAPE_FIELDS = ("start_forward", "start_left", "direction_forward", "direction_left", "start_time", "turn_side")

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
        inverse = 1.0 / slot_speed  # one division, not three: they dominate the step's cost
        ux, uy = rel_x * inverse, rel_y * inverse
        course_rate = (ux * say - uy * sax) * inverse  # turn rate of the slot's direction of motion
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
def _broadcast(out, row, leader, x, y, psi, c, s, speed, omega_filtered, vx, vy):
    """out[row]: the leader's state as broadcast to its followers (turn rate low-passed)."""
    out[row, 0], out[row, 1], out[row, 2], out[row, 3] = x[leader], y[leader], psi[leader], c[leader]
    out[row, 4], out[row, 5], out[row, 6], out[row, 7], out[row, 8] = (s[leader], speed[leader], omega_filtered,
                                                                       vx, vy)


@numba.njit(cache=True)
def _leader_fields(state, row):
    """x, y, cos psi, sin psi, speed, omega, vx, vy of the leader state ``state[row]`` (``KNOWN_FIELDS``).

    Read element by element: taking the row as an array view would cost a
    reference count per lane and step.
    """
    return (state[row, 0], state[row, 1], state[row, 3], state[row, 4], state[row, 5], state[row, 6],
            state[row, 7], state[row, 8])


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
def _is_contact(contacts, count, run, i, j):
    for k in range(count):
        if contacts[k, 0] == run and contacts[k, 1] == i and contacts[k, 2] == j:
            return True
    return False


@numba.njit(cache=True)
def _pair(a, b, base, run, t, x, y, cp, avoid, nearest, reward, contacts, n_prev, current, n_current,
          hit_index, hit_value, n_hits):
    """Reward, avoidance push and contact of lanes ``a`` and ``b`` of one run; returns the contact count."""
    dx, dy = x[a] - x[b], y[a] - y[b]
    d2 = dx * dx + dy * dy
    if d2 > cp[6] * cp[6]:
        return n_current
    d = math.sqrt(d2)
    if d <= cp[3]:
        value = collision_reward(d, cp[1], cp[2], cp[3])
        nearest[a], nearest[b] = min(nearest[a], d), min(nearest[b], d)
        reward[a], reward[b] = min(reward[a], value), min(reward[b], value)
        if value < 0.0 and d > 0.0:
            push = cp[4] * -value / d
            avoid[a, 0] += push * dx
            avoid[a, 1] += push * dy
            avoid[b, 0] -= push * dx
            avoid[b, 1] -= push * dy
    if d < cp[5]:
        i, j = min(a, b) - base, max(a, b) - base
        if n_current < current.shape[0]:
            current[n_current, 0], current[n_current, 1], current[n_current, 2] = run, i, j
        n_current += 1
        if not _is_contact(contacts, n_prev, run, i, j):
            k = n_hits[0]
            if k < hit_index.shape[0]:
                hit_index[k, 0], hit_index[k, 1], hit_index[k, 2] = run, i, j
                hit_value[k, 0], hit_value[k, 1] = t, d
            n_hits[0] = k + 1
    return n_current


@numba.njit(cache=True)
def _neighbour_pass(base, n, run, t, x, y, cp, avoid, nearest, reward, contacts, n_prev, current, n_current,
                    hit_index, hit_value, n_hits):
    """Visit every pair of one run's lanes closer than cp[6] once; returns the updated contact count."""
    for a in range(base, base + n):
        avoid[a, 0], avoid[a, 1], nearest[a], reward[a] = 0.0, 0.0, math.inf, 1.0
    if n <= BRUTE_FORCE_AGENTS:
        for a in range(base, base + n):
            for b in range(a + 1, base + n):
                n_current = _pair(a, b, base, run, t, x, y, cp, avoid, nearest, reward, contacts, n_prev,
                                  current, n_current, hit_index, hit_value, n_hits)
        return n_current
    h = cp[6]
    cx = np.empty(n, dtype=np.int64)
    cy = np.empty(n, dtype=np.int64)
    for a in range(n):
        cx[a] = int(math.floor(x[base + a] / h))
        cy[a] = int(math.floor(y[base + a] / h))
    x0, y0, y1 = cx.min(), cy.min(), cy.max()
    width = y1 - y0 + 1
    keys = (cx - x0) * width + (cy - y0)
    order = np.argsort(keys)
    sorted_keys = keys[order]
    for pos in range(n):
        a = order[pos]
        end = np.searchsorted(sorted_keys, sorted_keys[pos], side="right")
        for q in range(pos + 1, end):
            n_current = _pair(base + a, base + order[q], base, run, t, x, y, cp, avoid, nearest, reward,
                              contacts, n_prev, current, n_current, hit_index, hit_value, n_hits)
        for ddx, ddy in ((0, 1), (1, -1), (1, 0), (1, 1)):
            row = cy[a] + ddy
            if row < y0 or row > y1:
                continue
            key = (cx[a] + ddx - x0) * width + (row - y0)
            lo = np.searchsorted(sorted_keys, key, side="left")
            hi = np.searchsorted(sorted_keys, key, side="right")
            for q in range(lo, hi):
                n_current = _pair(base + a, base + order[q], base, run, t, x, y, cp, avoid, nearest, reward,
                                  contacts, n_prev, current, n_current, hit_index, hit_value, n_hits)
    return n_current


@numba.njit(cache=True)
def _exit_offset(row, ep, t):
    """Offset (forward, left) m on the exit track at time ``t`` and its rate (m/s), in the leader's frame."""
    travelled = min(ep[0] * (t - row[4]), ep[1])
    return row[0] + travelled * row[2], row[1] + travelled * row[3], ep[0] * row[2], ep[0] * row[3]


@numba.njit(cache=True)
def _home(loiter, side, x, y, c, s, speed, wx, wy, ep, gp):
    """PPN command toward the ground station, or toward a point one lookahead ahead on the loiter circle.

    The virtual target sits on the line of sight at most one lookahead away,
    so the command is as firm far from the station as near it (PPN toward a
    target R away commands N V^2 sin(sigma) / R, which fades with R). While
    the station is behind the UAV's beam, it turns at the limit to ``side``
    (+1 left, -1 right: away from the formation) instead of the shorter way.
    """
    rx, ry = ep[2] - x, ep[3] - y
    if loiter:
        angle = math.atan2(-ry, -rx) + gp[1] / ep[4]  # counter-clockwise round the station
        rx, ry = ep[2] + ep[4] * math.cos(angle) - x, ep[3] + ep[4] * math.sin(angle) - y
    vx, vy = speed * c + wx, speed * s + wy
    if not loiter and rx * vx + ry * vy < 0.0:
        return side * gp[9]
    distance = math.sqrt(rx * rx + ry * ry)
    if distance > gp[1]:
        rx, ry = rx * gp[1] / distance, ry * gp[1] / distance
    return png_acceleration(rx, ry, vx, vy, 0.0, 0.0, speed, gp[0], False)


@numba.njit(cache=True)
def _advance_mode(lane, t, x, y, mode, escape, ep):
    """Switch exit -> homing at the end of the exit track, homing -> loiter on reaching the circle; the new mode."""
    if mode[lane] == _EXIT and t >= escape[lane, 4] + ep[1] / ep[0]:
        mode[lane] = _HOMING
    if mode[lane] == _HOMING and (x[lane] - ep[2]) ** 2 + (y[lane] - ep[3]) ** 2 <= ep[4] * ep[4]:
        mode[lane] = _LOITER
    return mode[lane]


@numba.njit(cache=True)
def fly_block(times, dt, wind, has_wind, compensation, has_compensation,
              x, y, psi, c, s, speed, omega, omega_filtered, known, link, drift, slots, pending,
              mode, escape, ep, cp, avoid, nearest, reward, contacts, n_contacts, hit_index, hit_value, n_hits,
              path_kind, path_params, waypoints, arc, gp,
              act_onset, act_kind, act_value, act_effectiveness, act_held, act_is_held,
              u_cmd, u_applied, extra, record_slot):
    """Fly ``times.size`` steps of length ``dt`` for every lane, updating the state in place.

    Parameters
    ----------
    times : (K,) step start times (s).
    wind : (K, R, N, 2) or, for one wind shared by a run's UAVs, (K, R, 1, 2): wind velocity (m/s),
        read only when ``has_wind``.
    compensation : (R * N,) subtracted from the PNG command when ``has_compensation``.
    x, y, psi, c, s, speed, omega : (R * N,) lane states: position (m), heading
        (rad) with its cosine and sine, airspeed (m/s), turn rate (rad/s).
    omega_filtered : (R,) the leaders' low-passed turn rate (time constant
        ``leader_rate_filter``, 0: none), which they broadcast.
    known : (R * N, 9) leader state, columns ``KNOWN_FIELDS``, predicted by
        each lane that does not receive the broadcast (or whose leader has
        left); on return, every follower's row holds the prediction of the
        last broadcast to the next step, so a link cut between blocks starts from it.
    link : (R * N,) bool, whether the lane receives the leader's broadcast.
    drift : (R, 2) wind drift of an air-frame path (m).
    slots : (R * N, 2) slot of every lane (forward, left), m.
    pending : (R * N, 3) reassigned slot (forward, left) m and the time (s) it comes into force (inf: none).
    mode : (R * N,) int flight mode (``MODES``), updated in place.
    escape : (R * N, 6) exit track of every departed lane, columns ``ESCAPE_FIELDS``.
    ep, cp : escape and collision parameters (``ESCAPE_PARAMETERS``, ``COLLISION_PARAMETERS``).
    avoid, nearest, reward : (R * N, 2), (R * N,), (R * N,) work arrays of the neighbour pass.
    contacts, n_contacts : (C, 3) pairs (run, i, j) in contact at the last step and their count (1,).
    hit_index, hit_value, n_hits : new contacts (run, i, j), (t s, distance m) and their count (1,);
        the count keeps increasing past the buffer's capacity (the caller checks it).
    gp : guidance parameters in the order of ``GUIDANCE_PARAMETERS``.
    act_* : flat ActuatorBank arrays.
    u_cmd, u_applied : (K, R * N) outputs (m/s^2).
    extra : (len(EXTRA_VARIABLES) [+ 2], n_records, R * N) outputs (+ ``COLLISION_VARIABLES`` when on).
    record_slot : (K,) int, row of ``extra`` written at each step, -1 for none.
    """
    n_agents = slots.shape[0] // drift.shape[0]
    n_runs = drift.shape[0]
    lanes = n_runs * n_agents
    speed_cmd = np.empty(lanes)
    per_uav_wind = wind.shape[2] > 1
    accel_limit, rate_limit, air = gp[9], gp[10], gp[11] != 0.0
    filter_gain = 1.0 if gp[12] <= 0.0 else 1.0 - math.exp(-dt / gp[12])
    response, max_change = 1.0 - math.exp(-dt / gp[5]), gp[8] * dt
    info = np.empty((n_runs, len(KNOWN_FIELDS)))
    collisions = cp[0] != 0.0
    current = np.empty_like(contacts)
    for k in range(times.shape[0]):
        t = times[k]
        px, py, pvx, pvy, pax, pay = path_reference(t, path_kind, path_params, waypoints, arc)
        j = record_slot[k]
        n_current = 0
        for r in range(n_runs):
            leader = r * n_agents
            if collisions:
                n_current = _neighbour_pass(leader, n_agents, r, t, x, y, cp, avoid, nearest, reward, contacts,
                                            n_contacts[0], current, n_current, hit_index, hit_value, n_hits)
            wlx = wind[k, r, 0, 0] if has_wind else 0.0
            wly = wind[k, r, 0, 1] if has_wind else 0.0
            omega_filtered[r] += filter_gain * (omega[leader] - omega_filtered[r])
            _broadcast(info, r, leader, x, y, psi, c, s, speed, omega_filtered[r],
                       speed[leader] * c[leader] + wlx, speed[leader] * s[leader] + wly)
            for i in range(n_agents):
                lane = leader + i
                wx = wind[k, r, i if per_uav_wind else 0, 0] if has_wind else 0.0
                wy = wind[k, r, i if per_uav_wind else 0, 1] if has_wind else 0.0
                m = mode[lane]
                if m != _FORMATION and m != _LOITER:  # the test first: the rare write to mode costs 2x otherwise
                    m = _advance_mode(lane, t, x, y, mode, escape, ep)
                if t >= pending[lane, 2]:
                    slots[lane, 0], slots[lane, 1], pending[lane, 2] = pending[lane, 0], pending[lane, 1], math.inf
                ex, ey, along, cross = math.nan, math.nan, math.nan, math.nan
                if m >= _HOMING:
                    u = _home(m == _LOITER, escape[lane, 5], x[lane], y[lane], c[lane], s[lane], speed[lane], wx, wy, ep, gp)
                    v_cmd = _clip(ep[5], gp[6], gp[7])
                else:
                    if i == 0:
                        sx, sy, sax, say = px + drift[r, 0], py + drift[r, 1], pax, pay
                        fx, fy = (wlx, wly) if air else (0.0, 0.0)
                        svx, svy = pvx + fx, pvy + fy
                        if m == _EXIT:  # the exit track is fixed in the path's frame
                            of, ol, rf, rl = _exit_offset(escape[lane], ep, t)
                            norm = math.sqrt(pvx * pvx + pvy * pvy)
                            pc, ps = pvx / norm, pvy / norm
                            sx, sy = sx + of * pc - ol * ps, sy + of * ps + ol * pc
                            svx, svy = svx + rf * pc - rl * ps, svy + rf * ps + rl * pc
                    else:
                        if link[lane] and mode[leader] == _FORMATION:
                            lx, ly, lc, ls, lv, lw, lvx, lvy = _leader_fields(info, r)
                        else:
                            lx, ly, lc, ls, lv, lw, lvx, lvy = _leader_fields(known, lane)
                        of, ol, rf, rl = slots[lane, 0], slots[lane, 1], 0.0, 0.0
                        if m == _EXIT:
                            of, ol, rf, rl = _exit_offset(escape[lane], ep, t)
                        sx, sy, svx, svy, sax, say = slot_state(lx, ly, lc, ls, lv, lw, lvx, lvy, of, ol)
                        svx += rf * lc - rl * ls
                        svy += rf * ls + rl * lc
                        # the slot is carried by the air mass around the leader: its wind w_L
                        fx, fy = lvx - lv * lc, lvy - lv * ls
                        if collisions:
                            sx += avoid[lane, 0]
                            sy += avoid[lane, 1]
                    u, v_cmd, gx, gy, galong, gcross = _guide(sx, sy, svx, svy, sax, say, fx, fy, wx, wy,
                                                              x[lane], y[lane], c[lane], s[lane], speed[lane], gp)
                    if m == _FORMATION:
                        ex, ey, along, cross = gx, gy, galong, gcross
                if has_compensation:
                    u -= compensation[lane]
                limit = min(accel_limit, speed[lane] * rate_limit)
                u_cmd[k, lane] = _clip(u, -limit, limit)
                speed_cmd[lane] = v_cmd
                if j >= 0:
                    extra[_X, j, lane], extra[_Y, j, lane] = x[lane], y[lane]
                    extra[_PSI, j, lane], extra[_V, j, lane], extra[_VCMD, j, lane] = psi[lane], speed[lane], v_cmd
                    extra[_EX, j, lane], extra[_EY, j, lane] = ex, ey
                    extra[_EA, j, lane], extra[_EC, j, lane] = along, cross
                    if collisions:
                        extra[_REWARD, j, lane], extra[_NEAREST, j, lane] = reward[lane], nearest[lane]
        if collisions:
            n_contacts[0] = min(n_current, contacts.shape[0])
            contacts[:n_contacts[0]] = current[:n_contacts[0]]
        u_applied[k] = actuator_step(u_cmd[k], t, act_onset, act_kind, act_value, act_effectiveness,
                                     act_held, act_is_held)
        for r in range(n_runs):
            if air and has_wind:
                drift[r, 0] += wind[k, r, 0, 0] * dt
                drift[r, 1] += wind[k, r, 0, 1] * dt
            leader_in = mode[r * n_agents] == _FORMATION
            for i in range(n_agents):
                lane = r * n_agents + i
                wx = wind[k, r, i if per_uav_wind else 0, 0] if has_wind else 0.0
                wy = wind[k, r, i if per_uav_wind else 0, 1] if has_wind else 0.0
                omega[lane] = _clip(u_applied[k, lane] / speed[lane], -rate_limit, rate_limit)
                if j >= 0:
                    extra[_OMEGA, j, lane], extra[_ALAT, j, lane] = omega[lane], omega[lane] * speed[lane]
                new_speed = _clip(speed_step(speed[lane], speed_cmd[lane], response, max_change), gp[6], gp[7])
                x[lane], y[lane], c[lane], s[lane] = unicycle_step(
                    x[lane], y[lane], c[lane], s[lane], 0.5 * (speed[lane] + new_speed), omega[lane], wx, wy, dt)
                psi[lane] += omega[lane] * dt
                speed[lane] = new_speed
                if i > 0 and not (link[lane] and leader_in):
                    _dead_reckon(known[lane], dt)
    if times.shape[0] > 0:
        for r in range(n_runs):
            _dead_reckon(info[r], dt)
            leader_in = mode[r * n_agents] == _FORMATION
            for i in range(1, n_agents):
                lane = r * n_agents + i
                if link[lane] and leader_in:
                    known[lane] = info[r]
