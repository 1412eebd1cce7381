"""Every ```python block of README.md and docs/*.md runs, as the page shows it, and says what its comments say.

Each block runs in a fresh working directory (``tmp_path``), after the blocks of its page that it builds on
(``BUILDS_ON``), in one namespace; the files and names it uses without making them come from its set-up
(``SETUPS``, keyed by page and block index). A block another test runs (``RUN_ELSEWHERE``) or that cannot run in
a test (``CANNOT_RUN``) is named with the reason, and both lists are checked against the pages, so that neither
goes stale. Nothing here changes what a block computes: a block that takes long is marked slow (``SLOW``).
"""

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from _doc_examples import doc_examples, execute, page_examples
from _scenario_texts import shortened_file

from wingwatch.campaign import load_campaign, run_campaign
from wingwatch.campaign.config import builtin_campaign_path
from wingwatch.scenario import load_scenario

TESTS = Path(__file__).parent
EXAMPLES = {(example.page, example.index): example for example in doc_examples()}

# (page, index) -> the test file that runs it through _doc_examples.run_example (the first block under a heading)
RUN_ELSEWHERE = {
    ("design.md", 1): "test_pole_placement.py",
    ("failures.md", 0): "test_signals.py",
    ("failures.md", 1): "test_comms.py",
    ("failures.md", 2): "test_health_monitor.py",
}
# (page, index) -> why no test can run it (a cluster on other machines, MATLAB, ...); none at present
CANNOT_RUN: dict[tuple[str, int], str] = {}
# (page, index) -> the earlier blocks of the same page whose names it uses, run first in its namespace
BUILDS_ON = {
    ("README.md", 2): (1,),
    ("failures.md", 3): (2,),   # DrydenLikeGust
}
# blocks that take more than about 20 s: the README's first runs the 400 s paper_wind scenario 100 times, twice
# (20 s, a minute with the kernels still to compile), and write_paper_figures draws ten figures
SLOW = {("README.md", 0), ("figures.md", 0), ("figures.md", 1)}


# --- set-ups: the files and names a block uses without making them ---------------------------------------
def _small_campaign(folder: Path, name: str, **replacements: str) -> Path:
    """Built-in campaign ``name`` on paper_wind cut to 20 s, with 2 runs (and ``replacements`` of its text)."""
    shortened_file(folder, "paper_wind", 20.0)
    text = builtin_campaign_path(name).read_text()
    text = re.sub(r"^runs = \d+$", "runs = 2", text, count=1, flags=re.M)
    text = re.sub(r'^scenario = "[^"]*"$', 'scenario = "short.toml"', text, count=1, flags=re.M)
    for old, new in replacements.items():
        assert old in text, f"campaign {name} no longer has {old!r}"
        text = text.replace(old, new)
    path = folder / f"{name}_small.toml"
    path.write_text(text)
    return path


def _run(path: Path, out: Path) -> None:
    report = run_campaign(load_campaign(path), out, workers=1)
    assert report.runs_failed == 0, report


def _two_campaign_files(tmp_path: Path) -> dict:
    """campaigns.md 0 runs a.toml and b.toml: two small campaigns (paper_wind cut to 20 s, 1 and 2 runs)."""
    shortened_file(tmp_path, "paper_wind", 20.0)
    for name, runs in (("a", 1), ("b", 2)):
        (tmp_path / f"{name}.toml").write_text(f'name = "{name}"\nscenario = "short.toml"\nruns = {runs}\n')
    return {"__name__": "__main__"}  # a script run as such: the block runs its campaigns under the guard


def _formation_size_results(tmp_path: Path) -> dict:
    """campaigns.md 1 reads point 3 of results/formation_size: formation_size with 4 and 8 UAVs, 2 runs."""
    _run(_small_campaign(tmp_path, "formation_size", **{"values = [4, 8, 16, 32]": "values = [4, 8]"}),
         tmp_path / "results" / "formation_size")
    return {}


def _paper_seeds_results(tmp_path: Path) -> dict:
    """campaigns.md 2 reads results/paper_seeds and results/my_campaign (with trajectories): paper_wind_seeds."""
    kept = _small_campaign(tmp_path, "paper_wind_seeds", **{"keep = false": "keep = true"})
    _run(kept, tmp_path / "results" / "paper_seeds")
    shutil.copytree(tmp_path / "results" / "paper_seeds", tmp_path / "results" / "my_campaign")
    return {}


def _paper_results(tmp_path: Path) -> dict:
    """figures.md's blocks draw ds_no_wind and ds_wind: the paper's scenarios cut to 30 s."""
    return {f"ds_{name}": load_scenario(shortened_file(tmp_path, f"paper_{name}", 30.0, f"{name}.toml")).build().run()
            for name in ("no_wind", "wind")}


SETUPS = {
    ("campaigns.md", 0): _two_campaign_files,
    ("campaigns.md", 1): _formation_size_results,
    ("campaigns.md", 2): _paper_seeds_results,
    ("figures.md", 0): _paper_results,
    ("figures.md", 1): _paper_results,
}


