"""What acts on a running simulation between blocks: supervisors, events, gain checks.

A :class:`Supervisor` (the health monitor, collision handling, ...) is
called every ``supervisor_period`` seconds with a :class:`SupervisorView` of
the batch: it can read the estimates, emit :class:`Event` records, set a
control compensation, and make a UAV leave the formation. It never touches
the simulator's arrays directly, so a new supervisor plugs in without
changing the simulator.

After every change of the graph the :class:`GainGuard` re-verifies the
estimator gains on the new graph(s) and applies its policy: ``"stop"`` the
run with a message, ``"redesign"`` the gains, or ``"continue"`` with a
warning event.
"""

from __future__ import annotations

import math
import warnings
from abc import ABC, abstractmethod
from collections import OrderedDict
from typing import TYPE_CHECKING, Callable, Iterable, Literal

import numpy as np
import xarray as xr

from wingwatch.errors import ScenarioError, SimulationError, WingwatchWarning, seconds
from wingwatch.events import EVENT_KINDS, FORMATION_AGENT, FORMATION_EVENT_KINDS, Event
from wingwatch.estimator import ErrorSystem, EstimatorGains, IntermediateEstimator
from wingwatch.memory import MemoryEstimate
from wingwatch.values import is_index, is_number
from wingwatch.topology import DENSE_SPECTRUM_LIMIT, PINNED_NOT_SIMULATED, Topology

if TYPE_CHECKING:
    from wingwatch.simulate import Simulation, _BatchRun

__all__ = ["Event", "Supervisor", "SupervisorView", "SampledView", "GainGuard", "EVENT_KINDS",
           "FORMATION_EVENT_KINDS", "FORMATION_AGENT", "graph_error_system", "ErrorSystemCache",
           "supervisors_for_start", "StartedSupervisors", "AdaptedSupervisorWarning"]

#: What gives the error system of an estimator on a graph and which of its modes it holds, in words:
#: :func:`graph_error_system`, or a simulation's :class:`ErrorSystemCache` of its results.
ErrorSystemSource = Callable[[IntermediateEstimator, Topology], tuple[ErrorSystem, str]]

