"""The ``[flight]`` table of a scenario file: formation, leader path, guidance and limits.

Every field has a unit in its name or description; defaults are the paper
preset (four UAVs, PNG gain N = 3.0 from Table 2). The paper prints no
airspeed, geometry, path or limits: the defaults for those are our choices,
documented in docs/flight.md. Wind direction is not here: it belongs to the
wind model (``WindModel.direction_deg``), which the simulator turns into the
wind velocity it hands to the flight layer.

Examples
--------
>>> config = FlightConfig.model_validate({"formation": {"shape": "v", "spacing": 25.0},
...                                       "leader_path": {"kind": "turn", "turn_rate_deg_s": 2.0}})
>>> flight = config.build(7)
>>> flight.offsets.shape, config.png_gain
((7, 2), 3.0)
"""

from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

import numpy as np
from pydantic import ConfigDict, Field, ValidationError, model_validator

from wingwatch.errors import ScenarioError, WingwatchWarning, caller_stacklevel
from wingwatch.sections import SETTING_ERROR, Section, error_message, setting_error
from wingwatch.flight.formation import FormationShape, check_slots, slot_offsets
from wingwatch.flight.guidance import LeaderPath

if TYPE_CHECKING:
    from wingwatch.flight.source import FormationFlight

__all__ = ["FormationConfig", "LeaderPathConfig", "EscapeConfig", "CollisionConfig", "FlightConfig",
           "load_flight_config", "steady_turn_demand", "TurnDemand", "TurnSpeedWarning", "PathPart", "PathWind"]

_STRICT = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

#: Upper limits of speeds (m/s) and accelerations (m/s^2): far above any UAV, below where the
#: flight arithmetic (squares of speeds, figure extents) overflows.
MAX_SPEED = 1000.0
MAX_ACCEL = 1000.0


#: The shapes that use each formation field given explicitly (offsets: see ``_offsets_match_shape``).
_SHAPE_FIELDS = {"spacing": ("paper", "v", "echelon", "line", "column"), "angle_deg": ("v", "echelon"),
                 "side": ("echelon",)}


class FormationConfig(Section):
    """Slot geometry in the leader's frame (forward, left), m; see :mod:`wingwatch.flight.formation`."""

    model_config = _STRICT

    shape: FormationShape = "paper"
    spacing: float = Field(30.0, gt=0, description="distance between neighbouring slots, m")
    angle_deg: float = Field(45.0, gt=0, lt=180, description="V / echelon arm sweep from the backward axis, deg")
    side: Literal["left", "right"] = "left"
    offsets: list[tuple[float, float]] | None = Field(
        None, description="explicit [forward, left] slot of each follower, m")
    min_slot_separation: float = Field(5.0, gt=0, description="smallest allowed distance between two slots, m")

    @model_validator(mode="after")
    def _offsets_match_shape(self) -> "FormationConfig":
        if self.shape == "explicit" and not self.offsets:
            raise ValueError("formation.offsets is required when formation.shape = 'explicit'")
        if self.shape != "explicit" and self.offsets is not None:
            raise ValueError(f"formation.offsets is only used with shape 'explicit', not {self.shape!r}")
        for name, shapes in _SHAPE_FIELDS.items():
            if name in self.model_fields_set and self.shape not in shapes:
                raise ValueError(f"formation.{name} is not used with shape {self.shape!r} "
                                 f"(only with {', '.join(shapes)})")
        return self

    def offsets_for(self, n_agents: int):
        """Checked slot offsets (n_agents, 2), leader first; ScenarioError if they overlap."""
        offsets = slot_offsets(self.shape, n_agents, self.spacing, self.angle_deg, self.side, self.offsets)
        check_slots(offsets, self.min_slot_separation)
        return offsets


class LeaderPathConfig(Section):
    """The leader's planned path; see :class:`wingwatch.flight.guidance.LeaderPath`."""

    model_config = _STRICT

    kind: Literal["straight", "turn", "waypoints"] = "straight"
    start: tuple[float, float] = (0.0, 0.0)
    heading_deg: float = 0.0
    turn_rate_deg_s: float = 0.0
    turn_start: float = Field(0.0, ge=0, description="time at which a turn begins, s")
    waypoints: list[tuple[float, float]] | None = None
    loop: bool = False
    frame: Literal["ground", "air"] = "ground"

    @model_validator(mode="after")
    def _kind_needs(self) -> "LeaderPathConfig":
        try:
            self.to_path(1.0)
        except ScenarioError as error:
            raise ValueError(str(error)) from None
        return self

    def to_path(self, speed: float) -> LeaderPath:
        """The path, its reference point moving at ``speed`` (m/s)."""
        return LeaderPath(self.kind, speed, tuple(self.start), self.heading_deg, self.turn_rate_deg_s,
                          self.turn_start, self.waypoints, self.loop, self.frame)


