"""Scenario files: the paper's Tables 1-2 encoded, switches, and errors that name the field."""

import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

from wingwatch.errors import ScenarioError
from wingwatch.presets import paper_gains
from wingwatch.scenario import (BUILTIN_SCENARIOS, CALIBRATION_FIRST_RUN, builtin_scenario_path, load_scenario,
                                parse_scenario)
from wingwatch.signals import Exponential, Sinusoid, Step

ROOT = Path(__file__).resolve().parents[1]


def _paper_data(case="paper_wind"):
    return tomllib.loads(builtin_scenario_path(case).read_text())


def test_repository_scenarios_are_the_packaged_ones():
    for name in BUILTIN_SCENARIOS:
        assert (ROOT / "scenarios" / f"{name}.toml").read_text() == builtin_scenario_path(name).read_text()


def test_paper_scenarios_encode_table_1_and_2():
    sim = load_scenario("paper_wind").build()
    faults = sim.faults.faults
    assert set(faults) == {0, 1, 3}  # follower 2 has no fault
    (ch, leader), = faults[0]
    assert isinstance(leader, Sinusoid)
    assert (leader.amplitude, leader.angular_frequency, leader.onset) == (0.5, 1.0, 20.0)
    (_, f1), = faults[1]
    assert isinstance(f1, Step) and (f1.amplitude, f1.onset) == (2.0, 10.0)
    (_, f3), = faults[3]
    assert isinstance(f3, Exponential) and (f3.amplitude, f3.rate_constant, f3.onset) == (-2.0, 0.2, 20.0)
    wind = sim.disturbances.wind
    assert (wind.constant_range, wind.static_max_range, wind.dynamic_max_range) == ((-2, 2), (-5, 5), (-15, 15))
    assert (wind.t0, wind.t1, wind.t2) == (5.0, 30.0, 400.0)
    assert sim.disturbances.damage.scale == 0.5
    g = sim.estimator.gains
    assert (g.rho1, g.rho2, g.mu) == (0.5, 0.5, 1.2)
    assert np.array_equal(g.K1, paper_gains().K1)
    assert load_scenario("paper_no_wind").build().disturbances.wind is None


def test_every_component_can_be_switched_off():
    data = _paper_data()
    for entry in data["faults"]:
        entry["enabled"] = False
    data["disturbances"]["damage"]["enabled"] = False
    data["disturbances"]["wind"]["enabled"] = False
    sim = parse_scenario(data).build()
    assert sim.faults.faults == {} and sim.disturbances.damage is None and sim.disturbances.wind is None


def test_inline_gains_and_explicit_model_and_edges():
    g = paper_gains()
    model = {"A": [[-1.0, 0.0], [0.0, -2.0]], "B": [[1.0], [0.0]], "C": [[1.0, 0.0], [0.0, 1.0]],
             "E": [[0.0], [1.0]], "F": [[1.0], [0.0]]}
    data = {"name": "small", "model": model,
            "topology": {"n_agents": 3, "edges": [[0, 1], [1, 2]]},
            "estimator": {"gains": "inline", "K1": [[5.0, 0.0], [0.0, 5.0]], "K2": [[0.0, 0.0], [0.0, 0.0]],
                          "K3": [[1.0, 0.0]], "K4": [[0.0, 0.0]]},
            "simulation": {"duration": 1.0}}
    sim = parse_scenario(data).build()
    assert sim.topology.n_agents == 3 and sim.estimator.model.n_states == 2
    data["estimator"]["K1"] = g.K1.tolist()
    with pytest.raises(ScenarioError, match="estimator: K1 .* must have the same shape|estimator: K1 has shape"):
        parse_scenario(data).build()


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["faults"][1].update(onset=-1.0), r"faults\[1\]\.onset: Input should be greater than or equal to 0"),
    (lambda d: d["faults"][0].update(kind="sine"), r"faults\[0\]\.kind: 'sine' is not one of step, exponential"),
    (lambda d: d["simulation"].update(dt="fast"), r"simulation\.dt: Input should be a valid number"),
    (lambda d: d.update(colour="red"), r"colour: unknown key 'colour'; keys are name, description, seed, simulation, "
                                       r"model, .*, collisions$"),
    (lambda d: d["disturbances"]["damage"].update(low=3.0), r"disturbances\.damage: low \(3\.0\) must not exceed high"),
    (lambda d: d["estimator"].update(gains="inline"), r"estimator: gains = 'inline' needs K1"),
    (lambda d: d["model"].update(A=[[1.0]]), r"model: give either preset or matrices"),
    (lambda d: d.update(control={"source": "zero"}, flight={"png_gainz": 3.0}),
     r"flight\.png_gainz: unknown key 'png_gainz'; keys are formation, .* \(did you mean 'png_gain'\?\)"),
    (lambda d: d.update(initial_state=[1.0, np.nan, 0.0, 0.0]), r"initial_state: must be finite; it holds NaN"),
    (lambda d: d.update(initial_state=[[0.0] * 4] * 3 + [[0.0] * 3]),
     r"initial_state: must be a list of numbers, or a list of equally long lists"),
    (lambda d: d["faults"][1].update(amplitude=np.nan), r"faults\[1\]\.amplitude: Input should be a finite number"),
    (lambda d: d["disturbances"]["damage"].update(scale=np.inf), r"disturbances\.damage\.scale: .* finite number"),
    (lambda d: d["health"].update(window=np.inf), r"health\.window: Input should be a finite number"),
    (lambda d: d["health"].update(disturbance_bound=np.inf),
     r"health\.disturbance_bound: Input should be a finite number or Input should be 'auto'$"),
    (lambda d: d["faults"][1].update(agent=True), r"faults\[1\]\.agent: true is a boolean where a number or a name"),
    (lambda d: d["health"].update(confirm=True), r"health\.confirm: true is a boolean where a number or a name"),
    (lambda d: d["faults"][1].update(amplitude=False), r"faults\[1\]\.amplitude: false is a boolean where a number"),
    (lambda d: d["flight"].update(png_gain=True), r"flight\.png_gain: true is a boolean where a number or a name"),
    (lambda d: d["health"].update(window=0.05), r"health\.window: 0\.05 s must be a whole number >= 1 of "
                                                 r"evaluation periods \(health\.period = 0\.1 s\)"),
    (lambda d: d["health"].update(window=2.05), r"health\.window: 2\.05 s must be a whole number"),

    (lambda d: d.update(seed=10 ** 23), r"seed: Input should be less than 9223372036854775808"),
    (lambda d: d["model"].update(preset=None, A=[[0.0, 1.0], [0.0]], B=[[0.0], [1.0]], C=[[1.0, 0.0]],
                                 E=[[0.0], [1.0]], F=[[0.0], [1.0]]),
     r"model\.A: rows have different lengths \(2, 1\)"),
])
def test_validation_errors_name_the_field(edit, message):
    data = _paper_data()
    edit(data)
    with pytest.raises(ScenarioError, match=message):
        parse_scenario(data)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["faults"][0].update(agent="F9"), r"faults\[0\]\.agent: unknown agent 'F9'"),
    (lambda d: d["faults"][0].update(agent=7), r"faults\[0\]\.agent: unknown agent 7; agents are L, F1, F2, F3 "
                                                    r"\(indices 0\.\.3\)$"),
    (lambda d: d["disturbances"]["wind"].update(t1=500.0), r"disturbances\.wind: wind times need 0 <= t0 < t1 < t2"),
    (lambda d: d["simulation"].update(record_dt=0.015), r"simulation: record_dt 0\.015 s must be a multiple"),
    (lambda d: d.update(topology={"n_agents": 4, "edges": [[0, 1], [2, 3]]}),
     r"^topology\.edges: agents F2, F3 are not connected to the leader L"),
    (lambda d: d.update(estimator={"gains": "design", "design": {"bogus": 1}}),
     r"estimator\.design: unknown option\(s\) bogus; known: rho1"),
    (lambda d: d.update(actuator_failures=[{"agent": "F1", "kind": "floating", "onset": 1.0, "channel": 5}]),
     r"actuator_failures\[0\]\.channel: 5 outside 0\.\.0: the model has 1 input"),
])
def test_build_errors_name_the_field(edit, message):
    """Errors found when the simulation is built, before it runs, name the field, under the header of those found
    when the file is validated (``invalid scenario:``)."""
    data = _paper_data()
    edit(data)
    with pytest.raises(ScenarioError, match=rf"^invalid scenario:\n  {message.removeprefix('^')}"):
        parse_scenario(data).build()


