"""Communication failures change the documented adjacency entries."""

import math
import re
from dataclasses import dataclass

import numpy as np
import pytest

from _doc_examples import run_example
from wingwatch.comms import CommunicationFailure, CommunicationSchedule
from wingwatch.errors import ConfigurationError, ScenarioError
from wingwatch.presets import paper_estimator
from wingwatch.signals import DisturbanceModel, FaultSchedule
from wingwatch.simulate import Simulation
from wingwatch.supervision import Supervisor
from wingwatch.topology import Topology


def test_transmitter_and_receiver_failures_change_different_entries():
    nominal = Topology.paper_both_way()
    gamma = nominal.adjacency
    tx = CommunicationSchedule(nominal, [CommunicationFailure(2, "transmitter", 5.0)]).topology_at(6.0).adjacency
    rx = CommunicationSchedule(nominal, [CommunicationFailure(2, "receiver", 5.0)]).topology_at(6.0).adjacency
    # transmitter: nobody receives F2 -> column 2 zero, row 2 intact
    assert np.all(tx[:, 2] == 0) and np.array_equal(tx[2], gamma[2])
    # receiver: F2 receives nobody -> row 2 zero, column 2 intact
    assert np.all(rx[2] == 0) and np.array_equal(rx[:, 2], gamma[:, 2])
    changed_tx = set(zip(*np.nonzero(tx != gamma)))
    changed_rx = set(zip(*np.nonzero(rx != gamma)))
    assert changed_tx and changed_rx and not changed_tx & changed_rx
    both = CommunicationSchedule(nominal, [CommunicationFailure(2, "transceiver", 5.0)]).topology_at(6.0).adjacency
    assert set(zip(*np.nonzero(both != gamma))) == changed_tx | changed_rx


def test_one_sided_failure_makes_a_directed_laplacian_with_zero_row_sums():
    topo = CommunicationSchedule(Topology.paper_both_way(),
                                 [CommunicationFailure(1, "transmitter", 0.0)]).topology_at(0.0)
    assert topo.directed
    L = topo.laplacian()
    assert np.allclose(L.sum(axis=1), 0)
    assert L[0, 1] == 0 and L[1, 0] == -1  # L no longer hears F1; F1 still hears L


def test_temporary_failure_window():
    failure = CommunicationFailure(3, "transceiver", 10.0, 20.0)
    schedule = CommunicationSchedule(Topology.paper_both_way(), [failure])
    assert schedule.event_times() == [10.0, 20.0]
    assert schedule.topology_at(9.99) is schedule.nominal
    assert schedule.topology_at(10.0).adjacency[3].sum() == 0
    assert schedule.topology_at(20.0) is schedule.nominal
    assert not failure.permanent and CommunicationFailure(3, "receiver", 1.0).permanent


@pytest.mark.parametrize("kwargs, message", [
    ({"agent": 1, "kind": "antenna", "start": 0.0}, "transmitter, receiver or transceiver"),
    ({"agent": 1, "kind": "receiver", "start": -1.0}, "start must be a time"),
    ({"agent": 1, "kind": "receiver", "start": 5.0, "end": 4.0}, "must be after its start"),
    ({"agent": 2.0, "kind": "transceiver", "start": 1.0}, r"index \(an integer >= 0\) or label \(a string\), got 2\.0"),
    ({"agent": True, "kind": "transceiver", "start": 1.0},
     r"index \(an integer >= 0\) or label \(a string\), got True"),
    ({"agent": -1, "kind": "receiver", "start": 1.0}, r"index \(an integer >= 0\) or label \(a string\), got -1"),
    ({"agent": 1, "kind": "receiver", "start": "1"}, r"start must be a time >= 0 s, got '1'"),
])
def test_bad_failures(kwargs, message):
    with pytest.raises(ScenarioError, match=message):
        CommunicationFailure(**kwargs)


@pytest.mark.parametrize("leave", ["no", "false", 0, 1, 1.0])
def test_a_leave_that_is_no_bool_is_refused_naming_it(leave):
    """leave="no" made the UAV leave: leaves_formation read bool(leave), and any non-empty text is true."""
    with pytest.raises(ConfigurationError, match=r"^communication failure leave must be True, False or None \(leave "
                                                 rf"when the failure is permanent\), got {re.escape(repr(leave))}$"):
        CommunicationFailure(1, "transceiver", 5.0, 8.0, leave=leave)
    # what leave takes: a bool, numpy's too, or None (the default: leave when permanent)
    assert CommunicationFailure(1, "transceiver", 5.0, 8.0, leave=np.bool_(True)).leaves_formation
    assert not CommunicationFailure(1, "transceiver", 5.0, leave=False).leaves_formation
    assert CommunicationFailure(1, "transceiver", 5.0, leave=None).leaves_formation  # permanent: leaves


