"""Boundary curves of entities in their own (u, v) plane.

An intersection curve of two trimmed surfaces can only enter or leave an
entity's material where it crosses one of the entity's boundary curves, so
the detector needs those curves exactly.

:class:`BoundaryCurve` is one boundary piece of an entity in its own (u, v)
plane, parametrized by ``τ ∈ [0, 1]``: a straight loop edge, a circular-arc
loop edge (exact, from its bulge — never a polygon), a NURBS curve edge
(exact: the loop's :class:`~entities.nurbs.NurbsCurve` over its domain, with
its certified piece boxes) or a side of the range rectangle.
:func:`boundary_curves` lists them for an entity and :func:`boundary_table`
gives them as one :class:`~entities.edges.Edges` for the batched planar
kernels (:mod:`detector.planar`; NURBS edges are flagged chords there, and
those kernels decline). A loop edge's arc geometry is the loop's own
(:meth:`entities.Loop.edge_arrays`, computed once per loop); arcs are
evaluated without cancellation (:func:`entities.edges.arc_point`), so points
lie on their circle to about 1e-15 of the radius and the ends are the loop's
vertices exactly.
"""

from __future__ import annotations

import weakref

import numpy as np

from cadlink.entities import TOL, Edges, Entity, NurbsCurve
from cadlink.entities.edges import arc_point, norm_sweep, perp
from cadlink.entities.regions import mapped_curve

from .planar import line_crossings

__all__ = ["BoundaryCurve", "boundary_curves", "boundary_table"]

#: Relative rounding of a re-expressed Bezier net (as in entities.nurbs).
_ROUND = 64.0 * np.finfo(float).eps


