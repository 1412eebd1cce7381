"""The units and long names of a campaign's metric variables, in the batch files and summary.nc a user opens."""

import h5py
import numpy as np
import pytest
import xarray as xr

from _scenario_texts import shortened_text
from wingwatch.campaign import load_campaign_results, parse_campaign, plan_campaign
from wingwatch.campaign.batch import run_batch
from wingwatch.campaign.config import FAULT_METRICS
from wingwatch.campaign.execute import _task
from wingwatch.campaign.metric_labels import METRIC_LABELS
from wingwatch.campaign.store import CampaignStore
from wingwatch.campaign.summary import summarize, write_summary
from wingwatch.campaign.summary_figures import metric_title
from wingwatch.detection import RATE_METRICS

FAULT_UNIT = "m/s^2"  # given to the campaign's fault channel below
#: What each metric measures (docs/metrics.md): an error or size of f is in the fault channel's unit, a relative
#: error in %, a time or delay in s; a ratio, a missed-detection or isolation flag and a count of false alarms or
#: wrong isolations have none.
EXPECTED_UNITS = {"rmse": FAULT_UNIT, "max_abs_error": FAULT_UNIT, "mean_abs_error": FAULT_UNIT,
                  "mean_error": FAULT_UNIT, "fault_scale": FAULT_UNIT, "fault_mean_abs": FAULT_UNIT,
                  "relative_mean_abs_error_pct": "%",
                  "relative_mean_error_pct": "%", "convergence_time": "s", "detection_delay": "s",
                  "crosstalk_hold": "s",
                  "first_false_alarm": "s", "missed_detection": "1", "false_alarms": "1",
                  "isolated": "1", "wrong_isolations": "1",
                  "disturbance_peak_ratio": "1", "disturbance_pointwise_max_ratio": "1",
                  "disturbance_envelope_ratio_max": "1"}


def _campaign(folder, fault_units: list) -> CampaignStore:
    """paper_wind for 30 s with the fault unit(s) ``fault_units`` (one value per point, the second point without
    wind), every metric kept, 2 runs a point: its batches written by the campaign's store, as a run writes them."""
    text = shortened_text("paper_wind", 30.0)
    (folder / "short.toml").write_text(text)
    campaign = parse_campaign({
        "scenario": "short.toml", "runs": 2,
        "sweep": [{"path": "model.fault_units", "name": "units", "values": [[unit] for unit in fault_units]}],
        "metrics": {"detection": list(RATE_METRICS)}}, source_dir=folder)
    plan = plan_campaign(campaign)
    store = CampaignStore(folder / "out")
    store.prepare(plan, resume=False)
    for batch in plan.batches(2):
        store.write_batch(batch, run_batch(_task(plan, batch)))
    return store


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return _campaign(tmp_path_factory.mktemp("units"), [FAULT_UNIT])


def _h5_attrs(path, name: str) -> dict:
    """The attributes of variable ``name`` as HDF5 holds them (h5py: no netCDF library), as text."""
    with h5py.File(path, "r") as f:
        return {key: value.decode() if isinstance(value, bytes) else value for key, value in f[name].attrs.items()}


def test_every_metric_a_campaign_can_keep_has_a_unit_and_a_description():
    assert set(METRIC_LABELS) == {*FAULT_METRICS, *RATE_METRICS, *EXPECTED_UNITS}


def test_every_metric_of_a_batch_file_has_its_unit_and_long_name_read_by_xarray_and_h5py(store):
    """A MATLAB user's ncreadatt reads what h5py reads: the HDF5 attributes themselves."""
    (path,) = [path for _, _, path in store.batch_files()]
    with xr.open_dataset(path, engine="h5netcdf") as batch:
        metrics = [name for name in batch.data_vars if batch[name].dims[0] == "run" and name not in
                   ("status", "error_type", "error_message")]
        assert sorted(metrics) == sorted(EXPECTED_UNITS)
        for name in metrics:
            for attrs in (batch[name].attrs, _h5_attrs(path, name)):
                assert attrs["units"] == EXPECTED_UNITS[name], name
                assert attrs["long_name"] and metric_title(name).lower().startswith(attrs["long_name"].lower())


def test_summary_nc_keeps_each_metric_s_unit_and_says_that_n_is_a_count(store, tmp_path):
    summary = summarize(load_campaign_results(store.directory))
    (path,) = [p for p in write_summary(summary, tmp_path) if p.suffix == ".nc"]
    with xr.open_dataset(path, engine="h5netcdf") as opened:
        for name in EXPECTED_UNITS:
            for attrs in (opened[name].attrs, _h5_attrs(path, name)):
                assert attrs["units"] == EXPECTED_UNITS[name], name
                assert attrs["long_name"] == METRIC_LABELS[name].description
                assert "statistic n: the number of runs" in attrs["comment"]


def test_a_fault_metric_whose_model_gives_no_unit_says_so_instead_of_a_unit(tmp_path):
    """The paper's model gives its fault no unit: no `units` (CF: one unit for every value), a comment instead."""
    store = _campaign(tmp_path, [""])
    (path,) = [path for _, _, path in store.batch_files()]
    with xr.open_dataset(path, engine="netcdf4") as batch:
        assert "units" not in batch["rmse"].attrs and "model units" in batch["rmse"].attrs["comment"]
        assert batch["convergence_time"].attrs["units"] == "s"


def test_a_unit_that_differs_between_points_is_left_out_of_the_loaded_results(tmp_path):
    """One unit per variable: where the points' fault units differ, the loaded results and summary give none."""
    store = _campaign(tmp_path, [FAULT_UNIT, ""])
    results = load_campaign_results(store.directory)
    assert results["rmse"].attrs == {"long_name": METRIC_LABELS["rmse"].description}
    assert results["relative_mean_error_pct"].attrs["units"] == "%"
    assert np.isfinite(results["rmse"].values).all()
    assert "units" not in summarize(results)["rmse"].attrs