class EscapeConfig(Section):
    """The prescribed escape manoeuvre of a UAV that leaves the formation (docs/flight.md, section 8).

    The UAV first slides out of the formation along an exit track fixed in
    the leader's frame (``speed`` relative to the formation, for ``distance``
    m, in the direction of the candidates that clears every other UAV by
    ``clearance`` m and points closest to the ground station), then flies to
    the ground station and circles it: the first UAV of a run to leave at
    ``loiter_radius``, each later one ``loiter_spacing`` m further out.
    """

    model_config = _STRICT

    speed: float = Field(5.0, gt=0, lt=MAX_SPEED, description="exit speed relative to the formation, m/s")
    distance: float = Field(60.0, gt=0, description="length of the exit track, m")
    clearance: float = Field(10.0, ge=0, description="distance the exit track keeps from the other UAVs, m")
    directions: int = Field(24, ge=4, description="candidate exit directions, evenly spaced")
    loiter_radius: float = Field(100.0, gt=0, description="radius of the circle flown around the ground station, m")
    loiter_spacing: float = Field(20.0, gt=0, description="radius added to the loiter circle of each later UAV "
                                  "leaving the same run, m (more than the distance two must keep)")


class CollisionConfig(Section):
    """Collision reward (eq. 22), avoidance and contact detection: the ``[flight.collision]`` table.

    See :mod:`wingwatch.flight.collision`. Off by default: then no
    neighbour search runs at all.
    """

    model_config = _STRICT

    enabled: bool = False
    r_min: float = Field(5.0, gt=0, description="reward -1 below this distance, m")
    r_desire: float = Field(15.0, gt=0, description="reward 0 at this distance (the leader's safe distance), m")
    r_max: float = Field(40.0, gt=0, description="reward 1 beyond this distance; neighbours are within it, m")
    avoidance_gain: float = Field(20.0, ge=0, description="reference shift at reward -1, m (0: detect only)")
    radius: float = Field(1.5, gt=0, description="physical radius of a UAV; contact below twice it, m")

    @model_validator(mode="after")
    def _ordered(self) -> "CollisionConfig":
        if not self.r_min < self.r_desire < self.r_max:
            raise ValueError(f"collision distances need r_min < r_desire < r_max, got "
                             f"{self.r_min} < {self.r_desire} < {self.r_max} m")
        return self

    @model_validator(mode="after")
    def _contact_inside_r_max(self) -> "CollisionConfig":
        """Refuse a contact distance 2 x radius of r_max or more: contacts outside the neighbour search would be
        recorded while ``nearest_distance`` says no UAV is within r_max (inf). One beyond r_min only is warned of
        when the flight is built (:func:`wingwatch.flight.source.warn_of_collision_geometry`)."""
        contact = 2.0 * self.radius
        if contact >= self.r_max:
            raise setting_error("radius", f"{self.radius:g} m makes the contact distance 2 x radius = {contact:g} m "
                                f"reach r_max = {self.r_max:g} m, beyond the neighbour search: contacts would be "
                                "recorded while nearest_distance says no UAV is within r_max (inf), and UAVs would "
                                f"touch before the reward reaches -1 (r_min = {self.r_min:g} m); lower radius to at "
                                f"most r_min / 2 = {self.r_min / 2:g} m")
        return self


