"""Campaign summary figures: labels, common bins, boxes, markers and CIs, skipped and annotated panels, paper values.

The results are made-up Datasets of the layout of ``load_campaign_results``
(no simulation), so that each test controls the values and where they are NaN.
The figures are caught before they are saved, except where the files are checked.
"""

import itertools
import json
import re
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from matplotlib.collections import PathCollection
from matplotlib.container import ErrorbarContainer
from matplotlib.patches import PathPatch, Polygon
from PIL import Image
from scipy import stats

import wingwatch.plots
from wingwatch.campaign.batch import RATIO_VARIABLES
from wingwatch.campaign.summary import (PAPER_DISTURBANCE_RATIO, PAPER_FAULT_ERROR_PCT, metric_label,
                                        paper_campaign_rows, summarize, sweep_axis, write_summary_figures)
from wingwatch.campaign.summary_figures import shared_bin_edges
from wingwatch.errors import ScenarioError
from wingwatch.plots import PNG_DPI

WIND = ("disturbances.wind.enabled", [False, True])
MU = ("estimator.mu", [1.2, 2.0])
GRAPH = ("topology.family", ["line", "star"])
UAVS = ("topology.n_agents", [4, 8, 16, 32])
#: The axis label of a sweep of mu, the scalar of S = mu F^T (eq. 13).
MU_LABEL = r"fault-estimation scale $\mu$ ($S = \mu F^T$)"


def campaign_results(sweep: dict, runs: int = 12, agents=("L", "F1", "F2", "F3"), seed: int = 0,
                     sampled: dict | None = None, marked: bool = True) -> xr.Dataset:
    """Made-up results of a grid campaign ``sweep`` = {name: (path, values)}, as load_campaign_results gives.

    ``sampled`` = {name: (path, draws)}: random axes, their draws taken together (the k-th of each) and
    crossed with the grid, first (as a campaign's ``[sampling]`` does). ``marked``: each coordinate says
    which it is (attribute ``sweep``, "random" or "grid"), as load_campaign_results gives from the manifest
    (False: as it gives for a directory whose manifest does not say, written by earlier code).

    Fault metrics (point, run, agent, fault): rmse, relative_mean_error_pct,
    relative_mean_abs_error_pct (NaN for F2, which has no fault) and convergence_time;
    the disturbance ratios (point, run) are NaN at the points without wind.
    """
    rng = np.random.default_rng(seed)
    draws = list(zip(*(values for _, values in (sampled or {}).values())))
    grid = [(*draw, *point) for point in itertools.product(*(values for _, values in sweep.values()))
            for draw in (draws or [()])]
    sweep = {**(sampled or {}), **sweep}
    n_points, shape = len(grid), (len(grid), runs, len(agents), 1)
    values = {name: [point[k] for point in grid] for k, name in enumerate(sweep)}
    wind = np.array(values.get("wind", [False] * n_points), dtype=bool)
    no_fault = np.array([a == "F2" for a in agents])[None, None, :, None]
    spread = 1.0 + np.arange(n_points)[:, None, None, None]
    data = {
        "status": (("point", "run"), np.zeros((n_points, runs), dtype=np.int8)),
        "error_type": (("point", "run"), np.full((n_points, runs), "", dtype=object)),
        "error_message": (("point", "run"), np.full((n_points, runs), "", dtype=object)),
        "rmse": (("point", "run", "agent", "fault"), 0.02 * spread * rng.lognormal(0.0, 0.1, shape)),
        "relative_mean_error_pct": (("point", "run", "agent", "fault"),
                                    np.where(no_fault, np.nan, 0.3 * spread * rng.lognormal(0.0, 0.3, shape))),
        "convergence_time": (("point", "run", "agent", "fault"), 0.4 + 0.1 * rng.random(shape)),
    }
    data["relative_mean_abs_error_pct"] = (data["relative_mean_error_pct"][0], 2.0 * data["relative_mean_error_pct"][1])
    for variable in RATIO_VARIABLES.values():
        data[variable] = (("point", "run"), np.where(wind[:, None], 20.0 + rng.random((n_points, runs)), np.nan))
    coords = {"point": np.arange(n_points), "run": np.arange(runs), "agent": list(agents), "fault": ["f1"],
              "point_label": ("point", np.array([", ".join(f"{n}={v}" for n, v in zip(sweep, p)) for p in grid],
                                                dtype=object)),
              "has_wind": ("point", wind)}
    for name, (path, _) in sweep.items():
        column = values[name]
        numeric = all(isinstance(v, (int, float)) for v in column)
        kind = {"sweep": "random" if name in (sampled or {}) else "grid"} if marked else {}
        coords[name] = ("point", np.array(column) if numeric else np.array([json.dumps(v) for v in column],
                                                                            dtype=object), {"path": path, **kind})
    return xr.Dataset(data, coords=coords, attrs={"campaign": "made_up", "description": "",
                                                  "wingwatch_version": "test", "batch_wingwatch_versions": "test"})


@pytest.fixture
def figures(monkeypatch, tmp_path):
    """The figures write_summary_figures makes, by file name, caught instead of saved (in a temporary working
    directory, where the writer makes its ``unused`` folder)."""
    monkeypatch.chdir(tmp_path)
    caught = {}

    def catch(fig, out_dir, name):
        caught[name] = fig
        return [Path(out_dir) / f"{name}.png"]

    monkeypatch.setattr(wingwatch.plots.files, "save_and_clear", catch)
    return caught


def draw(results: xr.Dataset, figures: dict, metrics=None) -> dict:
    write_summary_figures(results, summarize(results), "unused", metrics=metrics)
    return figures


def panels(fig) -> dict:
    """The data panels of a figure by title (the legend's axes has none)."""
    return {ax.get_title(): ax for ax in fig.axes if ax.axison}


def texts(ax) -> list[str]:
    return [t.get_text() for t in ax.texts]


def legend_texts(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]


def histogram_edges(ax) -> list[np.ndarray]:
    """The bin edges of every histogram of a panel (the x of its outline's corners)."""
    return [np.unique(np.round(p.get_xy()[:, 0], 12)) for p in ax.patches if isinstance(p, Polygon)]


def errorbars(ax) -> list[ErrorbarContainer]:
    return [c for c in ax.containers if isinstance(c, ErrorbarContainer)]


def bar_ends(container: ErrorbarContainer) -> np.ndarray:
    """(x, low, high) of each error bar of a series."""
    segments = container.lines[2][0].get_segments()
    return np.array([[s[0][0], min(s[0][1], s[1][1]), max(s[0][1], s[1][1])] for s in segments])


# --- labels -------------------------------------------------------------------
def test_metrics_and_common_parameters_have_readable_labels_with_units():
    assert metric_label("rmse") == "RMS $e_f$ (model units)"
    assert metric_label("relative_mean_error_pct") == "|mean $e_f$| / max |f| (%)"
    assert metric_label("convergence_time") == "convergence time (s)"
    assert metric_label("disturbance_peak_ratio") == "peak |d| ratio"
    assert metric_label("overshoot_pct") == "overshoot (%)" and metric_label("settling_time") == "settling time (s)"
    assert metric_label("some_count") == "some count"
    size = sweep_axis("uavs", "topology.n_agents")
    assert (size.axis_label(), size.describe(8), size.tick(8), size.log_base) == ("formation size (UAVs)",
                                                                                 "8 UAVs", "8", 2)
    wind = sweep_axis("wind", "disturbances.wind.enabled")
    assert [wind.tick(False), wind.describe(True), wind.axis_label()] == ["without wind", "with wind", "wind"]
    assert sweep_axis("damage", "disturbances.damage.enabled").describe(False) == "without damage"
    assert sweep_axis("graph", "topology.family").describe("star") == "star graph"
    onset = sweep_axis("faults_1_onset", "faults[1].onset")
    assert (onset.axis_label(), onset.describe(12.5)) == ("faults 1 onset (s)", "faults 1 onset = 12.5 s")
    other = sweep_axis("scale", "disturbances.damage.scale")
    assert (other.axis_label(), other.describe(0.25)) == ("scale", "scale = 0.25")


