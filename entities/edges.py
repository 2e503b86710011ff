"""Planar boundary edges: straight lines and circular arcs in bulge form.

A loop's NURBS curve edges appear here only as flagged chords
(:attr:`Edges.curve`); their geometry is the loop's
:class:`~entities.nurbs.NurbsCurve` (:attr:`entities.regions.Loop.curves`).

:class:`Edges` is the one representation of the straight and circular-arc
edges of the (u, v) plane (the edges of a :class:`entities.regions.Loop`,
the sides of a range rectangle): their ends and bulges, and the arcs' sweeps,
centres and radii, computed once from the bulges by :func:`arc_geometry`.
Loops cache theirs (:meth:`entities.regions.Loop.edge_arrays`); the detector's
boundary tables and planar kernels use the same arrays.

For the edge ``A -> B`` with bulge ``b``, chord ``d = B - A`` of length ``c``
and right unit normal ``n = (d_y, -d_x) / c`` (see :mod:`entities.regions`)::

    theta  = 4 atan(b)                          (signed sweep, CCW > 0)
    radius = c (1 + b^2) / (4 |b|)
    w      = A - center = -d / 2 - (c (b^2 - 1) / (4 b)) n
    center = (A + B) / 2 + (c (b^2 - 1) / (4 b)) n

Arcs are evaluated without cancellation (:func:`arc_point`): with
``φ = θ τ``, near the start ``p(φ) = A + (cos φ - 1) w + sin φ J w`` where
``J`` turns by +90° and ``cos φ - 1 = -2 sin²(φ/2)`` — so even very flat arcs
(huge radius, tiny sweep) keep full relative precision near their chord — and
farther along ``p(φ) = center + R(φ) w``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .surface import TWO_PI

__all__ = ["Edges", "arc_geometry", "arc_point", "norm_sweep", "perp"]


def perp(v: np.ndarray) -> np.ndarray:
    """``J v``: the vectors ``(..., 2)`` turned by +90°."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def arc_point(a: np.ndarray, w: np.ndarray, center: np.ndarray, phi: np.ndarray
              ) -> np.ndarray:
    """Points ``(..., 2)`` at sweep ``phi`` of arcs starting at ``a`` with ``w = a - center``.

    Near the start (``|φ| <= π/3``) as ``a + (R(φ) - I) w`` with
    ``cos φ - 1 = -2 sin²(φ/2)``, which keeps flat arcs exact; farther as
    ``center + R(φ) w`` (there the arc is far from flat and the centre is near).
    """
    s = np.sin(0.5 * phi)
    sn = np.sin(phi)
    offset = (-2.0 * s * s)[..., None] * w + sn[..., None] * perp(w)
    near = np.abs(phi) <= np.pi / 3
    far = center + np.cos(phi)[..., None] * w + sn[..., None] * perp(w)
    return np.where(near[..., None], a + offset, far)


