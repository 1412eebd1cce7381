"""Distributed intermediate estimator (paper eqs. 7-10) and its error system (eqs. 14-16).

Per agent i the estimator is (eq. 9, with S = mu F^T of eq. 13)

    xhat' = A xhat + B u + F fhat + rho1 K1 zeta1 + rho2 K2 zeta2
    etahat' = -S F etahat - (S A + S F S) xhat - S B u + rho1 K3 zeta1 + rho2 K4 zeta2
    fhat = etahat + S xhat
    zeta1 = y - C xhat,   zeta2 = sum_j Gamma_ij (zeta1_i - zeta1_j)   (eq. 10)

so zeta2 stacked over agents is (L kron I_p) zeta1. The estimation error
xi_i = [x_i - xhat_i; eta_i - etahat_i] obeys eq. 14,

    xi' = [I_N kron (A1 - rho1 Kb1 C1) - L kron (rho2 Kb2 C1)] xi + (I_N kron E1) w,

with w_i = [d_i; df_i/dt] and the fault estimation error e_f,i = Cf xi_i,
Cf = [mu F^T, I_q]. For a diagonalisable L = V diag(lambda_k) V^-1 this splits
into N modes A1 - rho1 Kb1 C1 - rho2 lambda_k Kb2 C1; :class:`ErrorSystem`
analyses both the modes and the full stacked system.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass, field

import numpy as np

from wingwatch.errors import DesignError, ModelError, WingwatchWarning, caller_stacklevel
from wingwatch.formatting import complex_number
from wingwatch.model import LinearModel, as_matrix, same_fields
from wingwatch.systems import (_checked_number, _hinf_norm, _is_hurwitz, _marginal_band, _spectral_abscissa,
                               _zoh_discretize)
from wingwatch.topology import Topology
from wingwatch.values import is_number, magnitude_problem

__all__ = ["EstimatorGains", "IntermediateEstimator", "ErrorSystem", "DegenerateGainWarning",
           "PerModeNormWarning", "STACKED_NORM_LIMIT", "UnstableEstimatorWarning"]

#: Directed graphs of up to this many agents get the H-infinity norm of the stacked system of eq. 14
#: (N (n + q) states, 120 for 24 agents of the paper's model: a fraction of a second); larger ones the
#: largest per-mode norm, a lower bound (:meth:`ErrorSystem.hinf_norm`).
STACKED_NORM_LIMIT = 24


class DegenerateGainWarning(WingwatchWarning):
    """A gain has no effect (for example K2 C = 0: the distributed term is inactive)."""


class PerModeNormWarning(WingwatchWarning):
    """A large directed formation's H-infinity norm is its largest per-mode norm, which may understate it."""


class UnstableEstimatorWarning(WingwatchWarning):
    """The estimation error system (eq. 14) has a mode that does not decay on the formation's graph."""


