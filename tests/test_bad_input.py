"""Bad input from a user test: huge-but-finite numbers, reused output directories, rules checked where given."""

import dataclasses
import json
import re
import tomllib
import warnings

import numpy as np
import pytest
from typer.testing import CliRunner

from _scenario_texts import shortened_file
from wingwatch.cli import app
from wingwatch.comms import CommunicationFailure
from wingwatch.design.options import DesignOptions
from wingwatch.errors import DesignError, ModelError, ScenarioError, TopologyError
from wingwatch.estimator import EstimatorGains, IntermediateEstimator
from wingwatch.presets import paper_estimator, paper_gains, paper_model
from wingwatch.scenario import (CutOffByDepartureWarning, CutOffByRadioFailureWarning, builtin_scenario_path,
                                parse_scenario)
from wingwatch.signals import DisturbanceModel, FaultSchedule
from wingwatch.simulate import Simulation
from wingwatch.topology import Topology
from wingwatch.values import MAX_MAGNITUDE, magnitude_problem

runner = CliRunner()


def _data(name="paper_no_wind", **tables):
    data = tomllib.loads(builtin_scenario_path(name).read_text())
    for table, settings in tables.items():
        data.setdefault(table, {}).update(settings)
    return data


def _scenario_error(data) -> str:
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(data).build()
    return " ".join(str(caught.value).split())


# huge but finite numbers: one bound (MAX_MAGNITUDE) for gains, weights and link weights -------------------------
@pytest.mark.parametrize("key", ["mu", "rho1", "rho2"])
@pytest.mark.parametrize("value", [1e308, 1e160, 1e13])
def test_a_huge_weight_in_a_scenario_is_refused_naming_it(key, value):
    """mu = 1e308 (also 1e160) crashed in the Hurwitz check with a bare LinAlgError after an overflow warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no overflow on the way
        message = _scenario_error(_data(estimator={key: value}))
    assert f"estimator.{key}: {value:.3g} is above 1e+12" in message


def test_a_huge_mu_with_designed_gains_is_refused_before_the_design():
    """cvxpy said "Problem data contains NaN or Inf" from the synthesis."""
    message = _scenario_error(_data(estimator={"gains": "design", "mu": 1e308}))
    assert "estimator.mu: 1e+308 is above 1e+12" in message
    with pytest.raises(DesignError, match="mu = 1e[+]308 is above 1e[+]12"):
        DesignOptions(mu=1e308)


def test_a_huge_link_weight_is_refused_naming_its_edge():
    data = _data(topology={"n_agents": 3, "edges": [[1, 0, 1.0], [2, 1, 1e308]]})
    data["topology"].pop("preset", None)
    data["initial_state"] = None
    data = {key: value for key, value in data.items() if value is not None}
    assert "topology.edges[1]: the weight 1e+308 is above 1e+12" in _scenario_error(data)
    with pytest.raises(TopologyError, match=r"edges\[1\] \(2, 1, 1e\+308\): the weight 1e\+308 is above"):
        from wingwatch.topology import Topology
        Topology.from_edges(3, [[1, 0, 1.0], [2, 1, 1e308]])
    with pytest.raises(TopologyError, match="adjacency has an entry of 1e[+]300, above 1e[+]12"):
        Topology([[0, 1e300], [1e300, 0]])


def test_inline_gains_are_bounded_as_a_design_file_s_are():
    """K1 = [[1e300, ...]] gave the garbled warning "(|Kbar C| / (|Kbar| |C|) = nan)"."""
    g = paper_gains()
    K1 = g.K1.copy()
    K1[0, 0] = 1e300
    message = _scenario_error(_data(estimator={"gains": "inline", "K1": K1.tolist(), "K2": g.K2.tolist(),
                                               "K3": g.K3.tolist(), "K4": g.K4.tolist()}))
    assert "estimator.K1: has an entry of 1e+300, above 1e+12" in message
    with pytest.raises(ModelError, match="K1 has an entry of 1e[+]300"):
        EstimatorGains(K1, g.K2, g.K3, g.K4)


@pytest.mark.parametrize("key", ["rho1", "rho2", "mu"])
def test_the_python_api_names_a_huge_or_non_numeric_weight(key):
    g = paper_gains()
    with pytest.raises(ModelError, match=f"^{key} = 1e[+]308 is above"):
        EstimatorGains(g.K1, g.K2, g.K3, g.K4, **{key: 1e308})
    with pytest.raises(ModelError, match=f"^{key} must be a positive finite number.*, got 'abc'"):
        EstimatorGains(g.K1, g.K2, g.K3, g.K4, **{key: "abc"})
    assert EstimatorGains(g.K1, g.K2, g.K3, g.K4, **{key: np.float64(MAX_MAGNITUDE)}).weights[key] == MAX_MAGNITUDE


def test_an_estimator_whose_matrices_overflow_is_refused_naming_them():
    """A1 silently held inf and NaN when mu^2 F^T A F overflowed."""
    model = dataclasses.replace(paper_model(), F=paper_model().F * 1e160)  # F S = mu F F^T: 1e320
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(ModelError, match=r"A1 = .* \(eq. 16, S = mu F\^T, mu = 1.2\) overflows to inf or NaN"):
            IntermediateEstimator(model, paper_gains())


def test_magnitude_problem_takes_numbers_and_arrays():
    assert magnitude_problem(MAX_MAGNITUDE) is None and magnitude_problem(np.zeros((0, 3))) is None
    assert magnitude_problem([[1.0], [-1e13]]).startswith("has an entry of -1e+13")
    # NaN is no magnitude (finiteness is checked apart, naming NaN): it neither passes for nor hides a huge entry
    assert magnitude_problem(float("nan")) is None
    assert magnitude_problem([float("nan"), 1e13]).startswith("has an entry of 1e+13")


# a reused output directory: an earlier run's files are removed as a run starts -------------------------------------
@pytest.fixture()
def short_scenario(tmp_path):
    return shortened_file(tmp_path, "paper_wind", 10.0)


def _earlier_run(out):
    """The files an earlier run of another scenario left in ``out``, and two of the user's."""
    (out / "figures").mkdir(parents=True)
    earlier = [out / "results.nc", out / "metrics.json", out / "results_partial.nc",
               out / "figures" / "fig09_states_X.png", out / "figures" / "fig15_faults_wind.pdf",
               out / "figures" / "health_timeline.png", out / "figures" / "flight_trajectories.png"]
    for path in earlier:
        path.write_text("of another scenario")
    record = out / "figures" / "figures.json"  # what the earlier run recorded of its figures (cli.FIGURE_RECORD)
    record.write_text(json.dumps({"written_by": "wingwatch", "files": [path.name for path in earlier[3:]]}))
    # the user's own files, two named like the project's figures: a name is no proof of who wrote a file
    mine = [out / "notes.txt", out / "figures" / "my_sketch.png", out / "figures" / "fig01_my_sketch.pdf",
            out / "figures" / "health_timeline_annotated_by_me.png"]
    for path in mine:
        path.write_text("the user's")
    return earlier + [record], mine


