"""The compiled time loop of the flight layer: one call per block of steps, all lanes.

A lane is one UAV of one run, ordered run-major (lane = r N + i, agent 0 of
each run is its leader), the order of :class:`wingwatch.actuators.ActuatorBank`.

Per step, in phases over all lanes: the reference point of every lane (the
planned path for a leader, the slot for a follower; run by run, without
per-lane tests when the whole block flies in formation), then the virtual
target ahead of it, PNG command and speed command (one vectorised loop), the
actuator model of eqs. 17-18 (the one shared implementation), then the
kinematics of eq. 1 (one vectorised loop); each
lane's state and its work of the step are rows of one array, ``lane_data``
(rows documented below ``LANE_FIELDS``). Followers read the leader's
state from ``known`` (refreshed each step where ``link`` is True, predicted
by dead reckoning otherwise), so a communication model can withhold it.

Lanes also carry a flight mode (``MODES``): a UAV that has left the
formation flies its exit track, then to the ground station, then circles
it (docs/flight.md, section 8). When collision handling is on, one neighbour
pass per step over all runs (every pair of a small formation, the pairs in
the same or adjacent cells of a uniform grid of cell size r_max otherwise)
computes the eq. 22 rewards, the avoidance shift of each follower's
reference point and the contacts.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from wingwatch.actuators import actuator_step
from wingwatch.flight.collision import collision_reward
from wingwatch.flight.guidance import path_block, png_acceleration
from wingwatch.flight.kinematics import (SERIES_ANGLE, arc_step, rotation, slot_state, small_turn, speed_step,
                                         turn_factors)

__all__ = ["fly_block", "LANE_FIELDS", "LANE_ROWS", "COMPENSATION_ROW", "EXTRA_VARIABLES", "COLLISION_VARIABLES",
           "EXTRA_LONG_NAMES", "GUIDANCE_PARAMETERS", "KNOWN_FIELDS",
           "ESCAPE_PARAMETERS", "COLLISION_PARAMETERS", "MODES", "ESCAPE_FIELDS", "entry_offset"]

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

#: The long name of each variable of ``EXTRA_VARIABLES`` and ``COLLISION_VARIABLES`` (docs/flight.md section 10).
EXTRA_LONG_NAMES = {
    "pos_x": "ground position X (eq. 1)",
    "pos_y": "ground position Y (eq. 1)",
    "heading": "heading psi from +X towards +Y (continuous, not wrapped)",
    "speed": "airspeed V",
    "speed_cmd": "commanded airspeed",
    "turn_rate": "turn rate omega flown over the step",
    "lateral_accel": "lateral acceleration V omega flown over the step",
    "slot_error_x": "slot error e_F along X in ground axes (leader: path error)",
    "slot_error_y": "slot error e_F along Y in ground axes (leader: path error)",
    "slot_error_along": "slot error e_F along the slot's direction of motion",
    "slot_error_cross": "slot error e_F left of the slot's direction of motion",
    "reward": "least collision reward (eq. 22) over the neighbours",
    "nearest_distance": "distance to the nearest UAV within r_max (inf: none)",
}

#: Flight modes of a lane: in the formation, on the exit track, flying home, circling the ground station.
MODES = ("formation", "exit", "homing", "loiter")
_FORMATION, _EXIT, _HOMING, _LOITER = range(len(MODES))

#: Order of the escape parameters in the kernel's ``ep`` array.
ESCAPE_PARAMETERS = ("exit_speed", "exit_distance", "station_x", "station_y", "airspeed")

#: Order of the collision parameters in the kernel's ``cp`` array (contact distance = 2 radius).
COLLISION_PARAMETERS = ("enabled", "r_min", "r_desire", "r_max", "avoidance_gain", "contact_distance",
                        "search_distance")

#: Formations up to this size use the brute-force pair loop; larger ones the grid.
BRUTE_FORCE_AGENTS = 48

#: Columns of a lane's ``escape`` row: exit track start (forward, left) m, direction, start time s, the side
#: (+1 left, -1 right) homing turns to while its target is behind, the radius of the lane's loiter circle m, and
#: the time (s) it leaves the end of its exit track for home (it holds that end until then).
ESCAPE_FIELDS = ("start_forward", "start_left", "direction_forward", "direction_left", "start_time", "turn_side",
                 "loiter_radius", "release_time")

#: Order of the guidance and limit parameters in the kernel's ``gp`` array.
GUIDANCE_PARAMETERS = ("png_gain", "lookahead", "relative_los", "feedforward", "speed_gain",
                       "speed_time_constant", "min_speed", "max_speed", "max_longitudinal_accel",
                       "max_lateral_accel", "max_turn_rate", "air_frame_path", "leader_rate_filter")

#: Columns of the leader state known to each lane (ground velocity vx, vy).
KNOWN_FIELDS = ("x", "y", "psi", "cos_psi", "sin_psi", "speed", "omega", "vx", "vy")

#: Rows of the lane array ``lane_data`` of :func:`fly_block` that hold each lane's state (one column per lane).
LANE_FIELDS = ("x", "y", "psi", "cos_psi", "sin_psi", "speed", "omega")
_LX, _LY, _LPSI, _LC, _LS, _LV, _LW = range(len(LANE_FIELDS))

# The rows of lane_data after the state hold one step's work: the reference point each lane steers
# to (position m, ground velocity m/s, acceleration m/s^2), the velocity of the frame carrying it and
# the lane's wind (m/s); the limited PNG command (m/s^2), the speed command (m/s) and the slot error
# (x, y, along, cross; m); the compensation subtracted from the command and the applied command
# (m/s^2). One array, so that the compiled loops over lanes vectorise (a loop over many separate
# arrays needs more run-time aliasing checks than the compiler will insert) and a call passes one
# array (each array argument costs a reference count per call).
_SX, _SY, _SVX, _SVY, _SAX, _SAY, _FX, _FY, _WX, _WY = range(7, 17)
_U, _VCMD_ROW, _GX, _GY, _GA, _GC = range(17, 23)
_COMP, _APPLIED = 23, 24
#: Number of rows of ``lane_data``; the first ``len(LANE_FIELDS)`` are the state.
LANE_ROWS = 25
#: Row of ``lane_data`` holding the compensation (m/s^2) subtracted from each lane's PNG command.
COMPENSATION_ROW = _COMP


@numba.njit(cache=True, nogil=True)
def _clip(value, low, high):
    return min(max(value, low), high)


@numba.njit(cache=True, nogil=True)
def _motion_direction(rel_x, rel_y, c, s):
    """Unit direction (ux, uy) of a reference point moving at (rel_x, rel_y) m/s in its frame, and 1/speed (s/m).

    A point that does not move has the UAV's heading (c, s) as direction and
    0 as inverse speed. One division, not three: they dominate the step's cost.
    """
    speed = math.sqrt(rel_x * rel_x + rel_y * rel_y)
    if speed > 1e-9:
        inverse = 1.0 / speed
        return rel_x * inverse, rel_y * inverse, inverse
    return c, s, 0.0


@numba.njit(cache=True, nogil=True)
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
    ux, uy, inverse = _motion_direction(rel_x, rel_y, c, s)
    course_rate = (ux * say - uy * sax) * inverse  # turn rate of the slot's direction of motion
    vx, vy = speed * c + wx - fx, speed * s + wy - fy
    u = png_acceleration(sx + lookahead * ux - x, sy + lookahead * uy - y, vx, vy,
                         rel_x - lookahead * course_rate * uy, rel_y + lookahead * course_rate * ux,
                         speed, gp[0], gp[2] != 0.0)
    if gp[3] != 0.0:
        u += c * say - s * sax
    ex, ey, along, cross = _slot_error(sx, sy, ux, uy, x, y)
    airspeed_needed = math.sqrt((svx - wx) ** 2 + (svy - wy) ** 2)
    speed_cmd = _clip(airspeed_needed + gp[4] * along, gp[6], gp[7])
    return u, speed_cmd, ex, ey, along, cross


@numba.njit(cache=True, nogil=True)
def _slot_error(sx, sy, ux, uy, x, y):
    """Error (m) from a UAV at (x, y) to a reference point (sx, sy) moving along (ux, uy): ground x, y, along, left."""
    ex, ey = sx - x, sy - y
    return ex, ey, ex * ux + ey * uy, ey * ux - ex * uy


@numba.njit(cache=True, nogil=True)
def _true_slot_errors(lane_data, info, link, mode, slots, n_agents, collisions):
    """Slot errors e_F of eq. 1 against the slot of the leader's true state, for the followers whose guidance
    steered to another point: a leader predicted from its last broadcast (link lost) or a slot shifted to avoid
    a collision (every follower, with collision handling on).

    Followers of a departed leader keep the slot errors of their reference:
    they fly in formation on its predicted state, and the true position of a
    leader heading home is no formation's.
    """
    d = lane_data
    for r in range(info.shape[0]):
        leader = r * n_agents
        if mode[leader] != _FORMATION:
            continue
        lx, ly, lc, ls, lv, lw, lvx, lvy = _leader_fields(info, r)
        for lane in range(leader + 1, leader + n_agents):
            if mode[lane] != _FORMATION or (link[lane] and not collisions):
                continue
            sx, sy, svx, svy, _, _, fx, fy = _slot_reference(lx, ly, lc, ls, lv, lw, lvx, lvy,
                                                             slots[lane, 0], slots[lane, 1], 0.0, 0.0)
            ux, uy, _ = _motion_direction(svx - fx, svy - fy, d[_LC, lane], d[_LS, lane])
            d[_GX, lane], d[_GY, lane], d[_GA, lane], d[_GC, lane] = _slot_error(sx, sy, ux, uy, d[_LX, lane],
                                                                                 d[_LY, lane])


@numba.njit(cache=True, nogil=True)
def _broadcast(out, row, state, leader, omega_filtered, vx, vy):
    """out[row]: the state of lane ``leader`` of ``state``, as the leader broadcasts it (turn rate low-passed)."""
    out[row, 0], out[row, 1], out[row, 2] = state[_LX, leader], state[_LY, leader], state[_LPSI, leader]
    out[row, 3], out[row, 4], out[row, 5] = state[_LC, leader], state[_LS, leader], state[_LV, leader]
    out[row, 6], out[row, 7], out[row, 8] = omega_filtered, vx, vy


@numba.njit(cache=True, nogil=True)
def _leader_fields(state, row):
    """x, y, cos psi, sin psi, speed, omega, vx, vy of the leader state ``state[row]`` (``KNOWN_FIELDS``).

    Read element by element: taking the row as an array view would cost a
    reference count per lane and step.
    """
    return (state[row, 0], state[row, 1], state[row, 3], state[row, 4], state[row, 5], state[row, 6],
            state[row, 7], state[row, 8])


@numba.njit(cache=True, nogil=True)
def _slot_reference(lx, ly, lc, ls, lv, lw, lvx, lvy, forward, left, forward_rate, left_rate):
    """Reference of a follower: its slot (forward, left) m, moving at (forward_rate, left_rate) m/s, of a leader.

    (lx, ly, lc, ls, lv, lw, lvx, lvy): the leader state as the follower
    knows it (``KNOWN_FIELDS`` without psi). Returns the slot's position (m),
    ground velocity (m/s) and acceleration (m/s^2), and the velocity of the
    frame carrying it (m/s): the air mass around the leader, its wind w_L.
    """
    sx, sy, svx, svy, sax, say = slot_state(lx, ly, lc, ls, lv, lw, lvx, lvy, forward, left)
    svx += forward_rate * lc - left_rate * ls
    svy += forward_rate * ls + left_rate * lc
    return sx, sy, svx, svy, sax, say, lvx - lv * lc, lvy - lv * ls


@numba.njit(cache=True, nogil=True)
def _in_formation(mode, link, pending, n_agents, t_last):
    """Whether every lane flies in formation, every follower hears its leader and no slot changes by ``t_last``.

    Such a block needs none of the per-lane tests of the general reference
    pass (flight modes, dead reckoning, slot reassignment), and none of them
    can change inside a block: departures and link cuts come between blocks.
    """
    for lane in range(mode.shape[0]):
        if mode[lane] != _FORMATION or pending[lane, 2] <= t_last or not (link[lane] or lane % n_agents == 0):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _dead_reckon(state, dt):
    """Predict a leader state (columns ``KNOWN_FIELDS``) one step ahead at constant turn rate and speed."""
    ct, st = rotation(state[6] * dt)
    state[0] += state[7] * dt
    state[1] += state[8] * dt
    state[2] += state[6] * dt
    c, s, vx, vy = state[3], state[4], state[7], state[8]
    state[3], state[4] = c * ct - s * st, s * ct + c * st
    state[7], state[8] = vx * ct - vy * st, vy * ct + vx * st


@numba.njit(cache=True, nogil=True)
def _is_contact(contacts, count, run, i, j):
    for k in range(count):
        if contacts[k, 0] == run and contacts[k, 1] == i and contacts[k, 2] == j:
            return True
    return False


@numba.njit(cache=True, nogil=True)
def _with_room(pairs, count):
    """``pairs`` (K, 2), or a copy twice as long when it is full."""
    if count < pairs.shape[0]:
        return pairs
    grown = np.empty((2 * pairs.shape[0], 2), dtype=pairs.dtype)
    grown[:count] = pairs[:count]
    return grown


@numba.njit(cache=True, nogil=True)
def _grid_pairs(lane_data, base, n, h, pairs):
    """Candidate pairs (lanes) of one run's ``n`` lanes from ``base``: same or adjacent cells of size ``h``.

    Returns the count and the (possibly grown) buffer. Each pair once, in the
    order of the sorted cells, so that the results do not depend on the buffer.
    """
    cx = np.empty(n, dtype=np.int64)
    cy = np.empty(n, dtype=np.int64)
    for a in range(n):
        cx[a] = int(math.floor(lane_data[_LX, base + a] / h))
        cy[a] = int(math.floor(lane_data[_LY, base + a] / h))
    x0, y0, y1 = cx.min(), cy.min(), cy.max()
    width = y1 - y0 + 1
    keys = (cx - x0) * width + (cy - y0)
    order = np.argsort(keys)
    sorted_keys = keys[order]
    # the cells looked up from consecutive sorted lanes have non-decreasing keys, so each of the five
    # lookups (own cell, then (0, 1), (1, -1), (1, 0), (1, 1)) advances a cursor instead of a binary search
    lo = np.zeros(5, dtype=np.int64)
    hi = np.zeros(5, dtype=np.int64)
    count = 0
    for pos in range(n):
        a = order[pos]
        for look, (ddx, ddy) in enumerate(((0, 0), (0, 1), (1, -1), (1, 0), (1, 1))):
            row = cy[a] + ddy
            if row < y0 or row > y1:
                continue
            key = (cx[a] + ddx - x0) * width + (row - y0)
            while lo[look] < n and sorted_keys[lo[look]] < key:
                lo[look] += 1
            hi[look] = max(hi[look], lo[look])
            while hi[look] < n and sorted_keys[hi[look]] <= key:
                hi[look] += 1
            first = pos + 1 if look == 0 else lo[look]  # in the own cell, only the lanes after this one
            for q in range(first, hi[look]):
                pairs = _with_room(pairs, count)
                pairs[count, 0], pairs[count, 1] = base + a, base + order[q]
                count += 1
    return count, pairs


@numba.njit(cache=True, nogil=True)
def _neighbour_passes(n_runs, n_agents, t, lane_data, cp, avoid, nearest, reward, contacts, n_prev, current,
                      hit_index, hit_value, n_hits):
    """Rewards, avoidance pushes and contacts of every pair of UAVs of each run closer than cp[6].

    One call per step for all runs (a call costs a reference count per array
    argument, more than a pair's work). The candidate pairs of a run (all
    pairs up to ``BRUTE_FORCE_AGENTS``, else those in the same or adjacent
    grid cells) are listed first and evaluated in one loop. Returns the
    number of pairs in contact now (``current`` holds them up to its size).
    """
    d = lane_data
    r_min, r_desire, r_max, gain, contact, search = cp[1], cp[2], cp[3], cp[4], cp[5], cp[6]
    pairs = np.empty((max(64, 2 * n_agents), 2), dtype=np.int64)
    n_current = 0
    for run in range(n_runs):
        base = run * n_agents
        for a in range(base, base + n_agents):
            avoid[a, 0], avoid[a, 1], nearest[a], reward[a] = 0.0, 0.0, math.inf, 1.0
        if n_agents <= BRUTE_FORCE_AGENTS:
            count = 0
            for a in range(base, base + n_agents):
                for b in range(a + 1, base + n_agents):
                    pairs = _with_room(pairs, count)
                    pairs[count, 0], pairs[count, 1] = a, b
                    count += 1
        else:
            count, pairs = _grid_pairs(d, base, n_agents, search, pairs)
        for k in range(count):
            a, b = pairs[k, 0], pairs[k, 1]
            dx, dy = d[_LX, a] - d[_LX, b], d[_LY, a] - d[_LY, b]
            d2 = dx * dx + dy * dy
            if d2 > search * search:
                continue
            distance = math.sqrt(d2)
            if distance <= r_max:
                value = collision_reward(distance, r_min, r_desire, r_max)
                nearest[a], nearest[b] = min(nearest[a], distance), min(nearest[b], distance)
                reward[a], reward[b] = min(reward[a], value), min(reward[b], value)
                if value < 0.0 and distance > 0.0:
                    push = gain * -value / distance
                    avoid[a, 0] += push * dx
                    avoid[a, 1] += push * dy
                    avoid[b, 0] -= push * dx
                    avoid[b, 1] -= push * dy
            if distance < contact:
                i, j = min(a, b) - base, max(a, b) - base
                if n_current < current.shape[0]:
                    current[n_current, 0], current[n_current, 1], current[n_current, 2] = run, i, j
                n_current += 1
                if not _is_contact(contacts, n_prev, run, i, j):
                    h = n_hits[0]
                    if h < hit_index.shape[0]:
                        hit_index[h, 0], hit_index[h, 1], hit_index[h, 2] = run, i, j
                        hit_value[h, 0], hit_value[h, 1] = t, distance
                    n_hits[0] = h + 1
    return n_current


@numba.njit(cache=True, nogil=True)
def _exit_offset(row, ep, t):
    """Offset (forward, left) m on the exit track at time ``t`` and its rate (m/s), in the leader's frame."""
    travelled = min(ep[0] * (t - row[4]), ep[1])
    return row[0] + travelled * row[2], row[1] + travelled * row[3], ep[0] * row[2], ep[0] * row[3]


