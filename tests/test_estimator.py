"""Intermediate estimator and error system against independent computations."""

import control
import numpy as np
import pytest

from _error_system import mode_by_hand
from wingwatch.estimator import ErrorSystem, EstimatorGains, IntermediateEstimator, PerModeNormWarning
from wingwatch.errors import DesignError, ModelError
from wingwatch.presets import paper_estimator, paper_gains, paper_model
from wingwatch.systems import (frequency_response, hinf_norm, is_hurwitz, marginal_band, spectral_abscissa,
                               zoh_discretize)
from wingwatch.topology import Topology


def test_paper_poles_match_notes():
    errors = ErrorSystem(paper_estimator(), Topology.paper_both_way())
    assert errors.is_hurwitz()
    expected = np.sort_complex(np.array([-83.80, -74.34, -10.52, -6.67 + 33.24j, -6.67 - 33.24j]))
    for poles in errors.mode_poles():
        assert np.allclose(np.sort_complex(poles), expected, atol=0.01)


def test_paper_gains_flag_inactive_distributed_term():
    est = paper_estimator()
    assert len(est.degeneracies()) == 1
    assert "distributed" in est.degeneracies()[0]
    # rounding of the printed four-decimal gains leaves entries of order 1e-3 times |C|
    assert np.abs(est.gains.Kbar2 @ est.C1).max() < 2e-3
    assert np.abs(est.gains.Kbar1 @ est.C1).max() > 10
    effect, gain, C = (np.sqrt(np.sum(M * M)) for M in (est.gains.Kbar2 @ est.C1, est.gains.Kbar2, est.C1))
    ratio = effect / (gain * C)  # Frobenius norms, summed by hand
    assert f"|Kbar C| / (|Kbar| |C|) = {ratio:.1e})" in est.degeneracies()[0]
    assert est.degeneracies(rel_tol=0.5 * ratio) == []  # the term counts as inactive up to its own ratio only
    assert len(est.degeneracies(rel_tol=2.0 * ratio)) == 1


def test_augmented_matrices_by_definition():
    est = paper_estimator()
    model, mu = est.model, est.gains.mu
    A, F, E = model.A, model.F, model.E
    A_fs = A + mu * F @ F.T
    assert np.allclose(est.A1[:4, :4], A_fs)
    assert np.allclose(est.A1[4:, :4], -mu * F.T @ A_fs)
    assert np.allclose(est.A1[4:, 4:], -mu * F.T @ F)
    assert np.allclose(est.E1[4:, :1], -mu * F.T @ E)
    assert np.allclose(est.Cf, np.hstack([mu * F.T, [[1.0]]]))


def test_local_dynamics_reproduce_the_error_system():
    """In xi = [x - xhat; eta - etahat], eta = -S x when f = 0, the local dynamics give A1 - rho1 Kb1 C1."""
    est = paper_estimator()
    n, q = 4, 1
    Az, Bz = est.local_dynamics()
    T = np.zeros((n + q, 2 * n + q))
    T[:n, :n], T[:n, n:2 * n] = np.eye(n), -np.eye(n)
    T[n:, :n], T[n:, 2 * n:] = -est.S, -np.eye(q)
    g = est.gains
    assert np.allclose(T @ Az, (est.A1 - g.rho1 * g.Kbar1 @ est.C1) @ T, atol=1e-9)
    # u cancels from the error when the estimator is told the applied input
    u_cols = np.r_[0, 1]  # u_applied, u_estimator (m = 1)
    assert np.allclose(T @ Bz[:, u_cols].sum(axis=1), 0.0)
    # zeta2 enters the error as -rho2 Kb2
    assert np.allclose(T @ Bz[:, -3:], -g.rho2 * g.Kbar2)


def test_eq_12_carries_the_fault_error_f_tilde_for_eq_16_to_follow():
    """docs/math.md: eq. 12 prints F f_i in x~'; with a fault and its rate (f, df/dt != 0) the derivatives of
    the plant (eq. 3) and the estimator (eq. 9) give x~' = A x~ + F f~ + E d - rho1 K1 zeta1, not F f, and
    xi' = (A1 - rho1 Kb1 C1) xi + E1 [d; df/dt] with eq. 16's A1, E1 (one UAV: zeta2 = 0)."""
    est = paper_estimator()
    A, B, C, E, F = (np.asarray(getattr(est.model, name)) for name in "ABCEF")
    g, S = est.gains, est.S
    rng = np.random.default_rng(12)
    x, xhat, etahat, u, d, f, fdot = (rng.normal(size=k) for k in (4, 4, 1, 1, 1, 1, 1))
    fhat = etahat + S @ xhat
    zeta1 = C @ (x - xhat)
    x_dot = A @ x + B @ u + F @ f + E @ d
    xhat_dot = A @ xhat + B @ u + F @ fhat + g.rho1 * g.K1 @ zeta1
    etahat_dot = -S @ F @ etahat - (S @ A + S @ F @ S) @ xhat - S @ B @ u + g.rho1 * g.K3 @ zeta1
    eta_dot = fdot - S @ x_dot  # eta = f - S x
    printed = A @ (x - xhat) + F @ f + E @ d - g.rho1 * g.K1 @ zeta1
    corrected = A @ (x - xhat) + F @ (f - fhat) + E @ d - g.rho1 * g.K1 @ zeta1
    assert np.allclose(x_dot - xhat_dot, corrected) and not np.allclose(x_dot - xhat_dot, printed)
    xi = np.concatenate([x - xhat, f - S @ x - etahat])
    xi_dot = np.concatenate([x_dot - xhat_dot, eta_dot - etahat_dot])
    mode, E1, _ = mode_by_hand(est.model, g, 0.0)  # eq. 16 written out, independently of wingwatch
    assert np.allclose(xi_dot, mode @ xi + E1 @ np.concatenate([d, fdot]))


