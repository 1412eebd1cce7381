"""Topology: eqs. 20, 21 and 28 exactly, Laplacian properties, errors."""

import warnings

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp

from wingwatch.errors import ScenarioError, TopologyError
from wingwatch.scenario import parse_scenario
from wingwatch.topology import NodeLabelWarning, Topology, agent_index, agent_indices

EQ20_GAMMA = [[0, 1, 1, 0], [1, 0, 1, 0], [1, 1, 0, 1], [0, 0, 1, 0]]
EQ20_L = [[2, -1, -1, 0], [-1, 2, -1, 0], [-1, -1, 3, -1], [0, 0, -1, 1]]
EQ21_GAMMA = [[0, 1, 0], [1, 0, 1], [0, 1, 0]]
EQ21_L = [[1, -1, 0], [-1, 2, -1], [0, -1, 1]]
EQ28_GAMMA = [[0, 1, 1, 0], [1, 0, 1, 1], [1, 1, 0, 1], [0, 1, 1, 0]]
EQ28_L = [[2, -1, -1, 0], [-1, 3, -1, -1], [-1, -1, 3, -1], [0, -1, -1, 2]]


def test_eq28_exact():
    topo = Topology.paper_both_way()
    assert np.array_equal(topo.adjacency, EQ28_GAMMA)
    assert np.array_equal(topo.laplacian(), EQ28_L)
    assert np.allclose(topo.laplacian_eigenvalues().real, [0, 2, 4, 4])


def test_eq20_to_eq21_follower2_leaves():
    topo = Topology.paper_fig4()
    assert np.array_equal(topo.adjacency, EQ20_GAMMA)
    assert np.array_equal(topo.laplacian(), EQ20_L)
    reduced, added = topo.remove_agent(2)
    assert np.array_equal(reduced.adjacency, EQ21_GAMMA)
    assert np.array_equal(reduced.laplacian(), EQ21_L)
    assert reduced.labels == ("L", "F1", "F3")  # follower 3 takes index 2
    assert added == [(2, 1)]  # "follower 3 links to follower 1"


def test_a_group_is_linked_to_a_follower_that_still_reaches_the_leader():
    """L - F1, F1 - F2, F1 - F3, F3 - F4, F2 - F5; F1 leaves: {F2, F5} and {F3, F4} are cut off, and F1's
    lowest surviving follower neighbour, F2, is itself cut off, so both groups link to the leader."""
    topo = Topology.from_edges(6, [(0, 1), (1, 2), (1, 3), (3, 4), (2, 5)])
    reduced, added = topo.remove_agent(1)
    assert reduced.labels == ("L", "F2", "F3", "F4", "F5")
    assert sorted(added) == [(1, 0), (2, 0)] and reduced.is_connected()


def test_removal_without_orphans_adds_no_link():
    reduced, added = Topology.paper_both_way().remove_agent(3)
    assert added == []
    assert reduced.is_connected()


def test_rewire_to_leader_and_none():
    topo = Topology.paper_fig4()
    to_leader, added = topo.remove_agent(2, rewire="leader")
    assert added == [(2, 0)] and to_leader.is_connected()
    cut, added = topo.remove_agent(2, rewire="none")
    assert added == [] and cut.unreachable_from_leader() == [2]


def test_laplacian_properties_on_random_graph():
    topo = Topology.random_geometric_like(200, 5, seed=3)
    L = topo.laplacian()
    assert np.allclose(L.sum(axis=1), 0)
    assert np.allclose(L, L.T)
    eig = np.linalg.eigvalsh(L)
    assert eig[0] == pytest.approx(0, abs=1e-9) and eig[1] > 1e-9  # connected: simple zero
    # algebraic connectivity agrees with networkx
    assert eig[1] == pytest.approx(nx.algebraic_connectivity(topo.graph(), tol=1e-10, method="tracemin_lu"), rel=1e-6)


def test_sparse_spectrum_interval_matches_dense():
    topo = Topology.random_geometric_like(300, 4, seed=1)
    dense = np.linalg.eigvalsh(topo.pinned_laplacian())
    import wingwatch.topology as module

    old = module.DENSE_SPECTRUM_LIMIT
    module.DENSE_SPECTRUM_LIMIT = 10
    try:
        lo, hi = topo.spectrum_interval(pinned=True)
        lo0, hi0 = topo.spectrum_interval(pinned=False)
    finally:
        module.DENSE_SPECTRUM_LIMIT = old
    assert lo == pytest.approx(dense[0], rel=1e-5) and hi == pytest.approx(dense[-1], rel=1e-6)
    assert lo0 == 0.0 and hi0 == pytest.approx(np.linalg.eigvalsh(topo.laplacian())[-1], rel=1e-6)


def test_pinned_laplacian_positive_definite_iff_reachable():
    topo = Topology.paper_both_way()
    assert np.linalg.eigvalsh(topo.pinned_laplacian())[0] > 0
    cut = Topology.from_edges(4, [(0, 1), (2, 3)])
    assert np.linalg.eigvalsh(cut.pinned_laplacian())[0] == pytest.approx(0, abs=1e-12)


def test_directed_graph_reachability_follows_information_flow():
    # 1 hears 0, 2 hears 1: all reachable; reversing the second edge cuts 2 off
    chain = Topology.from_edges(3, [(1, 0), (2, 1)], directed=True)
    assert chain.is_connected()
    broken = Topology.from_edges(3, [(1, 0), (1, 2)], directed=True)
    assert broken.unreachable_from_leader() == [2]
    with pytest.raises(TopologyError, match="agent F2 is not reachable"):
        broken.require_connected()


