"""Where the control input u of eq. 3 comes from: the ControlSource interface.

The simulator asks a :class:`ControlSource` for the commanded input u_cmd of
every agent, one block of time steps at a time, and for the input u_applied
that the failed or healthy actuators actually deliver. The estimator is told
u_cmd (what the flight computer knows); the plant receives u_applied.

Implementations: :class:`ZeroInput` (the null source), :class:`SignalInput`
(a prescribed open-loop signal) and the formation flight layer
(:mod:`wingwatch.flight`), which computes u by PNG guidance. A new source
plugs in without touching the simulator.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from wingwatch.actuators import ActuatorBank
from wingwatch.errors import SimulationError

if TYPE_CHECKING:
    from wingwatch.signals import WindField

__all__ = ["ControlBlock", "ControlSource", "ZeroInput", "SignalInput", "FORMATION_NEEDS_THE_LEADER"]

#: Why the flight layer refuses a starting graph in which some follower cannot hear the leader
#: (:attr:`ControlSource.leader_required` of :class:`~wingwatch.flight.FormationFlight`).
FORMATION_NEEDS_THE_LEADER = (
    "the flight layer flies each follower to its slot in the leader's frame, computed from the leader's "
    "broadcast, which this follower would never receive (one cut off during a run dead-reckons the leader from "
    "the last broadcast it heard; one cut off from the start has none): add links so that the leader's "
    "information reaches every UAV, or run without the flight layer")


@dataclass
class ControlBlock:
    """Control inputs over one block of K steps for R runs and N agents.

    Attributes
    ----------
    u_cmd : ndarray, shape (K, R, N, m)
        Commanded input (m/s^2 for the paper's lateral acceleration).
    u_applied : ndarray, shape (K, R, N, m)
        Input after actuator failures.
    extra : dict of str to ndarray
        Further per-step variables of the source, each of shape (K, R, N)
        (for the flight layer: positions, headings, slot errors, ...).
    """

    u_cmd: np.ndarray
    u_applied: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)


class ControlSource(ABC):
    """Template for anything that produces the agents' control inputs."""

    #: Names and units of the per-step variables in :attr:`ControlBlock.extra`.
    extra_variables: dict[str, str] = {}

    #: The long name (the results' CF ``long_name``: what it is, in words) of each of :attr:`extra_variables`;
    #: a variable left out is described by its name.
    extra_long_names: dict[str, str] = {}

    #: Whether :meth:`advance` reads ``wind_velocity`` (the simulator skips building it otherwise).
    uses_wind: bool = True

    #: Why every follower must receive the leader's information from the start for this source, or None when
    #: none needs it: a starting graph that leaves some without it is then refused with this reason
    #: (:meth:`~wingwatch.topology.Topology.check_leader_reach`; None: simulated, with a warning).
    leader_required: str | None = None

    #: Whether u is open loop, independent of the plant's states (so it cannot stabilise an unstable A: the
    #: simulation warns when it is built, :mod:`wingwatch.roundoff`). False, the default, claims nothing: a source
    #: that may feed the state back, whose growth the run watches.
    open_loop: bool = False

    #: Whether the command u_cmd is 0 at every step for certain, before any supervisor's compensation
    #: (:class:`ZeroInput`). An actuator failure whose output under a zero command is 0 then cannot act
    #: (:meth:`wingwatch.simulate.Simulation.idle_actuator_failures`). False, the default, claims nothing: a
    #: source whose command is not known before it runs (:class:`SignalInput` calls a function of the user's).
    commands_zero: bool = False

    def check_formation(self, n_agents: int, n_inputs: int) -> None:
        """Refuse (ScenarioError) a formation of ``n_agents`` agents whose model has ``n_inputs`` inputs that
        this source cannot drive; the simulation calls it when built, so a mismatch is refused before a run.

        The default accepts any: a source that fits itself to the shapes :meth:`reset` gives.
        """

    def check_wind(self, wind: WindField | None, duration: float) -> None:
        """Refuse (ScenarioError) or warn of a ``wind`` (None: calm air) that this source cannot fly in over a run of
        ``duration`` s; the simulation calls it when built, after :meth:`check_formation`.

        The default accepts any: a source whose command does not depend on the wind.
        """

    @abstractmethod
    def reset(self, n_runs: int, n_agents: int, n_inputs: int, actuators: ActuatorBank,
              rngs: list[np.random.Generator]) -> None:
        """Prepare for a new batch of ``n_runs`` runs (one generator per run)."""

    @abstractmethod
    def advance(self, times: np.ndarray, dt: float, wind_velocity: np.ndarray | None,
                compensation: np.ndarray | None = None, record: np.ndarray | None = None) -> ControlBlock:
        """Inputs at ``times`` (K,), the start of each step of length ``dt`` (s).

        ``wind_velocity`` (K, R, N, 2) in m/s is the wind each agent meets, or
        None when there is no wind. ``compensation`` (R, N, m), when given, is
        subtracted from the command before the actuator (fault accommodation).
        ``record`` (K,) bool, when given, marks the steps whose extra
        variables the caller keeps; a source may then return extras of shape
        (count, R, N) for those steps only.
        """


class ZeroInput(ControlSource):
    """The null control source: u_cmd = 0 (the paper's A is Hurwitz, so this is stable)."""

    uses_wind = False
    open_loop = True
    commands_zero = True

    def reset(self, n_runs, n_agents, n_inputs, actuators, rngs) -> None:
        self._shape = (n_runs, n_agents, n_inputs)
        self._actuators = actuators

    def advance(self, times, dt, wind_velocity, compensation=None, record=None) -> ControlBlock:
        u_cmd = np.zeros((times.size,) + self._shape)
        if compensation is not None:
            u_cmd -= compensation[None]
        u_applied = self._actuators.apply_block(times, u_cmd) if self._actuators.any else u_cmd
        return ControlBlock(u_cmd, u_applied)


class SignalInput(ControlSource):
    """An open-loop input u(t) = signal(t), the same for every run and agent.

    Parameters
    ----------
    signal : callable
        Maps times (K,) in s to inputs of shape (K,) or (K, m).
    """

    uses_wind = False
    open_loop = True

    def __init__(self, signal: Callable[[np.ndarray], np.ndarray]) -> None:
        self.signal = signal

    def reset(self, n_runs, n_agents, n_inputs, actuators, rngs) -> None:
        self._shape = (n_runs, n_agents, n_inputs)
        self._actuators = actuators

    def advance(self, times, dt, wind_velocity, compensation=None, record=None) -> ControlBlock:
        values = np.asarray(self.signal(times), dtype=float)
        steps, inputs = times.size, self._shape[2]
        if values.shape not in ((steps,), (steps, 1), (steps, inputs)):
            raise SimulationError(f"SignalInput signal returned shape {values.shape} at {steps} times; expected "
                                  f"(K,) or (K, m) = ({steps},) or ({steps}, {inputs}), the model having m = "
                                  f"{inputs} input(s)")
        values = values.reshape(steps, 1, 1, -1)
        u_cmd = np.broadcast_to(values, (times.size,) + self._shape).copy()
        if compensation is not None:
            u_cmd -= compensation[None]
        u_applied = self._actuators.apply_block(times, u_cmd) if self._actuators.any else u_cmd
        return ControlBlock(u_cmd, u_applied)
