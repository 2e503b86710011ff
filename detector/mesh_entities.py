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

__all__ = ["TriangleEntityHits", "triangle_entity", "triangles_entity",
           "triangles_entity_distance"]

#: Side probes of a piece of the plane-plane segment are this many tolerances
#: off it (as :data:`detector.plane_plane.PROBE_FACTOR`).
PROBE_FACTOR = 8.0
_EDGES = ((0, 1), (1, 2), (2, 0))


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
# small vectorized geometry
# ---------------------------------------------------------------------------
def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _inset(T: np.ndarray, d: float) -> tuple[np.ndarray, np.ndarray]:
    """Triangles ``(n, 3, 3)`` moved inwards by ``d`` in their planes (the
    homothety about the incentre), and whether anything is left (inradius
    above ``d``)."""
    la = np.linalg.norm(T[:, 2] - T[:, 1], axis=1)      # side opposite each corner
    lb = np.linalg.norm(T[:, 0] - T[:, 2], axis=1)
    lc = np.linalg.norm(T[:, 1] - T[:, 0], axis=1)
    per = la + lb + lc
    inc = (la[:, None] * T[:, 0] + lb[:, None] * T[:, 1] + lc[:, None] * T[:, 2]) / per[:, None]
    area2 = np.linalg.norm(_cross3(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
    rin = area2 / per
    ok = rin > d
    s = np.where(ok, 1.0 - d / np.where(ok, rin, 1.0), 0.0)
    return inc[:, None] + s[:, None, None] * (T - inc[:, None]), ok


def _closest_on_triangles(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Closest points ``(n, 3)`` of triangles ``(n, 3, 3)`` to points ``(n, 3)``
    (Ericson's Voronoi-region form, branch-free)."""
    a, b, c = T[:, 0], T[:, 1], T[:, 2]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        v = vb / den
        w = vc / den
        out = a + v[:, None] * ab + w[:, None] * ac                 # face region
        # edge regions
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    on_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
    out = np.where(on_bc[:, None], b + t_bc[:, None] * (c - b), out)
    on_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    out = np.where(on_ac[:, None], a + t_ac[:, None] * ac, out)
    on_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    out = np.where(on_ab[:, None], a + t_ab[:, None] * ab, out)
    # vertex regions
    out = np.where(((d6 >= 0) & (d5 <= d6))[:, None], c, out)
    out = np.where(((d3 >= 0) & (d4 <= d3))[:, None], b, out)
    out = np.where(((d1 <= 0) & (d2 <= 0))[:, None], a, out)
    return np.where(np.isfinite(out), out, a)


def _level_segment(T: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                           np.ndarray]:
    """Where the linear function with vertex values ``f (n, 3)`` is zero on the
    boundary of triangles ``T (n, 3, d)``: the segment's ends ``A, B (n, d)``
    (the first and last zero walking round the triangle: zero vertices and
    sign changes on edges), whether there is one, and whether it runs along
    an edge (two zero vertices)."""
    cand, ok = [], []
    for i, j in _EDGES:
        cand.append(T[:, i])
        ok.append(f[:, i] == 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = f[:, i] / (f[:, i] - f[:, j])
        ch = np.sign(f[:, i]) * np.sign(f[:, j]) < 0
        t = np.where(ch, t, 0.0)
        cand.append(T[:, i] + t[:, None] * (T[:, j] - T[:, i]))
        ok.append(ch)
    C = np.stack(cand, axis=1)                  # (n, 6, d)
    M = np.stack(ok, axis=1)
    any_ = M.any(axis=1)
    first = np.argmax(M, axis=1)
    last = M.shape[1] - 1 - np.argmax(M[:, ::-1], axis=1)
    idx = np.arange(len(T))
    along = (f == 0).sum(axis=1) == 2
    return C[idx, first], C[idx, last], any_, along


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products along the last axis (np.cross without its axis shuffles)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _axis_range(T: np.ndarray, z0, z1
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The exact range ``[dmin, dmax]`` of the distance to the z axis over
    triangles ``T (n, 3, 3)`` (axis frame) clipped to ``z0 <= z <= z1``
    (floats, or one slab per triangle ``(n,)``), with
    points attaining both (inf / -inf and NaN where the clip is empty).

    ``dmax`` is at a vertex of the clipped polygon (a convex function): a
    vertex in the slab or an edge's crossing of a slab plane. ``dmin`` is 0
    where the axis pierces the clipped triangle, else on its boundary: the
    edges restricted to the slab and the segments where the slab planes cut
    the triangle, each a quadratic in its parameter."""
    n = len(T)
    idx = np.arange(n)
    z0 = np.broadcast_to(np.asarray(z0, float), (n,))[:, None]
    z1 = np.broadcast_to(np.asarray(z1, float), (n,))[:, None]
    Tb = T[:, [1, 2, 0]]                                     # edge k: T[k] -> T[k+1]
    E = Tb - T
    zc = np.stack([z0, z1], axis=1)                          # (n, 2, 1)
    fa = T[:, None, :, 2] - zc                               # (n, 2, 3)
    fb = Tb[:, None, :, 2] - zc
    ch = np.sign(fa) * np.sign(fb) < 0
    inside = (T[..., 2] >= z0) & (T[..., 2] <= z1)
    rv = np.hypot(T[..., 0], T[..., 1])
    a, d = T, E
    lo_c = hi_c = None
    if ch.any():
        # a slab plane cuts some triangle: the crossings are vertices of the
        # clipped polygon, and the cuts are boundary segments of it
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(ch, fa / (fa - fb), 0.0)
        X = T[:, None] + t[..., None] * E[:, None]           # (n, 2, 3, 3) crossings
        C = np.concatenate([T, X.reshape(n, 6, 3)], axis=1)  # (n, 9, 3)
        M = np.concatenate([inside, ch.reshape(n, 6)], axis=1)
        rad = np.where(M, np.hypot(C[..., 0], C[..., 1]), -np.inf)
        # the cuts: first and last zero walking round the triangle
        # (v0, e0, v1, e1, v2, e2)
        V = np.broadcast_to(T[:, None], X.shape)
        Cc = np.stack([V, X], axis=3).reshape(n, 2, 6, 3)
        Mc = np.stack([fa == 0, ch], axis=3).reshape(n, 2, 6)
        first = np.argmax(Mc, axis=2)
        last = 5 - np.argmax(Mc[..., ::-1], axis=2)
        i2 = idx[:, None], np.arange(2)[None]
        capa, capb = Cc[(*i2, first)], Cc[(*i2, last)]       # (n, 2, 3)
        a = np.concatenate([T, capa], axis=1)                # (n, 5, 3)
        d = np.concatenate([E, capb - capa], axis=1)
        has = Mc.any(axis=2)
        lo_c, hi_c = np.where(has, 0.0, 1.0), np.where(has, 1.0, 0.0)   # a cut lies in its plane
    else:
        C, M, rad = T, inside, np.where(inside, rv, -np.inf)
    k = np.argmax(rad, axis=1)
    dmax = rad[idx, k]
    pmax = np.where(M.any(axis=1)[:, None], C[idx, k], np.nan)
    # the least distance on the boundary segments, each restricted to the slab
    E3 = a[:, :3, 2], d[:, :3, 2]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ta, tb = (z0 - E3[0]) / E3[1], (z1 - E3[0]) / E3[1]
    flat = E3[1] == 0
    ins = inside                                             # an edge's start vertex
    lo = np.where(flat, np.where(ins, 0.0, 1.0), np.maximum(np.minimum(ta, tb), 0.0))
    hi = np.where(flat, np.where(ins, 1.0, 0.0), np.minimum(np.maximum(ta, tb), 1.0))
    if lo_c is not None:
        lo, hi = np.concatenate([lo, lo_c], axis=1), np.concatenate([hi, hi_c], axis=1)
    pa, pd = a[..., :2], d[..., :2]
    dd = _dot(pd, pd)
    with np.errstate(divide="ignore", invalid="ignore"):
        ts = np.where(dd > 0, -_dot(pa, pd) / dd, 0.0)
    ts = np.clip(ts, lo, hi)
    P = a + ts[..., None] * d
    rho = np.where(lo <= hi, np.hypot(P[..., 0], P[..., 1]), np.inf)
    k = np.argmin(rho, axis=1)
    dmin = rho[idx, k]
    pmin = np.where(np.isfinite(dmin)[:, None], P[idx, k], np.nan)
    # the axis piercing the triangle inside the slab: only where the axis
    # meets the triangle's bounding circle about its centroid
    g = T.mean(axis=1)
    reach2 = ((T[..., :2] - g[:, None, :2]) ** 2).sum(axis=2).max(axis=1)
    j = np.flatnonzero(g[:, 0] ** 2 + g[:, 1] ** 2 <= reach2)
    if len(j):
        Tj, Ej = T[j], E[j]
        N = _cross3(Ej[:, 0], -Ej[:, 2])
        with np.errstate(divide="ignore", invalid="ignore"):
            zp = _dot(Tj[:, 0], N) / N[:, 2]
        fin = np.isfinite(zp)
        x = np.zeros((len(j), 3))
        x[:, 2] = np.where(fin, zp, 0.0)
        sides = _dot(_cross3(Ej, x[:, None] - Tj), N[:, None])    # (j, 3)
        pierce = (fin & (zp >= z0[j, 0]) & (zp <= z1[j, 0])
                  & ((sides >= 0).all(axis=1) | (sides <= 0).all(axis=1)))
        j = j[pierce]
        dmin[j] = 0.0
        pmin[j] = x[pierce]
    return dmin, dmax, pmin, pmax


def _radius_point(plo: np.ndarray, phi: np.ndarray, a: np.ndarray, b: np.ndarray,
                  r: float) -> np.ndarray:
    """A point at radial distance ``r`` on each segment ``plo -> phi``, whose
    radial vectors (to the axis or the centre; affine along the segment) are
    ``a`` and ``b``: the root of ``|a + t (b - a)|^2 = r^2`` where
    ``|a| <= r <= |b|``, the end nearer ``r`` otherwise."""
    d = b - a
    qa = _dot(d, d)
    qb = _dot(a, d)
    f0, f1 = _dot(a, a) - r * r, _dot(b, b) - r * r
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (-qb + np.sqrt(np.maximum(qb * qb - qa * f0, 0.0))) / qa
    t = np.clip(np.where(np.isfinite(t), t, 0.0), 0.0, 1.0)
    x = plo + t[:, None] * (phi - plo)
    x = np.where((f0 >= 0)[:, None], plo, x)
    return np.where((f1 <= 0)[:, None], phi, x)


# ---------------------------------------------------------------------------
# curved entities: cylinder and sphere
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
    Ti, ok = _inset(L[k], tol)
    lo = np.concatenate([np.full(m, v0 - tol), np.full(m, v0 + tol)])
    hi = np.concatenate([np.full(m, v1 + tol), np.full(m, v1 - tol)])
    dmin, dmax, pmin, pmax = _axis_range(np.concatenate([L[k], Ti]), lo, hi)
    emin, emax = dmin[m:], dmax[m:]
    dmin, dmax, pmin, pmax = dmin[:m], dmax[:m], pmin[:m], pmax[:m]
    hit = (dmin <= r + tol) & (dmax >= r - tol)
    if not hit.any():
        return out
    k, pmin, pmax, ok, emin, emax = k[hit], pmin[hit], pmax[hit], ok[hit], emin[hit], emax[hit]
    cross = ok & (emin < r - tol) & (emax > r + tol)
    x = _radius_point(pmin, pmax, pmin[:, :2], pmax[:, :2], r)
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
    Ti, ok = _inset(Tk, tol)
    both = np.concatenate([Tk, Ti])
    near = _closest_on_triangles(both, np.broadcast_to(c, (2 * m, 3)))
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
    out.points[k] = _radius_point(near, far, near - c, far - c, R)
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


def _clip(T: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convex polygons ``(n, k, 3)`` (triangles, or the output of this
    function) clipped to ``f >= 0`` (``f (n, k)`` the vertex values of an
    affine function): the polygons ``(n, k + 1, 3)`` in order, padded by
    repeating their last vertex (so every closing edge is right), and
    whether anything is left."""
    n, k = f.shape
    nxt = np.roll(np.arange(k), -1)
    Tb, fb = T[:, nxt], f[:, nxt]
    ch = np.sign(f) * np.sign(fb) < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(ch, f / (f - fb), 0.0)
    X = T + t[..., None] * (Tb - T)
    C = np.stack([T, X], axis=2).reshape(n, 2 * k, T.shape[2])   # v0, e0, v1, e1, ...
    M = np.stack([f >= 0, ch], axis=2).reshape(n, 2 * k)
    order = np.argsort(~M, axis=1, kind="stable")[:, :k + 1]      # the kept ones, in order
    count = M.sum(axis=1)
    last = np.maximum(np.minimum(count, k + 1) - 1, 0)
    order = np.where(np.arange(k + 1)[None] < count[:, None], order,
                     np.take_along_axis(order, last[:, None], axis=1))
    return np.take_along_axis(C, order[..., None], axis=1), count > 0


def _polygon_ball_range(Q: np.ndarray, ok: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The range ``[dmin, dmax]`` of the distance to the origin over convex
    polygons ``Q (n, 4, 3)`` (padded as :func:`_clip` gives them), with the
    points attaining it: ``dmax`` at a vertex; ``dmin`` at the origin's foot
    in the polygon's plane when it falls inside (the two fan triangles), else
    on a boundary edge (each a clamped projection: no degenerate case)."""
    n = len(Q)
    idx = np.arange(n)
    dv = (Q * Q).sum(axis=2)
    k = np.argmax(dv, axis=1)
    dmax, pmax = np.sqrt(dv[idx, k]), Q[idx, k]
    a, d = Q, Q[:, [1, 2, 3, 0]] - Q
    dd = (d * d).sum(axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip(np.where(dd > 0, -(a * d).sum(axis=2) / dd, 0.0), 0.0, 1.0)
    P = a + t[..., None] * d
    dp = (P * P).sum(axis=2)
    k = np.argmin(dp, axis=1)
    dmin2, pmin = dp[idx, k], P[idx, k]
    for i, j in ((1, 2), (2, 3)):
        A, B, C = Q[:, 0], Q[:, i], Q[:, j]
        N = _cross3(B - A, C - A)
        nn = (N * N).sum(axis=1)
        good = nn > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            foot = N * ((A * N).sum(axis=1) / np.where(good, nn, 1.0))[:, None]
        s = [(_cross3(Y - X, foot - X) * N).sum(axis=1) for X, Y in ((A, B), (B, C), (C, A))]
        inside = good & (s[0] >= 0) & (s[1] >= 0) & (s[2] >= 0)
        f2 = (foot * foot).sum(axis=1)
        better = inside & (f2 < dmin2)
        dmin2 = np.where(better, f2, dmin2)
        pmin = np.where(better[:, None], foot, pmin)
    dmin = np.where(ok, np.sqrt(dmin2), np.inf)
    return dmin, np.where(ok, dmax, -np.inf), pmin, pmax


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
    Yi, ok_in = _inset(Yk, tol)
    both = np.concatenate([Yk, Yi])
    shift = np.concatenate([np.full(m, tol), np.full(m, -tol)])
    Q, ok = _clip(both, side * both[..., 2] + shift[:, None])
    dmin, dmax, pmin, pmax = _polygon_ball_range(Q, ok)
    emin, emax, ok_e = dmin[m:], dmax[m:], ok[m:] & ok_in
    dmin, dmax, pmin, pmax = dmin[:m], dmax[:m], pmin[:m], pmax[:m]
    hit = (dmin <= R + tol) & (dmax >= R - tol)
    if not hit.any():
        return out
    k, pmin, pmax = k[hit], pmin[hit], pmax[hit]
    cross = ok_e[hit] & (emin[hit] < R - tol) & (emax[hit] > R + tol)
    out.colliding[k] = True
    out.touching[k] = ~cross
    out.points[k] = W.apply(_radius_point(pmin, pmax, pmin, pmax, R))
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
    dd = _dot(D, D)[:, None]
    ns = len(P.sa)
    out = [np.zeros((len(A), 1)), np.ones((len(A), 1))]
    with np.errstate(divide="ignore", invalid="ignore"):
        if ns:
            d = P.sb - P.sa                                   # (k, 2)
            w = P.sa[None] - A[:, None]                       # (n, k, 2)
            den = _cross2(D[:, None], d[None])
            m = np.where(near[:, :ns], 1.0, np.nan)
            out += [m * _cross2(w, d[None]) / den, m * _dot(w, D[:, None]) / dd,
                    m * _dot(P.sb[None] - A[:, None], D[:, None]) / dd]
        if len(P.ca):
            f = A[:, None] - P.cc[None]                       # (n, m, 2)
            qb = _dot(f, D[:, None])
            qc = _dot(f, f) - P.cr[None] ** 2
            disc = qb * qb - dd * qc
            m = np.where(near[:, ns:] & (disc >= 0), 1.0, np.nan)
            sq = np.sqrt(np.abs(disc))
            m2 = np.where(near[:, ns:], 1.0, np.nan)
            out += [m * (-qb + sq) / dd, m * (-qb - sq) / dd, m2 * -qb / dd,
                    m2 * _dot(P.ca[None] - A[:, None], D[:, None]) / dd,
                    m2 * _dot(P.cb[None] - A[:, None], D[:, None]) / dd]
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
    A, B, has, along = _level_segment(uv, h)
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
        for i, j in _EDGES:
            e = tri[:, j] - tri[:, i]
            nrm = np.stack([e[:, 1], -e[:, 0]], axis=1)                          # (n, 2)
            s_tri = _dot(tri[:, 3 - i - j] - tri[:, i], nrm)      # the side of the triangle
            s_box = (np.einsum("kcd,nd->nkc", corners, nrm)
                     - _dot(tri[:, i], nrm)[:, None, None])
            sep = np.where(s_tri[:, None] >= 0, s_box.max(axis=2) < 0, s_box.min(axis=2) > 0)
            meet &= ~sep
        near |= meet.any(axis=1)
    if len(P.ca):
        m = len(P.cc)
        T3 = np.concatenate([tri, np.zeros((n, 3, 1))], axis=2)
        T3 = np.repeat(T3, m, axis=0)                                            # (n m, 3, 3)
        c3 = np.tile(np.column_stack([P.cc, np.zeros(m)]), (n, 1))
        dmin = np.linalg.norm(_closest_on_triangles(T3, c3) - c3, axis=1)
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
    e = [uv[:, j] - uv[:, i] for i, j in _EDGES]
    area2 = np.abs(_cross2(e[0], -e[2]))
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
    near = _closest_on_triangles(T, np.broadcast_to(c, (n, 3)))
    dv = np.linalg.norm(T - c, axis=2)
    far = T[np.arange(n), np.argmax(dv, axis=1)]
    dmin, dmax = np.linalg.norm(near - c, axis=1), dv.max(axis=1)
    inside = dmax < R                       # the triangle within the ball
    pa = np.where(inside[:, None], far, near)
    cross = (dmin <= R) & (dmax >= R)
    pa = np.where(cross[:, None], _radius_point(near, far, near - c, far - c, R), pa)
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
    dmin, dmax, _, _ = _axis_range(L, -big, big)
    gap = np.maximum(np.maximum(v0 - L[..., 2].max(axis=1), L[..., 2].min(axis=1) - v1), 0.0)
    lower = np.maximum(np.maximum(dmin - r, r - dmax), 0.0)
    lower = np.maximum(lower, gap)
    smin, _, qmin, qmax = _axis_range(L, v0, v1)
    cand = [L[:, 0], L[:, 1], L[:, 2]]
    has = np.isfinite(smin)
    qmin = np.where(has[:, None], qmin, L[:, 0])
    qmax = np.where(has[:, None], qmax, L[:, 0])
    rad = _radius_point(qmin, qmax, qmin[:, :2], qmax[:, :2], r)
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
        o1 = _cross2(b - a, c - a)
        o2 = _cross2(b - a, d - a)
        o3 = _cross2(d - c, a - c)
        o4 = _cross2(d - c, b - c)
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
        side = _cross2(E[:, None], ends[None, :, None] - Q[:, None])     # (n, q, k)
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
        A, B, _, _ = _level_segment(L[c], h[c])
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
        Q, _ = _clip(Lc, D[:, None] - hc)
        Q, ok = _clip(Q, D[:, None] + Q[..., 2])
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