class FlightConfig(Section):
    """Formation flight parameters (the scenario's ``[flight]`` table).

    Attributes
    ----------
    png_gain : navigation constant N of eq. 2 (Table 2: 3.0).
    los_rate : "own_motion" (paper's form, holds station) or "relative" (true LOS rate).
    lookahead : distance of the virtual target ahead of each slot, m.
    feedforward : add the slot's lateral acceleration to the PNG command.
    airspeed : nominal airspeed, also the speed of the leader's reference point, m/s.
    min_speed, max_speed : airspeed limits, m/s.
    speed_gain : along-track error to airspeed command, 1/s.
    speed_time_constant : first-order airspeed response, s.
    max_longitudinal_accel : |dV/dt| limit, m/s^2.
    max_lateral_accel : |u| limit on the PNG command, m/s^2.
    max_turn_rate_deg_s : |omega| limit, deg/s (also limits the command to V omega_max).
    leader_rate_filter : time constant of the followers' low-pass filter on the received leader turn rate, s.
    initial_offset : start of every follower relative to its slot, (forward, left) m.
    initial_offsets : one start offset per follower, (forward, left) m, instead of ``initial_offset``.
    initial_position_spread : standard deviation of a random extra start offset per run, m.
    initial_heading_error_deg : start heading of every follower minus the leader's, deg.
    ground_station : where a UAV that leaves the formation flies to, (x, y) m.
    escape : the escape manoeuvre (:class:`EscapeConfig`).
    slot_reassignment : "compact" (the remaining followers re-form the shape) or "keep".
    collision : reward, avoidance and detection (:class:`CollisionConfig`).
    """

    model_config = _STRICT

    formation: FormationConfig = FormationConfig()
    leader_path: LeaderPathConfig = LeaderPathConfig()
    png_gain: float = Field(3.0, gt=0, description="PNG navigation constant N (Table 2)")
    los_rate: Literal["own_motion", "relative"] = "own_motion"
    lookahead: float = Field(60.0, gt=0, description="virtual-target distance ahead of the slot, m")
    feedforward: bool = True
    airspeed: float = Field(20.0, gt=0, lt=MAX_SPEED, description="nominal airspeed, m/s")
    min_speed: float = Field(14.0, gt=0, lt=MAX_SPEED, description="minimum airspeed, m/s")
    max_speed: float = Field(28.0, gt=0, lt=MAX_SPEED, description="maximum airspeed, m/s")
    speed_gain: float = Field(0.2, ge=0, description="airspeed command per metre of along-track error, 1/s")
    speed_time_constant: float = Field(1.0, gt=0, description="airspeed response time constant, s")
    max_longitudinal_accel: float = Field(3.0, gt=0, lt=MAX_ACCEL, description="airspeed rate limit, m/s^2")
    max_lateral_accel: float = Field(20.0, gt=0, lt=MAX_ACCEL, description="lateral acceleration limit, m/s^2")
    max_turn_rate_deg_s: float = Field(45.0, gt=0, description="turn-rate limit, deg/s")
    leader_rate_filter: float = Field(1.0, ge=0, description="time constant of the followers' low-pass "
                                      "filter on the leader's turn rate, s (0: none)")
    initial_offset: tuple[float, float] = (0.0, 0.0)
    initial_offsets: list[tuple[float, float]] | None = Field(
        None, description="start of each follower relative to its slot, one [forward, left] pair (m) per "
                          "follower; replaces initial_offset")
    initial_position_spread: float = Field(0.0, ge=0, description="random start offset std per run, m")
    initial_heading_error_deg: float = 0.0
    ground_station: tuple[float, float] = Field((0.0, 0.0), description="ground station position (x, y), m")
    escape: EscapeConfig = EscapeConfig()
    slot_reassignment: Literal["compact", "keep"] = "compact"
    collision: CollisionConfig = CollisionConfig()

    @model_validator(mode="after")
    def _speeds_ordered(self) -> "FlightConfig":
        if self.initial_offsets is not None and self.initial_offset != (0.0, 0.0):
            raise ValueError("give initial_offset (the same for every follower) or initial_offsets "
                             "(one per follower), not both")
        if not self.min_speed <= self.airspeed <= self.max_speed:
            raise ValueError(f"airspeed limits need min_speed <= airspeed <= max_speed, got "
                             f"{self.min_speed} <= {self.airspeed} <= {self.max_speed} m/s")
        return self

    @model_validator(mode="after")
    def _path_within_the_turn_limit(self) -> "FlightConfig":
        """Refuse a leader path that turns faster than ``max_turn_rate_deg_s``: no UAV could fly it, so the
        leader would fall behind its own reference and the formation would never fly the path given."""
        path = self.leader_path
        if path.kind == "turn" and abs(path.turn_rate_deg_s) > self.max_turn_rate_deg_s:
            raise setting_error("leader_path.turn_rate_deg_s", f"{path.turn_rate_deg_s:g} deg/s turns faster than "
                                f"max_turn_rate_deg_s = {self.max_turn_rate_deg_s:g} deg/s, the UAVs' limit, so no "
                                "UAV can fly the path; lower the turn rate or raise the limit")
        return self

    @model_validator(mode="after")
    def _leader_within_the_lateral_limit(self) -> "FlightConfig":
        """Refuse a turn that needs more lateral acceleration V omega of the leader than ``max_lateral_accel``
        (:meth:`turn_beyond_lateral_limit`, the leader's slot alone; the followers' are checked when the
        formation is built, :meth:`check_turn_slots`)."""
        beyond = self.turn_beyond_lateral_limit(np.zeros((1, 2)))
        if beyond is not None:
            raise setting_error("leader_path.turn_rate_deg_s", beyond)
        return self

    def path_parts(self) -> list["PathPart"]:
        """The parts of the leader's path that the slot checks evaluate, in the order flown: its turn and its
        straight legs (the straight path, the leg before a turn's ``turn_start``, each leg between waypoints),
        each with the time span over which its reference point flies it (s)."""
        path = self.leader_path
        heading = math.radians(path.heading_deg)
        if path.kind == "straight":
            return [PathPart("on the straight path", 0.0, heading, 0.0, math.inf)]
        if path.kind == "turn":
            turn = PathPart("round the turn", math.radians(path.turn_rate_deg_s), None, path.turn_start, math.inf)
            before = PathPart("on the straight leg before the turn", 0.0, heading, 0.0, path.turn_start)
            return [before, turn] if path.turn_start > 0.0 else [turn]
        points = np.asarray(path.waypoints, dtype=float)
        ring = np.vstack([points, points[:1]]) if path.loop else points
        steps = np.diff(ring, axis=0)
        arrival = np.concatenate([[0.0], np.cumsum(np.hypot(*steps.T))]) / self.airspeed
        last = len(steps) - 1
        return [PathPart(f"on the leg from waypoint {j} to {(j + 1) % len(points)}", 0.0,
                         math.atan2(step[1], step[0]), float(arrival[j]),
                         math.inf if path.loop or j == last else float(arrival[j + 1]))
                for j, step in enumerate(steps)]

    def _demands(self, offsets: np.ndarray, wind: "PathWind | None") -> list["PartDemand"]:
        """What each part of the path takes of the slots of ``offsets`` ((n, 2), m): the turn in still air, and
        every part in its steady wind of ``wind`` (None: still air; a straight leg in still air needs the nominal
        airspeed of every slot, within the limits)."""
        parts = self.path_parts()
        speeds = [0.0] * len(parts) if wind is None else [self.turn_wind(speed) for speed in wind.speeds]
        if len(speeds) != len(parts):
            raise ScenarioError(f"the wind gives {len(speeds)} steady speeds for the {len(parts)} parts of the "
                                "leader's path (FlightConfig.path_parts); give one per part")
        demands = [PartDemand(part, 0.0, steady_turn_demand(self.airspeed, part.turn_rate, offsets))
                   for part in parts if part.course is None]
        for part, speed in zip(parts, speeds):
            if speed > 0.0:
                courses = None if part.course is None else [part.course - math.radians(wind.direction_deg)]
                own = wind.own or part.course is not None
                demands.append(PartDemand(part, speed, steady_turn_demand(self.airspeed, part.turn_rate, offsets,
                                                                          speed, courses, own)))
        return demands

    def turn_beyond_lateral_limit(self, offsets: np.ndarray, wind: "PathWind | None" = None) -> str | None:
        """Why a slot of ``offsets`` ((n, 2) forward, left, m; the leader's is the origin) cannot be held in the
        leader's steady turn, or None when every slot can (also when the path does not turn).

        In a steady turn at rate omega the slots turn rigidly with the
        leader's frame, so a slot at (forward, left) moves at
        V_i = sqrt((V - omega left)^2 + (omega forward)^2) (m/s,
        :func:`steady_turn_demand`) and holding it takes the lateral
        acceleration V_i omega: V omega for the leader, more for a slot
        outside the turn (at a larger radius). A demand above
        ``max_lateral_accel`` is refused, not warned of: the PNG command
        saturates, the follower drops behind its slot, and its speed law
        (more airspeed for an along-track error ahead) makes it worse,
        since a UAV at its acceleration limit turns at a / V, slower the
        faster it flies. It does not settle on a tighter circle at the cost
        of its slot: it drops further and further behind and chases the
        formation in loops (1 % short of the demand: tens of metres off after
        a minute, and drifting further). Within a few per cent above the
        demand the lag taken at the turn's entry, while the airspeed changes,
        is made up slowly or not at all (docs/flight.md, section 3), but the
        slot can be held, so that is not refused.

        ``wind`` is the steady wind the path is flown in (:class:`PathWind`;
        None: still air): the demand of a ground-fixed turn is then the worst
        case round the turn. The leader's stays V omega, a slot's grows (the
        slots ride on the leader's heading, which swings as it crabs), and a
        slot short of it in part of the turn loses the formation as in still
        air. A straight leg takes no lateral acceleration.
        """
        turns = [case for case in self._demands(offsets, wind) if case.part.course is None]
        if not turns:
            return None
        case = max(turns, key=lambda case: case.demand.lateral.max())
        omega, demand = abs(case.part.turn_rate), case.demand.lateral
        i = int(np.argmax(demand))
        if demand[i] <= self.max_lateral_accel:
            return None
        if case.wind == 0.0:
            needing = (f"fly the turn at V = {demand[i] / omega:.4g} m/s and omega = {omega:.4g} rad/s, "
                       f"needing a lateral acceleration V omega = {demand[i]:.4g} m/s^2")
        else:
            needing = (f"need a lateral acceleration of up to {demand[i]:.4g} m/s^2 round the turn at omega = "
                       f"{omega:.4g} rad/s in {_wind_text(case, wind)}")
        return (f"{self.leader_path.turn_rate_deg_s:g} deg/s at airspeed {self.airspeed:g} m/s makes "
                f"{_slot_name(offsets, i)} {needing}, more than max_lateral_accel = {self.max_lateral_accel:g} "
                f"m/s^2, so it cannot hold its place in the turn; lower the turn rate or the airspeed"
                f"{'' if i == 0 else ', bring the slot closer to the inside of the turn'}, or raise the limit")

    def beyond_speed_limits(self, offsets: np.ndarray, wind: "PathWind | None" = None) -> list[str]:
        """Why slots of ``offsets`` ((n, 2), m) cannot be held at the airspeed limits on the leader's path: a
        message for ``max_speed`` and one for ``min_speed``, each naming the slot and the part of the path
        furthest beyond it (and the still-air need, when that is beyond the limit too); none when every slot
        can be held.

        A slot on a circle of radius r_i round the turn's centre moves at
        V_i = |omega| r_i (:func:`steady_turn_demand`). A follower held to
        ``max_speed`` (or ``min_speed``) still turns at omega, since its
        lateral acceleration is not saturated, and so flies a circle of
        radius V_max / |omega|, (V_i - V_max) / |omega| inside its slot's
        (outside, at ``min_speed``): it holds a steady distance off its slot
        and keeps the formation. That is why this is warned of
        (:class:`TurnSpeedWarning`), not refused as a lateral acceleration
        beyond its limit is (:meth:`turn_beyond_lateral_limit`). In still air
        every slot of a straight leg flies at the nominal airspeed, within the
        limits. In the steady ``wind`` (:class:`PathWind`) of a ground-fixed
        path the demand varies round the turn, and the follower is off its
        slot over the part beyond the limit; on a straight leg each UAV needs
        its air velocity V t_hat - w, from V - W with the wind to V + W against
        it, and one held to a limit falls behind (runs ahead of) its slot or,
        the leader, its path while it flies the leg.
        """
        demands = self._demands(offsets, wind)
        messages = []
        if not demands:  # straight legs in still air: every slot at the nominal airspeed
            return messages
        for name, limit, sign in (("max_speed", self.max_speed, 1.0), ("min_speed", self.min_speed, -1.0)):
            excess = [sign * ((case.demand.fastest if sign > 0 else case.demand.slowest) - limit) for case in demands]
            worst = int(np.argmax([values.max() for values in excess]))
            if excess[worst].max() <= 0.0:
                continue
            beyond = np.logical_or.reduce([values > 0.0 for values in excess])
            still = next((values for case, values in zip(demands, excess) if case.wind == 0.0), None)
            messages.append(self._speed_message(offsets, demands[worst], wind, name, limit, sign,
                                                int(np.count_nonzero(beyond)), still))
        return messages

    def _speed_message(self, offsets, case: "PartDemand", wind, name: str, limit: float, sign: float, count: int,
                       still: np.ndarray | None) -> str:
        """The :class:`TurnSpeedWarning` of ``name`` (limit m/s; ``sign`` 1: a maximum) for the worst ``case``;
        ``count`` slots beyond the limit anywhere, ``still`` the still-air excess of each slot (m/s) if evaluated."""
        needed = case.demand.fastest if sign > 0 else case.demand.slowest
        i = int(np.argmax(sign * (needed - limit)))
        excess, turn = sign * (needed[i] - limit), case.part.course is None
        more, side, change = ("more", "inside", "lower") if sign > 0 else ("less", "outside", "raise")
        where = "" if case.wind == 0.0 else f" {case.part.name} in {_wind_text(case, wind)}"  # still air: the turn
        if still is not None and case.wind > 0.0 and still[i] > 0.0:
            where += f" ({limit + sign * still[i]:.4g} m/s in still air, beyond it too)"
        if turn and case.wind == 0.0:
            held = f"on a circle {excess / abs(case.part.turn_rate):.2g} m {side} the slot's, a steady distance off it"
        elif turn:
            held = "over part of the turn, off its slot there"
        else:
            held = (f"{'falling behind' if sign > 0 else 'running ahead of'} its {'path' if i == 0 else 'slot'} at "
                    f"up to {excess:.2g} m/s while it flies the leg")
        lead = f"{self.leader_path.turn_rate_deg_s:g} deg/s at airspeed" if turn else "airspeed"
        others = "" if count == 1 else f" ({count} slots in all)"
        rate = " or the turn rate" if sign > 0 else " or lower the turn rate"
        fix = f"{change} the airspeed{rate if turn else ''}"
        move = f", move the slot toward the turn's {side}" if turn and i != 0 else ""
        air = ", fly the path in the air mass (leader_path.frame = 'air')" if case.wind > 0.0 else ""
        return (f"flight.{name}: {lead} {self.airspeed:g} m/s makes {_slot_name(offsets, i)} need an airspeed of "
                f"{needed[i]:.4g} m/s{where}, {more} than {name} = {limit:g} m/s{others}: it flies at {name}, "
                f"{held}; {fix}{move}{air}, or {'raise' if sign > 0 else 'lower'} {name}")

    def turn_wind(self, wind_speed: float) -> float:
        """The steady wind (m/s) the slot checks use, given the wind's steady speed ``wind_speed`` (m/s): its size
        for a ground-fixed path, 0 for an air-frame path (it drifts with the air mass, as in still air)."""
        return abs(float(wind_speed)) if self.leader_path.frame == "ground" else 0.0

    def check_slots(self, offsets: np.ndarray, wind: "PathWind | None" = None) -> None:
        """Refuse slots of ``offsets`` ((n, 2), m) that cannot be held (:meth:`refuse_unflyable_slots`), and warn
        once per limit (:class:`TurnSpeedWarning`) if one needs an airspeed beyond it anywhere on the path, in
        still air or in the steady ``wind`` (:class:`PathWind`; None: still air only,
        :meth:`beyond_speed_limits`)."""
        self.refuse_unflyable_slots(offsets, wind)
        for message in self.beyond_speed_limits(offsets, wind):
            warnings.warn(message, TurnSpeedWarning, stacklevel=caller_stacklevel())

    def refuse_unflyable_slots(self, offsets: np.ndarray, wind: "PathWind | None" = None) -> None:
        """Raise ScenarioError if a slot of ``offsets`` ((n, 2), m) cannot be held in the turn, in still air or in
        the steady ``wind`` (:class:`PathWind`; None: still air, :meth:`turn_beyond_lateral_limit`).

        A ground-fixed turn in a wind of the airspeed or more is refused: the
        leader would have to fly at zero airspeed down the wind.
        """
        parts = self.path_parts()
        turning = [self.turn_wind(speed) for part, speed in zip(parts, () if wind is None else wind.speeds)
                   if part.course is None]
        if turning and turning[0] >= self.airspeed:
            raise ScenarioError(f"flight.leader_path.frame: a ground-fixed turn in a steady wind of up to "
                                f"{turning[0]:.4g} m/s, at least the airspeed {self.airspeed:g} m/s, cannot be flown "
                                "(the leader would need zero airspeed down the wind); raise the airspeed, weaken the "
                                "wind, or set frame = 'air'")
        beyond = self.turn_beyond_lateral_limit(offsets, wind)
        if beyond is not None:
            raise ScenarioError(f"flight.leader_path.turn_rate_deg_s: {beyond}")

    @property
    def max_turn_rate(self) -> float:
        """Turn-rate limit in rad/s."""
        return math.radians(self.max_turn_rate_deg_s)

    def path(self) -> LeaderPath:
        """The leader's path, flown at the nominal airspeed."""
        return self.leader_path.to_path(self.airspeed)

    def build(self, n_agents: int) -> "FormationFlight":
        """The control source for ``n_agents`` UAVs (leader included); ScenarioError if the slots overlap."""
        from wingwatch.flight.source import FormationFlight

        return FormationFlight(self, n_agents)


