"""The command line end to end on a short scenario."""

import errno
import io
import json
import math
import re
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
import typer
import xarray as xr
from rich.console import Console
from typer.testing import CliRunner
from _scenario_texts import shortened_file, shortened_text
from _detection_definitions import detection_by_hand

import wingwatch.cli as cli
from wingwatch.cli import app
from wingwatch.errors import ScenarioError
from wingwatch.results import load_results
from wingwatch.timing import ShortRunWarning
from wingwatch.scenario import builtin_scenario_path
from wingwatch.simulate import Simulation

runner = CliRunner()


@pytest.fixture()
def short_scenario(tmp_path):
    return shortened_file(tmp_path, "paper_wind", 30.0)


def _number(written):
    """A metric as metrics.json writes it (standard JSON: null for NaN, "inf" for an infinity) as a float."""
    return float("nan") if written is None else float(written)


def _standard_json(text: str):
    """``text`` parsed as standard JSON: NaN, Infinity and -Infinity (Python's extensions) refused."""
    def refuse(constant):
        raise ValueError(f"{constant} is not standard JSON")

    return json.loads(text, parse_constant=refuse)


def test_run_writes_results_and_metrics(short_scenario, tmp_path):
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "--quiet", "--no-figures"])
    assert result.exit_code == 0, result.output
    assert _standard_json((out / "metrics.json").read_text())["fault_estimation"]["L"]["f1"]["convergence_time"] \
        is None  # NaN: no fault, the leader's channel has no convergence time
    with xr.open_dataset(out / "results.nc", engine="h5netcdf") as ds:
        assert set(ds.data_vars) >= {"x", "x_hat", "f", "f_hat", "d", "u", "y"}
        assert ds.attrs["seed"] == 2021 and "paper_wind" in ds.attrs["scenario"]
        assert float(ds.time[-1]) == 29.99  # paper_wind records every step of 0.01 s
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["fault_estimation"]) == {"L", "F1", "F2", "F3"}
    # which code wrote the metrics, when and how: the facts of results.nc's global attributes
    from wingwatch.provenance import FILE_ATTRS, code_version

    with xr.open_dataset(out / "results.nc", engine="h5netcdf") as ds:
        assert metrics["provenance"] == {name: ds.attrs[name] for name in FILE_ATTRS}
    assert metrics["provenance"]["wingwatch_version"] == code_version()
    assert metrics["provenance"]["history"].endswith(f"wingwatch run {short_scenario} --out {out} --quiet "
                                                     "--no-figures")
    # the written metrics are those of the written results (docs/metrics.md, settle = 5 s), recomputed here
    from wingwatch.metrics import fault_estimation_metrics

    with xr.open_dataset(out / "results.nc", engine="h5netcdf") as ds:
        recomputed = fault_estimation_metrics(ds.load(), settle=5.0)
    assert metrics["fault_estimation"].keys() == recomputed.keys()
    for agent, per_fault in recomputed.items():
        assert metrics["fault_estimation"][agent].keys() == per_fault.keys()
        for fault, values in per_fault.items():
            written = metrics["fault_estimation"][agent][fault]
            assert written.keys() == values.keys()
            for name, value in values.items():
                np.testing.assert_array_equal(_number(written[name]), value, err_msg=f"{agent} {fault} {name}")
    assert metrics["fault_estimation"]["F1"]["f1"]["window_start"] == 15.0  # F1's onset 10 s + 5 s
    assert metrics["fault_estimation"]["F1"]["f1"]["fault_scale"] == 2.0  # Table 1: a step of 2.0


def test_seed_option_changes_the_draws(short_scenario, tmp_path):
    for seed in ("1", "2"):
        runner.invoke(app, ["run", str(short_scenario), "--out", str(tmp_path / seed), "--seed", seed, "-q",
                            "--no-figures"])
    with xr.open_dataset(tmp_path / "1" / "results.nc") as a, xr.open_dataset(tmp_path / "2" / "results.nc") as b:
        assert a.attrs["seed"] == 1 and b.attrs["seed"] == 2
        assert not (a.d.values == b.d.values).all()
        # the stored scenario is the one simulated, as TOML: the file's text said seed = 2021
        assert tomllib.loads(a.attrs["scenario"])["seed"] == 1 and tomllib.loads(b.attrs["scenario"])["seed"] == 2
    same = runner.invoke(app, ["run", str(short_scenario), "--out", str(tmp_path / "same"), "--seed", "2021", "-q",
                               "--no-figures"])
    assert same.exit_code == 0, same.output
    with xr.open_dataset(tmp_path / "same" / "results.nc") as ds:
        assert ds.attrs["scenario"] == short_scenario.read_text()  # unchanged by the override: the file's text


def test_the_stored_scenario_of_a_run_with_seed_runs_again_to_the_same_bits(short_scenario, tmp_path):
    """run --seed 7 stores the scenario it simulated as TOML text; saved to a file, check accepts it and run
    simulates the same runs (every recorded array equal to the bit), and stores it unchanged."""
    first = runner.invoke(app, ["run", str(short_scenario), "--out", str(tmp_path / "a"), "--seed", "7", "-q",
                                "--no-figures"])
    assert first.exit_code == 0, first.output
    with xr.open_dataset(tmp_path / "a" / "results.nc") as ds:
        a = ds.load()
    stored = tmp_path / "stored.toml"
    stored.write_text(a.attrs["scenario"])
    assert tomllib.loads(a.attrs["scenario"])["seed"] == 7 and a.attrs["scenario"].startswith("# scenario 'paper_wind'")
    assert "null" not in a.attrs["scenario"]
    assert runner.invoke(app, ["check", str(stored)]).exit_code == 0
    again = runner.invoke(app, ["run", str(stored), "--out", str(tmp_path / "b"), "-q", "--no-figures"])
    assert again.exit_code == 0, again.output
    with xr.open_dataset(tmp_path / "b" / "results.nc") as ds:
        b = ds.load()
    assert b.attrs["seed"] == 7 and b.attrs["scenario"] == a.attrs["scenario"]  # the file's text, as written
    np.testing.assert_array_equal(b["f_hat"].values, a["f_hat"].values, strict=True)
    for name in a.data_vars:
        assert np.array_equal(a[name].values, b[name].values) or a[name].dtype.kind not in "fiub", name
    other = runner.invoke(app, ["run", str(short_scenario), "--out", str(tmp_path / "c"), "--seed", "8", "-q",
                                "--no-figures"])
    assert other.exit_code == 0
    with xr.open_dataset(tmp_path / "c" / "results.nc") as ds:
        assert not np.array_equal(ds["f_hat"].values, a["f_hat"].values)  # the comparison can fail


def test_results_say_which_code_wrote_them_when_and_by_which_command(short_scenario, tmp_path):
    """results.nc carries the version with the source digest that campaign files carry, an ISO 8601 UTC
    date_created of the run, and the command in history."""
    from datetime import datetime, timedelta, timezone

    from wingwatch.provenance import code_version

    before = datetime.now(timezone.utc).replace(microsecond=0)
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(tmp_path / "o"), "--seed", "7", "-q",
                                 "--no-figures"])
    assert result.exit_code == 0, result.output
    with xr.open_dataset(tmp_path / "o" / "results.nc") as ds:
        attrs = dict(ds.attrs)
    assert attrs["wingwatch_version"] == code_version() and re.fullmatch(r"\d+\.\d+\.\d+\S*\+[0-9a-f]{12}",
                                                                        attrs["wingwatch_version"])
    created = datetime.strptime(attrs["date_created"], "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=timezone.utc)
    assert before <= created <= datetime.now(timezone.utc) + timedelta(seconds=1)
    assert attrs["history"] == f"{attrs['date_created']} wingwatch run {short_scenario} --out {tmp_path / 'o'} " \
        "--seed 7 --quiet --no-figures"


def test_the_command_line_of_history_quotes_what_the_shell_would_split(tmp_path):
    """Options left at their defaults are not written; a path with a space is quoted."""
    seen = []
    demo = typer.Typer()

    @demo.command()
    def go(ctx: typer.Context, name: str, out: str = typer.Option("out", "--out", "-o"),
           quiet: bool = typer.Option(False, "--quiet", "-q"),
           figures: bool = typer.Option(True, "--figures/--no-figures")):
        seen.append(cli.command_line(ctx))

    @demo.command()
    def other():  # two commands: the command's name is part of the line
        pass

    assert runner.invoke(demo, ["go", "my file.toml", "-q", "--no-figures"]).exit_code == 0
    assert runner.invoke(demo, ["go", "x", "-o", "a b"]).exit_code == 0
    assert seen == ["wingwatch go 'my file.toml' --quiet --no-figures", "wingwatch go x --out 'a b'"]


def test_check_of_a_file_that_is_not_toml_exits_with_code_2(tmp_path):
    """The error is printed, and the exit code says so (in a subprocess, as a shell sees it)."""
    import subprocess
    import sys

    bad = tmp_path / "bad.toml"
    bad.write_text('{\n "name": "x"\n}\n')  # JSON, as results stored a scenario before
    done = subprocess.run([sys.executable, "-m", "wingwatch", "check", str(bad)], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 2 and "is not valid TOML" in done.stderr, (done.returncode, done.stderr)


def test_seeds_is_refused_for_a_scenario_other_than_paper(short_scenario, tmp_path):
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(tmp_path / "o"), "--seeds", "5", "-q"])
    assert result.exit_code == 2 and not isinstance(result.exception, Exception)
    assert "--seeds is for 'wingwatch run paper' only" in result.output and "runs = N" in result.output
    assert not (tmp_path / "o").exists()