def test_the_leader_s_reach_is_refused_with_the_reason_given_and_otherwise_warned_of():
    from wingwatch.topology import CutOffAtStartWarning

    broken = Topology.from_edges(4, [(1, 0), (1, 2), (3, 2)], directed=True)  # F2 hears no one, F3 hears F2
    with pytest.raises(TopologyError, match=r"^agents F2, F3 are not reachable from the leader L: flying needs it$"):
        broken.check_leader_reach("flying needs it")
    with pytest.warns(CutOffAtStartWarning, match=r"^agents F2, F3 are not reachable from the leader L in the "
                                                  r"starting graph, and simulated so"):
        assert broken.check_leader_reach() is broken
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        chain = Topology.from_edges(3, [(1, 0), (2, 1)], directed=True)
        assert chain.check_leader_reach() is chain and chain.check_leader_reach("flying needs it") is chain


def test_the_cut_off_agents_of_a_large_graph_are_named_up_to_the_listing_limit():
    # 500 UAVs, only F1 linked to the leader: 498 cut off, the first 8 named and a count of the rest
    lonely = Topology.from_edges(500, [(0, 1)])
    with pytest.raises(TopologyError) as refused:
        lonely.require_connected()
    message = str(refused.value)
    assert message == "agents F2, F3, F4, F5, F6, F7, F8, F9 and 490 more are not connected to the leader L"


def test_without_edges_makes_a_directed_graph():
    topo = Topology.paper_both_way().without_edges([(1, 0)])  # F1 no longer hears L
    assert topo.directed
    assert topo.adjacency[1, 0] == 0 and topo.adjacency[0, 1] == 1


def test_without_edges_takes_labels_as_the_other_agent_arguments_do():
    """An edge's agents are resolved as neighbours' and remove_agent's are: a label or an index, mixed freely."""
    both = Topology.paper_both_way()
    by_index = both.without_edges([(1, 0), (3, 2)])
    for edges in ([("F1", "L"), ("F3", "F2")], [("F1", 0), (3, "F2")]):
        assert both.without_edges(edges).signature() == by_index.signature()


@pytest.mark.parametrize("edges, message", [
    ([("F1", "F9")], r"without_edges: unknown agent 'F9'; agents are L, F1, F2, F3"),
    ([(1, True)], r"without_edges: unknown agent True \(a bool: an index is an integer, a label a string\)"),
    ([(1, 0, 1)], r"without_edges: edges must be a list of agent pairs \(i, j\), i receiving from j"),
    ("F1", r"without_edges: edges must be a list of agent pairs .* got 'F1'"),
])
def test_without_edges_refuses_what_names_no_pair_of_agents(edges, message):
    with pytest.raises(TopologyError, match=message):
        Topology.paper_both_way().without_edges(edges)


@pytest.mark.parametrize("directed", ["no", 0, 1, None, "False"])
def test_directed_must_be_a_bool_not_a_value_read_as_one(directed):
    """``directed="no"`` was read as True (bool("no")), and 0 or 1 as bools too."""
    with pytest.raises(TopologyError, match=rf"directed must be True or False, got {directed!r:.4}"):
        Topology([[0, 1], [1, 0]], directed=directed)
    assert Topology([[0, 1], [1, 0]], directed=np.False_).directed is False


@pytest.mark.parametrize("adjacency", [
    [[0, 1 + 1j], [1 + 1j, 0]],
    np.array([[0, 1 + 1j], [1 + 1j, 0]]),
    np.array([[0, 1], [1, 0]], dtype=complex),
    sp.csr_array(np.array([[0, 1 + 1j], [1 + 1j, 0]])),
])
def test_a_complex_adjacency_is_refused_rather_than_its_imaginary_part_dropped(adjacency):
    with pytest.raises(TopologyError, match=r"adjacency has complex entries; the weights of eq\. 5 are real"):
        Topology(adjacency)
    with pytest.raises(TopologyError, match=r"pinning must be 2 finite non-negative gains"):
        Topology([[0, 1], [1, 0]], pinning=np.array([1 + 1j, 0]))


@pytest.mark.parametrize("value", ["x", None, True, [1.0]])
def test_a_networkx_edge_weight_that_is_no_number_is_refused_naming_the_edge_and_attribute(value):
    for graph in (nx.Graph([(0, 1, {"gain": value})]), nx.MultiDiGraph([("a", "b", {"gain": value})])):
        with pytest.raises(TopologyError, match=r"from_networkx: edge .* has the 'gain' attribute .*not a number; "
                                                r".*weight=None"):
            Topology.from_networkx(graph, weight="gain")
    assert Topology.from_networkx(nx.Graph([(0, 1, {"gain": value})]), weight=None).adjacency.tolist() == [
        [0.0, 1.0], [1.0, 0.0]]  # the attribute unread


@pytest.mark.parametrize("adjacency, message", [
    ([[0, 1], [0, 0]], "not symmetric"),
    ([[1, 1], [1, 0]], "self-loops"),
    ([[0, -1], [-1, 0]], "negative"),
    ([[0, np.nan], [np.nan, 0]], "NaN"),
    ([[0, 1, 0], [1, 0, 1]], "square"),
])
def test_bad_adjacency(adjacency, message):
    with pytest.raises(TopologyError, match=message):
        Topology(adjacency)


