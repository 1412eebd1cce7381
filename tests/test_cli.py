"""The command line end to end on a short scenario."""

import json
import tomllib

import pytest
import xarray as xr
from typer.testing import CliRunner

from wingwatch.cli import app
from wingwatch.scenario import builtin_scenario_path

runner = CliRunner()


@pytest.fixture()
def short_scenario(tmp_path):
    text = builtin_scenario_path("paper_wind").read_text().replace("duration = 400.0", "duration = 30.0")
    path = tmp_path / "short.toml"
    path.write_text(text)
    return path


def test_run_writes_results_and_metrics(short_scenario, tmp_path):
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "--quiet", "--no-figures"])
    assert result.exit_code == 0, result.output
    with xr.open_dataset(out / "results.nc", engine="h5netcdf") as ds:
        assert set(ds.data_vars) >= {"x", "x_hat", "f", "f_hat", "d", "u", "y"}
        assert ds.attrs["seed"] == 2021 and "paper_wind" in ds.attrs["scenario"]
        assert float(ds.time[-1]) == pytest.approx(29.9)
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["fault_estimation"]) == {"L", "F1", "F2", "F3"}


def test_seed_option_changes_the_draws(short_scenario, tmp_path):
    for seed in ("1", "2"):
        runner.invoke(app, ["run", str(short_scenario), "--out", str(tmp_path / seed), "--seed", seed, "-q",
                            "--no-figures"])
    with xr.open_dataset(tmp_path / "1" / "results.nc") as a, xr.open_dataset(tmp_path / "2" / "results.nc") as b:
        assert a.attrs["seed"] == 1 and b.attrs["seed"] == 2
        assert not (a.d.values == b.d.values).all()


def test_check_accepts_and_refuses(short_scenario, tmp_path):
    ok = runner.invoke(app, ["check", str(short_scenario)])
    assert ok.exit_code == 0 and "ok" in ok.output and "inactive" in ok.output
    data = tomllib.loads(short_scenario.read_text())
    bad = tmp_path / "bad.toml"
    bad.write_text(short_scenario.read_text().replace("amplitude = 2.0", "amplitude = 'big'"))
    result = runner.invoke(app, ["check", str(bad)])
    assert result.exit_code == 2
    assert "faults[1].amplitude" in result.output and "Traceback" not in result.output
    assert data["name"] == "paper_wind"


def test_missing_file_is_a_clear_error(tmp_path):
    result = runner.invoke(app, ["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path)])
    assert result.exit_code == 2 and "does not exist" in result.output


def test_the_progress_bar_shows_a_label_with_braces_as_it_is():
    """A scenario's name goes to the bar as the task's description, not into the column's format string."""
    import io

    from rich.console import Console

    import wingwatch.cli as cli

    shown = io.StringIO()
    original = cli.console
    cli.console = Console(file=shown, width=120, force_terminal=False)
    try:
        with cli._progress("gusts {strong}", quiet=False) as callback:
            callback(0.5)
            callback(1.0)
    finally:
        cli.console = original
    assert "gusts {strong}" in shown.getvalue()
