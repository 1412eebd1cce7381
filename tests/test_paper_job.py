"""The README's main job, ``wingwatch run paper``, end to end: its files, and its report's numbers recomputed.

Both 400 s cases and a campaign of 8, then 15 seeds, without figures: about 15 s.
"""

import re

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from _error_system import mode_by_hand
from wingwatch.campaign.store import CampaignStore
from wingwatch.cli import app
from wingwatch.presets import paper_gains, paper_model
from wingwatch.scenario import load_scenario


def _comparison_cell(text: str, row_start: str, column: int) -> str:
    """Cell ``column`` (0: the row's label) of the comparison.md table row whose label starts with ``row_start``."""
    for line in text.splitlines():  # a cell's own | is escaped, \|
        cells = [cell.strip().replace("\\|", "|") for cell in re.split(r"(?<!\\)\|", line.strip().strip("|"))]
        if cells and cells[0].startswith(row_start):
            return cells[column]
    raise AssertionError(f"no row {row_start!r} in comparison.md")


def _signed_mean_error_pct(results: xr.Dataset, agent: str, settle: float = 5.0) -> float:
    """100 |mean(f - f_hat)| / max|f| over t >= onset + settle, written out with numpy (docs/metrics.md)."""
    f = results["f"].sel(agent=agent, fault="f1").values
    f_hat = results["f_hat"].sel(agent=agent, fault="f1").values
    t = results["time"].values
    window = t >= float(results["fault_onset"].sel(agent=agent, fault="f1")) + settle
    return 100 * abs(np.mean(f[window] - f_hat[window])) / np.max(np.abs(f[window]))


def _seeds_reaching_by_hand(batches: list, value: float) -> tuple[list[int], int]:
    """The runs of the batch files (one point) whose F1 relative_mean_error_pct is <= value, and the runs counted."""
    reaching, counted = [], 0
    for path in batches:
        with xr.open_dataset(path) as batch:
            values = batch["relative_mean_error_pct"].sel(agent="F1", fault="f1")
            counted += int(np.isfinite(values).sum())
            reaching += [int(run) for run, v in zip(batch["run"].values, values.values) if v <= value]
    return sorted(reaching), counted


def _runs_text(reaching: list[int], counted: int) -> str:
    runs = f" ({'run' if len(reaching) == 1 else 'runs'} {', '.join(map(str, reaching))})" if reaching else ""
    return f"{len(reaching)} of {counted} seeds{runs} give ≤ 0.51 % as the signed mean"


def _check_the_wind_bias_remark(report: str, results: xr.Dataset) -> None:
    """The single-run wind row explains the bias as DC gain x mean d, each computed here by hand, and the
    product agrees with the reported error."""
    remark = _comparison_cell(report, "F1 maximum average fault estimation error, with wind (Fig. 16)", 4)
    A, E1, Cf = mode_by_hand(paper_model(), paper_gains(), 0.0)  # the modes coincide (K2 C = 0)
    dc = abs((-Cf @ np.linalg.solve(A, E1))[0, 0])
    t = results["time"].values
    mean_d = float(results["d"].sel(agent="F1").isel(disturbance=0).values[t >= 15.0].mean())
    assert f"DC gain from d to the fault error is {dc:.3g}," in remark
    assert f"{mean_d:.3g} m/s in this draw" in remark
    assert f"V_a averaging {np.mean(np.interp(t[t >= 15.0], [5, 30, 400], [0, 1, 0])):.2g} V_smax" in remark
    assert f"within ±{0.51 / 100 * 2.0 / dc:.2g} m/s of 0" in remark
    predicted = float(re.search(r"([0-9.]+) % of max\|f\|", remark).group(1))
    assert predicted == pytest.approx(100 * dc * abs(mean_d) / 2.0, rel=5e-3)
    assert predicted == pytest.approx(_signed_mean_error_pct(results, "F1"), rel=0.05)  # the explanation holds


