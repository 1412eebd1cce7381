"""Named input, fault and disturbance channels: from a scenario's [model] to the results, metrics, events, figures."""

from __future__ import annotations

import dataclasses
import io
import tomllib
import warnings

import matplotlib.pyplot as plt
from matplotlib.font_manager import FontProperties
from matplotlib.mathtext import MathTextParser
import numpy as np
import pytest

from wingwatch import plots
from wingwatch.errors import ModelError, ScenarioError, SimulationError
from wingwatch.metrics import fault_estimation_metrics
from wingwatch.model import LinearModel
from wingwatch.presets import paper_model
from wingwatch.scenario import load_scenario, parse_scenario
from wingwatch.signals import FaultSchedule, FaultSignal

NAMES = {"input_names": ["a_lat"], "fault_names": ["aileron"], "disturbance_names": ["gust"],
         "output_names": ["X", "Y", "psi"]}


def _matrices() -> dict:
    return {name: getattr(paper_model(), name) for name in "ABCEF"}


def test_the_channels_are_numbered_from_one_unless_named():
    model = LinearModel(**_matrices())
    assert (model.input_names, model.fault_names, model.disturbance_names, model.output_names) == (
        ("u1",), ("f1",), ("d1",), ("y1", "y2", "y3"))
    named = LinearModel(**_matrices(), **NAMES)
    assert (named.input_names, named.fault_names, named.disturbance_names, named.output_names) == (
        ("a_lat",), ("aileron",), ("gust",), ("X", "Y", "psi"))


@pytest.mark.parametrize("names, message", [
    ({"fault_names": ["f1", "f2"]}, r"fault_names has 2 names for 1 fault channels"),
    ({"input_names": "u"}, r"input_names must be a sequence of 1 names, not the single string 'u'"),
    ({"disturbance_names": [" "]}, r"disturbance_names must be non-empty strings, got ' '"),
    ({"output_names": ["y", "y", "z"]}, r"output_names must be unique; 'y' names several outputs"),
])
def test_bad_channel_names_name_the_keyword(names, message):
    with pytest.raises(ModelError, match=message):
        LinearModel(**_matrices(), **names)


def test_a_scenario_s_model_table_names_all_five_vectors():
    """[model] output_names was refused ("Extra inputs are not permitted") though LinearModel takes it."""
    text = """
[model]
preset = "paper"
state_names = ["x", "y", "w", "h"]
input_names = ["a_lat"]
fault_names = ["aileron"]
disturbance_names = ["gust"]
output_names = ["X", "Y", "psi"]
"""
    model = parse_scenario(tomllib.loads(text)).build_model()
    assert model.state_names == ("x", "y", "w", "h")
    assert {key: list(getattr(model, key)) for key in NAMES} == NAMES
    np.testing.assert_array_equal(model.C, paper_model().C)
    given = {name: matrix.tolist() for name, matrix in _matrices().items()}
    assert parse_scenario({"model": {**given, "fault_names": ["aileron"]}}).build_model().fault_names == ("aileron",)
    with pytest.raises(ScenarioError, match=r"fault_names has 2 names for 1 fault channels"):
        parse_scenario({"model": {"preset": "paper", "fault_names": ["a", "b"]}}).build_model()


def _scenario(named: bool):
    model = {"preset": "paper", **(NAMES if named else {})}
    return load_scenario("paper_no_wind").with_overrides(model=model, simulation={"duration": 30.0},
                                                         control={"source": "zero"}, flight=None)


