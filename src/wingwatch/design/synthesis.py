"""LMI synthesis of the distributed intermediate estimator gains.

:func:`synthesize_gains` imposes the bounded-real and pole-region LMIs of
:mod:`wingwatch.design.lmi` at the corners of a :class:`SpectrumRegion`
(two points for an undirected graph, a few for a directed one), so the SDP
has the size of one agent's error system whatever the number of agents.
Every solution is verified independently before it is returned.
"""

from __future__ import annotations

import functools
import math
import numbers
import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from wingwatch.design.checks import (OutputReduction, check_detectable, check_graph, fault_augmented_pair,
                                     mu_free_coordinates, reduce_outputs, require_model)
from wingwatch.design.errors import InfeasibleDesignError, MuScaleWarning, UnverifiedDesignError
from wingwatch.design.lmi import ErrorData, certified_bounds, mode_lmis, transformed_data
from wingwatch.design.options import PAPER_MU_FAULT_SCALE, SOLVERS, DesignOptions
from wingwatch.design.region import SpectrumRegion
from wingwatch.design.verify import Certificate, Verification, verify_gains
from wingwatch.errors import DesignError, caller_stacklevel
from wingwatch.estimator import EstimatorGains, IntermediateEstimator
from wingwatch.formatting import bound_number, number
from wingwatch.model import LinearModel
from wingwatch.topology import Topology

__all__ = ["DesignInfo", "DesignResult", "synthesize_gains", "centralized_design", "error_data"]

#: Largest multiplier tried when bracketing the smallest feasible gain bound.
_MAX_GAIN_BOUND = 1e9

#: Smallest gain bound the search for the smallest feasible one resolves: when every bound down to it is feasible
#: (gains near zero keep gamma), it is the answer. Without it a search feasible all the way down halved its bound
#: some 1,100 times, an LMI solve each, before float64 reached 0.
_MIN_GAIN_BOUND = 1e-6

#: What ``gain_bound`` caps (for Y = Y1 and Y2): ||P^-1 Y|| <= ||Y|| / lambda_min(P), so it bounds the gains'
#: norms |[K1; K3]| and |[K2; K4]| from above, and is conservative (docs/design.md section 2).
GAIN_BOUND_SURROGATE = "||Y|| / lambda_min(P)"

#: Relative precision of the largest decay rate a failed design's diagnosis finds feasible (bisection).
_DECAY_BISECTION_TOL = 0.02

#: Most halvings of that bisection: it ends below 2^-20 of the requested decay rate (one SDP, two coordinates each).
_DECAY_BISECTION_STEPS = 20

#: The gains' norm, as a fraction of the gain bound, from which the bound counts as holding a design back.
_ACTIVE_BOUND_FRACTION = 0.9

#: mu ||F||^2 above this multiple of the paper model's (:data:`PAPER_MU_FAULT_SCALE`) is named as a thing to change.
_MU_FAULT_SCALE_FACTOR = 2.0

#: ||A1|| / ||[[A, F], [0, 0]]|| above which a solver failure is blamed on mu. On the paper's model
#: mu = 1.2 gives 53 and mu = 10 (the largest mu Clarabel solves there) 4,200; mu = 20 gives 17,000.
_MU_SCALE_LIMIT = 1e4


@dataclass
class DesignInfo:
    """How a design was obtained and what verified it.

    Attributes
    ----------
    P : ndarray
        Common Lyapunov matrix of the certificate, shape (n + q, n + q).
    solver : str
    status : str
        cvxpy status of the final solve ("optimal", "optimal_inaccurate").
    solve_time : float
        Wall time (s) spent in cvxpy (canonicalisation and solver), all solves.
    total_time : float
        Wall time (s) of the whole design, checks and verification included.
    n_solves : int
        SDPs solved (more than one for ``objective="min_gain"``).
    solver_gamma : float
        gamma as the solver reported it; ``DesignResult.gamma`` is recomputed from P.
    region : SpectrumRegion
    options : DesignOptions
    outputs : OutputReduction
    messages : list of str
        Pre-check findings (structure of the model, output reduction).
    verification : Verification
    lmi_size : int
        Total rows of all LMI blocks (independent of the number of agents).
    gain_bound : float or None
        The bound the gains were designed under: ``options.gain_bound``, or for
        ``objective="min_gain"`` the smallest one found (at most that option, its cap).
        It caps the LMI's :data:`GAIN_BOUND_SURROGATE` ||Y|| / lambda_min(P),
        an upper bound of the gains' norms |[K1; K3]| and |[K2; K4]|
        (``verification.gain_norms["Kbar1"]``, ``["Kbar2"]``), which can be well below it.
    """

    P: np.ndarray
    solver: str
    status: str
    solve_time: float
    total_time: float
    n_solves: int
    solver_gamma: float
    region: SpectrumRegion
    options: DesignOptions
    outputs: OutputReduction
    messages: list[str]
    verification: Verification
    lmi_size: int
    gain_bound: float | None

    def __repr__(self) -> str:
        """One line: solver, status, size and region (the fields hold P and the verification in full)."""
        return (f"DesignInfo(solver={self.solver!r}, status={self.status!r}, n_solves={self.n_solves}, "
                f"lmi_size={self.lmi_size}, region={self.region.describe()!r}, verification={self.verification!r})")


@dataclass
class DesignResult:
    """Verified gains with their certificate (dkpy style: gains, gamma, info).

    ``gains, gamma, info = result`` unpacks it.
    """

    gains: EstimatorGains
    gamma: float
    info: DesignInfo
    estimator: IntermediateEstimator = field(repr=False)

    def __iter__(self):
        return iter((self.gains, self.gamma, self.info))

    def __repr__(self) -> str:
        """One line: gamma, region and verdict (:meth:`report` for the whole design)."""
        info = self.info
        return (f"DesignResult(gamma={self.gamma:.6g}, region={info.region.describe()!r}, solver={info.solver!r}, "
                f"status={info.status!r}, verified={info.verification.ok})")

    @property
    def certificate(self) -> Certificate:
        """The certificate, for :func:`~wingwatch.design.verify.still_certified`."""
        return self.info.verification.certificate

    @property
    def verification(self) -> Verification:
        """The independent verification that passed."""
        return self.info.verification

    def poles(self) -> dict[complex, np.ndarray]:
        """Error-system poles at each checked graph eigenvalue."""
        v = self.info.verification
        return {complex(lam): p for lam, p in zip(v.eigenvalues, v.poles)}

    def report(self) -> str:
        """Readable summary of the design and its verification."""
        info, o = self.info, self.info.options
        lines = [f"estimator gains for the {info.region.describe()}",
                 f"  objective {o.objective}, {_options_text(o, info.gain_bound)}",
                 f"  certified gamma (w = [d; df/dt] -> e_f) = {number(self.gamma, '.6g')} "
                 f"(solver reported {number(info.solver_gamma, '.6g')})",
                 f"  {info.solver}: status {info.status}, {info.n_solves} SDP(s), LMI rows {info.lmi_size}, "
                 f"solve {number(info.solve_time * 1e3, '.0f')} ms, total {number(info.total_time * 1e3, '.0f')} ms"]
        if info.gain_bound is not None:
            lines.append("  " + _gain_norms_text(info.verification.gain_norms, info.gain_bound))
        lines.extend(f"  note: {m}" for m in info.messages)
        lines.append(info.verification.report())
        return "\n".join(lines)