def test_a_networkx_broadcast_tree_keeps_its_weights_and_the_leader_reaches_every_agent():
    """DiGraph edge u -> v: v receives u's information, so Gamma[v, u] is its weight (eq. 5, i receives from j)."""
    tree = nx.DiGraph()
    tree.add_nodes_from(["c", "a", "lead", "b"])  # the leader not first: agents are lead, then c, a, b
    tree.add_weighted_edges_from([("lead", "a", 2.0), ("lead", "b", 0.5), ("a", "c", 3.0)])
    topo = Topology.from_networkx(tree, leader="lead")
    assert topo.directed and topo.labels == ("lead", "c", "a", "b") and topo.is_connected()
    by_hand = np.array([[0.0, 0.0, 0.0, 0.0],     # lead hears no one
                        [0.0, 3.0, -3.0, 0.0],    # c hears a (3)
                        [-2.0, 0.0, 2.0, 0.0],    # a hears lead (2)
                        [-0.5, 0.0, 0.0, 0.5]])   # b hears lead (0.5)
    np.testing.assert_array_equal(topo.laplacian(), by_hand)
    unweighted = Topology.from_networkx(tree, leader="lead", weight=None)
    np.testing.assert_array_equal(unweighted.adjacency, (by_hand < 0).astype(float))
    transposed = Topology(nx.to_numpy_array(tree, nodelist=["lead", "c", "a", "b"]), directed=True)
    assert transposed.unreachable_from_leader() == [1, 2, 3]  # to_numpy_array's A[u, v] is u -> v


def test_an_undirected_networkx_graph_is_symmetric_and_its_first_node_leads():
    ring = nx.cycle_graph(5)
    nx.set_edge_attributes(ring, 1.5, "gain")
    topo = Topology.from_networkx(ring, weight="gain")
    assert not topo.directed and topo.labels == ("0", "1", "2", "3", "4")
    np.testing.assert_array_equal(topo.laplacian(), 1.5 * nx.laplacian_matrix(ring, nodelist=range(5)).toarray())


@pytest.mark.parametrize("make, message", [
    (lambda: Topology(nx.path_graph(4)), r"adjacency is a networkx Graph, not a matrix: .*Topology\.from_networkx"),
    (lambda: Topology(nx.DiGraph([(0, 1)]), directed=True), r"networkx DiGraph, not a matrix"),
    (lambda: Topology.from_networkx(nx.path_graph(3), leader="L"), r"leader 'L' is not a node .*0, 1, 2"),
    (lambda: Topology.from_networkx(np.eye(2)), r"needs a networkx Graph or DiGraph, got ndarray"),
])
def test_a_networkx_graph_is_pointed_to_from_networkx(make, message):
    with pytest.raises(TopologyError, match=message):
        make()


def test_weighted_edges_are_receiver_sender_weight_and_give_the_laplacian_of_networkx():
    edges = [(1, 0, 2.5), (2, 1), (3, 2, 0.5), (3, 0, 4.0)]
    topo = Topology.from_edges(4, edges)
    graph = nx.Graph()
    graph.add_weighted_edges_from([(i, j, w) for i, j, w in [(*edge, 1.0)[:3] for edge in edges]])
    np.testing.assert_array_equal(topo.laplacian(), nx.laplacian_matrix(graph, nodelist=range(4)).toarray())
    directed = Topology.from_edges(3, [(1, 0, 2.5), (2, 1), (2, 1)], directed=True)  # a repeat of the same weight
    assert directed.adjacency.tolist() == [[0.0, 0.0, 0.0], [2.5, 0.0, 0.0], [0.0, 1.0, 0.0]]  # row: the receiver


@pytest.mark.parametrize("edges, message", [
    ([(1, 0, 2.5), (0, 1, 3.0)], r"edge \(0, 1\) \(agent 0 receiving from 1\) is given the weights 3 and 2.5 "
                                 r"\(an undirected edge is both ways\)"),
    ([(1, 0), (2, 2)], r"edges\[1\] = \(2, 2\) links agent 2 to itself \(a self-loop\)"),
    ([(1, 0, 0)], r"edge \(1, 0, 0\): the weight must be a positive finite number, got 0"),
    ([(1, 0, "2")], r"the weight must be a positive finite number, got '2'"),
    ([(1, 0, 1, 2)], r"edges must be a list of agent pairs \(i, j\) or triples \(i, j, w\)"),
])
def test_bad_weighted_edges_are_named(edges, message):
    with pytest.raises(TopologyError, match=message):
        Topology.from_edges(3, edges)


def test_disconnected_graph_is_named():
    with pytest.raises(TopologyError, match="F2, F3 are not connected"):
        Topology.from_edges(4, [(0, 1), (2, 3)]).require_connected()


def test_leader_cannot_be_removed():
    with pytest.raises(TopologyError, match="leader cannot leave"):
        Topology.paper_both_way().remove_agent(0)


@pytest.mark.parametrize("agent", [9, 4, -1])
def test_removing_an_agent_that_does_not_exist_says_so(agent):
    with pytest.raises(TopologyError, match=rf"^remove_agent: unknown agent {agent}; agents are L, F1, F2, F3 "
                                            r"\(indices 0..3\)$") as caught:
        Topology.paper_both_way().remove_agent(agent)
    assert "leader" not in str(caught.value)


@pytest.mark.parametrize("n", [2, 5, 12])
def test_generated_families_have_their_textbook_laplacian_spectra(n):
    """Path P_n: 2 - 2 cos(k pi / n); star: 0, 1 (n - 2 times), n; complete: 0, n (n - 1 times); cycle C_n:
    2 - 2 cos(2 pi k / n) (Brouwer and Haemers, Spectra of Graphs, section 1.4)."""
    k = np.arange(n)
    expected = {"line": 2 - 2 * np.cos(k * np.pi / n), "star": np.r_[0.0, np.ones(n - 2), n],
                "complete": np.r_[0.0, np.full(n - 1, float(n))]}
    if n >= 3:
        expected["ring"] = 2 - 2 * np.cos(2 * np.pi * k / n)
    for kind, spectrum in expected.items():
        topo = Topology.family(kind, n)
        assert topo.n_agents == n and not topo.directed and topo.is_connected()
        np.testing.assert_allclose(np.sort(topo.laplacian_eigenvalues().real), np.sort(spectrum), atol=1e-9)
    assert Topology.family("star", n).neighbours(0).tolist() == list(range(1, n))  # the leader is the hub