def test_check_accepts_and_refuses(short_scenario, tmp_path):
    ok = runner.invoke(app, ["check", str(short_scenario)])
    assert ok.exit_code == 0 and "inactive" in ok.output
    data = tomllib.loads(short_scenario.read_text())
    # what the command built: the graph's size, the faults, the shortened duration (30 s, not the
    # built-in 400 s) and the model's ranks, which numpy computes here from the model of eq. 29
    assert data["topology"]["preset"] == "paper_both_way"  # eq. 28: four UAVs
    assert (f"ok: paper_wind: 4 agents, {len(data['faults'])} additive fault(s), 0 actuator failure(s), "
            f"0 communication failure(s), 30 s at dt = {data['simulation']['dt']:g} s") in ok.output
    from wingwatch.presets import paper_model

    m = paper_model()
    n, q = m.A.shape[0], m.F.shape[1]
    observability = np.vstack([m.C @ np.linalg.matrix_power(m.A, k) for k in range(n)])
    augmented = np.block([[m.A, m.F], [m.C, np.zeros((m.C.shape[0], q))]])
    assert f"observability rank {np.linalg.matrix_rank(observability)} of {n}" in ok.output
    assert f"rank(C) = {np.linalg.matrix_rank(m.C)} of {m.C.shape[0]} outputs" in ok.output
    assert f"rank [[A, F], [C, 0]] = {np.linalg.matrix_rank(augmented)} (needs n + q = {n + q})" in ok.output
    assert np.linalg.matrix_rank(m.C @ m.F) != np.linalg.matrix_rank(m.F)
    assert "rank(CF) = rank(F) fails" in ok.output
    bad = tmp_path / "bad.toml"
    bad.write_text(short_scenario.read_text().replace("amplitude = 2.0", "amplitude = 'big'"))
    result = runner.invoke(app, ["check", str(bad)])
    assert result.exit_code == 2
    assert "faults[1].amplitude" in result.output and "Traceback" not in result.output


def test_missing_file_is_a_clear_error(tmp_path):
    result = runner.invoke(app, ["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path)])
    assert result.exit_code == 2 and "does not exist" in result.output


def test_records_too_large_for_the_memory_get_a_remedy_a_cli_user_can_apply(short_scenario, tmp_path, monkeypatch):
    """Python's remedy (Simulation.run(variables=...)) cannot be given to wingwatch run: it names the file's keys."""
    import collections

    import psutil

    monkeypatch.setattr(psutil, "virtual_memory", lambda: collections.namedtuple("memory", "available")(1000))
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(tmp_path / "out"), "--quiet"])
    said = " ".join(result.output.split())
    assert result.exit_code == 2 and "of memory available on the system: raise [simulation] record_dt, record fewer " \
                                     "variables ([simulation] record = [...], of x, x_hat, f, f_hat," in said
    assert "or lower [simulation] runs or duration" in said and "with its results file, metrics and figures" in said
    assert "Simulation.run" not in said and not (tmp_path / "out" / "results.nc").exists()


@pytest.mark.parametrize("scenario, seed, reason", [
    ("paper_no_wind", "-3", "greater than or equal to 0"), ("paper", str(2 ** 63), "less than 9223372036854775808")])
def test_a_bad_seed_option_is_blamed_on_seed_not_on_the_scenario_file(scenario, seed, reason, tmp_path):
    """It said "built-in scenario paper_no_wind: invalid scenario: seed: ...", blaming the file."""
    result = runner.invoke(app, ["run", scenario, "--seed", seed, "--out", str(tmp_path), "--quiet"])
    assert result.exit_code == 2
    assert " ".join(result.output.split()) == (f"error: --seed {seed}: Input should be {reason} (a scenario's seed "
                                               "is an integer from 0 to 2**63 - 1)")
    assert not any(tmp_path.iterdir())


def test_check_refuses_a_run_too_large_for_the_memory_with_run_s_message_and_exit_code(short_scenario, tmp_path,
                                                                                        monkeypatch):
    import collections

    import psutil

    monkeypatch.setattr(psutil, "virtual_memory", lambda: collections.namedtuple("memory", "available")(1000))
    checked = runner.invoke(app, ["check", str(short_scenario)])
    ran = runner.invoke(app, ["run", str(short_scenario), "--out", str(tmp_path / "out"), "--quiet"])
    assert checked.exit_code == ran.exit_code == 2
    said = " ".join(checked.output.split())
    assert said.startswith("error: this run (") and "more than the 1 kB of memory available" in said
    assert checked.stderr == ran.stderr and "ok" not in checked.stdout


@pytest.mark.parametrize("command", [["check"], ["run", "--out", "OUT", "--quiet"]])
def test_a_run_whose_figures_alone_exceed_the_memory_is_told_to_run_with_no_figures(short_scenario, tmp_path,
                                                                                    monkeypatch, command):
    """The remedy names --no-figures only where the run fits without its figure processes (and never for a
    run already without them)."""
    import collections

    import psutil

    from wingwatch.scenario import load_scenario

    loaded = load_scenario(short_scenario)
    simulation = loaded.build()
    bare = cli.command_memory(simulation, loaded.simulation.runs, False).peak
    assert cli.command_memory(simulation, loaded.simulation.runs, True).peak > bare + 1
    monkeypatch.setattr(psutil, "virtual_memory", lambda: collections.namedtuple("memory", "available")(bare + 1))
    arguments = [command[0], str(short_scenario), *[str(tmp_path / a) if a == "OUT" else a for a in command[1:]]]
    result = runner.invoke(app, arguments)
    said = " ".join(result.output.split())
    assert result.exit_code == 2 and said.endswith("or lower [simulation] runs or duration, or run with "
                                                   "--no-figures"), said
    cli._check_run_memory(simulation, loaded.simulation.runs, figures=False)  # the remedy holds: no refusal
    monkeypatch.setattr(psutil, "virtual_memory", lambda: collections.namedtuple("memory", "available")(bare - 1))
    said = " ".join(runner.invoke(app, arguments).output.split())
    assert said.endswith("or lower [simulation] runs or duration"), said


@pytest.mark.parametrize("command", [["check", "nosuch"], ["run", "nosuch", "--out", "OUT"],
                                     ["campaign", "check", "nosuch"], ["campaign", "run", "nosuch", "--out", "OUT"]])
def test_a_name_neither_a_file_nor_a_built_in_one_is_said_to_be_neither_with_the_built_in_names(command, tmp_path):
    kind = "campaign" if command[0] == "campaign" else "scenario"
    shipped = sorted(path.stem for path in builtin_scenario_path("paper_wind").parent.parent.glob(f"{kind}s/*.toml"))
    command = [str(tmp_path / "out") if word == "OUT" else word for word in command]
    result = runner.invoke(app, command)
    assert result.exit_code == 2 and not (tmp_path / "out").exists()
    assert f"{kind} file nosuch does not exist, nor is it a built-in {kind} name (those are " \
           f"{', '.join(shipped)})" in " ".join(result.output.split())


def test_a_folder_named_as_a_built_in_scenario_does_not_hide_it(tmp_path, monkeypatch):
    """An output directory called paper_no_wind in the working directory made `check paper_no_wind` read it."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper_no_wind").mkdir()
    result = runner.invoke(app, ["check", "paper_no_wind"])
    assert result.exit_code == 0 and "ok: paper_no_wind" in result.output, result.output


def test_run_names_paper_beside_the_built_in_scenarios_and_check_says_what_paper_is_to_it(tmp_path):
    """``run`` takes a file, a built-in scenario or ``paper``; ``check`` only the first two: of ``paper`` it says
    that it is the study of ``run`` and names the cases it takes instead (it said paper did not exist)."""
    ran = runner.invoke(app, ["run", "nosuch", "--out", str(tmp_path / "out")])
    assert ran.exit_code == 2 and not (tmp_path / "out").exists()
    assert " ".join(ran.output.split()).endswith("paper_wind), nor 'paper' (both of the paper's cases, which "
                                                 "'wingwatch run paper' runs)")
    checked = " ".join(runner.invoke(app, ["check", "nosuch"]).output.split())
    assert checked.startswith("error: scenario file nosuch does not exist, nor is it a built-in scenario name")
    assert checked.endswith("paper_wind)") and "'paper'" not in checked
    checked = runner.invoke(app, ["check", "paper"])
    assert checked.exit_code == 2
    assert " ".join(checked.output.split()).endswith(
        "paper_wind); 'paper' is the study of 'wingwatch run paper' (both of the paper's cases), not a scenario: "
        "check one of its cases, paper_no_wind or paper_wind")


@pytest.mark.parametrize("command", ["check", "run"])
def test_both_campaign_commands_say_they_take_a_built_in_name(command):
    result = runner.invoke(app, ["campaign", command, "--help"], env={"COLUMNS": "200"})
    assert result.exit_code == 0 and "campaign TOML file (or a built-in campaign name)" in result.output


@pytest.fixture()
def shown(monkeypatch):
    """What the command line prints to its console (stderr), as text."""
    text = io.StringIO()
    monkeypatch.setattr(cli, "console", Console(file=text, width=200, force_terminal=False))
    return text


def test_the_progress_bar_shows_a_label_with_braces_as_it_is(shown):
    """A scenario's name goes to the bar as the task's description, not into the column's format string
    nor read as markup."""
    with cli._progress("gusts {strong} [x]", quiet=False) as callback:
        callback(0.5)
        callback(1.0)
    assert "gusts {strong} [x]" in shown.getvalue()


def test_messages_with_square_brackets_are_printed_as_they_are(shown):
    with pytest.raises(typer.Exit) as stop, cli._user_errors():
        warnings.warn("wind gust must be [low, high]")
        raise ScenarioError("faults[x].amplitude: got [nan, 1.0]")
    assert stop.value.exit_code == 2
    assert shown.getvalue().splitlines() == ["warning: wind gust must be [low, high]",
                                             "error: faults[x].amplitude: got [nan, 1.0]"]


def test_a_flight_without_a_flight_table_is_accepted(short_scenario, tmp_path):
    """control.source = 'flight' with no [flight] table flies with the table's defaults."""
    no_flight = tmp_path / "no_flight.toml"
    no_flight.write_text(short_scenario.read_text().split("[flight]")[0])
    assert 'source = "flight"' in no_flight.read_text()
    result = runner.invoke(app, ["check", str(no_flight)])
    assert result.exit_code == 0, result.output