def _slot_name(offsets: np.ndarray, i: int) -> str:
    """How a message names agent ``i`` of ``offsets`` ((n, 2) forward, left, m): the leader, or the agent and
    its slot."""
    return "the leader" if i == 0 else f"agent {i} in its slot ({offsets[i, 0]:g}, {offsets[i, 1]:g}) m"


def _wind_text(case: "PartDemand", wind: "PathWind") -> str:
    """How a message names the steady wind of ``case``: its bound and, on a straight leg, its direction."""
    if case.part.course is None:
        return f"a steady wind of up to {case.wind:.4g} m/s"
    own = ", each UAV its own" if wind.own else ""
    return f"a steady wind of up to {case.wind:.4g} m/s either way along {wind.direction_deg:g} deg{own}"


class PathPart(NamedTuple):
    """A part of the leader's path flown steadily, as the slot checks see it (:meth:`FlightConfig.path_parts`).

    Attributes
    ----------
    name : how a message names it ("round the turn", "on the leg from waypoint 0 to 1", ...).
    turn_rate : its turn rate, rad/s (> 0 left; 0 on a straight leg).
    course : a straight leg's ground course, rad from the x axis; None for a turn (it meets every course).
    start, end : when its reference point enters it and leaves it for good, s (end inf: never).
    """

    name: str
    turn_rate: float
    course: float | None
    start: float
    end: float