def test_hinf_norm_against_frequency_sweep_and_python_control():
    est = paper_estimator()
    Ak = est.mode_matrix(2.0)
    norm, peak = hinf_norm(Ak, est.E1, est.Cf)
    omega = np.linspace(0, 200, 40001)
    sweep = np.linalg.svd(frequency_response(Ak, est.E1, est.Cf, omega=omega), compute_uv=False)[:, 0]
    assert norm >= sweep.max() - 1e-9
    assert norm == pytest.approx(sweep.max(), rel=1e-4)
    sys = control.ss(Ak, est.E1, est.Cf, np.zeros((1, 2)))
    mag = np.abs(control.frequency_response(sys, omega).complex).reshape(2, -1)
    assert norm == pytest.approx(np.sqrt((mag ** 2).sum(axis=0)).max(), rel=1e-4)
    assert peak == pytest.approx(omega[np.argmax(sweep)], abs=0.05)  # real system: the peak at w >= 0


def test_a_real_system_peaks_at_a_positive_frequency_a_complex_one_where_it_does():
    """The paper's mode matrices peaked at -33.5 rad/s (the bisection's midpoints come in pairs +-w); a real
    system's gain is even in w. 1 / (s + 1 + 2j) is not: its peak is at w = -2 only."""
    est = paper_estimator()
    for lam in (0.0, 2.0, 4.0):
        norm, peak = hinf_norm(est.mode_matrix(lam), est.E1, est.Cf)
        assert peak > 0 and peak == pytest.approx(33.5, abs=0.1)
    norm, peak = hinf_norm([[-1.0 - 2.0j]], [[1.0]], [[1.0]])
    assert norm == pytest.approx(1.0, rel=1e-7) and peak == pytest.approx(-2.0, abs=1e-3)


def test_the_report_prints_the_graph_s_zero_eigenvalue_and_real_poles_without_rounding():
    text = ErrorSystem(paper_estimator(), Topology.paper_both_way()).report()
    assert "lambda = 0: poles [-83.799, -74.342, -10.522, -6.673+33.235j, -6.673-33.235j]" in text
    assert "e-15" not in text and "+0.000j" not in text and "at 33.5 rad/s" in text


def test_the_report_lists_a_repeated_eigenvalue_once_and_at_most_16_eigenvalues():
    """A star of 8: eigenvalues 0, 1 (6 times), 8, so three lines; a ring of 40: 21 distinct eigenvalues
    2 - 2 cos(2 pi k / 40), so 16 lines and the worst norm, which is the largest of the modes' norms."""
    star = ErrorSystem(paper_estimator(), Topology.family("star", 8)).report()
    assert [line.split(":")[0].strip() for line in star.splitlines() if "lambda" in line] == [
        "lambda = 0", "lambda = 1 (6 modes)", "lambda = 8"]
    ring = ErrorSystem(paper_estimator(), Topology.family("ring", 40))
    text = ring.report()
    assert sum("lambda =" in line and "poles" in line for line in text.splitlines()) == 16
    worst = max(mode.hinf for mode in ring.modes())
    assert f"... 5 more distinct eigenvalues; the largest |T_wef|_inf is {worst:.4g}" in text


def test_hinf_norm_closed_form_second_order():
    # 1 / (s^2 + 2 zeta w s + w^2) peaks at 1 / (2 zeta sqrt(1 - zeta^2) w^2)
    w, zeta = 3.0, 0.1
    A = [[0.0, 1.0], [-w ** 2, -2 * zeta * w]]
    norm, peak = hinf_norm(A, [[0.0], [1.0]], [[1.0, 0.0]])
    assert norm == pytest.approx(1 / (2 * zeta * np.sqrt(1 - zeta ** 2) * w ** 2), rel=1e-7)
    # the gain is flat at its peak, so the peak frequency is known only to ~sqrt(rel_tol)
    assert abs(peak) == pytest.approx(w * np.sqrt(1 - 2 * zeta ** 2), rel=1e-4)