class Supervisor(ABC):
    """Template for a component that acts between blocks at a fixed period.

    Examples
    --------
    A passive supervisor that keeps the largest |f_hat| it sees at its instants:

    >>> import dataclasses
    >>> import numpy as np
    >>> from wingwatch.scenario import load_scenario
    >>> from wingwatch.supervision import Supervisor  # the class a Simulation accepts, also under python -m doctest
    >>> class PeakWatch(Supervisor):
    ...     passive = True
    ...     def reset(self, view):
    ...         self.peak, self.instants = 0.0, 0
    ...     def update(self, t, view):
    ...         self.peak = max(self.peak, float(np.abs(view.fault_estimate()).max()))
    ...         self.instants += 1
    >>> sim = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 12.0}).build()
    >>> watch = PeakWatch()
    >>> ds = dataclasses.replace(sim, supervisors=[watch], supervisor_period=0.5).run()
    >>> watch.instants, watch.peak > 1.5  # every 0.5 s; follower 1's step of 2.0 from 10 s
    (24, True)
    """

    #: True for a supervisor that only watches: it reads the estimates, records events and outputs, and
    #: never sets a compensation nor makes a UAV leave. The simulator calls a passive supervisor through
    #: :meth:`watch` with a read-only :class:`SampledView`; without active supervisors it then runs long
    #: blocks and passes all the instants of the period inside each block at once (the same instants and
    #: states as with blocks cut at every instant, without the per-block work of every other component).
    passive: bool = False

    #: The ``supervisor_period`` (s) this supervisor was written for, or None (default): it works at the period of
    #: the simulation it is given, which it reads as ``view.period`` (in :meth:`reset`) wherever its timing
    #: depends on it. A Simulation refuses a supervisor whose period differs from its own (:meth:`check_period`),
    #: so that a supervisor never counts time in periods it is not called at.
    period: float | None = None

    def check_period(self, period: float) -> None:
        """Refuse (ScenarioError) the simulation's ``supervisor_period`` ``period`` (s) if this supervisor cannot act
        at it; called when the Simulation is built.

        The default refuses a period other than :attr:`period` (when that is set), naming both. Override it (and
        call this one) to refuse periods that the supervisor's own settings need a multiple of.
        """
        if self.period is not None and not math.isclose(self.period, period, rel_tol=1e-9):
            raise ScenarioError(f"{type(self).__name__}.period = {seconds(self.period)}, but the simulation calls its "
                                f"supervisors every supervisor_period = {seconds(period)}: give both the same period, "
                                f"or {type(self).__name__}(period=None) to follow the simulation's")

    def for_start(self, estimator: IntermediateEstimator, topology: Topology,
                  error_systems: ErrorSystemSource | None = None, disturbances=None) -> "Supervisor":
        """This supervisor, or a copy of it adapted to a simulation of ``estimator`` starting on ``topology`` with
        the DisturbanceModel ``disturbances``; called when the Simulation is built.

        A supervisor that computed something from the gains, the graph or the
        disturbances it was made for (the health monitor's J_th) and is given
        to a simulation of others (``dataclasses.replace(sim, estimator=...)``,
        ``disturbances=...``) returns a copy made for the new ones, and stays
        as it is for the simulation it came from (:meth:`GainGuard.for_start`
        does the same for the gain guard). ``error_systems`` gives error
        systems (the simulation's :class:`ErrorSystemCache`; None:
        :func:`graph_error_system`). The default returns this supervisor.
        """
        return self

    def advise(self, simulation: "Simulation") -> None:
        """Warn of what this supervisor cannot do in ``simulation`` (the health monitor: faults that stay below
        its J_th); called once per Simulation built, with this simulation's copy (:meth:`for_start`): a copy of
        the Simulation (``dataclasses.replace``) is built anew and advised again. The default warns of nothing."""

    def following(self, copies: dict[int, "Supervisor"]) -> "Supervisor":
        """This supervisor, or a copy of it that refers to the copies :meth:`for_start` made of the supervisors it
        refers to (``copies``: id of the original -> its copy). The default returns this supervisor."""
        return self

    def reset(self, view: "SupervisorView") -> None:
        """Prepare for a new batch (sizes are in ``view``, and the period it is called at, ``view.period``)."""

    @abstractmethod
    def update(self, t: float, view: "SupervisorView") -> None:
        """Act at time ``t`` (s), the end of a block."""

    def watch(self, times: np.ndarray, view: "SampledView") -> None:
        """A passive supervisor's instants ``times`` (s, in order) of one block, with the state sampled at each.

        The default calls :meth:`update` for each instant; override it to
        process the instants together.
        """
        for k, t in enumerate(times.tolist()):
            self.update(t, view.at(k))

    def after_graph_change(self, t: float, view: "SupervisorView", topologies: list[Topology]) -> None:
        """The graph in force or the estimator changed at ``t`` (s): a departure, a radio failure starting or
        ending, a redesign of the gains (``view.estimator`` is the new one). ``topologies``: per run, the graph
        the gains were re-verified on (the UAVs still in formation, the links in force). Does nothing by default.
        """

    def outputs(self) -> dict[str, xr.Variable]:
        """Variables this supervisor adds to the results Dataset, by names of their own (none of the results').

        Called once the run is over (and for the partial results of an
        interrupted run). Each value is an ``xarray.Variable`` (or what
        ``xarray.as_variable`` takes: a ``(dims, values)`` tuple, a
        DataArray). Its dimensions are the results' own, at their sizes
        (``agent``; ``run`` in a batch, of the batch's size), or new ones of
        its own (``health_time``, shared by the supervisor's variables). A
        single-run simulation's results have no ``run`` dimension: a ``run``
        dimension of length 1 is dropped there, as the simulator drops its
        own, so that one (instants, runs, UAVs) array serves both. An output
        that breaks these rules raises a SimulationError naming the
        supervisor and the rule; the run is not lost: the error's
        ``partial.dataset()`` holds its results without the supervisors'
        outputs (``complete = 0``).
        """
        return {}

    def memory_estimate(self, n_runs: int, n_agents: int, n_instants: int, model=None) -> MemoryEstimate:
        """Bytes this supervisor holds at the end of a batch of ``n_runs`` runs of ``n_agents`` UAVs that it
        supervised at ``n_instants`` instants: its outputs by name, and what it keeps besides them. ``model``:
        the simulation's :class:`~wingwatch.model.LinearModel` (channel counts).

        Counted in :meth:`wingwatch.simulate.Simulation.memory_estimate`
        before the run. Nothing by default: a supervisor whose outputs or
        logs grow with the run should say how much they take.
        """
        return MemoryEstimate()


