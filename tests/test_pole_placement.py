"""Tests of the pole-placement baseline (wingwatch.design.place_estimator_poles).

The placed poles are checked against eigenvalues of the error dynamics assembled by hand from the model
(tests/_error_system.py, not wingwatch.estimator), the formation's against the eigenvalues of the stacked
N-agent system of eq. 14, and the refusals against the model's own structure (a PBH test made here).
"""

from __future__ import annotations

import numpy as np
import pytest

from _error_system import mode_by_hand
from wingwatch.design import DesignError, UnobservableModelError, place_estimator_poles, reduce_outputs
from wingwatch.estimator import ErrorSystem, IntermediateEstimator
from wingwatch.model import LinearModel
from wingwatch.presets import paper_model
from wingwatch.topology import Topology

#: A directed ring of 6 (k + 1 receives from k): complex Laplacian eigenvalues.
DIRECTED_RING = Topology.from_edges(6, [((k + 1) % 6, k) for k in range(6)], directed=True)

#: Five poles of one agent's error dynamics on the paper's model (n + q = 4 + 1).
POLES = [-10.0, -12.0, -15.0, -8 + 6j, -8 - 6j]


def sorted_poles(values) -> np.ndarray:
    """``values`` sorted by real part, then imaginary part, each rounded to 1e-6 of the largest magnitude: a
    conjugate pair computed as -8 +/- 6j with real parts a rounding apart sorts as the exact pair does."""
    values = np.asarray(values, dtype=complex)
    digits = 6 - int(np.ceil(np.log10(np.abs(values).max())))
    return values[np.lexsort((np.round(values.imag, digits), np.round(values.real, digits)))]


def placed_poles(model, gains) -> np.ndarray:
    """Eigenvalues of A1 - rho1 [K1; K3] C1 - rho2 0 [K2; K4] C1, assembled by hand, sorted."""
    return sorted_poles(np.linalg.eigvals(mode_by_hand(model, gains, 0.0)[0]))


@pytest.mark.parametrize("poles, rho1, mu", [
    (POLES, 0.5, 1.2),
    ([-1.0, -2.0, -3.0, -4.0, -5.0], 1.0, 0.3),  # slow and real, other weights
    ([-84.0, -74.0, -10.5, -6.7 + 33.2j, -6.7 - 33.2j], 0.5, 1.2),  # about the printed gains' poles
    ([-5.0, -5.0, -20.0, -3 + 1j, -3 - 1j], 0.7, 2.0),  # a pole repeated rank C = 2 times
    ([-4 + 2j, -4 - 2j, -4 + 2j, -4 - 2j, -9.0], 0.5, 1.2),  # a repeated complex pair
], ids=["mixed", "real-weights", "printed-like", "repeated", "repeated-pair"])
def test_the_error_dynamics_have_the_requested_poles(poles, rho1, mu):
    model = paper_model()
    gains = place_estimator_poles(model, poles, rho1=rho1, mu=mu)
    want = sorted_poles(poles)
    got = placed_poles(model, gains)
    assert np.allclose(got, want, rtol=1e-8, atol=1e-8 * np.abs(want).max())
    assert (gains.rho1, gains.rho2, gains.mu) == (rho1, 0.0, mu)


def test_the_paper_model_gets_decentralised_gains_on_its_independent_outputs():
    """K2 = K4 = 0 (rho2 = 0), the shapes of the paper's model, and no gain along the output combination
    y1 - 2 y2 + 4 y3 that C makes identically zero (the placement works on C's two independent combinations)."""
    model = paper_model()
    gains = place_estimator_poles(model, POLES)
    assert gains.K1.shape == (4, 3) and gains.K3.shape == (1, 3)
    assert not np.any(gains.K2) and not np.any(gains.K4) and gains.decentralised
    redundant = reduce_outputs(model).null[0]
    assert np.allclose(redundant, [1, -2, 4])
    assert np.allclose(gains.Kbar1 @ redundant, 0, atol=1e-9 * np.abs(gains.Kbar1).max())
    assert IntermediateEstimator(model, gains).warnings_ == ()  # the centralized term acts


@pytest.mark.parametrize("graph", [Topology.paper_both_way(), DIRECTED_RING],
                         ids=["paper", "directed-ring"])
def test_the_formation_error_system_is_hurwitz_with_the_placed_poles_on_every_mode(graph):
    """With rho2 = 0 every graph mode is the placed matrix: the stacked system of eq. 14 has each requested pole
    N times, whatever the graph's Laplacian."""
    model = paper_model()
    errors = ErrorSystem(IntermediateEstimator(model, place_estimator_poles(model, POLES)), graph)
    assert errors.is_hurwitz()
    assert errors.spectral_abscissa() == pytest.approx(-8.0, rel=1e-9)
    stacked = sorted_poles(np.linalg.eigvals(errors.stacked_matrices()[0]))
    want = sorted_poles(np.repeat(POLES, graph.n_agents))
    assert np.allclose(stacked, want, rtol=1e-7)