def test_the_estimator_parameters_are_named_for_what_they_are_in_eqs_9_and_13(figures):
    """mu was an "estimator weight"; it is the scalar of S = mu F^T (eq. 13), the weights of eq. 9 are rho1, rho2."""
    assert sweep_axis("mu", "estimator.mu").axis_label() == MU_LABEL
    assert sweep_axis("rho1", "estimator.rho1").axis_label() == r"weight $\rho_1$ of the output error $\zeta_1$"
    assert sweep_axis("rho2", "estimator.rho2").axis_label() == \
        r"weight $\rho_2$ of the distributed output error $\zeta_2$"
    assert sweep_axis("mu", "estimator.mu").describe(1.2) == r"$\mu$ = 1.2"
    fig = draw(campaign_results({"mu": MU}, runs=3, agents=("F1",)), figures, metrics=["rmse"])["rmse_vs_mu"]
    assert panels(fig)["Follower 1"].get_xlabel() == MU_LABEL


def test_rates_are_drawn_on_one_fixed_axis_over_0_to_1_and_counts_from_0(figures):
    """missed_detection_vs_mu drew Follower 1's constant 0 on -0.04..0.04 and Follower 3's constant 1 on
    0.96..1.04: fitted to each panel, the two read alike."""
    results = campaign_results({"mu": MU}, runs=6, agents=("F1", "F3"))
    missed = np.zeros((2, 6, 2))
    missed[:, :, 1] = 1.0  # F1 always detected, F3 never
    alarms = np.zeros((2, 6, 2))
    alarms[1, :, 1] = [0.0, 0.0, 1.0, 2.0, 3.0, 6.0]  # F3 at mu = 2: 2 false alarms per run
    results = results.assign(missed_detection=(("point", "run", "agent"), missed),
                             false_alarms=(("point", "run", "agent"), alarms))
    drawn = draw(results, figures, metrics=["missed_detection", "false_alarms", "rmse"])
    rate = panels(drawn["missed_detection_vs_mu"])
    for title in ("Follower 1", "Follower 3"):
        assert rate[title].get_ylim() == pytest.approx((-0.04, 1.04)) and rate[title].get_yscale() == "linear"
    from scipy import stats

    f3_alarms = alarms[1, :, 1]  # the largest interval's end: F3's at mu = 2 (mean 2)
    top = stats.t.interval(0.95, f3_alarms.size - 1, loc=f3_alarms.mean(), scale=stats.sem(f3_alarms))[1]
    assert top == pytest.approx(4.3931, abs=1e-4)  # 2 + t(0.975, 5) sqrt(26 / 5) / sqrt(6)
    for ax in panels(drawn["false_alarms_vs_mu"]).values():
        assert ax.get_ylim() == pytest.approx((-0.04 * top, 1.04 * top))
    rmse = panels(drawn["rmse_vs_mu"])
    assert rmse["Follower 1"].get_ylim() != rmse["Follower 3"].get_ylim()  # a quantity's axis fits its values


def test_swept_fields_of_known_unit_carry_it_under_their_sweep_name():
    """The wind's speed ranges and a fault's amplitude were labelled ``static max`` and ``faults 1 amplitude``,
    without units."""
    wind = sweep_axis("static_max", "disturbances.wind.static_max_range")
    assert (wind.axis_label(), wind.describe([-2.5, 2.5])) == ("static max (m/s)", "static max = [-2.5, 2.5] m/s")
    for k in (1, 3):  # whichever fault
        amplitude = sweep_axis(f"faults_{k}_amplitude", f"faults[{k}].amplitude")
        assert amplitude.axis_label() == f"faults {k} amplitude (model units)"
    assert sweep_axis("gusts", "disturbances.wind.gust_frequency_hz").axis_label() == "gusts (Hz)"
    assert sweep_axis("stop", "actuator_failures[0].value").unit == "m/s²"


def test_the_design_s_pole_region_options_carry_their_units():
    """estimator.design.decay_rate swept as ``alpha`` was labelled "alpha", without its 1/s; every FIELD_UNITS entry
    of the design names an option of DesignOptions."""
    import dataclasses

    from wingwatch.campaign.summary import FIELD_UNITS
    from wingwatch.design import DesignOptions

    alpha = sweep_axis("alpha", "estimator.design.decay_rate")
    assert (alpha.axis_label(), alpha.describe(2.0)) == ("alpha (1/s)", "alpha = 2 1/s")
    assert sweep_axis("radius", "estimator.design.disk_radius").axis_label() == "radius (rad/s)"
    assert sweep_axis("centre", "estimator.design.disk_center").unit == "rad/s"
    options = {field.name for field in dataclasses.fields(DesignOptions)}
    design = [path.removeprefix("estimator.design.") for path in FIELD_UNITS if path.startswith("estimator.design.")]
    assert design and set(design) <= options


def test_figures_use_the_labels_agent_titles_and_a_title_with_campaign_and_runs(figures):
    draw(campaign_results({"graph": GRAPH, "uavs": UAVS}, runs=7), figures, metrics=["rmse"])
    versus = figures["rmse_vs_uavs"]
    ax = panels(versus)["Follower 1"]
    assert list(panels(versus)) == ["Leader", "Follower 1", "Follower 2", "Follower 3"]
    assert ax.get_xlabel() == "formation size (UAVs)" and ax.get_ylabel() == "RMS $e_f$ (model units)"
    assert ax.get_xscale() == "log" and ax.xaxis.get_transform().base == 2
    assert [t.get_text() for t in ax.get_xticklabels()] == ["4", "8", "16", "32"]
    assert legend_texts(versus) == ["line graph", "star graph"]
    graph_axis = panels(figures["rmse_vs_graph"])["Leader"]
    assert [t.get_text() for t in graph_axis.get_xticklabels()] == ["line", "star"]
    assert graph_axis.get_xlabel() == "communication graph"
    assert legend_texts(figures["rmse_vs_graph"]) == ["4 UAVs", "8 UAVs", "16 UAVs", "32 UAVs"]
    title = versus._suptitle.get_text()
    assert "RMS fault estimation error against formation size" in title
    assert "made_up, 7 runs per point" in title and "95\N{NO-BREAK SPACE}%\N{NO-BREAK SPACE}CI" in title
    assert not any('"' in text for fig in figures.values() for text in legend_texts(fig))
    assert all(fig.get_figwidth() <= 7.0 for fig in figures.values())
    assert ax.xaxis.get_gridlines()[0].get_visible()  # the project's style: grid on


def test_one_run_per_point_is_counted_in_the_singular_and_claims_no_interval(figures):
    """Captions read "1 runs per point", and the versus title "mean and 95 % CI" with no interval drawn."""
    draw(campaign_results({"wind": WIND}, runs=1, agents=("F1",)), figures, metrics=["rmse"])
    versus, hist = (figures[name]._suptitle.get_text().replace("\n", " ") for name in ("rmse_vs_wind", "hist_rmse"))
    assert "made_up, 1 run per point; mean, no interval" in versus and "CI" not in versus
    assert "1 run per point" in hist and "runs" not in hist
    several = campaign_results({"wind": WIND}, runs=3, agents=("F1",))
    several["status"][0, 2] = 1  # a failed run: 2-3 runs per point
    several["rmse"][1, 1:] = np.nan  # one value at the second point
    draw(several, figures, metrics=["rmse"])
    versus = figures["rmse_vs_wind"]._suptitle.get_text().replace("\n", " ")
    assert "made_up, 2-3 runs per point; mean and 95\N{NO-BREAK SPACE}%\N{NO-BREAK SPACE}CI (none from 1 value)" \
        in versus