@pytest.mark.parametrize("n", [4, 9, 40, 300])
def test_the_zero_eigenvalue_of_a_path_is_exactly_zero_and_the_others_are_its_closed_form(n):
    """P_n: 2 - 2 cos(k pi / n), k = 0..n-1, sorted ascending; eigvalsh gives the k = 0 one as +-1e-15, which is
    within n eps max|lambda| of 0 and so given as 0; the smallest nonzero one, about (pi / n)^2, is kept."""
    values = Topology.family("line", n).laplacian_eigenvalues()
    assert values.dtype == np.float64 and values[0] == 0.0 and np.all(values[1:] > 0)
    np.testing.assert_allclose(values, 2 - 2 * np.cos(np.arange(n) * np.pi / n), rtol=1e-10, atol=4 * n * 2.3e-16)
    assert values[1] == pytest.approx((np.pi / n) ** 2, rel=1 / n)


@pytest.mark.parametrize("n", [3, 8])
def test_a_directed_graph_s_spectrum_is_complex_with_or_without_cycles_and_its_zero_exact(n):
    """A directed path from the leader (no cycle: L is lower triangular, so its eigenvalues are its diagonal, the
    in-degrees 0, 1, ..., 1) and a directed cycle (1 - exp(2 pi i k / n), k = 0..n-1) both come out complex."""
    chain = Topology.from_edges(n, [(k + 1, k) for k in range(n - 1)], directed=True).laplacian_eigenvalues()
    assert chain.dtype == np.complex128 and chain[0] == 0
    np.testing.assert_allclose(chain, np.r_[0.0, np.ones(n - 1)], atol=1e-6)  # 1 is defective: error eps^(1/(n-1))
    cycle = Topology.from_edges(n, [((k + 1) % n, k) for k in range(n)], directed=True).laplacian_eigenvalues()
    expected = 1 - np.exp(2j * np.pi * np.arange(n) / n)
    assert cycle.dtype == np.complex128 and cycle[0] == 0
    order = [np.lexsort((values.imag.round(9), values.real.round(9))) for values in (cycle, expected)]
    np.testing.assert_allclose(cycle[order[0]], expected[order[1]], atol=1e-12)


def test_the_random_family_is_the_ring_with_chords_and_bad_families_are_refused():
    topo = Topology.family("random", 50, mean_degree=4.0, seed=3)
    same = Topology.random_geometric_like(50, 4.0, 3)
    assert (topo.adjacency_sparse != same.adjacency_sparse).nnz == 0 and topo.is_connected()
    with pytest.raises(TopologyError, match="a ring graph needs at least 3 agents, got 2"):
        Topology.family("ring", 2)
    with pytest.raises(TopologyError, match="unknown graph family 'grid'"):
        Topology.family("grid", 9)


def _networkx_orphan_groups(g: nx.Graph | nx.DiGraph) -> list[set[int]]:
    """networkx's groups cut off from agent 0: the components without it (undirected), or the source
    strongly connected components that agent 0 does not reach (directed)."""
    if not g.is_directed():
        return sorted((set(c) for c in nx.connected_components(g) if 0 not in c), key=min)
    lost = set(g) - nx.descendants(g, 0) - {0}
    condensation = nx.condensation(g)
    sources = [set(condensation.nodes[c]["members"]) for c in condensation if condensation.in_degree(c) == 0]
    return sorted((s for s in sources if s <= lost), key=min)


def test_orphan_groups_against_networkx_components():
    """The groups cut off from the leader equal networkx's connected components without agent 0, or on a
    directed graph its source strongly connected components among the agents agent 0 does not reach."""
    from _graphs import random_topologies

    from wingwatch.topology import _orphan_groups

    for _, topology in random_topologies(seed=7, trials=40, max_agents=30, edges_per_agent=2):
        assert _orphan_groups(topology) == _networkx_orphan_groups(topology.graph())


@pytest.mark.parametrize("n, edges", [
    (5, [(1, 0), (2, 1), (3, 2), (4, 3), (1, 4)]),  # L -> F1 -> F2 -> F3 -> F4 -> F1
    (4, [(1, 0), (2, 1), (3, 2), (1, 3)]),  # L -> F1 -> F2 -> F3 -> F1
])
@pytest.mark.parametrize("rule, target", [("lowest_follower", 1), ("leader", 0)])
def test_a_directed_group_that_still_sends_but_no_longer_hears_is_relinked(n, edges, rule, target):
    """F2 leaves; F3 (and F4) still send to F1 but hear no one: F3, which heard F2, is linked, once."""
    reduced, added = Topology.from_edges(n, edges, directed=True).remove_agent(2, rule)
    assert added == [(2, target)]
    assert nx.descendants(reduced.graph(), 0) == set(range(1, n - 1))


def test_each_source_of_a_directed_group_gets_its_own_link():
    """L -> F1 -> F2, F1 -> F3, F2 -> F4 <- F3; F1 leaves: F2 and F3 both feed F4, neither hears anyone."""
    topo = Topology.from_edges(5, [(1, 0), (2, 1), (3, 1), (4, 2), (4, 3)], directed=True)
    reduced, added = topo.remove_agent(1)
    assert sorted(added) == [(1, 0), (2, 0)]  # F2 and F3; F4 hears them
    assert nx.descendants(reduced.graph(), 0) == {1, 2, 3}