class PathWind(NamedTuple):
    """The steady wind the slot checks fly the leader's path in (:meth:`FlightConfig.check_slots`).

    Attributes
    ----------
    speeds : a bound on the size of the steady wind over each part of :meth:`FlightConfig.path_parts`, m/s.
    direction_deg : the direction the wind blows along (either way: a wind's speed may take either sign), deg.
    own : every UAV flies in a wind of its own (of the same bound), not the formation in one.
    """

    speeds: tuple[float, ...]
    direction_deg: float = 0.0
    own: bool = False


class PartDemand(NamedTuple):
    """What a part of the path takes of every slot (:func:`steady_turn_demand`) in a steady wind (m/s, 0: none)."""

    part: PathPart
    wind: float
    demand: "TurnDemand"


class TurnSpeedWarning(WingwatchWarning):
    """A slot of the leader's path needs an airspeed beyond ``min_speed`` .. ``max_speed`` on some part of it: its
    follower flies off it there (:meth:`FlightConfig.beyond_speed_limits`).

    Not of turns alone, whatever its name says (kept for the filters that name it): a turn, in still air or in
    wind, and in a steady wind of a ground-fixed path every straight leg too (the straight path, the leg before
    ``turn_start``, each leg between waypoints; :meth:`FlightConfig.path_parts`), where a UAV needs V - W to
    V + W and one held to a limit falls behind (runs ahead of) its slot, or the leader its path.
    """


