"""FormationFlight: the formation's PNG guidance as the control source of eq. 3.

The command u_cmd that the PNG law (eq. 2) computes for UAV i is the input
u_i of its linearized model (eq. 3), as in the paper; the estimator is told
u_cmd. The actuator model (eqs. 17-18) turns it into u_applied, the lateral
acceleration the airframe delivers, which is both the u_i the linear plant
receives and the acceleration flown by the planar kinematics of eq. 1. See
docs/flight.md for what the two layers' states mean.
"""

from __future__ import annotations

import math

import numpy as np

from wingwatch.actuators import ActuatorBank
from wingwatch.errors import ScenarioError, SimulationError
from wingwatch.flight.config import FlightConfig
from wingwatch.flight.kernel import EXTRA_VARIABLES, fly_block
from wingwatch.inputs import ControlBlock, ControlSource

__all__ = ["FormationFlight"]

_NO_WIND = np.zeros((1, 1, 1, 2))
_NO_COMPENSATION = np.zeros(1)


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
        Slot of every agent in the leader's frame (forward, left), m.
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

    #: Per-step flight variables in :attr:`ControlBlock.extra` and their units.
    extra_variables = dict(EXTRA_VARIABLES)

    def __init__(self, config: FlightConfig, n_agents: int) -> None:
        self.config = config
        self.n_agents = n_agents
        self.offsets = np.ascontiguousarray(config.formation.offsets_for(n_agents))
        self.path = config.path()
        self._path_arrays = self.path.kernel_arrays()
        self._gp = np.array([
            config.png_gain, config.lookahead, float(config.los_rate == "relative"), float(config.feedforward),
            config.speed_gain, config.speed_time_constant, config.min_speed, config.max_speed,
            config.max_longitudinal_accel, config.max_lateral_accel, config.max_turn_rate,
            float(self.path.frame == "air"), config.leader_rate_filter,
        ])

    # ------------------------------------------------------------------
    def reset(self, n_runs: int, n_agents: int, n_inputs: int, actuators: ActuatorBank,
              rngs: list[np.random.Generator]) -> None:
        """Place every UAV at its start (followers at slot + initial offset) for a batch of ``n_runs`` runs."""
        if n_agents != self.n_agents:
            raise ScenarioError(f"the flight layer was built for {self.n_agents} UAVs; the simulation has {n_agents}")
        if n_inputs != 1:
            raise ScenarioError(f"the flight layer produces one input (lateral acceleration, m/s^2); "
                                f"the model has {n_inputs} inputs")
        if actuators.shape != (n_runs, n_agents, n_inputs):
            raise ScenarioError(f"actuator bank has shape {actuators.shape}, expected {(n_runs, n_agents, n_inputs)}")
        if len(rngs) != n_runs:
            raise ScenarioError(f"need one random generator per run: got {len(rngs)} for {n_runs} runs")
        self.n_runs = n_runs
        self._actuator_lanes = actuators.flat()
        lanes = n_runs * n_agents
        self._drift = np.zeros((n_runs, 2))
        self._link = np.ones(lanes, dtype=np.bool_)
        self._place(rngs)
        self._omega = np.zeros(lanes)
        self._omega_filtered = np.zeros(n_runs)
        self._c, self._s = np.cos(self._psi), np.sin(self._psi)
        leader = np.arange(0, lanes, n_agents).repeat(n_agents)
        self._known = np.column_stack([
            self._x[leader], self._y[leader], self._psi[leader], self._c[leader], self._s[leader],
            self._speed[leader], self._omega[leader],
            self._speed[leader] * self._c[leader], self._speed[leader] * self._s[leader]])

    @property
    def leader_link(self) -> np.ndarray:
        return self._link.reshape(self.n_runs, self.n_agents)

    def _place(self, rngs: list[np.random.Generator]) -> None:
        config = self.config
        x0, y0, vx0, vy0 = self.path.reference(0.0)[:4]
        psi_l = math.atan2(vy0, vx0)
        start = np.tile(self.offsets[1:] + np.asarray(config.initial_offset), (self.n_runs, 1, 1))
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
        self._x, self._y, self._psi = x.reshape(-1), y.reshape(-1), psi.reshape(-1)
        self._speed = np.full(self._x.size, config.airspeed)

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
        wind = _NO_WIND if wind_velocity is None else np.ascontiguousarray(wind_velocity, dtype=float)
        if wind_velocity is not None and wind.shape != (K, R, N, 2):
            raise SimulationError(f"wind_velocity must have shape {(K, R, N, 2)} (m/s), got {wind.shape}")
        comp = _NO_COMPENSATION
        if compensation is not None:
            comp = np.ascontiguousarray(np.asarray(compensation, dtype=float).reshape(R, N, -1)[..., 0].reshape(-1))
        u_cmd, u_applied = np.empty((K, lanes)), np.empty((K, lanes))
        if record is None:
            record_slot = np.arange(K)
        else:
            mask = np.asarray(record, dtype=bool)
            if mask.shape != (K,):
                raise SimulationError(f"record must be a boolean mask of shape {(K,)}, got {mask.shape}")
            record_slot = np.where(mask, np.cumsum(mask) - 1, -1)
        n_records = int(record_slot.max(initial=-1)) + 1
        extra = np.empty((len(EXTRA_VARIABLES), n_records, lanes))
        fly_block(times, float(dt), wind, wind_velocity is not None, comp, compensation is not None,
                  self._x, self._y, self._psi, self._c, self._s, self._speed, self._omega,
                  self._omega_filtered, self._known, self._link,
                  self._drift, self.offsets, *self._path_arrays, self._gp, *self._actuator_lanes,
                  u_cmd, u_applied, extra, record_slot)
        if not (np.all(np.isfinite(self._x)) and np.all(np.isfinite(self._y))):
            raise SimulationError(f"the formation flight diverged (non-finite position) by "
                                  f"t = {times[-1] + dt:.4g} s; check the limits and the step dt")
        return ControlBlock(u_cmd.reshape(K, R, N, 1), u_applied.reshape(K, R, N, 1),
                            {name: extra[j].reshape(n_records, R, N) for j, name in enumerate(EXTRA_VARIABLES)})
