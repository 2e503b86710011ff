"""Polyhedral solids: triangle meshes checked as the geometry they are.

A triangle mesh is a polyhedron: its faces are planar entities bounded by
straight-edged loops, the paper's Type II entities. :class:`TriangleMesh`
cleans a mesh once (exact duplicate vertices welded, degenerate triangles
dropped and counted, closedness and orientation decided from its edges,
never guessed) and carries a box hierarchy over its triangles
(:class:`Bvh`: exact triangle extents in the mesh frame, so moved by a pose
they are oriented boxes). :func:`entities.primitives.mesh_solid` makes a solid of it
whose entities are the mesh's planar faces — coplanar adjacent triangles
merged within the geometric tolerance, so a CAD-exported box stays six faces
— built only when generic code asks for them; the detector works on the
triangles and the hierarchy.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError

from .analytic import Plane
from .entity import Entity
from .errors import GeometryError
from .regions import Loop, Region
from .tolerance import TOL
from .transform import Transform

__all__ = ["Bvh", "TriangleMesh"]

#: Triangles per leaf of the hierarchy: few enough that leaf pairs are cheap
#: to test exactly, enough that the tree stays shallow.
LEAF = 4


@dataclass(frozen=True)
class Bvh:
    """A complete binary hierarchy of axis-aligned boxes over a mesh's triangles.

    Boxes are in the mesh frame and hold their triangles' exact extents; moved
    by a pose they are oriented boxes. Level 0 is the root; node ``i`` of
    level ``L`` has the children ``2i`` and ``2i + 1`` on level ``L + 1``;
    the last level holds the leaves, padded to a power of two with empty
    nodes (``lo = +inf``, ``hi = -inf``: they overlap nothing).

    Attributes
    ----------
    order : (m,) ndarray
        Triangle indices in leaf order (Morton order of their centroids):
        leaf ``j`` holds ``order[j * leaf:(j + 1) * leaf]``.
    leaf : int
        Triangles per leaf (the last real leaf may hold fewer).
    lo, hi : tuple of (2**L, 3) ndarrays
        The boxes of each level, root first.
    """

    order: np.ndarray
    leaf: int
    lo: tuple[np.ndarray, ...]
    hi: tuple[np.ndarray, ...]

    @property
    def depth(self) -> int:
        """The level of the leaves (0 for a single leaf)."""
        return len(self.lo) - 1

    def leaf_triangles(self, leaves: np.ndarray) -> np.ndarray:
        """The triangles of the given leaves, ``(k, leaf)``, padded with -1."""
        slots = np.asarray(leaves, dtype=np.int64)[:, None] * self.leaf + np.arange(self.leaf)
        padded = np.full(len(self.lo[-1]) * self.leaf, -1, dtype=np.int64)
        padded[:len(self.order)] = self.order
        return padded[slots]

    @classmethod
    def build(cls, corners: np.ndarray, leaf: int = LEAF) -> Bvh:
        """The hierarchy of triangles ``corners (m, 3, 3)``: sorted along a
        Morton curve of their centroids, grouped ``leaf`` at a time, boxes
        merged pairwise up to the root (vectorized; about a second and a
        few hundred bytes per triangle for a million)."""
        c0, c1, c2 = corners[:, 0], corners[:, 1], corners[:, 2]   # faster than min(axis=1)
        lo_t, hi_t = np.minimum(np.minimum(c0, c1), c2), np.maximum(np.maximum(c0, c1), c2)
        order = np.argsort(_morton(0.5 * (lo_t + hi_t)), kind="stable")
        n_leaves = max(1, -(-len(order) // leaf))
        width = 1 << int(np.ceil(np.log2(n_leaves)))
        lo_s = np.full((width * leaf, 3), np.inf)
        hi_s = np.full((width * leaf, 3), -np.inf)
        lo_s[:len(order)], hi_s[:len(order)] = lo_t[order], hi_t[order]
        los = [lo_s.reshape(width, leaf, 3).min(axis=1)]
        his = [hi_s.reshape(width, leaf, 3).max(axis=1)]
        while len(los[-1]) > 1:
            los.append(np.minimum(los[-1][0::2], los[-1][1::2]))
            his.append(np.maximum(his[-1][0::2], his[-1][1::2]))
        return cls(order, leaf, tuple(los[::-1]), tuple(his[::-1]))


def _morton(points: np.ndarray) -> np.ndarray:
    """63-bit Morton codes of points (21 bits per axis over their box)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    q = ((points - lo) / span * (2**21 - 1)).astype(np.uint64)
    code = np.zeros(len(points), dtype=np.uint64)
    for axis in range(3):
        x = q[:, axis]
        for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF),
                            (8, 0x100F00F00F00F00F), (4, 0x10C30C30C30C30C3),
                            (2, 0x1249249249249249)):
            x = (x | (x << np.uint64(shift))) & np.uint64(mask)
        code |= x << np.uint64(axis)
    return code


