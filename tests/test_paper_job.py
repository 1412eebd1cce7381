"""The README's main job, ``wingwatch run paper``, end to end: its files, and its report's numbers recomputed.

Both 400 s cases and a campaign of 8 seeds, without figures: about 10 s.
"""

import math
import re

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from wingwatch.campaign.store import CampaignStore
from wingwatch.cli import app


def _comparison_cell(text: str, row_start: str, column: int) -> str:
    """Cell ``column`` (0: the row's label) of the comparison.md table row whose label starts with ``row_start``."""
    for line in text.splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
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


def test_the_paper_job_writes_its_files_and_reports_numbers_recomputed_from_them(tmp_path, monkeypatch):
    out = tmp_path / "paper"
    result = CliRunner().invoke(app, ["run", "paper", "--out", str(out), "--no-figures", "--seeds", "8", "--quiet"])
    assert result.exit_code == 0, result.output
    report = (out / "comparison.md").read_text(encoding="utf-8")
    for case, row in (("no_wind", "F1 maximum average fault estimation error, no wind (Fig. 16)"),
                      ("wind", "F1 maximum average fault estimation error, with wind (Fig. 16)")):
        with xr.open_dataset(out / case / "results.nc") as results:
            assert results.sizes["time"] == 4000 and math.isclose(float(results["time"][-1]), 399.9)
            expected = _signed_mean_error_pct(results.load(), "F1")
        assert _comparison_cell(report, row, 1) == ("0.26 %" if case == "no_wind" else "0.51 %")  # the paper's
        ours = _comparison_cell(report, row, 2)
        reported = float(re.match(r"([0-9.e+-]+) % \(signed mean\)", ours).group(1))
        assert reported == pytest.approx(expected, rel=5e-3), ours  # printed to 3 significant digits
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
    again = CliRunner().invoke(app, ["run", "paper", "--out", str(out), "--no-figures", "--seeds", "10", "--quiet"])
    assert again.exit_code == 0, again.output
    assert stored > 0 and opened == [stored]  # once
    assert "n = 10" in _comparison_cell((out / "comparison.md").read_text(encoding="utf-8"),
                                        "F1 maximum average fault estimation error, no wind (Fig. 16), over seeds", 2)
    manifest = (out / "campaign" / "manifest.json").read_text(encoding="utf-8")
    assert "runs = 10" in manifest and "10 seeds" in manifest
    stamp = (out / "wind" / "results.nc").stat().st_mtime_ns
    fewer = CliRunner().invoke(app, ["run", "paper", "--out", str(out), "--no-figures", "--seeds", "4", "--quiet"])
    assert fewer.exit_code == 2 and "holds the seed campaign of 10 seeds of each case, more than --seeds 4: give " \
        "--seeds 10 or more" in " ".join(fewer.output.split()), fewer.output
    assert (out / "wind" / "results.nc").stat().st_mtime_ns == stamp  # refused before the cases were run again