@pytest.mark.parametrize("quiet", [[], ["--quiet"]])
def test_a_run_without_figures_leaves_no_figures_of_an_earlier_run(short_scenario, tmp_path, quiet):
    """`run a.toml --out o` then `run b.toml --out o --no-figures` left a.toml's 12 figures beside b's results.
    The note that they were removed is no progress bar nor table: --quiet removed 25 files without a word."""
    out = tmp_path / "o"
    earlier, mine = _earlier_run(out)
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "--no-figures", *quiet])
    assert result.exit_code == 0, result.output
    assert ("note: removed 8 files of an earlier run (figures, metrics.json, results.nc, results_partial.nc) "
            f"from {out}") in " ".join(result.output.split())
    assert not any(path.exists() for path in earlier[2:]) and all(path.read_text() == "the user's" for path in mine)
    assert (out / "results.nc").stat().st_size > 100 and "paper_wind" in (out / "metrics.json").read_text()


def test_an_interrupted_run_leaves_no_complete_results_of_an_earlier_run(short_scenario, tmp_path, monkeypatch):
    """Ctrl-C wrote results_partial.nc beside the complete results.nc and metrics.json of another scenario."""
    from wingwatch.simulate import PartialResults, SimulationInterrupted

    def interrupted(self, runs=1, progress=None, variables=None):
        raise SimulationInterrupted(PartialResults(0.0, "interrupted", lambda: None))

    out = tmp_path / "o"
    earlier, mine = _earlier_run(out)
    monkeypatch.setattr("wingwatch.simulate.Simulation.run", interrupted)
    monkeypatch.setattr("wingwatch.cli._write_partial",
                        lambda partial, out_dir, quiet, history: "nothing was simulated")
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "-q"])
    assert result.exit_code == 130, result.output
    assert not any(path.exists() for path in earlier) and all(path.exists() for path in mine)