def test_gains_certified_for_the_pinned_graph_are_refused(tmp_path):
    """The simulated zeta2 (eq. 10) has the modes of L: a certificate for L + G does not cover it."""
    from wingwatch.design import DesignOptions, synthesize_gains, write_design_file
    from wingwatch.presets import paper_model
    from wingwatch.topology import Topology

    data = _paper_data()
    data["estimator"] = {"gains": "design", "design": {"pinned": True}}
    with pytest.raises(ScenarioError, match=r"estimator\.design\.pinned = true: .*eigenvalues of L"):
        parse_scenario(data).build()
    pinned = synthesize_gains(paper_model(), Topology.paper_both_way(), DesignOptions(pinned=True))
    data["estimator"] = {"gains": "file", "file": str(write_design_file(pinned, tmp_path / "pinned.json"))}
    with pytest.raises(ScenarioError, match=r"estimator\.file: design file .* certifies the leader-pinned L \+ G"):
        parse_scenario(data).build()
    unpinned = synthesize_gains(paper_model(), Topology.paper_both_way(), DesignOptions())
    data["estimator"]["file"] = str(write_design_file(unpinned, tmp_path / "unpinned.json"))
    assert np.array_equal(parse_scenario(data).build().estimator.gains.K1, unpinned.gains.K1)



def test_file_gains_are_checked_against_their_certified_region_beyond_the_dense_hurwitz_check(tmp_path):
    """Above STABILITY_CHECK_LIMIT the dense Hurwitz check stops; the file's stored region still covers the graph.

    The star's Laplacian spectrum is [0, 1, ..., 1, N] and the line's lies in [0, 2 - 2 cos(pi (N - 1) / N)]
    (closed forms): the both-way design's interval [0, 4] holds the line of 600 UAVs and not the star."""
    from wingwatch.design import DesignOptions, synthesize_gains, write_design_file
    from wingwatch.estimator import UnstableEstimatorWarning
    from wingwatch.presets import paper_model
    from wingwatch.simulate import STABILITY_CHECK_LIMIT
    from wingwatch.topology import Topology

    design = synthesize_gains(paper_model(), Topology.paper_both_way(), DesignOptions())
    lo, hi = design.info.region.vertices.real
    n = 600
    assert n > STABILITY_CHECK_LIMIT and lo == 0 and 2 - 2 * np.cos(np.pi * (n - 1) / n) < hi < n
    data = _paper_data("paper_no_wind")
    data["simulation"]["duration"], data["control"] = 1.0, {"source": "zero"}
    del data["flight"], data["health"]  # the paper's formation flies 4 UAVs; the threshold needs a Hurwitz graph
    data["estimator"] = {"gains": "file", "file": str(write_design_file(design, tmp_path / "both_way.json"))}
    data["topology"] = {"family": "star", "n_agents": n}
    with pytest.warns(UnstableEstimatorWarning, match=rf"not certified on this {n}-agent graph: 1 eigenvalue lies "
                                                      rf"outside the certified region \({n}\) "
                                                      rf".*the mode of eigenvalue {n} "):
        parse_scenario(data).build()
    data["topology"] = {"family": "line", "n_agents": n}
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnstableEstimatorWarning)
        assert parse_scenario(data).build().topology.n_agents == n


def test_scenario_edges_take_receiver_sender_weight_triples_alongside_pairs():
    data = _paper_data()
    data["topology"] = {"n_agents": 4, "edges": [[1, 0, 2.5], [2, 0], [3, 1, 0.5], [3, 2]], "directed": True}
    gamma = parse_scenario(data).build_topology().adjacency
    expected = np.zeros((4, 4))
    expected[1, 0], expected[2, 0], expected[3, 1], expected[3, 2] = 2.5, 1.0, 0.5, 1.0  # Gamma[receiver, sender]
    np.testing.assert_array_equal(gamma, expected)
    data["topology"]["edges"] = [[1, 0, -1.0]]
    with pytest.raises(ScenarioError, match=r"topology.*the weight must be a positive finite number, got -1"):
        parse_scenario(data).build_topology()


