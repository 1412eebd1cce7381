"""Side-by-side comparison of estimator designs (for example the paper's and ours).

For each design: the error-system poles at the graph's eigenvalues, the
H-infinity norm from w = [d; df/dt] to the fault estimation error, the DC
gain from the disturbance, and the transient of the fault estimate after a
unit step fault, computed from the error system itself with matrix
exponentials (independent of the simulator).

A step fault f = f0 1(t) is an impulse f0 delta(t) in df/dt, so with zero
initial error the error state jumps to xi(0+) = E1[:, r + c] f0 (fault channel
c) and then decays freely; the estimate is fhat = f - Cf xi.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg

from wingwatch.design.verify import verify_gains
from wingwatch.errors import DesignError
from wingwatch.estimator import ErrorSystem, IntermediateEstimator
from wingwatch.formatting import complex_number, number, numbered
from wingwatch.topology import Topology

__all__ = ["StepMetrics", "fault_step_response", "DesignSummary", "DesignComparison", "compare_designs"]

#: Largest formation for which the step response uses the full stacked system.
STACKED_STEP_LIMIT = 64
#: Settling band, as a fraction of the fault step.
SETTLING_BAND = 0.02


@dataclass(frozen=True)
class StepMetrics:
    """Transient of the fault estimate after a unit step fault at t = 0, worst over where the fault may be.

    The fault is placed at each agent in turn (or along each graph mode); ``estimate`` and
    ``settling_time`` are the slowest-settling case's, and ``overshoot`` and ``crosstalk`` are each the
    largest over all cases, which need not be that one: a design comparison states its worst case.

    Attributes
    ----------
    time : ndarray (s)
    estimate : ndarray
        fhat(t) of the faulty agent (or mode) that settles slowest, per unit fault.
    overshoot : float
        Largest max(fhat) - 1 of the faulty agent (or mode) over all cases, in percent of the step (0 when
        fhat never exceeds it).
    settling_time : float
        Last time |fhat - 1| exceeds 2 % (s), of the slowest case.
    crosstalk : float
        Largest |fhat_j| of a fault-free agent j over all fault locations, per unit fault (0 when the
        response was computed per mode).
    where : str
        Which agent / mode settles slowest, and over which cases overshoot and crosstalk are the worst.
    """

    time: np.ndarray
    estimate: np.ndarray
    overshoot: float
    settling_time: float
    crosstalk: float
    where: str


def _horizon(A: np.ndarray, n_steps: int) -> np.ndarray:
    sigma = float(np.max(np.linalg.eigvals(A).real))
    if sigma >= 0:
        raise DesignError("the error system is not Hurwitz: the fault estimate does not settle")
    return np.linspace(0.0, 12.0 / abs(sigma), n_steps + 1)


def _free_response(A: np.ndarray, x0: np.ndarray, times: np.ndarray) -> np.ndarray:
    """x(t_k) of x' = A x, x(0) = x0, on a uniform grid (one expm, then products)."""
    step = scipy.linalg.expm(A * (times[1] - times[0]))
    out = np.empty((times.size, x0.size), dtype=np.result_type(A, x0))
    out[0] = x0
    for k in range(1, times.size):
        out[k] = step @ out[k - 1]
    return out


def _metrics(times, estimate, crosstalk, where) -> StepMetrics:
    error = np.abs(estimate - 1.0)
    outside = np.nonzero(error > SETTLING_BAND)[0]
    settling = float(times[min(outside[-1] + 1, times.size - 1)]) if outside.size else 0.0
    overshoot = max(0.0, float(estimate.max()) - 1.0) * 100.0
    return StepMetrics(times, estimate, overshoot, settling, crosstalk, where)


def _worst_case(cases: list[StepMetrics], over: str, figures: str = "overshoot and crosstalk") -> StepMetrics:
    """The slowest-settling case, with the largest overshoot and crosstalk of all ``cases``; ``over`` names the
    cases ("the 4 agents where the fault may be") and ``figures`` the worst-case ones, in ``where``."""
    slowest = max(cases, key=lambda m: m.settling_time)
    if len(cases) == 1:
        return slowest
    return replace(slowest, overshoot=max(m.overshoot for m in cases), crosstalk=max(m.crosstalk for m in cases),
                   where=f"{slowest.where} settles slowest; {figures} the worst over {over}")