def test_hinf_norm_of_a_pole_on_the_axis_to_rounding_is_infinite_and_verification_reports_it():
    """All-zero gains leave A1's fault integrators at s = 0, computed as +-1e-14: (j0 I - A) was solved near
    singular (a norm of 9e12), or raised LinAlgError in verify_gains; a pole on the axis has no finite norm."""
    import dataclasses

    from wingwatch.design.verify import verify_gains

    estimator = paper_estimator()
    zero = IntermediateEstimator(estimator.model, dataclasses.replace(
        estimator.gains, **{name: 0 * getattr(estimator.gains, name) for name in ("K1", "K2", "K3", "K4")}))
    A = zero.mode_matrix(0.0)
    assert np.abs(np.linalg.eigvals(A)).min() < 1e-10  # the integrators: 0 to rounding
    assert hinf_norm(A, zero.E1, zero.Cf)[0] == np.inf
    verification = verify_gains(zero, Topology.paper_both_way(), gamma=1.0)
    assert not verification.ok and "not left of 0" in " ".join(verification.failures)


def test_hinf_norm_of_a_feedthrough_supremum_peaks_at_infinity():
    """G = -s / (s + 1) = -1 + 1 / (s + 1): |G(jw)| = w / sqrt(1 + w^2) < 1 = ||D||, approached only as w -> inf.

    Reporting w = 1 (where |G| = 0.707) as the peak was wrong; the peak frequency is inf.
    """
    norm, peak = hinf_norm([[-1.0]], [[1.0]], [[1.0]], [[-1.0]])
    assert norm == pytest.approx(1.0, rel=1e-12) and peak == np.inf
    omega = np.logspace(-2, 4, 200)
    assert np.all(omega / np.sqrt(1 + omega ** 2) < norm)  # no finite frequency attains it


@pytest.mark.parametrize("pole, peak_at", [(-1.0, 0.0), (-1.0 - 2.0j, -2.0)])
def test_hinf_norm_with_feedthrough_and_a_finite_peak(pole, peak_at):
    """G = 1/2 + 1 / (s - p): |G(jw)| <= 1/2 + 1 / |jw - p| <= 1/2 + 1 / |Re p|, with equality at w = Im p only."""
    norm, peak = hinf_norm([[pole]], [[1.0]], [[1.0]], [[0.5]])
    assert norm == pytest.approx(0.5 + 1.0 / abs(np.real(pole)), rel=1e-7)
    assert np.isfinite(peak) and peak == pytest.approx(peak_at, abs=1e-3)


def test_dc_gain_matches_frequency_response_at_zero():
    errors = ErrorSystem(paper_estimator(), Topology.paper_both_way())
    dc = errors.dc_gain()
    assert dc[0, 0] == pytest.approx(0.20, abs=0.01)  # derived outside wingwatch: about +0.20 (e_f = f - f_hat)
    est = errors.estimator
    # G(j0) = Cf (0 I - A)^-1 E1, signed; each column from the mode where it is largest, as dc_gain defines it
    responses = np.array([frequency_response(est.mode_matrix(lam), est.E1, est.Cf, omega=[0.0])[0].real
                          for lam in errors.eigenvalues])
    np.testing.assert_allclose(errors.mode_dc_gains(), responses, rtol=1e-9, atol=1e-12)
    worst = np.argmax(np.abs(responses[:, 0, :]), axis=0)  # q = 1: the column's 2-norm is its entry's size
    np.testing.assert_allclose(dc[0], responses[worst, 0, [0, 1]], rtol=1e-9, atol=1e-12)


def _hand_mode_dc_gain(model, gains, lam):
    """-Cf A_lambda^-1 E1 with the matrices of eq. 16 assembled by hand from the model (not the estimator)."""
    A_lam, E1, Cf = mode_by_hand(model, gains, lam)
    return -Cf @ np.linalg.inv(A_lam) @ E1