class SupervisorView:
    """The part of a running batch that supervisors may read and act on."""

    def __init__(self, batch: "_BatchRun") -> None:
        self._batch = batch

    @property
    def n_runs(self) -> int:
        """Runs in the batch."""
        return self._batch.n_runs

    @property
    def run_indices(self) -> np.ndarray:
        """The run index of each position of the batch (``run`` arguments are positions; results use indices).

        A supervisor that acts differently per run should decide by index, so
        that a run does the same whatever batch it is simulated in.
        """
        return self._batch.run_indices.copy()

    @property
    def period(self) -> float:
        """Seconds between the supervisors' instants: the simulation's ``supervisor_period``."""
        return self._batch.sim.supervisor_period

    @property
    def n_agents(self) -> int:
        """UAVs per run."""
        return self._batch.n_agents

    @property
    def labels(self) -> tuple[str, ...]:
        """UAV names (``L``, ``F1``, ...)."""
        return self._batch.sim.topology.labels

    @property
    def estimator(self) -> IntermediateEstimator:
        """The estimator in force (it changes after a redesign)."""
        return self._batch.estimator

    def error_system(self, topology: Topology) -> tuple[ErrorSystem, str]:
        """The error system of the estimator in force on ``topology`` and which of its modes it holds, in words
        (:func:`graph_error_system`): built once per graph in the simulation, and shared with the gain guard."""
        return self._batch.sim.error_systems(self._batch.estimator, topology)

    @property
    def departed(self) -> np.ndarray:
        """(R, N) bool: which UAVs have left the formation."""
        return np.isfinite(self._batch.departure_time)

    def communication_failed(self) -> np.ndarray:
        """(R, N) bool: UAVs with a radio failure in force now.

        At an instant where a failure starts or ends, the block that ends there
        is seen: the failure takes effect with the next block (as the graph of
        :meth:`links` does).
        """
        return self._batch.communication_failed()

    def links(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The communication graph in force now, as the estimators use it: ``(indptr, indices, linked)``.

        CSR over the N UAVs, row i listing the UAVs i may hear (``indptr``
        (N + 1,), ``indices`` (L,)); ``linked`` (R, L) bool says which of those
        links carry information in each run, or (1, L) when the runs share
        the graph. Departures (with the links a rewiring added) and radio
        failures in force are applied.
        """
        indptr, indices, weights = self._batch.csr
        weights = np.asarray(weights)
        linked = (weights[None] if weights.ndim == 1 else weights) != 0
        return indptr.astype(np.int64), indices.astype(np.int64), linked

    @property
    def control(self):
        """The control source (for example the formation flight layer)."""
        return self._batch.sim.control

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Current (x_hat, f_hat, residual) of shapes (R, N, n), (R, N, q), (R, N, p)."""
        return self._batch.current_estimates()

    def fault_estimate(self) -> np.ndarray:
        """Current f_hat (R, N, q), without the rest of :meth:`state`."""
        return self._batch.fault_estimates(self._batch.current_lanes())

    def emit(self, t: float, run: int, agent: int | None, kind: str, detail: str = "") -> None:
        """Record an event of UAV ``agent`` (its index), or of the whole formation with ``agent=None``."""
        self._check_position("emit", run, agent, formation=True)
        if not is_number(t):
            raise SimulationError(f"SupervisorView.emit: t must be a finite time (s), got {t!r}")
        if not (isinstance(kind, str) and kind and isinstance(detail, str)):
            raise SimulationError(f"SupervisorView.emit: kind must be a non-empty string and detail a string, got "
                                  f"{kind!r} and {detail!r}")
        self._batch.emit(t, run, agent, kind, detail)

    def set_compensation(self, values: np.ndarray | None) -> None:
        """Control compensation (R, N, m) subtracted from the command from now on (or None)."""
        if values is not None:
            values = np.asarray(values, dtype=float)
            expected = (self.n_runs, self.n_agents, self._batch.m)
            if values.shape != expected:
                raise SimulationError(f"compensation must have shape (R, N, m) = {expected}, got {values.shape}")
            if not np.all(np.isfinite(values)):
                raise SimulationError(f"compensation must be finite; it holds {self._non_finite(values)}")
        self._batch.compensation = values

    def _non_finite(self, values: np.ndarray) -> str:
        """Where (R, N, m) ``values`` are not finite: how many, and the first one's run, UAV and input."""
        bad = np.argwhere(~np.isfinite(values))
        run, agent, channel = bad[0]
        return (f"{len(bad)} non-finite value(s) of {values.size}, the first {values[run, agent, channel]} for "
                f"run {self._batch.run_indices[run]}, UAV {self.labels[agent]}, input u{channel + 1}")

    def depart(self, t: float, run: int, agent: int, reason: str) -> None:
        """Make a UAV leave the formation now; its graph is reconfigured and the gains re-verified once every
        supervisor has acted at this instant (so that departures of several runs at one instant are checked
        together, as each run alone would check its own)."""
        self._check_position("depart", run, agent)
        if agent == 0:
            raise SimulationError("SupervisorView.depart: the leader (agent 0) cannot leave its own formation")
        if not is_number(t):
            raise SimulationError(f"SupervisorView.depart: t must be the instant (s) the supervisor was called "
                                  f"at, a finite number; got {t!r}")
        self._batch.depart(t, run, agent, reason)
        self._batch.graph_changed = True

    def _check_position(self, method: str, run: int, agent: int | None, formation: bool = False) -> None:
        """Refuse (SimulationError) a ``run`` position or UAV index ``agent`` out of the batch, naming ``method``.

        ``formation``: ``agent = None`` (the whole formation) is accepted.
        A negative index would wrap around to the last run or UAV.
        """
        if not is_index(run, self.n_runs):
            raise SimulationError(f"SupervisorView.{method}: run {run!r} is no position in the batch; use "
                                  f"0..{self.n_runs - 1} (positions, not run indices: see view.run_indices)")
        if formation and agent is None:
            return
        if not is_index(agent, self.n_agents):
            labels = self.labels
            whole = " or None for the whole formation" if formation else ""
            raise SimulationError(f"SupervisorView.{method}: agent {agent!r} is no UAV index of the formation; use "
                                  f"0..{self.n_agents - 1} ({labels[0]}..{labels[-1]}){whole}")


class SampledView(SupervisorView):
    """A read-only view of a batch at P instants inside the block just simulated (passive supervisors).

    ``z_samples`` (P, lanes, nz) are the stacked states sampled at those
    instants. The graph, departures and radio failures do not change inside
    a block (they change at events, which end blocks), so they are read from
    the batch.
    """

    def __init__(self, batch: "_BatchRun", z_samples: np.ndarray) -> None:
        super().__init__(batch)
        self._z_samples = z_samples

    def states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_hat, f_hat, residual) at every instant, shapes (P, R, N, n), (P, R, N, q), (P, R, N, p)."""
        return self._batch.estimates(self._z_samples)

    def fault_estimates(self) -> np.ndarray:
        """f_hat at every instant, (P, R, N, q)."""
        return self._batch.fault_estimates(self._z_samples)

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_hat, f_hat, residual) at the last instant, shapes (R, N, n), (R, N, q), (R, N, p)."""
        return self._batch.estimates(self._z_samples[-1])

    def fault_estimate(self) -> np.ndarray:
        """f_hat (R, N, q) at the last instant."""
        return self._batch.fault_estimates(self._z_samples[-1])

    def at(self, k: int) -> "SampledView":
        """The view at instant ``k`` alone."""
        return SampledView(self._batch, self._z_samples[k:k + 1])

    def set_compensation(self, values: np.ndarray | None) -> None:
        """Refused: a passive supervisor does not act on the simulation."""
        raise SimulationError("a passive supervisor (Supervisor.passive) cannot set a control compensation; "
                              "make it active (passive = False) to act on the simulation")

    def depart(self, t: float, run: int, agent: int, reason: str) -> None:
        """Refused: a passive supervisor does not act on the simulation."""
        raise SimulationError("a passive supervisor (Supervisor.passive) cannot make a UAV leave; "
                              "make it active (passive = False) to act on the simulation")


