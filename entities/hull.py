"""Discrete-orientation hulls (k-DOPs) from exact extents, and the separating
axis test between two of them in any poses.

A :class:`Hull` is the intersection of slabs ``d . x <= h(d)`` whose offsets
are the exact extents of a set of entities (:meth:`Surface.extent` over
their rects), so it contains them: culling with it is exact in the sense
that it never separates two things that meet. It is built once per entity
or solid in the solid's own frame; a pose only moves its vertices, so the
per-pose cost of a test is two small matrix products — far less than the
exact world boxes (one extent evaluation per entity per pose) and far
tighter than them for tilted links, whose world boxes overlap obstacles
they are centimetres away from.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .transform import Transform

__all__ = ["Hull", "PosedHull", "hull_of", "hull_of_extents", "hull_of_points", "hulls_separated",
           "posed_boxes", "world_boxes"]


def _canonical() -> np.ndarray:
    """The 13 directions of a 26-DOP: axes, face and body diagonals."""
    d = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 0], [1, 0, 1], [1, 0, -1],
         [0, 1, 1], [0, 1, -1], [1, 1, 1], [1, 1, -1], [1, -1, 1], [-1, 1, 1]]
    d = np.array(d, dtype=float)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


_CANONICAL = _canonical()
_CANONICAL_BOTH = np.vstack([_CANONICAL, -_CANONICAL])


def _unique_directions(dirs: np.ndarray, cos_tol: float = 1.0 - 1e-6) -> np.ndarray:
    """Directions up to sign, near-duplicates dropped, then both signs."""
    keep: list[np.ndarray] = []
    for d in dirs / np.linalg.norm(dirs, axis=1, keepdims=True):
        if not keep or np.max(np.abs(np.asarray(keep) @ d)) < cos_tol:
            keep.append(d)
    k = np.asarray(keep)
    return np.vstack([k, -k])


class Hull:
    """A convex polytope ``{x : D x <= h}`` containing some entities (solid frame).

    Attributes
    ----------
    directions : (k, 2m) ndarray
        Unit normals, both signs of each direction (``D[m:] = -D[:m]``; the
        first three are the solid's axes).
    offsets : (k,) ndarray
        ``max d . x`` over the entities (exact extents, padded by round-off).
    inside : (3,) ndarray
        A point of the polytope at least ``1e-6`` of its widest width from
        every face.
    vertices : (n, 3) ndarray
        The polytope's vertices (its support points along any direction),
        computed on first use.

    A flat or thin polytope (``inside`` closer than ``1e-6`` of the widest
    width to a face: a single planar face) is thickened by ``2e-6`` of that
    width on every side, which keeps it a superset.
    """

    def __init__(self, directions: np.ndarray, offsets: np.ndarray, inside: np.ndarray):
        D = np.asarray(directions, dtype=float)
        h = np.asarray(offsets, dtype=float)
        self.inside = np.asarray(inside, dtype=float)
        m = len(D) // 2
        scale = max(float(np.max(h[:m] + h[m:])), 1e-300)       # the widest width
        if float(np.min(h - D @ self.inside)) < 1e-6 * scale:
            h = h + 2e-6 * scale
        self.directions, self.offsets = D, h

    @cached_property
    def vertices(self) -> np.ndarray:
        """The vertices, by Qhull's halfspace intersection from :attr:`inside`."""
        from scipy.spatial import HalfspaceIntersection

        return HalfspaceIntersection(np.c_[self.directions, -self.offsets],
                                     self.inside).intersections

    @property
    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """The polytope's box along the solid's axes ``(lo, hi)`` (its axis
        slabs), without its vertices."""
        m = len(self.directions) // 2
        return -self.offsets[m:m + 3], self.offsets[:3]

    def posed(self, pose: Transform) -> PosedHull:
        """The hull moved into the world by ``pose``."""
        R, t = pose.matrix3, pose.translation
        D = self.directions @ R.T
        V = self.vertices @ R.T + t
        return PosedHull(D, self.offsets + D @ t, V, V.min(axis=0), V.max(axis=0))


def world_boxes(hulls: Sequence[Hull], poses: Sequence[Transform]
                ) -> tuple[np.ndarray, np.ndarray]:
    """Boxes ``lo, hi (n, 3)`` in the world holding each hull at its pose:
    the world boxes of the hulls' :attr:`Hull.box`, vectorized over the
    hulls and without their vertices (a superset of the posed hulls' own
    boxes, up to sqrt(3) wider for a tilted hull)."""
    if not hulls:
        return np.zeros((0, 3)), np.zeros((0, 3))
    m = np.array([len(h.directions) // 2 for h in hulls])
    h = [hull.offsets for hull in hulls]
    hi = np.array([o[:3] for o in h])
    lo = -np.array([o[k:k + 3] for o, k in zip(h, m, strict=True)])
    R = np.array([p.matrix3 for p in poses])
    t = np.array([p.translation for p in poses])
    centre = np.einsum("nij,nj->ni", R, (lo + hi) / 2) + t
    half = np.einsum("nij,nj->ni", np.abs(R), (hi - lo) / 2)
    return centre - half, centre + half


@dataclass(frozen=True)
class PosedHull:
    """A :class:`Hull` in the world: its directions, offsets, vertices and box."""

    directions: np.ndarray
    offsets: np.ndarray
    vertices: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def box_separated(self, other: PosedHull, pad: float) -> bool:
        """Whether the world boxes of the two hulls are more than ``pad`` apart."""
        return bool(np.any(self.hi < other.lo - pad) or np.any(other.hi < self.lo - pad))

    def gap(self, other: PosedHull) -> float:
        """A lower bound on the distance between the two hulls: the widest gap
        along one of their directions (0 when none separates them)."""
        ga = np.max((other.vertices @ self.directions.T).min(axis=0) - self.offsets)
        gb = np.max((self.vertices @ other.directions.T).min(axis=0) - other.offsets)
        return max(float(ga), float(gb), 0.0)

    def separated(self, other: PosedHull, pad: float) -> bool:
        """Whether the world axes or a plane normal to one of the hulls'
        directions separates them by more than ``pad`` (sufficient for
        disjointness, never wrong when they meet)."""
        return bool(self.box_separated(other, pad)
                    or np.any((other.vertices @ self.directions.T).min(axis=0)
                              > self.offsets + pad)
                    or np.any((self.vertices @ other.directions.T).min(axis=0)
                              > other.offsets + pad))


def hull_of(entities: Iterable) -> Hull:
    """The hull of entities in their solid's frame: the 13 directions of a
    26-DOP and the same 13 turned into each entity's own frame (tight around
    cylinders, cones and tori whatever their tilt in the solid)."""
    entities = list(entities)
    dirs = [_CANONICAL] + [_CANONICAL @ e.frame.matrix3.T for e in entities]
    D = _unique_directions(np.vstack(dirs))
    h = np.full(len(D), -np.inf)
    points = []
    g = np.linspace(0.0, 1.0, 3)
    for e in entities:
        R, t = e.frame.matrix3, e.frame.translation
        _, hi = e.surface.extent(D @ R, e.rect[None, :])
        h = np.maximum(h, hi[0] + D @ t)
        u0, u1, v0, v1 = e.rect
        points.append(e.points(np.repeat(u0 + g * (u1 - u0), 3), np.tile(v0 + g * (v1 - v0), 3)))
    # the centroid of points of the rects lies in their convex hull, inside
    return _padded(D, h, np.vstack(points).mean(axis=0))


def hull_of_extents(extents: Callable[[np.ndarray], np.ndarray], inside: np.ndarray) -> Hull:
    """The hull of a primitive of :mod:`entities.primitives` without its
    entities: the 26-DOP of :func:`hull_of` (the primitives' entity frames
    are signed permutations of the solid's axes, adding no direction),
    ``extents(D)`` giving its entities' extents along the rows of ``D``
    (closed forms), ``inside`` a point inside it."""
    return _padded(_CANONICAL_BOTH, extents(_CANONICAL_BOTH), inside)


def hull_of_points(points: np.ndarray) -> Hull:
    """The 26-DOP of a point set (the exact hull of a polyhedron from its
    vertices), ``inside`` their centroid."""
    P = np.asarray(points, dtype=float)
    return _padded(_CANONICAL_BOTH, (P @ _CANONICAL_BOTH.T).max(axis=0), P.mean(axis=0))


def _padded(D: np.ndarray, h: np.ndarray, inside: np.ndarray) -> Hull:
    # round-off slack, relative to the size and to the distance from the origin
    return Hull(D, h + 1e-12 * float(np.max(np.abs(h))), inside)


def posed_boxes(hulls: Sequence[Hull], R: np.ndarray, t: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`world_boxes` batched over poses: boxes ``lo, hi (..., n, 3)``
    holding each of the ``n`` hulls at the rotations ``R (..., n, 3, 3)``
    and translations ``t (..., n, 3)`` (e.g. every frame of a trajectory at
    once); the same arithmetic as :func:`world_boxes`."""
    shape = R.shape[:-2]
    if not hulls:
        return np.zeros((*shape, 3)), np.zeros((*shape, 3))
    m = np.array([len(h.directions) // 2 for h in hulls])
    hi = np.array([h.offsets[:3] for h in hulls])
    lo = -np.array([h.offsets[k:k + 3] for h, k in zip(hulls, m, strict=True)])
    R = R.reshape(-1, len(hulls), 3, 3)
    t = t.reshape(-1, len(hulls), 3)
    c = np.broadcast_to((lo + hi) / 2, t.shape).reshape(-1, 3)
    w = np.broadcast_to((hi - lo) / 2, t.shape).reshape(-1, 3)
    Rf = R.reshape(-1, 3, 3)
    centre = np.einsum("nij,nj->ni", Rf, c) + t.reshape(-1, 3)
    half = np.einsum("nij,nj->ni", np.abs(Rf), w)
    return (centre - half).reshape(*shape, 3), (centre + half).reshape(*shape, 3)


def hulls_separated(a: Hull, b: Hull, Ra: np.ndarray, ta: np.ndarray, Rb: np.ndarray,
                    tb: np.ndarray, pad: float) -> np.ndarray:
    """:meth:`PosedHull.separated` of two hulls batched over ``f`` pose
    pairs ``Ra, Rb (f, 3, 3)``, ``ta, tb (f, 3)``: ``(f,)`` bools.

    The tests are the same (world boxes of the vertices, then each hull's
    planes against the other's vertices, in the plane owner's frame), but
    the arithmetic is not in the same order as the per-pose test, so a
    caller wanting the per-pose answer exactly pads ``pad`` by a few
    round-offs of the coordinates: a pose pair found separated here then
    is separated there too."""
    Ra, Rb = np.asarray(Ra, float).reshape(-1, 3, 3), np.asarray(Rb, float).reshape(-1, 3, 3)
    ta, tb = np.asarray(ta, float).reshape(-1, 3), np.asarray(tb, float).reshape(-1, 3)
    Va = np.einsum("fij,nj->fni", Ra, a.vertices) + ta[:, None]
    Vb = np.einsum("fij,nj->fni", Rb, b.vertices) + tb[:, None]
    out = (np.any(Va.max(axis=1) < Vb.min(axis=1) - pad, axis=1)
           | np.any(Vb.max(axis=1) < Va.min(axis=1) - pad, axis=1))
    # the other's world vertices in a hull's own frame: x -> R^T (x - t)
    for (own, R, t), V in (((a, Ra, ta), Vb), ((b, Rb, tb), Va)):
        local = np.einsum("fji,fnj->fni", R, V - t[:, None])
        low = (local @ own.directions.T).min(axis=1)
        out |= np.any(low > own.offsets + pad, axis=1)
    return out
