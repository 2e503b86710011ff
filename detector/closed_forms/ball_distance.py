"""Closed-form distances from points to entities: a ball against any solid.

Every point of a ball of centre ``c`` and radius ``r`` is within ``r`` of
``c``, and every point at distance ``D`` from a set is at least ``D - r``
from it: when the centre is farther than ``r`` from every positive entity
of a solid, and outside it, the ball and the solid are disjoint and their
distance is exactly ``D - r`` (the nearest entity point, and the ball's point
towards it, are the witnesses). ``D`` has a closed form per entity kind,
vectorized over many points (the ball's centre at many poses, in the
solid's frame):

- a full sphere: ``| |p - c| - R |``;
- a full torus: ``| |p - q| - r |`` with ``q`` the nearest point of the
  core circle;
- a cylinder with a whole turn and a v-range (a hole's wall, a shaft): the
  radial offset ``|rho - r|`` with the axial excess past the range;
- a plane entity trimmed by lines and arcs (with holes): the height over
  the plane with the in-plane distance to the material — zero when the foot
  is material, else the least distance to its boundary pieces (segments,
  arcs: :func:`detector.closed_forms.planar_material.plane_pieces`).

Any other entity (NURBS, cones, trimmed spheres ...) declines (None): the
general query answers.
"""

from __future__ import annotations

import numpy as np

from cadlink.entities import TOL

from ..core import PosedEntity
from ..subdivision import split
from .common import full_sphere, ranged_cylinder, untrimmed
from .planar_material import closed_material, plane_ok, plane_pieces

__all__ = ["plane_height", "point_entity_distance", "ray_parity", "sampled_bound",
           "sampled_gap"]


def _norm(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("ij,ij->i", x, x))