def _simulated_certificate(certificate):
    """``certificate`` (a DesignResult, a Certificate or None) for a guard of the simulator, which runs eq. 10 on L:
    one for the leader-pinned L + G is refused, as a scenario refuses such gains."""
    if certificate is None:
        return None
    region = getattr(getattr(certificate, "certificate", certificate), "region", None)
    if region is None:
        raise ScenarioError(f"GainGuard certificate must be a DesignResult or a Certificate, got "
                            f"{type(certificate).__name__}")
    if region.pinned:
        raise ScenarioError(f"GainGuard certificate certifies the leader-pinned L + G ({region.describe()}): "
                            f"{PINNED_NOT_SIMULATED}")
    return certificate


def _coupled_norm_note(errors: ErrorSystem) -> str:
    """For the error system of a directed graph small enough to stack (:attr:`ErrorSystem.norm_is_stacked`), its
    coupled formation's H-infinity norm, which a per-mode certificate does not bound; else ""."""
    if not errors.norm_is_stacked:
        return ""
    return f"; the coupled formation's H-infinity norm on it is {errors.hinf_norm():.6g}"


def graph_error_system(estimator: IntermediateEstimator, topology: Topology) -> tuple[ErrorSystem, str]:
    """The error system to check on a graph, and which of its modes that is, in words.

    Up to ``DENSE_SPECTRUM_LIMIT`` agents, every eigenvalue of the graph's
    Laplacian (dense; seconds at 2,000 agents). Beyond, the corners of the
    region that holds the spectrum and 64 points covering it
    (:meth:`~wingwatch.design.SpectrumRegion.from_topology`: for an undirected
    graph the interval between its extreme eigenvalues, from sparse Lanczos),
    the sweep :func:`~wingwatch.design.verify_gains` makes for large graphs
    (:func:`~wingwatch.design.points_to_check`): the dense spectrum and a norm
    per mode took minutes at 10,000 agents. The sweep samples a superset of
    the spectrum rather than the spectrum. Serves the gain check after a
    reconfiguration (:meth:`GainGuard.mode_check`) and the detection threshold J_th.
    """
    if topology.n_agents <= DENSE_SPECTRUM_LIMIT:
        return ErrorSystem(estimator, topology), "every mode"
    from wingwatch.design import SpectrumRegion, points_to_check

    points, checked = points_to_check(SpectrumRegion.from_topology(topology))
    return ErrorSystem(estimator, eigenvalues=points), checked