@numba.njit(cache=True, nogil=True)
def entry_offset(rx, ry, radius):
    """From a UAV to where it joins its loiter circle: the tangent point of the circle, flown counter-clockwise.

    (rx, ry): the station relative to the UAV (m), at range D > ``radius``
    (m). The tangent point lies a tangent length l = sqrt(D^2 - radius^2)
    away, at the angle asin(radius / D) to the right of the station
    (cos = l / D): a UAV flying straight to it joins the circle along it,
    without crossing the circles inside its own.
    """
    range_sq = rx * rx + ry * ry
    tangent = math.sqrt(range_sq - radius * radius)
    scale = tangent / range_sq
    return scale * (tangent * rx + radius * ry), scale * (tangent * ry - radius * rx)


@numba.njit(cache=True, nogil=True)
def _home(loiter, side, radius, x, y, c, s, speed, wx, wy, ep, gp):
    """PPN command toward the lane's loiter circle (``radius`` m round the station), or along it.

    Homing, the UAV flies to the tangent point of its circle
    (:func:`entry_offset`); loitering, it chases a point one lookahead ahead
    on it, counter-clockwise. Each departed UAV of a run has a circle of its
    own (docs/flight.md, section 8).

    The virtual target sits on the line of sight at most one lookahead away,
    so the command is as firm far from the station as near it (PPN toward a
    target R away commands N V^2 sin(sigma) / R, which fades with R). While
    the tangent point is behind the UAV's beam, it turns at the limit to ``side``
    (+1 left, -1 right: away from the formation) instead of the shorter way.
    """
    rx, ry = ep[2] - x, ep[3] - y
    if loiter:
        angle = math.atan2(-ry, -rx) + gp[1] / radius  # counter-clockwise round the station
        rx, ry = ep[2] + radius * math.cos(angle) - x, ep[3] + radius * math.sin(angle) - y
    else:
        rx, ry = entry_offset(rx, ry, radius)
    vx, vy = speed * c + wx, speed * s + wy
    if not loiter and rx * vx + ry * vy < 0.0:
        return side * gp[9]
    distance = math.sqrt(rx * rx + ry * ry)
    if distance > gp[1]:
        rx, ry = rx * gp[1] / distance, ry * gp[1] / distance
    return png_acceleration(rx, ry, vx, vy, 0.0, 0.0, speed, gp[0], False)