def test_failure_on_unknown_agent():
    with pytest.raises(ScenarioError, match="agent 9"):
        CommunicationSchedule(Topology.paper_both_way(), [CommunicationFailure(9, "receiver", 0.0, math.inf)])


def test_a_leader_radio_failure_that_would_make_it_leave_is_refused_up_front():
    from wingwatch.scenario import load_scenario, parse_scenario

    with pytest.raises(ScenarioError, match="the leader \\(agent 0\\) cannot leave its own formation"):
        CommunicationFailure(0, "transceiver", 10.0)
    assert not CommunicationFailure(0, "transceiver", 10.0, end=20.0).leaves_formation  # a window is allowed
    assert not CommunicationFailure(0, "receiver", 10.0, leave=False).leaves_formation
    data = load_scenario("comf_follower2").model_dump()
    data["communication_failures"][0]["agent"] = "L"
    with pytest.raises(ScenarioError, match=r"communication_failures\[0\]: the leader"):
        parse_scenario(data).build()


class _LinkLog(Supervisor):
    """A passive supervisor that keeps, at each instant, whether F3 hears anyone (the graph the estimators use)."""

    passive = True

    def reset(self, view):
        self.deaf = {}

    def update(self, t, view):
        indptr, indices, linked = view.links()
        self.deaf[round(t, 6)] = not linked[0, indptr[3]:indptr[4]].any()


def test_the_documented_intermittent_receiver_is_out_at_every_half_period():
    """docs/failures.md's example: an active() of its own was ignored between start and end (the graph was re-read
    there only), so F3 was deaf from 2 to 6 s. Its event_times() now say when it changes."""
    example = run_example("failures.md", "A communication-failure pattern of your own")
    log = _LinkLog()
    sim = Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1), DisturbanceModel(1),
                     duration=8.0, communication=[example["outage"]], supervisors=[log], supervisor_period=0.25)
    ds = sim.run()
    events = [(float(t), str(a), str(k), str(d)) for t, a, k, d in zip(
        ds.event_time.values, ds.event_agent.values, ds.event_kind.values, ds.event_detail.values)]
    outages = [(2.0, 2.5), (3.0, 3.5), (4.0, 4.5), (5.0, 5.5)]
    assert [e for e in events if e[2] == "link_loss"] == [
        (start, "F3", "link_loss", f"receiver failure, until {end:g} s") for start, end in outages]
    assert [e[:3] for e in events if e[2] == "link_restored"] == [(end, "F3", "link_restored") for _, end in outages]
    assert [e[0] for e in events if e[2] == "gains_reverified"] == sorted(sum(outages, ()))
    # an instant sees the graph of the block that ends there (SupervisorView.communication_failed)
    expected = {t: any(start < t <= end for start, end in outages) for t in log.deaf}
    assert log.deaf == expected and sum(expected.values()) == 8
    assert np.isinf(ds.departure_time.values).all()  # a temporary failure: F3 stays


def test_a_failure_that_changes_active_without_its_event_times_is_refused():
    """The graph is re-read only at event_times(): a pattern in active() alone would be ignored."""

    @dataclass(frozen=True)
    class Flicker(CommunicationFailure):
        def active(self, t):
            return self.start <= t < self.end and int(t) % 2 == 0

    with pytest.raises(ScenarioError, match=r"^Flicker overrides CommunicationFailure.active but not event_times"):
        CommunicationSchedule(Topology.paper_both_way(), [Flicker(3, "receiver", 2.0, 6.0)])

    @dataclass(frozen=True)
    class Unlisted(CommunicationFailure):
        def event_times(self):
            return [self.start, math.nan]

    schedule = CommunicationSchedule(Topology.paper_both_way(), [CommunicationFailure(1, "receiver", 1.0),
                                                                 Unlisted(3, "receiver", 2.0, 6.0)])
    with pytest.raises(ScenarioError, match=r"^communication\[1\]: Unlisted.event_times must give finite times >= 0 s, "
                                            r"got \[2\.0, nan\]"):
        schedule.event_times()