def fault_step_response(estimator: IntermediateEstimator, target, pinned: bool = False,
                        channel: int = 0, n_steps: int = 4000) -> StepMetrics:
    """Fault-estimate transient after a unit step in fault channel ``channel``, worst over the fault's location.

    With a :class:`Topology` of at most ``STACKED_STEP_LIMIT`` agents, the
    full stacked error system (eq. 14) is used and the fault is placed at each
    agent in turn; the slowest-settling agent's estimate and settling time are
    reported, with the largest overshoot and the largest spurious estimate at
    the other agents (crosstalk) over all the agents. Otherwise (eigenvalues,
    or a large graph) each graph mode is simulated alone: a fault pattern along
    that mode's eigenvector; the slowest mode and the largest overshoot of any
    mode are reported.
    """
    q, r = estimator.model.n_faults, estimator.model.n_disturbances
    if not 0 <= channel < q:
        raise DesignError(f"fault channel {channel} does not exist: the model has {numbered(q, 'fault channel')} "
                          f"(q = {q})")
    jump = estimator.E1[:, r + channel]
    if isinstance(target, Topology) and target.n_agents <= STACKED_STEP_LIMIT:
        A, _, Cf = ErrorSystem(estimator, target, pinned=pinned).stacked_matrices()
        N, nxi = target.n_agents, estimator.A1.shape[0]
        times = _horizon(A, n_steps)
        cases = []
        for k in range(N):
            x0 = np.zeros(N * nxi)
            x0[k * nxi:(k + 1) * nxi] = jump
            ef = _free_response(A, x0, times) @ Cf.T  # (time, N q)
            fhat = -ef.reshape(times.size, N, q)[:, :, channel]
            fhat[:, k] += 1.0
            others = np.delete(fhat, k, axis=1)
            cases.append(_metrics(times, fhat[:, k], float(np.abs(others).max(initial=0.0)),
                                  f"the fault at agent {target.labels[k]}"))
        return _worst_case(cases, f"the {N} agents where the fault may be")
    values = target.laplacian_eigenvalues(pinned) if isinstance(target, Topology) else \
        np.asarray(target, dtype=complex).reshape(-1)
    cases = []
    for lam in np.unique(np.round(values, 9)):
        A = estimator.mode_matrix(lam)
        times = _horizon(A, n_steps)
        fhat = 1.0 - (_free_response(A, jump.astype(A.dtype), times) @ estimator.Cf.T)[:, channel].real
        cases.append(_metrics(times, fhat, 0.0, f"the mode lambda = {complex_number(complex(lam))}"))
    return _worst_case(cases, f"the {len(cases)} graph modes", "overshoot")


@dataclass(frozen=True)
class DesignSummary:
    """One design's figures in a comparison.

    ``hinf_norm`` is the formation's norm w -> e_f: the stacked system's where
    the verification computed it (a small directed graph, whose coupled norm
    can exceed every mode's), else the largest per-mode norm.
    ``dc_gain_disturbance`` is the worst mode's DC gain d -> e_f (the 2-norm of its q x r matrix);
    ``dc_gain_common`` the DC gain d -> e_f of a d common to every UAV (the
    default shared wind), which acts through the mode of lambda = 0 alone
    (:meth:`~wingwatch.estimator.ErrorSystem.common_mode_dc_gain`; NaN for
    the pinned L + G, which has no such mode).
    """

    name: str
    poles: dict
    spectral_abscissa: float
    fastest_pole: float
    hinf_norm: float
    dc_gain_disturbance: float
    dc_gain_common: float
    step: StepMetrics | None  # None where the error system is not Hurwitz
    gain_norm: float
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class DesignComparison:
    """Designs side by side; ``report()`` prints a table."""

    summaries: tuple[DesignSummary, ...]
    where: str

    def rows(self) -> list[tuple[str, list[str]]]:
        """The comparison's figures as (quantity with its unit, one formatted cell per design) rows.

        The one list of quantities both :meth:`report` and ``wingwatch design``'s table print.

        Returns
        -------
        list of (str, list of str)
            The quantity's label (with its unit: 1/s, rad/s, s, %) and its value for each design, in the
            order of ``summaries``.
        """
        quantities = [("slowest pole real part (1/s)", lambda s: number(s.spectral_abscissa, ".4g")),
                      ("fastest pole |s| (rad/s)", lambda s: number(s.fastest_pole, ".4g")),
                      ("H-inf norm w = [d; df/dt] -> e_f", lambda s: number(s.hinf_norm, ".4g")),
                      ("DC gain d -> e_f (worst mode)", lambda s: number(s.dc_gain_disturbance, ".4g")),
                      ("DC gain of a common d (lambda = 0)", lambda s: number(s.dc_gain_common, ".4g")),
                      ("step fault: overshoot (%, worst agent)", _step_cell("overshoot", ".3g")),
                      ("step fault: 2% settling (s, slowest agent)", _step_cell("settling_time", ".4g")),
                      ("step fault: crosstalk to other agents (worst)", _step_cell("crosstalk", ".3g")),
                      ("gain norm |[K1 K2; K3 K4]|", lambda s: number(s.gain_norm, ".4g"))]
        return [(label, [cell(s) for s in self.summaries]) for label, cell in quantities]

    def report(self) -> str:
        """Fixed-width table, one column per design (:meth:`rows`), then each design's poles."""
        names = [s.name for s in self.summaries]
        width = max(14, *(len(n) + 2 for n in names))
        rows = self.rows()
        label = max(len(r[0]) for r in rows) + 2
        lines = [f"comparison on {self.where}", " " * label + "".join(n.rjust(width) for n in names)]
        lines += [name.ljust(label) + "".join(v.rjust(width) for v in values) for name, values in rows]
        for s in self.summaries:
            lines.append(f"{s.name} poles " + ("(not stable: no step response):" if s.step is None else
                                                f"(step fault: {s.step.where}):"))
            for lam, poles in s.poles.items():
                text = ", ".join(complex_number(p, ".3f") for p in sorted(poles, key=lambda z: z.real))
                lines.append(f"  lambda = {number(lam.real, '.4g')}: {text}")
            lines.extend(f"  warning: {w}" for w in s.warnings)
        return "\n".join(lines)