def test_file_errors(tmp_path):
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n[simulation\n")
    with pytest.raises(ScenarioError, match="is not valid TOML"):
        load_scenario(bad)


@pytest.mark.parametrize("path", [None, 3, b"paper_wind.toml", ["paper_wind"]])
def test_a_scenario_path_that_is_no_path_is_refused_naming_the_argument(path):
    """load_scenario(None) failed inside pathlib (TypeError: argument should be a str or an os.PathLike object)."""
    with pytest.raises(ScenarioError, match=rf"^load_scenario: path must be a scenario file's path \(a str or "
                                            rf"pathlib\.Path\) or a built-in scenario's name, got "
                                            rf"{type(path).__name__} "):
        load_scenario(path)


def test_seed_override_keeps_everything_else():
    scenario = load_scenario("paper_wind")
    other = scenario.with_overrides(seed=5)
    assert other.seed == 5 and other.faults == scenario.faults and other.source_dir == scenario.source_dir
    assert other.source_text == ""  # the file's text says seed = 2021: the results carry the JSON of seed 5
    assert scenario.with_overrides(seed=scenario.seed).source_text == scenario.source_text  # nothing changed


def test_a_sweep_over_graph_edges_replaces_the_preset():
    from wingwatch.campaign.plan import set_field

    data = load_scenario("paper_no_wind").model_dump()
    assert data["topology"]["preset"] == "paper_both_way"
    chain = set_field(set_field(data, "topology.edges", [[0, 1], [1, 2], [2, 3]]), "topology.n_agents", 4)
    assert chain["topology"]["preset"] is None
    assert parse_scenario(chain).build_topology().laplacian().diagonal().tolist() == [1, 2, 2, 1]
    # defaults: no model or topology section means the paper's
    bare = parse_scenario({"name": "bare"})
    assert bare.build_model().n_states == 4 and bare.build_topology().n_agents == 4


def test_a_generated_graph_family_and_a_sweep_over_the_formation_size():
    from wingwatch.campaign.config import parse_campaign
    from wingwatch.campaign.plan import plan_campaign, set_field

    data = load_scenario("paper_no_wind").model_dump()
    data["faults"] = []  # the paper's faults name F3, absent from smaller formations
    line = set_field(set_field(data, "topology.family", "line"), "topology.n_agents", 6)
    assert line["topology"]["preset"] is None
    topo = parse_scenario(line).build_topology()
    assert topo.n_agents == 6 and topo.laplacian().diagonal().tolist() == [1, 2, 2, 2, 2, 1]
    campaign = parse_campaign({"scenario": "paper_no_wind", "runs": 2, "metrics": {"agents": ["L"]},
                               "sweep": [{"path": "faults", "values": [[]]},
                                         {"path": "topology.family", "values": ["star"]},
                                         {"path": "topology.n_agents", "name": "uavs", "values": [3, 8, 20]}]})
    sizes = [p.scenario.build_topology().n_agents for p in plan_campaign(campaign).points]
    assert sizes == [3, 8, 20]


@pytest.mark.parametrize("topology, message", [
    ({"family": "ring"}, "family needs n_agents"),
    ({"n_agents": 8}, "n_agents needs edges or family"),
    ({"family": "ring", "n_agents": 5, "edges": [[0, 1]]}, "not family and edges"),
    ({"preset": "paper_fig4", "family": "star", "n_agents": 5}, "either preset or family"),
    ({"family": "line", "n_agents": 5, "directed": True}, "families are undirected"),
    ({"family": "hexagon", "n_agents": 6}, "topology.family"),
])
def test_bad_graph_definitions_are_refused(topology, message):
    data = _paper_data()
    data["topology"] = topology
    with pytest.raises(ScenarioError, match=message):
        parse_scenario(data)


@pytest.mark.parametrize("edge, told", [([2, 2], "[2, 2] links F2"), (["F1", "F1"], "['F1', 'F1'] links F1")])
def test_a_self_loop_edge_is_refused_naming_its_entry_and_the_uav(edge, told):
    """It said "topology: edge list contains a self-loop (i, i)", literally, naming neither."""
    with pytest.raises(ScenarioError) as caught:
        parse_scenario({"topology": {"n_agents": 3, "edges": [[1, 0], edge, [2, 1]]}})
    assert str(caught.value) == (f"invalid scenario:\n  topology.edges[1]: {told} to itself (a self-loop): an edge "
                                 "joins two different UAVs (eq. 5 sets Gamma_ii = 0); remove it")


@pytest.mark.parametrize("n_agents, but", [(5, "but"), (2, "and")])
def test_n_agents_with_an_adjacency_matrix_names_both_sizes(n_agents, but):
    """It said "n_agents needs edges or family (the presets have 4 agents)", of a graph given by no preset."""
    with pytest.raises(ScenarioError) as caught:
        parse_scenario({"topology": {"n_agents": n_agents, "adjacency": [[0, 1], [1, 0]]}})
    assert str(caught.value) == (f"invalid scenario:\n  topology.n_agents: {n_agents}, {but} adjacency is 2 x 2 (an "
                                 "adjacency matrix gives the number of UAVs by its size): remove n_agents, which "
                                 "goes with edges or family")


@pytest.mark.parametrize("topology, graph", [
    ({"preset": "paper_fig4", "mean_degree": 3.0, "graph_seed": 5}, "the preset 'paper_fig4'"),
    ({"family": "line", "n_agents": 5, "graph_seed": 5, "mean_degree": 4.0}, "family = 'line'"),
    ({"n_agents": 4, "edges": [[0, 1], [1, 2], [2, 3]], "mean_degree": 3.0}, "given by edges"),
])
def test_the_random_family_s_settings_on_another_graph_are_warned_of(topology, graph):
    """They were ignored without a word; warned of, not refused, so that a campaign can sweep the family."""
    from wingwatch.scenario import UnusedSettingWarning

    scenario = parse_scenario({"topology": topology})
    with pytest.warns(UnusedSettingWarning) as caught:
        scenario.build_topology()
    given = [name for name in ("mean_degree", "graph_seed") if name in topology]
    assert [str(w.message) for w in caught] == [f"topology.{name} (only family = 'random' reads it; this graph is "
                                               f"{graph}) is not used" for name in given]


def test_the_random_family_s_settings_are_not_warned_of_where_read_nor_after_an_override():
    random = {"family": "random", "n_agents": 8, "mean_degree": 3.0, "graph_seed": 5}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parse_scenario({"topology": random}).build_topology()
        load_scenario("paper_wind").with_overrides(seed=4).build_topology()  # the defaults are not given settings


def test_directed_is_refused_on_a_preset_as_on_a_family():
    """directed = true with a preset was ignored: the graph stayed undirected."""
    with pytest.raises(ScenarioError, match=r"topology\.directed: true, but the presets \(eqs\. 28 and 20\) are "
                                            r"undirected; give edges or adjacency for a directed graph"):
        parse_scenario({"topology": {"preset": "paper_fig4", "directed": True}})
    with pytest.raises(ScenarioError, match=r"topology\.directed: true, but the presets"):
        parse_scenario({"topology": {"directed": True}})  # the default preset
    with pytest.raises(ScenarioError, match=r"topology\.directed: true, but the generated families are undirected"):
        parse_scenario({"topology": {"family": "line", "n_agents": 5, "directed": True}})


@pytest.mark.parametrize("mean_degree, message", [
    (1.5, r"topology\.mean_degree: Input should be greater than or equal to 2"),
    (9.0, r"topology\.mean_degree: 9 is more than 7, the largest for 8 UAVs \(n_agents - 1, every UAV linked to "
          r"every other, or 6 if that is less\)"),
    (7.5, r"topology\.mean_degree: 7\.5 is more than 7, the largest for 8 UAVs"),
])
def test_the_random_family_s_mean_degree_bounds_agree(mean_degree, message):
    """2 was refused ("greater than 2") when the file was read, yet the generator's range [2, 7] includes it: the
    bare ring."""
    with pytest.raises(ScenarioError, match=message):
        parse_scenario({"topology": {"family": "random", "n_agents": 8, "mean_degree": mean_degree}}).build_topology()
    ring = parse_scenario({"topology": {"family": "random", "n_agents": 8, "mean_degree": 2.0}}).build_topology()
    assert ring.adjacency_sparse.nnz == 16
    # 7 (each of the 8 UAVs linked to the 7 others) is accepted
    assert parse_scenario({"topology": {"family": "random", "n_agents": 8, "mean_degree": 7.0}}).build_topology()


def test_an_error_of_the_whole_scenario_names_no_key():
    """Errors not of one key were told under a "(file)" key."""
    with pytest.raises(ScenarioError, match=r"^invalid scenario:\n  Input should be a valid dictionary"):
        parse_scenario([])


def test_a_family_too_small_for_its_kind_names_the_field():
    data = _paper_data()
    data["faults"], data["topology"] = [], {"family": "ring", "n_agents": 2}
    with pytest.raises(ScenarioError, match="a ring graph needs at least 3 agents"):
        parse_scenario(data).build()


def _hand_windowed_rms(values, W):
    """RMS over each complete window of W consecutive samples along axis 0, by a loop."""
    return np.array([np.sqrt(np.mean(values[k - W + 1:k + 1] ** 2, axis=0)) for k in range(W - 1, len(values))])


@pytest.mark.parametrize("runs, period, record_dt", [(1, 0.1, 0.1), (2, 0.1, 1.0), (1, 0.05, 0.1), (1, 0.1, 2.0)])
def test_empirical_threshold_from_calibration_runs(runs, period, record_dt):
    """threshold = "empirical": margin x the 99.9 % quantile of J (RMS of f_hat over the last 2 s of the monitor's
    instants, t = period, 2 period, ...) over fault-free runs of the same scenario, computed here from those runs
    recorded at the monitor's period (a window of 19 or 21 samples would be 9e-3 and 4e-4 off). The results'
    record_dt, an output setting, changes nothing: calibrating on the records every record_dt gave J of fewer
    samples than the monitor's, and J_th 0.348 / 0.456 / 0.573 at record_dt 0.1 / 1 / 2 s."""
    overrides = dict(simulation={"duration": 20.0, "record_dt": record_dt}, control={"source": "zero"}, flight=None)
    scenario = load_scenario("paper_no_wind").with_overrides(
        **overrides, health={"threshold": "empirical", "calibration_runs": runs, "period": period})
    threshold = scenario.build().supervisors[0].threshold
    # recorded every period, one period longer: the monitor's last instant is the end, t = 20 s, never recorded
    calm = load_scenario("paper_no_wind").with_overrides(
        **overrides, faults=[], health=None).with_overrides(simulation={"duration": 20.0 + period, "record_dt": period})
    ds = calm.build().run(CALIBRATION_FIRST_RUN + np.arange(runs))  # runs of their own, not those it watches
    f_hat = ds.f_hat.transpose(..., "time", "agent", "fault").values.reshape(runs, -1, 4, 1)[:, 1:]  # t >= period
    assert ds.time.values[-1] == pytest.approx(20.0)
    J = np.concatenate([_hand_windowed_rms(f_hat[r], round(2.0 / period)).ravel() for r in range(runs)])
    assert threshold.method == "empirical"
    assert threshold.value == pytest.approx(1.2 * np.quantile(J, 0.999), rel=1e-9)


def test_the_empirical_threshold_builds_its_calibration_simulation_once(monkeypatch):
    """The calibration simulation was built, then copied with its sampler (dataclasses.replace): two simulations,
    two checks of the error system. Now Scenario.build takes the sampler: one calibration simulation, carrying only
    it at health.period, beside the scenario's own with its monitor. Its J_th is checked against the recorded
    f_hat by hand in test_empirical_threshold_from_calibration_runs."""
    from wingwatch.health import FaultEstimateSampler, HealthMonitor
    from wingwatch.simulate import Simulation

    built = []
    post_init = Simulation.__post_init__
    monkeypatch.setattr(Simulation, "__post_init__", lambda sim: built.append(sim) or post_init(sim))
    scenario = load_scenario("paper_no_wind").with_overrides(
        simulation={"duration": 4.0}, control={"source": "zero"}, flight=None,
        health={"threshold": "empirical", "calibration_runs": 1, "period": 0.2})
    simulation = scenario.build()
    assert len(built) == 2 and built[-1] is simulation
    assert [type(s) for sim in built for s in sim.supervisors] == [FaultEstimateSampler, HealthMonitor]
    assert built[0].supervisor_period == 0.2
    assert not built[0].faults.faults  # the calibration runs are fault-free


def test_a_flight_table_that_nothing_flies_is_warned_of():
    from wingwatch.scenario import UnusedTableWarning

    scenario = load_scenario("paper_wind").with_overrides(simulation={"duration": 10.0}, control={"source": "zero"})
    with pytest.warns(UnusedTableWarning, match=r"the \[flight\] table is not used: control.source = 'zero'"):
        scenario.build()
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnusedTableWarning)
        load_scenario("paper_wind").with_overrides(simulation={"duration": 10.0}).build()
        scenario.with_overrides(flight=None).build()


