"""Formation shapes: the slot of every follower in the leader's frame.

A slot is the desired position of a follower relative to the leader,
expressed in the leader's heading frame: ``forward`` along the leader's
heading psi_L and ``left`` 90 degrees counter-clockwise from it (the X-Y
plane of eq. 1 with psi measured from the X axis towards Y). The leader's own
slot is the origin. With R(psi) the rotation by psi, the slot point of
follower i is

    P_slot,i = P_L + R(psi_L) o_i,

and the relative distance error of eq. 1, generalised to a desired offset, is
e_Fi = P_slot,i - P_Fi (eq. 1 has o_i = 0, e_Fi = P_L - P_Fi).

Shapes (``n_agents`` counts the leader):

- ``paper``: four UAVs in a diamond (F1 back-left, F2 back-right, F3 behind
  both). The paper does not print the geometry; this is our choice, sized by
  ``spacing``.
- ``v``: followers alternately on the left and right arm of a V swept back
  by ``angle_deg`` from the leader's backward axis.
- ``echelon``: all followers on one arm (``side`` = left or right).
- ``line``: line abreast, alternately left and right of the leader.
- ``column``: line astern (trail), one behind the other.
- ``explicit``: offsets given one per follower.

Examples
--------
>>> slot_offsets("v", 5, spacing=10.0, angle_deg=90.0).round(6).tolist()
[[0.0, 0.0], [-0.0, 10.0], [-0.0, -10.0], [-0.0, 20.0], [-0.0, -20.0]]
"""

from __future__ import annotations

from typing import Literal, Sequence

import numpy as np

from wingwatch.errors import ScenarioError

__all__ = ["FormationShape", "slot_offsets", "check_slots", "assign_slots", "nearest_neighbours",
           "DIRECT_NEIGHBOUR_POINTS"]

FormationShape = Literal["paper", "v", "echelon", "line", "column", "explicit"]
SHAPES = ("paper", "v", "echelon", "line", "column", "explicit")


def _arm(k: np.ndarray, spacing: float, angle_deg: float, sign: np.ndarray) -> np.ndarray:
    """Offsets of the k-th UAV on an arm swept back by ``angle_deg`` (sign +1 left, -1 right)."""
    angle = np.radians(angle_deg)
    return np.column_stack([-k * spacing * np.cos(angle), sign * k * spacing * np.sin(angle)])


def slot_offsets(shape: FormationShape, n_agents: int, spacing: float = 30.0, angle_deg: float = 45.0,
                 side: Literal["left", "right"] = "left",
                 offsets: Sequence[Sequence[float]] | None = None) -> np.ndarray:
    """Slot offsets (forward, left) in m of every agent, leader first, shape (n_agents, 2).

    Parameters
    ----------
    shape : {"paper", "v", "echelon", "line", "column", "explicit"}
    n_agents : int
        Number of UAVs including the leader (>= 1; ``paper`` needs 4).
    spacing : float
        Distance between neighbouring slots along an arm (m), > 0.
    angle_deg : float
        Sweep of a V or echelon arm from the leader's backward axis (deg), in (0, 180).
    side : {"left", "right"}
        Arm of an echelon.
    offsets : sequence of (forward, left), optional
        The n_agents - 1 follower offsets of ``explicit`` (m).

    Raises
    ------
    ScenarioError
        Unknown shape, wrong number of explicit offsets, non-positive spacing
        or an angle outside (0, 180) degrees.
    """
    if shape not in SHAPES:
        raise ScenarioError(f"formation shape {shape!r} is unknown; use one of {list(SHAPES)}")
    if not (isinstance(n_agents, (int, np.integer)) and n_agents >= 1):
        raise ScenarioError(f"n_agents must be an integer >= 1, got {n_agents!r}")
    if shape != "explicit":
        if not (np.isfinite(spacing) and spacing > 0):
            raise ScenarioError(f"formation spacing must be > 0 m, got {spacing}")
        if not 0.0 < angle_deg < 180.0:
            raise ScenarioError(f"formation angle_deg must be in (0, 180) degrees, got {angle_deg}")
    k = np.arange(1, n_agents, dtype=float)
    if shape == "paper":
        if n_agents != 4:
            raise ScenarioError(f"the paper's formation has 4 UAVs (L, F1, F2, F3); the scenario has {n_agents}")
        followers = spacing * np.array([[-1.0, 1.0], [-1.0, -1.0], [-2.0, 0.0]])
    elif shape == "v":
        rank = np.ceil(k / 2.0)
        followers = _arm(rank, spacing, angle_deg, np.where(k % 2 == 1, 1.0, -1.0))
    elif shape == "echelon":
        followers = _arm(k, spacing, angle_deg, np.full(k.shape, 1.0 if side == "left" else -1.0))
    elif shape == "line":
        rank = np.ceil(k / 2.0)
        followers = np.column_stack([np.zeros_like(k), np.where(k % 2 == 1, 1.0, -1.0) * rank * spacing])
    elif shape == "column":
        followers = np.column_stack([-k * spacing, np.zeros_like(k)])
    else:
        followers = _explicit(offsets, n_agents)
    return np.vstack([np.zeros((1, 2)), followers.reshape(-1, 2)])


