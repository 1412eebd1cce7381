"""A results file carries the model, gains and starting graph of its run: enough to rebuild and re-run it."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
import xarray as xr

from wingwatch.errors import SimulationError
from wingwatch.estimator import EstimatorGains, IntermediateEstimator
from wingwatch.model import LinearModel
from wingwatch.presets import paper_gains, paper_model
from wingwatch.provenance import (SETUP_VARIABLES, gains_from_results, model_from_results, setup_variables,
                                  topology_from_results)
from wingwatch.results import load_results, write_results
from wingwatch.scenario import load_scenario
from wingwatch.topology import Topology


def _unrounded_gains() -> EstimatorGains:
    """The printed gains of eq. 30 off in their last digits, as a design on another machine gives them: a file
    that rounded them (to float32, or to the digits a scenario prints) would not hold these."""
    gains = paper_gains()
    rng = np.random.default_rng(7)
    return dataclasses.replace(gains, **{name: getattr(gains, name) * (1 + 1e-11 * rng.standard_normal(
        getattr(gains, name).shape)) for name in ("K1", "K2", "K3", "K4")}, mu=1.2 + 1e-13)


def _simulation(gains: EstimatorGains):
    """Twelve seconds of paper_no_wind (F1's fault from 10 s) without flight, with ``gains``."""
    sim = load_scenario("paper_no_wind").with_overrides(simulation={"duration": 12.0}, control={"source": "zero"},
                                                        flight=None).build()
    return dataclasses.replace(sim, estimator=IntermediateEstimator(sim.estimator.model, gains))


def _run(sim) -> xr.Dataset:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # faults after the end of the run: not the point here
        return sim.run()


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A simulation and its results as read back from a file."""
    sim = _simulation(_unrounded_gains())
    path = write_results(_run(sim), tmp_path_factory.mktemp("provenance") / "results.nc")
    return sim, load_results(path)


def test_the_file_s_variables_build_the_model_gains_and_graph_of_the_run_exactly(written):
    sim, back = written
    model, gains, topology = sim.estimator.model, sim.estimator.gains, sim.topology
    rebuilt = LinearModel(back["A"].values, back["B"].values, back["C"].values, E=back["E"].values,
                          F=back["F"].values)
    for name in "ABCEF":
        assert np.array_equal(getattr(rebuilt, name), getattr(model, name)), name
    for name in ("K1", "K2", "K3", "K4", "rho1", "rho2", "mu"):
        assert np.array_equal(back[name].values, getattr(gains, name)), name
    assert back["K1"].dims == ("state", "output") and back["K3"].dims == ("fault", "output")
    assert back["A"].dims == ("state", "state_from") and back["F"].dims == ("state", "fault")
    labels = back["agent"].values.tolist()
    dense = np.zeros((len(labels), len(labels)))
    for receiver, sender, weight in zip(back["edge_receiver"].values, back["edge_sender"].values,
                                        back["edge_weight"].values):
        dense[labels.index(receiver), labels.index(sender)] = weight
    assert np.array_equal(dense, topology.adjacency)
    assert np.array_equal(back["pinning"].values, topology.pinning)
    assert back["edge_weight"].attrs["directed"] == 0


def test_the_readers_rebuild_equal_objects(written):
    sim, back = written
    model, gains, topology = sim.estimator.model, sim.estimator.gains, sim.topology
    rebuilt = model_from_results(back)
    for field in dataclasses.fields(LinearModel):
        assert np.array_equal(getattr(rebuilt, field.name), getattr(model, field.name)), field.name
    read = gains_from_results(back)
    for field in dataclasses.fields(EstimatorGains):
        assert np.array_equal(getattr(read, field.name), getattr(gains, field.name)), field.name
    graph = topology_from_results(back)
    assert graph.signature() == topology.signature() and np.array_equal(graph.pinning, topology.pinning)
    # and == says so, as for any equal objects (it raised on the arrays: "truth value ... is ambiguous")
    assert rebuilt == model and read == gains and IntermediateEstimator(rebuilt, read) == sim.estimator
    assert rebuilt != dataclasses.replace(model, state_units=()) and read != dataclasses.replace(gains, rho2=0.0)


def test_a_run_rebuilt_from_its_file_gives_the_same_estimates_bit_for_bit(written):
    sim, back = written
    estimator = IntermediateEstimator(model_from_results(back), gains_from_results(back))
    again = dataclasses.replace(sim, estimator=estimator, topology=topology_from_results(back))
    f_hat = _run(again)["f_hat"].values
    assert np.abs(back["f_hat"].sel(agent="F1").values).max() > 0.1  # the fault acts: estimates worth comparing
    assert np.array_equal(f_hat, back["f_hat"].values)
    printed = _run(_simulation(paper_gains()))["f_hat"].values  # the gains of the scenario's text
    assert not np.array_equal(printed, back["f_hat"].values)  # so that the file's gains are what makes them equal


def test_a_directed_weighted_graph_is_one_edge_per_nonzero_receiver_first():
    """Topology's convention: Gamma[i, j] > 0 when i receives j's information; (1, 0): F1 hears the leader."""
    topology = Topology(np.array([[0.0, 0.0, 0.0], [2.5, 0.0, 0.0], [0.0, 0.5, 0.0]]), directed=True,
                        pinning=[1.0, 0.0, 0.25], labels=["lead", "a", "b"])
    variables = setup_variables(paper_model(), paper_gains(), topology)
    assert variables["edge_receiver"].values.tolist() == ["a", "b"]
    assert variables["edge_sender"].values.tolist() == ["lead", "a"]
    assert variables["edge_weight"].values.tolist() == [2.5, 0.5] and variables["edge_weight"].attrs["directed"] == 1
    ds = xr.Dataset(variables, coords={"agent": list(topology.labels)})
    graph = topology_from_results(ds)
    assert graph.directed and graph.labels == ("lead", "a", "b")
    assert np.array_equal(graph.adjacency, topology.adjacency) and np.array_equal(graph.pinning, [1.0, 0.0, 0.25])


def test_a_graph_without_edges_survives_a_file(tmp_path):
    topology = Topology(np.zeros((1, 1)))
    ds = xr.Dataset(setup_variables(paper_model(), paper_gains(), topology), coords={"agent": ["L"]})
    back = load_results(write_results(ds, tmp_path / "one.nc"))
    assert back.sizes["edge"] == 0 and topology_from_results(back).adjacency.tolist() == [[0.0]]


def test_results_whose_agents_were_selected_cannot_rebuild_another_graph(written):
    _, back = written
    with pytest.raises(SimulationError, match=r"edge_receiver names agent\(s\) F2, F3 that the results' agent "
                                              r"coordinate \(L, F1\) lacks"):
        topology_from_results(back.sel(agent=["L", "F1"]))


def test_a_file_of_earlier_versions_is_told_what_it_lacks(written):
    _, back = written
    with pytest.raises(SimulationError, match=r"the results lack K1, K2, K3, K4, rho1, rho2, mu: files written "
                                              "before"):
        gains_from_results(back.drop_vars(["K1", "K2", "K3", "K4", "rho1", "rho2", "mu"]))
    with pytest.raises(SimulationError, match=r"the results lack edge_weight"):
        topology_from_results(back.drop_vars("edge_weight"))
    assert set(SETUP_VARIABLES) <= set(back.variables)


def test_a_batch_of_runs_records_the_set_up_once_not_per_run():
    sim = _simulation(paper_gains())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = sim.run(2)
    assert ds.sizes["run"] == 2
    for name in SETUP_VARIABLES:
        assert "run" not in ds[name].dims and "time" not in ds[name].dims, name
