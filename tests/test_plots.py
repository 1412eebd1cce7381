"""Tests of wingwatch.plots: files, figure structure, plotted data, bad input.

The plotted data are read back from the Line2D / PolyCollection artists and
compared with the Dataset's arrays (indexed by position, not through the
plotting code's xarray selections), and the 5-95 % band with the closed form
of linear-interpolation percentiles of three samples.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import matplotlib.text
import numpy as np
import pytest
import xarray as xr
from matplotlib.figure import Figure
from PIL import Image

from wingwatch import plots
from wingwatch.errors import MissingVariableError, ScenarioError, SimulationError
from wingwatch.metrics import fault_estimation_metrics
from wingwatch.results import partial_file
from wingwatch.presets import paper_estimator, paper_model
from wingwatch.results import load_results, write_results
from wingwatch.signals import ComponentDamage, DisturbanceModel, Exponential, FaultSchedule, Sinusoid, Step, WindModel
from wingwatch.simulate import Simulation
from wingwatch.topology import Topology

AGENTS = ["L", "F1", "F2", "F3"]
ONSETS = {"L": 20.0, "F1": 10.0, "F2": math.inf, "F3": 20.0}


def _simulation(wind: bool) -> Simulation:
    faults = FaultSchedule(4, 1, {0: [(0, Sinusoid(0.5, 1.0, 0.0, 20.0))], 1: [(0, Step(2.0, 10.0))],
                                  3: [(0, Exponential(-2.0, 0.2, 20.0))]})
    disturbances = DisturbanceModel(1, ComponentDamage(), WindModel() if wind else None)
    return Simulation(paper_estimator(), Topology.paper_both_way(), faults, disturbances,
                      duration=30.0, dt=0.01, seed=1)


@pytest.fixture(scope="module")
def no_wind() -> xr.Dataset:
    return _simulation(False).run()


@pytest.fixture(scope="module")
def wind() -> xr.Dataset:
    return _simulation(True).run()


@pytest.fixture(scope="module")
def batch() -> xr.Dataset:
    return _simulation(True).run(runs=3)


def _lines(ax, label):
    found = [line for line in ax.get_lines() if line.get_label() == label]
    assert len(found) == 1, f"expected one line labelled {label!r}, got {[ln.get_label() for ln in ax.get_lines()]}"
    return found[0]


def _vertical_lines(ax):
    """x positions of the axvline artists (both x data equal)."""
    return sorted(float(ln.get_xdata()[0]) for ln in ax.get_lines()
                  if len(ln.get_xdata()) == 2 and ln.get_xdata()[0] == ln.get_xdata()[1])


def _assert_labelled(axes, n_bottom):
    for ax in axes:
        assert "(" in ax.get_ylabel() and ")" in ax.get_ylabel(), f"y label without unit: {ax.get_ylabel()!r}"
        assert ax.get_title()
    assert [ax.get_xlabel() for ax in axes[-n_bottom:]] == ["time t (s)"] * n_bottom


# ---------------------------------------------------------------------------
# structure and data of each figure
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("state, unit", [("X", "m"), ("Y", "m"), ("omega", "rad/s"), ("psi", "rad")])
def test_state_figure_plots_true_and_estimated_state(no_wind, state, unit):
    fig = plots.plot_states(no_wind, state)
    axes = fig.get_axes()
    assert len(axes) == 4
    _assert_labelled(axes, 2)
    k = list(no_wind["state"].values).index(state)
    symbol = plots.STATE_INFO[state][1]
    for a, ax in enumerate(axes):
        assert ax.get_ylabel().endswith(f"({unit})")
        true = _lines(ax, f"true ${symbol}$")
        estimate = _lines(ax, rf"estimate $\hat{{{symbol}}}$")
        np.testing.assert_array_equal(true.get_xdata(), no_wind["time"].values)
        np.testing.assert_array_equal(true.get_ydata(), no_wind["x"].values[:, a, k])
        np.testing.assert_array_equal(estimate.get_ydata(), no_wind["x_hat"].values[:, a, k])


def test_state_figures_of_the_paper_model_say_whose_states_and_units_they_are(no_wind):
    """The paper's model (eq. 29, read back from the results' A ... F): the caption says its units are the
    paper's labels for a postulated model, not the flown aircraft's; another model's figures do not. The axis
    unit is the results' state_units coordinate."""
    paper = " ".join(plots.plot_states(no_wind, "omega").get_suptitle().split())
    assert paper.endswith(f"; {plots.PAPER_STATE_NOTE})") and "not the flown aircraft's" in plots.PAPER_STATE_NOTE
    assert ".md" not in paper and "docs/" not in paper  # it ended "(docs/math.md)": no file path in a figure
    assert plots.PAPER_STATE_NOTE in " ".join(plots.plot_states(no_wind).get_suptitle().split())  # the grid too
    other = no_wind.assign(A=no_wind["A"] * 1.1)
    assert plots.PAPER_STATE_NOTE not in " ".join(plots.plot_states(other, "omega").get_suptitle().split())
    assert "not the flown" not in plots.plot_states(no_wind.drop_vars("A"), "omega").get_suptitle()  # no model
    relabelled = no_wind.assign_coords(state_units=("state", ["m", "m", "deg s^-1", ""]))
    axes = plots.plot_states(relabelled, "omega").get_axes()
    assert all(ax.get_ylabel() == r"$\omega$ (deg s$^{-1}$)" for ax in axes)
    assert plots.plot_states(relabelled, "psi").get_axes()[0].get_ylabel() == r"$\psi$ (rad)"  # none: the paper's


def test_state_grid_has_one_panel_per_state_and_agent(no_wind):
    fig = plots.plot_states(no_wind)
    axes = fig.get_axes()
    assert len(axes) == 16
    assert [ax.get_title() for ax in axes[:4]] == ["Leader", "Follower 1", "Follower 2", "Follower 3"]
    # row r, column a holds state r of agent a
    np.testing.assert_array_equal(_lines(axes[2 * 4 + 3], "true state $x$").get_ydata(), no_wind["x"].values[:, 3, 2])
    assert [ax.get_xlabel() for ax in axes[-4:]] == ["time t (s)"] * 4
    assert all(ax.get_ylabel() for ax in axes[::4])


def test_fault_figure_plots_fault_estimate_and_onsets(no_wind):
    fig = plots.plot_faults(no_wind, "Faults (without wind)")
    axes = fig.get_axes()
    assert len(axes) == 4
    _assert_labelled(axes, 2)
    assert fig.get_suptitle().startswith("Faults (without wind)")
    for a, (ax, agent) in enumerate(zip(axes, AGENTS)):
        np.testing.assert_array_equal(_lines(ax, "fault $f$").get_ydata(), no_wind["f"].values[:, a, 0])
        np.testing.assert_array_equal(_lines(ax, r"estimate $\hat{f}$").get_ydata(), no_wind["f_hat"].values[:, a, 0])
        expected = [ONSETS[agent]] if math.isfinite(ONSETS[agent]) else []
        assert _vertical_lines(ax) == expected
    assert "no fault" in axes[2].get_title()


def test_disturbance_comparison_overlays_both_cases(no_wind, wind):
    fig = plots.plot_disturbance_comparison(no_wind, wind)
    axes = fig.get_axes()
    assert len(axes) == 4
    _assert_labelled(axes, 2)
    for a, ax in enumerate(axes):
        without = no_wind["d"].values[:, a, 0]
        with_wind = wind["d"].values[:, a, 0]
        np.testing.assert_array_equal(_lines(ax, "without wind").get_ydata(), without)
        np.testing.assert_array_equal(_lines(ax, "with wind").get_ydata(), with_wind)
        ratio = np.abs(with_wind).max() / np.abs(without).max()
        assert f"peak ratio {ratio:.1f}" in ax.get_title()
    assert axes[0].get_ylabel() == "$d$ (m/s)"


def test_fault_error_comparison_plots_error_and_the_metrics_rms(no_wind, wind):
    """The legend's RMS is wingwatch.metrics' rmse (from onset + 5 s), and says over which records: to the run's
    end, metrics.json's value; over a window, the window's, which names its end (2.245 over 15-60 s read as the
    metrics' 2.1985 over 15-100 s)."""
    fig = plots.plot_fault_error_comparison(no_wind, wind, agent="F1")
    (ax,) = fig.get_axes()
    assert ax.get_xlabel() == "time t (s)" and "model units" in ax.get_ylabel()
    end = float(no_wind["time"].values[-1])
    for case, ds in (("without wind", no_wind), ("with wind", wind)):
        error = ds["f"].values[:, 1, 0] - ds["f_hat"].values[:, 1, 0]
        after = ds["time"].values >= 10.0 + 5.0  # onset + the metrics' settling time
        rms = np.sqrt(np.mean(error[after] ** 2))
        assert f"{rms:.3f}" == f"{fault_estimation_metrics(ds)['F1']['f1']['rmse']:.3f}"
        line = _lines(ax, f"{case} (RMS for 15 s ≤ t ≤ {end:g} s: {rms:.3f})")
        np.testing.assert_allclose(line.get_ydata(), error, rtol=0, atol=1e-15)
    assert _vertical_lines(ax) == [10.0]
    (ax,) = plots.plot_fault_error_comparison(no_wind, wind, agent="F1", window=(0.0, 20.0)).get_axes()
    error = wind["f"].values[:, 1, 0] - wind["f_hat"].values[:, 1, 0]
    t = wind["time"].values
    inside = (t >= 15.0) & (t <= 20.0)
    last = float(t[t <= 20.0][-1])
    rms = np.sqrt(np.mean(error[inside] ** 2))
    assert abs(rms - fault_estimation_metrics(wind)["F1"]["f1"]["rmse"]) > 1e-3  # another number: said so
    _lines(ax, f"with wind (RMS for 15 s ≤ t ≤ {last:g} s: {rms:.3f})")


def test_fault_error_comparison_labels_its_cases_as_told_or_by_their_wind(no_wind, wind):
    """Two gain sets were labelled "without wind" / "with wind": labels= names them; without labels, the cases
    are named by wind only when exactly one has it (in the order given), and two runs alike are refused."""
    fig = plots.plot_fault_error_comparison(no_wind, no_wind, labels=("gains A", "gains B"))
    (ax,) = fig.get_axes()
    assert [label.split(" (")[0] for label in ax.get_legend_handles_labels()[1][:2]] == ["gains A", "gains B"]
    assert fig.get_suptitle().startswith("Fault estimation error: gains A and gains B")
    assert "wind" not in fig.get_suptitle()
    assert [line.get_color() for line in ax.get_lines()[:2]] == list(plots.CASE_COLOURS)
    swapped = plots.plot_fault_error_comparison(wind, no_wind).get_axes()[0]
    assert [label.split(" (")[0] for label in swapped.get_legend_handles_labels()[1][:2]] == [
        "with wind", "without wind"]
    _refuses_unnamed_cases(plots.plot_fault_error_comparison, no_wind, wind,
                           r"cannot be named .without wind. and .with wind.; pass labels=")


def _refuses_unnamed_cases(plot, no_wind, wind, alike: str) -> None:
    """``plot`` of two cases refuses two runs alike in wind without labels (``alike``, the message) and bad labels."""
    for a, b in ((no_wind, no_wind), (wind, wind)):
        with pytest.raises(ScenarioError, match=alike):
            plot(a, b)
    for labels in (("same", "same"), ("only one",), "ab", ("", "b")):
        with pytest.raises(ScenarioError, match="labels must be two different non-empty texts"):
            plot(no_wind, wind, labels=labels)


def test_disturbance_comparison_labels_its_cases_by_the_fault_error_comparison_s_rule(no_wind, wind):
    """Fig. 13 named its cases "without wind" / "with wind" whatever they were: it takes labels= and derives or
    refuses them as plot_fault_error_comparison does (case_labels), in the legend, title and ratio definition."""
    fig = plots.plot_disturbance_comparison(no_wind, no_wind, labels=("gains A", "gains B"))
    ax = fig.get_axes()[0]
    assert ax.get_legend_handles_labels()[1][:2] == ["gains A", "gains B"]
    assert fig.get_suptitle().startswith(r"Disturbance $d = d_D + d_w$: gains A and gains B")
    assert "peak ratio = max|d| gains B / max|d| gains A, per UAV" in _legend_labels(fig)
    assert "wind" not in fig.get_suptitle() and plots.PEAK_RATIO_DEFINITION not in _legend_labels(fig)
    swapped = plots.plot_disturbance_comparison(wind, no_wind).get_axes()[0]
    assert swapped.get_legend_handles_labels()[1][:2] == ["with wind", "without wind"]
    _refuses_unnamed_cases(plots.plot_disturbance_comparison, no_wind, wind,
                           r"plot_disturbance_comparison: both datasets .* pass labels=")


def test_control_input_figure_plots_applied_input_on_a_shared_y_axis(wind):
    fig = plots.plot_control_inputs(wind)
    axes = fig.get_axes()
    assert len(axes) == 4
    assert [ax.get_ylabel() for ax in axes] == ["$u$ (m/s$^2$)", "", "$u$ (m/s$^2$)", ""]  # left column only
    assert all(ax.get_title() for ax in axes)
    assert [ax.get_xlabel() for ax in axes[-2:]] == ["time t (s)"] * 2
    low, high = np.min(wind["u"].values), np.max(wind["u"].values)
    for a, ax in enumerate(axes):
        np.testing.assert_array_equal(_lines(ax, "applied $u$").get_ydata(), wind["u"].values[:, a, 0])
        assert ax.get_ylim() == axes[0].get_ylim()
        assert ax.get_ylim()[0] <= low and ax.get_ylim()[1] >= high


