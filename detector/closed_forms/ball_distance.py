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
from .common import full_sphere, ranged_cylinder, untrimmed
from .planar_material import closed_material, plane_ok, plane_pieces
from .point_bounds import lower_distances, order_bound, source_of, target_of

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


def _plane(pe: PosedEntity, p: np.ndarray, band: float):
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
    certified lower bounds on them
    (:func:`detector.closed_forms.point_bounds.lower_distances`, compiled)."""
    e = pe.entity
    kind = e.surface.kind
    p = np.asarray(p, float).reshape(-1, 3)
    F = e.frame
    if not witness:
        d = lower_distances(pe, p)
        return None if d is None else (d, None, None)
    if kind == "plane":
        return _plane(pe, p, band) if plane_ok(pe) else None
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


#: The share of its ceiling an order of :func:`sampled_bound` aims at when
#: the ceiling falls below the target.
AIM = 0.98


def sampled_gap(a: PosedEntity, b: PosedEntity, target: float, short: bool = True) -> float:
    """:func:`sampled_bound`'s bound alone."""
    return sampled_bound(a, b, target, short)[0]


def sampled_bound(a: PosedEntity, b: PosedEntity, target: float, short: bool = True
                  ) -> tuple[float, bool]:
    """A certified lower bound on the distance of two entities' materials,
    aimed at ``target``: one entity covered by cells (a cylinder's axis
    segment, a sphere's centre, a torus's core circle, a plane's rect:
    :func:`point_bounds.source_of`)
    against the other's closed-form point distance
    (:func:`point_bounds.target_of`). The distance to a set is 1-Lipschitz,
    so over a cell it is at least its value at the cell's centre less the
    cell's radius, and the entity lies within ``rho`` of the cells: cells
    proven ``target`` away (or holding no material) drop out, the rest are
    halved (a Lipschitz branch and bound, which refines only near the
    closest places; compiled, :func:`point_bounds.order_bound`).

    Two planes' disjoint materials (the entities of two solids apart) are
    nearest at a boundary point of one of them, so for two planes the
    cells cover only their boundary pieces, each against the other plane,
    and the bound is the lesser of the two.

    No bound of an order exceeds its least value (less ``rho``) at a
    covered centre: once that ceiling falls below ``target`` the order aims
    at :data:`AIM` of it, and it stops where the ceiling cannot beat the
    other order (a bore's axis against a disc inside the bore) — or, without
    ``short`` (only whether ``target`` is reached matters), as soon as it
    falls below ``target``. Returns the least bound of the cells, dropped
    or left (it may pass ``target``: the caller's certified interval is as
    wide as proven), 0 when no order applies; and whether it settled short
    of ``target`` at its ceiling's aim (a pair's distance seldom lies much
    above its ceiling: no subdivision needs to try after it)."""
    if a.entity.surface.kind == "plane" and b.entity.surface.kind == "plane" \
            and target_of(a) is not None and target_of(b) is not None \
            and source_of(a, True) is not None and source_of(b, True) is not None:
        first = order_bound(a, b, target, 0.0, short, True, AIM)[0]
        if first <= 0.0:
            return 0.0, False
        second = order_bound(b, a, target, 0.0, short, True, AIM)[0]
        bound = max(0.0, min(first, second))
        return bound, bound > 0.0
    best, settled = 0.0, False
    # a core first (1-D cells), a plane's rect last
    for s, o in sorted(((a, b), (b, a)), key=lambda so: so[0].entity.surface.kind == "plane"):
        if best >= target:
            break
        if source_of(s) is None or target_of(o) is None:
            continue
        bound, done, _ = order_bound(s, o, target, best, short, aim=AIM)
        if bound > best:
            best, settled = bound, done
    return best, settled
