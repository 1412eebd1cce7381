"""Detection thresholds against closed forms and the error system's gains."""

import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from wingwatch.errors import DesignError
from wingwatch.estimator import ErrorSystem, EstimatorGains, IntermediateEstimator
from wingwatch.health import DetectionThreshold, peak_to_peak_gain, windowed_rms
from wingwatch.presets import paper_estimator, paper_gains, paper_model
from wingwatch.systems import hinf_norm
from wingwatch.topology import Topology


def test_peak_to_peak_gain_first_order_closed_form():
    # h(t) = e^{-a t}: integral 1/a
    assert peak_to_peak_gain([[-4.0]], [[1.0]], [[1.0]])[0, 0] == pytest.approx(0.25, rel=1e-4)


def test_peak_to_peak_gain_underdamped_closed_form():
    """h(t) = e^(-s t) sin(w t): the integral of |h| is w coth(pi s / 2w) / (s^2 + w^2), above the DC gain."""
    s, w = 0.5, 3.0
    gain = peak_to_peak_gain([[-s, w], [-w, -s]], [[0.0], [1.0]], [[1.0, 0.0]])[0, 0]
    assert gain == pytest.approx(w / np.tanh(np.pi * s / (2 * w)) / (s * s + w * w), rel=1e-4)
    assert gain > 3.9 * w / (s * s + w * w)  # the integral of h itself, what a signed sum would give


def _directed_ring_estimator():
    """The paper's K1, K3 with K2 = -0.3 K1, K4 = -0.3 K3 on a directed 3-ring (eigenvalues 0, 1.5 +- 0.87j)."""
    g = paper_gains()
    gains = EstimatorGains(g.K1, -0.3 * g.K1, g.K3, -0.3 * g.K3, rho1=g.rho1, rho2=g.rho2, mu=g.mu)
    return IntermediateEstimator(paper_model(), gains), Topology.from_edges(3, [(1, 0), (2, 1), (0, 2)], directed=True)


def _peak_gain_of_real_form(A, B, C, horizon=40.0, samples=400_001) -> float:
    """Integral of |h| for a complex system from its real form (outputs Re h, Im h), by scipy's impulse response."""
    A, B, C = (np.asarray(M, dtype=complex) for M in (A, B, C))
    real_form = (np.block([[A.real, -A.imag], [A.imag, A.real]]), np.vstack([B.real, B.imag]),
                 np.block([[C.real, -C.imag], [C.imag, C.real]]), np.zeros((2 * C.shape[0], B.shape[1])))
    t = np.linspace(0.0, horizon, samples)
    _, y = scipy.signal.impulse(real_form, T=t)
    q = C.shape[0]
    return float(scipy.integrate.trapezoid(np.hypot(y[:, :q], y[:, q:]), t, axis=0).max())


def test_peak_threshold_of_a_directed_graph_uses_the_complex_modes():
    """The worst mode is complex here: its peak gain (6.76) is four times that of its real part (1.60)."""
    est, ring = _directed_ring_estimator()
    errors = ErrorSystem(est, ring)
    assert np.abs(errors.eigenvalues.imag).max() > 0.8
    expected = max(_peak_gain_of_real_form(est.mode_matrix(lam), est.E1[:, :1], est.Cf) for lam in errors.eigenvalues)
    assert expected > 6.0
    peak = DetectionThreshold.from_error_system(errors, 0.5, "peak", margin=1.0)
    assert peak.value == pytest.approx(0.5 * expected, rel=1e-3)


def test_peak_to_peak_gain_bounds_hinf_norm():
    est = paper_estimator()
    Ak = est.mode_matrix(0.0)
    l1 = peak_to_peak_gain(Ak, est.E1[:, :1], est.Cf)[0, 0]
    hinf, _ = hinf_norm(Ak, est.E1[:, :1], est.Cf)
    assert l1 >= hinf - 1e-9  # |G(jw)| <= integral |h|, a textbook inequality


def test_windowed_rms_of_sinusoid():
    t = np.arange(0, 20, 0.01)
    j = windowed_rms(np.sin(2 * np.pi * t)[:, None], window=100)
    assert j[150:, 0] == pytest.approx(np.full(j[150:, 0].shape, 1 / np.sqrt(2)), rel=1e-3)


def test_thresholds_follow_gain_and_bound():
    errors = ErrorSystem(paper_estimator(), Topology.paper_both_way())
    rms = DetectionThreshold.from_error_system(errors, 0.5, "rms", margin=1.0)
    est = errors.estimator
    gamma_d = max(hinf_norm(est.mode_matrix(lam), est.E1[:, :1], est.Cf)[0] for lam in (0.0, 2.0, 4.0))
    assert rms.value == pytest.approx(0.5 * gamma_d, rel=1e-6)
    peak = DetectionThreshold.from_error_system(errors, 0.5, "peak", margin=1.0)
    assert peak.value >= rms.value
    with pytest.raises(DesignError, match="unknown threshold method"):
        DetectionThreshold.from_error_system(errors, 0.5, "median")
    with pytest.raises(DesignError, match="bound must be > 0"):
        DetectionThreshold.from_error_system(errors, 0.0)


def test_empirical_threshold_rejects_nan():
    with pytest.raises(DesignError, match="finite"):
        DetectionThreshold.empirical(np.array([0.1, np.nan]), 0.1)