def test_figure_files_have_the_project_resolution(tmp_path):
    results = campaign_results({"wind": WIND}, agents=("F1",))
    written = write_summary_figures(results, summarize(results), tmp_path, metrics=["rmse"])
    assert {p.name for p in written} == {"hist_rmse.png", "hist_rmse.pdf", "rmse_vs_wind.png", "rmse_vs_wind.pdf"}
    with Image.open(tmp_path / "hist_rmse.png") as image:
        assert image.info["dpi"] == pytest.approx((PNG_DPI, PNG_DPI), abs=0.1)
        assert image.size[0] == pytest.approx(3.5 * PNG_DPI, abs=2)  # one panel: a journal column
    with Image.open(tmp_path / "rmse_vs_wind.png") as image:  # widened for its title, up to 1.5 columns
        assert image.info["dpi"] == pytest.approx((PNG_DPI, PNG_DPI), abs=0.1)
        assert 3.5 * PNG_DPI - 2 <= image.size[0] <= 5.25 * PNG_DPI + 2


def test_a_figure_whose_every_panel_has_no_value_is_not_written(tmp_path, monkeypatch):
    """A convergence time found only in a failed run: each panel of its histograms said "never converged"."""
    results = campaign_results({"wind": WIND}, agents=("F1", "F3"))
    results["convergence_time"][:] = np.nan
    results["convergence_time"][0, 0] = 0.45
    results["status"][0, 0] = 1  # failed: its values are not drawn
    seen, save_drawn = {}, wingwatch.plots.jobs.save_drawn

    def noting_panels(fig, out_dir, name):
        seen[name] = [texts(ax) for ax in panels(fig).values()]
        return save_drawn(fig, out_dir, name)

    monkeypatch.setattr(wingwatch.plots.jobs, "save_drawn", noting_panels)
    written = write_summary_figures(results, summarize(results), tmp_path, metrics=["convergence_time", "rmse"])
    assert seen["hist_convergence_time"] == [["no value: never converged"]] * 2
    assert written.skipped == ["hist_convergence_time"]
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["hist_rmse.png", "rmse_vs_wind.png"]


def test_the_figures_of_a_metric_without_a_finite_value_are_named_as_left_out(tmp_path):
    """No run converged or detected (mc2 of the CLI test): the metrics asked for get no figure, and summarize's
    note names each they would have had, rather than leaving them out without a word."""
    results = campaign_results({"wind": WIND}, agents=("F1",))
    results["convergence_time"][:] = np.nan
    written = write_summary_figures(results, summarize(results), tmp_path, metrics=["convergence_time", "rmse"])
    assert written.skipped == ["hist_convergence_time", "convergence_time_vs_wind"]
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["hist_rmse.png", "rmse_vs_wind.png"]


# --- distributions -------------------------------------------------------------
def test_histograms_of_a_panel_share_bin_edges(figures):
    results = campaign_results({"wind": WIND})
    rmse = results["rmse"].values
    rmse[0] = 0.0100 + 1e-5 * np.random.default_rng(1).standard_normal(rmse[0].shape)  # narrow without wind
    rmse[1] = 0.5 + 0.2 * np.random.default_rng(2).standard_normal(rmse[1].shape)  # wide with wind
    fig = draw(results, figures, metrics=["rmse"])["hist_rmse"]
    for title, ax in panels(fig).items():
        edges = histogram_edges(ax)
        assert len(edges) == 2, title
        np.testing.assert_array_equal(edges[0], edges[1])
        cell = results["rmse"].sel(agent=ax.get_title().replace("Follower ", "F").replace("Leader", "L")).values
        assert edges[0][0] == pytest.approx(cell.min()) and edges[0][-1] == pytest.approx(cell.max())
        assert 8 <= edges[0].size - 1 <= 40
    assert legend_texts(fig) == ["without wind", "with wind"]


def test_values_over_decades_get_log_bins(figures):
    results = campaign_results({"wind": WIND}, agents=("F1",))
    results["relative_mean_error_pct"][1] *= 1000.0
    ax = panels(draw(results, figures, metrics=["relative_mean_error_pct"])["hist_relative_mean_error_pct"])[
        "Follower 1"]
    assert ax.get_xscale() == "log"
    edges = histogram_edges(ax)[0]
    np.testing.assert_allclose(np.diff(np.log10(edges)), np.diff(np.log10(edges))[0])


#: Values that 10 ** log10(x) gives back above themselves (a smallest value that bin edges computed in
#: logarithms would leave out; the first is that of the bug report) and below themselves (a largest one).
ROUND_TRIP_ABOVE = (0.24719597021382902, 6.646975414115485, 0.2447616322545208, 0.009561013438962129)
ROUND_TRIP_BELOW = (0.15827033096192528, 50.426490033347484, 36.71809699785709, 0.08061012119548389)


@pytest.mark.parametrize("log", [False, True], ids=["linear", "log"])
def test_the_bin_edges_hold_every_value_whatever_the_round_off(log):
    assert all(10.0 ** np.log10(v) > v for v in ROUND_TRIP_ABOVE)
    assert all(10.0 ** np.log10(v) < v for v in ROUND_TRIP_BELOW)
    for low, high in itertools.product(ROUND_TRIP_ABOVE, ROUND_TRIP_BELOW):
        if low >= high:
            continue
        middle = np.sqrt(low * high)
        for samples in ([np.array([low, middle, high])], [np.array([low, middle]), np.array([middle, high])],
                        [np.array([middle, high]), np.array([]), np.array([low])]):
            edges = shared_bin_edges(samples, log)
            counted = [int(np.histogram(values, bins=edges)[0].sum()) for values in samples]
            assert counted == [values.size for values in samples], (low, high)
    constant = [np.full(3, ROUND_TRIP_ABOVE[0])]  # one value: padded edges
    assert np.histogram(constant[0], bins=shared_bin_edges(constant, log))[0].sum() == 3


def test_many_points_are_box_and_strip_plots_with_readable_rows(figures):
    results = campaign_results({"graph": GRAPH, "uavs": UAVS}, runs=9)
    fig = draw(results, figures, metrics=["rmse"])["hist_rmse"]
    ax = panels(fig)["Leader"]
    assert not histogram_edges(ax)
    assert len([p for p in ax.patches if isinstance(p, PathPatch)]) == 8  # one box per point
    strips = [c for c in ax.collections if isinstance(c, PathCollection)]
    assert [len(c.get_offsets()) for c in strips] == [9] * 8
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels == [f"{g} graph, {n} UAVs" for g in ("line", "star") for n in (4, 8, 16, 32)]
    colours = {tuple(np.round(c.get_facecolor()[0][:3], 3)) for c in strips}
    assert len(colours) == 2  # coloured by graph family, the rows give the size
    assert not legend_texts(fig)


def random_sweep(points: int = 15, seed: int = 3) -> dict:
    """A random estimator.mu (log-uniform) and fault onset (uniform), as the campaign file's sampled axes."""
    rng = np.random.default_rng(seed)
    return {"mu": ("estimator.mu", np.exp(rng.uniform(np.log(0.3), np.log(5.0), points)).tolist()),
            "onset_F1": ("faults[1].onset", rng.uniform(5.0, 15.0, points).tolist())}


DAMAGE = ("disturbances.damage.scale", [0.25, 0.5])


def extent(artist, fig):
    """An artist's box on the drawn figure, in pixels."""
    return artist.get_window_extent(fig.canvas.get_renderer())


def box_rows(ax) -> int:
    return len([p for p in ax.patches if isinstance(p, PathPatch)])


