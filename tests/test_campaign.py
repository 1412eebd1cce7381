"""Campaigns on a real LocalCluster: reproducibility, resume, failures, bad input, statistics."""

import contextlib
import functools
import itertools
import json
import os
import re
import shlex
import sys
import threading
import time
import tomllib
import warnings
from collections import Counter
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
import xarray as xr
from scipy import stats
from typer.testing import CliRunner
from _scenario_texts import shortened_text
from _detection_definitions import detection_by_hand

from wingwatch.campaign import load_campaign, load_campaign_results, parse_campaign, plan_campaign, run_campaign
from wingwatch.campaign.batch import _simulate, run_batch
from wingwatch.campaign.cluster import local_cluster
from wingwatch.campaign.plan import Batch, FailingPointWarning, point_message, set_field
from wingwatch.campaign.store import CampaignStore, STATUS_FAILED, STATUS_MISSING, STATUS_OK, campaign_warnings
from wingwatch.campaign.summary import paper_campaign_rows, seeds_reaching, summarize, write_summary_figures
from wingwatch.cli import app
from wingwatch.machine import available_cores
from wingwatch.errors import ScenarioError, SimulationError
from wingwatch.results import CONVENTIONS, COORDINATE_ATTRS
from wingwatch.metrics import disturbance_ratio, fault_estimation_metrics
from wingwatch.scenario import (Scenario, SimulationSection, SinusoidFault, WindSection, builtin_scenario_path,
                                load_scenario)
from wingwatch.timing import ShortRunWarning

cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import this test module
runner = CliRunner()


def summary_csv_rows(folder: Path) -> list[dict[str, str]]:
    """The rows of ``folder``/summary.csv as the csv module reads them: a dict per row, of texts by column."""
    import csv

    with (folder / "summary.csv").open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))

CAMPAIGN = """
name = "small"
scenario = "short.toml"
runs = 5
[[sweep]]
path = "disturbances.wind.enabled"
name = "wind"
values = [false, true]
[[sweep]]
path = "estimator.mu"
values = [1.2, 2.0]
[trajectories]
keep = true
every = 1.0
variables = ["d", "wind_speed", "f_hat"]
"""


@pytest.fixture(scope="module")
def cluster():
    """One LocalCluster with two worker processes for the whole module."""
    with local_cluster(2) as local:
        yield local


@pytest.fixture(scope="module")
def campaign_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("campaign")
    text = shortened_text("paper_wind", 30.0)
    (folder / "short.toml").write_text(text)
    (folder / "small.toml").write_text(CAMPAIGN)
    return folder


def said(result) -> str:
    """A command's output on one line (the console wraps long messages)."""
    return " ".join(result.output.split())


