"""The certified set of graph eigenvalues: an interval or a convex polygon.

The design LMI is affine in the Laplacian eigenvalue lambda, so a condition
that holds at the corners of a convex set holds on the whole set. A
:class:`SpectrumRegion` is that set: an interval ``[lo, hi]`` on the real axis
for undirected graphs (symmetric L or L + G), or a convex polygon in the
complex plane for directed graphs. Its corners (``vertices``) are the only
points where the design imposes its conditions, which is why the design
problem does not grow with the number of agents.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from wingwatch.errors import DesignError, TopologyError
from wingwatch.formatting import complex_number, number
from wingwatch.topology import Topology

__all__ = ["SpectrumRegion", "gershgorin_disks"]

#: Number of support directions of the polygon that bounds a complex spectrum.
POLYGON_SIDES = 8
#: Directed graphs up to this size get the polygon from their dense eigenvalues
#: (a non-symmetric eigenproblem, O(N^3)); larger ones from Gershgorin disks.
DIRECTED_DENSE_LIMIT = 500


@dataclass(frozen=True)
class SpectrumRegion:
    """A convex set of Laplacian eigenvalues certified by a design.

    Use the constructors :meth:`interval`, :meth:`polygon` or
    :meth:`from_topology` rather than the raw fields.

    Attributes
    ----------
    vertices : ndarray of complex
        Corners of the set: ``[lo, hi]`` for an interval, the corners of a
        convex polygon in counter-clockwise order otherwise.
    pinned : bool
        True when the eigenvalues are those of the leader-pinned ``L + G``.
    margin : float
        Absolute enlargement applied when the region was built from a graph.

    Examples
    --------
    >>> region = SpectrumRegion.interval(0.0, 4.0)
    >>> region.contains([0.0, 2.0, 4.0]), region.contains([4.5])
    (True, False)
    >>> region.vertices.real.tolist()
    [0.0, 4.0]
    """

    vertices: np.ndarray
    pinned: bool = False
    margin: float = 0.0

    def __post_init__(self) -> None:
        vertices = _laplacian_points(self.vertices, "SpectrumRegion vertices")
        if vertices.size == 2 and np.all(vertices.imag == 0) and vertices[0].real > vertices[1].real:
            raise DesignError(f"SpectrumRegion interval vertices must be [lo, hi] with lo <= hi, got "
                              f"[{number(vertices[0].real)}, {number(vertices[1].real)}]")
        if vertices.size >= 3 and not _is_convex_ccw(vertices):
            raise DesignError("SpectrumRegion vertices must be the corners of a convex polygon in "
                              "counter-clockwise order; use SpectrumRegion.polygon(points) for arbitrary points")
        if not isinstance(self.pinned, (bool, np.bool_)):
            raise DesignError(f"SpectrumRegion pinned must be true or false, got {self.pinned!r}")
        margin = self.margin
        if isinstance(margin, (bool, np.bool_)) or not isinstance(margin, numbers.Real) \
                or not np.isfinite(margin) or margin < 0:
            raise DesignError(f"SpectrumRegion margin must be a non-negative number, got {margin!r}")
        vertices.setflags(write=False)
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "pinned", bool(self.pinned))
        object.__setattr__(self, "margin", float(margin))

    # constructors -------------------------------------------------------
    @classmethod
    def interval(cls, lo: float, hi: float, pinned: bool = False, margin: float = 0.0) -> "SpectrumRegion":
        """The real interval ``[lo, hi]`` (undirected graphs)."""
        try:
            lo, hi = float(lo), float(hi)
        except (TypeError, ValueError):
            raise DesignError(f"spectrum interval ends lo and hi must be real numbers, got lo = {lo!r}, "
                              f"hi = {hi!r}") from None
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
            raise DesignError(f"spectrum interval needs finite lo <= hi, got [{lo}, {hi}]")
        if lo < 0:
            raise DesignError(f"Laplacian eigenvalues are non-negative; interval starts at {lo}")
        return cls(np.array([lo, hi], dtype=complex), pinned=pinned, margin=margin)

    @classmethod
    def polygon(cls, vertices, pinned: bool = False, margin: float = 0.0) -> "SpectrumRegion":
        """The convex hull of complex ``vertices`` (directed graphs).

        The hull must be symmetric about the real axis: a complex vertex comes with its conjugate (or lies in the
        hull of the others' conjugates), as the eigenvalues of a real L or L + G do.
        """
        return cls._polygon(_laplacian_points(vertices, "polygon vertices"), pinned, margin, "polygon vertices")

    @classmethod
    def _polygon(cls, points: np.ndarray, pinned: bool, margin: float, subject: str) -> "SpectrumRegion":
        """:meth:`polygon` of checked ``points``; a hull not symmetric about the real axis is refused naming
        ``subject``."""
        if np.all(np.abs(points.imag) <= 1e-12 * max(1.0, np.abs(points).max())):
            return cls.interval(max(points.real.min(), 0.0), points.real.max(), pinned, margin)
        region = cls(_convex_hull(points), pinned=pinned, margin=margin)
        lonely = [z for z in region.vertices if not region.contains([np.conj(z)])]
        if lonely:
            raise DesignError(f"{subject} must come with their complex conjugates (the eigenvalues of a real L or "
                              f"L + G do): the region's corner {complex_number(lonely[0])} has its conjugate "
                              f"{complex_number(np.conj(lonely[0]))} outside it")
        return region

    @classmethod
    def covering_disks(cls, centers, radii, pinned: bool = False, margin: float = 0.0,
                       sides: int = POLYGON_SIDES) -> "SpectrumRegion":
        """A polygon with ``sides`` edges that contains every disk |z - c| <= r.

        Edge k is the supporting line of the union of the disks in direction
        ``2 pi k / sides``; edge 0 faces the positive real axis, so the
        leftmost edge is vertical and does not cross below the smallest
        ``Re(c) - r``. The polygon is then cut at Re = 0 (Laplacian
        eigenvalues have non-negative real parts), so it contains the part of
        every disk in the closed right half-plane.

        ``radii`` is one non-negative number for every disk or one per centre; ``sides`` an integer of at
        least 3 (two opposite edges bound nothing); the disks must come with their conjugates'.
        """
        centers = _finite_array(centers, "covering_disks centers", complex)
        radii = _finite_array(radii, "covering_disks radii", float, scalar=True)
        if radii.ndim and radii.size != centers.size:
            raise DesignError(f"covering_disks radii must be one number or one per centre ({centers.size}), "
                              f"got {radii.size}")
        if np.any(radii < 0):
            raise DesignError(f"covering_disks radii must be non-negative, got {number(radii.min())}")
        radii = np.broadcast_to(radii, centers.shape)
        if isinstance(sides, (bool, np.bool_)) or not isinstance(sides, (int, np.integer)) or sides < 3:
            raise DesignError(f"covering_disks sides must be an integer of at least 3, got {sides!r}")
        angles = 2 * np.pi * np.arange(sides) / sides
        normals = np.exp(1j * angles)
        support = np.array([np.max((np.conj(u) * centers).real + radii) for u in normals])
        corners = []
        for k in range(sides):
            u1, u2, h1, h2 = normals[k], normals[(k + 1) % sides], support[k], support[(k + 1) % sides]
            matrix = np.array([[u1.real, u1.imag], [u2.real, u2.imag]])
            x, y = np.linalg.solve(matrix, [h1, h2])
            corners.append(x + 1j * y)
        return cls._polygon(_laplacian_points(_clip_right_half_plane(np.array(corners)), "covering polygon"),
                            pinned, margin, "covering_disks centers")

    @classmethod
    def from_topology(cls, topology: Topology, pinned: bool = False, margin: float = 0.0) -> "SpectrumRegion":
        """The region certified for ``topology`` (eigenvalues of L, or of L + G if ``pinned``).

        Undirected graphs give ``[lambda_min, lambda_max]`` (sparse Lanczos for
        large graphs). Directed graphs give a polygon with at most
        ``POLYGON_SIDES`` corners around the eigenvalues (dense eigenvalues up
        to ``DIRECTED_DENSE_LIMIT`` agents, Gershgorin disks beyond). ``margin``
        (same units as the eigenvalues) enlarges the region, so a design also
        covers nearby graphs.
        """
        margin = float(margin)
        if not np.isfinite(margin) or margin < 0:
            raise DesignError(f"spectrum margin must be a non-negative number, got {margin}")
        if not topology.directed:
            lo, hi = topology.spectrum_interval(pinned=pinned)
            lo = lo if pinned else 0.0  # L 1 = 0: zero is always an eigenvalue of L
            return cls.interval(max(lo - margin, 0.0), hi + margin, pinned, margin)
        if topology.n_agents <= DIRECTED_DENSE_LIMIT:
            values = topology.laplacian_eigenvalues(pinned=pinned)
            scale = max(1.0, float(np.abs(values).max()))
            if np.all(np.abs(values.imag) <= 1e-9 * scale):
                return cls.interval(max(values.real.min() - margin, 0.0), values.real.max() + margin,
                                    pinned, margin)
            return cls.covering_disks(values, margin, pinned=pinned, margin=margin)
        centers, radii = gershgorin_disks(topology, pinned)
        return cls.covering_disks(centers, radii + margin, pinned=pinned, margin=margin)

    # queries --------------------------------------------------------------
    @property
    def is_interval(self) -> bool:
        """True for a real interval (two real vertices)."""
        return self.vertices.size == 2 and bool(np.all(self.vertices.imag == 0))

    @property
    def scale(self) -> float:
        """Largest eigenvalue modulus in the region (at least 1), for tolerances."""
        return max(1.0, float(np.abs(self.vertices).max()))

    def contains(self, eigenvalues, rel_tol: float = 1e-9) -> bool:
        """True when every eigenvalue lies in the region (to ``rel_tol`` of its scale)."""
        values = np.asarray(eigenvalues, dtype=complex).reshape(-1)
        tol = rel_tol * max(self.scale, float(np.abs(values).max(initial=0.0)))
        if self.is_interval:
            lo, hi = self.vertices.real
            return bool(np.all((np.abs(values.imag) <= tol) & (values.real >= lo - tol)
                               & (values.real <= hi + tol)))
        v = self.vertices
        if v.size <= 2:  # a point or a segment in the complex plane
            return bool(np.all(_distance_to_segment(values, v[0], v[-1]) <= tol))
        return bool(np.all(self._edge_distances(values) >= -tol))

    def contains_disks(self, centers, radii, rel_tol: float = 1e-9) -> bool:
        """True when every disk |z - c| <= r lies in the polygon (False for an interval unless r = 0).

        A disk lies in a convex polygon exactly when its centre is at least r
        inside every edge's line.
        """
        centers = np.asarray(centers, dtype=complex).reshape(-1)
        radii = np.broadcast_to(np.asarray(radii, dtype=float), centers.shape)
        if self.is_interval or self.vertices.size <= 2:
            return bool(np.all(radii <= 0.0)) and self.contains(centers, rel_tol)
        tol = rel_tol * max(self.scale, float(np.abs(centers).max(initial=0.0) + radii.max(initial=0.0)))
        return bool(np.all(self._edge_distances(centers) >= radii[:, None] - tol))

    def _edge_distances(self, points: np.ndarray) -> np.ndarray:
        """(points, edges) signed distances of ``points`` to the polygon's edge lines, positive inside.

        The polygon is counter-clockwise, so its inside is to the left of every edge.
        """
        v = self.vertices
        edges = np.roll(v, -1) - v
        return (np.conj(edges)[None, :] * (points[:, None] - v[None, :])).imag / np.abs(edges)[None, :]

    def sample(self, n_points: int = 64) -> np.ndarray:
        """Points covering the region: a uniform grid of an interval, or the
        polygon's boundary plus a ring of interior points."""
        if self.is_interval:
            lo, hi = self.vertices.real
            return np.linspace(lo, hi, max(n_points, 2)).astype(complex)
        v = self.vertices
        per_edge = max(2, n_points // (2 * v.size))
        t = np.linspace(0.0, 1.0, per_edge, endpoint=False)
        boundary = (v[:, None] + np.outer(np.roll(v, -1) - v, t)).reshape(-1)
        centre = v.mean()
        interior = centre + 0.5 * (boundary - centre)
        return np.concatenate([boundary, interior, [centre]])

    def describe(self) -> str:
        """One line naming the region, e.g. ``interval [0, 4] of L``."""
        which = "L + G" if self.pinned else "L"
        if self.is_interval:
            lo, hi = self.vertices.real
            return f"interval [{number(lo, '.6g')}, {number(hi, '.6g')}] of the eigenvalues of {which}"
        corners = ", ".join(complex_number(z) for z in self.vertices)
        return f"polygon with corners {corners} containing the eigenvalues of {which}"

    def to_dict(self) -> dict:
        """Plain JSON form: kind, vertices as [re, im] pairs, pinned, margin."""
        out = {"kind": "interval" if self.is_interval else "polygon",
               "vertices": [[float(z.real), float(z.imag)] for z in self.vertices],
               "pinned": self.pinned, "margin": self.margin}
        if self.is_interval:
            out["lo"], out["hi"] = (float(x) for x in self.vertices.real)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "SpectrumRegion":
        """Inverse of :meth:`to_dict`."""
        if not isinstance(data, dict):
            raise DesignError(f"spectrum_region must be a mapping, got {type(data).__name__}")
        try:
            vertices = np.array([complex(float(re), float(im)) for re, im in data["vertices"]])
        except (KeyError, TypeError, ValueError) as exc:
            raise DesignError(f"spectrum_region must have vertices as [re, im] pairs: {exc}") from None
        pinned, margin, kind = data.get("pinned", False), data.get("margin", 0.0), data.get("kind")
        if not isinstance(pinned, bool):
            raise DesignError(f"spectrum_region pinned must be true or false, got {pinned!r}")
        if isinstance(margin, bool) or not isinstance(margin, numbers.Real) or not np.isfinite(margin) \
                or margin < 0:
            raise DesignError(f"spectrum_region margin must be a non-negative number, got {margin!r}")
        if kind not in (None, "interval", "polygon"):
            raise DesignError(f"spectrum_region kind must be 'interval' or 'polygon', got {kind!r}")
        if vertices.size == 0:
            raise DesignError("spectrum_region vertices must not be empty")
        if kind == "interval":
            return cls.interval(vertices.real.min(), vertices.real.max(), pinned, margin)
        return cls.polygon(vertices, pinned, margin)


def _laplacian_points(values, subject: str) -> np.ndarray:
    """``values`` as a flat array of candidate Laplacian eigenvalues (complex), or a DesignError naming ``subject``.

    Laplacian eigenvalues have non-negative real parts: a real part below 0
    by no more than round-off (1e-9 of the largest modulus, at least 1) is
    set to 0, a more negative one is refused, as are non-numbers, an empty
    array and non-finite values.
    """
    try:
        points = np.asarray(values, dtype=complex).reshape(-1)
    except (TypeError, ValueError):
        raise DesignError(f"{subject} must be an array of (complex) numbers, got "
                          f"{type(values).__name__} {values!r}") from None
    if points.size == 0 or not np.all(np.isfinite(points)):
        raise DesignError(f"{subject} must be a non-empty array of finite (complex) numbers, got {values!r}")
    scale = max(1.0, float(np.abs(points).max()))
    if points.real.min() < -1e-9 * scale:
        raise DesignError(f"{subject} must have non-negative real parts (Laplacian eigenvalues do), got a "
                          f"vertex with real part {number(points.real.min(), '.6g')}")
    return np.where(points.real < 0, 1j * points.imag, points)  # rounding noise to 0


def _finite_array(values, subject: str, dtype, scalar: bool = False) -> np.ndarray:
    """``values`` as a non-empty flat array of finite numbers of ``dtype`` (a 0-d one if ``scalar`` and it is
    one number), or a DesignError naming ``subject``."""
    try:
        array = np.asarray(values, dtype=dtype)
    except (TypeError, ValueError):
        raise DesignError(f"{subject} must be an array of numbers, got {type(values).__name__} {values!r}") from None
    if not (scalar and array.ndim == 0):
        array = array.reshape(-1)
    if array.size == 0 or not np.all(np.isfinite(array)):
        raise DesignError(f"{subject} must be a non-empty array of finite numbers, got {values!r}")
    return array


def _distance_to_segment(z: np.ndarray, a: complex, b: complex) -> np.ndarray:
    """Distance from each point z to the segment [a, b] of the complex plane."""
    d = b - a
    if d == 0:
        return np.abs(z - a)
    t = np.clip(((z - a) * np.conj(d)).real / abs(d) ** 2, 0.0, 1.0)
    return np.abs(z - (a + t * d))


def _is_convex_ccw(v: np.ndarray) -> bool:
    """True when the closed polygon v turns left (or goes straight) at every corner."""
    edges = np.roll(v, -1) - v
    turns = (np.conj(edges) * np.roll(edges, -1)).imag
    return bool(np.all(turns >= -1e-9 * max(1.0, float(np.abs(v).max())) ** 2))


def _clip_right_half_plane(v: np.ndarray) -> np.ndarray:
    """The corners of convex polygon v cut to Re >= 0 (Sutherland-Hodgman with one edge)."""
    out = []
    for a, b in zip(v, np.roll(v, -1)):
        if a.real >= 0:
            out.append(a)
        if (a.real >= 0) != (b.real >= 0):
            t = a.real / (a.real - b.real)
            out.append(1j * (a.imag + t * (b.imag - a.imag)))
    return np.array(out)


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """Corners of the convex hull of complex points, counter-clockwise (monotone chain)."""
    pts = sorted(set((round(z.real, 14), round(z.imag, 14)) for z in points))
    if len(pts) <= 2:
        return np.array([complex(*p) for p in pts])

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array([complex(*p) for p in lower[:-1] + upper[:-1]])


def region_for(target, pinned: bool = False) -> SpectrumRegion:
    """A :class:`SpectrumRegion` from a region, a topology or explicit eigenvalues."""
    if isinstance(target, SpectrumRegion):
        return target
    if isinstance(target, Topology):
        return SpectrumRegion.from_topology(target, pinned=pinned)
    try:
        values = np.asarray(target, dtype=complex).reshape(-1)
    except (TypeError, ValueError):
        raise DesignError("expected a SpectrumRegion, a Topology or an array of eigenvalues, "
                          f"got {type(target).__name__}") from None
    if values.size == 0:
        raise TopologyError("no Laplacian eigenvalues given")
    return SpectrumRegion.polygon(values, pinned=pinned)


def gershgorin_disks(topology: Topology, pinned: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Distinct Gershgorin disks (centres, radii) of L, or of L + G if ``pinned``.

    Row i of L = D - Gamma has d_i on the diagonal and off-diagonal entries
    summing to d_i in modulus, so every eigenvalue lies in a disk centred
    d_i + g_i of radius d_i (g_i = 0 for L). O(edges), for graphs too large
    for a dense eigenproblem.
    """
    degree = np.asarray(topology.adjacency_sparse.sum(axis=1)).reshape(-1)
    offset = topology.pinning if pinned else np.zeros_like(degree)
    pairs = np.unique(np.column_stack([degree + offset, degree]), axis=0)
    return pairs[:, 0], pairs[:, 1]