def _unit(x: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    n = _norm(x)
    return np.where((n > 0)[:, None], x / np.where(n > 0, n, 1.0)[:, None], fallback)


def _segments_2d(p: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Distances ``(m, k)`` and nearest points ``(m, k, 2)`` of points
    ``p (m, 2)`` to segments ``a b (k, 2)``."""
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    t = np.einsum("mkj,kj->mk", p[:, None, :] - a[None], d) / np.where(dd > 0, dd, 1.0)
    q = a[None] + np.clip(t, 0.0, 1.0)[..., None] * d[None]
    return np.linalg.norm(p[:, None, :] - q, axis=2), q


def _arcs_2d(p: np.ndarray, P) -> tuple[np.ndarray, np.ndarray]:
    """Distances and nearest points of points ``p (m, 2)`` to the arcs of
    pieces ``P`` (their circle's nearest point when it lies on the arc, else
    the nearer end)."""
    g = p[:, None, :] - P.cc[None]
    n = np.linalg.norm(g, axis=2)
    # at a centre every circle point is as near: take the arc's first end
    on_circle = np.where((n > 0)[..., None], P.cc[None] + P.cr[None, :, None] * g
                         / np.where(n > 0, n, 1.0)[..., None], P.ca[None])
    on_arc = np.einsum("mkj,kj->mk", on_circle - P.ca[None], P.cn) >= 0.0
    da = np.linalg.norm(p[:, None, :] - P.ca[None], axis=2)
    db = np.linalg.norm(p[:, None, :] - P.cb[None], axis=2)
    end = np.where((da <= db)[..., None], P.ca[None], P.cb[None])
    q = np.where(on_arc[..., None], on_circle, end)
    return np.linalg.norm(p[:, None, :] - q, axis=2), q


def _plane(pe: PosedEntity, p: np.ndarray, band: float, witness: bool):
    e = pe.entity
    F = e.frame
    local = (p - F.translation) @ F.matrix3                   # (u, v, height)
    uv, h = local[:, :2], local[:, 2]
    inside = closed_material(pe, uv, TOL.param)
    P = plane_pieces(pe)
    best = np.zeros(len(p))
    foot = uv.copy()
    out = ~inside
    if out.any():
        cands_d, cands_q = [], []
        if len(P.sa):
            d, q = _segments_2d(uv[out], P.sa, P.sb)
            cands_d.append(d)
            cands_q.append(q)
        if len(P.cc):
            d, q = _arcs_2d(uv[out], P)
            cands_d.append(d)
            cands_q.append(q)
        if not cands_d:
            return None
        D, Q = np.concatenate(cands_d, axis=1), np.concatenate(cands_q, axis=1)
        k = np.argmin(D, axis=1)
        best[out] = D[np.arange(len(k)), k]
        foot[out] = Q[np.arange(len(k)), k]
    if not witness:
        return np.hypot(h, best), None, None
    # the nearest boundary point must be material (the range sides are
    # padded): where it is not, the value is only a lower bound
    exact = np.ones(len(p), dtype=bool)
    exact[out] = closed_material(pe, foot[out], band)
    x = F.apply(np.column_stack([foot, np.zeros(len(p))]))
    return np.hypot(h, best), x, exact


def plane_height(pe: PosedEntity, p: np.ndarray) -> np.ndarray | None:
    """``|height|`` of points over a plane entity's plane (a lower bound on
    their distance to its material), or None for another kind."""
    if pe.entity.surface.kind != "plane":
        return None
    F = pe.entity.frame
    return np.abs((np.asarray(p, float).reshape(-1, 3) - F.translation) @ F.matrix3[:, 2])


#: Chords per cubic piece of a revolution's profile (:func:`_profile_chords`).
_CHORDS = 32
_PROFILES: dict = {}    # entity -> its profile's chords and their deviations


def _profile_chords(e) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A revolution entity's profile ``(f(v), g(v))`` over its v-range as
    chords ``a, b (k, 2)`` with, per chord, a bound on how far the curve
    strays from it: ``h² / 8`` times the largest ``|(f'', g'')|`` over the
    chord's interval (linear inside a cubic piece: the larger of its two
    ends), the linear interpolation remainder."""
    if e in _PROFILES:
        return _PROFILES[e]
    _, _, v0, v1 = (float(c) for c in e.rect)
    knots = np.asarray(e.surface.profile_params, float)
    cuts = np.unique(np.concatenate([[v0, v1], knots[(knots > v0) & (knots < v1)]]))
    t = np.linspace(0.0, 1.0, _CHORDS + 1)
    v = (cuts[:-1, None] + t[None] * np.diff(cuts)[:, None])              # (pieces, n + 1)
    ev = e.surface.evaluate(np.zeros(v.size), v.ravel(), 2)
    fg = ev.p[:, [0, 2]].reshape(*v.shape, 2)
    bend = np.linalg.norm(ev.dvv[:, [0, 2]], axis=1).reshape(v.shape)
    h = np.diff(v, axis=1)
    out = (fg[:, :-1].reshape(-1, 2), fg[:, 1:].reshape(-1, 2),
           (h * h / 8.0 * np.maximum(bend[:, :-1], bend[:, 1:])).ravel())
    _PROFILES[e] = out
    return out


def _revolution_lower(pe: PosedEntity, p: np.ndarray) -> np.ndarray | None:
    """Certified lower bounds on the distances of points to a whole-turn,
    untrimmed surface of revolution: in the meridian half-plane of a point
    ``(rho, z)`` its nearest circle of the surface is nearest in that
    plane, so the distance is the plane distance to the profile curve, at
    least that to its chords less their deviation (:func:`_profile_chords`).
    None for other entities."""
    e = pe.entity
    u0, u1, _, _ = (float(c) for c in e.rect)
    if e.surface.kind != "revolution" or not untrimmed(pe) or u1 - u0 < 2 * np.pi - 1e-12:
        return None
    x = (p - e.frame.translation) @ e.frame.matrix3
    q = np.column_stack([np.hypot(x[:, 0], x[:, 1]), x[:, 2]])
    a, b, dev = _profile_chords(e)
    d, _ = _segments_2d(q, a, b)
    return np.maximum(np.min(d - dev[None], axis=1), 0.0)


def point_entity_distance(pe: PosedEntity, p: np.ndarray, band: float = 1e-9,
                          witness: bool = True):
    """Distances ``(m,)`` of points ``p (m, 3)`` to a positive entity's
    material, with the nearest material points ``(m, 3)`` — in the frame of
    ``pe.pose`` (give ``pe`` at the identity pose and points in the solid's
    frame) — and where the value is exact ``(m,)`` (elsewhere a lower bound
    whose point may lie off the material: a trimmed plane's corner within
    rounding); None when the entity has no closed form here. Without
    ``witness`` only the distances are worked out (the other two are None:
    a bound needs no points), and a whole-turn surface of revolution gets
    certified lower bounds on them (:func:`_revolution_lower`)."""
    e = pe.entity
    kind = e.surface.kind
    p = np.asarray(p, float).reshape(-1, 3)
    F = e.frame
    if kind == "revolution" and not witness:
        d = _revolution_lower(pe, p)
        return None if d is None else (d, None, None)
    if kind == "plane":
        return _plane(pe, p, band, witness) if plane_ok(pe) else None
    x = (p - F.translation) @ F.matrix3                       # entity frame
    ex = np.array([1.0, 0.0, 0.0])
    if kind == "sphere" and full_sphere(pe):
        R = float(e.surface.radius)
        foot = R * _unit(x, ex)
    elif kind == "torus" and untrimmed(pe) and e.effective_region.u_range is None \
            and e.effective_region.v_range is None:
        R, r = float(e.surface.major_radius), float(e.surface.minor_radius)
        q = R * _unit(np.column_stack([x[:, :2], np.zeros(len(x))]), ex)
        foot = q + r * _unit(x - q, ex)
    elif kind == "cylinder" and ranged_cylinder(pe):
        r = float(e.surface.radius)
        _, _, v0, v1 = (float(c) for c in e.rect)
        radial = r * _unit(np.column_stack([x[:, :2], np.zeros(len(x))]), ex)
        foot = radial + np.outer(np.clip(x[:, 2], v0, v1), [0.0, 0.0, 1.0])
    else:
        return None
    return _norm(x - foot), F.apply(foot), np.ones(len(p), dtype=bool)


def _quadric_hits(o: np.ndarray, w: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray,
                  scale: float):
    """Roots ``t > 0`` of ``A t² + 2 B t + C = 0`` per row, as ``(t1, t2,
    clean)`` (NaN where absent; not clean: a near-double root)."""
    disc = B * B - A * C
    clean = disc > 1e-12 * scale * scale * np.maximum(A, 1e-300)
    s = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-B - s) / A, (-B + s) / A
    ok = disc > 0
    return np.where(ok, t1, np.nan), np.where(ok, t2, np.nan), clean | (disc < 0)