def test_a_scenario_that_does_not_build_leaves_the_earlier_results(tmp_path):
    """Nothing was run: the earlier run's files are still the directory's only results, and are kept."""
    out = tmp_path / "o"
    earlier, _ = _earlier_run(out)
    bad = tmp_path / "bad.toml"
    bad.write_text("[estimator]\nmu = 1e300\n")
    assert runner.invoke(app, ["run", str(bad), "--out", str(out), "-q"]).exit_code == 2
    assert all(path.exists() for path in earlier)


def test_a_run_records_the_figures_it_wrote_and_a_later_run_removes_those_alone(short_scenario, tmp_path):
    """The record beside the figures names every file the run saved there (PNG, PDF) and nothing else; a second
    run without figures removes exactly those and the record."""
    out = tmp_path / "o"
    (out / "figures").mkdir(parents=True)
    (out / "figures" / "flight_notes.txt").write_text("the user's")
    assert runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "-q"]).exit_code == 0
    written = sorted(path.name for path in (out / "figures").iterdir())
    recorded = json.loads((out / "figures" / "figures.json").read_text())["files"]
    assert len(recorded) > 10 and sorted(recorded + ["figures.json", "flight_notes.txt"]) == written
    assert runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "-q", "--no-figures"]).exit_code == 0
    assert [path.name for path in (out / "figures").iterdir()] == ["flight_notes.txt"]


def _older_wingwatch_figures(folder):
    """Figures an older wingwatch wrote in ``folder`` (before figures.json): PNG and PDF by plots.save_figure, the
    second without its title, whose caption went to NAME.txt."""
    from wingwatch import plots

    written = []
    for name, titles in (("fig09_states_X", True), ("flight_trajectories", False)):
        with plots.figure_settings(titles=titles):
            fig = plots.new_figure((4.0, 3.0))
            ax = fig.subplots()
            ax.plot([0.0, 1.0], label="x")
            plots.finish_figure(fig, [ax], f"{name} of an older run", "paper_wind, seed 2021")
            written += plots.save_figure(fig, folder, name)
    return written


def _users_figures(folder):
    """The user's files in ``folder``: named as wingwatch's figures but not made by it (a PNG and a PDF saved by
    matplotlib, a text file posing as a PNG), made by it but named otherwise, and notes beside a figure."""
    import matplotlib.figure

    from wingwatch import plots

    figure = matplotlib.figure.Figure()
    figure.add_subplot().plot([0.0, 1.0])
    mine = [folder / "fig14_faults.png", folder / "fig16_fault_error_comparison.pdf"]
    for path in mine:
        figure.savefig(path)
    (folder / "health_timeline.png").write_text("the user's")
    made = plots.new_figure((2.0, 1.5))
    made.subplots().plot([0.0, 1.0])
    mine += [folder / "health_timeline.png", *plots.save_figure(made, folder, "health_timeline_annotated_by_me")]
    (folder / "fig09_states_X.txt").write_text("my notes on Fig. 9\n")  # beside an older figure, not its caption
    return mine + [folder / "fig09_states_X.txt"]


def test_a_run_removes_the_figures_an_older_wingwatch_wrote_without_a_record_and_no_file_of_the_users(
        short_scenario, tmp_path):
    """An OUT written before figures.json kept its figures through every later run, beside the new ones. Those
    named as wingwatch's figures whose metadata say wingwatch made them, and a caption beside them holding their
    title, are now removed, as the note says; files named so but not made by wingwatch, or made by it but named
    otherwise, are kept."""
    out = tmp_path / "o"
    folder = out / "figures"
    folder.mkdir(parents=True)
    older, mine = _older_wingwatch_figures(folder), _users_figures(folder)
    assert sorted(path.name for path in older) == ["fig09_states_X.pdf", "fig09_states_X.png",
                                                   "flight_trajectories.pdf", "flight_trajectories.png",
                                                   "flight_trajectories.txt"]
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "--no-figures"])
    assert result.exit_code == 0, result.output
    assert ("note: removed 5 files of an earlier run (figures) from "
            f"{out}, 5 of them figures of an older wingwatch that figures.json does not list (named as its figures, "
            "and made by wingwatch as their metadata say)") in " ".join(result.output.split())
    assert sorted(path.name for path in folder.iterdir()) == sorted(path.name for path in mine)
    assert (folder / "fig09_states_X.txt").read_text() == "my notes on Fig. 9\n"


