"""The ``wingwatch design`` command, run through typer's test runner."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from wingwatch.cli_design import register
from wingwatch.design import load_design_file
from wingwatch.estimator import ErrorSystem, IntermediateEstimator
from wingwatch.presets import paper_model
from wingwatch.topology import Topology


def _app() -> typer.Typer:
    app = typer.Typer()

    @app.callback()
    def main() -> None:
        """Test app with only the design command."""

    register(app)
    return app


def test_design_preset_paper_writes_a_usable_design_file(tmp_path):
    out = tmp_path / "design.json"
    result = CliRunner().invoke(_app(), ["design", "--preset", "paper", "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "verification: PASSED" in result.output and "paper (eq. 30)" in result.output
    data = json.loads(out.read_text())
    assert data["spectrum_region"]["kind"] == "interval"
    # the written gains, loaded back, give a stable error system whose norm is below the written gamma
    est = IntermediateEstimator(paper_model(), load_design_file(out))
    system = ErrorSystem(est, Topology.paper_both_way())
    assert system.is_hurwitz() and system.hinf_norm() <= data["gamma"]
    assert data["verification"]["ok"] and np.isclose(data["verification"]["hinf_norm"], system.hinf_norm(),
                                                      rtol=1e-6)
    # which code wrote the design, when and how: the facts a results file's global attributes hold
    from wingwatch.provenance import FILE_ATTRS, code_version

    provenance = data["provenance"]
    assert tuple(provenance) == FILE_ATTRS and provenance["wingwatch_version"] == code_version()
    assert provenance["history"] == f"{provenance['date_created']} wingwatch design --preset paper --json {out}"


@pytest.mark.skipif(shutil.which("head") is None, reason="needs the head command")
def test_design_piped_into_head_writes_the_file_and_exits_cleanly(tmp_path):
    """`wingwatch design --json F | head -1`: head closes the pipe after one line, which must cost neither F
    nor the exit status (rich's default answer to the broken pipe was exit code 1, before F was written)."""
    out = tmp_path / "pipe.json"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    design = subprocess.Popen([sys.executable, "-m", "wingwatch", "design", "--preset", "paper", "--json", str(out)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=tmp_path)
    head = subprocess.Popen(["head", "-1"], stdin=design.stdout, stdout=subprocess.PIPE)
    design.stdout.close()  # head alone reads the pipe: when it exits, the pipe is closed
    first_line = head.communicate(timeout=300)[0].decode()
    stderr = design.communicate(timeout=300)[1].decode()
    assert design.returncode == 0, stderr
    assert first_line.startswith("estimator gains for the interval [0, 4]")
    assert "error" not in stderr.lower() and f"design written to {out}" in stderr
    assert np.asarray(load_design_file(out).K1).shape == (4, 3)


def test_design_command_reports_errors_without_traceback():
    runner = CliRunner()
    bad = runner.invoke(_app(), ["design", "--preset", "nope"])
    assert bad.exit_code == 2 and "unknown preset 'nope'" in bad.output
    infeasible = runner.invoke(_app(), ["design", "--preset", "paper", "--decay-rate", "50"])
    assert infeasible.exit_code == 2 and "no gains found" in infeasible.output
    neither = runner.invoke(_app(), ["design"])
    assert neither.exit_code == 2 and "--preset" in neither.output


def test_min_gain_with_a_gain_bound_cap_too_low_names_gamma_and_the_flag():
    result = CliRunner().invoke(_app(), ["design", "--preset", "paper", "--objective", "min_gain", "--gamma", "0.3",
                                         "--gain-bound", "10"])
    assert result.exit_code != 0 and "Traceback" not in result.output
    assert "gamma = 0.3 cannot be certified" in result.output and "gain bound 10, the cap" in result.output
    assert "raise gain_bound (--gain-bound)" in result.output


def test_design_from_a_scenario_and_back_into_a_scenario(tmp_path):
    """`wingwatch design --scenario` designs for the scenario's model and graph; the written file
    is then usable as the scenario's gains = "file"."""
    from wingwatch.scenario import UnusedSettingWarning, builtin_scenario_path, load_scenario

    out = tmp_path / "design.json"
    result = CliRunner().invoke(_app(), ["design", "--scenario", "paper_no_wind", "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "scenario (paper)" in result.output
    text = builtin_scenario_path("paper_no_wind").read_text()
    text = text.replace('gains = "paper"', 'gains = "file"\nfile = "design.json"')
    (tmp_path / "s.toml").write_text(text)
    with_weights = load_scenario(tmp_path / "s.toml")  # a sweep of gains over "paper" and "file" keeps them
    file_weights = json.loads(out.read_text())  # the file's weights, read here from its JSON
    assert [file_weights[name] for name in ("rho1", "rho2", "mu")] == [0.5, 0.5, 1.2]
    with warnings.catch_warnings():  # the file's weights, given again: it warned that they were "not used"
        warnings.simplefilter("error", UnusedSettingWarning)
        with_weights.build_gains(with_weights.build_model(), with_weights.build_topology())
    other = load_scenario(tmp_path / "s.toml").with_overrides(
        estimator={**with_weights.estimator.model_dump(exclude_unset=True), "rho1": 0.3, "mu": 1.2})
    with pytest.warns(UnusedSettingWarning) as caught:
        other.build_gains(other.build_model(), other.build_topology())
    assert [str(w.message) for w in caught if w.category is UnusedSettingWarning] == [
        "estimator.rho1 = 0.3 not used: with gains = 'file' the design file's weights (rho1 = 0.5), those its gains "
        "were designed for, are used (leave the weights out, or give the file's)"]
    for weight in ("rho1 = 0.5\n", "rho2 = 0.5\n", "mu = 1.2\n"):
        text = text.replace(weight, "", 1)
    (tmp_path / "s.toml").write_text(text)
    scenario = load_scenario(tmp_path / "s.toml")
    gains, info = scenario.build_gains(scenario.build_model(), scenario.build_topology())
    np.testing.assert_allclose(gains.Kbar1, load_design_file(out).Kbar1)
    assert info["design_file"].endswith("design.json")


def test_design_refuses_a_json_path_it_cannot_write_before_designing(tmp_path, monkeypatch):
    def synthesize_gains(*_):
        raise AssertionError("the design ran")

    monkeypatch.setattr("wingwatch.design.synthesize_gains", synthesize_gains)
    result = CliRunner().invoke(_app(), ["design", "--preset", "paper", "--json", str(tmp_path)])
    assert result.exit_code == 2 and not isinstance(result.exception, Exception)
    assert f"cannot write {tmp_path}: it is a directory" in result.output


def test_design_refuses_gamma_that_the_objective_does_not_use():
    result = CliRunner().invoke(_app(), ["design", "--preset", "paper", "--gamma", "5"])
    assert result.exit_code == 2 and "only used with objective 'min_gain'" in result.output


def test_design_warns_about_scenario_design_options_it_does_not_use(tmp_path):
    from wingwatch.scenario import builtin_scenario_path

    text = builtin_scenario_path("paper_no_wind").read_text()
    text = text.replace('gains = "paper"', 'gains = "design"').replace("rho1 = 0.5", "rho1 = 0.7")
    scenario = tmp_path / "s.toml"
    scenario.write_text(text.replace("mu = 1.2", "mu = 1.2\n\n[estimator.design]\ndecay_rate = 1.0\n"
                                                 "gain_bound = 400.0", 1))
    result = CliRunner().invoke(_app(), ["design", "--scenario", str(scenario), "--no-compare"])
    assert result.exit_code == 0, result.output
    warning = next(line for line in result.output.splitlines() if line.startswith("warning:"))
    assert warning.startswith("warning: the scenario's estimator.rho1 = 0.7 and estimator.design.gain_bound = 400 "
                              "are not used (this design has rho1 = 0.5, gain_bound = 200): `wingwatch design` takes "
                              "its options from the command line only"), warning


def test_a_design_error_names_the_command_s_flag_beside_the_python_option():
    result = CliRunner().invoke(_app(), ["design", "--preset", "paper", "--decay-rate", "200"])
    assert result.exit_code == 2
    assert "no pole can satisfy both; enlarge disk_radius (--disk-radius)" in " ".join(result.output.split())


def test_the_command_s_comparison_table_has_every_row_of_compare_designs_including_the_common_mode_gain():
    """`wingwatch design` prints compare_designs' own rows (one list of quantities), so a quantity added there
    (the DC gain of a common d, the lambda = 0 mode) reaches the command's table too."""
    from rich.console import Console

    from wingwatch.cli_design import _comparison_table
    from wingwatch.design import compare_designs
    from wingwatch.presets import paper_estimator

    comparison = compare_designs({"paper (eq. 30)": paper_estimator()}, Topology.paper_both_way())
    console = Console(width=200, record=True)
    console.print(_comparison_table(comparison))
    lines = console.export_text().splitlines()
    rows = comparison.rows()
    assert "DC gain of a common d (lambda = 0)" in [label for label, _ in rows]
    for label, (cell,) in rows:
        assert any(label in line and line.rstrip(" │|").endswith(cell) for line in lines), (label, cell, lines)
    r = paper_model().n_disturbances
    common = ErrorSystem(paper_estimator(), Topology.paper_both_way()).common_mode_dc_gain()[:, :r]
    assert dict(rows)["DC gain of a common d (lambda = 0)"] == [f"{np.linalg.norm(common, 2):.4g}"]


@pytest.mark.parametrize("weights, warned", [
    (["--rho1", "0.3"], "warning: rho1 + rho2 = 0.8 (--rho1 0.3, --rho2 0.5), where the paper takes weights that sum "
                        "to 1 (eq. 9): the design is valid for any positive weights, which scale the two gains "
                        "(docs/design.md), but for the paper's convention give --rho2 0.7"),
    (["--rho2", "0.3"], "warning: rho1 + rho2 = 0.8 (--rho1 0.5, --rho2 0.3), where the paper takes weights that sum "
                        "to 1 (eq. 9): the design is valid for any positive weights, which scale the two gains "
                        "(docs/design.md), but for the paper's convention give --rho1 0.7"),  # not the user's rho2
    (["--rho1", "0.2", "--rho2", "0.3"], "warning: rho1 + rho2 = 0.5 (--rho1 0.2, --rho2 0.3), where the paper "
                                         "takes weights that sum to 1 (eq. 9): the design is valid for any positive "
                                         "weights, which scale the two gains (docs/design.md), but for the paper's "
                                         "convention give --rho2 0.8 or --rho1 0.7"),
    (["--rho1", "0.3", "--rho2", "0.7"], None),  # the paper's convention, to rounding (0.3 + 0.7 != 1 in floats)
    (["--rho2", "0"], None)])  # the decentralised estimator: no distributed weight to pair rho1 with
def test_design_warns_of_weights_that_do_not_sum_to_one_as_the_paper_takes_them(weights, warned):
    result = CliRunner().invoke(_app(), ["design", "--preset", "paper", "--no-compare", *weights])
    assert result.exit_code == 0, result.output
    shown = [line for line in result.output.splitlines() if "rho1 + rho2" in line]
    assert shown == ([] if warned is None else [warned])


def _placed_poles_by_hand(model, gains) -> np.ndarray:
    """Eigenvalues of A1 - rho1 [K1; K3] C1, assembled from the model (tests/_error_system.py), sorted."""
    from _error_system import mode_by_hand

    return np.sort_complex(np.round(np.linalg.eigvals(mode_by_hand(model, gains, 0.0)[0]), 8))


def test_design_places_poles_from_the_command_line_as_place_estimator_poles_does(tmp_path):
    """--poles writes the gains place_estimator_poles gives, whose error dynamics have the requested poles; the
    file loads as a design file, with the placed poles and no certificate."""
    from wingwatch.design import place_estimator_poles

    out = tmp_path / "placed.json"
    result = CliRunner().invoke(_app(), ["design", "--preset", "paper", "--poles", "-1,-2,-3,-4,-5",
                                         "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "pole placement: A1 - rho1 [K1; K3] C1 (eq. 16) has the poles -1, -2, -3, -4, -5 (rho1 = 0.5, " \
           "rho2 = 0, mu = 1.2)" in result.output
    assert "verification: PASSED" in result.output and "placed (poles)" in result.output
    written, direct = load_design_file(out), place_estimator_poles(paper_model(), [-1, -2, -3, -4, -5])
    for name in ("K1", "K2", "K3", "K4"):
        np.testing.assert_allclose(getattr(written, name), getattr(direct, name), rtol=1e-12, atol=1e-12)
    assert (written.rho1, written.rho2, written.mu) == (0.5, 0.0, 1.2)
    np.testing.assert_allclose(_placed_poles_by_hand(paper_model(), written), [-5, -4, -3, -2, -1], atol=1e-6)
    data = json.loads(out.read_text())
    assert data["placed_poles"] == [[-1.0, 0.0], [-2.0, 0.0], [-3.0, 0.0], [-4.0, 0.0], [-5.0, 0.0]]
    assert "gamma" not in data and "P" not in data and "spectrum_region" not in data
    assert "wingwatch design --preset paper" in data["provenance"]["history"]
    assert "--poles -1,-2,-3,-4,-5" in data["provenance"]["history"]


@pytest.mark.parametrize("poles, message", [
    ("-1,-2,x,-4,-5", "--poles[2]: 'x' is not a pole: give a number, or a complex pole as text such as '-3+4j'"),
    ("-1,-2,1,-4,-5", "pole 1 is not in the open left half-plane (Re < 0): the estimation error would not decay"),
    ("-1,-2,-3,-4", "poles: 4 given, but the error dynamics A1 - rho1 [K1; K3] C1 have n + q = 5 poles"),
    ("-1,-2,-3,-4+1j,-5", "poles: -4+1j comes without its conjugate -4-1j"),
], ids=["not-a-pole", "right-half-plane", "too-few", "no-conjugate"])
def test_design_checks_poles_as_a_scenario_does(tmp_path, poles, message):
    """The command's poles are read and checked by what reads and checks a scenario's: the same message."""
    from wingwatch.errors import DesignError, ScenarioError
    from wingwatch.scenario import builtin_scenario_path, load_scenario

    result = CliRunner().invoke(_app(), ["design", "--preset", "paper", "--poles", poles])
    assert result.exit_code == 2 and not isinstance(result.exception, Exception)
    assert message in " ".join(result.output.split())
    entries = ", ".join(entry if entry.lstrip("-").isdigit() else f'"{entry}"' for entry in poles.split(","))
    text = builtin_scenario_path("paper_no_wind").read_text().replace(
        'gains = "paper"', f"gains = \"poles\"\npoles = [{entries}]").replace("rho2 = 0.5\n", "")
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises((DesignError, ScenarioError)) as caught:
        scenario = load_scenario(tmp_path / "s.toml")
        scenario.build_gains(scenario.build_model(), scenario.build_topology())
    assert message.removeprefix("--poles[2]: ") in str(caught.value)


@pytest.mark.parametrize("flags, message", [
    (["--rho2", "0.5"], "--rho2 0.5 with --poles: pole placement gives the decentralised estimator (rho2 = 0)"),
    (["--decay-rate", "2", "--gain-bound", "50"], "--decay-rate, --gain-bound are options of the LMI design, not "
                                                  "used with --poles (pole placement optimises nothing"),
])
def test_design_refuses_lmi_options_and_rho2_with_poles(flags, message):
    result = CliRunner().invoke(_app(), ["design", "--preset", "paper", "--poles=-1,-2,-3,-4,-5", *flags])
    assert result.exit_code == 2 and message in " ".join(result.output.split())


def test_a_scenario_weight_the_design_does_not_use_is_named_with_both_values(tmp_path):
    """It said "the scenario's estimator.rho2 differ from this design's options and are not used": neither value
    (0 in the file, 0.5 on the command line), and a plural verb for one setting."""
    scenario = tmp_path / "s.toml"
    scenario.write_text('name = "decentralised"\n[estimator]\ngains = "design"\nrho2 = 0.0\n')
    result = CliRunner().invoke(_app(), ["design", "--scenario", str(scenario), "--no-compare"])
    assert result.exit_code == 0, result.output
    warned = [line for line in result.output.splitlines() if line.startswith("warning:")]
    assert warned == ["warning: the scenario's estimator.rho2 = 0 is not used (this design has rho2 = 0.5): "
                      "`wingwatch design` takes its options from the command line only, but for mu, which it takes "
                      "from the scenario unless --mu is given (see --help)"]


def test_design_uses_the_scenario_s_mu_unless_mu_is_given(tmp_path):
    """A scenario of placed poles at mu = 0.3: --poles places them at its mu (the gains place_estimator_poles
    gives there, with the requested poles), --mu 2 overrides it with a warning, and the LMI design is made
    for it too (before, 1.2 with the scenario's mu named as not used)."""
    from wingwatch.design import place_estimator_poles
    from wingwatch.scenario import builtin_scenario_path

    text = builtin_scenario_path("paper_no_wind").read_text()
    assert "mu = 1.2\n" in text
    text = text.replace('gains = "paper"', 'gains = "poles"\npoles = [-10, -12, -15, "-8+6j", "-8-6j"]').replace(
        "rho2 = 0.5\n", "").replace("mu = 1.2\n", "mu = 0.3\n")
    scenario = tmp_path / "s.toml"
    scenario.write_text(text)
    poles = [-10, -12, -15, -8 + 6j, -8 - 6j]
    runs = {}
    for name, flags in {"placed": ["--poles", "-10,-12,-15,-8+6j,-8-6j"],
                        "placed at --mu 2": ["--poles", "-10,-12,-15,-8+6j,-8-6j", "--mu", "2"],
                        "designed": []}.items():
        out = tmp_path / f"{len(runs)}.json"
        result = CliRunner().invoke(_app(), ["design", "--scenario", str(scenario), "--no-compare", "--json",
                                             str(out), *flags])
        assert result.exit_code == 0, result.output
        runs[name] = (result.output, load_design_file(out))
    output, placed = runs["placed"]
    assert "note: mu = 0.3 from the scenario's estimator.mu (--mu to design for another)" in output
    assert "warning:" not in output
    direct = place_estimator_poles(paper_model(), poles, mu=0.3)
    np.testing.assert_allclose(placed.Kbar1, direct.Kbar1, rtol=1e-12, atol=1e-12)
    assert placed.mu == 0.3
    want = np.sort_complex(np.round(np.array(poles, dtype=complex), 8))
    np.testing.assert_allclose(_placed_poles_by_hand(paper_model(), placed), want, atol=1e-6)
    output, overridden = runs["placed at --mu 2"]
    assert overridden.mu == 2.0 and "note: mu" not in output
    assert "warning: the scenario's estimator.mu = 0.3 is not used (this design has mu = 2): " in output
    np.testing.assert_allclose(_placed_poles_by_hand(paper_model(), overridden), want, atol=1e-6)
    output, designed = runs["designed"]
    assert designed.mu == 0.3 and "note: mu = 0.3 from the scenario's estimator.mu" in output


@pytest.mark.parametrize("stopped", ["the solve", "the write"])
def test_a_ctrl_c_ends_the_design_with_its_line_and_keeps_the_older_file_whole(tmp_path, monkeypatch, stopped):
    """A Ctrl-C while the LMIs are solved, or while the design file is written, ends the command as every
    command ends: the line `interrupted`, exit code 130, no traceback; the file (written in place, which a Ctrl-C
    half-way left truncated) is the older one, whole, and no partial file is left beside it."""
    from _cut_writes import cut_text_writes

    out = tmp_path / "design.json"
    assert CliRunner().invoke(_app(), ["design", "--preset", "paper", "--json", str(out), "--no-compare"]
                              ).exit_code == 0
    older = out.read_text(encoding="utf-8")
    if stopped == "the solve":
        def pressed(*args, **kwargs):
            raise KeyboardInterrupt

        monkeypatch.setattr("wingwatch.design.synthesis._solve", pressed)
    else:
        cut = cut_text_writes(monkeypatch, out.name)
    result = CliRunner().invoke(_app(), ["design", "--preset", "paper", "--json", str(out), "--no-compare"])
    assert result.exit_code == 130 and not isinstance(result.exception, Exception), result.output
    assert result.output.splitlines() == ["interrupted"]
    assert stopped == "the solve" or cut  # the write was indeed cut short
    assert [path.name for path in tmp_path.iterdir()] == ["design.json"] and out.read_text(encoding="utf-8") == older


#: `wingwatch design --solver SCS --json OUT`, touching STARTED when SCS begins to solve.
SCS_DESIGN = """
import pathlib, sys
import scs
from wingwatch.__main__ import main
started, out = sys.argv[1:]
solve = scs.solve
def solving(*args, **kwargs):
    pathlib.Path(started).touch()
    return solve(*args, **kwargs)
scs.solve = solving
sys.argv = ["wingwatch", "design", "--preset", "paper", "--solver", "SCS", "--json", out, "--no-compare"]
main()
"""


def test_a_ctrl_c_while_scs_solves_ends_the_design(tmp_path):
    """SCS takes SIGINT itself while it iterates and ends with status SIGINT, a solver failure to cvxpy: a Ctrl-C
    in a terminal went unnoticed, the design went on to its other attempts and ended as they did (with gains, exit
    code 0, or `error: no gains found ... the failure is numerical`, 2). It ends now as at any other moment."""
    import signal
    import time

    started, out = tmp_path / "started", tmp_path / "design.json"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    design = subprocess.Popen([sys.executable, "-c", SCS_DESIGN, str(started), str(out)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not started.exists() and design.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)  # inside SCS's iterations, which take seconds on the paper's problem
        os.killpg(design.pid, signal.SIGINT)
        _, errors = design.communicate(timeout=60)
    finally:
        if design.poll() is None:
            os.killpg(design.pid, signal.SIGKILL)
    assert design.returncode == 130, errors
    assert [line for line in errors.splitlines() if not line.startswith("warning:")] == ["interrupted"], errors
    assert not out.exists()