@pytest.fixture()
def no_simulation(monkeypatch):
    """Simulation.run fails the test: the command must stop before it."""
    def run(*_, **__):
        raise AssertionError("the simulation ran")

    monkeypatch.setattr(Simulation, "run", run)


def test_bad_output_directories_are_refused_before_the_run(short_scenario, tmp_path, no_simulation):
    a_file = tmp_path / "F"
    a_file.write_text("")
    for out in (a_file, a_file / "sub"):
        result = runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "-q", "--no-figures"])
        assert result.exit_code == 2, result.output
        assert f"cannot write {out / 'results.nc'}: {a_file} is not a directory" in result.output


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="a folder that takes no new file: Linux's /proc")
@pytest.mark.parametrize("out", ["/proc/wingwatch_out", "/proc"])
def test_an_output_directory_the_system_refuses_is_refused_before_the_run(short_scenario, no_simulation, out):
    """Root may write anywhere by its permissions, but /proc takes no new file: found by trying, not by asking."""
    result = runner.invoke(app, ["run", str(short_scenario), "--out", out, "-q", "--no-figures"])
    assert result.exit_code == 2, result.output
    assert result.output.splitlines()[-1] == (f"error: cannot write {Path(out) / 'results.nc'}: /proc takes no new "
                                              "file or folder (No such file or directory)")
    assert not Path("/proc/wingwatch_out").exists()


def test_an_os_error_while_writing_is_one_line(short_scenario, tmp_path, monkeypatch):
    def full_disk(ds, path):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr("wingwatch.results.write_results", full_disk)
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "-q", "--no-figures"])
    assert result.exit_code == 2 and "Traceback" not in result.output
    errors = [line for line in result.output.splitlines() if not line.startswith("warning:")]
    assert errors == [f"error: {out / 'results.nc'}: No space left on device"]


@pytest.mark.parametrize("error, said", [
    (OSError(errno.ENOSPC, "No space left on device"), "No space left on device"),  # was "[Errno 28] No space ..."
    (OSError("stream closed"), "OSError: stream closed")])
def test_an_os_error_naming_no_file_is_its_reason(short_scenario, tmp_path, monkeypatch, error, said):
    def failing(ds, path):
        raise error

    monkeypatch.setattr("wingwatch.results.write_results", failing)
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(tmp_path / "out"), "-q", "--no-figures"])
    errors = [line for line in result.output.splitlines() if not line.startswith("warning:")]
    assert result.exit_code == 2 and errors == [f"error: {said}"]


def test_an_interrupted_run_writes_what_it_simulated_apart_from_results(short_scenario, tmp_path, monkeypatch):
    """Ctrl-C: exit code 130, results_partial.nc up to where the run stopped, no results.nc; a finished run
    afterwards removes the stale partial file."""
    import os
    import signal

    original = Simulation.run

    def interrupted_run(self, runs=1, progress=None, variables=None):
        def pressing(fraction):
            if fraction > 0.3 and not pressed:
                pressed.append(fraction)
                os.kill(os.getpid(), signal.SIGINT)
            if progress is not None:
                progress(fraction)
        return original(self, runs, pressing, variables)

    pressed = []
    before = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
    try:
        monkeypatch.setattr(Simulation, "run", interrupted_run)
        out = tmp_path / "out"
        result = runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "--no-figures"])
    finally:
        signal.signal(signal.SIGINT, before)
    assert result.exit_code == 130, result.output
    ds = xr.open_dataset(out / "results_partial.nc")
    until = ds.attrs["simulated_until"]
    assert 0.3 * 30.0 < until < 30.0 and ds.attrs["complete"] == 0 and ds.time.values[-1] < until
    assert " ".join(result.output.split()).count(f"interrupted at t = {until:.10g} s of 30 s: what was simulated "
                                                 f"before t = {until:.10g} s is in {out / 'results_partial.nc'}") == 1
    assert not (out / "results.nc").exists() and not (out / "metrics.json").exists()
    ds.close()
    monkeypatch.setattr(Simulation, "run", original)
    assert runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "-q", "--no-figures"]).exit_code == 0
    assert (out / "results.nc").exists() and not (out / "results_partial.nc").exists()


def test_a_diverged_run_says_where_what_it_simulated_before_is(short_scenario, tmp_path):
    """The leader's fault of 1e308 from 20 s overflows the state: the error names results_partial.nc."""
    text = short_scenario.read_text()
    diverging = tmp_path / "diverging.toml"
    diverging.write_text(text.replace("amplitude = 0.5", "amplitude = 1e308", 1))
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(diverging), "--out", str(out), "-q", "--no-figures"])
    assert result.exit_code == 2 and "Traceback" not in result.output
    message = " ".join(result.output.split())
    assert "the simulation diverged" in message
    assert f"what was simulated before t = 20 s is in {out / 'results_partial.nc'}" in message
    with xr.open_dataset(out / "results_partial.nc") as ds:
        assert ds.attrs["simulated_until"] == pytest.approx(20.0) and np.isfinite(ds.x.values).all()
        assert "health" not in ds


def test_a_run_too_large_for_memory_is_a_clear_error(short_scenario, tmp_path, monkeypatch):
    def run(*_, **__):
        raise MemoryError("Unable to allocate 268. GiB for an array with shape (30000000000, 1, 4, 9)")

    monkeypatch.setattr(Simulation, "run", run)
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(tmp_path / "out"), "-q"])
    assert result.exit_code == 2
    assert "needs more memory than is available (Unable to allocate 268. GiB" in result.output
    assert "raise [simulation] record_dt or shorten the run" in result.output


def test_a_run_too_short_for_some_metrics_keeps_the_others(tmp_path):
    """paper_no_wind's faults start at 10 s (F1) and 20 s (L, F3): in 22 s only F1's and F2's windows hold records.
    (In 20 s or less, L's and F3's faults never act: channels without a fault, tests/test_channel_onsets.py.)"""
    short = tmp_path / "twenty_two.toml"
    short.write_text(shortened_text("paper_no_wind", 22.0))
    late = "the fault metrics' window of agent L starts at 25 s (its fault onset 20 s + settle 5 s) (and of 1 other " \
           "channel), after the end of the run (last record 21.99 s): their metrics are NaN"
    check = runner.invoke(app, ["check", str(short)])
    assert check.exit_code == 0 and late in " ".join(check.output.split())
    out = tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("always", ShortRunWarning)  # pytest's configuration ignores it
        result = runner.invoke(app, ["run", str(short), "--out", str(out), "--no-figures"])
    assert result.exit_code == 0, result.output
    assert " ".join(result.output.split()).count(late) == 1  # the run's metrics and their spread: said once
    scored = json.loads((out / "metrics.json").read_text())["fault_estimation"]
    assert scored["L"]["f1"]["rmse"] is None and scored["F3"]["f1"]["rmse"] is None  # NaN, as JSON's null
    ds = load_results(out / "results.nc")
    for agent in ("F1", "F2"):  # scored from their onset + 5 s (F2: no fault, from 5 s) to the end
        one = ds.sel(agent=agent, fault="f1")
        onset = float(one["fault_onset"])
        window = one["time"].values >= (onset if math.isfinite(onset) else 0.0) + 5.0
        error = (one["f"] - one["f_hat"]).values[window]
        assert scored[agent]["f1"]["rmse"] == pytest.approx(np.sqrt(np.mean(error ** 2)), rel=1e-12)


@pytest.fixture()
def results_file(short_scenario, tmp_path):
    """results.nc of one run of the short scenario."""
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(tmp_path / "run"), "-q", "--no-figures"])
    assert result.exit_code == 0, result.output
    return tmp_path / "run" / "results.nc"