#: Courses at which a ground-fixed turn in wind is evaluated (every 0.25 deg, the first into the wind's direction,
#: so that the leader's extremes, flying down and into the wind, are among them).
TURN_COURSES = 1440

#: Winds of the leader, 0 .. W, at which a turn is evaluated when every UAV flies in a wind of its own.
LEADER_WINDS = 9

#: Slots evaluated together by :func:`steady_turn_demand` in wind (bounds its work arrays to a few MB).
_SLOT_CHUNK = 512


class TurnDemand(NamedTuple):
    """What holding each slot of a steady turn (or straight leg) takes: the least and largest airspeed (m/s) over
    it and the largest lateral acceleration (m/s^2)."""

    slowest: np.ndarray
    fastest: np.ndarray
    lateral: np.ndarray


def steady_turn_demand(speed: float, turn_rate: float, offsets: np.ndarray, wind_speed: float = 0.0,
                       courses: np.ndarray | None = None, own_wind: bool = False) -> TurnDemand:
    """Airspeed range (m/s) and peak lateral acceleration (m/s^2) of each slot of a steady turn over the ground.

    The leader's reference point flies a ground circle at ``speed`` V and
    ``turn_rate`` omega (rad/s, > 0 left; 0: a straight leg). A slot
    o = (forward, left) of ``offsets`` (n, 2) is fixed in the frame of the
    leader's heading. In still air (``wind_speed`` 0, or an air-frame path)
    the slot turns with it at omega and moves at
    v_L + omega J o = (V - omega left, omega forward) in that frame: a
    constant airspeed V_i, and a lateral acceleration |omega| V_i.

    In a steady wind W (m/s) of any direction the leader keeps its ground
    speed V and crabs: its airspeed |V t_hat - W| runs from V - W to V + W
    round the turn, its heading turns at the varying rate
    psi' = (v_a x a_g) / V_a^2, and its lateral acceleration
    V_a psi' = omega (v_g . e_psi) stays at most V omega (reached flying
    straight down and into the wind). A slot rides on the heading, so it
    moves at v_g + psi' J R(psi) o, with the acceleration
    a_g + psi'' J R(psi) o - psi'^2 R(psi) o; its airspeed and the component
    of its acceleration normal to its air velocity are evaluated at
    ``TURN_COURSES`` courses round the turn (the worst case over a full
    turn, so the wind's direction does not matter), or at ``courses`` (rad,
    the ground course less the direction the wind blows toward: a straight
    leg's). The leader's values are exact; a slot's to about 1e-6 of their
    spread. V > W is required for a turn (the caller checks it).

    With ``own_wind`` each UAV flies in a steady wind of its own of any speed
    from -W to W along the wind's direction (per-UAV draws of the same
    bound): the slot's motion is that of the leader's wind w_L, its follower's
    airspeed |v_s - w_i|. For each w_L the extremes over w_i are exact (the
    airspeed's at w_i = +-W and at the w_i nearest the slot's along-wind
    velocity, the lateral acceleration's at +-W and where the air velocity is
    nearest normal to the acceleration); w_L, which moves a slot only through
    the heading it swings, is evaluated at ``LEADER_WINDS`` values from 0 to W
    (-w_L is the same turn half a turn on). On a straight leg the slots
    move with the leader's ground velocity whatever its wind, so every slot
    needs from V_min to V_max of the air velocity V t_hat - w, w from -W to W:
    a leg is evaluated with ``own_wind``, the steady wind any speed up to the
    bound, either way.

    Examples
    --------
    A slot 20 m right of a leader turning left at 0.1 rad/s, 20 m/s: 22 m/s and 2.2 m/s^2 in still air; in a
    5 m/s wind the leader flies at 15 to 25 m/s and needs at most V omega = 2 m/s^2 still. A straight leg
    at 20 m/s in a wind of up to 5 m/s blowing at 60 deg to it: sqrt(20^2 -+ 2 20 5 cos 60 deg + 5^2).

    >>> [value.round(9).tolist() for value in steady_turn_demand(20.0, 0.1, np.array([[0.0, 0.0], [0.0, -20.0]]))]
    [[20.0, 22.0], [20.0, 22.0], [2.0, 2.2]]
    >>> [float(value[0].round(9)) for value in steady_turn_demand(20.0, 0.1, np.zeros((1, 2)), wind_speed=5.0)]
    [15.0, 25.0, 2.0]
    >>> leg = steady_turn_demand(20.0, 0.0, np.zeros((1, 2)), 5.0, np.radians([60.0]), own_wind=True)
    >>> [round(float(value[0]) ** 2, 9) for value in leg]
    [325.0, 525.0, 0.0]
    """
    offsets = np.asarray(offsets, dtype=float)
    if wind_speed == 0.0:
        slot_speed = np.hypot(speed - turn_rate * offsets[:, 1], turn_rate * offsets[:, 0])
        return TurnDemand(slot_speed, slot_speed.copy(), abs(turn_rate) * slot_speed)
    if courses is None:
        courses = np.linspace(0.0, 2.0 * np.pi, TURN_COURSES, endpoint=False)
    courses = np.asarray(courses, dtype=float)[:, None]
    leader_winds = np.linspace(0.0, wind_speed, LEADER_WINDS) if own_wind and turn_rate != 0.0 else [wind_speed]
    parts = [_demand_in_wind(speed, turn_rate, offsets[start:start + _SLOT_CHUNK], leader_wind, courses,
                             wind_speed if own_wind else None)
             for start in range(0, offsets.shape[0], _SLOT_CHUNK) for leader_wind in leader_winds]
    slowest, fastest, lateral = (np.stack(values).reshape(-1, len(leader_winds), values[0].size)
                                 for values in zip(*parts))
    return TurnDemand(slowest.min(axis=1).ravel(), fastest.max(axis=1).ravel(), lateral.max(axis=1).ravel())