def _without_link(topology: Topology, link: tuple[int, int]) -> nx.DiGraph:
    """``topology`` as networkx information flow without the flow the new link ``(i, j)`` brings i from j."""
    g = topology.graph().to_directed()
    g.remove_edge(link[1], link[0])
    return g


@pytest.mark.parametrize("rule", ["lowest_follower", "leader"])
def test_after_every_removal_the_leader_reaches_every_follower_and_each_new_link_is_needed(rule):
    """Random graphs, each follower removed in turn: networkx finds every agent reachable from the leader
    along the information flow, and without any one of the new links some agent is not."""
    from _graphs import random_topologies

    for _, topology in random_topologies(seed=11, trials=40, max_agents=16, edges_per_agent=2):
        for agent in range(1, topology.n_agents):
            reduced, added = topology.remove_agent(agent, rule)
            g = reduced.graph()
            assert nx.descendants(g, 0) == set(range(1, reduced.n_agents)), (topology.adjacency, agent)
            for link in added:
                assert len(nx.descendants(_without_link(reduced, link), 0)) < reduced.n_agents - 1, link
            assert all(reduced.adjacency[i, j] == reduced.adjacency[j, i] == 1 for i, j in added)


@pytest.mark.parametrize("build, message", [
    (lambda: Topology.family("line", 4.5), r"n_agents must be an integer >= 1, got 4.5"),
    (lambda: Topology.family("random", 6, 4.0, -1), r"seed must be an integer >= 0, got -1"),
    (lambda: Topology.family("random", 6, 4.0, 1.5), r"seed must be an integer >= 0, got 1.5"),
    (lambda: Topology.family("random", 6, np.inf), r"mean_degree must be a number in \[2, 6\] for 6 agents, got inf"),
    (lambda: Topology.family("random", 6, np.nan), r"mean_degree must be a number in \[2, 6\]"),
    (lambda: Topology.family("random", 6, 1.0), r"mean_degree must be a number in \[2, 6\]"),
    (lambda: Topology.family("random", 20, 20.0), r"mean_degree must be a number in \[2, 19\] for 20 agents"),
    (lambda: Topology.from_edges(3, [(0, 1, 2, 3)]), r"edges must be a list of agent pairs \(i, j\) or triples"),
    (lambda: Topology.from_edges(3, [(0, 1.5)]), r"agents in the edge list must be integers in 0..2, got float64"),
    (lambda: Topology.paper_both_way().neighbours(9), r"neighbours: unknown agent 9; agents are L, F1, F2, F3 "
                                                      r"\(indices 0..3\)"),
    (lambda: Topology.paper_both_way().neighbours(-1), r"neighbours: unknown agent -1; agents are"),
    (lambda: Topology.paper_both_way().without_edges([(0, 9)]), r"without_edges: unknown agent 9; agents are L, "
                                                                 r"F1, F2, F3 \(indices 0..3\)"),
    (lambda: Topology([[0, 1], [1, 0]], labels=("a", "a")), r"labels must be unique; 'a' names several agents"),
    (lambda: Topology([[0, 1], [1, 0]], labels=("L", "F/1")), r"labels: 'F/1' holds a '/', a '\\' or a NUL "
                                                               r"character; labels name figure files"),
    (lambda: Topology([[0, 1], [1, 0]], labels=("a", " ")), r"labels must be non-empty strings, got ' '"),
    (lambda: Topology([[0, 1], [1, 0]], labels=("a", 3)), r"labels must be non-empty strings, got 3"),
    (lambda: Topology([[0, 1], [1, 0]], labels="ab"), r"not the single string 'ab'"),
    (lambda: Topology.from_edges(4, [(0, 1), (1, 2), (2, 3)], labels="aabb"), r"not the single string 'aabb'"),
    (lambda: Topology.from_edges(4, [(0, 1), (1, 2), (2, 3)], labels=("a", "a", "b", "b")),
     r"labels must be unique; 'a', 'b' name several agents"),
    (lambda: Topology([[0, 1], [1, 0]], labels=("a", "b", "c")), r"labels has 3 names for 2 agents"),
])
def test_bad_family_parameters_agents_and_labels_are_named(build, message):
    with pytest.raises(TopologyError, match=message):
        build()


def test_the_default_mean_degree_suits_every_formation_size():
    """mean_degree = 6 (the scenario default) is accepted even where it exceeds N - 1, as before."""
    assert Topology.family("random", 4).n_agents == 4
    assert Topology.family("random", 30, mean_degree=2.0, seed=1).adjacency_sparse.nnz == 60  # the bare ring


@pytest.mark.parametrize("n, mean_degree", [(4, 3.0), (4, 6.0), (8, 7.0), (20, 6.0), (7, 5.5), (30, 2.0),
                                             (101, 4.5), (3, 6.0)])
