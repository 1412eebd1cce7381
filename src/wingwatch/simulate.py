"""The time loop: plant, distributed estimator, faults, disturbances and control.

Numerical method
----------------
Time runs on a uniform grid t_k = k dt. A grid step that contains a
scheduled event (a fault or actuator-failure onset, a wind break point) in
its interior is split there, so every event falls on a step boundary and
results do not depend on where an event lies inside a step. Inputs (u, f, d)
are evaluated at the start of each (sub)step and held over it; the linear
plant and the estimator's local dynamics are then integrated *exactly* by
their zero-order-hold matrices. The distributed output error zeta2 is
computed from the neighbours' zeta1 at the start of each step and held
(one exchange per sample), see :mod:`wingwatch.kernels`.

Steps are grouped into blocks of equal length; each block is one call of the
compiled kernel for all runs and agents at once, so the Python overhead is
per block, not per step or per agent. Block boundaries never change results.
Blocks end at events and, when a supervisor acts, at each of its instants;
a supervisor that only watches gets the states sampled at its instants
inside long blocks instead (``Supervisor.watch``).
"""

from __future__ import annotations

import collections
import functools
import math
import numbers
import warnings
from dataclasses import dataclass, field
from typing import Callable, Collection, Iterator, Literal

import numpy as np
import scipy.sparse as sp
import xarray as xr

from wingwatch.actuators import ActuatorBank, ActuatorFailure, IdleActuatorFailureWarning
from wingwatch.comms import CommunicationFailure, CommunicationSchedule
from wingwatch.errors import (BatchCouplingError, ConfigurationError, SimulationError, SimulationInterrupted,
                              caller_stacklevel, seconds)
from wingwatch.formatting import counted, listed
from wingwatch.estimator import ErrorSystem, IntermediateEstimator, UnstableEstimatorWarning
from wingwatch.interrupts import deferred_interrupt
from wingwatch.inputs import ControlBlock, ControlSource, ZeroInput
from wingwatch.kernels import advance_plant_estimator
from wingwatch.memory import MemoryEstimate, check_memory, zeroed_records
from wingwatch.model import CHANNEL_VECTORS, LinearModel
from wingwatch.presets import has_printed_gain_matrices
from wingwatch.provenance import channel_coordinates, file_attrs, setup_variables, unit_attrs
from wingwatch.reconfigure import FormationGraph, warn_of_planned_graph_changes
from wingwatch.roundoff import (RoundOffWarning, fault_scale, largest_fault, open_loop_message, predicted_swamp_time,
                                scale_chunk, scale_times, state_limit, swamped_message, unstable_open_loop)
from wingwatch.results import FORMATION_AGENT_DIM
from wingwatch.supervision import (FORMATION_AGENT, ErrorSystemCache, Event, GainGuard, SampledView, Supervisor,
                                   SupervisorView, supervisors_for_start)
from wingwatch.signals import DisturbanceModel, FaultSchedule, Sinusoid, component_rng
from wingwatch.systems import zoh_discretize
from wingwatch.timing import (decimal_multiples, supervisor_instants, warn_if_aliased, warn_if_records_miss_the_error,
                              warn_of_late_starts, warn_of_sample_period)
from wingwatch.topology import Topology, agent_indices, agent_keyed, check_rewire
from wingwatch.values import first_non_finite

__all__ = ["Simulation", "PartialResults", "Block", "time_blocks", "Event", "RESULT_VARIABLES", "RESULT_CHANNELS",
           "result_channels", "FORMATION_AGENT_DIM", "recorded_agent_indices"]

#: The channel dimension of each trajectory variable of :meth:`Simulation.run` (dims run, time, agent, then this
#: one, e.g. ('run', 'time', 'agent', 'fault'), without run for a single run; None: no channel dimension). The
#: control source's extras and the event table come besides.
RESULT_CHANNELS = {"x": "state", "x_hat": "state", "f": "fault", "f_hat": "fault", "d": "disturbance",
                   "u": "input", "u_cmd": "input", "y": "output", "residual": "output", "wind_speed": None,
                   "f_equivalent": "fault"}
#: The trajectory variables of :meth:`Simulation.run`.
RESULT_VARIABLES = tuple(RESULT_CHANNELS)

#: The dimension of the per-UAV variables of the whole formation (``fault_onset``, ``departure_time``,
#: ``pinning``, the supervisors' outputs) in the results of a run whose ``record_agents`` leaves UAVs out; the
#: trajectories keep ``agent``, of the recorded UAVs. Absent when every UAV is recorded (all on ``agent``).


def recorded_agent_indices(labels: list[str], record_agents: Collection[str | int] | None) -> np.ndarray:
    """The indices of the UAVs ``record_agents`` names (labels or indices; None: every UAV), increasing.

    Raises ConfigurationError naming the UAVs the formation (``labels``) lacks
    (:func:`~wingwatch.topology.agent_indices`), those named more than once
    (a label and its index count as the same UAV), and a list out of the
    formation's order, giving that order.
    """
    if record_agents is None:
        return np.arange(len(labels))
    given = [record_agents] if isinstance(record_agents, (str, int, np.integer)) else list(record_agents)
    if not given:
        raise ConfigurationError("record_agents is empty: name at least one UAV to record (or leave it out to record "
                                 "every UAV)")
    found = agent_indices(given, labels, "record_agents", ConfigurationError)
    repeated = [labels[k] for k in sorted(k for k, count in collections.Counter(found).items() if count > 1)]
    if repeated:
        raise ConfigurationError(f"record_agents names {', '.join(repeated)} more than once")
    if found != sorted(found):
        raise ConfigurationError(f"record_agents must list the UAVs in the formation's order, as the results hold "
                                 "them: "
                                 f"{', '.join(labels[k] for k in sorted(found))}, not "
                                 f"{', '.join(labels[k] for k in found)}")
    return np.array(found, dtype=np.int64)


def step_too_long(errors: ErrorSystem, dt: float) -> str | None:
    """Why steps of ``dt`` s make the simulated estimator diverge on ``errors``' graph, or None when they do not.

    The simulator holds zeta2 (eq. 10) over each step; its step maps
    (:meth:`~wingwatch.estimator.ErrorSystem.sampled_spectral_radius`) must
    have spectral radius below 1, even when eq. 14 is Hurwitz.
    """
    radius = errors.sampled_spectral_radius(dt)
    if radius < 1:
        return None
    return (f"the step dt = {dt:g} s is too long for these gains: with zeta2 (eq. 10) exchanged once per step, the "
            f"simulated estimator is unstable (spectral radius {radius:.4g} >= 1 of its step map, "
            "ErrorSystem.sampled_spectral_radius) although eq. 14 is Hurwitz, so the estimates diverge; steps up to "
            f"about {errors.largest_stable_step(dt):.3g} s keep it stable")


def equivalent_fault_recorded(model: LinearModel, estimator_input: str, actuator_failures: bool) -> bool:
    """The rule of :meth:`Simulation.records_equivalent_fault` (for a campaign's memory plan too)."""
    return estimator_input == "commanded" and actuator_failures and model.input_errors_are_faults()


def _fault_channels_reached(model: LinearModel) -> np.ndarray:
    """(q, m) bool: the fault channels an error on each input reaches (:meth:`Simulation.fault_onsets`).

    Those where the input's column of F^+ B is not zero (relative to the
    column's largest entry: round-off of the pseudo-inverse is not a reach)
    when the model's input errors are faults through F; every channel when not.
    """
    if not model.input_errors_are_faults():
        return np.ones((model.n_faults, model.n_inputs), dtype=bool)
    gain = np.abs(model.fault_input_gain())
    return gain > 1e-9 * gain.max(axis=0, initial=0.0)


def result_channels(model: LinearModel, name: str) -> int:
    """Channels per agent and record of the trajectory variable ``name`` (``RESULT_CHANNELS``) for ``model``."""
    sizes = {"state": model.n_states, "fault": model.n_faults, "disturbance": model.n_disturbances,
             "input": model.n_inputs, "output": model.n_outputs, None: 1}
    return sizes[RESULT_CHANNELS[name]]

def recorded_channel_counts(model: LinearModel, names: Collection[str], equivalent_fault: bool, wind: bool,
                            extras: Collection[str] = ()) -> dict[str, int | None]:
    """The rule of :meth:`Simulation.recorded_channels`, for a campaign's memory plan too: of the trajectory
    variables ``names``, those a run records, each with its channels per UAV and record (None: no channel
    dimension).

    ``f_equivalent`` only where ``equivalent_fault``
    (:func:`equivalent_fault_recorded`), ``wind_speed`` only with a
    ``wind`` model, the control source's ``extras`` (one value per UAV and
    record each) where named.
    """
    recorded = {name: result_channels(model, name) if RESULT_CHANNELS[name] else None
                for name in _LONG_NAMES if name in names}
    if not equivalent_fault:
        recorded.pop("f_equivalent", None)
    if not wind:
        recorded.pop("wind_speed", None)
    recorded.update({name: None for name in extras if name in names})
    return recorded


