"""Detection thresholds against closed forms and the error system's gains."""

import dataclasses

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


def test_peak_threshold_of_a_directed_graph_bounds_the_formation_not_its_worst_mode():
    """The worst mode is complex here: its peak gain (6.76) is four times that of its real part (1.60), and
    still below the formation's: one UAV's fault error gathers the three UAVs' disturbances, 8.64 per unit
    peak of each (the stacked system's impulse responses, integrated here by scipy)."""
    est, ring = _directed_ring_estimator()
    errors = ErrorSystem(est, ring)
    assert np.abs(errors.eigenvalues.imag).max() > 0.8
    worst_mode = max(_peak_gain_of_real_form(est.mode_matrix(lam), est.E1[:, :1], est.Cf) for lam in errors.eigenvalues)
    assert worst_mode > 6.0
    A, B, C = errors.stacked_matrices()
    B = B[:, [k * est.E1.shape[1] for k in range(3)]]
    t = np.linspace(0.0, 40.0, 400_001)
    columns = [scipy.signal.impulse((A, B[:, [j]], C, np.zeros((3, 1))), T=t)[1] for j in range(3)]
    formation = max(sum(scipy.integrate.trapezoid(np.abs(h[:, i]), t) for h in columns) for i in range(3))
    assert formation > 1.2 * worst_mode
    peak = DetectionThreshold.from_error_system(errors, 0.5, "peak", margin=1.0)
    assert peak.value == pytest.approx(0.5 * formation, rel=1e-3)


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
    with pytest.raises(DesignError, match=r"disturbance bound must be a finite number > 0 \(in d's units\), got 0"):
        DetectionThreshold.from_error_system(errors, 0.0)


def test_empirical_threshold_rejects_nan():
    with pytest.raises(DesignError, match="finite"):
        DetectionThreshold.empirical(np.array([0.1, np.nan]), 0.1)


@pytest.mark.parametrize("changes, message", [
    ({"value": np.nan}, r"value must be a finite number >= 0 \(J_th, in fault units\), got nan"),
    ({"value": -1.0}, r"value must be a finite number >= 0 \(J_th, in fault units\), got -1\.0"),
    ({"method": "bogus"}, r"method must be rms, peak or empirical, got 'bogus'"),
    ({"window": -2.0}, r"window must be a finite number of s >= 0, got -2\.0"),
    ({"window": np.nan}, r"window must be a finite number of s >= 0, got nan"),
])
def test_a_threshold_by_hand_is_checked(changes, message):
    """All were accepted: a NaN J_th made the monitor never detect, a NaN window counted no evaluations."""
    given = {"value": 1.0, "method": "rms", "window": 2.0, "explanation": "by hand", **changes}
    with pytest.raises(DesignError, match=rf"^DetectionThreshold {message}$"):
        DetectionThreshold(**given)
    assert DetectionThreshold(0.0, "peak", 0.0, "by hand").window == 0.0  # peak's window, and a zero J_th, stay


def test_an_empirical_threshold_needs_a_sample_period_and_a_window():
    """sample_period = 0 raised ZeroDivisionError; a NaN window failed in round()."""
    with pytest.raises(DesignError, match=r"^DetectionThreshold\.empirical sample_period must be a finite number of "
                                          r"s > 0, got 0\.0$"):
        DetectionThreshold.empirical(np.ones(30), 0.0)
    with pytest.raises(DesignError, match=r"^DetectionThreshold\.empirical window must be a finite number of s >= 0, "
                                          r"got nan$"):
        DetectionThreshold.empirical(np.ones(30), 0.1, window=np.nan)