def test_box_panels_grow_with_their_rows_and_keep_labels_and_title_inside_the_figure(figures):
    """30 box rows (a random sweep crossed with a grid) were packed into one fixed 2.3 in panel of a 3.5 in
    figure: labels cut off at the left, the title over the panel and the x label below the figure."""
    heights = {}
    for sampled in (4, 15):
        results = campaign_results({"damage_scale": DAMAGE}, runs=4, agents=("F1",), sampled=random_sweep(sampled))
        fig = draw(results, figures, metrics=["rmse"])["hist_rmse"]
        ax = panels(fig)["Follower 1"]
        assert box_rows(ax) == 2 * sampled
        fig.draw_without_rendering()  # the constrained layout, as when saved
        height = ax.get_position().height * fig.get_figheight()
        heights[sampled] = height
        assert height / (2 * sampled) >= 0.14  # inches per row: 8 pt labels clear of each other
        ticks = [t for t in ax.get_yticklabels() if t.get_text()]
        assert len(ticks) == 2 * sampled
        mu, onset = (results[name].values[0] for name in ("mu", "onset_F1"))  # 3 digits: readable
        digits = 3 if sampled == 4 else 4  # two of the 15 mu read 1.01
        assert ticks[0].get_text() == f"$\\mu$ = {mu:.{digits}g}, onset F1 = {onset:.3g} s, damage scale = 0.25"
        inside = fig.bbox.padded(0.5)
        for box in (*(extent(t, fig) for t in ticks), extent(ax.xaxis.label, fig), extent(fig._suptitle, fig),
                    ax.get_tightbbox(fig.canvas.get_renderer())):  # the panel with its ticks, labels and title
            assert inside.containsx(box.x0) and inside.containsx(box.x1)
            assert inside.containsy(box.y0) and inside.containsy(box.y1)
        title = extent(fig._suptitle, fig)
        assert title.y0 >= extent(ax.title, fig).y1 and title.y0 >= ax.get_window_extent().y1
        assert fig.get_figwidth() <= 7.0
    assert heights[15] > 2.5 * heights[4]


def disjoint(boxes) -> bool:
    """No two of the window extents overlap."""
    return not any(a.overlaps(b) for a, b in itertools.combinations(boxes, 2))


def shown_ticks(axis) -> list:
    return [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text()]


def test_box_rows_of_three_parameters_leave_the_panels_their_width_and_every_text_apart_and_inside(figures):
    """Three parameters' row labels (4.5 in) left two panels 0.5-1 in of a 7 in page: the x labels ran into
    each other, the log ticks read "1002000 5001000" and the 100 % note was cut at the right edge."""
    sampled = {"mu": ("estimator.mu", [0.468, 1.737, 0.4753, 0.9623, 1.537, 0.8193, 0.8806, 1.546, 0.6734,
                                       1.433, 0.4011, 0.6911]),
               "faults_1_amplitude": ("faults[1].amplitude", np.linspace(1.2, 2.9, 12).round(3).tolist())}
    static_max = ("disturbances.wind.static_max_range", [[-2.5, 2.5], [-10.0, 10.0]])
    results = campaign_results({"static_max": static_max}, runs=3, agents=("F1", "F3"), sampled=sampled)
    results["relative_mean_error_pct"].loc[{"agent": "F3"}] *= 300.0  # 90-2000 %: log axis, the note
    drawn = draw(results, figures, metrics=["rmse", "relative_mean_error_pct"])
    for name in ("hist_rmse", "hist_relative_mean_error_pct"):
        fig = drawn[name]
        fig.draw_without_rendering()
        axes = [panels(fig)[title] for title in ("Follower 1", "Follower 3")]
        for ax in axes:
            assert ax.get_position().width * fig.get_figwidth() >= 2.0  # the documented data width
            assert disjoint([extent(t, fig) for t in shown_ticks(ax.xaxis)])
        labels = [t.get_text() for t in shown_ticks(axes[0].yaxis)]
        # the values, named above them; the draws sorted by mu: 0.4011 with the 11th amplitude, 2.745, first
        assert labels[0] == "0.401; 2.75; [-2.5, 2.5]" and len(labels) == 24
        assert axes[0].get_ylabel().replace("\n", " ") == \
            f"{MU_LABEL}; faults 1 amplitude (model units); static max (m/s)"
        assert disjoint([extent(ax.xaxis.label, fig) for ax in axes])
        inside = fig.bbox
        texts_drawn = [fig._suptitle, axes[0].yaxis.label, *shown_ticks(axes[0].yaxis),
                       *(t for ax in axes for t in (ax.xaxis.label, ax.title, *ax.texts, *shown_ticks(ax.xaxis)))]
        for text in texts_drawn:
            box = extent(text, fig)
            assert inside.x0 <= box.x0 and box.x1 <= inside.x1 and inside.y0 <= box.y0 and box.y1 <= inside.y1, \
                text.get_text()
    (note,) = panels(drawn["hist_relative_mean_error_pct"])["Follower 3"].texts
    assert note.get_text().replace("\n", " ") == \
        "above 100 %: the error exceeds the fault's max |f| in the error window"  # no fault sizes kept


def test_log_ticks_are_thinned_where_their_labels_would_run_together():
    """Ticks at 1, 2 and 5 times powers of 10 over 2.5 decades of a 2 in axis: "1002000 5001000"."""
    from wingwatch.campaign.summary_layout import set_log_axis
    from wingwatch.plots import new_figure, style

    with style():
        for width, values in ((2.0, np.array([90.0, 9000.0])), (2.0, np.array([3.0, 900.0])),
                              (6.0, np.array([3.0, 900.0]))):
            fig = new_figure((width, 2.0))
            ax = fig.add_subplot()
            ax.plot(values, [0, 1])
            set_log_axis(ax, "x", values)
            fig.draw_without_rendering()
            ticks = shown_ticks(ax.xaxis)
            assert len(ticks) >= 3 and disjoint([extent(t, fig) for t in ticks])
        assert [t.get_text() for t in ticks] == ["5", "10", "20", "50", "100", "200", "500", "1000"]  # wide: 1-2-5 kept


def test_linear_ticks_of_a_narrow_spread_are_thinned_where_their_labels_would_run_together(figures):
    """formation_size, 2 runs a point: the leader's RMS errors, 0.0418-0.0435, were ticked every 0.00025 on the
    linear axis of the boxes: "0.041750.042000.04225..." in a 2.8 in panel; the histograms' axes alike."""
    from wingwatch.plots import PNG_DPI, lay_out, style

    uavs = ("topology.n_agents", [4, 8])
    for sweep, name in (({"graph": GRAPH, "uavs": uavs}, "boxes"), ({"graph": GRAPH}, "histograms")):
        results = campaign_results(sweep, runs=2, agents=("L", "F1", "F3"))
        drawn = np.array([[0.04197685, 0.04208219], [0.04177156, 0.04181085], [0.04252494, 0.04246812],
                          [0.04338283, 0.04350458]])[:results.sizes["point"]]  # the leader's, as the summary drew
        results["rmse"].values[:] = drawn[:, :, None, None]
        fig = draw(results, figures, metrics=["rmse"])["hist_rmse"]
        lay_out(fig, PNG_DPI)
        with style():  # as save_figure draws it: matplotlib reads the tick labels' size when it picks the ticks
            fig.draw_without_rendering()
            for ax in panels(fig).values():
                assert ax.get_xscale() == "linear"
                low, high = ax.get_xlim()
                ticks = [t for t in shown_ticks(ax.xaxis) if low <= t.get_position()[0] <= high]
                assert len(ticks) >= 3 and disjoint([extent(t, fig) for t in ticks]), \
                    (name, [t.get_text() for t in ticks])
        figures.clear()