def _gain_norms_text(norms: dict, gain_bound: float) -> str:
    """The gains' norms next to the gain bound, which caps the LMI's conservative surrogate of them.

    ``norms`` are :attr:`Verification.gain_norms`. A report printing the bound alone read as if the gains were
    that large (min_gain: bound 28.91, gains of norm 23.24).
    """
    return (f"gains: |[K1; K3]| = {number(norms['Kbar1'], '.4g')}, |[K2; K4]| = {number(norms['Kbar2'], '.4g')} "
            f"(the gain bound {bound_number(gain_bound)} caps {GAIN_BOUND_SURROGATE}, which is at least these)")


def error_data(model: LinearModel, options: DesignOptions, T: np.ndarray) -> tuple[ErrorData, IntermediateEstimator]:
    """Per-agent error-system matrices (eq. 16), with outputs mapped by T."""
    p, n, q = model.n_outputs, model.n_states, model.n_faults
    zero = EstimatorGains(np.zeros((n, p)), np.zeros((n, p)), np.zeros((q, p)), np.zeros((q, p)),
                          rho1=options.rho1, rho2=options.rho2, mu=options.mu)
    base = IntermediateEstimator(model, zero)
    return ErrorData(base.A1, base.E1, T @ base.C1, base.Cf, options.rho1, options.rho2), base


class _Problem:
    """The cvxpy SDP at the region corners, built once and re-solved (DPP) for bisection."""

    def __init__(self, data: ErrorData, vertices, options: DesignOptions, feasibility: bool = False,
                 coordinates: np.ndarray | None = None) -> None:
        """``feasibility``: for objective min_gamma, only the pole region and gain bound (no gamma).

        Those imply the bounded-real LMI for a large enough gamma, so the
        problem without it is feasible exactly when the design's is.

        ``coordinates``: an invertible W (n + q square) in which the SDP is
        solved: its variables are W^-T P W^-1 and W^-T Y, and each mode LMI
        is the congruence of the estimator's by W^-1, so it holds exactly
        when the estimator's does and P, Y (:meth:`solution`) are the same
        certificate; the gain bound is imposed on P and Y themselves. Only
        the strictness margin ``lmi_margin`` is then taken in W's coordinates.
        None solves in the estimator's coordinates (W = I).
        """
        import cvxpy as cp  # imported lazily: cvxpy is slow to import

        nx, p = data.n_xi, data.C1.shape[0]
        eps = options.lmi_margin
        W = None if coordinates is None else np.asarray(coordinates, dtype=float)
        self.coordinates = W
        self.P_w = cp.Variable((nx, nx), symmetric=True, name="P")
        self.Y1_w = cp.Variable((nx, p), name="Y1")
        self.Y2_w = cp.Variable((nx, p), name="Y2")
        self.P = self.P_w if W is None else _symmetric(W.T @ self.P_w @ W)
        self.Y1 = self.Y1_w if W is None else W.T @ self.Y1_w
        self.Y2 = self.Y2_w if W is None else W.T @ self.Y2_w
        fixed_gamma = options.objective == "min_gain"
        feasibility = feasibility and not fixed_gamma
        self.gamma = cp.Parameter(nonneg=True, value=options.gamma) if fixed_gamma else cp.Variable(name="gamma")
        bounded = fixed_gamma or options.gain_bound is not None
        self.kappa = cp.Parameter(nonneg=True, value=options.gain_bound or 1.0)
        constraints = []
        self.lmi_size = 0
        if bounded:
            # ||P^-1 Y|| <= ||Y|| / p0 <= kappa with P >= p0 I (p0 a variable)
            p0 = cp.Variable(name="p0")
            constraints += [self.P >> p0 * np.eye(nx), p0 >= eps]
            for Y in (self.Y1, self.Y2):
                constraints.append(cp.bmat([[self.kappa * p0 * np.eye(nx), Y],
                                            [Y.T, self.kappa * p0 * np.eye(p)]]) >> 0)
                self.lmi_size += nx + p
        else:
            constraints.append(self.P >> eps * np.eye(nx))
        self.lmi_size += nx
        decay, disk = options.solver_pole_region()
        if feasibility and decay is None:
            # the bounded-real LMI left out holds M + M^H < 0 (stability): keep it as the decay LMI at rate 0, or
            # a problem without a decay rate would ask nothing of the poles but the disk, which holds unstable ones
            decay = 0.0
        solved = data if W is None else transformed_data(data, W)
        for lam in vertices:
            for name, lmi in mode_lmis(self.P_w, self.Y1_w, self.Y2_w, self.gamma, solved, lam, decay,
                                       disk).items():
                if feasibility and name == "hinf":
                    continue
                constraints.append(0.5 * (lmi + lmi.T) << -eps * np.eye(lmi.shape[0]))
                self.lmi_size += lmi.shape[0]
        objective = cp.Minimize(0) if fixed_gamma or feasibility else cp.Minimize(self.gamma)
        self.problem = cp.Problem(objective, constraints)
        self.options = options
        self.solve_time = 0.0
        self.n_solves = 0

    def solve(self) -> str:
        """Solve once; returns the cvxpy status (solver failures count as 'solver_error')."""
        import cvxpy as cp

        start = time.perf_counter()
        try:
            with warnings.catch_warnings():  # inaccuracy is judged by verification, not by cvxpy
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                _solve(self.problem, self.options)
            status = self.problem.status
        except cp.error.SolverError:  # cvxpy's text only advises "Try another solver": the message says more
            status = "solver_error"
        self.solve_time += time.perf_counter() - start
        self.n_solves += 1
        return status

    def solution(self):
        """(P, Y1, Y2, gamma) of the last solve, or None."""
        if self.P_w.value is None or self.Y1_w.value is None:
            return None
        gamma = float(self.gamma.value)
        if self.coordinates is None:
            return self.P_w.value, self.Y1_w.value, self.Y2_w.value, gamma
        W = self.coordinates
        return _symmetric(W.T @ self.P_w.value @ W), W.T @ self.Y1_w.value, W.T @ self.Y2_w.value, gamma