def norm_sweep(phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Angles ``phi`` moved by whole turns along the sweep's sense:
    into ``[0, 2π)`` for ``θ > 0`` and ``(-2π, 0]`` for ``θ < 0``."""
    pos = np.mod(phi, TWO_PI)
    neg = -np.mod(-phi, TWO_PI)
    return np.where(theta > 0, pos, neg)


def arc_geometry(a: np.ndarray, b: np.ndarray, bulge: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sweep, ``w = a - center``, centre and radius of edges ``a -> b`` ``(m, 2)``.

    The one place where arcs are derived from their bulges. Straight edges
    (bulge 0) get sweep 0, ``w = 0``, a NaN centre and radius 0 (so that
    ``radius.max()`` is the largest arc radius).
    """
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    bu = np.asarray(bulge, dtype=float).reshape(-1)
    arc = bu != 0
    theta = np.zeros(len(a))
    w = np.zeros_like(a)
    center = np.full_like(a, np.nan)
    radius = np.zeros(len(a))
    if arc.any():
        aa, bb, ba = a[arc], b[arc], bu[arc]
        d = bb - aa
        c = np.hypot(d[:, 0], d[:, 1])
        normal = np.stack([d[:, 1], -d[:, 0]], axis=1) / c[:, None]
        h = 0.25 * c * (ba - 1.0 / ba)
        theta[arc] = 4.0 * np.arctan(ba)
        w[arc] = -0.5 * d - h[:, None] * normal
        center[arc] = 0.5 * (aa + bb) + h[:, None] * normal
        radius[arc] = 0.25 * c * (np.abs(ba) + 1.0 / np.abs(ba))
    return theta, w, center, radius


_FIELDS = ("a", "b", "bulge", "theta", "w", "center", "radius", "curve")


def _readonly(x: np.ndarray) -> np.ndarray:
    x.setflags(write=False)
    return x


@dataclass(frozen=True)
class Edges:
    """Planar straight and circular-arc edges as arrays (``m`` edges).

    Build with :meth:`from_bulges` (or :meth:`concat`); the arrays are
    read-only, so a cached instance can be shared.

    Attributes
    ----------
    a, b : (m, 2) ndarray
        Start and end vertex of each edge.
    bulge : (m,) ndarray
        Bulge ``tan(theta / 4)``; 0 for a straight edge.
    theta : (m,) ndarray
        Signed sweep of each arc (counter-clockwise > 0); 0 for straight edges.
    w : (m, 2) ndarray
        ``a - center`` of each arc; 0 for straight edges.
    center : (m, 2) ndarray
        Center of each arc's circle; NaN for straight edges.
    radius : (m,) ndarray
        Radius of each arc's circle; 0 for straight edges (use :attr:`is_arc`).
    curve : (m,) ndarray of bool
        True for a NURBS curve edge (a loop's ``nurbs`` edge form): its geometry
        is the loop's :class:`~entities.nurbs.NurbsCurve`, *not* these arrays,
        which hold only its chord (bulge 0). A consumer that cannot handle
        the curve itself must decline when ``curve.any()`` (never use the chord).
    """

    a: np.ndarray
    b: np.ndarray
    bulge: np.ndarray
    theta: np.ndarray
    w: np.ndarray
    center: np.ndarray
    radius: np.ndarray
    curve: np.ndarray

    @classmethod
    def from_bulges(cls, a, b, bulge, curve=None) -> Edges:
        """The edges ``a -> b`` ``(m, 2)`` with bulges ``(m,)``, arcs derived once;
        ``curve`` ``(m,)`` marks NURBS curve edges (bulge 0, chord only)."""
        a = np.array(a, dtype=float).reshape(-1, 2)
        b = np.array(b, dtype=float).reshape(-1, 2)
        bu = np.array(bulge, dtype=float).reshape(-1)
        cu = np.zeros(len(bu), dtype=bool) if curve is None else \
            np.array(curve, dtype=bool).reshape(-1)
        theta, w, center, radius = arc_geometry(a, b, bu)
        return cls(*(_readonly(x) for x in (a, b, bu, theta, w, center, radius, cu)))

    @classmethod
    def concat(cls, parts: Iterable[Edges]) -> Edges:
        """One set of the edges of several (in order)."""
        ps = list(parts)
        if len(ps) == 1:
            return ps[0]
        if not ps:
            return cls.from_bulges(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))
        return cls(*(_readonly(np.concatenate([getattr(p, f) for p in ps]))
                     for f in _FIELDS))

    def __len__(self) -> int:
        return len(self.bulge)

    def take(self, idx) -> Edges:
        """The edges ``idx`` (an index array or mask), as computed here."""
        return Edges(*(_readonly(getattr(self, f)[idx]) for f in _FIELDS))

    @property
    def has_curves(self) -> bool:
        """True when some edge is a NURBS curve (see :attr:`curve`)."""
        return bool(self.curve.any())

    @property
    def is_arc(self) -> np.ndarray:
        """``(m,)`` bool, True for circular-arc edges."""
        return self.bulge != 0

    @property
    def midpoint(self) -> np.ndarray:
        """``(m, 2)`` midpoint of each edge's curve: ``(a + b)/2 + (bulge c/2) n``.

        ``n = (d_y, -d_x) / c`` is the right unit normal of the chord ``d``;
        for a straight edge this is the chord's midpoint.
        """
        d = self.b - self.a
        right = np.stack([d[:, 1], -d[:, 0]], axis=1)        # c * n
        return 0.5 * (self.a + self.b) + 0.5 * self.bulge[:, None] * right

    @property
    def bow(self) -> np.ndarray:
        """``(m, 2)`` unit normal of each arc's chord towards the arc (0 for
        straight edges): a point of an arc's circle lies on the arc iff
        ``(x - a) . bow >= 0``."""
        d = self.b - self.a
        right = np.stack([d[:, 1], -d[:, 0]], axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            right = right / np.hypot(d[:, 0], d[:, 1])[:, None]
        return np.sign(self.bulge)[:, None] * np.where(self.is_arc[:, None], right, 0.0)

    def transformed(self, rotation, translation) -> Edges:
        """The edges under the planar motion ``x -> M x + t`` (``M`` orthogonal;
        a reflection reverses the arcs' sense)."""
        M = np.asarray(rotation, dtype=float)
        t = np.asarray(translation, dtype=float)
        sgn = 1.0 if np.linalg.det(M) > 0 else -1.0
        return Edges(*(_readonly(x) for x in (
            self.a @ M.T + t, self.b @ M.T + t, sgn * self.bulge, sgn * self.theta,
            self.w @ M.T, self.center @ M.T + t, self.radius.copy(), self.curve.copy())))

    def points(self, idx: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Points of edges ``idx`` at parameters ``tau`` in ``[0, 1]`` (same length);
        the ends exactly at 0 and 1."""
        a, b = self.a[idx], self.b[idx]
        arc = self.is_arc[idx][:, None]
        line = (1.0 - tau)[:, None] * a + tau[:, None] * b
        cen = np.where(arc, self.center[idx], 0.0)
        on_arc = arc_point(a, self.w[idx], cen, self.theta[idx] * tau)
        on_arc = np.where((tau == 1.0)[:, None], b, on_arc)
        return np.where(arc, on_arc, line)

    def tangents(self, idx: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Unit tangents (direction of increasing τ) of edges ``idx`` at ``tau``."""
        a, b = self.a[idx], self.b[idx]
        w, th = self.w[idx], self.theta[idx]
        phi = th * tau
        arc = th[:, None] * (np.cos(phi)[:, None] * perp(w) - np.sin(phi)[:, None] * w)
        t = np.where(self.is_arc[idx][:, None], arc, b - a)
        return t / np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-300)[:, None]