class TriangleMesh:
    """A cleaned triangle mesh in its solid's frame.

    Parameters
    ----------
    vertices : (n, 3) array_like
    triangles : (m, 3) array_like of int
        Right-handed: ``(v1 - v0) x (v2 - v0)`` is the outward normal of a
        closed mesh (a closed mesh wound inward is turned outward).
    name : str, optional
        For messages.

    Attributes
    ----------
    vertices, triangles : ndarray
        Exact duplicate vertices welded; degenerate triangles (a repeated
        vertex, or a height below the numerical zero of the mesh's size)
        dropped.
    dropped : int
        How many triangles were dropped as degenerate.
    closed : bool
        Watertight, edge-manifold and consistently oriented: it encloses a
        volume, and a point can be inside it.
    problem : str or None
        Why the mesh is not closed (open edges, non-manifold edges, an
        orientation that cannot be made consistent); None when closed.
    reoriented : bool
        Whether triangles were turned to make the orientation consistent
        and outward.

    Raises
    ------
    GeometryError
        Naming ``points`` for non-finite or mis-shaped vertices and
        ``faceVertexIndices`` for mis-shaped or out-of-range indices, or
        when no triangle is left.
    """

    def __init__(self, vertices, triangles, name: str | None = None):
        V, T = _validated(vertices, triangles)
        V, T = _welded(V, T)
        size = float(np.max(V.max(axis=0) - V.min(axis=0))) if len(V) else 0.0
        keep = ~_degenerate(V, T, size)
        self.dropped = int(np.count_nonzero(~keep))
        T = T[keep]
        if not len(T):
            raise GeometryError(f"mesh {name!r} has no triangle that is not degenerate",
                                "faceVertexIndices")
        used, T = np.unique(T, return_inverse=True)
        self.vertices, self.triangles = V[used], T.reshape(-1, 3).astype(np.int64)
        self.name = name
        self.reoriented = False
        self.problem = self._orient()
        self.closed = self.problem is None

    def _orient(self) -> str | None:
        """Decide closedness from the edges; make a closed mesh's winding
        consistent and outward. Returns the problem, or None."""
        directed = self.triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
        n = np.int64(len(self.vertices))
        lo, hi = directed.min(axis=1), directed.max(axis=1)
        _, counts = np.unique(lo * n + hi, return_counts=True)
        problems = []
        if np.any(counts == 1):
            problems.append(_plural(int(np.count_nonzero(counts == 1)), "open edge"))
        if np.any(counts > 2):
            problems.append(_plural(int(np.count_nonzero(counts > 2)), "non-manifold edge"))
        if problems:
            return ", ".join(problems)
        _, dcounts = np.unique(directed[:, 0] * n + directed[:, 1], return_counts=True)
        if np.any(dcounts > 1):
            mesh = trimesh.Trimesh(self.vertices, self.triangles, process=False)
            trimesh.repair.fix_winding(mesh)
            if not mesh.is_winding_consistent:
                return "inconsistent orientation (not orientable)"
            self.triangles, self.reoriented = np.asarray(mesh.faces, dtype=np.int64), True
        c = self.corners
        volume = float(np.einsum("ij,ij->i", c[:, 0], np.cross(c[:, 1], c[:, 2])).sum()) / 6.0
        if volume < 0:
            self.triangles = self.triangles[:, [0, 2, 1]].copy()
            self.reoriented = True
            self.__dict__.pop("corners", None)
        return None

    @cached_property
    def corners(self) -> np.ndarray:
        """``(m, 3, 3)``: ``corners[i, k]`` is vertex ``k`` of triangle ``i``."""
        return self.vertices[self.triangles]

    @cached_property
    def normals(self) -> np.ndarray:
        """Unit normals ``(m, 3)`` of the triangles (right-handed winding)."""
        c = self.corners
        n = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    @cached_property
    def bvh(self) -> Bvh:
        """The box hierarchy over the triangles (built on first use)."""
        return Bvh.build(self.corners)

    @property
    def size(self) -> float:
        """The largest edge of the mesh's box."""
        return float(np.max(self.vertices.max(axis=0) - self.vertices.min(axis=0)))

    @property
    def support_points(self) -> np.ndarray:
        """The vertices of the mesh's convex hull (where every extent of the
        mesh is attained), or all vertices when the mesh is flat."""
        return self._convex_hull[0]

    @property
    def convex(self) -> bool:
        """A closed mesh that is its own convex hull: their volumes agree
        within the geometric tolerance times the hull's area (no dent
        deeper than the tolerance)."""
        return self._convex_hull[1]

    @cached_property
    def _convex_hull(self) -> tuple[np.ndarray, bool]:
        try:
            hull = ConvexHull(self.vertices)
        except (QhullError, ValueError):
            return self.vertices, False
        c = self.corners
        volume = float(np.einsum("ij,ij->i", c[:, 0], np.cross(c[:, 1], c[:, 2])).sum()) / 6.0
        dent = hull.volume - volume
        return (self.vertices[hull.vertices],
                self.closed and dent <= TOL.geometric * self.size * hull.area)

    def placed(self, frame: Transform) -> TriangleMesh:
        """The same mesh with its vertices moved by a rigid ``frame``."""
        other = object.__new__(TriangleMesh)
        other.__dict__.update({k: v for k, v in self.__dict__.items()
                               if k not in ("corners", "normals", "bvh", "_convex_hull")})
        other.vertices = frame.apply(self.vertices)
        return other

    @cached_property
    def face_labels(self) -> tuple[np.ndarray, int]:
        """The planar face of each triangle ``(m,)`` and the number of faces:
        edge-adjacent triangles whose planes agree within the geometric
        tolerance of the mesh's size are one face (a face whose vertices do
        not all lie within it of one plane is split back into triangles)."""
        tol = TOL.geometric * self.size
        T, c, n = self.triangles, self.corners, self.normals
        directed = T[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
        owner = np.repeat(np.arange(len(T)), 3)
        key = np.sort(directed, axis=1)
        order = np.lexsort((key[:, 1], key[:, 0]))
        ks = key[order]
        same = np.all(ks[1:] == ks[:-1], axis=1)
        # pairs of triangles sharing an edge (manifold edges appear twice)
        i, j = owner[order][:-1][same], owner[order][1:][same]
        plane_i = np.einsum("kj,kj->k", n[i], c[i, 0])
        off_j = np.abs(np.einsum("kvj,kj->kv", c[j], n[i]) - plane_i[:, None]).max(axis=1)
        plane_j = np.einsum("kj,kj->k", n[j], c[j, 0])
        off_i = np.abs(np.einsum("kvj,kj->kv", c[i], n[j]) - plane_j[:, None]).max(axis=1)
        flat = (np.einsum("kj,kj->k", n[i], n[j]) > 0) & (off_j <= tol) & (off_i <= tol)
        m = len(T)
        graph = coo_matrix((np.ones(int(flat.sum())), (i[flat], j[flat])), shape=(m, m))
        count, labels = connected_components(graph, directed=False)
        return _split_curved(labels, count, c, n, tol)

    def entities(self, name: str) -> tuple[Entity, ...]:
        """The mesh's planar faces as entities ``{name}/face{k}``: a plane
        in the face's frame, its boundary loops (outer and holes) in it."""
        labels, count = self.face_labels
        order = np.argsort(labels, kind="stable")
        starts = np.searchsorted(labels[order], np.arange(count + 1))
        n = self.normals
        out = []
        for k in range(count):
            tris = order[starts[k]:starts[k + 1]]
            normal = n[tris].sum(axis=0)
            normal /= np.linalg.norm(normal)
            origin = self.corners[tris[0], 0]
            frame = Transform.from_frame(origin, normal, self.corners[tris[0], 1] - origin)
            loops = [Loop(frame.inverse().apply(self.vertices[loop])[:, :2])
                     for loop in _boundary_loops(self.triangles[tris])]
            out.append(Entity(Plane(), Region(loops=loops), name=f"{name}/face{k}",
                              frame=frame))
        return tuple(out)


def _validated(vertices, triangles) -> tuple[np.ndarray, np.ndarray]:
    try:
        V = np.asarray(vertices, dtype=float)
    except (TypeError, ValueError):
        raise GeometryError("must be an array of numbers", "points") from None
    if V.ndim != 2 or V.shape[1] != 3:
        raise GeometryError(f"must have shape (n, 3) (got {V.shape})", "points")
    if not np.all(np.isfinite(V)):
        raise GeometryError("must be finite (NaN or infinity found)", "points")
    T = np.asarray(triangles)
    if T.ndim != 2 or T.shape[1] != 3 or not (T.size == 0 or np.issubdtype(T.dtype, np.integer)):
        raise GeometryError(f"must be (m, 3) vertex indices (got shape {T.shape}, "
                            f"{T.dtype})", "faceVertexIndices")
    if T.size and (T.min() < 0 or T.max() >= len(V)):
        bad = int(T.min()) if T.min() < 0 else int(T.max())
        raise GeometryError(f"index {bad} is out of range for {len(V)} points",
                            "faceVertexIndices")
    return V, T.astype(np.int64)


def _welded(V: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact duplicate vertices merged (STL repeats each corner)."""
    order = np.lexsort((V + 0.0).T[::-1])   # + 0.0: -0.0 is 0.0
    Vs = V[order]
    new = np.ones(len(V), dtype=bool)
    new[1:] = np.any(Vs[1:] != Vs[:-1], axis=1)
    index = np.empty(len(V), dtype=np.int64)
    index[order] = np.cumsum(new) - 1
    return Vs[new], index[T]


def _degenerate(V: np.ndarray, T: np.ndarray, size: float) -> np.ndarray:
    """Triangles with a repeated vertex or a height at most the numerical
    zero of the mesh's size (collinear corners)."""
    c = V[T]
    e = np.stack([c[:, 1] - c[:, 0], c[:, 2] - c[:, 1], c[:, 0] - c[:, 2]], axis=1)
    longest = np.linalg.norm(e, axis=2).max(axis=1)
    twice_area = np.linalg.norm(np.cross(e[:, 0], -e[:, 2]), axis=1)
    repeated = (T[:, 0] == T[:, 1]) | (T[:, 1] == T[:, 2]) | (T[:, 2] == T[:, 0])
    with np.errstate(invalid="ignore", divide="ignore"):
        height = np.where(longest > 0, twice_area / longest, 0.0)
    return repeated | (height <= TOL.zero * max(size, 1e-300))


def _plural(n: int, what: str) -> str:
    return f"{n:,} {what}{'s' if n != 1 else ''}"


def _split_curved(labels: np.ndarray, count: int, c: np.ndarray, n: np.ndarray,
                  tol: float) -> tuple[np.ndarray, int]:
    """Split every face whose corners leave the plane of its first
    triangle by more than ``tol`` (a chain of nearly coplanar triangles on a
    curved surface) back into single triangles."""
    first = np.full(count, -1)
    first[labels[::-1]] = np.arange(len(labels))[::-1]
    off = np.abs(np.einsum("kvj,kj->kv", c, n[first[labels]])
                 - np.einsum("kj,kj->k", n[first[labels]], c[first[labels], 0])[:, None])
    curved = np.zeros(count, dtype=bool)
    np.logical_or.at(curved, labels, off.max(axis=1) > tol)
    if not curved.any():
        return labels, count
    split = curved[labels]
    labels = labels.copy()
    labels[split] = count + np.arange(int(split.sum()))
    _, labels = np.unique(labels, return_inverse=True)
    return labels.reshape(-1), int(labels.max()) + 1


def _boundary_loops(T: np.ndarray) -> list[np.ndarray]:
    """The boundary loops of a set of consistently wound triangles, as
    vertex index arrays: the directed edges whose reverse is not in the
    set, chained head to tail."""
    directed = T[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    inner = {(int(a), int(b)) for a, b in directed}
    nxt: dict[int, list[int]] = {}
    for a, b in directed:
        if (int(b), int(a)) not in inner:
            nxt.setdefault(int(a), []).append(int(b))
    loops = []
    while nxt:
        start = next(iter(nxt))
        loop, v = [start], start
        while True:
            w = nxt[v].pop()
            if not nxt[v]:
                del nxt[v]
            if w == start:
                break
            loop.append(w)
            v = w
        loops.append(np.array(loop))
    return loops