def test_the_random_family_has_the_requested_number_of_links_capped_at_the_complete_graph(n, mean_degree):
    """round(mean_degree n / 2) distinct links, at most n (n - 1) / 2, the ring among them: symmetric, connected."""
    topo = Topology.family("random", n, mean_degree, seed=4)
    graph = nx.from_numpy_array(topo.adjacency)
    assert graph.number_of_edges() == min(round(mean_degree * n / 2), n * (n - 1) // 2)
    assert topo.adjacency_sparse.nnz == 2 * graph.number_of_edges()  # every link once, no self-loop
    assert not topo.directed and (topo.adjacency == topo.adjacency.T).all() and nx.is_connected(graph)
    assert all(graph.has_edge(i, (i + 1) % n) for i in range(n))


@pytest.mark.parametrize("n, mean_degree", [(6, 3.0), (7, 4.0)])
def test_the_random_family_draws_its_chords_uniformly_from_the_pairs_off_the_ring(n, mean_degree):
    """Over many seeds every non-ring pair is a chord with probability chords / non-ring pairs (even and odd n)."""
    seeds = 600
    off_ring = [(i, j) for i in range(n) for j in range(i + 2, n) if (i, j) != (0, n - 1)]
    chords = round(mean_degree * n / 2) - n
    counts = sum(Topology.family("random", n, mean_degree, seed).adjacency for seed in range(seeds))
    share = chords / len(off_ring)
    spread = 5 * np.sqrt(seeds * share * (1 - share))
    assert all(abs(counts[i, j] - seeds * share) < spread for i, j in off_ring)


def test_the_random_family_is_reproducible_from_its_seed():
    first, again, other = (Topology.family("random", 20, 6.0, seed) for seed in (3, 3, 4))
    assert first.signature() == again.signature() and first.signature() != other.signature()


def test_the_signature_is_the_same_for_one_graph_however_built_and_differs_otherwise():
    import scipy.sparse as sp

    fig4 = Topology.paper_fig4()
    dense = fig4.adjacency
    coo = sp.coo_array(dense)
    halves = sp.coo_array((np.r_[coo.data, coo.data] / 2, (np.r_[coo.row, coo.row], np.r_[coo.col, coo.col])),
                          shape=dense.shape)  # duplicates summing to the same matrix
    same = [Topology(dense), Topology(coo), Topology(sp.csr_array(halves)), Topology(sp.csr_array(dense))]
    assert all(t.signature() == fig4.signature() for t in same)
    heavier = dense.copy()
    heavier[0, 1] = heavier[1, 0] = 2.0
    assert Topology(heavier).signature() != fig4.signature()
    assert Topology(dense, labels=["L", "A", "B", "C"]).signature() != fig4.signature()
    assert Topology.paper_both_way().signature() != fig4.signature()


def test_the_largest_eigenvalue_of_a_long_path_is_bounded_within_a_tenth_of_a_percent():
    """Lanczos took 285,000 iterations (40 s) for the clustered top of a path of 10,000; the interval now ends at
    Anderson and Morley's bound when a rough estimate lies within 0.1 % of it. Against the closed form of the
    path's spectrum, 2 - 2 cos(pi k / N), and a ring's, 2 - 2 cos(2 pi k / N)."""
    import math

    import scipy.sparse.linalg as spla

    n = 3000  # above DENSE_SPECTRUM_LIMIT: the sparse path
    for family, top in (("line", 2 - 2 * math.cos(math.pi * (n - 1) / n)), ("ring", 4.0)):
        lo, hi = Topology.family(family, n).spectrum_interval()
        assert lo == 0.0 and top <= hi <= top * (1 + 1e-3)
    random = Topology.family("random", n)
    exact = spla.eigsh(random.laplacian_sparse(), k=1, which="LA", return_eigenvectors=False, tol=1e-10)[0]
    assert random.spectrum_interval()[1] == pytest.approx(exact, rel=1e-7)  # far from its bound: refined


def test_the_laplacian_upper_bound_holds_on_random_weighted_and_unweighted_graphs():
    from _graphs import random_topologies

    rng = np.random.default_rng(4)
    for _, topology in random_topologies(seed=3, trials=20, max_agents=30, edges_per_agent=3):
        if topology.directed:
            continue
        weights = np.triu(rng.uniform(0.1, 3.0, size=topology.adjacency.shape), 1)
        weighted = Topology(topology.adjacency * (weights + weights.T), directed=False)  # Gershgorin's case
        for graph in (topology, weighted):
            top = np.linalg.eigvalsh(graph.laplacian()).max() if graph.n_agents else 0.0
            assert top <= graph.laplacian_upper_bound() + 1e-9


def test_a_graph_s_spectrum_is_computed_once_and_cannot_be_changed_by_a_caller(monkeypatch):
    calls = []
    eigvalsh = np.linalg.eigvalsh
    monkeypatch.setattr(np.linalg, "eigvalsh", lambda matrix: calls.append(1) or eigvalsh(matrix))
    ring = Topology.family("ring", 6)
    first = ring.laplacian_eigenvalues()
    assert ring.laplacian_eigenvalues() is first and len(calls) == 1
    # the ring's closed form: 2 - 2 cos(2 pi k / N)
    expected = np.sort(2 - 2 * np.cos(2 * np.pi * np.arange(6) / 6))
    np.testing.assert_allclose(first.real, expected, atol=1e-12)
    assert ring.laplacian_eigenvalues(pinned=True) is not first and len(calls) == 2  # L + G, its own
    with pytest.raises(ValueError, match="read-only"):
        first[0] = 1.0


def test_a_graph_cannot_be_changed_after_its_spectrum_is_kept_nor_through_the_matrix_it_was_built_from():
    import pickle

    import scipy.sparse as sp

    given = sp.csr_array(Topology.paper_both_way().adjacency)
    ring = Topology(given)
    ring.laplacian_eigenvalues()
    with pytest.raises(ValueError, match="read-only"):
        ring.adjacency_sparse.data[:] = 2.0
    given.data[:] = 2.0  # the caller's matrix is the caller's: the Topology holds its own copy
    np.testing.assert_allclose(ring.laplacian_eigenvalues().real, [0.0, 2.0, 4.0, 4.0], atol=1e-12)
    copy = pickle.loads(pickle.dumps(ring))  # to a worker: the graph, frozen again, without the kept spectrum
    assert not copy.adjacency_sparse.data.flags.writeable and not copy.pinning.flags.writeable
    assert copy._spectra == {} and copy.signature() == ring.signature()
    np.testing.assert_allclose(copy.laplacian_eigenvalues().real, [0.0, 2.0, 4.0, 4.0], atol=1e-12)


def _weighted_networkx(directed: bool) -> nx.Graph:
    """A weighted graph of named UAVs, the leader "L" inserted neither first nor last."""
    graph = nx.DiGraph() if directed else nx.Graph()
    graph.add_nodes_from(["c", "L", "a", "b"])
    graph.add_weighted_edges_from([("L", "a", 2.0), ("a", "b", 0.5), ("L", "c", 3.0), ("c", "b", 1.0)])
    return graph


@pytest.mark.parametrize("directed", [True, False])
def test_graph_keeps_the_weights_and_labels_and_from_networkx_rebuilds_the_same_laplacian(directed):
    """graph() -> from_networkx round trip; the Laplacian also against networkx's own of the original graph (for a
    DiGraph, L = D_in - A^T with A[u, v] the weight of u -> v)."""
    original = _weighted_networkx(directed)
    topo = Topology.from_networkx(original, leader="L")
    order = ["L", "c", "a", "b"]
    adjacency = nx.to_numpy_array(original, nodelist=order)
    hears = adjacency.T if directed else adjacency
    np.testing.assert_array_equal(topo.laplacian(), np.diag(hears.sum(axis=1)) - hears)
    graph = topo.graph()
    assert dict(graph.nodes(data="label")) == dict(enumerate(order))
    named = {(order[u], order[v]): w for u, v, w in graph.edges(data="weight")}
    expected = {(u, v): w for u, v, w in original.edges(data="weight")}
    if not directed:
        named = {frozenset(pair): w for pair, w in named.items()}
        expected = {frozenset(pair): w for pair, w in expected.items()}
    assert named == expected
    again = Topology.from_networkx(graph)
    assert again.labels == topo.labels and again.directed == directed
    np.testing.assert_array_equal(again.laplacian(), topo.laplacian())


def test_from_networkx_names_agents_by_their_label_attribute_or_the_node():
    graph = nx.path_graph(3)
    graph.nodes[1]["label"] = "wing"
    assert Topology.from_networkx(graph).labels == ("0", "wing", "2")
    assert Topology.from_networkx(graph, label=None).labels == ("0", "1", "2")
    graph.nodes[2]["label"] = 7  # a GraphML file's numbers: the graph is read as before the attribute was read
    with pytest.warns(NodeLabelWarning, match=r"^the nodes' 'label' attributes cannot name the agents \(node 2's is "
                      r"7, no string\): the agents are named str\(node\); pass labels= to name them"):
        assert Topology.from_networkx(graph).labels == ("0", "1", "2")
    graph.nodes[2]["label"] = "wing"
    with pytest.warns(NodeLabelWarning, match=r"\('wing' names more than one node\)"):
        assert Topology.from_networkx(graph).labels == ("0", "1", "2")


@pytest.mark.parametrize("topology, text", [
    (Topology.from_edges(3, [(1, 0, 2.5), (2, 1)], directed=True),
     "Topology(3 agents L, F1, F2; leader L; directed, 2 edges sender -> receiver: L -> F1 w=2.5, F1 -> F2)"),
    (Topology.paper_fig4(), "Topology(4 agents L, F1, F2, F3; leader L; undirected, 4 links: L - F1, L - F2, F1 - F2, "
                            "F2 - F3)"),
    (Topology.from_edges(2, [(0, 1)], pinning=[1.0, 0.5], labels=["lead", "w"]),
     "Topology(2 agents lead, w; leader lead; undirected, 1 link: lead - w; pinning w g = 0.5)"),
    (Topology.family("star", 11),
     "Topology(11 agents L, F1, F2, F3, F4, F5, F6, F7 and 3 more; leader L; undirected, "
     "10 links: L - F1, L - F2, L - F3, L - F4, L - F5, L - F6, L - F7, L - F8 and 2 more)"),
])
def test_a_topology_reads_as_its_agents_leader_and_links_with_their_direction(topology, text):
    assert repr(topology) == str(topology) == text


def test_a_follower_is_removed_by_its_label_as_by_its_index():
    by_label, added_by_label = Topology.paper_fig4().remove_agent("F2")
    by_index, added = Topology.paper_fig4().remove_agent(2)
    assert added_by_label == added == [(2, 1)] and by_label.labels == by_index.labels == ("L", "F1", "F3")
    np.testing.assert_array_equal(by_label.adjacency, EQ21_GAMMA)


@pytest.mark.parametrize("agent, message", [
    ("F9", r"remove_agent: unknown agent 'F9'; agents are L, F1, F2, F3 \(indices 0..3\)$"),
    ("L", r"remove_agent: L, agent 0, is the leader: the leader cannot leave its own formation; the followers are "
          r"F1, F2, F3 \(indices 1..3\)$"),
    (0, r"remove_agent: L, agent 0, is the leader: the leader cannot leave"),
    (1.0, r"remove_agent: unknown agent 1.0 \(a float: an index is an integer, a label a string\); agents are L, F1, "
          r"F2, F3 \(indices 0..3\)$"),
    (True, r"remove_agent: unknown agent True \(a bool: an index is an integer, a label a string\); agents are"),
])
def test_removing_an_agent_by_a_wrong_label_or_kind_says_what_to_give(agent, message):
    with pytest.raises(TopologyError, match=f"^{message}"):
        Topology.paper_both_way().remove_agent(agent)


@pytest.mark.parametrize("topology", [Topology.paper_both_way(), Topology.family("ring", 7),
                                      Topology.random_geometric_like(30, 4.0, seed=2)])
@pytest.mark.parametrize("pinned", [False, True])
def test_an_undirected_spectrum_is_real_and_not_below_zero(topology, pinned):
    values = topology.laplacian_eigenvalues(pinned)
    matrix = topology.pinned_laplacian() if pinned else topology.laplacian()
    assert values.dtype == np.float64 and values.min() >= 0.0
    np.testing.assert_allclose(values, np.sort(np.linalg.eigvals(matrix).real), atol=1e-9)


def test_a_directed_spectrum_stays_complex():
    ring = Topology.from_edges(3, [(1, 0), (2, 1), (0, 2)], directed=True)
    values = ring.laplacian_eigenvalues()
    assert values.dtype == np.complex128
    np.testing.assert_allclose(values, [0.0, 1.5 - np.sqrt(3) / 2 * 1j, 1.5 + np.sqrt(3) / 2 * 1j], atol=1e-12)


def test_a_self_loop_in_an_edge_list_is_refused_naming_the_edge_and_the_agent():
    """It said "edge list contains a self-loop (i, i)", literally."""
    with pytest.raises(TopologyError) as caught:
        Topology.from_edges(3, [(1, 0), (2, 1, 2.0), (2, 2)])
    assert str(caught.value) == ("edges[2] = (2, 2) links agent 2 to itself (a self-loop): an edge joins two "
                                 "different agents (eq. 5 sets Gamma_ii = 0); remove it")


@pytest.mark.parametrize("topology", [Topology.paper_fig4(),
                                      Topology.from_edges(3, [(1, 0, 2.5), (2, 1)], directed=True),
                                      Topology.from_edges(3, [(1, 0), (2, 1)], labels=("lead", "2", "1"))])
def test_neighbours_by_label_are_the_nonzero_entries_of_the_agent_s_adjacency_row(topology):
    """Agent i receives from j exactly where Gamma[i, j] != 0 (eq. 5), whether i is given by index or by label;
    the labels "2" and "1" of the third graph name the agents 1 and 2, not the indices 2 and 1."""
    gamma = topology.adjacency
    for i, label in enumerate(topology.labels):
        expected = [j for j in range(topology.n_agents) if gamma[i, j] != 0]
        assert topology.neighbours(label).tolist() == topology.neighbours(i).tolist() == expected
        assert topology.neighbours(np.int64(i)).tolist() == expected
    if "1" in topology.labels:  # the label "1" is agent 2, hearing agent 1 (labelled "2") only
        assert topology.neighbours("1").tolist() == [1] and topology.neighbours(1).tolist() == [0, 2]


@pytest.mark.parametrize("agent, said", [
    ("F9", "unknown agent 'F9'"),
    ("f1", "unknown agent 'f1'"),  # a label is matched exactly
    ("", "unknown agent ''"),
    (4, "unknown agent 4"),
    (-1, "unknown agent -1"),
    ("2", "unknown agent '2' (a string, read as a label; the index 2 is the integer 2)"),
    (True, "unknown agent True (a bool: an index is an integer, a label a string)"),
    (np.bool_(False), "unknown agent np.False_ (a bool: an index is an integer, a label a string)"),
    (1.0, "unknown agent 1.0 (a float: an index is an integer, a label a string)"),
    (np.float64(2.0), f"unknown agent {np.float64(2.0)!r} (a float64: an index is an integer, a label a string)"),
    (None, "unknown agent None (a NoneType: an index is an integer, a label a string)"),
])
def test_an_agent_that_is_no_label_nor_index_is_refused_naming_it_and_the_formation(agent, said):
    """neighbours, remove_agent and a scenario's agent fields give the same message, after what gave the agent."""
    topology = Topology.paper_fig4()
    ending = "; agents are L, F1, F2, F3 (indices 0..3)"
    for call, where in [(topology.neighbours, "neighbours"), (topology.remove_agent, "remove_agent")]:
        with pytest.raises(TopologyError) as caught:
            call(agent)
        assert str(caught.value) == f"{where}: {said}{ending}"
    with pytest.raises(ScenarioError) as caught:
        parse_scenario({"name": "agents"}).agent_index(agent, "faults[0]", topology)
    assert str(caught.value) == f"invalid scenario:\n  faults[0].agent: {said}{ending}"


def test_the_resolver_names_every_unknown_agent_once_and_lists_a_large_formation_s_first_labels():
    topology = Topology.family("line", 20)
    with pytest.raises(TopologyError) as caught:
        agent_indices(["F3", "F99", 20, 1.5], topology.labels)
    assert str(caught.value) == ("unknown agents 'F99', 20, 1.5 (a float: an index is an integer, a label a string); "
                                 "agents are L, F1, F2, F3, F4, F5, F6, F7 and 12 more (indices 0..19)")
    assert agent_indices(["F19", 0, np.int32(7), "F7"], topology.labels) == [19, 0, 7, 7]
    assert agent_index("F12", topology.labels) == agent_index(np.uint8(12), topology.labels) == 12
    table = {label: k for k, label in enumerate(topology.labels)}  # built once by a caller of many look-ups
    assert agent_indices(["F19", 0, np.int32(7), "F7"], table) == [19, 0, 7, 7]
    with pytest.raises(TopologyError) as from_table:
        agent_indices(["F3", "F99", 20, 1.5], table)
    assert str(from_table.value) == str(caught.value)


def test_a_one_uav_formation_has_no_follower_to_remove():
    alone = Topology([[0.0]])
    with pytest.raises(TopologyError, match=r"^remove_agent: L, agent 0, is the leader: the leader cannot leave its "
                                            r"own formation; the formation has no follower$"):
        alone.remove_agent("L")
    assert alone.neighbours("L").tolist() == []