def _demand_in_wind(speed: float, turn_rate: float, offsets: np.ndarray, leader_wind: float, courses: np.ndarray,
                    own_wind: float | None) -> TurnDemand:
    """:func:`steady_turn_demand` with the leader in a wind of ``leader_wind`` (m/s) blowing toward +x, at the
    ground ``courses`` (C, 1) (rad, rows) for the slots of ``offsets`` (columns): each follower in the leader's
    wind, or (``own_wind`` W, m/s) at its worst in one of -W .. W."""
    gx, gy = speed * np.cos(courses), speed * np.sin(courses)  # ground velocity, m/s
    ax, ay = -turn_rate * gy, turn_rate * gx  # its acceleration, m/s^2
    wx, wy = gx - leader_wind, gy  # air velocity
    air2 = wx * wx + wy * wy
    cross, dot = wx * ay - wy * ax, wx * ax + wy * ay
    rate = cross / air2  # heading rate psi', rad/s
    rate_dot = (turn_rate ** 2 * leader_wind * gy * air2 - 2.0 * cross * dot) / air2 ** 2  # psi'', rad/s^2
    heading = np.arctan2(wy, wx)
    c, s = np.cos(heading), np.sin(heading)
    qx = offsets[None, :, 0] * c - offsets[None, :, 1] * s  # the slot R(psi) o from the leader, m
    qy = offsets[None, :, 0] * s + offsets[None, :, 1] * c
    vx, vy = gx - rate * qy, gy + rate * qx  # the slot's ground velocity
    sx = ax - rate_dot * qy - rate ** 2 * qx  # its acceleration
    sy = ay + rate_dot * qx - rate ** 2 * qy
    if own_wind is None:
        winds = [leader_wind]
    else:  # the extremes over the follower's wind: see steady_turn_demand
        normal = np.divide(sy * vy, sx, out=np.zeros_like(sx), where=sx != 0.0)
        winds = [-own_wind, own_wind, np.clip(vx, -own_wind, own_wind), np.clip(vx + normal, -own_wind, own_wind)]
    airspeed, lateral = zip(*(_airspeed_and_lateral(vx - wind, vy, sx, sy) for wind in winds))
    return TurnDemand(np.min(airspeed, axis=(0, 1)), np.max(airspeed, axis=(0, 1)), np.max(lateral, axis=(0, 1)))


