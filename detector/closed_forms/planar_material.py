"""Trimmed planar material, classified exactly in its (u, v) plane.

A circle or a segment of a plane entity's (u, v) plane is cut at every
parameter where it may meet a boundary piece (:class:`Pieces`: segments, the
range rectangle's sides and circular arcs of the region and of its holes,
taken from the loops' cached :class:`~entities.edges.Edges`), each by its
closed-form intersection with the curve, plus the pieces' vertices and
closest approaches as extra cuts. Between two cuts the combined indicator Π
is constant, so Π at each cut and at each midpoint classifies the whole
curve (:func:`planar_verdict`); a midpoint inside the material by more than
the band is a penetration.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cadlink.entities.surface import TWO_PI

from ..core import EntityPairResult, PosedEntity
from .common import CIRCLE_SAMPLES, free, hit, positive

__all__ = [
    "CutCurve",
    "Pieces",
    "PlaneFrame",
    "circle_curve",
    "closed_material",
    "has_curve_edges",
    "per_entity",
    "pieces_meet_annulus",
    "pieces_meet_strip",
    "planar_verdict",
    "plane_ok",
    "plane_pieces",
    "point_curve",
    "segment_curve",
    "strict_material",
]


@dataclass(frozen=True)
class Pieces:
    """Every boundary piece of a plane entity's material in its (u, v) plane.

    Attributes
    ----------
    sa, sb : (k, 2) ndarray
        Straight pieces: loop edges and the range rectangle's sides (the
        latter padded a little past the rect).
    ca, cb : (m, 2) ndarray
        Arc end points.
    cc : (m, 2) ndarray
        Arc centers.
    cr : (m,) ndarray
        Arc radii.
    cn : (m, 2) ndarray
        Unit normal of each arc's chord pointing to the arc's side: a point of
        the arc's circle lies on the arc iff ``(x - a) . cn >= 0``.
    ct : (m,) ndarray
        Signed sweep of each arc from ``ca`` to ``cb`` about ``cc``
        (counter-clockwise > 0).
    """

    sa: np.ndarray
    sb: np.ndarray
    ca: np.ndarray
    cb: np.ndarray
    cc: np.ndarray
    cr: np.ndarray
    cn: np.ndarray
    ct: np.ndarray

    @property
    def vertices(self) -> np.ndarray:
        """``(n, 2)`` every piece end point."""
        return np.concatenate([self.sa, self.sb, self.ca, self.cb])


def has_curve_edges(pe: PosedEntity) -> bool:
    """True when the entity or one of its holes has a NURBS curve edge (the
    pieces here are lines and arcs only: such an entity is declined)."""
    return any(ent.effective_region.has_curves for ent in (pe.entity, *pe.holes))


#: Per plane entity: ``{hole ids: (weak refs of the holes, Pieces)}`` (weak:
#: a hole refers to its host, the key). Pieces live in the entity's (u, v)
#: plane, so they do not depend on the pose: built once per entity and set of
#: holes, shared by every posed copy (and every step); their arrays are
#: read-only.
_PIECES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
#: The same for the holes' boxes (:func:`_hole_boxes`; any surface kind).
_HOLE_BOXES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def plane_pieces(pe: PosedEntity) -> Pieces:
    """The boundary pieces of a plane entity and of its holes (lines and arcs;
    NURBS curve edges raise: :func:`plane_ok` declines those entities), built
    once per entity and holes (they are in its (u, v) plane, pose-free)."""
    return per_entity(_PIECES, pe, _read_only_pieces)


def _read_only_pieces(pe: PosedEntity) -> Pieces:
    P = _build_pieces(pe)
    for x in vars(P).values():
        x.flags.writeable = False
    return P


def per_entity(cache: weakref.WeakKeyDictionary, pe: PosedEntity, build: Callable):
    """``build(pe)``, once per entity and holes (``cache`` keyed by the entity,
    then by the holes' ids, checked against weak references of the holes):
    pose-free data of an entity, shared by every posed copy, dropped with
    the entity."""
    per = cache.get(pe.entity)
    if per is None:
        per = cache[pe.entity] = {}
    key = tuple(id(h) for h in pe.holes)
    got = per.get(key)
    if got is not None and all(r() is h for r, h in zip(got[0], pe.holes, strict=True)):
        return got[1]
    value = build(pe)
    per[key] = (tuple(weakref.ref(h) for h in pe.holes), value)
    return value


def _hole_boxes(holes) -> np.ndarray:
    """``(len(holes), 4)`` rows ``u0, u1, v0, v1``: each hole's region box
    (:meth:`Region.bbox`, ranges and loops), or an unbounded row for a hole
    on a periodic surface (its parameters wrap: no box is tested)."""
    out = np.empty((len(holes), 4))
    for k, h in enumerate(holes):
        if any(p is not None for p in h.surface.periods):
            out[k] = (-np.inf, np.inf, -np.inf, np.inf)
        else:
            out[k] = h.effective_region.bbox()
    return out


def _build_pieces(pe: PosedEntity) -> Pieces:
    """:func:`plane_pieces`, uncached."""
    sa, sb, ca, cb, cc, cr, cn, ct = [], [], [], [], [], [], [], []
    for ent in (pe.entity, *pe.holes):
        reg = ent.effective_region
        e = reg.edges
        if e.has_curves:
            raise ValueError(f"{ent.name}: plane pieces of a NURBS curve edge (plane_ok "
                             "declines such entities)")
        arc = e.is_arc
        sa.append(e.a[~arc])
        sb.append(e.b[~arc])
        if arc.any():
            ca.append(e.a[arc])
            cb.append(e.b[arc])
            cc.append(e.center[arc])
            cr.append(e.radius[arc])
            cn.append(e.bow[arc])
            ct.append(e.theta[arc])
        u0, u1, v0, v1 = ent.rect
        pad = 1e-6 * (1.0 + max(u1 - u0, v1 - v0))
        if reg.u_range is not None:
            for x in reg.u_range:
                sa.append(np.array([[x, v0 - pad]]))
                sb.append(np.array([[x, v1 + pad]]))
        if reg.v_range is not None:
            for y in reg.v_range:
                sa.append(np.array([[u0 - pad, y]]))
                sb.append(np.array([[u1 + pad, y]]))

    def cat(parts, width):
        parts = [p for p in parts if len(p)]
        if not parts:
            return np.zeros((0, width)) if width else np.zeros(0)
        return np.concatenate(parts)

    return Pieces(cat(sa, 2), cat(sb, 2), cat(ca, 2), cat(cb, 2), cat(cc, 2), cat(cr, 0),
                   cat(cn, 2), cat(ct, 0))


_NO_PIECES = Pieces(*(np.zeros((0, 2)),) * 5, np.zeros(0), np.zeros((0, 2)), np.zeros(0))


def _holes_at(pe: PosedEntity, uv: np.ndarray, band: float) -> list[tuple[object, np.ndarray]]:
    """``(hole, indices)`` for each hole and the points of ``uv`` within its
    region box padded by twice the band (plus round-off): every point a
    hole's ``contains`` (open or closed boundary, band ``band``) can put in
    it. The others are outside it for either test, so a hole is only asked
    about its own points (the classification is pointwise)."""
    boxes = per_entity(_HOLE_BOXES, pe, lambda q: _hole_boxes(q.holes))
    if not len(boxes):
        return []
    pad = 2.0 * band + 1e-12 * (1.0 + np.abs(uv).max())
    u, v = uv[:, 0:1], uv[:, 1:2]
    near = ((u >= boxes[:, 0] - pad) & (u <= boxes[:, 1] + pad)
            & (v >= boxes[:, 2] - pad) & (v <= boxes[:, 3] + pad))
    return [(h, np.flatnonzero(near[:, k])) for k, h in enumerate(pe.holes) if near[:, k].any()]


def closed_material(pe: PosedEntity, uv: np.ndarray, band: float) -> np.ndarray:
    """Π with a boundary band ``band`` (boundary points are material): the
    entity's :meth:`~entities.Entity.material` with its holes, each hole
    tested only on the points near its box (:func:`_holes_at`)."""
    if len(uv) == 0:
        return np.zeros(0, dtype=bool)
    uv = np.asarray(uv, float)
    ok = pe.entity.contains(uv, tol=band).astype(bool)
    for h, idx in _holes_at(pe, uv, band):
        idx = idx[ok[idx]]
        if len(idx):
            ok[idx] &= ~h.contains(uv[idx], tol=band).astype(bool)
    return ok


def strict_material(pe: PosedEntity, uv: np.ndarray, band: float) -> np.ndarray:
    """Points inside the material by more than ``band`` (each hole tested
    only on the points near its box, :func:`_holes_at`)."""
    if len(uv) == 0:
        return np.zeros(0, dtype=bool)
    uv = np.asarray(uv, float)
    ok = pe.entity.contains(uv, boundary="open", tol=band)
    for h, idx in _holes_at(pe, uv, band):
        idx = idx[ok[idx]]
        if len(idx):
            ok[idx] &= ~h.contains(uv[idx], boundary="closed", tol=band)
    return ok


def _angles(vec: np.ndarray) -> np.ndarray:
    return np.arctan2(vec[..., 1], vec[..., 0])


def _circle_cuts(P: Pieces, c: np.ndarray, rho: float) -> np.ndarray:
    """Sorted angles in ``[0, 2 pi)`` cutting the circle ``(c, rho)`` at every
    point where it may meet a boundary piece (a superset: every crossing with a
    piece's supporting line or circle, closest approaches and vertices)."""
    if not (len(P.sa) or len(P.ca)):
        return np.zeros(1)          # no pieces (an uncut curve): the one cut at 0
    out = [np.zeros(1)]
    if len(P.sa):
        d = P.sb - P.sa
        f = P.sa - c
        qa = np.einsum("ij,ij->i", d, d)
        qb = np.einsum("ij,ij->i", f, d)
        qc = np.einsum("ij,ij->i", f, f) - rho * rho
        disc = qb * qb - qa * qc
        ok = disc >= 0
        sq = np.sqrt(np.where(ok, disc, 0.0))
        for sgn in (1.0, -1.0):
            t = (-qb[ok] + sgn * sq[ok]) / qa[ok]
            out.append(_angles(f[ok] + t[:, None] * d[ok]))
        t = np.clip(-qb / qa, 0.0, 1.0)
        out.append(_angles(f + t[:, None] * d))
    if len(P.ca):
        D = P.cc - c
        dd = np.hypot(D[:, 0], D[:, 1])
        phi0 = _angles(D)
        with np.errstate(divide="ignore", invalid="ignore"):
            cosb = (dd * dd + rho * rho - P.cr * P.cr) / (2.0 * dd * rho)
        ok = (dd > 0) & (np.abs(cosb) <= 1.0)
        beta = np.arccos(np.clip(cosb[ok], -1.0, 1.0))
        out += [phi0[ok] + beta, phi0[ok] - beta, phi0, phi0 + np.pi]
    v = P.vertices
    if len(v):
        out.append(_angles(v - c))
    return np.unique(np.mod(np.concatenate(out), TWO_PI))


def _segment_cuts(P: Pieces, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Sorted parameters in ``[0, 1]`` cutting the segment ``p0 -> p1`` (a
    superset of its meeting points with the boundary pieces), with 0 and 1."""
    if not (len(P.sa) or len(P.ca)):
        return np.array([0.0, 1.0])     # no pieces (an uncut segment): its ends
    D = p1 - p0
    dd = float(D @ D)
    out = [np.array([0.0, 1.0])]
    if len(P.sa):
        d = P.sb - P.sa
        w = P.sa - p0
        den = D[0] * d[:, 1] - D[1] * d[:, 0]
        ok = np.abs(den) > 0
        t = (w[ok, 0] * d[ok, 1] - w[ok, 1] * d[ok, 0]) / den[ok]
        out += [t, (w @ D) / dd, ((P.sb - p0) @ D) / dd]
    if len(P.ca):
        f = p0 - P.cc
        qb = f @ D
        qc = np.einsum("ij,ij->i", f, f) - P.cr * P.cr
        disc = qb * qb - dd * qc
        ok = disc >= 0
        sq = np.sqrt(disc[ok])
        out += [(-qb[ok] + sq) / dd, (-qb[ok] - sq) / dd, -qb / dd,
                ((P.ca - p0) @ D) / dd, ((P.cb - p0) @ D) / dd]
    t = np.concatenate(out)
    return np.unique(np.clip(t[np.isfinite(t)], 0.0, 1.0))


@dataclass
class CutCurve:
    """A curve of the (u, v) plane, cut where it may meet the boundary.

    ``cut_pts`` are the cut points, ``mid_pts`` the midpoints of the pieces
    between them (Π is constant on each open piece); ``runs(flags)`` turns the
    per-piece material flags into polylines of the curve inside the material
    (None: no polylines wanted).
    """

    cut_pts: np.ndarray
    mid_pts: np.ndarray
    runs: Callable[[np.ndarray], list[np.ndarray]] | None = None


@dataclass
class _Hits:
    """Classification of one curve against a planar material."""

    penetrating: bool                # some open piece inside by more than the band
    touching: bool                   # some point within the band of the material
    points: np.ndarray               # (k, 2) witness points
    runs: list[np.ndarray]           # (m, 2) pieces of the curve inside the material


def _classify(pe: PosedEntity, band: float, curves: list[CutCurve],
              clear: bool = False) -> list[_Hits]:
    """Classify several curves with one evaluation of Π (closed and strict;
    the same when the curves are ``clear`` of the boundary by the band)."""
    nc = [len(c.cut_pts) for c in curves]
    nm = [len(c.mid_pts) for c in curves]
    mids = np.concatenate([c.mid_pts for c in curves] + [np.zeros((0, 2))])
    closed = closed_material(pe, np.concatenate([*(c.cut_pts for c in curves), mids]), band)
    strict = closed[sum(nc):] if clear else strict_material(pe, mids, band)
    closed_c = np.split(closed[:sum(nc)], np.cumsum(nc)[:-1])
    closed_m = np.split(closed[sum(nc):], np.cumsum(nm)[:-1])
    strict_m = np.split(strict, np.cumsum(nm)[:-1])
    out = []
    for c, fc, fm, sm in zip(curves, closed_c, closed_m, strict_m, strict=True):
        sm = sm & fm
        if sm.any():
            pts = c.mid_pts[sm]
        else:
            pts = np.concatenate([c.cut_pts[fc], c.mid_pts[fm]])
        if len(pts) > 8:
            pts = pts[np.linspace(0, len(pts) - 1, 8).astype(int)]
        runs = c.runs(fm) if c.runs is not None and fm.any() else []
        out.append(_Hits(bool(sm.any()), bool(fc.any() or fm.any()), pts, runs))
    return out


def _true_runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """``(first, last)`` indices of the maximal runs of True in ``flags``."""
    out, i, n = [], 0, len(flags)
    while i < n:
        if not flags[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and flags[j + 1]:
            j += 1
        out.append((i, j))
        i = j + 1
    return out


def circle_curve(P: Pieces, c: np.ndarray, rho: float, curves: bool) -> CutCurve:
    """The circle ``(c, rho)`` of the (u, v) plane, cut by the pieces."""
    cuts = _circle_cuts(P, c, rho)
    ends = np.append(cuts[1:], cuts[0] + TWO_PI)

    def at(t):
        return c + rho * np.stack([np.cos(t), np.sin(t)], axis=-1)

    def runs(flags: np.ndarray) -> list[np.ndarray]:
        if flags.all():
            return [at(np.linspace(0.0, TWO_PI, CIRCLE_SAMPLES + 1))]
        n = len(cuts)
        start = int(np.flatnonzero(~flags)[0])          # rotate to begin outside
        order = (np.arange(n) + start) % n
        out = []
        for i, j in _true_runs(flags[order]):
            t0, t1 = cuts[order[i]], ends[order[j]]
            if t1 < t0:
                t1 += TWO_PI
            m = max(2, int(np.ceil((t1 - t0) / TWO_PI * CIRCLE_SAMPLES)) + 1)
            out.append(at(np.linspace(t0, t1, m)))
        return out

    return CutCurve(at(cuts), at(0.5 * (cuts + ends)), runs if curves else None)


def segment_curve(P: Pieces, p0: np.ndarray, p1: np.ndarray, curves: bool) -> CutCurve:
    """The segment ``p0 -> p1`` of the (u, v) plane, cut by the pieces."""
    cuts = _segment_cuts(P, p0, p1)

    def at(t):
        return p0 + t[:, None] * (p1 - p0)

    def runs(flags: np.ndarray) -> list[np.ndarray]:
        return [at(np.array([cuts[i], cuts[j + 1]])) for i, j in _true_runs(flags)]

    return CutCurve(at(cuts), at(0.5 * (cuts[:-1] + cuts[1:])), runs if curves else None)


def point_curve(c: np.ndarray) -> CutCurve:
    """A single point, as a curve without pieces."""
    return CutCurve(np.asarray(c, float).reshape(1, 2), np.zeros((0, 2)))


def pieces_meet_annulus(P: Pieces, c: np.ndarray, lo: float, hi: float) -> bool:
    """Whether some boundary piece has a point at distance in ``[lo, hi]`` from c."""
    dmin, dmax = [], []
    if len(P.sa):
        d = P.sb - P.sa
        f = c - P.sa
        t = np.clip(np.einsum("ij,ij->i", f, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
        foot = P.sa + t[:, None] * d
        dmin.append(np.hypot(*(foot - c).T))
        dmax.append(np.maximum(np.hypot(*(P.sa - c).T), np.hypot(*(P.sb - c).T)))
    if len(P.ca):
        D = c - P.cc
        dd = np.hypot(D[:, 0], D[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(dd[:, None] > 0, D / dd[:, None], 0.0)
        near = P.cc + P.cr[:, None] * u
        far = P.cc - P.cr[:, None] * u
        on_near = np.einsum("ij,ij->i", near - P.ca, P.cn) >= 0
        on_far = np.einsum("ij,ij->i", far - P.ca, P.cn) >= 0
        ea, eb = np.hypot(*(P.ca - c).T), np.hypot(*(P.cb - c).T)
        dmin.append(np.where((dd == 0) | on_near, np.abs(dd - P.cr), np.minimum(ea, eb)))
        dmax.append(np.where((dd == 0) | on_far, dd + P.cr, np.maximum(ea, eb)))
    if not dmin:
        return False
    mn, mx = np.concatenate(dmin), np.concatenate(dmax)
    return bool(np.any((mx >= lo) & (mn <= hi)))


def pieces_meet_strip(P: Pieces, q0: np.ndarray, w: np.ndarray, t0: float, t1: float,
                       o0: float, o1: float) -> bool:
    """Whether some boundary piece may meet the rectangle ``t in [t0, t1]``,
    ``o in [o0, o1]`` of the frame ``x = q0 + t w + o w_perp`` (conservative
    for arcs: their exact bounding box in that frame)."""
    wp = np.array([-w[1], w[0]])

    def frame(x):
        y = x - q0
        return np.stack([y @ w, y @ wp], axis=-1)

    if len(P.sa):
        a, b = frame(P.sa), frame(P.sb)
        d = b - a
        # Liang-Barsky clipping of every segment against the rectangle
        lo_t, hi_t = np.zeros(len(a)), np.ones(len(a))
        ok = np.ones(len(a), dtype=bool)
        for k, (lo, hi) in enumerate(((t0, t1), (o0, o1))):
            for p, q in ((-d[:, k], a[:, k] - lo), (d[:, k], hi - a[:, k])):
                par = p == 0
                ok &= ~(par & (q < 0))
                with np.errstate(divide="ignore", invalid="ignore"):
                    r = q / p
                lo_t = np.where(~par & (p < 0), np.maximum(lo_t, r), lo_t)
                hi_t = np.where(~par & (p > 0), np.minimum(hi_t, r), hi_t)
        if np.any(ok & (lo_t <= hi_t)):
            return True
    if len(P.ca):
        a, b, cc = frame(P.ca), frame(P.cb), frame(P.cc)
        # the arc normal in the strip frame (a rotation: dot products are kept)
        cn = np.stack([P.cn @ w, P.cn @ wp], axis=-1)
        box_lo = np.minimum(a, b)
        box_hi = np.maximum(a, b)
        for k in (0, 1):
            for s in (-1.0, 1.0):
                e = np.zeros(2)
                e[k] = s
                x = cc + P.cr[:, None] * e
                on = np.einsum("ij,ij->i", x - a, cn) >= 0
                if s > 0:
                    box_hi[:, k] = np.where(on, np.maximum(box_hi[:, k], x[:, k]), box_hi[:, k])
                else:
                    box_lo[:, k] = np.where(on, np.minimum(box_lo[:, k], x[:, k]), box_lo[:, k])
        meet = ((box_lo[:, 0] <= t1) & (box_hi[:, 0] >= t0)
                & (box_lo[:, 1] <= o1) & (box_hi[:, 1] >= o0))
        if meet.any():
            return True
    return False


@dataclass(frozen=True)
class PlaneFrame:
    """World placement of a plane entity: origin, in-plane axes, normal."""

    o: np.ndarray
    ex: np.ndarray
    ey: np.ndarray
    n: np.ndarray

    @classmethod
    def of(cls, pe: PosedEntity) -> PlaneFrame:
        w = pe.world
        R = np.array(w.matrix3)
        return cls(np.array(w.translation), R[:, 0], R[:, 1], R[:, 2])

    def uv(self, x: np.ndarray) -> np.ndarray:
        y = np.asarray(x, float) - self.o
        return np.array([y @ self.ex, y @ self.ey])

    def height(self, x: np.ndarray) -> float:
        return float((np.asarray(x, float) - self.o) @ self.n)

    def world(self, uv: np.ndarray) -> np.ndarray:
        uv = np.asarray(uv, float).reshape(-1, 2)
        return self.o + uv[:, :1] * self.ex + uv[:, 1:] * self.ey


def plane_ok(pe: PosedEntity) -> bool:
    """A positive plane entity whose boundaries are lines and arcs."""
    return pe.entity.surface.kind == "plane" and positive(pe) and not has_curve_edges(pe)


def planar_verdict(method: str, pe: PosedEntity, P: Pieces, frame: PlaneFrame, band: float,
                    crossing: list[Callable[[Pieces], CutCurve]],
                    touch_only: list[Callable[[Pieces], CutCurve]],
                    near_set: Callable[[float], bool]) -> EntityPairResult | None:
    """Combine curve classifications into a verdict.

    ``crossing``: the exact intersection curves along which the surfaces
    cross; ``touch_only``: curves on which the surfaces meet only within
    tolerance (tangency band, rims, the tolerance set's boundary). Both are
    given as callables of the pieces that cut them, so that the second set
    is only built when needed. ``near_set(m)`` is True when a boundary piece
    comes within ``m`` of the set of plane points within tolerance of the
    other surface.

    When no piece comes within the band of that set, Π is constant on each
    of its components (which hold every tested curve), so the curves are
    classified uncut, by one point each. Otherwise they are cut by every
    piece; and when no cut curve meets the material but a piece enters the
    set, an island of material could hide between them: the pair is declined.
    """
    clear = not near_set(band)
    Q = _NO_PIECES if clear else P
    hits = _classify(pe, band, [f(Q) for f in crossing], clear) if crossing else []
    if any(h.penetrating for h in hits):
        pts = np.concatenate([h.points for h in hits if h.penetrating])
        return hit(method, False, frame.world(pts), [frame.world(r) for h in hits for r in h.runs])
    if clear and crossing:
        # each component of the set holds a crossing curve, none of them material
        return free(method)
    hits += _classify(pe, band, [f(Q) for f in touch_only], clear)
    if any(h.touching for h in hits):
        pts = np.concatenate([h.points for h in hits if h.touching])
        return hit(method, True, frame.world(pts), [frame.world(r) for h in hits for r in h.runs])
    if not clear and near_set(0.0):
        return None
    return free(method)