def write_campaign(folder: Path, text: str, name: str = "variant.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def reference_dir(campaign_dir, tmp_path_factory):
    """The output directory of the small campaign on an embedded one-worker cluster, batches of 3."""
    out = tmp_path_factory.mktemp("reference")
    report = run_campaign(load_campaign(campaign_dir / "small.toml"), out, workers=1, batch_size=3)
    assert report.workers == 1 and report.runs_done == 20 and report.runs_failed == 0
    return out


@pytest.fixture(scope="module")
def reference(reference_dir):
    """The small campaign's results with its trajectories."""
    return load_campaign_results(reference_dir, trajectories=True)


def test_the_kept_trajectories_are_loaded_only_when_asked_for(reference_dir, reference):
    """CAMPAIGN keeps d, wind_speed and f_hat every 1 s of its 30 s: trajectories=True adds them, the default
    leaves them out."""
    plain = load_campaign_results(reference_dir)
    assert {"traj_d", "traj_wind_speed", "traj_f_hat"} <= set(reference.data_vars)
    assert not [name for name in plain.variables if str(name).startswith("traj_")]
    assert reference["traj_f_hat"].dims == ("point", "run", "traj_time", "agent", "fault")
    assert reference["traj_time"][0] == 0.0 and np.allclose(np.diff(reference["traj_time"]), 1.0)
    kept = [name for name in reference.data_vars if not str(name).startswith("traj_")]
    assert sorted(plain.data_vars) == sorted(kept)
    xr.testing.assert_identical(plain[kept], reference[kept])


# --- reproducibility --------------------------------------------------------
@pytest.mark.parametrize("batch_size", [2, 7])
def test_two_workers_and_any_batch_size_give_identical_results(reference, campaign_dir, cluster, tmp_path,
                                                               batch_size):
    report = run_campaign(load_campaign(campaign_dir / "small.toml"), tmp_path, scheduler=cluster.scheduler_address,
                          batch_size=batch_size)
    assert report.workers == 2 and report.batch_size == batch_size
    xr.testing.assert_identical(load_campaign_results(tmp_path, trajectories=True), reference)
    assert (reference["status"] == STATUS_OK).all()
    assert np.isfinite(reference["rmse"]).all()


def test_run_metrics_equal_a_direct_single_run(reference, campaign_dir):
    """Run 3 of point (wind, mu = 2.0) is the same simulation as the scenario's run index 3 alone."""
    scenario = load_scenario(campaign_dir / "short.toml").with_overrides(estimator={"mu": 2.0})
    ds = scenario.build().run(np.array([3]))
    direct = fault_estimation_metrics(ds)
    point = int(np.flatnonzero((reference["wind"].values == 1) & (reference["estimator_mu"].values == 2.0))[0])
    stored = reference.isel(point=point).sel(run=3)
    for agent in ("L", "F1", "F3"):
        for name in ("rmse", "relative_mean_error_pct", "convergence_time"):
            np.testing.assert_equal(stored[name].sel(agent=agent, fault="f1").item(), direct[agent]["f1"][name])


def test_common_random_numbers_and_disturbance_ratio(reference, campaign_dir):
    """Without wind, run r sees the same damage as with wind; the stored ratio is metrics.disturbance_ratio."""
    still = reference.isel(point=int(np.flatnonzero(reference["point_label"] == "wind=False, estimator_mu=1.2")[0]))
    windy = reference.isel(point=int(np.flatnonzero(reference["point_label"] == "wind=True, estimator_mu=1.2")[0]))
    np.testing.assert_allclose(still["traj_d"].values[..., 0], windy["traj_d"].values[..., 0]
                               - windy["traj_wind_speed"].values, atol=1e-12)
    base = load_scenario(campaign_dir / "short.toml")
    with_wind = base.build().run(np.array([4]))
    without = base.with_overrides(disturbances={"damage": base.disturbances.damage.model_dump(),
                                                "wind": {"enabled": False}}).build().run(np.array([4]))
    expected = disturbance_ratio(without, with_wind)
    assert windy["disturbance_pointwise_max_ratio"].sel(run=4).item() == pytest.approx(
        expected["pointwise_max_ratio"], rel=1e-12)
    assert windy["disturbance_peak_ratio"].sel(run=4).item() == pytest.approx(expected["peak_ratio"], rel=1e-12)
    assert np.isnan(still["disturbance_peak_ratio"]).all()


# --- interruption and resume ------------------------------------------------
class Interrupt:
    def __init__(self, after: int) -> None:
        self.after, self.seen = after, 0

    def __call__(self, batch, result) -> None:
        self.seen += 1
        if self.seen == self.after:
            raise KeyboardInterrupt


def test_interrupted_then_resumed_equals_uninterrupted(reference, campaign_dir, cluster, tmp_path):
    campaign = load_campaign(campaign_dir / "small.toml")
    with pytest.raises(KeyboardInterrupt):
        run_campaign(campaign, tmp_path, scheduler=cluster.scheduler_address, batch_size=2, on_batch=Interrupt(3))
    partial = load_campaign_results(tmp_path)
    written = CampaignStore(tmp_path).batch_files()
    saved = sum(len(runs) for _, runs, _ in written)
    assert len(written) == 3 and int((partial["status"] == STATUS_OK).sum()) == saved
    assert int((partial["status"] == STATUS_MISSING).sum()) == 20 - saved
    with pytest.raises(ScenarioError, match="--resume"):
        run_campaign(campaign, tmp_path, scheduler=cluster.scheduler_address)
    report = run_campaign(campaign, tmp_path, scheduler=cluster.scheduler_address, batch_size=4, resume=True)
    assert report.runs_skipped == saved and report.runs_done == 20 - saved
    xr.testing.assert_identical(load_campaign_results(tmp_path, trajectories=True), reference)


def test_resume_runs_again_the_runs_of_a_batch_file_that_cannot_be_read(reference, campaign_dir, cluster, tmp_path):
    campaign = load_campaign(campaign_dir / "small.toml")
    run_campaign(campaign, tmp_path, scheduler=cluster.scheduler_address, batch_size=2)
    cut = tmp_path / "batches" / "p0001_r0000002-0000003.nc"
    cut.write_bytes(cut.read_bytes()[:1000])  # a copy cut short
    report = run_campaign(campaign, tmp_path, scheduler=cluster.scheduler_address, batch_size=2, resume=True)
    assert report.runs_skipped == 18 and report.runs_done == 2
    (unreadable,) = [w for w in report.check_warnings if w.category == "RuntimeWarning"]
    assert re.search("p0001_r0000002-0000003.nc cannot be read .*HDF error.*run again", unreadable.message)
    assert (tmp_path / "batches" / "p0001_r0000002-0000003.nc.unreadable").stat().st_size == 1000
    xr.testing.assert_identical(load_campaign_results(tmp_path, trajectories=True), reference)


def test_two_batch_files_holding_the_same_run_are_refused_naming_both(campaign_dir, tmp_path):
    plan = plan_campaign(load_campaign(campaign_dir / "small.toml"))
    store = CampaignStore(tmp_path)
    store.prepare(plan, resume=False)
    for runs in ([0, 1, 2], [2, 3], [4]):  # the first two both hold run 2 of point 0
        batch = Batch(0, np.array(runs))
        status = xr.DataArray(np.zeros(len(runs), dtype=np.int8), coords={"run": batch.runs})
        store.write_batch(batch, xr.Dataset({"status": status}, attrs={"fingerprint": plan.points[0].fingerprint}))
    result = runner.invoke(app, ["campaign", "summarize", str(tmp_path), "--no-figures"])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "p0000_r0000000-0000002.nc and p0000_r0000002-0000003.nc in" in said(result)
    assert "both hold run 2 of sweep point 0" in said(result)
    with pytest.raises(SimulationError, match="both hold run 2"):  # resuming refuses them too
        store.finished()


def _plan(campaign_dir, text: str):
    """The plan of the campaign file ``text`` (its scenario file in ``campaign_dir``)."""
    return plan_campaign(parse_campaign(tomllib.loads(text), source_text=text, source_dir=campaign_dir))


def _stored_campaign(campaign_dir, folder: Path, batches=((0, [0, 1, 2]), (0, [3, 4])), text: str = CAMPAIGN):
    """The manifest of the campaign file ``text`` (default: the small campaign) and tiny batch files (status only),
    without simulating."""
    plan = _plan(campaign_dir, text)
    store = CampaignStore(folder)
    store.prepare(plan, resume=False)
    for point, runs in batches:
        batch = Batch(point, np.array(runs))
        status = xr.DataArray(np.zeros(len(runs), dtype=np.int8), coords={"run": batch.runs})
        store.write_batch(batch, xr.Dataset({"status": status},
                                            attrs={"fingerprint": plan.points[point].fingerprint}))
    return plan, store


def _stored_by_run_batch(campaign_dir, folder: Path, text: str, batch_size: int = 1):
    """The campaign ``text`` stored in ``folder`` with its points' set-ups, and each batch computed by run_batch
    here, without a cluster; its plan."""
    from wingwatch.campaign.execute import _task

    from wingwatch.campaign.plan import check_points

    plan = _plan(campaign_dir, text)
    store = CampaignStore(folder)
    store.prepare(plan, resume=False, setups=check_points(plan, setups_for={point.index for point in plan.points}))
    for batch in plan.batches(batch_size):
        store.write_batch(batch, run_batch(_task(plan, batch)))
    return plan


@pytest.mark.parametrize("damage, named", [
    (lambda m: {"format": m["format"]}, "no field 'name'"),
    (lambda m: m["points"][1].pop("fingerprint") and None, "points[1]: no field 'fingerprint'"),
    (lambda m: m.update(runs="abc"), "'runs' is str, not list"),
    (lambda m: m.update(runs=[0, "1"]), "'runs' must be a list of integer run indices"),
    (lambda m: m.update(format="something-else/9"), "format 'something-else/9', expected 'wingwatch-campaign/1'"),
    (lambda m: [], "a JSON object expected, got list"),
])
def test_a_damaged_manifest_is_refused_naming_the_file_and_the_problem(campaign_dir, tmp_path, damage, named):
    plan, store = _stored_campaign(campaign_dir, tmp_path)
    manifest = json.loads(store.manifest_path.read_text())
    changed = damage(manifest)
    store.manifest_path.write_text(json.dumps(manifest if changed is None else changed))
    expected = f"{store.manifest_path} is not a valid campaign manifest: {named}"
    result = runner.invoke(app, ["campaign", "summarize", str(tmp_path), "--no-figures"])
    assert result.exit_code == 2 and "Traceback" not in result.output and expected in said(result), result.output
    for reading in (lambda: load_campaign_results(tmp_path), lambda: store.check(plan, resume=True)):
        with pytest.raises(ScenarioError, match=re.escape(expected)):
            reading()


def test_a_batch_file_holding_other_runs_than_its_name_says_is_refused_naming_it(campaign_dir, tmp_path):
    _, store = _stored_campaign(campaign_dir, tmp_path, [(0, [0, 1, 2, 3, 4])])
    (store.batch_dir / "p0000_r0000009-0000009.nc").write_bytes(
        (store.batch_dir / "p0000_r0000000-0000004.nc").read_bytes())  # a copy renamed: runs 0-4 again
    result = runner.invoke(app, ["campaign", "summarize", str(tmp_path), "--no-figures"])
    assert result.exit_code == 2 and "Traceback" not in result.output, result.output
    assert "p0000_r0000009-0000009.nc holds runs 0-4 of sweep point 0, not those its name says (run 9 of " \
        "point 0)" in said(result)
    with pytest.raises(SimulationError, match="r0000009-0000009.nc holds runs 0-4"):
        load_campaign_results(tmp_path)


def test_resume_refuses_a_changed_campaign(campaign_dir, cluster, tmp_path):
    run_campaign(load_campaign(write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 1"), "one.toml")),
                 tmp_path, scheduler=cluster.scheduler_address)
    changed = write_campaign(campaign_dir, CAMPAIGN.replace("[1.2, 2.0]", "[1.2, 3.0]"), "changed.toml")
    with pytest.raises(ScenarioError, match="differs from the one stored"):
        run_campaign(load_campaign(changed), tmp_path, scheduler=cluster.scheduler_address, resume=True)



def test_resume_with_more_runs_extends_the_campaign(reference, campaign_dir, cluster, tmp_path):
    one = load_campaign(write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 1"), "one.toml"))
    run_campaign(one, tmp_path, scheduler=cluster.scheduler_address)
    two = load_campaign(write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 2"), "two.toml"))
    report = run_campaign(two, tmp_path, scheduler=cluster.scheduler_address, resume=True)
    assert report.runs_total == 8 and report.runs_skipped == 4 and report.runs_done == 4
    extended = load_campaign_results(tmp_path, trajectories=True)
    assert extended.attrs["campaign_file"] == CAMPAIGN.replace("runs = 5", "runs = 2")  # the campaign file resumed
    assert extended.attrs["run_indices"] == "0-1"
    # the runs are the same; the attributes that say which campaign file and runs differ
    xr.testing.assert_identical(_without_attrs(extended, "campaign_file", "run_indices"),
                                _without_attrs(reference.isel(run=[0, 1]), "campaign_file", "run_indices"))


def _without_attrs(ds: xr.Dataset, *names: str) -> xr.Dataset:
    """``ds`` without the global attributes ``names`` (its variables' kept)."""
    ds = ds.copy()
    ds.attrs = {key: value for key, value in ds.attrs.items() if key not in names}
    return ds


@pytest.mark.parametrize("change,told", [
    ("runs = 2", "asks for runs = 2 (runs 0-1), but the campaign stored there has 5 runs per point (runs 0-4), and "
                 "runs 2-4 would be dropped from it; keep runs >= 5 to finish or extend it"),
    ("runs = 5\nfirst_run = 2", "asks for runs = 5 (runs 2-6), but the campaign stored there has 5 runs per point "
                                 "(runs 0-4), and runs 0-1 would be dropped from it; keep runs >= 5 and first_run = 0"),
], ids=["fewer runs", "later first run"])
def test_resume_refuses_a_campaign_without_some_of_the_stored_runs_before_writing_anything(campaign_dir, tmp_path,
                                                                                          change, told):
    store = CampaignStore(tmp_path)
    store.prepare(plan_campaign(load_campaign(campaign_dir / "small.toml")), resume=False)  # 5 runs, none done yet
    manifest = store.manifest_path.read_text()
    fewer = write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", change), "fewer.toml")
    result = runner.invoke(app, ["campaign", "run", str(fewer), "--out", str(tmp_path), "--resume", "--quiet"])
    assert result.exit_code == 2, result.output
    assert told in said(result) and "or use another output directory" in said(result)
    assert "Traceback" not in result.output
    assert store.manifest_path.read_text() == manifest and not any(store.batch_dir.iterdir())


def test_the_runs_option_runs_the_first_n_runs_of_the_file_s_campaign_and_extends_it_on_resume(
        campaign_dir, reference, tmp_path):
    """`campaign run small.toml --runs 1`, then `--runs 2 --resume`: the runs are runs 0 and 1 of the file's
    5-run campaign (the reference), equal to them; the resume says it extends the campaign, and the stored
    campaign file says runs = 2 and that --runs set it."""
    command = ["campaign", "run", str(campaign_dir / "small.toml"), "--out", str(tmp_path), "--workers", "1"]
    first = runner.invoke(app, command + ["--runs", "1", "--quiet"])
    assert first.exit_code == 0, first.output
    assert load_campaign_results(tmp_path).sizes["run"] == 1
    extended = runner.invoke(app, command + ["--runs", "2", "--resume"])
    assert extended.exit_code == 0, extended.output
    assert (f"note: --runs 2 extends the campaign in {tmp_path} from 1 to 2 runs per sweep point; to finish it as "
            "it was, give --runs 1") in said(extended)
    assert "4 runs in" in said(extended) and "; 4 already done;" in said(extended)
    results = load_campaign_results(tmp_path, trajectories=True)
    assert results.sizes["run"] == 2 and results["run"].values.tolist() == [0, 1]
    assert results.attrs["campaign_file"] == CAMPAIGN.replace("runs = 5", "runs = 2  # --runs 2; the file: runs = 5")
    xr.testing.assert_identical(_without_attrs(results, "campaign_file", "run_indices"),
                                _without_attrs(reference.isel(run=[0, 1]), "campaign_file", "run_indices"))


def test_resume_with_fewer_runs_than_stored_is_refused_naming_the_runs_option(campaign_dir, tmp_path):
    """A campaign of --runs 3 resumed with --runs 2 would drop run 2: refused, naming --runs and what to give."""
    store = CampaignStore(tmp_path)
    store.prepare(plan_campaign(load_campaign(campaign_dir / "small.toml").with_runs(3)), resume=False)
    manifest = store.manifest_path.read_text()
    result = runner.invoke(app, ["campaign", "run", str(campaign_dir / "small.toml"), "--out", str(tmp_path),
                                 "--runs", "2", "--resume", "--quiet"])
    assert result.exit_code == 2, result.output
    assert said(result) == (f"error: cannot resume in {tmp_path}: --runs 2 asks for runs 0-1, but the campaign "
                            "stored there has 3 runs per point (runs 0-2), and run 2 would be dropped from it; give "
                            "--runs 3 or more to finish or extend it, or use another output directory")
    assert store.manifest_path.read_text() == manifest and not any(store.batch_dir.iterdir())


def test_a_resume_without_the_runs_option_of_a_shorter_try_says_it_extends_the_campaign(campaign_dir, tmp_path,
                                                                                          capsys):
    """Begun with --runs 2, resumed without --runs: the file's runs = 5 extends it, and a note says so and how to
    finish it as it was; resumed with --runs 2 again, or with a campaign of other runs, no note."""
    from wingwatch.cli_campaign import _note_extension

    campaign = load_campaign(campaign_dir / "small.toml")
    CampaignStore(tmp_path).prepare(plan_campaign(campaign.with_runs(2)), resume=False)
    _note_extension(tmp_path, campaign)
    assert " ".join(capsys.readouterr().err.split()) == (
        f"note: the campaign file's runs = 5 extends the campaign in {tmp_path} from 2 to 5 runs per sweep point; "
        "to finish it as it was, give --runs 2")
    _note_extension(tmp_path, campaign.with_runs(2))
    _note_extension(tmp_path / "new", campaign)
    assert capsys.readouterr().err == ""


def test_a_resume_the_store_refuses_says_why_without_a_note_that_it_extends_the_campaign(campaign_dir, tmp_path):
    """Begun with --runs 2, resumed without --runs (the file's runs = 5) from a file that changes a sweep point:
    the note that the resume extends the campaign came first, then the refusal; now the refusal alone."""
    store = CampaignStore(tmp_path)
    store.prepare(plan_campaign(load_campaign(campaign_dir / "small.toml").with_runs(2)), resume=False)
    manifest = store.manifest_path.read_text()
    changed = write_campaign(campaign_dir, CAMPAIGN.replace("[1.2, 2.0]", "[1.2, 3.0]"), "changed_point.toml")
    result = runner.invoke(app, ["campaign", "run", str(changed), "--out", str(tmp_path), "--resume", "--quiet"])
    assert result.exit_code == 2, result.output
    assert said(result).startswith("error: ") and "differs from the one stored" in said(result), result.output
    assert "note:" not in result.output and "extends" not in result.output, result.output
    assert store.manifest_path.read_text() == manifest and not any(store.batch_dir.iterdir())


@pytest.mark.parametrize("runs,told", [
    ("0", "error: Invalid value for '--runs': Input should be greater than or equal to 1; see"),
    (str(2**63 + 1), "--runs 9223372036854775809: the last run index first_run + runs - 1 = 9223372036854775808 "
                     "exceeds 9223372036854775807, the largest run index (int64)"),
], ids=["none", "past int64"])
def test_a_runs_option_no_campaign_file_could_give_is_refused_before_anything_is_written(campaign_dir, tmp_path,
                                                                                        runs, told):
    result = runner.invoke(app, ["campaign", "run", str(campaign_dir / "small.toml"), "--out", str(tmp_path / "o"),
                                 "--runs", runs, "--quiet"])
    assert result.exit_code == 2 and told in said(result), result.output
    assert not (tmp_path / "o" / "manifest.json").exists()


@pytest.fixture()
def threads_cluster():
    """A LocalCluster whose one worker is a thread of this process: it sees what a test patches here."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as local:
        yield local


def test_resuming_with_another_version_warns_and_the_results_say_which_version_computed_what(
        campaign_dir, threads_cluster, tmp_path, monkeypatch):
    import wingwatch
    from wingwatch.campaign.batch import code_version

    first = code_version()
    campaign = load_campaign(write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 1"), "one.toml"))
    with pytest.raises(KeyboardInterrupt):
        run_campaign(campaign, tmp_path, scheduler=threads_cluster.scheduler_address, batch_size=1,
                     on_batch=Interrupt(2))
    monkeypatch.setattr(wingwatch, "__version__", "9999.0")  # the client and its worker: a newer wingwatch
    second = code_version()
    assert second.startswith("9999.0+") and second.split("+")[1] == first.split("+")[1]
    report = run_campaign(campaign, tmp_path, scheduler=threads_cluster.scheduler_address, resume=True)
    assert report.runs_skipped == 2 and report.runs_done == 2
    assert any(f"begun with wingwatch {first}, with wingwatch {second}" in w.message for w in report.check_warnings
               if w.category == "RuntimeWarning")
    manifest = CampaignStore(tmp_path).manifest()
    assert [s["wingwatch_version"] for s in manifest["sessions"]] == [first, second]
    assert manifest["wingwatch_version"] == first
    results = load_campaign_results(tmp_path)
    assert results.attrs["wingwatch_version"] == first
    assert results.attrs["batch_wingwatch_versions"] == f"{first}, {second}"
    by_file = [xr.open_dataset(path, engine="h5netcdf").attrs["wingwatch_version"]
               for _, _, path in CampaignStore(tmp_path).batch_files()]
    assert sorted(by_file) == [first, first, second, second]
    with warnings.catch_warnings():
        warnings.simplefilter("default", RuntimeWarning)  # as outside the tests, which make them errors
        summarized = runner.invoke(app, ["campaign", "summarize", str(tmp_path), "--no-figures"])
    assert summarized.exit_code == 0, summarized.output
    assert f"warning: the runs were computed by wingwatch {first}, {second}" in summarized.output
    with pytest.warns(RuntimeWarning, match="computed by wingwatch"):
        summarize(results)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the same version again: no warning
        run_campaign(campaign, tmp_path, scheduler=threads_cluster.scheduler_address, resume=True)


@pytest.mark.filterwarnings("default::RuntimeWarning")  # as outside the tests, which make them errors
def test_the_command_line_prints_a_resume_with_another_version_as_a_warning_line(
        campaign_dir, threads_cluster, tmp_path, monkeypatch):
    import wingwatch

    path = write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 1"), "one.toml")
    command = ["campaign", "run", str(path), "--out", str(tmp_path), "--scheduler", threads_cluster.scheduler_address,
               "--quiet"]
    assert runner.invoke(app, command).exit_code == 0
    monkeypatch.setattr(wingwatch, "__version__", "9999.0")
    result = runner.invoke(app, command + ["--resume"])
    assert result.exit_code == 0, result.output
    assert "warning: resuming in" in result.output and "with wingwatch 9999.0" in result.output
    assert "RuntimeWarning" not in result.output  # a line of its own, not Python's warning format


def test_a_worker_of_another_version_that_joins_later_stops_the_campaign_at_its_first_batch(
        campaign_dir, threads_cluster, tmp_path, monkeypatch):
    """After the first batch the (threaded) worker "becomes" another version, as a worker joining later would be:
    the next batch raises ClusterError on it, the campaign stops, the batch written before is kept."""
    import wingwatch
    from wingwatch.errors import ClusterError

    monkeypatch.setattr(wingwatch, "__version__", wingwatch.__version__)  # restored when the test ends
    upgrade = [True]  # popped by one batch only: list.pop is atomic, a check-then-append was not

    def upgrades_after_one(task):
        result = run_batch(task)
        try:
            upgrade.pop()
        except IndexError:  # a later batch, perhaps still running when the test ends, must not change it again
            return result
        wingwatch.__version__ = "9999.0"  # before any ClusterError: that needs a batch started after this
        return result

    campaign = load_campaign(write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 1"), "one.toml"))
    with pytest.raises(ClusterError, match=r"runs wingwatch 9999\.0\+\w+, this campaign's client"):
        run_campaign(campaign, tmp_path, scheduler=threads_cluster.scheduler_address, batch_size=1,
                     batch_function=upgrades_after_one)
    assert len(CampaignStore(tmp_path).batch_files()) == 1


def test_the_code_version_tells_apart_two_trees_of_the_same_version(tmp_path):
    """The same sources anywhere give the same digest; one changed byte or a renamed file another."""
    from wingwatch.campaign.batch import code_version, source_digest

    trees = []
    for name in ("a", "b", "c", "d"):
        tree = tmp_path / name
        (tree / "sub").mkdir(parents=True)
        (tree / "__init__.py").write_text("x = 1\n")
        (tree / "sub" / "m.py").write_text("y = 2\n")
        (tree / "notes.txt").write_text(name)  # not Python: left out
        trees.append(tree)
    (trees[2] / "sub" / "m.py").write_text("y = 3\n")
    (trees[3] / "sub" / "m.py").rename(trees[3] / "sub" / "n.py")
    digests = [source_digest(tree) for tree in trees]
    assert digests[0] == digests[1] and len({digests[0], digests[2], digests[3]}) == 3
    assert re.fullmatch("[0-9a-f]{12}", digests[0])
    assert code_version().split("+")[0] == __import__("wingwatch").__version__


def test_a_cluster_whose_workers_run_another_version_is_refused(campaign_dir, cluster, tmp_path, monkeypatch):
    import wingwatch
    from wingwatch.errors import ClusterError

    real = wingwatch.__version__
    monkeypatch.setattr(wingwatch, "__version__", "9999.0")  # this process only: the workers keep theirs
    with pytest.raises(ClusterError) as caught:
        run_campaign(load_campaign(campaign_dir / "small.toml"), tmp_path, scheduler=cluster.scheduler_address)
    message = str(caught.value)
    assert "2 of the cluster's 2 worker(s) cannot run this campaign" in message
    assert message.count(f": wingwatch {real}") == 2 and "needs wingwatch 9999.0" in message
    assert not CampaignStore(tmp_path).batch_files()
    assert not (tmp_path / "manifest.json").exists(), "a refused campaign must leave the directory free"



def test_the_report_sums_the_batches_wall_and_cpu_times(campaign_dir, cluster, tmp_path):
    campaign = load_campaign(write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 2"), "two.toml"))
    report = run_campaign(campaign, tmp_path, scheduler=cluster.scheduler_address, batch_size=1)
    assert report.batches == 8
    # a thread runs at most as long as the wall clock; two workers work at most twice the computation's wall time
    assert 0 < report.batch_cpu_seconds <= report.batch_wall_seconds * 1.001 + 0.01
    assert report.batch_wall_seconds <= 2 * report.compute_seconds


# --- failures ---------------------------------------------------------------
#: Gains designed by the LMI at two decay rates (RUNS runs a point; short.toml beside the campaign file).
DESIGNED = """
name = "designs"
scenario = "short.toml"
runs = RUNS
[[sweep]]
path = "estimator.gains"
values = ["design"]
[[sweep]]
path = "estimator.design.decay_rate"
name = "decay"
values = [1.0, 2.0]
"""


def test_a_point_whose_design_is_infeasible_is_recorded_and_not_refused(campaign_dir, cluster, tmp_path):
    """An infeasible LMI at a sweep point is what the study found there, not a mistake in the campaign file."""
    text = DESIGNED.replace("RUNS", "2").replace("[1.0, 2.0]", "[1.0, 60.0]")
    path = write_campaign(campaign_dir, text, "designs.toml")
    checked = runner.invoke(app, ["campaign", "check", str(path)])
    assert checked.exit_code == 0, checked.output
    note = "warning: sweep point decay=60: every run will be recorded as failed with DesignError: "
    note += "estimator.design: no gains found"
    assert note in said(checked) and said(checked).count("every run will be recorded as failed") == 1  # it said "ok"
    report = run_campaign(load_campaign(path), tmp_path, scheduler=cluster.scheduler_address)
    assert [w.message.startswith("sweep point decay=60: every run will be recorded as failed")
            for w in report.check_warnings if w.category == FailingPointWarning.__name__] == [True]
    results = load_campaign_results(tmp_path)
    infeasible = results["decay"].values == 60.0
    assert report.runs_failed == 2 and (results["status"].values[infeasible] == STATUS_FAILED).all()
    assert (results["status"].values[~infeasible] == STATUS_OK).all()
    assert set(results["error_type"].values[infeasible].ravel()) == {"DesignError"}
    assert all("no gains found" in message for message in results["error_message"].values[infeasible].ravel())


def test_every_batch_file_holds_every_kept_metric_even_where_the_design_is_infeasible(campaign_dir, tmp_path):
    """A batch of a point whose design failed held status, error_type and error_message only: a MATLAB loop
    of ncread(f, 'rmse') over the batch files stopped at it."""
    import h5py

    from wingwatch.campaign.batch import WARNING_VARIABLES, failed_batch
    from wingwatch.campaign.execute import _task

    text = DESIGNED.replace("RUNS", "2").replace("[1.0, 2.0]", "[1.0, 60.0]")
    with pytest.warns(FailingPointWarning, match="sweep point decay=60: every run will be recorded as failed"):
        plan = _stored_by_run_batch(campaign_dir, tmp_path, text, batch_size=2)
    feasible, infeasible = sorted((tmp_path / "batches").glob("*.nc"))
    variables = {}
    for path in (feasible, infeasible):
        with h5py.File(path, "r") as opened:
            variables[path] = {name for name, item in opened.items() if isinstance(item, h5py.Dataset)}
            assert {"error_message_strlen", "error_type_strlen"} <= variables[path]  # char dimensions
            shapes = {name: opened[name].shape for name in ("rmse", "disturbance_peak_ratio")}
            assert shapes == {"rmse": (2, 4, 1), "disturbance_peak_ratio": (2,)}  # (run, agent, fault), (run,)
    assert variables[feasible] == variables[infeasible] and {"rmse", "convergence_time"} <= variables[infeasible]
    with xr.open_dataset(infeasible) as batch:
        assert batch["error_type"].values.tolist() == ["DesignError"] * 2 and np.isnan(batch["rmse"].values).all()
        assert batch["agent"].values.tolist() == ["L", "F1", "F2", "F3"] and batch["fault"].values.tolist() == ["f1"]
        assert batch["rmse"].attrs["long_name"] == "RMS fault estimation error"
        per_run = set(batch.data_vars) - set(WARNING_VARIABLES)
    killed = failed_batch(_task(plan, plan.batches(2)[0]), RuntimeError("a worker died"), "the task failed")
    assert set(killed.data_vars) == per_run and np.isnan(killed["convergence_time"].values).all()
    assert killed["error_message"].values.tolist() == ["the task failed"] * 2


def test_failing_point_is_recorded_and_the_others_complete(campaign_dir, cluster, tmp_path):
    """A leader fault of 1e308 from 20 s makes that point's runs diverge (after the first record step is checked)."""
    text = CAMPAIGN.replace('path = "estimator.mu"\nvalues = [1.2, 2.0]',
                            'path = "faults[0].amplitude"\nname = "amplitude"\nvalues = [0.5, 1e308]\n'
                            '[[sweep]]\npath = "health.enabled"\nvalues = [false]')
    report = run_campaign(load_campaign(write_campaign(campaign_dir, text, "failing.toml")), tmp_path,
                          scheduler=cluster.scheduler_address, batch_size=2)
    results = load_campaign_results(tmp_path)
    bad = results["amplitude"].values == 1e308
    assert report.runs_failed == 10 and (results["status"].values[bad] == STATUS_FAILED).all()
    assert (results["status"].values[~bad] == STATUS_OK).all()
    assert set(results["error_type"].values[bad].ravel()) == {"SimulationError"}
    assert all("diverged" in message for message in results["error_message"].values[bad].ravel())
    assert np.isnan(results["rmse"].values[bad]).all() and np.isfinite(results["rmse"].values[~bad]).all()
    result = runner.invoke(app, ["campaign", "summarize", str(tmp_path), "--no-figures"])
    assert result.exit_code == 0 and "10 runs ok, 10 failed" in result.output
    from wingwatch.cli import console
    from wingwatch.cli_campaign import _print_failures

    with console.capture() as captured:
        _print_failures(tmp_path, limit=2)
    text = " ".join(captured.get().split())
    bad_label = str(results["point_label"].values[np.flatnonzero(bad)[0]])
    assert text.count(f"1 run(s) failed at sweep point {bad_label} with SimulationError") == 2  # the point named
    assert "and 8 more failed run(s)" in text  # the 8 other messages (one per run) are not left unsaid


def test_a_batch_whose_point_cannot_be_built_records_every_run_as_failed(campaign_dir):
    """On a worker (campaigns refuse such a point before running): dt = 0.03 s does not divide the record step."""
    import dataclasses

    from wingwatch.campaign.execute import _task

    plan = plan_campaign(load_campaign(campaign_dir / "small.toml"))
    task = _task(plan, plan.batches(3)[0])
    simulation = task.scenario.simulation.model_copy(update={"dt": 0.03})  # not validated: it fails when built
    bad = task.scenario.model_copy(update={"simulation": simulation})
    result = run_batch(dataclasses.replace(task, scenario=bad, fingerprint=task.fingerprint + "-dt"))
    assert (result["status"].values == STATUS_FAILED).all()
    assert all("multiple of dt 0.03 s" in message for message in result["error_message"].values)


class PartlyFailing:
    """A stand-in Simulation whose runs 2 and 5 raise, as a diverging run would."""

    def __init__(self, sim) -> None:
        self.sim = sim

    def run(self, runs, **options):
        if {2, 5} & set(np.asarray(runs).tolist()):
            raise FloatingPointError(f"diverged in batch {np.asarray(runs).tolist()}")
        return self.sim.run(runs, **options)


def test_a_failing_run_does_not_take_its_batch_down(campaign_dir):
    sim = load_scenario(campaign_dir / "short.toml").with_overrides(simulation={"duration": 2.0}).build()
    good, bad = _simulate(PartlyFailing(sim), np.arange(7))
    assert sorted(run for chunk in good for run in chunk["run"].values.tolist()) == [0, 1, 3, 4, 6]
    assert sorted(bad) == [2, 5]
    assert "diverged in batch [2]" in str(bad[2])
    three = next(chunk for chunk in good if 3 in chunk["run"].values).sel(run=3)
    np.testing.assert_array_equal(three["f_hat"].values, sim.run(np.array([3]))["f_hat"].values)


def test_batch_without_wind_equals_each_run_alone(campaign_dir):
    """The no-wind d of a batch, drawn once, is each run's no-wind d from a model reset for that run only."""
    from wingwatch.campaign.batch import _without_wind
    from wingwatch.signals import DisturbanceModel

    sim = load_scenario(campaign_dir / "short.toml").build()
    batch = _without_wind(sim, [4, 1, 7], 12)
    times = np.arange(12) * sim.record_every * sim.dt
    for run in (4, 1, 7):
        alone = DisturbanceModel(sim.disturbances.n_disturbances, sim.disturbances.damage, None)
        alone.reset(sim.seed, np.array([run]), sim.topology.n_agents)
        np.testing.assert_array_equal(batch.sel(run=run).values, alone.values(times)[0][:, 0])


def test_a_failing_no_wind_disturbance_is_recorded_for_every_run(campaign_dir, monkeypatch):
    import wingwatch.campaign.batch as batch_module
    from wingwatch.campaign.execute import _task

    def broken(*args):
        raise ValueError("no damage model today")

    monkeypatch.setattr(batch_module, "_without_wind", broken)
    campaign = load_campaign(campaign_dir / "small.toml")
    plan = plan_campaign(campaign)
    windy = next(p for p in plan.points if p.scenario.build().disturbances.wind is not None)
    task = _task(plan, next(b for b in plan.batches(3) if b.point == windy.index))
    # a shortened scenario is another scenario: its own fingerprint, so that the worker-side cache of
    # built simulations (keyed on fingerprints) does not hand it, or later tests, the other one
    task = type(task)(task.point, task.fingerprint + "-2s", task.scenario.with_overrides(simulation={"duration": 2.0}),
                      task.runs, task.metrics, task.trajectories)
    result = run_batch(task)
    assert np.all(result["status"].values == STATUS_FAILED)
    assert all(message == "no damage model today" for message in result["error_message"].values)


def dies_once(marker: Path, task):
    """Kill the worker process the first time any batch of point 1 runs."""
    if task.point == 1 and not marker.exists():
        marker.write_text(str(os.getpid()))
        os._exit(1)
    return run_batch(task)


def test_a_dead_worker_has_its_batch_retried(reference, campaign_dir, cluster, tmp_path):
    out = tmp_path / "out"
    report = run_campaign(load_campaign(campaign_dir / "small.toml"), out, scheduler=cluster.scheduler_address,
                          batch_size=5, batch_function=functools.partial(dies_once, tmp_path / "died"))
    assert (tmp_path / "died").exists() and report.runs_failed == 0
    xr.testing.assert_identical(load_campaign_results(out, trajectories=True), reference)


def test_dask_s_lines_of_a_result_lost_with_its_worker_give_way_to_the_campaign_s_own(campaign_dir):
    """A worker killed while it held a finished batch's result printed dask's raw "distributed.client - WARNING -
    Couldn't gather 1 keys, rescheduling ('wingwatch-batch-...',)" amid the campaign's output."""
    import logging

    from wingwatch.campaign.execute import _lost_results, _warn_of_lost_results

    plan = _plan(campaign_dir, CAMPAIGN)
    batch = plan.batches(5)[1]
    key = f"wingwatch-batch-{plan.points[batch.point].fingerprint}-{batch.key}-1-2"
    seen = []

    class Seen(logging.Handler):
        def emit(self, record):
            seen.append(record.getMessage())

    client_log, scheduler_log = logging.getLogger("distributed.client"), logging.getLogger("distributed.scheduler")
    handler = Seen()
    for logger in (client_log, scheduler_log):
        logger.addHandler(handler)
    try:
        with _lost_results() as lost:
            client_log.warning("Couldn't gather %s keys, rescheduling %s", 1, (key,))
            scheduler_log.error("Couldn't gather keys: %s", {key: "queued"})
            client_log.warning("another record")
            with pytest.warns(RuntimeWarning) as told:
                _warn_of_lost_results(lost.taken(), {key: (batch, None)}, plan)
            assert lost.taken() == []
        client_log.warning("Couldn't gather %s keys, rescheduling %s", 1, (key,))  # the filter is gone
    finally:
        for logger in (client_log, scheduler_log):
            logger.removeHandler(handler)
    assert seen == ["another record", f"Couldn't gather 1 keys, rescheduling ('{key}',)"]
    assert [str(w.message) for w in told] == [  # once, though both dask's client and scheduler said it
        f"sweep point {plan.points[batch.point].label}: batch {batch.key}: the worker that computed it was lost "
        "before its result reached this process; the scheduler runs it again"]


# --- how the embedded cluster starts its workers ----------------------------
# Forking is tested in fresh interpreters, as the command line runs it: this one runs the module's cluster and
# pytest's threads, and a fork copies a lock another thread holds (a worker forked from here once hung on the
# lock of a stream the module's cluster was logging to; ``auto`` refuses to fork from such a process).
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork is used on Linux only")
#: Two local workers on a machine with fewer cores are refused (campaign.cluster's cap), as they should be.
two_cores = pytest.mark.skipif(available_cores() < 2, reason="two local workers need two cores")

FRESH_PROLOGUE = """
import functools, json, os, signal, sys, time, warnings
from pathlib import Path
from distributed import Client
from wingwatch.campaign import load_campaign, load_campaign_results, run_campaign
from wingwatch.campaign.batch import run_batch
from wingwatch.campaign.cluster import local_cluster


def dies_once(marker, task):
    if task.point == 1 and not marker.exists():
        marker.write_text(str(os.getpid()))
        os._exit(1)
    return run_batch(task)


def worker_process():
    from threadpoolctl import threadpool_info

    with open(f"/proc/{os.getpid()}/cmdline") as f:
        return {"pid": os.getpid(), "cmdline": f.read(), "pools": [p["num_threads"] for p in threadpool_info()]}


def one_worker(client):
    (info,) = client.run(worker_process).values()
    return info

"""


def run_fresh(tmp_path: Path, body: str, *args: str) -> dict:
    """Run ``body`` (after FRESH_PROLOGUE, under ``if __name__ == "__main__"``) in a new interpreter; its JSON."""
    import subprocess
    import textwrap

    script = tmp_path / "fresh.py"
    script.write_text(FRESH_PROLOGUE + 'if __name__ == "__main__":\n' + textwrap.indent(textwrap.dedent(body), "    "))
    done = subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")})
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@linux_only
@two_cores
def test_forked_workers_give_identical_results_and_a_dead_one_is_replaced(reference, campaign_dir, tmp_path):
    out = tmp_path / "out"
    seen = run_fresh(tmp_path, """
        out = Path(sys.argv[2])
        report = run_campaign(load_campaign(Path(sys.argv[1]) / "small.toml"), out, workers=2, batch_size=5,
                              batch_function=functools.partial(dies_once, out.parent / "died"))
        print(json.dumps({"method": report.start_method, "failed": report.runs_failed}))
    """, str(campaign_dir), str(out))
    assert seen == {"method": "fork", "failed": 0} and (tmp_path / "died").exists()
    xr.testing.assert_identical(load_campaign_results(out, trajectories=True), reference)


@linux_only
def test_a_forked_worker_runs_one_native_thread_and_is_replaced_by_a_spawned_one(tmp_path):
    """A fork copies this process's thread pools: the worker set-up limits them; a restart spawns."""
    seen = run_fresh(tmp_path, """
        with local_cluster(1) as cluster, Client(cluster) as client:
            first = one_worker(client)
            os.kill(first["pid"], signal.SIGKILL)
            second, deadline = first, time.monotonic() + 240  # a hang guard: a loaded machine spawns slowly
            while second["pid"] == first["pid"] and time.monotonic() < deadline:
                time.sleep(0.2)
                try:
                    second = one_worker(client)
                except Exception:  # no worker yet
                    pass
            print(json.dumps({"method": cluster.wingwatch_start_method, "first": first, "second": second}))
    """)
    first, second = seen["first"], seen["second"]
    assert seen["method"] == "fork" and "spawn_main" not in first["cmdline"]
    assert first["pools"] and set(first["pools"]) == {1}
    assert second["pid"] != first["pid"], "the killed worker was not replaced"
    assert "spawn_main" in second["cmdline"] and set(second["pools"]) == {1}


@linux_only
def test_forked_workers_that_do_not_start_are_spawned_instead(tmp_path):
    """A forked worker that hangs at start (as on a lock held at the fork) makes the cluster spawn its workers."""
    seen = run_fresh(tmp_path, """
        import psutil

        import wingwatch.campaign.worker_setup as setup

        setup.dask_setup = lambda worker: time.sleep(3600)  # forked workers inherit it; spawned ones import the module
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with local_cluster(1, fork_timeout=2) as cluster, Client(cluster) as client:
                info = one_worker(client)
                workers = [child.pid for child in psutil.Process().children() if child.pid != info["pid"]
                           and "resource_tracker" not in " ".join(child.cmdline())]
        print(json.dumps({"method": cluster.wingwatch_start_method, "cmdline": info["cmdline"], "others": workers,
                          "warnings": [str(w.message) for w in caught if w.category is RuntimeWarning]}))
    """)
    assert seen["method"] == "spawn" and "spawn_main" in seen["cmdline"]
    assert seen["others"] == [], "the forked worker that hung is still running beside the spawned one"
    assert any("did not start within 2 s" in message for message in seen["warnings"]), seen["warnings"]


@linux_only
def test_spawned_workers_that_do_not_start_are_an_error_that_says_so(tmp_path):
    """A worker interpreter that hangs at start (here in a sitecustomize) ends in ClusterError, no process left."""
    hanging = tmp_path / "hanging"
    hanging.mkdir()
    (hanging / "sitecustomize.py").write_text(  # in the workers' interpreters only, not in multiprocessing's helpers
        "import sys, time\nif any('spawn_main' in arg for arg in sys.orig_argv):\n    time.sleep(3600)\n")
    seen = run_fresh(tmp_path, """
        import psutil
        from wingwatch.errors import ClusterError

        os.environ["PYTHONPATH"] = sys.argv[1] + os.pathsep + os.environ["PYTHONPATH"]  # the workers' interpreters
        started = time.monotonic()
        try:
            with local_cluster(1, "spawn", spawn_timeout=3):
                message = None
        except ClusterError as exc:
            message = str(exc)
        waited = time.monotonic() - started
        time.sleep(1.0)
        print(json.dumps({"message": message, "waited": waited,
                          "children": [c.cmdline() for c in psutil.Process().children(recursive=True)]}))
    """, str(hanging))
    assert seen["message"] is not None, "the cluster started with a hanging worker interpreter"
    assert "worker process(es) (spawn) did not all start within 3 s (a worker did not connect" in seen["message"]
    assert seen["waited"] < 60 and not [c for c in seen["children"] if "spawn_main" in " ".join(c)], seen
    cli = run_fresh(tmp_path, """
        from typer.testing import CliRunner

        import wingwatch.campaign.cluster as cluster
        from wingwatch.cli import app

        cluster.SPAWN_START_TIMEOUT = 3
        os.environ["PYTHONPATH"] = sys.argv[1] + os.pathsep + os.environ["PYTHONPATH"]
        result = CliRunner().invoke(app, ["campaign", "run", "paper_wind_seeds", "--out", sys.argv[2], "--workers",
                                          "1", "--start-method", "spawn", "--quiet"])
        print(json.dumps({"code": result.exit_code, "output": result.output}))
    """, str(hanging), str(tmp_path / "out"))
    assert cli["code"] == 2 and "error: the campaign's 1 worker process(es) (spawn) did not all start" in cli["output"]
    assert "Traceback" not in cli["output"], cli["output"]




def test_a_script_that_runs_a_campaign_unguarded_is_told_to_guard_it(campaign_dir, tmp_path):
    """Without ``if __name__ == "__main__":`` each spawned worker runs the script's campaign again while it starts:
    the worker refuses with a ClusterError saying so, and the script's own error (which said "within 300 s"
    of workers that failed at once) names the guard."""
    import subprocess

    script = tmp_path / "unguarded.py"
    script.write_text("import sys\nfrom wingwatch.campaign import load_campaign, run_campaign\n\n"
                      "run_campaign(load_campaign(sys.argv[1]), sys.argv[2], workers=1, start_method='spawn')\n")
    done = subprocess.run([sys.executable, str(script), str(campaign_dir / "small.toml"), str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")})
    assert done.returncode != 0
    last = done.stderr.strip().splitlines()[-1]  # the script's error, after the worker's
    assert last.startswith("wingwatch.errors.ClusterError: the campaign's 1 worker process(es) (spawn) did not all "
                           "start (") and " within " not in last.split("(")[0], last
    assert f'{script} runs its campaign only under `if __name__ == "__main__":`' in last, last
    assert ("this process is a campaign worker being started, and importing the main module of the program that "
            "started it started a campaign again") in done.stderr, done.stderr[-3000:]


BLOCK_WINGWATCH = """
import sys


class _NoWingwatch:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "wingwatch":
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)


sys.meta_path.insert(0, _NoWingwatch())
"""


@pytest.fixture()
def cluster_without_wingwatch(tmp_path):
    """A scheduler and a worker started as `dask scheduler` and `dask worker` are on other machines, the worker
    in an environment where wingwatch cannot be imported; yields the scheduler's address."""
    import subprocess

    blocked = tmp_path / "blocked"
    blocked.mkdir()
    (blocked / "sitecustomize.py").write_text(BLOCK_WINGWATCH)
    address_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": str(blocked)}
    started = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--port", "0",
                                 "--dashboard-address", ":0", "--scheduler-file", str(address_file)], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        started.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                                         str(address_file), "--nthreads", "1", "--no-nanny"], env=env,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 120
        while not address_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        yield json.loads(address_file.read_text())["address"]
    finally:
        for process in reversed(started):
            process.terminate()
            process.wait(timeout=30)


def test_a_cluster_whose_workers_cannot_import_wingwatch_is_refused(campaign_dir, cluster_without_wingwatch,
                                                                    tmp_path):
    from distributed import Client

    from wingwatch.errors import ClusterError

    with Client(cluster_without_wingwatch, timeout="60s") as client:
        client.wait_for_workers(1, timeout=120)
    with pytest.raises(ClusterError) as caught:
        run_campaign(load_campaign(campaign_dir / "small.toml"), tmp_path / "out", scheduler=cluster_without_wingwatch)
    message = str(caught.value)
    assert "1 of the cluster's 1 worker(s) cannot run this campaign" in message
    assert "cannot import wingwatch.campaign.batch" in message and "No module named 'wingwatch" in message
    assert not CampaignStore(tmp_path / "out").batch_files()
    result = runner.invoke(app, ["campaign", "run", str(campaign_dir / "small.toml"), "--out", str(tmp_path / "cli"),
                                 "--scheduler", cluster_without_wingwatch, "--quiet"])
    assert result.exit_code == 2 and "error:" in result.output and "Traceback" not in result.output, result.output
    assert not (tmp_path / "cli" / "manifest.json").exists()  # the same command can run once the workers are mended



def _monitoring(dask_worker):
    callbacks = dask_worker.periodic_callbacks
    return {"profile": "profile" in callbacks, "tick_ms": callbacks["tick"].callback_time, "pid": os.getpid()}


def test_the_embedded_cluster_runs_without_the_dashboard_s_sampling_and_only_there(cluster):
    """The embedded workers run no profiler and a 1 s event-loop tick (dask's 10 ms and 20 ms cost the batches
    about 3 % of a core), also once a worker that died is replaced; this process's dask settings are unchanged."""
    import signal

    import dask
    from distributed import Client

    with Client(cluster) as client:
        seen = client.run(_monitoring)
        os.kill(next(iter(seen.values()))["pid"], signal.SIGKILL)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and (len(workers := set(client.scheduler_info()["workers"])) < 2 or
                                               workers == set(seen)):
            time.sleep(0.2)
        replaced = client.run(_monitoring)
        scheduler = client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.periodic_callbacks["tick"]
                                            .callback_time)
    assert set(replaced) != set(seen), "the killed worker was not replaced"
    for workers in (seen, replaced):
        assert len(workers) == 2 and all((w["profile"], w["tick_ms"]) == (False, 1000) for w in workers.values()), \
            workers
    assert scheduler == 1000
    assert dask.config.get("distributed.worker.profile.enabled") is True
    assert dask.config.get("distributed.admin.tick.interval") == "20ms"


def test_the_embedded_cluster_leaves_no_garbage_collection_callback_where_a_ctrl_c_would_be_lost(cluster):
    """Dask's scheduler hooks its GC diagnosis into every full collection of the campaign's process; Python
    ignores a KeyboardInterrupt raised in such a callback (shown here with a callback of the test's own), so a
    Ctrl-C that came during one let the campaign run on to its end. The embedded cluster's process has none."""
    import gc

    from distributed.gc import GCDiagnosis

    assert not [callback for callback in gc.callbacks if isinstance(getattr(callback, "__self__", None), GCDiagnosis)]

    def interrupted(phase, info):
        if phase == "start":
            raise KeyboardInterrupt

    ignored, hook = [], sys.unraisablehook
    sys.unraisablehook = lambda unraisable: ignored.append(unraisable.exc_type)
    gc.callbacks.append(interrupted)
    try:
        gc.collect()  # the KeyboardInterrupt raised in the callback does not reach this call
    finally:
        gc.callbacks.remove(interrupted)
        sys.unraisablehook = hook
    assert ignored == [KeyboardInterrupt]


def test_two_embedded_clusters_in_one_process_do_not_compete_for_a_port():
    """Each embedded cluster serves its dashboard on a free port, so a second one warns of no port in use."""
    import warnings

    from wingwatch.campaign.cluster import local_cluster

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with local_cluster(1, "spawn") as first, local_cluster(1, "spawn") as second:
            links = {first.dashboard_link, second.dashboard_link}
    assert len(links) == 2
    assert not [w for w in caught if "already in use" in str(w.message)], [str(w.message) for w in caught]


def test_check_and_run_refuse_a_point_that_cannot_be_simulated(campaign_dir, tmp_path, monkeypatch):
    """Every point's simulation is built and started for one record step, in check and before the cluster starts."""
    from wingwatch.campaign import execute
    from wingwatch.simulate import Simulation

    started = []
    monkeypatch.setattr(execute, "connect", lambda *args, **kwargs: started.append(args))
    text = CAMPAIGN.replace('path = "estimator.mu"\nvalues = [1.2, 2.0]',
                            'path = "simulation.record_dt"\nvalues = [0.1, 0.105]')
    text = text.replace("keep = true", "keep = false")  # trajectories every 1 s would be refused first
    path = write_campaign(campaign_dir, text, "unbuildable.toml")
    for command in (["check", str(path)], ["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]):
        result = runner.invoke(app, ["campaign", *command])
        assert result.exit_code == 2, result.output
        assert "sweep point wind=False, simulation_record_dt=0.105 cannot be simulated" in said(result)
        assert "record_dt 0.105 s must be a multiple of dt 0.01 s" in said(result)
        assert "Traceback" not in result.output
    assert not (tmp_path / "out").exists() and started == []
    text = CAMPAIGN.replace('path = "estimator.mu"\nvalues = [1.2, 2.0]',
                            'path = "simulation.dt"\nvalues = [0.01, 0.02]\n[[sweep]]\npath = "simulation.record_dt"\n'
                            'values = [0.1]')  # a multiple of both steps
    real_run = Simulation.run

    def fails_at_dt_002(self, *args, **kwargs):  # as a supervisor's reset with a window of inf s did
        if self.dt == 0.02:
            raise OverflowError("cannot convert float infinity to integer")
        return real_run(self, *args, **kwargs)

    monkeypatch.setattr(Simulation, "run", fails_at_dt_002)
    path.write_text(text)
    result = runner.invoke(app, ["campaign", "check", str(path)])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "simulation_dt=0.02 cannot be simulated: OverflowError: cannot convert float infinity to integer" in \
        said(result)


def test_a_point_whose_metrics_window_starts_after_the_last_record_is_warned_of_and_keeps_the_other_metrics(
        campaign_dir):
    from wingwatch.campaign import execute

    text = shortened_text("paper_wind", 22.0)
    (campaign_dir / "short22.toml").write_text(text)  # L's and F3's faults begin at 20 s; metrics.settle is 5 s
    path = write_campaign(campaign_dir, CAMPAIGN.replace("short.toml", "short22.toml"), "late_window.toml")
    late = ("the fault metrics' window of agent L starts at 25 s (its fault onset 20 s + metrics.settle 5 s) (and of "
            "1 other channel), after the end of the run (last record 21.99 s): their metrics are NaN; lengthen the "
            "run, or lower metrics.settle")
    with warnings.catch_warnings():
        warnings.simplefilter("always", ShortRunWarning)  # pytest's configuration ignores it
        result = runner.invoke(app, ["campaign", "check", str(path)])
    assert result.exit_code == 0 and "ok:" in result.output, result.output
    assert f"sweep point wind=False, estimator_mu=1.2: {late}" in said(result)
    plan = plan_campaign(load_campaign(path))
    batch = run_batch(execute._task(plan, plan.batches(2)[0]))  # records its warnings
    assert (batch["status"].values == STATUS_OK).all()
    rmse = batch["rmse"].sel(fault="f1")
    assert np.isnan(rmse.sel(agent=["L", "F3"])).all() and np.isfinite(rmse.sel(agent=["F1", "F2"])).all()
    assert not any("window" in message for message in batch["warning_message"].values.tolist())  # said once


def test_a_late_metrics_window_is_warned_of_only_for_the_kept_agents(campaign_dir):
    """metrics.agents keeps F1 and F3: L's window (from 25 s, after the last record) is not stored, so not warned of."""
    (campaign_dir / "short22.toml").write_text(shortened_text("paper_wind", 22.0))  # L's and F3's faults at 20 s
    kept = CAMPAIGN.replace("short.toml", "short22.toml") + '[metrics]\nagents = ["F1", "F3"]\n'
    path = write_campaign(campaign_dir, kept, "late_window_kept.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("always", ShortRunWarning)  # pytest's configuration ignores it
        result = runner.invoke(app, ["campaign", "check", str(path)])
    assert result.exit_code == 0 and "ok:" in result.output, result.output
    assert ("sweep point wind=False, estimator_mu=1.2: the fault metrics' window of agent F3 starts at 25 s (its "
            "fault onset 20 s + metrics.settle 5 s), after the end of the run (last record 21.99 s): its metrics are "
            "NaN; lengthen the run, or lower metrics.settle") in said(result)
    assert "agent L" not in said(result)


def test_the_warm_up_never_raises_so_that_dask_logs_no_traceback(campaign_dir):
    """An exception raised in ``client.run`` has each worker log it with its traceback."""
    from wingwatch.campaign.execute import _warm_worker

    scenario = load_scenario(campaign_dir / "short.toml")
    unbuildable = scenario.model_copy(update={"simulation": scenario.simulation.model_copy(update={"dt": 0.03})})
    assert _warm_worker(unbuildable) is None


AUTO_DECISIONS = """
import sys, threading, time
import psutil
from wingwatch.campaign import cluster

sys.platform = "linux"
seen = [cluster.worker_start_method("auto", 2)]
release = threading.Event()
waiting = threading.Thread(target=release.wait)  # a notebook's, an application's thread
waiting.start()
seen.append(cluster.worker_start_method("auto", 2))
release.set()
waiting.join()
threading.Thread(target=time.sleep, args=(0.01,)).start()  # a progress bar that was just stopped
seen.append(cluster.worker_start_method("auto", 2))
big = cluster.machine_memory() / 2 * cluster.FORK_MEMORY_FRACTION * 1.01
real = psutil.Process.memory_info
psutil.Process.memory_info = lambda self: real(self)._replace(rss=int(big))
seen += [cluster.worker_start_method("auto", 2), cluster.worker_start_method("auto", 1)]
psutil.Process.memory_info = real
result = []
elsewhere = threading.Thread(target=lambda: result.append(cluster.worker_start_method("auto", 1)))
elsewhere.start()  # run_campaign called from a thread other than the main one
elsewhere.join()
seen += result
sys.platform = "darwin"
seen += [cluster.worker_start_method("auto", 1), cluster.worker_start_method("fork", 1)]
print(" ".join(seen))
"""


@linux_only
def test_auto_forks_only_from_a_small_single_threaded_process_on_linux():
    """In a fresh interpreter (this one runs earlier tests' threads): each condition of ``auto`` in turn."""
    import subprocess

    done = subprocess.run([sys.executable, "-c", AUTO_DECISIONS], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")})
    assert done.returncode == 0, done.stderr
    # fresh; a waiting thread; a thread ending; a big process for 2 workers, for 1; from another thread; macOS;
    # fork asked for
    assert done.stdout.split() == ["fork", "spawn", "fork", "spawn", "fork", "spawn", "spawn", "fork"]


def test_a_bad_start_method_is_refused_with_a_clear_error(campaign_dir, cluster, tmp_path):
    campaign = load_campaign(campaign_dir / "small.toml")
    with pytest.raises(ScenarioError, match="start_method must be one of auto, fork, forkserver, spawn; got 'vfork'"):
        run_campaign(campaign, tmp_path / "a", workers=1, start_method="vfork")
    with pytest.raises(ScenarioError, match="embedded cluster only"):
        run_campaign(campaign, tmp_path / "b", scheduler=cluster.scheduler_address, start_method="fork")
    result = runner.invoke(app, ["campaign", "run", str(campaign_dir / "small.toml"), "--out", str(tmp_path / "c"),
                                 "--start-method", "vfork", "--quiet"])
    assert result.exit_code == 2 and said(result) == ("error: --start-method must be one of auto, fork, forkserver, "
                                                      "spawn; got 'vfork'")
    assert not list((tmp_path / "c").glob("batches/*.nc"))


def test_the_closing_line_gives_the_largest_batch_that_ran_and_counts_batches_in_words(campaign_dir, tmp_path):
    """--batch-size 1000000 with 5 runs per point printed "20 runs in 4 batches of up to 1000000"."""
    result = runner.invoke(app, ["campaign", "run", str(campaign_dir / "small.toml"), "--out", str(tmp_path / "a"),
                                 "--batch-size", "1000000", "--workers", "1"])
    assert result.exit_code == 0, result.output
    assert "20 runs in 4 batches of up to 5 on 1 worker(s)" in said(result)
    campaign = write_campaign(campaign_dir, CAMPAIGN.replace("values = [false, true]", "values = [false]")
                              .replace("values = [1.2, 2.0]", "values = [1.2]"), "one_point.toml")
    result = runner.invoke(app, ["campaign", "run", str(campaign), "--out", str(tmp_path / "b"), "--workers", "1",
                                 "--batch-size", "5"])
    assert result.exit_code == 0 and "5 runs in 1 batch of up to 5 on" in said(result), result.output


def test_a_worker_count_below_one_is_refused_before_anything_is_simulated(campaign_dir, tmp_path, monkeypatch):
    from wingwatch.campaign import execute

    simulated = []
    monkeypatch.setattr(execute, "_warm_worker", simulated.append)
    monkeypatch.setattr(execute, "check_points", lambda plan, points: simulated.append(points))
    with pytest.raises(ScenarioError, match="workers must be >= 1, got 0"):
        run_campaign(load_campaign(campaign_dir / "small.toml"), tmp_path, workers=0, start_method="fork")
    assert simulated == [] and not (tmp_path / "manifest.json").exists()


def test_progress_bars_start_their_thread_at_the_first_update():
    """A progress thread started before the cluster would keep ``auto`` from forking the workers."""
    from wingwatch.campaign.cluster import _only_the_main_thread
    from wingwatch.cli import _progress
    from wingwatch.cli_campaign import _runs_progress

    for display, first_update in ((_runs_progress(quiet=False), (0, 10, 0)), (_progress("label", quiet=False), (0.5,))):
        _only_the_main_thread(grace=1.0)  # lets a stopped bar's thread end
        before = threading.active_count()
        with display as update:
            assert threading.active_count() == before
            update(*first_update)
            assert threading.active_count() == before + 1
    with _runs_progress(quiet=True) as update, _progress("label", quiet=True) as callback:
        assert update is None and callback is None


def test_the_runs_bar_counts_from_the_runs_done_before_a_resume(monkeypatch):
    """On resume the bar's total and rate cover only this session's runs; the failures are all the campaign's."""
    import wingwatch.cli as cli
    from wingwatch.cli_campaign import _runs_progress

    shown = []

    @contextlib.contextmanager
    def recording(quiet, *columns):
        yield lambda completed, total, **fields: shown.append((completed, total, fields))

    monkeypatch.setattr(cli, "_progress_display", recording)
    with _runs_progress(quiet=False) as update:
        update(30, 100, 2)
        update(50, 100, 3)
    assert shown == [(0, 70, {"failed": 2}), (20, 70, {"failed": 3})]


# --- bad input --------------------------------------------------------------
BAD = [
    ('path = "estimator.mu"', 'path = "estimator.muu"', "estimator.muu"),
    ('path = "disturbances.wind.enabled"', 'path = "disturbances.wnd.enabled"', "disturbances.wnd"),
    ('path = "estimator.mu"', 'path = "faults[7].amplitude"', "faults has 3 entries"),
    ("values = [1.2, 2.0]", "values = [1.2, -2.0]", "estimator.mu"),
    ("values = [1.2, 2.0]", "values = [1.2, 2.0]\nuniform = [0.5, 1.0]", "sweep[1]"),
    # each grid value once: a repeated one would make identical points with the same label
    ("values = [false, true]", "values = [true, true]",
     "sweep[0]: sweep wind (disturbances.wind.enabled) gives the value true twice (values[0] and values[1])"),
    ("values = [1.2, 2.0]", "values = [0.1, 2.0, 0.1]",
     "sweep estimator_mu (estimator.mu) gives the value 0.1 twice (values[0] and values[2])"),
    ("runs = 5", "runs = 0", "runs"),
    # the file and the sweep entry named: they said "'estimator..mu' is not a field path", "(file): a scenario field
    # is swept twice"; an error of the whole file follows the file's name without a "(file)" key
    ('path = "estimator.mu"', 'path = "estimator..mu"',
     "bad.toml: invalid campaign: sweep[1].path: 'estimator..mu' is not a field path like 'estimator.mu'"),
    ('path = "estimator.mu"', 'path = "disturbances.wind.enabled"',
     "bad.toml: invalid campaign: sweep[0] (wind) and sweep[1] (disturbances_wind_enabled) both sweep "
     "disturbances.wind.enabled: sweep a field once"),
    ("runs = 5", "runs = 5\n[metrics]\nfault = ['rmse', 'accuracy']", "metrics.fault"),
    ("runs = 5", "runs = 5\n[metrics]\nagents = ['F7']", "metrics.agents"),
    ("runs = 5", "runs = 5\nbogus = 1", "bogus"),
    ('scenario = "short.toml"', 'scenario = "nowhere.toml"', "nowhere.toml"),
    # run indices are int64, sampling ranges finite
    ("runs = 5", "runs = 5\nfirst_run = 9223372036854775807", "9223372036854775811 exceeds 9223372036854775807"),
    ("values = [1.2, 2.0]", "uniform = [1.0, inf]", "sweep[1].uniform[1]: Input should be a finite number"),
    ("values = [1.2, 2.0]", "uniform = [-1e308, 1e308]", "high - low is not a finite number"),
    ("values = [1.2, 2.0]", "integers = [0, 9223372036854775808]", "sweep[1].integers[1]"),
    # strict numbers and booleans
    ("runs = 5", 'runs = "5"', "runs: '5' is a number in quotes; write it without them"),  # as a scenario says
    ("runs = 5", "runs = true", "runs: true is a boolean where a number or a name is wanted"),
    ("runs = 5", "runs = 5.0", "runs: Input should be a valid integer"),
    ("keep = true", 'keep = "yes"', "trajectories.keep: got 'yes'; a switch takes true or false (without quotes)"),
    ("every = 1.0", 'every = "1.0"', "trajectories.every: '1.0' is a number in quotes"),
    ("runs = 5", 'runs = 5\nseed = "3"', "seed: '3' is a number in quotes"),  # an optional strict integer
    # finite seconds, a whole number of record steps
    ("runs = 5", "runs = 5\n[metrics]\nsettle = inf", "metrics.settle: Input should be a finite number"),
    ("every = 1.0", "every = inf", "trajectories.every: Input should be a finite number"),
    ("every = 1.0", "every = 0.015", "trajectories.every = 0.015 s is not a multiple of the record step "
                                     "simulation.record_dt = 0.01 s"),
    ("every = 1.0", "every = 0.001", "trajectories.every = 0.001 s is not a multiple"),
    # a sweep named like a dimension, statistic, metric or trajectory of the files: summarize crashed on 'agent'
    *[('name = "wind"', f'name = "{name}"', f"sweep[0]: name '{name}' is already a coordinate, variable or "
                                             "summary.csv column of the campaign's files")
      for name in ("agent", "mean", "rmse", "state_units", "traj_f_hat")],
]


@pytest.mark.parametrize("old,new,named", BAD)
def test_bad_campaign_file_is_refused_with_a_clear_error(campaign_dir, tmp_path, old, new, named):
    assert old in CAMPAIGN
    path = write_campaign(campaign_dir, CAMPAIGN.replace(old, new, 1), "bad.toml")
    result = runner.invoke(app, ["campaign", "run", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    assert result.exit_code == 2, result.output
    assert named in said(result) and "Traceback" not in result.output
    assert not (tmp_path / "out").exists()


def test_every_name_of_the_campaign_s_files_is_one_a_sweep_parameter_cannot_take(reference_dir, reference, tmp_path):
    """The reserved names are those the files hold: a new coordinate or column added to them without reserving
    it would let a sweep parameter of that name collide with it again."""
    from wingwatch.campaign.config import reserved_name_problem
    from wingwatch.campaign.summary import write_summary

    write_summary(summarize(reference), tmp_path)
    held = set()
    for dataset in [xr.open_dataset(path) for path in sorted((reference_dir / "batches").glob("*.nc"))[:2]] + [
            reference, load_campaign_results(reference_dir), xr.open_dataset(tmp_path / "summary.nc")]:
        with dataset:
            held |= set(dataset.dims) | set(dataset.coords) | set(dataset.data_vars)
    held |= set((tmp_path / "summary.csv").read_text().splitlines()[0].split(","))
    swept = {"wind", "estimator_mu"}
    assert swept <= held and "traj_f_hat" in held and "q95" in held
    assert [name for name in sorted(held - swept) if reserved_name_problem(name) is None] == []
    assert [name for name in sorted(swept) if reserved_name_problem(name) is not None] == []


def test_the_campaign_file_takes_integers_for_floats_and_the_largest_run_index():
    campaign = parse_campaign({"scenario": "paper_wind", "runs": 2, "first_run": 2**63 - 2,
                               "metrics": {"settle": 5, "hold": 0}, "trajectories": {"keep": True, "every": 2},
                               "sweep": [{"path": "faults[1].amplitude", "uniform": [1, 3]}]})
    assert campaign.config.trajectories.every == 2.0 and isinstance(campaign.config.metrics.settle, float)
    assert plan_campaign(campaign).run_indices.tolist() == [2**63 - 2, 2**63 - 1]


def test_a_bad_scheduler_address_is_refused_with_the_form_expected(campaign_dir, tmp_path):
    result = runner.invoke(app, ["campaign", "run", str(campaign_dir / "small.toml"), "--out", str(tmp_path / "out"),
                                 "--scheduler", "notanaddress", "--quiet"])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "'notanaddress' is not a Dask scheduler address" in said(result) and "tcp://host:port" in said(result)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("address", ["127.0.0.1", "udp://127.0.0.1:18786"])
def test_a_malformed_scheduler_address_is_refused_before_any_planning_and_leaves_no_client(campaign_dir, tmp_path,
                                                                                          address, monkeypatch):
    """dask's client read the address only after every point was checked (21 s of designs), and the client that
    could not start was left to its __del__: 40 s of waiting, then a TimeoutError traceback, before exit code 2."""
    import subprocess

    def no_planning(*_):
        raise AssertionError("the campaign was planned before its scheduler address was read")

    monkeypatch.setattr("wingwatch.campaign.execute.plan_campaign", no_planning)
    with pytest.raises(ScenarioError, match=f"'{re.escape(address)}' is not a Dask scheduler address"):
        run_campaign(load_campaign(campaign_dir / "small.toml"), tmp_path / "api", scheduler=address)
    done = subprocess.run([sys.executable, "-m", "wingwatch", "campaign", "run", str(campaign_dir / "small.toml"),
                           "--out", str(tmp_path / "cli"), "--scheduler", address, "--quiet"], capture_output=True,
                          text=True, timeout=120, env={**os.environ, "COLUMNS": "1000"})
    said_there = (done.stdout + done.stderr).strip()
    # the one line alone: the client left to its __del__ waited, then printed "Exception ignored in" and a traceback
    assert done.returncode == 2 and "Traceback" not in said_there, said_there
    assert said_there.splitlines() == [said_there] and said_there.startswith(f"error: '{address}' is not a Dask")
    assert not (tmp_path / "cli").exists()


def test_a_client_whose_start_raises_is_stopped_so_that_its_del_waits_for_nothing(tmp_path):
    """Should dask's client still refuse an address the check let through, the half-made client lived until the
    interpreter exited, whose __del__ then waited 40 s and printed ``Exception ignored in: <function
    Client.__del__ ...>`` with a TimeoutError (in a fresh interpreter: that is where it shows)."""
    import subprocess

    script = tmp_path / "half_made.py"
    script.write_text("from wingwatch.campaign import cluster\n"
                      "cluster.check_scheduler_address = lambda address: None  # as if the check let it through\n"
                      "try:\n"
                      "    with cluster.connect(None, '127.0.0.1', None):\n"
                      "        pass\n"
                      "except cluster.ScenarioError as exc:\n"
                      "    print(exc)\n")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "cannot connect to the Dask scheduler at 127.0.0.1" in done.stdout, done.stderr
    assert "Traceback" not in done.stderr and "Client.__del__" not in done.stderr, done.stderr  # what the wait left


@pytest.mark.parametrize("address", ["notanaddress", "tls://127.0.0.1:8799"])
def test_a_client_that_cannot_start_leaves_dask_s_scheduler_setting_as_it_was(campaign_dir, tmp_path, address):
    """It stayed 'dask.distributed': every later dask computation of the process (xarray's netCDF writes in the
    tests that followed) failed with "Requested dask.distributed scheduler but no Client active"."""
    import dask

    before = dask.config.get("scheduler", None)
    result = runner.invoke(app, ["campaign", "run", str(campaign_dir / "small.toml"), "--out", str(tmp_path / "out"),
                                 "--scheduler", address, "--quiet"])
    assert result.exit_code == 2 and dask.config.get("scheduler", None) == before


def test_a_scheduler_address_without_its_port_is_refused_and_a_cluster_without_workers_warned_of(campaign_dir,
                                                                                                 tmp_path):
    """The docs said a host alone was taken with dask's port 8786; dask's client refuses it. A scheduler with no
    worker let the campaign wait silently."""
    from distributed import Client, LocalCluster

    from wingwatch.campaign.execute import check_workers

    result = runner.invoke(app, ["campaign", "run", str(campaign_dir / "small.toml"), "--out", str(tmp_path / "out"),
                                 "--scheduler", "127.0.0.1", "--quiet"])
    assert result.exit_code == 2 and "'127.0.0.1' is not a Dask scheduler address" in said(result)
    with LocalCluster(n_workers=0, processes=False, dashboard_address=None) as empty, Client(empty) as client:
        with pytest.warns(RuntimeWarning, match="the Dask cluster has no worker connected: the batches wait until "
                                                "one joins"):
            check_workers(client)


def test_a_scheduler_address_without_its_scheme_is_taken_as_tcp_as_the_docs_say(campaign_dir, cluster, tmp_path):
    """The docs said an address not of the form tcp://host:port was refused; dask (and the campaign) take it."""
    address = cluster.scheduler_address.removeprefix("tcp://")
    assert address != cluster.scheduler_address
    result = runner.invoke(app, ["campaign", "run", str(write_campaign(campaign_dir, CAMPAIGN.replace(
        "runs = 5", "runs = 1"), "one_run.toml")), "--out", str(tmp_path / "out"), "--scheduler", address])
    assert result.exit_code == 0 and "4 runs in" in said(result) and "on 2 worker(s)" in said(result), result.output
    docs = " ".join((Path(__file__).parents[1] / "docs" / "campaigns.md").read_text().split())
    assert "`host:port` without a scheme is taken as `tcp://host:port`" in docs


def test_a_tls_scheduler_without_credentials_is_refused_naming_the_settings(campaign_dir, tmp_path):
    """tls:// without dask's TLS settings crashed with TypeError: TLS expects a ssl_context argument."""
    result = runner.invoke(app, ["campaign", "run", str(campaign_dir / "small.toml"), "--out", str(tmp_path / "out"),
                                 "--scheduler", "tls://127.0.0.1:8799", "--quiet"])
    assert result.exit_code == 2 and not isinstance(result.exception, TypeError), result.output
    assert "tls://127.0.0.1:8799" in said(result) and "distributed.comm.tls.ca-file" in said(result)
    assert not (tmp_path / "out").exists()


def test_a_sweep_of_a_watching_health_monitor_s_settings_is_warned_of():
    """A health monitor that does not accommodate changes nothing a campaign keeps: sweeping its settings gave
    identical points without a word. With accommodation on (multi_fault), sweeping accommodate, or detection metrics
    kept, no warning."""
    from wingwatch.campaign.plan import IneffectiveSweepWarning

    def planned(scenario, path, values, metrics=None):
        return plan_campaign(parse_campaign({"name": "h", "scenario": scenario, "runs": 1,
                                             "sweep": [{"path": path, "values": values}], **(metrics or {})}))

    with pytest.warns(IneffectiveSweepWarning, match=r"sweep health_confirm \(health\.confirm\): the campaign keeps no "
                                                     r"detection metrics"):
        planned("paper_wind", "health.confirm", [2, 3])
    with warnings.catch_warnings():
        warnings.simplefilter("error", IneffectiveSweepWarning)
        planned("multi_fault", "health.confirm", [2, 3])
        planned("paper_wind", "health.accommodate", [False, True])
        planned("paper_wind", "health.confirm", [3])  # one value: an override, not a sweep
        planned("paper_wind", "health.confirm", [2, 3], {"metrics": {"detection": ["detection_delay"]}})  # kept


def test_a_sweep_of_the_flight_is_warned_of_where_nothing_kept_depends_on_the_input():
    """A sweep of flight.png_gain gave the same numbers at every point without a word: u cancels from the
    estimation error. No warning where an actuator failure, collision handling or kept trajectories of the states
    or inputs let the flight matter."""
    from wingwatch.campaign.plan import IneffectiveSweepWarning

    short = load_scenario("paper_wind").with_overrides(simulation={"duration": 20.0})
    estimates = [short.with_overrides(flight={**short.flight, "png_gain": gain}).build().run() for gain in (2.0, 5.0)]
    assert not np.allclose(estimates[0].u.values, estimates[1].u.values)  # the premise: the flights differ ...
    np.testing.assert_allclose(estimates[0].f_hat.values, estimates[1].f_hat.values, rtol=0, atol=1e-8)  # not f_hat

    def planned(scenario, path, values, **extra):
        return plan_campaign(parse_campaign({"name": "u", "scenario": scenario, "runs": 1,
                                             "sweep": [{"path": path, "values": values}], **extra}))

    for path, values in (("flight.png_gain", [2.0, 5.0]), ("control.source", ["zero", "flight"])):
        with pytest.warns(IneffectiveSweepWarning, match=rf"^sweep {path.replace('.', '_')} \({path}\): it shapes "
                                                         r"only the control input u, and u cancels"):
            planned("paper_wind", path, values)
    with warnings.catch_warnings():
        warnings.simplefilter("error", IneffectiveSweepWarning)
        planned("paper_wind", "flight.png_gain", [2.0, 5.0],
                trajectories={"keep": True, "variables": ["f_hat", "u"], "every": 1.0})  # u kept
        planned("collision", "flight.png_gain", [2.0, 5.0])  # UAVs that collide leave: where depends on the flight
        planned("multi_fault", "flight.png_gain", [2.0, 5.0])  # an actuator failure: the estimator is told u_cmd
        planned("paper_wind", "flight.png_gain", [3.0])  # one value: an override, not a sweep


def test_an_entry_of_a_preset_s_matrix_cannot_be_swept_and_the_error_says_why():
    """model.A[0][0] on paper_wind (the preset model) said "model.A is not a list"."""
    data = {"name": "m", "scenario": "paper_wind", "runs": 1, "sweep": [{"path": "model.A[0][0]", "values": [-0.5]}]}
    with pytest.raises(ScenarioError, match=r"model\.A\[0\]\[0\]: the scenario gives no model\.A \(its preset "
                                            r"provides it\), so it has no entries to set; give the model's A, B, C, E "
                                            r"and F in the scenario, or sweep the whole model\.A"):
        plan_campaign(parse_campaign(data))


def test_a_text_sweep_is_a_text_coordinate_that_selects_and_a_matrix_one_json(tmp_path):
    """A swept graph family was stored JSON-quoted ('"star"'), so results.where(results.graph == "star")
    selected nothing; text is now text, and what is neither text nor number stays JSON (encoding attribute)."""
    from wingwatch.campaign.summary_sweep import varying_parameters

    campaign = parse_campaign({"name": "texts", "scenario": "paper_no_wind", "runs": 1,
                               "sweep": [{"path": "simulation.duration", "values": [30.0]},
                                         {"path": "topology.family", "name": "graph", "values": ["line", "star"]},
                                         {"path": "topology.n_agents", "name": "uavs", "values": [4]},
                                         {"path": "estimator.gains", "name": "gains", "values": ["design"]},
                                         {"path": "model.state_names", "name": "names",
                                          "values": [["a", "b", "c", "d"]]}]})
    run_campaign(campaign, tmp_path, workers=1)
    results = load_campaign_results(tmp_path)
    assert results["graph"].values.tolist() == ["line", "star"] and results["graph"].attrs["encoding"] == "text"
    assert results.where(results.graph == "star", drop=True).sizes["point"] == 1
    assert results["names"].attrs["encoding"] == "json"
    assert json.loads(results["names"].values[0]) == ["a", "b", "c", "d"]
    (graph,) = varying_parameters(summarize(results))
    assert graph.name == "graph" and graph.values == ["line", "star"]


def test_a_bad_batch_size_is_refused_before_anything_is_written(campaign_dir, tmp_path):
    for size in ("-5", "0"):
        result = runner.invoke(app, ["campaign", "run", str(campaign_dir / "small.toml"), "--out", str(tmp_path),
                                     "--batch-size", size, "--quiet"])
        assert result.exit_code == 2 and "Invalid value for '--batch-size'" in result.output, result.output
        assert not (tmp_path / "manifest.json").exists()
    with pytest.raises(ScenarioError, match="batch size must be >= 1, got 0"):  # from Python, the library's check
        run_campaign(load_campaign(campaign_dir / "small.toml"), tmp_path, batch_size=0)
    assert not (tmp_path / "manifest.json").exists()


def test_set_field_changes_only_the_named_field():
    data = load_scenario("paper_wind").model_dump()
    changed = set_field(data, "faults[1].amplitude", 3.5)
    assert changed["faults"][1]["amplitude"] == 3.5 and data["faults"][1]["amplitude"] == 2.0
    changed["faults"][1]["amplitude"] = 2.0
    assert changed == data
    with pytest.raises(ScenarioError, match="^disturbances.wnd: unknown key 'wnd'; keys are damage, wind "
                                            r"\(did you mean 'wind'\?\)$"):
        set_field(data, "disturbances.wnd.enabled", True)


@pytest.mark.parametrize("path, table, meant", [
    ("simulation.durration", SimulationSection, "duration"),
    ("disturbances.wind.static_max", WindSection, "static_max_range"),
    ("faults[0].amplitud", SinusoidFault, "amplitude"),  # paper_wind's faults[0] is a sinusoid: its kind's keys
    ("flight.airsped", None, "airspeed"),
    ("sed", Scenario, "seed"),
])
def test_set_field_refuses_a_misspelt_last_key_with_the_keys_of_its_table(path, table, meant):
    """simulation.durration was written into the scenario and refused later by pydantic as "Extra inputs are not
    permitted", at a sweep point, without the keys the table has; an inner key was already told them."""
    from wingwatch.flight.config import FlightConfig

    data = load_scenario("paper_wind").model_dump()
    table = FlightConfig if table is None else table
    keys = [name for name, field in table.model_fields.items() if not field.exclude]
    assert meant in keys and path.rsplit(".", 1)[-1] not in keys
    with pytest.raises(ScenarioError) as refused:
        set_field(data, path, 10.0)
    assert str(refused.value) == (f"{path}: unknown key {path.rsplit('.', 1)[-1]!r}; keys are {', '.join(keys)} "
                                  f"(did you mean {meant!r}?)")
    assert set_field(data, "estimator.design.rho1", 0.4)["estimator"]["design"] == {"rho1": 0.4}  # any key there


def test_campaign_check_names_the_sweep_entry_of_a_misspelt_last_key(tmp_path):
    """`campaign check` of the path simulation.durration said "sweep point simulation_durration=10: invalid
    scenario: simulation.durration: Extra inputs are not permitted": a sweep point, not the sweep entry."""
    (tmp_path / "c.toml").write_text('scenario = "paper_wind"\nruns = 1\n[[sweep]]\npath = "simulation.durration"\n'
                                     'values = [10.0, 20.0]\n')
    result = runner.invoke(app, ["campaign", "check", str(tmp_path / "c.toml")])
    assert result.exit_code == 2, result.output
    said = " ".join(result.output.split())
    assert said.startswith(f"error: {tmp_path / 'c.toml'}: sweep[0] (simulation.durration = 10): "
                           "simulation.durration: unknown key 'durration'; keys are duration, dt, record_dt,"), said
    assert said.endswith("(did you mean 'duration'?)") and "sweep point" not in said


#: Campaign files whose planning is refused, by what is wrong: (the sweep they add to CAMPAIGN_BASE, the error
#: planning it raises, which a campaign read from a file starts with the file's name).
PLANNING_ERRORS = {
    "a key the scenario does not have": (
        'path = "estimator.muu"\nvalues = [1.2, 2.0]',
        "sweep[0] (estimator.muu = 1.2): estimator.muu: unknown key 'muu'; keys are gains, K1, K2, K3, K4, file, "
        "rho1, rho2, mu, design, poles (did you mean 'mu'?)"),
    "values of the wrong type": (
        'path = "estimator.mu"\nvalues = ["low", "high"]',
        "sweep point estimator_mu=low: invalid scenario:\n  estimator.mu: Input should be a valid number, unable to "
        "parse string as a number"),
    "a point that cannot be built": (
        'path = "simulation.record_dt"\nvalues = [0.1, 0.105]',
        "sweep point simulation_record_dt=0.105 cannot be simulated: invalid scenario:\n  simulation: record_dt "
        "0.105 s must be a multiple of dt 0.01 s"),
}
CAMPAIGN_BASE = 'name = "refused"\nscenario = "short.toml"\nruns = 2\n[[sweep]]\n'


def _planned_and_checked(campaign):
    """Plan ``campaign`` and check its points, as ``campaign check`` and ``campaign run`` do before any run."""
    from wingwatch.campaign.plan import check_points

    check_points(plan_campaign(campaign))


@pytest.mark.parametrize("wrong", sorted(PLANNING_ERRORS))
def test_a_campaign_file_whose_planning_fails_is_named_first_in_the_error(campaign_dir, tmp_path, wrong):
    """Errors of planning (a sweep of an unknown key, values of the wrong type, a point that cannot be built) began
    at the sweep, without the campaign file's name, which those of reading it start with: with several campaign
    files, a user could not tell which was wrong. The same campaign built in Python has no file to name."""
    sweep, expected = PLANNING_ERRORS[wrong]
    path = write_campaign(campaign_dir, CAMPAIGN_BASE + sweep + "\n", "refused.toml")
    with pytest.raises(ScenarioError) as refused:
        _planned_and_checked(load_campaign(path))
    assert str(refused.value) == f"{path}: {expected}"
    with pytest.raises(ScenarioError) as unnamed:
        _planned_and_checked(parse_campaign(tomllib.loads(path.read_text()), source_dir=campaign_dir))
    assert str(unnamed.value) == expected
    result = runner.invoke(app, ["campaign", "run", str(path), "--out", str(tmp_path / "out"), "-q"])
    assert result.exit_code == 2, result.output
    errors = [line for line in result.output.split("\n") if not line.startswith("warning:")]
    assert " ".join(" ".join(errors).split()) == " ".join(f"error: {path}: {expected}".split())
    assert not (tmp_path / "out").exists()


def _one_axis(scenario, path, values):
    """The parsed campaign of one run per point sweeping ``path`` over ``values`` of ``scenario``."""
    return parse_campaign({"name": "axis", "scenario": scenario, "runs": 1,
                           "sweep": [{"path": path, "values": values}]})


@pytest.mark.filterwarnings("ignore::wingwatch.campaign.plan.IneffectiveSweepWarning")  # the flight's: u alone
def test_a_sweep_goes_into_a_flight_table_the_scenario_does_not_write(tmp_path):
    """flight.collision.r_min over a scenario without [flight.collision] said "flight.collision: no field
    'collision'; fields are " (the keys the file writes, none); the table is now created with its defaults, and an
    entry of an array left at its default is an entry of that default."""
    from wingwatch.flight.config import CollisionConfig, FlightConfig

    (tmp_path / "flying.toml").write_text("[simulation]\nduration = 3.0\n[control]\nsource = 'flight'\n")
    points = plan_campaign(_one_axis(str(tmp_path / "flying.toml"), "flight.collision.r_min", [1.0, 2.0])).points
    assert [p.scenario.flight for p in points] == [{"collision": {"r_min": 1.0}}, {"collision": {"r_min": 2.0}}]
    collision = FlightConfig.model_validate(points[1].scenario.flight).collision
    assert collision == CollisionConfig(r_min=2.0) and collision.r_desire == CollisionConfig().r_desire
    points = plan_campaign(_one_axis(str(tmp_path / "flying.toml"), "flight.ground_station[0]", [1.0, 2.0])).points
    assert [p.scenario.flight for p in points] == [{"ground_station": [1.0, 0.0]}, {"ground_station": [2.0, 0.0]}]
    base = load_scenario("paper_wind").flight
    (_, on) = plan_campaign(_one_axis("paper_wind", "flight.collision.enabled", [False, True])).points
    assert on.scenario.flight == {**base, "collision": {"enabled": True}}
    with pytest.raises(ScenarioError) as refused:
        plan_campaign(_one_axis("paper_wind", "flight.colision.enabled", [False, True]))
    assert str(refused.value) == ("sweep[0] (flight.colision.enabled = False): flight.colision: unknown key "
                                  f"'colision'; keys are {', '.join(FlightConfig.model_fields)} (did you mean "
                                  "'collision'?)")


def test_an_entry_of_a_pair_the_scenario_writes_can_be_swept():
    """disturbances.wind.static_max_range[0] said "... is not a list": model_dump() gives the pair as a tuple."""
    written = load_scenario("paper_wind").disturbances.wind.static_max_range
    points = plan_campaign(_one_axis("paper_wind", "disturbances.wind.static_max_range[0]", [-1.0, -2.0])).points
    assert [p.scenario.disturbances.wind.static_max_range for p in points] == [(-1.0, written[1]), (-2.0, written[1])]


def test_an_index_out_of_range_names_the_entries_there_are():
    data = load_scenario("paper_wind").model_dump()
    with pytest.raises(ScenarioError) as refused:
        set_field(data, "actuator_failures[0].onset", 1.0)
    assert str(refused.value) == "actuator_failures[0]: actuator_failures has no entries"
    with pytest.raises(ScenarioError) as refused:
        set_field(data, "faults[3].onset", 1.0)
    assert str(refused.value) == "faults[3]: faults has 3 entries (0..2)"


@pytest.mark.parametrize("path, values, instead", [
    ("simulation.runs", [1, 2], "a campaign runs the campaign file's runs at every point"),
    ("simulation.record", [["x"], ["f"]], "a campaign records what its metrics and kept trajectories read"),
    ("simulation.record_agents", [["F1"], ["F2"]], "a campaign records every UAV (its metrics cover the formation)"),
])
def test_a_sweep_of_a_setting_the_campaign_sets_its_own_way_is_warned_of(path, values, instead):
    """Sweeps of simulation.runs, record and record_agents planned identical points without a word."""
    from wingwatch.campaign.plan import IneffectiveSweepWarning

    name = path.replace(".", "_")
    with pytest.warns(IneffectiveSweepWarning) as raised:
        plan_campaign(_one_axis("paper_wind", path, values))
    ineffective = [str(w.message) for w in raised if w.category is IneffectiveSweepWarning]
    assert len(ineffective) == 1 and ineffective[0].startswith(
        f"sweep {name} ({path}): {instead}, whatever the scenario's {path}, so every value gives the same results; ")
    assert ineffective[0].endswith(", and remove the sweep")
    with warnings.catch_warnings():
        warnings.simplefilter("error", IneffectiveSweepWarning)
        plan_campaign(_one_axis("paper_wind", path, values[:1]))  # one value: an override, not a sweep


def test_campaign_run_names_its_options_and_refuses_a_file_as_out_before_any_warning(campaign_dir, tmp_path):
    """--workers with --scheduler said "give at most one of workers (local cluster), scheduler (address) or
    client"; --out naming a file said "<file>/batches: Not a directory" after the campaign's warnings."""
    ineffective = write_campaign(campaign_dir, 'name = "w"\nscenario = "short.toml"\nruns = 1\n[[sweep]]\n'
                                 'path = "simulation.runs"\nvalues = [1, 2]\n', "ineffective.toml")
    for options, message in [
        (["--out", str(tmp_path / "out"), "--scheduler", "tcp://h:8786", "--workers", "1"],
         "error: give --workers (local cluster) or --scheduler (address), not both: an existing cluster has its own "
         "workers"),
        (["--out", str(ineffective)], f"error: cannot write the campaign's results to {ineffective}: it is a file, "
                                      "not a directory; give the path of a new directory (or of this campaign's "
                                      "results, to resume them)"),
        (["--out", str(ineffective / "sub")], f"error: cannot write the campaign's results to {ineffective / 'sub'}: "
                                              f"{ineffective} is a file, not a directory; give the path of a new "
                                              "directory (or of this campaign's results, to resume them)")]:
        result = runner.invoke(app, ["campaign", "run", str(ineffective), *options, "--quiet"])
        assert result.exit_code == 2 and said(result) == message
    assert not (tmp_path / "out").exists()
    campaign = load_campaign(ineffective)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # refused before the campaign is planned, which warns of its sweep
        refusal = (f"^cannot write the campaign's results to {re.escape(str(ineffective))}: it is a file, "
                   "not a directory;")
        with pytest.raises(ScenarioError, match=refusal):
            run_campaign(campaign, ineffective, workers=1)
        with pytest.raises(ScenarioError) as refused:  # run_campaign's keywords, which take a client too
            run_campaign(campaign, tmp_path / "out", workers=1, scheduler="tcp://h:8786")
    assert str(refused.value) == "give at most one of workers (local cluster), scheduler (address) or client"


def test_random_sweep_points_are_reproducible_and_in_range(campaign_dir):
    text = CAMPAIGN.replace('values = [1.2, 2.0]', 'log_uniform = [0.5, 5.0]') + "[sampling]\npoints = 4\nseed = 9\n"
    plans = [plan_campaign(load_campaign(write_campaign(campaign_dir, text, "random.toml"))) for _ in range(2)]
    mus = [[p.scenario.estimator.mu for p in plan.points] for plan in plans]
    assert len(plans[0].points) == 8 and mus[0] == mus[1]
    assert all(0.5 <= mu <= 5.0 for mu in mus[0]) and len(set(mus[0])) == 4


@pytest.mark.parametrize("path", [None, 3, b"small.toml"])
def test_a_campaign_path_that_is_no_path_is_refused_naming_the_argument(path):
    """load_campaign(None) failed inside pathlib (TypeError: argument should be a str or an os.PathLike object)."""
    with pytest.raises(ScenarioError, match=rf"^load_campaign: path must be a campaign file's path \(a str or "
                                            rf"pathlib\.Path\) or a built-in campaign's name, got "
                                            rf"{type(path).__name__} "):
        load_campaign(path)


def test_builtin_paper_campaign_matches_the_paper_scenarios():
    plan = plan_campaign(load_campaign("paper_wind_seeds"))
    assert plan.n_runs == 2000 and [p.has_wind for p in plan.points] == [False, True]
    for point, name in zip(plan.points, ("paper_no_wind", "paper_wind")):
        expected = load_scenario(name).model_dump(exclude={"name", "description"})
        got = point.scenario.model_dump(exclude={"name", "description"})
        assert got["disturbances"]["wind"]["enabled"] == expected["disturbances"]["wind"]["enabled"]
        got["disturbances"]["wind"] = expected["disturbances"]["wind"] = None  # paper_no_wind lists no wind values
        assert got == expected


# --- summary ----------------------------------------------------------------
def test_summary_statistics_match_an_independent_computation(reference, tmp_path):
    summary = summarize(reference)
    cell = reference["rmse"].isel(point=3).sel(agent="F1", fault="f1").values
    got = summary["rmse"].isel(point=3).sel(agent="F1", fault="f1")
    low, high = stats.t.interval(0.95, cell.size - 1, loc=cell.mean(), scale=stats.sem(cell))
    expected = {"n": cell.size, "mean": cell.mean(), "std": cell.std(ddof=1), "q05": np.percentile(cell, 5),
                "q50": np.median(cell), "q95": np.percentile(cell, 95), "ci_low": low, "ci_high": high}
    for name, value in expected.items():
        assert got.sel(statistic=name).item() == pytest.approx(value, rel=1e-12)
    written = write_summary_figures(reference, summary, tmp_path, metrics=["rmse"])
    names = {p.name for p in written}
    assert {"hist_rmse.png", "hist_rmse.pdf", "rmse_vs_estimator_mu.png", "rmse_vs_wind.pdf"} <= names
    assert all(p.stat().st_size > 1000 for p in written)


def test_summary_csv_writes_the_count_n_as_an_integer(tmp_path):
    from wingwatch.campaign.summary import write_summary

    rmse = np.array([0.1, 0.2, np.nan]).reshape(1, 3, 1, 1)  # (point, run, agent, fault): a run without a value
    results = xr.Dataset({"status": (("point", "run"), np.zeros((1, 3), dtype=np.int8)),
                          "rmse": (("point", "run", "agent", "fault"), rmse)},
                         coords={"point": [0], "run": [0, 1, 2], "agent": ["F1"], "fault": ["f1"],
                                 "point_label": ("point", np.array(["base"], dtype=object)),
                                 "has_wind": ("point", [False])})
    write_summary(summarize(results), tmp_path)
    (row,) = summary_csv_rows(tmp_path)
    assert row["n"] == "2" and float(row["mean"]) == pytest.approx(0.15)


SIZES = """
name = "sizes"
scenario = "short.toml"
runs = 1
[[sweep]]
path = "topology.family"
values = ["line"]
[[sweep]]
path = "flight.formation.shape"
values = ["v"]
[[sweep]]
path = "topology.n_agents"
name = "uavs"
values = [4, 12]
[metrics]
fault = ["rmse"]
disturbance_ratio = false
"""


def test_formations_of_several_sizes_are_loaded_and_summarized_in_formation_order(campaign_dir, tmp_path):
    """With 4 and 12 UAVs the agents came sorted as text (F1, F10, F11, F2, ..., F9, L) in the results, the
    table, summary.nc and summary.csv."""
    from wingwatch.campaign.summary import render_summary_table, write_summary

    _stored_by_run_batch(campaign_dir, tmp_path, SIZES)
    expected = ["L", "F1", "F2", "F3", "F4", "F5", "F6", "F7", "F8", "F9", "F10", "F11"]
    results = load_campaign_results(tmp_path)
    assert results["agent"].values.tolist() == expected
    for point, batch_file in enumerate(sorted((tmp_path / "batches").glob("*.nc"))):  # each label its own value
        with xr.open_dataset(batch_file) as batch:
            agents = batch["agent"].values.tolist()
            assert agents == expected[:4 if point == 0 else 12]
            np.testing.assert_array_equal(results["rmse"].sel(point=point, agent=agents).values,
                                          batch["rmse"].values)
    assert np.isnan(results["rmse"].sel(point=0, agent=expected[4:]).values).all()  # the 4 UAVs' point has 4
    summary = summarize(results)
    write_summary(summary, tmp_path / "summary")
    with xr.open_dataset(tmp_path / "summary" / "summary.nc") as stored:
        assert stored["agent"].values.tolist() == expected
    rows = summary_csv_rows(tmp_path / "summary")
    for point in ("0", "1"):
        assert [row["agent"] for row in rows if row["point"] == point] == expected
    assert [row[1] for row in render_summary_table(summary)] == expected * 2


def test_sweep_coordinates_carry_their_unit_as_cf_units_or_a_comment_in_the_results_and_summary_nc(tmp_path):
    """A sweep coordinate had a long_name but no unit, though the figures label its axis with one: the unit is
    `units` where CF (udunits) reads it (1/s, rad/s, s, m/s), else a comment with its text (UAVs, model units),
    as the metrics' units (metric_labels.unit_attrs), in the results and in summary.nc."""
    from _cf_checks import assert_follows_cf
    from wingwatch.campaign.metric_labels import CF_UNITS, FIELD_UNITS, sweep_axis
    from wingwatch.campaign.store import _point_coords
    from wingwatch.campaign.summary import write_summary

    swept = {"rate": ("faults[1].rate_constant", 0.2), "omega": ("faults[0].angular_frequency", 1.0),
             "onset": ("faults[1].onset", 10.0), "uavs": ("topology.n_agents", 4),
             "amp": ("faults[1].amplitude", 2.0), "mu": ("estimator.mu", 1.2),
             "wind": ("disturbances.wind.enabled", True), "dyn": ("disturbances.wind.dynamic_max_range", [-5.0, 5.0])}
    manifest = {"parameters": [{"name": name, "path": path, "random": False} for name, (path, _) in swept.items()],
                "points": [{"label": "p", "has_wind": True, "values": {name: v for name, (_, v) in swept.items()}}]}
    results = xr.Dataset({"status": (("point", "run"), np.zeros((1, 1), dtype=np.int8)),
                          "rmse": (("point", "run", "agent", "fault"), np.ones((1, 1, 2, 1)))},
                         coords={"run": [0], "agent": ["L", "F1"], "fault": ["f1"]}).assign_coords(
        _point_coords(manifest))
    expected = {"rate": {"units": "1/s"}, "omega": {"units": "rad/s"}, "onset": {"units": "s"},
                "uavs": {"comment": "in UAVs"}, "amp": {"comment": "in model units"},
                "mu": {"comment": "in model units"}, "wind": {},
                "dyn": {"comment": "in m/s"}}  # a JSON text of numbers: units would be of the text
    write_summary(summarize(results), tmp_path)
    with xr.open_dataset(tmp_path / "summary.nc") as stored:
        for ds in (results, stored):
            for name, attrs in expected.items():
                got = {key: ds[name].attrs[key] for key in ("units", "comment") if key in ds[name].attrs}
                assert got == attrs, (name, got)
                assert sweep_axis(name, swept[name][0]).unit in (attrs.get("units", ""), attrs.get("comment", "")[3:])
    assert_follows_cf(tmp_path / "summary.nc")
    # the rule on the whole table: no unit CF cannot read is written as units
    non_cf = {unit for unit in FIELD_UNITS.values() if unit not in CF_UNITS}
    assert non_cf == {"model units", "deg", "m/s²"}


def test_summary_csv_has_a_column_per_swept_parameter_with_the_values_of_summary_nc_in_full(tmp_path):
    """summary.csv had point and point_label only, whose values are rounded (amp=2.02364 for a draw of
    2.0236432494005134 in summary.nc), though the docs say it is the same as summary.nc."""
    from wingwatch.campaign.store import _point_coords
    from wingwatch.campaign.summary import write_summary

    manifest = {"parameters": [{"name": "amp", "path": "faults[1].amplitude", "random": True},
                               {"name": "wind", "path": "disturbances.wind.enabled", "random": False},
                               {"name": "graph", "path": "topology.family", "random": False},
                               {"name": "dyn", "path": "disturbances.wind.dynamic_max_range", "random": False}],
                "points": [{"label": label, "has_wind": wind, "values": values} for label, wind, values in [
                    ("amp=2.02364", True, {"amp": 2.0236432494005134, "wind": True, "graph": "line",
                                           "dyn": [-5.0, 5.0]}),
                    ("amp=1.1", False, {"amp": 1.1, "wind": False, "graph": "star", "dyn": [-15.0, 15.0]})]]}
    results = xr.Dataset({"status": (("point", "run"), np.zeros((2, 2), dtype=np.int8)),
                          "rmse": (("point", "run", "agent", "fault"), np.arange(8.0).reshape(2, 2, 2, 1))},
                         coords={"run": [0, 1], "agent": ["L", "F1"], "fault": ["f1"]}).assign_coords(
        _point_coords(manifest))
    write_summary(summarize(results), tmp_path)
    rows = summary_csv_rows(tmp_path)
    assert list(rows[0])[:7] == ["point", "point_label", "amp", "wind", "graph", "dyn", "agent"]
    with xr.open_dataset(tmp_path / "summary.nc") as stored:
        for row in rows:
            point = int(row["point"])
            assert float(row["amp"]) == stored["amp"].values[point] and row["amp"] == repr(
                stored["amp"].values[point].item())
            assert row["wind"] == str(bool(stored["wind"].values[point])) and row["graph"] == stored["graph"].values[
                point]
            assert json.loads(row["dyn"]) == json.loads(stored["dyn"].values[point])
    assert rows[0]["amp"] == "2.0236432494005134" and rows[0]["point_label"] == "amp=2.02364"


DECAY_SWEEP = """
name = "decay"
scenario = "short.toml"
runs = 1
[[sweep]]
path = "estimator.gains"
values = ["design"]
[[sweep]]
path = "simulation.duration"
values = [1.0]
[[sweep]]
path = "estimator.design.decay_rate"
name = "alpha"
values = [0.5, 3.0]
[metrics]
fault = ["rmse"]
disturbance_ratio = false
"""


def test_a_design_sweep_records_each_point_s_gamma_d_and_certified_gamma(campaign_dir, tmp_path):
    """A decay-rate sweep of designed gains: the results, summary.nc and summary.csv carry per point the gains'
    H-infinity norm d -> e_f and the design's certified gamma, equal to those rebuilt by hand from the stored
    set-up (gains_from_results -> ErrorSystem) and to a design made again here."""
    from wingwatch.campaign.store import load_point_setup
    from wingwatch.campaign.summary import write_summary
    from wingwatch.design import DesignOptions, synthesize_gains
    from wingwatch.estimator import ErrorSystem, IntermediateEstimator
    from wingwatch.provenance import gains_from_results, model_from_results, topology_from_results

    _stored_by_run_batch(campaign_dir, tmp_path, DECAY_SWEEP)
    results = load_campaign_results(tmp_path)
    for point, alpha in enumerate((0.5, 3.0)):
        setup = load_point_setup(tmp_path, point)
        model, topology = model_from_results(setup), topology_from_results(setup)
        errors = ErrorSystem(IntermediateEstimator(model, gains_from_results(setup)), topology)
        by_hand = errors.mode_hinf_norm(inputs=slice(0, model.n_disturbances))
        assert results["gamma_d"].values[point] == pytest.approx(by_hand, rel=1e-9)
        again = synthesize_gains(model, topology, DesignOptions(decay_rate=alpha)).gamma
        assert results["certified_gamma"].values[point] == pytest.approx(again, rel=1e-6)
        assert results["gamma_d"].values[point] <= results["certified_gamma"].values[point]
    assert results["certified_gamma"].values[1] > results["certified_gamma"].values[0]  # faster poles cost gain
    write_summary(summarize(results), tmp_path / "summary")
    with xr.open_dataset(tmp_path / "summary" / "summary.nc") as stored:
        for name in ("gamma_d", "certified_gamma"):
            np.testing.assert_array_equal(stored[name].values, results[name].values)
            assert stored[name].dims == ("point",) and stored[name].attrs["long_name"]
    rows = summary_csv_rows(tmp_path / "summary")
    for row in rows:
        point = int(row["point"])
        assert float(row["gamma_d"]) == results["gamma_d"].values[point]
        assert float(row["certified_gamma"]) == results["certified_gamma"].values[point]
    assert list(rows[0])[:8] == ["point", "point_label", "estimator_gains", "simulation_duration", "alpha",
                                 "estimates_converge", "gamma_d", "certified_gamma"]


DIVERGING = """
name = "diverging"
scenario = "short.toml"
runs = 2
[[sweep]]
path = "health.enabled"
values = [false]
[[sweep]]
path = "estimator.mu"
name = "mu"
values = [1.2, 5.0]
[metrics]
fault = ["rmse"]
disturbance_ratio = false
"""


def test_a_point_whose_estimates_diverge_without_overflowing_is_flagged_not_dropped(campaign_dir, tmp_path):
    """c5.toml with mu = 5 (health off, error system not Hurwitz, warned of at the check): after 30-40 s the
    RMSE was 3e125, recorded as ok and summarized as any other point without a word."""
    from wingwatch.campaign.summary import divergence_notes, write_summary
    from wingwatch.estimator import ErrorSystem, UnstableEstimatorWarning

    with pytest.warns(UnstableEstimatorWarning, match="sweep point mu=5: the estimation error system .* is not "
                                                      "Hurwitz"):  # warned of at the check, as in c5.toml
        plan = _stored_by_run_batch(campaign_dir, tmp_path, DIVERGING, batch_size=2)
    with pytest.warns(UnstableEstimatorWarning):
        hurwitz = [ErrorSystem(sim.estimator, sim.topology).is_hurwitz()
                   for sim in (point.scenario.build() for point in plan.points)]  # an independent verdict
    assert hurwitz == [True, False]
    results = load_campaign_results(tmp_path)
    assert results["estimates_converge"].values.tolist() == [1, 0]
    assert np.isnan(results["certified_gamma"].values).all()  # the printed gains: no design certifies them
    assert np.isfinite(results["gamma_d"].values[0]) and results["gamma_d"].values[1] == np.inf  # not Hurwitz
    assert (results["status"].values == STATUS_OK).all()  # the runs are kept, not dropped nor failed
    diverged = results["rmse"].sel(point=1, agent="F1").values
    assert np.isfinite(diverged).all() and (diverged > 1e6).all()
    summary = summarize(results)
    assert divergence_notes(summary) == [
        "sweep point mu=5: the estimation error system is not stable (eq. 14 not Hurwitz on its graph, or dt too "
        "long for it), or its open-loop unstable plant grows until round-off swamps the estimates within the run "
        "(warned of when the campaign was checked): its estimates diverge, and the statistics of its runs describe "
        "that divergence"]
    write_summary(summary, tmp_path / "summary")
    with xr.open_dataset(tmp_path / "summary" / "summary.nc") as stored:
        assert stored["estimates_converge"].values.tolist() == [1, 0]
        assert stored["estimates_converge"].attrs["flag_meanings"] == "unknown diverge converge"
    assert {(row["mu"], row["estimates_converge"]) for row in summary_csv_rows(tmp_path / "summary")} == {
        ("1.2", "1"), ("5.0", "0")}
    shown = runner.invoke(app, ["campaign", "summarize", str(tmp_path), "--no-figures", "--out",
                                str(tmp_path / "cli")])
    assert shown.exit_code == 0 and "note: sweep point mu=5: the estimation error system is not stable" in said(shown)


def test_the_interval_of_a_metric_that_cannot_be_negative_is_clipped_at_0_and_the_figures_say_so(reference):
    """A relative mean error (100 |mean e_f| / max|f|) had the 95 % t-interval [-21.9, 115]: a mean of non-negative
    values below 0. Its lower end is now clipped at 0 (scipy's interval otherwise), a signed metric's is not, and
    the versus figures' notes say so where an interval was."""
    from wingwatch.campaign.summary_figures import CLIPPED_NOTE, clipped_interval_note

    skewed = reference.copy(deep=True)
    runs = skewed.sizes["run"]
    spread = np.r_[np.full(runs - 1, 0.01), 50.0]  # one large value: t's symmetric interval reaches below 0
    skewed["rmse"].loc[{"agent": "F1", "fault": "f1"}] = np.tile(spread, (skewed.sizes["point"], 1))
    skewed["mean_error"] = skewed["rmse"] - 1.0  # a signed metric, the same spread
    low, high = stats.t.interval(0.95, runs - 1, loc=spread.mean(), scale=stats.sem(spread))
    assert low < 0
    summary = summarize(skewed)
    got = summary["rmse"].isel(point=3).sel(agent="F1", fault="f1")
    assert (got.sel(statistic="ci_low").item(), got.sel(statistic="ci_high").item()) == (0.0, pytest.approx(high))
    signed = summary["mean_error"].isel(point=3).sel(agent="F1", fault="f1")
    assert signed.sel(statistic="ci_low").item() == pytest.approx(low - 1.0)
    assert clipped_interval_note(summary["rmse"]) == [CLIPPED_NOTE] == [
        "intervals clipped to the values a mean can take (0 and up; a fraction at most 1)"]
    assert clipped_interval_note(summarize(reference)["rmse"]) == []
    assert clipped_interval_note(summary["mean_error"]) == []


def test_the_interval_of_a_fraction_is_clipped_at_1():
    """A missed detection is a 0/1 flag: 9 misses in 10 runs gave the t-interval [0.67, 1.13] of a fraction."""
    from wingwatch.campaign.metric_labels import METRIC_LABELS
    from wingwatch.campaign.seed_statistics import run_statistics
    from wingwatch.campaign.summary import STATISTICS
    from wingwatch.campaign.summary_figures import CLIPPED_NOTE, clipped_interval_note

    flags = np.array([[1.0] * 9 + [0.0]])
    low, high = stats.t.interval(0.95, 9, loc=flags.mean(), scale=stats.sem(flags[0]))
    assert high > 1.0
    table = run_statistics(flags, 0.95, METRIC_LABELS["missed_detection"].bounds)
    assert table[0, -2:].tolist() == [pytest.approx(low), 1.0]
    statistics = xr.DataArray(table, dims=("point", "statistic"), coords={"statistic": list(STATISTICS)})
    assert clipped_interval_note(statistics) == [CLIPPED_NOTE]


def test_the_table_says_why_a_relative_error_is_above_100_pct_from_the_fault_sizes(reference):
    """F3's -2 exp(-0.2 t), about 0.01 once its window starts, gives relative errors of thousands of %. Each
    such cell is named with its medians, recomputed here from the runs of the small campaign, and its reason
    decided here from mean |f| / max |f| against 10 %: a fault that has decayed in the window is small there,
    one that persists is poorly estimated. (In the 30 s runs F3's window is 5 s, over which it persists.)"""
    from wingwatch.campaign.summary import POOR_ESTIMATE_NOTE, SMALL_FAULT_NOTE, large_relative_error_notes

    ok = reference["status"] == STATUS_OK
    expected = []
    for name in ("relative_mean_abs_error_pct", "relative_mean_error_pct"):
        medians = reference[name].where(ok).median("run")
        scales, means = (reference[size].where(ok).median("run") for size in ("fault_scale", "fault_mean_abs"))
        for point, agent, fault in itertools.product(range(reference.sizes["point"]), reference["agent"].values,
                                                     reference["fault"].values):
            median = float(medians.isel(point=point).sel(agent=agent, fault=fault))
            if median > 100.0:
                scale, mean = (float(v.isel(point=point).sel(agent=agent, fault=fault)) for v in (scales, means))
                reason = f"{SMALL_FAULT_NOTE} (it has decayed: " if mean < 0.1 * scale else f"{POOR_ESTIMATE_NOTE} ("
                expected.append(f"sweep point {reference['point_label'].values[point]}, {agent}, {fault}: {name} "
                                f"median {median:.3g} %, {reason}median mean |f| = {100 * mean / scale:.2g} % of "
                                f"max|f| = {scale:.2g})")
    notes = large_relative_error_notes(summarize(reference))
    assert sorted(notes) == sorted(expected) and any(", F3, f1: relative_mean_error_pct" in n for n in notes)


def test_a_decayed_fault_is_called_small_and_a_persisting_one_poorly_estimated(reference):
    """The leader's 0.5 cos t against wind gave 243 %, noted "the fault is small", as F3's 9050 %: over the
    paper's 400 s the leader's mean |f| over its window is 2/pi of its max 0.5, it persists, and the note says
    the estimate is poor; F3's -2 exp(-0.2 t) averages 10 (exp(-5) - exp(-80)) / 375 over [25, 400) s, 1.3 % of
    its max 2 exp(-5): it has decayed, the fault is small. The fault sizes are these closed forms, the errors
    the medians the user saw; without fault_mean_abs the note says only that the error exceeds max |f|."""
    from wingwatch.campaign.summary import (ERROR_ABOVE_FAULT_NOTE, POOR_ESTIMATE_NOTE, SMALL_FAULT_NOTE,
                                            large_relative_error_notes)

    paper = reference.drop_vars("relative_mean_error_pct")
    sizes = {"L": (0.5, 1 / np.pi, 243.0), "F3": (2 * np.exp(-5), 10 * (np.exp(-5) - np.exp(-80)) / 375, 9050.0)}
    for name, column in (("fault_scale", 0), ("fault_mean_abs", 1), ("relative_mean_abs_error_pct", 2)):
        values = xr.full_like(paper[name], 1.0)
        for agent, given in sizes.items():
            values.loc[{"agent": agent}] = given[column]
        paper[name] = values
    label = paper["point_label"].values[0]
    notes = large_relative_error_notes(summarize(paper))
    assert notes[:2] == [f"sweep point {label}, L, f1: relative_mean_abs_error_pct median 243 %, {POOR_ESTIMATE_NOTE}"
                         " (median mean |f| = 64 % of max|f| = 0.5)",
                         f"sweep point {label}, F3, f1: relative_mean_abs_error_pct median 9.05e+03 %, "
                         f"{SMALL_FAULT_NOTE} (it has decayed: median mean |f| = 1.3 % of max|f| = 0.013)"]
    assert len(notes) == 2 * paper.sizes["point"]
    assert SMALL_FAULT_NOTE == "above 100 %: the fault is small in the error window"  # the figures' remark
    assert POOR_ESTIMATE_NOTE == "above 100 %: the error exceeds a fault that persists in the error window, a poor " \
                                 "estimate"
    unknown = large_relative_error_notes(summarize(paper.drop_vars("fault_mean_abs")))
    assert unknown[0] == f"sweep point {label}, L, f1: relative_mean_abs_error_pct median 243 %, " \
                         f"{ERROR_ABOVE_FAULT_NOTE} (median max|f| = 0.5)"


def test_campaign_summarize_prints_the_relative_error_notes_under_its_table(reference_dir, reference, tmp_path):
    from wingwatch.campaign.summary import large_relative_error_notes

    shown = runner.invoke(app, ["campaign", "summarize", str(reference_dir), "--no-figures", "--out", str(tmp_path)])
    printed = " ".join(said(shown).split())
    assert shown.exit_code == 0
    notes = large_relative_error_notes(summarize(reference))
    assert notes and all(f"note: {note}" in printed for note in notes)


def test_campaign_summarize_leaves_out_the_metrics_a_point_does_not_define_and_says_so(reference_dir, reference,
                                                                                        tmp_path):
    """The points without wind listed every disturbance ratio as n = 0 and nan: they are left out of the table,
    one note names them and the points, and summary.csv keeps a row for each (n = 0, the statistics nan)."""
    from wingwatch.campaign.batch import RATIO_VARIABLES

    shown = runner.invoke(app, ["campaign", "summarize", str(reference_dir), "--no-figures", "--out", str(tmp_path)])
    assert shown.exit_code == 0, shown.output
    windless = [str(label) for label, wind in zip(reference["point_label"].values, reference["has_wind"].values)
                if not wind]
    assert windless == ["wind=False, estimator_mu=1.2", "wind=False, estimator_mu=2"]
    ratios = list(RATIO_VARIABLES.values())
    table = [line for line in shown.output.splitlines() if "│" in line and any(name in line for name in ratios)]
    assert len(table) == 2 * len(ratios) and not [line for line in table if "wind=False" in line]
    assert ("note: disturbance_peak_ratio, disturbance_pointwise_max_ratio and disturbance_envelope_ratio_max are "
            "defined with wind only: left out of the table at 2 sweep points (wind=False, estimator_mu=1.2; "
            "wind=False, estimator_mu=2); summary.csv keeps their rows, with n = 0 and the statistics nan") in \
        said(shown)
    rows = [row for row in summary_csv_rows(tmp_path) if row["metric"] in ratios]
    assert sorted((row["point_label"], row["metric"]) for row in rows) == sorted(
        (str(label), name) for label in reference["point_label"].values for name in ratios)
    for row in rows:
        ran = str(reference.sizes["run"]) if row["point_label"] not in windless else "0"
        assert row["n"] == ran and (row["mean"] == "nan") == (ran == "0"), row


def test_another_confidence_level_is_the_one_computed_and_quoted(reference):
    """--confidence 0.5: the interval is scipy's 50 % t-interval, and the text that quotes it says 50 %."""
    from wingwatch.campaign.paper_numbers import spread_text

    summary = summarize(reference, confidence=0.5)
    cell = reference["rmse"].isel(point=3).sel(agent="F1", fault="f1").values
    low, high = stats.t.interval(0.5, cell.size - 1, loc=cell.mean(), scale=stats.sem(cell))
    got = summary["rmse"].isel(point=3).sel(agent="F1", fault="f1")
    assert (got.sel(statistic="ci_low").item(), got.sel(statistic="ci_high").item()) == (
        pytest.approx(low, rel=1e-12), pytest.approx(high, rel=1e-12))
    assert summary.attrs["confidence"] == 0.5
    assert "(50 % CI of the mean [" in spread_text(summary, "rmse", 3, agent="F1", fault="f1")


def test_summary_figures_leave_fixed_overrides_out_of_axes_and_legends(reference, tmp_path, monkeypatch):
    import wingwatch.plots.files

    legends = {}
    real_save = wingwatch.plots.files.save_and_clear

    def save(fig, out_dir, name):
        legends[name] = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
        return real_save(fig, out_dir, name)

    monkeypatch.setattr(wingwatch.plots.files, "save_and_clear", save)
    fixed = {"estimator_gains": ("point", np.array(["design"] * reference.sizes["point"], dtype=object))}
    results = reference.assign_coords(fixed)
    written = write_summary_figures(results, summarize(results), tmp_path, metrics=["rmse"])
    assert not any("estimator_gains" in p.name for p in written)
    assert legends["rmse_vs_wind"] and not any("estimator_gains" in text for text in legends["rmse_vs_wind"])


def test_paper_rows_quote_the_paper_against_our_spread(reference):
    with pytest.raises(ScenarioError, match="exactly one sweep point with wind"):
        paper_campaign_rows(summarize(reference))
    summary = summarize(reference.isel(point=[0, 2]))
    rows = paper_campaign_rows(summary)
    assert [row.paper for row in rows] == ["0.26 %", "0.51 %", "up to 60.99"]
    mean = float(reference["relative_mean_error_pct"].isel(point=2).sel(agent="F1", fault="f1").mean())
    assert rows[1].ours.startswith(f"{mean:.3g} ± ")


def test_paper_rows_count_the_seeds_that_reach_the_papers_value(reference):
    """Given the runs, each error row says how many seeds give the paper's value or below, counted here by hand
    from values set for the purpose: a few (named), nearly all (the others named), none; a failed run (NaN) is
    not counted."""
    results = reference.isel(point=[0, 2]).copy(deep=True)
    signed = results["relative_mean_error_pct"]
    signed.loc[{"agent": "F1", "fault": "f1"}] = [[0.1, 0.2, 0.26, 0.3, np.nan], [0.6, 0.5, 9.0, 0.51, 0.52]]
    results["relative_mean_abs_error_pct"].loc[{"agent": "F1", "fault": "f1"}] = 50.0
    cell = {"agent": "F1", "fault": "f1"}
    by_hand = {point: [int(r) for r, v in zip(results["run"].values, signed.isel(point=point).sel(cell).values)
                       if v <= (0.51 if point else 0.26)] for point in (0, 1)}
    assert by_hand == {0: [0, 1, 2], 1: [1, 3]}
    assert seeds_reaching(results, "relative_mean_error_pct", 1, 0.51, **cell) == (by_hand[1], [0, 1, 2, 3, 4])
    rows = paper_campaign_rows(summarize(results), results=results)
    assert "; 3 of 4 seeds (all but run 3) give ≤ 0.26 % as the signed mean, 0 of 5 seeds as the mean |e_f|" \
        in rows[0].remark
    assert "; 2 of 5 seeds (runs 1, 3) give ≤ 0.51 % as the signed mean (those whose wind draw makes the mean of " \
        "d over the window nearly 0" in rows[1].remark and rows[1].remark.endswith(", 0 of 5 seeds as the mean |e_f|")
    assert "docs/metrics.md" in rows[1].remark and "single-run" not in rows[1].remark
    assert "seeds" not in paper_campaign_rows(summarize(results))[1].remark.split("differ")[1]  # no runs: no count


def test_one_seed_is_written_alone_without_a_spread(reference):
    """`wingwatch run paper --seeds 1`: the standard deviation and interval of one value are NaN; the rows say
    that there is no spread instead of printing "± nan"."""
    from wingwatch.campaign.paper_numbers import spread_text
    from wingwatch.report import render_comparison

    one = reference.isel(point=[0, 2], run=[0])
    summary = summarize(one)
    value = one["rmse"].isel(point=1).sel(agent="F1", fault="f1").item()
    assert spread_text(summary, "rmse", 1, agent="F1", fault="f1") == f"{value:.3g} (1 seed: no spread)"
    rows = paper_campaign_rows(summary)
    mean = one["relative_mean_error_pct"].isel(point=1).sel(agent="F1", fault="f1").item()
    assert rows[1].ours.startswith(f"{mean:.3g} (1 seed: no spread) % (signed mean); ")
    assert all("±" not in row.ours and "(1 seed: no spread)" in row.ours for row in rows)
    assert "nan" not in render_comparison(rows) and rows[2].remark.startswith("1 run;")
    assert "so does this row (1 seed)" in rows[0].remark


def test_the_paper_rows_refer_to_a_single_run_row_only_beside_one(reference, tmp_path):
    """paper_comparison.md (campaign summarize) has no single-run row; `wingwatch run paper`'s comparison.md has."""
    from wingwatch.cli_campaign import _paper_rows

    results = reference.isel(point=[0, 2])
    summary = summarize(results)
    alone = paper_campaign_rows(summary)[2].remark
    beside = paper_campaign_rows(summary, beside_single_run=True)[2].remark
    assert beside == "5 runs; the pointwise ratio depends on the 5 % floor, see the single-run row"
    assert alone.startswith("5 runs; the pointwise ratio depends on the 5 % floor: it is taken only where |d| without")
    assert alone.endswith("(docs/metrics.md)")
    (written,) = _paper_rows(summary, tmp_path, results, history="wingwatch campaign summarize mc")
    text = written.read_text(encoding="utf-8")
    assert re.fullmatch(r"Written by wingwatch \S+ on \S+Z: `wingwatch campaign summarize mc`\.", text.splitlines()[-1])
    assert "single-run" not in text and "(docs/metrics.md)" in text
    reaching = len(seeds_reaching(results, "relative_mean_error_pct", 1, 0.51, agent="F1", fault="f1")[0])
    assert f"; {reaching} of 5 seeds" in text and "give ≤ 0.51 % as the signed mean (those whose wind draw" in text


def test_paper_comparison_md_cut_short_keeps_the_older_one_whole(tmp_path, monkeypatch):
    """paper_comparison.md was written in place: a Ctrl-C half-way left half of it under its name, the older
    complete one lost. It is written whole or not at all; uncut, it is render_comparison's text of its rows."""
    from _cut_writes import cut_text_writes

    from wingwatch.cli_campaign import _paper_rows
    from wingwatch.report import ComparisonRow, render_comparison

    rows = [ComparisonRow("F1 maximum average fault estimation error", "0.51 %", "0.5 ± 0.1 %", "signed mean")]
    monkeypatch.setattr("wingwatch.campaign.summary.paper_campaign_rows", lambda summary, results=None: rows)
    attrs = {"wingwatch_version": "1.0", "date_created": "2021-01-01T00:00:00Z", "history": "summarize"}
    monkeypatch.setattr("wingwatch.provenance.file_attrs", lambda history: attrs)
    assert _paper_rows(None, tmp_path) == [tmp_path / "paper_comparison.md"]
    older = (tmp_path / "paper_comparison.md").read_text(encoding="utf-8")
    assert older == render_comparison(rows, "Our numbers are statistics over the campaign's runs (seeds).", attrs)
    cut = cut_text_writes(monkeypatch, "paper_comparison.md")
    with pytest.raises(KeyboardInterrupt):
        _paper_rows(None, tmp_path)
    assert cut and [path.name for path in tmp_path.iterdir()] == ["paper_comparison.md"]
    assert (tmp_path / "paper_comparison.md").read_text(encoding="utf-8") == older


def test_cli_run_and_summarize(campaign_dir, cluster, tmp_path):
    path = write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 2"), "cli.toml")
    out = tmp_path / "out"
    result = runner.invoke(app, ["campaign", "run", str(path), "--out", str(out), "--scheduler",
                                 cluster.scheduler_address, "--batch-size", "2"])
    assert result.exit_code == 0, result.output
    assert "8 runs in 4 batches" in result.output and "0 failed" in result.output
    result = runner.invoke(app, ["campaign", "summarize", str(out), "--no-figures"])
    assert result.exit_code == 0, result.output
    assert "relative_mean_error_pct" in result.output and (out / "summary" / "summary.csv").exists()
    with xr.open_dataset(out / "summary" / "summary.nc", engine="h5netcdf") as ds:
        assert ds["rmse"].sel(statistic="n").values.tolist() == [[[2.0]] * 4] * 4
    assert tomllib.loads(path.read_text())["runs"] == 2


def test_the_client_writes_batch_files_without_a_cluster_lock(cluster, tmp_path, monkeypatch):
    """With a Client active, xarray would guard every variable's write by a distributed Lock (a scheduler
    round trip each); the campaign client writes every batch, so write_results must take a local lock."""
    import dask.distributed
    import distributed

    def no_cluster_lock(*args, **kwargs):
        raise AssertionError("write_results asked the scheduler for a lock")

    monkeypatch.setattr(distributed, "Lock", no_cluster_lock)
    monkeypatch.setattr(dask.distributed, "Lock", no_cluster_lock)  # where xarray imports it from
    batch = Batch(0, np.array([4, 5, 6]))
    results = xr.Dataset({"status": ("run", np.zeros(3, dtype=np.int8))}, coords={"run": batch.runs})
    with distributed.Client(cluster):
        path = CampaignStore(tmp_path).write_batch(batch, results)
    assert path.name == f"{batch.key}.nc"
    written = xr.open_dataset(path, engine="h5netcdf").load()
    provenance = ("wingwatch_version", "date_created", "history")  # the store's (file_attrs)
    assert set(written.attrs) == {*provenance, "Conventions"}
    stored = results.assign_attrs(Conventions=CONVENTIONS).assign_coords(run=results["run"].assign_attrs(
        COORDINATE_ATTRS["run"]))  # what write_results adds for CF
    xr.testing.assert_identical(_without_attrs(written, *provenance), stored)


def test_the_plan_counts_a_runs_records_as_the_simulation_estimates_them():
    """One description of a run's records: the plan's bytes per run are the built simulation's estimate of the
    variables the batch records (and the calm-wind disturbance drawn beside them)."""
    from wingwatch.campaign.config import recorded_variables

    plan = plan_campaign(parse_campaign({"scenario": "multi_fault", "runs": 4,
                                         "trajectories": {"keep": True, "variables": ["x", "wind_speed"]}}))
    point = plan.points[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulation = point.scenario.build()
    names = recorded_variables(plan.campaign.config.metrics, plan.campaign.config.trajectories)
    estimate = simulation.memory_estimate(1, variables=sorted(names)).variables  # the health monitor's too
    recorded = {name: estimate[name] for name in simulation.recorded_channels(sorted(names))}
    assert {"f_equivalent", "x"} <= set(recorded)  # multi_fault fails an actuator
    calm = 8 * simulation.n_records * simulation.topology.n_agents * simulation.estimator.model.n_disturbances
    assert plan.record_bytes_per_run(point) == sum(recorded.values()) + calm


def test_the_default_batch_size_keeps_a_batch_within_memory(tmp_path):
    """Recorded bytes per run by hand: samples x agents x channels x 8; the default batch fits the budget."""
    from wingwatch.campaign.plan import BATCH_RECORD_BUDGET

    samples = 400 * 100  # 400 s recorded every step of 0.01 s: t = 0, 0.01, ..., 399.99
    paper = plan_campaign(parse_campaign({"scenario": "paper_wind", "runs": 1000}))
    assert paper.record_bytes_per_run(paper.points[0]) == samples * 4 * 4 * 8  # f, f_hat, d and d without wind
    assert paper.default_batch_size(2) == paper.default_batch_size(1) == BATCH_RECORD_BUDGET // (samples * 4 * 4 * 8)
    assert paper.default_batch_size(2) == 52  # within memory, below the 125 for 4 per worker and the 200 at most
    coarse = plan_campaign(parse_campaign({"scenario": "paper_wind", "runs": 1000,
                                           "sweep": [{"path": "simulation.record_dt", "values": [0.1]}]}))
    assert coarse.default_batch_size(2) == 125 and coarse.default_batch_size(1) == 200  # 4 per worker, at most 200
    kept = plan_campaign(parse_campaign({"scenario": "paper_wind", "runs": 1000,
                                         "metrics": {"disturbance_ratio": False},
                                         "trajectories": {"keep": True, "variables": ["x", "u"]}}))
    assert kept.record_bytes_per_run(kept.points[0]) == samples * 4 * (1 + 1 + 4 + 1) * 8  # f, f_hat, x (n = 4), u
    text = builtin_scenario_path("paper_wind").read_text()
    text = text[:text.index("[[faults]]")] + text[text.index("[disturbances.damage]"):]  # no faults on named UAVs
    ring = ", ".join(f"[{i}, {(i + 1) % 400}]" for i in range(400))
    text = text.replace('preset = "paper_both_way"   # eq. 28', f"n_agents = 400\nedges = [{ring}]")
    text = text.replace("record_dt = 0.01 ", "record_dt = 0.1 ")  # records every 0.1 s: 4000 of them
    (tmp_path / "ring.toml").write_text(text)
    large = plan_campaign(parse_campaign({"scenario": "ring.toml", "runs": 1000}, source_dir=tmp_path))
    per_run = 4000 * 400 * 4 * 8
    assert large.record_bytes_per_run(large.points[0]) == per_run
    assert large.default_batch_size(2) == BATCH_RECORD_BUDGET // per_run == 5


def test_without_a_disturbance_ratio_a_batch_neither_records_nor_keeps_one(campaign_dir):
    import dataclasses

    from wingwatch.campaign.execute import _task

    plan = plan_campaign(load_campaign(campaign_dir / "small.toml"))
    windy = next(p for p in plan.points if p.has_wind)
    task = _task(plan, next(b for b in plan.batches(3) if b.point == windy.index))
    # a fingerprint of its own: workers cache the built simulation by fingerprint, and other tests
    # reuse this point's with a shortened scenario
    task = dataclasses.replace(task, fingerprint=task.fingerprint + "-ratio")
    with_ratio, without = [run_batch(dataclasses.replace(task, metrics=task.metrics.model_copy(
        update={"disturbance_ratio": ratio}))) for ratio in (True, False)]
    assert np.all(without["status"].values == STATUS_OK)
    assert "disturbance_peak_ratio" in with_ratio and not any(name.startswith("disturbance_") for name in without)
    xr.testing.assert_identical(without, with_ratio.drop_vars([n for n in with_ratio if n.startswith("disturbance_")]))


def test_the_formation_size_campaign_plans_its_graphs():
    plan = plan_campaign(load_campaign("formation_size"))
    graphs = [(p.values["graph"], p.scenario.build_topology().n_agents) for p in plan.points]
    assert graphs == [(family, n) for family in ("line", "star") for n in (4, 8, 16, 32)]
    star = plan.points[-1].scenario.build_topology()
    assert star.neighbours(0).size == 31 and all(star.neighbours(i).tolist() == [0] for i in range(1, 32))
    assert all(p.scenario.estimator.gains == "design" and p.scenario.flight["formation"]["shape"] == "v"
               for p in plan.points)


def test_labels_leave_out_fixed_overrides_and_resuming_goes_by_fingerprint(tmp_path):
    import json

    sweep = [{"path": "estimator.gains", "values": ["design"]},
             {"path": "estimator.mu", "name": "mu", "values": [1.2, 2.0]}]
    plan = plan_campaign(parse_campaign({"scenario": "paper_no_wind", "runs": 2, "sweep": sweep}))
    assert [p.label for p in plan.points] == ["mu=1.2", "mu=2"]
    assert all(p.values["estimator_gains"] == "design" for p in plan.points)
    single = plan_campaign(parse_campaign({"scenario": "paper_no_wind", "runs": 2, "sweep": sweep[:1]}))
    assert [p.label for p in single.points] == ["estimator_gains=design"]  # nothing varies: the overrides
    store = CampaignStore(tmp_path)
    store.prepare(plan, resume=False)
    manifest = json.loads(store.manifest_path.read_text())
    for entry in manifest["points"]:  # as an earlier version labelled them
        entry["label"] = "estimator_gains=design, " + entry["label"]
    store.manifest_path.write_text(json.dumps(manifest))
    store.prepare(plan, resume=True)  # same fingerprints: the same campaign
    other = plan_campaign(parse_campaign({"scenario": "paper_no_wind", "runs": 2,
                                          "sweep": [sweep[0], {**sweep[1], "values": [1.2, 3.0]}]}))
    with pytest.raises(ScenarioError, match=r"changed sweep point\(s\): mu=3"):
        store.prepare(other, resume=True)


def test_campaign_check_lists_the_points_and_the_fixed_overrides(tmp_path):
    result = runner.invoke(app, ["campaign", "check", "formation_size"])
    assert result.exit_code == 0, result.output
    assert "8 sweep point(s) x 20 runs = 160 runs" in result.output
    assert "every point: flight.formation.shape = 'v', estimator.gains = 'design'" in result.output
    assert "  7: graph=star, uavs=32 (seed 2021)" in result.output
    bad = tmp_path / "bad.toml"
    bad.write_text('scenario = "paper_wind"\nruns = 2\n[[sweep]]\npath = "topology.n_agents"\nvalues = [8]\n')
    result = runner.invoke(app, ["campaign", "check", str(bad)])
    assert result.exit_code == 2 and "n_agents needs edges or family" in result.output
    bracketed = tmp_path / "bracketed.toml"
    bracketed.write_text('name = "wind [v2]"\nscenario = "paper_wind"\nruns = 2\n[[sweep]]\n'
                         'path = "faults[1].amplitude"\nvalues = [2.0]\n')
    result = runner.invoke(app, ["campaign", "check", str(bracketed)])
    assert result.exit_code == 0, result.output
    assert "ok: wind [v2]: 1 sweep point(s)" in result.output  # printed as written, not read as rich markup
    assert "every point: faults[1].amplitude = 2.0" in result.output


def test_a_run_with_non_finite_estimates_fails_alone_in_the_batch_metrics():
    """Metrics are computed for a chunk's runs at once; a run whose f_hat holds NaN gets its own error."""
    from wingwatch.campaign.batch import _chunk_metrics
    from wingwatch.campaign.execute import _task

    campaign = parse_campaign({"name": "nan", "scenario": "paper_wind", "runs": 4,
                               "metrics": {"disturbance_ratio": True},
                               "sweep": [{"path": "simulation.duration", "values": [30.0]},
                                         {"path": "health.enabled", "values": [False]}]})
    plan = plan_campaign(campaign)
    task = _task(plan, plan.batches(4)[0])
    sim = task.scenario.build()
    chunks, _ = _simulate(sim, np.arange(4), {"f", "f_hat", "d"})
    chunk = chunks[0].copy(deep=True)
    chunk["f_hat"].loc[{"run": 1}] = np.nan
    calm = np.abs(chunk["d"].transpose("run", ...)) + 1.0
    errors = {}
    metrics = _chunk_metrics(chunk, calm, task, errors)
    assert set(errors) == {1} and "f_hat contains NaN" in str(errors[1])
    assert sorted(metrics) == [0, 2, 3]
    alone = fault_estimation_metrics(chunk.sel(run=2))
    agents = list(chunk["agent"].values)
    for a, agent in enumerate(agents):
        assert metrics[2]["rmse"][a, 0] == alone[agent]["f1"]["rmse"]
    assert np.isfinite(metrics[3]["disturbance_peak_ratio"])


# --- warnings raised on the workers -------------------------------------------
def build_warnings(scenario) -> Counter:
    """(class name, message) -> times building ``scenario`` raises it, here (not through the batch code)."""
    with warnings.catch_warnings(record=True) as raised:
        warnings.simplefilter("always")
        scenario.build()
    return Counter((w.category.__name__, str(w.message)) for w in raised)


class OddPointWarning(UserWarning):
    """What :func:`warns_at` raises: a run-time warning that only some batches raise."""


def warns_at(points: set, task):
    """run_batch, after warning twice of an odd sweep point when the batch is of one of ``points``."""
    if task.point in points:
        for _ in range(2):
            warnings.warn("an odd sweep point", OddPointWarning)
    return run_batch(task)


def test_a_batch_records_the_warnings_of_building_its_point_every_time_and_shows_none(campaign_dir):
    """The second batch of the point reuses the simulation built for the first (a per-thread cache) and still
    records its build's warnings: what a batch records must not depend on which worker ran it."""
    import dataclasses

    from wingwatch.campaign.batch import batch_warnings
    from wingwatch.campaign.execute import _task

    plan = plan_campaign(load_campaign(campaign_dir / "small.toml"))
    tasks = [dataclasses.replace(_task(plan, batch), fingerprint=plan.points[0].fingerprint + "-warned")
             for batch in plan.batches(3) if batch.point == 0]  # its own fingerprint: not built before here
    expected = build_warnings(tasks[0].scenario)
    assert ("BelowThresholdWarning", next(iter(expected))[1]) in expected  # the 30 s paper_wind's advice
    with warnings.catch_warnings(record=True) as shown:
        warnings.simplefilter("always")
        results = [run_batch(task) for task in tasks]
    assert shown == []
    assert len(results) == 2
    for result in results:
        assert Counter({(c, m): n for c, m, n in batch_warnings(result)}) == expected
        assert (result["status"] == STATUS_OK).all()


def test_batches_that_overlap_in_threads_record_each_its_own_warnings_and_restore_the_display():
    """Thread a records first, b begins, a ends, b goes on: catch_warnings(record=True) in each would have
    handed a's warnings to b and shown b's last ones. Meanwhile a thread recording nothing shows its own."""
    from wingwatch.campaign.batch import recorded_warnings

    events = {name: threading.Event() for name in ("a_in", "b_in", "a_out", "main_warned")}
    logs = {}

    def batch_a():
        with recorded_warnings() as log:
            events["a_in"].set()
            events["b_in"].wait(10)
            for k in range(5):
                warnings.warn(f"a {k}", UserWarning)
        events["a_out"].set()
        logs["a"] = [str(w.message) for w in log]

    def batch_b():
        events["a_in"].wait(10)
        with recorded_warnings() as log:
            events["b_in"].set()
            warnings.warn("b 0", UserWarning)
            events["a_out"].wait(10)
            events["main_warned"].wait(10)
            warnings.warn("b 1", UserWarning)
        logs["b"] = [str(w.message) for w in log]

    with warnings.catch_warnings(record=True) as shown:
        warnings.simplefilter("always")
        before = (list(warnings.filters), warnings.showwarning)
        threads = [threading.Thread(target=batch_a), threading.Thread(target=batch_b)]
        for thread in threads:
            thread.start()
        events["a_out"].wait(10)
        warnings.warn("main", UserWarning)  # while b records
        events["main_warned"].set()
        for thread in threads:
            thread.join(10)
        assert (list(warnings.filters), warnings.showwarning) == before
    assert logs == {"a": [f"a {k}" for k in range(5)], "b": ["b 0", "b 1"]}
    assert [str(w.message) for w in shown] == ["main"]


@pytest.mark.parametrize("failing", [{2}, {0, 1, 2}])
def test_a_batch_re_run_run_by_run_records_the_warnings_of_every_attempt(campaign_dir, monkeypatch, failing):
    """Runs [0, 1, 2] at once warn and fail, then each alone warns: 1 + 3 warnings; kept when all runs fail."""
    import dataclasses

    from wingwatch.campaign.batch import batch_warnings
    from wingwatch.campaign.execute import _task
    from wingwatch.simulate import Simulation

    original = Simulation.run

    def warns_then_fails(self, runs=1, **options):
        runs_here = np.atleast_1d(runs)
        warnings.warn(f"simulating {runs_here.size} run(s)", RuntimeWarning)
        if failing & set(runs_here.tolist()):
            raise FloatingPointError("diverged")
        return original(self, runs, **options)

    monkeypatch.setattr(Simulation, "run", warns_then_fails)
    plan = plan_campaign(load_campaign(campaign_dir / "small.toml"))
    task = dataclasses.replace(_task(plan, plan.batches(3)[0]), fingerprint=plan.points[0].fingerprint + "-attempts")
    result = run_batch(task)
    recorded = {(c, m): n for c, m, n in batch_warnings(result) if c == "RuntimeWarning"}
    assert recorded == {("RuntimeWarning", "simulating 3 run(s)"): 1, ("RuntimeWarning", "simulating 1 run(s)"): 3}
    assert result["status"].values.tolist() == [int(r in failing) for r in (0, 1, 2)]


def test_a_warning_some_batches_raise_is_reported_with_their_number_and_the_results_do_not_change(
        reference, campaign_dir, cluster, tmp_path):
    from wingwatch.campaign.store import campaign_warnings

    campaign = load_campaign(campaign_dir / "small.toml")
    plan = plan_campaign(campaign)
    batches = Counter(batch.point for batch in plan.batches(3))
    odd = ("OddPointWarning", point_message(plan, 1, "an odd sweep point"))  # named by its point
    expected_count, expected_batches = Counter({odd: 2 * batches[1]}), Counter({odd: batches[1]})
    for point in plan.points:
        built = {(category, point_message(plan, point.index, message)): n
                 for (category, message), n in build_warnings(point.scenario).items()}
        expected_count.update({kind: n * batches[point.index] for kind, n in built.items()})
        expected_batches.update(dict.fromkeys(built, batches[point.index]))
    report = run_campaign(campaign, tmp_path, scheduler=cluster.scheduler_address, batch_size=3,
                          batch_function=functools.partial(warns_at, {1}))
    assert report.batches == sum(batches.values()) and report.earlier_batches == 0
    assert {(w.category, w.message): (w.count, w.batches) for w in report.warnings} == {
        kind: (expected_count[kind], expected_batches[kind]) for kind in expected_count}
    rows = campaign_warnings(tmp_path)
    assert {row.point for row in rows if row.category == "OddPointWarning"} == {1}
    assert sum(row.count for row in rows if row.category == "OddPointWarning") == 2 * batches[1]
    assert len({row.batch for row in rows}) == sum(batches.values())
    xr.testing.assert_identical(load_campaign_results(tmp_path, trajectories=True), reference)


class BrokenPointError(RuntimeError):
    """What :func:`warns_then_raises` raises."""


def warns_then_raises(points: set, task):
    """run_batch, except for a batch of one of ``points``: it warns, then raises before simulating."""
    if task.point in points:
        warnings.warn("an odd sweep point", OddPointWarning)
        raise BrokenPointError("this point cannot be run today")
    return run_batch(task)


def test_a_batch_function_that_raises_fails_its_runs_and_keeps_the_warnings_it_raised(campaign_dir, cluster,
                                                                                     tmp_path):
    campaign = load_campaign(campaign_dir / "small.toml")
    plan = plan_campaign(campaign)
    report = run_campaign(campaign, tmp_path, scheduler=cluster.scheduler_address, batch_size=3,
                          batch_function=functools.partial(warns_then_raises, {1}))
    results = load_campaign_results(tmp_path)
    failed = results["status"].sel(point=1).values
    assert (failed == STATUS_FAILED).all() and (results["status"].sel(point=0).values == STATUS_OK).all()
    assert report.runs_failed == failed.size
    assert all(kind == "BrokenPointError" for kind in results["error_type"].sel(point=1).values.ravel())
    assert all("cannot be run today" in message for message in results["error_message"].sel(point=1).values.ravel())
    odd = [w for w in report.warnings if w.category == "OddPointWarning"]
    batches = sum(batch.point == 1 for batch in plan.batches(3))
    assert [(w.message, w.count, w.batches) for w in odd] == [
        (point_message(plan, 1, "an odd sweep point"), batches, batches)]
    assert sum(row.count for row in campaign_warnings(tmp_path) if row.category == "OddPointWarning") == batches


def test_resuming_reports_the_warnings_of_the_batches_written_before(campaign_dir, cluster, tmp_path):
    campaign = load_campaign(write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 1"), "one.toml"))
    with pytest.raises(KeyboardInterrupt):
        run_campaign(campaign, tmp_path, scheduler=cluster.scheduler_address, batch_size=1, on_batch=Interrupt(2),
                     batch_function=functools.partial(warns_at, {0, 1, 2, 3}))
    report = run_campaign(campaign, tmp_path, scheduler=cluster.scheduler_address, batch_size=1, resume=True)
    assert (report.earlier_batches, report.batches) == (2, 2)
    odd = [w for w in report.warnings if w.message.endswith(": an odd sweep point")]  # one per sweep point
    assert (sum(w.count for w in odd), sum(w.batches for w in odd)) == (4, 2)  # the first session's
    advice = [w for w in report.warnings if w.category == "BelowThresholdWarning"]
    assert sum(w.batches for w in advice) == 4  # each point's batch records its point's advice, in either session


@pytest.mark.filterwarnings("default::wingwatch.scenario.BelowThresholdWarning")  # shown, as outside the tests
def test_the_command_line_prints_each_batch_warning_once_with_the_batches_that_raised_it(
        campaign_dir, cluster, tmp_path, monkeypatch):
    """The build advice is shown by the points' checks, before the cluster starts, and not again after the
    batches; the warning only point 1's batch raised is shown once, with its count, after the runs."""
    import wingwatch.campaign

    path = write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 1"), "one.toml")
    plan = plan_campaign(load_campaign(path))
    advice = {point_message(plan, point.index, message) for point in plan.points
              for _, message in build_warnings(point.scenario)}
    monkeypatch.setattr(wingwatch.campaign, "run_campaign",
                        functools.partial(run_campaign, batch_function=functools.partial(warns_at, {1})))
    result = runner.invoke(app, ["campaign", "run", str(path), "--out", str(tmp_path), "--scheduler",
                                 cluster.scheduler_address, "--batch-size", "1"])
    assert result.exit_code == 0, result.output
    output = said(result)
    assert output.count("an odd sweep point") == 1
    assert f"warning: {point_message(plan, 1, 'an odd sweep point')} (raised 2 times in 1 of 4 batches)" in output
    assert output.index("an odd sweep point") < output.index("4 runs in 4 batches")
    assert advice and all(output.count(" ".join(message.split())) == 1 for message in advice)


def test_spawned_workers_show_no_warning_and_the_command_line_shows_it_once(campaign_dir, tmp_path):
    """A spawned worker does not inherit the command line's display: before, it printed Python's warnings."""
    import subprocess

    path = write_campaign(campaign_dir, 'name = "spawned"\nscenario = "short.toml"\nruns = 2\n', "spawned.toml")
    (advice,) = {message for _, message in build_warnings(load_scenario(campaign_dir / "short.toml"))}
    done = subprocess.run([sys.executable, "-m", "wingwatch", "campaign", "run", str(path), "--out",
                           str(tmp_path / "out"), "--workers", "1", "--start-method", "spawn", "--quiet"],
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")})
    assert done.returncode == 0, done.stderr[-3000:]
    shown = " ".join(done.stderr.split())
    assert shown.count(" ".join(advice.split())) == 1 and "warning: health:" in shown
    assert "Warning" not in shown  # Python's format names the class: file:line: BelowThresholdWarning: ...


def test_run_campaign_shows_no_warning_of_its_points_checks_and_reports_them(campaign_dir, cluster, tmp_path):
    """run_campaign(load_campaign("c4.toml"), dir, client=client) showed a BelowThresholdWarning per point as
    ordinary Python warnings, though the docs say run_campaign shows none: its report lists them."""
    from distributed import Client

    from wingwatch.scenario import BelowThresholdWarning

    campaign = load_campaign(write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 1"), "quiet.toml"))
    expected = [point_message(plan_campaign(campaign), point.index, message)
                for point in plan_campaign(campaign).points for category, message in build_warnings(point.scenario)
                if category == BelowThresholdWarning.__name__]
    told = []
    with warnings.catch_warnings(record=True) as shown, Client(cluster) as client:
        warnings.simplefilter("always")
        report = run_campaign(campaign, tmp_path, client=client, on_warning=told.append)
    assert not [w for w in shown if issubclass(w.category, BelowThresholdWarning)], [str(w.message) for w in shown]
    reported = [w.message for w in report.check_warnings if w.category == BelowThresholdWarning.__name__]
    assert len(expected) == 4 and reported == expected  # one per point, in the points' order, each once
    assert [w.message for w in told if w.category == BelowThresholdWarning.__name__] == expected
    assert all(w.count == 1 and w.batches == 0 for w in report.check_warnings)


def test_a_threaded_cluster_in_this_process_leaves_the_batches_warnings_to_it(campaign_dir, threads_cluster, tmp_path):
    """A worker thread of the caller's own process records nothing: recording there swaps the process's warning
    state under the caller's own blocks (a `pytest.warns` around a resume lost its warning, 2 runs in 8 under
    load). The batch's warning reaches the caller's block instead, and the files record none."""
    path = write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 1"), "threads.toml")
    with pytest.warns(OddPointWarning, match="an odd sweep point"):
        report = run_campaign(load_campaign(path), tmp_path, scheduler=threads_cluster.scheduler_address,
                              batch_size=1, batch_function=functools.partial(warns_at, {1}))
    assert report.runs_failed == 0 and list(report.warnings) == []
    assert campaign_warnings(tmp_path) == []


def test_a_sweep_of_a_renamed_fault_key_sets_the_new_key_with_a_warning():
    """`faults[2].rate` (the old name of an exponential fault's rate_constant) added a second key, refused as
    given twice; it now sweeps rate_constant, as the path with the new name does."""
    from wingwatch.scenario import RenamedKeyWarning

    def points(path):
        data = {"name": "rates", "scenario": "paper_no_wind", "runs": 1,
                "sweep": [{"path": path, "name": "rate", "values": [0.1, 0.3]}]}
        return plan_campaign(parse_campaign(data)).points

    with pytest.warns(RenamedKeyWarning, match=r"faults\[2\]\.rate: rate is now called rate_constant"):
        old = points("faults[2].rate")
    new = points("faults[2].rate_constant")
    assert [p.scenario.faults[2].rate_constant for p in old] == [0.1, 0.3]
    assert [p.fingerprint for p in old] == [p.fingerprint for p in new]


@pytest.mark.parametrize("start_method", ["fork", "spawn"])
def test_an_embedded_clusters_workers_record_their_warnings_however_they_start(campaign_dir, tmp_path, start_method):
    """A forked worker inherits copies of the campaign's Scheduler and Client: they run nothing there, and must not
    make the worker take itself for a thread of the caller's process (it then recorded nothing: the default,
    forked, cluster lost every warning of its batches)."""
    path = write_campaign(campaign_dir, 'name = "embedded"\nscenario = "short.toml"\nruns = 2\n', "embedded.toml")
    expected = {message for _, message in build_warnings(load_scenario(campaign_dir / "short.toml"))}
    report = run_campaign(load_campaign(path), tmp_path, workers=1, start_method=start_method)
    assert report.start_method == start_method and expected
    assert {w.message for w in report.warnings} == expected
    assert {row.message for row in campaign_warnings(tmp_path)} == expected


def test_the_warm_up_on_a_threaded_cluster_leaves_the_callers_warnings_alone(campaign_dir, threads_cluster):
    """client.run's function runs on the event loop of the caller's own process there: recording would swap the
    process's warning state under the caller's block, which then saw nothing."""
    from distributed import Client

    from wingwatch.campaign.execute import _warm_worker
    from wingwatch.scenario import BelowThresholdWarning

    scenario = load_scenario(campaign_dir / "short.toml")
    with Client(threads_cluster) as client, pytest.warns(BelowThresholdWarning):
        client.run(_warm_worker, scenario)


def test_sweeping_a_renamed_key_by_both_names_is_refused():
    """faults[2].rate and faults[2].rate_constant passed the swept-twice check; the first was recorded as a
    sweep parameter and never applied."""
    data = {"name": "both", "scenario": "paper_no_wind", "runs": 1,
            "sweep": [{"path": "faults[2].rate", "values": [0.1]},
                      {"path": "faults[2].rate_constant", "values": [0.2]}]}
    with pytest.raises(ScenarioError, match=r"faults\[2\]\.rate and faults\[2\]\.rate_constant both set "
                                            r"faults\[2\]\.rate_constant"):
        plan_campaign(parse_campaign(data))


def test_an_infinite_metric_is_left_out_of_every_statistic_alike():
    """A run whose RMSE overflowed to inf (finite states): n and the mean left it out, the quantiles kept it
    (q50 of the wrong set, q95 NaN) with numpy's RuntimeWarning."""
    from scipy import stats as scipy_stats

    from wingwatch.campaign.seed_statistics import run_statistics
    from wingwatch.campaign.summary import STATISTICS

    values = np.array([[2.0, np.inf, 5.0, 3.0, np.nan, 7.0]])
    finite = np.array([2.0, 5.0, 3.0, 7.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = dict(zip(STATISTICS, run_statistics(values, 0.95)[0]))
    half = scipy_stats.t.ppf(0.975, finite.size - 1) * finite.std(ddof=1) / np.sqrt(finite.size)
    expected = {"n": 4, "mean": finite.mean(), "std": finite.std(ddof=1), "q05": np.quantile(finite, 0.05),
                "q50": np.median(finite), "q95": np.quantile(finite, 0.95), "ci_low": finite.mean() - half,
                "ci_high": finite.mean() + half}
    assert got == pytest.approx(expected)


def test_the_points_checks_name_the_point_of_each_warning_when_there_are_several(campaign_dir):
    """A warning of one sweep point's scenario (its faults below J_th, say) named no point: the user could not
    tell which of the points it belonged to. A campaign of one point keeps the message as it is."""
    from wingwatch.campaign.plan import check_points

    plan = plan_campaign(load_campaign(campaign_dir / "small.toml"))
    assert len(plan.points) > 1
    with warnings.catch_warnings(record=True) as shown:
        warnings.simplefilter("always")
        check_points(plan)
    expected = {point_message(plan, p.index, message) for p in plan.points for _, message in build_warnings(p.scenario)}
    assert expected and {str(w.message) for w in shown} == expected
    assert all(any(str(w.message).startswith(f"sweep point {p.label}: ") for p in plan.points) for w in shown)
    one = plan_campaign(load_campaign(write_campaign(campaign_dir, 'name = "one"\nscenario = "short.toml"\nruns = 1\n',
                                                     "one_point.toml")))
    assert point_message(one, 0, "as it is") == "as it is"


# --- writing fails, reading fails, resuming with other settings ---------------------------------------------------
def test_a_full_disk_stops_the_run_with_one_line_naming_the_file_and_the_resume(campaign_dir, cluster, tmp_path,
                                                                                 monkeypatch):
    """netCDF-C raises RuntimeError('NetCDF: HDF error') on a full disk: it was a traceback naming no file. The disk
    fills at the second batch file (after the points' set-up files, written first)."""
    real, calls = xr.Dataset.to_netcdf, []

    def full_disk(self, path, *args, **kwargs):
        calls.append(path)
        if len([call for call in calls if "batches" in str(call)]) < 2:
            return real(self, path, *args, **kwargs)
        Path(path).write_bytes(b"\x89HDF\r\n")  # what reached the disk before it filled
        raise RuntimeError("NetCDF: HDF error")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", full_disk)
    out, file = tmp_path / "out", campaign_dir / "small.toml"
    result = runner.invoke(app, ["campaign", "run", str(file), "--out", str(out), "--scheduler",
                                 cluster.scheduler_address, "--batch-size", "5", "--quiet"])
    assert result.exit_code == 2 and "Traceback" not in result.output, result.output
    before, error = said(result).split("error: ", 1)  # the one error, after the points' warnings only (their mu
    assert error.startswith("cannot write batch file") and "error:" not in error  # is not the printed gains')
    assert not before.split("warning: ")[0] and all(w.startswith("sweep point ") for w in before.split("warning: ")[1:])
    assert f"{out / 'batches'}/p000" in said(result) and "(RuntimeError: NetCDF: HDF error)" in said(result)
    assert "the disk is full or HDF5 failed; the batches finished before are kept in" in said(result)
    assert (f"finish with: wingwatch campaign run {file} --out {out} --scheduler {cluster.scheduler_address} "
            "--batch-size 5 --quiet --resume") in said(result)
    assert len(list((out / "batches").glob("*.nc"))) == 1 and not list((out / "batches").glob("*.partial"))


def test_summarize_prints_the_table_first_and_writes_elsewhere_with_out(campaign_dir, tmp_path, monkeypatch):
    """On a read-only results directory it was a traceback (OSError: Read-only file system) and no table."""
    from wingwatch.campaign import summary as summary_module

    _stored_campaign(campaign_dir, tmp_path / "c")
    monkeypatch.setattr(summary_module, "write_summary", lambda summary, out, history: (_ for _ in ()).throw(
        OSError(30, "Read-only file system", str(out))))
    result = runner.invoke(app, ["campaign", "summarize", str(tmp_path / "c"), "--no-figures"])
    assert result.exit_code == 2 and "Traceback" not in result.output, result.output
    assert "statistics over runs" in result.output and result.output.index("statistics") < result.output.index(
        "error:")
    assert f"cannot write the summary to {tmp_path / 'c' / 'summary'} ({tmp_path / 'c' / 'summary'}: Read-only " \
        "file system); the table above is complete; write the summary files elsewhere with --out DIR" in said(result)
    monkeypatch.setattr(summary_module, "write_summary", lambda summary, out, history: (_ for _ in ()).throw(
        OSError(28, "No space left on device")))  # no file name: it said "(None: No space left on device)"
    result = runner.invoke(app, ["campaign", "summarize", str(tmp_path / "c"), "--no-figures"])
    assert f"cannot write the summary to {tmp_path / 'c' / 'summary'} (No space left on device)" in said(result)
    monkeypatch.undo()
    result = runner.invoke(app, ["campaign", "summarize", str(tmp_path / "c"), "--no-figures", "--out",
                                 str(tmp_path / "elsewhere")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "elsewhere" / "summary.csv").exists() and not (tmp_path / "c" / "summary").exists()


def test_a_truncated_batch_file_is_named_with_the_resume_that_runs_it_again(campaign_dir, tmp_path):
    """It said "...is not a netCDF file of results (...); wingwatch run writes one as results.nc"."""
    _, store = _stored_campaign(campaign_dir, tmp_path)
    cut = store.batch_dir / "p0000_r0000003-0000004.nc"
    cut.write_bytes(cut.read_bytes()[:100])
    result = runner.invoke(app, ["campaign", "summarize", str(tmp_path), "--no-figures"])
    assert result.exit_code == 2 and "Traceback" not in result.output, result.output
    assert f"batch file {cut} cannot be read" in said(result) and "results.nc" not in said(result)
    assert f"'wingwatch campaign run CAMPAIGN_FILE --out {tmp_path} --resume' runs its runs again (and renames " \
        "the file to p0000_r0000003-0000004.nc.unreadable)" in said(result)
    for reading in (lambda: load_campaign_results(tmp_path), lambda: campaign_warnings(tmp_path)):
        with pytest.raises(SimulationError, match="resume' runs its runs again"):
            reading()


@pytest.mark.parametrize("old,new,told", [
    ("every = 1.0", "every = 2.0", "trajectories.every: 1.0 then, 2.0 now"),
    ("[trajectories]", "[metrics]\nhold = 3.0\n[trajectories]", "metrics.hold: 5.0 then, 3.0 now"),
], ids=["trajectories", "metrics"])
def test_resuming_with_other_metrics_or_trajectories_settings_names_them_not_the_points(campaign_dir, tmp_path,
                                                                                         old, new, told):
    """It said "changed sweep point(s): ..." naming every point, whose scenarios had not changed."""
    _, store = _stored_campaign(campaign_dir, tmp_path)
    plan = plan_campaign(parse_campaign(tomllib.loads(CAMPAIGN.replace(old, new)), source_dir=campaign_dir))
    with pytest.raises(ScenarioError, match=re.escape(f"keeps differ from those its stored runs were computed with "
                                                      f"({told}),")) as caught:
        store.check(plan, resume=True)
    assert "sweep point" not in str(caught.value) and "another output directory" in str(caught.value)
    moved = plan_campaign(parse_campaign(tomllib.loads(CAMPAIGN.replace("[1.2, 2.0]", "[1.2, 3.0]")),
                                         source_dir=campaign_dir))
    with pytest.raises(ScenarioError, match=r"changed sweep point\(s\): wind=False, estimator_mu=3, "):
        store.check(moved, resume=True)


FOUR_METRICS = 'fault = ["rmse", "mean_error", "fault_scale", "convergence_time"]'
TWO_METRICS = 'fault = ["rmse", "mean_error"]'


def _with(metrics: str = "", edits: dict[str, str] | None = None) -> str:
    """The small campaign with ``metrics`` as its ``[metrics]`` section and the ``edits`` (old text: new) made."""
    text = CAMPAIGN.replace("[trajectories]", f"[metrics]\n{metrics}\n[trajectories]")
    for old, new in (edits or {}).items():
        text = text.replace(old, new)
    return text


WITHOUT_TRAJECTORIES = {"keep = true": "keep = false"}


@pytest.mark.parametrize("stored,resumed", [
    (_with(FOUR_METRICS), _with('fault = ["convergence_time", "fault_scale", "rmse", "mean_error"]')),
    (_with(), _with('agents = ["L", "F1", "F2", "F3"]')),
    (_with(edits=WITHOUT_TRAJECTORIES),
     _with(edits={**WITHOUT_TRAJECTORIES, "every = 1.0": "every = 7.0", '"wind_speed", ': ""})),
    (_with(), _with("settle = 5\nhold = 5.0\ntolerance_fraction = 0.05\ndisturbance_ratio = true",
                    edits={"runs = 5": "runs = 5\nfirst_run = 0\ncommon_random_numbers = true"})),
    (_with(TWO_METRICS), _with(TWO_METRICS + "\nhold = 2.0\ntolerance_fraction = 0.2")),
    (_with(), _with(edits={'["d", "wind_speed", "f_hat"]': '["f_hat", "d", "wind_speed", "d"]'})),
], ids=["fault-order", "agents-default", "trajectories-not-kept", "explicit-defaults", "unread-convergence-settings",
        "variables-order"])
@pytest.mark.filterwarnings("ignore::wingwatch.scenario.UnusedSettingWarning")  # of the unread settings: tested apart
def test_resuming_accepts_a_campaign_file_changed_in_what_cannot_alter_a_stored_result(campaign_dir, tmp_path,
                                                                                     stored, resumed):
    """Resume refused metrics.fault in another order, agents written out as the default, trajectory settings
    changed while keep = false, and settings given explicitly as their defaults."""
    assert list(load_scenario(campaign_dir / "short.toml").build_topology().labels) == ["L", "F1", "F2", "F3"]
    _, store = _stored_campaign(campaign_dir, tmp_path, text=stored)
    store.prepare(_plan(campaign_dir, resumed), resume=True)
    assert store.finished() == {0: {0, 1, 2, 3, 4}}  # the stored runs count as done
    assert store.manifest()["campaign_file"] == resumed
    then, now = (_batch_of_first_run(_plan(campaign_dir, text)) for text in (stored, resumed))
    xr.testing.assert_identical(then[sorted(then.data_vars)], now[sorted(now.data_vars)])  # what a batch stores


def _batch_of_first_run(plan) -> xr.Dataset:
    """What a batch of run 0 of the plan's first point stores (its warnings and attributes left out)."""
    from wingwatch.campaign.batch import BatchTask

    point, config = plan.points[0], plan.campaign.config
    task = BatchTask(point.index, point.fingerprint, point.scenario, np.array([0]), config.metrics,
                     config.trajectories)
    result = run_batch(task)
    return result.drop_vars([name for name in result.variables if str(name).startswith("warning")]).drop_attrs()


@pytest.mark.parametrize("stored,resumed,told", [
    (_with('agents = ["L", "F1"]'), _with('agents = ["F1", "L"]'),
     'metrics.agents: ["L", "F1"] then, ["F1", "L"] now'),  # the order of the stored agent coordinate
    (_with(FOUR_METRICS), _with(TWO_METRICS),
     'metrics.fault: ["rmse", "mean_error", "fault_scale", "convergence_time"] then, ["rmse", "mean_error"] now'),
    (_with(TWO_METRICS), _with(TWO_METRICS + "\nsettle = 2.0"), "metrics.settle: 5.0 then, 2.0 now"),
    (_with(TWO_METRICS), _with(TWO_METRICS.replace('"]', '", "convergence_time"]')),  # hold is read now, unchanged
     'metrics.fault: ["rmse", "mean_error"] then, ["rmse", "mean_error", "convergence_time"] now'),
    (_with(), _with(edits=WITHOUT_TRAJECTORIES), "trajectories.keep: true then, false now"),
    (_with(), _with(edits={'["d", "wind_speed", "f_hat"]': '["d", "f_hat"]'}),
     'trajectories.variables: ["d", "wind_speed", "f_hat"] then, ["d", "f_hat"] now'),
], ids=["agents-order", "fewer-metrics", "settle", "convergence-time-added", "keep", "fewer-variables"])
@pytest.mark.filterwarnings("ignore::wingwatch.scenario.UnusedSettingWarning")  # keep = false: tested apart
def test_resuming_still_refuses_a_change_of_what_each_run_keeps_naming_it(campaign_dir, tmp_path, stored, resumed,
                                                                          told):
    _, store = _stored_campaign(campaign_dir, tmp_path, text=stored)
    with pytest.raises(ScenarioError, match=re.escape(f"computed with ({told}),")):
        store.check(_plan(campaign_dir, resumed), resume=True)


def test_resuming_refuses_sweep_values_in_another_order_as_they_number_the_points(campaign_dir, tmp_path):
    _, store = _stored_campaign(campaign_dir, tmp_path)
    swapped = _plan(campaign_dir, CAMPAIGN.replace("[1.2, 2.0]", "[2.0, 1.2]"))
    with pytest.raises(ScenarioError, match=r"changed sweep point\(s\): wind=False, estimator_mu=2, "
                                            r"wind=False, estimator_mu=1.2, wind=True, estimator_mu=2, "
                                            r"wind=True, estimator_mu=1.2\)"):
        store.check(swapped, resume=True)


def _fingerprint_as_written(point, config) -> str:
    """A point's fingerprint as earlier code (up to commit 6672003) wrote it: its scenario and the settings as
    written, hashed."""
    import hashlib

    scenario = point.scenario.model_dump(mode="json")
    del scenario["simulation"]["record_agents"]  # a setting earlier code did not have
    content = {"scenario": scenario, "source_dir": point.scenario.source_dir,
               "metrics": {name: value for name, value in config.metrics.model_dump(mode="json").items()
                           if name != "detection"},  # a setting earlier code did not have
               "trajectories": config.trajectories.model_dump(mode="json")}
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16]


def _as_written_by_earlier_code(directory: Path, plan) -> list[str]:
    """Give the campaign in ``directory`` the fingerprints earlier code wrote, in its manifest and batch files."""
    import netCDF4

    fingerprints = [_fingerprint_as_written(point, plan.campaign.config) for point in plan.points]
    manifest_path = directory / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    for entry, old in zip(manifest["points"], fingerprints):
        entry["fingerprint"] = old
    manifest_path.write_text(json.dumps(manifest))
    for path in (directory / "batches").glob("*.nc"):
        with netCDF4.Dataset(path, "a") as ds:
            ds.setncattr("fingerprint", fingerprints[int(ds.getncattr("point"))])
    return fingerprints


def test_a_campaign_directory_written_by_earlier_code_still_resumes(reference, campaign_dir, cluster, tmp_path):
    """Its fingerprints hash the settings as written: resuming it unchanged goes on with them; a change is refused
    naming what changed, the settings as written included."""
    two = load_campaign(write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 2"), "two.toml"))
    run_campaign(two, tmp_path, scheduler=cluster.scheduler_address)
    old = _as_written_by_earlier_code(tmp_path, plan_campaign(two))
    assert old != [point.fingerprint for point in plan_campaign(two).points]
    store = CampaignStore(tmp_path)
    with pytest.raises(ScenarioError, match=r"changed sweep point\(s\): wind=False, estimator_mu=3, "
                                            r"wind=True, estimator_mu=3\)"):
        store.check(_plan(campaign_dir, CAMPAIGN.replace("[1.2, 2.0]", "[3.0, 2.0]")), resume=True)
    with pytest.raises(ScenarioError, match=re.escape("computed with (trajectories.variables: "
                                                      '["d", "wind_speed", "f_hat"] then, ["f_hat", "d", '
                                                      '"wind_speed"] now),')):
        store.check(_plan(campaign_dir, CAMPAIGN.replace('"d", "wind_speed", "f_hat"', '"f_hat", "d", "wind_speed"')),
                    resume=True)
    report = run_campaign(load_campaign(campaign_dir / "small.toml"), tmp_path, scheduler=cluster.scheduler_address,
                          resume=True)
    assert report.runs_done == 12
    assert [entry["fingerprint"] for entry in store.manifest()["points"]] == old
    for path in store.batch_dir.glob("*.nc"):
        with xr.open_dataset(path) as ds:
            assert ds.attrs["fingerprint"] == old[ds.attrs["point"]], path.name
    xr.testing.assert_identical(load_campaign_results(tmp_path, trajectories=True).drop_attrs(),
                                reference.drop_attrs())


def test_the_manifest_and_the_results_say_which_sweep_axes_are_random(campaign_dir, tmp_path):
    """The figures guessed it from the values; the campaign file says it."""
    text = CAMPAIGN.replace("[trajectories]", "[[sweep]]\npath = \"faults[1].amplitude\"\nname = \"amplitude\"\n"
                                              "uniform = [1.0, 3.0]\n[sampling]\npoints = 2\n[trajectories]")
    _, store = _stored_campaign(campaign_dir, tmp_path, text=text)
    assert [(p["name"], p["random"]) for p in store.manifest()["parameters"]] == [
        ("wind", False), ("estimator_mu", False), ("amplitude", True)]
    results = load_campaign_results(tmp_path)
    assert {name: results[name].attrs["sweep"] for name in ("wind", "estimator_mu", "amplitude")} == {
        "wind": "grid", "estimator_mu": "grid", "amplitude": "random"}
    assert summarize(results)["amplitude"].attrs["sweep"] == "random"  # summary.nc keeps it for the figures
    manifest = store.manifest()
    for parameter in manifest["parameters"]:  # as written by earlier code
        del parameter["random"]
    store.manifest_path.write_text(json.dumps(manifest))
    assert "sweep" not in load_campaign_results(tmp_path)["amplitude"].attrs  # the figures then guess
    manifest["parameters"][0]["random"] = "no"
    store.manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(ScenarioError, match=r"parameters\[0\]: 'random' is str, not bool"):
        store.manifest()


# --- what a resumed campaign says, how it sizes its batches -------------------------------------------------------
def test_resuming_sizes_the_default_batches_by_the_runs_left(reference, campaign_dir, cluster, tmp_path):
    """One point left with 200 runs on two workers ran as one batch of 200: the size went by all the runs."""
    paper = plan_campaign(load_campaign("paper_wind_seeds"))  # 2 points x 1000 runs
    assert paper.default_batch_size(2) == 52 and paper.default_batch_size(2, runs_to_do=200) == 25  # 52: memory
    two = load_campaign(write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 2"), "two.toml"))
    run_campaign(two, tmp_path, scheduler=cluster.scheduler_address)
    report = run_campaign(load_campaign(campaign_dir / "small.toml"), tmp_path, scheduler=cluster.scheduler_address,
                          resume=True)
    assert report.runs_done == 12 and report.batch_size == 2  # 12 runs left: 4 batches per worker, not 20 runs
    xr.testing.assert_identical(load_campaign_results(tmp_path, trajectories=True), reference)


def test_the_closing_line_of_a_resume_gives_the_largest_batch_run_and_the_failures_then_and_in_all(
        campaign_dir, cluster, tmp_path):
    """It said "of up to 4" for batches of 3, and "2 failed" above "... failed" lines counting earlier runs too."""
    text = CAMPAIGN.replace('path = "estimator.mu"\nvalues = [1.2, 2.0]',
                            'path = "faults[0].amplitude"\nname = "amplitude"\nvalues = [0.5, 1e308]\n'
                            '[[sweep]]\npath = "health.enabled"\nvalues = [false]')
    run_campaign(load_campaign(write_campaign(campaign_dir, text.replace("runs = 5", "runs = 2"), "fail2.toml")),
                 tmp_path, scheduler=cluster.scheduler_address)
    result = runner.invoke(app, ["campaign", "run", str(write_campaign(campaign_dir, text, "fail5.toml")), "--out",
                                 str(tmp_path), "--scheduler", cluster.scheduler_address, "--batch-size", "4",
                                 "--resume"])
    assert result.exit_code == 0, result.output
    assert "12 runs in 4 batches of up to 3 on 2 worker(s)" in said(result)
    assert "8 already done; 6 failed in this call, 10 in all" in said(result)


def test_a_ctrl_c_while_a_batch_is_written_lets_the_file_be_written_then_stops(campaign_dir, cluster, tmp_path,
                                                                               monkeypatch):
    """A KeyboardInterrupt inside xarray's write left its file lock taken: closing the file then waited forever."""
    import signal

    real = CampaignStore.write_batch

    def interrupted(self, batch, result):
        signal.raise_signal(signal.SIGINT)  # Ctrl-C as the write begins
        return real(self, batch, result)

    monkeypatch.setattr(CampaignStore, "write_batch", interrupted)
    shown = []  # the progress bar showed one batch fewer than was written (5/40 with 6 batch files)
    with pytest.raises(KeyboardInterrupt):
        run_campaign(load_campaign(campaign_dir / "small.toml"), tmp_path, scheduler=cluster.scheduler_address,
                     batch_size=5, progress=lambda done, total, failed: shown.append((done, total)))
    assert len(CampaignStore(tmp_path).batch_files()) == 1 and int((load_campaign_results(tmp_path)["status"]
                                                                   == STATUS_OK).sum()) == 5
    assert shown[-1] == (5, 20) and CampaignStore(tmp_path).runs_saved() == (5, 20)


@two_cores
def test_a_ctrl_c_in_a_terminal_prints_no_worker_log_and_the_interrupted_line_last(campaign_dir, tmp_path):
    """A terminal sends SIGINT to the whole process group: the workers printed tracebacks and dask's
    "Async instruction ... ended with CancelledError", and the progress bar's last line came after ours."""
    import signal
    import subprocess

    path = write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 30"), "long.toml")
    out = tmp_path / "out"
    command = [sys.executable, "-m", "wingwatch", "campaign", "run", str(path), "--out", str(out), "--workers", "2",
               "--batch-size", "1"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               start_new_session=True, env=os.environ | {"COLUMNS": "200"})
    try:
        while not list(out.glob("batches/*.nc")) and process.poll() is None:
            time.sleep(0.05)
        os.killpg(process.pid, signal.SIGINT)
        output = process.communicate(timeout=120)[0]
    finally:
        process.kill()
    lines = [line for line in output.splitlines() if line.strip() and not line.startswith("warning:")]
    assert process.returncode == 130, output
    saved = len(list(out.glob("batches/*.nc")))  # batches of one run
    assert lines[-1] == (f"interrupted: {saved} of 120 runs saved in {out}; resume with --resume: wingwatch "
                         f"campaign run {path} --out {out} --workers 2 --batch-size 1 --resume"), output
    assert re.search(rf"runs\b.* {saved}/120 ", lines[-2]), output  # the bar counts the batch written last too
    assert "CancelledError" not in output and "Traceback" not in output and "KeyboardInterrupt" not in output


def _worker_processes(pid: int, running: str = "") -> int:
    """How many child processes of ``pid`` are not multiprocessing's resource tracker (dask's worker processes),
    and whose command line holds ``running`` (``spawn_main``: a spawned one that runs Python, not yet its copy of
    ``pid`` before its exec)."""
    import psutil

    def worker(command: str) -> bool:
        return "resource_tracker" not in command and running in command

    try:
        return sum(worker(" ".join(child.cmdline())) for child in psutil.Process(pid).children())
    except psutil.Error:  # ended meanwhile
        return 0


def _importing_dask(pid: int) -> bool:
    """Whether process ``pid`` has loaded asyncio's C module, which ``wingwatch.cli`` does not import and the
    campaign's modules (dask's distributed) do: the command is importing them (seconds on a busy machine)."""
    try:
        return "/_asyncio." in Path(f"/proc/{pid}/maps").read_text()
    except OSError:  # ended meanwhile, or no /proc
        return True


#: Moments of a campaign's start-up to press Ctrl-C at: what the command has reached, polled.
START_UP_MOMENTS = {
    "importing": lambda pid, out: _importing_dask(pid),
    "a worker forked": lambda pid, out: _worker_processes(pid) >= 1,
    "both workers forked": lambda pid, out: _worker_processes(pid) >= 2,
    "the manifest written": lambda pid, out: (out / "manifest.json").exists(),  # the points' set-ups are written
    # --start-method spawn: a new interpreter that imports site, distributed and wingwatch for seconds
    "a spawned worker importing": lambda pid, out: _worker_processes(pid, "spawn_main") >= 1,  # then 0.3 s more
}


@pytest.mark.slow
@two_cores
@pytest.mark.parametrize("moment", START_UP_MOMENTS)
def test_one_ctrl_c_anywhere_in_the_start_up_ends_the_campaign_with_its_line(campaign_dir, tmp_path, moment):
    """One SIGINT to the process group, as a terminal sends it, ended a campaign at every moment of its start-up:
    one while a point's set-up was written left xarray's file lock taken and the campaign waiting on it without a
    word; one inside dask's start left a half-started cluster whose close at exit printed a traceback, and forked
    workers not yet ignoring Ctrl-C printed theirs; one while importing ended it silently (typer's exit 130); one
    while spawned workers imported (--start-method spawn) let each print its KeyboardInterrupt traceback first."""
    import signal
    import subprocess

    path = write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 30"), "start_up.toml")
    out = tmp_path / "out"
    method = ["--start-method", "spawn"] if "spawned" in moment else []
    process = subprocess.Popen([sys.executable, "-m", "wingwatch", "campaign", "run", str(path), "--out", str(out),
                                "--workers", "2", *method, "-q"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True, start_new_session=True, env=os.environ | {"COLUMNS": "300"})
    try:
        while process.poll() is None and not START_UP_MOMENTS[moment](process.pid, out):
            time.sleep(0.002)
        time.sleep(0.3 if method else 0.0)  # a new interpreter sets its Ctrl-C handler a moment after it begins
        os.killpg(process.pid, signal.SIGINT)
        try:
            output = process.communicate(timeout=60)[0]  # a guard against the hang: it takes seconds
        except subprocess.TimeoutExpired:
            pytest.fail(f"the campaign interrupted at '{moment}' did not end within 60 s")
    finally:
        process.kill()
        process.wait()
    lines = [line for line in output.splitlines() if line.strip() and not line.startswith("warning:")]
    assert process.returncode == 130, output
    if (out / "manifest.json").exists():
        saved = CampaignStore(out).runs_saved()[0]
        assert lines == [f"interrupted: {saved} of 120 runs saved in {out}; resume with --resume: wingwatch campaign "
                         f"run {path} --out {out} {shlex.join(['--workers', '2', *method])} --quiet --resume"], output
    else:
        assert len(lines) == 1 and lines[0] in ("interrupted before the campaign started: nothing was written",
                                                "interrupted before the command started: nothing was written"), output
        assert not out.exists() or not any(out.rglob("*.nc"))


@pytest.mark.slow
@linux_only
def test_a_ctrl_c_while_spawned_workers_start_ends_the_campaign_without_waiting_for_them(campaign_dir, tmp_path):
    """A Ctrl-C while the embedded cluster spawned its workers (here one that hangs in its sitecustomize, as an
    import from a stalled file system would) waited for dask's wait for the start to return to Python code (every
    10 s), then 10 s more for the start, before it stopped the workers: over 20 s. Now the campaign ends with its
    line at once, well within the timeout, and leaves no worker behind."""
    import signal
    import subprocess

    import psutil

    hanging = tmp_path / "hanging"
    hanging.mkdir()
    (hanging / "sitecustomize.py").write_text(  # in the workers' interpreters only, not in multiprocessing's helpers
        "import sys, time\nif any('spawn_main' in arg for arg in sys.orig_argv):\n    time.sleep(3600)\n")
    out = tmp_path / "out"
    environment = os.environ | {"PYTHONPATH": os.pathsep.join(filter(None, [str(hanging),
                                                                        os.environ.get("PYTHONPATH")]))}
    process = subprocess.Popen([sys.executable, "-m", "wingwatch", "campaign", "run", str(campaign_dir / "small.toml"),
                                "--out", str(out), "--workers", "1", "--start-method", "spawn", "-q"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
                               env=environment)
    workers: list = []
    try:
        while process.poll() is None and not workers:
            time.sleep(0.01)
            workers = [child for child in psutil.Process(process.pid).children()
                       if "spawn_main" in " ".join(child.cmdline())]
        time.sleep(0.5)  # the worker hangs, the cluster's start waits for it
        os.killpg(process.pid, signal.SIGINT)
        try:
            output = process.communicate(timeout=15)[0]  # the Ctrl-C took over 20 s
        except subprocess.TimeoutExpired:
            pytest.fail("the campaign interrupted while its spawned worker started did not end within 15 s")
    finally:
        process.kill()
        process.wait()
        for worker in workers:
            with contextlib.suppress(psutil.Error):
                worker.kill()
    lines = [line for line in output.splitlines() if line.strip() and not line.startswith("warning:")]
    assert workers and process.returncode == 130, output
    assert lines == ["interrupted before the campaign started: nothing was written"], output
    assert not [worker for worker in workers if worker.is_running() and worker.status() != psutil.STATUS_ZOMBIE]


def test_a_random_draw_that_cannot_be_simulated_is_recorded_as_failed_and_a_grid_point_refused(campaign_dir, cluster,
                                                                                                tmp_path):
    """A draw of mu = 3.4 (the error system not Hurwitz: the health monitor has no threshold) refused the whole
    campaign, which the file cannot drop; with the monitor off the same point ran, and failed as it diverged."""
    random = CAMPAIGN.replace("values = [1.2, 2.0]", "uniform = [1.5, 3.5]").replace("runs = 5", "runs = 1") + \
        "[sampling]\npoints = 3\nseed = 1\n"  # mu = 2.52364, 3.40093, 1.78832
    path = write_campaign(campaign_dir, random, "random_mu.toml")
    checked = runner.invoke(app, ["campaign", "check", str(path)])
    assert checked.exit_code == 0, checked.output
    for wind in ("False", "True"):
        assert f"warning: sweep point wind={wind}, estimator_mu=3.40093: every run will be recorded as failed with " \
               "ScenarioError: invalid scenario: health: the error system (eq. 14) built from these gains with " \
               "rho1 = 0.5, rho2 = 0.5, mu = 3.40093 is not Hurwitz: the largest real part of its poles is " in \
               said(checked)
    report = run_campaign(load_campaign(path), tmp_path, scheduler=cluster.scheduler_address)
    assert sum(w.category == FailingPointWarning.__name__ and "estimator_mu=3.40093" in w.message
               for w in report.check_warnings) == 2  # with wind and without
    results = load_campaign_results(tmp_path)
    bad = results["estimator_mu"].values > 3
    assert report.runs_failed == 2 and (results["status"].values[bad] == STATUS_FAILED).all()
    assert (results["status"].values[~bad] == STATUS_OK).all()
    assert all("not Hurwitz" in message for message in results["error_message"].values[bad].ravel())
    for text, told in ((CAMPAIGN.replace("values = [1.2, 2.0]", "values = [1.2, 3.4]"),  # a grid point: the file's
                        "sweep point wind=False, estimator_mu=3.4 cannot be simulated: invalid scenario: health: the "
                        "error system "
                        "(eq. 14) built from these gains with rho1 = 0.5, rho2 = 0.5, mu = 3.4 is not Hurwitz"),
                       (random.replace("[1.5, 3.5]", "[3.0, 4.0]"),  # no draw can be: the range's doing
                        "at wind = False, every random draw of the sweep cannot be simulated (sweep point "
                        "wind=False, estimator_mu=3."),
                       (random.replace('path = "disturbances.wind.enabled"\nname = "wind"\nvalues = [false, true]',
                                       'path = "simulation.record_dt"\nname = "rdt"\nvalues = [0.1, 0.105]').replace(
                           "keep = true", "keep = false"),  # a grid value no draw can run with: the file's
                        "at rdt = 0.105, every random draw of the sweep cannot be simulated (sweep point rdt=0.105, "
                        "estimator_mu=2.52364 cannot be simulated: invalid scenario: simulation: record_dt 0.105 s "
                        "must be a multiple of dt 0.01 s): drop these values from the sweep, or change the random "
                        "ranges")):
        refused = runner.invoke(app, ["campaign", "check", str(write_campaign(campaign_dir, text, "refused.toml"))])
        assert refused.exit_code == 2 and told in said(refused) and "Traceback" not in refused.output, refused.output
        assert "every run will be recorded as failed" not in said(refused)  # no warning the refusal contradicts


def test_sampling_settings_without_a_random_axis_are_warned_of():
    """[sampling] points = 5 with a grid only gave 2 points without a word."""
    from wingwatch.scenario import UnusedSettingWarning

    grid = {"scenario": "paper_wind", "runs": 1, "sweep": [{"path": "estimator.mu", "values": [1.0, 1.2]}]}
    with pytest.warns(UnusedSettingWarning, match=r"sampling.points = 5 unused: no sweep parameter is random .* the "
                                                  r"grid gives 2 sweep point\(s\)"):
        assert len(plan_campaign(parse_campaign(grid | {"sampling": {"points": 5}})).points) == 2
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnusedSettingWarning)
        plan_campaign(parse_campaign(grid))  # no [sampling]: nothing to warn of
        plan_campaign(parse_campaign({**grid, "sweep": grid["sweep"] + [{"path": "faults[1].amplitude",
                                                                        "uniform": [1, 3]}],
                                      "sampling": {"points": 2}}))


@pytest.mark.parametrize("tables, warned", [
    ({"metrics": {"fault": ["rmse"], "hold": 2.0, "tolerance_fraction": 0.3}},
     "metrics.hold = 2.0, metrics.tolerance_fraction = 0.3 unused: only convergence_time reads them, and "
     "metrics.fault does not keep it; add convergence_time to metrics.fault, or remove them"),
    ({"metrics": {"fault": [], "settle": 3.0}},
     "metrics.settle = 3.0 unused: only the fault metrics read it, and metrics.fault keeps none; remove it"),
    ({"trajectories": {"keep": False, "every": 0.5, "variables": ["f"]}},
     "trajectories.every = 0.5, trajectories.variables = ['f'] unused: trajectories.keep = false keeps no "
     "trajectory; set keep = true to keep them, or remove them"),
    ({"trajectories": {"every": 2.0}}, "trajectories.every = 2.0 unused: trajectories.keep = false keeps no"),
])
def test_settings_that_nothing_reads_are_warned_of_as_sampling_without_a_random_axis(tables, warned):
    """c9.toml's hold and tolerance_fraction without convergence_time, and every and variables with keep = false,
    were accepted without a word; they are what the results' fingerprint leaves out."""
    from wingwatch.campaign.plan import result_settings
    from wingwatch.scenario import UnusedSettingWarning

    campaign = parse_campaign({"scenario": "paper_wind", "runs": 1, **tables})
    with pytest.warns(UnusedSettingWarning) as caught:
        plan_campaign(campaign)
    assert [str(w.message) for w in caught if w.category is UnusedSettingWarning] == [
        next(str(w.message) for w in caught if str(w.message).startswith(warned))]
    stored = result_settings(campaign.config, campaign.scenario)  # what resuming compares leaves them out too
    for setting in re.findall(r"(\w+)\.(\w+) = ", warned.split(" unused:")[0]):
        assert setting[1] not in stored[setting[0]]


@pytest.mark.parametrize("tables", [
    {"metrics": {"fault": ["convergence_time"], "hold": 2.0, "tolerance_fraction": 0.3, "settle": 1.0}},
    {"trajectories": {"keep": True, "every": 1.0, "variables": ["f"]}},
    {"metrics": {"settle": 3.0}},
])
def test_settings_that_are_read_are_not_warned_of(tables):
    from wingwatch.scenario import UnusedSettingWarning

    with warnings.catch_warnings():
        warnings.simplefilter("error", UnusedSettingWarning)
        plan_campaign(parse_campaign({"scenario": "paper_wind", "runs": 1, **tables}))


def test_the_table_leaves_out_the_disturbance_ratios_when_no_point_has_wind(reference):
    """Without wind at any point every disturbance_* row read n = 0 and nan."""
    from wingwatch.campaign.summary import render_summary_table, undefined_notes

    windless = summarize(reference.isel(point=np.flatnonzero(~reference["has_wind"].values)))
    metrics = {row[3] for row in render_summary_table(windless)}
    assert "rmse" in metrics and not {m for m in metrics if m.startswith("disturbance_")}
    assert undefined_notes(windless) == [
        "disturbance_peak_ratio, disturbance_pointwise_max_ratio and disturbance_envelope_ratio_max are defined with "
        "wind only: left out of the table at every sweep point; summary.csv keeps their rows, with n = 0 and the "
        "statistics nan"]
    windy = summarize(reference.isel(point=np.flatnonzero(reference["has_wind"].values)))
    assert "disturbance_peak_ratio" in {row[3] for row in render_summary_table(windy)}
    assert undefined_notes(windy) == []


def test_the_paper_campaign_keeps_no_convergence_time_which_its_gains_never_reach():
    """Its table had rows of nan: with the paper's gains the error never stays in the 5 % band for 5 s."""
    campaign = load_campaign("paper_wind_seeds")
    assert "convergence_time" not in campaign.config.metrics.fault
    assert "never stays within the 5 % band" in " ".join(campaign.source_text.replace("#", "").split())


def test_a_manifest_that_cannot_be_written_is_one_error_naming_it(campaign_dir, tmp_path, monkeypatch):
    """A full disk at the manifest was a bare "[Errno 28] No space left on device", and left manifest.json.partial."""
    from wingwatch.errors import ResultsWriteError

    plan = plan_campaign(load_campaign(campaign_dir / "small.toml"))
    real = Path.write_text

    def full_disk(self, *args, **kwargs):
        if self.name.endswith(".partial"):
            real(self, "")  # as a full disk leaves it: created, empty
            raise OSError(28, "No space left on device")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full_disk)
    with pytest.raises(ResultsWriteError, match=r"cannot write the campaign's manifest .*manifest.json \(No space "
                                                r"left on device\): the disk is full"):
        CampaignStore(tmp_path / "c").prepare(plan, resume=False)
    assert not list((tmp_path / "c").glob("*.partial"))


def test_random_draws_that_repeat_a_point_are_warned_of():
    """integers = [10, 11] with 6 points must repeat values: those points were counted twice without a word."""
    from wingwatch.campaign.plan import RepeatedDrawWarning

    data = {"scenario": "paper_wind", "runs": 1, "sampling": {"points": 6, "seed": 1},
            "sweep": [{"path": "faults[1].onset", "integers": [10, 11]}]}
    with pytest.warns(RepeatedDrawWarning, match=r"sweep point\(s\) repeat another's values"):
        plan = plan_campaign(parse_campaign(data))
    onsets = [point.values["faults_1_onset"] for point in plan.points]
    assert len(set(onsets)) < len(onsets)
    with pytest.warns(RepeatedDrawWarning) as caught:
        plan_campaign(parse_campaign(data))
    later = next(k for k, onset in enumerate(onsets) if onset in onsets[:k])  # names the point it repeats
    assert f"(point {later}, as point {onsets.index(onsets[later])})" in str(caught[0].message)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RepeatedDrawWarning)
        plan_campaign(parse_campaign({**data, "sweep": [{"path": "faults[1].onset", "uniform": [10, 11]}]}))


def test_resuming_a_finished_campaign_runs_nothing_and_starts_no_cluster(campaign_dir, tmp_path, monkeypatch):
    """It printed "0 runs in 0 batches of up to 0 on 2 worker(s)" after starting a cluster for nothing."""
    from wingwatch.campaign import execute

    every = tuple((point, list(range(5))) for point in range(4))  # small.toml: 4 points of 5 runs
    _stored_campaign(campaign_dir, tmp_path / "c", batches=every)
    monkeypatch.setattr(execute, "connect", lambda *args, **kwargs: pytest.fail("a cluster was started"))
    result = runner.invoke(app, ["campaign", "run", str(campaign_dir / "small.toml"), "--out", str(tmp_path / "c"),
                                 "--resume"])
    assert result.exit_code == 0, result.output
    assert "nothing to run: all 20 runs already have results in" in " ".join(result.output.split())


def test_batch_files_and_loaded_campaigns_hold_no_set_up_of_the_runs(reference, campaign_dir):
    """The model, gains and graph that Simulation.run records (wingwatch.provenance) stay out of the batches: each
    point's scenario is in the manifest, and a graph's edges, one list per batch, would not concatenate over
    points of other formation sizes."""
    from wingwatch.campaign.execute import _task
    from wingwatch.provenance import SETUP_VARIABLES

    plan = plan_campaign(load_campaign(campaign_dir / "small.toml"))
    batch = run_batch(_task(plan, next(iter(plan.batches(3)))))
    for ds in (batch, reference):
        assert not set(SETUP_VARIABLES) & set(ds.variables) and not {"edge", "state_from"} & set(ds.dims)
    assert "traj_f_hat" in batch and "traj_f_hat" in reference  # trajectories kept, set-up not


def test_kept_trajectories_keep_the_units_of_their_channels(reference, campaign_dir, tmp_path):
    """The paper's d is in m/s (docs/math.md), its fault f has no unit the paper gives: a batch file holds the units
    as coordinates and attributes, and so does the loaded campaign."""
    from wingwatch.campaign.execute import _task
    from wingwatch.results import write_results

    plan = plan_campaign(load_campaign(campaign_dir / "small.toml"))
    task = _task(plan, next(b for b in plan.batches(3) if plan.points[b.point].has_wind))
    with xr.open_dataset(write_results(run_batch(task), tmp_path / "batch.nc")) as batch:
        assert batch["traj_d"]["disturbance_units"].values.tolist() == ["m/s"]
        assert batch["traj_d"].attrs["units"] == batch["traj_wind_speed"].attrs["units"] == "m/s"
        assert batch["traj_f_hat"]["fault_units"].values.tolist() == [""] and "units" not in batch["traj_f_hat"].attrs
        assert batch["traj_time"].attrs["units"] == "s"
    assert reference["traj_d"]["disturbance_units"].values.tolist() == ["m/s"]
    assert reference["traj_f_hat"]["fault_units"].values.tolist() == [""]
    assert reference["traj_d"].attrs["units"] == reference["traj_wind_speed"].attrs["units"] == "m/s"
    assert "units" not in reference["traj_f_hat"].attrs


def test_a_loaded_campaign_keeps_the_attributes_of_the_batch_files_variables(reference_dir, reference):
    """Every variable of the loaded campaign has the attributes it has in each batch file (units, long_name, the
    status flags); the dataset's own are the campaign's, not those of one batch (its point, fingerprint)."""
    files = CampaignStore(reference_dir).batch_files()
    manifest = CampaignStore(reference_dir).manifest()
    versions = set()
    for _, _, path in files:
        with xr.open_dataset(path, engine="netcdf4") as batch:
            versions.add(batch.attrs["wingwatch_version"])
            for name in set(batch.variables) & set(reference.variables):
                assert reference[name].attrs.keys() == batch[name].attrs.keys(), name
                for key, value in batch[name].attrs.items():
                    np.testing.assert_equal(reference[name].attrs[key], value)
    assert reference["status"].attrs["long_name"] == "run status"
    assert reference["traj_f_hat"].attrs["long_name"].startswith("estimated fault")
    assert reference.attrs == {"campaign": manifest["name"], "description": manifest["description"],
                               "wingwatch_version": manifest["wingwatch_version"],
                               "batch_wingwatch_versions": ", ".join(sorted(versions)), "run_indices": "0-4",
                               "campaign_file": manifest["campaign_file"], "scenario": manifest["scenario"],
                               "seed": manifest["seed"]}


def _utc_date(text: str):
    """An ISO 8601 UTC date to the second (``2025-06-01T09:30:00Z``), as a datetime."""
    from datetime import datetime, timezone

    return datetime.strptime(text, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=timezone.utc)


def test_every_campaign_file_says_which_code_wrote_it_when_and_how(reference_dir, campaign_dir):
    """Batch and set-up files carry the version with the source digest (as results.nc does), a UTC date, the
    call that wrote them, their point's label and seed; a set-up file its point's scenario, which reads back to
    the point's."""
    from wingwatch.provenance import code_version
    from wingwatch.scenario import parse_scenario

    manifest = CampaignStore(reference_dir).manifest()
    plan = plan_campaign(load_campaign(campaign_dir / "small.toml"))
    call = f"wingwatch.campaign.run_campaign('{manifest['name']}', '{reference_dir}')"
    assert manifest["sessions"][-1]["history"] == call
    paths = [path for _, _, path in CampaignStore(reference_dir).batch_files()]
    paths += sorted((reference_dir / "points").glob("*.nc"))
    assert len(paths) == 8 + 4
    for path in paths:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            attrs = dict(ds.attrs)
        point = plan.points[attrs["point"]]
        assert attrs["wingwatch_version"] == code_version(), path.name
        assert abs((_utc_date(attrs["date_created"]) - _utc_date(manifest["written"].replace("+00:00", "Z")))
                   .total_seconds()) < 600
        assert attrs["history"] == f"{attrs['date_created']} {call}"
        assert attrs["point_label"] == point.label
        assert attrs["seed"] == point.scenario.seed == manifest["points"][point.index]["seed"]
        if path.parent.name == "points":
            assert parse_scenario(tomllib.loads(attrs["scenario"])).model_dump() == point.scenario.model_dump()


def test_summary_nc_says_where_its_runs_come_from(reference_dir, campaign_dir, tmp_path):
    """summary.nc, shared alone, holds the campaign file's text, the base scenario's, the base seed and the runs,
    the version that began the campaign and the one that wrote it, its date and the command."""
    from wingwatch.provenance import code_version

    result = runner.invoke(app, ["campaign", "summarize", str(reference_dir), "--no-figures", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    with xr.open_dataset(tmp_path / "summary.nc") as ds:
        attrs = dict(ds.attrs)
    campaign = load_campaign(campaign_dir / "small.toml")
    manifest = CampaignStore(reference_dir).manifest()
    assert attrs["campaign_file"] == (campaign_dir / "small.toml").read_text()
    assert attrs["scenario"] == (campaign_dir / "short.toml").read_text() == campaign.scenario.source_text
    assert attrs["seed"] == campaign.scenario.seed == tomllib.loads(attrs["scenario"])["seed"]
    assert attrs["run_indices"] == "0-4" and campaign.config.runs == 5
    assert attrs["campaign_wingwatch_version"] == manifest["wingwatch_version"]
    assert attrs["wingwatch_version"] == code_version()
    assert attrs["history"] == (f"{attrs['date_created']} wingwatch campaign summarize {reference_dir} --no-figures "
                                f"--out {tmp_path}")
    _utc_date(attrs["date_created"])


def test_a_campaign_written_before_files_recorded_their_provenance_resumes_and_loads(campaign_dir, cluster,
                                                                                      tmp_path):
    """Batch files without date_created, history, point_label or seed and a manifest without the base scenario
    and seed (or its sessions' history) are resumed and loaded; the new batches have them."""
    import netCDF4

    one = load_campaign(write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 1"), "one.toml"))
    run_campaign(one, tmp_path, scheduler=cluster.scheduler_address)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    for key in ("scenario", "seed"):
        del manifest[key]
    for session in manifest["sessions"]:
        del session["history"]
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    old = sorted((tmp_path / "batches").glob("*.nc"))
    for path in old:
        with netCDF4.Dataset(path, "a") as ds:
            for name in ("date_created", "history", "point_label", "seed"):
                ds.delncattr(name)
    two = load_campaign(write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 2"), "two.toml"))
    report = run_campaign(two, tmp_path, scheduler=cluster.scheduler_address, resume=True, history="resumed")
    assert report.runs_skipped == 4 and report.runs_done == 4
    results = load_campaign_results(tmp_path)
    assert (results["status"] == STATUS_OK).all() and "scenario" in results.attrs  # the resumed manifest's
    new = sorted(set((tmp_path / "batches").glob("*.nc")) - set(old))
    assert len(new) == 4
    for path in new:
        with xr.open_dataset(path) as ds:
            assert ds.attrs["history"].endswith(" resumed")
    assert CampaignStore(tmp_path).manifest()["sessions"][-1]["history"] == "resumed"



def test_every_file_of_a_campaign_follows_cf(reference_dir, reference, tmp_path):
    """Batch files, the points' set-ups and summary.nc: described, numeric flags, text as NC_CHAR (_cf_checks);
    the swept switch and has_wind are int8 0/1 flags for CF readers, bool for xarray."""
    import netCDF4
    from _cf_checks import assert_follows_cf

    from wingwatch.campaign.summary import write_summary

    paths = [path for _, _, path in CampaignStore(reference_dir).batch_files()]
    paths += sorted((reference_dir / "points").glob("*_setup.nc"))
    paths += [path for path in write_summary(summarize(reference), tmp_path) if path.suffix == ".nc"]
    assert len(paths) == 4 * 2 + 4 + 1  # 4 points of 5 runs in batches of 3, their set-ups, the summary
    for path in paths:
        assert_follows_cf(path)
    with netCDF4.Dataset(tmp_path / "summary.nc") as nc:
        for name in ("wind", "has_wind"):
            assert nc[name].dtype == np.int8 and nc[name].flag_meanings == "false true", name
        for name in ("gamma_d", "certified_gamma"):  # gains d -> e_f, m/s to none on the paper's model: not "1"
            assert "units" not in nc[name].ncattrs() and nc[name].comment.startswith("in model units"), name
    with xr.open_dataset(tmp_path / "summary.nc") as summary:
        assert summary["wind"].dtype == bool and summary["wind"].values.tolist() == reference["wind"].values.tolist()
        assert summary["point_label"].values.tolist() == reference["point_label"].values.tolist()


def _designed_sim(campaign_dir, decay_rate: float):
    """short.toml with gains designed at ``decay_rate``, built apart from any campaign."""
    base = load_scenario(campaign_dir / "short.toml")
    estimator = {**base.estimator.model_dump(), "gains": "design", "design": {"decay_rate": decay_rate}}
    return base.with_overrides(estimator=estimator).build()


def _file_state(path: Path) -> tuple[int, int, bytes]:
    return path.stat().st_ino, path.stat().st_mtime_ns, path.read_bytes()


def test_a_campaign_stores_each_point_s_designed_gains_once(campaign_dir, cluster, tmp_path):
    """The gains the LMI designs at each sweep point are stored to the bit, once per point: a resume keeps the
    files it finds and writes only those missing."""
    from wingwatch.campaign.store import load_point_setup
    from wingwatch.provenance import gains_from_results, model_from_results, topology_from_results

    first = write_campaign(campaign_dir, DESIGNED.replace("RUNS", "1"), "designed.toml")
    run_campaign(load_campaign(first), tmp_path, scheduler=cluster.scheduler_address)
    setups = [load_point_setup(tmp_path, point) for point in (0, 1)]
    for setup, decay_rate in zip(setups, (1.0, 2.0)):
        sim = _designed_sim(campaign_dir, decay_rate)
        gains, expected = gains_from_results(setup), sim.estimator.gains
        for name in ("K1", "K2", "K3", "K4", "rho1", "rho2", "mu"):
            assert np.array_equal(getattr(gains, name), getattr(expected, name)), name
        model = model_from_results(setup)
        assert all(np.array_equal(getattr(model, name), getattr(sim.estimator.model, name)) for name in "ABCEF")
        assert (topology_from_results(setup).adjacency_sparse != sim.topology.adjacency_sparse).nnz == 0
        assert setup.attrs["point_label"] == f"decay={decay_rate:g}"
    assert not np.allclose(setups[0]["K1"], setups[1]["K1"])
    kept = _file_state(tmp_path / "points" / "p0000_setup.nc")
    (tmp_path / "points" / "p0001_setup.nc").unlink()
    more = write_campaign(campaign_dir, DESIGNED.replace("RUNS", "2"), "designed_more.toml")
    report = run_campaign(load_campaign(more), tmp_path, scheduler=cluster.scheduler_address, resume=True)
    assert report.runs_skipped == 2 and report.runs_done == 2
    assert sorted(path.name for path in (tmp_path / "points").iterdir()) == ["p0000_setup.nc", "p0001_setup.nc"]
    assert _file_state(tmp_path / "points" / "p0000_setup.nc") == kept
    # the same set-up, written again by the resume: when and by which call differ
    xr.testing.assert_identical(_without_attrs(load_point_setup(tmp_path, 1), "date_created", "history"),
                                _without_attrs(setups[1], "date_created", "history"))


def test_reading_the_set_up_of_a_point_the_campaign_has_not_is_refused_saying_why(campaign_dir, tmp_path):
    from wingwatch.campaign.store import load_point_setup

    _stored_campaign(campaign_dir, tmp_path)  # small.toml's four points, written without set-ups
    with pytest.raises(ScenarioError, match=r"one of the campaign's 4 sweep points \(0 to 3\), got 4"):
        load_point_setup(tmp_path, 4)
    with pytest.raises(ScenarioError, match="p0001_setup.nc does not exist: sweep point 1's simulation could not be "
                                            "built"):
        load_point_setup(tmp_path, 1)
    with pytest.raises(ScenarioError, match="holds no campaign results"):
        load_point_setup(tmp_path / "elsewhere", 0)


def _assert_setup_of(setup: xr.Dataset, point) -> None:
    """``setup`` (a stored set-up) is that of ``point``'s simulation built here: model, gains, graph."""
    from wingwatch.provenance import gains_from_results, model_from_results, topology_from_results

    sim = point.scenario.build()
    gains, model = gains_from_results(setup), model_from_results(setup)
    for name in ("K1", "K2", "K3", "K4", "rho1", "rho2", "mu"):
        assert np.array_equal(getattr(gains, name), getattr(sim.estimator.gains, name)), name
    assert gains.mu == point.scenario.estimator.mu
    assert all(np.array_equal(getattr(model, name), getattr(sim.estimator.model, name)) for name in "ABCEF")
    assert (topology_from_results(setup).adjacency_sparse != sim.topology.adjacency_sparse).nnz == 0
    assert (setup.attrs["point"], setup.attrs["point_label"]) == (point.index, point.label)


def test_campaign_check_builds_no_set_up(campaign_dir, monkeypatch):
    """`campaign check` writes nothing, but built every point's set-up (model, gains, graph) all the same."""
    from wingwatch.campaign import plan as plan_module

    built = []
    monkeypatch.setattr(plan_module, "setup_dataset", lambda *args: built.append(args))
    result = runner.invoke(app, ["campaign", "check", str(campaign_dir / "small.toml")])
    assert result.exit_code == 0 and "ok" in result.output, result.output
    assert built == []


def test_a_resume_writes_the_missing_set_up_of_every_point_finished_or_not_and_builds_no_other(
        campaign_dir, cluster, tmp_path, monkeypatch):
    """Points 0 and 1 finished, 2 and 3 with runs to do; 0 and 2 have a set-up file. The resume keeps those and
    writes the set-ups of 1 (a finished point of a directory written by older code got none) and 3, each its own
    point's, building no other: a point with a file needs none."""
    from wingwatch.campaign import execute
    from wingwatch.campaign import plan as plan_module
    from wingwatch.campaign.store import load_point_setup

    every = list(range(5))
    plan, store = _stored_campaign(campaign_dir, tmp_path, batches=((0, every), (1, every), (2, [0, 1]), (3, [0])))
    store.write_setups(plan, dict.fromkeys((0, 2), xr.Dataset(attrs={"written": "before"})))
    kept = {k: _file_state(store.setup_path(k)) for k in (0, 2)}
    built, checked = [], []
    setup_dataset, check_points = plan_module.setup_dataset, execute.check_points
    monkeypatch.setattr(plan_module, "setup_dataset", lambda *args: built.append(args) or setup_dataset(*args))
    monkeypatch.setattr(execute, "check_points", lambda plan, points, **options: checked.append(
        [point.index for point in points]) or check_points(plan, points, **options))
    report = run_campaign(load_campaign(campaign_dir / "small.toml"), tmp_path, scheduler=cluster.scheduler_address,
                          resume=True)
    assert (report.runs_skipped, report.runs_done) == (13, 7)
    assert checked == [[2, 3]] and len(built) == 2
    assert {k: _file_state(store.setup_path(k)) for k in (0, 2)} == kept
    for k in (1, 3):
        _assert_setup_of(load_point_setup(tmp_path, k), plan.points[k])


def test_a_resume_of_a_finished_campaign_without_set_ups_writes_them_without_a_check_or_cluster(
        campaign_dir, tmp_path, monkeypatch):
    """A directory written before campaigns stored set-ups gets every point's; a second resume writes nothing."""
    from wingwatch.campaign import execute
    from wingwatch.campaign.store import load_point_setup

    def refuse(*args, **kwargs):
        raise AssertionError("a finished campaign needs no check and no cluster")

    plan, store = _stored_campaign(campaign_dir, tmp_path, batches=tuple((point, range(5)) for point in range(4)))
    monkeypatch.setattr(execute, "check_points", refuse)
    monkeypatch.setattr(execute, "connect", refuse)
    campaign = load_campaign(campaign_dir / "small.toml")
    report = run_campaign(campaign, tmp_path, resume=True)
    assert (report.runs_skipped, report.runs_done) == (20, 0)
    for point in plan.points:
        _assert_setup_of(load_point_setup(tmp_path, point.index), point)
    written = {point.index: _file_state(store.setup_path(point.index)) for point in plan.points}
    run_campaign(campaign, tmp_path, resume=True)
    assert {point.index: _file_state(store.setup_path(point.index)) for point in plan.points} == written


def test_checking_a_stored_campaign_lists_its_batch_directory_once(campaign_dir, tmp_path, monkeypatch):
    plan, _ = _stored_campaign(campaign_dir, tmp_path)
    listed = []
    batch_files = CampaignStore.batch_files
    monkeypatch.setattr(CampaignStore, "batch_files", lambda store: listed.append(store) or batch_files(store))
    store = CampaignStore(tmp_path)
    assert store.check(plan, resume=True)["name"] == "small"
    assert len(listed) == 1 and store.unreadable == [] and store.failed_before == 0


def test_a_set_up_file_that_cannot_be_read_is_an_error_naming_it(campaign_dir, tmp_path):
    from wingwatch.campaign.store import load_point_setup

    plan, store = _stored_campaign(campaign_dir, tmp_path)
    store.write_setups(plan, {0: xr.Dataset({"mu": ((), 1.2)})})
    path = store.setup_path(0)
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(SimulationError, match=rf"^set-up file {re.escape(str(path))} cannot be read \(.*; cut short "
                                              r"by a full disk or a bad copy\?\)$"):
        load_point_setup(tmp_path, 0)


def test_a_campaign_keeps_detection_metrics_per_run_and_summarizes_them_as_rates(tmp_path):
    """paper_no_wind for 30 s with a low disturbance bound (false alarms that differ per run): each run's
    stored values against the events of the same runs simulated directly, and the summary's means as rates."""
    import dataclasses

    from wingwatch.campaign.execute import _task

    text = shortened_text("paper_no_wind", 30.0)
    low_bound = text.replace('threshold = "rms"', 'threshold = "rms"\ndisturbance_bound = 0.12')
    (tmp_path / "short.toml").write_text(low_bound)
    (tmp_path / "c.toml").write_text('scenario = "short.toml"\nruns = 4\n[metrics]\nfault = []\n'
                                     'disturbance_ratio = false\ndetection = ["detection_delay", "missed_detection", '
                                     '"false_alarms", "first_false_alarm"]\n')
    plan = plan_campaign(load_campaign(tmp_path / "c.toml"))
    task = _task(plan, plan.batches(4)[0])
    batch = run_batch(task)
    assert batch["false_alarms"].dims == ("run", "agent") and set(batch.data_vars) >= {"missed_detection"}
    ds = plan.points[0].scenario.build().run(np.arange(4))
    for run in range(4):
        for agent, expected in detection_by_hand(ds, run).items():
            stored = batch.sel(run=run, agent=agent)
            assert stored["false_alarms"].item() == expected["false_alarms"]
            assert stored["first_false_alarm"].item() == pytest.approx(expected["first_false_alarm"], nan_ok=True)
            assert stored["detection_delay"].item() == pytest.approx(expected["detection_delay"], nan_ok=True)
            missed = float(not expected["detected"]) if expected["faulty"] else np.nan
            assert stored["missed_detection"].item() == pytest.approx(missed, nan_ok=True)
    assert 0 < batch["false_alarms"].sum() and len(set(batch["false_alarms"].sum("agent").values.tolist())) > 1
    alone = run_batch(dataclasses.replace(task, runs=np.array([2])))  # a run alone: no run axis from the simulator
    xr.testing.assert_equal(alone["false_alarms"], batch["false_alarms"].sel(run=[2]))
    summary = summarize(batch.expand_dims(point=[0]))
    for name in ("false_alarms", "missed_detection", "detection_delay"):
        values = batch[name].values  # (run, agent)
        for k, agent in enumerate(batch.agent.values.tolist()):
            found = values[:, k][np.isfinite(values[:, k])]
            assert summary[name].sel(point=0, agent=agent, statistic="mean").item() == pytest.approx(
                found.mean() if found.size else np.nan, nan_ok=True)
            assert summary[name].sel(point=0, agent=agent, statistic="n").item() == found.size


def test_an_unknown_detection_metric_is_refused_with_the_known_ones():
    known = "known: detection_delay, crosstalk_hold, missed_detection"
    with pytest.raises(ScenarioError, match=f"unknown metric.*detected.*{known}"):
        parse_campaign({"scenario": "paper_no_wind", "runs": 2, "metrics": {"detection": ["detected"]}})


def test_detection_metrics_of_a_point_without_a_health_monitor_are_refused_before_anything_runs(tmp_path):
    """Every run was recorded as failed ("the results hold no health timeline")."""
    text = builtin_scenario_path("paper_no_wind").read_text()
    assert "[health]" in text
    (tmp_path / "unwatched.toml").write_text(re.sub(r"\[health\][^\[]*", "", text))
    path = write_campaign(tmp_path, 'scenario = "unwatched.toml"\nruns = 2\n[metrics]\ndetection = ["false_alarms"]\n')
    with pytest.raises(ScenarioError, match=r"sweep point base: metrics.detection keeps false_alarms, read from the "
                                            r"health monitor's events, but the point's scenario runs none"):
        plan_campaign(load_campaign(path))
    path.write_text('scenario = "paper_no_wind"\nruns = 2\n[metrics]\ndetection = ["false_alarms"]\n')
    assert plan_campaign(load_campaign(path)).points  # with its monitor


@pytest.mark.parametrize("workers", [100000, 3.5, True])
def test_a_worker_count_beyond_the_cores_or_not_whole_is_refused_before_anything_starts(campaign_dir, tmp_path,
                                                                                          monkeypatch, workers):
    """--workers 100000 hung silently while dask started its workers; refused, naming the number and the cores."""
    from wingwatch.campaign import cluster, execute

    simulated = []
    monkeypatch.setattr(execute, "_warm_worker", simulated.append)
    monkeypatch.setattr(execute, "check_points", lambda plan, points: simulated.append(points))
    monkeypatch.setattr(cluster, "available_cores", lambda: 2)
    expected = ("workers = 100000 is more than the 2 cores .* or scheduler for a larger cluster" if workers == 100000
                else "workers must be a whole number")
    with pytest.raises(ScenarioError, match=expected):
        run_campaign(load_campaign(campaign_dir / "small.toml"), tmp_path, workers=workers, start_method="fork")
    assert simulated == [] and not (tmp_path / "manifest.json").exists()


def test_the_cli_refuses_more_workers_than_cores_with_exit_code_2(campaign_dir, tmp_path, monkeypatch):
    from wingwatch.campaign import cluster

    monkeypatch.setattr(cluster, "available_cores", lambda: 2)
    result = runner.invoke(app, ["campaign", "run", str(campaign_dir / "small.toml"), "--out", str(tmp_path / "o"),
                                 "--workers", "100000", "-q"])
    assert result.exit_code == 2 and ("--workers 100000 is more than the 2 cores this process may use: the local "
                                      "cluster runs one single-threaded worker per core; give at most 2 (the "
                                      "default), or --scheduler for a larger cluster") in said(result), result.output
    assert not (tmp_path / "o" / "manifest.json").exists()


def test_a_setting_added_later_at_its_default_leaves_a_sweep_point_s_fingerprint_as_it_was():
    """record_agents came after campaign directories were stored: at its default None it is not hashed, so a point's
    fingerprint is that of a scenario dump without it (a directory of 7cd4920 resumed again); given, it is hashed."""
    import hashlib

    from wingwatch.campaign.plan import fingerprint
    from wingwatch.scenario import load_scenario

    scenario = load_scenario("paper_no_wind")
    dumped = scenario.model_dump(mode="json")
    assert dumped["simulation"].pop("record_agents") is None
    content = {"scenario": dumped, "source_dir": scenario.source_dir}
    before = hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16]
    assert fingerprint(scenario, {}) == before
    some = scenario.with_overrides(simulation={**scenario.simulation.model_dump(), "record_agents": ["L", "F1"]})
    assert fingerprint(some, {}) != before


def test_an_interrupted_start_forgets_only_the_clusters_still_starting_and_needs_no_private_register(monkeypatch):
    """dask's exit hook closes every cluster of SpecCluster._instances, a private register: one whose start was
    interrupted is dropped from it, the others stay; a dask without the register leaves nothing to drop."""
    from distributed.core import Status
    from distributed.deploy.spec import SpecCluster

    from wingwatch.campaign.cluster import _forget_unstarted_clusters

    class Cluster:
        def __init__(self, status):
            self.status = status

    starting, running, closed = (Cluster(s) for s in (Status.starting, Status.running, Status.closed))
    monkeypatch.setattr(SpecCluster, "_instances", {starting, running, closed})
    _forget_unstarted_clusters()
    assert SpecCluster._instances == {running, closed}
    monkeypatch.delattr(SpecCluster, "_instances")
    _forget_unstarted_clusters()  # nothing to do, no AttributeError


def test_summarize_quiet_prints_neither_the_table_nor_the_closing_line_and_writes_the_files(campaign_dir, tmp_path):
    """-q, as run and campaign run take it (it was 'No such option: -q')."""
    _stored_campaign(campaign_dir, tmp_path / "c")
    loud = runner.invoke(app, ["campaign", "summarize", str(tmp_path / "c"), "--no-figures"])
    quiet = runner.invoke(app, ["campaign", "summarize", str(tmp_path / "c"), "--no-figures", "-q", "--out",
                                str(tmp_path / "q")])
    assert loud.exit_code == 0 and quiet.exit_code == 0, quiet.output
    assert "statistics over runs" in loud.output and "runs ok" in loud.output
    assert "statistics over runs" not in quiet.output and "runs ok" not in quiet.output
    assert (tmp_path / "q" / "summary.csv").read_text() == (tmp_path / "c" / "summary" / "summary.csv").read_text()


def test_resuming_a_campaign_of_earlier_metric_definitions_names_what_changed(tmp_path):
    """A session of the code before METRIC_DEFINITIONS 2 recorded none: resuming it names the change that mixes two
    definitions in a point; a session of another version but the same definitions does not."""
    from wingwatch.campaign.metric_labels import METRIC_DEFINITION_CHANGES, METRIC_DEFINITIONS

    assert METRIC_DEFINITIONS == 2
    store = CampaignStore(tmp_path)
    with pytest.warns(RuntimeWarning) as caught:
        store._warn_of_other_versions({"sessions": [{"wingwatch_version": "0.0.1+old"}]})
    (message,) = [str(w.message) for w in caught]
    assert message.startswith(f"resuming in {tmp_path} a campaign begun with wingwatch 0.0.1+old, with wingwatch ")
    assert message.endswith(f"(attribute wingwatch_version); and the metrics' definitions changed since: "
                            f"{METRIC_DEFINITION_CHANGES[2]}: a point's runs will mix both; run the campaign again "
                            "into a new directory to have one")
    with pytest.warns(RuntimeWarning) as caught:
        store._warn_of_other_versions({"sessions": [{"wingwatch_version": "0.0.2+new", "metric_definitions": 2}]})
    assert [str(w.message).endswith("(attribute wingwatch_version)") for w in caught] == [True]


def test_a_new_campaign_records_the_metric_definitions_it_computes(campaign_dir, tmp_path):
    from wingwatch.campaign.metric_labels import METRIC_DEFINITIONS

    campaign = load_campaign(write_campaign(campaign_dir, CAMPAIGN.replace("runs = 5", "runs = 1"), "one.toml"))
    store = CampaignStore(tmp_path)
    store.check(plan_campaign(campaign), resume=False)
    store._write_manifest(plan_campaign(campaign), None)
    assert [s["metric_definitions"] for s in CampaignStore(tmp_path).manifest()["sessions"]] == [METRIC_DEFINITIONS]