def test_animate_refuses_a_run_not_in_the_results_and_a_bad_output(results_file, tmp_path):
    gif = tmp_path / "a.gif"
    for run in ("5", "-1"):
        result = runner.invoke(app, ["animate", str(results_file), "--out", str(gif), "--run", run])
        assert result.exit_code == 2 and not isinstance(result.exception, Exception)
        assert f"--run {run} is not in {results_file}: it holds 1 run(s), 0..0" in result.output
    (tmp_path / "F").write_text("")
    result = runner.invoke(app, ["animate", str(results_file), "--out", str(tmp_path / "F" / "a.gif")])
    assert result.exit_code == 2 and not isinstance(result.exception, Exception)
    assert f"cannot write {tmp_path / 'F' / 'a.gif'}: {tmp_path / 'F'} is not a directory" in result.output
    assert not gif.exists()


def test_animate_names_a_file_that_is_not_results(results_file, tmp_path):
    """metrics.json given instead of results.nc: xarray's advice to install IO backends was shown."""
    metrics = results_file.parent / "metrics.json"
    result = runner.invoke(app, ["animate", str(metrics), "--out", str(tmp_path / "a.gif")])
    assert result.exit_code == 2 and not isinstance(result.exception, Exception)
    assert "it is not a netCDF file of results" in result.output and "metrics.json" in result.output
    assert "IO backends" not in result.output and "installing" not in result.output


def test_animate_of_results_that_did_not_fly_names_the_switch(tmp_path):
    """It asked "was the [flight] layer enabled?"; the switch is control.source, a [flight] table alone does not fly."""
    text = shortened_text("paper_no_wind", 2.0)
    path = tmp_path / "calm.toml"
    path.write_text(text.replace('source = "flight"', 'source = "zero"').split("[flight]")[0])
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "run"), "-q", "--no-figures"])
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["animate", str(tmp_path / "run" / "results.nc"), "--out", str(tmp_path / "a.gif")])
    assert result.exit_code == 2 and not isinstance(result.exception, Exception)
    said = " ".join(result.output.split())
    assert ("the run did not fly: set control.source = 'flight' (a [flight] table alone does not fly the formation)"
            in said), result.output
    assert "was the [flight] layer enabled" not in said


@pytest.mark.parametrize("quiet", [[], ["-q"]])
def test_run_writes_the_separation_figure_of_a_formation_that_watches_for_collisions(tmp_path, quiet):
    """The figures not written, as they draw no data, are named, also under --quiet (which hid it): it silences
    progress and tables, not what was left out."""
    from wingwatch.scenario import builtin_scenario_path

    text = builtin_scenario_path("collision").read_text().replace("duration = 60.0", "duration = 6.0", 1)
    (tmp_path / "collision.toml").write_text(text)
    result = runner.invoke(app, ["run", str(tmp_path / "collision.toml"), "--out", str(tmp_path / "out"), *quiet])
    assert result.exit_code == 0, result.output
    figures = {path.name for path in (tmp_path / "out" / "figures").iterdir()} - {"figures.json"}  # the record
    assert {"flight_separation.png", "flight_trajectories.png"} <= figures
    assert "flight_control_inputs.png" not in figures
    # no fault: its estimates are round-off and J lies below its axis in every panel; not written, and said so
    assert not figures & {f"{name}.{ext}" for name in ("fig14_faults", "detection_statistic") for ext in ("png", "pdf")}
    assert {"fig17_control_inputs.png", "health_timeline.png"} <= figures
    said = " ".join(result.output.split())
    assert said.count("figures not written") == 1
    assert "figures not written, as no panel of theirs draws data: fig14_faults, detection_statistic" in said
    assert (f"and {len(figures)} figure files" in said) is not quiet  # the closing summary


def test_run_of_several_runs_reports_their_mean_and_spread(tmp_path):
    """runs = 3: metrics.json keeps run 0's metrics and adds each metric's statistics over the runs; RMSE is
    recomputed here from results.nc by numpy, run by run."""
    text = shortened_text("paper_no_wind", 30.0)
    text = text.replace("[simulation]", "[simulation]\nruns = 3", 1)
    (tmp_path / "three.toml").write_text(text)
    result = runner.invoke(app, ["run", str(tmp_path / "three.toml"), "--out", str(tmp_path / "out"), "--no-figures"])
    assert result.exit_code == 0, result.output
    assert "mean ± standard deviation over 3 runs" in result.output
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    ds = xr.open_dataset(tmp_path / "out" / "results.nc", engine="h5netcdf")
    window = ds["time"] >= float(ds["fault_onset"].sel(agent="F1", fault="f1")) + 5.0
    error = (ds["f"] - ds["f_hat"]).sel(agent="F1", fault="f1").where(window, drop=True).transpose("run", "time")
    rmse = np.sqrt(np.mean(error.values ** 2, axis=1))
    spread = metrics["fault_estimation_over_runs"]["F1"]["f1"]["rmse"]
    assert spread["runs"] == 3 and np.ptp(rmse) > 0
    assert spread["mean"] == pytest.approx(rmse.mean(), rel=1e-9)
    assert spread["std"] == pytest.approx(rmse.std(ddof=1), rel=1e-9)
    assert (spread["min"], spread["max"]) == (pytest.approx(rmse.min(), rel=1e-9), pytest.approx(rmse.max(), rel=1e-9))
    assert metrics["fault_estimation"]["F1"]["f1"]["rmse"] == pytest.approx(rmse[0], rel=1e-9)


def test_check_writes_its_report_to_stdout_and_its_warnings_to_stderr():
    """`wingwatch check FILE > report.txt` keeps the report (messages, such as warnings, go to stderr)."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "wingwatch", "check", "paper_no_wind"], capture_output=True,
                          text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("ok: paper_no_wind: 4 agents") and "(A, C) is observable" in done.stdout
    assert "ok:" not in done.stderr and "warning:" in done.stderr  # the printed gains' degeneracy (docs/math.md)


def test_a_warning_repeated_in_one_command_is_printed_once(capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        with cli._user_errors():
            for _ in range(3):
                warnings.warn("the same advice", UserWarning)
            warnings.warn("other advice", UserWarning)
    err = capsys.readouterr().err
    assert err.count("warning: the same advice") == 1 and err.count("warning: other advice") == 1


def test_a_spread_cell_says_over_how_many_runs_the_metric_had_a_value():
    assert cli._spread_cell({"mean": 12.5, "std": 0.25, "runs": 3}, ".4g", 3) == "12.5 ± 0.25"
    assert cli._spread_cell({"mean": 12.5, "std": float("nan"), "runs": 1}, ".4g", 3) == "12.5 (1/3 runs)"  # no ± nan
    assert cli._spread_cell({"mean": float("nan"), "std": float("nan"), "runs": 0}, ".4g", 3) == "-"


def test_the_run_summary_lists_the_gain_check_under_the_formation(capsys, tmp_path):
    """Follower 2 leaves at 5 s: the re-verification of the gains is printed as the formation's, not the leader's."""
    from wingwatch.comms import CommunicationFailure
    from wingwatch.presets import paper_estimator
    from wingwatch.signals import DisturbanceModel, FaultSchedule
    from wingwatch.topology import Topology

    ds = Simulation(paper_estimator(), Topology.paper_fig4(), FaultSchedule(4, 1), DisturbanceModel(1), duration=6.0,
                    communication=[CommunicationFailure(2, "transceiver", 5.0)]).run()
    cli._print_summary("fig4", {}, tmp_path, [], cli._event_rows(ds))
    rows = [[cell.strip() for cell in line.split("│")] for line in capsys.readouterr().out.splitlines()
            if "gains_reverified" in line]
    assert [row[1:4] for row in rows] == [["5", "formation", "gains_reverified"]]  # t [s], UAV, event


def test_the_paper_jobs_seed_campaign_runs_the_seeds_its_stored_text_says():
    """`run paper --seeds 7`: the campaign run and the text its manifest stores are the shipped file's with 7 runs
    (and "7 seeds" in the description), nothing else changed."""
    from wingwatch.campaign.config import builtin_campaign_path
    from wingwatch.cli import _paper_campaign

    shipped = tomllib.loads(builtin_campaign_path("paper_wind_seeds").read_text(encoding="utf-8"))
    campaign = _paper_campaign(7)
    stored = tomllib.loads(campaign.source_text)
    assert stored == {**shipped, "runs": 7, "description": shipped["description"].replace(
        f"{shipped['runs']} seeds", "7 seeds")}
    assert shipped["runs"] != 7 and "7 seeds" in stored["description"]
    assert (campaign.config.runs, campaign.config.description) == (7, stored["description"])


def test_the_paper_jobs_seed_campaign_shows_its_batches_warnings_once(tmp_path, monkeypatch):
    """run paper's campaign over seeds passes what its batches recorded to the command's warning display."""
    import types

    import wingwatch.campaign
    import wingwatch.campaign.summary
    from wingwatch.campaign.execute import CampaignWarning
    from wingwatch.cli import _paper_campaign, _paper_seed_rows

    raised = CampaignWarning("UnstableEstimatorWarning", "the step is too long", count=3, batches=2)
    report = types.SimpleNamespace(warnings=[raised], batches=4, earlier_batches=0)
    monkeypatch.setattr(wingwatch.campaign, "run_campaign", lambda *args, **kwargs: report)
    monkeypatch.setattr(wingwatch.campaign, "load_campaign_results", lambda out: None)
    monkeypatch.setattr(wingwatch.campaign.summary, "summarize", lambda results: None)
    monkeypatch.setattr(wingwatch.campaign.summary, "paper_campaign_rows", lambda summary, **options: ["row"])
    shown = []
    rows = _paper_seed_rows(tmp_path, _paper_campaign(2), True, lambda message, note="": shown.append((message, note)),
                           "wingwatch run paper")
    assert rows == ["row"]
    assert shown == [("the step is too long", "raised 3 times in 2 of 4 batches")]


def test_a_batch_whose_runs_would_be_coupled_by_a_redesign_says_what_to_do_from_the_command_line(tmp_path,
                                                                                                 monkeypatch):
    """runs = 4 with redesigns on per-run collisions: the Python advice (Simulation.run([r])) is no use here.
    The designed gains stay certified when F1 and F2 leave, so the check is made to fail on a smaller graph."""
    from _flight_helpers import parting_collisions

    from wingwatch.cli import _run_one
    from wingwatch.errors import SimulationError
    from wingwatch.supervision import GainGuard

    monkeypatch.setattr(GainGuard, "check", lambda self, estimator, topologies, *shared:
                        (all(t.n_agents == 4 for t in topologies), "made to fail on a smaller graph"))

    base = parting_collisions()
    scenario = parting_collisions(
        simulation={"runs": 4},
        reconfiguration={**base.reconfiguration.model_dump(), "on_uncertified": "redesign"},
        estimator={**base.estimator.model_dump(), "gains": "design"})
    with pytest.raises(SimulationError, match=r"redesigned for run .*: set \[simulation\] runs = 1 and vary seed, "
                                              r"or run the runs as a campaign") as raised:
        _run_one(scenario, tmp_path / "out", quiet=True, figures=False, history="wingwatch run")
    assert "Simulation.run" not in str(raised.value)


def test_a_batchs_printed_events_are_run_0s_as_its_metrics_and_figures_and_metrics_json_has_every_runs(tmp_path):
    """Collisions that differ per run: with seed 1, run 3's F1 leaves first. The table took the run of the
    earliest event row (run 3) while the metrics and figures are run 0's; metrics.json kept that run alone."""
    from _flight_helpers import parting_collisions

    from wingwatch.cli import _event_rows, _run_one

    scenario = parting_collisions(simulation={"runs": 4, "duration": 10.0}).with_overrides(seed=1)
    ds, metrics = _run_one(scenario, tmp_path / "out", quiet=True, figures=False, history="wingwatch run")
    first = sorted(zip(ds.event_time.values, ds.event_run.values))[0]
    assert first[1] != 0  # the case the rule got wrong
    printed = _event_rows(ds.isel(run=0))
    assert printed and {row[1] for row in printed} == {0}
    assert {row["run"] for row in metrics["events"]} == set(ds.event_run.values.tolist())
    assert len(metrics["events"]) == ds.event_time.size


