"""FormationFlight: the formation's PNG guidance as the control source of eq. 3.

The command u_cmd that the PNG law (eq. 2) computes for UAV i is the input
u_i of its linearized model (eq. 3), as in the paper; the estimator is told
u_cmd. The actuator model (eqs. 17-18) turns it into u_applied, the lateral
acceleration the airframe delivers, which is both the u_i the linear plant
receives and the acceleration flown by the planar kinematics of eq. 1. See
docs/flight.md for what the two layers' states mean.

The simulator calls :meth:`FormationFlight.depart` when a UAV leaves the
formation (escape manoeuvre to the ground station, slots reassigned among
the others) and, through the collision supervisor,
:meth:`FormationFlight.pop_collisions` for the contacts detected since the
last call.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from wingwatch.actuators import ActuatorBank
from wingwatch.errors import ScenarioError, SimulationError, WingwatchWarning, caller_stacklevel
from wingwatch.flight.config import FlightConfig, PathWind
from wingwatch.flight.formation import assign_slots, nearest_neighbours, slot_offsets
from wingwatch.flight.guidance import path_block
from wingwatch.flight.kernel import (COLLISION_VARIABLES, COMPENSATION_ROW, ESCAPE_FIELDS, EXTRA_LONG_NAMES,
                                     EXTRA_VARIABLES, LANE_FIELDS, LANE_ROWS, MODES, entry_offset, fly_block)
from wingwatch.inputs import FORMATION_NEEDS_THE_LEADER, ControlBlock, ControlSource
from wingwatch.values import first_non_finite

__all__ = ["FormationFlight", "CollisionGeometryWarning", "StillAirCheckWarning", "warn_of_collision_geometry"]

_NO_WIND = np.zeros((1, 1, 1, 2))
_FORMATION, _EXIT = MODES.index("formation"), MODES.index("exit")
#: Step (s) of the predicted positions that decide when a departed UAV leaves its exit track for home.
RELEASE_STEP = 0.2
#: How far ahead (s) those predictions look when no run duration is known (the flight used without a Simulation).
RELEASE_HORIZON = 600.0


class FormationFlight(ControlSource):
    """Leader-follower formation flown by PNG guidance, all runs and agents in one kernel.

    Parameters
    ----------
    config : FlightConfig
        Validated flight parameters.
    n_agents : int
        Number of UAVs, leader (agent 0) included.

    Attributes
    ----------
    offsets : ndarray, shape (n_agents, 2)
        Slot of every agent at the start, in the leader's frame (forward, left), m.
    slots : ndarray, shape (n_runs, n_agents, 2)
        Slot of every agent in each run now (changed by :meth:`depart`); a view.
    extra_variables : dict
        Per-step flight variables in :attr:`ControlBlock.extra` and their
        units; ``reward`` and ``nearest_distance`` are added when collision
        handling is enabled; ``extra_long_names`` describes them.
    leader_link : ndarray of bool, shape (n_runs, n_agents)
        Whether each follower receives the leader's state; set entries to
        False between blocks to make a follower dead-reckon its last known
        leader state (for communication failures). All True after :meth:`reset`.

    Examples
    --------
    >>> from wingwatch.actuators import ActuatorBank
    >>> flight = FlightConfig().build(4)
    >>> flight.reset(1, 4, 1, ActuatorBank({}, 1, 4, 1), [np.random.default_rng(0)])
    >>> block = flight.advance(np.arange(100) * 0.01, 0.01, None)
    >>> block.u_cmd.shape, block.extra["pos_x"].shape
    ((100, 1, 4, 1), (100, 1, 4))
    """

    #: Largest number of new contacts one block can report (beyond it the block fails loudly).
    contact_capacity = 4096

    leader_required = FORMATION_NEEDS_THE_LEADER

    def __init__(self, config: FlightConfig, n_agents: int) -> None:
        self.config = config
        self.n_agents = n_agents
        self.offsets = np.ascontiguousarray(config.formation.offsets_for(n_agents))
        config.refuse_unflyable_slots(self.offsets)
        self._speeds_checked = False  # the airspeed limits are warned of once: in the wind (check_wind), or at reset
        self._duration = math.inf  # of the run, given by check_wind; bounds the predictions of _release_time
        collision = config.collision
        self.extra_variables = dict(EXTRA_VARIABLES)
        if collision.enabled:
            self.extra_variables.update(COLLISION_VARIABLES)
            _check_slot_spacing(self.offsets, collision.r_desire, collision.avoidance_gain)
        self.extra_long_names = {name: EXTRA_LONG_NAMES[name] for name in self.extra_variables}
        self._cp = np.array([float(collision.enabled), collision.r_min, collision.r_desire, collision.r_max,
                             collision.avoidance_gain, 2.0 * collision.radius,
                             max(collision.r_max, 2.0 * collision.radius)])
        self._initial_offsets = np.asarray(config.initial_offset, dtype=float)
        if config.initial_offsets is not None:
            if len(config.initial_offsets) != n_agents - 1:
                raise ScenarioError(f"flight.initial_offsets has {len(config.initial_offsets)} entries; the "
                                    f"formation has {n_agents - 1} followers")
            self._initial_offsets = np.asarray(config.initial_offsets, dtype=float).reshape(-1, 2)
        if collision.enabled:
            warn_of_collision_geometry(collision, self.start_offsets())
        escape = config.escape
        self._ep = np.array([escape.speed, escape.distance, *config.ground_station, config.airspeed])
        self.path = config.path()
        self._path_arrays = self.path.kernel_arrays()
        self._gp = np.array([
            config.png_gain, config.lookahead, float(config.los_rate == "relative"), float(config.feedforward),
            config.speed_gain, config.speed_time_constant, config.min_speed, config.max_speed,
            config.max_longitudinal_accel, config.max_lateral_accel, config.max_turn_rate,
            float(self.path.frame == "air"), config.leader_rate_filter,
        ])

    def start_offsets(self) -> np.ndarray:
        """(n_agents, 2) where every UAV starts in the leader's frame (forward, left), m, before the random
        ``initial_position_spread``: the leader on its path, each follower at its slot plus its initial offset."""
        return np.vstack([np.zeros((1, 2)), self.offsets[1:] + self._initial_offsets])

    # ------------------------------------------------------------------
    def check_wind(self, wind, duration: float) -> None:
        """Check the slots again in the steady wind of ``wind`` (a :class:`~wingwatch.signals.WindField` or None)
        over a run of ``duration`` (s): refuse a slot beyond ``max_lateral_accel`` anywhere round the turn, warn
        of one beyond the airspeed limits on any part of the path flown (:meth:`FlightConfig.check_slots`, with
        :meth:`path_wind`), in one warning per limit that names the worst case, in wind or in still air.
        """
        self._speeds_checked = True
        self._duration = float(duration)
        self.config.check_slots(self.offsets, self.path_wind(wind, duration))

    def path_wind(self, wind, duration: float) -> PathWind | None:
        """The steady wind of ``wind`` (a :class:`~wingwatch.signals.WindField` or None) over each part of the
        leader's path (:meth:`FlightConfig.path_parts`) flown before ``duration`` (s); None for still air.

        The wind's :meth:`~wingwatch.signals.WindField.steady_speed` over the
        span each part is flown gives it, gusts left out; a part first flown
        at or after the end is not flown (0), and an air-frame path drifts
        with the wind (None). A wind model without ``steady_speed`` is warned
        of (:class:`StillAirCheckWarning`) and the path checked in still air.
        """
        if wind is None or self.config.leader_path.frame == "air":
            return None
        parts = self.config.path_parts()
        speeds = [wind.steady_speed(part.start, min(part.end, duration)) if part.start < duration else 0.0
                  for part in parts]
        if None in speeds:
            name = type(wind).__name__
            warnings.warn(f"{name} gives no steady_speed, so the slots of the leader's path were checked against "
                          "the flight limits (max_lateral_accel, min_speed, max_speed) in still air only; define "
                          f"{name}.steady_speed(start, end), a bound on the size of its steady wind (m/s) from start "
                          "to end (s), to have them checked in its wind", StillAirCheckWarning,
                          stacklevel=caller_stacklevel())
            return None
        return PathWind(tuple(speeds), wind.direction_deg, not wind.shared)

    def check_formation(self, n_agents: int, n_inputs: int) -> None:
        """Refuse a formation of another size than the flight layer's, or a model with other than one input."""
        if n_agents != self.n_agents:
            raise ScenarioError(f"the flight layer was built for {self.n_agents} UAVs; the simulation has {n_agents}")
        if n_inputs != 1:
            raise ScenarioError(f"the flight layer produces one input (lateral acceleration, m/s^2); "
                                f"the model has {n_inputs} inputs")

    def reset(self, n_runs: int, n_agents: int, n_inputs: int, actuators: ActuatorBank,
              rngs: list[np.random.Generator]) -> None:
        """Place every UAV at its start (followers at slot + initial offset) for a batch of ``n_runs`` runs."""
        self.check_formation(n_agents, n_inputs)
        if not self._speeds_checked:
            self._speeds_checked = True
            self.config.check_slots(self.offsets)
        if actuators.shape != (n_runs, n_agents, n_inputs):
            raise ScenarioError(f"actuator bank has shape {actuators.shape}, expected {(n_runs, n_agents, n_inputs)}")
        if len(rngs) != n_runs:
            raise ScenarioError(f"need one random generator per run: got {len(rngs)} for {n_runs} runs")
        self.n_runs = n_runs
        self._actuators, self._actuator_lanes = actuators, actuators.flat()
        lanes = n_runs * n_agents
        self._drift = np.zeros((n_runs, 2))
        self._link = np.ones(lanes, dtype=np.bool_)
        x, y, psi = self._place(rngs)
        # the kernel keeps each lane's state and its work of a step in the rows of one array;
        # the named state rows are views of it
        self._lanes = np.zeros((LANE_ROWS, lanes))
        self._lanes[:len(LANE_FIELDS)] = [x, y, psi, np.cos(psi), np.sin(psi), np.full(lanes, self.config.airspeed),
                                          np.zeros(lanes)]
        self._x, self._y, self._psi, self._c, self._s, self._speed, self._omega = self._lanes[:len(LANE_FIELDS)]
        self._omega_filtered = np.zeros(n_runs)
        leader = np.arange(0, lanes, n_agents).repeat(n_agents)
        self._slots = np.ascontiguousarray(np.tile(self.offsets, (n_runs, 1)))
        self._pending = np.zeros((lanes, 3))
        self._pending[:, 2] = np.inf
        self._mode = np.zeros(lanes, dtype=np.int64)
        self._escape = np.zeros((lanes, len(ESCAPE_FIELDS)))
        self._avoid, self._nearest, self._reward = np.zeros((lanes, 2)), np.zeros(lanes), np.zeros(lanes)
        capacity = self.contact_capacity
        self._contacts, self._n_contacts = np.zeros((capacity, 3), dtype=np.int64), np.zeros(1, dtype=np.int64)
        self._hit_index, self._hit_value = np.zeros((capacity, 3), dtype=np.int64), np.zeros((capacity, 2))
        self._n_hits = np.zeros(1, dtype=np.int64)
        self._collisions: list[tuple[float, int, int, int, float]] = []
        self._known = np.column_stack([
            self._x[leader], self._y[leader], self._psi[leader], self._c[leader], self._s[leader],
            self._speed[leader], self._omega[leader],
            self._speed[leader] * self._c[leader], self._speed[leader] * self._s[leader]])

    @property
    def leader_link(self) -> np.ndarray:
        return self._link.reshape(self.n_runs, self.n_agents)

    @property
    def slots(self) -> np.ndarray:
        return self._slots.reshape(self.n_runs, self.n_agents, 2)

    @property
    def modes(self) -> np.ndarray:
        """(n_runs, n_agents) flight mode names: formation, exit, homing or loiter."""
        return np.asarray(MODES)[self._mode.reshape(self.n_runs, self.n_agents)]

    @property
    def departed(self) -> np.ndarray:
        """(n_runs, n_agents) bool: which UAVs have left the formation."""
        return self._mode.reshape(self.n_runs, self.n_agents) != 0

    # ------------------------------------------------------------------
    def depart(self, run: int, agent: int, t: float) -> None:
        """UAV ``agent`` of batch position ``run`` leaves the formation at time ``t`` (s).

        From the next step on it flies the escape manoeuvre (exit track, then
        the ground station, then a loiter circle round it, its own:
        :meth:`_loiter_radius`), and the leader
        reassigns the slots of the run's remaining followers by
        ``slot_reassignment`` (docs/flight.md, section 8). Other runs are not
        affected. Leaving twice is a no-op. When the leader leaves, its
        followers stop using its broadcast and dead-reckon its last state.
        """
        if not (isinstance(run, (int, np.integer)) and 0 <= run < self.n_runs):
            raise SimulationError(f"depart: run must be a batch position in 0..{self.n_runs - 1}, got {run!r}")
        if not (isinstance(agent, (int, np.integer)) and 0 <= agent < self.n_agents):
            raise SimulationError(f"depart: agent must be in 0..{self.n_agents - 1}, got {agent!r}")
        if not math.isfinite(t):
            raise SimulationError(f"depart: time must be finite, got {t}")
        lane = run * self.n_agents + agent
        if self._mode[lane] != 0:
            return
        radius = self._loiter_radius(run)
        self._mode[lane] = 1
        exit_end = t + self.config.escape.distance / self.config.escape.speed
        self._escape[lane] = [*self._exit_track(run, agent, t), radius, exit_end]
        if agent != 0:
            self._reassign(run, exit_end)
        self._escape[lane, 7] = self._release_time(run, agent, exit_end)

    def _release_time(self, run: int, agent: int, exit_end: float) -> float:
        """When (s) the departed ``agent`` of run ``run`` leaves the end of its exit track (reached at ``exit_end``)
        for home: the first whole second from then on at which its way home is predicted clear of the others
        (docs/flight.md, section 8); inf when none is within the run, and it holds the track's end to the end.

        The prediction places, on the leader's planned path every ``RELEASE_STEP`` s up to the end of the run
        (``RELEASE_HORIZON`` s without a run duration), the UAVs in the formation at their slots and those on
        their exit tracks at the tracks' ends; the leaver flies from its own track's end straight to the tangent
        point of its circle at the airspeed, then circles. The way is clear when, from the release on, no UAV
        comes within ``escape.clearance`` plus a turn radius (for the join, the pursuit cutting inside the circle
        and UAVs off their slots) of the circle (of its radius from the station), nor, while the leaver flies to
        it, within ``escape.clearance`` of the leaver (one closer at the release: never closer than then; the
        half turn that starts the way home goes away from the formation, so outside the straight line).
        """
        config = self.config
        horizon = min(self._duration, exit_end + RELEASE_HORIZON)
        times = exit_end + RELEASE_STEP * np.arange(int(max(horizon - exit_end, 0.0) / RELEASE_STEP) + 1)
        path = path_block(times, *self._path_arrays)
        own, others, released = self._held_offsets(run, agent)
        leaver, members = _on_path(path, own[None])[:, 0], _on_path(path, others)  # (K, 2), (K, P, 2)
        members[times[:, None] >= released] = np.inf  # gone home: not covered (docs/flight.md, section 8)
        station = np.asarray(config.ground_station, dtype=float)
        radius = self._escape[run * self.n_agents + agent, 6]
        margin = config.escape.clearance + config.airspeed / min(config.max_turn_rate,
                                                                 config.max_lateral_accel / config.airspeed)
        on_circle = np.abs(np.hypot(*np.moveaxis(members - station, -1, 0)) - radius) < margin  # (K, P)
        blocked = np.flatnonzero(on_circle.any(axis=1))
        first = int(blocked[-1]) + 1 if blocked.size else 0
        stride = max(1, round(1.0 / RELEASE_STEP))
        for k in range(-(-first // stride) * stride, times.size - 1, stride):  # the last sample predicts nothing
            if self._way_home_clear(leaver[k], members[k:], station, radius, config.escape.clearance):
                return float(times[k])
        return math.inf

    def _way_home_clear(self, start: np.ndarray, members: np.ndarray, station: np.ndarray, radius: float,
                        margin: float) -> bool:
        """Whether a UAV leaving ``start`` (2,) m for the tangent point of its circle (``radius`` m round
        ``station``) at the airspeed keeps ``margin`` m from ``members`` ((K, P, 2) m, every ``RELEASE_STEP`` s
        from its start), or, from one closer at the start, never comes closer (:meth:`_release_time`)."""
        to_station = station - start
        if to_station @ to_station <= radius ** 2 + self.config.lookahead ** 2:
            return True  # it circles at once (_advance_mode in the kernel)
        target = np.array(entry_offset(to_station[0], to_station[1], radius))
        length = math.hypot(*target)
        steps = np.arange(min(math.ceil(length / (self.config.airspeed * RELEASE_STEP)), members.shape[0] - 1) + 1)
        flown = start + np.minimum(steps * RELEASE_STEP * self.config.airspeed / length, 1.0)[:, None] * target
        gap = np.hypot(*np.moveaxis(members[:steps.size] - flown[:, None], -1, 0))  # (S, P)
        return bool(np.all(gap.min(axis=0, initial=np.inf) >= np.minimum(gap[0], margin)))

    def _held_offsets(self, run: int, agent: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where ``agent`` of run ``run`` holds, at the end of its exit track, and where the others of the run
        still with the formation will be once its slots are reassigned (their slots, and the ends of the exit
        tracks of those leaving), until when (s): (2,), (P, 2), (forward, left) m in the leader's frame, and (P,),
        inf for those in the formation, the release time for those leaving."""
        escape = self.config.escape
        base = run * self.n_agents
        modes = self._mode[base:base + self.n_agents]
        others = np.arange(self.n_agents) != agent
        formation = base + np.flatnonzero((modes == _FORMATION) & others)
        leaving = base + np.flatnonzero((modes == _EXIT) & others)
        slots = np.where(np.isfinite(self._pending[formation, 2:]), self._pending[formation, :2],
                         self._slots[formation])
        ends = self._escape[:, :2] + escape.distance * self._escape[:, 2:4]
        released = np.concatenate([np.full(formation.size, np.inf), self._escape[leaving, 7]])
        return ends[base + agent], np.vstack([slots, ends[leaving]]), released

    def _loiter_radius(self, run: int) -> float:
        """Radius (m) of the loiter circle of the next UAV to leave run ``run``: one circle per UAV, in departure order.

        The first to leave circles at ``escape.loiter_radius``, each later one
        ``escape.loiter_spacing`` further out, so that UAVs sent to the same
        station do not share a circle (docs/flight.md, section 8).
        """
        escape = self.config.escape
        base = run * self.n_agents
        departed = np.count_nonzero(self._mode[base:base + self.n_agents] != _FORMATION)
        return escape.loiter_radius + departed * escape.loiter_spacing

    def _frame(self, run: int, agent: int, t: float) -> tuple[float, float, float, float]:
        """Origin (m) and heading (cos, sin) of the frame the UAV's slot is defined in, as the UAV knows it."""
        if agent != 0:
            lead = self._known[run * self.n_agents + agent]
            return lead[0], lead[1], lead[3], lead[4]
        x, y, vx, vy = self.path.reference(t)[:4]
        norm = math.hypot(vx, vy)
        return x + self._drift[run, 0], y + self._drift[run, 1], vx / norm, vy / norm

    def _exit_track(self, run: int, agent: int, t: float) -> np.ndarray:
        """Start, direction, time and homing turn side of the exit track (a row of ``escape``), in the slot frame.

        The track starts where the UAV's present motion relative to the
        formation takes it in the reaction time (:meth:`_after_reaction`;
        where it is, for a UAV holding its slot). Among ``escape.directions``
        evenly spaced directions, the one whose track of length
        ``escape.distance`` clears every other UAV of the run
        (:func:`_track_clearance`: never closer than ``escape.clearance``, or
        for one already closer, never closer than then and that far apart at
        the end) and points closest to the ground station; if none clears them
        all, the one with the largest closest approach to those it does not
        clear (the closest to the station among equals). The UAVs in the
        formation count where they are and where their slots are, those on
        their own exit tracks where they will be (:meth:`_exit_obstacles`).
        """
        escape = self.config.escape
        frame = self._frame(run, agent, t)
        here = self._after_reaction(run, agent, frame, np.array([agent]))[0]
        angles = 2.0 * math.pi * np.arange(escape.directions) / escape.directions
        directions = np.column_stack([np.cos(angles), np.sin(angles)])
        points, displacement = self._exit_obstacles(run, agent, t, frame, directions)
        clear, closest = _track_clearance(here, displacement, points, escape.clearance)
        station = _into_frame(frame, *self.config.ground_station) - here
        bearing = math.atan2(station[1], station[0])
        off_bearing = np.abs(np.angle(np.exp(1j * (angles - bearing))))
        # the clear ones, else the ones that come least close to what they do not clear; ties to the station
        chosen = clear if clear.any() else closest == closest.max()
        best = np.argmin(np.where(chosen, off_bearing, np.inf))
        # homing turns away from the formation: to the side the exit track went
        side_of = directions[best, 1] if abs(directions[best, 1]) > 1e-9 else station[1]
        return np.array([here[0], here[1], directions[best, 0], directions[best, 1], t,
                         1.0 if side_of >= 0 else -1.0])

    def _exit_obstacles(self, run: int, agent: int, t: float, frame: tuple[float, float, float, float],
                        directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What an exit track of ``agent`` starting at ``t`` (s) must keep clear of, in the track's ``frame``.

        A UAV in the formation stays where it is in the leader's frame, as
        does the slot of a follower, so the track relative to it is the track
        itself: ``escape.distance`` along each candidate direction d. A UAV on
        its own exit track (direction d_q) slides at ``escape.speed`` too, so
        relative to it the track runs along d - d_q, for as long as both are on
        their tracks (the rest of its exit). One holding the end of its track
        (till its release time) stays put in the frame, as a slot does. Flying
        home, out of the formation's frame, a UAV no longer counts. The UAVs
        count from where they will be after the reaction time, the slots
        where they are.

        Parameters
        ----------
        frame : origin (m) and heading (cos, sin) of the track's frame (:meth:`_frame`).
        directions : (D, 2) unit candidate directions of the track, in that frame.

        Returns
        -------
        points : (P, 2) the UAVs and slots in the frame (forward, left), m.
        displacement : (P, D, 2) the track relative to each of them, start to end, m.
        """
        escape = self.config.escape
        base = run * self.n_agents
        modes = self._mode[base:base + self.n_agents]
        formation = np.flatnonzero(modes == _FORMATION)
        leaving = np.flatnonzero((modes == _EXIT) & (np.arange(self.n_agents) != agent))
        points = np.vstack([self._after_reaction(run, agent, frame, formation),
                            self._slots[base + formation[formation > 0]],
                            self._after_reaction(run, agent, frame, leaving)])
        n_fixed = points.shape[0] - leaving.size
        displacement = np.empty((points.shape[0], directions.shape[0], 2))
        displacement[:n_fixed] = escape.distance * directions
        exit_time = escape.distance / escape.speed
        for row, other in zip(range(n_fixed, points.shape[0]), leaving):
            track = self._escape[base + other]
            remaining = min(max(track[4] + exit_time - t, 0.0), exit_time)
            if remaining == 0.0:  # holding the end of its track (_release_time): still in the frame, as a slot
                displacement[row] = escape.distance * directions
                continue
            own = _turned(track[2:4], self._frame(run, int(other), t), frame)
            displacement[row] = escape.speed * remaining * (directions - own)
        return points, displacement

    def _after_reaction(self, run: int, agent: int, frame: tuple[float, float, float, float],
                        agents: np.ndarray) -> np.ndarray:
        """Where ``agents`` of run ``run`` will be after the reaction time, in ``agent``'s slot ``frame``: (Q, 2) m.

        Each keeps its present velocity relative to the formation (its own
        less the leader's, as ``agent`` knows it, and less the frame's turn
        about the leader) for the reaction time 1 / omega_max (s), the time it
        takes to turn its velocity by a radian at the turn-rate limit
        omega_max. Two UAVs that have just touched are still moving through
        each other: exit tracks that started where they are, or that
        reversed that motion, would bring them back together.
        """
        config = self.config
        reaction = 1.0 / min(config.max_turn_rate, config.max_lateral_accel / config.airspeed)
        lx, ly, lvx, lvy, omega = self._leader_motion(run, agent)
        lanes = run * self.n_agents + agents
        x, y = self._x[lanes], self._y[lanes]
        vx = self._speed[lanes] * self._c[lanes] - lvx + omega * (y - ly)
        vy = self._speed[lanes] * self._s[lanes] - lvy - omega * (x - lx)
        return _into_frame(frame, x + reaction * vx, y + reaction * vy)

    def _leader_motion(self, run: int, agent: int) -> tuple[float, float, float, float, float]:
        """Position x, y (m), air velocity (m/s) and turn rate (rad/s) of the leader, as ``agent`` knows it."""
        if agent != 0:
            lead = self._known[run * self.n_agents + agent]
            return lead[0], lead[1], lead[5] * lead[3], lead[5] * lead[4], lead[6]
        lane = run * self.n_agents
        return (self._x[lane], self._y[lane], self._speed[lane] * self._c[lane], self._speed[lane] * self._s[lane],
                self._omega[lane])

    def _reassign(self, run: int, t_effective: float) -> None:
        """Slots of the run's remaining followers after a departure (``slot_reassignment``).

        They come into force at ``t_effective``, when the leaving UAV is at
        the end of its exit track, so nobody moves into its way while it is
        still inside the formation.
        """
        if self.config.slot_reassignment == "keep":
            return
        base = run * self.n_agents
        followers = base + np.flatnonzero(self._mode[base:base + self.n_agents] == 0)
        followers = followers[followers > base]
        formation = self.config.formation
        if formation.shape in ("paper", "explicit"):
            candidates = self.offsets[1:]  # no smaller version of these shapes: choose among the original slots
        else:
            candidates = slot_offsets(formation.shape, followers.size + 1, formation.spacing, formation.angle_deg,
                                      formation.side)[1:]
        self._pending[followers, :2] = candidates[assign_slots(self._slots[followers], candidates)]
        self._pending[followers, 2] = t_effective

    def pop_collisions(self) -> list[tuple[float, int, int, int, float]]:
        """Contacts detected since the last call: (t s, run, i, j, distance m), i < j, in time order.

        ``run`` is the position in the batch; a pair is reported once per
        contact, at the first step at which it is closer than twice the
        radius (distance sampled at that step's start). Empty when collision
        handling is disabled.
        """
        out, self._collisions = self._collisions, []
        return out

    def _place(self, rngs: list[np.random.Generator]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Start positions x, y (m) and headings (rad) of every lane, each (R * N,)."""
        config = self.config
        x0, y0, vx0, vy0 = self.path.reference(0.0)[:4]
        psi_l = math.atan2(vy0, vx0)
        start = np.tile(self.offsets[1:] + self._initial_offsets, (self.n_runs, 1, 1))
        if config.initial_position_spread > 0:
            start += np.stack([rng.normal(0.0, config.initial_position_spread, (self.n_agents - 1, 2))
                               for rng in rngs])
        c, s = math.cos(psi_l), math.sin(psi_l)
        x = np.full((self.n_runs, self.n_agents), x0)
        y = np.full((self.n_runs, self.n_agents), y0)
        x[:, 1:] += c * start[..., 0] - s * start[..., 1]
        y[:, 1:] += s * start[..., 0] + c * start[..., 1]
        psi = np.full((self.n_runs, self.n_agents), psi_l)
        psi[:, 1:] += math.radians(config.initial_heading_error_deg)
        return x.reshape(-1), y.reshape(-1), psi.reshape(-1)

    def state(self) -> dict[str, np.ndarray]:
        """Current positions (m), headings (rad), airspeeds (m/s) and turn rates (rad/s), each (R, N)."""
        shape = (self.n_runs, self.n_agents)
        return {"pos_x": self._x.reshape(shape).copy(), "pos_y": self._y.reshape(shape).copy(),
                "heading": self._psi.reshape(shape).copy(), "speed": self._speed.reshape(shape).copy(),
                "turn_rate": self._omega.reshape(shape).copy()}

    # ------------------------------------------------------------------
    def advance(self, times: np.ndarray, dt: float, wind_velocity: np.ndarray | None,
                compensation: np.ndarray | None = None, record: np.ndarray | None = None) -> ControlBlock:
        """Fly the steps starting at ``times`` (K,), each ``dt`` s long; see :class:`ControlSource`.

        Every extra variable is sampled at the start of each step, except
        ``turn_rate`` and ``lateral_accel``, which are the values flown over it.

        ``record`` (K,) bool, optional: compute the extra variables only at
        these steps; each then has shape (count, R, N), the recorded steps in
        order. Writing eleven variables at every step costs more memory
        traffic than the flight itself for large formations, so a caller that
        decimates should pass it.
        """
        times = np.ascontiguousarray(times, dtype=float)
        K, R, N = times.size, self.n_runs, self.n_agents
        lanes = R * N
        wind = _NO_WIND
        if wind_velocity is not None:
            wind_velocity = np.asarray(wind_velocity, dtype=float)
            if wind_velocity.shape != (K, R, N, 2):
                raise SimulationError(f"wind_velocity must have shape {(K, R, N, 2)} (m/s), got {wind_velocity.shape}")
            # a wind shared by each run's UAVs (broadcast over them) goes to the kernel once per run
            shared = N > 1 and wind_velocity.strides[2] == 0
            wind = np.ascontiguousarray(wind_velocity[:, :, :1] if shared else wind_velocity)
        self._lanes[COMPENSATION_ROW] = 0.0 if compensation is None else \
            np.asarray(compensation, dtype=float).reshape(R, N, -1)[..., 0].reshape(-1)
        u_cmd, u_applied = np.empty((K, lanes)), np.empty((K, lanes))
        if record is None:
            record_slot = np.arange(K)
        else:
            mask = np.asarray(record, dtype=bool)
            if mask.shape != (K,):
                raise SimulationError(f"record must be a boolean mask of shape {(K,)}, got {mask.shape}")
            record_slot = np.where(mask, np.cumsum(mask) - 1, -1)
        n_records = int(record_slot.max(initial=-1)) + 1
        names = list(self.extra_variables)
        extra = np.empty((len(names), n_records, lanes))
        self._n_hits[0] = 0
        fly_block(times, float(dt), wind, wind_velocity is not None, self._lanes, self._omega_filtered, self._known,
                  self._link, self._drift, self._slots, self._pending, self._mode, self._escape, self._ep, self._cp,
                  self._avoid, self._nearest, self._reward,
                  self._contacts, self._n_contacts, self._hit_index, self._hit_value, self._n_hits,
                  *self._path_arrays, self._gp, self._actuators.any, *self._actuator_lanes,
                  u_cmd, u_applied, extra, record_slot)
        self._collect_hits(times[-1] + dt if K else math.nan)
        if not (np.all(np.isfinite(self._x)) and np.all(np.isfinite(self._y))):
            raise SimulationError(_non_finite_flight(times, dt, wind_velocity))
        return ControlBlock(u_cmd.reshape(K, R, N, 1), u_applied.reshape(K, R, N, 1),
                            {name: extra[j].reshape(n_records, R, N) for j, name in enumerate(names)})

    def _collect_hits(self, t_end: float) -> None:
        count = int(self._n_hits[0])
        if count > self.contact_capacity:
            raise SimulationError(f"{count} new collisions in one block (by t = {t_end:.4g} s), more than "
                                  f"FormationFlight.contact_capacity = {self.contact_capacity}; "
                                  "check the formation spacing and the collision radius")
        for (run, i, j), (t, distance) in zip(self._hit_index[:count], self._hit_value[:count]):
            self._collisions.append((float(t), int(run), int(i), int(j), float(distance)))


def _on_path(path: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Ground positions (K, P, 2) m of ``offsets`` (P, 2) (forward, left m) in the frame of the leader's planned
    path at each of its K references ``path`` (rows x, y m, vx, vy m/s, ...: :func:`path_block`)."""
    speed = np.hypot(path[:, 2], path[:, 3])
    c, s = (path[:, 2] / speed)[:, None], (path[:, 3] / speed)[:, None]
    return np.stack([path[:, :1] + c * offsets[:, 0] - s * offsets[:, 1],
                     path[:, 1:2] + s * offsets[:, 0] + c * offsets[:, 1]], axis=-1)


def _into_frame(frame: tuple[float, float, float, float], px, py) -> np.ndarray:
    """Ground positions ``px``, ``py`` (m) in a frame (origin x0, y0 m, heading cos, sin): (..., 2) forward, left."""
    x0, y0, c, s = frame
    dx, dy = np.asarray(px) - x0, np.asarray(py) - y0
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def _turned(vector: np.ndarray, source: tuple[float, float, float, float],
            target: tuple[float, float, float, float]) -> np.ndarray:
    """A vector (forward, left) of frame ``source`` in frame ``target`` (frames as in :func:`_into_frame`)."""
    cs, ss, ct, st = source[2], source[3], target[2], target[3]
    cos, sin = ct * cs + st * ss, ct * ss - st * cs  # of the source heading less the target heading
    return np.array([cos * vector[0] - sin * vector[1], sin * vector[0] + cos * vector[1]])


def _track_clearance(start: np.ndarray, displacement: np.ndarray, points: np.ndarray,
                     clearance: float) -> tuple[np.ndarray, np.ndarray]:
    """Whether each candidate track keeps clear of every point, and its closest approach to those it does not clear
    (m, inf for a track that clears them all); each (D,).

    Relative to point p, the track runs from ``start`` (2,) to start +
    ``displacement[p, d]`` (m). It clears the point if it never comes closer
    than ``clearance`` (m); or, for a point already closer than that (a UAV
    it has just touched), if it never comes closer than it is now and ends
    at least ``clearance`` away: it moves off, rather than staying alongside.
    A point cleared does not count in the closest approach: a collided
    partner that every track moving off it starts next to would otherwise
    make them all tie at its present distance.
    """
    rel = points - start  # (P, 2)
    # a zero-length segment (projection 0) is its start
    length2 = np.maximum(np.sum(displacement ** 2, axis=-1), np.finfo(float).tiny)  # (P, D)
    fraction = np.clip(np.sum(rel[:, None] * displacement, axis=-1) / length2, 0.0, 1.0)
    closest = np.hypot(*np.moveaxis(rel[:, None] - fraction[..., None] * displacement, -1, 0))
    final = np.hypot(*np.moveaxis(rel[:, None] - displacement, -1, 0))
    now = np.hypot(rel[:, 0], rel[:, 1])[:, None]  # equal to closest where the track moves straight off
    cleared = (closest >= np.minimum(now, clearance)) & (final >= clearance)  # (P, D)
    return np.all(cleared, axis=0), np.where(cleared, np.inf, closest).min(axis=0, initial=np.inf)


def _check_slot_spacing(offsets: np.ndarray, r_desire: float, gain: float) -> None:
    """Refuse slots closer than r_desire when avoidance is on: it would push the formation apart."""
    if gain <= 0 or offsets.shape[0] < 2:
        return
    distance, index = nearest_neighbours(offsets)
    i = int(np.argmin(distance))
    if distance[i] < r_desire:
        j = int(index[i])
        raise ScenarioError(f"flight.collision.r_desire = {r_desire} m exceeds the distance between the slots "
                            f"of agents {min(i, j)} and {max(i, j)} ({distance[i]:.3g} m): the avoidance "
                            "would push the formation apart; lower r_desire or widen the spacing")


class StillAirCheckWarning(WingwatchWarning):
    """A wind model gives no ``steady_speed``: the slots of the leader's path were checked against the flight limits
    in still air only (:meth:`FormationFlight.path_wind`)."""


class CollisionGeometryWarning(WingwatchWarning):
    """The collision settings and the formation disagree: the contact distance 2 x ``flight.collision.radius``
    lies beyond ``r_min``, or two UAVs start within it (their contact is recorded at t = 0)."""


def warn_of_collision_geometry(collision, starts: np.ndarray) -> None:
    """Warn (:class:`CollisionGeometryWarning`) when the contact distance 2 x radius (m) of ``collision`` (a
    :class:`~wingwatch.flight.config.CollisionConfig`) exceeds r_min, and when the closest two of the start
    positions ``starts`` ((n, 2), m) are within it.

    The first can be meant (the reward only shapes the avoidance), but two
    UAVs then touch before it reaches -1. The second records their contact
    at the run's first step (and, with ``[collisions] damaged = true``,
    both leave the formation at the first supervisor instant).
    """
    contact = 2.0 * collision.radius
    if contact > collision.r_min:
        warnings.warn(f"flight.collision.radius = {collision.radius:g} m: the contact distance 2 x radius = "
                      f"{contact:g} m lies beyond r_min = {collision.r_min:g} m, so two UAVs touch before the reward "
                      f"reaches -1 (full avoidance); lower radius to at most r_min / 2 = {collision.r_min / 2:g} m, "
                      "or raise r_min", CollisionGeometryWarning, stacklevel=caller_stacklevel())
    if starts.shape[0] < 2:
        return
    distance, index = nearest_neighbours(starts)
    i = int(np.argmin(distance))
    if distance[i] < contact:
        j = int(index[i])
        touching = int(np.count_nonzero(distance < contact))
        warnings.warn(f"flight.collision.radius = {collision.radius:g} m: {_pair_text(min(i, j), max(i, j))} start "
                      f"{distance[i]:.3g} m apart, within the contact distance 2 x radius = {contact:g} m "
                      f"({touching} of the {starts.shape[0]} UAVs start in contact): their contact is recorded "
                      "at t = 0 (and, with [collisions] damaged = true, they leave the formation at once); "
                      "lower radius, or widen the spacing or the initial offsets", CollisionGeometryWarning,
                      stacklevel=caller_stacklevel())


def _pair_text(i: int, j: int) -> str:
    """Agents ``i < j`` by their place in the formation, whatever their labels: "the leader and follower 2",
    "followers 1 and 3"."""
    return f"the leader and follower {j}" if i == 0 else f"followers {i} and {j}"


def _non_finite_flight(times: np.ndarray, dt: float, wind_velocity: np.ndarray | None) -> str:
    """Why the formation's positions turned non-finite: a wind velocity that was not finite (the wind model's),
    else a divergence of the flight itself. Looked at only once the positions are non-finite."""
    first = None if wind_velocity is None else first_non_finite(wind_velocity)  # (K, R, N, 2)
    if first is not None:
        step, run, agent, _ = first
        value = wind_velocity[step, run, agent]
        return (f"the wind velocity the formation flies in is not finite ({value[0]}, {value[1]} m/s) from "
                f"t = {times[step]:.10g} s (run position {run}, UAV index {agent}): check the wind model's "
                "speed and direction; the flight did not diverge")
    return (f"the formation flight diverged (non-finite position) by t = {times[-1] + dt:.4g} s; check the limits "
            "and the step dt")