def ray_parity(pes: list[PosedEntity], p: np.ndarray, direction: np.ndarray, band: float,
               scale: float):
    """Whether points ``p (m, 3)`` lie inside the closed shell of the posed
    entities ``pes`` (frames as in :func:`point_entity_distance`), by the
    parity of a ray's crossings found in closed form (planes trimmed by lines
    and arcs, full spheres, whole-turn cylinders). Returns ``(inside, ok)``;
    ``ok`` False where a crossing grazes (tangent, or within ``band`` of a
    boundary) — or None when an entity has no closed form here."""
    p = np.asarray(p, float).reshape(-1, 3)
    m = len(p)
    count = np.zeros(m, dtype=int)
    ok = np.ones(m, dtype=bool)
    for pe in pes:
        e = pe.entity
        kind = e.surface.kind
        F = e.frame
        o = (p - F.translation) @ F.matrix3
        w = F.matrix3.T @ direction
        if kind == "plane":
            if not plane_ok(pe):
                return None
            if abs(w[2]) < 1e-9:
                ok &= np.abs(o[:, 2]) > band
                continue
            t = -o[:, 2] / w[2]
            uv = o[:, :2] + t[:, None] * w[:2]
            u0, u1, v0, v1 = e.rect
            # material tests only where the crossing falls in the rect
            fwd = np.flatnonzero((t > 0) & (uv[:, 0] >= u0 - band) & (uv[:, 0] <= u1 + band)
                                 & (uv[:, 1] >= v0 - band) & (uv[:, 1] <= v1 + band))
            ok &= np.abs(t) > band
            if not len(fwd):
                continue
            q = uv[fwd]
            closed = pe.entity.material(q, pe.holes, tol=band).astype(bool)
            inner = pe.entity.contains(q, boundary="open", tol=band)
            for h in pe.holes:
                inner &= ~h.contains(q, boundary="closed", tol=band)
            count[fwd] += inner
            ok[fwd] &= ~(closed & ~inner)
            continue
        if kind == "sphere" and full_sphere(pe):
            R = float(e.surface.radius)
            A = np.full(m, w @ w)
            B, C = o @ w, np.einsum("ij,ij->i", o, o) - R * R
            t1, t2, clean = _quadric_hits(o, w, A, B, C, scale)
            count += (t1 > 0).astype(int) + (t2 > 0).astype(int)
            ok &= clean & ~(np.abs(np.nan_to_num(t1, nan=1.0)) <= band) \
                & ~(np.abs(np.nan_to_num(t2, nan=1.0)) <= band)
            continue
        if kind == "cylinder" and ranged_cylinder(pe):
            r = float(e.surface.radius)
            _, _, v0, v1 = (float(c) for c in e.rect)
            wx = w[:2]
            A = np.full(m, wx @ wx)
            if A[0] < 1e-18:
                ok &= np.abs(np.hypot(o[:, 0], o[:, 1]) - r) > band
                continue
            B, C = o[:, :2] @ wx, np.einsum("ij,ij->i", o[:, :2], o[:, :2]) - r * r
            t1, t2, clean = _quadric_hits(o, wx, A, B, C, scale)
            for t in (t1, t2):
                z = o[:, 2] + np.nan_to_num(t) * w[2]
                hit = (t > 0) & (z > v0) & (z < v1)
                count += hit
                edge = (t > 0) & (np.abs(z - v0) <= band) | (t > 0) & (np.abs(z - v1) <= band)
                ok &= ~edge & ~(np.abs(np.nan_to_num(t, nan=1.0)) <= band)
            ok &= clean
            continue
        return None
    return count % 2 == 1, ok