def test_a_metric_without_a_value_shows_as_in_the_batch_table():
    """The single-run table printed "nan" where the batch table prints "-"."""
    from wingwatch.cli import _fault_table

    metrics = {"runs": 1, "fault_estimation": {"F2": {"f1": {"rmse": 0.1, "max_abs_error": 0.3, "mean_error": 0.01,
                                                             "relative_mean_error_pct": float("nan"),
                                                             "convergence_time": float("inf")}}}}
    console = Console(record=True, width=200)
    console.print(_fault_table("case", metrics))
    text = console.export_text()
    assert "nan" not in text and " - " in text and "inf" in text  # inf: never converged, a value


def test_the_relative_error_column_is_headed_by_its_definition():
    """The heading "rel. mean %" did not say which relative error, nor that it is |mean e_f|, not signed."""
    from wingwatch.cli import _fault_table

    values = {"rmse": 0.1, "max_abs_error": 0.3, "mean_error": -0.05, "relative_mean_error_pct": 2.5,
              "convergence_time": 3.0}
    console = Console(record=True, width=200)
    console.print(_fault_table("case", {"runs": 1, "fault_estimation": {"F1": {"f1": values}}}))
    header, row = [[cell.strip() for cell in line.split("┃" if "┃" in line else "│")[1:-1]]
                   for line in console.export_text().splitlines() if line.startswith(("┃", "│"))]
    assert header == ["agent", "fault", "RMSE", "max |e_f|", "mean e_f", "|mean e_f| / max|f| [%]", "t_conv [s]"]
    assert row == ["F1", "f1", "0.1", "0.3", "-0.05", "2.5", "3"]  # the bias signed, its relative size not


def test_a_narrow_terminal_wraps_the_tables_numbers_rather_than_cutting_them_short():
    """A run with a fault of amplitude 1e160 printed its mean error as "-2.86e+1…" in an 80-column terminal."""
    from wingwatch.cli import _fault_table

    values = {"rmse": 1.234e160, "max_abs_error": 5.678e160, "mean_error": -2.86e160,
              "relative_mean_error_pct": 12.5, "convergence_time": float("inf")}
    console = Console(record=True, width=60)
    console.print(_fault_table("case", {"runs": 1, "fault_estimation": {"F1": {"f1": values}}}))
    text = console.export_text()
    assert "…" not in text and text.count("160") == 3  # each exponent whole, on the cell's second line


def test_a_large_formation_s_table_lists_its_faulty_uavs_and_the_first_others():
    """A run of 10,000 UAVs printed a 10,000-row table; it lists the UAVs of the figures, metrics.json all."""
    from wingwatch.cli import _fault_table, _table_agents
    from wingwatch.plots import MAX_AGENT_PANELS

    def values(scale):
        return {"rmse": 0.1, "max_abs_error": 0.2, "mean_error": 0.0, "relative_mean_error_pct": 1.0,
                "convergence_time": 3.0, "fault_scale": scale}

    labels = [f"F{k}" for k in range(400)]
    onsets = np.where(np.isin(np.arange(400), [50, 300]), 10.0, np.inf)
    ds = xr.Dataset({"fault_onset": ("agent", onsets)}, coords={"agent": labels})
    per_agent = {label: {"f1": values(2.0 if np.isfinite(onset) else 0.0)} for label, onset in zip(labels, onsets)}
    console = Console(record=True, width=200)
    console.print(_fault_table("big", {"runs": 1, "fault_estimation": per_agent}, _table_agents(ds)))
    text = console.export_text()
    rows = [line.split("│")[1].strip() for line in text.splitlines() if line.startswith("│")]
    assert rows == ["F0", "F1", "F2", "F3", "F4", "F5", "F6", "F7", "F8", "F9", "F50", "F300"]
    assert len(rows) == MAX_AGENT_PANELS and "12 of 400 UAVs" in text


def test_a_large_formation_s_detection_table_lists_its_faulty_uavs_of_the_whole_formation_and_says_how_many():
    """The detection table's counts are of every UAV, also those record_agents leaves out: it lists the faulty
    ones among them (a trajectory of F1 alone recorded), and says that it lists 12 of 400."""
    from wingwatch.cli import _detection_table, _table_agents

    labels = [f"F{k}" for k in range(400)]
    faulty = np.isin(np.arange(400), [50, 300])
    ds = xr.Dataset({"fault_onset": ("formation_agent", np.where(faulty, 10.0, np.inf)),
                     "f": (("time", "agent"), np.zeros((3, 1)))},
                    coords={"formation_agent": labels, "agent": ["F1"]})
    agents = {label: {"detection_delay": 0.5 if hit else np.nan, "detected": bool(hit), "faulty": bool(hit),
                      "isolated": bool(hit), "wrong_isolations": 0, "false_alarms": 0, "first_false_alarm": np.nan}
              for label, hit in zip(labels, faulty)}
    metrics = {"runs": 1, "recorded_agents": ["F1"], "detection": {"agents": agents, "formation": {
        "missed_detections": 0, "faulty_agents": 2, "false_alarms": 0, "wrong_isolations": 0}}}
    console = Console(record=True, width=200)
    console.print(_detection_table("big", metrics, _table_agents(ds, formation=True)))
    text = console.export_text()
    rows = [line.split("│")[1].strip() for line in text.splitlines() if line.startswith("│")]
    assert rows == ["F0", "F1", "F2", "F3", "F4", "F5", "F6", "F7", "F8", "F9", "F50", "F300"]
    said = " ".join(text.split())
    assert "12 of 400 UAVs listed; every UAV in metrics.json" in said
    assert "judges F0, F2, F3, F4, F5, F6, F7, F8 and 391 more too" in said


def test_a_campaigns_warning_naming_its_point_is_not_shown_again_after_its_message_alone():
    """run paper shows each case's advice when it builds the case, then its seed campaign checks the same
    scenarios as sweep points: the advice came a second time, prefixed with the point."""
    from wingwatch.cli import _user_errors, console

    with console.capture() as captured, _user_errors() as show_once:
        show_once("faults stay below J_th")
        show_once("sweep point wind=True: faults stay below J_th")
        show_once("sweep point wind=True: another point's advice")
        show_once("sweep point wind=True: another point's advice")
    text = captured.get()
    assert text.count("faults stay below J_th") == 1 and text.count("another point's advice") == 1