@pytest.mark.parametrize("disturbances, disturbed", [(None, False), ({"damage": {}}, True), ({"wind": {}}, True),
                                                     ({"damage": {"enabled": False}}, False)])
def test_a_disturbance_acts_only_where_its_table_is_given(disturbances, disturbed):
    """No [disturbances.damage] or [disturbances.wind] table: d = 0; an empty one: on, at its defaults."""
    data = {"simulation": {"duration": 5.0}} | ({"disturbances": disturbances} if disturbances else {})
    d = parse_scenario(data).build().run()["d"].values
    assert np.any(d != 0) == disturbed


def test_a_flight_without_a_flight_table_flies_with_the_documented_defaults():
    """control.source = 'flight' alone: an absent [flight] table is an empty one, every key at its default
    (docs/flight.md, section 13: png_gain 3.0, airspeed 20 m/s, lookahead 60 m)."""
    def flown(**flight):
        scenario = parse_scenario({"simulation": {"duration": 5.0}, "control": {"source": "flight"}, **flight})
        return scenario.build().run()[["pos_x", "pos_y", "speed"]]

    alone = flown()
    assert np.isfinite(alone.to_array()).all()
    assert alone.equals(flown(flight={}))  # the values; the attributes hold each scenario as given
    assert alone.equals(flown(flight={"png_gain": 3.0, "airspeed": 20.0, "lookahead": 60.0}))
    assert not alone.equals(flown(flight={"airspeed": 22.0}))