def test_control_input_figure_shows_command_where_it_differs(wind):
    modified = wind.copy(deep=True)
    modified["u_cmd"][:, 1, 0] = 1.5
    axes = plots.plot_control_inputs(modified).get_axes()
    np.testing.assert_array_equal(_lines(axes[1], r"commanded $u_\mathrm{cmd}$").get_ydata(),
                                  np.full(wind.sizes["time"], 1.5))
    assert all(line.get_label() != r"commanded $u_\mathrm{cmd}$" for line in axes[0].get_lines())


# ---------------------------------------------------------------------------
# batches, windows, events, channels
# ---------------------------------------------------------------------------
def test_batch_run_selects_one_run_by_position(batch):
    ax = plots.plot_faults(batch, "f", run=2).get_axes()[1]
    np.testing.assert_array_equal(_lines(ax, r"estimate $\hat{f}$").get_ydata(), batch["f_hat"].values[2, :, 1, 0])
    assert "run 2 of 3" in plots.plot_faults(batch, "f", run=2).get_suptitle()


def test_batch_band_is_mean_and_5_95_percentiles(batch):
    ax = plots.plot_states(batch, "X", run="band").get_axes()[1]
    samples = np.sort(batch["x_hat"].values[:, :, 1, 0], axis=0)  # (run, time) of F1, X
    np.testing.assert_allclose(_lines(ax, r"estimate $\hat{X}$").get_ydata(), samples.mean(axis=0), rtol=1e-13)
    # linear-interpolation percentiles of 3 sorted samples a <= b <= c:
    # 5 % at a + 0.1 (b - a), 95 % at b + 0.9 (c - b)
    low = samples[0] + 0.1 * (samples[1] - samples[0])
    high = samples[1] + 0.9 * (samples[2] - samples[1])
    bands = [c for c in ax.collections if c.get_label() == r"estimate $\hat{X}$, 5-95 %"]
    assert len(bands) == 1
    vertices = bands[0].get_paths()[0].vertices
    n = batch.sizes["time"]
    np.testing.assert_allclose(vertices[1:n + 1, 1], low, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(vertices[n + 2:2 * n + 2, 1], high[::-1], rtol=1e-12, atol=1e-14)


def test_batch_band_is_omitted_for_a_signal_equal_in_every_run(batch):
    ax = plots.plot_faults(batch, "f", run="band").get_axes()[1]
    assert [c.get_label() for c in ax.collections] == [r"estimate $\hat{f}$, 5-95 %"]
    np.testing.assert_array_equal(_lines(ax, "fault $f$").get_ydata(), batch["f"].values[0, :, 1, 0])


def test_window_restricts_the_drawn_records(no_wind):
    ax = plots.plot_faults(no_wind, "f", window=(5.0, 15.0)).get_axes()[1]
    keep = (no_wind["time"].values >= 5.0) & (no_wind["time"].values <= 15.0)
    line = _lines(ax, "fault $f$")
    np.testing.assert_array_equal(line.get_xdata(), no_wind["time"].values[keep])
    np.testing.assert_array_equal(line.get_ydata(), no_wind["f"].values[keep, 1, 0])


def test_events_from_attrs_and_variable_are_marked_on_every_panel(no_wind):
    ds = no_wind.copy()
    ds.attrs["events"] = [5.0, (12.5, "link F1-F2 lost")]
    ds = ds.drop_dims("event").assign(
        event_time=("event", [3.0, 25.0, 25.0]), event_run=("event", [0, 0, 0]),
        event_agent=("event", ["F1", "F3", "F3"]),
        event_kind=("event", ["fault_onset", "departure", "gains_reverified"]),
        event_detail=("event", ["", "", ""]))
    assert plots.event_times(ds) == [(5.0, ""), (12.5, "link F1-F2 lost"), (25.0, "F3 departure")]
    for ax, agent in zip(plots.plot_states(ds, "psi").get_axes(), AGENTS):
        onset = [ONSETS[agent]] if math.isfinite(ONSETS[agent]) else []
        assert _vertical_lines(ax) == sorted([5.0, 12.5, 25.0] + onset)


def test_events_survive_a_results_file_round_trip(no_wind, tmp_path):
    ds = no_wind.copy()
    ds.attrs["events"] = [5.0, (12.5, "link F1-F2 lost")]
    loaded = load_results(write_results(ds, tmp_path / "r.nc"))
    assert isinstance(loaded.attrs["events"], str)  # write_results stores lists as text
    assert plots.event_times(loaded) == [(5.0, ""), (12.5, "link F1-F2 lost")]
    assert _vertical_lines(plots.plot_faults(loaded, "f").get_axes()[2]) == [5.0, 12.5]


def test_missing_optional_variables_are_tolerated(no_wind):
    bare = no_wind.drop_vars(["fault_onset", "u_cmd"])
    axes = plots.plot_faults(bare, "f").get_axes()
    assert all(_vertical_lines(ax) == [] for ax in axes)
    assert len(plots.plot_control_inputs(bare).get_axes()) == 4


def test_several_fault_channels_need_a_choice(no_wind):
    second = (3.0 * no_wind[["f", "f_hat"]]).assign_coords(fault=["f2"])
    doubled = xr.merge([no_wind.drop_vars(["f", "f_hat"]), xr.concat([no_wind[["f", "f_hat"]], second], dim="fault")],
                       join="outer", compat="no_conflicts")
    with pytest.raises(ScenarioError, match="2 fault channels"):
        plots.plot_faults(doubled, "f")
    ax = plots.plot_faults(doubled, "f", channel="f2").get_axes()[1]
    np.testing.assert_array_equal(_lines(ax, "fault $f_{2}$").get_ydata(), 3.0 * no_wind["f"].values[:, 1, 0])
    # the estimate of f_2 is written as the paper writes it, the hat on the f: \hat{f}_{2}, not \hat{f_{2}}
    np.testing.assert_array_equal(_lines(ax, r"estimate $\hat{f}_{2}$").get_ydata(),
                                  3.0 * no_wind["f_hat"].values[:, 1, 0])


# ---------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------
def _assert_figure_files(paths):
    for path in paths:
        assert path.stat().st_size > 2000, path
        head = path.read_bytes()[:8]
        if path.suffix == ".png":
            assert head == b"\x89PNG\r\n\x1a\n"
            with Image.open(path) as image:
                assert min(image.info["dpi"]) >= 150
        else:
            assert path.suffix == ".pdf" and head.startswith(b"%PDF-")


def test_saved_pdf_embeds_truetype_fonts_not_type3(no_wind, tmp_path):
    """Journals (IEEE PDF eXpress, Elsevier) reject Type 3 fonts; the figure is saved outside its plot's style."""
    figure = plots.plot_faults(no_wind, "Faults $f$ and $\\hat f$")
    pdf = plots.save_and_clear(figure, tmp_path, "faults")[1].read_bytes()
    assert b"/Type3" not in pdf
    assert b"/FontFile2" in pdf  # a TrueType font program (matplotlib embeds Type 42 as a CIDFontType2)


@pytest.fixture(scope="module")
def without_input() -> xr.Dataset:
    """A run without input (u = 0 exactly) or fault, its estimates scaled to round-off (1e-12 of the estimates
    the component damage drives), as the ``collision`` scenario's are."""
    ds = Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1),
                    DisturbanceModel(1, ComponentDamage()), duration=5.0, dt=0.01, seed=1).run()
    return ds.assign(f_hat=ds["f_hat"] * 1e-12)


def test_a_figure_that_draws_no_data_is_not_written_but_the_inputs_of_a_run_without_input_are(without_input,
                                                                                               tmp_path):
    """The collision scenario wrote a fault figure of four empty panels (no fault, estimates of 1e-13). A run
    without input is u = 0 exactly, which its inputs figure shows: written, although each of its panels says
    "zero to round-off" (the rule of an earlier attempt, every panel saying so, left it out too)."""
    assert not without_input["f"].values.any() and not without_input["u"].values.any()
    assert 0 < np.abs(without_input["f_hat"].values).max() < plots.NUMERICAL_ZERO
    written = plots.write_run_figures(without_input, tmp_path)
    on_disk = sorted(path.name for path in tmp_path.iterdir())
    assert written.skipped == ["fig14_faults"]
    assert on_disk == sorted(path.name for path in written) == sorted(
        f"{name}.{ext}" for name in [*PER_CASE, "fig17_control_inputs"] for ext in ("png", "pdf"))
    inputs = plots.plot_control_inputs(without_input)
    assert plots.draws_data(inputs) and not plots.draws_data(plots.plot_faults(without_input))
    assert all(any("zero to round-off" in text.get_text() for text in ax.texts) for ax in inputs.axes if ax.has_data())


def test_one_panel_with_an_estimate_above_round_off_makes_the_fault_figure_drawn(without_input, no_wind):
    """And the injected fault counts where there is one: F1's step, its estimate round-off."""
    one_left = without_input.copy(deep=True)
    one_left["f_hat"][:, 1, 0] = no_wind["f_hat"].values[:one_left.sizes["time"], 1, 0]
    assert plots.draws_data(plots.plot_faults(one_left))
    stepped = without_input.copy(deep=True)
    stepped["f"][:, 1, 0] = np.where(stepped["time"].values >= 2.0, 2.0, 0.0)
    assert plots.draws_data(plots.plot_faults(stepped))


PER_CASE = ["fig09_states_X", "fig10_states_Y", "fig11_states_omega", "fig12_states_psi"]
NO_WIND_FIGURES = ["fig14_faults", "fig14_faults_zoom", "fig17_control_inputs"]
WIND_FIGURES = ["fig15_faults", "fig15_faults_zoom", "fig18_control_inputs"]
PAPER_FIGURES = {"fig13_disturbance_comparison", "fig16_fault_error_comparison",
                 *(f"{name}_no_wind" for name in PER_CASE + NO_WIND_FIGURES),
                 *(f"{name}_wind" for name in PER_CASE + WIND_FIGURES)}


@pytest.fixture
def saved_names(monkeypatch):
    """Replace the (slow) file writer by a recorder of figure names and axes counts."""
    names = {}

    def record(fig, out_dir, name):
        names[name] = len(fig.get_axes())
        return [out_dir / f"{name}.png", out_dir / f"{name}.pdf"]

    monkeypatch.setattr(plots.files, "save_and_clear", record)
    return names


def test_write_paper_figures_names_every_paper_figure(no_wind, wind, tmp_path, saved_names):
    paths = plots.write_paper_figures(no_wind, wind, tmp_path)
    assert set(saved_names) == PAPER_FIGURES
    assert saved_names["fig16_fault_error_comparison"] == 1
    assert all(count == 4 for name, count in saved_names.items() if not name.startswith("fig16"))
    assert len(paths) == 2 * len(PAPER_FIGURES)


def test_write_run_figures_numbers_by_wind_and_appends_stem(no_wind, wind, tmp_path, saved_names):
    plots.write_run_figures(wind, tmp_path, stem="_a")
    assert {"fig09_states_X_a", "fig15_faults_a", "fig18_control_inputs_a"} <= set(saved_names)
    saved_names.clear()
    plots.write_run_figures(no_wind, tmp_path)
    assert set(saved_names) == {*PER_CASE, "fig14_faults", "fig17_control_inputs"}


def test_write_run_figures_writes_png_and_pdf_files(no_wind, tmp_path):
    one_agent = no_wind.isel(agent=[1])
    paths = plots.write_run_figures(one_agent, tmp_path / "new" / "dir", stem="_f1")
    assert len(paths) == 12
    assert sorted(p.name for p in (tmp_path / "new" / "dir").iterdir()) == sorted(p.name for p in paths)
    _assert_figure_files(paths)
    assert plt.get_fignums() == []  # nothing left registered with pyplot