@pytest.mark.parametrize("settings, message", [
    ({"quantile": 1.5}, r"DetectionThreshold\.empirical quantile must be a number in \[0, 1\], got 1\.5"),
    ({"quantile": "high"}, r"DetectionThreshold\.empirical quantile must be a number in \[0, 1\], got 'high'"),
    ({"margin": 0.0}, r"threshold margin must be a finite number > 0, got 0\.0"),
    ({"margin": "1.2"}, r"threshold margin must be a finite number > 0, got '1\.2'"),
])
def test_an_empirical_threshold_refuses_a_quantile_or_margin_naming_it(settings, message):
    """quantile = 1.5 raised numpy's bare ValueError, a margin as text a TypeError of '*'; margin 0 gave J_th = 0,
    a monitor that alarms at once."""
    with pytest.raises(DesignError, match=rf"^{message}$"):
        DetectionThreshold.empirical(np.ones(30), 0.1, **settings)
    assert DetectionThreshold.empirical(np.ones(30), 0.1, window=0.5, quantile=1.0, margin=2.0).value == 2.0


@pytest.mark.parametrize("settings, message", [
    ({"disturbance_bound": "1"}, r"disturbance bound must be a finite number > 0 \(in d's units\), got '1'"),
    ({"disturbance_bound": np.inf}, r"disturbance bound must be a finite number > 0 \(in d's units\), got inf"),
    ({"disturbance_bound": 1.0, "margin": -1.0}, r"threshold margin must be a finite number > 0, got -1\.0"),
])
def test_a_threshold_from_the_error_system_refuses_a_bound_or_margin_naming_it(settings, message):
    errors = ErrorSystem(paper_estimator(), Topology.paper_both_way())
    with pytest.raises(DesignError, match=rf"^{message}$"):
        DetectionThreshold.from_error_system(errors, **settings)


@pytest.mark.parametrize("window", [-1, 0, 2.0, True])
def test_windowed_rms_needs_a_whole_window_of_samples(window):
    """window = -1 raised IndexError, 0 gave all NaN, a float an IndexError of a float index."""
    with pytest.raises(DesignError, match=rf"^windowed_rms window must be a whole number of samples >= 1, "
                                          rf"got {window!r}$"):
        windowed_rms(np.ones((5, 2)), window)


def test_sampled_peak_needs_a_step():
    """dt = 0 raised ZeroDivisionError."""
    from wingwatch.health import sampled_peak
    from wingwatch.signals import Step

    with pytest.raises(DesignError, match=r"^sampled_peak dt must be a finite number of s > 0, got 0\.0$"):
        sampled_peak(Step(1.0), 10, 0.0)
    with pytest.raises(DesignError, match=r"^sampled_peak duration must be a finite number of s >= 0, got nan$"):
        sampled_peak(Step(1.0), np.nan, 0.1)
    assert sampled_peak(Step(1.0), 10, 0.1) == 1.0


def test_disturbance_bound_refuses_an_unknown_method():
    """"bogus" returned the RMS bound."""
    from wingwatch.health import disturbance_bound
    from wingwatch.signals import ComponentDamage, DisturbanceModel

    with pytest.raises(DesignError, match=r"^disturbance_bound method must be rms or peak \(the bound of d of an "
                                          r"analytic threshold; an empirical one needs none\), got 'bogus'$"):
        disturbance_bound(DisturbanceModel(1, ComponentDamage()), "bogus")


def _hand_windowed_rms(values, W):
    """sqrt(mean of squares) over each complete window of W consecutive samples (k = W-1 .. T-1), by a loop."""
    return np.array([np.sqrt(np.mean(values[k - W + 1:k + 1] ** 2, axis=0)) for k in range(W - 1, len(values))])