@pytest.mark.parametrize("scale, worst_d, worst_drift", [(1.0, 4.0, 0.0), (-0.1, 0.0, 4.0)])
def test_dc_gain_takes_each_inputs_worst_mode_with_an_active_distributed_term(scale, worst_d, worst_drift):
    """K2 = s K1, K4 = s K3 (tests/test_simulate.py): the modes' DC gains differ (by 7 % for s = 1), and d's
    worst mode is not df/dt's: lambda = 4 and 0 for s = 1, 0 and 4 for s = -0.1. The mode of the largest
    combined [d, df/dt] gain (lambda = 4 for s = 1) under-reports the df/dt column."""
    g = paper_gains()
    gains = EstimatorGains(g.K1, scale * g.K1, g.K3, scale * g.K3, rho1=g.rho1, rho2=g.rho2, mu=g.mu)
    topology = Topology.paper_both_way()
    errors = ErrorSystem(IntermediateEstimator(paper_model(), gains), topology)
    assert errors.is_hurwitz()
    adjacency = topology.adjacency
    eigenvalues = np.linalg.eigvalsh(np.diag(adjacency.sum(axis=1)) - adjacency)  # 0, 2, 4, 4
    by_hand = np.array([_hand_mode_dc_gain(paper_model(), gains, lam) for lam in eigenvalues])  # (4, q = 1, 2)
    d_mode, drift_mode = np.argmax(np.abs(by_hand[:, 0, :]), axis=0)
    assert (eigenvalues[d_mode], eigenvalues[drift_mode]) == pytest.approx((worst_d, worst_drift), abs=1e-9)
    assert np.ptp(by_hand[:, 0, 0]) > 0.015 * by_hand[:, 0, 0].min()  # choosing the wrong mode would show
    expected = np.array([[by_hand[d_mode, 0, 0], by_hand[drift_mode, 0, 1]]])
    assert expected[0, 0] > 0.19  # e_f = f - f_hat follows d with a positive DC gain of about 0.2
    combined = by_hand[np.argmax(np.linalg.norm(by_hand, 2, axis=(1, 2)))]
    assert scale < 0 or abs(combined[0, 1]) < abs(expected[0, 1]) * (1 - 1e-3)  # the old rule's df/dt entry
    np.testing.assert_allclose(errors.mode_dc_gains()[np.argsort(errors.eigenvalues.real)], by_hand, rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose(errors.dc_gain(), expected, rtol=1e-9, atol=1e-12)


def _directed_chain(n_agents):
    """L <- F1 <- F2 <- ...: each follower hears the one before it (L = [[0], [-1, 1], ...], a Jordan block)."""
    return Topology.from_edges(n_agents, [(k, k - 1) for k in range(1, n_agents)], directed=True)


def _active_paper_gains():
    """The paper's gains with K2 = K1, K4 = K3 (an active distributed term; the paper's K2 C = 0 couples nothing)."""
    g = paper_gains()
    return EstimatorGains(g.K1, g.K1, g.K3, g.K3, rho1=g.rho1, rho2=g.rho2, mu=g.mu)


def _stacked_sweep(model, gains, laplacian, columns, n=4000):
    """sup_w sigma_max of eq. 14 assembled by hand with Kronecker products (a lower bound of its H-infinity norm)."""
    A0, E1, Cf = mode_by_hand(model, gains, 0.0)
    coupling = A0 - mode_by_hand(model, gains, 1.0)[0]  # rho2 Kb2 C1
    N = laplacian.shape[0]
    A = np.kron(np.eye(N), A0) - np.kron(laplacian, coupling)
    B, C = np.kron(np.eye(N), E1[:, columns]), np.kron(np.eye(N), Cf)
    top = 10 * np.abs(np.linalg.eigvals(A)).max()
    grid = np.concatenate([[0.0], np.logspace(-3, np.log10(top), n)])
    gains_ = np.linalg.svd(frequency_response(A, B, C, omega=grid), compute_uv=False)[:, 0]
    k = int(np.argmax(gains_))
    fine = np.linspace(grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)], 400)
    return max(gains_.max(), np.linalg.svd(frequency_response(A, B, C, omega=fine), compute_uv=False)[:, 0].max())


@pytest.mark.parametrize("columns", [slice(None), slice(0, 1)])
def test_hinf_norm_on_a_directed_chain_is_the_stacked_system_s(columns):
    """A directed chain's L is not normal: the formation's norm (w or d alone -> e_f) exceeds every mode's,
    and ErrorSystem.hinf_norm must give the former, not the per-mode value (0.867 against 1.05 for w)."""
    model, gains = paper_model(), _active_paper_gains()
    topology = _directed_chain(6)
    adjacency = np.diag(np.ones(5), -1)  # F(k) hears F(k-1)
    laplacian = np.diag(adjacency.sum(axis=1)) - adjacency
    errors = ErrorSystem(IntermediateEstimator(model, gains), topology)
    swept = _stacked_sweep(model, gains, laplacian, columns)
    norm = errors.hinf_norm(columns)
    assert norm >= swept * (1 - 1e-6) and norm == pytest.approx(swept, rel=1e-3)
    assert norm > 1.05 * errors.mode_hinf_norm(columns)  # the per-mode value understates it


def test_hinf_norm_is_the_per_mode_one_on_undirected_graphs_and_warns_on_large_directed_ones():
    est = IntermediateEstimator(paper_model(), _active_paper_gains())
    by_mode = max(hinf_norm(*mode_by_hand(paper_model(), est.gains, lam))[0] for lam in (0.0, 2.0, 4.0))
    assert ErrorSystem(est, Topology.paper_both_way()).hinf_norm() == pytest.approx(by_mode, rel=1e-9)
    large = ErrorSystem(est, _directed_chain(30))
    with pytest.warns(PerModeNormWarning, match="30 agents is its largest per-mode norm, a lower bound"):
        assert large.hinf_norm() == pytest.approx(large.mode_hinf_norm(), rel=1e-12)


