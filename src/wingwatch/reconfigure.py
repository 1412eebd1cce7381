"""The formation's graph as UAVs leave it, kept in the original numbering.

The simulator keeps one lane per UAV for the whole run, so it needs the graph
in the original numbering, with the departed UAVs isolated. Users and the
paper (eq. 21) want the re-indexed graph of the UAVs still in the formation.
:class:`FormationGraph` holds both views and applies
:meth:`Topology.remove_agent` (with its rewiring rule) to the active
sub-graph each time a UAV leaves.

Before a run, :func:`warn_of_planned_graph_changes` says what the planned radio
failures will do to the leader's reach (a UAV cut off by a departure, joined by
its rewiring, cut off while a failure lasts) and which of them never act
(starting once their UAV has left), the same whether the simulation comes
from a scenario file or is built in Python: the run's events say it only once
it happens.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from wingwatch.comms import CommunicationFailure, CommunicationSchedule
from wingwatch.errors import TopologyError, UnusedSettingWarning, WingwatchWarning, caller_stacklevel
from wingwatch.formatting import LISTED_LIMIT, listed
from wingwatch.topology import CutOffWarning, RewireRule, Topology, not_reached_text

__all__ = ["FormationGraph", "CutOffByDepartureWarning", "JoinedByRewiringWarning", "CutOffByRadioFailureWarning",
           "ScheduleTerms", "PYTHON_TERMS", "planned_departures", "warn_of_planned_graph_changes"]


class CutOffByDepartureWarning(CutOffWarning):
    """A planned departure (a permanent radio failure) leaves UAVs that the leader's information no longer reaches.

    It names the UAVs the departure cuts off alone: those the starting graph leaves without the leader's
    information are named by the :class:`~wingwatch.topology.CutOffAtStartWarning`, and not blamed on the
    departure.
    """


class JoinedByRewiringWarning(WingwatchWarning):
    """A planned departure's rewiring links UAVs the starting graph leaves without the leader's information
    (:class:`~wingwatch.topology.CutOffAtStartWarning`) to the formation: from then on they receive it.

    The rule (``lowest_follower``, ``leader``) links every group the leader does not reach after the departure,
    one cut off from the start included (docs/math.md, Graph), and their estimators then run on the new graph,
    coupled to the UAVs they now hear.
    """


class CutOffByRadioFailureWarning(CutOffWarning):
    """A radio failure that does not leave the formation (a time window, or ``leave = false``) leaves UAVs that
    the leader's information does not reach while it lasts (no rewiring: the UAV stays in the formation)."""



@dataclass(frozen=True)
class ScheduleTerms:
    """How the warnings of :func:`warn_of_planned_graph_changes` name what the user gave: the list of radio
    failures (``communication_failures`` in a scenario file, a Simulation's ``communication``), the rewiring
    rule's setting and the starting graph's."""

    failures: str
    rewire: str
    graph: str

    def failure(self, k: int) -> str:
        """The name of radio failure ``k``: ``communication_failures[0]``."""
        return f"{self.failures}[{k}]"


#: The terms of a :class:`~wingwatch.simulate.Simulation` built in Python (its arguments).
PYTHON_TERMS = ScheduleTerms("communication", "rewire", "the starting topology")