@numba.njit(cache=True, nogil=True)
def _advance_mode(lane, t, x, y, mode, escape, ep, lookahead):
    """Switch exit -> homing at the lane's release time (the end of its exit track, or later while the formation
    is in its way home: it holds the track's end till then), homing -> loiter near its circle; the new mode.

    Homing ends where the tangent point of the lane's circle is one
    ``lookahead`` (m) away or less, where the loiter target (one lookahead
    ahead on the circle) takes over from it.
    """
    if mode[lane] == _EXIT and t >= escape[lane, 7]:
        mode[lane] = _HOMING
    radius = escape[lane, 6]
    if (mode[lane] == _HOMING and
            (x[lane] - ep[2]) ** 2 + (y[lane] - ep[3]) ** 2 <= radius * radius + lookahead * lookahead):
        mode[lane] = _LOITER
    return mode[lane]


@numba.njit(cache=True, nogil=True)
def _limited(u, compensation, speed, accel_limit, rate_limit):
    """The command u less the compensation (m/s^2), within the acceleration and turn-rate limits."""
    u -= compensation
    limit = min(accel_limit, speed * rate_limit)
    return _clip(u, -limit, limit)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _guide_lanes(lane_data, guidance, accel_limit, rate_limit):
    """PNG and speed commands of every lane toward its reference, as if all flew in formation (vectorised).

    The few lanes off the formation mode are corrected afterwards (:func:`_off_formation`).
    """
    d = lane_data
    for lane in range(d.shape[1]):
        u, v_cmd, ex, ey, along, cross = _guide(
            d[_SX, lane], d[_SY, lane], d[_SVX, lane], d[_SVY, lane], d[_SAX, lane], d[_SAY, lane],
            d[_FX, lane], d[_FY, lane], d[_WX, lane], d[_WY, lane],
            d[_LX, lane], d[_LY, lane], d[_LC, lane], d[_LS, lane], d[_LV, lane], guidance)
        d[_U, lane] = _limited(u, d[_COMP, lane], d[_LV, lane], accel_limit, rate_limit)
        d[_VCMD_ROW, lane] = v_cmd
        d[_GX, lane], d[_GY, lane], d[_GA, lane], d[_GC, lane] = ex, ey, along, cross