#: Live cells :func:`sampled_gap` holds at once, and its subdivision levels.
_MAX_CELLS = 1 << 15
_LEVELS = 18
#: The share of its ceiling an order of :func:`sampled_gap` aims at when the
#: ceiling falls below the target.
_AIM = 0.98


def _cells(pe: PosedEntity):
    """How :func:`sampled_gap` covers an entity: ``(lo, hi, world, half,
    own, rho)`` — parameter cells ``lo, hi (m, k)``, ``world(c)`` the world
    points of parameters ``c (m, k)``, ``half(lo, hi)`` the world radius of
    each cell about its centre's point, ``own(c)`` the distance of a
    centre to the entity's own material (or None: every cell may hold some),
    and ``rho``, how far the entity may lie from the covered set: a sphere's
    centre (``R``), a v-ranged cylinder's axis segment (``r``), a plane's
    finite rect (0); None for other kinds."""
    e, w = pe.entity, pe.world
    kind = e.surface.kind
    u0, u1, v0, v1 = (float(x) for x in e.rect)
    if kind == "sphere":
        return (np.zeros((1, 1)), np.zeros((1, 1)), lambda c: np.repeat(w.translation[None],
                                                                         len(c), axis=0),
                lambda lo, hi: np.zeros(len(lo)), None, float(e.surface.radius))
    if kind == "cylinder" and np.isfinite(v0) and np.isfinite(v1):
        axis, origin = w.matrix3[:, 2], w.translation
        t = np.linspace(v0, v1, 9)
        return (t[:-1, None], t[1:, None], lambda c: origin + np.outer(c[:, 0], axis),
                lambda lo, hi: 0.5 * (hi - lo)[:, 0], None, float(e.surface.radius))
    if kind == "plane" and np.all(np.isfinite(e.rect)):
        here = PosedEntity(e, type(pe.pose)(), pe.holes)
        own = (lambda c: point_entity_distance(here, e.points(c[:, 0], c[:, 1]),
                                                witness=False)[0]) \
            if plane_ok(here) else None
        gu, gv = np.meshgrid(np.linspace(u0, u1, 9), np.linspace(v0, v1, 9), indexing="ij")
        lo = np.column_stack([gu[:-1, :-1].ravel(), gv[:-1, :-1].ravel()])
        hi = np.column_stack([gu[1:, 1:].ravel(), gv[1:, 1:].ravel()])

        def half(lo, hi):
            # the plane is affine: a cell's half diagonal, measured in the world
            a, b = e.points(lo[:, 0], lo[:, 1]), e.points(hi[:, 0], hi[:, 1])
            return 0.5 * np.linalg.norm(b - a, axis=1)

        return (lo, hi, lambda c: pe.pose.apply(e.points(c[:, 0], c[:, 1])), half, own, 0.0)
    return None