class FormationGraph:
    """The graph of the UAVs that are still in the formation.

    Parameters
    ----------
    nominal : Topology
        The graph at the start, in the original numbering.
    rewire : str or callable
        The rule for links that replace those of a leaving UAV
        (see :meth:`Topology.remove_agent`).
    """

    #: Most links or UAVs :meth:`describe` names; the rest are counted ("and 12 more").
    DESCRIBE_LIMIT = LISTED_LIMIT

    def __init__(self, nominal: Topology, rewire: RewireRule = "lowest_follower") -> None:
        self.nominal = nominal
        self.rewire = rewire
        self.active = list(range(nominal.n_agents))
        self.current = nominal  # re-indexed graph of the active agents
        self.removed_links: list[str] = []  # the links the last departure took away, by label
        self.added_links: list[str] = []  # the links it added in their place, by label (both ways)
        self.cut_off: list[str] = []  # the UAVs the last departure left without the leader's information
        self.joined: list[str] = []  # the UAVs without it before the last departure that its new links reach
        self._cut_off_at_start: set[str] | None = None  # cut_off_at_start, once asked for

    @property
    def departed(self) -> list[int]:
        """Original indices of the UAVs that have left."""
        return [k for k in range(self.nominal.n_agents) if k not in self.active]

    def remove(self, agent: int) -> list[tuple[int, int]]:
        """Remove the UAV with original index ``agent``; return the new links (original numbering).

        Stores what changed, by label: the links removed and added, the UAVs
        the departure left without the leader's information (:attr:`cut_off`)
        and those the leader did not reach before that its new links reach
        (:attr:`joined`).

        The rewiring reads :attr:`current`, which has the departures but none of the radio failures (the
        simulator removes their links only from the graph it estimates on), so no link added for good
        depends on a failure that ends (:meth:`Topology.remove_agent`).
        """
        if agent not in self.active:
            raise TopologyError(f"agent {self.nominal.labels[agent]} has already left the formation")
        position = self.active.index(agent)
        self.removed_links = self._links_of(position)
        before = self._unreached()
        self.current, added = self.current.remove_agent(position, self.rewire)
        self.active.pop(position)
        after = self._unreached()
        self.cut_off = [label for label in self.current.labels if label in after - before]
        self.joined = [label for label in self.current.labels if label in before - after]
        new = [(self.active[i], self.active[j]) for i, j in added]
        self.added_links = [f"{self.nominal.labels[i]}-{self.nominal.labels[j]}" for i, j in new]
        return new

    def _unreached(self) -> set[str]:
        """Labels of the UAVs in :attr:`current` that the leader's information does not reach."""
        return {self.current.labels[k] for k in self.current.unreachable_from_leader()}

    @property
    def cut_off_at_start(self) -> set[str]:
        """Labels of the UAVs the starting graph leaves without the leader's information."""
        if self._cut_off_at_start is None:
            self._cut_off_at_start = {self.nominal.labels[k] for k in self.nominal.unreachable_from_leader()}
        return self._cut_off_at_start

    def full(self) -> Topology:
        """The graph in the original numbering; departed UAVs have no links."""
        n = self.nominal.n_agents
        index = np.array(self.active)
        gamma = self.current.adjacency_sparse.tocoo()
        full = sp.csr_array((gamma.data, (index[gamma.row], index[gamma.col])), shape=(n, n))
        return Topology(full, directed=self.current.directed, pinning=self.nominal.pinning,
                        labels=self.nominal.labels)

    def _links_of(self, position: int) -> list[str]:
        """The links of the active agent at ``position``, by label: ``a-b`` both ways, ``a->b`` b receives a only."""
        gamma = self.current.adjacency_sparse
        hears = set(sp.csr_array(gamma[[position], :]).indices.tolist()) - {position}  # it receives these
        heard = set(sp.csc_array(gamma[:, [position]]).indices.tolist()) - {position}  # these receive it
        labels = self.current.labels
        me = labels[position]
        return [f"{me}-{labels[k]}" if k in hears and k in heard else
                f"{labels[k]}->{me}" if k in hears else f"{me}->{labels[k]}" for k in sorted(hears | heard)]

    def describe(self) -> str:
        """The last change, as one short line: the links the departure added and removed, and the UAVs that remain.

        The new links (:attr:`added_links`, ``new links: F3-F1; ...``, "none"
        where the others stay connected) come first, then the removed ones
        (:attr:`removed_links`), both stored by :meth:`remove`, then the UAVs
        the leader did not reach before the departure that the new links join
        to it (:attr:`joined`, ``the leader's information now reaches F4, F5
        (cut off from the start)``: the rule links every group the leader does
        not reach, not only those the departure cut off). At most
        :attr:`DESCRIBE_LIMIT` links of each kind and UAVs are named, so that the
        line stays short in a large formation (the whole matrix, 20,000
        characters at 100 UAVs, made every event row as wide); ``a-b`` is a
        link both ways, ``a->b`` one that only b receives. New links are
        always both ways, on a directed graph too (:meth:`Topology.remove_agent`).
        The graph itself is :attr:`current` (re-indexed) or :meth:`full`
        (original numbering).
        """
        n = len(self.active)
        remain = f"{n} UAV{'s' if n != 1 else ''} remain{'s' if n == 1 else ''}"
        if n <= self.DESCRIBE_LIMIT:
            remain += f": {', '.join(self.current.labels)}"
        if not self.departed:
            return f"no UAV has left; {remain}"
        joined = f"the leader's information now reaches {self.joined_text()}; " if self.joined else ""
        return (f"new links: {listed(self.added_links, self.DESCRIBE_LIMIT) or 'none'}; "
                f"removed links: {listed(self.removed_links, self.DESCRIBE_LIMIT) or 'none'}; "
                f"{joined}{remain}")

    def joined_text(self) -> str:
        """"F4, F5 (cut off from the start)": :attr:`joined`, the first :attr:`DESCRIBE_LIMIT` named, and since
        when the leader's information had not reached them (from the start, or before this departure: a
        callable rule may leave groups cut off); "" when the last departure joined no one."""
        if not self.joined:
            return ""
        since = "from the start" if set(self.joined) <= self.cut_off_at_start else "before this departure"
        return f"{listed(self.joined, self.DESCRIBE_LIMIT)} (cut off {since})"



