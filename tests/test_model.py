"""LinearModel validation and structural checks against facts about the paper's model derived outside wingwatch."""

import numpy as np
import pytest

from wingwatch.errors import ModelError
from wingwatch.model import LinearModel, observability_rank
from wingwatch.presets import paper_model


def test_paper_matrices_facts():
    model = paper_model()
    # derived outside wingwatch: A Hurwitz with these eigenvalues
    eig = np.sort_complex(np.linalg.eigvals(model.A))
    expected = np.sort_complex(np.array([-11.018, -1.491 + 1.291j, -1.491 - 1.291j, -3.5]))
    assert np.allclose(eig, expected, atol=2e-3)
    # row1 - 2 row2 + 4 row3 = 0 makes C rank 2
    assert np.allclose(np.array([1.0, -2.0, 4.0]) @ model.C, 0.0)
    report = model.structure()
    assert report.output_rank == 2
    assert report.observable and report.detectable
    assert not report.matching_condition  # C F = 0
    assert np.allclose(model.C @ model.F, 0.0)
    assert report.augmented_detectable


def test_a_step_of_u_steps_y_omega_and_psi_but_not_x_as_docs_figures_md_says():
    """docs/figures.md said all four states step at 200 s, where u changes: eq. 29's steady-state gain from u,
    -A^-1 B, is [0, 2, 3, 4], so X only pulses (at most 0.44 times the step, 0.8 s after it) and returns. The
    step response here is integrated from the matrix exponential, independently of the simulator."""
    from pathlib import Path

    from scipy.linalg import expm

    model = paper_model()
    gain = -np.linalg.solve(model.A, model.B).ravel()
    np.testing.assert_allclose(gain, [0.0, 2.0, 3.0, 4.0], atol=1e-12)
    augmented = np.zeros((5, 5))
    augmented[:4, :4], augmented[:4, 4:] = model.A, model.B
    times = np.arange(1, 2001) * 0.005  # 10 s of a unit step of u from rest
    x = np.array([expm(augmented * t)[:4, 4] for t in times])
    np.testing.assert_allclose(x[-1], gain, atol=1e-5)
    peak = int(np.argmax(x[:, 0]))
    assert round(x[peak, 0], 2) == 0.44 and round(times[peak], 1) == 0.8 and abs(x[-1, 0]) < 1e-5
    text = " ".join((Path(__file__).parents[1] / "docs" / "figures.md").read_text(encoding="utf-8").split())
    assert ("-A^-1 B = [0, 2, 3, 4]" in text and "X does not step, it shows a brief pulse (at most 0.44 times u's "
            "change, 0.8 s after a step of u)" in text and "All four states step" not in text)


def test_left_null_space_of_paper_C_is_the_redundant_combination():
    v = paper_model().output_left_null_space()
    assert v.shape == (1, 3)
    direction = v[0] / v[0, 0]
    assert np.allclose(direction, [1.0, -2.0, 4.0])


def test_observability_rank_matches_textbook_example():
    # double integrator observed through position is observable, through velocity not
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    assert observability_rank(A, np.array([[1.0, 0.0]])) == 2
    assert observability_rank(A, np.array([[0.0, 1.0]])) == 1


def test_undetectable_model_reported_in_words():
    # unstable unobservable mode at +1
    model = LinearModel(A=np.diag([1.0, -2.0]), B=[[1.0], [1.0]], C=[[0.0, 1.0]], E=[[1.0], [0.0]], F=[[0.0], [1.0]])
    report = model.structure()
    assert not report.observable and not report.detectable and not report.augmented_detectable
    assert "unstable" in str(report)


def test_e_and_f_are_keywords_only():
    """Eq. 3 reads B u + F f + E d: with the paper's q = r = 1, E and F swapped positionally built another
    model without an error."""
    m = paper_model()
    with pytest.raises(TypeError, match="positional"):
        LinearModel(m.A, m.B, m.C, m.F, m.E)
    named = LinearModel(m.A, m.B, m.C, F=m.F, E=m.E)
    assert np.array_equal(named.E, m.E) and np.array_equal(named.F, m.F)


def test_an_unobservable_mode_left_of_the_axis_only_by_rounding_is_not_detectable():
    """A pole at -1e-14 1/s is marginal (a time constant of 3 million years): not detectable."""
    from wingwatch.design.checks import unstable_unobservable_modes

    A, C = np.diag([-1e-14, -2.0]), np.array([[0.0, 1.0]])
    model = LinearModel(A=A, B=[[1.0], [1.0]], C=C, E=[[1.0], [0.0]], F=[[0.0], [1.0]])
    assert not model.structure().detectable
    np.testing.assert_allclose(unstable_unobservable_modes(A, C), [-1e-14])
    assert unstable_unobservable_modes(np.diag([-1e-3, -2.0]), C).size == 0


