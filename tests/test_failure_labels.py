"""Faults, actuator failures and radio failures given by an agent's label land on the agent of that label.

The graph is networkx's path 0 - 1 - 2 - 3 led by node 2, so that the agents' labels are not their indices:
agent 0 is labelled '2', agent 1 '0', agent 2 '1' and agent 3 '3'. A fault given as the index 1 goes to the
agent labelled '0'; one given as the label '1' to agent 2.
"""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from wingwatch.actuators import ActuatorBank, ActuatorFailure
from wingwatch.comms import CommunicationFailure, CommunicationSchedule
from wingwatch.errors import ScenarioError, TopologyError
from wingwatch.estimator import IntermediateEstimator
from wingwatch.presets import paper_gains, paper_model
from wingwatch.signals import DisturbanceModel, FaultSchedule, Step
from wingwatch.simulate import Simulation
from wingwatch.topology import Topology, agent_indices

PATH = Topology.from_networkx(nx.path_graph(4), leader=2)


def path_simulation(**overrides) -> Simulation:
    settings = dict(estimator=IntermediateEstimator(paper_model(), paper_gains()), topology=PATH,
                    faults=FaultSchedule(4, 1), disturbances=DisturbanceModel(1), duration=2.0, dt=0.01,
                    record_dt=0.1)
    return Simulation(**{**settings, **overrides})


def step_fault(agent) -> FaultSchedule:
    return FaultSchedule(4, 1, {agent: [(0, Step(1.5, onset=0.5))]})


def test_the_graph_s_labels_are_not_its_indices():
    assert PATH.labels == ("2", "0", "1", "3")


@pytest.mark.parametrize("agent, label", [(2, "1"), (1, "0")])
def test_a_fault_given_by_label_lands_on_the_agent_of_that_label_as_by_its_index(agent, label):
    by_index = path_simulation(faults=step_fault(agent)).run()
    by_label = path_simulation(faults=step_fault(label)).run()
    for ds in (by_index, by_label):
        f = ds.f.isel(fault=0).max("time")  # the step's 1.5 on its agent, 0 on the others
        assert f.sel(agent=label).item() == 1.5
        assert f.drop_sel(agent=label).values.tolist() == [0.0] * 3
        assert ds.event_agent.values.tolist() == [label] and ds.event_kind.values.tolist() == ["fault_onset"]
        assert ds.fault_onset.sel(agent=label).item() == 0.5
    np.testing.assert_array_equal(by_label.f_hat.values, by_index.f_hat.values)


def test_a_fault_given_by_label_and_by_index_of_one_agent_adds_up():
    faults = FaultSchedule(4, 1, {"1": [(0, Step(1.0, onset=0.5))], 2: [(0, Step(0.5, onset=1.0))]})
    sim = path_simulation(faults=faults)
    assert list(sim.faults.faults) == [2]
    assert sim.faults.values(np.array([0.0, 0.7, 1.2]))[:, 2, 0].tolist() == [0.0, 1.0, 1.5]


def test_an_actuator_failure_given_by_label_lands_on_the_agent_of_that_label():
    def applied_input(key):
        ds = path_simulation(actuator_failures={key: [ActuatorFailure("hard_over", onset=0.5, value=2.0)]}).run()
        assert ds.fault_onset.isel(fault=0).values.tolist() == [np.inf, np.inf, 0.5, np.inf]
        return ds.u.isel(input=0).max("time")

    by_label, by_index = applied_input("1"), applied_input(2)
    assert by_label.values.tolist() == by_index.values.tolist() == [0.0, 0.0, 2.0, 0.0]  # the stop on agent '1'


def test_a_radio_failure_given_by_label_lands_on_the_agent_of_that_label():
    def run(key):
        return path_simulation(communication=[CommunicationFailure(key, "transceiver", start=1.0)]).run()

    by_label, by_index = run("3"), run(3)
    for ds in (by_label, by_index):
        assert ds.departure_time.values.tolist() == [np.inf, np.inf, np.inf, 1.0]
        assert ds.event_agent.values[ds.event_kind.values == "departure"].tolist() == ["3"]
    np.testing.assert_array_equal(by_label.x_hat.values, by_index.x_hat.values)