def planned_departures(failures: dict[int, CommunicationFailure]) -> dict[int, tuple[float, int]]:
    """The departures the simulator applies: agent -> (time, entry) of each UAV's first failure that makes it
    leave (by start time, then entry: of two at the same time, the first given).

    ``failures``: radio failures by their entry (index in the list given), agents given by index. A later
    failure of a UAV that has left never acts: its radio is shut down.
    """
    departures: dict[int, tuple[float, int]] = {}
    for k, failure in sorted(failures.items(), key=lambda item: (item[1].start, item[0])):
        if failure.leaves_formation and failure.agent not in departures:
            departures[failure.agent] = (failure.start, k)
    return departures


def warn_of_planned_graph_changes(failures: dict[int, CommunicationFailure], topology: Topology, rewire: RewireRule,
                                  terms: ScheduleTerms = PYTHON_TERMS) -> None:
    """Warn, before the run, of what the planned radio ``failures`` do to the leader's reach: each departure
    after which it no longer reaches some UAVs (:class:`CutOffByDepartureWarning`) or reaches UAVs it did not
    reach before (:class:`JoinedByRewiringWarning`), and each failure that does not leave and cuts UAVs off
    while it lasts (:class:`CutOffByRadioFailureWarning`); first, of each failure that starts once its UAV has
    left, which never acts (:class:`~wingwatch.errors.UnusedSettingWarning`).

    The one check of both a scenario's build and a Simulation built in Python, each naming what its user gave
    (``terms``). ``failures``: by entry, agents given by index (the switched-on entries of a scenario).
    """
    departures = planned_departures(failures)
    _warn_of_failures_after_departure(failures, departures, topology, terms)
    _warn_of_departures_that_change_the_leader_s_reach(departures, topology, rewire, terms)
    _warn_of_radio_windows_that_cut_off(failures, departures, topology, rewire, terms)


def _warn_of_failures_after_departure(failures: dict[int, CommunicationFailure],
                                      departures: dict[int, tuple[float, int]], topology: Topology,
                                      terms: ScheduleTerms) -> None:
    """Warn (:class:`~wingwatch.errors.UnusedSettingWarning`) of each radio failure that starts once its UAV has
    left the formation.

    ``failures``: by entry; ``departures``: agent -> (time, entry) (:func:`planned_departures`). A UAV leaves at
    the start of its first failure that makes it leave (of two at the same time, the first given); a later
    failure of its radio, shut down by then, never acts (the run drops it without an event).
    """
    for k, failure in sorted(failures.items(), key=lambda item: (item[1].start, item[0])):
        left, j = departures.get(failure.agent, (math.inf, k))
        if (failure.start, k) > (left, j):
            label = topology.labels[failure.agent]
            warnings.warn(f"{terms.failure(k)} ({label}'s {failure.kind} from {failure.start:g} s) is not used: "
                          f"{label} has left the formation at {left:g} s ({terms.failure(j)}), so its radio is shut "
                          "down and the failure never acts", UnusedSettingWarning, stacklevel=caller_stacklevel())


def _rule_text(rewire: RewireRule) -> str:
    """``'leader'``, or a callable rule's name."""
    return repr(rewire) if isinstance(rewire, str) else getattr(rewire, "__name__", repr(rewire))