class ErrorSystemCache:
    """The error systems of the graphs met in one simulation, each built once and shared (:func:`graph_error_system`).

    After a change of the graph the gain guard checks the error system on
    the new graph, and the health monitor computes its J_th and its leak
    gains on it: three builds of one error system, each with the graph's
    dense spectrum, before they shared this cache. A :class:`~wingwatch.simulate.Simulation`
    owns one, so nothing is kept from one simulation to another.

    Parameters
    ----------
    size : int
        How many error systems are kept, the most recently used (the graphs
        of a campaign's runs may all differ).

    Notes
    -----
    Keyed by the estimator (it changes at a redesign) and the graph's
    :meth:`~wingwatch.topology.Topology.signature`: the error system of
    eq. 14 depends on the gains and the Laplacian alone, not on the pinning
    gains (which the simulated estimator does not use) nor on which
    :class:`~wingwatch.topology.Topology` object holds the graph.
    """

    def __init__(self, size: int = 32) -> None:
        self.size = size
        self._systems: OrderedDict[tuple, tuple[ErrorSystem, str]] = OrderedDict()

    def __call__(self, estimator: IntermediateEstimator, topology: Topology) -> tuple[ErrorSystem, str]:
        """:func:`graph_error_system` of ``estimator`` on ``topology``, built on the first call for that graph."""
        # each kept error system holds its estimator, so no other estimator can take its id meanwhile
        key = (id(estimator), topology.signature())
        if key in self._systems:
            self._systems.move_to_end(key)
            return self._systems[key]
        self._systems[key] = found = graph_error_system(estimator, topology)
        if len(self._systems) > self.size:
            self._systems.popitem(last=False)
        return found