def test_histogram_counts_are_ticked_at_whole_runs(figures):
    """A histogram whose bars hold one run each ticked its "runs" axis 0.0, 0.2, ..., 1.0."""
    results = campaign_results({"wind": WIND}, runs=3, agents=("F1",))
    results["rmse"].values[:] = np.array([0.1, 0.2, 0.4, 0.8, 1.6, 3.2]).reshape(results["rmse"].shape)
    fig = draw(results, figures, metrics=["rmse"])["hist_rmse"]
    fig.draw_without_rendering()
    (ax,) = panels(fig).values()
    ticks = [tick for tick in ax.get_yticks() if ax.get_ylim()[0] <= tick <= ax.get_ylim()[1]]
    assert ticks and all(float(tick).is_integer() for tick in ticks), ticks


def test_box_rows_stop_at_the_cap_and_the_title_says_how_many(figures, monkeypatch):
    import wingwatch.campaign.summary_figures as summary_figures

    monkeypatch.setattr(summary_figures, "MAX_BOX_ROWS", 12)  # where the distribution figure reads it
    results = campaign_results({"damage_scale": DAMAGE}, runs=3, agents=("F1",), sampled=random_sweep(10))
    fig = draw(results, figures, metrics=["rmse"])["hist_rmse"]
    ax = panels(fig)["Follower 1"]
    assert box_rows(ax) == 12 and len(ax.get_yticklabels()) == 12
    assert "(the first 12 of 20 sweep points)" in fig._suptitle.get_text().replace("\n", " ")
    assert fig.get_figheight() <= 12 * 0.16 + 0.8 + 0.5 + 1e-9


def test_box_rows_of_a_random_sweep_are_coloured_by_its_grid_axis(figures):
    """They were coloured by the first parameter, a random mu: 15 values over 8 colours meant nothing."""
    results = campaign_results({"damage_scale": DAMAGE}, runs=3, agents=("F1",), sampled=random_sweep(15))
    ax = panels(draw(results, figures, metrics=["rmse"])["hist_rmse"])["Follower 1"]
    strips = [c for c in ax.collections if isinstance(c, PathCollection)]
    colours = [tuple(np.round(c.get_facecolor()[0][:3], 3)) for c in strips]
    assert len(set(colours[:15])) == 1 and len(set(colours[15:])) == 1 and colours[0] != colours[15]


def test_the_figures_tell_random_axes_from_grid_ones_as_the_results_say_and_guess_only_where_they_do_not(figures):
    """Which axes were random was guessed from the values: draws of a few digits were ticked each as a grid's,
    and a grid of many digits was taken for draws."""
    look_like_a_grid, look_drawn = [0.75, 1.5, 2.25, 3.5], [0.123456, 0.654321, 1.234567]
    axis = sweep_axis("mu", "estimator.mu")
    for marked in (True, False):
        figures.clear()
        drawn = campaign_results({}, runs=2, agents=("F1",), sampled={"mu": ("estimator.mu", look_like_a_grid)},
                                 marked=marked)
        ticks = [t.get_text() for t in panels(draw(drawn, figures, metrics=["rmse"])["rmse_vs_mu"])[
            "Follower 1"].get_xticklabels()]
        assert (ticks != [axis.tick(v) for v in look_like_a_grid]) == marked, ticks  # unmarked: taken for a grid
        figures.clear()
        grid = campaign_results({"mu": ("estimator.mu", look_drawn)}, runs=2, agents=("F1",), marked=marked)
        ticks = [t.get_text() for t in panels(draw(grid, figures, metrics=["rmse"])["rmse_vs_mu"])[
            "Follower 1"].get_xticklabels()]
        assert (ticks == [axis.tick(v) for v in look_drawn]) == marked, ticks  # unmarked: taken for draws
    grid["mu"].attrs["sweep"] = "sampled"
    with pytest.raises(ScenarioError, match="sweep parameter mu: attribute sweep = 'sampled', expected 'random' or "
                                            "'grid'"):
        draw(grid, figures)


def test_random_integer_draws_that_repeat_do_not_group_the_boxes_the_grid_axis_does(figures):
    """Draws 1, 2, 1, 2 of a random integer axis grouped (coloured) the boxes, like a grid axis."""
    for marked in (True, False):
        figures.clear()
        results = campaign_results({"damage_scale": DAMAGE}, runs=3, agents=("F1",), marked=marked,
                                   sampled={"amplitude": ("faults[1].amplitude", [1, 2, 1, 2])})
        assert results["damage_scale"].values.tolist() == [0.25] * 4 + [0.5] * 4
        ax = panels(draw(results, figures, metrics=["rmse"])["hist_rmse"])["Follower 1"]
        colours = [tuple(np.round(c.get_facecolor()[0][:3], 3)) for c in ax.collections
                   if isinstance(c, PathCollection)]
        by_damage = colours[:4] == [colours[0]] * 4 and colours[4:] == [colours[4]] * 4 != colours[:4]
        by_draw = colours[0::2] == [colours[0]] * 4 and colours[1::2] == [colours[1]] * 4 != colours[0::2]
        assert (by_damage, by_draw) == ((True, False) if marked else (False, True))  # unmarked: the guess


def test_a_panel_without_values_says_why_and_partial_ones_name_the_points(figures):
    results = campaign_results({"wind": WIND})
    results["convergence_time"].loc[{"agent": "L"}] = np.nan
    drawn = draw(results, figures)
    hist = panels(drawn["hist_relative_mean_error_pct"])["Follower 2"]
    assert [" ".join(text.split()) for text in texts(hist)] == ["no value: no fault (max|f| = 0 in the error window)"]
    assert not hist.patches and not hist.lines
    assert not hist.get_legend_handles_labels()[0]
    assert texts(panels(drawn["relative_mean_error_pct_vs_wind"])["Follower 2"]) == texts(hist)
    assert texts(panels(drawn["hist_convergence_time"])["Leader"]) == ["no value: never converged"]
    ratio = panels(drawn["hist_disturbance_peak_ratio"])[""]
    assert [a.get_text() for a in ratio.texts] == ["without wind: no value (defined with wind only)"]


def test_relative_errors_far_above_100_percent_are_explained(figures):
    """The note was on the distribution only, not beside follower 3's 2000 % against wind; and it said "the fault
    is small" of the leader's 0.5 cos t too, which persists over the window (mean |f| 2/pi of its max 0.5): the
    estimate is poor there. F3's sizes are those of -2 exp(-0.2 t) over [25, 400) s (closed form), decayed."""
    results = campaign_results({"wind": WIND}, agents=("L", "F1", "F3"))
    results["relative_mean_error_pct"].loc[{"agent": ["L", "F3"]}] *= 5000.0
    sizes = {"L": (0.5, 1 / np.pi), "F1": (2.0, 2.0), "F3": (2 * np.exp(-5), 10 * (np.exp(-5) - np.exp(-80)) / 375)}
    for name, column in (("fault_scale", 0), ("fault_mean_abs", 1)):
        results[name] = xr.full_like(results["rmse"], np.nan)
        for agent, given in sizes.items():
            results[name].loc[{"agent": agent}] = given[column]
    drawn = draw(results, figures, metrics=["relative_mean_error_pct"])
    for name in ("hist_relative_mean_error_pct", "relative_mean_error_pct_vs_wind"):
        assert [" ".join(t.split()) for t in texts(panels(drawn[name])["Follower 3"])] == [
            "above 100 %: the fault is small in the error window (it has decayed: median mean |f| = 1.3 % of "
            "max|f| = 0.013)"]
        assert [" ".join(t.split()) for t in texts(panels(drawn[name])["Leader"])] == [
            "above 100 %: the error exceeds a fault that persists in the error window, a poor estimate (median "
            "mean |f| = 64 % of max|f| = 0.5)"]
        assert texts(panels(drawn[name])["Follower 1"]) == []


# --- against a parameter -------------------------------------------------------
def t_interval(values: np.ndarray) -> tuple[float, float]:
    values = values[np.isfinite(values)]
    return stats.t.interval(0.95, values.size - 1, loc=values.mean(), scale=stats.sem(values))