def test_error_system_from_eigenvalues_equals_from_topology():
    est = paper_estimator()
    a = ErrorSystem(est, Topology.paper_both_way()).hinf_norm()
    b = ErrorSystem(est, eigenvalues=[0, 2, 4, 4]).hinf_norm()
    assert a == pytest.approx(b, rel=1e-9)
    with pytest.raises(DesignError, match="stacked system needs a topology"):
        ErrorSystem(est, eigenvalues=[0, 2]).stacked_matrices()
    with pytest.raises(DesignError, match="exactly one"):
        ErrorSystem(est)


def test_gain_shape_errors_name_the_gain():
    g = paper_gains()
    with pytest.raises(ModelError, match="K1 .* must have the same shape"):
        EstimatorGains(g.K1[:, :2], g.K2, g.K3, g.K4)
    bad = EstimatorGains(g.K1[:3], g.K2[:3], g.K3, g.K4)
    with pytest.raises(ModelError, match="K1 has shape \\(3, 3\\); the model needs 4 x 3"):
        IntermediateEstimator(paper_model(), bad)
    with pytest.raises(ModelError, match="rho2 must be a positive"):
        EstimatorGains(g.K1, g.K2, g.K3, g.K4, rho2=-1.0)


def test_rho2_zero_is_the_decentralised_estimator_with_a_block_diagonal_error_system():
    """rho2 = 0: every UAV's error obeys A1 - rho1 Kb1 C1 (assembled by hand) whatever the graph and K2, K4; the
    stacked eq. 14 is I_N kron that block, and its norm that one block's. Negative rho2 stays refused."""
    g = paper_gains()
    gains = EstimatorGains(g.K1, g.K1, g.K3, g.K3, rho1=g.rho1, rho2=0.0, mu=g.mu)  # K2 C != 0, switched off
    assert gains.decentralised and not _active_paper_gains().decentralised
    estimator = IntermediateEstimator(paper_model(), gains)
    assert not estimator.couples_estimators and estimator.warnings_ == ()  # off on purpose: no degeneracy warning
    block, E1, Cf = mode_by_hand(paper_model(), gains, 0.0)
    errors = ErrorSystem(estimator, Topology.paper_fig4())
    A_xi, B_w, C_f = errors.stacked_matrices()
    np.testing.assert_allclose(A_xi, np.kron(np.eye(4), block), rtol=0, atol=1e-12)
    np.testing.assert_allclose(B_w, np.kron(np.eye(4), E1), rtol=0, atol=0)
    for lam in errors.eigenvalues:
        np.testing.assert_allclose(estimator.mode_matrix(lam), block, rtol=0, atol=1e-12)
    assert errors.hinf_norm() == pytest.approx(hinf_norm(block, E1, Cf)[0], rel=1e-9)
    assert errors.is_hurwitz()
    with pytest.raises(ModelError, match="rho2 must be a positive finite number \\(or rho2 = 0"):
        EstimatorGains(g.K1, g.K2, g.K3, g.K4, rho2=-0.1)
    with pytest.raises(ModelError, match="rho1 must be a positive finite number, got 0"):
        EstimatorGains(g.K1, g.K2, g.K3, g.K4, rho1=0.0)


@pytest.mark.parametrize("topology", [Topology.paper_both_way(), _directed_chain(4)], ids=["both_way", "chain"])
def test_a_disturbance_common_to_every_uav_acts_through_the_lambda_0_mode_alone(topology):
    """The steady state of eq. 14 assembled by hand (Kronecker products) under one constant d on every UAV: each
    UAV's e_f is the common-mode DC gain, below the worst mode's with an active distributed term (K2 = K1)."""
    model, gains = paper_model(), _active_paper_gains()
    errors = ErrorSystem(IntermediateEstimator(model, gains), topology)
    A0, E1, Cf = mode_by_hand(model, gains, 0.0)
    coupling = A0 - mode_by_hand(model, gains, 1.0)[0]  # rho2 Kb2 C1
    L = topology.laplacian()
    N, r = L.shape[0], model.n_disturbances
    A = np.kron(np.eye(N), A0) - np.kron(L, coupling)
    common = np.kron(np.ones((N, 1)), E1[:, :r])  # the same d on every UAV
    steady = -np.kron(np.eye(N), Cf) @ np.linalg.solve(A, common)  # (N q, r)
    q = model.n_faults
    for agent in range(N):
        np.testing.assert_allclose(steady[agent * q:(agent + 1) * q], errors.common_mode_dc_gain()[:, :r],
                                   rtol=1e-9, atol=1e-12)
    if not topology.directed:
        assert np.linalg.norm(errors.common_mode_dc_gain()[:, :r], 2) < np.linalg.norm(errors.dc_gain()[:, :r], 2)
    with pytest.raises(DesignError, match="L \\+ G \\(pinned\\) has none"):
        ErrorSystem(IntermediateEstimator(model, gains), topology, pinned=True).common_mode_dc_gain()