def test_empirical_threshold_is_margin_times_a_quantile_of_the_windowed_rms():
    """Calibration data (T, N, q) with a burst in the middle: the 100 % and 0 % quantiles of the complete
    windows' RMS sit far from the start (so they do not depend on how the first window is treated), and
    the 2 s window at a 0.1 s period is 20 samples, not 2 s worth of records at another rate."""
    rng = np.random.default_rng(5)
    values = rng.normal(scale=0.3, size=(400, 3, 1))
    values[200:215, 1, 0] = 2.0  # a burst: the largest window RMS, around k = 214
    values[300:330, 2, 0] = 1e-3  # a quiet stretch: the smallest window RMS
    W = 20
    J = _hand_windowed_rms(values, W)
    for quantile, margin in ((1.0, 1.2), (0.0, 1.5)):
        threshold = DetectionThreshold.empirical(values, 0.1, window=2.0, quantile=quantile, margin=margin)
        assert threshold.method == "empirical" and threshold.window == 2.0
        assert threshold.value == pytest.approx(margin * np.quantile(J, quantile), rel=1e-12)
    # a window of 19 or 21 samples gives another maximum (the burst is 15 samples long)
    assert _hand_windowed_rms(values, 19).max() > 1.01 * J.max() > 1.02 * _hand_windowed_rms(values, 21).max()
    high = DetectionThreshold.empirical(values, 0.1, window=2.0, quantile=1.0, margin=1.0).value
    assert high == pytest.approx(2.0 * np.sqrt(15 / 20), rel=0.05)  # the burst's 15 samples of 2.0 in 20


def test_empirical_threshold_counts_the_first_complete_window():
    """A burst in the first W samples alone: the first complete window's RMS (1.0) is the largest."""
    values = np.zeros((100, 1, 1))
    values[:20] = 1.0
    threshold = DetectionThreshold.empirical(values, 0.1, window=2.0, quantile=1.0, margin=1.0)
    assert threshold.value == pytest.approx(_hand_windowed_rms(values, 20).max(), rel=1e-12)  # = 1.0


def _uniform_rms(low, high):
    """sqrt(E[X^2]) of X ~ U(low, high), by quadrature."""
    return np.sqrt(scipy.integrate.quad(lambda x: x * x / (high - low), low, high)[0])


def test_auto_disturbance_bound_against_closed_forms():
    """docs/failures.md: "auto" takes each random factor at its RMS (rms) or its largest value (peak).

    Damage (eq. 31) d = scale e^(-3/t) rand[low, high] with e^(-3/t) <= 1; wind (eqs. 23-26, health.py):
    |V_const| + |V_a| <= max|V_const| + max|V_smax|, and the gust V_dmax rand(-1, 1) sin(2 pi t) + U(-pi, pi),
    whose parts have RMS max|V_dmax| sqrt(E[u^2] mean sin^2) and pi / sqrt(3); the parts add. With
    gust_form = "phase" the uniform number is the sine's phase, so the pi (peak) or pi / sqrt(3) (RMS) is not added.
    """
    from wingwatch.health import disturbance_bound
    from wingwatch.signals import ComponentDamage, DisturbanceModel, WindModel

    paper_damage = DisturbanceModel(1, ComponentDamage())
    assert disturbance_bound(paper_damage, "rms") == pytest.approx(0.5 * 2.0 / np.sqrt(3.0), rel=1e-12)
    assert disturbance_bound(paper_damage, "rms") == pytest.approx(0.5 * _uniform_rms(-2.0, 2.0), rel=1e-9)
    assert disturbance_bound(paper_damage, "peak") == pytest.approx(1.0, rel=1e-12)
    skewed = DisturbanceModel(1, ComponentDamage(scale=0.25, low=-1.0, high=3.0))
    assert disturbance_bound(skewed, "rms") == pytest.approx(0.25 * _uniform_rms(-1.0, 3.0), rel=1e-9)
    assert disturbance_bound(skewed, "peak") == pytest.approx(0.75, rel=1e-12)

    wind = WindModel(constant_range=(-2.0, 1.0), static_max_range=(-5.0, 4.0), dynamic_max_range=(-15.0, 15.0))
    mean_sin2 = scipy.integrate.quad(lambda t: np.sin(2 * np.pi * t) ** 2, 0.0, 1.0)[0]  # 1/2
    gust_rms = 15.0 * _uniform_rms(-1.0, 1.0) * np.sqrt(mean_sin2)  # 15 / sqrt(6)
    expected_rms = 2.0 + 5.0 + gust_rms + _uniform_rms(-np.pi, np.pi)
    assert disturbance_bound(DisturbanceModel(1, wind=wind), "rms") == pytest.approx(expected_rms, rel=1e-9)
    assert disturbance_bound(DisturbanceModel(1, wind=wind), "peak") == pytest.approx(2 + 5 + 15 + np.pi, rel=1e-12)
    both = DisturbanceModel(1, ComponentDamage(), wind)
    assert disturbance_bound(both, "rms") == pytest.approx(0.5 * _uniform_rms(-2.0, 2.0) + expected_rms, rel=1e-9)
    # gust_form = "phase": V_dmax rand(-1, 1) sin(2 pi t + U(-pi, pi)), U a phase (rad), not a speed to add
    # whose sine has, at any t (0.3 here), mean square 1/2 over the uniform phase
    phase_sin2 = scipy.integrate.quad(lambda u: np.sin(0.3 + u) ** 2 / (2 * np.pi), -np.pi, np.pi)[0]
    phase = DisturbanceModel(1, wind=dataclasses.replace(wind, gust_form="phase"))
    assert disturbance_bound(phase, "rms") == pytest.approx(2.0 + 5.0 + 15.0 * _uniform_rms(-1.0, 1.0)
                                                            * np.sqrt(phase_sin2), rel=1e-9)
    assert disturbance_bound(phase, "peak") == pytest.approx(2 + 5 + 15, rel=1e-12)
    assert disturbance_bound(DisturbanceModel(1), "rms") == 1e-3  # nothing modelled: a small positive level