def test_a_categorical_parameter_has_markers_only_and_the_summary_confidence_intervals(figures):
    results = campaign_results({"wind": WIND, "estimator_mu": MU})
    fig = draw(results, figures, metrics=["rmse"])["rmse_vs_wind"]
    ax = panels(fig)["Follower 1"]
    series = errorbars(ax)
    assert [c.get_label() for c in series] == ["$\\mu$ = 1.2", "$\\mu$ = 2"]
    for container, mu in zip(series, MU[1]):
        assert container.lines[0].get_linestyle() == "None"
        for x, low, high in bar_ends(container):
            wind = bool(round(x))
            point = int(np.flatnonzero((results["wind"].values == wind) & (results["estimator_mu"].values == mu))[0])
            expected = t_interval(results["rmse"].isel(point=point).sel(agent="F1", fault="f1").values)
            np.testing.assert_allclose([low, high], expected, rtol=1e-10)
    assert [t.get_text() for t in ax.get_xticklabels()] == ["without wind", "with wind"]
    numeric = errorbars(panels(figures["rmse_vs_estimator_mu"])["Follower 1"])
    assert all(c.lines[0].get_linestyle() == "-" for c in numeric)  # a numeric parameter: a line per series


def test_equal_series_are_set_side_by_side_with_their_own_markers(figures):
    results = campaign_results({"graph": GRAPH, "uavs": UAVS}, agents=("F1",))
    results["convergence_time"][:] = 0.4
    fig = draw(results, figures, metrics=["convergence_time"])["convergence_time_vs_graph"]
    series = errorbars(panels(fig)["Follower 1"])
    xs = np.array([c.lines[0].get_xdata() for c in series])  # series x category
    assert len({c.lines[0].get_marker() for c in series}) == 4
    assert np.all(np.diff(xs, axis=0) > 0.05)  # dodged apart at each category
    assert np.all(np.abs(xs - np.round(xs)) < 0.5)  # and still at their category


def title_lines(fig) -> int:
    return fig._suptitle.get_text().count("\n") + 1


def scatters(ax) -> list[PathCollection]:
    return [c for c in ax.collections if isinstance(c, PathCollection)]


def test_against_a_grid_axis_a_random_sweep_is_one_scatter_at_the_true_x_coloured_by_a_random_parameter(figures):
    """Every random combination was its own series (15 of them, colours and markers repeating, no legend),
    offset by up to 0.06 from the grid values 0.25 and 0.5."""
    results = campaign_results({"damage_scale": DAMAGE}, runs=4, agents=("F1",), sampled=random_sweep(15))
    fig = draw(results, figures, metrics=["rmse"])["rmse_vs_damage_scale"]
    ax = panels(fig)["Follower 1"]
    (points,) = scatters(ax)
    np.testing.assert_array_equal(points.get_offsets()[:, 0], results["damage_scale"].values)  # at their x
    np.testing.assert_allclose(points.get_offsets()[:, 1],
                               summarize(results)["rmse"].sel(agent="F1", fault="f1", statistic="mean").values)
    np.testing.assert_array_equal(points.get_array(), results["mu"].values)  # coloured by mu
    (bars,) = errorbars(ax)  # the intervals, one container
    np.testing.assert_array_equal(bar_ends(bars)[:, 0], results["damage_scale"].values)
    colour_bars = [a for a in fig.axes if a is not ax and a.axison]
    assert [a.get_ylabel() for a in colour_bars] == [MU_LABEL]
    assert points.norm.vmin == min(results["mu"].values) and points.norm.vmax == max(results["mu"].values)
    assert not legend_texts(fig) and title_lines(fig) <= 2 and fig.get_figwidth() <= 7.0


def test_against_a_random_parameter_the_points_are_grouped_by_the_grid_axis_with_a_legend(figures):
    """The draws crossed with the grid put both groups at the same x: the second group's error bars hid the
    first's. The groups are set 2.5 % of the axis apart, as the title says."""
    results = campaign_results({"damage_scale": DAMAGE}, runs=4, agents=("F1",), sampled=random_sweep(15))
    drawn = draw(results, figures, metrics=["rmse"])
    for name in ("mu", "onset_F1"):
        fig = drawn[f"rmse_vs_{name}"]
        series = errorbars(panels(fig)["Follower 1"])
        assert legend_texts(fig) == ["damage scale = 0.25", "damage scale = 0.5"]
        assert len(series) == 2 and all(c.lines[0].get_linestyle() == "None" for c in series)  # no line
        values = results[name].values
        step = 0.025 * np.ptp(values)  # both axes linear
        for container, damage, side in zip(series, DAMAGE[1], (-1, 1)):
            at = results["damage_scale"].values == damage
            np.testing.assert_allclose(container.lines[0].get_xdata(), values[at] + side * step / 2, rtol=1e-12)
            np.testing.assert_allclose(bar_ends(container)[:, 0], values[at] + side * step / 2, rtol=1e-12)
        bars = [bar_ends(c)[:, 0] for c in series]
        assert np.all(bars[1] - bars[0] == pytest.approx(step))  # each draw's two bars side by side, not one
        assert "groups 2.5 % of the x axis apart" in fig._suptitle.get_text().replace("\n", " ")
        assert title_lines(fig) <= 2 and fig.get_figwidth() <= 7.0


def test_a_random_sweep_against_a_category_spreads_its_points_within_the_category(figures):
    results = campaign_results({"wind": WIND}, runs=3, agents=("F1", "F3"), sampled=random_sweep(12))
    drawn = draw(results, figures, metrics=["rmse"])
    fig = drawn["rmse_vs_wind"]
    for ax in (panels(fig)[title] for title in ("Follower 1", "Follower 3")):
        (points,) = scatters(ax)
        x = points.get_offsets()[:, 0]
        np.testing.assert_array_equal(np.round(x), results["wind"].values.astype(float))  # at their category
        assert np.all(np.abs(x - np.round(x)) <= 0.3 + 1e-12) and len(np.unique(x)) == x.size  # spread, not piled up
    assert len([a for a in fig.axes if a.get_ylabel() == MU_LABEL]) == 1  # one colour bar
    assert legend_texts(drawn["rmse_vs_mu"]) == ["without wind", "with wind"]


def test_one_random_parameter_is_on_an_ordinary_axis_and_its_points_without_value_are_counted(figures):
    """Six or eight random draws were each ticked with six digits ("1.054851.288991.47483"), and the points
    where no run succeeded were not mentioned."""
    draws = {"mu": ("estimator.mu", [0.948638, 1.05485, 1.28899, 1.47483, 0.701234, 2.39127, 3.07928, 4.32975])}
    results = campaign_results({}, runs=2, agents=("F1",), sampled=draws)
    failed = [5, 6, 7]
    results["status"][failed] = 1  # failed: no metric
    for name in ("rmse", "relative_mean_error_pct"):
        results[name][failed] = np.nan
    fig = draw(results, figures, metrics=["rmse"])["rmse_vs_mu"]
    ax = panels(fig)["Follower 1"]
    fig.draw_without_rendering()
    ticks = shown_ticks(ax.xaxis)
    assert disjoint([extent(t, fig) for t in ticks]) and len(ticks) >= 3
    assert not {t.get_text() for t in ticks} & {f"{v:g}" for v in draws["mu"][1]}  # no tick at a draw
    assert texts(ax) == ["3 of 8 points: no value (no run succeeded)"]
    grid = campaign_results({"estimator_mu": ("estimator.mu", [0.5, 1.2, 2.0])}, runs=2, agents=("F1",))
    figures.clear()
    ticked = panels(draw(grid, figures, metrics=["rmse"])["rmse_vs_estimator_mu"])["Follower 1"]
    assert [t.get_text() for t in ticked.get_xticklabels()] == ["0.5", "1.2", "2"]  # a grid: at its values


