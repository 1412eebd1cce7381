"""mu on a model with a large fault matrix F: the design's warning, messages and mu-free retry.

The model is a lateral one (states beta, p, r, phi; one aileron input; the actuator fault F = B, ||F||^2 = 400)
on which the paper's mu = 1.2 gives mu ||F||^2 = 480 against the paper model's 88.2 (docs/design.md section 4).
"""

import copy
import json
import pickle
import re
import warnings
from dataclasses import replace

import networkx as nx
import numpy as np
import pytest
import scipy.linalg

from typer.testing import CliRunner

from _error_system import mode_by_hand, swept_norm

from wingwatch.design import (DesignOptions, InfeasibleDesignError, MuScaleWarning, UnverifiedDesignError,
                              synthesize_gains, write_design_file)
from wingwatch.design import synthesis
from wingwatch.design.options import PAPER_MU, PAPER_MU_FAULT_SCALE
from wingwatch.estimator import ErrorSystem
from wingwatch.model import LinearModel
from wingwatch.presets import paper_model
from wingwatch.scenario import WEIGHT_DEFAULTS, parse_scenario
from wingwatch.topology import Topology

A = np.array([[-0.5, 0, -1, 0.05], [-10, -8, 1, 0], [3, -0.2, -0.6, 0], [0, 1, 0, 0]])
B = np.array([[0], [20], [-0.5], [0.0]])
E = np.array([[-0.025], [0.5], [-0.15], [0.0]])
C = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

#: The advice every message and the warning give for this model: mu ||F||^2 = 1.2 x 400, and the range of mu
#: from 88.2 / 400 (the paper's mu ||F||^2) down to 1 / 400.
ADVICE = ("mu ||F||^2 = 480 here, against 88.2 for the paper's model at its mu = 1.2 (S = mu F^T sets the scale "
          "of the fault-estimate coordinates, in which the gain bound caps K3 and K4; docs/design.md section 4): "
          "try a smaller mu, between 0.22 (the paper's mu ||F||^2) and 1 / ||F||^2 = 0.0025")


def lateral_model(A=A):
    return LinearModel(A, B, C, E=E, F=B.copy())


def unstable_lateral_model():
    unstable = A.copy()
    unstable[0, 0] = 2.0
    return lateral_model(unstable)


def swept_hinf_norm(A_xi, E_xi, C_xi, frequencies=np.logspace(-3, 4, 3000)):
    """max over a dense grid of sigma_max(C (j w I - A)^-1 E): a lower bound of the H-infinity norm."""
    eye = np.eye(A_xi.shape[0])
    return max(np.linalg.svd(C_xi @ np.linalg.solve(1j * w * eye - A_xi, E_xi), compute_uv=False)[0]
               for w in frequencies)


def assert_certified(result, topology, decay_rate=1.0, gain_bound=200.0):
    """The gains checked without the LMI: every error mode left of -decay_rate (ErrorSystem's poles), the
    stacked H-infinity norm by a frequency sweep below the certified gamma, and the gains within the bound."""
    system = ErrorSystem(result.estimator, topology)
    assert system.is_hurwitz()
    assert system.spectral_abscissa() < -decay_rate
    swept = swept_hinf_norm(*system.stacked_matrices())
    assert swept <= result.gamma * (1 + 1e-9)
    assert swept == pytest.approx(system.hinf_norm(), rel=1e-2)
    norms = result.info.verification.gain_norms
    assert max(norms["Kbar1"], norms["Kbar2"]) <= gain_bound * (1 + 1e-3)
    return swept


def test_the_paper_reference_is_the_paper_models_mu_times_its_fault_gain():
    """88.2 = 1.2 ||F||^2 with the paper's F; its design at the default mu warns of nothing."""
    model = paper_model()
    assert PAPER_MU == DesignOptions().mu == 1.2
    assert PAPER_MU_FAULT_SCALE == pytest.approx(1.2 * np.linalg.norm(model.F, 2) ** 2, rel=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MuScaleWarning)
        result = synthesize_gains(model, Topology.paper_both_way())
    assert result.info.verification.ok
    assert not any("mu-free" in note for note in result.info.messages)  # solved in the estimator's coordinates