def test_auto_disturbance_bound_of_a_negative_damage_scale():
    """d = -0.5 rand[-2, 2] has the same |d| as 0.5 rand[-2, 2], so the same bounds."""
    from wingwatch.health import disturbance_bound
    from wingwatch.signals import ComponentDamage, DisturbanceModel

    for method, expected in (("rms", 0.5 * 2.0 / np.sqrt(3.0)), ("peak", 1.0)):
        assert disturbance_bound(DisturbanceModel(1, ComponentDamage(scale=-0.5)), method) == pytest.approx(expected)


def test_the_rms_threshold_of_a_directed_formation_uses_the_stacked_norm():
    """On a directed chain the coupled formation's gain from d to e_f exceeds every mode's; gamma_d was the
    worst mode's. Checked against the stacked system built here with Kronecker products (eq. 14)."""
    import numpy as np

    from wingwatch.estimator import ErrorSystem, EstimatorGains, IntermediateEstimator
    from wingwatch.health import DetectionThreshold
    from wingwatch.presets import paper_gains, paper_model
    from wingwatch.systems import hinf_norm
    from wingwatch.topology import Topology

    g = paper_gains()
    estimator = IntermediateEstimator(paper_model(), EstimatorGains(g.K1, g.K1, g.K3, g.K3, g.rho1, g.rho2))
    chain = Topology.from_edges(6, [(k, k + 1) for k in range(5)], directed=True)
    errors = ErrorSystem(estimator, chain)
    n_d = paper_model().n_disturbances
    L = chain.laplacian()
    A1, Kb2, C1 = estimator.A1, estimator.gains.Kbar2, estimator.C1
    A = np.kron(np.eye(6), A1 - estimator.gains.rho1 * estimator.gains.Kbar1 @ C1) \
        - estimator.gains.rho2 * np.kron(L, Kb2 @ C1)
    stacked, _ = hinf_norm(A, np.kron(np.eye(6), estimator.E1[:, :n_d]), np.kron(np.eye(6), estimator.Cf))
    worst_mode = max(hinf_norm(estimator.mode_matrix(lam), estimator.E1[:, :n_d], estimator.Cf)[0]
                     for lam in errors.eigenvalues)
    assert stacked > 1.05 * worst_mode  # the case matters: the modes understate the formation
    threshold = DetectionThreshold.from_error_system(errors, 1.0)
    assert threshold.value == pytest.approx(1.2 * stacked, rel=1e-6)
    assert "stacked formation" in threshold.explanation