def test_versus_titles_take_two_lines_at_most(figures):
    """The title of a one-panel figure wrapped to four lines in its 3.5 in column."""
    for sweep, sampled in (({"damage_scale": DAMAGE}, random_sweep(15)), ({"wind": WIND, "estimator_mu": MU}, None),
                           ({"graph": GRAPH, "uavs": UAVS}, None)):
        for agents in (("F1",), ("L", "F1", "F2", "F3")):
            figures.clear()
            draw(campaign_results(sweep, runs=3, agents=agents, sampled=sampled), figures,
                 metrics=["relative_mean_abs_error_pct"])  # the longest description
            for name, fig in figures.items():
                if "_vs_" in name:
                    assert title_lines(fig) <= 2 and 3.5 <= fig.get_figwidth() <= 7.0, name
    figures.clear()
    one = draw(campaign_results({"wind": WIND}, runs=3, agents=("F1",)), figures, metrics=["rmse"])["rmse_vs_wind"]
    assert "against wind" in one._suptitle.get_text() and one.get_figwidth() <= 5.25  # where 1.5 columns hold it


def test_a_versus_figure_with_values_at_one_parameter_value_only_is_not_written(figures):
    results = campaign_results({"wind": WIND})
    written = write_summary_figures(results, summarize(results), "unused")
    names = {p.name for p in written}
    assert "hist_disturbance_peak_ratio.png" in names and "rmse_vs_wind.png" in names
    assert not any(name.startswith("disturbance_") and "_vs_" in name for name in names)
    crossed = campaign_results({"wind": WIND, "estimator_mu": MU})
    write_summary_figures(crossed, summarize(crossed), "unused")
    ratio = panels(figures["disturbance_peak_ratio_vs_estimator_mu"])[""]  # with wind at both mu: drawn
    assert [a.get_text() for a in ratio.texts] == ["without wind: no value (defined with wind only)"]


# --- the paper's values ----------------------------------------------------------
def test_a_paper_study_shows_the_papers_values(figures):
    results = campaign_results({"wind": WIND})
    drawn = draw(results, figures)
    hist = panels(drawn["hist_relative_mean_error_pct"])["Follower 1"]
    lines = {line.get_label(): line for line in hist.lines}
    for wind, colour in ((False, wingwatch.plots.CASE_COLOURS[0]), (True, wingwatch.plots.CASE_COLOURS[1])):
        line = lines[f"Shen et al. (2021), Fig. 16, {'with' if wind else 'without'} wind: "
                     f"{PAPER_FAULT_ERROR_PCT[wind]:g} %"]
        assert list(line.get_xdata()) == [PAPER_FAULT_ERROR_PCT[wind]] * 2 and line.get_color() == colour
    assert not panels(drawn["hist_relative_mean_error_pct"])["Leader"].lines
    versus = panels(drawn["relative_mean_error_pct_vs_wind"])["Follower 1"]
    marks = [line for line in versus.lines if line.get_label() == "Shen et al. (2021), Fig. 16"]
    assert [(m.get_xdata()[0], m.get_ydata()[0]) for m in marks] == [(0.0, 0.26), (1.0, 0.51)]
    ratio = panels(drawn["hist_disturbance_peak_ratio"])[""]
    assert [line.get_xdata()[0] for line in ratio.lines] == [PAPER_DISTURBANCE_RATIO]
    rows = paper_campaign_rows(summarize(results))  # the same numbers as the comparison table
    assert [row.paper for row in rows] == ["0.26 %", "0.51 %", "up to 60.99"]


def test_other_campaigns_show_no_paper_values(figures):
    drawn = draw(campaign_results({"wind": WIND, "estimator_mu": MU}), figures)
    assert not any("Shen" in text for fig in drawn.values() for text in legend_texts(fig))


def test_summary_panels_follow_the_formation_order_and_stop_at_twelve_agents():
    """Agents come sorted as text from a campaign (F10 before F2): panels put the leader first, then the
    followers by number, twelve at most, and the title says how many are left out."""
    from wingwatch.campaign.summary_sweep import agents_left_out_note, panel_agents

    labels = sorted(["L"] + [f"F{k}" for k in range(1, 20)])
    var = xr.DataArray(np.zeros((1, 20)), dims=("point", "agent"), coords={"agent": labels})
    assert panel_agents(var) == ["L"] + [f"F{k}" for k in range(1, 12)]
    assert agents_left_out_note(var) == " (12 of 20 UAVs; choose them with [metrics] agents)"
    assert agents_left_out_note(var.isel(agent=slice(0, 5))) == ""


def test_a_matrix_valued_sweep_is_ticked_by_its_place_in_the_sweep():
    """A sweep of a 4 x 4 model.A wrote each matrix as a tick: the texts ran over every panel."""
    from wingwatch.campaign.summary import sweep_axis
    from wingwatch.campaign.summary_figures import MAX_TICK_CHARACTERS, parameter_positions
    from wingwatch.campaign.summary_sweep import SweptParameter

    a1, a2 = np.eye(4).tolist(), (2 * np.eye(4)).tolist()
    parameter = SweptParameter("A", sweep_axis("A", "model.A"), [a1, a2, a1])
    positions, ticks = parameter_positions(parameter)
    assert positions.tolist() == [0.0, 1.0, 0.0] and ticks == ["value 1", "value 2"]
    short = SweptParameter("graph", sweep_axis("graph", "topology.family"), ["line", "star"])
    assert parameter_positions(short)[1] == ["line", "star"] and max(map(len, ["line", "star"])) <= MAX_TICK_CHARACTERS


def test_points_with_x_values_of_their_own_are_drawn_at_them_shared_ones_side_by_side():
    """A randomly sampled parameter gives every point its own x; the series were shifted sideways anyway,
    drawing a point at 0.2102 visibly left of it. Points that share an x are still set apart, by 8 % of the
    closest values' spacing between two series."""
    from wingwatch.campaign.summary_figures import VersusSweep, dodged_positions, group_step
    from wingwatch.campaign.summary_sweep import SweptParameter

    axis = sweep_axis("mu", "estimator.mu")
    sampled = SweptParameter("mu", axis, [0.2102, 2.26139, 3.98013], random=True)
    assert group_step(VersusSweep({"a": [0], "b": [1], "c": [2]}), sampled) == 0.0
    grid = SweptParameter("mu", axis, [1.0, 2.0, 1.0, 3.0])  # two series over shared values, spacing 1 of a span 2
    step = group_step(VersusSweep({"a": [0, 1], "b": [2, 3]}), grid)
    assert step == pytest.approx(0.08 * 1.0 / 2.0)
    u = np.array(grid.values)
    left, right = dodged_positions(u[:2], 0, 2, None, step * 2.0), dodged_positions(u[2:], 1, 2, None, step * 2.0)
    np.testing.assert_allclose(left, u[:2] - 0.04)  # each half the step off its value
    np.testing.assert_allclose(right, u[2:] + 0.04)
    np.testing.assert_allclose(dodged_positions(np.log10(u[:2]), 0, 2, 10, 0.0), u[:2])  # no step: at the values