def test_the_table_says_when_a_uav_s_window_ends_at_its_departure(tmp_path):
    """comf_follower2: F2 leaves at 60 s, and its metrics stop there (docs/metrics.md); the table says so."""
    text = builtin_scenario_path("comf_follower2").read_text()
    short = tmp_path / "comf.toml"
    short.write_text(re.sub(r"(?m)^duration = .*$", "duration = 80.0", text, count=1))
    result = runner.invoke(app, ["run", str(short), "--out", str(tmp_path / "out"), "--no-figures"])
    assert result.exit_code == 0, result.output
    assert "the windows of F2 end at their departure (-: it left before its window began)" in " ".join(
        result.output.split())


def test_run_writes_and_prints_the_detection_metrics_of_its_health_monitor(tmp_path):
    """paper_no_wind for 30 s: F1's fault (10 s) detected at 10.3 s, L's and F3's (20 s) missed; metrics.json
    holds what the results' events give, and the printed table says it."""
    text = shortened_text("paper_no_wind", 30.0)
    (tmp_path / "short.toml").write_text(text)
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(tmp_path / "short.toml"), "--out", str(out), "--no-figures"],
                           terminal_width=200)
    assert result.exit_code == 0, result.output
    written = _standard_json((out / "metrics.json").read_text())["detection"]
    ds = load_results(out / "results.nc")
    events = list(zip(ds.event_time.values, ds.event_agent.values.astype(str), ds.event_kind.values.astype(str)))
    detections = {agent: [float(t) for t, a, k in events if a == agent and k == "detection"]
                  for agent in ds.agent.values.tolist()}
    onsets = {agent: float(ds.fault_onset.sel(agent=agent).min()) for agent in ds.agent.values.tolist()}
    assert detections == {"L": [], "F1": [10.3], "F2": [], "F3": []} and onsets["F1"] == 10.0
    for agent, times in detections.items():
        assert written["agents"][agent]["detected"] == bool(times)
        assert _number(written["agents"][agent]["detection_delay"]) == pytest.approx(
            times[0] - onsets[agent] if times else math.nan, nan_ok=True)
        assert written["agents"][agent]["false_alarms"] == 0
    assert written["formation"] == {"faulty_agents": 3, "missed_detections": 2, "false_alarms": 0,
                                    "wrong_isolations": 0}
    assert "2 of 3 faulty UAVs missed, 0 false alarms, 0 wrong isolations" in result.output
    assert re.search(r"F1 │ +0\.3 │ +0 │ +yes │ +0 │ +0 │ +- │", result.output)  # held 0 s: no crosstalk hold
    assert re.search(r"F3 │ +missed │", result.output) and re.search(r"F2 │ +- │", result.output)


def test_run_of_several_runs_writes_the_detection_metrics_of_every_run_and_their_rates(tmp_path):
    """paper_no_wind, 30 s, runs = 3, disturbance_bound = 0.2 (false alarms that differ per run): metrics.json
    holds each run's metrics as the events of results.nc give them by hand, and their rates over the runs."""
    text = shortened_text("paper_no_wind", 30.0)
    text = text.replace("[simulation]", "[simulation]\nruns = 3", 1)
    low_bound = text.replace('threshold = "rms"', 'threshold = "rms"\ndisturbance_bound = 0.2')
    (tmp_path / "three.toml").write_text(low_bound)
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(tmp_path / "three.toml"), "--out", str(out), "--no-figures"],
                           terminal_width=200)
    assert result.exit_code == 0, result.output
    metrics = _standard_json((out / "metrics.json").read_text())
    over_runs = metrics["detection_over_runs"]
    ds = load_results(out / "results.nc")
    expected = [detection_by_hand(ds, run) for run in range(3)]
    assert [run["run"] for run in over_runs["runs"]] == [0, 1, 2] and over_runs["runs"][0]["agents"] == \
        metrics["detection"]["agents"]
    for run, by_hand in zip(over_runs["runs"], expected):
        for agent, values in by_hand.items():
            for name, value in values.items():
                got = run["agents"][agent][name]
                same = got is value if isinstance(value, bool) else _number(got) == pytest.approx(value, nan_ok=True)
                assert same, (run["run"], agent, name, got, value)
    false_alarms = [[values["false_alarms"] for values in by_hand.values()] for by_hand in expected]
    assert len({sum(row) for row in false_alarms}) > 1  # the runs differ
    for i, agent in enumerate(ds.agent.values.tolist()):
        rates = over_runs["rates"]["agents"][agent]
        assert rates["false_alarms"]["mean"] == pytest.approx(np.mean([row[i] for row in false_alarms]))
        faulty = [by_hand[agent] for by_hand in expected if by_hand[agent]["faulty"]]
        assert rates["missed_detection"]["runs"] == len(faulty)
        if faulty:
            assert rates["missed_detection"]["mean"] == pytest.approx(np.mean([not v["detected"] for v in faulty]))
    totals = sum(sum(row) for row in false_alarms)
    assert over_runs["rates"]["formation"]["false_alarms"]["mean"] == pytest.approx(totals / 3)
    assert "over the 3 runs: " in result.output and f"{totals} false alarms" in " ".join(result.output.split())


def test_run_without_a_health_monitor_writes_no_detection_metrics(tmp_path):
    text = shortened_text("paper_no_wind", 12.0)
    (tmp_path / "short.toml").write_text(text.replace("[health]\nenabled = true", "[health]\nenabled = false"))
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(tmp_path / "short.toml"), "--out", str(out), "--no-figures"],
                           terminal_width=200)
    assert result.exit_code == 0, result.output
    assert "detection" not in _standard_json((out / "metrics.json").read_text())
    assert "fault detection" not in result.output


def test_run_draws_its_figures_at_the_size_dpi_and_titles_asked(short_scenario, tmp_path):
    """--figure-size column --dpi --no-titles reach every figure, also those drawn by the figure processes."""
    from PIL import Image

    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "-q", "--figure-size", "column",
                                 "--dpi", "120", "--no-titles"])
    assert result.exit_code == 0, result.output
    pngs = sorted((out / "figures").glob("*.png"))
    assert len(pngs) >= 6 and {"fig09_states_X.png", "flight_trajectories.png"} <= {p.name for p in pngs}
    for png in pngs:
        with Image.open(png) as image:
            assert image.size[0] == pytest.approx(3.5 * 120, abs=2), png.name
            assert image.info["dpi"] == pytest.approx((120, 120), abs=0.1)  # stored as dots per metre
        assert "seed" in png.with_suffix(".txt").read_text(encoding="utf-8")  # the caption: scenario and seed


def test_an_unknown_figure_size_is_refused_naming_the_sizes(short_scenario, tmp_path):
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(tmp_path / "o"), "--figure-size", "a4"])
    assert result.exit_code == 2
    assert "--figure-size 'a4' is not one of page, column" in result.output
    assert not (tmp_path / "o").exists()  # refused before the run


#: The command of a subprocess running ``wingwatch run`` with the figures of tests/_slow_figures.py, drawn by two
#: processes: argv[1] the scenario, argv[2] OUT, argv[3] the folder where the slow figures say they began.
SLOW_FIGURES_RUN = """
import sys
from pathlib import Path
import _slow_figures
import wingwatch.cli as cli
_, scenario, out, started = sys.argv
cli._figure_jobs = lambda ds, out_dir, *_: _slow_figures.figure_jobs(out_dir, Path(started))
cli._figure_workers = lambda: 2
sys.argv = ["wingwatch", "run", scenario, "--out", out, "-q"]
cli.app()
"""