def _explicit(offsets, n_agents: int) -> np.ndarray:
    if offsets is None:
        raise ScenarioError("formation shape 'explicit' needs offsets, one [forward, left] pair (m) per follower")
    values = np.asarray(offsets, dtype=float)
    if values.ndim != 2 or values.shape[1] != 2:
        raise ScenarioError(f"formation offsets must be a list of [forward, left] pairs, got shape {values.shape}")
    if values.shape[0] != n_agents - 1:
        raise ScenarioError(f"formation offsets has {values.shape[0]} entries; the formation has "
                            f"{n_agents - 1} followers (the leader's slot is the origin)")
    if not np.all(np.isfinite(values)):
        raise ScenarioError("formation offsets must be finite")
    return values


#: Up to this many points, :func:`nearest_neighbours` compares every pair (a k-d tree costs more below,
#: and importing scipy.spatial takes a quarter of a second at every start of a process).
DIRECT_NEIGHBOUR_POINTS = 256


def nearest_neighbours(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m) from each of (n, 2) points (n >= 2) to its nearest other point, and that point's index.

    Every pair up to ``DIRECT_NEIGHBOUR_POINTS`` points, a k-d tree above.
    Ties go to the lower index.

    Examples
    --------
    >>> distance, index = nearest_neighbours(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]]))
    >>> distance.tolist(), index.tolist()
    ([5.0, 1.0, 1.0], [1, 2, 1])
    """
    n = points.shape[0]
    if n <= DIRECT_NEIGHBOUR_POINTS:
        distance = np.hypot(points[:, None, 0] - points[None, :, 0], points[:, None, 1] - points[None, :, 1])
        np.fill_diagonal(distance, np.inf)
        index = np.argmin(distance, axis=1)
        return distance[np.arange(n), index], index
    from scipy.spatial import cKDTree

    distance, index = cKDTree(points).query(points, k=2)
    return distance[:, 1], index[:, 1]


def check_slots(offsets: np.ndarray, min_separation: float) -> None:
    """Refuse slots closer than ``min_separation`` (m) to each other or to the leader.

    Raises
    ------
    ScenarioError
        Naming the lowest-numbered agent (0 = leader) whose slot overlaps
        another, and the agent whose slot is nearest to it.
    """
    if offsets.shape[0] < 2:
        return
    distance, index = nearest_neighbours(offsets)
    overlapping = np.flatnonzero(distance < min_separation)
    if overlapping.size:
        i = int(overlapping[0])
        j = int(index[i])
        raise ScenarioError(f"formation slots of agents {min(i, j)} and {max(i, j)} overlap: {distance[i]:.3g} m "
                            f"apart, less than min_slot_separation = {min_separation} m")


def assign_slots(current: np.ndarray, candidates: np.ndarray, neighbours: int = 16,
                 dense_limit: int = 4_000_000) -> np.ndarray:
    """Give each of ``current`` (n, 2) slots one of ``candidates`` (m >= n, 2), minimising the sum of squared distances.

    This is the assignment of Turpin, Michael and Kumar ("CAPT: Concurrent
    assignment and planning of trajectories for multiple robots", IJRR
    33(1), 2014): with it, followers that move to their new slots on
    straight lines, all starting and arriving together, stay apart whenever
    start and goal points are separated by more than 2 sqrt(2) times their
    radius. Unlike the sum of (unsquared) distances, it also prefers a chain
    of short moves to one long move through an occupied slot. It is the
    reassignment rule of the formation (docs/flight.md, section 8).

    Solved exactly by the Hungarian method (scipy's linear_sum_assignment)
    when the cost matrix has at most ``dense_limit`` entries (2,000
    followers). Larger formations use a sparse min-weight bipartite matching
    over the ``neighbours`` nearest candidates of each slot (k-d tree): the
    optimum among those edges, which is the exact optimum whenever the
    optimal assignment moves nobody to a slot outside its nearest ones
    (falling back to the dense method if that sparse graph has no full matching).

    Returns
    -------
    ndarray of int, shape (n,)
        Index into ``candidates`` for every current slot.

    Examples
    --------
    A column closing up after its second UAV left: everyone moves up one
    place, rather than the last one flying through the others to the gap.

    >>> assign_slots(np.array([[-10.0, 0.0], [-30.0, 0.0], [-40.0, 0.0]]),
    ...              np.array([[-10.0, 0.0], [-20.0, 0.0], [-30.0, 0.0]])).tolist()
    [0, 1, 2]
    """
    from scipy.optimize import linear_sum_assignment
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import min_weight_full_bipartite_matching
    from scipy.spatial import cKDTree

    n, m = current.shape[0], candidates.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    k = min(m, neighbours)
    if n * m > dense_limit and k < m:
        distance, index = cKDTree(candidates).query(current, k=k)
        # + 1: a zero distance would be dropped as a structural zero; a constant
        # added to every edge does not change which full matching is cheapest
        graph = csr_array(((distance ** 2 + 1.0).ravel(), (np.repeat(np.arange(n), k), index.ravel())), shape=(n, m))
        try:
            rows, cols = min_weight_full_bipartite_matching(graph)
            order = np.empty(n, dtype=np.int64)
            order[rows] = cols
            return order
        except ValueError:
            pass  # no full matching among the nearest candidates: solve densely
    cost = (current[:, None, 0] - candidates[None, :, 0]) ** 2 + (current[:, None, 1] - candidates[None, :, 1]) ** 2
    rows, cols = linear_sum_assignment(cost)
    order = np.empty(n, dtype=np.int64)
    order[rows] = cols
    return order
