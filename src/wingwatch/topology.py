"""Communication graph of the formation (paper eqs. 4-6, 20-21, 28).

Agent 0 is the leader, agents 1..N-1 the followers. The adjacency matrix
Gamma follows eq. 5: ``Gamma[i, j] = 1`` when agent i receives agent j's
information (edge (v_i, v_j)). The Laplacian is eq. 6, ``L = D - Gamma``
with D the diagonal of row sums (in-degrees). For an undirected graph Gamma
is symmetric; for a directed one it need not be, and information flows from
j to i along ``Gamma[i, j]``.

The leader-pinned matrix ``L + G`` (G diagonal, ``g_i > 0`` when agent i
hears the leader's reference directly) is what a leader-tracking design sees;
it is positive definite on an undirected graph exactly when every connected
component contains a pinned agent.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Collection, Literal, Mapping, Sequence, get_args

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from wingwatch.events import FORMATION_AGENT
from wingwatch.errors import TopologyError, WingwatchWarning, caller_stacklevel
from wingwatch.formatting import counted, listed
from wingwatch.values import checked_labels, magnitude_problem

if TYPE_CHECKING:  # networkx is imported where it is used: a tenth of a second of every process's start
    import networkx as nx

__all__ = ["Topology", "RewireRule", "GraphFamily", "GRAPH_FAMILIES", "FAMILY_MINIMUM", "largest_mean_degree",
           "check_rewire", "not_reached_text", "NodeLabelWarning", "CutOffWarning", "CutOffAtStartWarning",
           "agent_index", "agent_indices", "agent_keyed"]


class NodeLabelWarning(WingwatchWarning):
    """A networkx graph's node ``label`` attributes cannot name its agents (one is no string, or two repeat: a
    GraphML file's numeric labels, say): :meth:`Topology.from_networkx` names them ``str(node)`` instead."""

RewireRule = Literal["lowest_follower", "leader", "none"]


class CutOffWarning(WingwatchWarning):
    """Some UAVs do not receive the leader's information (no information path from it reaches them); the parent
    of the warnings that say when: at the start, after a departure, during a radio failure."""


class CutOffAtStartWarning(CutOffWarning):
    """The starting graph leaves UAVs that the leader's information does not reach
    (:meth:`Topology.check_leader_reach`): simulated as they are, their estimators running on the outputs of
    the UAVs they hear (docs/math.md, Graph), until a departure's rewiring links them to the formation (the
    ``reconfiguration`` event then names them, and the simulation, from a scenario or built in Python, warns of
    it before the run: :class:`~wingwatch.reconfigure.JoinedByRewiringWarning`)."""


def not_reached_text(labels: Sequence[str], cut_off_at_start: Collection[str] = ()) -> str:
    """"agents F2, F3 no longer receive the leader's information": the UAVs ``labels`` (the first
    :data:`~wingwatch.formatting.LISTED_LIMIT` named, the rest counted), as a run's events and the scenario
    checks say it (:meth:`Topology.leader_reach_warning`).

    Those of ``labels`` in ``cut_off_at_start`` (labels of the UAVs the starting graph leaves without the leader's
    information) are said apart, as never having received it: what changed the graph since (a departure, a radio
    failure) is not what cut them off.

    Examples
    --------
    >>> not_reached_text(["F3"])
    "agent F3 no longer receives the leader's information"
    >>> not_reached_text(["F3", "F4", "F5"], cut_off_at_start={"F4", "F5"})
    "agent F3 no longer receives the leader's information; agents F4, F5 have not received it from the start"
    >>> not_reached_text(["F4"], cut_off_at_start={"F4"})
    "agent F4 has not received the leader's information from the start"
    """
    lost = [label for label in labels if label not in cut_off_at_start]
    never = [label for label in labels if label in cut_off_at_start]
    parts = [f"{_agents(lost, 'no longer receives', 'no longer receive')} the leader's information"] if lost else []
    if never:
        what = "it" if lost else "the leader's information"
        parts.append(f"{_agents(never, 'has not received', 'have not received')} {what} from the start")
    return "; ".join(parts)


def _agents(labels: Sequence[str], singular: str, plural: str) -> str:
    """"agent F3 <singular>" or "agents F3, F4 <plural>": the subject ``labels`` (:func:`listed`) and its verb."""
    return f"agents {listed(labels)} {plural}" if len(labels) > 1 else f"agent {listed(labels)} {singular}"

#: Generated graphs for any formation size (:meth:`Topology.family`).
GraphFamily = Literal["line", "star", "ring", "complete", "random"]
GRAPH_FAMILIES: tuple[str, ...] = get_args(GraphFamily)
#: The fewest agents a graph of each family has (:meth:`Topology.family`): a ring closes on a third agent.
FAMILY_MINIMUM = {"line": 2, "star": 2, "ring": 3, "complete": 2, "random": 3}

#: Beyond this many agents, spectra are computed by sparse eigensolvers.
DENSE_SPECTRUM_LIMIT = 2000

PINNED_NOT_SIMULATED = (
    "the simulated estimator's distributed term is the paper's zeta2_i = sum_j a_ij (zeta1_i - zeta1_j) "
    "(eq. 10), whose modes are the eigenvalues of L, so a certificate for L + G does not hold for it; "
    "design with pinned = false (the default) to simulate, pinned designs are for analysis "
    "(wingwatch design --pinned)")
"""Why the simulator ignores the pinning gains G, and refuses gains designed for L + G and a graph pinned otherwise
than the default."""