@pytest.mark.parametrize("health, unused", [
    ({"threshold": "peak", "window": 4.0}, r"health.window \(the peak threshold bounds \|f_hat\| at every "),
    ({"threshold": "empirical", "disturbance_bound": 0.3, "calibration_runs": 1},
     r"health.disturbance_bound \(the empirical threshold is calibrated from fault-free runs\) is not used"),
    ({"threshold": "rms", "calibration_runs": 8}, r"health.calibration_runs \(only the empirical threshold "
                                                  r"calibrates; this one is 'rms'\) is not used"),
    ({"threshold": "peak", "calibration_runs": 8}, r"health.calibration_runs .* this one is 'peak'")])
def test_a_health_setting_the_threshold_method_does_not_read_is_warned_of(health, unused):
    from wingwatch.scenario import UnusedSettingWarning

    scenario = load_scenario("paper_no_wind").with_overrides(
        simulation={"duration": 10.0}, control={"source": "zero"}, flight=None, health=health)
    with pytest.warns(UnusedSettingWarning, match=unused):
        scenario.build()


def test_health_settings_default_per_threshold_method_and_the_shipped_scenarios_use_all_they_set():
    """No window given: the RMS methods take 2 s, the peak method none; nothing unused is warned of."""
    from wingwatch.scenario import UnusedSettingWarning

    base = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 10.0}, control={"source": "zero"},
                                                         flight=None)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnusedSettingWarning)
        for method, window in [("rms", 2.0), ("peak", 0.0), ("empirical", 2.0)]:
            threshold = base.with_overrides(health={"threshold": method}).build().supervisors[0].threshold
            assert (threshold.method, threshold.window) == (method, window)
        for name in BUILTIN_SCENARIOS:
            load_scenario(name).with_overrides(simulation={"duration": 1.0}).build()


@pytest.mark.parametrize("section, message", [
    ({"estimator": {"rho1": -1.0}}, r"estimator.rho1: Input should be greater than 0"),
    ({"health": {"window": 0.0}}, r"health.window: Input should be greater than 0"),
    ({"health": {"calibration_runs": 0}}, r"health.calibration_runs: Input should be greater than or equal to 1")])
def test_optional_settings_keep_their_bounds(section, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario("paper_no_wind").with_overrides(**section)


def test_empirical_threshold_needs_a_complete_window_in_the_calibration_runs():
    scenario = load_scenario("paper_no_wind").with_overrides(
        simulation={"duration": 10.0}, control={"source": "zero"}, flight=None,
        health={"threshold": "empirical", "calibration_runs": 1, "window": 50.0})
    # refused before any calibration run: they are as long as the run, 10 s, and hold no window of 50 s
    with pytest.raises(ScenarioError, match=r"health.window \(50 s\) is longer than the run \(simulation.duration = "
                                            r"10 s\): the empirical threshold's calibration runs are as long"):
        scenario.build()


def test_accommodation_warns_when_the_fault_channel_lies_outside_the_range_of_B():
    """Paper model: B^+ F = -1/3, and (I - B B^+) F = F + B / 3 has 97 % of the norm of F."""
    from wingwatch.health import PartialAccommodationWarning

    B, F = np.array([0.0, 3.5, 3.5, 3.5]), np.array([3.5, -7.0, 3.5, 0.0])
    share = np.linalg.norm(F - B * (B @ F) / (B @ B)) / np.linalg.norm(F)
    assert round(100 * share) == 97
    scenario = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 10.0},
                                                             health={"accommodate": True})
    with pytest.warns(PartialAccommodationWarning, match="97% of the fault channel F lies outside the range of B"):
        scenario.build()
    with warnings.catch_warnings():
        warnings.simplefilter("error", PartialAccommodationWarning)
        load_scenario("multi_fault").with_overrides(simulation={"duration": 10.0}).build()  # F = B


def test_multi_fault_scenario_loads_builds_and_runs():
    """The built-in multi_fault (F = B, designed gains, wind, accommodation), 40 s: finite results, the
    loss of effectiveness applied as eq. 18 says (u = 0.3 u_cmd from 30 s), the "auto" threshold from the
    damage and wind closed forms, F1 alone detected, after its onset."""
    from wingwatch.estimator import ErrorSystem
    from wingwatch.systems import frequency_response

    assert "multi_fault" in BUILTIN_SCENARIOS
    scenario = load_scenario("multi_fault").with_overrides(simulation={"duration": 40.0})
    sim = scenario.build()
    model = sim.estimator.model
    np.testing.assert_array_equal(model.F, model.B)
    ds = sim.run()
    assert ds.sizes["time"] == 400
    for name, values in ds.data_vars.items():
        if values.dtype.kind == "f" and name not in ("fault_onset", "departure_time"):  # inf: no fault / stayed
            assert np.isfinite(values.values).all(), name
    assert ds.fault_onset.sel(fault="f1").values.tolist() == [np.inf, 30.0, np.inf, np.inf]
    assert np.isinf(ds.departure_time.values).all()  # F3's receiver failure starts at 100 s
    t = ds.time.values
    u, u_cmd = ds.u.sel(agent="F1").values[:, 0], ds.u_cmd.sel(agent="F1").values[:, 0]
    np.testing.assert_allclose(u[t >= 30.0], 0.3 * u_cmd[t >= 30.0], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(u[t < 30.0], u_cmd[t < 30.0])
    assert np.abs(u_cmd[t >= 30.0]).max() > 0.5  # the failure matters: a real command in the turn
    # J_th = 1.2 x gamma_d x (damage 0.5 x 2/sqrt 3 + wind 2 + 5 + 5/sqrt 6 + pi/sqrt 3), gamma_d from a sweep
    est = sim.estimator
    omega = np.concatenate([[0.0], np.logspace(-2, 4, 20_000)])
    gamma_d = max(np.abs(frequency_response(est.mode_matrix(lam), est.E1[:, :1], est.Cf, omega=omega)).max()
                  for lam in ErrorSystem(est, sim.topology).eigenvalues)
    bound = 0.5 * 2.0 / np.sqrt(3.0) + 2.0 + 5.0 + 5.0 / np.sqrt(6.0) + np.pi / np.sqrt(3.0)
    assert ds.health.attrs["threshold"] == pytest.approx(1.2 * gamma_d * bound, rel=1e-3)
    detections = [(float(time), str(agent)) for time, agent, kind in
                  zip(ds.event_time.values, ds.event_agent.values, ds.event_kind.values) if kind == "detection"]
    assert [agent for _, agent in detections] == ["F1"] and 30.0 < detections[0][0] < 40.0
    assert "accommodation" in ds.event_kind.values.astype(str).tolist()


def test_faults_whose_peak_stays_below_the_detection_threshold_are_warned_of():
    """paper_no_wind: J_th = 0.598 (docs/failures.md); Table 1's leader fault peaks at 0.5 and follower 3's
    -2 exp(-0.2 t) from 20 s at 2 exp(-4) = 0.0366, both below; follower 1's step of 2 is above."""
    from wingwatch.scenario import BelowThresholdWarning

    scenario = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 30.0}, control={"source": "zero"},
                                                             flight=None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        simulation = scenario.build()
    threshold = simulation.supervisors[0].threshold
    told = [str(w.message) for w in caught if w.category is BelowThresholdWarning]
    assert len(told) == 1  # once: the simulation warns of it (HealthMonitor.advise), the scenario no longer does
    message = told[0]
    assert 0.5 < threshold.value < 2.0
    assert "faults[0] (L, peak |f| 0.5)" in message and f"faults[2] (F3, peak |f| {2 * np.exp(-4):.3g})" in message
    assert "faults[1]" not in message and f"J_th = {threshold.value:.3g}" in message