def test_all_zero_gains_are_degenerate_and_named():
    """Zero gains act on nothing: each term's warning names its gains as all zero, and a zero [K2; K4] couples no
    estimates (|Kbar C| = |Kbar| |C| = 0 used to count as active)."""
    model = paper_model()
    n, q, p = model.n_states, model.n_faults, model.n_outputs
    gains = EstimatorGains(np.zeros((n, p)), np.zeros((n, p)), np.zeros((q, p)), np.zeros((q, p)))
    estimator = IntermediateEstimator(model, gains)
    assert estimator.warnings_ == tuple(
        f"the {term} output-error term is inactive: its gains [{names}] are all zero, so this term has no effect "
        "on the estimates; give nonzero gains (wingwatch design computes them)"
        for term, names in (("centralized", "K1, K3"), ("distributed", "K2, K4")))
    assert not estimator.couples_estimators
    g = paper_gains()  # zero distributed gains beside active centralized ones: that term alone
    only = IntermediateEstimator(model, EstimatorGains(g.K1, 0 * g.K2, g.K3, 0 * g.K4, rho1=g.rho1, rho2=g.rho2))
    assert len(only.warnings_) == 1 and "its gains [K2, K4] are all zero" in only.warnings_[0]


_A, _B, _C = np.array([[-1.0, 0.0], [0.0, -2.0]]), np.array([[1.0], [0.0]]), np.array([[1.0, 1.0]])


@pytest.mark.parametrize("call, message", [
    (lambda: hinf_norm(_A[:, :1], _B, _C), r"hinf_norm: A must be a non-empty square matrix .*got shape \(2, 1\)"),
    (lambda: hinf_norm(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))),
     r"hinf_norm: A must be a non-empty square matrix .*got shape \(0, 0\)"),
    (lambda: hinf_norm(_A, np.ones((3, 1)), _C), r"hinf_norm: B has shape \(3, 1\); it must have A's 2 rows"),
    (lambda: hinf_norm(_A, _B, np.ones((1, 3))), r"hinf_norm: C has shape \(1, 3\); it must have A's 2 columns"),
    (lambda: hinf_norm(_A, _B, _C, np.ones((2, 2))), r"hinf_norm: D has shape \(2, 2\); it must be 1 x 1"),
    (lambda: hinf_norm([[np.nan]], [[1.0]], [[1.0]]),
     r"hinf_norm: A contains NaN or infinite entries \(nan at \[0, 0\]\)"),
    (lambda: hinf_norm(_A, [[np.inf], [0.0]], _C),
     r"hinf_norm: B contains NaN or infinite entries \(inf at \[0, 0\]\)"),
    (lambda: hinf_norm("abc", _B, _C), "hinf_norm: A must be a numeric matrix, got 'abc'"),
    (lambda: hinf_norm(_A, _B, _C, rel_tol=0.0), "hinf_norm: rel_tol must be a positive finite number, got 0.0"),
    (lambda: hinf_norm(_A, _B, _C, max_iter=2.5), "hinf_norm: max_iter must be an integer >= 0, got 2.5"),
    (lambda: zoh_discretize(_A, _B, np.nan), r"zoh_discretize: dt must be a positive finite number \(s\), got nan"),
    (lambda: zoh_discretize(_A, _B, -0.1), r"zoh_discretize: dt must be a positive finite number \(s\), got -0.1"),
    (lambda: zoh_discretize(_A, _B, 0), r"zoh_discretize: dt must be a positive finite number \(s\), got 0"),
    (lambda: zoh_discretize(_A, np.ones((3, 1)), 0.1), "zoh_discretize: B has shape"),
    (lambda: zoh_discretize(_A + 1j, _B, 0.1), "zoh_discretize: A has complex entries"),
    (lambda: spectral_abscissa(np.ones((2, 3))), r"spectral_abscissa: A must be a non-empty square .*\(2, 3\)"),
    (lambda: is_hurwitz(np.ones((2, 3))), r"is_hurwitz: A must be a non-empty square .*\(2, 3\)"),
    (lambda: is_hurwitz([[np.nan]]), "is_hurwitz: A contains NaN"),
    (lambda: is_hurwitz(_A, margin=np.nan), r"is_hurwitz: margin must be a finite number \(1/s\), got nan"),
    (lambda: marginal_band(np.ones((2, 3))), r"marginal_band: A must be a non-empty square .*\(2, 3\)"),
    (lambda: frequency_response(_A, _B, _C, omega=[np.nan]),
     r"frequency_response: omega must be a sequence of finite real frequencies \(rad/s\), got \[nan\]"),
    (lambda: frequency_response(_A, _B, np.ones((1, 3))), "frequency_response: C has shape"),
])
def test_the_systems_functions_refuse_what_is_no_system_naming_the_function_and_the_matrix(call, message):
    """Each used to fail deep in numpy ('Last 2 dimensions must be square', a gufunc's core dimension, 'infs or
    NaNs', 'zero-size array to reduction operation maximum'), or to return NaN matrices (a NaN step, a NaN
    frequency), or a hold backwards in time (dt = -0.1)."""
    with pytest.raises(ModelError, match=message):
        call()