@dataclass(frozen=True)
class EstimatorGains:
    """Gains and weights of the intermediate estimator.

    Parameters
    ----------
    K1, K2 : array_like, shape (n, p)
        State-equation gains on the centralized (zeta1) and distributed
        (zeta2) output errors.
    K3, K4 : array_like, shape (q, p)
        Intermediate-variable gains on zeta1 and zeta2.
    rho1, rho2 : float
        Weights of zeta1 and zeta2 (dimensionless); the paper takes
        rho1 + rho2 = 1. rho1 is positive; rho2 = 0 is the *decentralised*
        estimator: the distributed term of eq. 9 is off, each UAV's estimator
        uses its own output alone, K2 and K4 are unused, and the error
        system (eq. 14) is block diagonal, every UAV's error obeying
        A1 - rho1 Kb1 C1 whatever the graph (a baseline to compare the
        distributed estimator with).
    mu : float
        Scalar of S = mu F^T (eq. 13), positive.
    """

    K1: np.ndarray
    K2: np.ndarray
    K3: np.ndarray
    K4: np.ndarray
    rho1: float = 0.5
    rho2: float = 0.5
    mu: float = 1.2

    def __eq__(self, other: object) -> bool:
        """Equal gains: the same K1..K4 (``np.array_equal``) and weights (the generated ``==`` raised on arrays)."""
        return same_fields(self, other)

    def __post_init__(self) -> None:
        for name in ("K1", "K2", "K3", "K4"):
            value = as_matrix(getattr(self, name), name)
            if problem := magnitude_problem(value):
                raise ModelError(f"{name} {problem}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        for name in self.WEIGHTS:
            given = getattr(self, name)
            if isinstance(given, np.ndarray) and given.ndim == 0:  # a results file's scalar variable
                given = given.item()
            decentralised = name == "rho2" and is_number(given) and given == 0  # the decentralised estimator
            if not is_number(given) or (given <= 0 and not decentralised):
                allowed = " (or rho2 = 0: the decentralised estimator)" if name == "rho2" else ""
                raise ModelError(f"{name} must be a positive finite number{allowed}, got {given!r}")
            if problem := magnitude_problem(given):
                raise ModelError(f"{name} = {problem}")
            object.__setattr__(self, name, float(given))
        if self.K1.shape != self.K2.shape:
            raise ModelError(f"K1 {self.K1.shape} and K2 {self.K2.shape} must have the same shape (n x p)")
        if self.K3.shape != self.K4.shape:
            raise ModelError(f"K3 {self.K3.shape} and K4 {self.K4.shape} must have the same shape (q x p)")
        if self.K1.shape[1] != self.K3.shape[1]:
            raise ModelError("K1 and K3 must have the same number of columns (outputs p)")

    @property
    def Kbar1(self) -> np.ndarray:
        """Stacked centralized gain [K1; K3], shape (n + q, p)."""
        return np.vstack([self.K1, self.K3])

    @property
    def decentralised(self) -> bool:
        """True for rho2 = 0: the distributed term of eq. 9 is off, each UAV's estimator uses its own output alone."""
        return self.rho2 == 0

    @property
    def Kbar2(self) -> np.ndarray:
        """Stacked distributed gain [K2; K4], shape (n + q, p)."""
        return np.vstack([self.K2, self.K4])

    @classmethod
    def from_stacked(cls, Kbar1, Kbar2, n_states: int, **weights) -> "EstimatorGains":
        """Split stacked gains [K1; K3], [K2; K4] after ``n_states`` rows.

        Both have n + q rows, and ``n_states`` (n) is an integer from 1 to
        n + q (n + q: a model without fault channels); :class:`ModelError` otherwise.
        """
        Kbar1, Kbar2 = as_matrix(Kbar1, "Kbar1"), as_matrix(Kbar2, "Kbar2")
        if Kbar1.shape[0] != Kbar2.shape[0]:
            raise ModelError(f"Kbar1 = [K1; K3] has {Kbar1.shape[0]} rows and Kbar2 = [K2; K4] "
                             f"{Kbar2.shape[0]}: both must have n + q rows")
        rows = Kbar1.shape[0]
        if isinstance(n_states, bool) or not isinstance(n_states, numbers.Integral) or not 1 <= n_states <= rows:
            raise ModelError(f"n_states must be an integer from 1 to {rows} (the stacked gains' n + q rows), got "
                             f"{n_states!r}")
        return cls(Kbar1[:n_states], Kbar2[:n_states], Kbar1[n_states:], Kbar2[n_states:], **weights)

    #: The weights, in the order messages name them.
    WEIGHTS = ("rho1", "rho2", "mu")

    @property
    def weights(self) -> dict[str, float]:
        """rho1, rho2 and mu: the weights the gains are used with (eq. 9, S = mu F^T)."""
        return {name: getattr(self, name) for name in self.WEIGHTS}

    def weights_text(self) -> str:
        """The weights for a message: ``rho1 = 0.5, rho2 = 0.5, mu = 1.2``."""
        return ", ".join(f"{name} = {value:g}" for name, value in self.weights.items())

    def check_shapes(self, model: LinearModel) -> None:
        """Raise :class:`ModelError` if the gains do not fit ``model``."""
        n, q, p = model.n_states, model.n_faults, model.n_outputs
        for name, want in (("K1", (n, p)), ("K2", (n, p)), ("K3", (q, p)), ("K4", (q, p))):
            got = getattr(self, name).shape
            if got != want:
                raise ModelError(f"{name} has shape {got}; the model needs {want[0]} x {want[1]} "
                                 f"(n={n} states, q={q} faults, p={p} outputs)")

    def to_dict(self) -> dict:
        """Plain lists and floats, for JSON and TOML files."""
        return {"K1": self.K1.tolist(), "K2": self.K2.tolist(), "K3": self.K3.tolist(),
                "K4": self.K4.tolist(), "rho1": self.rho1, "rho2": self.rho2, "mu": self.mu}


@dataclass(frozen=True)
class IntermediateEstimator:
    """The estimator of eq. 9 for one agent model: augmented matrices and local dynamics.

    Examples
    --------
    >>> from wingwatch.presets import paper_estimator
    >>> est = paper_estimator()
    >>> est.A1.shape, est.E1.shape, est.C1.shape
    ((5, 5), (5, 2), (3, 5))
    """

    model: LinearModel
    gains: EstimatorGains
    warnings_: tuple[str, ...] = field(default=(), repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.model, LinearModel):
            raise ModelError(f"model must be a LinearModel, got {type(self.model).__name__}")
        if not isinstance(self.gains, EstimatorGains):
            hint = " (EstimatorGains(**gains) for a dict of K1..K4 and weights)" if isinstance(self.gains, dict) else ""
            raise ModelError(f"gains must be an EstimatorGains, got {type(self.gains).__name__}{hint}")
        self.gains.check_shapes(self.model)
        self._check_finite_matrices()
        object.__setattr__(self, "warnings_", tuple(self.degeneracies()))

    def _check_finite_matrices(self) -> None:
        """Refuse (:class:`ModelError`) a model and gains whose error dynamics (eq. 16) overflow, naming the terms.

        Gains and weights are bounded (:data:`~wingwatch.values.MAX_MAGNITUDE`), but a model's finite matrices can
        still be large enough that A1 (mu^2 F^T A F) or Kbar C is not finite: every eigenvalue solver then
        fails on it ("Array must not contain infs or NaNs").
        """
        g = self.gains
        with np.errstate(over="ignore", invalid="ignore"):
            terms = {f"A1 = [[A + F S, F], [-S (A + F S), -S F]] (eq. 16, S = mu F^T, mu = {g.mu:g})": self.A1,
                     f"rho1 [K1; K3] C (rho1 = {g.rho1:g})": g.rho1 * g.Kbar1 @ self.C1,
                     f"rho2 [K2; K4] C (rho2 = {g.rho2:g})": g.rho2 * g.Kbar2 @ self.C1}
            broken = [term for term, value in terms.items() if not np.all(np.isfinite(value))]
        if broken:
            raise ModelError(f"the estimator's {' and '.join(broken)} {'overflows' if len(broken) == 1 else 'overflow'}"
                             " to inf or NaN with this model's matrices: scale the model (its units) or the gains down")

    # augmented matrices (eq. 16) -------------------------------------------
    @property
    def S(self) -> np.ndarray:
        """S = mu F^T (eq. 13), shape (q, n)."""
        return self.gains.mu * self.model.F.T

    @property
    def A1(self) -> np.ndarray:
        """[[A + F S, F], [-S (A + F S), -S F]] (eq. 16), shape (n + q, n + q)."""
        A, F, S = self.model.A, self.model.F, self.S
        AFS = A + F @ S
        return np.block([[AFS, F], [-S @ AFS, -S @ F]])

    @property
    def E1(self) -> np.ndarray:
        """[[E, 0], [-S E, I_q]] (eq. 16): maps w = [d; df/dt] into the error dynamics."""
        E, S, q = self.model.E, self.S, self.model.n_faults
        return np.block([[E, np.zeros((E.shape[0], q))], [-S @ E, np.eye(q)]])

    @property
    def C1(self) -> np.ndarray:
        """[C, 0] (eq. 16), shape (p, n + q)."""
        return np.hstack([self.model.C, np.zeros((self.model.n_outputs, self.model.n_faults))])

    @property
    def Cf(self) -> np.ndarray:
        """[S, I_q]: the fault estimation error e_f = f - fhat = Cf xi."""
        return np.hstack([self.S, np.eye(self.model.n_faults)])

    def mode_matrix(self, eigenvalue: complex) -> np.ndarray:
        """Error dynamics of one graph mode: A1 - rho1 Kb1 C1 - rho2 lambda Kb2 C1.

        ``eigenvalue`` (lambda, of the graph's L or L + G) is a finite real or
        complex number; :class:`DesignError` otherwise.
        """
        value = np.asarray(eigenvalue)
        if value.ndim != 0 or value.dtype.kind not in "iufc" or not np.isfinite(value):
            raise DesignError(f"eigenvalue must be a finite real or complex number (a Laplacian eigenvalue), got "
                              f"{eigenvalue!r}")
        return self._mode_matrix(eigenvalue)

    def _mode_matrix(self, eigenvalue: complex) -> np.ndarray:
        """:meth:`mode_matrix` of an eigenvalue known to be a finite number (unchecked, for the loops over modes)."""
        g = self.gains
        base = self.A1 - g.rho1 * g.Kbar1 @ self.C1
        coupling = g.rho2 * g.Kbar2 @ self.C1
        if np.iscomplexobj(eigenvalue) and np.imag(eigenvalue) != 0:
            return base - eigenvalue * coupling
        return base - float(np.real(eigenvalue)) * coupling

    # local dynamics used by the simulator ---------------------------------
    def local_dynamics(self) -> tuple[np.ndarray, np.ndarray]:
        """Continuous-time plant + estimator of one agent with zeta2 as an input.

        State z = [x (n), xhat (n), etahat (q)]; input
        v = [u_applied (m), u_estimator (m), f (q), d (r), zeta2 (p)].
        ``u_applied`` drives the plant, ``u_estimator`` is the input the
        estimator is told (the command, when an actuator has failed).

        Returns
        -------
        Az : ndarray, shape (2n + q, 2n + q)
        Bz : ndarray, shape (2n + q, 2m + q + r + p)
        """
        m_, g = self.model, self.gains
        A, B, C, E, F, S = m_.A, m_.B, m_.C, m_.E, m_.F, self.S
        n, m, q, r, p = m_.n_states, m_.n_inputs, m_.n_faults, m_.n_disturbances, m_.n_outputs
        K1C, K3C = g.rho1 * g.K1 @ C, g.rho1 * g.K3 @ C
        Az = np.zeros((2 * n + q, 2 * n + q))
        Az[:n, :n] = A
        # xhat' = A xhat + F (etahat + S xhat) + rho1 K1 C (x - xhat) + ...
        Az[n:2 * n, :n] = K1C
        Az[n:2 * n, n:2 * n] = A + F @ S - K1C
        Az[n:2 * n, 2 * n:] = F
        # etahat' = -S F etahat - (S A + S F S) xhat + rho1 K3 C (x - xhat) + ...
        Az[2 * n:, :n] = K3C
        Az[2 * n:, n:2 * n] = -(S @ A + S @ F @ S) - K3C
        Az[2 * n:, 2 * n:] = -S @ F
        Bz = np.zeros((2 * n + q, 2 * m + q + r + p))
        Bz[:n, :m] = B
        Bz[n:2 * n, m:2 * m] = B
        Bz[2 * n:, m:2 * m] = -S @ B
        Bz[:n, 2 * m:2 * m + q] = F
        Bz[:n, 2 * m + q:2 * m + q + r] = E
        Bz[n:2 * n, 2 * m + q + r:] = g.rho2 * g.K2
        Bz[2 * n:, 2 * m + q + r:] = g.rho2 * g.K4
        return Az, Bz

    # degeneracy ------------------------------------------------------------
    def degeneracies(self, rel_tol: float = 1e-4) -> list[str]:
        """Sentences describing gains that are all zero or that C annihilates (and so do nothing).

        ``rel_tol`` is 1e-4 because printed gains (eq. 30) carry four decimals.
        """
        messages = []
        g = self.gains
        terms = [(g.Kbar1, "centralized", "K1, K3")]
        if not g.decentralised:  # rho2 = 0 switches the distributed term off on purpose: K2, K4 are unused
            terms.append((g.Kbar2, "distributed", "K2, K4"))
        for gain, term, names in terms:
            if not np.any(gain):
                messages.append(f"the {term} output-error term is inactive: its gains [{names}] are all zero, so "
                                "this term has no effect on the estimates; give nonzero gains (wingwatch design "
                                "computes them)")
                continue
            effect, scale = _effect_through(gain, self.C1)
            if _negligible(effect, scale, rel_tol):
                messages.append(
                    f"the {term} output-error term is inactive: [{names}] C = 0 to rounding "
                    f"(|Kbar C| / (|Kbar| |C|) = {effect / scale:.1e}); every gain row lies in the "
                    "left null space of C, so this term has no effect on the estimates"
                )
        return messages

    @property
    def couples_estimators(self) -> bool:
        """False when the distributed term acts on no estimate: rho2 = 0, or [K2; K4] C = 0 to rounding (the
        paper's gains; :meth:`degeneracies`). Then one UAV's fault cannot leak into another's estimate."""
        return self.gains.rho2 != 0 and not _annihilated(self.gains.Kbar2, self.C1)

    def warn_degenerate(self) -> None:
        """Issue a :class:`DegenerateGainWarning` for each inactive gain."""
        for message in self.warnings_:
            warnings.warn(message, DegenerateGainWarning, stacklevel=caller_stacklevel())


@dataclass(frozen=True)
class ModeAnalysis:
    """Stability and gain of one graph mode of the error system.

    ``peak_frequency`` (rad/s) is where ``hinf`` is attained, ``inf`` when it
    is approached only as w -> inf (:func:`~wingwatch.systems.hinf_norm`).
    """

    eigenvalue: complex
    poles: np.ndarray
    spectral_abscissa: float
    hinf: float
    peak_frequency: float


class ErrorSystem:
    """The estimation error system of eq. 14 for a given graph (or spectrum).

    Parameters
    ----------
    estimator : IntermediateEstimator
    topology : Topology, optional
        The communication graph; its Laplacian (or ``L + G`` if ``pinned``)
        provides the modes.
    eigenvalues : array_like, optional
        Laplacian eigenvalues to analyse instead of a topology: at least one
        finite (real or complex) number.
    pinned : bool
        Use ``L + G`` instead of ``L``.

    Examples
    --------
    >>> from wingwatch.presets import paper_estimator
    >>> from wingwatch.topology import Topology
    >>> errors = ErrorSystem(paper_estimator(), Topology.paper_both_way())
    >>> errors.is_hurwitz()
    True
    """

    def __init__(self, estimator: IntermediateEstimator, topology: Topology | None = None,
                 eigenvalues=None, pinned: bool = False) -> None:
        if (topology is None) == (eigenvalues is None):
            raise DesignError("give exactly one of topology or eigenvalues")
        if not isinstance(estimator, IntermediateEstimator):
            hint = (" (wrap gains as IntermediateEstimator(model, gains))"
                    if isinstance(estimator, EstimatorGains) else "")
            raise DesignError(f"estimator must be an IntermediateEstimator, got {type(estimator).__name__}{hint}")
        if topology is not None and not isinstance(topology, Topology):
            raise DesignError(f"topology must be a Topology, got {type(topology).__name__} (Topology.from_adjacency "
                              "for an adjacency matrix; eigenvalues=... for given Laplacian eigenvalues)")
        self.estimator = estimator
        self.topology = topology
        self.pinned = pinned
        if topology is not None:
            self.eigenvalues = topology.laplacian_eigenvalues(pinned=pinned)
        else:
            self.eigenvalues = _given_eigenvalues(eigenvalues)

    def __repr__(self) -> str:
        graph = "L + G" if self.pinned else "L"
        source = f"the graph of {self.topology.n_agents} agents" if self.topology is not None else "given eigenvalues"
        return (f"<ErrorSystem: {len(self.eigenvalues)} modes of size {self.estimator.A1.shape[0]}, eigenvalues of "
                f"{graph} from {source}; report() for poles and norms>")

    def modes(self) -> list[ModeAnalysis]:
        """Poles and H-infinity norm from w to e_f of each graph mode."""
        est = self.estimator
        result = []
        for lam in self.eigenvalues:
            Ak = est._mode_matrix(lam)
            poles = np.linalg.eigvals(Ak)
            norm, peak = _hinf_norm(Ak, est.E1, est.Cf)
            result.append(ModeAnalysis(complex(lam), poles, float(np.max(poles.real)), norm, peak))
        return result

    def mode_poles(self) -> np.ndarray:
        """Poles of every mode, shape (N, n + q)."""
        return np.array([np.linalg.eigvals(self.estimator._mode_matrix(lam)) for lam in self.eigenvalues])

    def stacked_matrices(self, inputs: slice | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The full eq. 14 system (A_xi, B_w, C_f) of size N (n + q); needs a topology.

        ``inputs`` keeps those columns of each agent's w in B_w (``slice(0, r)``: the disturbances d).
        """
        if self.topology is None:
            raise DesignError("the stacked system needs a topology, not only eigenvalues")
        columns = self._input_columns(inputs)
        est, g = self.estimator, self.estimator.gains
        L = self.topology.pinned_laplacian() if self.pinned else self.topology.laplacian()
        N = L.shape[0]
        A_xi = np.kron(np.eye(N), est.A1 - g.rho1 * g.Kbar1 @ est.C1) - np.kron(L, g.rho2 * g.Kbar2 @ est.C1)
        E1 = est.E1[:, columns]
        return A_xi, np.kron(np.eye(N), E1), np.kron(np.eye(N), est.Cf)

    def _input_columns(self, inputs) -> slice:
        """``inputs`` (None: all of w = [d; df/dt]) as the slice of w's columns it is, or a :class:`DesignError`:
        it must be a slice that selects at least one of w's r + q columns."""
        if inputs is None:
            return slice(None)
        width = self.estimator.E1.shape[1]
        try:
            selected = len(range(width)[inputs]) if isinstance(inputs, slice) else None
        except TypeError:  # slice(0.5, 2)
            selected = None
        if not selected:
            model = self.estimator.model
            raise DesignError(f"inputs must be a slice selecting columns of w = [d; df/dt] (r + q = "
                              f"{model.n_disturbances} + {model.n_faults} = {width} columns; slice(0, "
                              f"{model.n_disturbances}): the disturbances d), got {inputs!r}"
                              + (", which selects none" if selected == 0 else ""))
        return inputs

    def spectral_abscissa(self) -> float:
        """Largest real part over all mode poles (negative: the error converges)."""
        return float(max(_spectral_abscissa(self.estimator._mode_matrix(lam)) for lam in self.eigenvalues))

    def is_hurwitz(self, margin: float = 0.0) -> bool:
        """True when every mode's poles lie left of ``-margin``, by more than rounding.

        See :func:`~wingwatch.systems.is_hurwitz`; ``margin`` is a finite number (1/s).
        """
        margin = _checked_number("ErrorSystem.is_hurwitz", "margin", margin, " (1/s)", positive=False,
                                 error=DesignError)
        return all(_is_hurwitz(self.estimator._mode_matrix(lam), margin) for lam in self.eigenvalues)

    def marginal_band(self) -> float:
        """The widest band around the imaginary axis (1/s) in which a mode's pole counts as marginal."""
        return max(_marginal_band(self.estimator._mode_matrix(lam)) for lam in self.eigenvalues)

    def hinf_norm(self, inputs: slice | None = None) -> float:
        """H-infinity norm of the formation from w = [d; df/dt] (its columns ``inputs``) to e_f.

        On an undirected graph, or given only eigenvalues, this is the largest
        per-mode norm (:meth:`mode_hinf_norm`). It is exact there: with
        orthogonal eigenvectors the stacked system of eq. 14 is orthogonally
        similar to the block-diagonal system of its modes. A directed graph's
        L need not be normal, and then the coupled formation's norm can exceed
        every mode's (a directed chain of 6 with designed gains: 0.1062
        against 0.1031); it is never below it, since in Schur coordinates of
        L the stacked transfer matrix is block triangular with the modes on
        its diagonal. So on a directed graph of up to
        :data:`STACKED_NORM_LIMIT` agents the stacked system's norm is
        returned (:meth:`stacked_hinf_norm`); on a larger one, the largest
        per-mode norm, a lower bound, with a :class:`PerModeNormWarning`.

        ``inputs`` selects columns of w, e.g. ``slice(0, r)`` for the
        disturbances d only.
        """
        if self.topology is None or not self.topology.directed:
            return self.mode_hinf_norm(inputs)
        if self.norm_is_stacked:
            return self.stacked_hinf_norm(inputs)
        warnings.warn(f"the H-infinity norm of this directed formation of {self.topology.n_agents} agents is "
                      "its largest per-mode norm, a lower bound: the stacked system's norm, which can exceed it "
                      f"when L is not normal, is computed up to {STACKED_NORM_LIMIT} agents only",
                      PerModeNormWarning, stacklevel=caller_stacklevel())
        return self.mode_hinf_norm(inputs)

    @property
    def norm_is_stacked(self) -> bool:
        """Whether :meth:`hinf_norm` is the stacked system's: a directed graph of up to ``STACKED_NORM_LIMIT``."""
        return self.topology is not None and self.topology.directed and \
            self.topology.n_agents <= STACKED_NORM_LIMIT

    def mode_hinf_norm(self, inputs: slice | None = None) -> float:
        """Largest per-mode H-infinity norm from w (its columns ``inputs``) to e_f, over the eigenvalues."""
        est = self.estimator
        E1 = est.E1[:, self._input_columns(inputs)]
        return max(_hinf_norm(est._mode_matrix(lam), E1, est.Cf)[0] for lam in self.eigenvalues)

    def stacked_hinf_norm(self, inputs: slice | None = None) -> float:
        """H-infinity norm of the stacked N-agent system (:meth:`stacked_matrices`) from w (its columns ``inputs``).

        The formation's norm on any graph, at the cost of N (n + q) states; needs a topology.
        """
        return float(_hinf_norm(*self.stacked_matrices(inputs))[0])

    def sampled_mode_matrices(self, dt: float) -> np.ndarray:
        """Step maps of the estimator's modes as the simulator advances them, shape (N, n + q, n + q).

        The simulator holds zeta2 (eq. 10) over each step of ``dt`` s, as a
        network that exchanges output errors once per sample would; the rest
        is exact (zero-order hold of :meth:`IntermediateEstimator.local_dynamics`).
        In graph mode lambda the estimator state [x_hat; eta_hat] then moves by
        Phi - lambda Gamma [C, 0], with Phi and Gamma the hold's matrices of its
        own dynamics and of the zeta2 input: the plant state x enters as an input
        and does not change the map. As dt -> 0, Phi - lambda Gamma [C, 0] ->
        I + dt (mode dynamics), whose eigenvalues are those of :meth:`mode_matrix`'s.

        ``dt`` is a positive finite number of seconds; :class:`DesignError` otherwise, and where the step maps
        overflow to inf or NaN (a step so long that expm(A dt) does).
        """
        dt = _checked_number("ErrorSystem", "dt", dt, " (s)", error=DesignError)
        est = self.estimator
        model = est.model
        n, m, q, r = model.n_states, model.n_inputs, model.n_faults, model.n_disturbances
        with np.errstate(over="ignore", invalid="ignore"):
            Ad, Bd = _zoh_discretize(*est.local_dynamics(), dt)
        readout = np.hstack([model.C, np.zeros((model.n_outputs, q))])
        coupling = Bd[n:, 2 * m + q + r:] @ readout
        with np.errstate(over="ignore", invalid="ignore"):
            maps = Ad[n:, n:][None] - self.eigenvalues[:, None, None] * coupling[None]
        if not np.all(np.isfinite(maps)):
            raise DesignError(f"the estimator's step maps over dt = {dt:g} s overflow to inf or NaN: the step is "
                              "too long for expm(A dt) of the plant and estimator")
        return maps

    def sampled_spectral_radius(self, dt: float) -> float:
        """Largest |eigenvalue| of the step maps over ``dt`` s (:meth:`sampled_mode_matrices`): below 1, the
        simulated estimate converges."""
        return float(np.abs(np.linalg.eigvals(self.sampled_mode_matrices(dt))).max())

    #: Doublings of the step :meth:`largest_stable_step` tries above a stable ``dt`` (1024 dt at most).
    STEP_DOUBLINGS = 10

    def largest_stable_step(self, dt: float, iterations: int = 30) -> float:
        """The step (s) at which the simulated estimator turns unstable, searched from ``dt``: math.inf when no
        step up to 2**:attr:`STEP_DOUBLINGS` ``dt`` does.

        A step h is stable when its step maps (:meth:`sampled_spectral_radius`)
        have spectral radius below 1. With an unstable ``dt`` the bisection
        runs between 0 (the limit dt -> 0 has the poles of eq. 14) and ``dt``;
        with a stable one the step is first doubled until it is unstable (the
        simulator's warning asks with the unstable step it was given, and a
        caller asking with a stable one learns how far it may go). The result
        h is stable and h (1 + 2**-``iterations``), about, is not: the
        boundary between the last stable and the first unstable step tried,
        to 2**-``iterations`` of it. The radius need not grow monotonically
        with the step, and steps between the doublings are not checked: when
        it crosses 1 once (the usual case), every step below h is stable.
        An error system that is not Hurwitz has no stable step: 0. ``dt`` is a
        positive finite number of seconds and ``iterations`` an integer >= 0;
        :class:`DesignError` otherwise.

        Examples
        --------
        >>> from wingwatch.presets import paper_estimator
        >>> from wingwatch.topology import Topology
        >>> ErrorSystem(paper_estimator(), Topology.paper_both_way()).largest_stable_step(0.01)  # up to 10.24 s
        inf
        """
        dt = _checked_number("ErrorSystem.largest_stable_step", "dt", dt, " (s)", error=DesignError)
        if isinstance(iterations, bool) or not isinstance(iterations, numbers.Integral) or iterations < 0:
            raise DesignError(f"ErrorSystem.largest_stable_step: iterations must be an integer >= 0, got "
                              f"{iterations!r}")
        if not self.is_hurwitz():
            return 0.0
        stable, unstable = 0.0, dt
        for _ in range(self.STEP_DOUBLINGS):
            if self.sampled_spectral_radius(unstable) >= 1:
                break
            stable, unstable = unstable, 2.0 * unstable
        else:
            if self.sampled_spectral_radius(unstable) < 1:
                return math.inf
        for _ in range(iterations):
            middle = 0.5 * (stable + unstable)
            stable, unstable = (middle, unstable) if self.sampled_spectral_radius(middle) < 1 else (stable, middle)
        return stable

    def mode_dc_gains(self) -> np.ndarray:
        """Steady-state gain -Cf A(lambda)^-1 E1 from w = [d; df/dt] to e_f of each graph mode, shape
        (N, q, r + q), in the order of :attr:`eigenvalues`; complex where a directed graph's eigenvalue is."""
        gains = np.array([self._mode_dc_gain(lam) for lam in self.eigenvalues])
        return gains if np.any(np.imag(gains)) else gains.real

    def dc_gain(self) -> np.ndarray:
        """Steady-state gain from w to e_f, each input's column from the mode it excites most, shape (q, r + q).

        Column j is the DC response of the q fault errors to a constant unit
        input w_j (a disturbance d_j, or the fault drift df_j/dt) on one UAV,
        in the graph mode where that response has the largest 2-norm
        (:meth:`mode_dc_gains`; signed, its real part on a complex mode).
        The columns may come from different modes: with K2 = K1, K4 = K3 on
        the paper's graph, d's worst mode is lambda = 4 and df/dt's is
        lambda = 0. A disturbance common to every UAV excites only the mode
        of lambda = 0: see :meth:`common_mode_dc_gain`.
        """
        gains = self.mode_dc_gains()
        worst = np.argmax(np.linalg.norm(gains, axis=1), axis=0)  # per column, over the modes
        return gains[worst, :, np.arange(gains.shape[2])].T.real

    def common_mode_dc_gain(self) -> np.ndarray:
        """Steady-state gain from w to each UAV's e_f when every UAV has the same w, shape (q, r + q).

        L 1 = 0 for any graph (rows of L sum to 0), so a w common to every
        UAV (the default shared wind) keeps eq. 14 in the direction 1 kron xi
        and acts through the mode of lambda = 0 alone, A1 - rho1 Kb1 C1: its
        DC gain, which can be well below the worst mode's (:meth:`dc_gain`;
        half of it for a design on the paper's graph).

        Raises
        ------
        DesignError
            For ``pinned`` (L + G has no eigenvalue 0: a common w excites every mode).
        """
        if self.pinned:
            raise DesignError("the common-mode DC gain is that of L's eigenvalue 0; L + G (pinned) has none")
        return self._mode_dc_gain(0.0).real

    def _mode_dc_gain(self, eigenvalue: complex) -> np.ndarray:
        """-Cf A(lambda)^-1 E1, the DC gain w -> e_f of the mode of graph eigenvalue ``eigenvalue``, (q, r + q)."""
        est = self.estimator
        return -est.Cf @ np.linalg.solve(est._mode_matrix(eigenvalue), est.E1)

    #: Distinct modes :meth:`report` lists one per line; beyond, it says how many more and which is the worst.
    REPORTED_MODES = 16

    def report(self) -> str:
        """A readable multi-line summary: modes, poles, norms, degeneracies.

        Modes of a repeated eigenvalue (a star's 1, a complete graph's N)
        are one line with their count; at most :attr:`REPORTED_MODES` lines.
        """
        lines = [f"error system: {len(self.eigenvalues)} modes of size {self.estimator.A1.shape[0]}"]
        graph_scale = float(np.max(np.abs(self.eigenvalues), initial=0.0))
        distinct: dict[str, list] = {}
        for mode in self.modes():
            distinct.setdefault(_complex_text(mode.eigenvalue, graph_scale, ".4g"), []).append(mode)
        for eigenvalue, same in list(distinct.items())[:self.REPORTED_MODES]:
            mode = same[0]
            pole_scale = float(np.max(np.abs(mode.poles), initial=0.0))
            poles = ", ".join(_complex_text(p, pole_scale, ".3f") for p in sorted(mode.poles, key=lambda z: z.real))
            count = f" ({len(same)} modes)" if len(same) > 1 else ""
            lines.append(f"  lambda = {eigenvalue}{count}: "
                         f"poles [{poles}], |T_wef|_inf = {mode.hinf:.4g} at {mode.peak_frequency:.3g} rad/s")
        if len(distinct) > self.REPORTED_MODES:
            worst_text, worst = max(((text, same[0]) for text, same in distinct.items()), key=lambda e: e[1].hinf)
            lines.append(f"  ... {len(distinct) - self.REPORTED_MODES} more distinct eigenvalues; the largest "
                         f"|T_wef|_inf is {worst.hinf:.4g}, at lambda = {worst_text}")
        if self.norm_is_stacked:  # a directed graph: the coupling can exceed every mode's norm
            lines.append(f"  coupled formation (stacked system, directed graph): |T_wef|_inf = "
                         f"{self.stacked_hinf_norm():.4g}")
        lines.append(f"Hurwitz: {self.is_hurwitz()} (spectral abscissa {self.spectral_abscissa():.4g})")
        lines.extend(f"warning: {m}" for m in self.estimator.warnings_)
        return "\n".join(lines)


def _given_eigenvalues(eigenvalues) -> np.ndarray:
    """The Laplacian eigenvalues given to :class:`ErrorSystem` as a flat complex array, or a :class:`DesignError`:
    at least one finite number (a string is none: ``"abc"``, and not even ``"4"``)."""
    if isinstance(eigenvalues, (str, bytes)):
        raise DesignError(f"eigenvalues must be numbers (the graph's Laplacian eigenvalues), got the string "
                          f"{eigenvalues!r}")
    try:
        values = np.asarray(eigenvalues)
        if values.dtype.kind in "bSU":  # bools, strings (objects such as Fractions are converted)
            raise TypeError(f"entries of type {values.dtype}")
        values = values.astype(complex).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise DesignError(f"eigenvalues must be numbers (the graph's Laplacian eigenvalues), got {eigenvalues!r} "
                          f"({exc})") from None
    if values.size == 0:
        raise DesignError(f"eigenvalues must hold at least one Laplacian eigenvalue (a mode), got {eigenvalues!r}")
    if not np.all(np.isfinite(values)):
        raise DesignError(f"eigenvalues must be finite numbers (the graph's Laplacian eigenvalues): they contain NaN "
                          f"or infinity, got {eigenvalues!r}")
    return values


def _complex_text(z: complex, scale: float, form: str) -> str:
    """``z`` in ``form`` without its rounding: a part below 1e-12 ``scale`` is 0, a zero imaginary part left out.

    A Laplacian's eigenvalue 0 is computed as about -1e-15, and a real pole
    as x+0j; a part that rounds to zero prints as 0, not -0
    (:func:`~wingwatch.formatting.complex_number`).

    >>> _complex_text(complex(-1.017e-15, 0.0), 4.0, ".4g"), _complex_text(complex(-6.673, 33.235), 84.0, ".3f")
    ('0', '-6.673+33.235j')
    >>> _complex_text(complex(-2e-4, 1.0), 1.0, ".3f")
    '0.000+1.000j'
    """
    tiny = 1e-12 * max(scale, 1.0)
    real = 0.0 if abs(z.real) < tiny else z.real
    imaginary = 0.0 if abs(z.imag) < tiny else z.imag
    return complex_number(complex(real, imaginary), form, real_alone=True)


def _annihilated(gain: np.ndarray, C1: np.ndarray, rel_tol: float = 1e-4) -> bool:
    """True when ``gain`` @ C1 vanishes to ``rel_tol`` of |gain| |C1|: a gain C annihilates, or a zero gain."""
    return _negligible(*_effect_through(gain, C1), rel_tol)


def _effect_through(gain: np.ndarray, C1: np.ndarray) -> tuple[float, float]:
    """(|gain C1|, |gain| |C1|), Frobenius norms: what a gain does through C1, and what it could do at most."""
    return float(np.linalg.norm(gain @ C1)), float(np.linalg.norm(gain) * np.linalg.norm(C1))


def _negligible(effect: float, scale: float, rel_tol: float) -> bool:
    """True when ``effect`` is at most ``rel_tol`` of ``scale`` (:func:`_effect_through`): a zero gain (``scale`` 0)
    is negligible too, as it acts on nothing."""
    return bool(effect <= rel_tol * scale)