def test_the_norm_from_d_matches_a_frequency_sweep():
    """ErrorSystem's H-infinity norm d -> e_f of the placed gains (docs/design.md quotes it) against the peak of
    the largest singular value over a dense frequency grid of the hand-built mode."""
    model = paper_model()
    gains = place_estimator_poles(model, POLES)
    norm = ErrorSystem(IntermediateEstimator(model, gains), Topology.paper_both_way()).hinf_norm(slice(0, 1))
    A, E1, Cf = mode_by_hand(model, gains, 0.0)
    grid = np.concatenate([[0.0], np.logspace(-3, 3, 6000)])
    sweep = max(np.linalg.norm(Cf @ np.linalg.solve(1j * w * np.eye(5) - A, E1[:, :1]), 2) for w in grid)
    assert sweep <= norm * (1 + 1e-9) and sweep == pytest.approx(norm, rel=1e-3)


def pbh_unobservable(A, C) -> list[complex]:
    """Eigenvalues s of A with rank [A - s I; C] < n, by singular values (the test's own PBH test)."""
    A, C = np.asarray(A, float), np.asarray(C, float)
    n = A.shape[0]
    return [s for s in np.linalg.eigvals(A)
            if np.linalg.svd(np.vstack([A - s * np.eye(n), C]), compute_uv=False)[-1] < 1e-9]


@pytest.mark.parametrize("A, C, named", [
    ([[-1, 0], [0, -2]], [[1, 0]], r"the mode s = -2 \(along x2\) is unobservable"),
    ([[-1, 0, 0], [0, -1, 2], [0, -2, -1]], [[1, 0, 0]],
     r"the mode s = -1\+2j \(along x2 \+ 1j x3\) is unobservable; the mode s = -1-2j \(along x2 - 1j x3\)"),
    ([[-1, 0, 0], [0, -3, 0], [0, 0, -3]], [[1, 0, 0], [0, 1, 1]], r"the mode s = -3 \(along x2 - x3\) is "
                                                                    r"unobservable\. "),
], ids=["real", "complex-pair", "one-of-a-repeated-eigenvalue"])
def test_an_unobservable_model_is_refused_naming_its_mode(A, C, named):
    n = len(A)
    model = LinearModel(A=A, B=[[1.0]] * n, C=C, E=[[1.0]] * n, F=[[1.0]] + [[0.0]] * (n - 1))
    augmented = np.block([[model.A, model.F], [np.zeros((1, n + 1))]])
    assert pbh_unobservable(augmented, np.hstack([model.C, np.zeros((len(C), 1))]))  # the model is unobservable
    with pytest.raises(UnobservableModelError, match=named) as caught:
        place_estimator_poles(model, -np.arange(1.0, n + 2))
    assert "synthesize_gains designs gains" in str(caught.value)  # a stable hidden mode: the pair is detectable


def test_an_undetectable_model_is_refused_as_such():
    model = LinearModel(A=[[-1, 0], [0, 2]], B=[[1], [1]], C=[[1, 0]], E=[[1], [1]], F=[[1], [0]])
    with pytest.raises(UnobservableModelError, match=r"s = 2 \(along x2\).*undetectable: no gains make"):
        place_estimator_poles(model, [-1, -2, -3])


@pytest.mark.parametrize("poles, message", [
    ([-1, -2, -3, -4], r"poles: 4 given, but .* have n \+ q = 5 poles \(4 states and 1 fault\)"),
    ([-1, -2, -3, -4, -5, -6], r"poles: 6 given"),
    ([-1, -2, -3, -4, 0.5], r"pole 0\.5 is not in the open left half-plane"),
    ([-1, -2, -3, 2j, -2j], r"poles 0\+2j, 0-2j are not in the open left half-plane"),
    ([-1, -2, -3, -4 + 1j, -4 + 1j], r"-4\+1j comes without its conjugate -4-1j"),
    ([-1, -2, -4 + 1j, -4 + 1j, -4 - 1j], r"-4\+1j comes without its conjugate -4-1j as often as itself"),
    ([-1, -1, -1, -2, -3], r"-1 is repeated 3 times, more than rank C = 2 \(the independent outputs of the 3\)"),
    ([-1, -2, -3, -4, float("nan")], r"poles must be finite numbers \(complex allowed\), got nan"),
    ([-1, -2, -3, -4, True], r"got True"),
    (["-1"] * 5, r"got '-1'"),
    ([[-1, -2], [-3, -4]], r"poles must be a list of numbers, got an array of shape \(2, 2\)"),
], ids=["too-few", "too-many", "right-half-plane", "imaginary-axis", "no-conjugate", "unequal-conjugates",
        "repeated-beyond-outputs", "nan", "bool", "string", "matrix"])
def test_bad_poles_are_refused_naming_the_problem(poles, message):
    with pytest.raises(DesignError, match=message):
        place_estimator_poles(paper_model(), poles)


@pytest.mark.parametrize("weights, message", [
    ({"rho1": 0.0}, "rho1 must be a positive finite number, got 0.0"),
    ({"mu": -1.0}, "mu must be a positive finite number, got -1.0"),
    ({"rho1": float("inf")}, "rho1 must be a positive finite number"),
], ids=["rho1-zero", "mu-negative", "rho1-infinite"])
def test_bad_weights_are_refused(weights, message):
    with pytest.raises(DesignError, match=message):
        place_estimator_poles(paper_model(), POLES, **weights)


def test_a_model_that_is_no_linear_model_is_refused():
    with pytest.raises(DesignError, match="model must be a LinearModel, got str 'paper'"):
        place_estimator_poles("paper", POLES)