@dataclass(frozen=True, eq=False)
class Topology:
    """A leader-follower communication graph with its Laplacian.

    Parameters
    ----------
    adjacency : array_like or scipy.sparse matrix, shape (N, N)
        0/1 (or non-negative weighted) adjacency Gamma of eq. 5, zero diagonal:
        ``Gamma[i, j] > 0`` when agent i receives agent j's information (row:
        the receiver, as :meth:`from_edges`'s pairs; :meth:`from_networkx`
        builds it from edges pointing the other way, sender -> receiver).
    directed : bool
        If False, ``adjacency`` must be symmetric.
    pinning : array_like, shape (N,), optional
        Leader pinning gains g_i (diagonal of G). Defaults to g = e_0: only the
        leader's own estimator is pinned to its reference.
    labels : sequence of str, optional
        Agent names, unique and non-empty; default ``L, F1, F2, ...`` (the
        paper's names).

    Examples
    --------
    >>> topo = Topology.paper_both_way()
    >>> topo.laplacian().astype(int).tolist()[1]
    [-1, 3, -1, -1]
    >>> topo.laplacian_eigenvalues().round(6).tolist()
    [0.0, 2.0, 4.0, 4.0]
    """

    adjacency_sparse: sp.csr_array
    directed: bool = False
    pinning: np.ndarray | None = None
    labels: tuple[str, ...] = ()

    def __init__(self, adjacency, directed: bool = False, pinning=None,
                 labels: Sequence[str] = ()) -> None:
        if not isinstance(directed, (bool, np.bool_)):
            raise TopologyError(f"directed must be True or False, got {directed!r} (a {type(directed).__name__})")
        gamma = _validated_adjacency(adjacency, directed)
        n = gamma.shape[0]
        object.__setattr__(self, "adjacency_sparse", gamma)
        object.__setattr__(self, "directed", bool(directed))
        if pinning is None:
            pin = np.zeros(n)
            pin[0] = 1.0
        else:
            try:
                pin = None if _is_complex(pinning) else np.array(pinning, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                pin = None
            if pin is None or pin.shape != (n,) or not np.all(np.isfinite(pin)) or np.any(pin < 0):
                raise TopologyError(
                    f"pinning must be {n} finite non-negative gains, got {pinning!r}"
                )
        pin.setflags(write=False)
        object.__setattr__(self, "pinning", pin)
        object.__setattr__(self, "labels", _validated_labels(labels, n))
        object.__setattr__(self, "_spectra", {})  # pinned -> laplacian_eigenvalues: computed once per graph

    def __getstate__(self) -> dict:
        """What a copy sent to another process holds: the graph, not the spectra computed of it."""
        return {name: value for name, value in self.__dict__.items() if name != "_spectra"}

    def __setstate__(self, state: dict) -> None:
        for name, value in state.items():
            object.__setattr__(self, name, value)
        _freeze(self.adjacency_sparse)  # unpickled arrays are writeable again
        self.pinning.setflags(write=False)
        object.__setattr__(self, "_spectra", {})

    def __repr__(self) -> str:
        """The graph in words: its agents, leader, kind and links, each drawn with the direction it carries.

        A directed edge reads ``sender -> receiver`` (the information flow, as
        :meth:`graph` and :meth:`from_networkx` point it; :meth:`from_edges`
        writes it ``(receiver, sender)``), an undirected link ``a - b``; a
        weight other than 1 follows as ``w=...``, and pinning gains other
        than the default g = e_0 close it. The first
        :data:`~wingwatch.formatting.LISTED_LIMIT` agents and links are named,
        the rest counted.

        Examples
        --------
        >>> Topology.from_edges(3, [(1, 0, 2.5), (2, 1)], directed=True)
        Topology(3 agents L, F1, F2; leader L; directed, 2 edges sender -> receiver: L -> F1 w=2.5, F1 -> F2)
        >>> Topology.paper_fig4()
        Topology(4 agents L, F1, F2, F3; leader L; undirected, 4 links: L - F1, L - F2, F1 - F2, F2 - F3)
        """
        kind, links = _link_texts(self)
        pinned = np.flatnonzero(self.pinning != np.eye(1, self.n_agents)[0])
        gains = listed(f"{self.labels[k]} g = {self.pinning[k]:g}" for k in pinned)
        return (f"Topology({counted(self.n_agents, 'agent')} {listed(self.labels)}; leader {self.labels[0]}; {kind}"
                + (f": {listed(links)}" if links else "") + (f"; pinning {gains}" if len(pinned) else "") + ")")

    # construction -----------------------------------------------------
    @classmethod
    def from_edges(cls, n_agents: int, edges: Sequence[tuple[int, int] | tuple[int, int, float]],
                   directed: bool = False, **kwargs) -> "Topology":
        """Build from an edge list; ``(i, j)`` means i receives from j (both ways if undirected).

        The pair is (receiver, sender), the row and column of Gamma (eq. 5):
        the reverse of networkx's edge ``u -> v`` (v receives from u) that
        :meth:`from_networkx` and :meth:`graph` use. An edge may be a triple
        ``(i, j, w)``: receiver, sender and the weight ``Gamma[i, j] = w > 0``
        (1 for a pair). An edge given twice (or both
        ways on an undirected graph) must have the same weight both times.

        Examples
        --------
        >>> Topology.from_edges(3, [(1, 0, 2.5), (2, 1)], directed=True).adjacency.tolist()
        [[0.0, 0.0, 0.0], [2.5, 0.0, 0.0], [0.0, 1.0, 0.0]]
        """
        n_agents = _integer("n_agents", n_agents, 1)
        edges, weights = _edge_weights(edges, n_agents)
        if (loops := np.flatnonzero(edges[:, 0] == edges[:, 1])).size:
            k, agent = int(loops[0]), int(edges[loops[0], 0])
            raise TopologyError(f"edges[{k}] = ({agent}, {agent}) links agent {agent} to itself (a self-loop): an "
                                "edge joins two different agents (eq. 5 sets Gamma_ii = 0); remove it")
        rows, cols = edges[:, 0], edges[:, 1]
        if not directed:
            rows, cols, weights = np.r_[rows, cols], np.r_[cols, rows], np.r_[weights, weights]
        keys, first, inverse = np.unique(rows * n_agents + cols, return_index=True, return_inverse=True)
        if np.any(clash := weights != weights[first][inverse]):
            k = np.flatnonzero(clash)[0]
            raise TopologyError(f"edge ({rows[k]}, {cols[k]}) (agent {rows[k]} receiving from {cols[k]}) is given "
                                f"the weights {weights[first][inverse][k]:g} and {weights[k]:g}"
                                + ("" if directed else " (an undirected edge is both ways)"))
        gamma = sp.csr_array((weights[first], (keys // n_agents, keys % n_agents)), shape=(n_agents, n_agents))
        return cls(gamma, directed=directed, **kwargs)

    @classmethod
    def from_networkx(cls, graph: nx.Graph | nx.DiGraph, leader=None, weight: str | None = "weight",
                      labels: Sequence[str] | None = None, label: str | None = "label") -> "Topology":
        """Build from a networkx graph, its edges pointing along the information flow.

        Parameters
        ----------
        graph : networkx.Graph or networkx.DiGraph
            An undirected graph (links both ways), or a directed one whose
            edge ``u -> v`` means v receives u's information (a leader
            broadcast points away from the leader), so ``Gamma[v, u]`` is the
            edge's weight: the transpose of ``networkx.to_numpy_array``, whose
            ``A[u, v]`` is the edge ``u -> v``.
        leader : node, optional
            The node that becomes agent 0; default the first of ``graph.nodes``.
        weight : str or None
            Edge attribute holding the weight (1 where it is missing); None
            gives every edge weight 1. Parallel edges of a multigraph add up.
        labels : sequence of str, optional
            Agent names, in the order of the agents (``leader`` first); by
            default each node's ``label`` attribute, ``str(node)`` where it has none (for every node, with
            a :class:`NodeLabelWarning`, when one attribute is no string or two repeat).
        label : str or None
            Node attribute holding the agent's name, as :meth:`graph` writes
            it (so that ``Topology.from_networkx(topology.graph())`` keeps the
            names); None names every agent ``str(node)``.

        Returns
        -------
        Topology
            Agent 0 is ``leader``, agents 1, 2, ... the other nodes in the
            order of ``graph.nodes`` (their insertion order).

        Examples
        --------
        >>> import networkx as nx
        >>> topo = Topology.from_networkx(nx.DiGraph([("L", "a", {"weight": 2.0}), ("a", "b")]))
        >>> topo.labels, topo.adjacency.tolist()
        (('L', 'a', 'b'), [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        """
        import networkx as nx

        if not isinstance(graph, nx.Graph):
            raise TopologyError(f"from_networkx needs a networkx Graph or DiGraph, got {type(graph).__name__}")
        nodes = list(graph.nodes)
        if not nodes:
            raise TopologyError("from_networkx needs a graph with at least one node (the leader)")
        if leader is None:
            leader = nodes[0]
        elif leader not in graph:
            raise TopologyError(f"leader {leader!r} is not a node of the graph (nodes: {listed(map(repr, nodes))})")
        order = [leader, *(node for node in nodes if node != leader)]
        if weight is not None:
            _check_edge_weights(graph, weight)
        sent = nx.to_scipy_sparse_array(graph, nodelist=order, weight=weight, format="csr")  # [u, v]: u -> v
        return cls(sp.csr_array(sent.T), directed=graph.is_directed(),
                   labels=_node_labels(graph, order, label) if labels is None else labels)

    @classmethod
    def paper_both_way(cls) -> "Topology":
        """The four-UAV both-way topology of the simulation study (eq. 28, Fig. 8)."""
        return cls.from_edges(4, [(0, 1), (0, 2), (1, 2), (1, 3), (2, 3)])

    @classmethod
    def paper_fig4(cls) -> "Topology":
        """The four-UAV topology of the communication-failure example (eq. 20, Fig. 4)."""
        return cls.from_edges(4, [(0, 1), (0, 2), (1, 2), (2, 3)])

    @classmethod
    def family(cls, kind: GraphFamily, n_agents: int, mean_degree: float = 6.0, seed: int = 0) -> "Topology":
        """An undirected graph of a standard family over ``n_agents`` UAVs, agent 0 the leader.

        ``line``: the chain L - F1 - F2 - ...; ``star``: every follower linked to
        the leader only; ``ring``: the chain closed back to the leader;
        ``complete``: every pair linked; ``random``: a ring plus random chords
        (:meth:`random_geometric_like` with ``mean_degree`` and ``seed``).
        ``n_agents`` is an integer, at least 3 for ``ring`` and ``random``,
        at least 2 otherwise. Formation-size studies sweep ``n_agents`` with
        the family fixed.

        Examples
        --------
        >>> Topology.family("star", 4).laplacian().astype(int).tolist()[0]
        [3, -1, -1, -1]
        """
        if kind not in GRAPH_FAMILIES:
            raise TopologyError(f"unknown graph family {kind!r}; known: {', '.join(GRAPH_FAMILIES)}")
        minimum = FAMILY_MINIMUM[kind]
        if _integer("n_agents", n_agents, 1) < minimum:
            raise TopologyError(f"a {kind} graph needs at least {minimum} agents, got {n_agents}")
        if kind == "random":
            return cls.random_geometric_like(n_agents, mean_degree, seed)
        import networkx as nx

        generator = {"line": nx.path_graph, "star": lambda n: nx.star_graph(n - 1), "ring": nx.cycle_graph,
                     "complete": nx.complete_graph}[kind]
        return cls.from_edges(n_agents, list(generator(n_agents).edges))

    @classmethod
    def random_geometric_like(cls, n_agents: int, mean_degree: float, seed: int) -> "Topology":
        """A connected sparse random undirected graph: a ring plus random chords.

        The ring guarantees connectivity; distinct chords, drawn uniformly
        without replacement from the pairs the ring does not link, are added
        until the graph has round(``mean_degree`` * ``n_agents`` / 2) links,
        so that its mean degree is ``mean_degree`` (to the rounding), capped
        at the complete graph's n_agents - 1. Used for large-formation
        benchmarks; the same ``seed`` gives the same graph.

        ``n_agents`` is an integer >= 3 and ``seed`` one >= 0; ``mean_degree``
        lies in [2, max(n_agents - 1, 6)]: 2 is the bare ring, and above
        n_agents - 1 the graph is the complete one (so the default 6 of
        :meth:`family` is accepted for every formation size).

        Examples
        --------
        >>> Topology.random_geometric_like(20, 6.0, seed=0).adjacency_sparse.nnz // 2  # 6 * 20 / 2 links
        60
        >>> Topology.random_geometric_like(4, 6.0, seed=0).adjacency_sparse.nnz // 2  # capped: complete
        6
        """
        n_agents, seed = _integer("n_agents (a ring)", n_agents, 3), _integer("seed", seed, 0)
        most = largest_mean_degree(n_agents)
        if not (isinstance(mean_degree, numbers.Real) and 2 <= mean_degree <= most):
            raise TopologyError(f"mean_degree must be a number in [2, {most}] for {n_agents} agents, "
                                f"got {mean_degree!r}")
        idx = np.arange(n_agents)
        ring = np.column_stack([idx, (idx + 1) % n_agents])
        links = min(int(round(mean_degree * n_agents / 2)), n_agents * (n_agents - 1) // 2)
        chosen = np.random.default_rng(seed).choice(_chord_count(n_agents), size=links - n_agents, replace=False)
        return cls.from_edges(n_agents, np.vstack([ring, _chords(n_agents, chosen)]))

    def signature(self) -> tuple:
        """A hashable key equal for two topologies exactly when their labels, weights and direction are.

        Built from the sparse adjacency (no dense copy: cheap at 10,000
        agents), with duplicate entries summed, explicit zeros dropped,
        indices sorted and of one integer type, so that the same graph
        always gives the same key however it was built. The pinning gains are left out:
        the simulated estimator does not use them (eq. 10).

        Examples
        --------
        >>> Topology.paper_both_way().signature() == Topology.paper_both_way().signature()
        True
        >>> Topology.paper_both_way().signature() == Topology.paper_fig4().signature()
        False
        >>> Topology(Topology.paper_fig4().adjacency).signature() == Topology.paper_fig4().signature()  # dense, int32
        True
        """
        gamma = sp.csr_array(self.adjacency_sparse, copy=True)
        gamma.sum_duplicates()  # sorts the indices too
        gamma.eliminate_zeros()
        return (self.labels, self.directed, gamma.shape, gamma.indptr.astype(np.int64).tobytes(),
                gamma.indices.astype(np.int64).tobytes(), gamma.data.astype(float).tobytes())

    # matrices -----------------------------------------------------------
    @property
    def n_agents(self) -> int:
        """Number of agents N (leader included)."""
        return self.adjacency_sparse.shape[0]

    @property
    def adjacency(self) -> np.ndarray:
        """Dense adjacency matrix Gamma (eq. 5)."""
        return self.adjacency_sparse.toarray()

    def laplacian_sparse(self) -> sp.csr_array:
        """Sparse Laplacian L = D - Gamma (eq. 6)."""
        degree = np.asarray(self.adjacency_sparse.sum(axis=1)).reshape(-1)
        return (sp.diags_array(degree) - self.adjacency_sparse).tocsr()

    def laplacian(self) -> np.ndarray:
        """Dense Laplacian L = D - Gamma (eq. 6)."""
        return self.laplacian_sparse().toarray()

    def pinned_laplacian(self) -> np.ndarray:
        """Dense leader-pinned matrix L + G."""
        return self.laplacian() + np.diag(self.pinning)

    def laplacian_eigenvalues(self, pinned: bool = False) -> np.ndarray:
        """All eigenvalues of L (or L + G), sorted by real part (dense; N <= a few 1000), read-only.

        An undirected graph's L (and L + G) is symmetric positive
        semi-definite: its eigenvalues are real (``numpy.linalg.eigvalsh``),
        returned as floats with the round-off below 0 set to 0. A directed
        graph's may be complex, and are returned complex (also when all are
        real, as of a graph without cycles: the type follows the graph's
        kind, not its values), sorted by real then imaginary part. Of both,
        an eigenvalue within rounding of 0 (``|lambda| <= N eps max |lambda|``:
        the zero eigenvalue of L comes out of the solver as +-1e-15) is
        exactly 0, so that L's zero mode reads as one.

        Computed once per graph and kept (the graph cannot change): the error
        system, the certificate check and the gain guard of one simulation all
        read the starting graph's, and a dense spectrum of 2,000 UAVs takes seconds.

        Examples
        --------
        >>> Topology.paper_both_way().laplacian_eigenvalues().round(12).tolist()
        [0.0, 2.0, 4.0, 4.0]
        >>> Topology.from_edges(3, [(1, 0), (2, 1), (0, 2)], directed=True).laplacian_eigenvalues().dtype
        dtype('complex128')
        """
        pinned = bool(pinned)
        if pinned not in self._spectra:
            matrix = self.pinned_laplacian() if pinned else self.laplacian()
            if self.directed:
                values = _zero_within_rounding(np.linalg.eigvals(matrix).astype(complex))  # real if all are
                values = values[np.lexsort((values.imag, values.real))]
            else:
                values = np.maximum(_zero_within_rounding(np.linalg.eigvalsh(matrix)), 0.0)  # ascending already
            values.setflags(write=False)
            self._spectra[pinned] = values
        return self._spectra[pinned]

    def spectrum_interval(self, pinned: bool = False) -> tuple[float, float]:
        """Smallest and largest eigenvalue of the symmetric L (or L + G).

        Dense for small graphs, sparse Lanczos (``eigsh``) beyond
        ``DENSE_SPECTRUM_LIMIT`` agents, so it costs O(edges) memory.
        """
        if self.directed:
            raise TopologyError("spectrum_interval needs an undirected graph; "
                                "a directed graph has a complex spectrum")
        if self.n_agents <= DENSE_SPECTRUM_LIMIT:
            values = self.laplacian_eigenvalues(pinned).real
            return float(values[0]), float(values[-1])
        matrix = self.laplacian_sparse()
        if pinned:
            matrix = (matrix + sp.diags_array(self.pinning)).tocsr()
        if not pinned:
            return 0.0, self._largest_laplacian_eigenvalue(matrix)
        hi = spla.eigsh(matrix, k=1, which="LA", return_eigenvectors=False, tol=1e-8)[0]
        # smallest eigenvalue of a positive semi-definite matrix: shift-free, via hi*I - M
        shifted = spla.LinearOperator(matrix.shape, matvec=lambda v: hi * v - matrix @ v,
                                      dtype=float)
        top = spla.eigsh(shifted, k=1, which="LA", return_eigenvectors=False, tol=1e-10)[0]
        return float(max(hi - top, 0.0)), float(hi)

    def _largest_laplacian_eigenvalue(self, laplacian) -> float:
        """The largest eigenvalue of the sparse L, or an upper bound within 0.1 % of it.

        Lanczos converges slowly where the top of the spectrum is clustered
        (a path or ring of 10,000 agents: 285,000 iterations and 40 s for
        tol = 1e-8), so a rough estimate (tol = 1e-4, a few ms) is compared
        with :meth:`laplacian_upper_bound` first; when they agree to 0.1 %
        the bound is returned: a superset of the spectrum by at most that
        much, which is what the checks and designs need. Otherwise the
        estimate is refined.
        """
        rough = float(spla.eigsh(laplacian, k=1, which="LA", return_eigenvectors=False, tol=1e-4)[0])
        bound = self.laplacian_upper_bound()
        if bound - rough <= 1e-3 * bound:
            return bound
        return float(spla.eigsh(laplacian, k=1, which="LA", return_eigenvectors=False, tol=1e-8)[0])

    def laplacian_upper_bound(self) -> float:
        """An upper bound of the largest eigenvalue of the symmetric L.

        For 0/1 weights, Anderson and Morley's (1985) largest d_i + d_j over
        the links (4 for a path or ring, N for a star, whose spectra reach
        it or nearly); for other weights, Gershgorin's 2 max d_i.
        """
        adjacency = self.adjacency_sparse.tocoo()
        if adjacency.nnz == 0:
            return 0.0
        degrees = np.asarray(self.adjacency_sparse.sum(axis=1)).ravel()
        if np.all(adjacency.data == 1.0):
            return float((degrees[adjacency.row] + degrees[adjacency.col]).max())
        return float(2.0 * degrees.max())

    # graph properties ---------------------------------------------------
    def graph(self) -> nx.DiGraph | nx.Graph:
        """The graph as networkx, that :meth:`from_networkx` turns back into this one (pinning aside).

        Nodes are the agent indices 0..N-1 (0 the leader), as everywhere else
        in the API (:meth:`neighbours`, :meth:`unreachable_from_leader`,
        :meth:`remove_agent`), each with its name as the node attribute
        ``label``; every edge carries its weight Gamma[i, j] as ``weight``.
        A directed graph's edge ``j -> i`` points along the information flow:
        i receives j's information (:meth:`from_networkx`'s convention, the
        reverse of :meth:`from_edges`'s pair ``(i, j)``). An undirected graph
        has one edge per link.

        Examples
        --------
        >>> g = Topology.from_edges(3, [(1, 0, 2.5), (2, 1)], directed=True).graph()
        >>> list(g.edges(data="weight")), dict(g.nodes(data="label"))
        ([(0, 1, 2.5), (1, 2, 1.0)], {0: 'L', 1: 'F1', 2: 'F2'})
        >>> Topology.from_networkx(g).adjacency.tolist()
        [[0.0, 0.0, 0.0], [2.5, 0.0, 0.0], [0.0, 1.0, 0.0]]
        """
        import networkx as nx

        g = nx.DiGraph() if self.directed else nx.Graph()
        g.add_nodes_from((k, {"label": label}) for k, label in enumerate(self.labels))
        gamma = self.adjacency_sparse.tocoo()  # gamma.row receives from gamma.col
        g.add_weighted_edges_from(zip(gamma.col.tolist(), gamma.row.tolist(), gamma.data.tolist()))
        return g

    def unreachable_from_leader(self) -> list[int]:
        """Agents that no information path from the leader (agent 0) reaches."""
        # breadth-first search on the sparse matrix (networkx costs ~0.5 s at 10^4 agents);
        # information flows j -> i along Gamma[i, j], so search the transpose
        order = csgraph.breadth_first_order(self.adjacency_sparse.T.tocsr(), 0, directed=self.directed,
                                            return_predecessors=False)
        reached = np.zeros(self.n_agents, dtype=bool)
        reached[order] = True
        return np.flatnonzero(~reached).tolist()

    def leader_reach_warning(self, cut_off_at_start: Collection[str] = ()) -> str:
        """A warning naming the agents the leader's information no longer reaches, or "" when it reaches all.

        The first :data:`~wingwatch.formatting.LISTED_LIMIT` are named and the
        rest counted, so that the event detail stays short on a large formation.
        ``cut_off_at_start``: labels of the agents the starting graph already
        left without it, said apart (:func:`not_reached_text`): no later change
        of the graph cut them off.

        Estimation goes on without a path (each agent's own output error zeta1
        drives its estimate), but those agents no longer hear of the others.
        """
        lost = self.unreachable_from_leader()
        return f"warning: {not_reached_text([self.labels[k] for k in lost], cut_off_at_start)}; " if lost else ""

    def is_connected(self) -> bool:
        """True when every agent is reachable from the leader."""
        return not self.unreachable_from_leader()

    def require_connected(self) -> "Topology":
        """Return self, or raise :class:`TopologyError` naming the cut-off agents."""
        return self.check_leader_reach("")

    def check_leader_reach(self, leader_required: str | None = None) -> "Topology":
        """Return self; with agents the leader's information does not reach, refuse them when ``leader_required``
        says why they need it (a :class:`TopologyError` naming them and that reason; "": no reason given), else
        warn (:class:`CutOffAtStartWarning`).

        Such an agent's estimator needs no leader: zeta2 (eq. 10) weighs the
        output errors of the agents it hears by L alone (pinning is not
        simulated), so one that hears no one runs the decentralised
        estimator (its mode A1 - rho1 Kb1 C1, L's eigenvalue 0, which every
        design certifies) and a group cut off together runs the distributed
        one among itself. What needs the leader is flying the formation
        (``leader_required``: the flight layer's
        :data:`~wingwatch.inputs.ControlSource.leader_required`).

        Examples
        --------
        >>> line = Topology.from_edges(3, [(1, 0), (2, 1)], directed=True)
        >>> line.check_leader_reach("the test needs it") is line
        True
        >>> Topology.from_edges(3, [(1, 0)], directed=True).check_leader_reach("the test needs it")
        Traceback (most recent call last):
        ...
        wingwatch.errors.TopologyError: agent F2 is not reachable from the leader L: the test needs it
        """
        lost = self.unreachable_from_leader()
        if not lost:
            return self
        kind = "reachable from" if self.directed else "connected to"
        names = listed(self.labels[k] for k in lost)
        who = f"agents {names} are" if len(lost) > 1 else f"agent {names} is"
        cut = f"{who} not {kind} the leader {self.labels[0]}"
        if leader_required is not None:
            raise TopologyError(f"{cut}: {leader_required}" if leader_required else cut)
        warnings.warn(f"{cut} in the starting graph, and simulated so: the estimator of an agent the leader's "
                      "information does not reach uses the output errors of the agents it hears (zeta2, eq. 10, "
                      "weighs them by L alone), its own alone where it hears no one (the decentralised "
                      "estimator), as after a radio failure that cuts it off mid-run", CutOffAtStartWarning,
                      stacklevel=caller_stacklevel())
        return self

    def require_default_pinning(self) -> "Topology":
        """Return self, or raise :class:`TopologyError` when :attr:`pinning` is not the default g = e_0.

        The simulator runs eq. 10 on L alone (:data:`PINNED_NOT_SIMULATED`):
        other pinning gains would be recorded with the results as if they had
        acted while the estimates were those of the unpinned graph.

        Examples
        --------
        >>> Topology.paper_fig4().require_default_pinning().pinning.tolist()
        [1.0, 0.0, 0.0, 0.0]
        """
        default = np.zeros(self.n_agents)
        default[0] = 1.0
        if not np.array_equal(self.pinning, default):
            others = np.flatnonzero(self.pinning != default)
            named = listed(f"{self.labels[k]} g = {self.pinning[k]:g}" for k in others)
            raise TopologyError(f"Topology.pinning gives {named}, not the default g = e_0 (1 for the leader "
                                f"{self.labels[0]}, 0 for the followers): pinning is not simulated, "
                                f"{PINNED_NOT_SIMULATED}; build the Topology without pinning= to simulate it")
        return self

    def neighbours(self, agent: int | str) -> np.ndarray:
        """The indices of the agents whose information ``agent`` receives (nonzero Gamma[agent, j]), increasing.

        Parameters
        ----------
        agent : int or str
            The receiving agent: its index 0..N-1 or its label (:func:`agent_index`; a bool or a float is
            refused, not read as an index).

        Examples
        --------
        >>> topo = Topology.paper_fig4()
        >>> topo.neighbours("F2").tolist(), topo.neighbours(2).tolist()
        ([0, 1, 3], [0, 1, 3])
        """
        row = self.adjacency_sparse[[agent_index(agent, self.labels, "neighbours")], :]
        return np.sort(row.nonzero()[1])

    # reconfiguration ----------------------------------------------------
    def without_edges(self, edges: Sequence[tuple[int, int]]) -> "Topology":
        """A copy with the directed entries ``Gamma[i, j]`` of ``edges`` set to zero.

        A pair ``(i, j)`` is :meth:`from_edges`'s (receiver, sender): i no
        longer receives from j, while j still receives from i; each agent is
        given by its index or its label (:func:`agent_index`). Removing one
        direction of an undirected link makes the copy directed.

        Examples
        --------
        >>> Topology.paper_fig4().without_edges([("F1", "L")]).neighbours("F1").tolist()
        [2]
        """
        edges = self._edge_indices(edges, "without_edges")
        gamma = self.adjacency_sparse.tolil()
        for i, j in edges:
            gamma[i, j] = 0.0
        directed = self.directed or any(gamma[j, i] != 0 for i, j in edges)
        return Topology(gamma.tocsr(), directed=directed, pinning=self.pinning, labels=self.labels)

    def _edge_indices(self, edges, where: str) -> np.ndarray:
        """``edges``, pairs of agents each given by its index or its label (:func:`agent_indices`), as an (E, 2)
        int64 array of indices, or a TopologyError beginning with ``where``."""
        try:
            pairs = [tuple(edge) for edge in edges]
        except TypeError:  # not iterable, or an edge that is not
            pairs = None
        if pairs is None or isinstance(edges, str) or any(len(pair) != 2 for pair in pairs):
            raise TopologyError(f"{where}: edges must be a list of agent pairs (i, j), i receiving from j (each an "
                                f"index or a label), got {edges!r:.80}")
        found = agent_indices([agent for pair in pairs for agent in pair], self.labels, where)
        return np.array(found, dtype=np.int64).reshape(-1, 2)

    def remove_agent(self, agent: int | str, rewire: RewireRule | Callable = "lowest_follower"
                     ) -> tuple["Topology", list[tuple[int, int]]]:
        """Remove ``agent`` (a follower's index or label), re-index the rest, and reconnect agents it cut off.

        An agent is cut off when no directed information path from the leader
        reaches it any more (on an undirected graph: when it is no longer
        connected to the leader), and so is one that no path reached before
        (cut off from the start; :attr:`~wingwatch.reconfigure.FormationGraph.joined`
        names those a rule links). Every *orphan group* gets one new link: a
        group is a strongly connected set of cut-off agents that receives from
        no agent outside itself, so that every cut-off agent hears one of the
        groups and no link into one group reaches another. On an undirected
        graph the groups are the connected components without the leader; on
        a directed one a set of cut-off agents that only hears one group
        needs no link of its own, and one that hears several groups gets
        their links.

        The paper's rule (eq. 20 -> eq. 21, follower 2 leaves and "follower 3
        links to follower 1") is ``rewire="lowest_follower"``: every orphan
        group links its lowest-index member that was a neighbour of the
        removed agent (its lowest-index member if none was) to the
        lowest-index surviving *follower* neighbour of the removed agent that
        the leader still reaches (to the leader if there is none: a neighbour
        cut off itself would connect the group to nothing), both ways, also
        on a directed graph. ``"leader"`` links it to the leader, ``"none"``
        adds no link. A new link has weight 1 both ways, on a weighted graph
        too (the paper's graphs are unweighted and it gives no rule for one).

        "Cut off" and "still reaches" are read on this graph (``self``
        without ``agent``). In a simulation that is the formation's graph with
        the departures applied but *without* the radio failures in force that
        do not make their UAV leave (a time window, or ``leave = false``):
        :class:`~wingwatch.reconfigure.FormationGraph` keeps that graph and
        calls this method on it, and the simulator removes the failed links
        from it only for the estimator. A link added for good therefore never
        depends on a failure that ends. A neighbour cut off only by such a
        failure is still a target, and the group linked to it stays cut off
        until the failure ends; meanwhile the ``gains_reverified`` (or
        ``gains_uncertified``) event of the change begins with "warning:
        agents ... no longer receive the leader's information"
        (:meth:`leader_reach_warning`, on the graph in force). A callable ``rewire(topology, orphan_groups,
        former_neighbours)`` returns new links, both ways, in the re-indexed
        numbering.

        Parameters
        ----------
        agent : int or str
            The leaving follower: its index 1..N-1 or its label (``"F2"``).
        rewire : {"lowest_follower", "leader", "none"} or callable
            The rule for the new links (above).

        Returns
        -------
        topology : Topology
            The re-indexed graph with N - 1 agents: the agents after ``agent``
            move down by one, and keep their labels (``topology.labels``).
        added : list of (int, int)
            The new links ``(group member, agent it now hears and that hears
            it)``, as indices of the returned ``topology`` (not of ``self``):
            ``topology.labels[i]`` names agent i.

        Examples
        --------
        >>> ring = Topology.from_edges(5, [(1, 0), (2, 1), (3, 2), (4, 3), (1, 4)], directed=True)
        >>> reduced, added = ring.remove_agent("F2")  # F3 and F4 still send to F1 but hear no one
        >>> added, [(reduced.labels[i], reduced.labels[j]) for i, j in added], reduced.unreachable_from_leader()
        ([(2, 1)], [('F3', 'F1')], [])
        """
        check_rewire(rewire)
        agent = _removable_index(agent, self.labels)
        n = self.n_agents
        keep = np.array([k for k in range(n) if k != agent])
        new_index = {old: new for new, old in enumerate(keep)}
        gamma = self.adjacency_sparse[keep][:, keep].tocsr()
        former = sorted(set(self.neighbours(agent).tolist())
                        | set(np.nonzero(self.adjacency_sparse[:, [agent]].toarray()[:, 0])[0].tolist()))
        former_new = [new_index[k] for k in former if k != agent]
        reduced = Topology(gamma, self.directed, self.pinning[keep],
                           [self.labels[k] for k in keep])
        lost = reduced.unreachable_from_leader()
        groups = _orphan_groups(reduced, lost)
        if callable(rewire):
            added = [tuple(e) for e in rewire(reduced, groups, former_new)]
        else:
            added = _rule_links(groups, set(lost), former_new, rewire)
        if added:
            gamma = gamma.tolil()
            for i, j in added:
                gamma[i, j] = 1.0
                gamma[j, i] = 1.0
            gamma = gamma.tocsr()
        return Topology(gamma, self.directed, self.pinning[keep],
                        [self.labels[k] for k in keep]), added


def check_rewire(rewire) -> None:
    """Refuse (:class:`TopologyError`) a ``rewire`` rule that :meth:`Topology.remove_agent` cannot apply: neither
    one of :data:`RewireRule`'s names nor a callable.

    The one check of the rule, made by ``remove_agent`` and by the simulation as it is built, so that a typo is not
    found only when the first UAV leaves, with the work before it lost.

    >>> check_rewire("nope")
    Traceback (most recent call last):
    ...
    wingwatch.errors.TopologyError: unknown rewire rule 'nope'; use lowest_follower, leader or none, or a callable \
rewire(topology, orphan_groups, former_neighbours)
    """
    if not (callable(rewire) or (isinstance(rewire, str) and rewire in get_args(RewireRule))):
        raise TopologyError(f"unknown rewire rule {rewire!r}; use lowest_follower, leader or none, or a callable "
                            "rewire(topology, orphan_groups, former_neighbours)")


def largest_mean_degree(n_agents: int) -> int:
    """The largest ``mean_degree`` of :meth:`Topology.random_geometric_like` for ``n_agents`` UAVs.

    n_agents - 1, where every agent is linked to every other (a larger one
    accepted here gives that complete graph), and at least 6, the default of :meth:`Topology.family`,
    so that the default suits every formation size.

    Examples
    --------
    >>> largest_mean_degree(8), largest_mean_degree(4)
    (7, 6)
    """
    return max(n_agents - 1, 6)


def agent_index(agent: int | str, labels: Sequence[str] | Mapping[str, int], where: str | None = None,
                error: Callable[[str], Exception] = TopologyError) -> int:
    """The index of ``agent``, given by its index 0..N-1 or by its label in ``labels`` (:func:`agent_indices` of
    the one agent).

    Examples
    --------
    >>> agent_index("F2", ("L", "F1", "F2")), agent_index(2, ("L", "F1", "F2"))
    (2, 2)
    >>> agent_index(True, ("L", "F1", "F2"), "neighbours")
    Traceback (most recent call last):
    ...
    wingwatch.errors.TopologyError: neighbours: unknown agent True (a bool: an index is an integer, a label a \
string); agents are L, F1, F2 (indices 0..2)
    """
    return agent_indices([agent], labels, where, error)[0]


def agent_indices(agents: Sequence[int | str], labels: Sequence[str] | Mapping[str, int], where: str | None = None,
                  error: Callable[[str], Exception] = TopologyError) -> list[int]:
    """The indices of ``agents``, each given by its index 0..N-1 or by its label in ``labels``: the one resolver of
    the agents a caller names (a scenario's ``faults[0].agent``, ``record_agents``, an edge's agents,
    :meth:`Topology.neighbours`, :meth:`Topology.remove_agent`).

    A string is a label, matched exactly; an integer (Python's or numpy's) is an index. Anything else names no
    agent without a guess, so it is refused: a bool (``True`` is no agent 1), a float (``1.0``), None.

    Parameters
    ----------
    agents : sequence of int or str
        The agents, in any order (each resolved alone: a repeated one gives its index twice).
    labels : sequence of str, or mapping of str to int
        The formation's agent names in the order of its indices (:attr:`Topology.labels`), N of them; or the
        mapping of each to its index, in that order (``{label: k for k, label in enumerate(labels)}``), which a
        caller resolving agents one at a time (each edge of a 10,000-UAV graph) builds once.
    where : str, optional
        What gave ``agents``, to begin the message (``"faults[0].agent"``, ``"remove_agent"``).
    error : callable
        Makes the exception raised of the message: :class:`~wingwatch.errors.TopologyError` by default,
        :class:`~wingwatch.errors.ScenarioError` for a scenario's settings.

    Returns
    -------
    list of int
        The index of each of ``agents``, in their order.

    Raises
    ------
    TopologyError
        (or what ``error`` makes) when one of ``agents`` is no label of ``labels`` or no index 0..N-1, or is of
        another type; one message names every such agent (why a bool or a float is refused, that a numeric string
        such as ``'2'`` is a label, not the index 2) and lists the formation's labels and indices.

    Examples
    --------
    >>> agent_indices(["F2", 0, "F1"], ("L", "F1", "F2"))
    [2, 0, 1]
    >>> agent_indices(["F9", 7, "2"], ("L", "F1", "F2", "F3"), "record_agents")
    Traceback (most recent call last):
    ...
    wingwatch.errors.TopologyError: record_agents: unknown agents 'F9', 7, '2' (a string, read as a label; the \
index 2 is the integer 2); agents are L, F1, F2, F3 (indices 0..3)
    """
    n_agents = len(labels)
    if isinstance(labels, Mapping):
        index = labels
    else:  # no table of 10,000 labels for agents given by index
        index = {label: k for k, label in enumerate(labels)} if any(isinstance(a, str) for a in agents) else {}
    found = [_indexed(agent, index, n_agents) for agent in agents]
    unknown = [_unknown_text(agent, n_agents) for agent, k in zip(agents, found) if k is None]
    if unknown:
        said = f"unknown agent{'s' if len(unknown) > 1 else ''} {listed(unknown)}; agents are {listed(labels)} " \
               f"(indices 0..{n_agents - 1})"
        raise error(f"{where}: {said}" if where else said)
    return found


def _zero_within_rounding(values: np.ndarray) -> np.ndarray:
    """``values`` (the N eigenvalues of one matrix) with those within rounding of 0, ``|v| <= N eps max |v|``
    (the backward error of a dense eigensolver, relative to the largest), set to exactly 0."""
    tolerance = values.size * np.finfo(float).eps * np.abs(values).max(initial=0.0)
    return np.where(np.abs(values) <= tolerance, 0, values)


def agent_keyed(items: Mapping, labels: Sequence[str], where: str | None = None,
                error: Callable[[str], Exception] = TopologyError) -> dict[int, list]:
    """``items`` (agent -> list of what is given for it) keyed by index, each key an index or a label
    (:func:`agent_indices`): what several keys give one agent (its index and its label) joined, in their order.

    How a :class:`~wingwatch.simulate.Simulation` reads its ``actuator_failures`` and the faults of its
    :class:`~wingwatch.signals.FaultSchedule` against its graph: the objects themselves know no labels.

    Examples
    --------
    >>> agent_keyed({"F2": ["a"], 0: ["b"], 2: ["c"]}, ("L", "F1", "F2"))
    {2: ['a', 'c'], 0: ['b']}
    """
    keyed: dict[int, list] = {}
    for index, given in zip(agent_indices(list(items), labels, where, error), items.values()):
        keyed.setdefault(index, []).extend(given)
    return keyed


def _indexed(agent, index: dict[str, int], n_agents: int) -> int | None:
    """The index of ``agent``: of its label in ``index`` (label -> index), or itself if an integer in
    0..``n_agents`` - 1; None if it is neither (a bool, a float and anything else, which :func:`agent_indices`
    refuses)."""
    if isinstance(agent, str):
        return index.get(agent)
    if isinstance(agent, numbers.Integral) and not isinstance(agent, bool):  # numpy's bool is no Integral
        return int(agent) if 0 <= agent < n_agents else None
    return None


def _unknown_text(agent, n_agents: int) -> str:
    """``agent`` (no agent of a formation of ``n_agents``) for :func:`agent_indices`' message, with what makes it
    none when that is its type, or a numeric string that reads as an index."""
    if isinstance(agent, str):
        digits = agent.strip()
        if digits.isascii() and digits.isdigit() and int(digits) < n_agents:
            return f"{agent!r} (a string, read as a label; the index {int(digits)} is the integer {int(digits)})"
        return repr(agent)
    if isinstance(agent, numbers.Integral) and not isinstance(agent, bool):
        return repr(int(agent))
    return f"{agent!r} (a {type(agent).__name__}: an index is an integer, a label a string)"


def _removable_index(agent: int | str, labels: tuple[str, ...]) -> int:
    """The index of the follower ``agent`` (an index or one of ``labels``, :func:`agent_index`), or a TopologyError
    saying why it is none of the followers of the formation ``labels`` names (the leader cannot leave)."""
    index = agent_index(agent, labels, "remove_agent")
    if index == 0:
        followers = f"the followers are {listed(labels[1:])} (indices 1..{len(labels) - 1})" if len(labels) > 1 \
            else "the formation has no follower"
        raise TopologyError(f"remove_agent: {labels[0]}, agent 0, is the leader: the leader cannot leave its own "
                            f"formation; {followers}")
    return index


def _rule_links(groups: list[set[int]], lost: set[int], former: list[int],
                rule: RewireRule) -> list[tuple[int, int]]:
    """The links a named rewire rule adds: one per orphan group, from its member to the rule's target.

    ``lost``: the agents the leader no longer reaches; ``former`` are the removed agent's neighbours in the re-indexed
    numbering; the group's member is its lowest-index one among them (its
    lowest-index one if none is), and the target, for ``lowest_follower``,
    the lowest-index of them that the leader still reaches, else the leader.
    """
    if rule == "none":
        return []
    followers = [k for k in former if k != 0 and k not in lost]
    target = followers[0] if (rule == "lowest_follower" and followers) else 0
    return [(([k for k in former if k in group] or sorted(group))[0], target) for group in groups]


def default_labels(n: int) -> tuple[str, ...]:
    """The paper's agent names: ``L`` for the leader, ``F1..F(N-1)`` for followers."""
    return ("L",) + tuple(f"F{k}" for k in range(1, n))


def _chord_count(n_agents: int) -> int:
    """Number of pairs of a ring of ``n_agents`` that are not ring links: n (n - 1) / 2 - n."""
    return n_agents * (n_agents - 3) // 2


def _chords(n_agents: int, index: np.ndarray) -> np.ndarray:
    """The non-ring pairs numbered ``index`` (each in 0.._chord_count - 1), as an (E, 2) array.

    Pair number t links agent i = t mod n to agent i + s (mod n), s = 2 + t // n
    being the number of ring steps between them, 2..n // 2 (a ring link is
    one step); for an even n the n / 2 pairs of s = n / 2 come last, once
    each. The numbering needs no list of the n^2 pairs, so that a 10,000-agent
    graph draws its chords in memory proportional to their number.
    """
    start, steps = index % n_agents, 2 + index // n_agents
    return np.column_stack([start, (start + steps) % n_agents])


def _integers(name: str, values, low: int, high: float = np.inf) -> np.ndarray:
    """``values`` (a number or an array) as int64, or a TopologyError naming ``name`` and the range [low, high]."""
    array = np.asarray(values)
    whole = array.dtype.kind in "iu" or array.size == 0
    outside = np.flatnonzero((array < low) | (array > high)) if whole else [0]
    if len(outside):
        span = f"in {low}..{high}" if high < np.inf else f">= {low}"
        got = repr(values) if array.ndim == 0 else (array.flat[outside[0]] if whole else f"{array.dtype} entries")
        raise TopologyError(f"{name} must be {'an integer' if array.ndim == 0 else 'integers'} {span}, got {got}")
    return array.astype(np.int64)


def _integer(name: str, value, low: int, high: float = np.inf) -> int:
    """One integer in [low, high] (:func:`_integers` of a single number)."""
    if np.ndim(value) != 0:
        raise TopologyError(f"{name} must be one integer, got {value!r}")
    return int(_integers(name, value, low, high))


def _edge_array(edges, n_agents: int) -> np.ndarray:
    """``edges`` as an (E, 2) int64 array of agent pairs in 0..n_agents-1, or a TopologyError."""
    try:
        pairs = np.asarray(list(edges))
    except (TypeError, ValueError):  # not iterable, or pairs of different lengths
        pairs = None
    if pairs is None or (pairs.size and (pairs.ndim != 2 or pairs.shape[1] != 2)):
        raise TopologyError(f"edges must be a list of agent pairs (i, j), i receiving from j, got {edges!r:.80}")
    return _integers("agents in the edge list", pairs.reshape(-1, 2), 0, n_agents - 1)


def _edge_weights(edges, n_agents: int) -> tuple[np.ndarray, np.ndarray]:
    """``edges`` of pairs ``(i, j)`` and triples ``(i, j, w)`` as the pairs (:func:`_edge_array`) and the weights
    (1 for a pair), or a TopologyError naming a weight that is not a positive finite number."""
    try:
        items = [tuple(edge) for edge in edges]
    except TypeError:  # not iterable, or an edge that is not
        items = None
    if items is None or any(len(edge) not in (2, 3) for edge in items):
        raise TopologyError(f"edges must be a list of agent pairs (i, j) or triples (i, j, w), i receiving from j "
                            f"(with the weight w), got {edges!r:.80}")
    weights = []
    for k, edge in enumerate(items):
        w = edge[2] if len(edge) == 3 else 1.0
        if isinstance(w, bool) or not isinstance(w, numbers.Real) or not (math.isfinite(w) and w > 0):
            raise TopologyError(f"edge {edge!r}: the weight must be a positive finite number, got {w!r} (leave an "
                                "edge out rather than weigh it 0)")
        if problem := magnitude_problem(w):
            raise TopologyError(f"edges[{k}] {edge!r}: the weight {problem}")
        weights.append(float(w))
    return _edge_array([edge[:2] for edge in items], n_agents), np.array(weights)


def _link_texts(topology: Topology) -> tuple[str, list[str]]:
    """The kind of ``topology``'s links with their count ("directed, 2 edges sender -> receiver") and each link as
    text: ``L -> F1`` along the information flow (directed), ``L - F1`` (undirected), ``w=2.5`` after a weight
    other than 1; for :meth:`Topology.__repr__`."""
    if topology.directed:
        gamma = topology.adjacency_sparse.tocoo()  # gamma.row receives from gamma.col
        order = np.lexsort((gamma.row, gamma.col))
        senders, receivers, weights = gamma.col[order], gamma.row[order], gamma.data[order]
        kind, arrow = f"directed, {counted(len(weights), 'edge')} sender -> receiver", "->"
    else:
        upper = sp.triu(topology.adjacency_sparse, k=1).tocoo()
        senders, receivers, weights = upper.row, upper.col, upper.data
        kind, arrow = f"undirected, {counted(len(weights), 'link')}", "-"
    names = topology.labels
    return kind, [f"{names[j]} {arrow} {names[i]}" + ("" if w == 1 else f" w={w:g}")
                  for j, i, w in zip(senders.tolist(), receivers.tolist(), weights.tolist())]


def _check_edge_weights(graph: nx.Graph, weight: str) -> None:
    """Refuse (:class:`TopologyError`) an edge of ``graph`` whose attribute ``weight`` is there but no real number
    (a string, a bool, None), naming the edge and the attribute; the matrix's own checks refuse a negative or
    non-finite one."""
    for u, v, w in graph.edges(data=weight, default=1.0):
        if isinstance(w, bool) or not isinstance(w, numbers.Real):
            raise TopologyError(f"from_networkx: edge {u!r} -> {v!r} has the {weight!r} attribute {w!r} (a "
                                f"{type(w).__name__}), not a number; give each edge a numeric {weight!r}, or pass "
                                "weight=None to weigh every edge 1")


def _node_labels(graph: nx.Graph, nodes: list, label: str | None) -> list[str]:
    """The agent names of ``nodes`` of ``graph``: their node attribute ``label`` (``str(node)`` where it is missing);
    ``str(node)`` for every node when ``label`` is None, or, with a :class:`NodeLabelWarning` naming why, when the
    attributes cannot name the agents (one is no string, or two repeat)."""
    plain = [str(node) for node in nodes]
    if label is None:
        return plain
    names = [graph.nodes[node].get(label, name) for node, name in zip(nodes, plain)]
    odd = next((f"node {node!r}'s is {name!r}, no string" for node, name in zip(nodes, names)
                if not isinstance(name, str)), None)
    if odd is None and len(set(names)) < len(names):
        odd = f"{next(name for name in names if names.count(name) > 1)!r} names more than one node"
    if odd is None:
        return names
    warnings.warn(f"the nodes' {label!r} attributes cannot name the agents ({odd}): the agents are named "
                  "str(node); pass labels= to name them, or label=None to say str(node)", NodeLabelWarning,
                  stacklevel=caller_stacklevel())
    return plain


def _validated_labels(labels: Sequence[str], n: int) -> tuple[str, ...]:
    """Agent names: ``labels``, unique non-empty strings, one per agent; default ``L, F1, ...``."""
    names = checked_labels(labels, n, name="labels", channels="agents", default=default_labels(n), error=TopologyError)
    clash = [name for name in names if name.strip().casefold() == FORMATION_AGENT]
    if clash:
        raise TopologyError(f"labels: {clash[0]!r} is too close to {FORMATION_AGENT!r}, the name the results give "
                            "the whole formation (the event_agent of gain checks and redesigns); label the UAV "
                            "otherwise")
    return names


def _orphan_groups(topology: Topology, lost: list[int] | None = None) -> list[set[int]]:
    """The orphan groups: strongly connected sets of agents cut off from the leader that hear no one else.

    Each is a source of the condensation among the agents no information path
    from the leader reaches, so that every such agent is reached from one of
    them and each needs a link of its own; on an undirected graph they are
    the connected components without the leader. Sorted by lowest member.
    ``lost``: the agents the leader does not reach, when already known.
    """
    lost = topology.unreachable_from_leader() if lost is None else lost
    if not lost:
        return []
    _, component = csgraph.connected_components(topology.adjacency_sparse, directed=topology.directed,
                                                connection="strong")
    gamma = topology.adjacency_sparse.tocoo()  # the agent gamma.row hears gamma.col
    hears_outside = np.unique(component[gamma.row[component[gamma.row] != component[gamma.col]]])
    sources = np.setdiff1d(np.unique(component[lost]), hears_outside)
    groups = [set(np.flatnonzero(component == c).tolist()) for c in sources]
    return sorted(groups, key=min)


def _validated_adjacency(adjacency, directed: bool) -> sp.csr_array:
    """Check an adjacency matrix (shape, finiteness, sign, diagonal, symmetry)."""
    if any(kind.__module__.startswith("networkx.") for kind in type(adjacency).__mro__):  # without importing it
        raise TopologyError(f"adjacency is a networkx {type(adjacency).__name__}, not a matrix: build the Topology "
                            "with Topology.from_networkx(graph, leader=...), which also maps a DiGraph's edges "
                            "u -> v (v receives u's information) to Gamma[v, u]")
    if _is_complex(adjacency):
        raise TopologyError("adjacency has complex entries; the weights of eq. 5 are real (0/1 or positive)")
    if sp.issparse(adjacency):
        gamma = sp.csr_array(adjacency, dtype=float, copy=True)  # its own arrays, frozen below
    else:
        try:
            dense = np.array(adjacency, dtype=float)
        except (TypeError, ValueError) as exc:
            raise TopologyError(f"adjacency must be a numeric matrix: {exc}") from None
        if dense.ndim != 2:
            raise TopologyError(f"adjacency must be 2-D, got {dense.ndim} dimensions")
        gamma = sp.csr_array(dense)
    n, m = gamma.shape
    if n != m or n == 0:
        raise TopologyError(f"adjacency must be square and non-empty, got shape {gamma.shape}")
    gamma.eliminate_zeros()
    if not np.all(np.isfinite(gamma.data)):
        raise TopologyError("adjacency contains NaN or infinite entries")
    if np.any(gamma.data < 0):
        raise TopologyError("adjacency has negative weights; eq. 5 uses 0/1 (or positive) weights")
    if problem := magnitude_problem(gamma.data):
        raise TopologyError(f"adjacency {problem}")
    if np.any(gamma.diagonal() != 0):
        raise TopologyError("adjacency has nonzero diagonal entries (self-loops); eq. 5 sets Gamma_ii = 0")
    if not directed and (abs(gamma - gamma.T)).sum() > 1e-12:
        raise TopologyError("adjacency is not symmetric; pass directed=True for a directed graph")
    _freeze(gamma)
    return gamma


def _is_complex(value) -> bool:
    """True when ``value`` (a matrix, sparse or dense, or nested lists) holds complex numbers, whose imaginary
    parts a conversion to float would drop; False also when it is no array at all (the conversion says so)."""
    try:
        return bool(np.iscomplexobj(value))
    except (TypeError, ValueError):  # ragged lists and the like
        return False


def _freeze(gamma: sp.csr_array) -> None:
    """Make ``gamma``'s arrays read-only: a Topology's graph cannot change, so what it computes once of it (its
    spectrum) stays true."""
    for array in (gamma.data, gamma.indices, gamma.indptr):
        array.setflags(write=False)