def test_the_systems_functions_keep_their_results_for_valid_input():
    """Valid input gives what it gave: a number is a 1 x 1 matrix, as before; a system without inputs or outputs
    has the norm 0; frequencies of either sign; the hold of a diagonal system by hand."""
    assert hinf_norm(-2.0, 1.0, 1.0) == hinf_norm([[-2.0]], [[1.0]], [[1.0]]) == (0.5, 0.0)
    assert hinf_norm(_A, np.zeros((2, 0)), _C) == (0.0, 0.0) == hinf_norm(_A, _B, np.zeros((0, 2)))
    np.testing.assert_allclose(frequency_response(_A, _B, _C, omega=[-1.0, 0, 1.0])[:, 0, 0],
                               [1 / (1 - 1j), 1.0, 1 / (1 + 1j)])
    Ad, Bd = zoh_discretize(_A, _B, 0.5)
    np.testing.assert_allclose(Ad, np.diag(np.exp([-0.5, -1.0])))
    np.testing.assert_allclose(Bd, [[1 - np.exp(-0.5)], [0.0]])
    assert is_hurwitz(_A, margin=0.5) and not is_hurwitz(_A, margin=1.5) and spectral_abscissa(_A) == -1.0


def test_the_error_system_s_loops_over_its_modes_call_the_unchecked_forms(monkeypatch):
    """The public systems functions check their input (:func:`wingwatch.systems._state_space`) and the
    estimator's mode_matrix its eigenvalue; the error system's loops over its modes (a norm per mode, the
    bisection of the largest stable step) use the unchecked forms of what it built and checked once."""
    import wingwatch.systems as systems

    def refused(*args, **kwargs):
        raise AssertionError("a checked public function was called in a loop over the modes")
    errors = ErrorSystem(paper_estimator(), Topology.paper_both_way())
    monkeypatch.setattr(systems, "_state_space", refused)  # the check of every public systems function
    monkeypatch.setattr(IntermediateEstimator, "mode_matrix", refused)  # the checked mode matrix
    errors.modes(), errors.hinf_norm(), errors.is_hurwitz(), errors.marginal_band(), errors.spectral_abscissa()
    assert errors.largest_stable_step(0.01) == np.inf


_DT = r"ErrorSystem: dt must be a positive finite number \(s\), got "