def test_figures_drawn_in_two_processes_equal_those_drawn_in_one(no_wind, tmp_path, monkeypatch):
    """write_figures with a pool of two spawned processes: the same files, in the jobs' order, and the same
    PNG bytes as drawn in this process (each figure is drawn from the datasets the pool received once)."""
    pools = []

    class Recorded(plots.jobs.ProcessPoolExecutor):
        def __init__(self, max_workers, **kwargs):
            pools.append(max_workers)
            super().__init__(max_workers, **kwargs)

    monkeypatch.setattr(plots.jobs, "ProcessPoolExecutor", Recorded)
    one_agent = no_wind.isel(agent=[1])
    jobs = plots.run_figure_jobs(one_agent, "case", tmp_path / "here")
    here = plots.write_figures(jobs, {"case": one_agent}, workers=1)
    assert pools == []
    jobs = plots.run_figure_jobs(one_agent, "case", tmp_path / "pool")
    pooled = plots.write_figures(jobs, {"case": one_agent}, workers=4)
    assert pools == [len(jobs) // plots.FIGURES_PER_PROCESS] == [2]  # six figures: two processes, not four
    assert [p.name for p in pooled] == [p.name for p in here] and len(here) == 12
    for a, b in zip(here, pooled):
        assert b.parent == tmp_path / "pool"
        if a.suffix == ".png":
            assert a.read_bytes() == b.read_bytes()
    _assert_figure_files(pooled)


def test_figure_processes_read_a_results_file_for_what_they_draw_and_draw_the_same(wind, tmp_path):
    """Results opened lazily from their file are sent to the figure processes as what to read, far smaller than
    the values (each process was sent the whole dataset, a copy per process); the PNGs are those drawn from
    the results in memory."""
    import pickle

    from wingwatch.results import open_results

    batch_like = wind.isel(agent=[0, 1, 3])
    in_memory = plots.write_figures(plots.run_figure_jobs(batch_like, "case", tmp_path / "memory"),
                                    {"case": batch_like}, workers=1)
    write_results(batch_like, tmp_path / "results.nc")
    with open_results(tmp_path / "results.nc") as stored:
        # a fixed cost per variable (what to read, how to decode: about 0.2 of this short run's values since the
        # text became char arrays, whose decoding takes more to describe), not the values (1)
        assert len(pickle.dumps(stored)) < 0.25 * len(pickle.dumps(stored.load().copy()))
    with open_results(tmp_path / "results.nc") as stored:
        jobs = plots.run_figure_jobs(stored, "case", tmp_path / "file")
        from_file = plots.write_figures(jobs, {"case": stored}, workers=2)
    assert [p.name for p in from_file] == [p.name for p in in_memory]
    for a, b in zip(in_memory, from_file):
        if a.suffix == ".png":
            assert np.array_equal(np.asarray(Image.open(a)), np.asarray(Image.open(b))), a.name


def test_figures_that_draw_an_unrecorded_variable_are_set_apart(no_wind, tmp_path):
    slim = no_wind.drop_vars(["x", "x_hat"])
    jobs = plots.run_figure_jobs(slim, "case", tmp_path)
    drawable, left_out = plots.drawable_jobs(jobs, {"case": slim})
    assert [job.name for job, _ in left_out] == [f"fig{n:02d}_states_{s}" for n, s in
                                                 ((9, "X"), (10, "Y"), (11, "omega"), (12, "psi"))]
    assert all(lacking == ["x", "x_hat"] for _, lacking in left_out)
    assert [job.name for job in drawable] == ["fig14_faults", "fig17_control_inputs"]
    assert plots.left_out_notes(left_out[:1]) == ["figure fig09_states_X: it draws x, x_hat"]


def test_write_run_figures_of_fewer_variables_draws_what_it_can_and_names_the_others(tmp_path):
    """Results recorded with only f and f_hat (Simulation.run(variables=...)): the fault figure is written, the
    state and input figures are not, each named with the variables it draws that were not recorded, in the
    files returned (FigureFiles.left_out) and in a FiguresLeftOutWarning attributed to this file."""
    slim = _simulation(False).run(variables=["f", "f_hat"])
    assert not {"x", "x_hat", "u"} & set(slim.data_vars)  # what the figures below lack, as recorded
    with pytest.warns(plots.FiguresLeftOutWarning) as caught:
        written = plots.write_run_figures(slim, tmp_path)
    states = [f"fig{n:02d}_states_{s}" for n, s in ((9, "X"), (10, "Y"), (11, "omega"), (12, "psi"))]
    assert written.left_out == {**{name: ["x", "x_hat"] for name in states}, "fig17_control_inputs": ["u"]}
    assert sorted(p.name for p in written) == ["fig14_faults.pdf", "fig14_faults.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig14_faults.pdf", "fig14_faults.png"]
    message = str(caught[0].message)
    assert message.startswith("5 figures not drawn") and "figure fig17_control_inputs: it draws u" in message
    assert all(f"figure {name}: it draws x, x_hat" in message for name in states)
    assert caught[0].filename == __file__


@pytest.mark.slow
def test_write_paper_figures_writes_every_file(no_wind, wind, tmp_path):
    paths = plots.write_paper_figures(no_wind, wind, tmp_path)
    assert sorted(p.name for p in paths) == sorted(f"{n}.{ext}" for n in PAPER_FIGURES for ext in ("png", "pdf"))
    _assert_figure_files(paths)


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("call, missing", [
    (lambda ds, other: plots.plot_states(ds.drop_vars("x_hat"), "X"), "x_hat"),
    (lambda ds, other: plots.plot_faults(ds.drop_vars("f_hat"), "f"), "f_hat"),
    (lambda ds, other: plots.plot_control_inputs(ds.drop_vars("u")), "u"),
    (lambda ds, other: plots.plot_disturbance_comparison(ds, other.drop_vars("d")), "d"),
    (lambda ds, other: plots.plot_fault_error_comparison(ds.drop_vars("f"), other), "f"),
])
def test_missing_required_variable_is_named(no_wind, wind, call, missing):
    """A MissingVariableError, which is a ScenarioError as the figures raised before (and a SimulationError, as
    the metrics raise for results without a variable they need)."""
    with pytest.raises(MissingVariableError, match=rf"variable\(s\) {missing}, which the results lack") as caught:
        call(no_wind, wind)
    assert caught.value.variables == (missing,)
    assert isinstance(caught.value, ScenarioError) and isinstance(caught.value, SimulationError)


def test_bad_arguments_raise_scenario_errors(no_wind, batch):
    with pytest.raises(ScenarioError, match="state 'theta'"):
        plots.plot_states(no_wind, "theta")
    with pytest.raises(ScenarioError, match="agent 'F9'"):
        plots.plot_fault_error_comparison(no_wind, no_wind, agent="F9", labels=("a", "b"))
    with pytest.raises(ScenarioError, match="run must be a position 0..2"):
        plots.plot_faults(batch, "f", run=3)
    with pytest.raises(ScenarioError, match="window"):
        plots.plot_faults(no_wind, "f", window=(50.0, 60.0))
    with pytest.raises(ScenarioError, match="xarray Dataset"):
        plots.plot_faults(no_wind["f"], "f")
    bad = no_wind.copy()
    bad.attrs["events"] = ["soon"]
    with pytest.raises(ScenarioError, match="events entry 'soon'"):
        plots.plot_faults(bad, "f")


def test_figures_are_drawn_here_when_no_process_can_start(no_wind, tmp_path, monkeypatch):
    """A pool that cannot start (here: spawning refused) falls back to drawing in this process."""
    def refuse(*args, **kwargs):
        raise OSError("process creation refused")

    monkeypatch.setattr(plots.jobs, "ProcessPoolExecutor", refuse)
    one_agent = no_wind.isel(agent=[1])
    paths = plots.write_figures(plots.run_figure_jobs(one_agent, "case", tmp_path), {"case": one_agent}, workers=2)
    assert len(paths) == 12
    _assert_figure_files(paths)


KILLED_WHILE_SAVING = """
import os, sys
from matplotlib.figure import Figure
from wingwatch import plots

original = Figure.savefig


def savefig(self, target, **kwargs):  # a figure process ended (SIGTERM, stop_pool) half-way through its PDF
    if kwargs.get("format", str(target).rpartition(".")[2]) == "pdf":
        with open(target, "wb") as file:
            file.write(b"%PDF-1.4 truncated")
        os._exit(3)
    return original(self, target, **kwargs)


Figure.savefig = savefig
fig = Figure()
fig.add_subplot().plot([0.0, 1.0])
plots.save_figure(fig, sys.argv[1], "stopped")
"""


def test_a_figure_file_stopped_while_written_is_not_left_under_its_name(tmp_path):
    """A figure process killed while saving leaves no truncated file under the figure's name (which wingwatch run
    would count as drawn and record): only the temporary one beside it, and the complete PNG before it."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", KILLED_WHILE_SAVING, str(tmp_path)], capture_output=True, text=True)
    assert done.returncode == 3, done.stderr
    assert sorted(path.name for path in tmp_path.iterdir()) == [".stopped.pdf.partial", "stopped.png"]
    assert Image.open(tmp_path / "stopped.png").size[0] > 0  # complete: PIL reads it whole
    assert partial_file(tmp_path / "stopped.pdf") == tmp_path / ".stopped.pdf.partial"


def test_a_figure_interrupted_while_saved_leaves_no_file_of_its_own(tmp_path, monkeypatch):
    """A Ctrl-C (an exception) while a file is saved removes its temporary file: nothing of it is left."""
    fig = plt.figure()
    fig.add_subplot().plot([0.0, 1.0])

    def pressed(target, **kwargs):
        Path(target).write_bytes(b"%PDF")
        raise KeyboardInterrupt

    monkeypatch.setattr(fig, "savefig", pressed)
    with pytest.raises(KeyboardInterrupt):
        plots.save_figure(fig, tmp_path, "pressed")
    plt.close(fig)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("held", [{}, {"_processes": None}, {"_executor_manager_thread": None}])
def test_stopping_a_pool_needs_none_of_the_executor_s_private_attributes(held):
    """stop_pool reads ProcessPoolExecutor's private _processes and _executor_manager_thread, which another
    Python may lack (or have deleted once shut down): a missing one is no process, no thread, not an
    AttributeError in the middle of a Ctrl-C."""
    class Pool:
        def shutdown(self, wait, cancel_futures):
            self.shut = (wait, cancel_futures)

    pool = Pool()
    pool.__dict__.update(held)
    plots.jobs.stop_pool(pool)
    assert pool.shut == (False, True)


def test_a_plotting_error_in_a_figure_process_reaches_the_caller(no_wind, tmp_path):
    job = plots.FigureJob(plots.plot_states, ("case",), tmp_path, "bad", {"state": "theta"})
    with pytest.raises(ScenarioError, match="state 'theta'"):
        plots.write_figures([job] * (2 * plots.FIGURES_PER_PROCESS), {"case": no_wind}, workers=2)


def test_plotting_modules_import_without_the_simulation_stack():
    """A figure process (write_figures' pool) imports only the plotting modules: numba, scipy and the
    estimator stay out (the packages import their simulation classes lazily), and the lazy names still work."""
    import subprocess
    import sys

    code = ("import sys, wingwatch.plots, wingwatch.flight.plots\n"
            "heavy = [m for m in ('numba', 'scipy', 'wingwatch.estimator', 'wingwatch.flight.kernel') "
            "if m in sys.modules]\n"
            "assert not heavy, heavy\n"
            "from wingwatch import Topology\n"
            "from wingwatch.flight import FormationFlight\n"
            "assert Topology.__module__ == 'wingwatch.topology' and 'numba' in sys.modules\n"
            "import wingwatch.flight\n"
            "try:\n    wingwatch.flight.Nothing\nexcept AttributeError as error:\n"
            "    assert 'wingwatch.flight' in str(error) and 'Nothing' in str(error)\n"
            "else:\n    raise AssertionError('no AttributeError')\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


# ---------------------------------------------------------------------------
# a monitored scenario: titles, event labels, departures, equivalent fault, J
# ---------------------------------------------------------------------------
#: Paper model (eq. 29), Fig. 4 graph; F1's step fault at 10 s (detected at 10.3 s), F3's actuator at 30 %
#: effectiveness from 5 s, F2 leaving at 20 s (eq. 20 -> 21), the health monitor with its default 2 s window.
MONITORED = """
name = "plots_test"
seed = 3
[simulation]
duration = 30.0
[model]
preset = "paper"
[topology]
preset = "paper_fig4"
[estimator]
gains = "paper"
[[faults]]
agent = "F1"
kind = "step"
amplitude = 2.0
onset = 10.0
[[actuator_failures]]
agent = "F3"
kind = "loss_of_effectiveness"
onset = 5.0
effectiveness = 0.3
[disturbances.damage]
enabled = true
[[communication_failures]]
agent = "F2"
kind = "transceiver"
start = 20.0
[reconfiguration]
rewire = "lowest_follower"
on_uncertified = "continue"
[health]
enabled = true
[control]
source = "flight"
[flight]
initial_offset = [-20.0, 10.0]
"""

#: The paper's B and F (eq. 29), typed in here independently of wingwatch.presets.
PAPER_B = np.array([[0.0], [3.5], [3.5], [3.5]])
PAPER_F = np.array([[3.5], [-7.0], [3.5], [0.0]])


@pytest.fixture(scope="module")
def monitored() -> xr.Dataset:
    import tomllib

    from wingwatch.scenario import parse_scenario

    return parse_scenario(tomllib.loads(MONITORED), source_text=MONITORED).build().run()


def _labels(ax):
    """The event-label texts written on ``ax`` (its annotations)."""
    return [child.get_text() for child in ax.texts]


def _legend_labels(fig):
    (legend,) = fig.legends
    return [text.get_text() for text in legend.get_texts()]


def _marks_at(ax, time):
    """The vertical lines of ``ax`` at ``time``."""
    return [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 2 and ln.get_xdata()[0] == ln.get_xdata()[1] == time]


def test_monitored_scenario_has_the_events_the_tests_rely_on(monitored):
    kinds = dict(zip(zip(monitored["event_agent"].values, monitored["event_kind"].values),
                     monitored["event_time"].values))
    assert kinds[("F1", "detection")] == pytest.approx(10.3) and kinds[("F2", "departure")] == 20.0
    assert float(monitored["departure_time"].sel(agent="F2")) == 20.0
    assert not np.array_equal(monitored["u"].values[:, 3], monitored["u_cmd"].values[:, 3])  # F3's actuator


def test_run_figure_titles_name_the_case(monitored, wind, saved_names, monkeypatch, tmp_path):
    titles = {}

    def record(fig, out_dir, name):
        titles[name] = fig.get_suptitle()
        return []

    monkeypatch.setattr(plots.files, "save_and_clear", record)
    plots.write_run_figures(monitored, tmp_path)
    assert {"health_timeline", "detection_statistic"} <= set(titles)
    assert all("without wind" in title for title in titles.values()), titles
    assert len(set(titles.values())) == len(titles)  # states figures differ by their state too
    titles.clear()
    plots.write_run_figures(wind, tmp_path, stem="_wind")
    assert all("with wind" in title and "without" not in title for title in titles.values()), titles
    assert titles["fig18_control_inputs_wind"].startswith("Control inputs with wind")


def test_each_event_is_labelled_once_on_its_own_panel(monitored):
    axes = plots.plot_states(monitored, "X").get_axes()
    labels = [(k, text) for k, ax in enumerate(axes) for text in _labels(ax)]
    assert sorted(text for _, text in labels) == ["F1 detection", "F2 left", "F2 link loss, departure"]
    assert (1, "F1 detection") in labels and (2, "F2 link loss, departure") in labels and (2, "F2 left") in labels
    # the graph change is drawn on every panel, the detection only on F1's
    assert all(len(_marks_at(ax, 20.0)) == 1 for ax in axes)
    detection_time = float(monitored["event_time"].values[list(monitored["event_kind"].values).index("detection")])
    assert [len(_marks_at(ax, detection_time)) for ax in axes] == [0, 1, 0, 0]


def test_detection_and_fault_onset_look_different(monitored):
    ax = plots.plot_faults(monitored).get_axes()[1]
    (onset,) = _marks_at(ax, 10.0)
    (detection,) = [ln for ln in ax.get_lines() if ln.get_label() == "detection"]
    assert onset.get_label() == "fault onset" and onset.get_color() != detection.get_color()
    assert detection.get_marker() == "v" and onset.get_marker() in ("None", None, "")
    assert detection.get_linestyle() != onset.get_linestyle()


def test_event_labels_close_in_time_are_staggered(no_wind):
    """Two labels between their lines, the first after its line at 2 s, the second before its line at 19 s (the
    leader's onset at 20 s leaves no room after it), overlap: the second goes down a row. (Lines 0.05 s apart
    used to be labelled side by side, each label after its own line, the first across the second's line; now one
    label could not lie on either side of its line without the other line between them, see
    test_an_event_label_sits_after_its_line_else_before_it_else_is_numbered_with_a_key.)"""
    from _mark_labels import assert_labels_beside_their_lines

    ds = no_wind.copy()
    ds.attrs["events"] = [(2.0, "link F1-F2 lost"), (19.0, "link F1-F2 restored"), (25.0, "gust")]
    fig = plots.plot_faults(ds, "f")
    labels = fig.get_axes()[0].texts
    assert [t.get_text() for t in labels] == ["link F1-F2 lost", "link F1-F2 restored", "gust"]
    assert [t.get_ha() for t in labels] == ["left", "right", "left"]
    assert assert_labels_beside_their_lines(fig.get_axes()[0]) == 3
    assert all(not _labels(ax) for ax in fig.get_axes()[1:])  # formation events: the first panel only
    fig.canvas.draw()
    boxes = [t.get_window_extent() for t in labels]
    assert not boxes[0].overlaps(boxes[1])
    assert labels[0].xyann[1] != labels[1].xyann[1]  # the second is moved down a row
    assert labels[2].xyann[1] == labels[0].xyann[1]  # far enough apart: the first row again


def _mark_line_pixels(ax) -> list[float]:
    """Display x of every vertical mark line of ``ax`` (after a draw)."""
    return [ax.transData.transform((ln.get_xdata()[0], 0.0))[0] for ln in ax.get_lines()
            if len(ln.get_xdata()) == 2 and ln.get_xdata()[0] == ln.get_xdata()[1]]


def test_an_event_label_sits_after_its_line_else_before_it_else_is_numbered_with_a_key(no_wind):
    """multi_fault's "F3 link restored" (140 s) had no room after its line and was written before it, across the
    100 s line of "F3 link loss", as if it belonged to the gap between the two. One rule now places every event
    label: after its line; before it where it would run past the axes or across another mark line; else
    numbered at its line, the number's key in the legend."""
    from _mark_labels import assert_labels_beside_their_lines

    ds = no_wind.copy()
    ds.attrs["events"] = [(5.0, "gust"), (20.0, "link F3 lost"), (25.0, "link F3 restored")]
    fig = plots.plot_faults(ds, "f")
    ax = fig.get_axes()[0]  # the leader's: its fault onset is at 20 s too
    assert assert_labels_beside_their_lines(ax) == 2
    texts = {text.get_text(): text for text in ax.texts}
    assert set(texts) == {"gust", "link F3 lost", "①"}
    assert texts["gust"].xy[0] == 5.0 and texts["gust"].get_ha() == "left"  # room after its line
    assert texts["link F3 lost"].xy[0] == 20.0 and texts["link F3 lost"].get_ha() == "right"  # 25 s is in the way
    assert texts["①"].xy[0] == 25.0 and texts["①"].get_ha() == "center"
    assert "① link F3 restored (25 s)" in _legend_labels(fig)
    assert _legend_labels(fig)[-1] == "① link F3 restored (25 s)"  # after the marks
    renderer = fig.canvas.get_renderer()
    lines = _mark_line_pixels(ax)
    for text in texts.values():
        box = text.get_window_extent(renderer)
        line = ax.transData.transform((text.xy[0], 0.0))[0]
        assert not [x for x in lines if box.x0 < x < box.x1 and abs(x - line) > 1.0], text.get_text()
        gap = box.x0 - line if text.get_ha() == "left" else line - box.x1
        if text.get_ha() != "center":  # beside its line: within 4 points (the line's half width, a gap, the box)
            assert 0.0 < gap <= 4.0 * renderer.points_to_pixels(1.0), (text.get_text(), gap)
    assert box.x0 < line < box.x1  # the number is centred on its line


def test_the_legend_stays_within_the_panels_extent(no_wind):
    """multi_fault's fault figure: the legend, centred on the figure, was as wide as the figure; its second row
    (the long equivalent-fault entry) began left of the panels, under the y labels. It now takes the columns
    that fit under the panels."""
    shift = xr.where(no_wind["agent"] == "F1", 0.5, 0.0)
    fig = plots.plot_faults(no_wind.assign(f_equivalent=no_wind["f"] + shift))
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    (legend,) = fig.legends
    box = legend.get_window_extent(renderer)
    assert plots.equivalent_label() in _legend_labels(fig)
    assert min(ax.bbox.x0 for ax in fig.axes) <= box.x0 and box.x1 <= max(ax.bbox.x1 for ax in fig.axes)
    assert 0.0 <= box.y0 and box.y1 <= min(ax.bbox.y0 for ax in fig.axes)  # under the panels, inside the figure


def test_health_timeline_marks_lie_over_the_bars_and_labels_sit_at_their_marks(monitored):
    """The timeline's onset and detection lines ran along the border of two bars (the state changes there) in
    colours close to theirs, and seemed hidden behind them; the detection's label sat at the top of the axes,
    away from its row's triangle, a few seconds to its right. The lines are now drawn over the bars with a white
    edge, and the label beside the triangle, in the gap above the UAV's row."""
    fig = plots.plot_health_timeline(monitored)
    (ax,) = fig.get_axes()
    marks = [ln for ln in ax.get_lines() if ln.get_label() in plots.MARK_STYLE]
    assert {ln.get_label() for ln in marks} >= {"fault onset", "detection"}
    assert max(c.get_zorder() for c in ax.collections) < min(ln.get_zorder() for ln in marks)
    assert all(any(isinstance(effect, plots.marks.LineHalo) for effect in ln.get_path_effects()) for ln in marks)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    (label,) = [text for text in ax.texts if text.get_text() == "F1 detection"]
    (detection,) = [ln for ln in marks if ln.get_label() == "detection"]
    time, row = float(detection.get_xdata()[0]), 1  # F1's row
    assert label.xy == (time, row - 0.5) and label.get_ha() == "left"
    box = label.get_window_extent(renderer)
    line = ax.transData.transform((time, row))[0]
    assert 0.0 < box.x0 - line <= 5.0 * renderer.points_to_pixels(1.0)  # after the triangle, not seconds away
    bars_above, bars_below = (ax.transData.transform((time, y))[1] for y in (row - 1 + 0.35, row - 0.35))
    assert bars_below < box.y0 and box.y1 < bars_above  # in the gap between F1's bar and the one above


def test_control_inputs_axis_fits_the_uavs_in_the_formation(monitored):
    """comf_follower2's Fig. 17: F2's +/-15 m/s^2 after its departure set the shared y-axis, and F1's and F3's
    responses below 2 m/s^2 were flat. The axis now fits the inputs before each UAV's departure, and the caption
    says what is clipped."""
    departure = float(monitored["departure_time"].sel(agent="F2"))
    time = monitored["time"].values
    homing = monitored.copy(deep=True)
    homing["u"].values[time >= departure, 2, 0] = np.linspace(-40.0, 50.0, np.count_nonzero(time >= departure))
    fig = plots.plot_control_inputs(homing)
    u, u_cmd = monitored["u"].values[:, :, 0], monitored["u_cmd"].values[:, :, 0]
    assert np.any(u_cmd[:, 3] != u[:, 3]) and np.array_equal(u_cmd[:, :3], u[:, :3])  # F3's command drawn too
    in_formation = np.concatenate([u[:, 0], u[:, 1], u[:, 3], u_cmd[:, 3], u[time < departure, 2]])
    low, high = in_formation.min(), in_formation.max()
    bottom, top = fig.get_axes()[0].get_ylim()
    assert bottom == pytest.approx(low - 0.05 * (high - low))
    assert high < top < 50.0  # above the data: headroom for the event labels, still clipping F2's 50
    assert "F2: $u$ after it left, -40 to 50 m/s$^2$, clipped" in " ".join(fig.get_suptitle().split())
    unchanged = plots.plot_control_inputs(monitored)  # nothing beyond the in-formation inputs: no note
    assert "clipped" not in unchanged.get_suptitle()


def test_a_fault_onset_is_drawn_over_its_detection(monitored):
    """F1's onset at 10 s was hidden under its detection line at 10.3 s (under a pixel apart on a 400 s axis),
    though the legend listed "fault onset"; the onset now lies over it, the detection shown by its triangle."""
    for ax in (plots.plot_health_timeline(monitored).get_axes()[0], plots.plot_faults(monitored).get_axes()[1]):
        (onset,) = [ln for ln in _marks_at(ax, 10.0) if ln.get_label() == "fault onset"]
        (detection,) = [ln for ln in ax.get_lines() if ln.get_label() == "detection"]
        assert 10.0 < detection.get_xdata()[0] < 11.0
        assert onset.get_zorder() > detection.get_zorder()
        assert detection.get_marker() == "v"


def test_legend_lists_the_marks_in_a_fixed_order_whichever_panel_comes_first(monitored):
    marks = ["fault onset", "detection", "event", "left the formation"]
    for order in ([0, 1, 2, 3], [1, 2, 0, 3], [3, 2, 1, 0]):
        labels = _legend_labels(plots.plot_faults(monitored.isel(agent=order)))
        assert labels[-4:] == marks, labels
        assert labels[:2] == ["fault $f$", r"estimate $\hat{f}$"], labels  # no equivalent fault: paper model


def test_departed_agent_is_shaded_from_its_departure(monitored):
    for fig in (plots.plot_states(monitored, "psi"), plots.plot_faults(monitored),
                plots.plot_control_inputs(monitored), plots.plot_detection_statistic(monitored)):
        for ax, agent in zip(fig.get_axes(), AGENTS):
            spans = [p for p in ax.patches if p.get_label() == "left the formation"]
            if agent != "F2":
                assert spans == []
                continue
            (span,) = spans
            assert span.get_x() == 20.0
            assert span.get_x() + span.get_width() == pytest.approx(float(monitored["time"][-1]))
        assert "left the formation" in _legend_labels(fig)


def test_no_equivalent_fault_is_drawn_where_B_reaches_outside_the_range_of_F(monitored):
    """The paper's model: 97 % of B lies outside the range of F, so an input error is no fault of F's; F3's
    actuator failure gets no dashed reference (and the results no f_equivalent)."""
    assert "f_equivalent" not in monitored
    fig = plots.plot_faults(monitored)
    assert all(ln.get_label() != plots.equivalent_label() for ax in fig.get_axes() for ln in ax.get_lines())
    assert "onset 5 s" in fig.get_axes()[3].get_title()
    for given in (paper_model(), None):  # None: the model recorded with the results, as for `wingwatch run`
        fig = plots.plot_faults(monitored, model=given)
        caption = " ".join(fig.get_suptitle().split())
        assert "no equivalent fault for F3: B is outside the range of F" in caption
        assert caption.count("(") == 1  # the caption's own parentheses, none nested in them
    assert all("\n" not in ax.get_title() for ax in fig.get_axes())  # a second title line ran into its neighbour


def test_equivalent_fault_is_the_recorded_one_or_computed_from_a_given_model():
    """multi_fault (F = B): F1's loss of effectiveness from 30 s is the fault u - u_cmd exactly. The dashed
    reference is f + u - u_cmd, recorded by the simulator or, for results without it, computed from the
    given model or the one recorded with them; without any the caption says it is not shown."""
    import warnings

    from wingwatch.scenario import load_scenario

    scenario = load_scenario("multi_fault")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        ds = scenario.with_overrides(simulation={**scenario.simulation.model_dump(), "duration": 40.0}).build().run()
    model = scenario.build_model()
    np.testing.assert_array_equal(model.F, model.B)
    error = ds["u"].values[:, :, 0] - ds["u_cmd"].values[:, :, 0]
    assert np.any(error[:, 1]) and not np.any(error[:, [0, 2, 3]])
    expected = ds["f"].values[:, 1, 0] + error[:, 1]
    unrecorded = ds.drop_vars("f_equivalent")
    for results, given in ((ds, None), (unrecorded, model), (unrecorded, None)):  # None: the recorded model
        ax = plots.plot_faults(results, model=given).get_axes()[1]
        np.testing.assert_allclose(_lines(ax, plots.equivalent_label()).get_ydata(), expected, rtol=0, atol=1e-12)
    fig = plots.plot_faults(unrecorded.drop_vars(["B", "F"]))  # neither f_equivalent nor a model recorded
    assert all(ln.get_label() != plots.equivalent_label() for ax in fig.get_axes() for ln in ax.get_lines())
    caption = " ".join(fig.get_suptitle().split())
    assert "no equivalent fault for F1: the results record no model" in caption
    assert "F2" not in caption and "F3" not in caption  # their u is u_cmd
    told_applied = ds.drop_vars("f_equivalent").assign_attrs(estimator_input="applied")
    assert plots.equivalent_fault(told_applied, model).identical(told_applied["f"])


def test_fault_panel_titles_give_the_fault_at_onset(no_wind):
    titles = [ax.get_title() for ax in plots.plot_faults(no_wind, "f").get_axes()]
    assert titles[1] == "Follower 1: $f$ = 2 at onset (10 s)"
    assert titles[3] == f"Follower 3: $f$ = {-2.0 * math.exp(-0.2 * 20.0):.3g} at onset (20 s)"
    assert titles[2] == "Follower 2 (no fault injected)"


def test_paper_figures_have_zoomed_fault_companions(no_wind, wind, tmp_path):
    jobs = {job.name: job for job in plots.paper_figure_jobs(no_wind, wind, tmp_path)}
    for name in ("fig14_faults_zoom_no_wind", "fig15_faults_zoom_wind"):
        assert jobs[name].plot is plots.plot_faults
        assert jobs[name].options["window"] == plots.onset_window(no_wind) == (0.0, float(no_wind["time"][-1]))
    long = xr.Dataset({"fault_onset": ("agent", [20.0, 10.0, math.inf, 20.0])}, coords={"time": np.arange(0, 400.0)})
    assert plots.onset_window(long) == (0.0, 60.0)
    ax = plots.plot_faults(no_wind, window=(0.0, 15.0)).get_axes()[1]
    assert _lines(ax, "fault $f$").get_xdata()[-1] <= 15.0


def test_numerically_zero_panels_are_drawn_flat(no_wind):
    """Round-off (|f_hat| ~ 1e-13 with f = 0) is drawn as a flat zero, not blown up to fill the panel."""
    zero = no_wind.assign(f=0.0 * no_wind["f"], f_hat=1e-13 * no_wind["f_hat"])
    fig = plots.plot_faults(zero, "f")
    fig.canvas.draw()
    for ax in fig.get_axes():
        assert ax.get_ylim() == (-1.0, 1.0)
        assert ax.yaxis.get_offset_text().get_text() == ""
        assert any("round-off" in text for text in _labels(ax))
    mixed = no_wind.copy(deep=True)
    mixed["f_hat"][:, 0, 0] *= 1e-13  # the leader alone: the others' largest span, around zero
    mixed["f"][:, 0, 0] = 0.0
    axes = plots.plot_faults(mixed, "f").get_axes()
    largest = max(np.ptp(mixed["f_hat"].values[:, a, 0]) for a in (1, 2, 3))
    assert axes[0].get_ylim()[1] == pytest.approx(-axes[0].get_ylim()[0])
    assert axes[0].get_ylim()[1] >= 0.5 * largest * (1 - 1e-9)


def test_dense_reference_is_drawn_thin_over_its_estimate(no_wind):
    ax = plots.plot_states(no_wind, "X").get_axes()[1]
    true, estimate = _lines(ax, "true $X$"), _lines(ax, r"estimate $\hat{X}$")
    assert true.get_linewidth() < estimate.get_linewidth() and true.get_zorder() > estimate.get_zorder()
    assert estimate.get_alpha() < 1
    smooth = no_wind.assign(x=no_wind["x"] * 0 + no_wind["time"])  # a ramp: the role's thick line under it
    ax = plots.plot_states(smooth, "X").get_axes()[1]
    assert _lines(ax, "true $X$").get_linewidth() == plots.ROLE["true"]["linewidth"]
    assert _lines(ax, "true $X$").get_zorder() < _lines(ax, r"estimate $\hat{X}$").get_zorder()


def test_disturbance_comparison_defines_the_peak_ratio_and_marks_no_onsets(no_wind, wind):
    fig = plots.plot_disturbance_comparison(no_wind, wind)
    assert all(_vertical_lines(ax) == [] for ax in fig.get_axes())
    assert plots.PEAK_RATIO_DEFINITION in _legend_labels(fig)
    assert "max|d| with wind / max|d| without wind" in plots.PEAK_RATIO_DEFINITION


def test_fig_13_and_comparison_md_give_one_peak_ratio_the_largest_of_the_uavs(no_wind, wind):
    """Fig. 13's panels gave each UAV's peak ratio (F1 19.0), comparison.md the ratio of the overall peaks (18.94):
    the panels still give each UAV's, and comparison.md's peak ratio (disturbance_ratio) is the largest of them,
    each recomputed here from d."""
    fig = plots.plot_disturbance_comparison(no_wind, wind)
    own = [np.abs(wind["d"].values[:, a, 0]).max() / np.abs(no_wind["d"].values[:, a, 0]).max() for a in range(4)]
    titles = [ax.get_title() for ax in fig.get_axes()]
    assert titles == [f"{plots.agent_title(agent)}: peak ratio {ratio:.1f}" for agent, ratio in zip(AGENTS, own)]
    assert plots.PEAK_RATIO_DEFINITION.endswith(", per UAV")
    from wingwatch.metrics import disturbance_ratio

    assert disturbance_ratio(no_wind, wind)["peak_ratio"] == pytest.approx(max(own), rel=1e-12)
    overall = np.abs(wind["d"].values).max() / np.abs(no_wind["d"].values).max()
    assert overall != pytest.approx(max(own), rel=1e-6)  # the two definitions differ on these runs


def test_a_dense_injected_fault_is_drawn_thin_over_its_translucent_estimate(no_wind):
    """Figs. 14-15 over 400 s: the leader's 0.5 cos t (about 64 periods) was drawn as the thick black reference
    line over its estimate, a solid black band between -0.5 and 0.5 hiding f_hat. A dense fault is now drawn as
    every dense reference: thin, over a translucent estimate. Here a fault as dense over the 30 s of the fixture."""
    dense = no_wind.copy(deep=True)
    dense["f"][:, 0, 0] = 0.5 * np.cos(12.0 * dense["time"].values)  # L: 1.2 rad per record, > 100 reversals
    axes = plots.plot_faults(dense, "f").get_axes()
    fault, estimate = _lines(axes[0], "fault $f$"), _lines(axes[0], r"estimate $\hat{f}$")
    assert fault.get_linewidth() < estimate.get_linewidth() and fault.get_zorder() > estimate.get_zorder()
    assert (fault.get_linewidth(), fault.get_zorder()) == (plots.DENSE_REFERENCE["linewidth"],
                                                           plots.DENSE_REFERENCE["zorder"])
    assert estimate.get_alpha() < 1
    zoom = plots.plot_faults(no_wind, "f", window=(0.0, 30.0)).get_axes()  # all smooth: the thick line
    assert {_lines(ax, "fault $f$").get_linewidth() for ax in zoom} == {plots.ROLE["reference"]["linewidth"]}
    assert {_lines(ax, r"estimate $\hat{f}$").get_alpha() for ax in zoom} == {None}


def _line_style(line):
    return line.get_linewidth(), line.get_alpha(), line.get_color(), line.get_linestyle()


def _assert_panels_drawn_as_legend(fig, labels):
    """Each labelled quantity is drawn in every panel as its (one) legend handle shows it."""
    handles = {text.get_text(): handle for legend in fig.legends
               for text, handle in zip(legend.get_texts(), legend.legend_handles)}
    for label in labels:
        drawn = {_line_style(_lines(ax, label)) for ax in fig.get_axes() if ax.get_lines()}
        assert drawn == {_line_style(handles[label])}, label


def test_one_dense_panel_draws_every_panel_of_a_fault_figure_dense(no_wind):
    """Fig. 14 over 400 s: the leader's dense 0.5 cos t was drawn thin over a translucent f_hat, the followers'
    step and exponential thick over a solid one, and the legend showed only the leader's style."""
    dense = no_wind.copy(deep=True)
    dense["f"][:, 0, 0] = 0.5 * np.cos(12.0 * dense["time"].values)
    fig = plots.plot_faults(dense, "f")
    for ax in fig.get_axes()[:4]:  # F1's step, F2's zero and F3's exponential as the leader's sinusoid
        assert _lines(ax, "fault $f$").get_linewidth() == plots.DENSE_REFERENCE["linewidth"]
        assert _lines(ax, r"estimate $\hat{f}$").get_alpha() == plots.DENSE_ESTIMATE["alpha"]
    _assert_panels_drawn_as_legend(fig, ["fault $f$", r"estimate $\hat{f}$"])


def test_one_dense_panel_draws_every_applied_input_and_state_alike(no_wind):
    """comf_follower2's Fig. 17: the applied u was thick in two panels and thin in two, the legend thick only."""
    dense = no_wind.copy(deep=True)
    dense["u"][:, 2, 0] = np.cos(12.0 * dense["time"].values)  # F2's input dense, the others smooth
    fig = plots.plot_control_inputs(dense)
    assert {_lines(ax, "applied $u$").get_linewidth() for ax in fig.get_axes()[:4]} == {
        plots.DENSE_REFERENCE["linewidth"]}
    _assert_panels_drawn_as_legend(fig, ["applied $u$"])
    ramps = no_wind.assign(x=no_wind["x"] * 0 + no_wind["time"])
    ramps["x"][:, 3, 0] = np.cos(12.0 * ramps["time"].values)  # F3's X dense
    grid = plots.plot_states(ramps)  # one legend entry "true state x" for every row and column
    assert {_lines(ax, "true state $x$").get_linewidth() for ax in grid.get_axes() if ax.get_lines()} == {
        plots.DENSE_REFERENCE["linewidth"]}
    _assert_panels_drawn_as_legend(grid, ["true state $x$", r"estimate $\hat x$"])


def test_fault_error_comparison_names_the_case_of_each_event(monitored):
    quiet = monitored.drop_dims("event")  # the same run without its event table, standing in for the other case
    ax = plots.plot_fault_error_comparison(monitored, quiet, agent="F1", labels=plots.WIND_CASES).get_axes()[0]
    assert "F1 detection (without wind)" in _labels(ax)
    assert len(_marks_at(ax, 10.0)) == 1  # the fault onset, in both cases: once, unnamed
    ax = plots.plot_fault_error_comparison(monitored, quiet, agent="F1", labels=("gains A", "gains B")).get_axes()[0]
    assert "F1 detection (gains A)" in _labels(ax)
    ax = plots.plot_fault_error_comparison(monitored, monitored, agent="F1", labels=("a", "b")).get_axes()[0]
    assert "F1 detection" in _labels(ax)


def test_paper_layout_titles_name_the_scenario_as_the_flight_figures_do(monitored):
    """comf_follower2's Fig. 14 read exactly like the paper's, while its flight figures read "(comf_follower2,
    seed 2021)". Every figure now names the scenario so; a comparison names both of its cases'."""
    from wingwatch.flight import plots as flight_plots

    name, seed = monitored.attrs["scenario_name"], monitored.attrs["seed"]
    assert name == "plots_test"
    figures = [plots.plot_states(monitored, "X"), plots.plot_faults(monitored), plots.plot_control_inputs(monitored),
               plots.plot_health_timeline(monitored), plots.plot_detection_statistic(monitored),
               flight_plots.plot_slot_errors(monitored)]
    assert all(f"({name}, seed {seed}" in " ".join(fig.get_suptitle().split()) for fig in figures)  # then ) or ;
    other = monitored.assign_attrs(scenario_name="plots_test_wind")
    comparison = plots.plot_fault_error_comparison(monitored, other, labels=plots.WIND_CASES)
    assert f"({name} and plots_test_wind, seed {seed})" in " ".join(comparison.get_suptitle().split())
    same = plots.plot_disturbance_comparison(monitored, monitored, labels=("first", "second"))
    assert f"({name}, seed {seed})" in " ".join(same.get_suptitle().split())


#: The legend's degraded state, J and J_th in math text as in the detection statistic's ("J_th" was drawn literally).
DEGRADED_LABEL = "degraded: $J$ > 0.5 $J_{th}$ or radio lost"


def test_the_health_timeline_legend_says_what_degraded_means_and_the_timeline_agrees(monitored):
    """The legend listed "degraded" without saying what it is: J above half of J_th (the monitor's
    degraded_fraction, recorded on the health variable) or a radio failure. J recomputed from f_hat
    (detection_statistic) is above 0.5 J_th wherever the timeline says degraded (no radio fails here) and at
    most that where it says nominal; the legend of results without the attribute names the states alone."""
    health, statistic = monitored["health"], plots.detection_statistic(monitored)
    assert health.attrs["degraded_fraction"] == 0.5
    ratio = statistic.values / statistic.attrs["threshold"]
    codes = health.sel(health_time=statistic["health_time"]).values  # the instants J is recomputed at
    degraded, nominal = codes == 1, codes == 0
    assert degraded.any() and (ratio[degraded] > 0.5 - 1e-9).all() and (ratio[nominal] <= 0.5 + 1e-9).all()
    assert DEGRADED_LABEL in _legend_labels(plots.plot_health_timeline(monitored))
    older = monitored.copy()
    older["health"] = health.copy()
    del older["health"].attrs["degraded_fraction"]
    assert _legend_labels(plots.plot_health_timeline(older))[:4] == ["nominal", "degraded", "faulty", "left"]


def test_health_timeline_draws_full_rows_in_lightness_order(monitored):
    from matplotlib.colors import to_rgb

    fig = plots.plot_health_timeline(monitored, title="Health timeline without wind")
    (ax,) = fig.get_axes()
    assert fig.get_suptitle() == "Health timeline without wind (plots_test, seed 3)"
    assert fig._suptitle.get_fontsize() == plots.appearance.BASE_STYLE["figure.titlesize"]  # drawn inside style()
    assert _legend_labels(fig)[:4] == ["nominal", DEGRADED_LABEL,  # every state, always,
                                       "faulty: detected or collided", "left"]  # with what puts a UAV in it
    assert _legend_labels(fig)[4:] == ["fault onset", "detection", "event"]
    t = monitored["health_time"].values
    codes = monitored["health"].values
    bars = {}  # (row, state) -> covered seconds
    for collection in ax.collections:
        colour = tuple(collection.get_facecolor()[0][:3])
        for path in collection.get_paths():
            x, y = path.vertices[:, 0], path.vertices[:, 1]
            bars.setdefault((round(float(y.mean())), colour), []).append((x.min(), x.max()))
    period = t[1] - t[0]
    for row in range(4):
        for code, state in enumerate(["nominal", "degraded", "faulty", "left"]):
            colour = to_rgb(plots.HEALTH_STYLE[state]["facecolor"])
            covered = sum(b - a for a, b in bars.get((row, colour), []))
            assert covered == pytest.approx(period * np.count_nonzero(codes[:, row] == code), abs=1e-6)

    def lightness(colour):
        r, g, b = [c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in to_rgb(colour)]
        return 0.2126 * r + 0.7152 * g + 0.0722 * b

    shades = [lightness(plots.HEALTH_STYLE[s]["facecolor"]) for s in ("nominal", "degraded", "faulty")]
    assert shades[0] > 2 * shades[1] > 4 * shades[2]  # apart in grayscale
    onsets = [ln for ln in ax.get_lines() if ln.get_label() == "fault onset"]
    assert sorted((float(ln.get_xdata()[0]), round(float(np.mean(ln.get_ydata())))) for ln in onsets) == [
        (5.0, 3), (10.0, 1)]
    assert all(min(ln.get_ydata()) < round(np.mean(ln.get_ydata())) - 0.35 < round(np.mean(ln.get_ydata())) + 0.35
               < max(ln.get_ydata()) for ln in onsets)  # across the whole bar of its row


def _trailing_rms(values, window):
    """Trailing RMS over ``window`` samples (fewer at the start), by explicit loops."""
    return np.array([np.sqrt(np.mean(values[max(0, k - window + 1):k + 1] ** 2)) for k in range(values.size)])


def test_detection_statistic_figure_draws_j_against_the_threshold(monitored):
    fig = plots.plot_detection_statistic(monitored, title="Detection statistic and threshold without wind")
    axes = fig.get_axes()
    threshold = monitored["health"].attrs["threshold"]
    times = monitored["health_time"].values
    rows = np.array([np.argmin(np.abs(monitored["time"].values - t)) for t in times])
    inside = np.abs(monitored["time"].values[rows] - times) < 1e-6
    detail = [d for d in monitored["event_detail"].values if d.startswith("J = ")][0]
    for a, ax in enumerate(axes):
        assert ax.get_yscale() == "log"
        (line,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("$J$ = RMS")]
        expected = _trailing_rms(monitored["f_hat"].values[rows[inside], a, 0], 20)  # 2 s / 0.1 s
        np.testing.assert_allclose(line.get_ydata(), expected, rtol=1e-12)
        np.testing.assert_array_equal(line.get_xdata(), times[inside])
        (limit,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("threshold")]
        # F2 leaves at 20 s: J_th is recomputed on the graph left, in force from 22 s (health_threshold)
        in_force = monitored["health_threshold"].sel(health_time=limit.get_xdata()).values
        np.testing.assert_array_equal(limit.get_ydata(), in_force)
        assert in_force[0] == threshold and len(set(in_force)) == 2
    ax = axes[1]
    line = [ln for ln in ax.get_lines() if ln.get_label().startswith("$J$")][0]
    at_detection = line.get_ydata()[np.argmin(np.abs(line.get_xdata() - 10.3))]
    assert f"J = {at_detection:.4g} > J_th = {threshold:.4g}" in detail  # what the monitor reported
    assert len(_marks_at(ax, 10.0)) == 1 and "F1 detection" in _labels(ax)


def test_detection_statistic_without_a_stored_scenario_says_its_window_is_assumed(monitored):
    bare = monitored.copy()
    bare.attrs = {key: value for key, value in bare.attrs.items() if key != "scenario"}
    statistic = plots.detection_statistic(bare)
    assert statistic.attrs["window"] == 2.0 and statistic.attrs["window_source"].startswith("default")
    np.testing.assert_array_equal(statistic.values, plots.detection_statistic(monitored).values)
    assert "(default window)" in _legend_labels(plots.plot_detection_statistic(bare))[0]


def test_a_large_formation_draws_the_leader_the_faulty_and_then_the_first_agents():
    """30 UAVs on a ring, faults on F7 and F25: twelve panels, the leader, F7, F25 and the first nine others
    in index order; the title says so. Every drawn panel holds the data of the agent it names."""
    n = 30
    faults = FaultSchedule(n, 1, {7: [(0, Step(2.0, 1.0))], 25: [(0, Step(-1.0, 2.0))]})
    ds = Simulation(paper_estimator(), Topology.family("ring", n), faults, DisturbanceModel(1), duration=4.0).run()
    expected = ["L", "F7", "F25"] + [f"F{k}" for k in range(1, 11) if k != 7]
    expected = sorted(expected, key=[str(a) for a in ds["agent"].values].index)
    assert plots.shown_agents(ds) == expected and len(expected) == plots.MAX_AGENT_PANELS
    fig = plots.plot_faults(ds, "f")
    axes = fig.get_axes()
    assert len(axes) == 12 and "12 of 30 UAVs" in fig._suptitle.get_text()
    panel = axes[expected.index("F25")]
    reference = [ln for ln in panel.get_lines() if ln.get_label() == "fault $f$"]
    np.testing.assert_array_equal(reference[0].get_ydata(), ds["f"].sel(agent="F25", fault="f1").values)


def test_a_batch_run_is_drawn_with_its_own_events():
    """Run k of a batch gets run k's events, not those of the table's first run."""
    batch = Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1, {1: [(0, Step(2.0, 10.0))]}),
                       DisturbanceModel(1, ComponentDamage()), duration=30.0, seed=1).run(runs=3)
    events = xr.Dataset({"event_time": ("event", [12.0, 25.0]), "event_run": ("event", [1, 2]),
                         "event_agent": ("event", ["F2", "F2"]), "event_kind": ("event", ["link_loss"] * 2),
                         "event_detail": ("event", ["", ""])})
    batch = batch.drop_dims("event").merge(events)
    for run, expected in ((0, set()), (1, {12.0}), (2, {25.0})):
        ax = plots.plot_faults(batch, run=run).get_axes()[0]
        assert {line.get_xdata()[0] for line in ax.get_lines() if line.get_label() == "event"} == expected