def test_the_paper_gains_on_a_model_other_than_eq_29_are_warned_of_naming_the_matrices():
    """multi_fault's model is eq. 29 with the actuator channel as fault channel (F = B, read from the file here):
    with gains = "paper" the warning names F alone and points to designed gains. A copy of eq. 29 rounded to
    the printed two decimals and below is the paper's model: no warning."""
    from wingwatch.presets import paper_model
    from wingwatch.scenario import PaperGainsOnOtherModelWarning

    text = tomllib.loads(builtin_scenario_path("multi_fault").read_text())["model"]
    paper = paper_model()
    assert [name for name in "ABCEF" if not np.array_equal(text[name], getattr(paper, name))] == ["F"]
    scenario = load_scenario("multi_fault").with_overrides(estimator={"gains": "paper"},
                                                           simulation={"duration": 10.0})
    with pytest.warns(PaperGainsOnOtherModelWarning) as caught:
        scenario.build()
    message, = {str(w.message) for w in caught if w.category is PaperGainsOnOtherModelWarning}
    assert "this model's F differs from eq. 29's" in message and "gains = 'design'" in message
    copied = {name: (getattr(paper, name) + 1e-9).tolist() for name in "ABCEF"}  # rounding, not a change
    with warnings.catch_warnings():
        warnings.simplefilter("error", PaperGainsOnOtherModelWarning)
        load_scenario("paper_no_wind").with_overrides(model=copied, simulation={"duration": 10.0}).build()


@pytest.mark.parametrize("name", ["paper_no_wind", "paper_wind", "comf_follower2", "collision"])
def test_the_scenarios_with_the_paper_gains_on_the_paper_model_do_not_warn(name):
    """Nor of their weights: they give Table 2's 0.5, 0.5, 1.2, those of the printed design."""
    from wingwatch.scenario import PaperGainsOnOtherModelWarning, PaperGainsWithOtherWeightsWarning

    with warnings.catch_warnings():
        warnings.simplefilter("error", PaperGainsOnOtherModelWarning)
        warnings.simplefilter("error", PaperGainsWithOtherWeightsWarning)
        load_scenario(name).with_overrides(simulation={"duration": 10.0}).build()


def test_the_paper_gains_with_other_weights_are_warned_of_naming_them_and_the_printed_design():
    from wingwatch.scenario import PaperGainsWithOtherWeightsWarning

    scenario = load_scenario("paper_no_wind").with_overrides(estimator={"rho2": 0.4, "mu": 1.5}, health=None,
                                                             simulation={"duration": 10.0})
    with pytest.warns(PaperGainsWithOtherWeightsWarning) as caught:
        scenario.build()
    message, = {str(w.message) for w in caught if w.category is PaperGainsWithOtherWeightsWarning}
    assert message.startswith("estimator.rho2 = 0.4, estimator.mu = 1.5 with estimator.gains = 'paper' (the default): "
                              "the printed gains (eq. 30) were designed for rho1 = 0.5, rho2 = 0.5, mu = 1.2 (Table 2)")
    assert "gains = 'design'" in message and "rho1 =" not in message.split(":")[0]


def test_a_mu_that_makes_the_paper_gains_unstable_names_itself_and_the_slowest_pole_in_the_health_error():
    """mu = 3 with the printed gains: eq. 14 is not Hurwitz; the health monitor's refusal says it was built from
    these gains and weights, its largest pole real part (computed here from eqs. 14-16 by hand, on every graph
    mode), and that the printed gains were designed for mu = 1.2."""
    from _error_system import mode_by_hand
    from wingwatch.estimator import EstimatorGains
    from wingwatch.presets import paper_model
    from wingwatch.topology import Topology

    printed = paper_gains()
    gains = EstimatorGains(printed.K1, printed.K2, printed.K3, printed.K4, rho1=0.5, rho2=0.5, mu=3.0)
    laplacian = Topology.paper_both_way().laplacian_eigenvalues()
    slowest = max(np.linalg.eigvals(mode_by_hand(paper_model(), gains, lam)[0]).real.max() for lam in laplacian)
    assert slowest > 0
    scenario = load_scenario("paper_wind").with_overrides(estimator={"mu": 3.0}, simulation={"duration": 10.0})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ScenarioError) as caught:
            scenario.build()
    assert str(caught.value) == (
        "invalid scenario:\n  health: the error system (eq. 14) built from these gains with rho1 = 0.5, rho2 = 0.5, "
        "mu = 3 is not "
        f"Hurwitz: the largest real part of its poles is {slowest:.4g} 1/s; no threshold exists; the printed "
        "gains (eq. 30) were designed for rho1 = 0.5, rho2 = 0.5, mu = 1.2 (Table 2)")


def test_a_ramp_fault_entry_gives_its_closed_form_from_its_onset():
    data = _paper_data("paper_no_wind")
    data["faults"] = [{"agent": "F1", "kind": "ramp", "onset": 10.0, "slope": -0.25, "limit": -1.0}]
    (channel, ramp), = parse_scenario(data).build().faults.faults[1]
    t = np.array([9.0, 10.0, 12.0, 14.0, 20.0])
    np.testing.assert_allclose(ramp.value(t), [0.0, 0.0, -0.5, -1.0, -1.0], rtol=1e-15)
    assert channel == 0


@pytest.mark.parametrize("entry, message", [
    ({}, r"faults\[0\]\.slope: Field required"),
    ({"slope": 0.5, "limit": -1.0}, r"faults\[0\]\.limit: must be non-zero and of the sign of slope = 0\.5"),
    ({"slope": 0.5, "limit": 0.0}, r"faults\[0\]\.limit: must be non-zero and of the sign of slope"),
    ({"slope": 0.0, "limit": 1.0}, r"faults\[0\]\.limit: 1 is never reached by a ramp of slope 0"),
    ({"slope": 0.5, "amplitude": 1.0}, r"faults\[0\]\.amplitude: unknown key 'amplitude'; keys are agent, channel, "
                                       r"onset, enabled, kind, slope, limit$"),  # a ramp's keys, none close
])
def test_a_ramp_fault_entrys_bad_keys_are_named(entry, message):
    data = _paper_data("paper_no_wind")
    data["faults"] = [{"agent": "F1", "kind": "ramp", "onset": 1.0, **entry}]
    with pytest.raises(ScenarioError, match=message):
        parse_scenario(data)