def test_series_of_random_draws_crossed_with_a_grid_say_they_are_set_apart_and_by_how_much(figures):
    """mc2: three draws of f1_amp crossed with two grid values, one series per grid value; the draw at 1.29 was
    drawn at 1.26 and 1.32 and the title did not say so. It says the step, the shift measured on the figure."""
    draws = [2.02, 2.9, 1.29]
    results = campaign_results({"damage_scale": DAMAGE}, runs=4, agents=("F1",),
                               sampled={"f1_amp": ("faults[1].amplitude", draws)})
    fig = draw(results, figures, metrics=["rmse"])["rmse_vs_f1_amp"]
    fraction = 0.08 * (2.02 - 1.29) / (2.9 - 1.29)  # 8 % of the closest draws' spacing, over the axis span
    assert f"groups {100 * fraction:.2g} % of the x axis apart" in fig._suptitle.get_text().replace("\n", " ")
    left, right = (container.lines[0].get_xdata() for container in errorbars(panels(fig)["Follower 1"]))
    np.testing.assert_allclose(right - left, fraction * (2.9 - 1.29), rtol=1e-12)
    np.testing.assert_allclose((left + right) / 2, sorted(draws), rtol=1e-12)  # centred on the true draws


def test_box_rows_list_a_random_axis_s_draws_sorted_within_each_grid_value(figures):
    """mc2's hist_rmse listed the draws as drawn, 2.02, 2.9, 1.29; each row still shows its own point's runs."""
    draws = [2.02, 2.9, 1.29]
    results = campaign_results({"damage_scale": DAMAGE}, runs=4, agents=("F1",),
                               sampled={"f1_amp": ("faults[1].amplitude", draws)})
    ax = panels(draw(results, figures, metrics=["rmse"])["hist_rmse"])["Follower 1"]
    top_down = [(row, text.get_text()) for row, text in sorted(zip(ax.get_yticks(), ax.get_yticklabels()),
                                                               key=lambda pair: -pair[0])]
    read = [(float(re.search(r"f1 amp = ([\d.]+)", text)[1]), float(re.search(r"damage scale = ([\d.]+)", text)[1]))
            for _, text in top_down]
    assert read == [(amp, scale) for scale in DAMAGE[1] for amp in sorted(draws)]
    rmse = results["rmse"].sel(agent="F1", fault="f1").values
    for (row, _), (amp, scale) in zip(top_down, read):
        point = int(np.flatnonzero((results["f1_amp"].values == amp) & (results["damage_scale"].values == scale))[0])
        dots = np.vstack([c.get_offsets() for c in ax.collections if isinstance(c, PathCollection)])
        at_row = np.sort(dots[np.abs(dots[:, 1] - row) < 0.3, 0])
        np.testing.assert_array_equal(at_row, np.sort(rmse[point]))  # the row's dots are its point's runs


def test_a_panel_without_any_value_counts_its_points_per_reason_within_its_width(figures):
    """An empty panel named every point with its reason (two reasons: all the labels of c2's 8 points); the text,
    wrapped to the figure's width, ran over the panels and constrained layout collapsed the axes ("warning:
    constrained_layout not applied because axes sizes collapsed to zero")."""
    import warnings

    results = campaign_results({"graph": GRAPH, "uavs": UAVS}, runs=2, agents=("L", "F1", "F2", "F3"))
    results["rmse"].loc[{"agent": "F2"}] = np.nan  # no finite value at any point
    failed = np.arange(8) >= 4  # and no run succeeded at the star's 4 points
    results["status"][failed] = 1
    results["rmse"][failed] = np.nan
    for sweep in ("rmse_vs_uavs", "hist_rmse"):
        figures.clear()
        fig = draw(results, figures, metrics=["rmse"])[sweep]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fig.draw_without_rendering()  # the constrained layout, as when saved
        assert not [str(w.message) for w in caught if "constrained_layout" in str(w.message)], sweep
        ax = panels(fig)["Follower 2"]
        (text,) = ax.texts
        assert " ".join(text.get_text().split()) == ("4 of 8 points: no value (no finite value) 4 of 8 points: no "
                                                     "value (no run succeeded)")
        inside, box = ax.get_window_extent(), text.get_window_extent()
        assert inside.x0 <= box.x0 and box.x1 <= inside.x1, sweep


def test_column_figures_keep_every_panel_a_column_wide_with_7_pt_text(tmp_path, figures):
    """Four agents' panels in a page were 2 x 2; in a column, one above another, no text below 7 pt, and a pair
    of cases without / with wind in the case colours of Figs. 13 and 16, not F1's blue and F2's orange."""
    import matplotlib.text

    results = campaign_results({"wind": WIND})
    with wingwatch.plots.figure_settings(size="column", dpi=400, titles=False):
        draw(results, figures, metrics=["rmse"])
        written = wingwatch.plots.save_figure(figures["hist_rmse"], tmp_path, "hist_rmse")
    for name, fig in figures.items():
        assert fig.get_figwidth() == 3.5, name
        assert len({ax.get_position().x0 for ax in fig.get_axes() if ax.axison}) == 1, name
        sizes = [text.get_fontsize() for text in fig.findobj(matplotlib.text.Text) if text.get_text()]
        assert min(sizes) >= 7.0, name
        assert fig.get_suptitle() == ""
    hist = figures["hist_rmse"].get_axes()[0]
    assert [patch.get_edgecolor()[:3] for patch in hist.patches[:1]] == [(0.0, 0.0, 0.0)]  # without wind: black
    with Image.open(tmp_path / "hist_rmse.png") as image:
        assert image.size[0] == pytest.approx(3.5 * 400, abs=2)
    assert (tmp_path / "hist_rmse.txt").read_text(encoding="utf-8").startswith("Distribution of the RMS")
    assert [p.suffix for p in written] == [".png", ".pdf", ".txt"]


@pytest.mark.parametrize("quiet", [[], ["-q"]])
def test_campaign_summarize_records_the_figures_it_wrote_as_run_does(tmp_path, monkeypatch, quiet):
    """`wingwatch campaign summarize` writes figures/figures.json (cli_figures.write_recorded, as `run`): it lists
    exactly the figure files the command wrote, those in the directory but a file of the user's; a figure with no
    value anywhere (hist_convergence_time: only in a failed run) is neither written nor listed, and said so, also
    under --quiet (which hid it). The figures an earlier summary recorded are removed first, as a run removes its
    own, and the user's file is kept."""
    from typer.testing import CliRunner

    import wingwatch.campaign
    from wingwatch.cli import app
    from wingwatch.cli_figures import FIGURE_RECORD

    results = campaign_results({"wind": WIND}, agents=("F1",))[["status", "error_type", "error_message", "rmse",
                                                                "convergence_time"]]
    results["convergence_time"][:] = np.nan
    results["convergence_time"][0, 0] = 0.45
    results["status"][0, 0] = 1  # failed: its value is not drawn
    monkeypatch.setattr(wingwatch.campaign, "load_campaign_results", lambda directory: results)
    out = tmp_path / "summary"
    folder = out / "figures"
    folder.mkdir(parents=True)
    for name in ("hist_old_metric.png", "my_sketch.png"):  # an earlier summary's figure, and the user's
        (folder / name).write_bytes(b"figure")
    (folder / FIGURE_RECORD).write_text(json.dumps({"written_by": "wingwatch", "files": ["hist_old_metric.png"]}))
    shown = CliRunner().invoke(app, ["campaign", "summarize", str(tmp_path), "--out", str(out), *quiet])
    assert shown.exit_code == 0, shown.output
    assert "note: removed 2 files of an earlier run (figures)" in " ".join(shown.output.split())  # with its record
    record = json.loads((folder / FIGURE_RECORD).read_text(encoding="utf-8"))
    listing = sorted(path.name for path in folder.iterdir() if path.name not in (FIGURE_RECORD, "my_sketch.png"))
    assert (folder / "my_sketch.png").read_bytes() == b"figure"
    assert record == {"written_by": "wingwatch", "files": listing}
    assert listing == ["hist_rmse.pdf", "hist_rmse.png", "rmse_vs_wind.pdf", "rmse_vs_wind.png"]
    assert "figures not written, as no panel of theirs draws data: hist_convergence_time" in " ".join(
        shown.output.split())
    assert ("runs ok" in shown.output) is not quiet and ("statistics over runs" in shown.output) is not quiet
