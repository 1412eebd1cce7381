"""Independent verification of estimator gains, and re-verification after a topology change.

Nothing here trusts a solver. For a set of graph eigenvalues (the actual
graph's, or a dense sweep of a certified region) the error modes
A(lambda) = A1 - rho1 Kb1 C1 - rho2 lambda Kb2 C1 are built from the gains,
their poles computed, and the H-infinity norm from w = [d; df/dt] to the
fault estimation error computed by a Hamiltonian level iteration
(:func:`wingwatch.systems.hinf_norm`). When a Lyapunov matrix P comes with
the gains, what it proves on the whole region is recomputed from P
(:func:`wingwatch.design.lmi.certified_bounds`).
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field

import numpy as np

from wingwatch.design.lmi import certified_bounds, lyapunov_matrix
from wingwatch.design.options import require_number
from wingwatch.design.region import SpectrumRegion, gershgorin_disks, region_for
from wingwatch.errors import DesignError
from wingwatch.estimator import STACKED_NORM_LIMIT, ErrorSystem, IntermediateEstimator
from wingwatch.formatting import complex_number, listed, number
from wingwatch.topology import DENSE_SPECTRUM_LIMIT, Topology
from wingwatch.values import checked_number

__all__ = ["Certificate", "Verification", "verify_gains", "still_certified", "points_to_check"]

#: Graphs up to this size are verified at every actual eigenvalue (dense).
DIRECT_EIGENVALUE_LIMIT = 100
#: Relative slack when comparing computed values with certified ones.
REL_TOL = 1e-6
#: Condition number of P beyond which the certificate is reported as fragile.
P_CONDITION_WARN = 1e8


@dataclass(frozen=True)
class Certificate:
    """What a design proves: gains, region, gamma and (from synthesis) the Lyapunov matrix.

    Attributes
    ----------
    estimator : IntermediateEstimator
    region : SpectrumRegion
        Eigenvalues for which the properties hold.
    gamma : float or None
        H-infinity bound from w = [d; df/dt] to e_f for every mode in the region.
    P : ndarray or None
        Common Lyapunov matrix (n + q square) proving it; None for analysed gains.
    decay_rate : float or None
        Every mode pole has Re < -decay_rate.
    disk : (centre, radius) or None
        Every mode pole lies in |s + centre| < radius.
    """

    estimator: IntermediateEstimator
    region: SpectrumRegion
    gamma: float | None
    P: np.ndarray | None = None
    decay_rate: float | None = None
    disk: tuple[float, float] | None = None

    @property
    def pinned(self) -> bool:
        """True when the region describes L + G."""
        return self.region.pinned

    @property
    def gains(self):
        """The certified gains (the estimator's), as :attr:`DesignResult.gains`."""
        return self.estimator.gains


@dataclass
class Verification:
    """Result of checking gains on a set of graph eigenvalues.

    Attributes
    ----------
    hurwitz : bool
        Every checked mode is asymptotically stable.
    spectral_abscissa : float
        Largest real part of all checked mode poles (1/s).
    hinf_norm : float
        Largest per-mode H-infinity norm from w = [d; df/dt] to e_f = f - fhat.
    gamma : float or None
        The bound being checked (certified or requested).
    margins : dict
        ``stability`` (-abscissa), ``gamma`` (gamma - hinf), and, when asked,
        ``decay`` and ``disk`` (distance of the worst pole to the region edge).
    P_condition : float or None
        Condition number of the Lyapunov matrix, when known.
    gain_norms : dict
        Spectral norms of K1..K4, [K1; K3], [K2; K4], and of the effective
        products [K1; K3] C and [K2; K4] C.
    warnings : list of str
        Degenerate gains, fragile certificates, non-normal coupling.
    failures : list of str
        Why ``ok`` is False (empty when it is True).
    ok : bool
    checked : str
        What was checked ("the 3 distinct eigenvalues of L", "64 points of ...").
    eigenvalues : ndarray
        The checked graph eigenvalues.
    poles : ndarray, shape (len(eigenvalues), n + q)
    mode_hinf : ndarray
        Per-eigenvalue H-infinity norms.
    certified : dict or None
        What P proves on the region (:func:`~wingwatch.design.lmi.certified_bounds`).
    global_hinf_norm : float or None
        Norm of the full stacked N-agent system (small directed graphs).
    certificate : Certificate or None
    """

    hurwitz: bool
    spectral_abscissa: float
    hinf_norm: float
    gamma: float | None
    margins: dict
    P_condition: float | None
    gain_norms: dict
    warnings: list[str]
    failures: list[str]
    ok: bool
    checked: str
    eigenvalues: np.ndarray
    poles: np.ndarray
    mode_hinf: np.ndarray
    certified: dict | None = None
    global_hinf_norm: float | None = None
    certificate: Certificate | None = field(default=None, repr=False)

    def __repr__(self) -> str:
        """One line: the verdict and its numbers (:meth:`report` gives every mode and gain norm)."""
        gamma = "None" if self.gamma is None else f"{self.gamma:.6g}"
        return (f"Verification(ok={self.ok}, hurwitz={self.hurwitz}, spectral_abscissa={self.spectral_abscissa:.6g}, "
                f"hinf_norm={self.hinf_norm:.6g}, gamma={gamma}, checked={self.checked!r})")

    def report(self) -> str:
        """Readable multi-line summary."""
        lines = [f"verification: {'PASSED' if self.ok else 'FAILED'} ({self.checked})",
                 f"  Hurwitz for every checked mode: {self.hurwitz} "
                 f"(spectral abscissa {number(self.spectral_abscissa, '.4g')} 1/s)",
                 f"  H-infinity norm w -> e_f (independent): {number(self.hinf_norm, '.6g')}"
                 + (f" vs certified gamma {number(self.gamma, '.6g')}" if self.gamma is not None else "")]
        if self.global_hinf_norm is not None:
            lines.append(f"  H-infinity norm of the full stacked system: {number(self.global_hinf_norm, '.6g')}")
        if self.certified is not None:
            c = self.certified
            lines.append(f"  certificate P: gamma <= {number(c['gamma'], '.6g')}, "
                         f"decay rate >= {number(c['decay'], '.4g')}, "
                         f"pole radius <= {number(c['radius'], '.4g')} on the whole region")
        if self.P_condition is not None:
            lines.append(f"  cond(P) = {number(self.P_condition, '.3g')}")
        lines.append("  margins: " + ", ".join(f"{k} {number(v, '.4g')}" for k, v in self.margins.items()))
        lines.append("  gain norms: " + ", ".join(f"|{k}| {number(v, '.4g')}" for k, v in self.gain_norms.items()))
        lines.extend(f"  warning: {w}" for w in self.warnings)
        lines.extend(f"  FAILED: {f}" for f in self.failures)
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """Plain JSON form (no arrays of poles; see the design file's ``poles``)."""
        return {"ok": self.ok, "hurwitz": self.hurwitz, "spectral_abscissa": self.spectral_abscissa,
                "hinf_norm": self.hinf_norm, "gamma": self.gamma, "margins": dict(self.margins),
                "P_condition": self.P_condition, "gain_norms": dict(self.gain_norms),
                "certified": None if self.certified is None else dict(self.certified),
                "global_hinf_norm": self.global_hinf_norm, "checked": self.checked,
                "warnings": list(self.warnings), "failures": list(self.failures)}


def gain_norms(estimator: IntermediateEstimator) -> dict[str, float]:
    """Spectral norms of the gains and of their effect through C."""
    g, C1 = estimator.gains, estimator.C1
    norms = {name: float(np.linalg.norm(getattr(g, name), 2)) for name in ("K1", "K2", "K3", "K4")}
    norms["Kbar1"] = float(np.linalg.norm(g.Kbar1, 2))
    norms["Kbar2"] = float(np.linalg.norm(g.Kbar2, 2))
    norms["Kbar1 C"] = float(np.linalg.norm(g.Kbar1 @ C1, 2))
    norms["Kbar2 C"] = float(np.linalg.norm(g.Kbar2 @ C1, 2))
    return norms


def points_to_check(target, pinned: bool = False, region: SpectrumRegion | None = None,
                    sweep_points: int = 64) -> tuple[np.ndarray, str]:
    """The graph eigenvalues at which gains are checked, and a sentence saying which.

    Parameters
    ----------
    target : Topology, SpectrumRegion or array_like of eigenvalues
        A graph gives its distinct eigenvalues (of L + G if ``pinned``) up to
        ``DIRECT_EIGENVALUE_LIMIT`` agents, the region holding its spectrum
        (:meth:`SpectrumRegion.from_topology`) beyond; given eigenvalues are
        taken as they are.
    region : SpectrumRegion, optional
        Swept too: its corners and ``sweep_points`` points spread over it
        (:meth:`SpectrumRegion.sample`); a region ``target`` is swept so.

    Returns
    -------
    points : ndarray of complex
        The distinct points, rounding noise such as -1e-15 set to 0.
    checked : str
        Which they are, e.g. "66 points of the interval [0, 4] of the eigenvalues of L".

    Serves :func:`verify_gains` and the gain check after a reconfiguration
    (:func:`~wingwatch.supervision.graph_error_system`), so that both sweep a
    region alike.
    """
    which = "L + G" if pinned else "L"
    points, parts = [], []
    if isinstance(target, Topology):
        if target.n_agents <= DIRECT_EIGENVALUE_LIMIT:
            values = _distinct(target.laplacian_eigenvalues(pinned=pinned))
            points.append(values)
            parts.append(f"the {values.size} distinct eigenvalues of {which} "
                         f"({target.n_agents} agents)")
        else:
            region = region or SpectrumRegion.from_topology(target, pinned=pinned)
    elif not isinstance(target, SpectrumRegion):
        values = _distinct(_eigenvalue_array(target, "target"))
        points.append(values)
        parts.append(f"{values.size} given eigenvalues")
    else:
        region = target if region is None else region
    if region is not None:
        sweep = np.concatenate([region.vertices, region.sample(sweep_points)])
        points.append(sweep)
        parts.append(f"{sweep.size} points of the {region.describe()}")
    return _distinct(np.concatenate(points)), " and ".join(parts)


def _eigenvalue_array(values, name: str,
                      expected: str = "a Topology, a SpectrumRegion or an array of eigenvalues") -> np.ndarray:
    """``values`` as a non-empty 1-D complex array of finite numbers, or a DesignError naming ``name``."""
    if isinstance(values, (str, bytes, dict)):
        raise DesignError(f"{name} must be {expected}, got {type(values).__name__} {values!r}")
    try:
        array = np.asarray(values, dtype=complex).reshape(-1)
    except (TypeError, ValueError):
        raise DesignError(f"{name} must be {expected}, got {type(values).__name__}") from None
    if array.size == 0 or not np.all(np.isfinite(array)):
        raise DesignError(f"{name} eigenvalues must be a non-empty array of finite numbers")
    return array


def _distinct(values: np.ndarray) -> np.ndarray:
    """Values without (near) repeats, with rounding noise such as -1e-15 set to 0."""
    scale = max(1.0, float(np.abs(values).max(initial=0.0)))
    values = np.where(np.abs(values.real) < 1e-12 * scale, 1j * values.imag, values)
    values = np.where(np.abs(values.imag) < 1e-12 * scale, values.real + 0j, values)
    keys = np.round(values / (1e-9 * scale))
    _, index = np.unique(np.column_stack([keys.real, keys.imag]), axis=0, return_index=True)
    return values[np.sort(index)]


def verify_gains(estimator: IntermediateEstimator, target, gamma: float | None = None,
                 pinned: bool = False, *, P: np.ndarray | None = None,
                 region: SpectrumRegion | None = None, decay_rate: float | None = None,
                 disk: tuple[float, float] | None = None, sweep_points: int = 64) -> Verification:
    """Check gains on a graph, a spectrum region, or explicit eigenvalues.

    Parameters
    ----------
    estimator : IntermediateEstimator
        Model and gains to check (synthesised or supplied, e.g. the paper's).
    target : Topology, SpectrumRegion or array_like of eigenvalues
        A graph is checked at its actual eigenvalues (of L + G if ``pinned``;
        a region sweep for graphs above ``DIRECT_EIGENVALUE_LIMIT`` agents), a
        region by a dense sweep including its corners.
    gamma : float, optional
        H-infinity bound to check (positive, finite); the verification fails
        if the computed norm exceeds it.
    P : ndarray, optional
        Lyapunov matrix from a synthesis, real symmetric of shape
        (n + q, n + q); its proof over ``region`` is recomputed and must
        agree with ``gamma``, ``decay_rate``, ``disk``.
    region : SpectrumRegion, optional
        Certified region (also swept) when ``target`` is a graph.
    decay_rate, disk : optional
        Pole-region requirements to check.

    Returns
    -------
    Verification
    """
    if not isinstance(estimator, IntermediateEstimator):
        hint = (" (wrap gains as IntermediateEstimator(model, gains))"
                if type(estimator).__name__ == "EstimatorGains" else "")
        raise DesignError(f"estimator must be an IntermediateEstimator, got "
                          f"{type(estimator).__name__}{hint}")
    if region is not None and not isinstance(region, SpectrumRegion):
        raise DesignError(f"region must be a SpectrumRegion, got {type(region).__name__}")
    if gamma is not None:  # a NaN gamma passed every comparison: "PASSED ... vs certified nan"
        require_number(gamma, "gamma", positive=True)
    decay_rate, disk = _checked_pole_region(decay_rate, disk)
    if P is not None:
        P = lyapunov_matrix(P, estimator.A1.shape[0])
    if isinstance(target, SpectrumRegion):
        pinned = pinned or target.pinned
    points, checked = points_to_check(target, pinned, region, sweep_points)
    system = ErrorSystem(estimator, eigenvalues=points)
    modes = system.modes()
    poles = np.array([m.poles for m in modes])
    mode_hinf = np.array([m.hinf for m in modes])
    abscissa = float(poles.real.max())
    hinf = float(mode_hinf.max())
    failures, warn = [], list(estimator.degeneracies())
    margins = {"stability": -abscissa}
    band = system.marginal_band()
    hurwitz = abscissa < -band
    if not hurwitz:
        worst = points[int(np.argmax(poles.real.max(axis=1)))]
        failures.append(f"not Hurwitz: the mode of eigenvalue {complex_number(worst, real_alone=True)} has a pole "
                        f"with real part {number(abscissa, '.4g')}, not left of 0 by more than rounding "
                        f"({number(band, '.1g')}), so the estimation error does not converge")
    if gamma is not None:
        margins["gamma"] = float(gamma) - hinf
        if hinf > float(gamma) * (1 + REL_TOL) + 1e-12:
            failures.append(f"the computed H-infinity norm {number(hinf, '.6g')} exceeds "
                            f"gamma = {number(gamma, '.6g')}")
    if decay_rate is not None:
        margins["decay"] = -abscissa - decay_rate
        if -abscissa < decay_rate * (1 - REL_TOL):
            failures.append(f"slowest pole real part {number(abscissa, '.4g')} is not left of {number(-decay_rate)}")
    if disk is not None:
        centre, radius = disk
        reach = float(np.abs(poles + centre).max())
        margins["disk"] = radius - reach
        if reach > radius * (1 + REL_TOL):
            failures.append(f"a pole lies {number(reach, '.4g')} from {number(-centre)}, outside the disk of "
                            f"radius {number(radius)}")
    certified, condition = None, None
    if P is not None:
        certified, condition = _check_certificate(estimator, P, region if region is not None else
                                                  region_for(target, pinned), gamma, decay_rate,
                                                  disk, failures, warn)
    global_norm = _stacked_norm(estimator, target, pinned)
    if global_norm is not None and global_norm > hinf * (1 + 1e-4):
        above_gamma = (f", and above gamma = {number(gamma, '.4g')}, which therefore holds per mode only"
                       if gamma is not None and global_norm > gamma * (1 + REL_TOL) else "")
        warn.append(f"the full stacked system has H-infinity norm {number(global_norm, '.4g')} above the largest "
                    f"per-mode norm {number(hinf, '.4g')}{above_gamma}: the directed Laplacian is not normal, and "
                    "the certificate bounds each mode, not the coupled formation")
    certificate = None
    if not failures and (gamma is not None or P is not None):
        certificate = Certificate(estimator, region if region is not None else region_for(target, pinned),
                                  gamma, P, decay_rate, disk)
    return Verification(hurwitz=hurwitz, spectral_abscissa=abscissa, hinf_norm=hinf, gamma=gamma,
                        margins=margins, P_condition=condition, gain_norms=gain_norms(estimator),
                        warnings=warn, failures=failures, ok=not failures, checked=checked,
                        eigenvalues=points, poles=poles, mode_hinf=mode_hinf, certified=certified,
                        global_hinf_norm=global_norm, certificate=certificate)


def _checked_pole_region(decay_rate, disk) -> tuple[float | None, tuple[float, float] | None]:
    """(decay rate, (disk centre, disk radius)) as floats, 1/s, each None if not asked for; DesignError naming the
    one that is not a non-negative decay rate, or a pair of a non-negative centre and a positive radius (the disk
    |s + centre| < radius of :class:`~wingwatch.design.options.DesignOptions`)."""
    if decay_rate is not None:
        decay_rate = checked_number(decay_rate, "decay_rate", sign="non-negative", unit=" (1/s)", error=DesignError)
    if disk is not None:
        try:
            centre, radius = None if isinstance(disk, (str, bytes)) else disk
        except (TypeError, ValueError):
            raise DesignError(f"disk must be a pair (centre, radius) in 1/s, got {disk!r}") from None
        disk = (checked_number(centre, "disk centre", sign="non-negative", unit=" (1/s)", error=DesignError),
                checked_number(radius, "disk radius", unit=" (1/s)", error=DesignError))
    return decay_rate, disk


def _check_certificate(estimator, P, region, gamma, decay_rate, disk, failures, warn):
    """Recompute what P proves at the region's corners; record disagreements."""
    P = np.asarray(P, dtype=float)
    condition = float(np.linalg.cond(P))
    if condition > P_CONDITION_WARN:
        warn.append(f"cond(P) = {number(condition, '.2g')}: the Lyapunov certificate is numerically fragile")
    centre = disk[0] if disk is not None else 0.0
    bounds = certified_bounds(P, [estimator.mode_matrix(v) for v in region.vertices],
                              estimator.E1, estimator.Cf, centre)
    if not bounds["lyapunov"]:
        failures.append("the Lyapunov certificate P does not prove stability at every corner "
                        "of the region (P is not positive definite, or P A + A^T P is not "
                        "negative definite)")
        return bounds, condition
    if gamma is not None and bounds["gamma"] > gamma * (1 + REL_TOL):
        failures.append(f"P proves only gamma <= {number(bounds['gamma'], '.6g')}, not {number(gamma, '.6g')}")
    if decay_rate is not None and bounds["decay"] < decay_rate * (1 - REL_TOL):
        failures.append(f"P proves only decay rate {number(bounds['decay'], '.4g')}, not {number(decay_rate)}")
    if disk is not None and bounds["radius"] > disk[1] * (1 + REL_TOL):
        failures.append(f"P proves only pole radius {number(bounds['radius'], '.4g')}, not {number(disk[1])}")
    return bounds, condition


def _stacked_norm(estimator, target, pinned) -> float | None:
    """H-infinity norm of the full N-agent system for small directed graphs."""
    if not (isinstance(target, Topology) and target.directed and target.n_agents <= STACKED_NORM_LIMIT):
        return None
    return ErrorSystem(estimator, target, pinned=pinned).stacked_hinf_norm()



#: Relative widening of sparse (Lanczos) extreme-eigenvalue estimates, which converge from inside the spectrum.
EXTREME_EIGENVALUE_SLACK = 1e-6


def _spectrum_hull(cert, topology: Topology) -> tuple[float, float] | None:
    """For a large undirected graph and an interval certificate: the interval holding its spectrum, else None.

    Every eigenvalue of a symmetric matrix lies between the extreme two, so
    the hull needs only those (sparse Lanczos, O(edges)) instead of the
    dense spectrum (minutes at N = 10,000). The estimates are widened by
    ``EXTREME_EIGENVALUE_SLACK``; the lower end of an unpinned Laplacian is
    exactly 0. Small graphs take the dense path of the caller.
    """
    if not cert.region.is_interval or topology.directed or topology.n_agents <= DENSE_SPECTRUM_LIMIT:
        return None
    lo, hi = topology.spectrum_interval(pinned=cert.pinned)
    slack = EXTREME_EIGENVALUE_SLACK * max(abs(hi), 1.0)
    return (lo - slack if cert.pinned else 0.0, hi + slack)


def _gershgorin_inside(cert, topology: Topology) -> bool:
    """For a large directed graph and a polygon certificate: whether its Gershgorin disks lie in the polygon.

    Sufficient (every eigenvalue lies in a disk) and O(edges); the dense
    non-symmetric eigenproblem takes many minutes at N = 10,000.
    """
    if not topology.directed or cert.region.is_interval or topology.n_agents <= DENSE_SPECTRUM_LIMIT:
        return False
    return cert.region.contains_disks(*gershgorin_disks(topology, cert.pinned))


def _excess_samples(region: SpectrumRegion, hull: tuple[float, float], n_points: int = 64) -> np.ndarray:
    """Points spread over the parts of ``hull`` outside the interval ``region`` (ends included)."""
    lo, hi = region.vertices.real
    parts = [(hull[0], min(lo, hull[1]))] if hull[0] < lo else []
    parts += [(max(hi, hull[0]), hull[1])] if hull[1] > hi else []
    return np.concatenate([np.linspace(a, b, max(2, n_points // len(parts))) for a, b in parts]).astype(complex)


def still_certified(source, new_eigenvalues, cut_off_at_start: Collection[str] = ()) -> tuple[bool, str]:
    """Do the current gains stay certified after the graph changes?

    Parameters
    ----------
    source : DesignResult, Verification or Certificate
        What the current gains were certified with (a Verification must
        have passed with a gamma).
    new_eigenvalues : array_like or Topology
        Eigenvalues of the new L (or L + G for a pinned certificate), or the
        new graph itself.
    cut_off_at_start : collection of str
        For a new graph: the labels of the agents its starting graph left
        without the leader's information, which the reason's warning of the
        agents it no longer reaches says apart
        (:meth:`~wingwatch.topology.Topology.leader_reach_warning`).

    Returns
    -------
    ok : bool
    reason : str
        Which of three arguments holds: the new eigenvalues lie in the
        certified region; or the stored Lyapunov matrix P still proves the
        bounds at the new eigenvalues; or a direct check of the new modes
        passes. Otherwise what fails.
    """
    cert = _certificate_of(source)
    prefix = ""
    gamma_text = f"gamma = {number(cert.gamma, '.6g')}" if cert.gamma is not None else "stability"
    hull = None
    if isinstance(new_eigenvalues, Topology):
        prefix = new_eigenvalues.leader_reach_warning(cut_off_at_start)
        if new_eigenvalues.directed and cert.gamma is not None:  # the LMIs bound each mode, not the coupling
            gamma_text += " per mode (on a directed graph the coupled formation's norm may exceed it)"
        if _gershgorin_inside(cert, new_eigenvalues):
            return True, prefix + (f"the Gershgorin disks of all {new_eigenvalues.n_agents} rows lie in the "
                                   f"certified {cert.region.describe()}, so every eigenvalue does; {gamma_text} "
                                   f"still holds")
        hull = _spectrum_hull(cert, new_eigenvalues)
        if hull is not None and cert.region.contains(list(hull)):
            return True, prefix + (f"all {new_eigenvalues.n_agents} eigenvalues lie in "
                                   f"[{number(hull[0], '.6g')}, {number(hull[1], '.6g')}], in the certified "
                                   f"{cert.region.describe()}; {gamma_text} still holds")
        values = (new_eigenvalues.laplacian_eigenvalues(pinned=cert.pinned) if hull is None
                  else _excess_samples(cert.region, hull))
    else:
        values = _eigenvalue_array(new_eigenvalues, "new_eigenvalues",
                                   "a Topology or an array of eigenvalues")
    if values.size == 0 or not np.all(np.isfinite(values)):
        raise DesignError("new eigenvalues must be a non-empty array of finite numbers")
    if cert.region.contains(values):
        return True, prefix + (f"all {values.size} eigenvalues lie in the certified "
                               f"{cert.region.describe()}; {gamma_text} still holds")
    beyond = values[~np.array([cert.region.contains([v]) for v in values])]
    outside = _distinct(beyond)
    where = (_outside_text(beyond, outside) if hull is None else
             f"the spectrum, within [{number(hull[0], '.6g')}, {number(hull[1], '.6g')}], reaches outside the "
             "certified region "
             f"({outside.size} points sampled there; the dense spectrum is not computed above "
             f"{DENSE_SPECTRUM_LIMIT} agents)")
    est = cert.estimator
    if cert.P is not None:
        bounds = certified_bounds(cert.P, [est.mode_matrix(v) for v in outside], est.E1, est.Cf,
                                  cert.disk[0] if cert.disk else 0.0)
        if bounds["lyapunov"] and (cert.gamma is None or bounds["gamma"] <= cert.gamma * (1 + REL_TOL)) \
                and (cert.decay_rate is None or bounds["decay"] >= cert.decay_rate * (1 - REL_TOL)):
            return True, prefix + f"{where}, but the stored Lyapunov matrix P still proves {gamma_text} there"
    check = verify_gains(est, outside, gamma=cert.gamma, decay_rate=cert.decay_rate, disk=cert.disk)
    if check.ok:
        return True, prefix + (f"{where}; not covered by the certificate, but a direct check of those modes "
                               f"passes (H-infinity norm {number(check.hinf_norm, '.6g')}, spectral abscissa "
                               f"{number(check.spectral_abscissa, '.4g')})")
    return False, prefix + (f"{where} ({cert.region.describe()}), and the new modes fail: "
                            + "; ".join(check.failures))


def _outside_text(beyond: np.ndarray, distinct: np.ndarray) -> str:
    """"5 eigenvalues lie outside the certified region (6 with multiplicity 5)": the count with multiplicity,
    and the distinct values with theirs (the first :data:`~wingwatch.formatting.LISTED_LIMIT` of them).

    ``beyond`` holds every eigenvalue outside the region, repeats included; ``distinct`` the same without
    repeats (:func:`_distinct`), so that a repeated eigenvalue is not counted as one.
    """
    scale = max(1.0, float(np.abs(beyond).max()))
    counts = [int(np.sum(np.abs(beyond - value) <= 1e-9 * scale)) for value in distinct]
    named = listed(complex_number(value, ".6g", real_alone=True) + (f" with multiplicity {count}" if count > 1
                                                                    else "")
                   for value, count in zip(distinct, counts))
    if beyond.size == 1:
        return f"1 eigenvalue lies outside the certified region ({named})"
    return f"{beyond.size} eigenvalues lie outside the certified region ({named})"


def _certificate_of(source) -> Certificate:
    if isinstance(source, Certificate):
        return source
    cert = getattr(source, "certificate", None)
    if isinstance(cert, Certificate):
        return cert
    raise DesignError("still_certified needs a DesignResult, a passed Verification or a Certificate; "
                      f"got {type(source).__name__} without a certificate")
