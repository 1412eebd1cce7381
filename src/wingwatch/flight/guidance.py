"""Guidance: the PNG lateral acceleration (eq. 2) and the leader's planned path.

Proportional navigation
-----------------------
Pure proportional navigation (PPN) commands a lateral acceleration normal to
the UAV's velocity, proportional to its speed V and to the rotation rate of
the line of sight (LOS) to its target:

    u = N V lambda_dot.

With r = P_T - P the LOS vector (range R = |r|), v the UAV's ground
velocity and v_T the target's, the LOS rate is

    lambda_dot = (r x (v_T - v)) / R^2        (2-D cross product, counter-clockwise > 0).

For a stationary target, lambda_dot = |v| sin(sigma) / R with sigma the angle
from the velocity to the LOS, and u = N V^2 sin(sigma) / R: the paper's
eq. 2. (True PN, u = N V_c lambda_dot with the closing speed V_c, would give
an extra cos(sigma) there, so the paper's form identifies PPN.)

Two LOS rates are offered (``los_rate``):

- ``"own_motion"`` (default): the rate caused by the UAV's own motion,
  lambda_dot = -(r x v) / R^2, i.e. the paper's stationary-target form
  evaluated against the moving virtual target. Target motion enters through
  the geometry (the target runs ahead of the slot) and through the
  acceleration feedforward. This is the carrot-chasing law of Park, Deyst and
  How (AIAA GNC 2004, "A new nonlinear guidance logic for trajectory
  tracking") with N in place of their 2; it holds station (docs/flight.md).
- ``"relative"``: the true LOS rate including the target's velocity. It
  intercepts a moving point but has no restoring action once the UAV flies
  parallel to its slot at the same velocity (the LOS no longer rotates), so
  a lateral offset persists. Offered for comparison and for interception.

Leader path
-----------
The leader chases a reference point that moves along its planned path at the
nominal airspeed: a straight line, a constant-rate turn (straight until
``turn_start``) or a polyline of waypoints (optionally closed). With
``frame="air"`` the reference drifts with the wind the leader meets (a path
planned in the air mass, such as a loiter circle flown at constant bank).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Sequence

import math

import numba
import numpy as np

from wingwatch.errors import ScenarioError

__all__ = ["LeaderPath", "png_acceleration", "path_reference", "path_block", "PATH_CODES"]

#: Integer codes of the path kinds inside compiled kernels.
PATH_CODES = {"straight": 0, "turn": 0, "waypoints": 1}

#: The path kinds that use each field, and the field's value when unset (refused otherwise).
_PATH_FIELD_USES = {"start": (("straight", "turn"), (0.0, 0.0)), "heading_deg": (("straight", "turn"), 0.0),
                    "turn_rate_deg_s": (("turn",), 0.0), "turn_start": (("turn",), 0.0),
                    "waypoints": (("waypoints",), None), "loop": (("waypoints",), False)}


def _is_set(value, unset) -> bool:
    """Whether a path field differs from its unset value (sequences compared element by element)."""
    return value is not None if unset is None else np.ravel(value).tolist() != np.ravel(unset).tolist()


@numba.njit(cache=True, nogil=True)
def png_acceleration(rx, ry, vx, vy, tvx, tvy, speed, gain, relative):
    """PPN lateral acceleration u = N V lambda_dot (m/s^2, > 0 turns left).

    Parameters
    ----------
    rx, ry : float
        LOS vector from the UAV to its target (m).
    vx, vy : float
        The UAV's ground velocity (m/s).
    tvx, tvy : float
        The target's ground velocity (m/s); used only when ``relative``.
    speed : float
        The UAV's airspeed V (m/s).
    gain : float
        Navigation constant N.
    relative : bool
        True: LOS rate from the relative velocity; False: from the UAV's own motion.

    Returns
    -------
    float
        The command, 0 at zero range (where the LOS is undefined).

    Examples
    --------
    A UAV flying along +X at 20 m/s, target 100 m away at 30 degrees to the
    left of its velocity: u = N V^2 sin(30 deg) / R = 3 * 400 * 0.5 / 100.

    >>> r = 100.0
    >>> round(png_acceleration(r * math.cos(math.pi / 6), r * math.sin(math.pi / 6),
    ...                        20.0, 0.0, 0.0, 0.0, 20.0, 3.0, False), 12)
    6.0
    """
    range_sq = rx * rx + ry * ry
    if range_sq < 1e-18:
        return 0.0
    if relative:
        wx, wy = tvx - vx, tvy - vy
    else:
        wx, wy = -vx, -vy
    return gain * speed * (rx * wy - ry * wx) / range_sq


@numba.njit(cache=True, nogil=True)
def path_reference(t, kind, params, waypoints, arc):
    """Reference point of the leader's path at time ``t``.

    ``params`` = [x0, y0, heading0 (rad), speed, turn_rate (rad/s), turn_start (s), loop,
    cos heading0, sin heading0] (the last two computed once, not at every step);
    ``waypoints`` (P, 2) and their cumulative arc length ``arc`` (P + 1 values
    when closed) are used when ``kind`` is 1. An open polyline is extended
    along its last leg.

    Returns
    -------
    tuple of float
        Position (m), velocity (m/s) and acceleration (m/s^2): x, y, vx, vy, ax, ay.
    """
    speed = params[3]
    if kind == 0:
        heading, rate, t_turn, c0, s0 = params[2], params[4], params[5], params[7], params[8]
        if t <= t_turn or rate == 0.0:
            return params[0] + speed * t * c0, params[1] + speed * t * s0, speed * c0, speed * s0, 0.0, 0.0
        x1 = params[0] + speed * t_turn * c0
        y1 = params[1] + speed * t_turn * s0
        chi = heading + rate * (t - t_turn)
        radius = speed / rate
        c, s = math.cos(chi), math.sin(chi)
        return (x1 + radius * (s - s0), y1 + radius * (c0 - c),
                speed * c, speed * s, -speed * rate * s, speed * rate * c)
    n_points = waypoints.shape[0]
    total = arc[arc.shape[0] - 1]
    distance = speed * t
    closed = params[6] != 0.0
    if closed:
        distance = distance % total
    segment = arc.shape[0] - 2
    for j in range(arc.shape[0] - 1):
        if distance < arc[j + 1]:
            segment = j
            break
    a = waypoints[segment]
    b = waypoints[(segment + 1) % n_points]
    length = arc[segment + 1] - arc[segment]
    ux, uy = (b[0] - a[0]) / length, (b[1] - a[1]) / length
    along = distance - arc[segment]
    return a[0] + along * ux, a[1] + along * uy, speed * ux, speed * uy, 0.0, 0.0


@dataclass(frozen=True)
class LeaderPath:
    """The leader's planned path.

    Parameters
    ----------
    kind : {"straight", "turn", "waypoints"}
    speed : float
        Speed of the reference point along the path (m/s), > 0.
    start : (float, float)
        Start point (m) of a straight line or turn.
    heading_deg : float
        Initial course (deg from +X towards +Y).
    turn_rate_deg_s : float
        Rate of a constant-rate turn (deg/s, > 0 turns left); nonzero for ``turn``.
    turn_start : float
        Time (s) at which the turn begins; straight flight before.
    waypoints : sequence of (x, y), optional
        At least two points (m), consecutive ones distinct; ``kind="waypoints"``.
    loop : bool
        Close the polyline (fly back to the first waypoint and repeat).
    frame : {"ground", "air"}
        Whether the path is fixed to the ground or drifts with the leader's wind.

    Examples
    --------
    >>> path = LeaderPath("waypoints", speed=10.0, waypoints=[(0, 0), (100, 0), (100, 100)])
    >>> [round(v, 9) for v in path.reference(15.0)[:4]]
    [100.0, 50.0, 0.0, 10.0]
    """

    kind: Literal["straight", "turn", "waypoints"] = "straight"
    speed: float = 20.0
    start: tuple[float, float] = (0.0, 0.0)
    heading_deg: float = 0.0
    turn_rate_deg_s: float = 0.0
    turn_start: float = 0.0
    waypoints: Sequence[Sequence[float]] | None = None
    loop: bool = False
    frame: Literal["ground", "air"] = "ground"

    def __post_init__(self) -> None:
        if self.kind not in PATH_CODES:
            raise ScenarioError(f"leader path kind {self.kind!r} is unknown; use one of {list(PATH_CODES)}")
        if self.frame not in ("ground", "air"):
            raise ScenarioError(f"leader path frame must be 'ground' or 'air', got {self.frame!r}")
        if not (math.isfinite(self.speed) and self.speed > 0):
            raise ScenarioError(f"leader path speed must be > 0 m/s, got {self.speed}")
        if self.kind == "turn" and self.turn_rate_deg_s == 0:
            raise ScenarioError("leader path kind 'turn' needs a nonzero turn_rate_deg_s")
        if self.turn_start < 0:
            raise ScenarioError(f"leader path turn_start must be >= 0 s, got {self.turn_start}")
        unused = [name for name, (kinds, unset) in _PATH_FIELD_USES.items()
                  if self.kind not in kinds and _is_set(getattr(self, name), unset)]
        if unused:
            raise ScenarioError(f"leader path {', '.join(unused)} not used with kind {self.kind!r}; remove "
                                f"{'it' if len(unused) == 1 else 'them'} or choose another kind")
        if self.kind == "waypoints":
            self._check_waypoints()

    def _check_waypoints(self) -> None:
        if self.waypoints is None:
            raise ScenarioError("leader path kind 'waypoints' needs waypoints, a list of [x, y] points (m)")
        points = np.asarray(self.waypoints, dtype=float)
        if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] < 2:
            raise ScenarioError(f"leader path waypoints must be at least two [x, y] points, got shape {points.shape}")
        if not np.all(np.isfinite(points)):
            raise ScenarioError("leader path waypoints must be finite")
        ring = np.vstack([points, points[:1]]) if self.loop else points
        lengths = np.hypot(*np.diff(ring, axis=0).T)
        if np.any(lengths < 1e-6):
            j = int(np.argmax(lengths < 1e-6))
            raise ScenarioError(f"leader path waypoints {j} and {(j + 1) % len(points)} coincide")

    def kernel_arrays(self) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        """(kind code, params, waypoints (P, 2), cumulative arc length) for :func:`path_reference`."""
        heading = math.radians(self.heading_deg)
        params = np.array([self.start[0], self.start[1], heading, self.speed, math.radians(self.turn_rate_deg_s),
                           self.turn_start, float(self.loop), math.cos(heading), math.sin(heading)])
        if self.kind != "waypoints":
            return 0, params, np.zeros((1, 2)), np.zeros(1)
        points = np.ascontiguousarray(self.waypoints, dtype=float)
        ring = np.vstack([points, points[:1]]) if self.loop else points
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ring, axis=0).T))])
        return 1, params, points, arc

    def reference(self, t: float) -> tuple[float, float, float, float, float, float]:
        """Reference point at time ``t`` (s): x, y, vx, vy, ax, ay (ground frame, no wind drift)."""
        return path_reference(float(t), *self.kernel_arrays())


@numba.njit(cache=True, nogil=True)
def path_block(times, path_kind, path_params, waypoints, arc):
    """(K, 6) reference of the leader's path at each of ``times`` (K,) s: x, y (m), vx, vy (m/s), ax, ay (m/s^2);
    the path given as by :meth:`LeaderPath.kernel_arrays`."""
    out = np.empty((times.shape[0], 6))
    for k in range(times.shape[0]):
        out[k, 0], out[k, 1], out[k, 2], out[k, 3], out[k, 4], out[k, 5] = path_reference(
            times[k], path_kind, path_params, waypoints, arc)
    return out