def record_count(duration: float, dt: float, record_dt: float) -> int:
    """Records of a run of ``duration`` s at steps of ``dt`` s recorded every ``record_dt`` s: one every
    ``record_dt`` from t = 0 to before ``duration`` (:attr:`Simulation.n_records`)."""
    return -(-int(round(duration / dt)) // int(round(record_dt / dt)))


def record_bytes(channels: dict[str, int | None], n_records: int, n_runs: int, n_agents: int) -> dict[str, int]:
    """Bytes of each recorded variable of ``channels`` (:func:`recorded_channel_counts`): float64 over
    (``n_records``, ``n_runs``, ``n_agents``: the UAVs recorded) and its channels, as the recorder allocates it."""
    per_channel = 8 * n_records * n_runs * n_agents
    return {name: per_channel * (count or 1) for name, count in channels.items()}

#: Largest number of (step x lane x channel) input values held in memory per block.
BLOCK_ELEMENT_BUDGET = 4_000_000

#: Values per lane and step a block's inputs hold besides u_cmd, u, f and d (the wind, the control source's own),
#: in the rule of :func:`block_inputs`.
BLOCK_EXTRA_CHANNELS = 8


#: Values per lane a run holds besides the stacked state z and the kernel's two residual buffers: the kernel's lane,
#: UAV and run indices, the lane index they are computed from, and the departure times.
LANE_VALUES = 5

#: Formations larger than this (the paper's four UAVs) are told of ``record_agents`` by a refusal for memory.
FEW_UAVS = 4

#: Bytes of a Python int in a list (its pointer and the int object): a run's list of the UAVs in formation.
PYTHON_INT_BYTES = 36


def block_inputs(lanes: int, model: LinearModel) -> int:
    """Input values per step of a block of ``lanes`` (runs x UAVs) lanes of ``model``."""
    return lanes * (2 * model.n_inputs + model.n_faults + model.n_disturbances + BLOCK_EXTRA_CHANNELS)


def block_steps(lanes: int, model: LinearModel) -> int:
    """Most steps of a block of ``lanes`` lanes: its inputs within ``BLOCK_ELEMENT_BUDGET`` values (one at least)."""
    return max(1, BLOCK_ELEMENT_BUDGET // block_inputs(lanes, model))

#: Largest formation whose error system (eq. 14) a Simulation checks for stability when built.
STABILITY_CHECK_LIMIT = 500

#: Most steps of dt a run may take. Below 2**32 steps float64 resolves the step count duration / dt to 2**-20 of
#: a step, within the 1e-6 of a step by which a Simulation takes duration as a whole number of steps; from about
#: 2**33 on, rounding alone decides that (duration = 536964678.18 s at dt = 0.07 s is refused). A run that long
#: takes half an hour for 4 UAVs at the simulator's 1e7 agent-steps/s.
MAX_STEPS = 2 ** 32


def check_record_period(duration: float, record_dt: float) -> None:
    """Refuse (:class:`~wingwatch.errors.ConfigurationError`) a ``record_dt`` not shorter than ``duration``.

    The run records every record_dt from t = 0 on, so such a run would hold the
    single record at t = 0 (``time = [0.]``) and look like a result. The one
    rule of :class:`Simulation` and of a scenario's ``[simulation]`` table,
    whose keys the message names.
    """
    if record_dt >= duration:
        raise ConfigurationError(f"record_dt ({record_dt:g} s) must be shorter than duration ({duration:g} s): the run "
                                 "records every record_dt from t = 0 on, so it would hold the one record at t = 0")


def check_step_count(duration: float, dt: float) -> None:
    """Refuse (:class:`~wingwatch.errors.ConfigurationError`) a run of more than :data:`MAX_STEPS` steps of ``dt``.

    Checked before anything is sized by the run's length, so that a
    mistyped duration (1e12 s) or step (1e-9 s) is an error naming both
    rather than an allocation of terabytes.
    """
    steps = duration / dt
    if steps > MAX_STEPS:
        raise ConfigurationError(f"duration = {seconds(duration)} at dt = {seconds(dt)} is {steps:.3g} steps; a run "
                                 f"takes at most 2**32 = {MAX_STEPS:.3g}, beyond which float64 cannot tell whether the "
                                 "duration is a whole number of steps: shorten the duration or lengthen dt")


@dataclass(frozen=True)
class Block:
    """Consecutive steps of equal length ``dt`` starting at ``times``.

    ``record_slot[k]`` is the output sample taken at the start of step k, or -1;
    the samples of a block are consecutive.
    """

    times: np.ndarray
    dt: float
    record_slot: np.ndarray


def time_blocks(duration: float, dt: float, record_every: int, events: list[float],
                max_steps: int, cut_period: float | None = None) -> Iterator[Block]:
    """Cut [0, duration) into blocks of equal steps, splitting grid steps at events.

    Every event also starts a block, so that whatever acts between blocks
    (radio failures, departures) acts exactly at its time. ``cut_period``
    (s), when given, also ends a block at every multiple of it (supervisors
    such as a health monitor act at those instants). An event on
    the grid whose grid time k * dt falls short of it by rounding (30 * 0.03 =
    0.8999999999999999 < 0.9) starts its step at the event time itself, so an
    input switching on at t >= t_event acts from that step on.
    """
    n_steps = int(round(duration / dt))
    interior = {}
    on_grid = {}  # step -> event time that k * dt misses by rounding only
    boundaries = set()  # steps at which an on-grid event starts a block
    for t_event in events:
        k = int(math.floor(t_event / dt + 1e-9))
        offset = t_event - k * dt
        if 0 <= k < n_steps and offset > 1e-9 * dt and dt - offset > 1e-9 * dt:
            interior.setdefault(k, []).append(offset)
        j = int(round(t_event / dt))
        if 0 < j < n_steps and abs(t_event - j * dt) <= 1e-9 * dt:
            boundaries.add(j)
        if 0 <= j < n_steps and j * dt < t_event <= j * dt + 1e-9 * dt:
            # e.g. 30 * 0.03 = 0.8999999999999999 < 0.9: start the step at the
            # event itself, so that inputs switching at t_event act on it
            on_grid[j] = max(on_grid.get(j, t_event), t_event)
    cut_every = None if cut_period is None else max(1, int(round(cut_period / dt)))
    k = 0
    while k < n_steps:
        if k in interior:
            offsets = sorted(set(interior[k])) + [dt]
            start = 0.0
            for j, end in enumerate(offsets):
                slot = np.array([k // record_every if (j == 0 and k % record_every == 0) else -1])
                t_start = on_grid.get(k, k * dt) if j == 0 else k * dt + start
                yield Block(np.array([t_start]), end - start, slot)
                start = end
            k += 1
            continue
        stop = min(n_steps, k + max_steps)
        next_event = min((e for e in interior.keys() | boundaries if e > k), default=n_steps)
        stop = min(stop, next_event)
        if cut_every is not None:
            stop = min(stop, (k // cut_every + 1) * cut_every)
        steps = np.arange(k, stop)
        slots = np.where(steps % record_every == 0, steps // record_every, -1)
        times = steps * dt
        for j in on_grid:
            if k <= j < stop:
                times[j - k] = on_grid[j]
        yield Block(times, dt, slots)
        k = stop


def _real_array(values) -> np.ndarray:
    """``values`` as a float array; TypeError for complex numbers, whose imaginary part a cast to float drops with
    no more than a ComplexWarning."""
    given = np.asarray(values)
    if np.iscomplexobj(given):
        raise TypeError("a state is real: complex numbers have no place in it")
    return np.array(given, dtype=float)


@dataclass
class Simulation:
    """A fully built simulation: estimator, graph, signals, control and time grid.

    The agents of ``faults``, ``actuator_failures`` and ``communication`` are
    each an index 0..N-1 or a label of ``topology`` (as in ``record_agents``);
    labels are read against the topology when the simulation is built, and
    those attributes then hold indices (a resolved copy of what named labels,
    :meth:`FaultSchedule.resolved <wingwatch.signals.FaultSchedule.resolved>`,
    :meth:`CommunicationFailure.resolved <wingwatch.comms.CommunicationFailure.resolved>`).

    Parameters
    ----------
    estimator : IntermediateEstimator
        Model and gains (the same for every agent).
    topology : Topology
        Communication graph; its adjacency weights the distributed term.
    faults : FaultSchedule
        Additive faults f through F, per agent given by its index or its label.
    disturbances : DisturbanceModel
        Damage and wind disturbances d through E.
    actuator_failures : dict of int or str to list of ActuatorFailure
        Failures of the control input (eqs. 17-18) per agent, given by its
        index or its label. One that cannot act, its output 0 under the zero
        input, is warned of and counts as no fault (:meth:`idle_actuator_failures`).
    control : ControlSource
        Where u comes from (default: zero input).
    duration, dt, record_dt : float
        Simulated time, integration step and output sample period (s);
        ``duration`` and ``record_dt`` must be multiples of ``dt``, and
        ``record_dt`` shorter than ``duration`` (:func:`check_record_period`). The metrics are computed on
        the records: a ``record_dt`` too coarse for the estimation error's fastest oscillatory mode is warned
        of (:class:`~wingwatch.timing.CoarseRecordWarning`); ``record_dt = dt`` records the simulation itself.
    seed : int
        Base seed; run r draws from streams keyed by (seed, r, component).
    estimator_input : {"commanded", "applied"}
        The u the estimator is told: the command (realistic when an actuator
        fails silently) or the input actually applied.
    initial_state : array_like, shape (n,) or (N, n), optional
        x(0) of the plants; estimates start at zero.
    attrs : dict
        Extra attributes for the results (scenario text, name).
    communication : list of CommunicationFailure
        Radio failures, each of an agent given by its index or its label;
        the graph in force changes at their start and end, and a failure
        that leaves the formation removes its UAV (eq. 20 -> eq. 21) with
        the ``rewire`` rule. A failure that starts once its UAV has left
        never acts (the radio is shut down): an
        :class:`~wingwatch.errors.UnusedSettingWarning` names it.
    supervisors : list of Supervisor
        Components called every ``supervisor_period`` seconds (health
        monitor, collision handling), each asked once when the simulation is
        built to warn of what it cannot do in it (:meth:`Supervisor.advise`:
        the health monitor's faults below J_th). One that acts ends a block at each of
        its instants; passive ones (``Supervisor.passive``: they only watch)
        get the states sampled at their instants after each block. A
        supervisor made for other gains, another starting graph or other
        disturbances (a copy by ``dataclasses.replace(sim, estimator=...)``,
        ``topology=...`` or ``disturbances=...``, or one passed by hand from
        another simulation) is replaced by a copy of it made for this
        simulation's (:meth:`Supervisor.for_start`: the health monitor's J_th
        is recomputed, a wind model without a bound refused, with a
        :class:`~wingwatch.health.RecomputedThresholdWarning` when it
        changes, except in a copy: :class:`~wingwatch.supervision.StartedSupervisors`),
        and the original simulation keeps its own.
    supervisor_period : float
        Seconds between the supervisors' instants, a whole number of steps
        ``dt`` (the first instant is at t = supervisor_period). The one
        source of their timing: they read it as ``view.period`` (the health
        monitor counts its window in it), and a supervisor set for another
        period is refused (:meth:`Supervisor.check_period`).
    rewire : str or callable
        Rule for the links that replace a leaving UAV's (Topology.remove_agent),
        checked when the simulation is built (:func:`~wingwatch.topology.check_rewire`).
    gain_guard : GainGuard, optional
        Re-verifies the gains after every reconfiguration and decides what
        happens when they are no longer certified (default: stop the run).
        The default guard holds the gains to their norm on the starting graph;
        for designed gains, ``GainGuard(result.estimator, topology,
        certificate=result)`` checks them against the design's certificate
        and certified gamma, as a scenario's guard does.
    time_grid_checked : bool
        Whether the caller has already warned of what the time grid leaves
        out: faults and failures starting at or after the end
        (:class:`~wingwatch.timing.ShortRunWarning`), sinusoidal faults and
        gusts at or above the Nyquist rate of dt
        (:class:`~wingwatch.timing.AliasedSignalWarning`), hold periods of
        the damage and wind shorter than dt or between steps
        (:class:`~wingwatch.timing.SamplePeriodWarning`). False (default):
        the simulation warns of them, naming the objects it was given;
        :meth:`~wingwatch.scenario.Scenario.build` gives True, having warned
        in the terms of the scenario file's keys.
    graph_changes_checked : bool
        Whether the caller has already warned of what the planned radio
        failures do: one that starts once its UAV has left
        (:class:`~wingwatch.errors.UnusedSettingWarning`), and their effect
        on the leader's reach: a departure that cuts UAVs off
        (:class:`~wingwatch.reconfigure.CutOffByDepartureWarning`) or whose
        rewiring joins UAVs cut off from the start
        (:class:`~wingwatch.reconfigure.JoinedByRewiringWarning`), a failure
        that cuts UAVs off while it lasts
        (:class:`~wingwatch.reconfigure.CutOffByRadioFailureWarning`). False
        (default): the simulation warns of them, naming ``communication[k]``
        and ``rewire`` (:func:`~wingwatch.reconfigure.warn_of_planned_graph_changes`);
        :meth:`~wingwatch.scenario.Scenario.build` gives True, having warned
        by the same code in the terms of the scenario file's keys.
    record : collection of str, optional
        The trajectory variables :meth:`run` records when it is given no
        ``variables`` (names in ``RESULT_VARIABLES`` or the control
        source's extras; default: all of them). A scenario's ``[simulation]
        record``.
    record_agents : collection of str or int, optional
        The UAVs whose trajectories :meth:`run` records (labels or indices
        of the formation, each once, in the formation's order; default: all).
        Every UAV is simulated and supervised alike; only the trajectory
        variables are recorded for these alone, along the results' ``agent``
        dimension, while what covers the whole formation (``fault_onset``,
        ``departure_time``, the graph's ``pinning``, the supervisors' outputs)
        moves to the dimension ``formation_agent`` (:data:`FORMATION_AGENT_DIM`)
        when some UAVs are left out. A scenario's ``[simulation] record_agents``.

    Attributes
    ----------
    error_systems : ErrorSystemCache
        The error systems of the graphs its runs meet, each built once for the
        gain guard, the step check and the supervisors
        (:meth:`~wingwatch.supervision.SupervisorView.error_system`); its own,
        made anew for a copy (``dataclasses.replace``).
    estimates_converge : bool or None
        Whether the estimation error of the starting graph decays as
        simulated: eq. 14 Hurwitz and its sampling at ``dt`` stable, and no
        open-loop unstable plant whose round-off eps |x| is predicted to swamp
        the estimates within the run (:mod:`wingwatch.roundoff`; False: every
        estimate diverges, or never converges, which was warned of; None: not
        checked, a graph of more than ``STABILITY_CHECK_LIMIT`` agents).

    Examples
    --------
    Other gains on a built simulation, to compare estimators on the same
    scenario: a copy by ``dataclasses.replace``, whose health monitor and
    gain guard are made for the new gains (:meth:`Supervisor.for_start`,
    :meth:`GainGuard.for_start`), the original's left as they were. Here the
    decentralised estimator (rho2 = 0), with J_th of its own:

    >>> import dataclasses
    >>> from wingwatch.estimator import IntermediateEstimator
    >>> from wingwatch.scenario import load_scenario
    >>> sim = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 2.0}, faults=[]).build()
    >>> gains = dataclasses.replace(sim.estimator.gains, rho2=0.0)
    >>> alone = dataclasses.replace(sim, estimator=IntermediateEstimator(sim.estimator.model, gains))
    >>> alone.supervisors[0] is sim.supervisors[0], alone.supervisors[0].threshold.made_for(alone.estimator,
    ...                                                                                     alone.topology)
    (False, True)
    """

    estimator: IntermediateEstimator
    topology: Topology
    faults: FaultSchedule
    disturbances: DisturbanceModel
    actuator_failures: dict[int, list[ActuatorFailure]] = field(default_factory=dict)
    control: ControlSource = field(default_factory=ZeroInput)
    duration: float = 400.0
    dt: float = 0.01
    record_dt: float = 0.1
    seed: int = 0
    estimator_input: Literal["commanded", "applied"] = "commanded"
    initial_state: np.ndarray | None = None
    attrs: dict = field(default_factory=dict)
    communication: list[CommunicationFailure] = field(default_factory=list)
    supervisors: list[Supervisor] = field(default_factory=list)
    supervisor_period: float = 0.1
    rewire: str = "lowest_follower"
    gain_guard: GainGuard | None = None
    time_grid_checked: bool = False
    graph_changes_checked: bool = False
    record: Collection[str] | None = None
    record_agents: Collection[str | int] | None = None

    def __post_init__(self) -> None:
        self._check_types()
        self._resolve_agent_labels()
        if self.record is not None:
            self.record = self.kept_variables(self.record)
        self.recorded_agent_indices = recorded_agent_indices(self.topology.labels, self.record_agents)
        if self.record_agents is not None:
            self.record_agents = tuple(self.topology.labels[k] for k in self.recorded_agent_indices)
        model = self.estimator.model
        n_agents = self.topology.n_agents
        for name in ("duration", "dt", "record_dt"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
                raise ConfigurationError(f"{name} must be a positive number of seconds, got {value!r}")
            setattr(self, name, float(value))  # a numpy scalar as well
        check_step_count(self.duration, self.dt)
        check_record_period(self.duration, self.record_dt)
        check_rewire(self.rewire)
        if abs(self.duration / self.dt - round(self.duration / self.dt)) > 1e-6:
            raise ConfigurationError(f"duration {seconds(self.duration)} is not a multiple of dt {seconds(self.dt)}")
        self.record_every = int(round(self.record_dt / self.dt))
        if self.record_every < 1 or abs(self.record_dt / self.dt - self.record_every) > 1e-6:
            raise ConfigurationError(f"record_dt {seconds(self.record_dt)} must be a multiple of dt {seconds(self.dt)}")
        if self.estimator_input not in ("commanded", "applied"):
            raise ConfigurationError(f"estimator_input must be 'commanded' or 'applied', got {self.estimator_input!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or not 0 <= self.seed < 2 ** 63:
            raise ConfigurationError(f"seed must be an integer in 0 .. 2**63 - 1, got {self.seed!r}")
        ActuatorBank(self.actuator_failures, 1, n_agents, model.n_inputs)  # refuses unknown agents and inputs now
        self.control.check_formation(n_agents, model.n_inputs)
        self.control.check_wind(self.disturbances.wind, self.duration)
        if self.disturbances.n_disturbances != model.n_disturbances:
            raise ConfigurationError(f"disturbance model has {counted(self.disturbances.n_disturbances, 'channel')}; "
                                     f"the model has {counted(model.n_disturbances, 'disturbance channel')}")
        try:
            x0 = np.zeros((n_agents, model.n_states)) if self.initial_state is None else _real_array(
                self.initial_state)
        except (TypeError, ValueError) as exc:  # text, ragged lists, complex numbers
            raise ConfigurationError(f"initial_state must be numbers, of shape ({model.n_states},) or ({n_agents}, "
                                     f"{model.n_states}), got {self.initial_state!r:.80} ({exc})") from None
        if x0.shape == (model.n_states,):
            x0 = np.tile(x0, (n_agents, 1))
        if x0.shape != (n_agents, model.n_states):
            raise ConfigurationError(f"initial_state must have shape ({model.n_states},) or "
                                     f"({n_agents}, {model.n_states}), got {np.shape(self.initial_state)}")
        if not np.all(np.isfinite(x0)):
            raise ConfigurationError("initial_state must be finite; it holds NaN or infinity")
        self.initial_state = x0
        self.topology.check_leader_reach(self.control.leader_required).require_default_pinning()
        if not self.graph_changes_checked:
            warn_of_planned_graph_changes(dict(enumerate(self.communication)), self.topology, self.rewire)
        self.error_systems = ErrorSystemCache()  # the guard's and the supervisors', one per graph and estimator
        self.estimates_converge = self._check_that_estimates_converge()
        self._warn_if_records_miss_the_error()
        self._warn_if_round_off_will_swamp()
        if not (math.isfinite(self.supervisor_period) and self.supervisor_period > 0):
            raise ConfigurationError(f"supervisor_period must be > 0 s, got {self.supervisor_period}")
        if self.supervisors and abs(self.supervisor_period / self.dt - round(self.supervisor_period / self.dt)) > 1e-6:
            raise ConfigurationError(f"supervisor_period {seconds(self.supervisor_period)} must be a multiple of dt "
                                     f"{seconds(self.dt)}")
        for supervisor in self.supervisors:
            supervisor.check_period(self.supervisor_period)
        if self.gain_guard is None:
            self.gain_guard = GainGuard(self.estimator, self.topology)
        else:  # a copy with another graph or estimator (dataclasses.replace) gets a guard of its own
            self.gain_guard = self.gain_guard.for_start(self.estimator, self.topology)
        # and supervisors of its own where theirs were made for others (the health monitor's J_th)
        self.supervisors = supervisors_for_start(self.supervisors, self.estimator, self.topology,
                                                 self.error_systems, self.disturbances)
        self._warn_if_outside_the_certified_region()
        if not self.time_grid_checked:
            self._warn_of_what_the_time_grid_leaves_out()
        self._warn_of_idle_actuator_failures()
        self._warn_of_degenerate_gains()
        for supervisor in self.supervisors:
            supervisor.advise(self)

    def _warn_of_what_the_time_grid_leaves_out(self) -> None:
        """Warn of the faults and failures that start at or after the end of the run and of the signals and hold
        periods the step dt misses, each named by the object given and its UAV's label (``time_grid_checked``)."""
        labels = self.topology.labels
        faults = [(f"{labels[agent]}: {fault!r} on fault channel {channel}", fault)
                  for agent, items in self.faults.faults.items() for channel, fault in items]
        starts = [(fault.onset, name) for name, fault in faults]
        starts += [(failure.onset, f"{labels[agent]}: {failure!r}")
                   for agent, items in self.actuator_failures.items() for failure in items]
        starts += [(failure.start, f"{labels[failure.agent]}: {failure!r}") for failure in self.communication]
        warn_of_late_starts(starts, self.duration, "duration")
        for name, fault in faults:
            if isinstance(fault, Sinusoid):
                warn_if_aliased(f"{name}: angular_frequency", fault.angular_frequency, "rad/s", "sinusoid", self.dt,
                                "dt")
        wind = self.disturbances.wind
        for part in (self.disturbances.damage, wind):
            if getattr(part, "sample_period", None) is not None:  # SteadyWind holds no random factor
                warn_of_sample_period(f"{type(part).__name__}.sample_period", part.sample_period, self.dt, "dt")
        if getattr(wind, "gust_frequency_hz", None) is not None:  # WindModel's; SteadyWind has none
            warn_if_aliased(f"{type(wind).__name__}.gust_frequency_hz", wind.gust_frequency_hz, "Hz", "gust", self.dt,
                            "dt")

    def _warn_of_degenerate_gains(self) -> None:
        """Warn (:class:`~wingwatch.estimator.DegenerateGainWarning`) of each gain term that has no effect on the
        estimates (:meth:`~wingwatch.estimator.IntermediateEstimator.degeneracies`: gains all zero, Kbar C = 0).

        Not for the paper's printed gains (eq. 30,
        :func:`~wingwatch.presets.has_printed_gain_matrices`): their inactive distributed term is the paper's
        design, documented (docs/math.md) and stated by ``wingwatch check``, not news in every run of its study.
        """
        if not has_printed_gain_matrices(self.estimator.gains):
            self.estimator.warn_degenerate()

    def idle_actuator_failures(self) -> list[tuple[int, ActuatorFailure]]:
        """The actuator failures (agent, failure) before the end of the run that cannot act: none, unless u = 0
        throughout is certain.

        It is when the control source commands u = 0 at every step
        (:attr:`~wingwatch.inputs.ControlSource.commands_zero`: :class:`~wingwatch.inputs.ZeroInput`, the
        default) and every supervisor is passive (none can set a compensation, which would change the
        command). A failure whose output under a zero command is 0
        (:meth:`~wingwatch.actuators.ActuatorFailure.output_under_zero_command`: lock_in_place,
        loss_of_effectiveness, floating at 0, hard_over at 0) then delivers what the healthy actuator does,
        u = u_cmd = 0 at every step. Like a failure starting at or after the end (warned of as a
        :class:`~wingwatch.timing.ShortRunWarning`), it never acts, and counts as no fault
        (:meth:`fault_onsets`); a hard_over or floating at a nonzero value acts.
        """
        if not self.control.commands_zero or not all(supervisor.passive for supervisor in self.supervisors):
            return []
        return [(agent, failure) for agent, items in self.actuator_failures.items() for failure in items
                if failure.onset < self.duration and failure.output_under_zero_command() == 0.0]

    def _warn_of_idle_actuator_failures(self) -> None:
        """Warn (:class:`~wingwatch.actuators.IdleActuatorFailureWarning`) of the failures that cannot act, each
        named by the object given and its UAV's label."""
        idle = self.idle_actuator_failures()
        if idle:
            names = ", ".join(f"{self.topology.labels[agent]}: {failure!r}" for agent, failure in idle)
            warnings.warn(f"{names}: the control source ({type(self.control).__name__}) commands u = 0 throughout "
                          "and no supervisor corrects the command, so the failed actuator delivers 0, as a healthy "
                          f"one does: {'it never acts and counts' if len(idle) == 1 else 'they never act and count'}"
                          " as no fault (no fault_onset event, fault_onset inf, as for a failure after the end of the "
                          "run); a control source that commands u (SignalInput, the flight layer) exercises a "
                          "failure",
                          IdleActuatorFailureWarning, stacklevel=caller_stacklevel())

    # ------------------------------------------------------------------
    def event_times(self) -> list[float]:
        """Every scheduled instant at which a step boundary is placed."""
        actuator = [f.onset for items in self.actuator_failures.values() for f in items]
        return sorted(set(self.faults.event_times() + self.disturbances.event_times() + actuator
                          + self.communication_schedule.event_times()))

    def __repr__(self) -> str:
        """The simulation in one line: its UAVs, time grid, faults and failures, estimator weights, control and
        supervisors (its matrices are the estimator's and the graph's to print).

        Examples
        --------
        >>> from wingwatch.scenario import load_scenario
        >>> load_scenario("paper_no_wind").build()
        Simulation(4 agents L, F1, F2, F3; 400 s, dt = 0.01 s, recorded every 0.01 s; 3 faults, 0 actuator \
failures, 0 radio failures; rho1 = 0.5, rho2 = 0.5, mu = 1.2; control FormationFlight; supervisors HealthMonitor)
        """
        faults = sum(len(items) for items in self.faults.faults.values())
        actuator = sum(len(items) for items in self.actuator_failures.values())
        supervisors = ", ".join(type(item).__name__ for item in self.supervisors) or "none"
        return (f"Simulation({counted(self.topology.n_agents, 'agent')} {listed(self.topology.labels)}; "
                f"{seconds(self.duration)}, dt = {seconds(self.dt)}, recorded every {seconds(self.record_dt)}; "
                f"{counted(faults, 'fault')}, {counted(actuator, 'actuator failure')}, "
                f"{counted(len(self.communication), 'radio failure')}; {self.estimator.gains.weights_text()}; "
                f"control {type(self.control).__name__}; supervisors {supervisors})")

    def _resolve_agent_labels(self) -> None:
        """Give the agents of the faults, actuator failures and radio failures by index, each label read against
        the topology (:func:`~wingwatch.topology.agent_indices`: an unknown one is a ConfigurationError naming it);
        a fault schedule for another formation size is refused first, its labels unread. The radio failures are
        read by their :class:`~wingwatch.comms.CommunicationSchedule`, made here, which holds them by index."""
        labels, model = self.topology.labels, self.estimator.model
        if self.faults.n_agents != len(labels) or self.faults.n_faults != model.n_faults:
            raise ConfigurationError(f"fault schedule is for {counted(self.faults.n_agents, 'agent')} x "
                                     f"{counted(self.faults.n_faults, 'channel')}; the formation has "
                                     f"{counted(len(labels), 'agent')} x {counted(model.n_faults, 'fault channel')}")
        self.faults = self.faults.resolved(labels)
        self.actuator_failures = agent_keyed(self.actuator_failures, labels, "actuator_failures", ConfigurationError)
        self.communication_schedule = CommunicationSchedule(self.topology, self.communication)
        self.communication = self.communication_schedule.failures

    def _check_types(self) -> None:
        """Refuse a piece of the wrong kind, naming it, before its first use fails somewhere inside."""
        expected = {"estimator": IntermediateEstimator, "topology": Topology, "faults": FaultSchedule,
                    "disturbances": DisturbanceModel, "control": ControlSource, "attrs": dict,
                    "actuator_failures": dict}
        if self.gain_guard is not None:
            expected["gain_guard"] = GainGuard
        for name, kind in expected.items():
            if not isinstance(getattr(self, name), kind):
                given = getattr(self, name)
                raise ConfigurationError(f"Simulation {name} must be {_article(kind.__name__)} {kind.__name__}, got "
                                         f"{type(given).__name__}{_wrong_type_hint(name, given)}")
        for name, kind in (("communication", CommunicationFailure), ("supervisors", Supervisor)):
            items = getattr(self, name)
            wrong = [type(item).__name__ for item in items if not isinstance(item, kind)] if isinstance(
                items, (list, tuple)) else [type(items).__name__]
            if wrong:
                raise ConfigurationError(f"Simulation {name} must be a list of {kind.__name__}, got {', '.join(wrong)}")
        for agent, items in self.actuator_failures.items():
            if not (isinstance(items, (list, tuple)) and all(isinstance(item, ActuatorFailure) for item in items)):
                raise ConfigurationError(f"Simulation actuator_failures[{agent!r}] must be a list of ActuatorFailure")

    def records_equivalent_fault(self) -> bool:
        """Whether the results hold ``f_equivalent``, the fault the estimator sees, f + F^+ B (u - u_cmd).

        They do when an actuator failure can make the input the estimator is
        told differ from the applied one, and the model's input errors are
        faults through F (:meth:`~wingwatch.model.LinearModel.input_errors_are_faults`).
        """
        return equivalent_fault_recorded(self.estimator.model, self.estimator_input,
                                         any(self.actuator_failures.values()))

    def fault_onsets(self) -> np.ndarray:
        """(N, q) the earliest fault onset of each agent and fault channel (s; inf: none).

        The results' ``fault_onset``; the fault metrics' window and convergence
        clock of each channel start from it. An additive fault starts its own
        channel. An actuator failure on input j starts the channels its
        equivalent fault F^+ B (u - u_cmd) reaches (column j of F^+ B) where
        the model's input errors are faults through F; otherwise (the paper's
        model) no equivalent fault says which channels the estimate's response
        reaches, and it starts every channel of its agent.

        An onset at or after ``duration`` never acts (warned of as a
        :class:`~wingwatch.timing.ShortRunWarning`, and given no ``fault_onset``
        event), nor does an actuator failure under a command u = 0 throughout
        whose output is then 0 (:meth:`idle_actuator_failures`, warned of as an
        :class:`~wingwatch.actuators.IdleActuatorFailureWarning`): its channel
        counts as one without a fault, inf, so that the
        metrics score it from the start of the run and detection calls no
        alarm on it a missed detection.
        """
        onset = self.faults.channel_onsets()
        reached = _fault_channels_reached(self.estimator.model)
        for agent, item in self._acting_actuator_failures():
            channels = reached[:, item.channel]
            onset[agent, channels] = np.minimum(onset[agent, channels], item.onset)
        return np.where(onset < self.duration, onset, np.inf)

    def _acting_actuator_failures(self) -> list[tuple[int, ActuatorFailure]]:
        """The actuator failures (agent, failure) but those that cannot act (:meth:`idle_actuator_failures`)."""
        idle = {(agent, id(failure)) for agent, failure in self.idle_actuator_failures()}
        return [(agent, failure) for agent, items in self.actuator_failures.items() for failure in items
                if (agent, id(failure)) not in idle]

    @property
    def n_records(self) -> int:
        """The number of recorded samples: one every ``record_dt`` from t = 0 to before ``duration``."""
        return record_count(self.duration, self.dt, self.record_dt)

    def record_times(self) -> np.ndarray:
        """The times of the recorded samples (s): the results' ``time`` coordinate.

        Record k is at k ``record_dt`` as the decimal ``record_dt`` is written (0.3 s, not the
        0.30000000000000004 s of 3 x 0.1; :func:`~wingwatch.timing.decimal_multiples`), as the supervisor
        instants are, so that ``sel(time=0.3)`` and a window starting at 0.3 s find record 3.
        """
        return decimal_multiples(np.arange(self.n_records), self.record_dt)

    def last_record_time(self) -> float:
        """The time of the last recorded sample (s), without allocating :meth:`record_times` (``wingwatch check``)."""
        return float(decimal_multiples(self.n_records - 1, self.record_dt))

    def _check_that_estimates_converge(self) -> bool | None:
        """Whether the estimates can converge on the starting graph, warning
        (:class:`~wingwatch.estimator.UnstableEstimatorWarning`) when they cannot: the attribute
        ``estimates_converge``.

        They cannot when eq. 14 is not Hurwitz on the graph, or when it is but
        the step dt is too long for the simulated estimator, which holds zeta2
        over each step (:meth:`~wingwatch.estimator.ErrorSystem.sampled_spectral_radius`
        at least 1). Then every estimate diverges (or never converges), and a
        run would report large errors without saying why. Checked at every
        Laplacian eigenvalue for graphs up to ``STABILITY_CHECK_LIMIT``
        agents (a dense eigendecomposition, milliseconds there); larger graphs
        are left to the design's verification (``wingwatch design``): None.
        """
        if self.topology.n_agents > STABILITY_CHECK_LIMIT:
            return None
        errors = self.error_systems(self.estimator, self.topology)[0]
        if not errors.is_hurwitz():
            warnings.warn(f"the estimation error system (eq. 14) is not Hurwitz on this graph (spectral abscissa "
                          f"{errors.spectral_abscissa():.4g} 1/s, not below 0 by more than rounding): the state "
                          "and fault estimates will not converge; check the gains (wingwatch design verifies "
                          "them)", UnstableEstimatorWarning, stacklevel=caller_stacklevel())
            return False
        if reason := step_too_long(errors, self.dt):
            warnings.warn(reason, UnstableEstimatorWarning, stacklevel=caller_stacklevel())
            return False
        return True

    @functools.cached_property
    def largest_fault(self) -> float:
        """The largest |f| of the faults over the run (units of f; 0 without a fault), sampled
        (:func:`~wingwatch.roundoff.largest_fault`); evaluated when first needed, so that a fault signal's bad
        event times are refused by the run, naming them."""
        return largest_fault(self.faults, self.duration, self._fault_values_per_time)

    @property
    def _fault_values_per_time(self) -> int:
        """Fault values (agents x fault channels) the schedule gives a time."""
        return self.topology.n_agents * self.estimator.model.n_faults

    @property
    def fault_scale(self) -> float:
        """The scale the estimates' round-off is compared with: :attr:`largest_fault`, or 1 without a fault."""
        return fault_scale(self.largest_fault)

    def _warn_if_round_off_will_swamp(self) -> None:
        """Warn (:class:`~wingwatch.roundoff.RoundOffWarning`) when the plant is open-loop unstable and the
        control source open loop (:attr:`~wingwatch.inputs.ControlSource.open_loop`), naming the unstable
        eigenvalues and about when the round-off eps |x| swamps the estimates; ``estimates_converge`` is then
        False if that falls within the run.

        The growth starts from |x(0)| plus the largest fault (a fault excites the plant at about its size), else
        from the fault scale: a rough time, which the run's own check (:meth:`_BatchRun.watch_round_off`) replaces
        by the measured one.
        """
        unstable = unstable_open_loop(self.estimator.model)
        if not unstable.size or not self.control.open_loop:
            return
        start = float(np.abs(self.initial_state).max()) + self.largest_fault or self.fault_scale
        warnings.warn(open_loop_message(unstable, type(self.control).__name__, start, self.fault_scale,
                                        self.duration), RoundOffWarning, stacklevel=caller_stacklevel())
        if predicted_swamp_time(float(unstable[0].real), start, state_limit(self.fault_scale)) <= self.duration:
            self.estimates_converge = False

    def _warn_if_outside_the_certified_region(self) -> None:
        """Warn (:class:`~wingwatch.estimator.UnstableEstimatorWarning`) when the gains' certificate does not cover
        the graph.

        The gain guard's certificate (designed gains, or a design file's
        stored region) is checked by :func:`~wingwatch.design.still_certified`:
        extreme eigenvalues (sparse Lanczos) or Gershgorin disks above
        ``DENSE_SPECTRUM_LIMIT`` agents, so at any size, where the dense
        Hurwitz check of :meth:`_check_that_estimates_converge` stops at
        ``STABILITY_CHECK_LIMIT``. Below that limit it warns only if the
        Hurwitz check did not.
        """
        certificate = self.gain_guard.certificate
        if certificate is None or certificate.gains is not self.estimator.gains:
            return
        from wingwatch.design import still_certified  # deferred: cvxpy is only needed when designing

        ok, reason = still_certified(certificate, self.topology)
        hurwitz_checked = self.topology.n_agents <= STABILITY_CHECK_LIMIT
        if not ok and not (hurwitz_checked and not self.error_systems(self.estimator, self.topology)[0].is_hurwitz()):
            warnings.warn(f"the estimator gains are not certified on this {self.topology.n_agents}-agent graph: "
                          f"{reason}; the estimates may not converge (wingwatch design certifies gains for "
                          "a graph)", UnstableEstimatorWarning, stacklevel=caller_stacklevel())

    def run(self, runs: int | np.ndarray = 1, progress: Callable[[float], None] | None = None,
            variables: Collection[str] | None = None) -> xr.Dataset:
        """Simulate a batch of runs and return the results Dataset.

        Parameters
        ----------
        runs : int or array of int
            Number of runs (indices 0..runs-1) or explicit run indices; run r
            draws its random signals from (seed, r), whatever the batch.
        progress : callable, optional
            Called with the completed fraction (0..1) after each block.
        variables : collection of str, optional
            Record only these trajectory variables (names in ``RESULT_VARIABLES``
            or control-source extras; default: all). A campaign's metrics need
            ``f``, ``f_hat`` and ``d`` only; recording the full estimator state
            of long batches costs memory and time. The event table and
            ``fault_onset`` are always included.

        Returns
        -------
        xarray.Dataset
            Variables ``x``, ``x_hat``, ``f``, ``f_hat``, ``d``, ``u``,
            ``u_cmd``, ``y``, ``residual`` (and ``wind_speed``, control-source
            extras) over ``time``, ``agent`` and channel dimensions, with a
            leading ``run`` dimension when more than one run is simulated;
            the channels named as the model names them (``fault`` coordinate
            ``model.fault_names``, ...). Also, once for all runs, the model,
            the gains and the starting graph
            (:data:`wingwatch.provenance.SETUP_VARIABLES`).

        Raises
        ------
        SimulationInterrupted
            Ctrl-C during the run: it stops at the end of the block under way;
            ``exc.partial.dataset()`` holds what was simulated (:class:`PartialResults`).
        SimulationError
            The run cannot go on (e.g. it diverged); ``exc.partial`` holds what
            was simulated before.
        """
        if progress is not None and not callable(progress):
            raise ConfigurationError(f"progress must be a callable progress(fraction) or None, got "
                                     f"{type(progress).__name__} {progress!r:.80}")
        run_indices = _run_indices(runs)
        keep = self.kept_variables(variables)
        check_memory(self.memory_estimate(run_indices, keep), f"this run ({self.records_phrase(run_indices.size)})",
                     lambda: self.fewer_agents_peak(lambda agents: self.memory_estimate(run_indices, keep, agents)))
        return _BatchRun(self, run_indices).execute(progress, keep)

    def _warn_if_records_miss_the_error(self) -> None:
        """Warn (:class:`~wingwatch.timing.CoarseRecordWarning`) when the records of ``f_hat``, on which the
        metrics are computed, are too coarse for the estimation error's fastest oscillatory mode on the starting
        graph (:func:`~wingwatch.timing.warn_if_records_miss_the_error`); graphs up to ``STABILITY_CHECK_LIMIT``
        agents, as the stability check."""
        if self.record_every > 1 and "f_hat" in self.kept_variables() and \
                self.topology.n_agents <= STABILITY_CHECK_LIMIT:
            errors = self.error_systems(self.estimator, self.topology)[0]
            warn_if_records_miss_the_error(errors.mode_poles(), self.record_dt, self.dt)

    def kept_variables(self, variables: Collection[str] | None = None) -> tuple[str, ...]:
        """The trajectory variables to record: ``variables`` (one name or several), else ``record``, else all.

        Raises ConfigurationError naming the unknown names and listing the known
        ones (``RESULT_VARIABLES`` and the control source's extras).
        """
        known = RESULT_VARIABLES + tuple(self.control.extra_variables)
        if variables is None:
            return known if self.record is None else tuple(self.record)
        keep = (variables,) if isinstance(variables, str) else tuple(variables)
        unknown = [name for name in keep if name not in known]
        if unknown:
            raise ConfigurationError(f"unknown result variable(s) {', '.join(map(str, unknown))}; "
                                     f"known: {', '.join(known)}")
        return keep

    def recorded_channels(self, variables: Collection[str] | None = None) -> dict[str, int | None]:
        """The trajectory variables a run records, each with its channels per agent and record.

        The one description of the records: the run allocates its arrays,
        (records, runs, agents) and a channel dimension where the count is
        not None, from it, and :meth:`memory_estimate` counts them from it.
        ``variables`` as for :meth:`run`; ``f_equivalent`` only where
        :meth:`records_equivalent_fault`, ``wind_speed`` only with a wind
        model, each control-source extra without a channel dimension.
        """
        return recorded_channel_counts(self.estimator.model, self.kept_variables(variables),
                                       self.records_equivalent_fault(), self.disturbances.wind is not None,
                                       tuple(self.control.extra_variables))

    def memory_estimate(self, runs: int | np.ndarray = 1, variables: Collection[str] | None = None,
                        recorded_agents: int | None = None) -> MemoryEstimate:
        """The bytes a run of ``runs`` (as for :meth:`run`) holds at its peak: its recorded variables, and besides.

        The variables are those of the results Dataset that grow with the
        run: every trajectory of :meth:`recorded_channels` (float64, the
        results wrap the arrays recorded without a copy) of the UAVs
        recorded (``recorded_agents`` of them: by default those of
        ``record_agents``) and the supervisors' outputs
        (:meth:`~wingwatch.supervision.Supervisor.memory_estimate`).
        Besides them, what the run holds of every UAV, recorded or not
        (:meth:`working_bytes`), and what the supervisors hold. Python,
        numpy and the simulation's own set-up, in memory before the run
        starts, are not counted.
        """
        n_runs, n_agents = _run_indices(runs).size, self.topology.n_agents
        recorded = self.recorded_agent_indices.size if recorded_agents is None else recorded_agents
        estimate = MemoryEstimate(record_bytes(self.recorded_channels(variables), self.n_records, n_runs, recorded),
                                  self.working_bytes(n_runs))
        instants = supervisor_instants(self.duration, self.supervisor_period) if self.supervisors else 0
        for supervisor in self.supervisors:
            estimate = estimate + supervisor.memory_estimate(n_runs, n_agents, instants,
                                                                 model=self.estimator.model)
        return estimate

    def working_bytes(self, n_runs: int) -> dict[str, int]:
        """Bytes a run of ``n_runs`` runs holds besides its records and its supervisors, by what holds them.

        All are of the whole formation, whatever ``record_agents`` records:
        a block's buffers (bounded by ``BLOCK_ELEMENT_BUDGET``), the fault
        samples of the round-off scale (bounded by
        :data:`~wingwatch.roundoff.SCALE_CHUNK_VALUES`), the state of every
        lane (runs x UAVs) and the graph the kernel and the gain guard read.
        """
        return {"block buffers": self._block_bytes(n_runs), "fault scale samples": self._fault_scale_bytes(),
                "formation state": self._lane_bytes(n_runs), "formation graph": self._graph_bytes(n_runs)}

    def _block_bytes(self, n_runs: int) -> int:
        """Bytes of the arrays a block of steps holds (:func:`block_steps`, and no more than the run's steps): its
        inputs (``block_inputs`` values a step), and the state samples at its recorded steps and supervisor
        instants with what is derived from them (as many values again)."""
        model = self.estimator.model
        lanes = n_runs * self.topology.n_agents
        steps = min(block_steps(lanes, model), int(round(self.duration / self.dt)))
        samples = steps // self.record_every + 1
        if self.supervisors:
            samples += int(steps * self.dt / self.supervisor_period) + 1
        stacked = 2 * model.n_states + model.n_faults + model.n_outputs  # z = (x, x_hat, eta_hat), residual
        return 8 * (steps * block_inputs(lanes, model) + 2 * min(samples, steps) * lanes * stacked)

    def _fault_scale_bytes(self) -> int:
        """Bytes of the fault values :attr:`largest_fault` samples at once (a chunk of its times, every UAV)."""
        per_time = self._fault_values_per_time
        return 8 * per_time * scale_chunk(scale_times(self.faults, self.duration).size, per_time)

    def _lane_bytes(self, n_runs: int) -> int:
        """Bytes held per lane (run x UAV) throughout the run: the stacked state z, the kernel's residuals
        (``2 p``) and lane indices, the departure times (``LANE_VALUES`` values besides z)."""
        model = self.estimator.model
        stacked = 2 * model.n_states + model.n_faults  # z = (x, x_hat, eta_hat)
        return 8 * n_runs * self.topology.n_agents * (stacked + 2 * model.n_outputs + LANE_VALUES)

    def _graph_bytes(self, n_runs: int) -> int:
        """Bytes of the formation graph during the run: the kernel's CSR adjacency and the gain guard's signature
        of it (each ``N + 1`` offsets and ``nnz`` indices and weights, 8 bytes each), the kernel's weights per run,
        and each run's list of the UAVs in formation (``PYTHON_INT_BYTES`` a UAV)."""
        n_agents, links = self.topology.n_agents, self.topology.adjacency_sparse.nnz
        return 2 * 8 * (n_agents + 1 + 2 * links) + n_runs * (8 * links + PYTHON_INT_BYTES * n_agents)

    def records_phrase(self, n_runs: int) -> str:
        """The records of a run of ``n_runs``, for a message: "4000 records x 3 run(s) x 4 UAVs" ("x 3 of 1000
        UAVs" when ``record_agents`` leaves some out)."""
        recorded, n_agents = self.recorded_agent_indices.size, self.topology.n_agents
        agents = f"{n_agents}" if recorded == n_agents else f"{recorded} of {n_agents}"
        return f"{self.n_records} records x {n_runs} run(s) x {agents} UAVs"

    def fewer_agents_peak(self, estimate: Callable[[int | None], MemoryEstimate]) -> tuple[int, int] | None:
        """The peak (bytes) ``estimate`` gives a run recording only the leader, and the bytes that saves, for a
        remedy naming ``record_agents``; None where it would not help: a formation of at most ``FEW_UAVS``, or
        one that ``record_agents`` already records part of.

        ``estimate(agents)`` is the function a refusal's own estimate came
        from, given how many UAVs are recorded (None: those of ``record_agents``).
        """
        if self.topology.n_agents <= FEW_UAVS or self.records_some_agents:
            return None
        leader = estimate(1).peak
        return leader, estimate(None).peak - leader

    @property
    def records_some_agents(self) -> bool:
        """Whether ``record_agents`` leaves UAVs out: the results then hold the whole formation's per-UAV
        variables along ``formation_agent`` (:data:`FORMATION_AGENT_DIM`), the trajectories along ``agent``."""
        return self.recorded_agent_indices.size < self.topology.n_agents


@dataclass(frozen=True)
class PartialResults:
    """What a run stopped early had simulated (:class:`~wingwatch.errors.SimulationInterrupted`, and the
    ``partial`` of a :class:`~wingwatch.errors.SimulationError` raised during a run).

    ``until``: the end (s) of the last block simulated; ``reason``: why the
    run stopped. :meth:`dataset` builds the results as ``Simulation.run``
    would have, on the records before ``until`` and the events up to it,
    with the attributes ``simulated_until`` (s) and ``complete = 0``; after
    an error, without the supervisors' outputs (the error may have stopped
    one halfway through an instant). It is built only when asked for: a
    large run's records would otherwise be copied at every error.
    """

    until: float
    reason: str
    _build: Callable[[], xr.Dataset] = field(repr=False)

    def dataset(self) -> xr.Dataset:
        """The results of the part simulated (xarray.Dataset, as ``Simulation.run`` returns)."""
        return self._build()


class _BatchRun:
    """State of one batch while it is being simulated."""

    def __init__(self, sim: Simulation, run_indices: np.ndarray) -> None:
        self.sim = sim
        self.run_indices = run_indices
        model = sim.estimator.model
        self.n_runs, self.n_agents = run_indices.size, sim.topology.n_agents
        self.lanes = self.n_runs * self.n_agents
        self.n, self.m, self.q, self.r, self.p = (model.n_states, model.n_inputs, model.n_faults,
                                                  model.n_disturbances, model.n_outputs)
        self.Cz = np.hstack([model.C, -model.C, np.zeros((self.p, self.q))])
        self.set_estimator(sim.estimator)
        self.n_records = sim.n_records
        self.events: list[Event] = []
        self.departure_time = np.full((self.n_runs, self.n_agents), np.inf)
        self.compensation: np.ndarray | None = None
        self.graphs = [FormationGraph(sim.topology, sim.rewire) for _ in range(self.n_runs)]
        self._active_links: frozenset[int] = frozenset()
        self._verified = [sim.topology.signature()] * self.n_runs  # per run: the graph its gains were checked on
        self.graph_changed = False  # a supervisor made a UAV leave: reconfigure once they have all acted
        self.round_off_warned = False  # a plant state beyond the round-off limit was warned of (watch_round_off)

    # estimator and graph -------------------------------------------------
    def set_estimator(self, estimator: IntermediateEstimator) -> None:
        """Use ``estimator`` from now on (at the start, and after a redesign).

        A redesign must keep the model and mu: the recorded states x_hat and
        eta_hat, and f_hat = eta_hat + S x_hat, keep their meaning only then.
        """
        previous = getattr(self, "estimator", None)
        if previous is not None and (estimator.model is not previous.model or
                                     not np.array_equal(estimator.S, previous.S)):
            raise SimulationError("a redesign must keep the model and mu (S = mu F^T); got a different one")
        self.estimator = estimator
        self._verdicts: dict[tuple, tuple[bool, str]] = {}  # graph signature -> the guard's verdict on these gains
        self.Az, self.Bz = estimator.local_dynamics()
        self.nz = self.Az.shape[0]
        self._zoh_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def _zoh(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        key = round(h, 15)
        if key not in self._zoh_cache:
            self._zoh_cache[key] = tuple(np.ascontiguousarray(M) for M in zoh_discretize(self.Az, self.Bz, h))
        return self._zoh_cache[key]

    def _use_graph(self, topology: Topology) -> None:
        """The same graph in every run."""
        gamma = topology.adjacency_sparse
        self.csr = (gamma.indptr.astype(np.uint64), gamma.indices.astype(np.uint64), gamma.data.astype(float))
        self._update_leader_links([topology] * self.n_runs)

    def effective_topologies(self, t: float) -> list[Topology]:
        """Per run: the formation graph (departures applied) minus the links lost to radio failures at ``t``."""
        schedule = self.sim.communication_schedule
        out = []
        for graph in self.graphs:
            full = graph.full()
            out.append(CommunicationSchedule(full, schedule.failures).topology_at(t) if schedule.failures else full)
        return out

    def refresh_graph(self, t: float) -> None:
        """Rebuild the kernel's adjacency (shared pattern, per-run weights) for the graphs in force at ``t``."""
        topologies = self.effective_topologies(t)
        pattern = topologies[0].adjacency_sparse.copy()
        for topo in topologies[1:]:
            pattern = pattern + topo.adjacency_sparse
        pattern = sp.csr_array(pattern)
        pattern.sum_duplicates()
        pattern.sort_indices()
        rows = np.repeat(np.arange(pattern.shape[0]), np.diff(pattern.indptr))
        cols = pattern.indices
        weights = np.zeros((len(topologies), cols.size))  # no link left (every follower gone): nothing to read
        if cols.size:
            weights = np.stack([np.asarray(topo.adjacency_sparse[rows, cols]).reshape(-1) for topo in topologies])
        self.csr = (pattern.indptr.astype(np.uint64), pattern.indices.astype(np.uint64), weights)
        self._update_leader_links(topologies)

    def _update_leader_links(self, topologies: list[Topology]) -> None:
        """Tell the control source which followers still receive the leader's information (over any path)."""
        links = getattr(self.sim.control, "leader_link", None)
        if links is None:
            return
        unreachable: dict[int, list[int]] = {}  # runs usually share their graph object: search it once
        for run, topology in enumerate(topologies):
            if id(topology) not in unreachable:
                unreachable[id(topology)] = topology.unreachable_from_leader()
            links[run, :] = True
            links[run, unreachable[id(topology)]] = False

    # events ----------------------------------------------------------------
    def emit(self, t: float, run: int, agent: int | None, kind: str, detail: str = "") -> None:
        """Record an event (run is the position in the batch; agent None: the whole formation)."""
        self.events.append(Event(round(float(t), 9), int(self.run_indices[run]),
                                 None if agent is None else int(agent), kind, detail))

    def depart(self, t: float, run: int, agent: int, reason: str) -> None:
        """Remove a UAV from one run's formation, with the rewiring rule, and tell the control source."""
        if np.isfinite(self.departure_time[run, agent]):
            return
        graph = self.graphs[run]
        graph.remove(agent)
        self.departure_time[run, agent] = t
        self.emit(t, run, agent, "departure", reason)
        self.emit(t, run, agent, "reconfiguration", graph.describe())
        depart = getattr(self.sim.control, "depart", None)
        if depart is not None:
            depart(run, agent, t)

    def after_graph_change(self, t: float) -> None:
        """Rebuild the kernel graph and re-verify the gains of every run whose graph changed.

        Each such run gets its own verdict and its own event, as it would
        simulated alone: a departure in one run of a batch neither checks nor
        marks the others. A redesign applies to the whole batch (its runs share
        the estimator), so it is made only when every run's graph is the same;
        when the runs' graphs have parted, :class:`~wingwatch.errors.BatchCouplingError`
        is raised instead (a campaign then simulates the batch's runs one by one).
        """
        self.refresh_graph(t)
        active = self._checked_topologies(t)
        signatures = [topology.signature() for topology in active]
        changed = [run for run in range(self.n_runs) if signatures[run] != self._verified[run]]
        if not changed:
            return
        verdicts = self._verdicts
        for run in changed:
            if signatures[run] not in verdicts:
                verdicts[signatures[run]] = self.sim.gain_guard.check(self.estimator, [active[run]],
                                                                      self.sim.error_systems)
            ok, reason = verdicts[signatures[run]]
            self.emit(t, run, None, "gains_reverified" if ok else "gains_uncertified", reason)
            self._verified[run] = signatures[run]
        failing = [run for run in changed if not verdicts[signatures[run]][0]]
        if failing:
            self._uncertified(t, failing, active, signatures, verdicts[signatures[failing[0]]][1])
        self._warn_if_step_too_long(t, {signatures[run]: active[run] for run in changed})
        view = SupervisorView(self)
        for supervisor in self.sim.supervisors:
            supervisor.after_graph_change(t, view, active)

    def _checked_topologies(self, t: float) -> list[Topology]:
        """Per run, the graph its gains must hold on at ``t``: the UAVs still in formation, links in force."""
        topologies = self.effective_topologies(t)
        return [CommunicationSchedule(g.current, []).nominal if not self.sim.communication else
                _restrict(topo, g.active) for g, topo in zip(self.graphs, topologies)]

    def _uncertified(self, t: float, failing: list[int], active: list[Topology], signatures: list[tuple],
                     reason: str) -> None:
        """Apply the guard's policy to the runs ``failing`` (their gains no longer certified at ``t``)."""
        guard = self.sim.gain_guard
        runs = ", ".join(str(self.run_indices[run]) for run in failing)
        if guard.policy == "stop":
            raise SimulationError(f"at t = {t:.6g} s the estimator gains are no longer certified after the "
                                  f"reconfiguration (run {runs}): {reason}. Set on_uncertified = 'redesign' or "
                                  "'continue' in the scenario to go on")
        if guard.policy != "redesign":
            return
        if len(set(signatures)) > 1:
            raise BatchCouplingError(
                f"at t = {t:.6g} s the gains must be redesigned for run {runs}, whose graph now differs from "
                "other runs' of the batch; the runs of a batch share one estimator, so a redesign for some would "
                "change the others")
        gains = guard.redesign([active[0]])
        self.set_estimator(IntermediateEstimator(self.estimator.model, gains))
        for run in range(self.n_runs):
            self.emit(t, run, None, "redesign", f"gains redesigned for the graph over ({', '.join(active[0].labels)})")

    def _warn_if_step_too_long(self, t: float, topologies: dict[tuple, Topology]) -> None:
        """After a reconfiguration or a redesign: the check of :func:`step_too_long` on each new graph.

        ``topologies``: the new graphs by signature (each distinct graph once).
        """
        for topology in topologies.values():
            if topology.n_agents > STABILITY_CHECK_LIMIT:
                continue
            errors = self.sim.error_systems(self.estimator, topology)[0]
            if errors.is_hurwitz() and (reason := step_too_long(errors, self.sim.dt)):
                warnings.warn(f"at t = {t:.6g} s, on the graph over ({', '.join(topology.labels)}): {reason}",
                              UnstableEstimatorWarning, stacklevel=caller_stacklevel())
                return

    def apply_communication(self, t: float) -> None:
        """Start and end radio failures scheduled at ``t``; leaving UAVs depart."""
        schedule = self.sim.communication_schedule
        if not schedule.failures:
            return
        active = frozenset(k for k, failure in enumerate(schedule.failures) if failure.active(t))
        if active == self._active_links:
            return
        started, ended = active - self._active_links, self._active_links - active
        self._active_links = active
        for k in sorted(ended):
            failure = schedule.failures[k]
            lost = set(failure.lost_entries(self.n_agents))
            if any(lost <= set(schedule.failures[j].lost_entries(self.n_agents)) for j in active
                   if schedule.failures[j].agent == failure.agent):
                continue  # another failure of the same radio is still in force: nothing works again yet
            for run in self._runs_in_formation(failure.agent):
                self.emit(t, run, failure.agent, "link_restored", f"{failure.kind} working again")
        for k in sorted(started):
            failure = schedule.failures[k]
            restored = failure.restored_at(t)
            span = "permanent" if math.isinf(restored) else f"until {restored:.6g} s"
            for run in self._runs_in_formation(failure.agent):
                self.emit(t, run, failure.agent, "link_loss", f"{failure.kind} failure, {span}")
                if failure.leaves_formation:
                    self.depart(t, run, failure.agent, f"communication failure ({failure.kind})")
        self.after_graph_change(t)

    def _runs_in_formation(self, agent: int) -> np.ndarray:
        """The runs in which ``agent`` has not left the formation (a departed UAV's radio is shut down)."""
        return np.flatnonzero(np.isinf(self.departure_time[:, agent]))

    def communication_failed(self) -> np.ndarray:
        """(R, N) bool: UAVs whose radio has a failure in force."""
        failed = np.zeros((self.n_runs, self.n_agents), dtype=bool)
        for k in self._active_links:
            failed[:, self.sim.communication_schedule.failures[k].agent] = True
        return failed

    # the loop ----------------------------------------------------------------
    def current_estimates(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_hat, f_hat, residual) now, shapes (R, N, n), (R, N, q), (R, N, p)."""
        return self.estimates(self.current_lanes())

    def current_lanes(self) -> np.ndarray:
        """The stacked states now, (lanes, nz) in C order: laid out as the recorded samples are, so that the
        estimates computed from them are bit for bit those recorded (a transposed view sums in another order)."""
        return np.ascontiguousarray(self.z.T)

    def estimates(self, z_lanes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_hat, f_hat, residual) of the stacked states ``z_lanes`` (..., lanes, nz), shapes (..., R, N, c)."""
        lanes = self._per_agent(z_lanes)
        x, x_hat = lanes[..., :self.n], lanes[..., self.n:2 * self.n]
        residual = (x - x_hat) @ self.estimator.model.C.T
        return x_hat.copy(), self.fault_estimates(z_lanes), residual

    def fault_estimates(self, z_lanes: np.ndarray) -> np.ndarray:
        """f_hat = eta_hat + S x_hat (eq. 9) of stacked states ``z_lanes`` (..., lanes, nz): (..., R, N, q).

        The same computation as the recorded ``f_hat``, so supervisors see exactly the values stored.
        """
        return _estimated_fault(self._per_agent(z_lanes), self.estimator.S, self.n)

    def _per_agent(self, z_lanes: np.ndarray) -> np.ndarray:
        return z_lanes.reshape(z_lanes.shape[:-2] + (self.n_runs, self.n_agents, self.nz))

    def _lanes(self, values: np.ndarray) -> np.ndarray:
        """(K, R, N, c) per-agent values as the kernel's (K, lanes, c), without a copy when contiguous."""
        return np.ascontiguousarray(values).reshape(values.shape[0], self.lanes, values.shape[-1])

    def execute(self, progress, keep: tuple[str, ...]) -> xr.Dataset:
        sim = self.sim
        sim.disturbances.reset(sim.seed, self.run_indices, self.n_agents)
        actuators = ActuatorBank(sim.actuator_failures, self.n_runs, self.n_agents, self.m)
        sim.control.reset(self.n_runs, self.n_agents, self.m, actuators,
                          [component_rng(sim.seed, r, "flight") for r in self.run_indices])
        self._use_graph(sim.topology)
        self.z = z = np.zeros((self.nz, self.lanes))
        z[:self.n] = np.tile(sim.initial_state, (self.n_runs, 1)).T
        rec = _Recorder(self, sim.recorded_channels(keep))
        wind_direction = None
        if sim.disturbances.wind is not None:
            angle = math.radians(sim.disturbances.wind.direction_deg)
            wind_direction = np.array([math.cos(angle), math.sin(angle)])
        view = SupervisorView(self)
        for supervisor in sim.supervisors:
            supervisor.reset(view)
        period = sim.supervisor_period if sim.supervisors else None
        # blocks end at every supervisor instant only for supervisors that act; passive ones are called
        # after each block for the instants inside it (Supervisor.passive)
        watching_only = all(supervisor.passive for supervisor in sim.supervisors)
        max_steps = block_steps(self.lanes, sim.estimator.model)
        self._record_fault_onsets()
        completed = 0.0  # s: the end of the last block simulated, recorded and supervised
        try:
            with deferred_interrupt() as interrupted:
                for block in time_blocks(sim.duration, sim.dt, sim.record_every, sim.event_times(), max_steps,
                                         None if watching_only else period):
                    if interrupted():  # before a block: a Ctrl-C during the last one leaves the run complete
                        raise SimulationInterrupted(PartialResults(completed, "interrupted (Ctrl-C)",
                                                                   functools.partial(self._results, rec, completed)))
                    self._advance(block, rec, view, period, watching_only, wind_direction)
                    completed = _block_end(block, sim.dt)
                    if progress is not None:
                        progress(min(1.0, completed / sim.duration))
            completed = sim.duration  # the whole run: a supervisor's outputs refused now leave all of it in partial
            return self._results(rec)
        except SimulationError as exc:
            if exc.partial is None:
                exc.partial = PartialResults(completed, str(exc),
                                             functools.partial(self._results, rec, completed, supervisors=False))
            raise

    def _results(self, rec: "_Recorder", until: float | None = None, supervisors: bool = True) -> xr.Dataset:
        """The results Dataset, of the whole run or of its records before ``until`` s and events up to it.

        ``supervisors``: with their outputs (False for a run stopped by an
        error, which may have stopped one of them halfway through an instant).
        """
        outputs = [_outputs_of(s) for s in self.sim.supervisors] if supervisors else []
        ds = _formation_layout(_with_events(rec.dataset(), self, outputs))
        if until is None:
            return ds
        ds = ds.isel(time=slice(0, rec.filled), event=ds["event_time"].values <= until)
        ds.attrs.update(simulated_until=until, complete=0)
        return ds

    def _advance(self, block: Block, rec: "_Recorder", view: SupervisorView, period: float | None,
                 watching_only: bool, wind_direction: np.ndarray | None) -> None:
        """Simulate, record and supervise one block of steps."""
        sim, z = self.sim, self.z
        self.apply_communication(float(block.times[0]))
        f = sim.faults.values(block.times)
        lanes = (block.times.size, self.n_runs, self.n_agents)
        d, wind = sim.disturbances.values(block.times)
        _check_shape(sim.disturbances, "values", "d", d, lanes + (self.r,), "(K, R, N, r)")
        if wind is not None:
            _check_shape(sim.disturbances, "values", "the wind speed", wind, lanes, "(K, R, N)")
        wind_velocity = None if wind is None or not sim.control.uses_wind else _wind_velocity(wind, wind_direction)
        recorded = block.record_slot >= 0
        control = sim.control.advance(block.times, block.dt, wind_velocity, self.compensation, record=recorded)
        _check_control(sim.control, control, lanes + (self.m,), int(np.count_nonzero(recorded)))
        u_est = control.u_cmd if sim.estimator_input == "commanded" else control.u_applied
        Ad, Bd = self._zoh(block.dt)
        instants = _instants_inside(block, period if watching_only else None)
        sample_slot = _sample_slots(recorded, instants)
        samples_z, samples_res = rec.state_buffers(int(np.count_nonzero(sample_slot >= 0)))
        advance_plant_estimator(z, Ad, Bd, self.Cz, self._lanes(control.u_applied), self._lanes(u_est), f,
                                self._lanes(d), *self.csr, self.n_agents, sample_slot, samples_z, samples_res)
        t_end = float(block.times[-1] + block.dt)
        if not np.all(np.isfinite(z)):
            raise self._non_finite_state(block, sample_slot, samples_z, t_end, f, d, control)
        self.watch_round_off(block, sample_slot, samples_z, t_end)
        rec.store(block, recorded, sample_slot[recorded], samples_z, samples_res, control, f, d, wind)
        if period is not None:
            self._supervise(block, instants, samples_z[sample_slot[instants]], t_end, period, view)

    def watch_round_off(self, block: Block, sample_slot: np.ndarray, samples_z: np.ndarray, t_end: float) -> None:
        """Warn once per batch (:class:`~wingwatch.roundoff.RoundOffWarning`) when a plant state exceeds
        :func:`~wingwatch.roundoff.state_limit` of the fault scale at a block's end: its round-off swamps the
        estimates from then on.

        Only the block's final state is compared with the limit (one max over the states per block, off the
        per-step path): what it watches for is a plant that grows without end, not a transient above the limit
        that decays within a block. Names the state, UAV and run largest at the block's first sample beyond the
        limit (its time; the block's end when only the final state is).
        """
        limit = state_limit(self.sim.fault_scale)
        if self.round_off_warned or np.abs(self.z[:self.n]).max() <= limit:
            return
        self.round_off_warned = True
        rows = samples_z[:np.count_nonzero(sample_slot >= 0), :, :self.n]
        beyond = np.flatnonzero(np.abs(rows).max(axis=(1, 2)) > limit)
        time, x = ((float(block.times[int(np.flatnonzero(sample_slot == beyond[0])[0])]), rows[beyond[0]])
                   if beyond.size else (t_end, self.z[:self.n].T))
        lane, state = np.unravel_index(int(np.argmax(np.abs(x))), x.shape)
        run, agent = divmod(int(lane), self.n_agents)
        where = f"UAV {self.sim.topology.labels[agent]} in run {self.run_indices[run]}"
        variable = f"x ({self.sim.estimator.model.state_names[state]})"
        warnings.warn(swamped_message(time, variable, float(x[lane, state]), where, self.sim.fault_scale),
                      RoundOffWarning, stacklevel=caller_stacklevel())

    def _non_finite_state(self, block: Block, sample_slot: np.ndarray, samples_z: np.ndarray, t_end: float,
                          f: np.ndarray, d: np.ndarray, control: ControlBlock) -> SimulationError:
        """The error for a block whose state turned non-finite: a NaN input it was fed, else a divergence.

        The block's inputs are looked at only now, once the state is known
        to be non-finite. A NaN input is named with its source, UAV, run and
        time; the lane largest before the overflow would be meaningless for
        it. An input that overflowed to infinity is a growing signal: the
        divergence is reported, led by that input's UAV.
        """
        sim = self.sim
        labels = sim.topology.labels
        first = _first_non_finite_input(block, self._fed_inputs(f, d, control))
        if first is not None and np.isnan(first.value):
            return SimulationError(
                f"the {first.input} {first.label} of UAV {labels[first.agent]} in run "
                f"{self.run_indices[first.run]} is NaN from t = {seconds(first.time)}, as "
                f"{self._input_source(first)} gives it: the state turned non-finite through this input, "
                "not by a divergence; check that source")
        t_bad, lane = _first_non_finite(block, sample_slot, samples_z, self.z, t_end)
        run, agent = divmod(lane, self.n_agents)
        growing = "a growing signal"
        if first is not None:  # an input overflowed to infinity: its UAV led the growth
            run, agent = first.run, first.agent
            growing = (f"its {first.input} {first.label} from {self._input_source(first)} reached "
                       f"{first.value} at t = {seconds(first.time)}")
        return SimulationError(
            f"the simulation diverged (non-finite state) by t = {t_bad:.4g} s in run {self.run_indices[run]}, "
            f"agent {labels[agent]}, the first to overflow; check the gains, the step dt and the faults and "
            f"inputs ({growing})")

    def _fed_inputs(self, f: np.ndarray, d: np.ndarray, control: ControlBlock
                    ) -> list[tuple[str, tuple[str, ...], np.ndarray]]:
        """(input, channel names, values (K, R, N, c)) of each input the kernel was fed, a command before its
        applied input (a NaN command reaches the applied one)."""
        model = self.sim.estimator.model
        inputs = [("fault", model.fault_names,
                   np.broadcast_to(f[:, None], f.shape[:1] + (self.n_runs,) + f.shape[1:])),
                  ("disturbance", model.disturbance_names, d)]
        if self.sim.estimator_input == "commanded":
            inputs.append(("commanded input", model.input_names, control.u_cmd))
        return inputs + [("applied input", model.input_names, control.u_applied)]

    def _input_source(self, first: "_InputValue") -> str:
        """The plug-in that gave the input value ``first``: the fault signal, disturbance model or control source."""
        sim = self.sim
        if first.input == "fault":
            items = sim.faults.faults.get(first.agent, [])
            signals = [f"{type(sim.faults).__name__} faults[{first.agent}][{k}] ({type(signal).__name__})"
                       for k, (channel, signal) in enumerate(items) if channel == first.channel
                       and not np.all(np.isfinite(signal.value(np.array([first.time]))))]
            return signals[0] if signals else type(sim.faults).__name__
        if first.input == "disturbance":
            wind = getattr(sim.disturbances, "wind", None)
            by_wind = wind is not None and getattr(wind, "channel", None) == first.channel
            return f"{type(sim.disturbances).__name__}.values" + (f" (its wind, {type(wind).__name__})" if by_wind
                                                                   else "")
        return f"{type(sim.control).__name__}.advance"

    def _supervise(self, block: Block, instants: np.ndarray, samples_z: np.ndarray, t_end: float, period: float,
                   view: SupervisorView) -> None:
        """Call the supervisors for the instants ``instants`` inside the block (sampled states ``samples_z``) and t_end.

        Instants inside a block exist only when every supervisor is passive
        (otherwise blocks end at each); the end of the block counts when it
        falls on a multiple of ``period``.
        """
        ends = (block.times[instants - 1] + block.dt).tolist()  # as a block ending before step j would end
        if _is_multiple(t_end, period):
            ends.append(t_end)
            samples_z = np.concatenate([samples_z, self.z.T[None]])
        if not ends:
            return
        times = _instant_times(np.array(ends), period)
        sampled = SampledView(self, samples_z)
        for supervisor in self.sim.supervisors:
            if supervisor.passive:
                supervisor.watch(times, sampled)
            else:  # blocks end at every instant when one acts: the block's end is its one instant
                supervisor.update(float(times[-1]), view)
        if self.graph_changed:  # departures at this instant (SupervisorView.depart), in any run
            self.graph_changed = False
            self.after_graph_change(t_end)

    def _record_fault_onsets(self) -> None:
        """A ``fault_onset`` event at every actuator failure's onset and at each fault channel's first onset (the
        channel named when the model has several), those before the end of the run: later ones never act, nor do
        the failures of :meth:`Simulation.idle_actuator_failures`."""
        onsets = self.sim.faults.channel_onsets()  # (N, q)
        several = onsets.shape[1] > 1
        found = [(failure.onset, agent, f"actuator {failure.kind}")
                 for agent, failure in self.sim._acting_actuator_failures()]
        found += [(onsets[agent, channel], int(agent),
                   "additive fault (through F)" + (f" on fault channel {channel}" if several else ""))
                  for agent, channel in np.argwhere(np.isfinite(onsets))]
        for onset, agent, detail in found:
            if onset < self.sim.duration:
                for run in range(self.n_runs):
                    self.emit(onset, run, agent, "fault_onset", detail)


def _article(noun: str) -> str:
    """"an" before a noun that starts with a vowel (an IntermediateEstimator), else "a" (a Topology)."""
    return "an" if noun[:1].lower() in "aeiou" else "a"


def _wrong_type_hint(name: str, given) -> str:
    """What to pass instead of a piece of the wrong kind, where it is a known mistake, or "".

    A design result in place of its estimator: ``result.estimator``, with its certificate for the gain guard.
    """
    if name == "estimator" and isinstance(getattr(given, "estimator", None), IntermediateEstimator):
        return ("; pass result.estimator, and gain_guard=GainGuard(result.estimator, topology, "
                "certificate=result) to check reconfigurations against the design's certificate")
    return ""


def _check_shape(source, method: str, name: str, values, expected: tuple[int, ...], layout: str) -> None:
    """Refuse (SimulationError) ``values`` returned by ``source.method`` unless of shape ``expected``, naming both.

    ``layout`` spells the expected shape (``"(K, R, N, m)"``). A shape read
    per block, nothing per value: a plug-in's wrong shape would otherwise fail
    inside numpy or the compiled kernel (a numba TypingError).
    """
    if np.shape(values) != expected:
        steps, runs, agents = expected[:3]
        raise SimulationError(f"{type(source).__name__}.{method} returned {name} of shape {np.shape(values)}; "
                              f"expected {layout} = {expected} (K = {steps} steps of the block, R = {runs} "
                              f"run(s), N = {agents} UAVs)")


def _check_control(source: ControlSource, control, expected: tuple[int, int, int, int], n_recorded: int) -> None:
    """Refuse (SimulationError) a ControlBlock from ``source`` whose inputs are not arrays of shape ``expected``
    (K, R, N, m), or that lacks an extra variable the source declares, or gives one of another shape than
    (K, R, N) or (``n_recorded``, R, N) (the block's recorded steps only)."""
    name = type(source).__name__
    if not isinstance(control, ControlBlock):
        raise SimulationError(f"{name}.advance returned a {type(control).__name__}; expected a ControlBlock")
    for field_name in ("u_cmd", "u_applied"):
        values = getattr(control, field_name)
        if not isinstance(values, np.ndarray):
            raise SimulationError(f"{name}.advance returned ControlBlock.{field_name} as a {type(values).__name__}; "
                                  "expected a numpy array")
        _check_shape(source, "advance", f"ControlBlock.{field_name}", values, expected, "(K, R, N, m)")
    lanes = expected[1:3]
    for extra in source.extra_variables:
        values = control.extra.get(extra)
        if values is None:
            raise SimulationError(f"{name}.advance returned no ControlBlock.extra[{extra!r}], which "
                                  f"{name}.extra_variables declares")
        if np.shape(values) not in ((expected[0],) + lanes, (n_recorded,) + lanes):
            raise SimulationError(f"{name}.advance returned ControlBlock.extra[{extra!r}] of shape "
                                  f"{np.shape(values)}; expected (K, R, N) = {(expected[0],) + lanes} or, for the "
                                  f"recorded steps only, {(n_recorded,) + lanes}")


def _estimated_fault(z: np.ndarray, S: np.ndarray, n: int) -> np.ndarray:
    """f_hat = eta_hat + S x_hat (eq. 9) from stacked states z = (x, x_hat, eta_hat) along the last axis."""
    return z[..., 2 * n:] + np.einsum("qn,...n->...q", S, z[..., n:2 * n])


def _wind_velocity(speed: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(K, R, N, 2) wind velocity (m/s) from the speed (K, R, N) along a unit direction.

    A wind shared by a run's UAVs (speed broadcast over them) stays a
    broadcast: the product is formed once per run, not per UAV.
    """
    compact = speed[:, :, :1] if speed.shape[2] > 1 and speed.strides[2] == 0 else speed
    velocity = np.empty(compact.shape + (2,))
    for axis in range(2):  # two long loops: a broadcast over the last axis of length 2 is a loop per element
        np.multiply(compact, direction[axis], out=velocity[..., axis])
    return np.broadcast_to(velocity, speed.shape + (2,))


def _as_slice(mask: np.ndarray) -> slice | np.ndarray:
    """The steps marked in ``mask`` (K,) as a slice when evenly spaced (every record_every-th), else the mask."""
    return _evenly_spaced(np.flatnonzero(mask), mask)


def _evenly_spaced(indices: np.ndarray, otherwise: np.ndarray) -> slice | np.ndarray:
    """Increasing ``indices`` as a slice when evenly spaced (indexing with it is a view, not a copy), else
    ``otherwise`` (what indexes the same elements)."""
    gaps = np.diff(indices)
    if indices.size and np.all(gaps == (gaps[0] if gaps.size else 1)):
        return slice(int(indices[0]), int(indices[-1]) + 1, int(gaps[0]) if gaps.size else 1)
    return otherwise


def _sample_rows(samples: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``samples[rows]``, as a view when the rows are the first ``rows.size`` ones (no supervisor instant between)."""
    if rows.size and rows[-1] == rows.size - 1:  # increasing from 0: exactly 0, 1, ..., size - 1
        return samples[:rows.size]
    return samples[rows]


def _instants_inside(block: Block, period: float | None) -> np.ndarray:
    """Steps j >= 1 of ``block`` that start at a multiple of ``period`` (none for None): instants inside it."""
    if period is None:
        return np.zeros(0, dtype=np.int64)
    ends = block.times[:-1] + block.dt  # the time a block ending before step j would end at
    return 1 + np.flatnonzero(_is_multiple(ends, period))


def _first_non_finite(block: Block, sample_slot: np.ndarray, samples_z: np.ndarray, z: np.ndarray,
                      t_end: float) -> tuple[float, int]:
    """(time in s, lane) of a block's first non-finite state, and the lane that led the growth.

    The time is that of the block's first sampled step holding a non-finite
    value (the block's end when none does). Through zeta2, non-finite values
    reach every neighbour within a few steps, so the lane named is the one
    largest in the last finite sample (the first non-finite one when the
    block has no finite sample): the one that overflowed first.
    """
    rows = samples_z[:np.count_nonzero(sample_slot >= 0)]
    bad_rows = np.flatnonzero(~np.all(np.isfinite(rows), axis=(1, 2)))
    row = int(bad_rows[0]) if bad_rows.size else rows.shape[0]  # the first non-finite sample, or none
    time = float(block.times[int(np.flatnonzero(sample_slot == row)[0])]) if bad_rows.size else t_end
    if row == 0:  # no finite sample before it in the block
        return time, int(np.argmax(~np.all(np.isfinite(rows[0] if bad_rows.size else z.T), axis=1)))
    return time, int(np.argmax(np.abs(rows[row - 1]).max(axis=1)))


@dataclass(frozen=True)
class _InputValue:
    """One value of a block's input: which input and channel, of which lane (run position, UAV), when, and the value."""

    input: str
    names: tuple[str, ...]  # of the input's channels (LinearModel.fault_names, ...)
    channel: int
    run: int
    agent: int
    time: float
    value: float

    @property
    def label(self) -> str:
        """The channel as the results name it (``u1``, ``f2``, ... by default)."""
        return self.names[self.channel]


def _first_non_finite_input(block: Block, inputs: list[tuple[str, tuple[str, ...], np.ndarray]]) -> _InputValue | None:
    """The earliest non-finite value among a block's ``inputs`` ((input, channel names, values (K, R, N, c))).

    Earliest in time; at one step, in the order of ``inputs``, then of the
    runs, UAVs and channels. None when every input is finite.
    """
    found = []
    for position, (name, channel_names, values) in enumerate(inputs):
        index = first_non_finite(values)
        if index is not None:
            step, run, agent, channel = index
            found.append((step, position, _InputValue(name, channel_names, channel, run, agent,
                                                      float(block.times[step]),
                                                      float(values[step, run, agent, channel]))))
    return min(found, key=lambda item: item[:2])[2] if found else None


def _sample_slots(recorded: np.ndarray, instants: np.ndarray) -> np.ndarray:
    """Per step, its row in the block's state samples (recorded steps and ``instants``), or -1."""
    sampled = recorded.copy()
    sampled[instants] = True
    slots = np.full(sampled.shape, -1, dtype=np.int64)
    slots[sampled] = np.arange(np.count_nonzero(sampled))
    return slots


def _block_end(block: Block, dt: float) -> float:
    """The time (s) at which ``block`` ends: on the grid of steps ``dt``, the decimal multiple of ``dt`` it is, as
    the record times are (:func:`~wingwatch.timing.decimal_multiples`), not the float sum of its last step's start
    and length (40399.840000000004 for 40399.84: the ``simulated_until`` of partial results)."""
    end = float(block.times[-1] + block.dt)
    return float(decimal_multiples(round(end / dt), dt)) if _is_multiple(end, dt) else end


def _is_multiple(t, period: float):
    """Whether ``t`` (s; a float or an array) is a multiple of ``period``, to within rounding."""
    ratio = np.asarray(t) / period
    return np.abs(ratio - np.round(ratio)) < 1e-7


def _instant_times(ends: np.ndarray, period: float) -> np.ndarray:
    """The supervisor instants k period (s) at the block ends ``ends`` (s, each a multiple of ``period`` to within
    rounding), as the decimal multiples the record times are (:func:`~wingwatch.timing.decimal_multiples`).

    The ends are sums of steps: the end of the 7th 0.1 s instant is 0.7000000000000001, the instant 0.7.
    """
    return decimal_multiples(np.round(ends / period), period)


def _restrict(topology: Topology, active: list[int]) -> Topology:
    """The sub-graph over the ``active`` agents, re-indexed."""
    index = np.array(active)
    gamma = topology.adjacency_sparse[index][:, index]
    symmetric = abs(gamma - gamma.T).sum() == 0
    return Topology(gamma, directed=topology.directed or not symmetric, pinning=topology.pinning[index],
                    labels=[topology.labels[k] for k in active])


def _with_events(ds: xr.Dataset, batch: _BatchRun, extra: list[dict]) -> xr.Dataset:
    """Add the event table, departure times and supervisor outputs to the results."""
    events = sorted(batch.events, key=lambda e: (e.time, e.run))  # stable: same-time events keep their order
    labels = batch.sim.topology.labels
    table = {
        "event_time": (np.array([e.time for e in events], dtype=float),
                       {"long_name": "time of the event since the start of the run", "units": "s"}),
        "event_run": (np.array([e.run for e in events], dtype=np.int64),
                      {"long_name": "run of the event", "units": "1"}),
        "event_agent": (np.array([FORMATION_AGENT if e.agent is None else labels[e.agent] for e in events],
                                 dtype=str), {"long_name": f"the UAV's label, or {FORMATION_AGENT!r} for the whole "
                                                           "formation"}),
        "event_kind": (np.array([e.kind for e in events], dtype=str),
                       {"long_name": "kind of the event (docs/failures.md)"}),
        "event_detail": (np.array([e.detail for e in events], dtype=str), {"long_name": "what happened, in words"}),
    }
    variables = {name: xr.Variable(("event",), values, attrs) for name, (values, attrs) in table.items()}
    departure = batch.departure_time if batch.n_runs > 1 else batch.departure_time[0]
    dims = ("run", "agent") if batch.n_runs > 1 else ("agent",)
    variables["departure_time"] = xr.Variable(dims, departure, {
        "units": "s", "long_name": "time the UAV left the formation (inf: never)"})
    sizes = dict(ds.sizes) | {"event": len(events)}
    for supervisor, outputs in zip(batch.sim.supervisors, extra):
        variables.update(_checked_outputs(supervisor, outputs, set(ds.variables) | set(variables), sizes,
                                          batch.n_runs))
    return ds.assign(variables)


def _outputs_of(supervisor: Supervisor):
    """``supervisor.outputs()``; an error it raises (a bug of a supervisor of one's own) as a SimulationError naming
    it, which keeps the run's results (``partial``)."""
    try:
        return supervisor.outputs()
    except SimulationError:
        raise
    except Exception as exc:
        raise SimulationError(f"{type(supervisor).__name__}.outputs raised {type(exc).__name__}: {exc}") from exc


def _checked_outputs(supervisor, outputs, taken: set, sizes: dict[str, int], n_runs: int) -> dict[str, xr.Variable]:
    """A supervisor's ``outputs()`` as variables that fit the results (:meth:`Supervisor.outputs`' rules), else a
    SimulationError naming the supervisor and the rule broken.

    A name already in ``taken`` would replace the recorded trajectories or
    the event table. ``sizes``: the dimensions' sizes so far (the results',
    then earlier outputs'), which each variable's shared dimensions must
    have; its new ones are added. ``n_runs``: the batch's runs.
    """
    name = type(supervisor).__name__
    if not isinstance(outputs, dict):
        raise SimulationError(f"{name}.outputs must return a dict of name -> xarray.Variable, got "
                              f"{type(outputs).__name__}")
    clash = sorted(set(outputs) & taken)
    if clash:
        raise SimulationError(f"{name}.outputs names {', '.join(map(str, clash))}, already in the results: give "
                              "its outputs names of their own")
    checked = {}
    for key, value in outputs.items():
        checked[key] = _fitted_output(f"{name}.outputs()[{key!r}]", value, sizes, n_runs)
        sizes.update(checked[key].sizes)
    return checked


def _fitted_output(where: str, value, sizes: dict[str, int], n_runs: int) -> xr.Variable:
    """One supervisor output ``value`` as an xarray.Variable along the results' dimensions ``sizes``: a ``run``
    dimension of length 1 dropped in a single-run simulation, as the simulator drops its own; else a
    SimulationError naming ``where`` and the rule."""
    try:
        variable = xr.as_variable(value)
    except (TypeError, ValueError) as exc:
        raise SimulationError(f"{where} must be an xarray.Variable: {exc}") from None
    if n_runs == 1 and "run" in variable.dims:
        if variable.sizes["run"] != 1:
            raise SimulationError(f"{where} has {variable.sizes['run']} along 'run', in a single-run simulation: "
                                  "its run dimension must have length 1 (it is dropped, as the results drop theirs)")
        variable = variable.isel(run=0)
    for dim, size in variable.sizes.items():
        expected = sizes.get(dim)
        if expected is not None and size != expected:
            raise SimulationError(f"{where} has {size} along {dim!r}, where the results have {expected}: a "
                                  f"dimension of the results keeps its size (name a dimension of its own otherwise)")
    return variable


class _Recorder:
    """The recorded variables' arrays at the record instants, and the results Dataset that wraps them.

    One C-contiguous float64 array (records, runs, agents[, channels]) per
    variable of :meth:`Simulation.recorded_channels`, of the recorded UAVs
    (:attr:`Simulation.recorded_agent_indices`), filled block by block
    with what the results hold (x, x_hat, f_hat and y are derived from the
    block's state samples as they are stored), so that :meth:`dataset` wraps
    them without a copy and a run holds no array beyond those it returns.
    """

    def __init__(self, batch: _BatchRun, channels: dict[str, int | None]) -> None:
        self.b = batch
        indices = batch.sim.recorded_agent_indices
        self.agents = _evenly_spaced(indices, indices)  # the recorded UAVs: a view of a block's arrays if it can
        shape = (batch.n_records, batch.n_runs, indices.size)
        self.arrays = {name: zeroed_records(name, shape + (() if count is None else (count,)))
                       for name, count in channels.items()}
        self.fault_input_gain = batch.sim.estimator.model.fault_input_gain().T  # (m, q), for f_equivalent
        self.filled = 0  # records written: those of the blocks stored so far

    def state_buffers(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """Buffers for ``n_samples`` state samples of a block: stacked states z and residuals, per lane."""
        n = max(n_samples, 1)
        return np.empty((n, self.b.lanes, self.b.nz)), np.empty((n, self.b.lanes, self.b.p))

    def store(self, block: Block, recorded: np.ndarray, rows: np.ndarray, samples_z: np.ndarray,
              samples_res: np.ndarray, control, f, d, wind) -> None:
        """Copy a block's recorded outputs into the output arrays.

        ``recorded`` (K,) marks the block's recorded steps; ``rows`` are their
        rows in the block's state samples ``samples_z`` and ``samples_res``.
        A block's record slots are consecutive, so the outputs are written to
        a slice of the output arrays, and its recorded steps are every
        ``record_every``-th, read as a strided slice of the block's inputs
        (indexing by an array of slots or a boolean mask copies element by
        element, several times slower for the few lanes of one run).
        """
        count = rows.size
        if count == 0:
            return
        first = int(block.record_slot[recorded][0])
        out = slice(first, first + count)
        self.filled = first + count
        steps = _as_slice(recorded)
        b = self.b
        agents = self.agents
        z = _sample_rows(samples_z, rows).reshape(count, b.n_runs, b.n_agents, b.nz)[:, :, agents]
        values = _block_records(b, z, steps, agents, control, f, d, wind, self.fault_input_gain)
        values["residual"] = lambda: _sample_rows(samples_res, rows).reshape(count, b.n_runs, b.n_agents,
                                                                             b.p)[:, :, agents]
        for name, extra in control.extra.items():  # a source may return extras for the recorded steps only
            values[name] = lambda extra=extra: _recorded_rows(extra, steps, block.times.size, count)[:, :, agents]
        for name, array in self.arrays.items():
            if name in values:  # wind_speed: None from a disturbance model without wind
                array[out] = values[name]()

    def dataset(self) -> xr.Dataset:
        """The results Dataset (before the event table and the supervisors' outputs), wrapping the records."""
        b, sim = self.b, self.b.sim
        model = sim.estimator.model
        base = ("time", "run", _RECORDED_AGENT if sim.records_some_agents else "agent")
        units = {vector: getattr(model, f"{vector}_units") for vector in CHANNEL_VECTORS}  # by channel dim
        variables = {}
        for name, values in self.arrays.items():
            channel = RESULT_CHANNELS.get(name)
            if name in sim.control.extra_variables:
                attrs = {"long_name": sim.control.extra_long_names.get(name, name),
                         "units": sim.control.extra_variables[name]}
            elif channel is None:
                attrs = {"long_name": _LONG_NAMES[name], "units": "m/s"}
            else:
                attrs = unit_attrs(_LONG_NAMES[name], channel, units[channel])
            variables[name] = xr.Variable(base + ((channel,) if channel else ()), values, attrs)
        variables.update(setup_variables(model, sim.estimator.gains, sim.topology))
        variables["fault_onset"] = xr.Variable(("agent", "fault"), sim.fault_onsets(), {
            "units": "s", "long_name": "earliest fault onset of each agent and fault channel (inf: none)"})
        coords = {
            "time": ("time", sim.record_times(), {"units": "s"}),
            "run": ("run", b.run_indices),
            **channel_coordinates(model, sim.topology.labels),
        }
        if sim.records_some_agents:
            coords[_RECORDED_AGENT] = (_RECORDED_AGENT, [sim.topology.labels[k] for k in sim.recorded_agent_indices])
        attrs = {**file_attrs("wingwatch.simulate.Simulation.run"), "seed": int(sim.seed), "dt": sim.dt,
                 "record_dt": sim.record_dt, "duration": sim.duration,
                 "estimator_input": sim.estimator_input,
                 "time_convention": "a record at time t holds the state at t and the inputs held over [t, t + dt)"}
        attrs.update(sim.attrs)
        ds = xr.Dataset(variables, coords=coords, attrs=attrs)
        return ds.isel(run=0) if b.n_runs == 1 else ds.transpose("run", ...)


#: The long name of each trajectory variable, in the order of the results.
_LONG_NAMES = {
    "x": "plant state x (eq. 3)",
    "x_hat": "estimated state (eq. 9)",
    "f": "injected fault f (Table 1)",
    "f_hat": "estimated fault, eta_hat + S x_hat (eq. 9)",
    "d": "total disturbance d = d_D + d_w (eq. 27)",
    "u": "control input applied to the plant (after actuator failures)",
    "u_cmd": "commanded control input (told to the estimator)",
    "y": "measured output y = C x",
    "residual": "output estimation error zeta1 = y - C x_hat (eq. 10)",
    "f_equivalent": "equivalent fault f + F^+ B (u - u_cmd): the additive fault the estimator sees, actuator "
                    "failures included (recorded where B lies in the range of F, so that it is exact)",
    "wind_speed": "wind speed d_w (eq. 26)",
}


def _block_records(batch: _BatchRun, z: np.ndarray, steps, agents, control, f: np.ndarray, d: np.ndarray, wind,
                   fault_input_gain: np.ndarray) -> dict[str, Callable[[], np.ndarray]]:
    """How to get each trajectory variable's values at a block's recorded steps ``steps`` (a slice or a mask), of
    the recorded UAVs ``agents`` (a slice or indices, :func:`_agent_selection`).

    ``z`` (count, R, N', nz): the stacked states (x, x_hat, eta_hat) of the
    recorded UAVs sampled at those steps; ``control``, ``f``, ``d``,
    ``wind``: the block's inputs, of every UAV. Each is computed only when
    called, for the variables recorded.
    """
    n = batch.n
    model = batch.sim.estimator.model

    def recorded(values: np.ndarray) -> np.ndarray:  # (K, R, N, ...) inputs at the recorded steps and UAVs
        return values[steps][:, :, agents]

    values = {
        "x": lambda: z[..., :n],
        "x_hat": lambda: z[..., n:2 * n],
        "f_hat": lambda: _estimated_fault(z, batch.sim.estimator.S, n),
        "y": lambda: np.einsum("pn,...n->...p", model.C, z[..., :n]),
        "u": lambda: recorded(control.u_applied),
        "u_cmd": lambda: recorded(control.u_cmd),
        "d": lambda: recorded(d),
        "f": lambda: f[steps][:, agents][:, None],
        "f_equivalent": lambda: (f[steps][:, agents][:, None]
                                 + (recorded(control.u_applied) - recorded(control.u_cmd)) @ fault_input_gain),
    }
    if wind is not None:
        values["wind_speed"] = lambda: recorded(wind)
    return values


#: The results' provisional dimension of the recorded UAVs while the Dataset is assembled, renamed ``agent``
#: once the formation's per-UAV variables have moved to ``formation_agent`` (:func:`_formation_layout`).
_RECORDED_AGENT = "_recorded_agent"


def _formation_layout(ds: xr.Dataset) -> xr.Dataset:
    """Results of a run recording some UAVs as they are returned: the formation's per-UAV variables (assembled
    along ``agent``) along ``formation_agent``, the trajectories (along ``_RECORDED_AGENT``) along ``agent``."""
    if _RECORDED_AGENT not in ds.dims:
        return ds
    return ds.rename({"agent": FORMATION_AGENT_DIM}).rename({_RECORDED_AGENT: "agent"})


def _recorded_rows(values: np.ndarray, steps, n_steps: int, count: int) -> np.ndarray:
    """A control-source extra's values at the recorded steps: ``values`` of the block's ``n_steps`` steps, or of
    its ``count`` recorded steps only (ControlSource.advance)."""
    return values[steps] if values.shape[0] == n_steps else values[:count]



def _run_indices(runs) -> np.ndarray:
    """The run indices that ``Simulation.run(runs)`` simulates: 0..runs-1 for a count, else the distinct indices given.

    Raises ConfigurationError for a count that is not a positive integer, and for
    indices that are not distinct integers in 0 .. 2**63 - 1.
    """
    if np.isscalar(runs):
        if isinstance(runs, (bool, np.bool_)) or not isinstance(runs, (int, np.integer)) or runs < 1:
            raise ConfigurationError(f"runs must be a positive integer number of runs (or a list of run indices), "
                                     f"got {runs!r}")
        return np.arange(runs)
    given = np.asarray(runs)
    if given.ndim != 1 or given.size < 1 or given.dtype.kind not in "iu" or np.any(given < 0):
        raise ConfigurationError(f"run indices must be a non-empty list of integers >= 0, got {runs!r}")
    if np.unique(given).size != given.size:
        raise ConfigurationError(f"run indices repeat: {sorted(given.tolist())}")
    return given.astype(np.int64)