def _boundary_cells(pe: PosedEntity):
    """:func:`_cells` of a plane entity's boundary pieces (its loops',
    holes' and range sides', :func:`plane_pieces`: a superset of its
    material's boundary), one parameter ``s``: piece ``floor(s)`` at
    fraction ``s - floor(s)`` (segments first, then arcs by angle)."""
    e = pe.entity
    P = plane_pieces(PosedEntity(e, type(pe.pose)(), pe.holes))
    ns, na = len(P.sa), len(P.ca)
    if not ns + na:
        return None
    seg_len = np.linalg.norm(P.sb - P.sa, axis=1)
    a0 = np.arctan2(P.ca[:, 1] - P.cc[:, 1], P.ca[:, 0] - P.cc[:, 0])
    length = np.concatenate([seg_len, np.abs(P.ct) * P.cr])

    def uv(c):
        k = np.floor(c[:, 0]).astype(np.int64)
        f = c[:, 0] - k
        out = np.empty((len(c), 2))
        seg = k < ns
        ks = k[seg]
        out[seg] = P.sa[ks] + f[seg, None] * (P.sb[ks] - P.sa[ks])
        ka = k[~seg] - ns
        ang = a0[ka] + f[~seg] * P.ct[ka]
        out[~seg] = P.cc[ka] + P.cr[ka, None] * np.column_stack([np.cos(ang), np.sin(ang)])
        return out

    t = np.arange(ns + na)[:, None] + np.linspace(0.0, 1.0, 5)[None]
    lo, hi = t[:, :-1].reshape(-1, 1), t[:, 1:].reshape(-1, 1)

    def half(lo, hi):
        # a chord is no longer than its arc
        return 0.5 * (hi - lo)[:, 0] * length[np.floor(lo[:, 0]).astype(np.int64)]

    def world(c):
        q = uv(c)
        return pe.pose.apply(e.points(q[:, 0], q[:, 1]))

    return lo, hi, world, half, None, 0.0