@numba.njit(cache=True, nogil=True)
def _off_formation(lane, lane_data, mode, escape, ep, gp):
    """Correct the commands of a lane off the formation mode: no slot error; PPN home when homing or loitering."""
    d = lane_data
    d[_GX, lane], d[_GY, lane], d[_GA, lane], d[_GC, lane] = math.nan, math.nan, math.nan, math.nan
    m = mode[lane]
    if m >= _HOMING:
        u = _home(m == _LOITER, escape[lane, 5], escape[lane, 6], d[_LX, lane], d[_LY, lane], d[_LC, lane],
                  d[_LS, lane], d[_LV, lane], d[_WX, lane], d[_WY, lane], ep, gp)
        d[_U, lane] = _limited(u, d[_COMP, lane], d[_LV, lane], gp[9], gp[10])
        d[_VCMD_ROW, lane] = _clip(ep[4], gp[6], gp[7])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _turn_rate(lateral_accel, speed, rate_limit):
    """Turn rate (rad/s) of a coordinated turn, omega = a / V, within the limit."""
    return _clip(lateral_accel / speed, -rate_limit, rate_limit)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _fly(x, y, c, s, psi, speed, lateral_accel, speed_cmd, wind_x, wind_y, dt, limits, small_turns):
    """One UAV's state after one step (eq. 1 with wind) under ``lateral_accel`` (m/s^2).

    The turn rate omega = a / V within its limit (rad/s), the turn factors
    of the step's turn angle (``small_turns``: below ``SERIES_ANGLE``, by
    series, without a trigonometric call), then airspeed, position and
    heading. ``limits`` = (rate limit rad/s, speed response, largest speed
    change m/s per step, min speed, max speed m/s). Returns x, y (m), cos
    and sin of the heading, the heading (rad), the airspeed (m/s) and omega.
    """
    rate_limit, response, max_change, min_speed, max_speed = limits
    omega = _turn_rate(lateral_accel, speed, rate_limit)
    factors = small_turn(omega * dt) if small_turns else turn_factors(omega * dt)
    new_speed = _clip(speed_step(speed, speed_cmd, response, max_change), min_speed, max_speed)
    x, y, c, s = arc_step(x, y, c, s, 0.5 * (speed + new_speed), wind_x, wind_y, dt, factors)
    return x, y, c, s, psi + omega * dt, new_speed, omega


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _advance_lanes(lane_data, applied_row, dt, small_turns, limits):
    """Fly every lane one step (:func:`_fly`) under the lateral acceleration in row ``applied_row``, in one loop.

    When every turn angle is below ``SERIES_ANGLE`` (``small_turns``:
    |omega| <= the rate limit) the loop has no trigonometric call and
    vectorises. One copy of the loop per value of the flag: tested inside a
    single loop, the flag kept the compiler from vectorising it (1.4x the time).
    """
    d = lane_data
    if small_turns:
        for lane in range(d.shape[1]):
            (d[_LX, lane], d[_LY, lane], d[_LC, lane], d[_LS, lane], d[_LPSI, lane], d[_LV, lane],
             d[_LW, lane]) = _fly(d[_LX, lane], d[_LY, lane], d[_LC, lane], d[_LS, lane], d[_LPSI, lane],
                                  d[_LV, lane], d[applied_row, lane], d[_VCMD_ROW, lane], d[_WX, lane], d[_WY, lane],
                                  dt, limits, True)
    else:
        for lane in range(d.shape[1]):
            (d[_LX, lane], d[_LY, lane], d[_LC, lane], d[_LS, lane], d[_LPSI, lane], d[_LV, lane],
             d[_LW, lane]) = _fly(d[_LX, lane], d[_LY, lane], d[_LC, lane], d[_LS, lane], d[_LPSI, lane],
                                  d[_LV, lane], d[applied_row, lane], d[_VCMD_ROW, lane], d[_WX, lane], d[_WY, lane],
                                  dt, limits, False)


