"""Triangles of a mesh against one exact analytic entity, batched.

A mesh face is a planar entity bounded by a three-vertex loop, so the
reference for a triangle against an entity is :func:`detector.pairs.entity_pair`
on :func:`triangle_entity` (a Plane surface, one straight-edged loop). The
functions here give the same verdicts for ``n`` triangles at once, numpy over
arrays of triangles, by closed forms where the entity has one:

* **plane entities** (any region: polygon and arc loops, several loops,
  holes): the triangle's heights over the plane (within ``tol``: on it) give
  the segment where the triangle meets the plane, in the entity's (u, v);
  the segment is cut at every parameter where it may meet a boundary piece
  of the material (the pieces' lines and circles, their end points and
  closest approaches: a superset), and Π at every cut and every piece's
  midpoint classifies it (as :mod:`detector.plane_plane`). A piece inside the
  material, longer than ``tol``, away from the triangle's edges and with
  material on both sides of it is a penetration; anything else that meets is
  a touching contact. A triangle in the plane (every vertex within ``tol``)
  touches when its interior overlaps the material's: its centroid inside
  both by more than the band decides at once; with no boundary piece near
  the triangle, Π is constant over it and its centroid decides; the rest go
  to the reference.
* **full cylinders** (whole u period, a v-range, no holes), **full
  spheres** and **hemispheres** (a capsule's caps: the triangle clipped to
  the material's half-space first): the range of the distance to the axis
  (centre) over the triangle clipped to the range slab, ``[dmin, dmax]``, is
  exact (the clipped triangle is convex and connected: ``dmax`` at a vertex,
  ``dmin`` at the axis' piercing point or the centre's foot, else on a
  boundary segment, a quadratic each). The surfaces meet within ``tol`` iff
  ``[dmin, dmax]`` meets ``[r - tol, r + tol]`` (slab padded by ``tol``),
  and cross iff the triangle inset by ``tol`` and clipped to the slab shrunk
  by ``tol`` has points both deeper than ``r - tol`` and farther than
  ``r + tol`` (as :func:`detector.closed_forms.forms.sphere_cylinder`).
  Cheap culls go first: the slab, the vertices' largest distance, and the
  supporting line of the centroid's radial direction (a lower bound on the
  distance, least at a vertex).
* everything else (other partial ranges, holes in curved entities, cones, tori,
  revolution, ruled and bicubic patches, undecided coplanar triangles): the
  reference itself, :func:`detector.pairs.entity_pair` on a triangle entity,
  for the triangles that meet the entity's hull (its k-DOP of exact
  extents). Nothing is reported free for want of a closed form.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from cadlink.entities import TOL, Entity, GeometryError, Loop, Plane, Region, Transform

from .closed_forms.common import full_sphere, ranged_cylinder
from .closed_forms.planar_material import Pieces, plane_ok, plane_pieces, strict_material
from .core import Context, PosedEntity
from .distance import entity_distance
from .pairs import entity_pair
from .triangles import (
    EDGES,
    axis_range,
    ball_range,
    clip,
    closest_on_triangles,
    cross2,
    dot,
    inset,
    level_segment,
    radius_point,
)

__all__ = ["TriangleEntityHits", "triangle_entity", "triangles_entity",
           "triangles_entity_distance"]

#: Side probes of a piece of the plane-plane segment are this many tolerances
#: off it (as :data:`detector.plane_plane.PROBE_FACTOR`).
PROBE_FACTOR = 8.0


@dataclass
class TriangleEntityHits:
    """Per-triangle verdicts of :func:`triangles_entity`.

    Attributes
    ----------
    colliding : (n,) bool
        The triangle meets the entity's material (within ``tol``).
    touching : (n,) bool
        Colliding only within tolerance: no proper crossing.
    points : (n, 3) float
        A world witness point per colliding triangle (NaN where free).
    fallback : (n,) bool
        Decided by the reference :func:`detector.pairs.entity_pair` (no
        closed form applied), for profiles and tests.
    """

    colliding: np.ndarray
    touching: np.ndarray
    points: np.ndarray
    fallback: np.ndarray

    @classmethod
    def free(cls, n: int) -> TriangleEntityHits:
        """``n`` free triangles."""
        return cls(np.zeros(n, bool), np.zeros(n, bool), np.full((n, 3), np.nan),
                   np.zeros(n, bool))


def triangle_entity(corners, name: str | None = None) -> Entity:
    """One world triangle ``(3, 3)`` as a planar entity: a Plane surface in a
    frame at the first corner (x along the first edge, z the right-handed
    normal) bounded by a three-vertex loop — the reference the batched kernels
    are tested against."""
    c = np.asarray(corners, float).reshape(3, 3)
    normal = np.cross(c[1] - c[0], c[2] - c[0])
    frame = Transform.from_frame(c[0], normal, c[1] - c[0])
    uv = frame.inverse().apply(c)[:, :2]
    return Entity(Plane(), Region(loops=[Loop(uv)]), name=name, frame=frame)


# ---------------------------------------------------------------------------
# curved entities: cylinders, spheres, hemispheres
# ---------------------------------------------------------------------------
def _cylinder(T: np.ndarray, pe: PosedEntity, tol: float) -> TriangleEntityHits:
    """Triangles (world) against a full v-ranged cylinder without holes."""
    n = len(T)
    out = TriangleEntityHits.free(n)
    W = pe.world
    L = W.inverse().apply(T.reshape(-1, 3)).reshape(n, 3, 3)
    r = pe.entity.surface.radius
    v0, v1 = pe.entity.effective_region.v_range
    # cheap culls: beyond the slab, wholly inside the tube, wholly outside
    # it (rho(x) >= e . x for the unit radial direction e of the centroid,
    # whose least value over the triangle is at a vertex)
    z = L[..., 2]
    rv = np.hypot(L[..., 0], L[..., 1])
    g = L[..., :2].sum(axis=1)
    e = g / np.maximum(np.hypot(g[:, 0], g[:, 1]), 1e-300)[:, None]
    k = np.flatnonzero((z.max(axis=1) >= v0 - tol) & (z.min(axis=1) <= v1 + tol)
                       & (rv.max(axis=1) >= r - tol)
                       & ((L[..., :2] * e[:, None]).sum(axis=2).min(axis=1) <= r + tol))
    if not len(k):
        return out
    # the triangle in the padded slab, and inset by tol in the shrunk slab
    # (for the crossing test), in one pass
    m = len(k)
    Ti, ok = inset(L[k], tol)
    lo = np.concatenate([np.full(m, v0 - tol), np.full(m, v0 + tol)])
    hi = np.concatenate([np.full(m, v1 + tol), np.full(m, v1 - tol)])
    dmin, dmax, pmin, pmax = axis_range(np.concatenate([L[k], Ti]), lo, hi)
    emin, emax = dmin[m:], dmax[m:]
    dmin, dmax, pmin, pmax = dmin[:m], dmax[:m], pmin[:m], pmax[:m]
    hit = (dmin <= r + tol) & (dmax >= r - tol)
    if not hit.any():
        return out
    k, pmin, pmax, ok, emin, emax = k[hit], pmin[hit], pmax[hit], ok[hit], emin[hit], emax[hit]
    cross = ok & (emin < r - tol) & (emax > r + tol)
    x = radius_point(pmin, pmax, pmin[:, :2], pmax[:, :2], r)
    out.colliding[k] = True
    out.touching[k] = ~cross
    out.points[k] = W.apply(x)
    return out


def _sphere(T: np.ndarray, pe: PosedEntity, tol: float) -> TriangleEntityHits:
    """Triangles (world) against a full sphere."""
    n = len(T)
    out = TriangleEntityHits.free(n)
    c = np.asarray(pe.world.translation, float)
    R = pe.entity.surface.radius
    Y = T - c
    dv = np.sqrt((Y * Y).sum(axis=2))
    # cheap culls: wholly inside the ball, or wholly outside it (|y| >= e . y
    # for the unit direction e of the centroid, least at a vertex)
    g = Y.sum(axis=1)
    e = g / np.maximum(np.sqrt((g * g).sum(axis=1)), 1e-300)[:, None]
    k = np.flatnonzero((dv.max(axis=1) >= R - tol)
                       & ((Y * e[:, None]).sum(axis=2).min(axis=1) <= R + tol))
    if not len(k):
        return out
    # the triangles, and inset by tol (for the crossing test), in one pass
    m = len(k)
    Tk, dv = T[k], dv[k]
    Ti, ok = inset(Tk, tol)
    both = np.concatenate([Tk, Ti])
    near = closest_on_triangles(both, np.broadcast_to(c, (2 * m, 3)))
    dmin = np.sqrt(((near - c) ** 2).sum(axis=1))
    near, emin, dmin = near[:m], dmin[m:], dmin[:m]
    far = Tk[np.arange(m), np.argmax(dv, axis=1)]
    hit = (dmin <= R + tol) & (dv.max(axis=1) >= R - tol)
    if not hit.any():
        return out
    k, near, far, ok, emin, Ti = k[hit], near[hit], far[hit], ok[hit], emin[hit], Ti[hit]
    emax = np.sqrt(((Ti - c) ** 2).sum(axis=2).max(axis=1))
    cross = ok & (emin < R - tol) & (emax > R + tol)
    out.colliding[k] = True
    out.touching[k] = ~cross
    out.points[k] = radius_point(near, far, near - c, far - c, R)
    return out


def _half_sphere_side(pe: PosedEntity) -> float | None:
    """+1 for a hemisphere ``v in [0, pi/2]`` (material at z >= 0 of its
    frame), -1 for ``v in [-pi/2, 0]``, None for any other entity (a
    positive sphere with a whole u period, no loops and no holes only)."""
    e = pe.entity
    reg = e.effective_region
    if (e.surface.kind != "sphere" or e.is_negative or pe.holes or reg.has_loops
            or reg.u_range is not None or reg.v_range is None):
        return None
    v0, v1 = reg.v_range
    half, eps = np.pi / 2, 1e-12
    if abs(v0) <= eps and v1 >= half - eps:
        return 1.0
    if v0 <= -half + eps and abs(v1) <= eps:
        return -1.0
    return None


def _half_sphere(T: np.ndarray, pe: PosedEntity, tol: float, side: float
                 ) -> TriangleEntityHits:
    """Triangles (world) against a hemisphere (a capsule's cap): the full
    sphere's closed form on the triangle clipped to the material's half-space
    (padded by tol; for the crossing test the inset triangle clipped to the
    half-space shrunk by tol)."""
    n = len(T)
    out = TriangleEntityHits.free(n)
    W = pe.world
    R = pe.entity.surface.radius
    Y = W.inverse().apply(T.reshape(-1, 3)).reshape(n, 3, 3)
    dv = np.sqrt((Y * Y).sum(axis=2))
    g = Y.sum(axis=1)
    e = g / np.maximum(np.sqrt((g * g).sum(axis=1)), 1e-300)[:, None]
    k = np.flatnonzero((dv.max(axis=1) >= R - tol)
                       & ((Y * e[:, None]).sum(axis=2).min(axis=1) <= R + tol)
                       & ((side * Y[..., 2]).max(axis=1) >= -tol))
    if not len(k):
        return out
    m = len(k)
    Yk = Y[k]
    Yi, ok_in = inset(Yk, tol)
    both = np.concatenate([Yk, Yi])
    shift = np.concatenate([np.full(m, tol), np.full(m, -tol)])
    Q, ok = clip(both, side * both[..., 2] + shift[:, None])
    dmin, dmax, pmin, pmax = ball_range(Q, ok)
    emin, emax, ok_e = dmin[m:], dmax[m:], ok[m:] & ok_in
    dmin, dmax, pmin, pmax = dmin[:m], dmax[:m], pmin[:m], pmax[:m]
    hit = (dmin <= R + tol) & (dmax >= R - tol)
    if not hit.any():
        return out
    k, pmin, pmax = k[hit], pmin[hit], pmax[hit]
    cross = ok_e[hit] & (emin[hit] < R - tol) & (emax[hit] > R + tol)
    out.colliding[k] = True
    out.touching[k] = ~cross
    out.points[k] = W.apply(radius_point(pmin, pmax, pmin, pmax, R))
    return out


# ---------------------------------------------------------------------------
# planar entities
# ---------------------------------------------------------------------------
def _material(pe: PosedEntity, uv: np.ndarray) -> np.ndarray:
    """Π of ``pe`` at ``uv (n, 2)`` as bools — :meth:`PosedEntity.material`
    (in the region, boundary band included; in no hole, its band excluded),
    each hole tested only on the points inside its rect (as
    :mod:`detector.plane_plane` does)."""
    if not len(uv):
        return np.zeros(0, bool)
    out = pe.entity.contains(uv)
    pad = 2.0 * TOL.param
    for hole in pe.holes:
        u0, u1, v0, v1 = hole.rect
        k = np.flatnonzero(out & (uv[:, 0] >= u0 - pad) & (uv[:, 0] <= u1 + pad)
                           & (uv[:, 1] >= v0 - pad) & (uv[:, 1] <= v1 + pad))
        if len(k):
            out[k] &= ~hole.contains(uv[k])
    return out


_PIECES: weakref.WeakKeyDictionary[Entity, tuple[tuple[Entity, ...], Pieces]] = \
    weakref.WeakKeyDictionary()


def _pieces(pe: PosedEntity) -> Pieces:
    """:func:`plane_pieces` of a posed plane entity, cached per entity and
    holes (they are in the entity's own (u, v): the pose does not move them)."""
    got = _PIECES.get(pe.entity)
    if got is not None and got[0] == pe.holes:
        return got[1]
    P = plane_pieces(pe)
    _PIECES[pe.entity] = (pe.holes, P)
    return P


def _piece_boxes(P: Pieces) -> tuple[np.ndarray, np.ndarray, int]:
    """Boxes ``lo, hi (k + m, 2)`` of the straight pieces and of the arcs'
    whole circles (conservative), and the number of straight pieces."""
    lo = [np.minimum(P.sa, P.sb), P.cc - P.cr[:, None]]
    hi = [np.maximum(P.sa, P.sb), P.cc + P.cr[:, None]]
    return np.concatenate(lo), np.concatenate(hi), len(P.sa)


def _segment_cuts(P: Pieces, A: np.ndarray, B: np.ndarray, near: np.ndarray) -> np.ndarray:
    """Parameters ``(n, K)`` in ``[0, 1]`` cutting each segment ``A -> B`` at
    every point where it may meet a boundary piece ``near`` it (``(n, k + m)``
    flags; a superset: crossings with the pieces' lines and circles,
    projections of their ends, closest approaches), sorted, NaN-padded and
    trimmed to the longest row."""
    D = B - A
    dd = dot(D, D)[:, None]
    ns = len(P.sa)
    out = [np.zeros((len(A), 1)), np.ones((len(A), 1))]
    with np.errstate(divide="ignore", invalid="ignore"):
        if ns:
            d = P.sb - P.sa                                   # (k, 2)
            w = P.sa[None] - A[:, None]                       # (n, k, 2)
            den = cross2(D[:, None], d[None])
            m = np.where(near[:, :ns], 1.0, np.nan)
            out += [m * cross2(w, d[None]) / den, m * dot(w, D[:, None]) / dd,
                    m * dot(P.sb[None] - A[:, None], D[:, None]) / dd]
        if len(P.ca):
            f = A[:, None] - P.cc[None]                       # (n, m, 2)
            qb = dot(f, D[:, None])
            qc = dot(f, f) - P.cr[None] ** 2
            disc = qb * qb - dd * qc
            m = np.where(near[:, ns:] & (disc >= 0), 1.0, np.nan)
            sq = np.sqrt(np.abs(disc))
            m2 = np.where(near[:, ns:], 1.0, np.nan)
            out += [m * (-qb + sq) / dd, m * (-qb - sq) / dd, m2 * -qb / dd,
                    m2 * dot(P.ca[None] - A[:, None], D[:, None]) / dd,
                    m2 * dot(P.cb[None] - A[:, None], D[:, None]) / dd]
    t = np.concatenate(out, axis=1)
    t = np.where(np.isfinite(t) & (t >= 0.0) & (t <= 1.0), t, np.nan)
    t = np.where((dd > 0) | (np.arange(t.shape[1]) == 0)[None], t, np.nan)
    t = np.sort(t, axis=1)
    return t[:, :max(int(np.isfinite(t).sum(axis=1).max()), 1)]


def _plane_crossing(T: np.ndarray, uv: np.ndarray, h: np.ndarray, pe: PosedEntity, P: Pieces,
                    tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangles whose plane crosses the entity's (heights ``h`` snapped to 0
    within ``tol``): colliding, touching and the (u, v) witness.

    A segment with no boundary piece near it (boxes apart by more than the
    side probes' offset) lies in one material component with its probes:
    its midpoint decides. The others are cut (:func:`_segment_cuts`) and
    every cut, piece midpoint and side probe is classified in one call."""
    n = len(T)
    A, B, has, along = level_segment(uv, h)
    D = B - A
    length = np.hypot(D[:, 0], D[:, 1])
    delta = PROBE_FACTOR * max(tol, TOL.param)
    pad = delta + tol
    blo, bhi, _ = _piece_boxes(P)
    slo, shi = np.minimum(A, B) - pad, np.maximum(A, B) + pad
    near = ((slo[:, None] <= bhi[None]) & (shi[:, None] >= blo[None])).all(axis=2)
    busy = near.any(axis=1) & has
    colliding = np.zeros(n, bool)
    crossing = np.zeros(n, bool)
    w = 0.5 * (A + B)
    clear = np.flatnonzero(has & ~busy)
    b = np.flatnonzero(busy)
    if not len(b):
        on = _material(pe, w[clear])
        colliding[clear] = on
        crossing[clear] = on & (length[clear] > tol) & ~along[clear]
        return colliding, colliding & ~crossing, w
    Ab, D, lb, al = A[b], D[b], length[b], along[b]
    t = _segment_cuts(P, Ab, B[b], near[b])
    nb, m = t.shape
    cut_ok = np.isfinite(t)
    tm = 0.5 * (t[:, :-1] + t[:, 1:])
    mid_ok = np.isfinite(tm)
    cuts = Ab[:, None] + np.where(cut_ok, t, 0.0)[..., None] * D[:, None]
    mids = Ab[:, None] + np.where(mid_ok, tm, 0.0)[..., None] * D[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        side = np.where(lb[:, None] > 0, np.stack([-D[:, 1], D[:, 0]], 1) / lb[:, None],
                        0.0) * delta
    pts = np.concatenate([cuts, mids, mids + side[:, None], mids - side[:, None]], axis=1)
    ok = np.concatenate([cut_ok, mid_ok, mid_ok, mid_ok], axis=1)
    # one material call: the busy rows' points, then the clear rows' midpoints
    flat = _material(pe, np.concatenate([pts[ok], w[clear]]))
    on_clear = flat[len(flat) - len(clear):]
    colliding[clear] = on_clear
    crossing[clear] = on_clear & (length[clear] > tol) & ~along[clear]
    on = np.zeros(ok.shape, bool)
    on[ok] = flat[:len(flat) - len(clear)]
    on_cut = on[:, :m]
    on_mid = on[:, m:2 * m - 1]
    two = on[:, 2 * m - 1:3 * m - 2] & on[:, 3 * m - 2:]
    piece = np.where(mid_ok, (t[:, 1:] - t[:, :-1]) * lb[:, None], 0.0)
    pen = on_mid & two & (piece > tol) & ~al[:, None]
    colliding[b] = on_cut.any(axis=1) | on_mid.any(axis=1)
    crossing[b] = pen.any(axis=1)
    # witness: a penetrating midpoint, else an interfering midpoint, else a cut
    idx = np.arange(nb)
    wm = np.where(pen.any(axis=1), np.argmax(pen, axis=1), np.argmax(on_mid, axis=1))
    w[b] = np.where(on_mid.any(axis=1)[:, None], mids[idx, wm],
                    cuts[idx, np.argmax(on_cut, axis=1)])
    return colliding, colliding & ~crossing, w


def _pieces_near_triangles(P: Pieces, tri: np.ndarray, pad: float) -> np.ndarray:
    """Whether some boundary piece may come within ``pad`` of each triangle
    ``(n, 3, 2)``: separating axes between the triangle and each straight
    piece's box; for an arc, whether its whole circle's annulus of width
    ``pad`` meets the triangle (conservative: the circle holds the arc)."""
    n = len(tri)
    near = np.zeros(n, bool)
    if len(P.sa):
        blo, bhi = np.minimum(P.sa, P.sb) - pad, np.maximum(P.sa, P.sb) + pad    # (k, 2)
        meet = ((tri.min(axis=1)[:, None] <= bhi[None]) & (tri.max(axis=1)[:, None] >= blo[None])
                ).all(axis=2)                                                    # (n, k)
        corners = np.stack([blo, np.column_stack([bhi[:, 0], blo[:, 1]]), bhi,
                            np.column_stack([blo[:, 0], bhi[:, 1]])], axis=1)    # (k, 4, 2)
        for i, j in EDGES:
            e = tri[:, j] - tri[:, i]
            nrm = np.stack([e[:, 1], -e[:, 0]], axis=1)                          # (n, 2)
            s_tri = dot(tri[:, 3 - i - j] - tri[:, i], nrm)      # the side of the triangle
            s_box = (np.einsum("kcd,nd->nkc", corners, nrm)
                     - dot(tri[:, i], nrm)[:, None, None])
            sep = np.where(s_tri[:, None] >= 0, s_box.max(axis=2) < 0, s_box.min(axis=2) > 0)
            meet &= ~sep
        near |= meet.any(axis=1)
    if len(P.ca):
        m = len(P.cc)
        T3 = np.concatenate([tri, np.zeros((n, 3, 1))], axis=2)
        T3 = np.repeat(T3, m, axis=0)                                            # (n m, 3, 3)
        c3 = np.tile(np.column_stack([P.cc, np.zeros(m)]), (n, 1))
        dmin = np.linalg.norm(closest_on_triangles(T3, c3) - c3, axis=1)
        dmax = np.linalg.norm(T3 - c3[:, None], axis=2).max(axis=1)
        r = np.tile(P.cr, n)
        near |= ((dmin <= r + pad) & (dmax >= r - pad)).reshape(n, m).any(axis=1)
    return near


def _plane_coplanar(uv: np.ndarray, pe: PosedEntity, P: Pieces, tol: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangles in the entity's plane: colliding, decided, witness (u, v).

    The centroid inside the triangle and the material by more than the
    bands is an overlap in area; with no boundary piece near the triangle
    Π is constant over it, so the centroid decides; the others are
    undecided."""
    n = len(uv)
    c = uv.mean(axis=1)
    e = [uv[:, j] - uv[:, i] for i, j in EDGES]
    area2 = np.abs(cross2(e[0], -e[2]))
    lens = np.stack([np.hypot(x[:, 0], x[:, 1]) for x in e], axis=1)
    deep = area2 / (3.0 * lens.max(axis=1)) > PROBE_FACTOR * max(tol, TOL.param)
    inner = deep & strict_material(pe, c, TOL.param)
    decided = inner.copy()
    rest = np.flatnonzero(~decided)
    colliding = inner.copy()
    if len(rest):
        clear = ~_pieces_near_triangles(P, uv[rest], tol + TOL.param)
        k = rest[clear]
        decided[k] = True
        colliding[k] = deep[k] & _material(pe, c[k])
    return colliding, decided, c if n else np.zeros((0, 2))


def _plane(T: np.ndarray, pe: PosedEntity, tol: float
           ) -> tuple[TriangleEntityHits, np.ndarray]:
    """Triangles (world) against a planar entity with its holes; the second
    result flags the triangles left undecided (coplanar near the boundary)."""
    n = len(T)
    W = pe.world
    L = W.inverse().apply(T.reshape(-1, 3)).reshape(n, 3, 3)
    uv, h = L[..., :2], np.where(np.abs(L[..., 2]) <= tol, 0.0, L[..., 2])
    out = TriangleEntityHits.free(n)
    undecided = np.zeros(n, bool)
    u0, u1, v0, v1 = pe.entity.rect
    box = ((uv[..., 0].max(1) >= u0 - tol) & (uv[..., 0].min(1) <= u1 + tol)
           & (uv[..., 1].max(1) >= v0 - tol) & (uv[..., 1].min(1) <= v1 + tol))
    side = (h > 0).all(axis=1) | (h < 0).all(axis=1)
    flat = (h == 0).all(axis=1)
    P = _pieces(pe)
    k = np.flatnonzero(box & ~side & ~flat)
    if len(k):
        col, tou, w = _plane_crossing(T[k], uv[k], h[k], pe, P, tol)
        out.colliding[k], out.touching[k] = col, tou
        out.points[k] = np.where(col[:, None], W.apply(np.column_stack([w, np.zeros(len(k))])),
                                 np.nan)
    k = np.flatnonzero(box & flat)
    if len(k):
        col, dec, w = _plane_coplanar(uv[k], pe, P, tol)
        out.colliding[k], out.touching[k] = col, col
        out.points[k] = np.where(col[:, None], W.apply(np.column_stack([w, np.zeros(len(k))])),
                                 np.nan)
        undecided[k] = ~dec
    return out, undecided


# ---------------------------------------------------------------------------
# the reference, for what has no closed form
# ---------------------------------------------------------------------------
def _hull_meets(T: np.ndarray, pe: PosedEntity, pad: float) -> np.ndarray:
    """Triangles (world) not separated from the entity's hull (its k-DOP of
    exact extents, :attr:`entities.Entity.hull`) by one of its face planes,
    padded by ``pad``: a superset of the triangles that can meet it."""
    hull = pe.entity.hull
    L = pe.pose.inverse().apply(T.reshape(-1, 3)).reshape(-1, 3, 3)
    lo = (L @ hull.directions.T).min(axis=1)                 # (n, k)
    return (lo <= hull.offsets + pad).all(axis=1)


def _reference(T: np.ndarray, pe: PosedEntity, ctx: Context, which: np.ndarray,
               out: TriangleEntityHits) -> None:
    """Decide triangles ``which`` by :func:`entity_pair` on triangle entities.

    A sliver the mesh kept (height above its numerical zero) that is too thin
    for a planar loop (area within the numerical zero of its own size) is
    named in a GeometryError: no verdict is guessed for it."""
    for i in which:
        try:
            tri = triangle_entity(T[i], name=f"triangle {int(i)}")
        except GeometryError as exc:
            raise GeometryError(f"triangle {int(i)} is too thin to be checked against "
                                f"{pe.entity.name!r} ({exc.message})", "triangles") from None
        res = entity_pair(PosedEntity(tri, Transform()), pe, ctx)
        out.fallback[i] = True
        out.colliding[i] = res.colliding
        out.touching[i] = res.colliding and res.touching
        out.points[i] = res.points[0] if res.colliding and len(res.points) else np.nan


def _closed_form(T: np.ndarray, pe: PosedEntity, tol: float
                 ) -> tuple[TriangleEntityHits, np.ndarray] | None:
    """The closed-form kernel for ``pe``'s kind, or None (no closed form)."""
    if plane_ok(pe):
        return _plane(T, pe, tol)
    if ranged_cylinder(pe):
        return _cylinder(T, pe, tol), np.zeros(len(T), bool)
    if full_sphere(pe):
        return _sphere(T, pe, tol), np.zeros(len(T), bool)
    side = _half_sphere_side(pe)
    if side is not None:
        return _half_sphere(T, pe, tol, side), np.zeros(len(T), bool)
    return None


def triangles_entity(corners, pe: PosedEntity, ctx: Context) -> TriangleEntityHits:
    """Interference of ``n`` world triangles with one posed entity, batched.

    Parameters
    ----------
    corners : (n, 3, 3) array_like
        World triangles (non-degenerate).
    pe : PosedEntity
        Any entity, with its holes.
    ctx : Context
        ``ctx.tol.geometric`` is the contact tolerance.

    Returns
    -------
    TriangleEntityHits
        The verdict of :func:`detector.pairs.entity_pair` for each triangle
        as a planar entity (:func:`triangle_entity`) against ``pe``: closed
        forms for planes, full cylinders and full spheres, the reference
        itself for the rest (see the module docs).
    """
    T = np.asarray(corners, float).reshape(-1, 3, 3)
    tol = float(ctx.tol.geometric)
    res = _closed_form(T, pe, tol)
    if res is not None:
        out, undecided = res
        _reference(T, pe, ctx, np.flatnonzero(undecided), out)
        return out
    out = TriangleEntityHits.free(len(T))
    _reference(T, pe, ctx, np.flatnonzero(_hull_meets(T, pe, tol)), out)
    return out


# ---------------------------------------------------------------------------
# distance
# ---------------------------------------------------------------------------
def _bounds_sphere(T: np.ndarray, pe: PosedEntity):
    """Exact per-triangle distance to a full sphere, with witnesses."""
    n = len(T)
    c = np.asarray(pe.world.translation, float)
    R = pe.entity.surface.radius
    near = closest_on_triangles(T, np.broadcast_to(c, (n, 3)))
    dv = np.linalg.norm(T - c, axis=2)
    far = T[np.arange(n), np.argmax(dv, axis=1)]
    dmin, dmax = np.linalg.norm(near - c, axis=1), dv.max(axis=1)
    inside = dmax < R                       # the triangle within the ball
    pa = np.where(inside[:, None], far, near)
    cross = (dmin <= R) & (dmax >= R)
    pa = np.where(cross[:, None], radius_point(near, far, near - c, far - c, R), pa)
    v = pa - c
    nv = np.linalg.norm(v, axis=1, keepdims=True)
    pb = np.where(nv > 0, c + R * v / np.where(nv > 0, nv, 1.0), c + np.array([R, 0.0, 0.0]))
    d = np.where(cross, 0.0, np.where(inside, R - dmax, dmin - R))
    return d, np.where(cross, 0.0, np.linalg.norm(pa - pb, axis=1)), pa, np.where(
        cross[:, None], pa, pb)


def _patch_point(x: np.ndarray, r: float, v0: float, v1: float) -> np.ndarray:
    """Nearest points of the cylinder patch (axis frame) to points ``(n, 3)``."""
    rho = np.hypot(x[:, 0], x[:, 1])
    e = np.where((rho > 0)[:, None], x[:, :2] / np.where(rho > 0, rho, 1.0)[:, None], [1.0, 0.0])
    return np.column_stack([r * e, np.clip(x[:, 2], v0, v1)])


def _bounds_cylinder(T: np.ndarray, pe: PosedEntity):
    """Per-triangle bounds on the distance to a full v-ranged cylinder: the
    lower bound is the larger of the distance to the infinite cylinder and
    the axial gap to the slab; the upper bound is attained by a triangle
    point (nearest to the infinite cylinder within the slab, or a vertex) and
    its nearest patch point. Both are exact when the nearest point of the
    infinite cylinder lies in the slab."""
    n = len(T)
    W = pe.world
    L = W.inverse().apply(T.reshape(-1, 3)).reshape(n, 3, 3)
    r = pe.entity.surface.radius
    v0, v1 = pe.entity.effective_region.v_range
    big = 1e300
    dmin, dmax, _, _ = axis_range(L, -big, big)
    gap = np.maximum(np.maximum(v0 - L[..., 2].max(axis=1), L[..., 2].min(axis=1) - v1), 0.0)
    lower = np.maximum(np.maximum(dmin - r, r - dmax), 0.0)
    lower = np.maximum(lower, gap)
    smin, _, qmin, qmax = axis_range(L, v0, v1)
    cand = [L[:, 0], L[:, 1], L[:, 2]]
    has = np.isfinite(smin)
    qmin = np.where(has[:, None], qmin, L[:, 0])
    qmax = np.where(has[:, None], qmax, L[:, 0])
    rad = radius_point(qmin, qmax, qmin[:, :2], qmax[:, :2], r)
    cand.append(rad)
    C = np.stack(cand, axis=1)                                  # (n, 4, 3)
    Q = _patch_point(C.reshape(-1, 3), r, v0, v1).reshape(C.shape)
    d = np.linalg.norm(C - Q, axis=2)
    k = np.argmin(d, axis=1)
    idx = np.arange(n)
    upper = d[idx, k]
    return lower, upper, W.apply(C[idx, k]), W.apply(Q[idx, k])


def _segment_piece_gap(P: Pieces, A: np.ndarray, B: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The least distance ``(n,)`` from segments ``A -> B`` of the (u, v)
    plane to the boundary pieces (arcs by their whole circles: a lower bound
    on the distance to the pieces), with a closest pair ``(n, 2)`` each (on
    the segment, on the piece or its circle); 0 where a segment meets one."""
    n = len(A)
    best = np.full(n, np.inf)
    pa, pb = A.copy(), A.copy()

    def foot(p, a, b):
        """Closest points of segments a -> b to points p (broadcast)."""
        d = b - a
        dd = (d * d).sum(axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.clip(np.where(dd > 0, ((p - a) * d).sum(axis=-1) / dd, 0.0), 0.0, 1.0)
        return a + t[..., None] * d

    def take(dist, x, y):
        nonlocal best, pa, pb
        k = np.argmin(dist, axis=1)
        i = np.arange(n)
        dk = dist[i, k]
        better = dk < best
        best = np.where(better, dk, best)
        pa = np.where(better[:, None], x[i, k], pa)
        pb = np.where(better[:, None], y[i, k], pb)

    if len(P.sa):
        a, b = A[:, None], B[:, None]                            # (n, 1, 2)
        c, d = P.sa[None], P.sb[None]                            # (1, k, 2)
        for x, y in ((a, foot(a, c, d)), (b, foot(b, c, d)),
                     (foot(c, a, b), c), (foot(d, a, b), d)):
            x, y = np.broadcast_arrays(x, y)
            take(np.sqrt(((x - y) ** 2).sum(axis=-1)), x, y)
        o1 = cross2(b - a, c - a)
        o2 = cross2(b - a, d - a)
        o3 = cross2(d - c, a - c)
        o4 = cross2(d - c, b - c)
        meet = (np.sign(o1) * np.sign(o2) < 0) & (np.sign(o3) * np.sign(o4) < 0)
        best = np.where(meet.any(axis=1), 0.0, best)
    if len(P.ca):
        c, r = P.cc[None], P.cr[None]
        q = foot(c, A[:, None], B[:, None])                      # (n, m, 2)
        dq = np.sqrt(((q - c) ** 2).sum(axis=-1))
        ends = np.stack([A, B], axis=1)                          # (n, 2, 2)
        de = np.sqrt(((ends[:, :, None] - c[:, None]) ** 2).sum(axis=-1))   # (n, 2, m)
        far = np.argmax(de, axis=1)                              # (n, m)
        e = np.take_along_axis(ends[:, :, None].repeat(len(P.cc), 2),
                               far[:, None, :, None].repeat(2, 3), axis=1)[:, 0]
        dmax = de.max(axis=1)
        outside = dq > r
        x = np.where(outside[..., None], q, e)
        v = x - c
        nv = np.sqrt((v * v).sum(axis=-1))
        y = c + r[..., None] * v / np.where(nv > 0, nv, 1.0)[..., None]
        dist = np.where(outside, dq - r, np.where(dmax < r, r - dmax, 0.0))
        take(dist, x, y)
    return best, pa, pb


def _polygon_piece_gap(P: Pieces, Q: np.ndarray) -> np.ndarray:
    """A lower bound ``(n,)`` on the distance from convex polygons ``Q (n, k,
    2)`` (padded by repeated vertices) to the boundary pieces: the least gap
    of their edges (:func:`_segment_piece_gap`), 0 when a piece's end lies
    inside a polygon (a piece inside it crosses no edge)."""
    n, k = Q.shape[:2]
    gap, _, _ = _segment_piece_gap(P, Q.reshape(-1, 2), np.roll(Q, -1, axis=1).reshape(-1, 2))
    gap = gap.reshape(n, k).min(axis=1)
    ends = np.concatenate([P.sa, P.sb, P.ca, P.cb])
    if len(ends):
        E = np.roll(Q, -1, axis=1) - Q                                   # (n, k, 2)
        side = cross2(E[:, None], ends[None, :, None] - Q[:, None])     # (n, q, k)
        inside = (side >= 0).all(axis=2) | (side <= 0).all(axis=2)
        gap = np.where(inside.any(axis=1), 0.0, gap)
    return gap


def _bounds_plane(T: np.ndarray, pe: PosedEntity, tol: float):
    """Per-triangle bounds on the distance to a planar material.

    A triangle on one side: its least height is a lower bound, attained (the
    upper bound too) when the nearest vertex's foot point is material. A
    triangle through the plane (free: its segment S there misses the
    material): the triangle's points of height at most δ form a convex
    polygon whose vertices lie on its edges, each within ``c δ`` of S in
    projection (``c`` the largest horizontal run per unit height of the
    edges that come below that height), so the distance is at least
    ``min(δ, D - c δ)`` with D the distance from S to the boundary pieces
    (the material's boundary is among them), best at ``δ = D / (1 + c)``;
    the closest pair found is an upper bound when its point off S is
    material."""
    n = len(T)
    W = pe.world
    L = W.inverse().apply(T.reshape(-1, 3)).reshape(n, 3, 3)
    h = L[..., 2]
    side = (h > 0).all(1) | (h < 0).all(1)
    lower = np.where(side, np.abs(h).min(axis=1), 0.0)
    k = np.argmin(np.abs(h), axis=1)
    idx = np.arange(n)
    foot = L[idx, k].copy()
    foot[:, 2] = 0.0
    ok = _material(pe, foot[:, :2])
    upper = np.where(ok, np.abs(h[idx, k]), np.inf)
    pa, pb = T[idx, k], W.apply(foot)
    c = np.flatnonzero(~side)
    if len(c):
        A, B, _, _ = level_segment(L[c], h[c])
        D, xa, xb = _segment_piece_gap(_pieces(pe), A[:, :2], B[:, :2])
        # the horizontal run per unit of height along each edge that reaches
        # below the height D (no band point of a higher edge matters)
        Lc, hc = L[c], h[c]
        E = Lc[:, [1, 2, 0]] - Lc
        with np.errstate(divide="ignore", invalid="ignore"):
            run = np.hypot(E[..., 0], E[..., 1]) / np.abs(E[..., 2])
        hb = hc[:, [1, 2, 0]]
        low = ((np.sign(hc) * np.sign(hb) <= 0)                  # the edge reaches the plane
               | (np.minimum(np.abs(hc), np.abs(hb)) <= D[:, None]))
        cot = np.where(low, np.nan_to_num(run, nan=np.inf), 0.0).max(axis=1)
        lower[c] = np.where(np.isfinite(cot), D / (1.0 + cot), 0.0)
        # and min(D, G) with G the gap between the pieces and the projection
        # of the triangle's points of height at most D (a convex polygon:
        # its edges' gaps, 0 when a piece's end lies inside it)
        Q, _ = clip(Lc, D[:, None] - hc)
        Q, ok = clip(Q, D[:, None] + Q[..., 2])
        lower[c] = np.maximum(lower[c], np.where(ok, np.minimum(D, _polygon_piece_gap(
            _pieces(pe), Q[..., :2])), 0.0))
        mat = _material(pe, xb)
        upper[c] = np.where(mat, np.hypot(*(xa - xb).T), np.inf)
        zero = np.zeros((len(c), 1))
        pa[c] = W.apply(np.hstack([xa, zero]))
        pb[c] = W.apply(np.hstack([xb, zero]))
    return lower, upper, pa, pb


def triangles_entity_distance(corners, pe: PosedEntity, ctx: Context,
                              threshold: float | None = None, rel: float = 1e-6,
                              max_refine: int | None = 16
                              ) -> tuple[float, float, np.ndarray, np.ndarray, int]:
    """The distance from a set of world triangles to an entity's material,
    certified: ``lower <= true <= upper``.

    Parameters
    ----------
    corners : (n, 3, 3) array_like
    pe : PosedEntity
    ctx : Context
    threshold : float or None
        None: the value, certified to ``rel`` times the triangles' size. A
        number: only whether the distance is below it needs deciding.
    rel : float
        Relative accuracy of a certified value.
    max_refine : int or None
        At most this many triangles (nearest first) go to the distance
        machinery (about 0.1-1 s each); the others keep their closed-form
        bounds, so the interval stays certified but may be wider than
        ``rel`` (None: no limit).

    Returns
    -------
    lower, upper : float
        0 and 0 when a triangle collides (:func:`triangles_entity`).
    pa, pb : (3,) ndarray
        Witness points on the triangle and on the entity (NaN when none).
    index : int
        The triangle of the witnesses (-1 when none).

    Closed forms: exact for full spheres (and hemispheres when the nearest
    point is on the cap); for full cylinders and planar materials
    per-triangle bounds that are exact in the usual cases; the
    triangles left undecided go, nearest first, to the distance machinery of
    :mod:`detector.distance` (:func:`detector.distance.entity_distance`) on
    triangle entities, until the bound is proven.
    """
    T = np.asarray(corners, float).reshape(-1, 3, 3)
    n = len(T)
    nan3 = np.full(3, np.nan)
    if not n:
        return np.inf, np.inf, nan3, nan3, -1
    tol = float(ctx.tol.geometric)
    hits = triangles_entity(T, pe, ctx)
    if hits.colliding.any():
        i = int(np.argmax(hits.colliding))
        return 0.0, 0.0, hits.points[i], hits.points[i], i
    size = float(np.ptp(T.reshape(-1, 3), axis=0).max())
    eps = rel * max(size, tol)
    side = _half_sphere_side(pe)
    if full_sphere(pe):
        lower, upper, pa, pb = _bounds_sphere(T, pe)
    elif side is not None:
        # the whole sphere's distance is a lower bound (the cap is part of
        # it); its witness pair an upper one when the witness is on the cap
        lower, upper, pa, pb = _bounds_sphere(T, pe)
        on_cap = side * pe.world.inverse().apply(pb)[:, 2] >= 0
        upper = np.where(on_cap, upper, np.inf)
    elif ranged_cylinder(pe):
        lower, upper, pa, pb = _bounds_cylinder(T, pe)
    elif plane_ok(pe):
        lower, upper, pa, pb = _bounds_plane(T, pe, tol)
    else:
        lo, hi = pe.entity.bounds(pe.pose)
        gap = np.maximum(np.maximum(lo - T.max(axis=1), T.min(axis=1) - hi), 0.0)
        lower = np.linalg.norm(gap, axis=1)
        upper = np.full(n, np.inf)
        pa = pb = np.full((n, 3), np.nan)
    lower, upper = np.minimum(lower, upper), upper.copy()
    pa, pb = pa.copy(), pb.copy()
    best = int(np.argmin(upper))

    def settled(i: int) -> bool:
        """Whether triangle i's bounds need no refinement for the answer."""
        u = upper[best]
        if lower[i] >= u - eps:
            return True                              # cannot beat the best found
        if threshold is not None:
            return lower[i] >= threshold or u < threshold
        return upper[i] - lower[i] <= eps

    refined = 0
    for i in np.argsort(lower, kind="stable"):
        i = int(i)
        if settled(i):
            if lower[i] >= upper[best] - eps:
                break
            continue
        if max_refine is not None and refined >= max_refine:
            break
        refined += 1
        target = None if threshold is None else max(threshold, 0.0)
        lo_i, up_i, xa, xb = entity_distance(PosedEntity(triangle_entity(T[i]), Transform()),
                                             pe, target, eps)
        lower[i] = max(lower[i], lo_i)
        if up_i < upper[i]:
            upper[i], pa[i], pb[i] = up_i, xa, xb
        if upper[i] < upper[best]:
            best = i
    return float(max(lower.min(), 0.0)), float(upper[best]), pa[best], pb[best], best