def _event_lines(ax) -> set[float]:
    return {float(line.get_xdata()[0]) for line in ax.get_lines() if line.get_label() == "event"}


def test_a_band_marks_the_events_all_its_runs_share_and_says_when_they_differ(batch):
    """Every run loses F2's link at 12 s; at 25 s, runs 0 and 2 lose F3's and run 1 F2's (same time and kind,
    another agent). The band marks 12 s alone, on every panel, and its title names the events left out and
    how many runs have them; run 0 drawn alone keeps both of its own. A window without the 25 s events
    needs no note."""
    rows = [(0, 12.0, "F2"), (0, 25.0, "F3"), (1, 12.0, "F2"), (1, 25.0, "F2"), (2, 12.0, "F2"), (2, 25.0, "F3")]
    runs, times, agents = zip(*rows)
    table = xr.Dataset({"event_run": ("event", list(runs)), "event_time": ("event", list(times)),
                        "event_agent": ("event", list(agents)), "event_kind": ("event", ["link_loss"] * 6),
                        "event_detail": ("event", [""] * 6)})
    varied = batch.drop_dims("event").merge(table)
    per_run = [{(t, a) for r, t, a in rows if r == run} for run in range(3)]
    common = set.intersection(*per_run)
    assert common == {(12.0, "F2")}
    fig = plots.plot_faults(varied, run="band")
    assert all(_event_lines(ax) == {t for t, _ in common} for ax in fig.get_axes())
    title = " ".join(fig.get_suptitle().split())
    assert ("not marked, as not shared by every run: F3 link loss at 25 s (in 2 of 3 runs), "
            "F2 link loss at 25 s (in 1 of 3 runs)") in title
    assert "not marked" not in plots.plot_faults(varied, run="band", window=(0.0, 20.0)).get_suptitle()
    assert _event_lines(plots.plot_faults(varied, run=0).get_axes()[0]) == {12.0, 25.0}
    same = batch.drop_dims("event").merge(table.isel(event=[0, 2, 4]))  # F2 at 12 s in every run
    fig = plots.plot_states(same, "X", run="band")
    assert _event_lines(fig.get_axes()[0]) == {12.0} and "differ" not in fig.get_suptitle()