def _split(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each cell halved along every parameter (1 or 2 of them)."""
    if lo.shape[1] == 2:
        r = split(np.column_stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]]))
        return r[:, [0, 2]], r[:, [1, 3]]
    mid = 0.5 * (lo + hi)
    return np.vstack([lo, mid]), np.vstack([mid, hi])


def _order_bound(cells, o: PosedEntity, target: float, best: float, short: bool
                 ) -> tuple[float, bool]:
    """One order of :func:`sampled_bound`: the cells of one entity against
    the other's (``o``) closed-form point distance, and whether it settled
    at its ceiling's aim; -inf where the order cannot beat ``best``."""
    lo, hi, world, half, own, rho = cells
    local = PosedEntity(o.entity, type(o.pose)(), o.holes)
    inverse = o.pose.inverse()
    dropped, ceiling, left_min = np.inf, np.inf, np.inf
    for level in range(_LEVELS):
        c = 0.5 * (lo + hi)
        h = half(lo, hi)
        covered = np.ones(len(lo), dtype=bool)
        if own is not None:
            off = own(c)
            keep = off <= h * (1.0 + 1e-9)
            lo, hi, c, h, covered = lo[keep], hi[keep], c[keep], h[keep], off[keep] <= 0.0
        if not len(lo):
            left_min = np.inf
            break
        value = point_entity_distance(local, inverse.apply(world(c)), witness=False)[0] - rho
        if covered.any():
            ceiling = min(ceiling, float(value[covered].min()))
        if ceiling <= best or (not short and ceiling < target):
            return -np.inf, False             # this order cannot help
        goal = min(target, _AIM * ceiling)
        lower = value - h
        left = lower < goal
        if (~left).any():
            dropped = min(dropped, float(lower[~left].min()))
        left_min = float(lower[left].min()) if left.any() else np.inf
        if not left.any():
            return min(dropped, left_min), goal < target
        if level == _LEVELS - 1 or 2 ** lo.shape[1] * int(left.sum()) > _MAX_CELLS \
                or not np.any(h[left] > 0):
            break
        lo, hi = _split(lo[left], hi[left])
    return min(dropped, left_min), False


_CLOSED: dict = {}      # (entity, holes) -> whether it has a point distance


def _closed(pe: PosedEntity) -> bool:
    """Whether the entity has a closed-form point distance (or bound)."""
    key = (pe.entity, pe.holes)
    if key not in _CLOSED:
        local = PosedEntity(pe.entity, type(pe.pose)(), pe.holes)
        _CLOSED[key] = point_entity_distance(local, np.zeros((1, 3)), witness=False) is not None
    return _CLOSED[key]


def sampled_gap(a: PosedEntity, b: PosedEntity, target: float, short: bool = True) -> float:
    """:func:`sampled_bound`'s bound alone."""
    return sampled_bound(a, b, target, short)[0]


def sampled_bound(a: PosedEntity, b: PosedEntity, target: float, short: bool = True
                  ) -> tuple[float, bool]:
    """A certified lower bound on the distance of two entities' materials,
    aimed at ``target``: one entity covered by cells (:func:`_cells`: a
    cylinder's axis segment, a sphere's centre, a plane's rect) against the
    other's closed-form point distance (:func:`point_entity_distance`). The
    distance to a set is 1-Lipschitz, so over a cell it is at least its
    value at the cell's centre less the cell's radius, and the entity lies
    within ``rho`` of the cells: cells proven ``target`` away (or holding no
    material) drop out, the rest are halved (a Lipschitz branch and bound,
    which refines only near the closest places).

    Two planes' disjoint materials (the entities of two solids apart) are
    nearest at a boundary point of one of them, so for two planes the
    cells cover only their boundary pieces (:func:`_boundary_cells`), each
    against the other plane, and the bound is the lesser of the two.

    No bound of an order exceeds its least value (less ``rho``) at a
    covered centre: once that ceiling falls below ``target`` the order aims
    at :data:`_AIM` of it, and it stops where the ceiling cannot beat the
    other order (a bore's axis against a disc inside the bore) — or, without
    ``short`` (only whether ``target`` is reached matters), as soon as it
    falls below ``target``. Returns the least bound of the cells, dropped
    or left (it may pass ``target``: the caller's certified interval is as
    wide as proven), 0 when no order applies; and whether it settled short
    of ``target`` at its ceiling's aim (a pair's distance seldom lies much
    above its ceiling: no subdivision needs to try after it)."""
    if a.entity.surface.kind == "plane" and b.entity.surface.kind == "plane" \
            and _closed(a) and _closed(b):
        ca, cb = _boundary_cells(a), _boundary_cells(b)
        if ca is not None and cb is not None:
            first, _ = _order_bound(ca, b, target, 0.0, short)
            if first <= 0.0:
                return 0.0, False
            second, _ = _order_bound(cb, a, target, 0.0, short)
            bound = max(0.0, min(first, second))
            return bound, bound > 0.0
    best, settled = 0.0, False
    # a core first (1-D cells), a plane's rect last
    for s, o in sorted(((a, b), (b, a)), key=lambda so: so[0].entity.surface.kind == "plane"):
        if best >= target:
            break
        cells = _cells(s)
        if cells is None or not _closed(o):
            continue
        bound, done = _order_bound(cells, o, target, best, short)
        if bound > best:
            best, settled = bound, done
    return best, settled