# --- checks: what each block's comments (and the text that introduces it) say ---------------------------
def _readme_quickstart(names: dict, printed: str, folder: Path) -> None:
    assert isinstance(names["ds"], xr.Dataset)
    assert "poles" in printed and "|T_wef|_inf" in printed   # poles per graph mode, H-infinity norms
    assert names["batch"].sizes["run"] == 100
    assert {"f", "f_hat"} <= set(names["slim"].data_vars) and "x" not in names["slim"].data_vars


def _readme_pieces(names: dict, printed: str, folder: Path) -> None:
    ds = names["ds"]
    assert float(ds.time[-1]) == pytest.approx(60.0 - names["sim"].record_dt)   # 60 s, recorded every record_dt
    f = ds.f.sel(agent="F1").isel(fault=0)
    assert float(f.sel(time=9.9, method="nearest")) == 0.0 and float(f.sel(time=10.1, method="nearest")) == 2.0


def _readme_decentralised(names: dict, printed: str, folder: Path) -> None:
    alone, ds = names["alone"], names["ds"]
    assert float(alone.rho2) == 0.0 and float(ds.rho2) != 0.0   # the gains each run records (docs/math.md)
    assert not np.allclose(alone.f_hat, ds.f_hat)


def _two_campaigns_run(names: dict, printed: str, folder: Path) -> None:
    from wingwatch.campaign import load_campaign_results

    for name, runs in (("a", 1), ("b", 2)):
        assert load_campaign_results(folder / "out" / name).sizes["run"] == runs


def _point_setup_gains(names: dict, printed: str, folder: Path) -> None:
    """The stored gains are those the point's scenario (stored with them) designs again."""
    from wingwatch.campaign.store import load_point_setup

    setup = load_point_setup(folder / "results" / "formation_size", 3)
    again = load_scenario(_written(folder, setup.attrs["scenario"])).build().estimator.gains
    gains = names["gains"]
    for name in ("K1", "K2", "K3", "K4"):
        np.testing.assert_allclose(getattr(gains, name), getattr(again, name), rtol=1e-6, atol=1e-9)
    assert gains.mu == again.mu


def _written(folder: Path, text: str) -> Path:
    path = folder / "point.toml"
    path.write_text(text)
    return path


def _campaign_results_opened(names: dict, printed: str, folder: Path) -> None:
    results = names["results"]
    assert {"point", "run", "agent", "fault"} <= set(results.dims)
    assert results.where(results.wind == 1, drop=True).sizes["point"] == 1
    assert {"point", "agent", "fault", "statistic"} <= set(names["summary"].dims)
    assert not [name for name in results.data_vars if str(name).startswith("traj_")]
    trajectory = names["paths"]["traj_f_hat"].sel(agent="F1", fault="f1")
    assert trajectory.dims == ("point", "run", "traj_time")
    table = names["pd"].DataFrame(names["campaign_warnings"]("results/paper_seeds"))
    assert list(table.columns) == ["point", "batch", "category", "message", "count"]
    first, last = re.fullmatch(r"p0001_r(\d{7})-(\d{7})\.nc", names["first"].name).groups()   # point 1, its runs
    assert list(names["batch"].run.values) == list(range(int(first), int(last) + 1))
    names["batch"].close()


def _paper_figures(names: dict, printed: str, folder: Path) -> None:
    written = {path.stem for path in (folder / "figures").glob("fig*.png")}
    assert {int(stem[3:5]) for stem in written} == set(range(9, 19))   # Figs. 9-18
    assert written == {path.stem for path in (folder / "figures").glob("fig*.pdf")}
    assert (folder / "faults_zoom.pdf").stat().st_size > 0
    assert names["fig"].axes[0].get_xlim()[1] <= 60.0


def _column_figures(names: dict, printed: str, folder: Path) -> None:
    from PIL import Image

    from matplotlib.text import Text

    fig = names["fig"]
    assert fig.get_size_inches()[0] == pytest.approx(3.5)   # 3.5 in wide, 7-7.5 pt text
    sizes = {text.get_fontsize() for text in fig.findobj(Text) if text.get_text() and text.get_visible()}
    assert sizes and min(sizes) >= 7.0 and max(sizes) <= 7.5, sizes
    with Image.open(sorted((folder / "figures").glob("fig*.png"))[0]) as image:
        assert image.info["dpi"] == pytest.approx((600, 600), abs=0.5)
        assert image.size[0] == pytest.approx(3.5 * 600, abs=2)


def _gust_copy(names: dict, printed: str, folder: Path) -> None:
    """docs/failures.md: the RMS bound of d falls from 11.43 to 1.992 with the gust, J_th from 0.7155 to 0.1246."""
    sim, gusty = names["sim"], names["gusty"]
    before, after = (simulation.supervisors[0].threshold for simulation in (sim, gusty))
    assert (round(before.disturbance_bound, 2), round(after.disturbance_bound, 3)) == (11.43, 1.992)
    assert (round(before.value, 4), round(after.value, 4)) == (0.7155, 0.1246)
    assert names["results"].health.attrs["threshold"] == after.value   # the copy's run is supervised with it