def test_the_default_mu_on_a_large_fault_matrix_warns_and_the_advice_holds():
    """The bound holds |[K1; K3]| at 200 with mu = 1.2 (gamma 0.47); the mu the warning proposes gives gamma
    below 0.07 with the same decay rate and gain bound."""
    model, graph = lateral_model(), Topology.paper_both_way()
    with pytest.warns(MuScaleWarning) as caught:
        default = synthesize_gains(model, graph)
    (warned,) = [w for w in caught if w.category is MuScaleWarning]  # not a ResourceWarning GC raises meanwhile
    text = str(warned.message)
    assert warned.filename == __file__  # the user's line, not the library's
    assert text.startswith("the gain bound 200 holds this design back at the default mu = 1.2 (|[K1; K3]| = 199.9")
    assert ADVICE in text
    assert default.gamma > 0.4
    advised = {mu: synthesize_gains(model, graph, DesignOptions(mu=mu)) for mu in (0.22, 0.0025)}
    for result in advised.values():
        assert result.gamma < 0.07 and result.gamma < default.gamma / 6
        assert_certified(result, graph)


@pytest.fixture(scope="module")
def default_design():
    """The lateral model's design on the paper's graph at the default mu (1.2, not given: it warns)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MuScaleWarning)
        return synthesize_gains(lateral_model(), Topology.paper_both_way())


def assert_same_design(result, reference):
    """The same LMIs solved the same way: the same gamma and gains."""
    assert result.gamma == pytest.approx(reference.gamma, rel=1e-6)
    for name in ("Kbar1", "Kbar2"):
        np.testing.assert_allclose(getattr(result.estimator.gains, name), getattr(reference.estimator.gains, name),
                                   rtol=1e-6, atol=1e-9 * np.abs(getattr(reference.estimator.gains, name)).max())


def test_a_mu_the_user_gives_is_kept_without_a_warning(default_design):
    """mu = 1.2 given designs what the default mu designs, without the warning; gains that hold without the LMI
    (gamma 0.47 at the gain bound, docs/design.md section 4)."""
    options = DesignOptions(mu=1.2)
    assert options.mu_given and not DesignOptions().mu_given and options == DesignOptions()
    with warnings.catch_warnings():
        warnings.simplefilter("error", MuScaleWarning)
        result = synthesize_gains(lateral_model(), Topology.paper_both_way(), options)
    assert_same_design(result, default_design)
    assert_certified(result, Topology.paper_both_way())
    assert result.gamma == pytest.approx(0.47, abs=0.005)  # docs/design.md: gamma = 0.47


def failing_solves(monkeypatch, fails):
    """_Problem.solve returns 'solver_error', with no solution, where ``fails(problem)`` holds, and solves as ever
    elsewhere: which status a solver returns on hard LMIs depends on its version and BLAS, not on wingwatch."""
    solve = synthesis._Problem.solve
    monkeypatch.setattr(synthesis._Problem, "solve", lambda self: "solver_error" if fails(self) else solve(self))


def in_the_estimators_coordinates(problem) -> bool:
    return problem.coordinates is None


def min_gamma_by_clarabel(problem) -> bool:
    """A CLARABEL search for the smallest gamma (not a feasibility problem without gamma), in any coordinates."""
    return problem.options.solver == "CLARABEL" and not problem.problem.objective.args[0].is_constant()


def test_a_copied_or_pickled_option_set_keeps_whether_mu_was_given():
    """mu_given is recorded at construction, not read off the value (a copy, a pickle to a campaign's worker
    keep it), and every record holds the mu used, 1.2, given or not."""
    for options, given in ((DesignOptions(), False), (DesignOptions(mu=None), False), (DesignOptions(mu=1.2), True)):
        for copied in (pickle.loads(pickle.dumps(options)), copy.deepcopy(options), copy.copy(options)):
            assert copied.mu_given is given and copied.mu == 1.2 and copied == options
        assert json.loads(json.dumps(options.to_dict()))["mu"] == 1.2
    assert DesignOptions(**DesignOptions().to_dict()).mu_given  # the 1.2 used, passed on, is a mu given
    assert not replace(DesignOptions(mu=0.5), rho2=0.0, mu=None).mu_given


def lateral_scenario(**estimator):
    """The lateral model on the paper's graph, its gains designed at start, with ``estimator`` settings."""
    matrices = {"A": A, "B": B, "C": C, "E": E, "F": B}
    return parse_scenario({"name": "lateral", "model": {k: v.tolist() for k, v in matrices.items()},
                           "topology": {"preset": "paper_both_way"}, "estimator": {"gains": "design", **estimator}})