def _symmetric(P):
    """The symmetric part of P (a cvxpy expression or an array): W^T P_w W is symmetric, but neither cvxpy nor
    rounding keeps it exactly so."""
    return 0.5 * (P + P.T)


def _solve(problem, options: DesignOptions) -> None:
    """``problem.solve`` with the options' solver; a setting the solver rejects is a DesignError naming it.

    A Ctrl-C during the solve is a KeyboardInterrupt, whichever the solver: SCS takes SIGINT itself while it
    iterates and ends with its status ``SIGINT``, a solver failure to cvxpy (:func:`_interruptible_scs`).
    """
    solver = _interruptible_scs() if options.solver == "SCS" else options.solver
    try:
        problem.solve(solver=solver, **options.solver_kwargs())
    except TypeError as exc:
        if not options.solver_options:
            raise
        raise DesignError(f"solver_options {', '.join(options.solver_options)}: {options.solver} refused "
                          f"a setting ({exc})") from None


@functools.cache
def _interruptible_scs():
    """cvxpy's SCS, but a solve that SCS ended on a Ctrl-C raises KeyboardInterrupt (one instance, so that cvxpy
    keeps the problem's compiled form between solves, as it does for a solver given by name).

    SCS replaces the SIGINT handler while it iterates and ends early with status ``scs.SIGINT``, which cvxpy
    reports as a solver failure: the design went on to its other attempts and ended as they did (with gains,
    or ``no gains found ... the failure is numerical``) instead of stopping, and each further SCS solve took
    the next Ctrl-C the same way. The name differs from ``"SCS"``, as cvxpy requires of a solver given as an
    instance; the solve is SCS's own.
    """
    import scs
    from cvxpy.reductions.solvers.conic_solvers.scs_conif import SCS

    class InterruptibleSCS(SCS):
        def name(self):
            return "SCS (stops on Ctrl-C)"

        def solve_via_data(self, data, warm_start, verbose, solver_opts, solver_cache=None):
            results = super().solve_via_data(data, warm_start, verbose, solver_opts, solver_cache)
            if results["info"]["status_val"] == scs.SIGINT:
                raise KeyboardInterrupt
            return results

    return InterruptibleSCS()


def _target_region(target, options: DesignOptions) -> tuple[SpectrumRegion, Topology | None]:
    """The region a design certifies, and the graph it is also verified on (None for a region).

    A pair of real numbers ``(lo, hi)`` is the interval :meth:`SpectrumRegion.interval` (of L + G with
    ``options.pinned``, as a graph's region is).
    """
    if isinstance(target, Topology):
        check_graph(target, options.pinned)
        return SpectrumRegion.from_topology(target, pinned=options.pinned), target
    if isinstance(target, SpectrumRegion):
        return target, None
    if isinstance(target, (tuple, list)) and len(target) == 2 \
            and all(isinstance(end, numbers.Real) and not isinstance(end, bool) for end in target):
        return SpectrumRegion.interval(*target, pinned=options.pinned), None
    raise DesignError("region_or_topology must be a Topology, a SpectrumRegion or an interval (lo, hi) of real "
                      f"eigenvalues, got {type(target).__name__} {_short_repr(target)}")


