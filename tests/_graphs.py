"""Random communication graphs for property tests."""

from collections.abc import Iterator

import numpy as np

from wingwatch.topology import Topology


def random_topologies(seed: int, trials: int, max_agents: int,
                      edges_per_agent: int) -> Iterator[tuple[np.random.Generator, Topology]]:
    """``trials`` random graphs of 2 to ``max_agents - 1`` agents, undirected and directed in turn.

    Up to ``edges_per_agent`` x N random edges each, so some graphs have
    isolated agents and groups cut off from the leader. Yields the generator
    too, for the test's own draws.
    """
    rng = np.random.default_rng(seed)
    for trial in range(trials):
        n = int(rng.integers(2, max_agents))
        pairs = rng.integers(0, n, size=(int(rng.integers(0, edges_per_agent * n)), 2))
        edges = [tuple(e) for e in pairs if e[0] != e[1]]
        yield rng, Topology.from_edges(n, edges, directed=bool(trial % 2))