@pytest.mark.parametrize("call, message", [
    (lambda est, es: ErrorSystem(est, eigenvalues=[]).hinf_norm(),
     r"eigenvalues must hold at least one Laplacian eigenvalue \(a mode\), got \[\]"),
    (lambda est, es: ErrorSystem(est, eigenvalues="abc"), "eigenvalues must be numbers .*got the string 'abc'"),
    (lambda est, es: ErrorSystem(est, eigenvalues="4"), "eigenvalues must be numbers .*got the string '4'"),
    (lambda est, es: ErrorSystem(est, eigenvalues=[0, None]), r"eigenvalues must be finite numbers .*got \[0, None\]"),
    (lambda est, es: ErrorSystem(est, eigenvalues=[True]), r"eigenvalues must be numbers .*got \[True\]"),
    (lambda est, es: ErrorSystem(est, np.eye(4)), "topology must be a Topology, got ndarray"),
    (lambda est, es: ErrorSystem(est.gains, eigenvalues=[0.0]),
     r"estimator must be an IntermediateEstimator, got EstimatorGains \(wrap gains"),
    (lambda est, es: es.sampled_spectral_radius(np.nan), _DT + "nan"),
    (lambda est, es: es.sampled_spectral_radius(np.inf), _DT + "inf"),
    (lambda est, es: es.sampled_spectral_radius(0.0), _DT + "0.0"),
    (lambda est, es: es.sampled_spectral_radius(-0.01), _DT + "-0.01"),
    (lambda est, es: es.sampled_mode_matrices(-0.01), _DT + "-0.01"),
    (lambda est, es: es.sampled_spectral_radius(1e300), "step maps over dt = 1e\\+300 s overflow"),
    (lambda est, es: es.largest_stable_step(-1), _DT.replace("ErrorSystem", "ErrorSystem.largest_stable_step") + "-1"),
    (lambda est, es: es.largest_stable_step(0.01, iterations=-1),
     "largest_stable_step: iterations must be an integer >= 0, got -1"),
    (lambda est, es: es.is_hurwitz(margin=np.nan),
     r"ErrorSystem.is_hurwitz: margin must be a finite number \(1/s\), got nan"),
    (lambda est, es: es.hinf_norm(inputs=slice(5, 9)),
     r"inputs must be a slice selecting columns of w = \[d; df/dt\] \(r \+ q = 1 \+ 1 = 2 columns; slice\(0, 1\): "
     r"the disturbances d\), got slice\(5, 9, None\), which selects none"),
    (lambda est, es: es.hinf_norm(inputs=0), r"inputs must be a slice selecting columns .*, got 0$"),
    (lambda est, es: es.mode_hinf_norm(inputs=[0]), r"inputs must be a slice .*, got \[0\]$"),
    (lambda est, es: es.stacked_matrices(inputs=slice(0.5, 2)), r"inputs must be a slice .*, got slice\(0.5, 2"),
    (lambda est, es: est.mode_matrix(np.nan), "eigenvalue must be a finite real or complex number .*, got nan"),
    (lambda est, es: est.mode_matrix("4"), "eigenvalue must be a finite real or complex number .*, got '4'"),
])
def test_the_error_system_refuses_bad_input_naming_it(call, message):
    """These failed deep inside (max() of an empty sequence, complex() of a malformed string, an AttributeError,
    LinAlgError 'infs or NaNs', a solve's core dimension) or returned numbers with no meaning: a radius of 1.0 at
    dt = 0 and 2.31 at dt = -0.01, a largest stable step of 0.0 ('not Hurwitz') for a Hurwitz system, a norm of
    0.0 of an empty input selection, a mode matrix of NaN."""
    est = paper_estimator()
    with pytest.raises(DesignError, match=message):
        call(est, ErrorSystem(est, Topology.paper_both_way()))


def test_the_error_system_keeps_accepting_what_its_docstrings_allow():
    est = paper_estimator()
    errors = ErrorSystem(est, Topology.paper_both_way())
    assert errors.hinf_norm(inputs=slice(0, 1)) == errors.hinf_norm(inputs=slice(0, 1, 1)) > 0
    assert errors.hinf_norm(inputs=None) == errors.hinf_norm()
    np.testing.assert_array_equal(est.mode_matrix(np.float64(2.0)), est.mode_matrix(2))
    np.testing.assert_array_equal(est.mode_matrix(2 + 0j), est.mode_matrix(2.0))
    assert ErrorSystem(est, eigenvalues=np.array([0.0, 4.0])).eigenvalues.tolist() == [0j, 4 + 0j]


@pytest.mark.parametrize("call, message", [
    (lambda g: IntermediateEstimator(paper_model(), {"K1": 1}),
     r"gains must be an EstimatorGains, got dict \(EstimatorGains\(\*\*gains\) for a dict"),
    (lambda g: IntermediateEstimator(g, g), "model must be a LinearModel, got EstimatorGains"),
    (lambda g: EstimatorGains.from_stacked(g.Kbar1, g.Kbar2, 4.5),
     r"n_states must be an integer from 1 to 5 \(the stacked gains' n \+ q rows\), got 4.5"),
    (lambda g: EstimatorGains.from_stacked(g.Kbar1, g.Kbar2, -1), "n_states must be an integer from 1 to 5.*got -1"),
    (lambda g: EstimatorGains.from_stacked(g.Kbar1, g.Kbar2, 9), "n_states must be an integer from 1 to 5.*got 9"),
    (lambda g: EstimatorGains.from_stacked(g.Kbar1, g.Kbar2, 0), "n_states must be an integer from 1 to 5.*got 0"),
    (lambda g: EstimatorGains.from_stacked(g.Kbar1, g.Kbar2[:4], 4), "Kbar1 = .* has 5 rows and Kbar2 = .* 4"),
    (lambda g: EstimatorGains.from_stacked(g.Kbar1 * np.nan, g.Kbar2, 4), "Kbar1 contains NaN"),
])
def test_the_estimator_s_constructors_refuse_bad_input_naming_it(call, message):
    """An AttributeError ('dict' object has no attribute 'check_shapes'), a slice's TypeError, or gains split at
    n_states = -1 or 9 (rows the model does not have) before."""
    with pytest.raises(ModelError, match=message):
        call(paper_gains())


def test_stacked_gains_split_as_before():
    g = paper_gains()
    split = EstimatorGains.from_stacked(g.Kbar1, g.Kbar2, np.int64(4), **g.weights)
    assert split.to_dict() == g.to_dict()
    no_faults = EstimatorGains.from_stacked(g.K1, g.K2, 4)  # n + q rows with q = 0: K3, K4 have no rows
    assert no_faults.K3.shape == no_faults.K4.shape == (0, 3)