@pytest.fixture(scope="module")
def runs():
    """30 s of paper_no_wind (faults from 10 s, the health monitor on) with its channels named, and unnamed."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _scenario(True).build().run(), _scenario(False).build().run()


def test_the_results_coordinates_are_the_model_s_names_and_the_values_unchanged(runs):
    named, numbered = runs
    assert named["fault"].values.tolist() == ["aileron"] and numbered["fault"].values.tolist() == ["f1"]
    assert named["input"].values.tolist() == ["a_lat"] and numbered["input"].values.tolist() == ["u1"]
    assert named["disturbance"].values.tolist() == ["gust"] and numbered["disturbance"].values.tolist() == ["d1"]
    assert named["output"].values.tolist() == ["X", "Y", "psi"]
    for name in ("f", "f_hat", "u", "d", "y"):
        np.testing.assert_array_equal(named[name].values, numbered[name].values)


def test_metrics_and_isolation_events_name_the_channel(runs):
    named, numbered = runs
    metrics, reference = fault_estimation_metrics(named), fault_estimation_metrics(numbered)
    assert list(metrics["F1"]) == ["aileron"] and list(reference["F1"]) == ["f1"]
    np.testing.assert_equal(metrics["F1"]["aileron"], reference["F1"]["f1"])  # NaN where both are
    details = [str(d) for k, d in zip(named["event_kind"].values, named["event_detail"].values) if k == "isolation"]
    assert details and all(d.startswith("actuator fault on channel aileron ") for d in details)


def test_figures_label_a_named_channel_by_its_name(runs):
    named, numbered = runs
    for ds, label in ((named, r"fault $\text{aileron}$"), (numbered, "fault $f$")):
        fig = plots.plot_faults(ds)
        assert label in [line.get_label() for ax in fig.axes for line in ax.get_lines()]
        plt.close(fig)


@pytest.fixture(scope="module")
def own_names():
    """5 s of a formation whose model has the paper's matrices but a user's own state and fault names (with the
    characters TeX reads: _, $, \\, {}), and no units; a step fault on F1 from 2 s."""
    from wingwatch.estimator import IntermediateEstimator
    from wingwatch.presets import paper_gains
    from wingwatch.signals import ComponentDamage, DisturbanceModel, Step
    from wingwatch.simulate import Simulation
    from wingwatch.topology import Topology

    model = LinearModel(**_matrices(), state_names=["x_dot", "p", "a{b}^c", "omega"], fault_names=["f_$1"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return Simulation(IntermediateEstimator(model, paper_gains()), Topology.paper_both_way(),
                          FaultSchedule(4, 1, {1: [(0, Step(2.0, 2.0))]}), DisturbanceModel(1, ComponentDamage(), None),
                          duration=5.0, dt=0.01, seed=1).run()


def _drawn_as_written(label: str, written: str) -> bool:
    """Whether matplotlib's mathtext lays ``label`` out as the characters of ``written``, one size, on one
    baseline: a name read as TeX (x_dot: x, then d as a subscript, then ot) is not, and a stray '$' fails."""
    glyphs = MathTextParser("path").parse(label, 72, FontProperties(size=10.0)).glyphs
    return ("".join(chr(glyph[2]) for glyph in glyphs) == written
            and len({glyph[1] for glyph in glyphs}) == 1 and len({glyph[-1] for glyph in glyphs}) == 1)


def test_a_model_s_own_state_names_are_drawn_as_written_without_the_paper_s_meaning_or_units(own_names):
    """A state "omega" of a model of one's own was titled "Heading rate ω" in rad/s, and "p" "P p": the paper's
    meaning, symbol and unit are the paper's model's alone, and the name is drawn literally, once."""
    assert not plots.paper_states(own_names)
    for state in ("x_dot", "p", "a{b}^c", "omega"):
        fig = plots.plot_states(own_names, state)
        symbol, rest = fig.get_suptitle().split(" and its estimate")
        assert symbol.startswith("$") and _drawn_as_written(symbol, state), symbol
        assert [ax.get_ylabel() for ax in fig.axes] == [f"{symbol} (model units)"] * 4
        assert plots.PAPER_STATE_NOTE not in " ".join(fig.get_suptitle().split())
        plt.close(fig)
    assert [job.name for job in plots.run_figure_jobs(own_names, "run", ".")][:4] == [
        "fig_states_x_dot", "fig_states_p", "fig_states_a{b}^c", "fig_states_omega"]


def test_a_fault_name_with_a_dollar_sign_is_drawn_as_written(own_names):
    """A fault f_$1 broke the figure's rendering (its '$' ended the math) and showed raw TeX in the legend."""
    fig = plots.plot_faults(own_names)
    labels = {line.get_label() for ax in fig.axes for line in ax.get_lines()}
    assert {r"fault $\text{f_\$1}$", r"estimate $\widehat{\text{f_\$1}}$"} <= labels
    assert _drawn_as_written(r"$\text{f_\$1}$", "f_$1")
    assert fig.axes[1].get_title() == r"Follower 1: $\text{f_\$1}$ = 2 at onset (2 s)"
    fig.savefig(io.BytesIO(), format="png")  # renders
    plt.close(fig)
    _assert_the_hat_spans_the_name(r"\text{f_\$1}")
    _assert_the_hat_spans_the_name(r"\text{elev_fault}")


