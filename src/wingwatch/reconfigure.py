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

    def __init__(self, nominal: Topology, rewire: RewireRule = "lowest_follower") -> None:
        self.nominal = nominal
        self.rewire = rewire
        self.active = list(range(nominal.n_agents))
        self.current = nominal  # re-indexed graph of the active agents

    @property
    def departed(self) -> list[int]:
        """Original indices of the UAVs that have left."""
        return [k for k in range(self.nominal.n_agents) if k not in self.active]

    def remove(self, agent: int) -> list[tuple[int, int]]:
        """Remove the UAV with original index ``agent``; return the new links (original numbering)."""
        if agent not in self.active:
            raise TopologyError(f"agent {self.nominal.labels[agent]} has already left the formation")
        position = self.active.index(agent)
        self.current, added = self.current.remove_agent(position, self.rewire)
        self.active.pop(position)
        return [(self.active[i], self.active[j]) for i, j in added]

    def full(self) -> Topology:
        """The graph in the original numbering; departed UAVs have no links."""
        n = self.nominal.n_agents
        index = np.array(self.active)
        gamma = self.current.adjacency_sparse.tocoo()
        full = sp.csr_array((gamma.data, (index[gamma.row], index[gamma.col])), shape=(n, n))
        return Topology(full, directed=self.current.directed, pinning=self.nominal.pinning,
                        labels=self.nominal.labels)

    def describe(self) -> str:
        """The re-indexed adjacency matrix with its agent labels, as one line."""
        rows = "; ".join(" ".join(str(int(v)) for v in row) for row in self.current.adjacency)
        return f"Gamma over ({', '.join(self.current.labels)}) = [{rows}]"