@pytest.mark.parametrize("change, message", [
    ({"A": np.ones((3, 2))}, "A must be square"),
    ({"B": np.ones((3, 1))}, "B has shape"),
    ({"C": np.ones((3, 5))}, "C has shape"),
    ({"F": [[1.0], [np.nan], [0.0], [0.0]]}, "F contains NaN"),
    ({"F": np.zeros((4, 1))}, "fault channels must be linearly independent"),
    ({"E": "abc"}, "E must be a numeric matrix"),
    ({"C": np.zeros((0, 4))}, r"C has shape \(0, 4\): the model has no outputs \(p = 0\), and an estimator needs at "
                              r"least one output"),
])
def test_bad_model_input_names_the_matrix(change, message):
    base = paper_model()
    kwargs = {name: getattr(base, name) for name in "ABCEF"}
    kwargs.update(change)
    with pytest.raises(ModelError, match=message):
        LinearModel(**kwargs)


def test_a_model_needs_states_and_outputs_but_may_have_no_fault_channels():
    """p = 0 used to be accepted, and a simulation then failed compiling its kernels (IndentationError) and the
    design with an IndexError; n = 0 likewise. q = 0, a model without fault channels, stays a model."""
    with pytest.raises(ModelError, match=r"C has shape \(0, 2\): the model has no outputs \(p = 0\)"):
        LinearModel(-np.eye(2), [[1.0], [0.0]], np.zeros((0, 2)), E=[[0.0], [1.0]], F=[[1.0], [0.0]])
    with pytest.raises(ModelError, match=r"A has shape \(0, 0\): the model has no states \(n = 0\)"):
        LinearModel(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), E=np.zeros((0, 1)), F=np.zeros((0, 0)))
    model = LinearModel(-np.eye(2), [[1.0], [0.0]], np.eye(2), E=[[0.0], [1.0]], F=np.zeros((2, 0)))
    assert (model.n_states, model.n_faults, model.n_outputs) == (2, 0, 2)


def test_a_one_row_output_matrix_may_be_written_flat_and_complex_matrices_are_refused():
    """C = [1, 0, 0, 0] is the row C of one output (a column would not fit n = 4 states); B stays a column."""
    base = paper_model()
    kwargs = {name: getattr(base, name) for name in "ABEF"}
    model = LinearModel(C=[1.0, 0.0, 0.0, 0.0], **{**kwargs, "B": [0.0, 3.5, 3.5, 3.5]})
    assert model.C.shape == (1, 4) and model.B.shape == (4, 1)
    np.testing.assert_array_equal(model.C, [[1.0, 0.0, 0.0, 0.0]])
    with pytest.raises(ModelError, match="A has complex entries; the model's matrices are real"):
        LinearModel(**{**kwargs, "A": base.A + 1j, "C": base.C})


def test_channel_units_default_to_unknown_and_are_kept_per_channel():
    base = paper_model()
    kwargs = {name: getattr(base, name) for name in "ABCEF"}
    unknown = LinearModel(**kwargs)
    assert (unknown.state_units, unknown.input_units, unknown.fault_units, unknown.disturbance_units,
            unknown.output_units) == (("",) * 4, ("",), ("",), ("",), ("",) * 3)  # n, m, q, r, p channels
    given = LinearModel(**kwargs, state_units=["m", "m", "rad/s", "rad"], output_units=("", "m", ""))
    assert given.state_units == ("m", "m", "rad/s", "rad") and given.output_units == ("", "m", "")


def test_the_paper_model_s_units_are_those_of_docs_math():
    """x = [X, Y, omega, psi] in m, m, rad/s, rad; u a lateral acceleration (m/s^2); d (damage and wind) in m/s;
    f and y have no unit the paper gives."""
    model = paper_model()
    assert model.state_units == ("m", "m", "rad/s", "rad")
    assert model.input_units == ("m/s^2",) and model.disturbance_units == ("m/s",)
    assert model.fault_units == ("",) and model.output_units == ("", "", "")


@pytest.mark.parametrize("units, message", [
    ({"state_units": ("m", "m", "rad/s")}, r"state_units has 3 units for 4 states; give one per channel, or none"),
    ({"input_units": "m/s^2"}, r"input_units must be a sequence of 1 unit strings .* not the single string"),
    ({"fault_units": [1.0]}, r"fault_units must hold strings \('' for an unknown unit\), got 1\.0"),
    ({"disturbance_units": 3}, r"disturbance_units must be a sequence of 1 unit strings, got int"),
    ({"output_units": ("m",) * 4}, r"output_units has 4 units for 3 outputs"),
])
def test_bad_units_name_the_keyword(units, message):
    base = paper_model()
    with pytest.raises(ModelError, match=message):
        LinearModel(**{name: getattr(base, name) for name in "ABCEF"}, **units)


def test_equal_models_compare_equal_and_models_that_differ_in_a_matrix_or_a_name_do_not():
    model = paper_model()
    twin = LinearModel(model.A.copy(), model.B.copy(), model.C.copy(), E=model.E.copy(), F=model.F.copy(),
                       state_names=model.state_names, state_units=model.state_units,
                       input_units=model.input_units, disturbance_units=model.disturbance_units)
    assert twin == model and not twin != model  # it raised: "The truth value of an array ... is ambiguous"
    assert LinearModel(model.A * 2, model.B, model.C, E=model.E, F=model.F) != model
    assert LinearModel(model.A, model.B, model.C, E=model.E, F=model.F, state_names=("a", "b", "c", "d")) != model
    assert model != "model"