def test_the_paper_job_writes_its_files_and_reports_numbers_recomputed_from_them(tmp_path, monkeypatch):
    out = tmp_path / "paper"
    result = CliRunner().invoke(app, ["run", "paper", "--out", str(out), "--no-figures", "--seeds", "8", "--quiet"])
    assert result.exit_code == 0, result.output
    report = (out / "comparison.md").read_text(encoding="utf-8")
    for case, row in (("no_wind", "F1 maximum average fault estimation error, no wind (Fig. 16)"),
                      ("wind", "F1 maximum average fault estimation error, with wind (Fig. 16)")):
        with xr.open_dataset(out / case / "results.nc") as stored:
            results = stored.load()
        assert results.sizes["time"] == 40000 and float(results["time"][-1]) == 399.99  # every step: docs/metrics.md
        expected = _signed_mean_error_pct(results, "F1")
        assert _comparison_cell(report, row, 1) == ("0.26 %" if case == "no_wind" else "0.51 %")  # the paper's
        ours = _comparison_cell(report, row, 2)
        reported = float(re.match(r"([0-9.e+-]+) % \(signed mean\)", ours).group(1))
        assert reported == pytest.approx(expected, rel=5e-3), ours  # printed to 3 significant digits
    _check_the_wind_bias_remark(report, results)
    # its last line says which code wrote it, when and how, as the results files' global attributes do
    version, date = results.attrs["wingwatch_version"], r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ"
    command = f"wingwatch run paper --out {out} --quiet --no-figures --seeds 8"
    assert re.fullmatch(f"Written by wingwatch {re.escape(version)} on {date}: `{re.escape(command)}`.",
                        report.splitlines()[-1]), report.splitlines()[-1]
    wind = load_scenario("paper_wind")  # the wind's direction and the path, as the scenario gives them
    direction, path = wind.disturbances.wind.direction_deg, wind.flight["leader_path"]
    remark = _comparison_cell(report, "Peak control input, with wind (Fig. 18)", 4)
    assert f"blows toward {direction:g}°, along the track of the leader's path (heading {path['heading_deg']:g}°) " \
        f"until its turn at {path['turn_start']:g} s" in remark, remark
    spread = _comparison_cell(report, "F1 maximum average fault estimation error, no wind (Fig. 16), over seeds", 2)
    assert "n = 8" in spread
    _comparison_cell(report, "Disturbance amplitude ratio, with / without wind (Fig. 13)", 4)  # the single-run row
    remark = _comparison_cell(report, "Disturbance amplitude ratio, with / without wind (Fig. 13), over seeds", 4)
    assert remark.endswith("see the single-run row")
    assert 'one random draw, except in the rows marked "over seeds" (8 seeds of each case: runs 0..7 of ' \
        'campaigns/paper_wind_seeds with its own seed 2021, also when --seed is given)' in report
    # the same command again finishes (here: keeps) the campaign it finds; more seeds add runs; fewer are
    # refused before anything is simulated
    opened = []  # the batch files each check of the stored campaign opens: they were read twice
    stored = len(list((out / "campaign" / "batches").glob("*.nc")))
    read_batches = CampaignStore._read_batches
    monkeypatch.setattr(CampaignStore, "_read_batches",
                        lambda store, files: opened.append(len(files)) or read_batches(store, files))
    again = CliRunner().invoke(app, ["run", "paper", "--out", str(out), "--no-figures", "--seeds", "15", "--quiet"])
    assert again.exit_code == 0, again.output
    assert stored > 0 and opened == [stored]  # once
    report = (out / "comparison.md").read_text(encoding="utf-8")
    assert "n = 15" in _comparison_cell(report, "F1 maximum average fault estimation error, no wind (Fig. 16), over "
                                                "seeds", 2)
    manifest = (out / "campaign" / "manifest.json").read_text(encoding="utf-8")
    assert "runs = 15" in manifest and "15 seeds" in manifest
    # the seeds at or below the paper's 0.51 %, counted by hand from the batch files of the point with wind
    reaching, counted = _seeds_reaching_by_hand(sorted((out / "campaign" / "batches").glob("p0001_*.nc")), 0.51)
    assert counted == 15 and reaching  # some seed of the first 15 gets there: the listing is exercised
    remark = _comparison_cell(report, "F1 maximum average fault estimation error, with wind (Fig. 16), over seeds", 4)
    assert f"; {_runs_text(reaching, counted)} (those whose wind draw" in remark, remark
    stamp = (out / "wind" / "results.nc").stat().st_mtime_ns
    fewer = CliRunner().invoke(app, ["run", "paper", "--out", str(out), "--no-figures", "--seeds", "4", "--quiet"])
    assert fewer.exit_code == 2 and "holds the seed campaign of 15 seeds of each case, more than --seeds 4: give " \
        "--seeds 15 or more" in " ".join(fewer.output.split()), fewer.output
    assert (out / "wind" / "results.nc").stat().st_mtime_ns == stamp  # refused before the cases were run again