def _warn_of_departures_that_change_the_leader_s_reach(departures: dict[int, tuple[float, int]], topology: Topology,
                                                       rewire: RewireRule, terms: ScheduleTerms) -> None:
    """Warn of each planned departure after which the leader's information no longer reaches some UAVs
    (:class:`CutOffByDepartureWarning`), or reaches UAVs it did not reach before (:class:`JoinedByRewiringWarning`:
    the rewiring linked a group cut off from the start).

    ``departures``: agent -> (time, entry) of its departure
    (:func:`planned_departures`). The graph after each is the simulator's:
    :class:`FormationGraph` with the ``rewire`` rule, the departures applied
    in time order. A UAV the leader did not reach before a departure (from
    the start: the :class:`~wingwatch.topology.CutOffAtStartWarning` names
    it) is not said to be cut off by it. The run says the same in its
    events, only once the UAV has left.
    """
    if not departures:
        return
    graph = FormationGraph(topology, rewire)
    for agent, (time, k) in _in_time_order(departures):
        graph.remove(agent)
        leaves = (f"{terms.failure(k)}: {topology.labels[agent]} leaves the formation at {time:g} s and, "
                  f"with {terms.rewire} = {_rule_text(rewire)}")
        if graph.cut_off:
            warnings.warn(f"{leaves}, {not_reached_text(graph.cut_off)} from then on: the estimates there go on "
                          f"from each UAV's own outputs alone ({terms.rewire.rsplit('.', 1)[-1]} = 'lowest_follower' "
                          "or 'leader' links them again)", CutOffByDepartureWarning, stacklevel=caller_stacklevel())
        if graph.joined:
            warnings.warn(f"{leaves}, the new links ({listed(graph.added_links)}) also join "
                          f"{graph.joined_text()} to the formation: from then on the leader's information reaches "
                          "them, and their estimators use the outputs of the UAVs they hear on the new graph (link "
                          f"them in {terms.graph} to have them in the formation from the start)",
                          JoinedByRewiringWarning, stacklevel=caller_stacklevel())


def _in_time_order(departures: dict[int, tuple[float, int]]) -> list[tuple[int, tuple[float, int]]]:
    """The departures (agent -> (time, entry)) in the order the simulator applies them: by time, then entry."""
    return sorted(departures.items(), key=lambda item: item[1])


def _warn_of_radio_windows_that_cut_off(failures: dict[int, CommunicationFailure],
                                       departures: dict[int, tuple[float, int]], topology: Topology,
                                       rewire: RewireRule, terms: ScheduleTerms) -> None:
    """Warn (:class:`CutOffByRadioFailureWarning`) of each radio failure that does not leave the formation (a
    window, or ``leave = false``) and, while it lasts, leaves other UAVs the leader's information does not
    reach that it would reach without that failure.

    ``failures``: by entry; ``departures``: agent -> (time, entry) (:func:`planned_departures`). The graph at
    each instant the failure is in force at which the graph changes is the simulator's: the departures until
    then applied by :class:`FormationGraph` (``rewire``), then the links every failure in force removes
    (:meth:`~wingwatch.comms.CommunicationSchedule.topology_at`). The run says the same in its events, only
    once the failure has started.
    """
    staying = {k: failure for k, failure in failures.items() if not failure.leaves_formation}
    if not staying:
        return
    every = list(failures.values())
    changes = sorted({t for failure in every for t in failure.event_times()})
    for k, failure in sorted(staying.items(), key=lambda item: (item[1].start, item[0])):
        others = [other for j, other in failures.items() if j != k]
        cut, since, until = [], None, failure.end
        for t in (t for t in changes if failure.active(t)):
            graph = FormationGraph(topology, rewire)
            for agent, _ in itertools.takewhile(lambda item: item[1][0] <= t, _in_time_order(departures)):
                graph.remove(agent)
            full, left = graph.full(), set(graph.departed)  # departed UAVs have no links: not cut off, gone
            now = [] if failure.agent in left else sorted(  # a departed UAV's radio is shut down
                set(CommunicationSchedule(full, every).topology_at(t).unreachable_from_leader())
                - set(CommunicationSchedule(full, others).topology_at(t).unreachable_from_leader()) - left
                - {failure.agent})  # that its own receiver hears nothing is the failure itself, not a cut
            if now and since is None:
                cut, since = now, t
            elif not now and since is not None:
                until = t
                break
        if since is None:
            continue
        label = topology.labels[failure.agent]
        window = f"from {failure.start:g} s" + (" on" if failure.permanent else f" to {failure.end:g} s")
        lasting = f"from {since:g} s on" if math.isinf(until) else f"from {since:g} s to {until:g} s"
        warnings.warn(f"{terms.failure(k)}: {label}'s {failure.kind} failure {window} (the UAV stays "
                      f"in the formation): {not_reached_text([topology.labels[agent] for agent in cut])} "
                      f"{lasting}, and the estimates there go on from each UAV's own outputs alone (a failure "
                      "that does not leave is not rewired around)", CutOffByRadioFailureWarning,
                      stacklevel=caller_stacklevel())