def _airspeed_and_lateral(ux: np.ndarray, uy: np.ndarray, sx: np.ndarray, sy: np.ndarray):
    """Airspeed (m/s) of the air velocity (ux, uy) and the size of the acceleration (sx, sy) normal to it (m/s^2)."""
    airspeed = np.hypot(ux, uy)
    normal = np.abs(ux * sy - uy * sx)  # at zero airspeed: at most the acceleration's size
    return airspeed, np.divide(normal, airspeed, out=np.hypot(sx, sy), where=airspeed > 0.0)


def load_flight_config(data: dict[str, Any]) -> FlightConfig:
    """Validate a ``[flight]`` table; errors become one ScenarioError naming each bad field.

    >>> load_flight_config({"airspeed": 0})
    Traceback (most recent call last):
    ...
    wingwatch.errors.ScenarioError: invalid [flight] table: flight.airspeed: Input should be greater than 0 (got 0)
    """
    try:
        return FlightConfig.model_validate(data)
    except ValidationError as error:
        raise ScenarioError("invalid [flight] table: " + format_validation_error(error, "flight")) from None


def format_validation_error(error: ValidationError, prefix: str) -> str:
    """One line per problem of a [flight] table: dotted field path, message (an unknown key's with the keys of
    its table, :func:`~wingwatch.sections.error_message`) and the offending value."""
    lines = []
    for item in error.errors():
        setting = (item["ctx"]["setting"],) if item["type"] == SETTING_ERROR else ()
        where = ".".join(str(part) for part in (prefix, *item["loc"], *setting))
        message = error_message(item, FlightConfig)
        told = item["type"] in ("value_error", SETTING_ERROR, "extra_forbidden")  # the message says what was given
        value = f" (got {item['input']!r})" if not told and "input" in item else ""
        lines.append(f"{where}: {message}{value}")
    return "; ".join(lines)