def test_a_large_formation_s_threshold_samples_its_spectrum_instead_of_computing_it(monkeypatch):
    """Above DENSE_SPECTRUM_LIMIT agents J_th takes the worst mode over 64 points of the spectrum's interval,
    as the gain check does: the dense spectrum of 10,000 agents took a minute of the build. Here the limit is
    lowered to 10 for a random graph of 30, whose dense threshold is known: the sampled one covers it."""
    import wingwatch.supervision as supervision  # where the scenario's threshold chooses the modes to check
    from wingwatch.scenario import parse_scenario

    scenario = parse_scenario({"name": "thirty", "topology": {"family": "random", "n_agents": 30},
                               "health": {"enabled": True}})
    simulation = scenario.build()
    dense = scenario.build_threshold(simulation.estimator, simulation.topology, simulation.disturbances)
    monkeypatch.setattr(supervision, "DENSE_SPECTRUM_LIMIT", 10)
    built = []

    class Recorded(supervision.ErrorSystem):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            built.append(self)

    monkeypatch.setattr(supervision, "ErrorSystem", Recorded)
    sampled = scenario.build_threshold(simulation.estimator, simulation.topology, simulation.disturbances)
    (errors,) = built
    assert errors.topology is None and len(errors.eigenvalues) == 64  # the interval's points, not the 30 modes
    top = simulation.topology.laplacian_eigenvalues().real.max()
    assert errors.eigenvalues.real.min() == 0.0 and errors.eigenvalues.real.max() == pytest.approx(top)
    assert sampled.value >= dense.value * (1 - 1e-9)  # the samples include the interval's ends
    assert sampled.value == pytest.approx(dense.value, rel=1e-3)  # the paper's gain barely depends on the mode


def test_the_peak_threshold_of_a_directed_formation_is_the_stacked_system_s_l1_gain():
    """On a directed chain the peak-to-peak gain is taken over the stacked formation, here against its impulse
    response integrated with scipy: the largest sum over the UAVs' disturbances j of the integral of |h_ij|
    for one UAV's fault error i."""
    import numpy as np
    import scipy.linalg

    from wingwatch.estimator import ErrorSystem, EstimatorGains, IntermediateEstimator
    from wingwatch.health import DetectionThreshold
    from wingwatch.presets import paper_gains, paper_model
    from wingwatch.topology import Topology

    g = paper_gains()
    estimator = IntermediateEstimator(paper_model(), EstimatorGains(g.K1, g.K1, g.K3, g.K3, g.rho1, g.rho2))
    chain = Topology.from_edges(4, [(k, k + 1) for k in range(3)], directed=True)
    errors = ErrorSystem(estimator, chain)
    A, B, C = errors.stacked_matrices()
    B = B[:, [k * estimator.E1.shape[1] for k in range(4)]]  # d of each UAV (one channel each)
    times = np.linspace(0.0, 6.0, 60001)
    step = scipy.linalg.expm(A * (times[1] - times[0]))
    state, responses = B.copy(), []
    for _ in times:
        responses.append(np.abs(C @ state))
        state = step @ state
    l1 = scipy.integrate.trapezoid(np.array(responses), times, axis=0).sum(axis=1).max()  # over the UAVs' d
    threshold = DetectionThreshold.from_error_system(errors, 1.0, "peak")
    assert threshold.value == pytest.approx(1.2 * l1, rel=1e-3)
    assert "stacked formation" in threshold.explanation


def test_only_a_threshold_from_an_error_system_can_be_recomputed_for_another():
    errors = ErrorSystem(paper_estimator(), Topology.paper_fig4())
    computed = DetectionThreshold.from_error_system(errors, 0.5, "peak", margin=1.5)
    assert computed.recomputable and computed.on(errors) == computed
    with pytest.raises(DesignError, match="a rms threshold not computed from an error system cannot be recomputed"):
        DetectionThreshold(1.0, "rms", 2.0, "by hand").on(errors)