def test_a_figure_of_an_older_wingwatch_beside_a_record_is_removed_with_the_recorded_ones(short_scenario, tmp_path):
    """A directory an older wingwatch wrote, then the first one to record its figures: the older figures stayed
    beside the record, and stay no longer."""
    out = tmp_path / "o"
    folder = out / "figures"
    folder.mkdir(parents=True)
    older = _older_wingwatch_figures(folder)
    (folder / "detection_statistic.png").write_text("recorded")
    (folder / "figures.json").write_text(json.dumps({"written_by": "wingwatch", "files": ["detection_statistic.png"]}))
    result = runner.invoke(app, ["run", str(short_scenario), "--out", str(out), "-q", "--no-figures"])
    assert result.exit_code == 0, result.output
    assert list(folder.iterdir()) == [] and len(older) == 5


# rules the Python API checks where they are given, as the scenario files do -----------------------------------------
@pytest.fixture(scope="module")
def simulation():
    return parse_scenario(_data(simulation={"duration": 10.0})).build()


def test_an_unknown_rewire_rule_is_refused_as_the_simulation_is_built(simulation):
    """rewire="nope" was found only when the first UAV left, as a TopologyError that lost the run before it."""
    with pytest.raises(TopologyError, match="unknown rewire rule 'nope'; use lowest_follower, leader or none"):
        dataclasses.replace(simulation, rewire="nope")
    with pytest.raises(TopologyError, match="unknown rewire rule 3"):
        simulation.topology.remove_agent(1, rewire=3)
    def rule(topology, groups, former):
        return []

    assert dataclasses.replace(simulation, rewire=rule).rewire is rule  # a callable rule is accepted as given


@pytest.mark.parametrize("record_dt", [5.0, 2.0])
def test_a_record_step_not_shorter_than_the_run_is_refused_by_the_simulation(simulation, record_dt):
    """Simulation(duration=2.0, record_dt=5.0).run() gave the one record time = [0.] without a word."""
    with pytest.raises(ScenarioError, match=rf"record_dt \({record_dt:g} s\) must be shorter than duration \(2 s\)"):
        dataclasses.replace(simulation, duration=2.0, record_dt=record_dt)
    with pytest.raises(ScenarioError, match=rf"simulation: record_dt \({record_dt:g} s\) must be shorter than"):
        parse_scenario(_data(simulation={"duration": 2.0, "record_dt": record_dt}))


CUT_OFF = """
[simulation]
duration = 10.0
[topology]
family = "line"
n_agents = 4
[reconfiguration]
rewire = "{rewire}"
[[communication_failures]]
agent = "F1"
kind = "transceiver"
start = 5.0
"""


def test_check_warns_of_a_planned_departure_that_cuts_uavs_off_from_the_leader(tmp_path):
    """A line of 4, rewire = "none", F1's transceiver fails for good at 5 s: check printed ok, and only the run's
    events said that F2 and F3 no longer receive the leader's information."""
    path = tmp_path / "cut.toml"
    path.write_text(CUT_OFF.format(rewire="none"))
    result = runner.invoke(app, ["check", str(path)])
    said = " ".join(result.output.split())
    assert result.exit_code == 0, result.output
    assert ("warning: communication_failures[0]: F1 leaves the formation at 5 s and, with reconfiguration.rewire = "
            "'none', agents F2, F3 no longer receive the leader's information from then on") in said
    for rewire in ("lowest_follower", "leader"):
        with warnings.catch_warnings():
            warnings.simplefilter("error", CutOffByDepartureWarning)
            parse_scenario(tomllib.loads(CUT_OFF.format(rewire=rewire))).build()


CUT_OFF_AT_START = """
[simulation]
duration = 2.0
[topology]
n_agents = 6
edges = [["F1", "L"], ["F2", "F1"], ["F3", "F2"], ["F5", "F4"]]
[reconfiguration]
rewire = "{rewire}"
[[communication_failures]]
agent = "{leaving}"
kind = "transceiver"
start = 1.0
"""

#: The start's warning of CUT_OFF_AT_START: F4 - F5 hear neither the leader nor the others.
AT_START = ("agents F4, F5 are not connected to the leader L in the starting graph, and simulated so: the estimator of "
            "an agent the leader's information does not reach uses the output errors of the agents it hears (zeta2, "
            "eq. 10, weighs them by L alone), its own alone where it hears no one (the decentralised estimator), as "
            "after a radio failure that cuts it off mid-run")