def _short_repr(value, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (an error message names what it was given, not all of it)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _check_inputs(model, options) -> DesignOptions:
    """Type checks of a design's model and options; the options to use."""
    require_model(model)
    if options is None:
        return DesignOptions()
    if not isinstance(options, DesignOptions):
        raise DesignError(f"options must be a DesignOptions (e.g. DesignOptions(rho1=1.0)), "
                          f"got {type(options).__name__}")
    return options


def synthesize_gains(model: LinearModel, region_or_topology, options: DesignOptions | None = None
                     ) -> DesignResult:
    """Design K1..K4 for every graph whose spectrum lies in a region, and verify them.

    Parameters
    ----------
    model : LinearModel
    region_or_topology : SpectrumRegion, Topology or (lo, hi)
        A pair of real numbers is the interval ``SpectrumRegion.interval(lo, hi)``
        (of L + G if ``options.pinned``). A graph is turned into its certified region
        (:meth:`SpectrumRegion.from_topology`, pinned if ``options.pinned``)
        after checking that every follower is reachable from the leader; the
        design is then also verified at the graph's actual eigenvalues.
    options : DesignOptions

    Returns
    -------
    DesignResult

    Raises
    ------
    UndetectableModelError
        (A1, C1) is not detectable (the message says why).
    TopologyError
        A follower cannot receive the leader's information.
    InfeasibleDesignError
        No gains satisfy the requested gamma / pole region / gain bound.
    UnverifiedDesignError
        The solver's answer fails the independent checks.

    Warns
    -----
    MuScaleWarning
        mu is not given (the paper's 1.2 is used), the gains reach the gain
        bound, and mu ||F||^2 is far above the paper model's 88.2: a smaller
        mu would give a smaller gamma under the same bound.

    Notes
    -----
    A design that fails, or whose gains fail verification, is solved again
    in the mu-free coordinates [e_x; e_f] (the same LMIs after a congruence,
    docs/design.md section 4): min_gamma's SDP, or min_gain's whole
    bisection of the gain bound; ``info.messages`` says so.

    Examples
    --------
    >>> from wingwatch.presets import paper_model
    >>> from wingwatch.topology import Topology
    >>> result = synthesize_gains(paper_model(), Topology.paper_both_way())
    >>> result.info.verification.ok, result.gamma < 0.5
    (True, True)
    """
    start = time.perf_counter()
    options = _check_inputs(model, options)
    region, topology = _target_region(region_or_topology, options)
    outputs = reduce_outputs(model, options.reduce_outputs)
    data, base = error_data(model, options, outputs.T)
    messages = check_detectable(model)
    if outputs.reduced:
        messages.append(outputs.message)
    attempt = _solve_design(data, model, outputs, topology, region, options, messages)
    gain_bound = options.gain_bound
    if options.objective == "min_gain":
        if attempt.gain_bound is None:
            raise InfeasibleDesignError(_min_gain_infeasible_message(attempt, options, model))
        gain_bound = attempt.gain_bound
        messages.append(f"smallest gain bound on {GAIN_BOUND_SURROGATE} keeping gamma = {number(options.gamma)}: "
                        f"{bound_number(gain_bound)} (bisection to 2 %{_cap_text(options)})")
    other_solver = None if options.objective != "min_gamma" else (
        lambda: _other_solver_text(data, model, outputs, topology, region, options))
    if attempt.estimator is None:
        raise InfeasibleDesignError(_infeasible_message(attempt, region, options, model, data, other_solver))
    if not attempt.ok:
        raise UnverifiedDesignError(_unverified_message(attempt, region, options, model, data, other_solver),
                                    attempt.verification)
    problem, status, estimator, verification = attempt.problem, attempt.status, attempt.estimator, attempt.verification
    P, solver_gamma = attempt.P, attempt.solver_gamma
    _warn_mu_scale(model, options, verification)
    gamma = verification.gamma
    info = DesignInfo(P=P, solver=options.solver, status=status, solve_time=problem.solve_time,
                      total_time=time.perf_counter() - start, n_solves=problem.n_solves,
                      solver_gamma=solver_gamma, region=region, options=options, outputs=outputs,
                      messages=messages, verification=verification, lmi_size=problem.lmi_size,
                      gain_bound=gain_bound)
    return DesignResult(estimator.gains, gamma, info, estimator)


@dataclass
class _Attempt:
    """One solve of a design and its check: ``estimator`` (and ``verification``, ``P``) None without a solution.

    ``retry``: what the same solve did in the mu-free coordinates when it was retried there and failed too.
    ``gain_bound``: for objective min_gain, the smallest gain bound its bisection found (None: none within the cap).
    ``at_the_cap``: for objective min_gain whose fixed-gamma SDPs failed numerically, min_gamma's design at the
    cap (:func:`_min_gain_through_min_gamma`), for the message when it does not keep gamma either.
    """

    problem: _Problem
    status: str
    estimator: IntermediateEstimator | None = None
    verification: Verification | None = None
    P: np.ndarray | None = None
    solver_gamma: float | None = None
    retry: str = ""
    gain_bound: float | None = None
    at_the_cap: "_Attempt | None" = None

    @property
    def ok(self) -> bool:
        """Verified gains were found."""
        return self.verification is not None and self.verification.ok

    @property
    def failed_numerically(self) -> bool:
        """The solver failed numerically (no status that says feasible or not), and so did its retry if any."""
        return self.status == "solver_error" and self.retry in ("", "failed (status: solver_error)")

    def outcome(self) -> str:
        """What the solve did, for a message: "failed (status: ...)" or "returned gains that fail verification"."""
        if self.estimator is None:
            return f"failed (status: {self.status})"
        return f"returned gains that fail verification (status: {self.status})"

    def statuses(self) -> str:
        """The status, with the retry's outcome in the mu-free coordinates if there was one."""
        return self.status + (f"; in the mu-free coordinates it {self.retry}" if self.retry else "")


def _check_attempt(problem: _Problem, status: str, model, outputs, topology, region, options) -> _Attempt:
    """The attempt of a solve: its gains verified (:func:`_verify`, the gain bound too), if it found any."""
    solution = problem.solution()
    if solution is None or not status.startswith("optimal"):
        return _Attempt(problem, status)
    P, Y1, Y2, solver_gamma = solution
    estimator = _estimator(model, outputs, options, P, Y1, Y2)
    verification = _verify(estimator, topology, region, P, options)
    _check_gain_bound(verification, options)
    return _Attempt(problem, status, estimator, verification, P, solver_gamma)


def _check_gain_bound(verification: Verification, options: DesignOptions) -> None:
    """Fail the verification of a min_gamma design whose gains exceed its gain bound.

    The LMIs bound the gains' norms by the bound, but a first-order solver's residuals can break that
    (SCS: |[K1; K3]| = 1033 under a bound of 200 on a badly scaled model) while P still certifies them.
    """
    if options.objective != "min_gamma" or options.gain_bound is None:
        return
    norms = verification.gain_norms
    over = [f"{label} = {number(norms[key], '.4g')}" for key, label in (("Kbar1", "|[K1; K3]|"),
                                                                          ("Kbar2", "|[K2; K4]|"))
            if norms[key] > options.gain_bound * (1 + 1e-3)]
    if over:
        verification.failures.append(f"{' and '.join(over)} exceed{'s' if len(over) == 1 else ''} the gain bound "
                                     f"{number(options.gain_bound)}")
        verification.ok = False


def _solve_design(data: ErrorData, model, outputs, topology, region, options, messages: list) -> _Attempt:
    """Solve the design in the estimator's coordinates xi, and if that fails, in the mu-free ones zeta = T xi.

    For either objective (:func:`_attempt_in`: min_gamma's one SDP, min_gain's bisection of the gain bound).
    The second solve is the same LMIs after a congruence (:class:`_Problem` ``coordinates``), so its P and
    gains are a certificate of the same problem; it only spares the solver A1's mu^2 F^T A F terms, which
    make it fail numerically when mu ||F||^2 is large (docs/design.md section 4). A note in ``messages``
    says when it was needed. Returns the attempt that succeeded, or the first, with the retry's outcome.
    """
    first = _attempt_in(None, data, model, outputs, topology, region, options)
    if first.ok:
        return first
    second = _attempt_in(mu_free_coordinates(model, options.mu), data, model, outputs, topology, region, options)
    if not second.ok:
        first.retry = second.outcome()
        _add_solves(first, [second])
        if options.objective == "min_gain" and options.gain_bound is not None and first.failed_numerically:
            return _min_gain_through_min_gamma(first, data, model, outputs, topology, region, options, messages)
        return first
    _add_solves(second, [first])
    messages.append(f"{options.solver} {first.outcome()} in the estimator's coordinates; these gains were "
                    "solved for in the mu-free coordinates [e_x; e_f] = [[I, 0], [mu F^T, I]] xi (the same LMIs "
                    "after a congruence, so the same certificate, verified as always)")
    return second


def _add_solves(attempt: _Attempt, others: list[_Attempt]) -> None:
    """Count the solver time and solves of the ``others`` in ``attempt``'s (the one a result reports)."""
    for other in others:
        attempt.problem.solve_time += other.problem.solve_time
        attempt.problem.n_solves += other.problem.n_solves


def _min_gain_through_min_gamma(failed: _Attempt, data: ErrorData, model, outputs, topology, region,
                                options: DesignOptions, messages: list) -> _Attempt:
    """min_gain's bisection of the gain bound, each bound judged by min_gamma's SDP under it: the bound keeps
    gamma when the smallest gamma certified under it (verified, either coordinates: :func:`_solve_design`) is at
    most the fixed one. Returns the gains of the smallest such bound, verified at the fixed gamma, else
    ``failed`` with min_gamma's design at the cap (``at_the_cap``) for the message.

    Made when the fixed-gamma SDPs failed numerically at the cap in both coordinates: their feasibility
    problems (no objective) are the hardest for an interior-point solver near the edge of the feasible set,
    and min_gamma's optimisation of the same LMIs solves where they fail (the lateral model at mu = 3,
    docs/design.md section 4). Feasibility is still monotone in the bound, so the bisection is valid; a bound
    at which min_gamma fails numerically counts as not keeping gamma, so the bound found may be above the
    smallest, never below a verified one.
    """
    designs: dict[float, _Attempt] = {}

    def keeps_gamma(kappa: float) -> bool:
        design = _solve_design(data, model, outputs, topology, region,
                               replace(options, objective="min_gamma", gamma=None, gain_bound=kappa), [])
        designs[kappa] = design
        return design.ok and design.verification.gamma <= options.gamma * (1 + 1e-6)

    bound = _bisected(keeps_gamma, options.gain_bound)
    _add_solves(failed, designs.values())
    if bound is None:
        failed.at_the_cap = designs[options.gain_bound]
        return failed
    found = designs[bound]
    attempt = _check_attempt(found.problem, found.status, model, outputs, topology, region, options)
    attempt.gain_bound = bound
    attempt.problem.solve_time, attempt.problem.n_solves = failed.problem.solve_time, failed.problem.n_solves
    messages.append(f"{options.solver} failed numerically on the fixed-gamma LMIs of this search in both "
                    "coordinates; each gain bound was judged by minimising gamma under it (objective "
                    "'min_gamma', the same LMIs), which it solves here, and kept if that gamma is at most "
                    f"{number(options.gamma)}")
    return attempt


def _attempt_in(coordinates, data: ErrorData, model, outputs, topology, region, options) -> _Attempt:
    """The design solved in ``coordinates`` (None: the estimator's; see :class:`_Problem`) and checked.

    min_gamma solves its SDP once; min_gain bisects the gain bound at its fixed gamma
    (:func:`_bisect_gain_bound`), and without a bound found within the cap the attempt has no gains.
    """
    problem = _Problem(data, region.vertices, options, coordinates=coordinates)
    if options.objective != "min_gain":
        return _check_attempt(problem, problem.solve(), model, outputs, topology, region, options)
    status, bound = _bisect_gain_bound(problem, model, outputs, options, region)
    if bound is None:
        return _Attempt(problem, status)
    attempt = _check_attempt(problem, status, model, outputs, topology, region, options)
    attempt.gain_bound = bound
    return attempt


def _estimator(model, outputs, options, P, Y1, Y2) -> IntermediateEstimator:
    """Gains Kb = P^-1 Y mapped back to all p outputs (K = K_r T); Kb2 = 0 for rho2 = 0, where Y2 enters no LMI
    but the gain bound's (the decentralised estimator does not use it)."""
    Kbar1 = np.linalg.solve(P, Y1) @ outputs.T
    Kbar2 = np.zeros_like(Kbar1) if options.rho2 == 0 else np.linalg.solve(P, Y2) @ outputs.T
    gains = EstimatorGains.from_stacked(Kbar1, Kbar2, model.n_states, rho1=options.rho1,
                                        rho2=options.rho2, mu=options.mu)
    return IntermediateEstimator(model, gains)


def _verify(estimator, topology, region, P, options) -> Verification:
    """Verify with gamma recomputed from P (never the solver's number)."""
    decay, disk = options.pole_region()
    bounds = _bounds(estimator, P, region, disk)
    gamma = bounds["gamma"] * (1 + 1e-9) if bounds["lyapunov"] else None
    if options.objective == "min_gain":
        gamma = options.gamma
    target = topology if topology is not None else region
    return verify_gains(estimator, target, gamma, options.pinned, P=P, region=region,
                        decay_rate=decay, disk=disk, sweep_points=options.sweep_points)


def _bounds(estimator, P, region, disk) -> dict:
    return certified_bounds(P, [estimator.mode_matrix(v) for v in region.vertices], estimator.E1,
                            estimator.Cf, disk[0] if disk else 0.0)


def _bisect_gain_bound(problem: _Problem, model, outputs, options, region) -> tuple[str, float | None]:
    """Smallest gain bound (to 2 %) for which the LMIs hold at the fixed gamma; (final status, bound).

    ``options.gain_bound`` caps the search: the bisection looks below it,
    and at a cap at which even the LMIs fail the bound is None (the gains
    never exceed the bound the user asked for;
    :func:`_min_gain_infeasible_message` says why). Without a cap the search
    brackets the bound by factors of 4 from 1, up to :data:`_MAX_GAIN_BOUND`
    (None beyond). Feasibility is monotone in the bound (a larger one only
    relaxes the LMIs), which is what makes bisection valid.
    """
    statuses = []  # of the solves made, for a message when none is feasible

    def feasible(kappa: float) -> bool:
        problem.kappa.value = kappa
        status = problem.solve()
        statuses.append(status)
        sol = problem.solution()
        if sol is None or not status.startswith("optimal"):
            return False
        bounds = _bounds(_estimator(model, outputs, options, *sol[:3]), sol[0], region, None)
        return bounds["lyapunov"] and bounds["gamma"] <= options.gamma * (1 + 1e-6)

    bound = _bisected(feasible, options.gain_bound)
    if bound is None:
        return statuses[-1], None
    problem.kappa.value = bound
    return problem.solve(), bound


def _bisected(feasible, cap: float | None) -> float | None:
    """The smallest gain bound, to 2 %, at which ``feasible(bound)`` holds (monotone: true above some bound),
    looking below ``cap``; None when it fails at the cap. Without a cap it brackets the bound by factors of 4
    from 1, up to :data:`_MAX_GAIN_BOUND` (None beyond); it resolves no bound below :data:`_MIN_GAIN_BOUND`."""
    if cap is not None:
        lo, hi = 0.0, float(cap)
        if not feasible(hi):
            return None
    else:
        lo, hi = 0.0, 1.0
        while not feasible(hi):
            lo, hi = hi, 4.0 * hi
            if hi > _MAX_GAIN_BOUND:
                return None
    while hi - lo > 0.02 * hi and hi > _MIN_GAIN_BOUND:
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    return hi


def _min_gain_infeasible_message(attempt: _Attempt, options: DesignOptions, model: LinearModel) -> str:
    """Why objective min_gain found no gain bound keeping its gamma (in either coordinates), and what to change.

    Infeasible LMIs at the largest bound tried say that gamma cannot be certified; a solver that only failed
    numerically there (in both coordinates) shows nothing of the kind, and the message says so.
    """
    gamma = number(options.gamma)
    if attempt.at_the_cap is not None:
        message = _through_min_gamma_message(attempt.at_the_cap, options)
    elif attempt.failed_numerically:
        bound = (f"any gain bound up to {number(_MAX_GAIN_BOUND)}" if options.gain_bound is None else
                 f"gain bound {number(options.gain_bound)}, the cap of the search for the smallest gain bound")
        message = (f"{options.solver} failed numerically on the LMIs of gamma = {gamma} with the requested pole "
                   f"region within {bound} ({options.solver} status: {attempt.statuses()}), which does not show "
                   "that no gains exist: objective 'min_gamma' (the smallest gamma under the gain bound) may solve "
                   "where this search does not, or ask for a larger gamma")
    elif options.gain_bound is None:
        message = (f"gamma = {gamma} cannot be certified with the requested pole region for any gain bound up to "
                   f"{number(_MAX_GAIN_BOUND)}; ask for a larger gamma (objective 'min_gamma' gives the smallest one)")
    else:
        message = (f"gamma = {gamma} cannot be certified with the requested pole region within gain bound "
                   f"{number(options.gain_bound)}, the cap of the search for the smallest gain bound (gain_bound; it "
                   f"caps the LMI surrogate {GAIN_BOUND_SURROGATE} of the gains' norms, so gains within it may exist "
                   "that the LMIs cannot certify): raise gain_bound, disable it for an uncapped search, or ask for a "
                   "larger gamma")
    return message + _sentence(_mu_advice(model, options), "; or change mu: ")


def _through_min_gamma_message(at_the_cap: _Attempt, options: DesignOptions) -> str:
    """Why min_gain found no bound when its fixed-gamma SDPs failed numerically and min_gamma's judged the bounds
    (:func:`_min_gain_through_min_gamma`): gamma below the smallest min_gamma certifies at the cap, or min_gamma
    failing there too."""
    gamma, cap = number(options.gamma), number(options.gain_bound)
    why = (f"{options.solver} failed numerically on the fixed-gamma LMIs of this search in both coordinates, and "
           "minimising gamma under the bound (objective 'min_gamma', the same LMIs)")
    if at_the_cap.ok:
        best = at_the_cap.verification.gamma
        scale = 10.0 ** (2 - math.floor(math.log10(best)))  # three significant digits, rounded up: it keeps best
        return (f"gamma = {gamma} cannot be certified with the requested pole region within gain bound {cap}, the "
                f"cap of the search for the smallest gain bound: {why} certifies gamma = {number(best)} at best "
                f"under the cap (verified); ask for gamma >= {number(math.ceil(best * scale) / scale)}, or raise "
                "gain_bound")
    other = " or ".join(repr(name) for name in SOLVERS if name != options.solver)
    return (f"{options.solver} could not search for the smallest gain bound keeping gamma = {gamma} within gain "
            f"bound {cap}: {why} {at_the_cap.outcome()} at the cap too, in both coordinates, which does not show "
            f"that no gains exist: raise gain_bound, try solver {other}, or ask for a larger gamma")


def _cap_text(options: DesignOptions) -> str:
    """", cap <gain_bound>" or ", uncapped": the limit of objective min_gain's search for the gain bound."""
    return f", cap {number(options.gain_bound)}" if options.gain_bound is not None else ", uncapped"


def _options_text(options: DesignOptions, found_bound: float | None = None) -> str:
    """The option values a design used: weights, mu and the pole region and gain bound it asked for.

    ``found_bound``: the gain bound objective min_gain found, printed instead of its cap.
    """
    return (f"rho1 = {number(options.rho1)}, rho2 = {number(options.rho2)}, mu = {number(options.mu)}, "
            + ", ".join(_requirements(options, found_bound).values()))


def _requirements(options: DesignOptions, found_bound: float | None = None) -> dict[str, str]:
    """What the design asks for, by option name: decay rate, disk, gain bound and (min_gain) gamma.

    For objective min_gain with ``found_bound`` (the smallest bound found) the gain bound is that one,
    with the cap of the search: a design's gains never break the bound its report prints.
    """
    asks = {"decay_rate": f"decay rate {number(options.decay_rate)} 1/s"}
    if options.disk_radius:
        asks["disk_radius"] = f"poles within {number(options.disk_radius)} rad/s of {number(-options.disk_center)}"
    if options.objective == "min_gain" and found_bound is not None:
        asks["gain_bound"] = (f"gain bound {bound_number(found_bound)} on {GAIN_BOUND_SURROGATE} "
                              f"(the smallest found{_cap_text(options)})")
    elif options.gain_bound:
        asks["gain_bound"] = f"gain bound {number(options.gain_bound)}"
    if options.objective == "min_gain":
        asks["gamma"] = f"gamma = {number(options.gamma)}"
    return asks


def _infeasible_message(attempt: _Attempt, region: SpectrumRegion, options: DesignOptions, model: LinearModel,
                        data: ErrorData, other_solver=None) -> str:
    """Why no gains were returned, and what to change: the requirements that conflict, or (mu) rescale.

    ``other_solver``: a callable giving what the other solver does with the same LMIs
    (:func:`_other_solver_text`), called only when the failure is numerical.
    """
    status = attempt.status
    head = (f"no gains found for the {region.describe()} with " + ", ".join(_requirements(options).values())
            + f" ({options.solver} status: {attempt.statuses()}). ")
    mu_note = _mu_scaling_note(options, model, data)
    if status.startswith("solver_error") and mu_note:
        return head + f"{options.solver} failed numerically, which does not show that no gains exist: " + mu_note
    diagnosis = _diagnosis(data, region, options, certified=status == "infeasible",
                           model=model, other_solver=other_solver)
    if diagnosis:
        return head + diagnosis
    if status.startswith("solver_error"):
        return head + (f"{options.solver} failed numerically, which does not show that no gains exist. "
                       + _numerical_advice(model, options, other_solver))
    return head + ("Relax the pole region (smaller decay rate, larger disk) or the gain bound, or narrow the "
                   "spectrum region" + _sentence(_mu_advice(model, options), "; or "))


def _unverified_message(attempt: _Attempt, region: SpectrumRegion, options: DesignOptions, model: LinearModel,
                        data: ErrorData, other_solver=None) -> str:
    """Why the solver's gains were refused, with the option values used and what they probably cause."""
    retry = f" (in the mu-free coordinates it {attempt.retry})" if attempt.retry else ""
    message = (f"{options.solver} returned status '{attempt.status}'{retry}, but the gains fail verification: "
               + "; ".join(attempt.verification.failures) + f" (design options: {_options_text(options)})")
    mu_note = _mu_scaling_note(options, model, data)
    hint = mu_note or _diagnosis(data, region, options, certified=False, model=model, other_solver=other_solver)
    return message + (". " + hint if hint else "")


def _numerical_advice(model: LinearModel, options: DesignOptions, other_solver) -> str:
    """What to try after a numerical failure: what the other solver did here (never "try" it after it failed),
    then what changes the LMIs' conditioning: mu (a smaller one, named, when mu ||F||^2 is large), the gain
    bound, the model's units."""
    other = other_solver() if other_solver is not None else "Try the other solver"
    bound = f"raise the gain bound ({number(options.gain_bound)} here), or " if options.gain_bound else ""
    advice = _mu_advice(model, options)
    if advice:
        return other + ". Or change mu: " + advice + ". Or " + bound + "rescale the model (its units)"
    return (other + f". Or try another mu ({number(options.mu)} here: S = mu F^T sets the scale of the "
            "fault-estimate coordinates, and the conditioning of the LMIs with it; docs/design.md section 4), "
            + bound + "rescale the model (its units)")


def _sentence(text: str, joint: str) -> str:
    """``joint + text``, or "" for no text."""
    return joint + text if text else ""


def _other_solver_text(data: ErrorData, model, outputs, topology, region, options: DesignOptions) -> str:
    """What the solver not chosen does with the same min_gamma LMIs, in this call: its verified gamma, or how
    it failed too (so a message never advises a solver that has just failed)."""
    other = next(name for name in SOLVERS if name != options.solver)
    trial = replace(options, solver=other, solver_options={}, backoff=None)
    attempt = _solve_design(data, model, outputs, topology, region, trial, [])
    if attempt.ok:
        return (f"{other}, tried here, solves the same LMIs (gamma = {number(attempt.verification.gamma, '.4g')}, "
                f"verified): choose solver {other!r}")
    return f"{other}, tried here, fails too: it {attempt.outcome()}" + (
        f", and in the mu-free coordinates it {attempt.retry}" if attempt.retry else "")


def _mu_advice(model: LinearModel, options: DesignOptions) -> str:
    """A sentence proposing a smaller mu when mu ||F||^2 is far above the paper model's, or "".

    S = mu F^T scales the fault-estimate coordinates of eq. 16 by mu ||F||^2 (A1 holds mu F^T A F), and the
    gain bound caps K3, K4 in them; :data:`PAPER_MU_FAULT_SCALE` is the paper model's value at mu = 1.2.
    """
    fault_gain = float(np.linalg.norm(model.F, 2)) ** 2
    scale = options.mu * fault_gain
    if scale <= _MU_FAULT_SCALE_FACTOR * PAPER_MU_FAULT_SCALE:
        return ""
    return (f"mu ||F||^2 = {number(scale, '.3g')} here, against {number(PAPER_MU_FAULT_SCALE)} for the paper's "
            f"model at its mu = 1.2 (S = mu F^T sets the scale of the fault-estimate coordinates, in which the gain "
            f"bound caps K3 and K4; docs/design.md section 4): try a smaller mu, between "
            f"{number(PAPER_MU_FAULT_SCALE / fault_gain, '.2g')} (the paper's mu ||F||^2) and "
            f"1 / ||F||^2 = {number(1.0 / fault_gain, '.2g')}")


def _warn_mu_scale(model: LinearModel, options: DesignOptions, verification: Verification) -> None:
    """Warn (:class:`MuScaleWarning`) when the mu not given (1.2) leaves the gains at the gain bound on a model with a
    large F (:func:`_mu_advice`); a mu the user gave, even 1.2, is theirs to keep."""
    if options.mu_given or options.objective != "min_gamma" or options.gain_bound is None:
        return
    norms = verification.gain_norms
    if max(norms["Kbar1"], norms["Kbar2"]) < _ACTIVE_BOUND_FRACTION * options.gain_bound:
        return
    advice = _mu_advice(model, options)
    if advice:
        warnings.warn(f"the gain bound {number(options.gain_bound)} holds this design back at the default mu = 1.2 "
                      f"(|[K1; K3]| = {number(norms['Kbar1'], '.4g')}, |[K2; K4]| = {number(norms['Kbar2'], '.4g')})"
                      f": {advice}. Give mu (DesignOptions' mu, a scenario's estimator.mu, wingwatch design "
                      "--mu) to keep it without this warning",
                      MuScaleWarning, stacklevel=caller_stacklevel())


def _mu_scaling_note(options: DesignOptions, model: LinearModel, data: ErrorData) -> str:
    """A sentence naming mu when it scales the LMIs badly, or "".

    A1 of eq. 16 grows like mu^2 ||F||^2 while the mu-free
    [[A, F], [0, 0]] it is similar to keeps the model's scale; when A1 is
    far larger, the SDP's data span many orders of magnitude and the solver
    breaks down or returns gains that fail verification (``--mu 20`` and
    above on the paper's model). mu is a change of coordinates, so a smaller
    one is the remedy.
    """
    A_aug, _ = fault_augmented_pair(model)
    growth = float(np.linalg.norm(data.A1, 2)) / max(float(np.linalg.norm(A_aug, 2)), 1e-300)
    if growth <= _MU_SCALE_LIMIT:
        return ""
    return (f"mu = {number(options.mu)} makes ||A1|| (eq. 16, growing like mu^2 ||F||^2) {number(growth, '.3g')} "
            "times ||[[A, F], [0, 0]]||, too badly scaled for the SDP. Choose a smaller mu "
            "(a change of coordinates, docs/design.md section 4)")


def _diagnosis(data: ErrorData, region: SpectrumRegion, options: DesignOptions, certified: bool,
               model: LinearModel, other_solver=None) -> str:
    """Which requirements cannot hold together, found by feasibility problems; "" when none is to blame.

    An interior-point solver fails numerically near the edge of feasibility
    instead of certifying infeasibility (the paper's model: decay rate 5
    with gain bound 200, feasible up to about 4.9). Clarabel then solves the
    problem without gamma (:class:`_Problem` with ``feasibility``) with all
    requirements, and with each one dropped in turn: those whose drop makes
    it feasible conflict. A conflicting decay rate is bisected for the
    largest one found feasible with the rest unchanged. Only for objective
    min_gamma (min_gain bisects its gain bound itself). The verdict is on the
    LMIs, which are sufficient conditions (one P for every requirement and
    mode; the gain bound on :data:`GAIN_BOUND_SURROGATE`), not on the
    requirements themselves: gains meeting them may exist that the LMIs
    cannot certify, and the text says so.
    """
    if options.objective != "min_gamma":
        return ""
    trial = options if options.solver == "CLARABEL" else replace(options, solver="CLARABEL", solver_options={})
    coordinates = mu_free_coordinates(model, options.mu)
    if _feasible(data, region, trial, coordinates):
        return (f"{trial.solver} finds gains that meet these requirements (a feasibility problem without "
                "gamma), so the failure is numerical, in the search for the smallest gamma. "
                + _numerical_advice(model, options, other_solver))
    dropped = {"decay_rate": 0.0, "disk_radius": None, "gain_bound": None}
    asks = _requirements(options)
    conflicting = [name for name in asks
                   if _feasible(data, region, replace(trial, **{name: dropped[name]}), coordinates)]
    if not conflicting:
        return ""
    verdict = f"have no solution ({trial.solver} certifies it)" if certified else "probably have no solution"
    together = " and ".join(asks[name] for name in conflicting)
    text = (f"The design LMIs {verdict} with {together} together, and {trial.solver} solves them when any one "
            "of these is dropped" if len(conflicting) > 1 else
            f"The design LMIs {verdict} with {together}, and {trial.solver} solves them without it")
    if "decay_rate" in conflicting:
        largest, above = _largest_decay_rate(data, region, trial, coordinates)
        text += (f"; with the rest unchanged they certify gains up to decay rate {number(largest, '.3g')} 1/s"
                 if largest > 0 else
                 f"; with the rest unchanged they certify stable gains (decay rate 0), but none found with decay "
                 f"rate {number(above, '.3g')} 1/s or more")
    text += (". The LMIs are sufficient conditions (one Lyapunov matrix P for every requirement and mode), so "
             "this does not show that no gains meet the requirements, only that these LMIs cannot certify any")
    if "gain_bound" not in conflicting:
        return text + ". Relax one of them"
    return text + (f". The gain bound caps {GAIN_BOUND_SURROGATE}, for Y = P [K1; K3] and P [K2; K4], which is "
                   "at least the gains' norms |[K1; K3]| and |[K2; K4]|: gains within the bound may exist that "
                   "it cannot certify. Relax one of them (a larger gain_bound: the report prints the norms of "
                   "the gains found, often below it), or check gains of your own with verify_gains"
                   + _sentence(_mu_advice(model, options), ". Or keep them all and change mu: "))


def _feasible(data: ErrorData, region: SpectrumRegion, options: DesignOptions, coordinates: np.ndarray) -> bool:
    """True when the solver finds (status 'optimal') a point meeting the pole region and gain bound, in the
    estimator's coordinates or else in ``coordinates`` (the mu-free ones: the same LMIs, :class:`_Problem`)."""
    return any(_Problem(data, region.vertices, options, feasibility=True, coordinates=W).solve() == "optimal"
               for W in (None, coordinates))


def _largest_decay_rate(data: ErrorData, region: SpectrumRegion, options: DesignOptions,
                        coordinates: np.ndarray) -> tuple[float, float]:
    """(lo, hi): the largest decay rate below ``options.decay_rate`` found feasible with the rest unchanged, and
    the smallest found infeasible (bisection to :data:`_DECAY_BISECTION_TOL` of hi).

    The caller has found decay rate 0 (stability alone) feasible. The bisection stops after
    :data:`_DECAY_BISECTION_STEPS` halvings: while no rate above 0 is feasible, lo stays 0 and the relative
    precision is never reached (hi halved down to the smallest float, one SDP per halving: the paper's model
    under gain bound 1e-3 ran for minutes), and lo is then 0.
    """
    lo, hi = 0.0, options.decay_rate
    for _ in range(_DECAY_BISECTION_STEPS):
        if hi - lo <= _DECAY_BISECTION_TOL * hi:
            break
        mid = 0.5 * (lo + hi)
        if _feasible(data, region, replace(options, decay_rate=mid), coordinates):
            lo = mid
        else:
            hi = mid
    return lo, hi


def centralized_design(model: LinearModel, topology: Topology, options: DesignOptions | None = None
                       ) -> dict:
    """Baseline for benchmarks: one LMI on the whole N-agent error system (eq. 14).

    With the block-diagonal Lyapunov matrix I_N kron P, the bounded-real and
    pole-region LMIs of the stacked system are linear in (P, Y1, Y2); their
    size grows as N (n + q + r + 2q). For an undirected graph they are
    equivalent to the two-corner LMI (the stacked system is orthogonally
    similar to the block-diagonal one with blocks at each eigenvalue), so
    both must give the same gamma: a cross-check of the decoupling. This
    returns ``{"gamma", "solve_time", "status", "P", "Y1", "Y2"}`` without
    verification; use :func:`synthesize_gains` for designs.
    """
    import cvxpy as cp

    options = _check_inputs(model, options)
    if not isinstance(topology, Topology):
        raise DesignError(f"topology must be a Topology, got {type(topology).__name__}")
    outputs = reduce_outputs(model, options.reduce_outputs)
    data, _ = error_data(model, options, outputs.T)
    L = topology.pinned_laplacian() if options.pinned else topology.laplacian()
    N, nx, p = L.shape[0], data.n_xi, data.C1.shape[0]
    nw, nz = data.E1.shape[1], data.Cf.shape[0]
    eps, I_N = options.lmi_margin, np.eye(N)
    P = cp.Variable((nx, nx), symmetric=True)
    Y1, Y2, gamma = cp.Variable((nx, p)), cp.Variable((nx, p)), cp.Variable()
    PA = cp.kron(I_N, P @ data.A1 - data.rho1 * Y1 @ data.C1) - cp.kron(L, data.rho2 * Y2 @ data.C1)
    Pb = cp.kron(I_N, P)
    He = PA + PA.T
    E, Cf = np.kron(I_N, data.E1), np.kron(I_N, data.Cf)
    brl = cp.bmat([[He, Pb @ E, Cf.T], [E.T @ Pb, -gamma * np.eye(N * nw), np.zeros((N * nw, N * nz))],
                   [Cf, np.zeros((N * nz, N * nw)), -gamma * np.eye(N * nz)]])
    constraints = [0.5 * (brl + brl.T) << -eps * np.eye(brl.shape[0])]
    if options.decay_rate > 0:
        lmi = He + 2 * options.decay_rate * Pb
        constraints.append(0.5 * (lmi + lmi.T) << -eps * np.eye(N * nx))
    if options.disk_radius:
        c, r = options.disk_center, options.disk_radius
        lmi = cp.bmat([[-r * Pb, c * Pb + PA.T], [c * Pb + PA, -r * Pb]])
        constraints.append(0.5 * (lmi + lmi.T) << -eps * np.eye(2 * N * nx))
    if options.gain_bound:
        p0 = cp.Variable()
        constraints += [P >> p0 * np.eye(nx), p0 >= eps]
        for Y in (Y1, Y2):
            constraints.append(cp.bmat([[options.gain_bound * p0 * np.eye(nx), Y],
                                        [Y.T, options.gain_bound * p0 * np.eye(p)]]) >> 0)
    else:
        constraints.append(P >> eps * np.eye(nx))
    problem = cp.Problem(cp.Minimize(gamma), constraints)
    start = time.perf_counter()
    _solve(problem, options)
    return {"gamma": None if gamma.value is None else float(gamma.value),
            "solve_time": time.perf_counter() - start, "status": problem.status,
            "P": P.value, "Y1": Y1.value, "Y2": Y2.value}
