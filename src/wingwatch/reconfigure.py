"""The formation's graph as UAVs leave it, kept in the original numbering.

The simulator keeps one lane per UAV for the whole run, so it needs the graph
in the original numbering, with the departed UAVs isolated. Users and the
paper (eq. 21) want the re-indexed graph of the UAVs still in the formation.
:class:`FormationGraph` holds both views and applies
:meth:`Topology.remove_agent` (with its rewiring rule) to the active
sub-graph each time a UAV leaves.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from wingwatch.errors import TopologyError
from wingwatch.formatting import LISTED_LIMIT, listed
from wingwatch.topology import RewireRule, Topology

__all__ = ["FormationGraph"]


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