def _reach_warnings(rewire: str, leaving: str) -> list[tuple[str, str]]:
    """(class name, message) of the cut-off and joining warnings of building CUT_OFF_AT_START, in order."""
    from wingwatch.topology import CutOffWarning
    from wingwatch.scenario import JoinedByRewiringWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parse_scenario(tomllib.loads(CUT_OFF_AT_START.format(rewire=rewire, leaving=leaving))).build()
    return [(w.category.__name__, str(w.message)) for w in caught
            if issubclass(w.category, (CutOffWarning, JoinedByRewiringWarning))]


def test_a_departure_is_not_blamed_for_the_followers_cut_off_from_the_start():
    """F4 - F5 cut off from the start; F2 leaves at 1 s with rewire = "none", cutting F3 off. The departure's
    warning named F3, F4, F5, as if the departure had cut them all off: it names F3, the start's warning
    F4 and F5. F5 leaving cuts no one off (F4 was cut off before): only the start's warning is given."""
    leaves = "communication_failures[0]: F2 leaves the formation at 1 s and, with reconfiguration.rewire = 'none', "
    assert _reach_warnings("none", "F2") == [
        ("CutOffByDepartureWarning", leaves + "agent F3 no longer receives the leader's information from then on: "
                                              "the estimates there go on from each UAV's own outputs alone (rewire = "
                                              "'lowest_follower' or 'leader' links them again)"),
        ("CutOffAtStartWarning", AT_START)]
    assert _reach_warnings("none", "F5") == [("CutOffAtStartWarning", AT_START)]