@numba.njit(cache=True, nogil=True)
def _record(extra, j, lane_data, collisions, reward, nearest):
    """Write the extra variables sampled at the step's start into record ``j``."""
    d = lane_data
    for lane in range(d.shape[1]):
        extra[_X, j, lane], extra[_Y, j, lane] = d[_LX, lane], d[_LY, lane]
        extra[_PSI, j, lane], extra[_V, j, lane] = d[_LPSI, lane], d[_LV, lane]
        extra[_VCMD, j, lane] = d[_VCMD_ROW, lane]
        extra[_EX, j, lane], extra[_EY, j, lane] = d[_GX, lane], d[_GY, lane]
        extra[_EA, j, lane], extra[_EC, j, lane] = d[_GA, lane], d[_GC, lane]
        if collisions:
            extra[_REWARD, j, lane], extra[_NEAREST, j, lane] = reward[lane], nearest[lane]


@numba.njit(cache=True, nogil=True)
def _exit_reference(sx, sy, svx, svy, pvx, pvy, offset):
    """A reference point moved by ``offset`` (forward, left m, and their rates m/s) in the frame of (pvx, pvy)."""
    of, ol, rf, rl = offset
    norm = math.sqrt(pvx * pvx + pvy * pvy)
    pc, ps = pvx / norm, pvy / norm
    return sx + of * pc - ol * ps, sy + of * ps + ol * pc, svx + rf * pc - rl * ps, svy + rf * ps + rl * pc