def test_a_bad_run_gets_one_error_in_every_figure_module(monitored):
    """The paper figures, the health figures and the flight figures select a run with plots.one_run: one message,
    which names the positions of the batch (and "band" where a band is drawn)."""
    from wingwatch.flight import plots as flight_plots

    two = xr.concat([monitored, monitored], dim="run").assign_coords(run=[0, 1])
    for draw in (plots.plot_health_timeline, plots.plot_detection_statistic, plots.detection_statistic,
                 flight_plots.plot_slot_errors, flight_plots.plot_trajectories, flight_plots.uav_status):
        for bad in (2, -3, True):
            with pytest.raises(ScenarioError, match=rf"^run must be a position 0\.\.1 in the batch, got {bad!r}$"):
                draw(two, run=bad)
        with pytest.raises(ScenarioError, match=r"^run must be a position 0\.\.1 in the batch, got 'band'; this "
                                                r"figure draws one run, not a band$"):
            draw(two, run="band")
    with pytest.raises(ScenarioError, match=r"^run must be a position 0\.\.1 in the batch or 'band', got 2$"):
        plots.plot_faults(two, run=2)
    with pytest.raises(ScenarioError, match=r"^run must be a position 0\.\.1 in the batch, got 2$"):
        flight_plots.animate(two, "unused.gif", run=2)
    assert "run 1 of 2" in flight_plots.plot_slot_errors(two, run=-1).get_suptitle()  # from the end, as in plots


