"""Detection thresholds against closed forms and the error system's gains."""

import numpy as np
import pytest

from wingwatch.errors import DesignError
from wingwatch.estimator import ErrorSystem
from wingwatch.health import DetectionThreshold, peak_to_peak_gain, windowed_rms
from wingwatch.presets import paper_estimator
from wingwatch.systems import hinf_norm
from wingwatch.topology import Topology


def test_peak_to_peak_gain_first_order_closed_form():
    # h(t) = e^{-a t}: integral 1/a
    assert peak_to_peak_gain([[-4.0]], [[1.0]], [[1.0]])[0, 0] == pytest.approx(0.25, rel=1e-4)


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