def test_a_simulation_holds_the_agents_it_was_given_by_label_as_indices():
    sim = path_simulation(faults=step_fault("1"), communication=[CommunicationFailure("0", "receiver", 1.0, 1.5)],
                          actuator_failures={"3": [ActuatorFailure("floating", onset=1.0)]})
    assert list(sim.faults.faults) == [2] and list(sim.actuator_failures) == [3]
    assert [failure.agent for failure in sim.communication] == [1]
    assert [failure.agent for failure in sim.communication_schedule.failures] == [1]


@pytest.mark.parametrize("overrides, where", [
    (dict(faults=step_fault("F9")), "faults"),
    (dict(actuator_failures={"F9": [ActuatorFailure("floating", onset=1.0)]}), "actuator_failures"),
    (dict(communication=[CommunicationFailure("F9", "receiver", 1.0)]), "communication[0].agent"),
])
def test_an_unknown_label_is_refused_with_the_resolver_s_message(overrides, where):
    with pytest.raises(TopologyError) as resolver:
        agent_indices(["F9"], PATH.labels, where)
    with pytest.raises(ScenarioError) as refused:
        path_simulation(**overrides)
    assert str(refused.value) == str(resolver.value)
    assert "unknown agent 'F9'; agents are 2, 0, 1, 3 (indices 0..3)" in str(refused.value)


def test_a_label_naming_the_leader_of_a_failure_that_leaves_is_refused_naming_the_failure_and_label():
    """PATH's leader is node 2 (label "2", index 0): the error says which failure names it, and by what label."""
    leader = r"agent '2' is the leader \(agent 0\), which cannot leave its own formation"
    with pytest.raises(ScenarioError, match=rf"^communication\[0\]: {leader}"):
        path_simulation(communication=[CommunicationFailure("2", "transceiver", start=1.0)])
    with pytest.raises(ScenarioError, match=rf"^communication\[1\]: {leader}"):
        CommunicationSchedule(PATH, [CommunicationFailure("0", "receiver", 1.0),
                                     CommunicationFailure("2", "receiver", 2.0)])
    window = CommunicationSchedule(PATH, [CommunicationFailure("2", "receiver", 1.0, end=3.0)])  # a window may
    assert window.failures[0].agent == 0 and not window.failures[0].leaves_formation


def test_what_has_no_graph_refuses_agents_given_by_label_saying_so():
    with pytest.raises(ScenarioError, match=r"FaultSchedule names agents by label \('1'\) and has no formation to "
                                            r"find them in: give it to a Simulation"):
        step_fault("1").values(np.array([0.0]))
    with pytest.raises(ScenarioError, match=r"names no adjacency entry until read against a graph"):
        CommunicationFailure("1", "receiver", 1.0).lost_entries(4)
    with pytest.raises(ScenarioError, match=r"names agent '1' by label, and an ActuatorBank has no formation"):
        ActuatorBank({"1": [ActuatorFailure("floating", onset=1.0)]}, 1, 4, 1)


def test_a_communication_schedule_reads_labels_against_its_graph():
    schedule = CommunicationSchedule(PATH, [CommunicationFailure("3", "receiver", 1.0)])
    assert schedule.topology_at(1.0).adjacency[3].tolist() == [0.0] * 4  # agent '3' (index 3) hears nobody
    assert schedule.topology_at(1.0).adjacency[:, 3].sum() == PATH.adjacency[:, 3].sum()  # and is still heard


def test_resolved_keeps_a_schedule_given_by_index_and_refuses_an_agent_of_another_type():
    faults = step_fault(2)
    assert faults.resolved(PATH.labels) is faults
    with pytest.raises(ScenarioError, match=r"fault assigned to agent 1\.0; the formation has 4 agents, numbered 0 "
                                            r"to 3 \(an agent is its index or its label, a string\)"):
        step_fault(1.0)