def test_a_scenario_designing_without_mu_warns_and_records_the_mu_used(tmp_path, default_design):
    """The scenario passes no mu it does not give (its other defaults are DesignOptions' own, Table 2's), so the
    design warns as the API's does; the gains, the options, the design file and the report hold mu = 1.2."""
    assert WEIGHT_DEFAULTS == {name: getattr(DesignOptions(), name) for name in WEIGHT_DEFAULTS}
    scenario = lateral_scenario()
    with pytest.warns(MuScaleWarning, match=r"holds this design back at the default mu = 1\.2") as caught:
        gains, info = scenario.build_gains(scenario.build_model(), scenario.build_topology())
    assert ADVICE in str(caught[0].message)
    options, result = info["design_options"], info["design_result"]
    assert not options.mu_given and gains.mu == options.mu == 1.2
    assert_same_design(result, default_design)  # the same design as the API's at mu = 1.2
    written = json.loads(write_design_file(result, tmp_path / "design.json").read_text())
    assert written["mu"] == written["options"]["mu"] == 1.2
    assert ", mu = 1.2, " in result.report()
    assert parse_scenario(scenario.model_dump(exclude_unset=True)).estimator.mu is None  # as a campaign copies it


@pytest.mark.parametrize("estimator", [{"mu": 1.2}, {"design": {"mu": 1.2}}], ids=["estimator", "design-table"])
def test_a_scenario_giving_mu_designs_without_the_warning(estimator, default_design):
    scenario = lateral_scenario(**estimator)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MuScaleWarning)
        gains, info = scenario.build_gains(scenario.build_model(), scenario.build_topology())
    assert info["design_options"].mu_given and gains.mu == 1.2
    assert_same_design(info["design_result"], default_design)


def test_wingwatch_design_warns_without_mu_and_not_with_it(tmp_path, default_design):
    """The command's --mu defaults to not given: the warning is a `warning:` line; --mu 1.2 keeps it quiet, with
    the same design, and the design file records mu = 1.2 either way."""
    from wingwatch.cli import app

    path = tmp_path / "lateral.toml"
    path.write_text(lateral_scenario().to_toml())
    outputs = {}
    for flags in ((), ("--mu", "1.2")):
        out = tmp_path / f"design{len(flags)}.json"
        result = CliRunner().invoke(app, ["design", "--scenario", str(path), "--no-compare", "--json", str(out),
                                             *flags])
        assert result.exit_code == 0, result.output
        outputs[flags] = [line for line in result.output.splitlines() if line.startswith("warning:")]
        written = json.loads(out.read_text())
        assert written["mu"] == written["options"]["mu"] == 1.2
        assert written["gamma"] == pytest.approx(default_design.gamma, rel=1e-6)  # the API's design at mu = 1.2
    assert [line.startswith("warning: the gain bound 200 holds this design back at the default mu = 1.2")
            for line in outputs[()]] == [True]
    assert outputs[("--mu", "1.2")] == []