@pytest.mark.parametrize("kind", [["exponential"], {"a": 1}])
def test_a_fault_kind_that_is_not_a_string_is_refused_by_name(kind):
    """The check of renamed keys looked the kind up in a table: a list or a table crashed (unhashable)."""
    data = load_scenario("paper_no_wind").model_dump()
    data["faults"][2]["kind"] = kind
    with pytest.raises(ScenarioError, match=r"faults\[2\]"):
        parse_scenario(data)


def test_an_entry_without_kind_is_told_the_kinds_it_takes_read_from_the_schema():
    """Pydantic said "faults[0]: Unable to extract tag using discriminator 'kind'" of the discriminated union."""
    from typing import get_args

    from wingwatch.scenario import ActuatorFailureEntry, CommunicationFailureEntry, ExponentialFault, RampFault
    from wingwatch.scenario import SinusoidFault, StepFault

    data = {"faults": [{"agent": 1, "amplitude": 1.0}], "actuator_failures": [{"agent": 1, "onset": 1.0}],
            "communication_failures": [{"agent": 1, "start": 1.0}]}
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(data)
    kinds = [", ".join(get_args(entry.model_fields["kind"].annotation)) for entry in (
        StepFault, ExponentialFault, SinusoidFault, RampFault, ActuatorFailureEntry, CommunicationFailureEntry)]
    assert kinds[:4] == ["step", "exponential", "sinusoid", "ramp"]
    assert str(caught.value) == (
        "invalid scenario:\n"
        "  faults[0].kind is required: one of step, exponential, sinusoid, ramp\n"
        f"  actuator_failures[0].kind is required: one of {kinds[4]}\n"
        f"  communication_failures[0].kind is required: one of {kinds[5]}")


def test_an_unknown_fault_kind_is_told_the_kinds_it_takes():
    with pytest.raises(ScenarioError) as caught:
        parse_scenario({"faults": [{"agent": 1, "kind": "stepp", "amplitude": 1.0}]})
    assert str(caught.value) == ("invalid scenario:\n  faults[0].kind: 'stepp' is not one of step, exponential, "
                                 "sinusoid, ramp")


def test_a_model_table_gives_the_units_of_its_channels():
    from wingwatch.presets import paper_model

    paper = paper_model()
    matrices = {name: getattr(paper, name).tolist() for name in "ABCEF"}
    model = parse_scenario({"model": {**matrices, "state_units": ["m", "m", "rad/s", "rad"],
                                      "fault_units": ["m/s^2"]}}).build_model()
    assert model.state_units == ("m", "m", "rad/s", "rad") and model.fault_units == ("m/s^2",)
    assert model.input_units == ("",)  # not given for a model of matrices: unknown
    preset = parse_scenario({"model": {"preset": "paper", "fault_units": ["m/s^2"]}}).build_model()
    assert preset.fault_units == ("m/s^2",)
    units = ("state_units", "input_units", "disturbance_units", "output_units")
    assert [getattr(preset, key) for key in units] == [getattr(paper, key) for key in units]  # the preset's kept
    np.testing.assert_array_equal(preset.F, paper.F)
    with pytest.raises(ScenarioError, match=r"model.*state_units has 2 units for 4 states"):
        parse_scenario({"model": {**matrices, "state_units": ["m", "m"]}}).build_model()


def test_a_whole_number_link_weight_is_kept_as_the_float_it_was_read_as_before_labels():
    """Edges took labels (list[list[Any]]) where they were tuple[int, int, float]: a weight written 2 was dumped as 2,
    not 2.0, which changed a stored campaign's sweep-point fingerprints and refused its resume."""
    scenario = parse_scenario({"topology": {"n_agents": 4, "edges": [[1, 0], [2, 1, 2], [3, "F2", 1], [3, 0, 0.5]]}})
    edges = scenario.model_dump(mode="json")["topology"]["edges"]
    assert edges == [[1, 0], [2, 1, 2.0], [3, "F2", 1.0], [3, 0, 0.5]]
    assert [type(edge[2]) for edge in edges if len(edge) == 3] == [float, float, float]


def test_an_empty_record_list_is_refused_as_an_empty_record_agents_is():
    from wingwatch.scenario import recordable_variables

    for key in ("record", "record_agents"):
        with pytest.raises(ScenarioError, match=rf"{key}.* name at least one"):
            parse_scenario({"simulation": {"duration": 1.0, key: []}}).build()
    with pytest.raises(ScenarioError) as caught:
        parse_scenario({"simulation": {"duration": 1.0, "record": []}})
    assert str(caught.value) == ("invalid scenario:\n  simulation.record: [] names no variable: name at least one to "
                                 "record (or leave record out to record every one); a run records "
                                 f"{', '.join(recordable_variables())}")


def test_a_recorded_variable_the_scenario_does_not_give_is_warned_of():
    """record = ['wind_speed'] without wind recorded nothing, and said nothing."""
    from wingwatch.scenario import UnusedSettingWarning

    scenario = parse_scenario({"simulation": {"duration": 1.0, "record": ["wind_speed"]}})
    with pytest.warns(UnusedSettingWarning) as caught:
        simulation = scenario.build()
    assert simulation.recorded_channels() == {}
    assert [str(w.message) for w in caught if w.category is UnusedSettingWarning] == [
        "simulation.record: wind_speed (recorded only with a wind model ([disturbances.wind], enabled)) is not "
        "recorded by this scenario: the run records no trajectory variable at all, and its metrics and figures are "
        "skipped"]
    partly = parse_scenario({"simulation": {"duration": 1.0, "record": ["f_hat", "wind_speed", "f_equivalent"]}})
    with pytest.warns(UnusedSettingWarning, match=r"^simulation\.record: wind_speed \(recorded only with a wind "
                      r"model .*\), f_equivalent \(recorded only where an actuator failure .*\) are not recorded "
                      r"by this scenario$"):
        assert list(partly.build().recorded_channels()) == ["f_hat"]


def test_a_changed_scenario_s_text_names_in_its_header_the_settings_changed_since_its_file():
    """It said 'with the settings changed since (wingwatch run --seed, say)' though it knew the change: a seed
    changed twice is named once, with its last value; a table by its name; a change back to the file's value
    keeps the file's text."""
    scenario = load_scenario("paper_wind")
    changed = scenario.with_overrides(seed=7).with_overrides(seed=8, estimator={"gains": "design"})
    header = [line for line in changed.to_toml().splitlines() if line.startswith("#")]
    assert header[1] == "# based on built-in scenario paper_wind, with seed = 8, [estimator] changed since"
    assert scenario.with_overrides(seed=scenario.seed).stored_text() == scenario.source_text


