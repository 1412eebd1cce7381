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


def test_a_model_with_independent_outputs_and_two_faults_gets_its_poles():
    """A model of other sizes (n = 3, q = 2, p = 2, rank C = p, an unstable A): n + q = 5 poles, one repeated
    p times, and a pole repeated p + 1 times refused naming the number of outputs."""
    rng = np.random.default_rng(5)
    model = LinearModel(A=rng.normal(size=(3, 3)) + np.eye(3), B=rng.normal(size=(3, 1)), C=rng.normal(size=(2, 3)),
                        E=rng.normal(size=(3, 1)), F=rng.normal(size=(3, 2)))
    poles = [-2.0, -2.0, -5.0, -1 + 3j, -1 - 3j]
    gains = place_estimator_poles(model, poles, rho1=0.3)
    assert gains.K1.shape == (3, 2) and gains.K3.shape == (2, 2)
    assert np.allclose(placed_poles(model, gains), sorted_poles(poles), rtol=1e-8, atol=1e-8)
    with pytest.raises(DesignError, match=r"-2 is repeated 3 times, more than rank C = 2 \(the number of outputs\)"):
        place_estimator_poles(model, [-2.0, -2.0, -2.0, -1 + 3j, -1 - 3j])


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
    ([-1, -1, -1, -2, -3], r"-1 is repeated 3 times, more than rank C = 2 \(2 of the 3 outputs are independent\)"),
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


@pytest.mark.parametrize("shift, refused", [(0.01, True), (1e-6, False)], ids=["beyond-tolerance", "within"])
def test_an_inaccurate_placement_is_refused_rather_than_returned(monkeypatch, shift, refused):
    """place_poles made to place -15 - shift where -15 is asked (the gains of POLES but one, well separated, so
    placed to rounding): a shift of 0.01 is beyond 1e-6 of the largest |pole|, 15, and refused naming the pole
    placed; one of 1e-6 is within it, and the gains are returned with that pole, by eigenvalues made by hand."""
    from wingwatch.design import poles as placement

    placing_gain = placement._placing_gain
    shifted = np.array(POLES[:2] + [POLES[2] - shift] + POLES[3:], dtype=complex)
    monkeypatch.setattr(placement, "_placing_gain", lambda A1, C1, poles: placing_gain(A1, C1, shifted))
    model = paper_model()
    if refused:
        with pytest.raises(DesignError, match=r"the placement is inaccurate: A1 - rho1 \[K1; K3\] C1 has poles "
                                              r".*-15\.01.*, one of them 0\.01 from the pole asked for \(more than "
                                              r"1e-06 of the largest \|pole\|, 15\); poles nearly repeated more than "
                                              r"rank C times place badly, so spread them"):
            place_estimator_poles(model, POLES)
    else:
        gains = place_estimator_poles(model, POLES)
        np.testing.assert_allclose(placed_poles(model, gains), sorted_poles(shifted), atol=1e-9)


def test_poles_that_need_gains_beyond_the_largest_are_refused_as_a_design_error():
    with pytest.raises(DesignError, match=r"poles -1e\+07, .* need gains too large for the estimator: K1 has an "
                                          r"entry of [0-9.e+]+, above 1e\+12"):
        place_estimator_poles(paper_model(), [-1e7, -2e7, -3e7, -4e7, -5e7])


def test_a_model_that_is_no_linear_model_is_refused():
    with pytest.raises(DesignError, match="model must be a LinearModel, got str 'paper'"):
        place_estimator_poles("paper", POLES)


# the scenario option: [estimator] gains = "poles" ---------------------------------------------------------------

def placed_scenario(**estimator) -> dict:
    """A 3 s scenario of the paper's model and graph with F1's step fault of 2 at 1 s, no disturbance, zero
    control and no health monitor: each UAV's estimation error is its error system's response alone."""
    return {"name": "placed", "simulation": {"duration": 3.0, "dt": 0.01, "record_dt": 0.01},
            "model": {"preset": "paper"}, "topology": {"preset": "paper_both_way"},
            "estimator": {"gains": "poles", "poles": [-10, -12, -15, "-8+6j", "-8 - 6j"], **estimator},
            "faults": [{"agent": "F1", "kind": "step", "amplitude": 2.0, "onset": 1.0}],
            "disturbances": {}, "health": {"enabled": False}}


