"""Fault detection thresholds and residual evaluation for the health monitor.

The intermediate estimator tracks the fault, so the output error zeta1 goes
back to zero after a fault; the *fault estimate* f_hat is the residual that
carries the fault. With no fault, f_hat = -e_f is driven only by the
disturbance w = [d; df/dt] (df/dt = 0), so a bound on w gives a threshold:

- ``rms`` (default): the windowed RMS J(t) = sqrt(mean of f_hat^2 over the
  last T seconds) against J_th = gamma * w_rms, where gamma is the
  H-infinity norm (L2 gain) of the error system from w to e_f and w_rms a
  bound on the disturbance's RMS. This is the classical L2 residual
  evaluation with an H-infinity threshold (Ding, *Model-based Fault
  Diagnosis Techniques*, 2nd ed., Springer 2013, ch. 9); it neglects the
  transient of the initial estimation error and windows shorter than the
  error system's memory, hence ``margin``.
- ``peak``: |f_hat(t)| against J_th = ||h||_1 * w_peak, with ||h||_1 the
  peak-to-peak gain (L1 norm of the impulse response) of the worst mode.
  It is a guaranteed bound for |d| <= w_peak after the initial transient,
  and conservative.
- ``empirical``: a quantile of J in fault-free calibration runs, times ``margin``.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import warnings
from dataclasses import dataclass, field
from typing import Literal

import numba
import numpy as np
import scipy.linalg
import xarray as xr

from wingwatch.errors import (ConfigurationError, DesignError, ScenarioError, SimulationError, WingwatchWarning,
                              caller_stacklevel, seconds)
from wingwatch.estimator import STACKED_NORM_LIMIT, ErrorSystem, IntermediateEstimator
from wingwatch.events import crosstalk_hold_note, isolation_detail
from wingwatch.formatting import distinct_numbers, listed
from wingwatch.provenance import unit_attrs
from wingwatch.memory import MemoryEstimate
from wingwatch.supervision import (AdaptedSupervisorWarning, ErrorSystemSource, Supervisor,
                                  graph_error_system)
from wingwatch.topology import Topology, agent_indices
from wingwatch.timing import whole_multiple
from wingwatch.signals import DisturbanceModel
from wingwatch.values import is_index, is_number

__all__ = ["peak_to_peak_gain", "DetectionThreshold", "windowed_rms", "HealthMonitor", "HEALTH_STATES",
           "uncancellable_fault_fraction", "PartialAccommodationWarning", "FaultEstimateSampler",
           "StaleThresholdWarning", "RecomputedThresholdWarning", "fault_leak_gains", "isolated_channels",
           "CommonCauseWatch", "CrosstalkHolds", "BelowThresholdWarning", "sampled_peak", "PEAK_SAMPLES"]

#: Instants of each of the two sets at which a fault is sampled for its peak |f| (:func:`sampled_peak`): the
#: steps after its onset, and instants spread over the run. All the steps of the shipped scenarios (40,000 at
#: most); bounded, so that building (``wingwatch check``) a long run stays quick and small.
PEAK_SAMPLES = 100_000


def _require(ok: bool, name: str, value, expected: str) -> None:
    """Refuse (DesignError) the ``value`` given for ``name`` unless ``ok``, saying what is ``expected``."""
    if not ok:
        raise DesignError(f"{name} must be {expected}, got {value!r}")


def _require_margin(margin) -> None:
    """Refuse (DesignError) a threshold's ``margin`` (the factor on the level it is derived from) unless a finite
    number > 0."""
    _require(is_number(margin) and margin > 0, "threshold margin", margin, "a finite number > 0")


class BelowThresholdWarning(WingwatchWarning):
    """A fault's peak stays below the health monitor's detection threshold: alone it cannot be detected."""


def sampled_peak(signal, duration: float, dt: float) -> float:
    """The peak |f| of fault ``signal`` (a :class:`~wingwatch.signals.FaultSignal`) from its onset to the end of a
    run of ``duration`` s at step ``dt`` s, from at most 2 x :data:`PEAK_SAMPLES` instants.

    The instants are the run's first PEAK_SAMPLES steps from the onset (all
    of them in a run of up to that many steps, as in the shipped scenarios)
    and PEAK_SAMPLES instants spread evenly from the onset to the end. The
    peak of a step (constant from its onset), of an exponential (decaying
    from it, rate_constant >= 0) and of a ramp (monotone, the end included)
    is exact, and so is a sinusoid's whose period the steps after the onset
    cover. A slower sinusoid's is the largest of the spread instants, which
    may fall a little below |amplitude|: the check then errs towards warning.
    The whole time grid is not sampled: a long run or a short step makes it
    too large to hold.
    """
    _require(is_number(duration) and duration >= 0, "sampled_peak duration", duration, "a finite number of s >= 0")
    _require(is_number(dt) and dt > 0, "sampled_peak dt", dt, "a finite number of s > 0")
    onset = signal.onset
    steps = onset + dt * np.arange(min(PEAK_SAMPLES, math.ceil((duration - onset) / dt) + 1))
    times = np.concatenate([steps[steps <= duration], np.linspace(onset, duration, PEAK_SAMPLES)])
    return float(np.max(np.abs(signal.value(times))))


class StaleThresholdWarning(WingwatchWarning):
    """The graph or the gains changed during a run, and the detection threshold could not follow them.

    An ``empirical`` threshold would need new calibration runs on the new
    graph and gains; it is kept as it was.
    """


class RecomputedThresholdWarning(AdaptedSupervisorWarning):
    """A health monitor given to a simulation holds an analytic J_th computed for other gains or another graph:
    the simulation supervises with J_th recomputed for its own, and says from what to what.

    J_th = margin x gamma_d x the bound of d, with gamma_d the gain of the error system (eq. 14) of the gains on
    the graph, holds for those alone. A simulation given the monitor new, or by hand after it supervised another
    simulation, says so; a copy of a built simulation (``dataclasses.replace(sim, estimator=...)``, the README's
    way to compare estimators) recomputes it without a word, that being what the copy is for
    (:class:`~wingwatch.supervision.StartedSupervisors`)."""


class PartialAccommodationWarning(WingwatchWarning):
    """Accommodation can cancel only the part of F f that the inputs can produce (F outside the range of B)."""


def uncancellable_fault_fraction(model) -> float:
    """||(I - B B^+) F|| / ||F|| (Frobenius): the share of the fault channel no command can cancel.

    0 when F lies in the range of B (an actuator fault, F = B); accommodation
    by c = B^+ F f_hat then removes F f exactly. Otherwise B c is the least
    squares fit of F f_hat and the rest of the fault stays in the plant.
    """
    B, F = np.asarray(model.B, dtype=float), np.asarray(model.F, dtype=float)
    rest = F - B @ (np.linalg.pinv(B) @ F)
    return float(np.linalg.norm(rest) / np.linalg.norm(F))


def peak_to_peak_gain(A: np.ndarray, B: np.ndarray, C: np.ndarray, decay_to: float = 1e-9) -> np.ndarray:
    """Peak-to-peak (L-infinity induced) gains of a stable LTI system, per input.

    Returns, for each output row and input column, the integral over t >= 0
    of |h_ij(t)| with h(t) = C e^(A t) B. The time grid adapts to the
    slowest and fastest poles and runs until e^(A t) has decayed to
    ``decay_to`` of its start. A complex system (a mode of a directed
    graph's error system, eq. 14, at a complex Laplacian eigenvalue) is
    integrated as it is, |h| its modulus: the peak gain of its real form,
    whose two outputs are Re h and Im h, in the Euclidean norm.
    """
    complex_system = any(np.iscomplexobj(M) for M in (A, B, C))
    A, B, C = (np.asarray(M, dtype=complex if complex_system else float) for M in (A, B, C))
    poles = np.linalg.eigvals(A)
    if np.max(poles.real) >= 0:
        raise DesignError("peak-to-peak gain needs a Hurwitz error system")
    slowest = -np.max(poles.real)
    fastest = np.max(np.abs(poles))
    horizon = np.log(1.0 / decay_to) / slowest
    dt = min(0.05 / fastest, horizon / 2000)
    step = scipy.linalg.expm(A * dt)
    n_steps = int(np.ceil(horizon / dt))
    state = B.copy()
    values = np.empty((n_steps + 1, C.shape[0], B.shape[1]), dtype=A.dtype)
    for k in range(n_steps + 1):
        values[k] = C @ state
        state = step @ state
    return np.trapezoid(np.abs(values), dx=dt, axis=0)


def windowed_rms(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing RMS over ``window`` samples along axis 0 (shorter at the start)."""
    _require(is_index(window) and window >= 1, "windowed_rms window", window, "a whole number of samples >= 1")
    squares = np.cumsum(np.concatenate([np.zeros((1,) + values.shape[1:]), values ** 2]), axis=0)
    index = np.arange(1, values.shape[0] + 1)
    start = np.maximum(index - window, 0)
    counts = (index - start).reshape((-1,) + (1,) * (values.ndim - 1))
    return np.sqrt(np.maximum(squares[index] - squares[start], 0.0) / counts)


@dataclass(frozen=True)
class DetectionThreshold:
    """A detection threshold with the reasoning behind it.

    Attributes
    ----------
    value : float
        J_th, in fault units.
    method : {"rms", "peak", "empirical"}
    window : float
        Evaluation window T in seconds (RMS methods).
    explanation : str
        How the value was obtained, for reports.
    disturbance_bound, margin : float or None
        The bound of d (in d's units: m/s in the paper's model) and the safety factor an analytic threshold
        (:meth:`from_error_system`) was computed with, so that it can be
        recomputed for another error system (:meth:`on`); None otherwise.
    estimator : IntermediateEstimator or None
        The estimator (gains) the value holds for: that of the error system
        (:meth:`from_error_system`), or the one the calibration runs stood for
        (:meth:`empirical`); None when unknown (a value given by hand).
    topology : Topology or None
        The graph the value holds for, likewise (None: unknown). With
        ``estimator`` it tells a health monitor given to a simulation of other
        gains or another graph that its J_th is not theirs
        (:meth:`made_for`, :meth:`HealthMonitor.for_start`).
    disturbances : DisturbanceModel or None
        The disturbance models the bound of d was derived from
        (:func:`disturbance_bound`, a scenario's ``disturbance_bound =
        "auto"``), or the calibration runs simulated; a simulation of other
        disturbances then recomputes J_th from their bound (or keeps an
        ``empirical`` one with a warning). None: a bound given as a number,
        which holds whatever the disturbances.
    """

    value: float
    method: Literal["rms", "peak", "empirical"]
    window: float
    explanation: str
    disturbance_bound: float | None = None
    margin: float | None = None
    estimator: IntermediateEstimator | None = field(default=None, compare=False, repr=False)
    topology: Topology | None = field(default=None, compare=False, repr=False)
    disturbances: DisturbanceModel | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        # a NaN J_th never detected, and a NaN or negative window counted no evaluations
        _require(is_number(self.value) and self.value >= 0, "DetectionThreshold value", self.value,
                 "a finite number >= 0 (J_th, in fault units)")
        _require(self.method in ("rms", "peak", "empirical"), "DetectionThreshold method", self.method,
                 "rms, peak or empirical")
        _require(is_number(self.window) and self.window >= 0, "DetectionThreshold window", self.window,
                 "a finite number of s >= 0")

    def made_for(self, estimator: IntermediateEstimator, topology: Topology,
                 disturbances: DisturbanceModel | None = None) -> bool | None:
        """Whether this J_th holds for ``estimator`` (the same object) on ``topology`` (the same graph:
        :meth:`~wingwatch.topology.Topology.signature`) and, given, ``disturbances`` (the models its bound of d was
        derived from, :attr:`disturbances`, or any for a bound given as a number); None when it does not say what
        it was computed for."""
        if self.estimator is None or self.topology is None:
            return None
        return self.estimator is estimator and _same_graph(self.topology, topology) and \
            self.holds_for(disturbances)

    def holds_for(self, disturbances: DisturbanceModel | None) -> bool:
        """Whether the bound of d holds for the DisturbanceModel ``disturbances`` (None: unknown, taken to): it was
        derived from them or from models of the same settings (:attr:`disturbances`, of the same ``repr``: the
        built-in models and dataclasses show their settings), or given as a number."""
        known = self.disturbances
        return known is None or disturbances is None or disturbances is known or repr(disturbances) == repr(known)

    @property
    def recomputable(self) -> bool:
        """True for a threshold :meth:`on` can recompute: one from an error system's gain, not a calibration."""
        return self.disturbance_bound is not None and self.margin is not None

    def on(self, errors: ErrorSystem, topology: Topology | None = None,
           disturbances: DisturbanceModel | None = None) -> "DetectionThreshold":
        """The same kind of threshold (method, window, bound of d, margin) for the error system ``errors``.

        After a redesign of the gains or a change of the graph the gain
        gamma_d (or ||h||_1) changes, and J_th with it. ``topology``: the graph
        of ``errors`` when it was built from sampled eigenvalues (see
        :meth:`from_error_system`). ``disturbances``: a DisturbanceModel in
        place of the one the bound of d was derived from (:attr:`disturbances`),
        whose bound (:func:`disturbance_bound`) the new J_th then scales; a
        bound given as a number is kept.

        Raises
        ------
        DesignError
            A threshold not from an error system (:attr:`recomputable`), or an error system that is not Hurwitz.
        ScenarioError
            ``disturbances`` whose wind model gives no bound (:func:`disturbance_bound`).
        """
        if not self.recomputable:
            raise DesignError(f"a {self.method} threshold not computed from an error system cannot be recomputed "
                              "for another one")
        bound, derived_from = self.disturbance_bound, self.disturbances
        if not self.holds_for(disturbances):
            bound, derived_from = disturbance_bound(disturbances, self.method), disturbances
        return DetectionThreshold.from_error_system(errors, bound, self.method, self.window, self.margin, topology,
                                                    derived_from)

    @classmethod
    def from_error_system(cls, errors: ErrorSystem, disturbance_bound: float, method: str = "rms",
                          window: float = 2.0, margin: float = 1.2, topology: Topology | None = None,
                          disturbances: DisturbanceModel | None = None) -> "DetectionThreshold":
        """Threshold from the error system's gain and a disturbance bound (in d's units: m/s in the paper's model).

        ``disturbance_bound`` is the RMS bound of d for ``rms`` and its peak
        bound for ``peak``. The threshold records the estimator of ``errors``
        and its graph, ``topology`` (default ``errors.topology``; give it for
        an error system of sampled eigenvalues, a large graph's), as the ones it
        holds for (:meth:`made_for`), and ``disturbances``, the DisturbanceModel
        the bound was derived from (:func:`disturbance_bound`; None: a bound of
        your own, kept whatever the simulation's disturbances).
        """
        topology = errors.topology if topology is None else topology
        _require(is_number(disturbance_bound) and disturbance_bound > 0, "disturbance bound", disturbance_bound,
                 "a finite number > 0 (in d's units)")
        _require_margin(margin)
        if not errors.is_hurwitz():
            raise DesignError(f"the error system (eq. 14) built from these gains with "
                              f"{errors.estimator.gains.weights_text()} is not Hurwitz: the largest real part of "
                              f"its poles is {errors.spectral_abscissa():.4g} 1/s; no threshold exists")
        est = errors.estimator
        n_d = est.model.n_disturbances
        if method == "rms":
            gamma = errors.hinf_norm(inputs=slice(0, n_d))  # the formation's, on a directed graph too
            return cls(margin * gamma * disturbance_bound, "rms", window,
                       f"{margin} x gamma_d {gamma:.4g} (H-infinity norm d -> e_f, "
                       f"{'stacked formation' if errors.norm_is_stacked else 'worst mode'}) x RMS bound "
                       f"{disturbance_bound:g} of d", disturbance_bound, margin, est, topology, disturbances)
        if method == "peak":
            l1, which = _peak_gain(errors, n_d)
            return cls(margin * l1 * disturbance_bound, "peak", 0.0,
                       f"{margin} x ||h||_1 {l1:.4g} (peak-to-peak gain d -> e_f, {which}) x peak bound "
                       f"{disturbance_bound:g} of d", disturbance_bound, margin, est, topology, disturbances)
        raise DesignError(f"unknown threshold method {method!r}; use rms or peak (or DetectionThreshold.empirical)")

    @classmethod
    def empirical(cls, fault_free_f_hat: np.ndarray, sample_period: float, window: float = 2.0,
                  quantile: float = 0.999, margin: float = 1.2, estimator: IntermediateEstimator | None = None,
                  topology: Topology | None = None,
                  disturbances: DisturbanceModel | None = None) -> "DetectionThreshold":
        """Threshold from fault-free calibration: the ``quantile`` of windowed RMS of f_hat, times ``margin``.

        ``fault_free_f_hat`` has time on axis 0, sampled every
        ``sample_period`` s, and any further axes (runs, agents, fault
        channels): each lane's windowed RMS over ``window`` s, on its complete
        windows only, enters the quantile. ``estimator``, ``topology``: the
        gains and graph the calibration runs simulated, which the threshold
        then holds for (:meth:`made_for`), and ``disturbances``, their
        DisturbanceModel (None: unknown).
        """
        _require(is_number(sample_period) and sample_period > 0, "DetectionThreshold.empirical sample_period",
                 sample_period, "a finite number of s > 0")
        _require(is_number(window) and window >= 0, "DetectionThreshold.empirical window", window,
                 "a finite number of s >= 0")
        _require(is_number(quantile) and 0 <= quantile <= 1, "DetectionThreshold.empirical quantile", quantile,
                 "a number in [0, 1]")
        _require_margin(margin)
        values = np.asarray(fault_free_f_hat, dtype=float)
        if values.size == 0 or not np.all(np.isfinite(values)):
            raise DesignError("calibration data must be non-empty and finite")
        samples = max(1, int(round(window / sample_period)))
        if values.shape[0] < samples:
            raise DesignError(f"calibration runs of {values.shape[0]} samples ({values.shape[0] * sample_period:g} s) "
                              f"hold no complete window of {window:g} s; lengthen the runs or shorten the window")
        j = windowed_rms(values, samples)[samples - 1:]  # from the first complete window on
        level = float(np.quantile(np.abs(j), quantile))
        return cls(margin * level, "empirical", window,
                   f"{margin} x {quantile:.3%} quantile {level:.4g} of the windowed RMS of f_hat in fault-free runs",
                   estimator=estimator, topology=topology, disturbances=disturbances)


def _peak_gain(errors: ErrorSystem, n_disturbances: int) -> tuple[float, str]:
    """A bound of the peak of one UAV's fault error per unit peak of every disturbance, and what it was taken over.

    With a topology of up to :data:`~wingwatch.estimator.STACKED_NORM_LIMIT`
    UAVs, the stacked formation's: the largest sum, over every UAV's
    disturbance channels j, of the integral of |h_ij| for one UAV's fault
    error i, so that |e_f,i| <= gain x max_j |d_j| holds for any
    disturbances of that peak at once. The worst mode's largest entry was
    used before: equal to it when the modes are alike (the paper's gains,
    K2 C = 0), below it otherwise (a directed 3-ring: 6.76 per mode, 8.64
    over the formation). Beyond that size, or given only eigenvalues, the
    worst mode's (the stacked impulse response would cost N^2 integrals).
    """
    est, topology = errors.estimator, errors.topology
    if topology is not None and topology.n_agents <= STACKED_NORM_LIMIT:
        stacked = peak_to_peak_gain(*errors.stacked_matrices(inputs=slice(0, n_disturbances)))
        return float(stacked.sum(axis=1).max()), "stacked formation"
    gains = [peak_to_peak_gain(est.mode_matrix(lam), est.E1[:, :n_disturbances], est.Cf).max()
             for lam in errors.eigenvalues]
    return float(max(gains)), "worst mode"


class FaultEstimateSampler(Supervisor):
    """A passive supervisor that keeps f_hat at its instants: the samples the health monitor evaluates J on.

    The empirical threshold's calibration runs carry one at the monitor's
    period, so that J is calibrated on the monitor's own samples and windows
    whatever ``record_dt`` the results are recorded at.
    """

    passive = True

    def reset(self, view) -> None:
        self._samples: list[np.ndarray] = []

    def update(self, t: float, view) -> None:
        self._samples.append(view.fault_estimate()[None])

    def watch(self, times: np.ndarray, view) -> None:
        self._samples.append(view.fault_estimates())

    def samples(self) -> np.ndarray:
        """f_hat at every instant so far, (P, R, N, q), oldest first."""
        return np.concatenate(self._samples)


def fault_leak_gains(estimator: IntermediateEstimator, topology, errors: ErrorSystem | None = None) -> np.ndarray:
    """(N, N) bounds of how much of UAV j's fault leaks into UAV i's fault estimate, 0 on the diagonal.

    In the coupled error system (eq. 14) f_j enters through df_j/dt, so the
    estimate of another UAV i answers it through T_ij(s) = s G_ij(s), G the
    transfer from df/dt to e_f; f_hat_i = -e_f,i and, I_N kron E1 and
    I_N kron Cf being block diagonal, C B = 0 off the diagonal, so T_ij is
    the strictly proper (A, B, C A). Entry (i, j) is its peak-to-peak gain
    (:func:`peak_to_peak_gain`), summed over j's fault channels, largest
    over i's: |f_hat_i(t)| <= sum_j gain_ij sup |f_j| for faults on the other
    UAVs. Zero when the distributed term couples no estimators
    (:attr:`~wingwatch.estimator.IntermediateEstimator.couples_estimators`:
    K2 C = 0, the paper's gains, or rho2 = 0). With designed gains on the
    paper's graph: 0.03 per neighbour (a step's actual peak leak, 0.0125).

    ``errors``: the error system of ``estimator`` on ``topology`` where one
    is at hand (:meth:`~wingwatch.supervision.SupervisorView.error_system`),
    which is then not built again.

    Raises
    ------
    DesignError
        An error system that is not Hurwitz: no bound exists.
    """
    n_agents, q = topology.n_agents, estimator.model.n_faults
    if not estimator.couples_estimators:
        return np.zeros((n_agents, n_agents))
    r = estimator.model.n_disturbances
    errors = ErrorSystem(estimator, topology) if errors is None else errors
    A, B, C = errors.stacked_matrices(inputs=slice(r, r + q))
    gains = peak_to_peak_gain(A, B, C @ A).reshape(n_agents, q, n_agents, q)
    leak = gains.sum(axis=3).max(axis=1)
    np.fill_diagonal(leak, 0.0)
    return leak


#: Codes of the health timeline, in increasing severity.
HEALTH_STATES = {"nominal": 0, "degraded": 1, "faulty": 2, "left": 3}
#: What puts a UAV in each health state, the ``state_rules`` attribute of the ``health`` variable (the figures'
#: legend): degraded above ``degraded_fraction`` of J_th (its ``degraded_fraction`` attribute) or out of radio
#: contact, faulty once detected (J above J_th, confirmed) or collided.
HEALTH_STATE_RULES = ("degraded: J above degraded_fraction x J_th, or a radio failure; faulty: detected (J above J_th "
                      "at confirm evaluations in a row) or collided; left: out of the formation")

#: The type of the health timeline's states (:data:`HEALTH_STATES`), in the monitor's log and in the results.
HEALTH_DTYPE = np.int8


class CrosstalkHolds:
    """How long the crosstalk rule held back each UAV's detection, and by whose J: a note for the detection.

    The detection test alone (J > J_th at ``confirm`` consecutive
    evaluations, the same recovery) would have confirmed a UAV at some
    instant; the crosstalk rule (:class:`HealthMonitor`) confirms it later,
    once J also exceeds what the other UAVs' faults can leak into it. A ring
    of 24 UAVs saw the leader's J above J_th over a second before its
    detection, its neighbour F1 at 51.7 J_th leaking up to 0.098 of that into
    it, and the event did not say why. :meth:`note` says so: the hold, from
    that instant to the detection (s), and the UAV whose J leaked most into
    the allowance at the last evaluation held, with its coefficient.
    """

    def __init__(self, confirm: int, n_runs: int, n_agents: int, labels) -> None:
        self.confirm, self._labels = confirm, list(labels)
        self._above = np.zeros((n_runs, n_agents), dtype=np.int64)  # consecutive evaluations with J > J_th
        self._below = np.zeros((n_runs, n_agents), dtype=np.int64)  # ... below the recovery level
        self._since = np.full((n_runs, n_agents), np.nan)  # when the test alone confirmed; NaN: it has not
        self._last: dict[tuple[int, int], tuple] = {}  # (run, agent) -> the last held evaluation's _leaks
        self._block = None

    def observe(self, times: np.ndarray, worst: np.ndarray, above: np.ndarray, below: np.ndarray, sources) -> None:
        """Follow a block of evaluations at ``times`` (P,) s: each UAV's largest J / J_th ``worst``, the test
        with the crosstalk rule ``above`` and the recovery test ``below`` (P, R, N); ``sources(run, agent)``
        gives the coefficients of the allowance of ``agent`` in ``run`` in the block
        (:meth:`HealthMonitor._allowance_coefficients`)."""
        plain = worst > 1.0
        since = _confirmed_alone_since(plain, below, np.asarray(times, dtype=np.float64), self.confirm,
                                       self._above, self._below, self._since)
        self._block = (times, worst, since, plain & ~above, sources)

    def note(self, k: int, run: int, agent: int) -> str:
        """The note of the detection of ``agent`` in ``run`` at instant ``k`` of the block: ``"; held 2.1 s by
        crosstalk from F1: J had to exceed 0.03 J_F1"`` (J_F1: F1's J on its channel of the largest J / J_th),
        or ``""`` where the test alone would have confirmed it then too."""
        times, worst, since, held, sources = self._block
        t, start = float(times[k]), float(since[k, run, agent])
        if not start < t - 1e-9:
            return ""
        earlier = np.flatnonzero(held[:k, run, agent])
        leaks = self._leaks(earlier[-1], run, agent) if earlier.size else self._last.get((run, agent))
        source = "" if leaks is None else f" from {self._source_text(*leaks)}"
        return crosstalk_hold_note(t - start, source)

    def end_block(self, detected: np.ndarray) -> None:
        """Keep the leaks of the last held evaluation of each UAV still held (not ``detected`` (R, N) after the
        block, the test alone confirmed), for a detection in a later block."""
        _, _, since, held, _ = self._block
        waiting = held.any(axis=0) & ~detected & ~np.isnan(since[-1])
        last = held.shape[0] - 1 - np.argmax(held[::-1], axis=0)
        for run, agent in zip(*np.nonzero(waiting)):
            self._last[(int(run), int(agent))] = self._leaks(int(last[run, agent]), int(run), int(agent))

    def _leaks(self, k: int, run: int, agent: int) -> tuple[np.ndarray, bool, np.ndarray]:
        """(What each UAV's J / J_th at instant ``k`` adds to the allowance of ``agent`` in ``run``, (N,); whether
        the allowance is their sum, else their largest; the allowance's coefficients, (N,))."""
        _, worst, _, _, sources = self._block
        coefficients, summed = sources(run, agent)
        return coefficients * worst[k, run], summed, coefficients

    def _source_text(self, leaked: np.ndarray, summed: bool, coefficients: np.ndarray) -> str:
        """``"F1: J had to exceed 0.03 J_F1"``: the UAV that leaked most into a UAV's allowance (``leaked``,
        (N,), by the allowance's ``coefficients``) and its coefficient; with how many others leak a tenth of the
        allowance or more, where it is their sum (``summed``)."""
        source = int(np.argmax(np.where(np.isnan(leaked), np.inf, leaked)))
        label = self._labels[source]
        others = int(np.count_nonzero(leaked >= 0.1 * leaked.sum())) - 1 if summed else 0
        also = f" and what {others} other UAV(s) leak" if others > 0 else ""
        return f"{label}: J had to exceed {coefficients[source]:.2g} J_{label}{also}"


class CommonCauseWatch:
    """A hint of a common cause: several UAVs of one run alarm within one evaluation window, alike.

    The monitor judges each UAV on its own estimate, so a disturbance the whole formation meets (one wind
    field, eq. 32, that the threshold was not made for) raises an actuator-fault alarm on every UAV at
    nearly the same instant, each with f_hat of the same sign on the same channel. When at least ``agents``
    UAVs of a run have alarmed within ``window`` s with the same channel and sign of f_hat, a
    ``common_cause_suspected`` event of the formation names them; the per-UAV decisions stand. A group
    that falls below ``agents`` as the window slides on can raise a new one.

    Parameters
    ----------
    agents : int
        UAVs that must alarm together, >= 2.
    window : float
        How close in time (s) their alarms must be: the monitor's evaluation window.
    n_runs : int
        Runs of the batch; each is watched on its own.
    labels, fault_names : sequence of str
        Names of the UAVs and of the fault channels, for the event's detail.
    """

    def __init__(self, agents: int, window: float, n_runs: int, labels, fault_names) -> None:
        self.agents, self.window = agents, window
        self.labels, self.fault_names = tuple(labels), tuple(fault_names)
        self._recent: list[dict[tuple[int, int], list[tuple[float, int]]]] = [{} for _ in range(n_runs)]

    def alarms(self, t: float, run: int, found: list[tuple[int, int, int]], view) -> None:
        """The alarms ``found`` of run ``run`` (position) at ``t`` (s), as (agent, channel, sign of f_hat)."""
        recent = self._recent[run]
        for key in {(channel, sign) for _, channel, sign in found}:
            kept = [(time, agent) for time, agent in recent.get(key, []) if t - time <= self.window + 1e-9]
            before = {agent for _, agent in kept}
            kept += [(t, agent) for agent, channel, sign in found if (channel, sign) == key]
            recent[key] = kept
            now = sorted({agent for _, agent in kept})
            if len(before) < self.agents <= len(now):
                view.emit(t, run, None, "common_cause_suspected", self._detail(now, *key))

    def _detail(self, agents: list[int], channel: int, sign: int) -> str:
        names = listed([self.labels[agent] for agent in agents])  # LISTED_LIMIT named, the rest counted
        return (f"{len(agents)} UAVs alarmed within {self.window:g} s with {'+' if sign > 0 else '-'}f_hat on "
                f"channel {self.fault_names[channel]} ({names}): a common cause such as wind is possible; each "
                "is still reported as an actuator fault")


def _what_differs(threshold: DetectionThreshold, estimator: IntermediateEstimator, topology: Topology,
                  other_disturbances: bool) -> str:
    """What a threshold not :meth:`~DetectionThreshold.made_for` ``estimator`` on ``topology`` was computed for
    instead: "other gains", "another graph", "other disturbances" (when ``other_disturbances``), or a list."""
    parts = [] if threshold.estimator is estimator else ["other gains"]
    if not _same_graph(threshold.topology, topology):
        parts.append("another graph")
    if other_disturbances:
        parts.append("other disturbances")
    return " and ".join([", ".join(parts[:-1]), parts[-1]] if len(parts) > 1 else parts)


def _warn_of_recomputed_threshold(given: DetectionThreshold, used: DetectionThreshold,
                                  estimator: IntermediateEstimator, topology: Topology) -> None:
    """Warn (:class:`RecomputedThresholdWarning`) that a monitor's J_th ``given``, computed for other gains, another
    graph or other disturbances than ``estimator`` on ``topology`` and the simulation's disturbances, is replaced by
    ``used``, theirs: both values, in digits that tell them apart (:func:`~wingwatch.formatting.distinct_numbers`),
    and the bounds of d where they differ."""
    before, after = distinct_numbers(given.value, used.value)
    other_disturbances = not math.isclose(given.disturbance_bound, used.disturbance_bound, rel_tol=1e-12)
    if not other_disturbances:
        recomputed = "gains and graph (a threshold from their ErrorSystem(estimator, topology) is their own)"
    else:
        old, new = distinct_numbers(given.disturbance_bound, used.disturbance_bound)
        recomputed = (f"gains, graph and disturbances, whose {given.method} bound of d is {new}, not {old} "
                      "(a threshold from their ErrorSystem(estimator, topology) and "
                      "health.disturbance_bound(disturbances, method) is their own)")
    warnings.warn(f"this health monitor's {given.method} detection threshold J_th = {before} was computed for "
                  f"{_what_differs(given, estimator, topology, other_disturbances)} than the simulation's; it "
                  f"supervises with J_th = {after}, recomputed for the simulation's {recomputed}",
                  RecomputedThresholdWarning, stacklevel=caller_stacklevel())


def _same_graph(a: Topology, b: Topology) -> bool:
    """Whether the topologies ``a`` and ``b`` are the same graph: the same object, or of equal
    :meth:`~wingwatch.topology.Topology.signature` (a J_th and the crosstalk gains hold for either)."""
    return a is b or a.signature() == b.signature()


class HealthMonitor(Supervisor):
    """Residual-based detection, isolation and (optionally) accommodation, per UAV.

    At every supervisor instant the monitor evaluates J = windowed RMS of f_hat per UAV
    and fault channel. A UAV is *detected* faulty when J exceeds the
    threshold at ``confirm`` consecutive evaluations, and *recovers* when J
    stays below ``recovery_fraction`` of it as long. Isolation names the UAV
    and each fault channel whose J / J_th passes the detection test on its
    own, largest first (:func:`isolated_channels`): an actuator fault on
    that channel, one ``isolation`` event per channel. A radio failure in force, reported by the
    simulator, makes the UAV degraded, and a collision, reported by the
    collision supervisor (:meth:`mark`), faulty, in the health timeline.

    The distributed term couples the estimators, so one UAV's fault leaks
    into the estimates of the UAVs that hear it, and on from them (crosstalk).
    A UAV is therefore only declared faulty if its J / J_th is at least what
    the other UAVs' faults can leak into it: sum_j gain_ij x (J / J_th)_j,
    with the leak gains of the coupled error system (:func:`fault_leak_gains`;
    none with the paper's gains, K2 C = 0), recomputed after every change of
    the graph or the gains. Without them (no ``topology``, a formation of more
    than :data:`~wingwatch.estimator.STACKED_NORM_LIMIT` UAVs, an error
    system that is not Hurwitz) the allowance is ``crosstalk_fraction`` ** d
    times the J / J_th of every UAV it hears through d links of the graph in
    force (:meth:`crosstalk_bound`). A smaller excess counts as degraded.

    With ``accommodate=True`` a detected UAV's command is corrected by
    c = B^+ F f_hat (least squares: B c = F f_hat when F lies in the range of
    B, as for an actuator fault), subtracted from the command. Where F does
    not lie in the range of B only part of the fault is cancelled
    (:func:`uncancellable_fault_fraction`; a scenario warns when it builds such a monitor).
    ``compensable`` (N,) bool names the UAVs whose command may be corrected
    (all by default): under a flight source an additive fault does not act on
    the flown aircraft, so a scenario leaves out the UAVs that have one
    (:meth:`~wingwatch.scenario.Scenario._compensable_agents`). A UAV's
    accommodation lasts while it is detected and in the formation; an
    ``accommodation_ended`` event marks its recovery or departure, and the
    ``accommodation`` variable records what the correction added to each
    command (-c) at every evaluation.

    The health timeline (nominal, degraded, faulty, left) is sampled at every
    evaluation and returned as the ``health`` variable. ``common_cause_agents``
    UAVs alarming together alike (default 3 or half the formation, whichever
    is more) raise a ``common_cause_suspected`` event (:class:`CommonCauseWatch`);
    0 raises none (a study whose formation is meant to meet a disturbance, or
    one that counts its alarms alone).

    The monitor evaluates at the simulation's ``supervisor_period`` and
    counts the ``threshold.window`` (s) in it: window / period evaluations
    (read from the view at :meth:`reset`). ``period`` (s, optional) states
    the period it is meant for: a Simulation with another ``supervisor_period``
    then refuses it, naming both, rather than let it count its window in
    periods it is not called at. Either way the window must be a whole number
    of periods (:meth:`check_period`).

    After a change of the graph or a redesign of the gains an analytic
    threshold (``rms``, ``peak``) is recomputed, per run, for the error system
    of the new gains on the graph in force (:meth:`after_graph_change`): a
    ``threshold_updated`` event says from what to what, and the results then
    hold J_th at every evaluation (``health_threshold``). An ``empirical``
    one is kept, with a :class:`StaleThresholdWarning`. A simulation given
    other gains or another starting graph than the monitor's threshold was
    computed for (the monitor passed to it by hand, or ``dataclasses.replace``)
    supervises with a copy of the monitor adapted to them in the same way
    (:meth:`for_start`), and says so (:class:`RecomputedThresholdWarning`).
    """

    def __init__(self, threshold: DetectionThreshold, period: float | None = None, confirm: int = 3,
                 recovery_fraction: float = 0.8, degraded_fraction: float = 0.5, accommodate: bool = False,
                 crosstalk_fraction: float = 0.1, topology=None, compensable: np.ndarray | None = None,
                 common_cause_agents: int | None = None) -> None:
        _require(isinstance(threshold, DetectionThreshold), "HealthMonitor threshold", threshold,
                 "a DetectionThreshold (DetectionThreshold.from_error_system or .empirical)")
        _require(is_index(confirm) and confirm >= 1, "confirm", confirm, "a whole number of evaluations >= 1")
        _require(isinstance(accommodate, (bool, np.bool_)), "accommodate", accommodate, "True or False")
        if period is not None and not (is_number(period) and period > 0):
            raise DesignError(f"period must be a number of seconds > 0, or None to follow the simulation's "
                              f"supervisor_period; got {period!r}")
        if common_cause_agents is not None and not (is_index(common_cause_agents)
                                                    and (common_cause_agents == 0 or common_cause_agents >= 2)):
            raise DesignError(f"common_cause_agents must be a whole number of UAVs >= 2, or 0 to raise no "
                              f"common_cause_suspected event; got {common_cause_agents!r}")
        self.common_cause_agents = common_cause_agents
        for name, fraction in (("recovery_fraction", recovery_fraction), ("degraded_fraction", degraded_fraction)):
            _require(is_number(fraction) and 0 < fraction <= 1, name, fraction, "a number in (0, 1] (of J_th)")
        self.threshold, self.period, self.confirm = threshold, period, confirm
        self.recovery_fraction, self.degraded_fraction = recovery_fraction, degraded_fraction
        self.accommodate = accommodate
        _require(is_number(crosstalk_fraction) and 0 <= crosstalk_fraction < 1, "crosstalk_fraction",
                 crosstalk_fraction, "a number in [0, 1)")
        self.crosstalk_fraction = crosstalk_fraction
        self.topology = topology
        self._cached_estimator = None  # the gains the per-graph results are cached for (_use_gains)
        self.compensable = None if compensable is None else np.asarray(compensable, dtype=bool)
        if self.compensable is not None and self.compensable.ndim != 1:
            raise DesignError(f"compensable must hold one bool per UAV, got shape {self.compensable.shape}")

    @property
    def accommodates(self) -> bool:
        """True when it corrects commands: ``accommodate`` set, and some UAV ``compensable``."""
        return self.accommodate and (self.compensable is None or bool(self.compensable.any()))

    @property
    def passive(self) -> bool:
        """True unless it accommodates some UAV: detection alone does not change the simulation."""
        return not self.accommodates

    def for_start(self, estimator: IntermediateEstimator, topology: Topology,
                  error_systems: ErrorSystemSource | None = None,
                  disturbances: DisturbanceModel | None = None) -> "HealthMonitor":
        """This monitor if its J_th and crosstalk graph are those of ``estimator`` starting on ``topology`` with
        ``disturbances``; else a copy of it for them, this one unchanged: a simulation given other gains, another
        graph or other disturbances than the ones the monitor was made for (``dataclasses.replace(sim,
        estimator=...)``, ``disturbances=...``).

        The copy's analytic threshold (``rms``, ``peak``) is recomputed for the
        error system of ``estimator`` on ``topology`` (from ``error_systems``,
        the simulation's :class:`~wingwatch.supervision.ErrorSystemCache`;
        None: :func:`~wingwatch.supervision.graph_error_system`), as
        after a change of the graph (:meth:`after_graph_change`): the same J_th
        and explanation as a monitor built for them. A bound of d derived from
        other disturbance models (:attr:`DetectionThreshold.disturbances`, a
        scenario's ``disturbance_bound = "auto"``) is derived anew from
        ``disturbances`` (:func:`disturbance_bound`); a bound given as a number
        is kept. An ``empirical`` threshold, calibrated on other gains, another
        graph or other disturbances, is kept with a
        :class:`StaleThresholdWarning`, and its explanation says so. The
        monitor's ``topology`` (crosstalk) becomes ``topology``. A threshold
        that does not say what it was computed for (:meth:`DetectionThreshold.made_for`
        is None: given by hand) is kept as it is.

        A monitor given with an analytic J_th of other gains, another graph or other disturbances
        warns (:class:`RecomputedThresholdWarning`, naming the old and the new
        J_th): the threshold it holds is not the one used. So does one passed
        by hand to a second simulation after supervising a first. The copy
        ``dataclasses.replace(sim, estimator=...)`` makes to compare estimators
        (README) recomputes it without the warning
        (:func:`~wingwatch.supervision.supervisors_for_start`).

        Raises
        ------
        DesignError
            The error system of ``estimator`` on ``topology`` is not Hurwitz: no analytic J_th exists for it.
        ConfigurationError
            A bound of d to derive anew from ``disturbances`` whose wind model gives none (``WindField.bound``).
        """
        threshold = self.threshold
        made_for = threshold.made_for(estimator, topology, disturbances)
        same_graph = self.topology is None or _same_graph(self.topology, topology)
        if made_for is not False and same_graph:
            return self
        adapted = copy.copy(self)
        adapted._cached_estimator = None  # its per-graph caches are its own (_use_gains)
        if self.topology is not None:
            adapted.topology = topology
        if made_for is not False:
            return adapted
        if threshold.recomputable:
            adapted.threshold = self._recomputed(estimator, topology, error_systems, disturbances)
            if not math.isclose(adapted.threshold.value, threshold.value, rel_tol=1e-9):
                _warn_of_recomputed_threshold(threshold, adapted.threshold, estimator, topology)
            return adapted
        what = _what_differs(threshold, estimator, topology, not threshold.holds_for(disturbances))
        warnings.warn(f"the {threshold.method} detection threshold J_th = {threshold.value:.4g} of this health "
                      f"monitor was calibrated on {what} "
                      "than the simulation's, and is kept: recalibrating needs fault-free runs with the "
                      "simulation's (build it from a scenario with those)", StaleThresholdWarning,
                      stacklevel=caller_stacklevel())
        adapted.threshold = dataclasses.replace(threshold, explanation=f"{threshold.explanation} (calibrated on "
                                                f"{what} than this simulation's)")
        return adapted

    def _recomputed(self, estimator: IntermediateEstimator, topology: Topology,
                    error_systems: ErrorSystemSource | None,
                    disturbances: DisturbanceModel | None) -> DetectionThreshold:
        """The monitor's analytic threshold recomputed for ``estimator`` on ``topology`` with ``disturbances``
        (:meth:`for_start`), or an error naming why it cannot be."""
        threshold = self.threshold
        try:
            errors = (error_systems or graph_error_system)(estimator, topology)[0]
            return threshold.on(errors, topology, disturbances)
        except DesignError as exc:
            raise DesignError(f"HealthMonitor: its {threshold.method} detection threshold cannot be recomputed "
                              f"for the simulation's estimator and graph: {exc}") from None
        except ScenarioError as exc:  # a wind model without a bound (disturbance_bound)
            raise ConfigurationError(
                f"HealthMonitor: its {threshold.method} detection threshold J_th = {threshold.value:.4g} scales "
                f"the {threshold.method} bound {threshold.disturbance_bound:.4g} of d of other disturbances than "
                f"the simulation's, and cannot be recomputed for theirs: {exc}. Give the wind model a "
                "bound(method) (docs/failures.md, A wind model of your own), or the monitor a threshold that needs "
                "none: DetectionThreshold.from_error_system(ErrorSystem(estimator, topology), bound) with a bound of "
                "your own, or DetectionThreshold.empirical") from None

    def _neighbourhood_max(self, J: np.ndarray, links=None) -> np.ndarray:
        """max of J (..., R, N) over each UAV and the UAVs it hears, run by run, (..., R, N).

        ``links``: the graph in force (:meth:`~wingwatch.supervision.SupervisorView.links`);
        None: the monitor's ``topology``, or every UAV without one.
        """
        if links is None and self.topology is None:
            return J.max(axis=-1, keepdims=True) * np.ones_like(J)
        if links is None:
            gamma = self.topology.adjacency_sparse
            links = (gamma.indptr.astype(np.int64), gamma.indices.astype(np.int64),
                     np.ones((1, gamma.indices.size), dtype=bool))
        indptr, indices, linked = links
        n_runs, n_agents = (J.shape[-2] if J.ndim > 1 else 1), J.shape[-1]
        rows = np.ascontiguousarray(J, dtype=float).reshape(-1, n_agents)
        maxima = _csr_neighbourhood_max(rows, n_runs, indptr, indices, np.ascontiguousarray(linked))
        return maxima.reshape(J.shape)

    def crosstalk_bound(self, worst: np.ndarray, links=None) -> np.ndarray:
        """The largest J / J_th that crosstalk can explain in each UAV's estimate, (..., N) like ``worst``.

        ``worst``: each UAV's largest J / J_th over its fault channels. With
        c = ``crosstalk_fraction``, a fault leaks into the estimate of a UAV
        that hears its UAV by at most c of its J, and on to the next hop by c
        of that: the bound at UAV i is the largest c ** d x worst_j over the
        UAVs j that i hears through d >= 1 links (its own J, echoed back by
        its neighbours, at c ** 2; the bound also holds c x its own J, which
        never decides, since J >= c J). One hop alone let a large fault leak two
        hops into UAVs that then exceeded J_th and c of their neighbours'
        smaller J, and were declared faulty. Only hops with c ** d x max(worst)
        > 1 can raise a UAV above J_th, so those are the only ones followed
        (one hop when nothing exceeds 100 J_th with c = 0.1). ``worst`` has
        the runs on its second-to-last axis; ``links`` is the graph in force
        (:meth:`~wingwatch.supervision.SupervisorView.links`: after a UAV has
        left, or while a radio is down, a fault leaks only along the links
        that remain, and into the UAVs a rewiring linked); without it the
        monitor's ``topology`` is used, and without a topology every UAV is
        taken to hear every other.
        """
        c = self.crosstalk_fraction
        if c == 0 or worst.size == 0:
            return np.zeros_like(worst)
        finite = worst[np.isfinite(worst)]
        largest = float(finite.max()) if finite.size else 1.0  # an infinite J spreads as far as the finite ones
        needed = math.ceil(math.log(largest) / math.log(1.0 / c)) if largest > 1.0 else 1
        hops = min(max(1, needed), worst.shape[-1])  # more links than UAVs reach no UAV a shorter walk misses
        reach = worst  # the largest c ** d x worst_j over the UAVs within d < hops links, j = i included
        for _ in range(hops - 1):
            reach = np.maximum(worst, c * self._neighbourhood_max(reach, links))
        return c * self._neighbourhood_max(reach, links)

    def _allowance_coefficients(self, run: int, agent: int, links) -> tuple[np.ndarray, bool]:
        """(The coefficient of each UAV's J / J_th in the crosstalk allowance of ``agent`` in ``run``, (N,), 0 for
        itself and the UAVs it does not hear; whether the allowance is their sum): its leak gains
        (:meth:`leak_bound`, summed), or c ** d for the UAVs d links away on the graph in force ``links``
        (:meth:`crosstalk_bound`, the largest)."""
        if self._leaks is not None:
            return self._leaks[run if self._leaks.shape[0] > 1 else 0, agent], True
        n_agents = len(self._labels)
        if links is None and self.topology is None:  # every UAV taken to hear every other
            hops = np.ones(n_agents, dtype=np.int64)
        else:
            if links is None:
                gamma = self.topology.adjacency_sparse
                links = (gamma.indptr, gamma.indices, np.ones((1, gamma.indices.size), dtype=bool))
            indptr, indices, linked = links
            hops = _hops_from(agent, indptr, indices, linked[run if linked.shape[0] > 1 else 0])
        hops[agent] = 0
        return np.where(hops > 0, self.crosstalk_fraction ** hops.astype(float), 0.0), False

    def leak_bound(self, worst: np.ndarray) -> np.ndarray:
        """The largest J / J_th the other UAVs' faults can leak into each UAV's estimate, (P, R, N) like ``worst``.

        sum_j gain_ij x worst_j over the UAVs j != i, with the leak gains of
        the gains and graph in force (:func:`fault_leak_gains`; set by
        :meth:`reset` and :meth:`after_graph_change`). An infinite (or NaN) J
        leaks without bound into the UAVs it reaches.
        """
        finite = np.isfinite(worst)
        gains = np.broadcast_to(self._leaks, (worst.shape[-2],) + self._leaks.shape[1:])
        bound = np.matmul(np.where(finite, worst, 0.0)[..., None, :], gains.swapaxes(-1, -2))[..., 0, :]
        unbounded = np.matmul((~finite).astype(float)[..., None, :], (gains > 0).swapaxes(-1, -2))[..., 0, :]
        return np.where(unbounded > 0, np.inf, bound)

    def _use_gains(self, estimator) -> None:
        """Keep what was computed per graph (J_th, leak gains) while ``estimator`` stays the one in force: from
        batch to batch of a study, seconds for a formation of 24 UAVs; forget it after a redesign."""
        if estimator is not self._cached_estimator:
            self._cached_estimator = estimator
            self._level_cache: dict[tuple, tuple[float | None, str]] = {}  # graph signature -> (J_th, how)
            self._leak_cache: dict[tuple, np.ndarray | None] = {}  # graph signature -> leak gains (N, N)

    def _leaks_on(self, view, topology) -> np.ndarray | None:
        """Leak gains (N, N) of the estimator in force on ``topology`` (the UAVs of ``view.labels`` it holds; the
        others, gone, leak nothing), once per graph and gains; None where none is computed (see the class)."""
        estimator, labels = view.estimator, view.labels
        if not isinstance(estimator, IntermediateEstimator) or topology.n_agents > STACKED_NORM_LIMIT:
            return None
        key = topology.signature()
        if key not in self._leak_cache:
            try:
                leak = fault_leak_gains(estimator, topology, _error_system(view, topology))
            except DesignError:
                leak = None
            if leak is not None and topology.labels != tuple(labels):
                rows = agent_indices(topology.labels, labels)
                leak, part = np.zeros((len(labels), len(labels))), leak
                leak[np.ix_(rows, rows)] = part
            self._leak_cache[key] = leak
        return self._leak_cache[key]

    def advise(self, simulation) -> None:
        """Warn (:class:`BelowThresholdWarning`) of the additive faults of ``simulation`` whose peak |f| over the
        run stays below J_th, each named as the user gave it (a scenario's ``faults[2]``, else its signal:
        :meth:`~wingwatch.signals.FaultSchedule.signal_names`) with its UAV's label.

        Once the estimate has settled, J (the windowed RMS of f_hat, or its
        value for ``peak``) of such a fault stays below J_th; only the
        estimate's transient overshoot (a peak |f_hat| of 1.5 for a unit step
        with the paper's gains) or the disturbance's share of J can cross it.
        The peak is sampled (:func:`sampled_peak`). Faults starting at or
        after the end of the run never act and are not named. The Simulation calls
        it once per Simulation built: each copy of it (``dataclasses.replace``) warns again.
        """
        faults, labels = simulation.faults, simulation.topology.labels
        below = []
        for agent, items in faults.faults.items():
            for (_, signal), name in zip(items, faults.signal_names(agent)):
                if signal.onset < simulation.duration and (
                        peak := sampled_peak(signal, simulation.duration, simulation.dt)) < self.threshold.value:
                    below.append(f"{name} ({labels[agent]}, peak |f| {peak:.3g})")
        if below:
            warnings.warn(f"health: {', '.join(below)} {'stays' if len(below) == 1 else 'stay'} below the "
                          f"detection threshold J_th = {self.threshold.value:.3g}: such a fault is unlikely to raise "
                          "an alarm on its own (only the estimate's transient overshoot, or the disturbance's share "
                          f"of J, can); {self.threshold.explanation}", BelowThresholdWarning,
                          stacklevel=caller_stacklevel())

    def check_period(self, period: float) -> None:
        """Refuse (ScenarioError) a ``supervisor_period`` (s) other than :attr:`period`, or of which the RMS
        window is no whole number >= 1: J would be the RMS over a rounded window, not the one asked for."""
        super().check_period(period)
        if self._uses_window() and not whole_multiple(self.threshold.window, period):
            raise ScenarioError(f"HealthMonitor: the {self.threshold.method} window {seconds(self.threshold.window)} "
                                f"must be a whole number >= 1 of the evaluation period, supervisor_period = "
                                f"{seconds(period)}: J is the RMS of the last window / period evaluations")

    def _uses_window(self) -> bool:
        """Whether J is an RMS over a window (``rms``, ``empirical`` with window > 0), not |f_hat| (``peak``)."""
        return self.threshold.method != "peak" and self.threshold.window > 0

    def _evaluation_period(self, view) -> float:
        """The period (s) J is evaluated at: the simulation's (``view.period``), else, for a view of one's own that
        gives none (the monitor driven by hand), :attr:`period`."""
        period = getattr(view, "period", None)
        period = self.period if period is None else period
        if period is None:
            raise SimulationError(f"HealthMonitor.reset: {type(view).__name__} gives no period (s) to count the "
                                  "RMS window in, and the monitor has none: give the view a period or "
                                  "HealthMonitor(period=...)")
        return period

    def reset(self, view) -> None:
        R, N = view.n_runs, view.n_agents
        q = view.estimator.model.n_faults
        windowed = self._uses_window()
        self._window = max(1, round(self.threshold.window / self._evaluation_period(view))) if windowed else 1
        self._recent = np.zeros((0, R, N, q))  # squares of the last (window - 1) f_hat samples, oldest first
        self._count = 0
        self._above = np.zeros((R, N), dtype=np.int64)
        self._below = np.zeros((R, N), dtype=np.int64)
        self.detected = np.zeros((R, N), dtype=bool)
        self.other_failure = np.zeros((R, N), dtype=bool)
        self._times: list[float] = []
        self._timeline: list[np.ndarray] = []  # health states (P, R, N) of each call
        self._labels = view.labels
        model = view.estimator.model
        self._B_pinv_F = np.linalg.pinv(model.B) @ model.F
        self._fault_names = model.fault_names  # to name the channel isolated
        together = self.threshold.window if self.threshold.window > 0 else self.confirm * self._evaluation_period(view)
        agents = max(3, math.ceil(N / 2)) if self.common_cause_agents is None else self.common_cause_agents
        self._common_cause = CommonCauseWatch(agents, together, R, view.labels, model.fault_names) if agents else None
        self._holds = CrosstalkHolds(self.confirm, R, N, view.labels)
        self._accommodating = np.zeros((R, N), dtype=bool)
        self._additions: list[np.ndarray] = []  # what accommodation adds to the commands, (1, R, N, m) per instant
        self._input_units = model.input_units if self.accommodates else ()
        self._fault_units = model.fault_units  # those of J and J_th (health_threshold)
        self._levels = np.full(R, self.threshold.value)  # J_th of each run, in fault units
        self._pending: dict[int, tuple[float, float]] = {}  # run -> (from when, s; the J_th recomputed for it)
        self._level_log: list[np.ndarray] = []  # J_th (P, R) at the instants of each call
        self._levels_changed = False
        self._use_gains(view.estimator)
        self._leaks = None if self.topology is None else self._leaks_on(view, self.topology)
        if self._leaks is not None:
            self._leaks = self._leaks[None]  # (1, N, N): one graph for every run
        if self.compensable is not None and self.compensable.size != N:
            raise SimulationError(f"compensable holds {self.compensable.size} UAVs, the formation {N}")

    def evaluate(self, f_hat: np.ndarray) -> np.ndarray:
        """Push f_hat samples (P, R, N, q), oldest first, and return J (P, R, N, q) at each, for the method in force.

        RMS: over the last ``window`` samples (fewer at the start), summed
        oldest first.
        """
        if f_hat.ndim != 4 or f_hat.shape[1:] != self._recent.shape[1:]:
            sizes = ", ".join(map(str, self._recent.shape[1:]))
            raise SimulationError(f"evaluate takes f_hat samples of shape (P, {sizes}) (instants, runs, agents, "
                                  f"faults); got {f_hat.shape}")
        self._count += f_hat.shape[0]
        if self.threshold.method == "peak":
            return np.abs(f_hat)
        W, P = self._window, f_hat.shape[0]
        squares = np.concatenate([self._recent, f_hat ** 2])
        history = squares.shape[0] - P
        # zeros before the first sample leave every window sum as it is (x + 0 = x exactly)
        padded = np.concatenate([np.zeros((W - 1 - history,) + f_hat.shape[1:]), squares])
        total = padded[:P].copy()
        for lag in range(1, W):
            total += padded[lag:lag + P]
        self._recent = squares[max(0, squares.shape[0] - (W - 1)):]
        filled = np.minimum(np.arange(self._count - P + 1, self._count + 1), W)
        return np.sqrt(total / filled[:, None, None, None])

    def update(self, t: float, view) -> None:
        self._observe(np.array([t]), view.fault_estimate()[None], view)

    def watch(self, times: np.ndarray, view) -> None:
        """The instants ``times`` of a block together: J for all at once, then the counters instant by instant."""
        self._observe(times, view.fault_estimates(), view)

    def _observe(self, times: np.ndarray, f_hat: np.ndarray, view) -> None:
        """Evaluate the samples f_hat (P, R, N, q) taken at ``times`` (P,) s, in order."""
        J = self.evaluate(f_hat)
        levels = self._levels_at(times)
        ratio = J / levels[:, :, None, None]
        worst = ratio.max(axis=-1)
        links = None if self._leaks is not None else _links_in_force(view)  # the fixed rule's graph in force
        allowance = self.leak_bound(worst) if self._leaks is not None else self.crosstalk_bound(worst, links)
        above = (worst > 1.0) & (worst >= allowance)
        below = worst < self.recovery_fraction
        departed = view.departed
        self._holds.observe(times, worst, above, below,
                            lambda run, agent: self._allowance_coefficients(run, agent, links))
        detected, transitions = _confirm(above, below, self.confirm, departed, self._above, self._below,
                                         self.detected)
        self._report(transitions, times, J, ratio, allowance, levels, f_hat, view)
        self._holds.end_block(detected[-1])
        if self.accommodates:  # then every instant ends a block: one instant per call
            for k, t in enumerate(times.tolist()):
                self._accommodation(t, view, f_hat[k], detected[k])
        degraded = (worst > self.degraded_fraction) | view.communication_failed()
        status = np.where(degraded, HEALTH_STATES["degraded"], HEALTH_STATES["nominal"])
        status = np.where(detected | self.other_failure, HEALTH_STATES["faulty"], status)
        self._times.extend(times.tolist())
        self._timeline.append(np.where(departed, HEALTH_STATES["left"], status).astype(HEALTH_DTYPE))
        self._level_log.append(levels)

    def _report(self, transitions: list, times: np.ndarray, J: np.ndarray, ratio: np.ndarray, allowance: np.ndarray,
                levels: np.ndarray, f_hat: np.ndarray, view) -> None:
        """Emit the events of the confirmed ``transitions`` (instant, run, agent, recovered) at ``times`` (P,) s,
        from J and J / J_th (P, R, N, q), the crosstalk ``allowance`` (P, R, N), J_th ``levels`` (P, R) and
        f_hat (P, R, N, q); then hand each instant's detections to the common-cause watch, if there is one."""
        alarms: dict[tuple[int, int], list[tuple[int, int, int]]] = {}  # (instant, run) -> (agent, channel, sign)
        for k, run, agent, recovered in transitions:
            t = float(times[k])
            if recovered:
                view.emit(t, run, agent, "recovery", f"J below {self.recovery_fraction:g} J_th")
                continue
            channel = self._report_detection(t, run, agent, J[k, run, agent], ratio[k, run, agent],
                                             allowance[k, run, agent], levels[k, run], view,
                                             self._holds.note(k, run, agent))[0]
            sign = int(np.sign(f_hat[k, run, agent, channel]))
            alarms.setdefault((k, run), []).append((agent, channel, sign))
        if self._common_cause is None:  # common_cause_agents = 0
            return
        for (k, run), found in alarms.items():
            self._common_cause.alarms(float(times[k]), run, found, view)

    def _report_detection(self, t: float, run: int, agent: int, J: np.ndarray, ratio: np.ndarray, allowance: float,
                          level: float, view, held: str = "") -> list[int]:
        """Emit the ``detection`` of ``agent`` at ``t`` (s) and an ``isolation`` per channel it names, from its J
        and J / J_th (q,), crosstalk ``allowance`` and J_th ``level``, with the note ``held`` of a detection the
        crosstalk rule delayed (:meth:`CrosstalkHolds.note`); return those channels, largest first."""
        channels = isolated_channels(ratio, allowance)
        view.emit(t, run, agent, "detection", f"J = {J[channels[0]]:.4g} > J_th = {level:.4g} "
                                              f"({self.threshold.method}, {self.confirm} evaluations){held}")
        for channel in channels:
            view.emit(t, run, agent, "isolation", isolation_detail(self._fault_names[channel], ratio[channel]))
        return channels

    def _levels_at(self, times: np.ndarray) -> np.ndarray:
        """J_th (P, R) of each run at ``times`` (s, in order), the recomputed ones from when they take effect."""
        levels = np.repeat(self._levels[None], times.size, axis=0)
        for run, (start, level) in list(self._pending.items()):
            levels[times >= start - 1e-9, run] = level
            if times[-1] >= start - 1e-9:
                self._levels[run] = level
                del self._pending[run]
        return levels

    def after_graph_change(self, t: float, view, topologies) -> None:
        """Recompute each run's J_th for the gains now in force on its graph ``topologies[run]``.

        gamma_d (or ||h||_1) of the error system changes with the gains and
        the graph, and J_th with it: after a redesign the threshold of the old
        gains was 15 times the new one, and a fault of 10 times the new J_th
        went undetected. The new J_th takes effect one window after the
        change, once J is the RMS of samples of the new error system alone (at
        once for ``peak``): the old gains' residuals, judged against the new
        gains' J_th, raised alarms on every UAV. A change is recorded as a ``threshold_updated`` event
        of the formation; a graph on which the error system is not Hurwitz
        keeps the threshold (and says so in the event). An ``empirical``
        threshold, which would need new calibration runs, is kept with a
        :class:`StaleThresholdWarning`.
        """
        self._use_gains(view.estimator)
        leaks = [self._leaks_on(view, topology) for topology in topologies]
        self._leaks = None if any(leak is None for leak in leaks) else np.stack(leaks)
        if not self.threshold.recomputable:
            warnings.warn(f"at t = {t:.6g} s the graph or the gains changed, but the {self.threshold.method} "
                          f"detection threshold J_th = {self.threshold.value:.4g} was calibrated on the starting "
                          "ones and is kept: recalibrating needs fault-free runs on the new graph and gains",
                          StaleThresholdWarning, stacklevel=caller_stacklevel())
            return
        start = t + self.threshold.window  # J's window then holds only samples of the new error system
        for run, topology in enumerate(topologies):
            level, how = self._level_on(view, topology)
            current = self._pending.get(run, (t, self._levels[run]))[1]
            if level is None:
                view.emit(t, run, None, "threshold_updated", f"J_th {current:.4g} kept: {how}")
            elif not math.isclose(level, current, rel_tol=1e-9):  # the same J_th to rounding is no update
                before, after = distinct_numbers(current, level)  # a small change shows in more digits
                view.emit(t, run, None, "threshold_updated", f"J_th {before} -> {after} from "
                                                             f"t = {start:.6g} s: {how}")
                self._pending[run] = (start, level)
                self._levels_changed = True

    def _level_on(self, view, topology) -> tuple[float | None, str]:
        """(J_th, how it was obtained) for the estimator in force on ``topology``, once per graph and gains;
        (None, why) where no threshold exists (an error system that is not Hurwitz)."""
        key = topology.signature()
        if key not in self._level_cache:
            try:
                threshold = self.threshold.on(_error_system(view, topology), topology)
                self._level_cache[key] = threshold.value, threshold.explanation
            except DesignError as exc:
                self._level_cache[key] = None, str(exc)
        return self._level_cache[key]

    def _accommodation(self, t: float, view, f_hat: np.ndarray, detected: np.ndarray) -> None:
        """Correct the command of every detected, compensable UAV in the formation at ``t`` (s) by
        c = B^+ F f_hat (f_hat (R, N, q)), until the next instant; record what that adds to the command, -c,
        and an event where a UAV's accommodation starts or ends (its recovery, or its departure)."""
        active = detected & ~view.departed
        if self.compensable is not None:
            active &= self.compensable
        for run, agent in zip(*np.nonzero(active & ~self._accommodating)):
            view.emit(t, run, agent, "accommodation", "command corrected by B^+ F f_hat")
        for run, agent in zip(*np.nonzero(self._accommodating & ~active)):
            view.emit(t, run, agent, "accommodation_ended", "left the formation" if view.departed[run, agent] else
                      f"recovered (J below {self.recovery_fraction:g} J_th for {self.confirm} evaluations)")
        self._accommodating = active
        correction = np.where(active[..., None], f_hat @ self._B_pinv_F.T, 0.0)
        view.set_compensation(correction)
        self._additions.append(-correction[None])

    def mark(self, run: int, agent: int) -> None:
        """Mark a UAV faulty for a failure found elsewhere (communication, collision)."""
        self.other_failure[run, agent] = True

    def outputs(self) -> dict[str, xr.Variable]:
        timeline = (np.concatenate(self._timeline) if self._timeline
                    else np.zeros((0,) + self.detected.shape, dtype=HEALTH_DTYPE))
        squeeze = timeline.shape[1] == 1
        values = timeline[:, 0] if squeeze else timeline
        dims = ("health_time", "agent") if squeeze else ("health_time", "run", "agent")
        attrs = {"long_name": "health state per UAV", "flag_values": list(HEALTH_STATES.values()),
                 "flag_meanings": " ".join(HEALTH_STATES), "threshold": self.threshold.value,
                 "threshold_method": self.threshold.method, "threshold_explanation": self.threshold.explanation,
                 "degraded_fraction": self.degraded_fraction, "state_rules": HEALTH_STATE_RULES}
        if self._levels_changed:
            attrs["threshold_note"] = ("threshold is J_th at the start; it was recomputed after a change of the graph "
                                       "or the gains: health_threshold holds it at every evaluation")
        variables = {"health": xr.Variable(dims, values.astype(HEALTH_DTYPE, copy=False), attrs),
                     "health_time": xr.Variable(("health_time",), np.array(self._times), {"units": "s"})}
        if self.accommodates:
            variables["accommodation"] = self._accommodation_output(squeeze)
        if self._levels_changed:
            levels = np.concatenate(self._level_log) if self._level_log else np.zeros((0,) + self._levels.shape)
            attrs = unit_attrs("detection threshold J_th at each evaluation (recomputed after a change of the graph "
                               "or the gains)", "fault", self._fault_units)  # J: an RMS of f_hat
            variables["health_threshold"] = xr.Variable(dims[:-1], levels[:, 0] if squeeze else levels,
                                                        {**attrs, "threshold_method": self.threshold.method})
        return variables

    def _accommodation_output(self, squeeze: bool) -> xr.Variable:
        """``accommodation`` (health_time, [run,] agent, input): what accommodation added to each UAV's command
        from each evaluation to the next, in the input's units."""
        m = self._B_pinv_F.shape[0]
        added = np.concatenate(self._additions) if self._additions else np.zeros((0,) + self.detected.shape + (m,))
        dims = ("health_time", "agent", "input") if squeeze else ("health_time", "run", "agent", "input")
        attrs = unit_attrs("added to the command by fault accommodation, -B^+ F f_hat while a UAV is accommodated "
                           "(0 otherwise), held from each evaluation to the next", "input", self._input_units)
        return xr.Variable(dims, added[:, 0] if squeeze else added, attrs)

    def memory_estimate(self, n_runs: int, n_agents: int, n_instants: int, model=None) -> MemoryEstimate:
        """The ``health`` timeline (one byte per instant, run and UAV) and ``health_time``, and when accommodating
        ``accommodation`` (float64 per instant, run, UAV and input of ``model``); besides, the pieces of both
        logged at each call (as many bytes again) and ``health_threshold``, which the results hold only when J_th
        was recomputed."""
        states = n_instants * n_runs * n_agents * np.dtype(HEALTH_DTYPE).itemsize
        outputs = {"health": states, "health_time": 8 * n_instants}
        besides = {"health monitor's log": states, "health_threshold (if J_th is recomputed)": 8 * n_instants * n_runs}
        if self.accommodates and model is not None:
            outputs["accommodation"] = 8 * n_instants * n_runs * n_agents * model.n_inputs
            besides["accommodation's log"] = outputs["accommodation"]
        return MemoryEstimate(outputs, besides)


def isolated_channels(ratios: np.ndarray, allowance: float) -> list[int]:
    """The fault channels a detection names: those whose J / J_th (``ratios``, (q,)) passes the detection test on
    its own, above 1 and at least the crosstalk ``allowance``, largest first.

    The channel of the largest ratio always passes (it decided the detection). Naming only that one could never
    isolate faults on several channels of one UAV at once.
    """
    order = np.argsort(-ratios, kind="stable")
    return [int(channel) for channel in order if ratios[channel] > 1.0 and ratios[channel] >= allowance]


def _hops_from(agent: int, indptr, indices, linked) -> np.ndarray:
    """The fewest links (N,) from ``agent`` to each UAV it hears through a chain of UAVs that hear each other, on
    the CSR graph ``indptr``, ``indices`` (UAV i hears ``indices[indptr[i]:indptr[i + 1]]``) whose links in use
    are ``linked`` (L,) bool; -1 for the UAVs it does not reach (breadth first)."""
    hops = np.full(len(indptr) - 1, -1, dtype=np.int64)
    hops[agent], frontier, distance = 0, [agent], 0
    while frontier:
        distance += 1
        reached = [int(indices[p]) for a in frontier for p in range(indptr[a], indptr[a + 1]) if linked[p]]
        frontier = [b for b in dict.fromkeys(reached) if hops[b] < 0]
        hops[frontier] = distance
    return hops


def _error_system(view, topology) -> ErrorSystem:
    """The error system of the estimator in force on ``topology``: the simulation's, shared with the gain guard
    (:meth:`~wingwatch.supervision.SupervisorView.error_system`), or built from a view that does not give it (a
    user's)."""
    shared = getattr(view, "error_system", None)
    return (shared(topology) if callable(shared) else graph_error_system(view.estimator, topology))[0]


def _links_in_force(view):
    """The graph in force from a supervisor's view, or None from a view that does not give it (a user's)."""
    links = getattr(view, "links", None)
    return links() if callable(links) else None


@numba.njit(cache=True, nogil=True)
def _csr_neighbourhood_max(rows, n_runs, indptr, indices, linked):
    """out[m, i] = max of rows[m, i] and rows[m, j] over the UAVs j that i hears in run m % n_runs.

    ``rows`` (M, N): values of M (instant, run) pairs, runs varying fastest;
    ``indptr``, ``indices``: CSR of who may hear whom; ``linked`` (R or 1, L):
    which links carry information in each run. NaN propagates, as with np.maximum.
    """
    out = rows.copy()
    shared = linked.shape[0] == 1
    for m in range(rows.shape[0]):
        in_run = linked[0] if shared else linked[m % n_runs]
        for agent in range(rows.shape[1]):
            for position in range(indptr[agent], indptr[agent + 1]):
                if in_run[position]:
                    out[m, agent] = np.maximum(out[m, agent], rows[m, indices[position]])
    return out


@numba.njit(cache=True, nogil=True)
def _confirmed_alone_since(plain, below, times, confirm, above_count, below_count, since):
    """Since when the detection test alone (``plain`` (P, R, N): J > J_th) has confirmed each UAV, after each
    instant of ``times`` (P,) s: NaN where it has not, or has recovered (``below``: under the recovery level,
    ``confirm`` instants in a row, as the monitor recovers).

    ``above_count``, ``below_count`` (R, N) (consecutive instants so far) and
    ``since`` (R, N) carry over between blocks and are updated in place: a
    loop over the instants that costs the same per instant whatever the
    number of runs (a block of the paper's scenario has about 140).
    """
    n_instants, n_runs, n_agents = plain.shape
    out = np.empty((n_instants, n_runs, n_agents))
    for k in range(n_instants):
        for r in range(n_runs):
            for a in range(n_agents):
                above_count[r, a] = above_count[r, a] + 1 if plain[k, r, a] else 0
                below_count[r, a] = below_count[r, a] + 1 if below[k, r, a] else 0
                if below_count[r, a] >= confirm:
                    since[r, a] = np.nan
                if above_count[r, a] >= confirm and np.isnan(since[r, a]):
                    since[r, a] = times[k]
                out[k, r, a] = since[r, a]
    return out


@numba.njit(cache=True, nogil=True)
def _confirm(above, below, confirm, departed, above_count, below_count, detected):
    """Confirmed detections and recoveries at the instants of ``above`` and ``below`` (P, R, N), in order.

    A UAV is detected after ``confirm`` consecutive instants above the
    threshold and recovers after ``confirm`` consecutive instants below the
    recovery level; departed UAVs change no more. ``above_count``,
    ``below_count`` (R, N) (consecutive instants so far) and ``detected`` (R, N)
    carry over between calls and are updated in place. Returns the detected
    state after each instant (P, R, N) and the transitions as (instant, run,
    agent, recovered) tuples in the order they happen: per instant, the
    detections first, then the recoveries, each in run-major order.
    """
    n_instants, n_runs, n_agents = above.shape
    states = np.empty((n_instants, n_runs, n_agents), dtype=np.bool_)
    transitions = [(0, 0, 0, False)]  # numba types a list from its first item: one is put in and taken out
    transitions.pop()
    for k in range(n_instants):
        for r in range(n_runs):
            for a in range(n_agents):
                above_count[r, a] = above_count[r, a] + 1 if above[k, r, a] else 0
                below_count[r, a] = below_count[r, a] + 1 if below[k, r, a] else 0
        for recovered in (False, True):
            for r in range(n_runs):
                for a in range(n_agents):
                    if departed[r, a] or detected[r, a] != recovered:
                        continue
                    count = below_count[r, a] if recovered else above_count[r, a]
                    if count >= confirm:
                        detected[r, a] = not recovered
                        transitions.append((k, r, a, recovered))
        states[k] = detected
    return states, transitions


def disturbance_bound(disturbances, method: str) -> float:
    """A bound on d from the disturbance models: RMS for ``rms``, peak for ``peak`` (m/s).

    Damage (eq. 31): |d_D| <= scale max(|low|, |high|); for a uniform factor
    on [low, high] its RMS is at most scale sqrt((low^2 + low high + high^2) / 3).
    Wind: the wind model's own bound (:meth:`~wingwatch.signals.WindField.bound`;
    for eqs. 23-26, :meth:`~wingwatch.signals.WindModel.bound`). The bounds of
    the parts add (triangle inequality).

    Raises
    ------
    DesignError
        A ``method`` other than rms and peak.
    ScenarioError
        A wind model that gives no such bound.
    """
    _require(method in ("rms", "peak"), "disturbance_bound method", method,
             "rms or peak (the bound of d of an analytic threshold; an empirical one needs none)")
    total = 0.0
    damage, wind = disturbances.damage, disturbances.wind
    if damage is not None:
        low, high = damage.low, damage.high
        total += abs(damage.scale) * (max(abs(low), abs(high)) if method == "peak"
                                      else np.sqrt((low * low + low * high + high * high) / 3.0))
    if wind is not None:
        try:
            bound = wind.bound(method)
        except NotImplementedError as exc:
            raise ScenarioError(f"the {method} detection threshold needs a bound on the disturbance: {exc}") from None
        if not (is_number(bound) and 0 <= bound):
            raise ScenarioError(f"{type(wind).__name__}.bound({method!r}) must be a finite number of m/s >= 0, got "
                                f"{bound!r}: the detection threshold scales it")
        total += float(bound)
    if total == 0.0:
        # no disturbance modelled: any positive level separates faults from noise-free residuals
        total = 1e-3
    return float(total)