def test_a_long_title_is_wrapped_to_the_figure_width_without_breaking_a_formula():
    """A column-wide figure: "title (caption)" is too long for one line; every line fits inside the figure,
    the caption follows the title, and each line holds whole $...$ formulas."""
    fig = plots.new_figure((3.5, 2.0))
    ax = fig.subplots()
    ax.plot([0.0, 1.0], [0.0, 1.0], label="data")
    title = r"Disturbance $d = d_D + d_w$ without and with wind, over the whole formation"
    plots.finish_figure(fig, [ax], title, "seed 3, mean and 5-95 % band over 20 runs")
    text = fig.get_suptitle()
    lines = text.split("\n")
    assert len(lines) > 2 and all(line.count("$") % 2 == 0 for line in lines)
    assert text.replace("\n", " ") == f"{title} (seed 3, mean and 5-95 % band over 20 runs)"
    fig.canvas.draw()
    box = fig._suptitle.get_window_extent()
    assert 0.0 <= box.x0 and box.x1 <= fig.bbox.width


def test_a_window_after_a_departure_shades_it_without_widening_the_axis(monitored):
    """F2 leaves at 20 s; a window of 25-30 s shades F2's whole panel and neither marks nor reaches back to 20 s."""
    axes = plots.plot_faults(monitored, window=(25.0, 30.0)).get_axes()
    panel = axes[2]
    assert panel.get_xlim()[0] >= 24.5
    spans = [patch for patch in panel.patches if patch.get_label() == plots.LEFT_LABEL]
    assert len(spans) == 1 and spans[0].get_x() == pytest.approx(25.0)
    assert not any("left" in text for text in _labels(panel))


def test_a_window_without_an_evaluation_of_the_monitor_is_a_clear_error():
    import tomllib

    from wingwatch.scenario import parse_scenario

    text = MONITORED.replace("[health]\nenabled = true", "[health]\nenabled = true\nperiod = 1.0")
    ds = parse_scenario(tomllib.loads(text), source_text=text).build().run()
    with pytest.raises(ScenarioError, match=r"window \(12.2, 12.8\) s holds no evaluation instant"):
        plots.plot_detection_statistic(ds, window=(12.2, 12.8))


def _bar_extent(ax) -> tuple[float, float]:
    """The first start and the last end (s) of the health timeline's bars."""
    x = [path.vertices[:, 0] for collection in ax.collections for path in collection.get_paths()]
    return min(v.min() for v in x), max(v.max() for v in x)


def test_the_health_timeline_draws_the_window_it_is_given(monitored):
    """window = (15, 25) s: the bars cover exactly the periods the monitor's evaluations inside it judge, as the
    other figures: from a period before the first (15 s) to the last (25 s)."""
    ax = plots.plot_health_timeline(monitored, window=(15.0, 25.0)).get_axes()[0]
    times = monitored["health_time"].values
    inside = times[(times >= 15.0) & (times <= 25.0)]
    assert _bar_extent(ax) == pytest.approx((inside[0] - (times[1] - times[0]), inside[-1]))


def test_the_health_timeline_spans_the_run_each_evaluation_over_the_period_it_judges(monitored):
    """A 10 s run's bars ran from 0.1 s to 10.1 s, each evaluation's drawn after its instant. The evaluation at t
    judges the records up to t (J over the window ending at t): its state is drawn over (t - period, t], so the
    bars cover the run, [0, duration], and a state change is drawn at the end of the period that brought it."""
    ax = plots.plot_health_timeline(monitored).get_axes()[0]
    times = monitored["health_time"].values
    period = float(monitored.attrs["duration"]) / times.size  # evaluations at period, 2 period, ..., duration
    assert times[0] == pytest.approx(period) and times[-1] == pytest.approx(float(monitored.attrs["duration"]))
    assert _bar_extent(ax) == pytest.approx((0.0, float(monitored.attrs["duration"])))
    row = list(monitored["agent"].values).index("F1")
    codes = monitored["health"].sel(agent="F1").values
    change = int(np.flatnonzero(np.diff(codes))[0]) + 1  # F1's first evaluation in another state
    state = monitored["health"].attrs["flag_meanings"].split()[codes[change]]
    colour = matplotlib.colors.to_rgb(plots.HEALTH_STYLE[state]["facecolor"])
    starts = [float(path.vertices[:, 0].min()) for collection in ax.collections for path in collection.get_paths()
              if tuple(collection.get_facecolor()[0][:3]) == colour and round(float(path.vertices[:, 1].mean())) == row]
    assert min(starts) == pytest.approx(times[change] - period)


