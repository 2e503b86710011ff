"""Support mappings of convex primitive solids.

A convex solid is fully described, for distance and intersection queries,
by its support mapping ``s(d) = argmax_{x in solid} d . x``. The primitives
of :mod:`entities.primitives` that are convex (box, cylinder, cone, sphere,
capsule) carry one, in the solid's frame, so the detector can decide them
by GJK on the exact solids before any entity-level work.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["BoxSupport", "CapsuleSupport", "ConeSupport", "ConvexSupport", "CylinderSupport",
           "PlacedSupport", "SphereSupport", "VertexSupport"]


class ConvexSupport:
    """Base: ``support(d)`` for a direction ``(3,)`` in the solid frame, a
    ``centre`` inside the solid, and whether the solid is symmetric about it
    (then ``support(-d) = 2 centre - support(d)``)."""

    centre = np.zeros(3)
    symmetric = True

    def support(self, d: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def extents(self, D: np.ndarray) -> np.ndarray:
        """The support values ``max d . x`` over the solid for the rows ``d``
        of ``D (k, 3)`` (closed forms in the primitives)."""
        return np.array([d @ self.support(d) for d in D])


def _radial(d: np.ndarray, axis: np.ndarray, radius: float) -> np.ndarray:
    perp = d - axis * (d @ axis)
    n = math.sqrt(perp @ perp)
    return perp * (radius / n) if n > 1e-300 else np.zeros(3)


class BoxSupport(ConvexSupport):
    """Box of half-extents ``half`` centred at the origin."""

    def __init__(self, half):
        self.half = np.asarray(half, dtype=float)

    def support(self, d):
        return np.where(d >= 0, self.half, -self.half)

    def extents(self, D):
        return np.abs(D) @ self.half


class CylinderSupport(ConvexSupport):
    """Capped cylinder of ``radius``, half-height ``half``, along unit ``axis``."""

    def __init__(self, radius: float, half: float, axis):
        self.radius, self.half = float(radius), float(half)
        self.axis = np.asarray(axis, dtype=float)

    def support(self, d):
        return _radial(d, self.axis, self.radius) + self.axis * (
            self.half if d @ self.axis >= 0 else -self.half)

    def extents(self, D):
        along = D @ self.axis
        across = np.linalg.norm(D - along[:, None] * self.axis, axis=1)
        return self.radius * across + self.half * np.abs(along)


class ConeSupport(ConvexSupport):
    """Cone with base disc of ``radius`` at ``-half`` and apex at ``+half``."""

    def __init__(self, radius: float, half: float, axis):
        self.radius, self.half = float(radius), float(half)
        self.axis = np.asarray(axis, dtype=float)
        self.centre = -0.5 * self.half * self.axis
        self.symmetric = False

    def support(self, d):
        apex = self.axis * self.half
        rim = _radial(d, self.axis, self.radius) - self.axis * self.half
        return apex if d @ apex >= d @ rim else rim


class SphereSupport(ConvexSupport):
    """Ball of ``radius`` centred at the origin."""

    def __init__(self, radius: float):
        self.radius = float(radius)

    def support(self, d):
        n = math.sqrt(d @ d)
        return d * (self.radius / n) if n > 1e-300 else np.zeros(3)

    def extents(self, D):
        return self.radius * np.linalg.norm(D, axis=1)


class CapsuleSupport(ConvexSupport):
    """Capsule: segment of half-length ``half`` along ``axis``, swept by ``radius``."""

    def __init__(self, radius: float, half: float, axis):
        self.radius, self.half = float(radius), float(half)
        self.axis = np.asarray(axis, dtype=float)

    def support(self, d):
        n = math.sqrt(d @ d)
        ball = d * (self.radius / n) if n > 1e-300 else np.zeros(3)
        return ball + self.axis * (self.half if d @ self.axis >= 0 else -self.half)

    def extents(self, D):
        return self.radius * np.linalg.norm(D, axis=1) + self.half * np.abs(D @ self.axis)


class VertexSupport(ConvexSupport):
    """A convex polytope given by its vertices ``(n, 3)`` (a convex mesh)."""

    symmetric = False

    def __init__(self, points):
        self.points = np.asarray(points, dtype=float)
        self.centre = self.points.mean(axis=0)

    def support(self, d):
        return self.points[int(np.argmax(self.points @ d))]

    def extents(self, D):
        return (self.points @ np.asarray(D, dtype=float).T).max(axis=0)


class PlacedSupport(ConvexSupport):
    """Another support mapping seen through a rigid placement ``(R, t)``
    (a convex shape placed in its body's frame)."""

    def __init__(self, inner: ConvexSupport, rotation: np.ndarray, translation: np.ndarray):
        self.inner = inner
        self.R = np.asarray(rotation, dtype=float)
        self.t = np.asarray(translation, dtype=float)
        self.centre = self.R @ inner.centre + self.t
        self.symmetric = inner.symmetric

    def support(self, d):
        return self.R @ self.inner.support(self.R.T @ d) + self.t