def _dc_gain_of_d(estimator: IntermediateEstimator, eigenvalues, n_disturbances: int) -> float:
    """The largest 2-norm of the DC gain d -> e_f (q x r) over the error system's modes of graph eigenvalues
    ``eigenvalues`` (:meth:`~wingwatch.estimator.ErrorSystem.mode_dc_gains`)."""
    gains = ErrorSystem(estimator, eigenvalues=eigenvalues).mode_dc_gains()[:, :, :n_disturbances]
    return float(np.linalg.norm(gains, 2, axis=(1, 2)).max())


def _step_cell(metric: str, form: str):
    """The cell of a step-response metric: a design whose error system is not Hurwitz has no step response
    (``step`` None), and its cell says why instead of failing the whole table."""
    return lambda s: "not stable" if s.step is None else number(getattr(s.step, metric), form)


def compare_designs(designs: dict, target, pinned: bool = False) -> DesignComparison:
    """Compare designs on one graph (or set of eigenvalues).

    Parameters
    ----------
    designs : dict
        Name -> :class:`IntermediateEstimator` or a design result (anything
        with an ``estimator`` attribute).
    target : Topology or array_like
        The graph (or its Laplacian eigenvalues) to compare on.
    """
    summaries = []
    for name, design in designs.items():
        est = getattr(design, "estimator", design)
        if not isinstance(est, IntermediateEstimator):
            raise DesignError(f"design {name!r} is not an IntermediateEstimator or a design result")
        check = verify_gains(est, target, pinned=pinned)
        r = est.model.n_disturbances
        dc = _dc_gain_of_d(est, check.eigenvalues, r) if check.hurwitz else float("inf")
        common = float("nan") if pinned else _dc_gain_of_d(est, [0.0], r) if check.hurwitz else float("inf")
        step = fault_step_response(est, target, pinned) if check.hurwitz else None
        g = est.gains
        summaries.append(DesignSummary(
            name=name, poles={complex(l): p for l, p in zip(check.eigenvalues, check.poles)},
            spectral_abscissa=check.spectral_abscissa, fastest_pole=float(np.abs(check.poles).max()),
            hinf_norm=_formation_norm(check) if check.hurwitz else float("inf"), dc_gain_disturbance=dc,
            dc_gain_common=common,
            step=step, gain_norm=float(np.linalg.norm(np.block([[g.K1, g.K2], [g.K3, g.K4]]), 2)),
            warnings=tuple(check.warnings)))
    where = "the given Laplacian eigenvalues" if not isinstance(target, Topology) else \
        f"a {target.n_agents}-agent graph (eigenvalues of {'L + G' if pinned else 'L'})"
    return DesignComparison(tuple(summaries), where)


def _formation_norm(check) -> float:
    """The stacked system's norm where ``check`` (a Verification) holds it, else its largest per-mode norm."""
    return check.hinf_norm if check.global_hinf_norm is None else max(check.hinf_norm, check.global_hinf_norm)