class AdaptedSupervisorWarning(WingwatchWarning):
    """A supervisor given to a simulation of other gains, another graph or other disturbances than it was made for
    changed what it computed from them (:meth:`Supervisor.for_start`; the health monitor's
    :class:`~wingwatch.health.RecomputedThresholdWarning`). Not issued in a copy of a built simulation
    (:class:`StartedSupervisors`), whose adaptation is what the copy is made for."""


class StartedSupervisors(list):
    """The supervisors of a built :class:`~wingwatch.simulate.Simulation` (:func:`supervisors_for_start`).

    A simulation given them is a copy of a built one (``dataclasses.replace(sim, estimator=...)``, the README's
    way to compare estimators, or ``disturbances=...``, docs/failures.md's way to fly a scenario in a wind model of
    your own): it adapts them to its gains, graph and disturbances without an
    :class:`AdaptedSupervisorWarning`, since adapting them is what the copy is for. A plain list (supervisors
    passed by hand, one of them perhaps from another simulation) is adapted with the warning.
    """


def supervisors_for_start(supervisors: Iterable[Supervisor], estimator: IntermediateEstimator, topology: Topology,
                          error_systems: ErrorSystemSource | None = None, disturbances=None) -> StartedSupervisors:
    """``supervisors`` for a simulation of ``estimator`` starting on ``topology`` with ``disturbances``: each one's
    :meth:`Supervisor.for_start`, and those that refer to a supervisor copied there refer to its copy
    (:meth:`Supervisor.following`: the collision supervisor marks the health monitor of its own simulation).
    ``supervisors`` of a built simulation (:class:`StartedSupervisors`) are adapted without an
    :class:`AdaptedSupervisorWarning`."""
    started, supervisors = isinstance(supervisors, StartedSupervisors), list(supervisors)
    with warnings.catch_warnings():
        if started:
            warnings.simplefilter("ignore", AdaptedSupervisorWarning)
        adapted = [supervisor.for_start(estimator, topology, error_systems, disturbances)
                   for supervisor in supervisors]
    copies = {id(old): new for old, new in zip(supervisors, adapted) if new is not old}
    return StartedSupervisors(supervisor.following(copies) for supervisor in adapted) if copies else \
        StartedSupervisors(adapted)