class BoundaryCurve:
    """One boundary piece of an entity in its (u, v) plane, ``τ ∈ [0, 1]``.

    Parameters
    ----------
    a, b : (2,) array_like
        Start and end point.
    bulge : float
        ``tan(θ/4)`` of a circular-arc edge (see :mod:`entities.regions`), 0
        for a straight piece.
    origin : str
        ``"loop"`` (a loop edge) or ``"range"`` (a side of the range rect).

    Build a NURBS curve edge with :meth:`of_nurbs`.

    Attributes
    ----------
    kind : {"line", "arc", "nurbs"}
    theta : float
        Signed sweep of an arc (counter-clockwise > 0); 0 for lines.
    w : (2,) ndarray
        ``a - center`` of an arc (zeros for lines).
    center : (2,) ndarray
        Arc centre (NaN for lines).
    radius : float
        Arc radius (0 for lines).
    edges : Edges
        The curve as a one-edge :class:`~entities.edges.Edges` (for a NURBS
        curve its chord, flagged by ``Edges.curve``: the planar kernels decline).
    nurbs : NurbsCurve or None
        The curve of a ``"nurbs"`` edge, ``τ`` mapped linearly onto its domain.
    """

    __slots__ = ("_ext_tau", "_ext_val", "a", "b", "bulge", "center", "edges", "kind",
                 "nurbs", "origin", "radius", "theta", "w")

    def __init__(self, a, b, bulge: float = 0.0, origin: str = "loop"):
        bulge = float(bulge)
        if abs(bulge) <= TOL.zero:
            bulge = 0.0
        self._set(Edges.from_bulges(a, b, [bulge]), origin)

    @classmethod
    def of_edge(cls, edges: Edges, i: int, origin: str = "loop") -> BoundaryCurve:
        """Edge ``i`` of ``edges`` (its arc geometry as computed there)."""
        curve = cls.__new__(cls)
        curve._set(edges.take([i]), origin)
        return curve

    @classmethod
    def of_nurbs(cls, nurbs: NurbsCurve, a, b, origin: str = "loop") -> BoundaryCurve:
        """A NURBS curve edge from vertex ``a`` to vertex ``b`` (the curve's ends
        to within the loop's tolerance; ``uv(0)``, ``uv(1)`` are the vertices)."""
        curve = cls.__new__(cls)
        curve._set(Edges.from_bulges(a, b, [0.0], [True]), origin, nurbs)
        return curve

    def _set(self, edges: Edges, origin: str, nurbs: NurbsCurve | None = None) -> None:
        self.edges = edges
        self.nurbs = nurbs
        self.a, self.b = edges.a[0], edges.b[0]
        self.bulge = float(edges.bulge[0])
        self.theta = float(edges.theta[0])
        self.w, self.center = edges.w[0], edges.center[0]
        self.radius = float(edges.radius[0])
        self.origin = origin
        self._ext_tau = np.full(4, np.nan)
        self._ext_val = np.zeros(4)
        if nurbs is not None:
            self.kind = "nurbs"
            return
        if self.bulge == 0.0:
            self.kind = "line"
            return
        self.kind = "arc"
        # the circle's axis-extreme points (-u, +u, -v, +v) that lie on the arc
        psi = float(np.arctan2(self.w[1], self.w[0]))
        alpha = np.array([np.pi, 0.0, 1.5 * np.pi, 0.5 * np.pi])
        phi = norm_sweep(alpha - psi, np.full(4, self.theta))
        tau = phi / self.theta
        on = tau <= 1.0
        pts = arc_point(self.a, self.w, self.center, phi)
        self._ext_tau = np.where(on, tau, np.nan)
        self._ext_val = pts[np.arange(4), [0, 0, 1, 1]]

    def __repr__(self) -> str:
        extra = f", bulge={self.bulge:.6g}" if self.kind == "arc" else ""
        if self.kind == "nurbs":
            extra = f", {self.nurbs!r}"
        return (f"BoundaryCurve({self.kind}, {self.a.tolist()} -> {self.b.tolist()}{extra}, "
                f"{self.origin})")

    @property
    def is_arc(self) -> bool:
        """True for circular arcs."""
        return self.kind == "arc"

    # evaluation -------------------------------------------------------------
    def uv(self, tau) -> np.ndarray:
        """Points ``(n, 2)`` at parameters ``tau (n,)``; exact endpoints at 0 and 1."""
        t = np.atleast_1d(np.asarray(tau, dtype=float))
        if self.kind == "line":
            return (1.0 - t)[:, None] * self.a + t[:, None] * self.b
        if self.kind == "nurbs":
            p = self.nurbs.points(self._t(t))
            p[t == 0.0] = self.a
        else:
            p = arc_point(self.a, self.w, self.center, self.theta * t)
        p[t == 1.0] = self.b
        return p

    def _t(self, tau: np.ndarray) -> np.ndarray:
        """The NURBS curve's parameter at ``τ``."""
        lo, hi = self.nurbs.domain
        return np.where(tau >= 1.0, hi, lo + tau * (hi - lo))

    def duv(self, tau) -> np.ndarray:
        """Derivatives ``d(u, v)/dτ`` ``(n, 2)``."""
        t = np.atleast_1d(np.asarray(tau, dtype=float))
        if self.kind == "line":
            return np.broadcast_to(self.b - self.a, (len(t), 2)).copy()
        if self.kind == "nurbs":
            lo, hi = self.nurbs.domain
            return self.nurbs.derivatives(self._t(t), 1)[1] * (hi - lo)
        phi = self.theta * t
        jw = perp(self.w)
        return self.theta * (np.cos(phi)[:, None] * jw - np.sin(phi)[:, None] * self.w)

    def param_box(self, t0, t1) -> np.ndarray:
        """Exact (u, v) rectangles ``(n, 4)`` ``[u0, u1, v0, v1]`` of the pieces
        ``[t0, t1]`` (arrays ``(n,)``): the piece's ends and, for arcs, the
        circle's axis-extreme points inside the piece; for NURBS curves the
        certified boxes of the pieces' Bezier nets (never smaller than the
        piece), grown to hold the ends."""
        t0 = np.atleast_1d(np.asarray(t0, dtype=float))
        t1 = np.atleast_1d(np.asarray(t1, dtype=float))
        p0, p1 = self.uv(t0), self.uv(t1)
        lo, hi = np.minimum(p0, p1), np.maximum(p0, p1)
        out = np.stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]], axis=1)
        if self.kind == "nurbs":
            box = self.nurbs.box(self._t(t0), self._t(t1))
            out[:, 0::2] = np.minimum(out[:, 0::2], box[:, 0::2])
            out[:, 1::2] = np.maximum(out[:, 1::2], box[:, 1::2])
            return out
        if self.kind == "arc":
            for j in range(4):
                te = self._ext_tau[j]
                if np.isnan(te):
                    continue
                inside = (t0 <= te) & (te <= t1)
                if j % 2 == 0:
                    out[:, j] = np.where(inside, np.minimum(out[:, j], self._ext_val[j]),
                                         out[:, j])
                else:
                    out[:, j] = np.where(inside, np.maximum(out[:, j], self._ext_val[j]),
                                         out[:, j])
        return out

    def support2d(self, directions, t0, t1) -> tuple[np.ndarray, np.ndarray]:
        """Conservative bounds of ``e_i . p(τ)`` over piece i.

        Parameters
        ----------
        directions : (n, 2) array_like
            One direction ``e_i`` per piece.
        t0, t1 : (n,) array_like
            The pieces.

        Returns
        -------
        lo, hi : (n,) ndarray
            Exact for lines. An arc piece of sweep at most π lies in the
            rectangle spanned by its chord and its sagitta
            ``2 r sin²(Δφ/4)`` towards the bulge, which bounds it to
            second order without cancellation; longer pieces use their
            exact (u, v) box.
        """
        e = np.asarray(directions, dtype=float).reshape(-1, 2)
        t0 = np.atleast_1d(np.asarray(t0, dtype=float))
        t1 = np.atleast_1d(np.asarray(t1, dtype=float))
        p0, p1 = self.uv(t0), self.uv(t1)
        f0 = np.einsum("ij,ij->i", e, p0)
        f1 = np.einsum("ij,ij->i", e, p1)
        lo, hi = np.minimum(f0, f1), np.maximum(f0, f1)
        if self.kind == "line":
            return lo, hi
        if self.kind == "nurbs":
            # the convex hull of the pieces' rational Bezier nets (weights > 0)
            k, net = self.nurbs.bezier(self._t(t0), self._t(t1))
            Q = net[..., :-1] / net[..., -1:]
            f = np.einsum("rj,rij->ri", e[k], Q)
            slack = _ROUND * (np.abs(Q).max(axis=(1, 2)) + 1e-300) * self.nurbs.degree \
                * np.abs(e[k]).sum(axis=1)
            np.minimum.at(lo, k, f.min(axis=1) - slack)
            np.maximum.at(hi, k, f.max(axis=1) + slack)
            return lo, hi
        dphi = np.abs(self.theta) * (t1 - t0)
        chord = p1 - p0
        clen = np.hypot(chord[:, 0], chord[:, 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            # a CCW arc bows to the right of its chord
            out_dir = np.sign(self.theta) * np.stack([chord[:, 1], -chord[:, 0]], axis=1) \
                / clen[:, None]
        out_dir = np.where(clen[:, None] > 0, out_dir, 0.0)
        sag = 2.0 * self.radius * np.sin(0.25 * dphi) ** 2
        shift = sag * np.einsum("ij,ij->i", e, out_dir)
        lo_s = np.minimum(lo, lo + shift)
        hi_s = np.maximum(hi, hi + shift)
        small = dphi <= np.pi
        if small.all():
            return lo_s, hi_s
        box = self.param_box(t0, t1)
        cen = np.stack([box[:, 0] + box[:, 1], box[:, 2] + box[:, 3]], axis=1) * 0.5
        half = np.stack([box[:, 1] - box[:, 0], box[:, 3] - box[:, 2]], axis=1) * 0.5
        mid = np.einsum("ij,ij->i", e, cen)
        rad = np.einsum("ij,ij->i", np.abs(e), half)
        return np.where(small, lo_s, mid - rad), np.where(small, hi_s, mid + rad)

    def line_intersections(self, q, d, tol: float = TOL.param) -> tuple[np.ndarray, np.ndarray]:
        """Exact intersections with the 2D line ``q + λ d`` (``d`` unit).

        Returns ``tau (k,)`` and ``lam (k,)``; see :func:`line_crossings`.
        Lines and arcs only: a NURBS edge raises (its chord is not the curve).
        """
        if self.kind == "nurbs":
            raise NotImplementedError("line_intersections of a nurbs boundary curve: use "
                                      "detector.curve_surface (the exact subdivision search)")
        _, tau, lam = line_crossings(self.edges, q, d, tol)
        return tau, lam

    def transformed(self, rotation, translation) -> BoundaryCurve:
        """The same curve under the planar motion ``x -> M x + t``.

        ``rotation`` is a ``(2, 2)`` orthogonal matrix; a reflection
        (determinant -1) reverses the arc's sense.
        """
        M = np.asarray(rotation, dtype=float)
        t = np.asarray(translation, dtype=float)
        if self.kind == "nurbs":
            return BoundaryCurve.of_nurbs(mapped_curve(self.nurbs, M, t), M @ self.a + t,
                                          M @ self.b + t, self.origin)
        sgn = 1.0 if np.linalg.det(M) > 0 else -1.0
        return BoundaryCurve(M @ self.a + t, M @ self.b + t, sgn * self.bulge, self.origin)


_CURVE_CACHE: weakref.WeakKeyDictionary[Entity, list[BoundaryCurve]] = \
    weakref.WeakKeyDictionary()
_TABLE_CACHE: weakref.WeakKeyDictionary[Entity, Edges] = weakref.WeakKeyDictionary()


def boundary_curves(entity: Entity) -> list[BoundaryCurve]:
    """All boundary pieces of an entity's region, in its (u, v) plane.

    Every loop edge of :attr:`Entity.effective_region`, plus the sides of the
    range rectangle along each direction that has a range there (a direction
    bounded by loops only, or covering a whole period of a periodic surface,
    has no sides). A side spans the whole rect in the other direction; a side
    the surface maps to a single point (a sphere's pole, a cone's apex) is
    left out.

    Parameters
    ----------
    entity : Entity
        Positive or negative.

    Returns
    -------
    list of BoundaryCurve
        Cached per entity (entities are immutable).
    """
    cached = _CURVE_CACHE.get(entity)
    if cached is not None:
        return cached
    reg = entity.effective_region
    out: list[BoundaryCurve] = []
    ed = reg.edges
    nurbs = reg.curves
    out += [BoundaryCurve.of_edge(ed, i) if nurbs[i] is None
            else BoundaryCurve.of_nurbs(nurbs[i], ed.a[i], ed.b[i]) for i in range(len(ed))]
    u0, u1, v0, v1 = (float(x) for x in entity.rect)
    sides = []
    if reg.u_range is not None:
        lo, hi = reg.u_range
        sides += [BoundaryCurve([lo, v0], [lo, v1], 0.0, "range"),
                  BoundaryCurve([hi, v0], [hi, v1], 0.0, "range")]
    if reg.v_range is not None:
        lo, hi = reg.v_range
        sides += [BoundaryCurve([u0, lo], [u1, lo], 0.0, "range"),
                  BoundaryCurve([u0, hi], [u1, hi], 0.0, "range")]
    for side in sides:
        # a side the surface maps to one point (a sphere's pole, a cone's
        # apex) bounds nothing in space
        uv = side.uv(np.linspace(0.0, 1.0, 7))
        p = entity.surface.points(uv[:, 0], uv[:, 1])
        if np.ptp(p, axis=0).max() > 1e-12 * max(1.0, float(np.abs(p).max())):
            out.append(side)
    _CURVE_CACHE[entity] = out
    return out


def boundary_table(entity: Entity) -> Edges:
    """:func:`boundary_curves` of ``entity`` as one :class:`~entities.edges.Edges`
    (cached), for the batched planar kernels of :mod:`detector.planar`.

    NURBS curve edges are there as flagged chords (``Edges.curve``): a kernel
    must decline when ``table.has_curves``."""
    table = _TABLE_CACHE.get(entity)
    if table is None:
        table = Edges.concat(c.edges for c in boundary_curves(entity))
        _TABLE_CACHE[entity] = table
    return table