@pytest.mark.parametrize("pressed", ["command", "terminal"])
def test_a_ctrl_c_while_the_figures_are_drawn_ends_the_run_at_once_saying_what_it_kept(tmp_path, pressed):
    """SIGINT to the command alone (kill -INT), or to its process group as a terminal sends it, while both figure
    processes draw a figure of two minutes: exit code 130 within seconds (it waited for the figures, or for
    good), naming the files complete and the 2 figures drawn of 8, last (the pool's exit printed a traceback after
    it when the figure processes were interrupted too); no figure process is left."""
    import os
    import signal
    import subprocess
    import sys
    import time

    scenario = shortened_file(tmp_path, "paper_no_wind", 1.0)
    out, started = tmp_path / "out", tmp_path / "started"
    started.mkdir()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent), *sys.path])}
    command = subprocess.Popen([sys.executable, "-c", SLOW_FIGURES_RUN, str(scenario), str(out), str(started)],
                               stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while len(list(started.iterdir())) < 2 and command.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert command.poll() is None, command.stderr.read()
        (os.kill if pressed == "command" else os.killpg)(command.pid, signal.SIGINT)
        _, errors = command.communicate(timeout=20)
    finally:
        if command.poll() is None:
            os.killpg(command.pid, signal.SIGKILL)  # its session: the figure processes too
    assert command.returncode == 130, errors
    said = " ".join(errors.split())
    assert said.endswith(f"interrupted while drawing the figures: kept {out / 'results.nc'}, "
                         f"{out / 'metrics.json'} and 2 of 8 figures in {out / 'figures'}"), errors
    assert json.loads((out / "figures" / cli.FIGURE_RECORD).read_text())["files"] == [
        f"quick{i}.{kind}" for i in range(2) for kind in ("pdf", "png")]
    figure_processes = subprocess.run(["pgrep", "-s", str(command.pid), "-f", "spawn_main"], capture_output=True)
    assert figure_processes.stdout == b""  # its resource tracker may still be ending


@pytest.mark.parametrize("stop, code, said", [
    (KeyboardInterrupt, 130, "interrupted while drawing the figures: kept {out}/results.nc, {out}/metrics.json and "
                             "1 of 3 figures in {out}/figures (and quick1.png, whose PDF was not written)"),
    (OSError(28, "No space left on device"), 2, "error: No space left on device")])
def test_the_figure_record_lists_exactly_the_files_written_when_the_writing_stops(tmp_path, monkeypatch, stop, code,
                                                                                  said):
    """A Ctrl-C, or an error, between the PNG of a figure and its PDF: the record named the figures whose PDF was
    written (the Ctrl-C) or was not written at all (the error, which the figures' writer did not catch), and the
    PNG, left unrecorded, stayed through the next run. The record now lists every file in the folder, and the next
    run removes them all."""
    import matplotlib.figure
    from _slow_figures import quick_figure

    from wingwatch.plots import FigureJob

    monkeypatch.setattr(cli, "_figure_workers", lambda: 1)
    monkeypatch.setattr(cli, "_figure_jobs", lambda ds, out_dir, *_: [
        FigureJob(quick_figure, ("run",), out_dir / "figures", f"quick{i}", needs=()) for i in range(3)])
    savefig = matplotlib.figure.Figure.savefig

    def stopped_before_the_second_pdf(fig, name, *args, **kwargs):
        if Path(name).name == ".quick1.pdf.partial":
            raise stop
        return savefig(fig, name, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", stopped_before_the_second_pdf)
    scenario, out = shortened_file(tmp_path, "paper_wind", 2.0), tmp_path / "out"
    result = runner.invoke(app, ["run", str(scenario), "--out", str(out), "-q"])
    assert result.exit_code == code
    assert " ".join(result.output.split()).endswith(said.format(out=out))
    folder = out / "figures"
    on_disk = sorted(path.name for path in folder.iterdir())
    assert on_disk == [cli.FIGURE_RECORD, "quick0.pdf", "quick0.png", "quick1.png"]
    assert json.loads((folder / cli.FIGURE_RECORD).read_text())["files"] == on_disk[1:]
    monkeypatch.undo()
    again = runner.invoke(app, ["run", str(scenario), "--out", str(out), "-q", "--no-figures"])
    assert again.exit_code == 0, again.output
    assert list(folder.iterdir()) == []


def test_the_files_of_the_figures_drawn_are_those_complete_and_the_partial_ones_are_removed(tmp_path):
    """A figure process ended while saving leaves its file under a temporary name (results.partial_file): it is
    removed, and the PNG beside it, complete, is counted as drawn; a figure counts as kept once its PDF is."""
    from types import SimpleNamespace

    folder = tmp_path / "figures"
    folder.mkdir()
    for name in ("done.png", "done.pdf", "cut.png", ".cut.pdf.partial", "mine.png"):
        (folder / name).write_bytes(b"x")
    jobs = [SimpleNamespace(directory=folder, name=name) for name in ("done", "cut", "unbegun")]
    assert cli.drawn_files(jobs) == [folder / "done.png", folder / "done.pdf", folder / "cut.png"]
    assert sorted(path.name for path in folder.iterdir()) == ["cut.png", "done.pdf", "done.png", "mine.png"]
    kept = cli._KeptOutputs(tmp_path)
    kept.step, kept.figure_jobs = "drawing the figures", jobs
    assert kept.sentence() == (f"while drawing the figures: kept 1 of 3 figures in {folder} (and cut.png, whose PDF "
                               "was not written)")


@pytest.mark.parametrize("stopped, said", [
    ("wingwatch.results.write_results", "while writing results.nc: nothing was kept (the run's results are lost: "
                                        "run it again)"),
    ("wingwatch.metrics.fault_estimation_metrics", "while computing the metrics: kept {out}/results.nc"),
    ("wingwatch.scenario.Scenario.build", "while building paper_wind: nothing was written to {out}")])
def test_a_ctrl_c_outside_the_simulation_names_the_files_complete(short_scenario, tmp_path, monkeypatch, stopped,
                                                                 said):
    def pressed(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(stopped, pressed)
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "-q", "--no-figures"])
    assert result.exit_code == 130
    assert result.output.splitlines()[-1] == "interrupted " + said.format(out=out)


def test_metrics_json_cut_short_by_a_ctrl_c_is_not_left_truncated(short_scenario, tmp_path, monkeypatch):
    """metrics.json was written in place: a Ctrl-C half-way left half of it under its name, while the line said
    only results.nc was kept. It is written whole or not at all; a run uncut writes the metrics it computed."""
    from _cut_writes import cut_text_writes

    out = tmp_path / "out"
    cut = cut_text_writes(monkeypatch, "metrics.json")
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "-q", "--no-figures"])
    assert result.exit_code == 130 and cut, result.output
    assert result.output.splitlines()[-1] == f"interrupted while computing the metrics: kept {out / 'results.nc'}"
    assert sorted(path.name for path in out.iterdir()) == ["results.nc"]
    monkeypatch.undo()
    computed = []
    write_outputs = cli._write_outputs
    monkeypatch.setattr(cli, "_write_outputs", lambda *args, **kwargs: computed.append(
        write_outputs(*args, **kwargs)) or computed[-1])
    assert runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "-q", "--no-figures"]).exit_code == 0
    assert json.loads((out / "metrics.json").read_text(encoding="utf-8")) == json.loads(
        json.dumps(cli.standard_json(computed[0]), allow_nan=False))
    assert sorted(path.name for path in out.iterdir()) == ["metrics.json", "results.nc"]


def _paper_cases_stood_in_for(monkeypatch, rows) -> None:
    """`run paper` without its runs: each case's results an empty dataset (and its directory empty), the
    comparison's rows ``rows``, and the provenance of a fixed date (for the text written to be known)."""
    def run_one(scenario, out_dir, *args, **kwargs):
        out_dir.mkdir(parents=True, exist_ok=True)
        return xr.Dataset(), None

    monkeypatch.setattr(cli, "_run_one", run_one)
    monkeypatch.setattr(cli, "_run_zero", lambda ds: ds)
    monkeypatch.setattr(cli, "_designed_gain_rows", lambda scenarios: [])
    monkeypatch.setattr("wingwatch.report.paper_comparison", lambda *args, **kwargs: list(rows))
    monkeypatch.setattr("wingwatch.provenance.file_attrs", lambda history: {
        "wingwatch_version": "1.0", "date_created": "2021-01-01T00:00:00Z", "history": history})


def test_comparison_md_cut_short_by_a_ctrl_c_is_not_left_truncated(tmp_path, monkeypatch):
    """`run paper`'s comparison.md was written in place: a Ctrl-C half-way left half a report under its name. The
    cases' runs are stood in for (the write is what is tested); uncut, the file is render_comparison's text."""
    from _cut_writes import cut_text_writes

    from wingwatch.report import ComparisonRow, render_comparison

    rows = [ComparisonRow("F1 maximum average fault estimation error", "0.26 %", "0.25 %", "signed mean", "ok")]
    out = tmp_path / "paper"
    command = ["run", "paper", "--out", str(out), "--seeds", "0", "-q", "--no-figures"]
    _paper_cases_stood_in_for(monkeypatch, rows)
    cut = cut_text_writes(monkeypatch, "comparison.md")
    result = runner.invoke(app, command)
    assert result.exit_code == 130 and cut, result.output
    assert result.output.splitlines()[-1] == "interrupted"
    assert sorted(path.name for path in out.iterdir()) == ["no_wind", "wind"]
    monkeypatch.undo()
    _paper_cases_stood_in_for(monkeypatch, rows)
    result = runner.invoke(app, command)
    assert result.exit_code == 0, result.output
    history = f"2021-01-01T00:00:00Z wingwatch run paper --out {out} --quiet --no-figures --seeds 0"
    header = (out / "comparison.md").read_text(encoding="utf-8").split("\n\n")[1]  # under the title
    assert header.startswith("Both cases from the built-in scenarios `paper_no_wind` and `paper_wind`, seed ")
    assert (out / "comparison.md").read_text(encoding="utf-8") == render_comparison(rows, header, {
        "wingwatch_version": "1.0", "date_created": "2021-01-01T00:00:00Z", "history": history})
    assert sorted(path.name for path in out.iterdir()) == ["comparison.md", "no_wind", "wind"]


def _interrupted_partial(*args, **kwargs):
    """A simulation stopped by its first Ctrl-C, at the end of a block (its partial results are never read)."""
    from types import SimpleNamespace

    from wingwatch.errors import SimulationInterrupted

    raise SimulationInterrupted(SimpleNamespace(until=1.5))


