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

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .transform import Transform

__all__ = ["Hull", "PosedHull", "hull_of"]


def _canonical() -> np.ndarray:
    """The 13 directions of a 26-DOP: axes, face and body diagonals."""
    d = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 0], [1, 0, 1], [1, 0, -1],
         [0, 1, 1], [0, 1, -1], [1, 1, 1], [1, 1, -1], [1, -1, 1], [-1, 1, 1]]
    d = np.array(d, dtype=float)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


_CANONICAL = _canonical()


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
        Unit normals, both signs of each direction.
    offsets : (k,) ndarray
        ``max d . x`` over the entities (exact extents, padded by round-off).
    vertices : (n, 3) ndarray
        The polytope's vertices (its support points along any direction).
    """

    def __init__(self, directions: np.ndarray, offsets: np.ndarray):
        self.directions = np.asarray(directions, dtype=float)
        self.vertices, self.offsets = _vertices(self.directions,
                                                np.asarray(offsets, dtype=float))

    def posed(self, pose: Transform) -> PosedHull:
        """The hull moved into the world by ``pose``."""
        R, t = pose.matrix3, pose.translation
        D = self.directions @ R.T
        V = self.vertices @ R.T + t
        return PosedHull(D, self.offsets + D @ t, V, V.min(axis=0), V.max(axis=0))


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


def _vertices(D: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices of ``{x : D x <= h}`` (bounded: D holds both signs of the axes),
    by Qhull from the Chebyshev centre, and the offsets they belong to: a
    flat or thin polytope (a single planar face) is first thickened by a
    relative ``2e-6`` of its size, which keeps it a superset."""
    from scipy.optimize import linprog
    from scipy.spatial import HalfspaceIntersection

    def centre(h):
        # Chebyshev centre: max r subject to D x + r <= h (unit normals)
        return linprog(np.r_[0.0, 0.0, 0.0, -1.0], A_ub=np.c_[D, np.ones(len(D))], b_ub=h,
                       bounds=[(None, None)] * 3 + [(0, None)], method="highs").x

    m = len(D) // 2                      # D[m:] = -D[:m]
    scale = max(float(np.max(h[:m] + h[m:])), 1e-300)       # the widest width
    x = centre(h)
    if x[3] < 1e-6 * scale:
        h = h + 2e-6 * scale
        x = centre(h)
    return HalfspaceIntersection(np.c_[D, -h], x[:3]).intersections, h


def hull_of(entities: Iterable) -> Hull:
    """The hull of entities in their solid's frame: the 13 directions of a
    26-DOP and the same 13 turned into each entity's own frame (tight around
    cylinders, cones and tori whatever their tilt in the solid)."""
    entities = list(entities)
    dirs = [_CANONICAL] + [_CANONICAL @ e.frame.matrix3.T for e in entities]
    D = _unique_directions(np.vstack(dirs))
    h = np.full(len(D), -np.inf)
    for e in entities:
        R, t = e.frame.matrix3, e.frame.translation
        _, hi = e.surface.extent(D @ R, e.rect[None, :])
        h = np.maximum(h, hi[0] + D @ t)
    # round-off slack, relative to the size and to the distance from the origin
    return Hull(D, h + 1e-12 * float(np.max(np.abs(h))))