def test_a_long_fault_name_wraps_its_panel_title_inside_the_figure(own_names):
    """"Follower 1: elev_fault = 0.08 at onset (35 s)" ran out of the right-hand panel and the figure; each panel
    title now fits its panel, on more lines where it must, and the short ones keep one line."""
    from _text_fit import titles_outside

    long_name = own_names.assign_coords(fault=["elevator_actuator_fault"])
    fig = plots.plot_faults(long_name)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    assert titles_outside(fig) == []
    for ax in fig.axes[:4]:
        assert ax.title.get_window_extent(renderer).width <= ax.bbox.width
    assert "\n" in fig.axes[1].get_title() and "\n" not in fig.axes[0].get_title()  # F1's is long, L's not
    assert " ".join(fig.axes[1].get_title().split()) == (r"Follower 1: $\text{elevator_actuator_fault}$ = 2 at "
                                                          "onset (2 s)")
    plt.close(fig)


def _assert_the_hat_spans_the_name(symbol: str) -> None:
    """The estimate's accent covers the whole of a channel's name: \\hat put it on the name's last letter alone
    (a tester's 'estimate elev_fault'). Measured on the outlines mathtext draws: the accent is what lies above
    the name's top."""
    from matplotlib.textpath import TextPath

    name = TextPath((0, 0), f"${symbol}$", size=10).vertices
    top, name_width = name[:, 1].max(), np.ptp(name[:, 0])

    def accent_width(text: str) -> float:
        outline = TextPath((0, 0), f"${text}$", size=10).vertices
        return float(np.ptp(outline[outline[:, 1] > top + 0.3, 0]))

    assert accent_width(rf"\hat{{{symbol}}}") < 0.3 * name_width  # what it was: one letter's hat
    assert accent_width(plots.data.estimate_symbol(symbol)) > 0.9 * name_width


class _NanFault(FaultSignal):
    """A user's fault signal: NaN from its onset on."""

    def __init__(self, onset: float) -> None:
        self.onset = onset

    def shape(self, t):
        return np.full_like(t, np.nan)


def test_a_nan_input_is_named_by_the_model_s_channel_name():
    sim = _scenario(True).build()
    sim = dataclasses.replace(sim, faults=FaultSchedule(4, 1, {2: [(0, _NanFault(onset=0.5))]}))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SimulationError, match=r"^the fault aileron of UAV F2 in run 0 is NaN from t = 0\.5 s"):
            sim.run()


def test_the_input_of_a_model_of_one_s_own_without_units_is_in_model_units_not_the_paper_s(own_names):
    """The control-input axis fell back to the paper's m/s^2 for any model whose input gives no unit."""
    assert "units" not in own_names["u"].attrs
    fig = plots.plot_control_inputs(own_names)
    labels = [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel()]
    assert labels and all(label.endswith("(model units)") for label in labels), labels
    plt.close(fig)