@pytest.mark.parametrize("topology, options", [
    (Topology.paper_both_way(), DesignOptions(rho2=0.0)),  # the decentralised baseline
    (Topology.from_networkx(nx.empty_graph(1)), None),  # one UAV: the interval [0, 0]
], ids=["decentralised", "one-uav"])
def test_designs_that_fail_in_the_estimators_coordinates_are_solved_in_the_mu_free_ones(topology, options,
                                                                                         monkeypatch):
    """Both leave one mode, A1 - rho1 Kb1 C1, so both give the same gamma and norm, as the design does however
    CLARABEL solves it here (the same LMIs); the gains are checked without the LMI (ErrorSystem's poles, a
    frequency sweep of the H-infinity norm)."""
    with pytest.warns(MuScaleWarning):
        solved = synthesize_gains(lateral_model(), topology, options)
    failing_solves(monkeypatch, in_the_estimators_coordinates)
    with pytest.warns(MuScaleWarning):
        retried = synthesize_gains(lateral_model(), topology, options)
    assert any("CLARABEL failed (status: solver_error) in the estimator's coordinates; these gains were solved for "
               "in the mu-free coordinates" in note for note in retried.info.messages)
    for result in (solved, retried):
        swept = assert_certified(result, topology)
        assert result.gamma == pytest.approx(0.4593, rel=1e-3)  # docs/design.md: "(gamma = 0.4593, verified)"
        # the norm itself, below the certified bound (one P also proves the decay rate and the disk): that of
        # the one mode A1 - rho1 Kb1 C1, assembled by hand from the model, the same for both
        one_mode = swept_norm(*mode_by_hand(lateral_model(), result.estimator.gains, 0.0))
        assert swept == pytest.approx(one_mode, rel=1e-3)
    assert retried.gamma == pytest.approx(solved.gamma, rel=1e-3)
    assert swept_norm(*mode_by_hand(lateral_model(), solved.estimator.gains, 0.0)) == pytest.approx(one_mode, rel=1e-2)


def test_an_scs_failure_says_what_clarabel_did_in_the_same_call(monkeypatch):
    """Not "try the other solver": CLARABEL is run on the same LMIs, and its verified gamma is the one a
    CLARABEL design gives. SCS is made to return gains of 1e-6 (P = I, Y all 1e-6) as 'optimal_inaccurate' in
    both coordinates: they fail verification, since A1 is similar to [[A, F], [0, 0]], whose eigenvalue 0 they
    move by far less than the decay rate of 1 asks for."""
    graph = Topology.paper_both_way()
    with pytest.warns(MuScaleWarning):
        clarabel = synthesize_gains(lateral_model(), graph, DesignOptions(rho2=0.0))
    solve = synthesis._Problem.solve

    def tiny_gains_from_scs(problem):
        if problem.options.solver != "SCS":
            return solve(problem)
        problem.P_w.value = np.eye(problem.P_w.shape[0])
        problem.Y1_w.value, problem.Y2_w.value = np.full(problem.Y1_w.shape, 1e-6), np.zeros(problem.Y2_w.shape)
        problem.gamma.value = 1.0
        return "optimal_inaccurate"

    monkeypatch.setattr(synthesis._Problem, "solve", tiny_gains_from_scs)
    with pytest.raises(UnverifiedDesignError) as caught:
        synthesize_gains(lateral_model(), graph, DesignOptions(rho2=0.0, solver="SCS"))
    message = str(caught.value)
    assert "Try the other solver" not in message and "Try another solver" not in message
    assert re.search(r"^SCS returned status 'optimal_inaccurate' \(in the mu-free coordinates it returned gains "
                     r"that fail verification \(status: optimal_inaccurate\)\), but the gains fail verification: "
                     r"slowest pole real part -?0\.00\d+ is not left of -1;", message)
    assert f"CLARABEL, tried here, solves the same LMIs (gamma = {clarabel.gamma:.4g}, verified): choose solver " \
           "'CLARABEL'" in message
    assert "Or change mu: " + ADVICE in message


def test_scs_on_a_large_fault_matrix_returns_certified_gains_or_says_what_clarabel_did():
    """Whatever this SCS makes of the lateral model's LMIs (its status depends on its version and BLAS), the call
    returns gains that hold without the LMI, or refuses them naming CLARABEL's verified design."""
    graph = Topology.paper_both_way()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MuScaleWarning)
            result = synthesize_gains(lateral_model(), graph, DesignOptions(rho2=0.0, solver="SCS"))
    except (InfeasibleDesignError, UnverifiedDesignError) as exc:
        assert "CLARABEL, tried here, solves the same LMIs (gamma = " in str(exc)
    else:
        assert_certified(result, graph)