def _crosswind_peaks(names: dict, printed: str, folder: Path) -> None:
    """docs/flight.md: the crosswind's straight-leg peaks, 16.6 m/s^2 (L), 3.4 (F1), 4.0 (F2) and 7.4 (F3)."""
    peaks = [float(value) for value in printed.split("[")[-1].split("]")[0].split()]
    np.testing.assert_allclose(peaks, [16.6, 3.4, 4.0, 7.4], atol=0.05)


def _design_report(names: dict, printed: str, folder: Path) -> None:
    """docs/design.md: eigenvalues {0, 2, 4, 4}; the wide design holds for every eigenvalue in [0, 6]."""
    np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(names["graph"].laplacian())), [0, 2, 4, 4], atol=1e-12)
    assert names["gains"] is names["result"].gains and names["gamma"] == names["result"].gamma
    assert "verification: PASSED" in printed and "paper" in printed and "ours" in printed
    checked = names["wide"].verification
    assert checked.ok and (checked.eigenvalues.min(), checked.eigenvalues.max()) == (0.0, 6.0)


CHECKS = {
    ("README.md", 0): _readme_quickstart,
    ("README.md", 1): _readme_pieces,
    ("README.md", 2): _readme_decentralised,
    ("campaigns.md", 0): _two_campaigns_run,
    ("campaigns.md", 1): _point_setup_gains,
    ("campaigns.md", 2): _campaign_results_opened,
    ("design.md", 0): _design_report,
    ("failures.md", 3): _gust_copy,
    ("figures.md", 0): _paper_figures,
    ("figures.md", 1): _column_figures,
    ("flight.md", 0): _crosswind_peaks,
}


def _run_here() -> list:
    keys = [key for key in EXAMPLES if key not in RUN_ELSEWHERE and key not in CANNOT_RUN]
    return [pytest.param(key, id=f"{key[0]}-{key[1]}", marks=[pytest.mark.slow] if key in SLOW else [])
            for key in keys]


@pytest.mark.parametrize("key", _run_here())
def test_the_example_runs_and_its_comments_hold(key, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    names = {"__name__": f"docs_{Path(key[0]).stem}_example"}
    names.update(SETUPS.get(key, lambda folder: {})(tmp_path))
    for index in BUILDS_ON.get(key, ()):
        execute(EXAMPLES[key[0], index], names)
    capsys.readouterr()
    execute(EXAMPLES[key], names)
    CHECKS[key](names, capsys.readouterr().out, tmp_path)


def test_every_example_run_here_is_checked():
    """A new block gets a check of what it says (and a set-up if it needs files), or a reason not to run."""
    here = {param.values[0] for param in _run_here()}
    assert here == set(CHECKS)
    assert set(SETUPS) | set(BUILDS_ON) | SLOW <= here


@pytest.mark.parametrize("key", sorted(RUN_ELSEWHERE))
def test_an_example_run_elsewhere_is_the_first_under_the_heading_the_test_names(key):
    example = EXAMPLES[key]
    first = next(other for other in page_examples(key[0]) if other.heading == example.heading)
    assert first == example, f"{key}: run_example runs the first block under {example.heading!r}, not this one"
    text = (TESTS / RUN_ELSEWHERE[key]).read_text()
    assert f'run_example("{key[0]}", "{example.heading}")' in text, f"{RUN_ELSEWHERE[key]} no longer runs {key}"


def test_the_examples_that_cannot_run_still_exist():
    for key, reason in CANNOT_RUN.items():
        assert key in EXAMPLES, f"{key} ({reason}) is no longer a python block of its page: drop it from CANNOT_RUN"


def test_the_pages_have_the_examples_listed():
    """The blocks the lists name are still there, with the heading they were listed under."""
    assert EXAMPLES["README.md", 2].heading == "Quickstart: Python"
    assert "sim." in EXAMPLES["README.md", 2].code and "sim = " in EXAMPLES["README.md", 1].code
    assert "DrydenLikeGust()" in EXAMPLES["failures.md", 3].code
    assert "class DrydenLikeGust" in EXAMPLES["failures.md", 2].code


def test_the_matlab_reads_of_text_remove_its_nul_padding():
    """Text is a char array padded with NUL bytes, which MATLAB's cellstr keeps (it removes whitespace only):
    every cellstr(ncread(...)) a page shows is inside deblank (campaigns.md read the statistics' names without)."""
    from _doc_examples import page_path

    for page in ["README.md", *sorted(path.name for path in (TESTS.parent / "docs").glob("*.md"))]:
        text = page_path(page).read_text()
        for match in re.finditer(r"cellstr\(ncread", text):
            assert text[:match.start()].endswith("deblank("), (page, text.count("\n", 0, match.start()) + 1)