def test_a_scenario_with_placed_poles_simulates_the_placed_error_dynamics():
    """The scenario's gains are place_estimator_poles' for its poles and weights, and the simulated fault
    estimation error of F1 is the closed form Cf expm(A (t - 1)) xi0 of the hand-built mode, where the step's
    df/dt = 2 delta(t - 1) sets xi0 = [0; 2] (the simulator's zero-order hold is exact for a held step). With
    rho2 = 0 the other UAVs' estimates never see F1's fault: their errors stay exactly 0."""
    import scipy.linalg

    from wingwatch.scenario import parse_scenario

    simulation = parse_scenario(placed_scenario(rho1=0.7, mu=2.0)).build()
    model, gains = simulation.estimator.model, simulation.estimator.gains
    direct = place_estimator_poles(paper_model(), POLES, rho1=0.7, mu=2.0)
    assert np.array_equal(gains.K1, direct.K1) and np.array_equal(gains.K3, direct.K3)
    assert (gains.rho1, gains.rho2, gains.mu) == (0.7, 0.0, 2.0)
    results = simulation.run()
    error = (results.f - results.f_hat).values[:, :, 0]  # time x agent
    t = results.time.values
    A, _, Cf = mode_by_hand(model, gains, 0.0)
    xi0 = np.zeros(A.shape[0])
    xi0[-1] = 2.0
    after = t >= 1.0
    closed = np.array([(Cf @ scipy.linalg.expm(A * (tk - 1.0)) @ xi0)[0] for tk in t[after]])
    np.testing.assert_allclose(error[after, 1], closed, atol=1e-9)
    assert not np.any(error[~after, 1])
    assert abs(error[-1, 1]) < 1e-4 * 2.0  # decayed as exp(-8 t) (the slowest pole) over 2 s
    assert not np.any(error[:, [0, 2, 3]])


def test_a_scenario_with_placed_poles_is_written_back_as_given():
    """to_toml keeps the complex poles' text ('-8 - 6j'), and the text read back builds the same gains."""
    import tomllib

    from wingwatch.scenario import parse_scenario

    scenario = parse_scenario(placed_scenario())
    text = scenario.to_toml()
    assert 'poles = [-10, -12, -15, "-8+6j", "-8 - 6j"]' in text
    again = parse_scenario(tomllib.loads(text)).build().estimator.gains
    assert np.array_equal(again.Kbar1, scenario.build().estimator.gains.Kbar1)


@pytest.mark.parametrize("estimator, message", [
    ({"poles": None}, r"estimator: gains = 'poles' needs poles = \[\.\.\.\]"),
    ({"gains": "design"}, r"estimator: poles given but gains = 'design' \(use gains = 'poles'\)"),
    ({"rho2": 0.5}, r"estimator: rho2 = 0\.5 with gains = 'poles': pole placement gives the decentralised "
                    r"estimator \(rho2 = 0\)"),
    ({"poles": [-1, -2, -3, -4, "-5i"]}, r"estimator\.poles\[4\]: '-5i' is not a pole: give a number, or a "
                                          r"complex pole as text such as '-3\+4j'"),
    ({"poles": [-1, -2, -3, -4, True]}, r"estimator\.poles\[4\]: True is not a pole"),
    ({"poles": [-1, -2, -3, -4]}, r"^invalid scenario:\n  estimator: poles: 4 given, but .* n \+ q = 5 poles"),
    ({"poles": [-1, -2, -3, "-4+1j", "-4+1j"]},
     r"^invalid scenario:\n  estimator: poles: -4\+1j comes without its conjugate"),
], ids=["no-poles", "poles-without-gains-poles", "rho2", "bad-text", "bool", "count", "conjugate"])
def test_a_scenario_with_bad_poles_is_refused_naming_the_setting(estimator, message):
    from wingwatch.errors import ScenarioError
    from wingwatch.scenario import parse_scenario

    data = placed_scenario(**estimator)
    data["estimator"] = {key: value for key, value in data["estimator"].items() if value is not None}
    with pytest.raises(ScenarioError, match=message):
        parse_scenario(data).build()


def test_rho2_zero_is_accepted_with_placed_poles():
    from wingwatch.scenario import parse_scenario

    assert parse_scenario(placed_scenario(rho2=0.0)).build().estimator.gains.rho2 == 0.0


def test_the_design_page_comparison_gives_the_numbers_it_prints():
    """docs/design.md, "Pole placement": its block's norms d -> e_f are those of its table (those of fixed gains or
    poles to the digits printed; the LMI's and the placement at its poles, which follow the solver's iterates, to
    1 %), and its claim holds: placed at the LMI design's own poles, the gains let d through more than 20 times
    more."""
    from _doc_examples import run_example

    norms = run_example("design.md", "10. Pole placement: a non-LMI baseline")["norms"]
    printed = {"placed at -10, -12, -15, -8 +/- 6j": 1.626, "paper (eq. 30)": 0.8625, "placed at eq. 30's poles": 1.385}
    for name, value in printed.items():
        assert norms[name] == pytest.approx(value, abs=6e-4), name
    assert norms["LMI (rho2 = 0)"] == pytest.approx(0.0571, rel=0.01)
    assert norms["placed at the LMI's poles"] == pytest.approx(1.515, rel=0.01)
    assert norms["placed at the LMI's poles"] > 20 * norms["LMI (rho2 = 0)"]