def _pressed(*args, **kwargs):
    raise KeyboardInterrupt


@pytest.mark.parametrize("stopped, said", [
    ({"wingwatch.simulate.Simulation.run": _pressed},
     "while simulating paper_wind, stopped at once: what was simulated is lost and nothing was written to {out}"),
    ({"wingwatch.simulate.Simulation.run": _interrupted_partial, "wingwatch.cli._write_partial": _pressed},
     "while writing what was simulated of paper_wind to {out}/results_partial.nc: it was not written (what was "
     "simulated is lost)"),
    ({"wingwatch.cli._check_run_memory": _pressed},
     "while simulating paper_wind, stopped at once: what was simulated is lost and nothing was written to {out}")])
def test_a_ctrl_c_while_simulated_says_the_step_and_the_earlier_files_removed(short_scenario, tmp_path,
                                                                             monkeypatch, stopped, said):
    """A second Ctrl-C during a block, or one while results_partial.nc is written, is no Ctrl-C 'before the
    scenario was simulated'; and by then the earlier run's results.nc and metrics.json are gone, which it says."""
    out = tmp_path / "out"
    out.mkdir()
    for name in ("results.nc", "metrics.json"):
        (out / name).write_text("of an earlier run")
    for target, replacement in stopped.items():
        monkeypatch.setattr(target, replacement)
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "-q", "--no-figures"])
    assert result.exit_code == 130
    assert result.output.splitlines()[-1] == "interrupted " + said.format(out=out) + (
        f"; 2 files of an earlier run (metrics.json, results.nc) had been removed from {out}")
    assert list(out.iterdir()) == []


def test_a_ctrl_c_while_the_earlier_files_are_removed_says_how_many_were(short_scenario, tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    for name in ("results.nc", "metrics.json"):
        (out / name).write_text("of an earlier run")
    unlink = Path.unlink

    def removing(path, *args, **kwargs):
        if path.name == "metrics.json":  # removed after results.nc (cli.RUN_OUTPUTS)
            raise KeyboardInterrupt
        return unlink(path, *args, **kwargs)

    monkeypatch.setattr(Path, "unlink", removing)
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "-q", "--no-figures"])
    assert result.exit_code == 130
    assert result.output.splitlines()[-1] == (
        f"interrupted while removing the files of an earlier run from {out}, before paper_wind was simulated: "
        f"nothing was written to it; 1 file of an earlier run (results.nc) had been removed from {out}")
    assert [path.name for path in out.iterdir()] == ["metrics.json"]


@pytest.mark.parametrize("arguments, said", [
    (["run", "--bogus", "x"], "No such option: --bogus (Possible options: --figures, --no-figures, --out); "
                              "see 'wingwatch run --help'"),
    (["run", "x.toml", "--dpi", "5"], "Invalid value for '--dpi': ...; see 'wingwatch run --help'"),
    (["campaign", "summarize", "DIR", "--bogus"], "No such option: --bogus (Possible options: --figures, "
                                                  "--no-figures, --out); see 'wingwatch campaign summarize --help'"),
    (["bogus"], "No such command 'bogus'; see 'wingwatch --help'")])
def test_a_usage_error_of_the_parser_is_one_error_line(arguments, said):
    """click's own errors were a Usage line, a 'Try ... --help' line and a boxed panel; '...' stands for the words
    of the range check, which are typer's (and differ between its versions)."""
    result = CliRunner().invoke(app, arguments, prog_name="wingwatch")
    assert result.exit_code == 2
    (line,) = result.output.splitlines()
    start, _, end = ("error: " + said).partition("...")
    assert (line.startswith(start) and line.endswith(end)) if end else line == start, line


def test_the_help_shows_no_type_beside_a_flag():
    """A flag takes no value: typer showed '--help <bool>', '--quiet <bool>'."""
    shown = [" ".join(line.strip("│ ").split()) for line in runner.invoke(
        app, ["run", "--help"], env={"COLUMNS": "200"}).output.splitlines()]
    assert "--help Show this message and exit." in shown
    assert "--quiet -q no progress bars or tables" in shown


def test_check_states_degenerate_gains_once_whether_printed_or_warned_of_when_built(short_scenario, tmp_path):
    """The printed gains' inactive distributed term is stated by check (the simulation does not warn of it); other
    gains with [K2; K4] C = 0 (twice the printed K2, K4) are warned of when the simulation is built: once, not
    again by check."""
    from wingwatch.presets import paper_gains
    from wingwatch.scenario import load_scenario

    printed = paper_gains()
    doubled = tmp_path / "doubled.toml"
    doubled.write_text(load_scenario(short_scenario).with_overrides(estimator={
        "gains": "inline", "K1": printed.K1.tolist(), "K2": (2 * printed.K2).tolist(), "K3": printed.K3.tolist(),
        "K4": (2 * printed.K4).tolist()}).to_toml())
    for path in (short_scenario, doubled):
        result = runner.invoke(app, ["check", str(path)])
        assert result.exit_code == 0, result.output
        assert " ".join(result.output.split()).count("warning: the distributed output-error term is inactive") == 1


class _InterruptedImport:
    """A finder of modules for ``sys.meta_path`` that raises KeyboardInterrupt when ``name`` is imported: a
    Ctrl-C while the command line is imported."""

    def __init__(self, name: str):
        self.name = name

    def find_spec(self, fullname, path=None, target=None):
        if fullname == self.name:
            raise KeyboardInterrupt
        return None


def _interrupted_exit(capsys, start) -> tuple[object, str]:
    """The exit code of ``start()`` and what it wrote to stderr."""
    with pytest.raises(SystemExit) as ended:
        start()
    return ended.value.code, capsys.readouterr().err


def test_the_script_and_python_m_wingwatch_call_one_entry_point_that_reports_a_ctrl_c_while_importing(
        monkeypatch, capsys):
    """The installed script, as pyproject.toml's [project.scripts] names it, is wingwatch.__main__.main, the
    function ``python -m wingwatch`` runs; a Ctrl-C while either imported the command line ends with the one line
    of a Ctrl-C before the command and code 130 (the script imported wingwatch.cli:app itself: a traceback)."""
    import pkgutil
    import runpy
    import sys

    import wingwatch.__main__

    scripts = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text(encoding="utf-8"))
    script = pkgutil.resolve_name(scripts["project"]["scripts"]["wingwatch"])
    assert script is wingwatch.__main__.main
    monkeypatch.delitem(sys.modules, "wingwatch.cli")
    monkeypatch.setattr(sys, "meta_path", [_InterruptedImport("wingwatch.cli"), *sys.meta_path])
    expected = (130, "interrupted before the command started: nothing was written\n")
    assert _interrupted_exit(capsys, script) == expected
    monkeypatch.delitem(sys.modules, "wingwatch.__main__")  # runpy runs it afresh, as python -m does
    assert _interrupted_exit(capsys, lambda: runpy.run_module("wingwatch", run_name="__main__")) == expected


DISCONNECTED_DESIGN = """
[simulation]
duration = 10.0
[topology]
n_agents = 6
edges = [[1, 0], [2, 1], [4, 3], [5, 4]]
[estimator]
gains = "design"
"""

UNDETECTABLE_DESIGN = """
[simulation]
duration = 10.0
[model]
A = [[-1.0, 0.0], [0.0, -2.0]]
B = [[1.0], [0.0]]
C = [[1.0, 0.0]]
E = [[0.0], [1.0]]
F = [[0.0], [1.0]]
[estimator]
gains = "design"
"""


def test_a_design_the_graph_or_the_model_refuses_is_told_as_an_invalid_scenario_naming_its_key(tmp_path):
    """A graph that leaves F3, F4, F5 apart from the leader (edges 3-4-5 alone) and a model whose fault only an
    unobserved state sees (rank [[A, F], [C, 0]] = 2 < n + q = 3) are build errors of the scenario: under
    "invalid scenario:", naming topology.edges and estimator.gains, as docs/scenarios.md says. They named no
    key ("cannot design for this graph: ...") or came without the header ("estimator.design: ...")."""
    A, F, C = np.diag([-1.0, -2.0]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    rank = np.linalg.matrix_rank(np.block([[A, F], [C, np.zeros((1, 1))]]))
    expected = {
        DISCONNECTED_DESIGN: "topology.edges: cannot design for this graph: the graph is disconnected: there is no "
                             "chain of links from the leader to F3, F4, F5; add links (or remove those agents) so "
                             "that every follower is reachable from the leader",
        UNDETECTABLE_DESIGN: f"estimator.gains: no estimator gains exist: (A1, C1) of eq. 16 is not detectable, "
                             f"because rank [[A, F], [C, 0]] = {rank} < n + q = 3: a constant fault can be balanced "
                             "by a constant state offset that leaves y unchanged, so no estimator can tell the fault "
                             "from that offset"}
    for k, (text, line) in enumerate(expected.items()):
        path = tmp_path / f"bad{k}.toml"
        path.write_text(text)
        result = runner.invoke(app, ["check", str(path)])
        assert result.exit_code == 2, result.output
        assert " ".join(result.output.split()) == f"error: {path}: invalid scenario: {line}"
        assert f"\n  {line.split(':')[0]}:" in result.output  # the key on a line of its own, indented