#: Recorded variables that carry no unit in a shipped scenario, and why (docs/math.md, "Units of the results").
_WITHOUT_UNITS = {
    "y": "the paper's y = C x adds positions (m) to the heading (rad): no unit",
    "residual": "y - C x_hat, in the units of y: none",
    "health": "a status (flag_values, flag_meanings), not a quantity",
}
#: The same for the fault channel of the paper's F (not B): the paper gives f no unit.
_PAPER_FAULT_WITHOUT_UNITS = {"f", "f_hat"}


@pytest.mark.parametrize("name", sorted(BUILTIN_SCENARIOS))
def test_every_recorded_variable_of_a_shipped_scenario_has_its_units(name):
    """A unit for each channel of every trajectory variable (``units``, or for mixed ones a ``comment`` naming
    the units coordinate, each entry of which is then given), bar the documented exceptions, whose ``comment``
    says they are in model units (f, y had nothing): a MATLAB reader's ``ncreadatt(f, 'u', 'units')`` fails on a
    variable without one (multi_fault gave none for x, u, d)."""
    from wingwatch.presets import paper_model

    scenario = load_scenario(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # faults after the 2 s: units do not depend on them
        ds = scenario.with_overrides(simulation={"duration": 2.0}).build().run()
    exempt = set(_WITHOUT_UNITS)
    if np.array_equal(scenario.build_model().F, paper_model().F):
        exempt |= _PAPER_FAULT_WITHOUT_UNITS
    missing = []
    for variable, values in ds.data_vars.items():
        if not {"time", "health_time"} & set(values.dims):
            continue
        if variable in exempt:  # said in the file too: y's, f's comment (as the campaign's metrics of such an f)
            assert variable == "health" or values.attrs["comment"].startswith("in model units: the model gives its "),\
                variable
            continue
        channel = next((dim for dim in values.dims if f"{dim}_units" in ds.coords), None)
        if values.attrs.get("units"):
            continue
        if "comment" in values.attrs and channel and all(ds[f"{channel}_units"].values):
            assert f"{channel}_units" in values.attrs["comment"]
            continue
        missing.append(variable)
    assert missing == [], f"{name}: no units for {missing}"
    assert {"x", "u", "d", "f", "f_hat"} <= set(ds.data_vars)


@pytest.mark.parametrize("name", BUILTIN_SCENARIOS)
def test_every_shipped_scenario_s_slots_are_flyable_in_its_strongest_wind(name):
    """The shipped flights are our choices (the paper prints no geometry): none may ask a UAV for an airspeed
    outside its limits round a turn, in the strongest steady wind its wind model can blow (TurnSpeedWarning)."""
    from wingwatch.flight.config import TurnSpeedWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TurnSpeedWarning)
        load_scenario(name).build()
    assert [str(w.message) for w in caught if issubclass(w.category, TurnSpeedWarning)] == []


def test_a_table_given_to_with_overrides_replaces_the_scenario_s_and_the_documented_idiom_changes_one_setting():
    """with_overrides(simulation={...}) replaces the whole table (paper_no_wind's record_dt = 0.01 falls back to the
    default 0.1 s); the docstring's idiom, the table's model_dump with one setting changed, keeps the others."""
    scenario = load_scenario("paper_no_wind")
    assert (scenario.simulation.dt, scenario.simulation.record_dt) == (0.01, 0.01)
    replaced = scenario.with_overrides(simulation={"duration": 2.0}).simulation
    kept = scenario.with_overrides(simulation=scenario.simulation.model_dump() | {"duration": 2.0}).simulation
    assert (replaced.duration, replaced.record_dt) == (2.0, 0.1)
    assert kept.model_dump() == scenario.simulation.model_dump() | {"duration": 2.0}


def test_a_campaign_file_given_as_a_scenario_and_the_reverse_are_told_so_in_one_line(tmp_path):
    """Each key of the other kind of file was an unknown key, with the whole key list each time (6-11 lines)."""
    from wingwatch.campaign import load_campaign
    from wingwatch.scenario import builtin_scenario_path

    campaign = tmp_path / "mc.toml"
    campaign.write_text('name = "mc"\nscenario = "paper_wind"\nruns = 8\n[[sweep]]\npath = "seed"\nvalues = [1, 2]\n')
    with pytest.raises(ScenarioError) as caught:
        load_scenario(campaign)
    assert str(caught.value) == (f"{campaign}: this is a campaign file (its scenario = 'paper_wind' names the base "
                                 "scenario), not a scenario: check it with 'wingwatch campaign check', run it with "
                                 "'wingwatch campaign run'")
    with pytest.raises(ScenarioError) as caught:
        load_campaign(builtin_scenario_path("paper_wind"))
    assert "\n" not in str(caught.value)
    assert str(caught.value).endswith(
        "paper_wind.toml: this is a scenario file ([control], [disturbances], [estimator], ...; no 'scenario' key "
        "naming a base scenario), not a campaign: check it with 'wingwatch check', run it with 'wingwatch run'; a "
        "campaign file names it as scenario = \"FILE\"")
    runs_only = tmp_path / "runs.toml"
    runs_only.write_text("runs = 5\n")  # neither kind's: the campaign's own message
    with pytest.raises(ScenarioError, match=r"invalid campaign:\n  scenario: Field required"):
        load_campaign(runs_only)


def test_a_table_s_key_at_the_top_level_and_an_array_of_tables_in_single_brackets_are_told_where_they_go():
    with pytest.raises(ScenarioError) as caught:
        parse_scenario({"runs": 5, "amplitude": 1.0, "simulation": {"duration": 20.0}})
    message = str(caught.value)
    assert message.startswith("invalid scenario:\n  runs: unknown key 'runs'; keys are name, description, seed, ")
    assert message.count("\n") == 2 and message.split("\n")[1].endswith(
        "(a key of [simulation]: write it under that table)")
    assert message.split("\n")[2].endswith("(a key of [[faults]]: write it under that table)")
    with pytest.raises(ScenarioError) as caught:  # [faults] with one bracket: a table where an array is due
        parse_scenario(tomllib.loads('[faults]\nagent = 1\nkind = "step"\namplitude = 1.0\n'))
    assert str(caught.value) == ("invalid scenario:\n  faults: an array of tables: write each entry under its own "
                                 "[[faults]] (two brackets), not [faults]")
    with pytest.raises(ScenarioError, match=r"unknown key 'nonsense'; keys are [^(]*$"):  # no table has it: no note
        parse_scenario({"nonsense": 1})