@numba.njit(cache=True, nogil=True)
def fly_block(times, dt, wind, has_wind, lane_data, omega_filtered, known, link, drift, slots, pending,
              mode, escape, ep, cp, avoid, nearest, reward, contacts, n_contacts, hit_index, hit_value, n_hits,
              path_kind, path_params, waypoints, arc, gp, actuator_failures,
              act_onset, act_kind, act_value, act_effectiveness, act_held, act_is_held,
              u_cmd, u_applied, extra, record_slot):
    """Fly ``times.size`` steps of length ``dt`` for every lane, updating the state in place.

    Each step runs in phases: the reference of every lane (run by run:
    leader broadcast, flight modes, slots; written here rather than in a
    function because a call costs a reference count per array argument; when
    every UAV flies in formation and hears its leader for the whole block,
    a loop over a run's followers without the per-lane tests), the commands (one vectorised loop, then the lanes off the
    formation mode), the actuator model, turn rates and kinematics
    (vectorised loops), then the dead reckoning of followers cut off from
    their leader.

    Parameters
    ----------
    times : (K,) step start times (s).
    wind : (K, R, N, 2) or, for one wind shared by a run's UAVs, (K, R, 1, 2): wind velocity (m/s),
        read only when ``has_wind``.
    lane_data : (LANE_ROWS, R * N) the lane states (rows ``LANE_FIELDS``: position m, heading rad with
        its cosine and sine, airspeed m/s, turn rate rad/s), the compensation subtracted from the PNG
        command (row ``COMPENSATION_ROW``, m/s^2) and the step's work rows.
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
    escape : (R * N, 8) exit track and loiter circle of every departed lane, columns ``ESCAPE_FIELDS``.
    ep, cp : escape and collision parameters (``ESCAPE_PARAMETERS``, ``COLLISION_PARAMETERS``).
    avoid, nearest, reward : (R * N, 2), (R * N,), (R * N,) work arrays of the neighbour pass.
    contacts, n_contacts : (C, 3) pairs (run, i, j) in contact at the last step and their count (1,).
    hit_index, hit_value, n_hits : new contacts (run, i, j), (t s, distance m) and their count (1,);
        the count keeps increasing past the buffer's capacity (the caller checks it).
    gp : guidance parameters in the order of ``GUIDANCE_PARAMETERS``.
    actuator_failures : bool, whether any lane has an actuator failure (else applied = commanded).
    act_* : flat ActuatorBank arrays.
    u_cmd, u_applied : (K, R * N) outputs (m/s^2).
    extra : (len(EXTRA_VARIABLES) [+ 2], n_records, R * N) outputs (+ ``COLLISION_VARIABLES`` when on).
    record_slot : (K,) int, row of ``extra`` written at each step, -1 for none.
    """
    d = lane_data
    n_runs = drift.shape[0]
    n_agents = slots.shape[0] // n_runs
    per_uav_wind = wind.shape[2] > 1
    accel_limit, rate_limit, air = gp[9], gp[10], gp[11] != 0.0
    guidance = (gp[0], gp[1], gp[2], gp[3], gp[4], gp[5], gp[6], gp[7])
    filter_gain = 1.0 if gp[12] <= 0.0 else 1.0 - math.exp(-dt / gp[12])
    response, max_change = 1.0 - math.exp(-dt / gp[5]), gp[8] * dt
    small_turns = rate_limit * dt < SERIES_ANGLE  # |omega| <= rate_limit
    flight_limits = (rate_limit, response, max_change, gp[6], gp[7])
    applied_row = _APPLIED if actuator_failures else _U  # the lateral acceleration actually flown
    info = np.empty((n_runs, len(KNOWN_FIELDS)))
    special = np.empty(d.shape[1], dtype=np.int64)  # lanes off the formation mode at this step
    reckoning = np.empty(d.shape[1], dtype=np.int64)  # followers predicting their leader's state
    collisions = cp[0] != 0.0
    current = np.empty_like(contacts)
    path = path_block(times, path_kind, path_params, waypoints, arc)
    in_formation = times.shape[0] > 0 and _in_formation(mode, link, pending, n_agents, times[-1])
    for k in range(times.shape[0]):
        t = times[k]
        px, py, pvx, pvy, pax, pay = path[k, 0], path[k, 1], path[k, 2], path[k, 3], path[k, 4], path[k, 5]
        n_special, n_reckoning, n_current = 0, 0, 0
        if collisions:
            n_current = _neighbour_passes(n_runs, n_agents, t, d, cp, avoid, nearest, reward, contacts, n_contacts[0],
                                          current, hit_index, hit_value, n_hits)
        for r in range(n_runs):
            leader = r * n_agents
            wlx = wind[k, r, 0, 0] if has_wind else 0.0
            wly = wind[k, r, 0, 1] if has_wind else 0.0
            omega_filtered[r] += filter_gain * (d[_LW, leader] - omega_filtered[r])
            _broadcast(info, r, d, leader, omega_filtered[r],
                       d[_LV, leader] * d[_LC, leader] + wlx, d[_LV, leader] * d[_LS, leader] + wly)
            leader_in = mode[leader] == _FORMATION
            if in_formation:  # the common case: no per-lane tests of modes, links and slot changes
                fx, fy = (wlx, wly) if air else (0.0, 0.0)
                d[_WX, leader], d[_WY, leader] = wlx, wly
                d[_SX, leader], d[_SY, leader] = px + drift[r, 0], py + drift[r, 1]
                d[_SVX, leader], d[_SVY, leader], d[_SAX, leader], d[_SAY, leader] = pvx + fx, pvy + fy, pax, pay
                d[_FX, leader], d[_FY, leader] = fx, fy
                lx, ly, lc, ls, lv, lw, lvx, lvy = _leader_fields(info, r)
                base = np.uint64(leader)  # unsigned bounds: signed ones keep numba's negative-index test
                for lane in range(base + np.uint64(1), base + np.uint64(n_agents)):
                    d[_WX, lane] = wind[k, r, lane - base, 0] if per_uav_wind else wlx
                    d[_WY, lane] = wind[k, r, lane - base, 1] if per_uav_wind else wly
                    sx, sy, svx, svy, sax, say, fx, fy = _slot_reference(lx, ly, lc, ls, lv, lw, lvx, lvy,
                                                                         slots[lane, 0], slots[lane, 1], 0.0, 0.0)
                    if collisions:
                        sx += avoid[lane, 0]
                        sy += avoid[lane, 1]
                    d[_SX, lane], d[_SY, lane], d[_SVX, lane], d[_SVY, lane] = sx, sy, svx, svy
                    d[_SAX, lane], d[_SAY, lane], d[_FX, lane], d[_FY, lane] = sax, say, fx, fy
                continue
            for i in range(n_agents):
                lane = leader + i
                d[_WX, lane] = wind[k, r, i if per_uav_wind else 0, 0] if has_wind else 0.0
                d[_WY, lane] = wind[k, r, i if per_uav_wind else 0, 1] if has_wind else 0.0
                m = mode[lane]
                if m != _FORMATION and m != _LOITER:  # the test first: the rare write to mode costs 2x otherwise
                    m = _advance_mode(lane, t, d[_LX], d[_LY], mode, escape, ep, gp[1])
                    leader_in = mode[leader] == _FORMATION
                if t >= pending[lane, 2]:
                    slots[lane, 0], slots[lane, 1], pending[lane, 2] = pending[lane, 0], pending[lane, 1], math.inf
                if m != _FORMATION:
                    special[n_special] = lane
                    n_special += 1
                if i > 0 and not (link[lane] and leader_in):
                    reckoning[n_reckoning] = lane
                    n_reckoning += 1
                if m >= _HOMING:
                    continue
                if i == 0:
                    fx, fy = (wlx, wly) if air else (0.0, 0.0)
                    sx, sy, svx, svy, sax, say = px + drift[r, 0], py + drift[r, 1], pvx + fx, pvy + fy, pax, pay
                    if m == _EXIT:  # the exit track is fixed in the path's frame
                        offset = _exit_offset(escape[lane], ep, t)
                        sx, sy, svx, svy = _exit_reference(sx, sy, svx, svy, pvx, pvy, offset)
                else:
                    if link[lane] and leader_in:
                        lx, ly, lc, ls, lv, lw, lvx, lvy = _leader_fields(info, r)
                    else:
                        lx, ly, lc, ls, lv, lw, lvx, lvy = _leader_fields(known, lane)
                    of, ol, rf, rl = slots[lane, 0], slots[lane, 1], 0.0, 0.0
                    if m == _EXIT:
                        of, ol, rf, rl = _exit_offset(escape[lane], ep, t)
                    sx, sy, svx, svy, sax, say, fx, fy = _slot_reference(lx, ly, lc, ls, lv, lw, lvx, lvy,
                                                                         of, ol, rf, rl)
                    if collisions:
                        sx += avoid[lane, 0]
                        sy += avoid[lane, 1]
                d[_SX, lane], d[_SY, lane], d[_SVX, lane], d[_SVY, lane] = sx, sy, svx, svy
                d[_SAX, lane], d[_SAY, lane], d[_FX, lane], d[_FY, lane] = sax, say, fx, fy
        _guide_lanes(d, guidance, accel_limit, rate_limit)
        for q in range(n_special):
            _off_formation(special[q], d, mode, escape, ep, gp)
        j = record_slot[k]
        if j >= 0:
            if collisions or not in_formation:
                _true_slot_errors(d, info, link, mode, slots, n_agents, collisions)
            _record(extra, j, d, collisions, reward, nearest)
        if collisions:
            n_contacts[0] = min(n_current, contacts.shape[0])
            contacts[:n_contacts[0]] = current[:n_contacts[0]]
        if actuator_failures:
            actuator_step(d[_U], t, act_onset, act_kind, act_value, act_effectiveness, act_held, act_is_held,
                          d[_APPLIED])
        for lane in range(d.shape[1]):  # a loop, not u_cmd[k] = d[_U]: slices cost a reference count each
            u_cmd[k, lane], u_applied[k, lane] = d[_U, lane], d[applied_row, lane]
        if air and has_wind:
            for r in range(n_runs):
                drift[r, 0] += wind[k, r, 0, 0] * dt
                drift[r, 1] += wind[k, r, 0, 1] * dt
        if j >= 0:  # the turn rate flown over the step, before the kinematics update the speed
            for lane in range(d.shape[1]):
                omega = _turn_rate(d[applied_row, lane], d[_LV, lane], rate_limit)
                extra[_OMEGA, j, lane], extra[_ALAT, j, lane] = omega, omega * d[_LV, lane]
        _advance_lanes(d, applied_row, dt, small_turns, flight_limits)
        for q in range(n_reckoning):
            _dead_reckon(known[reckoning[q]], dt)
    if times.shape[0] > 0:
        for r in range(n_runs):
            _dead_reckon(info[r], dt)
            leader_in = mode[r * n_agents] == _FORMATION
            for i in range(1, n_agents):
                lane = r * n_agents + i
                if link[lane] and leader_in:
                    known[lane] = info[r]