def test_when_every_solve_fails_the_message_says_what_both_solvers_did(monkeypatch):
    """A solver that always fails (each solve, in both coordinates, and the feasibility problems): the message
    reports the other solver's failure instead of advising it."""
    failing_solves(monkeypatch, lambda problem: True)
    with pytest.raises(InfeasibleDesignError) as caught:
        synthesize_gains(lateral_model(), Topology.paper_both_way())
    message = str(caught.value)
    assert "(CLARABEL status: solver_error; in the mu-free coordinates it failed (status: solver_error))" in message
    assert ("CLARABEL failed numerically, which does not show that no gains exist. SCS, tried here, fails too: it "
            "failed (status: solver_error), and in the mu-free coordinates it failed (status: solver_error). Or "
            "change mu: " + ADVICE + ". Or raise the gain bound (200 here), or rescale the model (its units)"
            ) in message
    assert "Try the other solver" not in message


def test_a_numerical_failure_on_a_model_of_moderate_mu_scale_names_mu_and_the_gain_bound(monkeypatch):
    """A tester's aircraft model failed numerically at mu ||F||^2 = 73 (no smaller mu proposed there: below twice
    the paper model's) and the message ended "... fails too: .... Or rescale the model (its units)", naming
    neither mu nor the gain bound, though a smaller mu and a larger bound each solved it."""
    failing_solves(monkeypatch, lambda problem: True)
    with pytest.raises(InfeasibleDesignError) as caught:
        synthesize_gains(paper_model(), Topology.paper_both_way(), DesignOptions(mu=1.2, gain_bound=300.0))
    assert str(caught.value).endswith(
        "Or try another mu (1.2 here: S = mu F^T sets the scale of the fault-estimate coordinates, and the "
        "conditioning of the LMIs with it; docs/design.md section 4), raise the gain bound (300 here), or rescale "
        "the model (its units)")


def test_an_unstable_plant_is_not_called_infeasible_when_only_the_solver_fails(monkeypatch):
    """The tester's report: "probably no solution with decay rate 1 and gain bound 200" at mu = 1.2. CLARABEL's
    search for gamma is made to fail (as it did on the tester's machine) while its feasibility problems solve:
    the message says the failure is numerical, what SCS did, and names mu; the mu it proposes meets the same
    decay rate and gain bound, checked without the LMI."""
    model, graph = unstable_lateral_model(), Topology.paper_both_way()
    failing_solves(monkeypatch, min_gamma_by_clarabel)
    with pytest.raises(InfeasibleDesignError) as caught:
        synthesize_gains(model, graph)
    message = str(caught.value)
    assert "probably have no solution" not in message
    assert ("CLARABEL finds gains that meet these requirements (a feasibility problem without gamma), so the "
            "failure is numerical, in the search for the smallest gamma. SCS, tried here, ") in message
    assert ("Or change mu: " + ADVICE + ". Or raise the gain bound (200 here), or rescale the model (its units)"
            in message)
    assert "Try the other solver" not in message
    monkeypatch.undo()
    for mu in (0.22, 0.0025):
        assert_certified(synthesize_gains(model, graph, DesignOptions(mu=mu)), graph)


def test_the_paper_model_at_mu_20_is_solved_through_the_retry_and_keeps_its_certificate(monkeypatch):
    """docs/design.md section 4: Clarabel fails on the estimator's coordinates from mu = 20 on (made to here, as
    its version decides); the retry's gains are certified in the estimator's own coordinates (those of mu = 20)
    and checked without the LMI, as the design's are however CLARABEL solves it here."""
    graph = Topology.paper_both_way()
    solved = synthesize_gains(paper_model(), graph, DesignOptions(mu=20.0))
    failing_solves(monkeypatch, in_the_estimators_coordinates)
    retried = synthesize_gains(paper_model(), graph, DesignOptions(mu=20.0))
    assert any("solved for in the mu-free coordinates" in note for note in retried.info.messages)
    assert "note: CLARABEL failed (status: solver_error) in the estimator's coordinates" in retried.report()
    for result in (solved, retried):
        assert result.gains.mu == 20.0 and result.info.verification.ok
        assert_certified(result, graph)