def _left_spans(ax) -> list[float]:
    return [p.get_x() for p in ax.patches if p.get_label() == "left the formation"]


def test_a_band_shades_a_departure_only_when_every_run_has_it_from_the_last(batch):
    """F2 leaves in run 1 only: the band shades nothing (the title names the departure left out); when it leaves
    in every run (at 20, 22 and 25 s) the band shades F2's panel from 25 s, when every run's F2 has left."""
    agents = [str(a) for a in batch["agent"].values]
    f2 = agents.index("F2")

    def departing(times, events=()):
        departure = np.full((3, len(agents)), np.inf)
        departure[:, f2] = times
        runs, event_times = zip(*events) if events else ((), ())
        table = xr.Dataset({"event_run": ("event", list(runs)), "event_time": ("event", list(event_times)),
                            "event_agent": ("event", ["F2"] * len(runs)),
                            "event_kind": ("event", ["departure"] * len(runs)),
                            "event_detail": ("event", [""] * len(runs))})
        return batch.drop_dims("event").merge(table).assign(departure_time=(("run", "agent"), departure))

    one = departing([np.inf, 20.0, np.inf], [(1, 20.0)])
    fig = plots.plot_faults(one, run="band")
    assert all(_left_spans(ax) == [] for ax in fig.get_axes())
    assert "F2 departure at 20 s (in 1 of 3 runs)" in " ".join(fig.get_suptitle().split())
    assert _left_spans(plots.plot_faults(one, run=1).get_axes()[f2]) == [20.0]
    every = departing([20.0, 22.0, 25.0], [(0, 20.0), (1, 22.0), (2, 25.0)])
    fig = plots.plot_faults(every, run="band")
    assert _left_spans(fig.get_axes()[f2]) == [25.0]
    assert "F2 departure (at 3 different times, 20-25 s)" in " ".join(fig.get_suptitle().split())


def test_a_band_comparison_names_each_cases_left_out_events_and_its_marks_say_every_run(batch):
    """Both cases are bands. The case with wind has F1's detection at another time in one run: its caption note
    is named by its role, and the shared detection of the case without wind is "(every run without wind)", not
    "(without wind)", which would say the runs with wind had none."""
    def detections(times):
        return batch.drop_dims("event").merge(xr.Dataset({
            "event_run": ("event", [0, 1, 2]), "event_time": ("event", list(times)),
            "event_agent": ("event", ["F1"] * 3), "event_kind": ("event", ["detection"] * 3),
            "event_detail": ("event", [""] * 3)}))

    same, varied = detections([10.5, 10.5, 10.5]), detections([10.5, 10.8, 10.5])
    fig = plots.plot_fault_error_comparison(same, varied, run="band", labels=plots.WIND_CASES)
    title = " ".join(fig.get_suptitle().split())
    assert "with wind: not marked, as not shared by every run: F1 detection" in title
    assert "without wind: not marked" not in title
    labels = [text.get_text() for text in fig.get_axes()[0].texts]
    assert any("detection (every run without wind)" in label for label in labels), labels


def test_a_run_taken_without_its_run_number_is_refused_rather_than_drawn_with_another_runs_events(batch):
    """isel(run=1, drop=True) keeps the events of every run and loses the run number: drawing run 0's events on
    run 1's data would be wrong, so the figure asks for the run."""
    rows = xr.Dataset({"event_run": ("event", [0, 1]), "event_time": ("event", [5.0, 7.0]),
                       "event_agent": ("event", ["F2", "F2"]), "event_kind": ("event", ["link_loss"] * 2),
                       "event_detail": ("event", ["", ""])})
    varied = batch.drop_dims("event").merge(rows)
    with pytest.raises(ScenarioError, match=r"hold the events of runs 0, 1 but no run is selected"):
        plots.plot_faults(varied.isel(run=1, drop=True))
    assert _event_lines(plots.plot_faults(varied.isel(run=1)).get_axes()[0]) == {7.0}


def test_the_caption_gives_the_run_number_where_it_is_not_the_position(batch):
    """Run numbers seed the random streams: a batch of runs [1, 2] drawn at position 0 is run 1."""
    part = batch.isel(run=[1, 2])
    assert "run 1 (position 0 of 2)" in plots.plot_faults(part, run=0).get_suptitle()
    assert "run 2 of 3" in plots.plot_faults(batch, run=2).get_suptitle()


def test_the_legend_has_as_many_columns_as_fit_the_figure():
    """Long labels in a column-wide figure: three columns of them spilled past both edges (-153..853 px of a
    700 px figure); the legend now takes fewer columns until it fits, measured, and keeps five short ones."""
    fig = plots.new_figure((7.0, 2.5))
    ax = fig.subplots()
    for k in range(4):
        ax.plot([0, 1], [k, k], label=f"case {k} (mean over runs of the RMS for t >= onset + 5 s: 0.18{k})")
    plots.finish_figure(fig, [ax], "Long labels")
    fig.canvas.draw()
    (legend,) = fig.legends
    extent = legend.get_window_extent(fig.canvas.get_renderer())
    assert 0 <= extent.x0 and extent.x1 <= fig.bbox.width
    assert 1 <= legend._ncols < 3  # three columns of these do not fit 7 inches
    short = plots.new_figure((7.0, 2.5))
    ax = short.subplots()
    for k in range(5):
        ax.plot([0, 1], [k, k], label=f"F{k}")
    plots.finish_figure(short, [ax], "Short labels")
    assert short.legends[0]._ncols == 5


def test_one_run_taken_from_a_batch_is_named_and_a_single_run_takes_no_other_position(batch):
    """Run k draws from (seed, k): a figure of batch.isel(run=2) said "seed N" alone, which reproduces run 0.
    And run=1 on the results of one run drew run 0 without a word."""
    seed = batch.attrs["seed"]
    assert f"(seed {seed}, run 2)" in plots.plot_faults(batch.isel(run=2), "Faults").get_suptitle()
    assert plots.plot_faults(batch.isel(run=0), "Faults").get_suptitle() == f"Faults (seed {seed})"  # as one run
    for bad in (1, True, "Band"):
        with pytest.raises(ScenarioError, match=r"^run must be 0 or 'band' for the results of one run"):
            plots.plot_faults(batch.isel(run=0), run=bad)
    one = batch.isel(run=0)
    banded = plots.plot_faults(one, "Faults", run="band")  # one run has no band: it is drawn as that run
    assert banded.get_suptitle() == f"Faults (seed {seed})"
    alone = plots.plot_faults(one, "Faults").get_axes()
    assert len(banded.get_axes()) == len(alone) == one.sizes["agent"]
    for i, (ax, axis) in enumerate(zip(banded.get_axes(), alone)):  # one panel per agent, L first
        assert not ax.collections  # no shaded 5-95 % band
        estimate = _lines(ax, r"estimate $\hat{f}$")
        np.testing.assert_array_equal(estimate.get_ydata(), one["f_hat"].isel(agent=i, fault=0).values)
        np.testing.assert_array_equal(estimate.get_ydata(), _lines(axis, r"estimate $\hat{f}$").get_ydata())


def test_a_band_disturbance_comparison_gives_the_mean_of_the_runs_own_peak_ratios(batch):
    """A band's panel title gave max over every run with wind / max over every run without (pooled), which is
    none of the runs' ratios; the paper's ratio is per run."""
    assert batch.sizes["run"] == 3
    calm = batch.assign(d=batch["d"] * xr.DataArray([0.5, 0.25, 0.1], dims="run"))  # runs' ratios 2, 4 and 10
    fig = plots.plot_disturbance_comparison(calm, batch, run="band", labels=plots.WIND_CASES)
    for ax, agent in zip(fig.get_axes(), [str(a) for a in batch["agent"].values]):
        pooled = float(np.abs(batch["d"].sel(agent=agent)).max() / np.abs(calm["d"].sel(agent=agent)).max())
        assert "mean peak ratio over runs 5.3" in ax.get_title() and f"{pooled:.1f}" != "5.3"


def test_twelve_uav_panels_get_the_height_they_need_and_their_y_labels_do_not_overlap():
    """Twelve panels (six rows) were drawn in the 2 x 2 figure's height: each panel a sliver, and the y labels
    of neighbouring rows ran into each other."""
    from wingwatch.plots import plot_faults
    from wingwatch.scenario import parse_scenario

    ds = parse_scenario({"name": "ring", "topology": {"family": "ring", "n_agents": 12},
                         "simulation": {"duration": 12.0}}).build().run()
    fig = plot_faults(ds, "faults")
    assert tuple(fig.get_size_inches()) == pytest.approx((7.0, 4.6 * 3))  # six rows: three 2 x 2 heights
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    boxes = [ax.yaxis.label.get_window_extent(renderer) for ax in fig.axes if ax.get_ylabel()]
    assert len(boxes) == 12
    overlapping = [(a, b) for k, a in enumerate(boxes) for b in boxes[k + 1:] if a.overlaps(b)]
    assert not overlapping


def test_a_unit_s_powers_are_drawn_as_superscripts():
    """The results' units (m/s^2, plain text for netCDF readers) as mathtext: m/s$^2$, the figures' default."""
    def label(units):
        return plots.data.axis_unit(xr.DataArray([0.0], attrs={"units": units}), "default")

    assert label("m/s^2") == "m/s$^2$" and label("m s^-2") == "m s$^{-2}$" and label("rad/s") == "rad/s"
    assert plots.data.axis_unit(xr.DataArray([0.0]), "m/s$^2$") == "m/s$^2$"  # no units attribute: the default


# ---------------------------------------------------------------------------
# figure size, resolution and titles
# ---------------------------------------------------------------------------
def _tick_sizes(fig) -> set[float]:
    return {label.get_fontsize() for ax in fig.get_axes() for label in [*ax.get_xticklabels(), *ax.get_yticklabels()]
            if label.get_text()}


def _text_sizes(fig) -> list[float]:
    return [text.get_fontsize() for text in fig.findobj(matplotlib.text.Text) if text.get_visible() and text.get_text()]


@pytest.mark.parametrize("size", ["page", "column"])
@pytest.mark.parametrize("draw", [lambda ds: plots.plot_faults(ds), lambda ds: plots.plot_states(ds, "X"),
                                  lambda ds: plots.plot_detection_statistic(ds)])
def test_a_saved_figure_is_drawn_once_per_file_with_the_pixels_of_savefig_laying_it_out(
        monitored, tmp_path, monkeypatch, size, draw):
    """savefig of a figure with a layout engine drew it twice (once without rendering, to lay it out): save_figure
    lays it out once at the PNG's resolution (plots.lay_out) and draws each file once. The PNG's pixels are those
    savefig writes of the same figure laid out by its constrained layout engine, and the PDF is the one savefig
    then writes of it with its layout fixed (as save_figure wrote both before)."""
    from matplotlib.image import imread

    from wingwatch.provenance import code_version

    with plots.figure_settings(size=size):
        reference, fig = draw(monitored), draw(monitored)
        assert reference.get_layout_engine() is not None
        title, caption = plots.finishing.FIGURE_TITLES[reference]
        with plots.style():  # as save_figure did: savefig laying the PNG out, the PDF keeping its layout
            reference.savefig(tmp_path / "reference.png", format="png", dpi=plots.current_settings().dpi)
            reference.set_layout_engine("none")
            reference.savefig(tmp_path / "reference.pdf", format="pdf", metadata={
                "Creator": f"wingwatch {code_version()}", "CreationDate": None, "Subject": caption, "Title": title})
        draws = []
        original = Figure.draw
        monkeypatch.setattr(Figure, "draw", lambda self, renderer: draws.append(self) or original(self, renderer))
        png, pdf = plots.save_figure(fig, tmp_path, "figure")
    assert draws == [fig, fig]  # the PNG's draw and the PDF's
    assert fig.get_layout_engine() is None  # fixed: neither draw solves it again
    np.testing.assert_array_equal(imread(png), imread(tmp_path / "reference.png"))
    assert pdf.read_bytes() == (tmp_path / "reference.pdf").read_bytes()


def test_page_figures_by_default_at_300_dpi(no_wind, tmp_path):
    fig = plots.plot_faults(no_wind)
    assert fig.get_figwidth() == 7.0 and _tick_sizes(fig) == {8.0}
    png, pdf = plots.save_figure(fig, tmp_path, "faults")
    with Image.open(png) as image:
        assert image.info["dpi"] == pytest.approx((300, 300), abs=0.1)
        assert image.size[0] == pytest.approx(7.0 * 300, abs=2)
    assert pdf.exists()


@pytest.mark.parametrize("draw", [
    lambda ds, other: plots.plot_states(ds, "X"), lambda ds, other: plots.plot_faults(ds),
    lambda ds, other: plots.plot_control_inputs(ds), lambda ds, other: plots.plot_disturbance_comparison(ds, other),
    lambda ds, other: plots.plot_fault_error_comparison(ds, other)])
def test_column_figures_are_a_column_wide_with_no_text_below_7_pt(no_wind, wind, tmp_path, draw):
    """An 85 mm column shrank the 7 in figures' 8 pt ticks to 3.8 pt: a column figure is drawn at its print size."""
    with plots.figure_settings(size="column", dpi=600):
        fig = draw(no_wind, wind)
        assert fig.get_figwidth() == 3.5  # 89 mm
        assert _tick_sizes(fig) == {7.0} and min(_text_sizes(fig)) >= 7.0
        png = plots.save_figure(fig, tmp_path, "figure")[0]
    with Image.open(png) as image:
        assert image.info["dpi"] == pytest.approx((600, 600), abs=0.1)
        assert image.size[0] == pytest.approx(3.5 * 600, abs=2)