class GainGuard:
    """Re-verifies estimator gains on reconfigured graphs.

    Parameters
    ----------
    estimator : IntermediateEstimator
        The estimator the run starts with.
    nominal : Topology
        The starting graph; its worst-mode H-infinity norm is the reference.
    policy : {"stop", "redesign", "continue"}
        What to do when the gains are no longer certified.
    tolerance : float
        Relative increase of the H-infinity norm over the reference that is
        still accepted (the certified gamma when a design certificate is given).
    certified_gamma : float, optional
        The design's certified gamma; replaces the reference norm. Default:
        the ``certificate``'s gamma, when it has one.
    redesign : callable, optional
        ``redesign(topologies) -> EstimatorGains`` for ``policy="redesign"``.
    certificate : DesignResult or Certificate, optional
        When the gains were designed, the re-verification is the design's
        :func:`wingwatch.design.still_certified`: the new eigenvalues lie in
        the certified region, or the stored Lyapunov matrix still proves the
        bounds there, or a direct check of the new modes passes (reported as
        not covered by the certificate). A scenario passes its design's; from
        Python, ``GainGuard(result.estimator, topology, certificate=result)``
        for a :class:`~wingwatch.design.DesignResult` ``result`` (or
        :func:`~wingwatch.design.load_design_certificate` for a design file's).
        A certificate for the leader-pinned L + G is refused
        (:data:`~wingwatch.topology.PINNED_NOT_SIMULATED`).

    Examples
    --------
    >>> from wingwatch.design import synthesize_gains
    >>> from wingwatch.presets import paper_model
    >>> result = synthesize_gains(paper_model(), Topology.paper_both_way())
    >>> guard = GainGuard(result.estimator, Topology.paper_both_way(), certificate=result)
    >>> guard.reference == result.gamma
    True
    """

    def __init__(self, estimator: IntermediateEstimator, nominal: Topology,
                 policy: Literal["stop", "redesign", "continue"] = "stop", tolerance: float = 0.01,
                 certified_gamma: float | None = None,
                 redesign: Callable[[list[Topology]], EstimatorGains] | None = None, certificate=None) -> None:
        if policy not in ("stop", "redesign", "continue"):
            raise ScenarioError(f"on_uncertified must be stop, redesign or continue, got {policy!r}")
        if policy == "redesign" and redesign is None:
            raise ScenarioError("on_uncertified = 'redesign' needs gains that can be redesigned: estimator.gains = "
                              "'design', or 'poles' (placed poles hold on every graph); from Python, give GainGuard a "
                              "redesign callable")
        self.policy, self.tolerance, self.redesign = policy, tolerance, redesign
        self.certificate = _simulated_certificate(certificate)
        self._estimator, self._nominal = estimator, nominal
        if certified_gamma is None and certificate is not None and certificate.gains is estimator.gains:
            certified_gamma = certificate.gamma  # the certificate's gamma is its gains' alone (for_start)
        self._certified_gamma = None if certified_gamma is None else float(certified_gamma)
        self._reference = self._certified_gamma
        self._cut_off_at_start: frozenset[str] | None = None  # cut_off_at_start, once asked for

    def for_start(self, estimator: IntermediateEstimator, nominal: Topology) -> "GainGuard":
        """This guard if it was made for ``estimator`` starting on ``nominal``; else the same guard (policy,
        tolerance, redesign, certificate, certified gamma) for them: an estimator or a starting graph the
        simulation was given in its place (``dataclasses.replace``), whose uncertified reference norm is then
        its own, not this one's. Other gains than the certificate's (or, without one, another estimator) do not
        keep the certified gamma, which is not theirs: the reference is then their norm on ``nominal``."""
        if estimator is self._estimator and nominal is self._nominal:
            return self
        certified = self.certificate.gains is estimator.gains if self.certificate is not None else \
            estimator is self._estimator
        return GainGuard(estimator, nominal, self.policy, self.tolerance,
                         self._certified_gamma if certified else None, self.redesign, self.certificate)

    @property
    def reference(self) -> float:
        """The H-infinity norm a reconfigured graph is held to: the certified gamma, else the nominal graph's.

        Computed on first use (after the first reconfiguration), not when the
        simulation is built (see :meth:`mode_check` for its cost).
        """
        return self._reference_from(graph_error_system)

    def _reference_from(self, error_systems: ErrorSystemSource) -> float:
        """:attr:`reference`, the nominal graph's error system taken from ``error_systems`` if it is needed."""
        if self._reference is None:
            self._reference = self.mode_check(self._estimator, self._nominal, error_systems)[2]
        return self._reference

    @staticmethod
    def mode_check(estimator: IntermediateEstimator, topology: Topology,
                   error_systems: ErrorSystemSource = graph_error_system) -> tuple[bool, float, float, str]:
        """(Hurwitz, spectral abscissa 1/s, H-infinity norm w -> e_f, what was checked) of the error system on a graph.

        On the modes :func:`graph_error_system` chooses; ``error_systems``
        gives that error system (a simulation's :class:`ErrorSystemCache`, so
        that it is built once per graph).
        """
        errors, checked = error_systems(estimator, topology)
        return errors.is_hurwitz(), errors.spectral_abscissa(), errors.hinf_norm(), checked

    def check(self, estimator: IntermediateEstimator, topologies: list[Topology],
              error_systems: ErrorSystemSource = graph_error_system) -> tuple[bool, str]:
        """Whether the gains stay certified on every graph, with the reason in words.

        ``error_systems`` gives the error systems checked (see :meth:`mode_check`).
        """
        if self.certificate is not None and estimator.gains is self.certificate.gains:
            from wingwatch.design import still_certified

            reasons = []
            for topology in topologies:
                ok, reason = still_certified(self.certificate, topology, self.cut_off_at_start)
                if not ok:
                    return False, reason
                reasons.append(reason + _coupled_norm_note(error_systems(estimator, topology)[0]))
            return True, "; ".join(dict.fromkeys(reasons))
        worst, checked = 0.0, []
        for topology in topologies:
            hurwitz, abscissa, norm, what = self.mode_check(estimator, topology, error_systems)
            if not hurwitz:
                return False, (f"error system not Hurwitz on the graph over ({', '.join(topology.labels)}): "
                               f"spectral abscissa {abscissa:.4g}")
            worst = max(worst, norm)
            checked.append(what)
        limit = self._reference_from(error_systems) * (1.0 + self.tolerance)
        prefix = "".join(dict.fromkeys(topology.leader_reach_warning(self.cut_off_at_start)
                                       for topology in topologies))
        if worst > limit:
            return False, prefix + f"H-infinity norm w -> e_f rose to {worst:.4g}, above {self._reference_text()}"
        return True, prefix + (f"Hurwitz on {'; '.join(dict.fromkeys(checked))}; H-infinity norm {worst:.4g} <= "
                               f"{limit:.4g}, {self._reference_text()}")

    @property
    def cut_off_at_start(self) -> frozenset[str]:
        """Labels of the UAVs the starting graph leaves without the leader's information (computed once).

        A check's warning says them apart from the UAVs a change of the graph
        cut off (:func:`~wingwatch.topology.not_reached_text`): a departure
        elsewhere is not why they do not receive it.
        """
        if self._cut_off_at_start is None:
            labels = self._nominal.labels
            self._cut_off_at_start = frozenset(labels[k] for k in self._nominal.unreachable_from_leader())
        return self._cut_off_at_start

    def _reference_text(self) -> str:
        """Which bound the norm is held to, e.g. "the starting graph's norm 1.354 (+1% allowed)": the certified
        gamma or the norm of the starting graph, which a bare number in an event did not say."""
        reference = "the certified gamma" if self._certified_gamma is not None else "the starting graph's norm"
        return f"{reference} {self._reference:.4g} (+{self.tolerance:.0%} allowed)"