def test_the_mu_free_coordinates_give_congruent_lmis_with_mu_free_data():
    """T A1 T^-1 = [[A, F], [0, 0]] and the other data lose mu too; each mode LMI for (P, Y) = (T^T P_w T, T^T Y_w)
    equals blockdiag(T, I)^T [the LMI for (P_w, Y_w) on the transformed data] blockdiag(T, I)."""
    from wingwatch.design.checks import mu_free_coordinates
    from wingwatch.design.lmi import mode_lmis, transformed_data
    from wingwatch.design.synthesis import error_data, reduce_outputs

    model, options = lateral_model(), DesignOptions()
    data, _ = error_data(model, options, reduce_outputs(model, True).T)
    T = mu_free_coordinates(model, options.mu)
    free = transformed_data(data, T)
    np.testing.assert_allclose(free.A1, np.block([[A, B], [np.zeros((1, 5))]]), atol=1e-9)
    np.testing.assert_allclose(free.E1, np.block([[E, np.zeros((4, 1))], [np.zeros((1, 1)), np.eye(1)]]), atol=1e-12)
    np.testing.assert_allclose(free.Cf, np.hstack([np.zeros((1, 4)), np.eye(1)]), atol=1e-12)
    rng = np.random.default_rng(3)
    root = rng.normal(size=(5, 5))
    P_w, Y1_w, Y2_w = root @ root.T + np.eye(5), rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    P, Y1, Y2 = T.T @ P_w @ T, T.T @ Y1_w, T.T @ Y2_w
    for lam in (0.0, 4.0, 1 + 2j):
        original = mode_lmis(P, Y1, Y2, 0.3, data, lam, 1.0, (0.0, 100.0))
        solved = mode_lmis(P_w, Y1_w, Y2_w, 0.3, free, lam, 1.0, (0.0, 100.0))
        for name, expression in original.items():
            lmi, size = np.asarray(getattr(expression, "value", expression)), expression.shape[0]
            copies = size // 5 if name != "hinf" else (2 if complex(lam).imag else 1)
            blocks = [T, np.eye(size // copies - 5)] if name == "hinf" else [T]
            W = np.kron(np.eye(copies), scipy.linalg.block_diag(*blocks))
            congruent = W.T @ np.asarray(getattr(solved[name], "value", solved[name])) @ W
            np.testing.assert_allclose(lmi, congruent, rtol=1e-9, atol=1e-9 * np.abs(lmi).max())


def test_min_gain_that_fails_in_the_estimators_coordinates_is_solved_in_the_mu_free_ones(monkeypatch):
    """objective min_gain takes min_gamma's retry: its bisection of the gain bound, made to fail in the
    estimator's coordinates (as CLARABEL does there on badly scaled LMIs, depending on its version), is made
    again in the mu-free ones. Its gains are checked without the LMI (ErrorSystem's poles, a frequency sweep of
    the stacked H-infinity norm below gamma = 0.6), as are those solved here however CLARABEL solves them."""
    graph, options = Topology.paper_both_way(), DesignOptions(objective="min_gain", gamma=0.6)
    solved = synthesize_gains(lateral_model(), graph, options)
    failing_solves(monkeypatch, in_the_estimators_coordinates)
    retried = synthesize_gains(lateral_model(), graph, options)
    assert any("CLARABEL failed (status: solver_error) in the estimator's coordinates; these gains were solved for "
               "in the mu-free coordinates" in note for note in retried.info.messages)
    for result in (solved, retried):
        assert result.gamma == 0.6 and result.info.verification.ok
        swept = assert_certified(result, graph, gain_bound=result.info.gain_bound)
        assert swept < 0.6
    # the same LMIs in both coordinates: the same smallest bound, to the bisection's 2 % (two steps apart at most)
    assert retried.info.gain_bound == pytest.approx(solved.info.gain_bound, rel=0.05)


def test_min_gain_that_fails_numerically_in_both_coordinates_does_not_say_gamma_cannot_be_certified(monkeypatch):
    """Every SDP fails numerically, min_gamma's under the cap too (the fallback of the search): the message says
    that this shows nothing of the gains, and what to try."""
    failing_solves(monkeypatch, lambda problem: True)
    with pytest.raises(InfeasibleDesignError) as caught:
        synthesize_gains(lateral_model(), Topology.paper_both_way(), DesignOptions(objective="min_gain", gamma=0.6))
    assert str(caught.value) == (
        "CLARABEL could not search for the smallest gain bound keeping gamma = 0.6 within gain bound 200: CLARABEL "
        "failed numerically on the fixed-gamma LMIs of this search in both coordinates, and minimising gamma under "
        "the bound (objective 'min_gamma', the same LMIs) failed (status: solver_error) at the cap too, in both "
        "coordinates, which does not show that no gains exist: raise gain_bound, try solver 'SCS', or ask for a "
        "larger gamma; or change mu: " + ADVICE)


def test_min_gain_whose_fixed_gamma_sdps_fail_numerically_judges_each_bound_by_minimising_gamma(monkeypatch):
    """The paper's model, gamma = 0.3, with every fixed-gamma SDP failing numerically (as Clarabel's do on the
    lateral model at mu = 3): the search judges each gain bound by min_gamma's SDP under it, and finds the bound
    the plain search finds (28.91, both to 2 %), its gains checked without the LMI."""
    graph = Topology.paper_both_way()
    options = DesignOptions(objective="min_gain", gamma=0.3)
    plain = synthesize_gains(paper_model(), graph, options)
    failing_solves(monkeypatch, lambda problem: problem.options.objective == "min_gain")
    result = synthesize_gains(paper_model(), graph, options)
    assert result.info.gain_bound == pytest.approx(plain.info.gain_bound, rel=0.05)
    assert assert_certified(result, graph, gain_bound=result.info.gain_bound) < 0.3
    assert any("each gain bound was judged by minimising gamma under it" in note for note in result.info.messages)
    assert not any("judged" in note for note in plain.info.messages)  # a search that solves is never re-made


def test_min_gain_on_the_lateral_model_at_mu_3_is_designed_where_its_fixed_gamma_sdps_fail(monkeypatch):
    """`wingwatch design --objective min_gain --gamma 2 --mu 3` on the lateral model failed ("CLARABEL failed
    numerically ... within gain bound 200"), although min_gamma certifies 1.70 there: the search now finds gains
    keeping gamma = 2 within the cap, checked without the LMI. Below what min_gamma certifies under the cap, with
    the fixed-gamma SDPs failing numerically (as Clarabel's do at gamma = 1.65; at 1.6 it says infeasible), the
    message gives that gamma, which min_gamma's own design (the public API) verifies."""
    model, graph = lateral_model(), Topology.paper_both_way()
    result = synthesize_gains(model, graph, DesignOptions(objective="min_gain", gamma=2.0, mu=3.0))
    assert result.info.gain_bound <= 200.0
    assert assert_certified(result, graph, gain_bound=result.info.gain_bound) < 2.0
    best = synthesize_gains(model, graph, DesignOptions(mu=3.0))
    assert assert_certified(best, graph) < best.gamma < 1.8
    failing_solves(monkeypatch, lambda problem: problem.options.objective == "min_gain")
    with pytest.raises(InfeasibleDesignError) as caught:
        synthesize_gains(model, graph, DesignOptions(objective="min_gain", gamma=1.6, mu=3.0))
    said = str(caught.value)
    assert said.startswith("gamma = 1.6 cannot be certified with the requested pole region within gain bound 200")
    asked = float(re.search(r"ask for gamma >= ([0-9.]+),", said)[1])
    assert f"certifies gamma = {best.gamma:.6g} at best under the cap (verified)" in said
    assert best.gamma <= asked < best.gamma + 0.01  # three digits, rounded up: what is asked for can be kept


def test_min_gain_beyond_reach_at_mu_1_2_on_a_large_fault_matrix_names_mu():
    """gamma = 0.3 under the bound 200 at mu = 1.2, below the 0.47 that minimising gamma gives there (the
    independent evidence); the smaller mu the message proposes keeps it, checked without the LMI."""
    model, graph = lateral_model(), Topology.paper_both_way()
    with pytest.raises(InfeasibleDesignError) as caught:
        synthesize_gains(model, graph, DesignOptions(objective="min_gain", gamma=0.3))
    assert str(caught.value).endswith("or ask for a larger gamma; or change mu: " + ADVICE)
    advised = synthesize_gains(model, graph, DesignOptions(objective="min_gain", gamma=0.3, mu=0.22))
    assert assert_certified(advised, graph, gain_bound=advised.info.gain_bound) < 0.3
