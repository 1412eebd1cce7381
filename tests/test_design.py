"""Tests of the certified LMI design (wingwatch.design).

Every claim is checked against an independent computation: a dense
frequency sweep for H-infinity norms, eigenvalues of the full stacked
N-agent error system for stability, scipy's impulse response for the fault
step, the PBH test for detectability, and the paper's printed poles
(derived outside wingwatch) for its gains.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import scipy.signal

from _error_system import bounded_real_lmi
from wingwatch.design import (
    DesignOptions, InfeasibleDesignError, SpectrumRegion, UndetectableModelError,
    UnverifiedDesignError, centralized_design, compare_designs, fault_step_response,
    load_design_file, reduce_outputs, still_certified, synthesize_gains, verify_gains,
    write_design_file,
)
from wingwatch.design.checks import unstable_unobservable_modes
from wingwatch.errors import DesignError, TopologyError
from wingwatch.estimator import ErrorSystem, EstimatorGains, IntermediateEstimator
from wingwatch.model import LinearModel
from wingwatch.presets import paper_estimator, paper_model
from wingwatch.systems import hinf_norm
from wingwatch.topology import Topology


# independent references ----------------------------------------------------

def sweep_hinf(A, B, C, n=3000) -> float:
    """Peak largest singular value over a dense frequency grid, refined near the peak.

    A lower bound of the H-infinity norm computed without any Hamiltonian;
    negative frequencies are included because A may be complex.
    """
    A, B, C = (np.asarray(M, dtype=complex) for M in (A, B, C))
    I = np.eye(A.shape[0])

    def sigma(w):
        return np.linalg.norm(C @ np.linalg.solve(1j * w * I - A, B), 2)

    top = max(10.0, 10 * np.abs(np.linalg.eigvals(A)).max())
    grid = np.concatenate([-np.logspace(-3, np.log10(top), n)[::-1], [0.0], np.logspace(-3, np.log10(top), n)])
    values = np.array([sigma(w) for w in grid])
    k = int(np.argmax(values))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    fine = np.linspace(lo, hi, 400)
    return float(max(values.max(), max(sigma(w) for w in fine)))


def stacked_poles(estimator, topology, pinned=False) -> np.ndarray:
    A, _, _ = ErrorSystem(estimator, topology, pinned=pinned).stacked_matrices()
    return np.linalg.eigvals(A)


def random_directed_graph(n, seed) -> Topology:
    """A directed graph in which every follower is reachable from the leader."""
    rng = np.random.default_rng(seed)
    edges = [(k, int(rng.integers(0, k))) for k in range(1, n)]  # a spanning tree from the leader
    extra = rng.integers(0, n, size=(n, 2))
    edges += [(int(i), int(j)) for i, j in extra if i != j]
    return Topology.from_edges(n, sorted(set(edges)), directed=True)


@pytest.fixture(scope="module")
def paper_design():
    return synthesize_gains(paper_model(), Topology.paper_both_way())


# the paper's model ------------------------------------------------------------

def test_paper_design_is_verified_against_independent_checks(paper_design):
    topo = Topology.paper_both_way()
    est = paper_design.estimator
    assert paper_design.verification.ok
    # the stacked 4-agent error system is Hurwitz, and its poles are the union of the mode poles
    full = np.sort_complex(stacked_poles(est, topo))
    modes = np.sort_complex(ErrorSystem(est, topo).mode_poles().reshape(-1))
    assert np.max(full.real) < -paper_design.info.options.decay_rate
    np.testing.assert_allclose(full, modes, atol=1e-6)
    # the independently swept H-infinity norm of the stacked system is below the certified gamma
    A, B, C = ErrorSystem(est, topo).stacked_matrices()
    swept = sweep_hinf(A, B, C, n=600)
    assert swept <= paper_design.gamma
    # and it agrees with the largest per-mode norm (orthogonal decoupling of an undirected L)
    assert swept == pytest.approx(paper_design.verification.hinf_norm, rel=1e-3)


def test_paper_design_beats_printed_gains_on_disturbance_rejection(paper_design):
    comparison = compare_designs({"paper": paper_estimator(), "ours": paper_design},
                                 Topology.paper_both_way())
    paper, ours = comparison.summaries
    assert paper.hinf_norm == pytest.approx(0.86, abs=0.01)  # derived outside wingwatch: peak gain about 0.86
    assert paper.dc_gain_disturbance == pytest.approx(0.20, abs=0.01)  # derived outside wingwatch: DC gain about 0.20
    assert ours.hinf_norm < paper.hinf_norm
    assert "comparison on a 4-agent graph" in comparison.report()
    for summary, design in zip(comparison.summaries, (paper_estimator(), paper_design.estimator)):
        # a d common to every UAV: the steady state of the stacked eq. 14 built here, the same for every UAV
        A, B, C = ErrorSystem(design, Topology.paper_both_way()).stacked_matrices(inputs=slice(0, 1))
        steady = -C @ np.linalg.solve(A, B @ np.ones((4, 1)))
        assert summary.dc_gain_common == pytest.approx(abs(steady[0, 0]), rel=1e-9)
    assert ours.dc_gain_common < 0.6 * ours.dc_gain_disturbance  # half the worst mode's with the design
    assert paper.dc_gain_common == pytest.approx(paper.dc_gain_disturbance, rel=1e-3)  # modes alike to rounding
    assert "DC gain of a common d (lambda = 0)" in comparison.report()


def test_paper_gains_analysis_reproduces_printed_poles_and_flags_inactive_term():
    check = verify_gains(paper_estimator(), Topology.paper_both_way())
    assert check.ok and check.hurwitz
    expected = np.sort_complex(np.array([-83.80, -74.34, -10.52, -6.67 + 33.24j, -6.67 - 33.24j]))
    assert check.eigenvalues.size == 3  # {0, 2, 4}
    for poles in check.poles:
        np.testing.assert_allclose(np.sort_complex(poles), expected, atol=0.01)
    assert any("distributed output-error term is inactive" in w for w in check.warnings)


def test_gains_have_no_component_along_the_redundant_output(paper_design):
    reduction = reduce_outputs(paper_model())
    assert reduction.reduced
    v = reduction.null[0]
    np.testing.assert_allclose(v, [1.0, -2.0, 4.0])  # derived outside wingwatch: y1 - 2 y2 + 4 y3 = 0
    g = paper_design.gains
    for K in (g.K1, g.K2, g.K3, g.K4):
        assert np.linalg.norm(K @ v) <= 1e-9 * np.linalg.norm(K) * np.linalg.norm(v)
    assert any("independent output combinations" in m for m in paper_design.info.messages)


def test_certified_gamma_is_recomputed_from_P_not_taken_from_the_solver(paper_design):
    # gamma must satisfy the bounded-real LMI with the returned P and gains at both interval ends
    est, P, gamma = paper_design.estimator, paper_design.info.P, paper_design.gamma
    for lam in (0.0, 4.0):
        A = est.mode_matrix(lam)
        assert np.linalg.eigvalsh(bounded_real_lmi(P, A, est.E1, est.Cf, gamma)).max() < 0
        # with 1 % less gamma the same P no longer works at some end (gamma is tight)
    assert any(np.linalg.eigvalsh(bounded_real_lmi(P, est.mode_matrix(lam), est.E1, est.Cf, 0.99 * gamma)).max() >= 0
               for lam in (0.0, 4.0))


def test_mu_is_a_change_of_coordinates(paper_design):
    """Gains for mu map to gains for mu' (K3' = K3 + (S - S') K1) with the same poles, norm and certificate.

    In xi = [e_x; e_f - S e_x] coordinates a change of mu is the state map
    T = [[I, 0], [S - S', I]], so P' = T^-T P T^-1 must certify the same gamma.
    """
    from wingwatch.design.lmi import certified_bounds
    from wingwatch.estimator import EstimatorGains

    m, g, est = paper_model(), paper_design.gains, paper_design.estimator
    S, S2 = g.mu * m.F.T, 0.6 * m.F.T
    g2 = EstimatorGains(g.K1, g.K2, g.K3 + (S - S2) @ g.K1, g.K4 + (S - S2) @ g.K2,
                        rho1=g.rho1, rho2=g.rho2, mu=0.6)
    est2 = IntermediateEstimator(m, g2)
    for lam in (0.0, 2.0, 4.0):
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(est2.mode_matrix(lam))),
                                   np.sort_complex(np.linalg.eigvals(est.mode_matrix(lam))), rtol=1e-8)
    topo = Topology.paper_both_way()
    assert ErrorSystem(est2, topo).hinf_norm() == pytest.approx(ErrorSystem(est, topo).hinf_norm(), rel=1e-8)
    T = np.block([[np.eye(4), np.zeros((4, 1))], [S - S2, np.eye(1)]])
    Ti = np.linalg.inv(T)
    P2 = Ti.T @ paper_design.info.P @ Ti
    bounds = certified_bounds(P2, [est2.mode_matrix(v) for v in (0.0, 4.0)], est2.E1, est2.Cf)
    assert bounds["lyapunov"] and bounds["gamma"] == pytest.approx(paper_design.gamma, rel=1e-6)


def test_two_point_lmi_and_centralized_lmi_accept_each_others_solutions(paper_design):
    """The N-agent LMI with P_big = I kron P and the two-corner LMI have the same feasible set
    (undirected L: orthogonal decoupling, then convexity in lambda). Check both directions at
    the two solutions, with numpy (not the cvxpy model that produced them)."""
    from wingwatch.design.lmi import certified_bounds

    m, topo, options = paper_model(), Topology.paper_both_way(), paper_design.info.options
    T = reduce_outputs(m).T
    est0 = IntermediateEstimator(m, _zero_gains(m))
    A1, E1, C1, Cf = est0.A1, est0.E1, T @ est0.C1, est0.Cf
    L, I = topo.laplacian(), np.eye(4)

    def centralized_max_eig(P, Y1, Y2, gamma):
        PA = np.kron(I, P @ A1 - 0.5 * Y1 @ C1) - np.kron(L, 0.5 * Y2 @ C1)
        Pb, E, C = np.kron(I, P), np.kron(I, E1), np.kron(I, Cf)
        brl = np.block([[PA + PA.T, Pb @ E, C.T], [E.T @ Pb, -gamma * np.eye(8), np.zeros((8, 4))],
                        [C, np.zeros((4, 8)), -gamma * np.eye(4)]])
        return np.linalg.eigvalsh(brl).max()

    P = paper_design.info.P
    Y1, Y2 = P @ paper_design.gains.Kbar1 @ T.T, P @ paper_design.gains.Kbar2 @ T.T
    assert centralized_max_eig(P, Y1, Y2, paper_design.gamma) < 0
    central = centralized_design(m, topo, options)
    assert central["status"].startswith("optimal")
    Pc, Y1c, Y2c, gc = central["P"], central["Y1"], central["Y2"], central["gamma"]
    assert centralized_max_eig(Pc, Y1c, Y2c, gc * (1 + 1e-6)) < 0
    K1, K2 = np.linalg.solve(Pc, Y1c) @ T, np.linalg.solve(Pc, Y2c) @ T
    from wingwatch.estimator import EstimatorGains

    est_c = IntermediateEstimator(m, EstimatorGains.from_stacked(K1, K2, 4))
    bounds = certified_bounds(Pc, [est_c.mode_matrix(v) for v in (0.0, 4.0)], est_c.E1, est_c.Cf)
    assert bounds["lyapunov"] and bounds["gamma"] <= gc * (1 + 1e-5)
    # so the two optima coincide in exact arithmetic; the solver can only be less accurate
    assert gc >= paper_design.gamma * (1 - 1e-4)


# random graphs ------------------------------------------------------------------

@pytest.mark.parametrize("seed", [1, 2])
def test_undirected_random_graph_design(seed):
    topo = Topology.random_geometric_like(12, 4.0, seed)
    result = synthesize_gains(paper_model(), topo)
    est = result.estimator
    assert np.max(stacked_poles(est, topo).real) < 0
    lo, hi = topo.spectrum_interval()
    for lam in (lo, 0.5 * (lo + hi), hi):
        assert sweep_hinf(est.mode_matrix(lam), est.E1, est.Cf, n=500) <= result.gamma


def test_leader_pinned_design_uses_the_distributed_term():
    rng = np.random.default_rng(3)
    topo = Topology.random_geometric_like(10, 3.0, 3)
    pinning = (rng.random(10) < 0.3).astype(float)
    pinning[0] = 1.0
    topo = Topology(topo.adjacency_sparse, pinning=pinning)
    result = synthesize_gains(paper_model(), topo, DesignOptions(pinned=True))
    region = result.info.region
    assert region.pinned and region.vertices[0].real > 0  # L + G is positive definite
    est = result.estimator
    assert np.max(stacked_poles(est, topo, pinned=True).real) < 0
    np.testing.assert_allclose(region.vertices.real, topo.spectrum_interval(pinned=True))
    for lam in region.vertices.real:
        assert sweep_hinf(est.mode_matrix(lam), est.E1, est.Cf, n=500) <= result.gamma
    assert not any("inactive" in w for w in result.verification.warnings)


@pytest.mark.parametrize("seed", [4, 5])
def test_directed_graph_design_certifies_a_polygon(seed):
    topo = random_directed_graph(8, seed)
    values = topo.laplacian_eigenvalues()
    assert np.abs(values.imag).max() > 1e-6  # a genuinely complex spectrum
    result = synthesize_gains(paper_model(), topo)
    region = result.info.region
    assert not region.is_interval and region.contains(values)
    est = result.estimator
    assert np.max(stacked_poles(est, topo).real) < 0
    # per-mode bound at the actual complex eigenvalues and at interior points of the polygon
    rng = np.random.default_rng(seed)
    weights = rng.dirichlet(np.ones(region.vertices.size), size=3)
    for lam in np.concatenate([values[np.argsort(-np.abs(values.imag))[:2]], weights @ region.vertices]):
        assert sweep_hinf(est.mode_matrix(lam), est.E1, est.Cf, n=500) <= result.gamma
    # the coupled (non-normal) system's norm is reported next to the per-mode bound: against a sweep of
    # the stacked N (n + q) system (a lower bound, equal to 1e-3 with the refinement at its peak)
    A, B, C = ErrorSystem(est, topo).stacked_matrices()
    swept = sweep_hinf(A, B, C, n=600)
    reported = result.verification.global_hinf_norm
    assert reported >= swept * (1 - 1e-6)
    assert reported == pytest.approx(swept, rel=1e-3)


# refusals -----------------------------------------------------------------------

def test_zero_gains_fail_verification_as_marginal():
    """K = 0 leaves the model's pole at 0 (computed at -8e-14): verification must fail, not pass on rounding."""
    zero = IntermediateEstimator(paper_model(), EstimatorGains(np.zeros((4, 3)), np.zeros((4, 3)),
                                                               np.zeros((1, 3)), np.zeros((1, 3))))
    check = verify_gains(zero, Topology.paper_both_way())
    assert not check.ok and not check.hurwitz
    assert any("not left of 0 by more than rounding" in failure for failure in check.failures)


@pytest.mark.parametrize("mu", [1.2, 100.0, 1e4])
def test_undetectable_model_is_refused_with_the_reason(mu):
    m = paper_model()
    options = DesignOptions(mu=mu)
    unstable = LinearModel(A=np.diag([1.0, -1.0, -2.0]), B=np.ones((3, 1)), C=[[0.0, 1.0, 0.0], [0, 0, 1.0]],
                           E=np.ones((3, 1)), F=[[0.0], [1.0], [0.0]])
    with pytest.raises(UndetectableModelError, match=r"\(A, C\) is not detectable: the modes 1 of A are not "
                                                     r"asymptotically stable \(Re >= 0\)"):
        synthesize_gains(unstable, Topology.paper_both_way(), options)
    # a mode at 0 is marginally stable, not unstable: the message says what fails, Re >= 0
    marginal = LinearModel(A=np.diag([0.0, -1.0, -2.0]), B=np.ones((3, 1)), C=[[0.0, 1.0, 0.0], [0, 0, 1.0]],
                           E=np.ones((3, 1)), F=[[0.0], [1.0], [0.0]])
    with pytest.raises(UndetectableModelError) as caught:
        synthesize_gains(marginal, Topology.paper_both_way(), options)
    assert ("(A, C) is not detectable: the modes 0 of A are not asymptotically stable (Re >= 0) and do not appear "
            "in the outputs y = C x") in str(caught.value) and "unstable" not in str(caught.value)
    # a fault that a constant state offset hides: A F = 0 and C F = 0
    hidden = LinearModel(A=[[0.0, 0.0], [0.0, -1.0]], B=[[0.0], [1.0]], C=[[0.0, 1.0]], E=[[0.0], [1.0]],
                         F=[[1.0], [0.0]])
    with pytest.raises(UndetectableModelError, match=r"rank \[\[A, F\], \[C, 0\]\] = 2 < n \+ q = 3"):
        synthesize_gains(hidden, Topology.paper_both_way(), options)
    assert m.structure().augmented_detectable


@pytest.mark.parametrize("mu", [1.2, 100.0, 1e4])
def test_detectability_of_the_paper_model_does_not_depend_on_mu(mu):
    """A1 = T^-1 [[A, F], [0, 0]] T with T = [[I, 0], [mu F^T, I]]: the paper's model is detectable for every mu.

    At mu = 100 and 1e4 the SDP may still fail numerically (A1 grows like mu^2), but then the reason
    given is that failure, naming mu, not an undetectable model.
    """
    model = paper_model()
    A, C, F = model.A, model.C, model.F
    n, q = model.n_states, model.n_faults
    est = IntermediateEstimator(model, _zero_gains(model, mu=mu))
    T = np.block([[np.eye(n), np.zeros((n, q))], [mu * F.T, np.eye(q)]])
    np.testing.assert_allclose(T @ est.A1 @ np.linalg.inv(T), np.block([[A, F], [np.zeros((q, n + q))]]),
                               atol=1e-9 * max(1.0, np.abs(est.A1).max()))
    # PBH by hand on the mu-free pair: every eigenvalue with Re >= 0 (only the fault integrator 0) is observable
    A_aug, C_aug = np.block([[A, F], [np.zeros((q, n + q))]]), np.hstack([C, np.zeros((C.shape[0], q))])
    for lam in np.linalg.eigvals(A_aug)[np.linalg.eigvals(A_aug).real > -1e-7]:
        sv = np.linalg.svd(np.vstack([lam * np.eye(n + q) - A_aug, C_aug]), compute_uv=False)
        assert sv[-1] > 1e-6 * sv[0]
    try:
        result = synthesize_gains(model, Topology.paper_both_way(), DesignOptions(mu=mu))
    except InfeasibleDesignError as exc:
        assert mu > 10 and "failed numerically" in str(exc) and f"mu = {mu:g}" in str(exc)
    else:
        assert result.verification.ok


def test_pbh_on_A1_matches_the_model_level_condition():
    """(A1, C1) detectable  <=>  (A, C) detectable and rank [[A, F], [C, 0]] = n + q."""
    rng = np.random.default_rng(7)
    agree, outcomes = 0, set()
    for trial in range(40):
        n, p = 3, int(rng.integers(1, 3))
        A = rng.integers(-2, 3, size=(n, n)).astype(float)
        C = rng.integers(-1, 2, size=(p, n)).astype(float)
        F = rng.integers(-1, 2, size=(n, 1)).astype(float)
        if not np.any(F):
            continue
        model = LinearModel(A=A, B=np.ones((n, 1)), C=C, E=np.ones((n, 1)), F=F)
        est = IntermediateEstimator(model, _zero_gains(model))
        direct = unstable_unobservable_modes(est.A1, est.C1).size == 0
        assert direct == model.structure().augmented_detectable
        # PBH by hand: detectable iff rank [lambda I - A1; C1] = n + q at every eigenvalue with Re >= 0
        A1, C1 = est.A1, est.C1
        size = A1.shape[0]
        by_hand = True
        for lam in np.linalg.eigvals(A1):
            if lam.real < -1e-7:
                continue
            sv = np.linalg.svd(np.vstack([lam * np.eye(size) - A1, C1.astype(complex)]), compute_uv=False)
            by_hand &= bool(sv[-1] > 1e-6 * max(1.0, sv[0]))
        assert by_hand == direct, (trial, A, C, F)
        outcomes.add(by_hand)
        agree += 1
    assert agree >= 30
    assert outcomes == {True, False}  # both verdicts were exercised


def _zero_gains(model, mu=1.2):
    n, q, p = model.n_states, model.n_faults, model.n_outputs
    return EstimatorGains(np.zeros((n, p)), np.zeros((n, p)), np.zeros((q, p)), np.zeros((q, p)), mu=mu)


def test_disconnected_graph_is_refused_naming_the_agents():
    topo = Topology.from_edges(5, [(0, 1), (1, 2), (3, 4)])
    with pytest.raises(TopologyError, match="disconnected.*F3, F4"):
        synthesize_gains(paper_model(), topo)
    directed = Topology.from_edges(3, [(1, 0), (1, 2)], directed=True)  # F2 hears nobody
    with pytest.raises(TopologyError, match="directed path.*F2"):
        synthesize_gains(paper_model(), directed)


def test_impossible_pole_region_is_infeasible_not_a_result():
    with pytest.raises(InfeasibleDesignError, match="decay rate 50"):
        synthesize_gains(paper_model(), Topology.paper_both_way(), DesignOptions(decay_rate=50.0))


def test_a_decay_rate_the_gain_bound_forbids_is_reported_infeasible_naming_both():
    """docs/design.md section 4: alpha = 5 with the gain bound 200 is infeasible on the paper's model. Clarabel
    fails numerically there; the error says infeasible and names the two requirements, not only the failure,
    and the largest decay rate it names is one a design then achieves (verified independently)."""
    with pytest.raises(InfeasibleDesignError) as caught:
        synthesize_gains(paper_model(), Topology.paper_both_way(), DesignOptions(decay_rate=5.0))
    message = str(caught.value)
    assert ("The design LMIs probably have no solution with decay rate 5 1/s and gain bound 200 together, and "
            "CLARABEL solves them when any one of these is dropped") in message
    assert "failed numerically" not in message
    # the verdict is on the LMIs, and the gain bound is named as what it caps: a surrogate of the gains' norms
    assert ("so this does not show that no gains meet the requirements, only that these LMIs cannot certify any. "
            "The gain bound caps ||Y|| / lambda_min(P), for Y = P [K1; K3] and P [K2; K4], which is at least the "
            "gains' norms |[K1; K3]| and |[K2; K4]|: gains within the bound may exist that it cannot certify. "
            "Relax one of them (a larger gain_bound") in message
    assert "requirements are infeasible" not in message and "too demanding" not in message
    largest = float(re.search(r"they certify gains up to decay rate ([0-9.]+) 1/s", message).group(1))
    assert 4.5 < largest < 5.0
    achieved = synthesize_gains(paper_model(), Topology.paper_both_way(), DesignOptions(decay_rate=largest))
    assert -np.linalg.eigvals(achieved.estimator.mode_matrix(4.0)).real.max() >= largest * (1 - 1e-6)
    free = synthesize_gains(paper_model(), Topology.paper_both_way(), DesignOptions(decay_rate=5.0, gain_bound=None))
    assert free.verification.ok  # "when any one of them is dropped": here the gain bound


def test_a_gain_bound_no_stable_gains_meet_is_named_without_a_decay_rate_search(monkeypatch):
    """Gain bound 1e-3 on the paper's model: not even stable gains (decay rate 0) exist under it, so the error
    names the gain bound alone. The diagnosis used to drop the stability with the decay rate (the disk alone
    holds unstable poles), blame the decay rate, and bisect it towards 0 forever, one SDP per halving (minutes);
    the SDPs are counted here so that a search without end fails instead of hanging."""
    import wingwatch.design.synthesis as synthesis

    solves = []
    original = synthesis._Problem.solve

    def counted(self):
        solves.append(1)
        if len(solves) > 40:
            raise AssertionError("the infeasibility diagnosis keeps solving SDPs")
        return original(self)

    monkeypatch.setattr(synthesis._Problem, "solve", counted)
    with pytest.raises(InfeasibleDesignError,
                       match=r"probably have no solution with gain bound 0\.001, and CLARABEL solves them without "
                             r"it.*a larger gain_bound"):
        synthesize_gains(paper_model(), Topology.paper_both_way(), DesignOptions(gain_bound=1e-3))


def test_the_decay_rate_bisection_of_a_diagnosis_ends_when_only_stability_is_feasible(monkeypatch):
    """A decay rate search whose every positive rate is infeasible stops after _DECAY_BISECTION_STEPS SDPs
    with (0, the smallest rate tried), which the message words as stable gains but none at that rate."""
    import wingwatch.design.synthesis as synthesis

    tried = []

    def only_stable(data, region, options, coordinates):
        tried.append(options.decay_rate)
        if len(tried) > 100:  # it used to halve hi to 5e-324 and then try 0 (feasible) forever
            raise AssertionError("the decay rate bisection does not end")
        return options.decay_rate == 0

    monkeypatch.setattr(synthesis, "_feasible", only_stable)
    lo, hi = synthesis._largest_decay_rate(None, None, DesignOptions(decay_rate=4.0), None)
    assert lo == 0 and hi == 4.0 / 2 ** synthesis._DECAY_BISECTION_STEPS
    assert len(tried) == synthesis._DECAY_BISECTION_STEPS


def test_a_huge_mu_is_named_when_the_gains_fail_verification():
    """A 3-state model at mu = 1e6: the solver returns gains that are not even stable, and the error names
    mu with ||A1|| / ||[[A, F], [0, 0]]|| computed here from A1 = T^-1 [[A, F], [0, 0]] T."""
    A = np.array([[-1.0, 1.0, 0.0], [0.0, -2.0, 1.0], [0.5, 0.0, -3.0]])
    F = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    model = LinearModel(A, np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]), np.array([[1.0, 0, 0], [0, 1.0, 1.0]]),
                        E=np.array([[0.2], [0.1], [0.3]]), F=F)
    mu = 1e6
    with pytest.raises((UnverifiedDesignError, InfeasibleDesignError)) as caught:
        synthesize_gains(model, Topology.family("star", 4), DesignOptions(mu=mu))
    T = np.block([[np.eye(3), np.zeros((3, 2))], [mu * F.T, np.eye(2)]])
    A_aug = np.block([[A, F], [np.zeros((2, 5))]])
    growth = np.linalg.norm(np.linalg.solve(T, A_aug @ T), 2) / np.linalg.norm(A_aug, 2)
    message = str(caught.value)
    assert f"mu = 1e+06 makes ||A1|| (eq. 16, growing like mu^2 ||F||^2) {growth:.3g} times" in message
    assert "Choose a smaller mu" in message
    if isinstance(caught.value, UnverifiedDesignError):
        assert "(design options: rho1 = 0.5, rho2 = 0.5, mu = 1e+06, decay rate 1 1/s" in message


def test_negative_zero_is_printed_as_zero_in_messages_and_reports():
    """The disk centre 0 negated ("of -0") and a corner's real part -0.0 ("-0-0.04751j") read as 0."""
    with pytest.raises(InfeasibleDesignError) as caught:
        synthesize_gains(paper_model(), Topology.paper_both_way(), DesignOptions(decay_rate=50.0))
    assert "poles within 100 rad/s of 0," in str(caught.value)
    region = SpectrumRegion.polygon([complex(-0.0, -0.04751), 2 + 0j, complex(-0.0, 0.04751)])
    assert "corners 0-0.04751j, 2+0j, 0+0.04751j" in region.describe()
    assert not re.search(r"-0(?![.\d])", region.describe())


def test_bad_options_are_refused():
    with pytest.raises(DesignError, match="needs a fixed gamma"):
        DesignOptions(objective="min_gain")
    with pytest.raises(DesignError, match="solver must be one of"):
        DesignOptions(solver="MOSEK")
    with pytest.raises(DesignError, match="no pole can satisfy both"):
        DesignOptions(decay_rate=5.0, disk_radius=2.0)


@pytest.mark.parametrize("kwargs, message", [
    (dict(sweep_points="abc"), "sweep_points must be an integer"),
    (dict(sweep_points=True), "sweep_points must be an integer"),
    (dict(sweep_points=3.7), "sweep_points must be an integer"),
    (dict(backoff="x"), "backoff must be a non-negative finite number, got .x."),
    (dict(objective="min_gain", gamma="abc"), "gamma must be a positive finite number, got .abc."),
    (dict(gamma=0.3), "gamma = 0.3 is only used with objective 'min_gain'"),
    (dict(rho1="0.5"), "rho1 must be a positive finite number"),
    (dict(mu=True), "mu must be a positive finite number, got True"),
    (dict(pinned="no"), "pinned must be true or false"),
    (dict(reduce_outputs="no"), "reduce_outputs must be true or false"),
    (dict(solver=3), "solver must be one of"),
    (dict(solver_options={1: 2}), "solver_options must be a dict"),
])
def test_wrongly_typed_options_are_refused_naming_the_field(kwargs, message):
    with pytest.raises(DesignError, match=message):
        DesignOptions(**kwargs)


@pytest.mark.parametrize("solver", ["CLARABEL", "SCS"])
def test_unknown_solver_setting_is_a_design_error_naming_it(solver):
    options = DesignOptions(solver=solver, solver_options={"bogus": 1})
    with pytest.raises(DesignError, match="solver_options bogus"):
        synthesize_gains(paper_model(), Topology.paper_both_way(), options)
    with pytest.raises(DesignError, match="solver_options bogus"):
        centralized_design(paper_model(), Topology.paper_both_way(), options)


def test_a_wrong_solver_answer_is_caught(monkeypatch):
    """If the solver returned a bad P / gains with status optimal, verification must refuse them."""
    import wingwatch.design.synthesis as synthesis

    original = synthesis._Problem.solution

    def corrupted(self):
        P, Y1, Y2, gamma = original(self)
        return P, Y1, -30.0 * Y2, gamma  # a large wrong-sign distributed gain

    monkeypatch.setattr(synthesis._Problem, "solution", corrupted)
    with pytest.raises(UnverifiedDesignError, match="fail verification") as info:
        synthesize_gains(paper_model(), Topology.paper_both_way())
    assert info.value.reason == "unverified" and not info.value.verification.ok


def test_verification_fails_for_unstable_gains():
    est = paper_estimator()
    g = est.gains
    flipped = IntermediateEstimator(est.model, type(g)(-g.K1, g.K2, -g.K3, g.K4))
    check = verify_gains(flipped, [0.0, 2.0, 4.0], gamma=1.0)
    assert not check.ok and not check.hurwitz
    assert any("not Hurwitz" in f for f in check.failures)
    assert "FAILED" in check.report()


# spectrum regions and topology changes ----------------------------------------

def test_interval_design_stays_valid_for_a_larger_formation():
    region = SpectrumRegion.interval(0.0, 14.0)
    result = synthesize_gains(paper_model(), region)
    big = Topology.random_geometric_like(300, 5.0, 11)
    lo, hi = big.spectrum_interval()
    assert hi < 14.0
    ok, reason = still_certified(result, big)
    assert ok and "lie in the certified" in reason
    # direct check at every one of the 300 eigenvalues, independent of the certificate
    check = verify_gains(result.estimator, big, gamma=result.gamma)
    assert check.ok and check.eigenvalues.size > 50
    small = Topology.random_geometric_like(40, 5.0, 12)
    assert np.max(stacked_poles(result.estimator, small).real) < 0
    # above DENSE_SPECTRUM_LIMIT only the extreme eigenvalues are computed (sparse); the dense spectrum,
    # computed here independently, agrees that every eigenvalue is inside (mean degree 4: at 5 the largest
    # degrees of 2100 UAVs, 13, take lambda_max past the region's 14)
    large = Topology.random_geometric_like(2100, 4.0, 13)
    ok, reason = still_certified(result, large)
    dense = np.linalg.eigvalsh(large.laplacian())
    assert ok and "all 2100 eigenvalues lie in [0, " in reason
    assert dense.min() > -1e-9 and dense.max() < 14.0


def test_still_certified_explains_a_change_outside_the_region(paper_design):
    ok, reason = still_certified(paper_design, [0.0, 3.0, 4.0])
    assert ok and "certified interval [0, 4]" in reason
    ok, reason = still_certified(paper_design, [0.0, 60.0])
    assert not ok and "outside" in reason
    # a follower leaving without rewiring: the reason says who lost the leader
    cut, _ = Topology.paper_fig4().remove_agent(2, rewire="none")
    ok, reason = still_certified(paper_design, cut)
    assert "no longer receive" in reason


def test_a_gain_check_tells_the_uavs_a_departure_cut_off_from_those_cut_off_from_the_start(paper_design):
    """L-F1-F2-F3 with F4 alone from the start; F2 leaves without rewiring. The check of the gains (with the
    design's certificate, still_certified, and without one) said "agents F3, F4 no longer receive the leader's
    information", blaming the departure for F4 too."""
    from wingwatch.supervision import GainGuard

    nominal = Topology.from_edges(5, [(1, 0), (2, 1), (3, 2)])
    after, _ = nominal.remove_agent("F2", rewire="none")
    said = ("warning: agent F3 no longer receives the leader's information; agent F4 has not received it from the "
            "start; ")
    for guard in (GainGuard(paper_design.estimator, nominal, certificate=paper_design),
                  GainGuard(paper_design.estimator, nominal)):
        ok, reason = guard.check(paper_design.estimator, [after])
        assert ok and reason.startswith(said), reason
    assert still_certified(paper_design, after, {"F4"})[1].startswith(said)


def test_still_certified_counts_the_eigenvalues_outside_with_multiplicity_and_names_them(paper_design):
    """The complete graph on 6 UAVs has L eigenvalues 0 and 6 (five times): five lie outside [0, 4], not one."""
    graph = Topology.family("complete", 6)
    values = np.linalg.eigvalsh(graph.laplacian())
    assert np.sum(values > 4.0 + 1e-9) == 5 and np.allclose(values[values > 4.0 + 1e-9], 6.0)
    _, reason = still_certified(paper_design, graph)
    assert reason.startswith("5 eigenvalues lie outside the certified region (6 with multiplicity 5), ")
    _, reason = still_certified(paper_design, [0.0, 4.5, 4.5, 5.0, 2.0])
    assert reason.startswith("3 eigenvalues lie outside the certified region (4.5 with multiplicity 2, 5), ")
    _, reason = still_certified(paper_design, [0.0, 4.5])
    assert reason.startswith("1 eigenvalue lies outside the certified region (4.5), ")


def test_a_pair_of_reals_is_designed_for_as_the_interval_it_spans():
    """docs/design.md: a design can be given an interval of graph eigenvalues; (lo, hi) is SpectrumRegion.interval,
    and the design is the region's (same region, same certified gamma)."""
    model = paper_model()
    by_pair = synthesize_gains(model, (0, 6))
    by_region = synthesize_gains(model, SpectrumRegion.interval(0.0, 6.0))
    np.testing.assert_array_equal(by_pair.info.region.vertices, [0.0, 6.0])
    assert by_pair.gamma == pytest.approx(by_region.gamma, rel=1e-6) and by_pair.verification.ok
    pinned = synthesize_gains(model, [0.2, 4.5], DesignOptions(pinned=True))
    assert pinned.info.region.pinned
    assert pinned.info.region.describe() == "interval [0.2, 4.5] of the eigenvalues of L + G"
    with pytest.raises(DesignError, match=r"spectrum interval needs finite lo <= hi, got \[6\.0, 0\.0\]"):
        synthesize_gains(model, (6, 0))


def test_still_certified_samples_the_excess_interval_of_a_large_graph(paper_design, monkeypatch):
    """Above DENSE_SPECTRUM_LIMIT agents a spectrum reaching outside the certified interval is checked at
    points sampled between the interval's end and lambda_max (sparse), not at the dense spectrum; the
    verdicts agree with the dense path's on graphs inside, just outside and far outside [0, 4]."""
    import wingwatch.design.verify as verify

    graphs = [Topology.family("ring", 40), Topology.family("line", 30), Topology.family("star", 30),
              Topology.family("complete", 60), Topology.family("random", 60, mean_degree=4.0, seed=5)]
    exact = [still_certified(paper_design, g) for g in graphs]
    monkeypatch.setattr(verify, "DENSE_SPECTRUM_LIMIT", 20)
    sampled = [still_certified(paper_design, g) for g in graphs]
    assert [ok for ok, _ in sampled] == [ok for ok, _ in exact]
    assert not sampled[3][0] and "points sampled there" in sampled[3][1] and "[0, 60" in sampled[3][1]
    assert sampled[1][0] and "lie in [0, " in sampled[1][1]  # the chain's spectrum is inside [0, 4]


def test_region_containment_and_polygons():
    square = SpectrumRegion.polygon([1 + 1j, 3 + 1j, 3 - 1j, 1 - 1j])
    assert square.contains([2.0, 2.5 + 0.9j, 1 - 1j]) and not square.contains([3.2])
    # covering polygon of disks contains every disk boundary point
    centers, radii = np.array([2.0, 5.0 + 0.0j]), np.array([2.0, 3.0])
    poly = SpectrumRegion.covering_disks(centers, radii)
    theta = np.linspace(0, 2 * np.pi, 200)
    for c, r in zip(centers, radii):
        assert poly.contains(c + r * np.exp(1j * theta))
    assert poly.vertices.real.min() >= -1e-12  # leftmost edge is vertical at Re = 0
    # a directed graph's polygon contains all its eigenvalues
    topo = random_directed_graph(30, 9)
    assert SpectrumRegion.from_topology(topo).contains(topo.laplacian_eigenvalues())
    assert SpectrumRegion.from_dict(poly.to_dict()).contains(poly.vertices)


# objectives, solvers, outputs ------------------------------------------------------

def test_min_gain_keeps_gamma_and_lowers_the_gain(paper_design):
    loose = 2.0 * paper_design.gamma
    result = synthesize_gains(paper_model(), Topology.paper_both_way(),
                              DesignOptions(objective="min_gain", gamma=loose))
    assert result.verification.ok and result.verification.hinf_norm <= loose
    # the gains achieve gamma <= loose: a frequency sweep of the stacked 4-agent error system (a lower
    # bound of its norm) and, tighter, of every mode, with a 1e-3 allowance for the sweep's refinement
    est, topo = result.estimator, Topology.paper_both_way()
    A, B, C = ErrorSystem(est, topo).stacked_matrices()
    assert sweep_hinf(A, B, C, n=600) <= loose
    mode_norms = [sweep_hinf(est.mode_matrix(lam), est.E1, est.Cf, n=600) for lam in (0.0, 2.0, 4.0)]
    assert max(mode_norms) <= loose and max(mode_norms) * (1 - 1e-3) <= result.gamma
    # the returned P proves it: the bounded-real LMI at gamma = loose holds at both ends of [0, 4]
    P = result.info.P
    for lam in (0.0, 4.0):
        assert np.linalg.eigvalsh(bounded_real_lmi(P, est.mode_matrix(lam), est.E1, est.Cf, loose)).max() < 0
    norms, ref = result.verification.gain_norms, paper_design.verification.gain_norms
    assert max(norms["Kbar1"], norms["Kbar2"]) < max(ref["Kbar1"], ref["Kbar2"])


def test_min_gain_refuses_a_gain_bound_cap_too_low_for_its_gamma_naming_both():
    # independent evidence that the LMIs cannot keep gamma = 0.3 within the bound 10: minimising gamma under
    # that bound (the same LMIs, gamma free) gives more than 0.3
    model, topology = paper_model(), Topology.paper_both_way()
    assert synthesize_gains(model, topology, DesignOptions(gain_bound=10.0)).gamma > 0.3
    with pytest.raises(InfeasibleDesignError) as caught:
        synthesize_gains(model, topology, DesignOptions(objective="min_gain", gamma=0.3, gain_bound=10.0))
    assert str(caught.value) == (
        "gamma = 0.3 cannot be certified with the requested pole region within gain bound 10, the cap of the search "
        "for the smallest gain bound (gain_bound; it caps the LMI surrogate ||Y|| / lambda_min(P) of the gains' "
        "norms, so gains within it may exist that the LMIs cannot certify): raise gain_bound, disable it for an "
        "uncapped search, or ask for a larger gamma")


def test_min_gain_finds_a_bound_below_its_cap_that_its_gains_and_report_keep():
    model, topology, cap = paper_model(), Topology.paper_both_way(), 50.0
    result = synthesize_gains(model, topology, DesignOptions(objective="min_gain", gamma=0.3, gain_bound=cap))
    found, gains = result.info.gain_bound, result.gains
    norms = [np.linalg.norm(np.vstack([gains.K1, gains.K3]), 2), np.linalg.norm(np.vstack([gains.K2, gains.K4]), 2)]
    assert max(norms) <= found <= cap
    assert round(found, 2) == 28.91  # docs/design.md: the bound the default cap, 200, finds too
    assert result.verification.hinf_norm <= 0.3
    # the smallest to 5 %: minimising gamma under a bound 5 % lower cannot reach 0.3
    assert synthesize_gains(model, topology, DesignOptions(gain_bound=0.95 * found)).gamma > 0.3
    # the header prints the bound found (to 4 digits, never below it), not the cap, as the surrogate's
    report = result.report().splitlines()
    header = report[1]
    printed = float(re.search(r"gain bound ([\d.]+) on \|\|Y\|\| / lambda_min\(P\) \(the smallest found, cap 50\)",
                              header).group(1))
    assert max(norms) <= found <= printed <= found * (1 + 1e-3) and "gain bound 50," not in header
    # and the gains' own norms next to it (23.2 and 4.5 against a bound of 28.9 on the paper's model)
    line = next(text for text in report if text.startswith("  gains: "))
    shown = [float(x) for x in re.search(r"\|\[K1; K3\]\| = ([\d.]+), \|\[K2; K4\]\| = ([\d.]+) \(the gain bound "
                                         r"([\d.]+) caps", line).groups()]
    np.testing.assert_allclose(shown[:2], norms, rtol=1e-3)
    assert shown[2] == printed and max(norms) < 0.9 * found


def test_min_gain_at_the_default_cap_prints_what_design_md_shows():
    """docs/design.md, section 4: `wingwatch design --preset paper --objective min_gain --gamma 0.3`, the default
    cap 200: 11 SDPs find the bound 28.91, which the header prints with its cap, gains of norms 23.24 and 4.5 and a
    computed norm of 0.258."""
    result = synthesize_gains(paper_model(), Topology.paper_both_way(), DesignOptions(objective="min_gain", gamma=0.3))
    report = result.report()
    assert "gain bound 28.91 on ||Y|| / lambda_min(P) (the smallest found, cap 200), gamma = 0.3" in report
    assert "|[K1; K3]| = 23.24, |[K2; K4]| = 4.5 (the gain bound 28.91 caps" in report
    assert ", 11 SDP(s), " in report and round(result.verification.hinf_norm, 3) == 0.258


@pytest.mark.slow
def test_scs_design_is_verified_or_refused():
    result = synthesize_gains(paper_model(), Topology.paper_both_way(), DesignOptions(solver="SCS"))
    assert result.info.solver == "SCS" and result.verification.ok
    est = result.estimator
    assert sweep_hinf(est.mode_matrix(4.0), est.E1, est.Cf, n=500) <= result.gamma


# transient and files -------------------------------------------------------------

def test_fault_step_response_matches_scipy_impulse(paper_design):
    est = paper_design.estimator
    step = fault_step_response(est, [2.0])
    A = est.mode_matrix(2.0)
    r = est.model.n_disturbances
    _, y = scipy.signal.impulse((A, est.E1[:, [r]], est.Cf, np.zeros((1, 1))), T=step.time)
    np.testing.assert_allclose(step.estimate, 1.0 - y, atol=1e-6)
    expected_overshoot = max(0.0, (1.0 - y).max() - 1.0) * 100
    assert step.overshoot == pytest.approx(expected_overshoot, abs=1e-6)


def _step_figures_per_faulty_agent(est, graph, time):
    """Overshoot (%), crosstalk and 2 % settling time (s) of a unit step fault at each agent in turn, from scipy's
    impulse response of the stacked error system (df/dt = delta at that agent), independently of the expm
    recursion of fault_step_response."""
    A, B, Cf = ErrorSystem(est, graph).stacked_matrices()
    N, q, r, width = graph.n_agents, est.model.n_faults, est.model.n_disturbances, est.E1.shape[1]
    overshoots, crosstalks, settling = [], [], []
    for k in range(N):
        _, y = scipy.signal.impulse((A, B[:, [k * width + r]], Cf, np.zeros((N * q, 1))), T=time)
        fhat = -y[:, 0::q]
        fhat[:, k] += 1.0
        overshoots.append(max(0.0, fhat[:, k].max() - 1.0) * 100)
        crosstalks.append(np.abs(np.delete(fhat, k, axis=1)).max())
        settling.append(time[np.nonzero(np.abs(fhat[:, k] - 1.0) > 0.02)[0][-1] + 1])
    return overshoots, crosstalks, settling


def test_fault_step_response_states_the_worst_case_over_every_agent_where_the_fault_may_be(paper_design):
    """With the default design (synthesized on eq. 28's graph) on the paper's Fig. 4 graph the fault at F3 settles
    slowest (crosstalk 0.0266), but a fault at L leaks more (0.0286): overshoot and crosstalk are the worst over a
    fault at each agent, by scipy's impulse response of the stacked system (df/dt = delta at that agent)
    independently of the expm recursion; the estimate shown is the slowest agent's. Per mode, the overshoot is the
    worst mode's (16 % at lambda = 4, the slowest mode's 11 %)."""
    est, graph = paper_design.estimator, Topology.paper_fig4()
    step = fault_step_response(est, graph)
    N, q, r = graph.n_agents, est.model.n_faults, est.model.n_disturbances
    overshoots, crosstalks, settling = _step_figures_per_faulty_agent(est, graph, step.time)
    slowest = int(np.argmax(settling))
    assert crosstalks[slowest] < 0.95 * max(crosstalks)  # the case the slowest agent's figure understated
    assert step.crosstalk == pytest.approx(max(crosstalks), rel=1e-4)
    assert step.overshoot == pytest.approx(max(overshoots), rel=1e-4)
    assert step.settling_time == pytest.approx(max(settling), rel=1e-9)
    assert step.where == (f"the fault at agent {graph.labels[slowest]} settles slowest; overshoot and crosstalk the "
                          f"worst over the {N} agents where the fault may be")
    modes = [2.0, 0.0, 4.0]
    per_mode = fault_step_response(est, modes)
    expected = []
    for lam in modes:
        _, y = scipy.signal.impulse((est.mode_matrix(lam), est.E1[:, [r]], est.Cf, np.zeros((q, 1))), T=per_mode.time)
        expected.append(max(0.0, (1.0 - y).max() - 1.0) * 100)
    assert per_mode.overshoot == pytest.approx(max(expected), rel=1e-4) and max(expected) > 1.2 * min(expected)
    assert per_mode.where.endswith("settles slowest; overshoot the worst over the 3 graph modes")


def test_the_crosstalk_figures_design_md_quotes_belong_to_their_graphs(paper_design):
    """docs/design.md, section 3: the default design (synthesized on eq. 28's graph) leaks 0.0266 from a fault at
    any agent on eq. 28's graph; on Fig. 4's graph F3's fault settles slowest with crosstalk 0.0266 and L's leaks
    0.0286; gains synthesized on Fig. 4's graph give 0.0260 (F3, slowest) and 0.0279 (L) there."""
    fig4 = Topology.paper_fig4()
    own = synthesize_gains(paper_model(), fig4)
    for est, graph, expected in ((paper_design.estimator, Topology.paper_both_way(), [0.0266] * 4),
                                 (paper_design.estimator, fig4, [0.0286, 0.0286, 0.0266, 0.0266]),
                                 (own.estimator, fig4, [0.0279, 0.0279, 0.0260, 0.0260])):
        time = fault_step_response(est, graph).time
        _, crosstalks, settling = _step_figures_per_faulty_agent(est, graph, time)
        np.testing.assert_allclose(crosstalks, expected, atol=5e-5)
        if graph is fig4:
            assert graph.labels[int(np.argmax(settling))] == "F3"
    worst = compare_designs({"eq. 28": paper_design, "Fig. 4": own}, fig4).summaries
    assert [summary.step.crosstalk for summary in worst] == pytest.approx([0.0286, 0.0279], abs=5e-5)


def test_design_file_round_trip(paper_design, tmp_path):
    path = write_design_file(paper_design, tmp_path / "d" / "design.json")
    data = json.loads(path.read_text())
    for key in ("K1", "K2", "K3", "K4", "rho1", "rho2", "mu", "gamma", "spectrum_region", "poles",
                "verification"):
        assert key in data
    gains = load_design_file(path)
    np.testing.assert_allclose(gains.Kbar1, paper_design.gains.Kbar1)
    np.testing.assert_allclose(gains.Kbar2, paper_design.gains.Kbar2)
    assert data["spectrum_region"]["hi"] == pytest.approx(4.0)
    (tmp_path / "bad.json").write_text('{"K1": [[1]]}')
    with pytest.raises(DesignError, match="lacks K2, K3, K4"):
        load_design_file(tmp_path / "bad.json")
    with pytest.raises(DesignError, match="does not exist"):
        load_design_file(tmp_path / "missing.json")


def test_a_design_file_cut_short_keeps_the_older_one_whole(paper_design, tmp_path, monkeypatch):
    """The design file was written in place: a Ctrl-C half-way left half a JSON file under its name, the design
    written before lost. It is written whole or not at all; uncut, it holds design_to_dict's JSON, as before."""
    from _cut_writes import cut_text_writes

    from wingwatch.design import design_to_dict

    path = write_design_file(paper_design, tmp_path / "design.json", history="older")
    older = path.read_text(encoding="utf-8")
    expected = design_to_dict(paper_design, "older")
    written = json.loads(older)
    assert written.pop("provenance")["history"].endswith(" older")  # its date, of the second written
    assert written == json.loads(json.dumps({k: v for k, v in expected.items() if k != "provenance"}))
    assert older.endswith("}\n") and older.count("\n") > 10  # indented, one final newline
    cut = cut_text_writes(monkeypatch, "design.json")
    with pytest.raises(KeyboardInterrupt):
        write_design_file(paper_design, path, history="newer")
    assert cut and [p.name for p in tmp_path.iterdir()] == ["design.json"]
    assert path.read_text(encoding="utf-8") == older


@pytest.mark.parametrize("change, message", [
    ({"mu": "x"}, "mu must be a positive finite number, got 'x'"),
    ({"rho1": True}, "rho1 must be a positive finite number"),
    ({"K2": "abc"}, "K2 must be a matrix of numbers"),
    ({"K3": [[1, "a"]]}, "K3 must be a matrix of numbers"),
    ({"K4": [[float("nan")] * 3]}, "K4 must hold finite numbers"),
    ({"K1": [[1e308] * 3] * 4}, "K1 has an entry of 1e[+]308"),
    ({"format": "other"}, "format is 'other', not 'wingwatch-design'"),
    ({"version": 99}, "version 99 is newer than this wingwatch reads [(]version 1[)]"),
    ({"version": "1"}, "version must be the integer 1, got '1'"),
])
def test_malformed_design_file_values_name_the_file_and_field(tmp_path, change, message):
    path = tmp_path / "design.json"
    path.write_text(json.dumps({**paper_estimator().gains.to_dict(), **change}))
    with pytest.raises(DesignError, match=f"design file {path}: {message}"):
        load_design_file(path)


@pytest.mark.parametrize("weight", ["rho1", "rho2", "mu"])
def test_design_file_without_a_weight_is_refused_naming_it(paper_design, tmp_path, weight):
    """The gains mean something only with their weights: a file lacking one is not read with a default."""
    data = json.loads(write_design_file(paper_design, tmp_path / "design.json").read_text())
    del data[weight]
    path = tmp_path / "without.json"
    path.write_text(json.dumps(data))
    with pytest.raises(DesignError, match=f"design file {path} lacks {weight}: .*weights rho1, rho2, mu"):
        load_design_file(path)


def test_hinf_norm_agrees_with_sweep_for_paper_gains():
    est = paper_estimator()
    A = est.mode_matrix(2.0)
    assert hinf_norm(A, est.E1, est.Cf)[0] == pytest.approx(sweep_hinf(A, est.E1, est.Cf), rel=1e-4)


def test_reachability_search_matches_networkx():
    """Topology.unreachable_from_leader (sparse breadth-first search) against networkx."""
    import networkx as nx

    rng = np.random.default_rng(21)
    for trial in range(40):
        n = 10
        edges = rng.integers(0, n, size=(9, 2))
        edges = edges[edges[:, 0] != edges[:, 1]]
        for directed in (True, False):
            topo = Topology.from_edges(n, edges, directed=directed)
            g = topo.graph()
            reached = (nx.descendants(g, 0) if directed else nx.node_connected_component(g, 0)) | {0}
            assert topo.unreachable_from_leader() == [k for k in range(n) if k not in reached]



def test_disk_containment_in_a_polygon_against_boundary_points():
    square = SpectrumRegion.polygon([0 - 2j, 4 - 2j, 4 + 2j, 0 + 2j])
    centers, radii = np.array([2.0, 1.0 + 1.0j, 3.5, 2.0]), np.array([1.9, 0.9, 0.6, 2.0])
    rim = np.exp(1j * np.linspace(0, 2 * np.pi, 721))
    for c, r in zip(centers, radii):
        assert square.contains_disks([c], [r]) == square.contains(c + r * rim)
    assert square.contains_disks(centers[:2], radii[:2]) and not square.contains_disks(centers, radii)
    assert not SpectrumRegion.interval(0.0, 4.0).contains_disks([2.0], [0.5])


def test_still_certified_on_a_large_directed_graph_by_its_gershgorin_disks(monkeypatch):
    """Above DENSE_SPECTRUM_LIMIT agents a directed graph is certified when its Gershgorin disks lie in the
    certified polygon (sufficient, no eigenproblem); the exact path, at the dense eigenvalues, agrees."""
    import wingwatch.design.verify as verify
    from wingwatch.design.region import gershgorin_disks

    rng = np.random.default_rng(8)
    n = 60
    ring = [(i, (i + 1) % n) for i in range(n)]
    chords = [tuple(e) for e in rng.integers(0, n, size=(30, 2)) if e[0] != e[1]]
    graph = Topology.from_edges(n, ring + chords, directed=True)
    centers, radii = gershgorin_disks(graph)
    region = SpectrumRegion.covering_disks(centers, radii + 0.5)  # as from_topology builds it above 500 agents
    design = synthesize_gains(paper_model(), region)
    fewer = Topology.from_edges(n, ring + chords[:-5], directed=True)
    exact_ok, _ = still_certified(design, fewer)
    monkeypatch.setattr(verify, "DENSE_SPECTRUM_LIMIT", 20)
    ok, reason = still_certified(design, fewer)
    assert ok and exact_ok and "Gershgorin disks of all 60 rows lie in the certified polygon" in reason
    denser = Topology.from_edges(n, ring + chords + [(i, (i + 7) % n) for i in range(n)], directed=True)
    ok, reason = still_certified(design, denser)  # disks outside: decided at the dense eigenvalues
    assert "Gershgorin" not in reason and ok == still_certified(design, denser.laplacian_eigenvalues())[0]


# argument checks at the entry of the public functions -------------------------

def test_design_entry_points_refuse_wrongly_typed_arguments_naming_them():
    topo = Topology.paper_both_way()
    with pytest.raises(DesignError, match=r"model must be a LinearModel, got str"):
        synthesize_gains("paper", topo)
    with pytest.raises(DesignError, match=r"options must be a DesignOptions.*got dict"):
        synthesize_gains(paper_model(), topo, {"rho1": 1})
    with pytest.raises(DesignError, match=r"region_or_topology must be a Topology, a SpectrumRegion or an interval "
                                          r"\(lo, hi\) of real eigenvalues, got list \[0\.0, 2\.0, 4\.0\]"):
        synthesize_gains(paper_model(), [0.0, 2.0, 4.0])
    with pytest.raises(DesignError, match=r"got str '0 4'"):
        synthesize_gains(paper_model(), "0 4")
    with pytest.raises(DesignError, match=r"model must be a LinearModel"):
        centralized_design("paper", topo)
    with pytest.raises(DesignError, match=r"topology must be a Topology, got SpectrumRegion"):
        centralized_design(paper_model(), SpectrumRegion.interval(0, 4))
    est = paper_estimator()
    with pytest.raises(DesignError, match=r"estimator must be an IntermediateEstimator, got EstimatorGains"):
        verify_gains(est.gains, topo)
    with pytest.raises(DesignError, match=r"target must be a Topology, a SpectrumRegion or an array.*got str"):
        verify_gains(est, "abc")
    with pytest.raises(DesignError, match=r"target must be .*got dict"):
        verify_gains(est, {"lo": 0})
    with pytest.raises(DesignError, match=r"region must be a SpectrumRegion, got tuple"):
        verify_gains(est, topo, region=(0, 4))
    with pytest.raises(DesignError, match=r"new_eigenvalues must be a Topology or an array.*got str"):
        still_certified(verify_gains(est, topo, gamma=10.0), "abc")


def test_verify_gains_refuses_a_gamma_or_P_that_cannot_certify_anything_naming_it():
    """A NaN gamma used to pass every comparison ("PASSED ... vs certified nan"); a P of the wrong shape gave
    numpy's bare ValueError, a NaN one LinAlgError 'SVD did not converge'."""
    est, topo = paper_estimator(), Topology.paper_both_way()
    for gamma in (float("nan"), float("inf"), 0.0, -1.0):
        with pytest.raises(DesignError, match=rf"gamma must be a positive finite number, got {gamma!r}"):
            verify_gains(est, topo, gamma=gamma)
    shape = r"P must be a real symmetric matrix of shape \(5, 5\) \(n \+ q, one agent's error state\)"
    with pytest.raises(DesignError, match=shape + r", got shape \(3, 3\)"):
        verify_gains(est, topo, P=np.eye(3))
    nan = np.eye(5)
    nan[1, 2] = np.nan
    with pytest.raises(DesignError, match=shape + r" with finite entries, got P\[1, 2\] = nan"):
        verify_gains(est, topo, P=nan)
    with pytest.raises(DesignError, match=shape + r", got max \|P - P\^T\| = 1"):
        verify_gains(est, topo, P=np.eye(5) + np.triu(np.ones((5, 5)), 1))
    with pytest.raises(DesignError, match=shape + r", got str"):
        verify_gains(est, topo, P="identity")
    # a P of the right shape that proves nothing still fails verification, as before
    check = verify_gains(est, topo, gamma=10.0, P=-np.eye(5))
    assert not check.ok and "does not prove stability" in check.failures[0]


@pytest.mark.parametrize("region, message", [
    (dict(decay_rate=float("nan")), r"decay_rate must be a non-negative finite number \(1/s\), got nan"),
    (dict(decay_rate=-1.0), r"decay_rate must be a non-negative finite number \(1/s\), got -1\.0"),
    (dict(decay_rate="2"), r"decay_rate must be a non-negative finite number \(1/s\), got '2'"),
    (dict(disk=5.0), r"disk must be a pair \(centre, radius\) in 1/s, got 5\.0"),
    (dict(disk="ab"), r"disk must be a pair \(centre, radius\) in 1/s, got 'ab'"),
    (dict(disk=(1.0, 2.0, 3.0)), r"disk must be a pair"),
    (dict(disk=(np.nan, 50.0)), r"disk centre must be a non-negative finite number \(1/s\), got nan"),
    (dict(disk=(0.0, 0.0)), r"disk radius must be a positive finite number \(1/s\), got 0\.0"),
])
def test_verify_gains_refuses_a_pole_region_that_cannot_be_checked_naming_it(region, message):
    """A NaN decay rate or disk radius used to fail no comparison, so any gains passed its check."""
    with pytest.raises(DesignError, match=message):
        verify_gains(paper_estimator(), Topology.paper_both_way(), **region)


def test_verify_gains_checks_a_pole_region_given_as_an_array():
    """The disk may be any pair (a numpy array too); its check agrees with the poles computed here."""
    est, topo = paper_estimator(), Topology.paper_both_way()
    poles = verify_gains(est, topo).poles
    reach = float(np.abs(poles).max())  # the distance of the farthest pole from 0
    assert verify_gains(est, topo, disk=np.array([0.0, 1.01 * reach])).ok
    assert not verify_gains(est, topo, disk=np.array([0.0, 0.99 * reach])).ok
    slowest = float(-poles.real.max())
    assert verify_gains(est, topo, decay_rate=0.99 * slowest).ok
    assert not verify_gains(est, topo, decay_rate=1.01 * slowest).ok


def test_spectrum_region_refuses_malformed_fields_naming_them():
    with pytest.raises(DesignError, match=r"lo and hi must be real numbers, got lo = 'a'"):
        SpectrumRegion.interval("a", 3)
    with pytest.raises(DesignError, match=r"vertices must be an array of \(complex\) numbers, got str"):
        SpectrumRegion("abc")
    with pytest.raises(DesignError, match=r"vertices must have non-negative real parts.*-5"):
        SpectrumRegion([-5, 3])
    with pytest.raises(DesignError, match=r"polygon vertices must have non-negative real parts"):
        SpectrumRegion.polygon([-1 + 1j, 2, -1 - 1j])
    for make, subject in ((SpectrumRegion, "SpectrumRegion vertices"), (SpectrumRegion.polygon, "polygon vertices")):
        with pytest.raises(DesignError, match=rf"{subject} must be an array of \(complex\) numbers, got dict"):
            make({"lo": 0})
        for bad in ([], [0, np.inf], [np.nan + 1j, 2]):
            with pytest.raises(DesignError, match=rf"{subject} must be a non-empty array of finite \(complex\) num"):
                make(bad)
    with pytest.raises(DesignError, match=r"lo <= hi"):
        SpectrumRegion([3, 1])
    with pytest.raises(DesignError, match=r"convex polygon in counter-clockwise order"):
        SpectrumRegion([1 + 1j, 1 - 1j, 3 + 1j, 3 - 1j])
    with pytest.raises(DesignError, match=r"pinned must be true or false"):
        SpectrumRegion([0, 4], pinned="no")
    with pytest.raises(DesignError, match=r"margin must be a non-negative number"):
        SpectrumRegion([0, 4], margin=-1)
    data = SpectrumRegion.interval(0.0, 4.0).to_dict()
    with pytest.raises(DesignError, match=r"spectrum_region pinned must be true or false, got 'false'"):
        SpectrumRegion.from_dict({**data, "pinned": "false"})
    with pytest.raises(DesignError, match=r"spectrum_region margin must be a non-negative number, got -3"):
        SpectrumRegion.from_dict({**data, "margin": -3})
    with pytest.raises(DesignError, match=r"spectrum_region kind must be"):
        SpectrumRegion.from_dict({**data, "kind": "disk"})
    with pytest.raises(DesignError, match=r"spectrum_region must be a mapping"):
        SpectrumRegion.from_dict([0, 4])
    # rounding noise at zero is still accepted, and a margin-enlarged covering polygon is cut at Re = 0
    assert SpectrumRegion([-1e-15, 4.0]).vertices.real.min() == 0.0
    poly = SpectrumRegion.covering_disks([2.0, 5.0], [2.5, 3.0])
    assert poly.vertices.real.min() >= 0.0 and poly.contains([0.0, 8.0, 2 + 2.4j])
    assert SpectrumRegion.from_dict(poly.to_dict()).contains(poly.vertices)


def test_covering_disks_and_polygon_refuse_what_no_graph_spectrum_gives_naming_it():
    """A negative radius was accepted, radii of another length than the centres broadcast silently, sides=2 gave
    the corner 2+1.6e16j (its two edges are parallel), and a complex vertex without its conjugate made a polygon."""
    with pytest.raises(DesignError, match=r"covering_disks radii must be non-negative, got -1"):
        SpectrumRegion.covering_disks([1.0], [-1.0])
    with pytest.raises(DesignError, match=r"covering_disks radii must be one number or one per centre \(2\), got 1"):
        SpectrumRegion.covering_disks([1.0, 2.0], [1.0])
    with pytest.raises(DesignError, match=r"covering_disks radii must be one number or one per centre \(1\), got 2"):
        SpectrumRegion.covering_disks([1.0], [1.0, 2.0])
    with pytest.raises(DesignError, match=r"covering_disks radii must be a non-empty array of finite numbers"):
        SpectrumRegion.covering_disks([1.0], [np.nan])
    with pytest.raises(DesignError, match=r"covering_disks centers must be a non-empty array of finite numbers"):
        SpectrumRegion.covering_disks([], 1.0)
    for sides in (2, 0, 3.0, True):
        with pytest.raises(DesignError, match=rf"covering_disks sides must be an integer of at least 3, got {sides!r}"):
            SpectrumRegion.covering_disks([1.0], [1.0], sides=sides)
    with pytest.raises(DesignError, match=r"polygon vertices must come with their complex conjugates .*: the "
                                          r"region's corner 1\+1j has its conjugate 1-1j outside it"):
        SpectrumRegion.polygon([1 + 1j])
    with pytest.raises(DesignError, match=r"polygon vertices must come with their complex conjugates"):
        SpectrumRegion.polygon([1 + 1j, 3, 2 - 0.5j])
    with pytest.raises(DesignError, match=r"covering_disks centers must come with their complex conjugates"):
        SpectrumRegion.covering_disks([2 + 1j], [0.5])
    # what is legal still is: one radius for all disks, three sides, a conjugate pair, a segment between them
    assert SpectrumRegion.covering_disks([2.0, 5.0], 1.0).contains([1.0, 6.0, 5 + 1j])
    triangle = SpectrumRegion.covering_disks([2.0], [1.0], sides=3)
    assert triangle.vertices.size == 3 and triangle.contains(2 + np.exp(1j * np.linspace(0, 2 * np.pi, 50)))
    assert SpectrumRegion.polygon([1 + 1j, 1 - 1j]).contains([1.0])
    assert SpectrumRegion.polygon([1 + 1j, 1 - 1j, 3, 2 + 0.3j]).vertices.size == 3  # 2 - 0.3j lies in the hull


def test_the_design_objects_repr_in_one_line(paper_design):
    """The reprs name the verdict and numbers instead of dumping P and every mode (they were 13-15 kB)."""
    gains, gamma, info = paper_design
    for text in (repr(paper_design), repr(info), repr(info.verification)):
        assert "\n" not in text and len(text) < 500
    assert repr(paper_design).startswith(f"DesignResult(gamma={gamma:.6g}, region='interval [0, 4] of the eigenvalues")
    assert f"hinf_norm={info.verification.hinf_norm:.6g}" in repr(info.verification)


def test_a_decentralised_design_rho2_zero_has_no_distributed_gain_and_one_mode_on_every_graph():
    """rho2 = 0: K2 = K4 = 0, and the certified gamma bounds the single block A1 - rho1 Kb1 C1 (swept by hand) that
    every UAV's error obeys on any graph (eq. 14 block diagonal)."""
    result = synthesize_gains(paper_model(), Topology.paper_both_way(), DesignOptions(rho2=0.0))
    gains, est = result.gains, result.estimator
    assert gains.rho2 == 0 and not gains.K2.any() and not gains.K4.any()
    block = est.A1 - gains.rho1 * gains.Kbar1 @ est.C1
    swept = sweep_hinf(block, est.E1, est.Cf, n=600)
    assert swept <= result.gamma and np.max(np.linalg.eigvals(block).real) < -result.info.options.decay_rate
    for graph in (Topology.paper_fig4(), random_directed_graph(7, 3)):
        assert still_certified(result, graph)[0]
        assert ErrorSystem(est, graph).hinf_norm() == pytest.approx(swept, rel=1e-3)
    with pytest.raises(DesignError, match="rho2 must be a non-negative"):
        DesignOptions(rho2=-1.0)


def test_a_comparison_with_a_design_that_is_not_stable_says_so_instead_of_failing():
    """The step response of an error system that is not Hurwitz is None: report() and rows() failed on it."""
    import dataclasses
    import warnings

    from wingwatch.design.compare import compare_designs
    from wingwatch.estimator import IntermediateEstimator
    from wingwatch.presets import paper_estimator
    from wingwatch.topology import Topology

    paper = paper_estimator()
    flipped = dataclasses.replace(paper.gains, K1=-50 * paper.gains.K1, K3=-50 * paper.gains.K3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        comparison = compare_designs({"paper": paper, "flipped": IntermediateEstimator(paper.model, flipped)},
                                     Topology.paper_both_way())
    rows = dict(comparison.rows())
    overshoot = rows["step fault: overshoot (%, worst agent)"]
    assert overshoot[1] == "not stable" and rows["H-inf norm w = [d; df/dt] -> e_f"][1] == "inf"
    assert float(rows["slowest pole real part (1/s)"][1]) > 0 and overshoot[0] != "not stable"
    assert "flipped poles (not stable: no step response):" in comparison.report()


@pytest.mark.parametrize("smallest, cap", [(3.7, None), (3.7, 50.0), (0.02, None), (1234.5, None)])
def test_the_gain_bound_search_finds_a_threshold_to_two_percent(smallest, cap):
    """The search for the smallest feasible gain bound, on a predicate whose threshold is known."""
    from wingwatch.design.synthesis import _bisected

    found = _bisected(lambda bound: bound >= smallest, cap)
    assert smallest <= found <= 1.02 * smallest


def test_the_gain_bound_search_ends_when_every_bound_is_feasible():
    """A predicate true down to 0 (gains near zero keep gamma) used to be halved some 1,100 times, an LMI solve each;
    the search stops at the smallest bound it resolves, and refuses (None) a cap that is not feasible."""
    from wingwatch.design.synthesis import _MIN_GAIN_BOUND, _bisected

    calls = []
    found = _bisected(lambda bound: calls.append(bound) or True, None)
    assert 0 < found <= _MIN_GAIN_BOUND and len(calls) < 30  # 1 halved to 1e-6: 20 steps
    assert _bisected(lambda bound: False, 10.0) is None
