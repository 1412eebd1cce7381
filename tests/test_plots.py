"""Tests of wingwatch.plots: files, figure structure, plotted data, bad input.

The plotted data are read back from the Line2D / PolyCollection artists and
compared with the Dataset's arrays (indexed by position, not through the
plotting code's xarray selections), and the 5-95 % band with the closed form
of linear-interpolation percentiles of three samples.
"""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
import pytest
import xarray as xr
from PIL import Image

from wingwatch import plots
from wingwatch.errors import ScenarioError
from wingwatch.presets import paper_estimator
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


def test_fault_error_comparison_plots_error_and_rms_after_onset(no_wind, wind):
    fig = plots.plot_fault_error_comparison(no_wind, wind, agent="F1")
    (ax,) = fig.get_axes()
    assert ax.get_xlabel() == "time t (s)" and "model units" in ax.get_ylabel()
    for case, ds in (("without wind", no_wind), ("with wind", wind)):
        error = ds["f"].values[:, 1, 0] - ds["f_hat"].values[:, 1, 0]
        after = ds["time"].values >= 10.0
        rms = np.sqrt(np.mean(error[after] ** 2))
        line = _lines(ax, f"{case} (RMS after onset {rms:.3f})")
        np.testing.assert_allclose(line.get_ydata(), error, rtol=0, atol=1e-15)
    assert _vertical_lines(ax) == [10.0]


def test_control_input_figure_plots_applied_input(wind):
    fig = plots.plot_control_inputs(wind)
    axes = fig.get_axes()
    assert len(axes) == 4
    _assert_labelled(axes, 2)
    assert axes[0].get_ylabel() == "$u$ (m/s$^2$)"
    for a, ax in enumerate(axes):
        np.testing.assert_array_equal(_lines(ax, "applied $u$").get_ydata(), wind["u"].values[:, a, 0])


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
        event_agent=("event", ["F1", "F3", "F3"]), event_kind=("event", ["fault_onset", "departure", "gains_reverified"]),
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
                       join="outer")
    with pytest.raises(ScenarioError, match="2 fault channels"):
        plots.plot_faults(doubled, "f")
    ax = plots.plot_faults(doubled, "f", channel="f2").get_axes()[1]
    np.testing.assert_array_equal(_lines(ax, "fault $f_{2}$").get_ydata(), 3.0 * no_wind["f"].values[:, 1, 0])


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


PER_CASE = ["fig09_states_X", "fig10_states_Y", "fig11_states_omega", "fig12_states_psi"]
PAPER_FIGURES = {"fig13_disturbance_comparison", "fig16_fault_error_comparison",
                 *(f"{name}_no_wind" for name in PER_CASE + ["fig14_faults", "fig17_control_inputs"]),
                 *(f"{name}_wind" for name in PER_CASE + ["fig15_faults", "fig18_control_inputs"])}


@pytest.fixture
def saved_names(monkeypatch):
    """Replace the (slow) file writer by a recorder of figure names and axes counts."""
    names = {}

    def record(fig, out_dir, name):
        names[name] = len(fig.get_axes())
        return [out_dir / f"{name}.png", out_dir / f"{name}.pdf"]

    monkeypatch.setattr(plots, "_save", record)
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

    class Recorded(plots.ProcessPoolExecutor):
        def __init__(self, max_workers, **kwargs):
            pools.append(max_workers)
            super().__init__(max_workers, **kwargs)

    monkeypatch.setattr(plots, "ProcessPoolExecutor", Recorded)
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
    (lambda ds, other: plots.write_run_figures(ds.drop_vars("x"), "/nonexistent/never"), "x"),
])
def test_missing_required_variable_is_named(no_wind, wind, call, missing):
    with pytest.raises(ScenarioError, match=rf"variable\(s\) {missing}, missing"):
        call(no_wind, wind)


def test_bad_arguments_raise_scenario_errors(no_wind, batch):
    with pytest.raises(ScenarioError, match="state 'theta'"):
        plots.plot_states(no_wind, "theta")
    with pytest.raises(ScenarioError, match="agent 'F9'"):
        plots.plot_fault_error_comparison(no_wind, no_wind, agent="F9")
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

    monkeypatch.setattr(plots, "ProcessPoolExecutor", refuse)
    one_agent = no_wind.isel(agent=[1])
    paths = plots.write_figures(plots.run_figure_jobs(one_agent, "case", tmp_path), {"case": one_agent}, workers=2)
    assert len(paths) == 12
    _assert_figure_files(paths)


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