@pytest.mark.parametrize("size", ["page", "column"])
@pytest.mark.parametrize("draw", [
    lambda monitored, wind: plots.plot_faults(monitored),  # panel titles: f at onset, the equivalent fault
    lambda monitored, wind: plots.plot_disturbance_comparison(monitored, wind, labels=("monitored", "wind")),
    lambda monitored, wind: plots.plot_control_inputs(monitored)])
def test_the_titles_of_the_figures_and_their_panels_lie_inside_the_figure(monitored, wind, draw, size):
    """Every title (the figure's "title (caption)", the panels' with their peak ratio or onset) is measured
    inside the figure as drawn, page-wide and column-wide (tests/_text_fit.py)."""
    from _text_fit import titles_outside

    with plots.figure_settings(size=size):
        assert titles_outside(draw(monitored, wind)) == []


def test_every_figure_name_is_one_a_later_run_tells_as_an_older_wingwatchs(monitored, no_wind, wind):
    """wingwatch.cli_figures.OLDER_FIGURE_NAME names the figures a run writes, so that those of an older wingwatch,
    which kept no figures.json, are found (with their metadata): a figure named otherwise would stay for good."""
    from wingwatch.cli_figures import OLDER_FIGURE_NAME
    from wingwatch.flight.plots import flight_figure_jobs

    jobs = (plots.run_figure_jobs(monitored, "m", "f", zoom=True) + flight_figure_jobs("m", "f", dataset=monitored)
            + plots.paper_figure_jobs(no_wind, wind, "f") + plots.run_figure_jobs(wind, "w", "f", "_wind"))
    names = {job.name for job in jobs}
    assert {"flight_slot_errors", "fig15_faults_wind", "health_timeline", "fig13_disturbance_comparison"} <= names
    assert [name for name in names for kind in ("png", "pdf")
            if not OLDER_FIGURE_NAME.fullmatch(f"{name}.{kind}")] == []
    assert not OLDER_FIGURE_NAME.fullmatch("fig01_my_sketch.pdf") and not OLDER_FIGURE_NAME.fullmatch("flight_x.png")


def test_column_figures_stack_the_uav_panels_in_one_column(no_wind):
    with plots.figure_settings(size="column"):
        axes = plots.plot_control_inputs(no_wind).get_axes()
    assert len({ax.get_position().x0 for ax in axes}) == 1
    assert all(ax.get_ylabel() for ax in axes)  # each panel is in the first column: each labelled


def test_the_grid_of_every_state_is_a_column_wide_in_a_column_figure(no_wind):
    """plot_states(ds) was 8 x 7.7 in even with size = "column": it is the settings' width now, each state's row
    sharing its y axis (tick labels at the left only), its text inside the figure and the time ticks apart."""
    from matplotlib.transforms import Bbox

    with plots.figure_settings(size="column") as settings:
        fig = plots.plot_states(no_wind)
        fig.draw_without_rendering()
    assert fig.get_figwidth() == settings.width == 3.5 and fig.get_figheight() < 7.0
    renderer = fig.canvas.get_renderer()
    grid = [ax for ax in fig.axes if ax.axison]
    columns = sorted({round(ax.get_position().x0, 3) for ax in grid})
    assert len(grid) == 16 and len(columns) == 4
    inside = Bbox.from_extents(0, 0, *fig.bbox.size)
    for ax in grid:
        labelled = [t for t in ax.get_yticklabels() if t.get_visible() and t.get_text()]
        assert bool(labelled) == (round(ax.get_position().x0, 3) == columns[0])
        low, high = ax.get_xlim()
        ticks = [t.get_window_extent(renderer) for t in ax.get_xticklabels()
                 if t.get_visible() and t.get_text() and low <= t.get_position()[0] <= high]
        assert not any(a.overlaps(b) for a, b in itertools.combinations(ticks, 2))
        for box in (ax.get_tightbbox(renderer), *ticks):
            assert inside.x0 - 1 <= box.x0 and box.x1 <= inside.x1 + 1
    assert plots.plot_states(no_wind).get_figwidth() >= 7.0  # the page-wide figure as it was


def test_no_titles_leaves_no_title_text_and_writes_it_beside_the_figure(no_wind, tmp_path):
    with plots.figure_settings(titles=False):
        fig = plots.plot_states(no_wind, "omega", title="Heading rate")
        assert fig.get_suptitle() == ""
        texts = " ".join(text.get_text() for text in fig.findobj(matplotlib.text.Text))
        assert "seed" not in texts and "Heading rate" not in texts
        png, pdf, caption = plots.save_figure(fig, tmp_path, "omega")
    title, provenance = caption.read_text(encoding="utf-8").splitlines()
    assert title == "Heading rate" and f"seed {no_wind.attrs['seed']}" in provenance
    with Image.open(png) as image:
        assert image.info["Title"] == "Heading rate" and image.info["Description"] == provenance
    assert b"Heading rate" in pdf.read_bytes()
    with_titles = plots.save_figure(plots.plot_states(no_wind, "omega", title="Heading rate"), tmp_path, "titled")
    assert [path.suffix for path in with_titles] == [".png", ".pdf"]  # no caption file beside a titled figure


def test_figure_settings_reach_the_drawing_processes_and_are_checked(no_wind, tmp_path):
    jobs = plots.run_figure_jobs(no_wind, "run", tmp_path)[:2 * plots.FIGURES_PER_PROCESS]
    with plots.figure_settings(size="column", dpi=150, titles=False):
        written = plots.write_figures(jobs, {"run": no_wind}, workers=2)
    pngs = [path for path in written if path.suffix == ".png"]
    assert len(pngs) == len(jobs) and len([path for path in written if path.suffix == ".txt"]) == len(jobs)
    for png in pngs:
        with Image.open(png) as image:
            assert image.size[0] == pytest.approx(3.5 * 150, abs=2)
    with pytest.raises(ScenarioError, match="figure size 'a4' is not one of page, column"):
        plots.FigureSettings(size="a4")
    with pytest.raises(ScenarioError, match="dpi must be a number from 10 to 2400"):
        plots.FigureSettings(dpi=0)
    assert plots.current_settings() == plots.FigureSettings()


def _monitored_formation(n: int) -> xr.Dataset:
    """What the run figures read of a monitored formation of ``n`` UAVs (no simulation of them): each UAV k > 0
    degraded from 2 s and faulty from 3 s when k is a multiple of 5, left from 4 s when k is 7; onsets at 1.5 s
    on the faulty ones."""
    instants = np.arange(1, 51) * 0.1
    codes = np.zeros((instants.size, n), dtype=np.int8)
    faulty = [k for k in range(5, n, 5)]
    codes[(instants >= 2.0)[:, None] & np.isin(np.arange(n), faulty)[None, :]] = 1
    codes[(instants >= 3.0)[:, None] & np.isin(np.arange(n), faulty)[None, :]] = 2
    codes[instants >= 4.0, 7] = 3
    onset = np.full((n, 1), np.inf)
    onset[faulty] = 1.5
    t = np.arange(0.0, 5.01, 0.1)
    return xr.Dataset({"health": (("health_time", "agent"), codes, {
                           "flag_values": [0, 1, 2, 3], "flag_meanings": "nominal degraded faulty left",
                           "threshold": 1.0, "threshold_method": "rms"}),
                       "fault_onset": (("agent", "fault"), onset),
                       "x": (("time", "agent", "state"), np.zeros((t.size, n, 1)))},
                      coords={"health_time": instants, "time": t, "agent": ["L", *[f"F{k}" for k in range(1, n)]],
                              "fault": ["f1"], "state": ["X"], "input": ["u1"]})


def test_a_formation_of_more_than_12_uavs_gets_a_health_overview_of_every_uav(tmp_path):
    """Every figure of a large formation drew 12 of its UAVs: a run of more than 12 now also writes
    health_overview, an image of every UAV's recorded health state (a row each, by index) over the evaluations,
    with the fault onsets ticked on their rows; a run of 12 does not, and docs/figures.md lists it."""
    names = {n: [job.name for job in plots.run_figure_jobs(_monitored_formation(n), "run", tmp_path)]
             for n in (12, 13)}
    assert "health_overview" in names[13] and "health_overview" not in names[12]
    assert set(names[13]) - set(names[12]) == {"health_overview"}
    ds = _monitored_formation(40)
    fig = plots.plot_health_overview(ds)
    (image,) = fig.axes[0].get_images()
    np.testing.assert_array_equal(image.get_array(), ds["health"].values.T)  # a row per UAV, a column per instant
    np.testing.assert_allclose(image.get_extent(), (0.0, 5.0, 39.5, -0.5), atol=1e-12)  # each over (t - 0.1 s, t]
    colours = [image.cmap(image.norm(code)) for code in range(4)]
    assert [matplotlib.colors.to_hex(c) for c in colours] == [
        matplotlib.colors.to_hex(plots.OVERVIEW_COLOURS[s]) for s in ("nominal", "degraded", "faulty", "left")]
    (ticks,) = [c for c in fig.axes[0].collections if c.get_gid() == "fault onsets"]
    np.testing.assert_array_equal(ticks.get_offsets(), [[1.5, k] for k in range(5, 40, 5)])
    assert plots.FIGURE_VARIABLES[plots.plot_health_overview] == ("health",)
    table = (Path(__file__).parents[1] / "docs" / "figures.md").read_text(encoding="utf-8")
    assert "| `health_overview_no_wind`, `_wind` |" in table


def test_a_run_of_many_events_labels_the_most_important_and_ticks_the_rest(monitored, tmp_path):
    """col200 (200 UAVs, 48 departures, 68 collisions): the timeline numbered 45 events, a legend taller than the
    figure, whose layout collapsed ("constrained_layout not applied" in the command's output), numbers stacked in
    columns over the bars. Now MAX_EVENT_LABELS instants keep labels and lines, the detection of a UAV drawn
    first, the earliest next; the others are ticks at the top, counted in the legend's last entry."""
    import warnings

    from _text_fit import overlapping_texts, texts_outside

    ds = monitored.copy()
    extra = [(0.5 + 0.9 * k, f"gust {k}") for k in range(30)]  # of the whole formation: on the timeline's top
    ds.attrs["events"] = extra
    table_events = {(float(t), str(a), str(k)) for t, a, k in zip(ds["event_time"].values, ds["event_agent"].values,
                                                                  ds["event_kind"].values)
                    if k in plots.MARKED_EVENTS and float(t) <= float(ds["time"][-1])}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # matplotlib's collapsed layout warned
        fig = plots.plot_health_timeline(ds)
        plots.save_figure(fig, tmp_path, "timeline")
    (ax,) = fig.get_axes()
    labels = [text.get_text() for text in ax.texts]
    keys = [label for label in _legend_labels(fig) if label[0] in "①②③④⑤⑥⑦⑧⑨⑩("]
    labelled = [label for label in labels if label[0] not in "①②③④⑤⑥⑦⑧⑨⑩("] + keys
    assert len(labelled) == plots.MAX_EVENT_LABELS
    assert any("F1 detection" in label for label in labelled)  # the detection of a UAV drawn outranks the gusts
    gusts = sorted(int(label.split("gust ")[1].split()[0]) for label in labelled if "gust" in label)
    assert gusts == list(range(len(gusts)))  # the earliest of equal rank
    ticks = [line for line in ax.get_lines() if line.get_gid() == "unlabelled event"]
    unlabelled = len(extra) + len(table_events) - len(labelled)  # every event drawn is labelled or ticked
    ticked = {float(line.get_xdata()[0]) for line in ticks}
    assert {t for t, _ in extra[len(gusts):]} <= ticked <= {t for t, _ in extra} | {t for t, _, _ in table_events}
    assert _legend_labels(fig)[-1] == plots.unlabelled_note(unlabelled)
    assert not overlapping_texts(fig) and not texts_outside(fig)


def test_a_collision_s_two_rows_count_as_one_of_the_more_events():
    """A collision is recorded as two event rows, one for each UAV, each naming the other; the legend's "N more
    events" counted both. Ten instants of collisions, two pairs colliding at the last one: MAX_EVENT_LABELS = 8
    instants keep their labels, and the two instants left hold three collisions (counted from the table's pairs)."""
    from wingwatch.events import collided_with, collision_detail

    pairs = [(1.0 + k, "F1", "F2") for k in range(10)] + [(10.0, "F3", "F4")]
    rows = [(t, a, collision_detail(b, 0.5)) for t, i, j in pairs for a, b in ((i, j), (j, i))]
    times, agents, details = zip(*rows)
    ds = xr.Dataset({"event_time": ("event", list(times)), "event_agent": ("event", list(agents)),
                     "event_kind": ("event", ["collision"] * len(rows)), "event_detail": ("event", list(details))},
                    coords={"time": np.linspace(0.0, 12.0, 13), "agent": ["L", "F1", "F2", "F3", "F4"]})
    instants = sorted({t for t, _, _ in rows})
    left = {(t, frozenset((a, collided_with(detail)))) for t, a, detail in rows
            if t in instants[plots.MAX_EVENT_LABELS:]}  # the instants after the earliest 8, all of one rank
    assert len(left) == 3
    fig, ax = plt.subplots(layout="constrained")
    plots.mark_times([ax], ds, labelled=[ax])
    (note,) = [line.get_label() for line in ax.get_lines() if line.get_gid() == plots.EVENT_KEY
               and "more event" in line.get_label()]
    assert note == plots.unlabelled_note(len(left))
    plt.close(fig)