def test_the_run_s_events_tell_the_followers_cut_off_by_the_departure_from_those_cut_off_from_the_start():
    """The gains_reverified event after F2 leaves said "agents F3, F4, F5 no longer receive the leader's
    information"; F4 and F5 never did."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = parse_scenario(tomllib.loads(CUT_OFF_AT_START.format(rewire="none", leaving="F2"))).build().run()
    (detail,) = [str(d) for k, d in zip(ds.event_kind.values, ds.event_detail.values) if k == "gains_reverified"]
    assert detail.startswith("warning: agent F3 no longer receives the leader's information; agents F4, F5 have not "
                             "received it from the start; Hurwitz on every mode")


@pytest.mark.parametrize("rewire, links", [("lowest_follower", "F3-F1, F4-F1"), ("leader", "F3-L, F4-L")])
def test_a_rewiring_that_joins_followers_cut_off_from_the_start_is_warned_of(rewire, links):
    """The rule links every group the leader does not reach after the departure, F4 - F5 (cut off from the start)
    with F3 (cut off by it): building said nothing of F4 and F5, whose estimators then run on the new graph."""
    assert _reach_warnings(rewire, "F2") == [
        ("JoinedByRewiringWarning", f"communication_failures[0]: F2 leaves the formation at 1 s and, with "
                                    f"reconfiguration.rewire = {rewire!r}, the new links ({links}) also join F4, F5 "
                                    "(cut off from the start) to the formation: from then on the leader's "
                                    "information reaches them, and their estimators use the outputs of the UAVs "
                                    "they hear on the new graph (link them in [topology] to have them in the "
                                    "formation from the start)"),
        ("CutOffAtStartWarning", AT_START)]


#: CUT_OFF_AT_START's graph built in Python: L-F1-F2-F3 and F4-F5 apart.
APART = [(1, 0), (2, 1), (3, 2), (5, 4)]


def _python_reach_warnings(rewire: str, leaving: str, **kwargs) -> tuple[list[tuple[str, str]], Simulation]:
    """(class name, message) of the reach warnings of building CUT_OFF_AT_START as a Simulation in Python, in
    order, and the simulation."""
    from wingwatch.topology import CutOffWarning
    from wingwatch.reconfigure import JoinedByRewiringWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim = Simulation(paper_estimator(), Topology.from_edges(6, APART), FaultSchedule(6, 1), DisturbanceModel(1),
                         duration=2.0, communication=[CommunicationFailure(leaving, "transceiver", 1.0)],
                         rewire=rewire, **kwargs)
    return [(w.category.__name__, str(w.message)) for w in caught
            if issubclass(w.category, (CutOffWarning, JoinedByRewiringWarning))], sim


@pytest.mark.parametrize("rewire", ["lowest_follower", "leader"])
def test_a_simulation_built_in_python_warns_of_the_rewiring_that_joins_followers_as_a_scenario_does(rewire):
    """Built in Python, the Simulation said nothing before the run of F4, F5 joining the formation when F2 leaves;
    only the reconfiguration event did. It gives the scenario's warning, naming its own arguments, and the UAVs
    it names are those the recorded event says the leader's information now reaches."""
    said, sim = _python_reach_warnings(rewire, "F2")
    scenario = dict(_reach_warnings(rewire, "F2"))["JoinedByRewiringWarning"]
    assert [name for name, _ in said] == ["CutOffAtStartWarning", "JoinedByRewiringWarning"]
    assert said[1][1] == (scenario.replace("communication_failures[0]", "communication[0]")
                          .replace("reconfiguration.rewire", "rewire").replace("in [topology]",
                                                                                "in the starting topology"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = sim.run()
    (detail,) = [str(d) for k, d in zip(ds.event_kind.values, ds.event_detail.values) if k == "reconfiguration"]
    assert "the leader's information now reaches F4, F5 (cut off from the start)" in detail
    assert "also join F4, F5 (cut off from the start)" in said[1][1]


def test_a_simulation_built_in_python_warns_of_a_departure_that_cuts_followers_off():
    """rewire = "none", F2 leaving: F3 is cut off (F4, F5 from the start, told by the start's warning alone), as
    the scenario says and as the recorded graph after the departure shows (no path from L to F3)."""
    said, sim = _python_reach_warnings("none", "F2")
    assert said == [("CutOffAtStartWarning", AT_START),
                    ("CutOffByDepartureWarning", "communication[0]: F2 leaves the formation at 1 s and, with rewire = "
                                                 "'none', agent F3 no longer receives the leader's information from "
                                                 "then on: the estimates there go on from each UAV's own outputs "
                                                 "alone (rewire = 'lowest_follower' or 'leader' links them again)")]
    reached, edges = {0}, [edge for edge in APART if 2 not in edge]  # by hand: F2's links gone, none added
    for _ in APART:
        reached |= {k for edge in edges if set(edge) & reached for k in edge}
    assert sorted(set(range(6)) - reached - {2}) == [3, 4, 5]  # F3 by the departure, F4 and F5 from the start


def test_a_scenario_s_simulation_warns_once_and_its_copies_do_not_warn_again():
    """Scenario.build warns in the file's terms and builds its Simulation with graph_changes_checked, so that the
    Simulation (and a copy by dataclasses.replace) does not warn a second time in its own."""
    from wingwatch.reconfigure import JoinedByRewiringWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim = parse_scenario(tomllib.loads(CUT_OFF_AT_START.format(rewire="leader", leaving="F2"))).build()
        dataclasses.replace(sim, duration=1.5)
    joined = [str(w.message) for w in caught if issubclass(w.category, JoinedByRewiringWarning)]
    assert len(joined) == 1 and joined[0].startswith("communication_failures[0]: F2 leaves")
    said, _ = _python_reach_warnings("leader", "F2", graph_changes_checked=True)
    assert [name for name, _ in said] == ["CutOffAtStartWarning"]


def test_a_simulation_built_in_python_warns_of_a_radio_window_that_cuts_followers_off():
    """A line of 4 whose F1's transceiver is off from 5 s to 8 s cuts F2 and F3 off while it lasts (by hand: F1
    relays the leader to both); built in Python the Simulation says so before the run, as a scenario does."""
    line = Topology.from_edges(4, [(1, 0), (2, 1), (3, 2)])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        Simulation(paper_estimator(), line, FaultSchedule(4, 1), DisturbanceModel(1), duration=10.0,
                   communication=[CommunicationFailure("F1", "transceiver", 5.0, 8.0)])
    (said,) = [str(w.message) for w in caught if issubclass(w.category, CutOffByRadioFailureWarning)]
    assert said.startswith("communication[0]: F1's transceiver failure from 5 s to 8 s (the UAV stays in the "
                           "formation): agents F2, F3 no longer receive the leader's information from 5 s to 8 s")


WINDOWED = """
name = "windowed"
[simulation]
duration = 10.0
[topology]
family = "{family}"
n_agents = 4
[reconfiguration]
rewire = "lowest_follower"
{failures}
"""


def _radio_failure(agent: str, kind: str, start: float, end: float | None = None, leave: bool | None = None) -> str:
    keys = [f'agent = "{agent}"', f'kind = "{kind}"', f"start = {start}"]
    keys += [f"end = {end}"] * (end is not None) + [f"leave = {str(leave).lower()}"] * (leave is not None)
    return "[[communication_failures]]\n" + "\n".join(keys)


def _cut_off_warnings(family: str, *failures: str) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parse_scenario(tomllib.loads(WINDOWED.format(family=family, failures="\n".join(failures)))).build()
    return [str(w.message) for w in caught if issubclass(w.category, CutOffByRadioFailureWarning)]


def test_check_warns_of_a_radio_window_that_cuts_uavs_off_for_its_duration(tmp_path):
    """F1's transceiver off from 5 s to 8 s on a line of 4 (leave = false, the default of a window): F2 and F3
    behind it hear nothing of the leader meanwhile, which only the run's events said; check warns, naming the
    window (not F1, whose receiver hearing nothing is the failure itself)."""
    path = tmp_path / "window.toml"
    path.write_text(WINDOWED.format(family="line", failures=_radio_failure("F1", "transceiver", 5.0, 8.0)))
    result = runner.invoke(app, ["check", str(path)])
    said = " ".join(result.output.split())
    assert result.exit_code == 0, result.output
    assert ("warning: communication_failures[0]: F1's transceiver failure from 5 s to 8 s (the UAV stays in the "
            "formation): agents F2, F3 no longer receive the leader's information from 5 s to 8 s") in said
    # leave = false for good: its window is open-ended; a receiver alone cuts off the UAVs behind it too
    (permanent,) = _cut_off_warnings("line", _radio_failure("F2", "receiver", 3.0, leave=False))
    assert ("F2's receiver failure from 3 s on (the UAV stays in the formation): agent F3 no longer receives "
            "the leader's information from 3 s on") in permanent
    assert _cut_off_warnings("line", _radio_failure("F3", "receiver", 3.0, 5.0)) == []  # the last UAV: no one
    # the graph as the simulator has it: a ring keeps a path; the last UAV of the line cuts no one off by not
    # transmitting; a leaving failure is the departure warning's (rewired here), not this one's
    assert _cut_off_warnings("ring", _radio_failure("F1", "transmitter", 5.0, 8.0)) == []
    assert _cut_off_warnings("line", _radio_failure("F3", "transmitter", 5.0, 8.0)) == []
    assert _cut_off_warnings("line", _radio_failure("F1", "transceiver", 5.0, 8.0, leave=True)) == []
    # two windows on a ring, each harmless alone, cut F2 off where they overlap (4 s to 6 s): both are named
    first, second = _cut_off_warnings("ring", _radio_failure("F1", "transmitter", 2.0, 6.0),
                                      _radio_failure("F3", "transmitter", 4.0, 9.0))
    assert first.startswith("communication_failures[0]: F1's transmitter failure from 2 s to 6 s") and \
        "agent F2 no longer receives the leader's information from 4 s to 6 s" in first
    assert second.startswith("communication_failures[1]: F3's transmitter failure from 4 s to 9 s") and \
        "agent F2 no longer receives the leader's information from 4 s to 6 s" in second
    # a window after F1 has left (and the line was rewired): F2's cuts F3 off, not the departed F1
    (after,) = _cut_off_warnings("line", _radio_failure("F1", "transceiver", 1.0),
                                 _radio_failure("F2", "transceiver", 5.0, 8.0))
    assert "agent F3 no longer receives the leader's information from 5 s to 8 s" in after and "F1" not in after


#: What the F3 radio failures of test_a_radio_failure_after_its_uav_has_left_is_warned_of_in_python_as_in_a_file
#: draw, with {failure} the name of the list of failures (F3 leaves at 2 s; its receiver failure at 5 s never acts).
AFTER_DEPARTURE = ("{failure}[1] (F3's receiver from 5 s) is not used: F3 has left the formation at 2 s "
                   "({failure}[0]), so its radio is shut down and the failure never acts")


def test_a_radio_failure_after_its_uav_has_left_is_warned_of_in_python_as_in_a_file():
    """A second failure of F3, once it has left at 2 s, never acts: a scenario file warned of it, a Simulation built
    in Python said nothing. Both warn now, each naming its own list of failures, the scenario once (its Simulation
    does not warn again), and the run shows why: F3's radio events end with its departure at 2 s."""
    from wingwatch.scenario import UnusedSettingWarning

    failures = [_radio_failure("F3", "transceiver", 2.0), _radio_failure("F3", "receiver", 5.0, 7.0)]
    with pytest.warns(UnusedSettingWarning, match=re.escape(AFTER_DEPARTURE.format(failure="communication_failures"))
                      ) as caught:
        parse_scenario(tomllib.loads(WINDOWED.format(family="line", failures="\n".join(failures)))).build()
    assert [w.category for w in caught].count(UnusedSettingWarning) == 1
    line = Topology.from_edges(4, [(1, 0), (2, 1), (3, 2)])
    with pytest.warns(UnusedSettingWarning, match=f"^{re.escape(AFTER_DEPARTURE.format(failure='communication'))}$"):
        sim = Simulation(paper_estimator(), line, FaultSchedule(4, 1), DisturbanceModel(1), duration=8.0,
                         communication=[CommunicationFailure("F3", "transceiver", 2.0),
                                        CommunicationFailure("F3", "receiver", 5.0, 7.0)])
    ds = sim.run()
    radio = [(float(t), str(kind)) for t, agent, kind in zip(ds.event_time.values, ds.event_agent.values,
                                                              ds.event_kind.values) if str(agent) == "F3"]
    assert (2.0, "departure") in radio and [event for event in radio if event[0] != 2.0] == []  # nothing at 5, 7 s


@pytest.mark.parametrize("build, name", [
    (lambda: __import__("wingwatch.topology").topology.Topology([[0, 1], [1, 0]], pinning="ab"), "pinning"),
    (lambda: __import__("wingwatch.signals").signals.Step(1.0, onset="abc"), "step onset"),
])
def test_a_numeric_argument_of_the_wrong_type_is_named(build, name):
    """A bare ValueError "could not convert string to float" named nothing."""
    with pytest.raises((TopologyError, ScenarioError), match=f"^{name} must be"):
        build()


def _edges(edges, **topology):
    data = _data(topology={"n_agents": 4, "edges": edges, **topology})
    data["topology"].pop("preset", None)
    return data


def test_edges_take_agent_labels_as_the_other_agent_fields_do():
    """edges = [["F1", "L"], ...] gave six pydantic union errors, never saying what an edge takes."""
    by_label = parse_scenario(_edges([["F1", "L"], ["F2", "F1"], ["F3", "F2", 2.0]])).build().topology
    by_index = parse_scenario(_edges([[1, 0], [2, 1], [3, 2, 2.0]])).build().topology
    assert np.array_equal(by_label.adjacency, by_index.adjacency) and by_label.adjacency[3, 2] == 2.0
    named = parse_scenario(_edges([["a", "lead"], ["b", "a"], ["c", "b"]], labels=["lead", "a", "b", "c"]))
    assert np.array_equal(named.build_topology().adjacency, (by_index.adjacency > 0).astype(float))


@pytest.mark.parametrize("edges, said", [
    ([["F1", "L"], ["F9", "F1"], ["F3", "F2"]], "topology.edges[1]: unknown agent 'F9'; agents are L, F1, F2, F3 "
                                                "(indices 0..3)"),
    ([[1, 0], [2, 1, "x"], [3, 2]], "topology.edges[1]: [2, 1, 'x'] is not an edge: write [receiver, sender] or "
                                    "[receiver, sender, weight]"),
    ([[1, 0], [4, 1], [3, 2]], "topology.edges[1]: unknown agent 4; agents are L, F1, F2, F3 (indices 0..3)"),
    ([[1, 0], [2, 1], [3, 7, 0.5]], "topology.edges[2]: unknown agent 7; agents are"),
    ([[1, 0], [2, 1], ["F4", 9]], "topology.edges[2]: unknown agents 'F4', 9; agents are"),
    ([[1, 0], [2], [3, 2]], "topology.edges[1]: [2] is not an edge"),
    ([[1, 0], [2, 1, True], [3, 2]], "topology.edges[1]: [2, 1, True] is not an edge"),
])
def test_a_malformed_edge_is_one_error_naming_it(edges, said):
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(_edges(edges))
    message = str(caught.value)
    assert said in message and message.count("topology.edges") == 1


@pytest.mark.parametrize("labels", [["a", "b", "c"], ["a", "b", "c", "d", "e"]])
def test_edges_are_not_resolved_against_labels_of_another_formation_size(labels):
    """Three labels for n_agents = 4 read the edge [3, "c"] as an unknown agent 3 (of a, b, c), not the labels' count
    that is wrong."""
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(_edges([[1, 0], [2, 1], [3, "c"]], labels=labels))
    assert f"topology.labels: {len(labels)} names for 4 agents (n_agents)" in str(caught.value)
    assert "unknown agent" not in str(caught.value)
