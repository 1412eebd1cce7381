"""Results files: what write_results stores, read back by our reader and by an independent one (h5netcdf/h5py)."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from wingwatch.errors import SimulationError
from wingwatch.results import COORDINATE_ATTRS, load_results, write_results


@pytest.fixture
def dataset() -> xr.Dataset:
    rng = np.random.default_rng(3)
    return xr.Dataset(
        {"status": ("run", np.array([0, 1, 0], dtype=np.int8),
                    {"flag_values": np.array([0, 1, 2], dtype=np.int8), "flag_meanings": "ok failed missing"}),
         "error_message": ("run", np.array(["", "LMI infeasible: λ_min < 0", ""], dtype=object)),
         "rmse": (("run", "agent"), rng.normal(size=(3, 2)), {"units": "m/s^2", "masked": True, "note": None})},
        coords={"run": np.array([7, 8, 9], dtype=np.int64), "agent": ["L", "F1"]},
        attrs={"seed": 5, "events": [1.0, (2.0, "link lost")], "health": False})


def test_values_and_attributes_survive_both_readers(dataset, tmp_path):
    path = write_results(dataset, tmp_path / "r.nc")
    assert not list(tmp_path.glob("*.partial"))
    with xr.open_dataset(path, engine="h5netcdf") as independent:
        for reader in (load_results(path), independent.load()):
            np.testing.assert_array_equal(reader["rmse"].values, dataset["rmse"].values)
            assert reader["status"].dtype == np.int8 and reader["run"].dtype == np.int64
            assert reader["error_message"].values.tolist() == dataset["error_message"].values.tolist()
            flags = reader["status"].attrs["flag_values"]
            assert isinstance(flags, np.ndarray) and flags.tolist() == [0, 1, 2]  # CF wants an array, not text
            assert reader["rmse"].attrs == {"units": "m/s^2", "masked": 1}  # bool as 0/1, None dropped
            assert reader.attrs["health"] == 0 and reader.attrs["seed"] == 5
            assert reader.attrs["events"] == "[1.0, (2.0, 'link lost')]"  # lists stored as text


def test_unreadable_files_are_named(tmp_path):
    with pytest.raises(SimulationError, match="does not exist"):
        load_results(tmp_path / "missing.nc")
    broken = tmp_path / "broken.nc"
    broken.write_bytes(b"CDF\x01 not really netCDF")
    with pytest.raises(SimulationError, match="cannot read results file .*broken.nc: it is not a netCDF file"):
        load_results(broken)


def test_a_failed_write_leaves_neither_the_file_nor_a_partial_one(dataset, tmp_path):
    bad = dataset.assign(mixed=("run", np.array([1, "two", 3.0], dtype=object)))  # no netCDF type for it
    with pytest.raises(ValueError, match="mixed"):
        write_results(bad, tmp_path / "r.nc")
    assert list(tmp_path.iterdir()) == []


def test_a_directory_is_refused_and_no_failure_leaves_a_partial_file(dataset, tmp_path, monkeypatch):
    folder = tmp_path / "runs"
    folder.mkdir()
    with pytest.raises(SimulationError, match="results path .*runs is a directory"):
        write_results(dataset, folder)

    def replace(*_):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr("wingwatch.results.os.replace", replace)
    with pytest.raises(PermissionError):
        write_results(dataset, tmp_path / "r.nc")
    assert sorted(path.name for path in tmp_path.iterdir()) == ["runs"]


def test_wrong_arguments_to_write_results_are_named(dataset, tmp_path):
    with pytest.raises(SimulationError, match=r"ds must be an xarray.Dataset of results, got dict"):
        write_results({}, tmp_path / "r.nc")
    with pytest.raises(SimulationError, match=r"to_dataset"):
        write_results(dataset["rmse"], tmp_path / "r.nc")
    with pytest.raises(SimulationError, match=r"path must be a file name .*got NoneType"):
        write_results(dataset, None)
    with pytest.raises(SimulationError, match=r"path must be a file name .*got NoneType"):
        load_results(None)
    assert list(tmp_path.iterdir()) == []


def test_missing_variables_are_named(dataset, tmp_path):
    foreign = tmp_path / "foreign.nc"
    xr.Dataset({"temperature": ("x", np.arange(3.0))}).to_netcdf(foreign, engine="netcdf4")
    with pytest.raises(SimulationError, match=r"foreign.nc lacks variable\(s\) f_hat \(it holds temperature\)"):
        load_results(foreign, required=["f_hat"])
    path = write_results(dataset, tmp_path / "r.nc")  # a subset of variables still loads ...
    assert set(load_results(path).data_vars) == {"status", "error_message", "rmse"}
    with pytest.raises(SimulationError, match=r"r.nc lacks variable\(s\) f, f_hat, fault_onset"):
        load_results(path, required=("f", "f_hat", "fault_onset"))  # ... unless the caller needs more
    assert "rmse" in load_results(path, required=["rmse", "run"])


def _paper_results(**model_changes) -> xr.Dataset:
    """Two seconds of paper_no_wind without flight (its model changed by ``model_changes``), one run."""
    import dataclasses
    import warnings

    from wingwatch.scenario import load_scenario

    sim = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 2.0}, control={"source": "zero"},
                                                        flight=None).build()
    estimator = dataclasses.replace(sim.estimator, model=dataclasses.replace(sim.estimator.model, **model_changes))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # faults after the end of the run: not the point here
        return dataclasses.replace(sim, estimator=estimator).run()


@pytest.mark.parametrize("engine", ["netcdf4", "h5netcdf"])
def test_the_units_of_each_channel_are_coordinates_and_survive_a_file(tmp_path, engine):
    """x mixes m, rad/s and rad: its units are the coordinate state_units along state (CF: units holds for every
    value, so x has none); u and d have one unit each, as their units attribute too."""
    ds = _paper_results()
    path = tmp_path / "r.nc"
    if engine == "netcdf4":
        write_results(ds, path)
    else:
        ds.to_netcdf(path, engine=engine)
    with xr.open_dataset(path, engine=engine) as back:
        for read in (ds, back):
            assert read["state_units"].dims == ("state",)
            assert dict(zip(read["state"].values.tolist(), read["state_units"].values.tolist())) == {
                "X": "m", "Y": "m", "omega": "rad/s", "psi": "rad"}
            assert read["input_units"].values.tolist() == ["m/s^2"]
            assert read["output_units"].values.tolist() == ["", "", ""]  # y = C x adds m to rad
            assert "units" not in read["x"].attrs and "state_units" in read["x"].attrs["comment"]
            assert read["x"].sel(state="omega")["state_units"].item() == "rad/s"
            assert read["u"].attrs["units"] == read["u_cmd"].attrs["units"] == "m/s^2"
            assert read["d"].attrs["units"] == "m/s"
            assert "units" not in read["f"].attrs  # unknown, which the comment says (it said nothing)
            assert read["f"].attrs["comment"] == ("in model units: the model gives its fault channels no unit "
                                                  "(fault_units)")


def test_a_single_unit_of_every_channel_is_the_variable_s_units():
    ds = _paper_results(state_units=("m",) * 4, fault_units=("m/s^2",))
    assert ds["x"].attrs["units"] == ds["x_hat"].attrs["units"] == "m" and "comment" not in ds["x"].attrs
    assert ds["f"].attrs["units"] == ds["f_hat"].attrs["units"] == "m/s^2"


def test_text_is_stored_as_char_arrays_and_read_back_as_the_same_text(dataset, tmp_path):
    """MATLAB's older ncread reads NC_CHAR, not NC_STRING: text goes to char arrays of its UTF-8 bytes (on
    <name>_strlen), which xarray (both engines) reads back as the same str, non-ASCII and empty strings included."""
    import netCDF4

    text = dataset.assign(unit=("agent", np.array(["°", ""], dtype=object)), empty=("run", np.array(["", "", ""])))
    path = write_results(text, tmp_path / "r.nc")
    with netCDF4.Dataset(path) as nc:
        for name in ("error_message", "unit", "empty", "agent"):
            assert nc[name].dtype == np.dtype("S1"), name
        assert nc["unit"].dimensions == ("agent", "unit_strlen")
        assert nc.dimensions["unit_strlen"].size == 2  # "°" is 2 bytes of UTF-8
        nc.set_auto_chartostring(False)
        assert bytes(nc["unit"][0].filled(b"").tobytes()) == "°".encode("utf-8")
    for engine in ("netcdf4", "h5netcdf"):
        with xr.open_dataset(path, engine=engine) as back:
            for name in ("error_message", "unit", "empty", "agent"):
                assert back[name].values.tolist() == text[name].values.tolist(), (engine, name)
                assert all(isinstance(value, str) for value in back[name].values.tolist())
    back = load_results(path)
    write_results(back.assign(unit=("agent", ["longer unit", "m"])), tmp_path / "again.nc")  # width from the values
    assert load_results(tmp_path / "again.nc")["unit"].values.tolist() == ["longer unit", "m"]


def test_flags_and_booleans_are_numeric_cf_flags(dataset, tmp_path):
    """flag_values given as a list (the health monitor's) are stored as an array of the variable's type, not as
    the list's text; a boolean is int8 with flags 0/1 "false true", read back by xarray as bool."""
    import netCDF4

    flagged = dataset.assign(health=("run", np.array([0, 3, 1], dtype=np.int8),
                                     {"flag_values": [0, 1, 2, 3], "flag_meanings": "nominal degraded faulty left"}),
                             wind=("run", np.array([True, False, True])))
    path = write_results(flagged, tmp_path / "r.nc")
    with netCDF4.Dataset(path) as nc:
        assert nc["health"].flag_values.dtype == np.int8 and nc["health"].flag_values.tolist() == [0, 1, 2, 3]
        assert nc["wind"].dtype == np.int8 and nc["wind"].flag_values.tolist() == [0, 1]
        assert nc["wind"].flag_values.dtype == np.int8 and nc["wind"].flag_meanings == "false true"
    back = load_results(path)
    assert back["wind"].dtype == bool and back["wind"].values.tolist() == [True, False, True]
    assert back["health"].attrs["flag_values"].tolist() == [0, 1, 2, 3]
    with pytest.raises(ValueError, match="variable health: flag_values .* do not fit its type int8"):
        write_results(flagged.assign(health=flagged["health"].assign_attrs(flag_values=[0, 300])), tmp_path / "x.nc")


def test_a_run_s_results_file_follows_cf(tmp_path):
    """A short run with the flight layer, the health monitor and fault accommodation (multi_fault, to just after
    F1's actuator fails at 30 s): every variable described, coordinates without fill values, no NC_STRING."""
    from _cf_checks import assert_follows_cf

    from wingwatch.scenario import load_scenario

    with pytest.warns(UserWarning):  # the link loss at 100 s never acts in 31 s
        sim = load_scenario("multi_fault").with_overrides(simulation={"duration": 31.0}).build()
    ds = sim.run()
    assert {"health", "health_time", "accommodation", "pos_x", "slot_error_cross", "event_kind"} <= set(ds.variables)
    path = write_results(ds, tmp_path / "results.nc")
    assert_follows_cf(path)
    back = load_results(path)
    for name in ("agent", "state_units", "event_kind", "event_detail", "edge_sender"):
        assert back[name].values.tolist() == ds[name].values.tolist(), name
    assert back["pos_x"].attrs == {"long_name": "ground position X (eq. 1)", "units": "m"}
    assert back["time"].attrs == COORDINATE_ATTRS["time"]
    assert back["health_time"].attrs == COORDINATE_ATTRS["health_time"]
    times = {name: back[name].values for name in ("time", "health_time")}  # the record convention the comments give
    np.testing.assert_allclose(times["time"], np.arange(310) * 0.1, rtol=0, atol=1e-12)  # 0 to 30.9 s
    np.testing.assert_allclose(times["health_time"], np.arange(1, 311) * 0.1, atol=1e-12)  # period 0.1: to 31 s


def test_the_time_coordinates_are_elapsed_seconds_that_xarray_keeps_as_numbers(tmp_path):
    """units "s" with axis "T" made a CF time coordinate without its '<unit> since <epoch>' units (CF-1.10 4.4):
    the files drop axis T, an older file's too when written again, and ds.time stays float seconds."""
    from _cf_checks import assert_follows_cf

    time = xr.DataArray([0.0, 0.1, 0.2, 0.3], dims="time", attrs={"units": "s", "axis": "T"})  # an older file's
    ds = xr.Dataset({"f": ("time", np.ones(4), {"long_name": "fault", "units": "1"})}, coords={"time": time})
    path = write_results(ds, tmp_path / "older.nc")
    assert_follows_cf(path)
    with xr.open_dataset(path) as opened:  # xarray's defaults, not load_results
        assert opened["time"].dtype == np.float64 and opened["time"].values.tolist() == [0.0, 0.1, 0.2, 0.3]
        assert opened["time"].attrs == {"units": "s", "long_name": COORDINATE_ATTRS["time"]["long_name"],
                                        "comment": COORDINATE_ATTRS["time"]["comment"]}
    assert COORDINATE_ATTRS["time"] == {
        "long_name": "elapsed time of the record since the start of the run", "units": "s",
        "comment": "records every record_dt s from 0 to before the end of the run (0 to 39.9 s of a 40 s run at "
                   "0.1 s): a record at t holds the state at t and the inputs held over [t, t + dt)"}


def test_a_ctrl_c_during_the_write_is_held_until_the_file_is_complete(dataset, tmp_path, monkeypatch):
    """A KeyboardInterrupt inside xarray's write left its file lock taken: its clean-up then waited for it for
    ever (a campaign writing a point's set-up hung until a second Ctrl-C). Both presses are held here."""
    import signal

    real = xr.Dataset.to_netcdf

    def pressed_twice(self, *args, **kwargs):
        signal.raise_signal(signal.SIGINT)
        signal.raise_signal(signal.SIGINT)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(xr.Dataset, "to_netcdf", pressed_twice)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
    try:
        with pytest.raises(KeyboardInterrupt):
            write_results(dataset, tmp_path / "r.nc")
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, before)
    assert [path.name for path in tmp_path.iterdir()] == ["r.nc"]  # renamed from its partial name: complete
    np.testing.assert_array_equal(load_results(tmp_path / "r.nc")["rmse"].values, dataset["rmse"].values)


@pytest.mark.parametrize("stop", [KeyboardInterrupt(), OSError(28, "No space left on device")])
def test_a_text_file_cut_short_leaves_the_older_one_whole_and_no_partial_file(tmp_path, monkeypatch, stop):
    """write_completed_text (metrics.json, comparison.md, a design file, ...): a Ctrl-C or a full disk half-way
    through keeps the older complete file under the name, and leaves no partial file beside it."""
    from _cut_writes import cut_text_writes

    from wingwatch.results import write_completed_text

    path = tmp_path / "metrics.json"
    older = '{"older": "complete ✓"}\n'
    assert write_completed_text(path, older) == path
    assert path.read_bytes() == older.encode("utf-8")  # as written, in UTF-8
    cut = cut_text_writes(monkeypatch, path.name, stop)
    with pytest.raises(type(stop)):
        write_completed_text(path, '{"newer": ' + "1" * 1000 + "}\n")
    assert [p.name for p in cut] == [".metrics.json.partial"]  # the write was indeed cut, on the partial file
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]
    assert path.read_text(encoding="utf-8") == older
