"""Options of the LMI gain design."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np

from wingwatch.errors import DesignError
from wingwatch.values import checked_number, magnitude_problem

__all__ = ["DesignOptions", "SOLVERS", "BACKOFF", "PAPER_MU", "PAPER_MU_FAULT_SCALE"]


#: The paper's mu (Table 2), the mu :class:`DesignOptions` uses when none is given.
PAPER_MU = 1.2

#: mu ||F||^2 of the paper's model at its mu: 1.2 x 73.5 (F = [3.5, -7, 3.5, 0]^T). S = mu F^T scales the
#: fault-estimate coordinates of eq. 16 by mu ||F||^2, in which the gain bound caps K3 and K4; a model whose
#: mu ||F||^2 is far above this gets a design the gain bound holds back (:class:`MuScaleWarning`).
PAPER_MU_FAULT_SCALE = 88.2

#: Solvers the design accepts (cvxpy names), with settings tight enough for verification.
SOLVERS = {
    "CLARABEL": {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7},
    # fixed scaling: SCS's adaptive scaling stalls on these small dense SDPs
    "SCS": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 20_000, "scale": 1.0,
            "adaptive_scale": False},
}

#: Default back-off of the pole-region targets per solver: the solver is asked
#: for a decay rate alpha (1 + b) and a disk radius r (1 - b), so that its
#: residual errors do not push the verified poles across the user's alpha, r.
#: SCS (first order) needs a few percent; Clarabel almost none.
BACKOFF = {"CLARABEL": 1e-3, "SCS": 0.05}


@dataclass(frozen=True)
class DesignOptions:
    """What the user asks of the estimator design.

    The defaults give a well-conditioned design on the paper's model with the
    same gain size and bandwidth as the printed gains (eq. 30): plain
    "minimise gamma" has no attained optimum there (the gains grow without
    bound), so a pole region and a gain bound are on by default.

    Parameters
    ----------
    rho1, rho2 : float
        Weights of the centralized and distributed output errors (eq. 9),
        dimensionless; rho1 > 0, rho2 >= 0. rho2 = 0 designs the decentralised
        estimator (:class:`~wingwatch.estimator.EstimatorGains`): one mode,
        A1 - rho1 Kb1 C1, on every graph, and K2 = K4 = 0.
    mu : float or None
        S = mu F^T (eq. 13). A change of coordinates for the design problem,
        which matters through the gain bound: it caps the gains in the
        coordinates [e_x; e_f - mu F^T e_x], whose scale mu ||F||^2 sets.
        None (the default) means not given: the paper's 1.2 is used
        (mu ||F||^2 = 88.2 on its model), and ``mu`` reads 1.2 after
        construction, as every record of the options does. On a model with a
        larger F, mu near 1 / ||F||^2 to 88.2 / ||F||^2 keeps that scale, and
        a design at a mu not given that the gain bound holds back warns
        (:class:`~wingwatch.design.errors.MuScaleWarning`); a mu given, even
        1.2, does not (:attr:`mu_given`, kept by copies and pickling).
        ``dataclasses.replace`` and ``DesignOptions(**options.to_dict())``
        pass the 1.2 used on, which counts as given: pass ``mu=None`` to
        them to keep it not given.
    decay_rate : float
        alpha (1/s): every error mode satisfies Re(pole) < -alpha.
    disk_center, disk_radius : float or None
        Poles inside the disk |s + c| < r (c = ``disk_center`` >= 0, rad/s);
        bounds the estimator bandwidth and so its noise amplification.
        ``disk_radius=None`` disables the disk.
    gain_bound : float or None
        Bound on the LMI surrogate ||Y|| / lambda_min(P) of the spectral norms
        of [K1; K3] and [K2; K4], which it caps conservatively (sufficient
        condition: ||P^-1 Y|| <= ||Y|| / lambda_min(P)): the gains found are
        often below it, and a bound the LMIs cannot meet does not show that
        no gains within it exist. None disables it.
        With ``objective="min_gain"`` it caps the search: the bound found is
        at most this one, and a cap too low for ``gamma`` is an
        :class:`~wingwatch.design.errors.InfeasibleDesignError`; None searches
        without a cap.
    objective : {"min_gamma", "min_gain"}
        Minimise the H-infinity bound gamma, or fix ``gamma`` and minimise
        the gain bound (by bisection on the bound, below ``gain_bound``).
    gamma : float or None
        The fixed H-infinity bound for ``objective="min_gain"`` (refused with
        ``"min_gamma"``, which minimises it).
    solver : {"CLARABEL", "SCS"}
        The SDP solver cvxpy calls. Clarabel (interior point) is accurate;
        SCS (first order) is offered for comparison.
    solver_options : dict
        Extra keyword arguments for the solver (override the defaults in
        :data:`SOLVERS`).
    pinned : bool
        Design for the leader-pinned matrix L + G instead of L.
    reduce_outputs : bool
        Replace a rank-deficient C by independent output combinations, so no
        gain is spent on an output combination that is identically zero.
    lmi_margin : float
        Strictness: each LMI is imposed as <= -lmi_margin * I.
    sweep_points : int
        Points of the certified region checked directly after the solve.
    backoff : float or None
        Relative tightening of the pole region inside the solver (see
        :data:`BACKOFF`, used when None). Verification always checks the
        requested, untightened region.
    """

    rho1: float = 0.5
    rho2: float = 0.5
    mu: float | None = None
    decay_rate: float = 1.0
    disk_center: float = 0.0
    disk_radius: float | None = 100.0
    gain_bound: float | None = 200.0
    objective: Literal["min_gamma", "min_gain"] = "min_gamma"
    gamma: float | None = None
    solver: str = "CLARABEL"
    solver_options: dict = field(default_factory=dict)
    pinned: bool = False
    reduce_outputs: bool = True
    lmi_margin: float = 1e-7
    sweep_points: int = 64
    backoff: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "_mu_given", self.mu is not None)  # frozen: set as the dataclass's __init__ does
        if self.mu is None:
            object.__setattr__(self, "mu", PAPER_MU)
        for name in ("rho1", "rho2", "mu"):
            require_number(getattr(self, name), name, positive=name != "rho2")  # rho2 = 0: the decentralised estimator
            if problem := magnitude_problem(getattr(self, name)):  # the LMI's data would not be finite
                raise DesignError(f"{name} = {problem}")
        require_number(self.decay_rate, "decay_rate", positive=False)
        require_number(self.disk_center, "disk_center", positive=False)
        require_number(self.lmi_margin, "lmi_margin", positive=False)
        for name in ("pinned", "reduce_outputs"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise DesignError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if self.disk_radius is not None:
            require_number(self.disk_radius, "disk_radius", positive=True)
            if self.disk_radius <= self.decay_rate - self.disk_center:
                raise DesignError(
                    f"the disk |s + {self.disk_center}| < {self.disk_radius} lies right of "
                    f"Re(s) = -{self.decay_rate}: no pole can satisfy both; enlarge disk_radius")
        if self.gain_bound is not None:
            require_number(self.gain_bound, "gain_bound", positive=True)
        if self.objective not in ("min_gamma", "min_gain"):
            raise DesignError(f"objective must be 'min_gamma' or 'min_gain', got {self.objective!r}")
        if self.objective == "min_gain" and self.gamma is None:
            raise DesignError("objective 'min_gain' needs a fixed gamma (the H-infinity bound to keep)")
        if self.objective == "min_gamma" and self.gamma is not None:
            raise DesignError(f"gamma = {self.gamma!r} is only used with objective 'min_gain' (objective "
                              "'min_gamma' minimises gamma); remove it or choose objective 'min_gain'")
        if self.gamma is not None:
            require_number(self.gamma, "gamma", positive=True)
        if not isinstance(self.solver, str) or self.solver.upper() not in SOLVERS:
            raise DesignError(f"solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}")
        object.__setattr__(self, "solver", self.solver.upper())
        if not (isinstance(self.solver_options, dict) and all(isinstance(k, str) for k in self.solver_options)):
            raise DesignError(f"solver_options must be a dict of solver keyword arguments, got {self.solver_options!r}")
        if self.backoff is not None:
            require_number(self.backoff, "backoff", positive=False)
            if not self.backoff < 0.5:
                raise DesignError(f"backoff must be in [0, 0.5), got {self.backoff!r}")
        if isinstance(self.sweep_points, bool) or not isinstance(self.sweep_points, (int, np.integer)):
            raise DesignError(f"sweep_points must be an integer, got {self.sweep_points!r}")
        if self.sweep_points < 2:
            raise DesignError(f"sweep_points must be at least 2, got {self.sweep_points}")

    @property
    def mu_given(self) -> bool:
        """False when mu was not given (None: the paper's 1.2 is used), True when it was, even as 1.2."""
        return self._mu_given

    def solver_kwargs(self) -> dict:
        """Solver settings: the defaults for the named solver, updated by ``solver_options``."""
        return {**SOLVERS[self.solver], **self.solver_options}

    @property
    def effective_backoff(self) -> float:
        """The back-off used: ``backoff`` or the solver's default."""
        return BACKOFF[self.solver] if self.backoff is None else float(self.backoff)

    def solver_pole_region(self) -> tuple[float | None, tuple[float, float] | None]:
        """(decay rate, disk) handed to the solver: the requested ones, tightened by the back-off."""
        b = self.effective_backoff
        decay = self.decay_rate * (1 + b) if self.decay_rate > 0 else None
        disk = (self.disk_center, self.disk_radius * (1 - b)) if self.disk_radius else None
        return decay, disk

    def pole_region(self) -> tuple[float | None, tuple[float, float] | None]:
        """(decay rate, disk) as requested, for verification."""
        decay = self.decay_rate if self.decay_rate > 0 else None
        disk = (self.disk_center, self.disk_radius) if self.disk_radius else None
        return decay, disk

    def to_dict(self) -> dict:
        """Plain JSON form."""
        return asdict(self)


def require_number(value, name: str, positive: bool) -> None:
    """Raise :class:`~wingwatch.errors.DesignError` naming ``name`` unless ``value`` is a finite real number,
    at least 0 (above 0 if ``positive``): :func:`~wingwatch.values.checked_number`'s check."""
    checked_number(value, name, sign="positive" if positive else "non-negative", error=DesignError)
