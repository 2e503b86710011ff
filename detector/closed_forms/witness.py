"""Crossing witnesses: exact intersection points of trimmed quadrics, in both materials.

For a plane, sphere or cylinder against a sphere or cylinder, points of the
intersection of the *untrimmed* surfaces have closed forms: a cylinder's
generator line ``b(u) + v ax`` meets a plane at one ``v`` and a sphere or
another cylinder at the roots of a quadratic; a plane or sphere meets a
sphere in a circle. Sampled densely (``_SAMPLES`` generators or circle
points), each such point is a root of the pair to rounding (checked: within
``_ON`` of the tolerance of both surfaces); one that lies
in both materials (Π_a Π_b = 1, the test :func:`detector.patch_patch`
applies to its Newton roots), where the surfaces cross at a clear angle,
is an interference witness — a penetrating verdict without any search.

It serves verdicts without polylines (``ctx.curves`` false) and
only ever answers *colliding*: when no sample lands in both materials
(a free pair, or an interference between samples) it declines (None) and
the other algorithms decide; whatever the trims, so it takes the fillets
and corner patches that the untrimmed closed forms do not.
"""

from __future__ import annotations

import numpy as np

from ..core import Context, EntityPairResult, PosedEntity
from .common import hit, perp_basis, roles

__all__ = ["crossing_witness"]

#: Generators or circle points sampled.
_SAMPLES = 256
#: sin of the crossing angle a witness needs (clearly transversal).
_CROSSING_SIN = 1e-3
#: A root counts when it is this fraction of the tolerance from both surfaces.
_ON = 0.01
#: Relative margin of the rect prefilter (far above the region's param tolerance).
_RECT_SLACK = 1e-6


def _off_surface(pe: PosedEntity, x: np.ndarray) -> np.ndarray:
    """Distances of world points from the entity's untrimmed plane, sphere or
    cylinder (the roots' rounding, checked before they count)."""
    w = pe.world
    q = (x - w.translation) @ w.matrix3
    kind = pe.entity.surface.kind
    if kind == "plane":
        return np.abs(q[:, 2])
    if kind == "sphere":
        return np.abs(np.linalg.norm(q, axis=1) - pe.entity.surface.radius)
    return np.abs(np.hypot(q[:, 0], q[:, 1]) - pe.entity.surface.radius)


def _near_rect(pe: PosedEntity, uv: np.ndarray) -> np.ndarray:
    """Parameters within ``_RECT_SLACK`` of the entity's rect (a period
    apart along a periodic direction): the only ones that can be material,
    so the region tests run on those alone."""
    r = pe.entity.rect
    ok = np.ones(len(uv), dtype=bool)
    for k, period in enumerate(pe.entity.surface.periods):
        lo, hi = r[2 * k], r[2 * k + 1]
        slack = _RECT_SLACK * max(hi - lo, 1.0)
        x = uv[:, k]
        if period is not None:
            x = lo - slack + np.mod(x - (lo - slack), period)
        ok &= (x >= lo - slack) & (x <= hi + slack)
    return ok


def _params(pe: PosedEntity, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Parameters ``(n, 2)`` of world points on the entity's untrimmed surface
    and its world unit normals there (plane, sphere, cylinder)."""
    w = pe.world
    q = (x - w.translation) @ w.matrix3
    kind = pe.entity.surface.kind
    if kind == "plane":
        return q[:, :2], np.broadcast_to(w.matrix3[:, 2], x.shape)
    if kind == "sphere":
        R = pe.entity.surface.radius
        uv = np.column_stack([np.arctan2(q[:, 1], q[:, 0]), np.arcsin(np.clip(q[:, 2] / R, -1, 1))])
        return uv, (x - w.translation) / R
    r = pe.entity.surface.radius
    radial = q.copy()
    radial[:, 2] = 0.0
    return (np.column_stack([np.arctan2(q[:, 1], q[:, 0]), q[:, 2]]),
            (radial / r) @ w.matrix3.T)


def _on_generators(cy: PosedEntity, other: PosedEntity) -> np.ndarray:
    """World points where sampled generator lines of the cylinder ``cy``
    (within its rect) meet the other's untrimmed plane, sphere or cylinder."""
    w = cy.world
    r = cy.entity.surface.radius
    u0, u1, v0, v1 = cy.entity.rect
    u = u0 + (np.arange(_SAMPLES) + 0.5) / _SAMPLES * (u1 - u0)   # none on the rect's sides
    ax = w.matrix3[:, 2]
    base = w.translation + r * (np.cos(u)[:, None] * w.matrix3[:, 0]
                                + np.sin(u)[:, None] * w.matrix3[:, 1])
    wo = other.world
    kind = other.entity.surface.kind
    if kind == "plane":
        n = wo.matrix3[:, 2]
        den = float(n @ ax)
        if abs(den) < 1e-9:
            return _parallel_lines(w, r, (u0, u1, v0, v1), n, float(n @ wo.translation))
        v = ((wo.translation - base) @ n / den)[:, None]
    else:
        wv = base - wo.translation
        if kind == "sphere":
            a, b = 1.0, wv @ ax
            c = np.einsum("ij,ij->i", wv, wv) - other.entity.surface.radius ** 2
        else:
            a2 = wo.matrix3[:, 2]
            pax = ax - (ax @ a2) * a2
            pw = wv - (wv @ a2)[:, None] * a2
            a = float(pax @ pax)
            if a < 1e-12:
                return np.zeros((0, 3))
            b = pw @ pax
            c = np.einsum("ij,ij->i", pw, pw) - other.entity.surface.radius ** 2
        disc = b * b - a * c
        ok = disc > 0
        sq = np.sqrt(np.where(ok, disc, 0.0))
        v = np.where(ok[:, None], np.column_stack([(-b - sq) / a, (-b + sq) / a]), np.nan)
    pts = base[:, None, :] + v[..., None] * ax
    inside = (v >= v0) & (v <= v1)
    return pts[inside]


def _parallel_lines(w, r: float, rect, n: np.ndarray, off: float) -> np.ndarray:
    """Points along the (at most two) generators of a cylinder parallel to
    the plane ``n . x = off`` that lie in it: ``r (A cos u + B sin u) = C``."""
    u0, u1, v0, v1 = rect
    A, B = r * float(n @ w.matrix3[:, 0]), r * float(n @ w.matrix3[:, 1])
    C = off - float(n @ w.translation)
    m = float(np.hypot(A, B))
    if m <= abs(C):
        return np.zeros((0, 3))
    phi, half = np.arctan2(B, A), np.arccos(C / m)
    u = np.array([phi - half, phi + half])
    u = u0 + np.mod(u - u0, 2 * np.pi)                    # into the rect's period
    u = u[u <= u1]
    v = np.linspace(v0, v1, _SAMPLES // 4)
    base = w.translation + r * (np.cos(u)[:, None] * w.matrix3[:, 0]
                                + np.sin(u)[:, None] * w.matrix3[:, 1])
    return (base[:, None, :] + v[None, :, None] * w.matrix3[:, 2]).reshape(-1, 3)


def _on_circle(sp: PosedEntity, other: PosedEntity) -> np.ndarray:
    """World points of the circle where the sphere ``sp`` meets the other's
    untrimmed plane or sphere (empty when they do not cross)."""
    c, R = np.array(sp.world.translation), sp.entity.surface.radius
    wo = other.world
    if other.entity.surface.kind == "plane":
        n = wo.matrix3[:, 2]
        h = float((c - wo.translation) @ n)
        centre, axis = c - h * n, n
    else:
        R2 = other.entity.surface.radius
        D = wo.translation - c
        d = float(np.linalg.norm(D))
        if not (abs(R - R2) < d < R + R2):
            return np.zeros((0, 3))
        axis = D / d
        h = (d * d + R * R - R2 * R2) / (2.0 * d)
        centre = c + h * axis
    rho2 = R * R - h * h
    if rho2 <= 0:
        return np.zeros((0, 3))
    e1, e2 = perp_basis(axis)
    t = np.linspace(0.0, 2 * np.pi, _SAMPLES, endpoint=False)
    return centre + np.sqrt(rho2) * (np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2)


def crossing_witness(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult | None:
    """Colliding (penetrating) with a witness point when an exact intersection
    point of the untrimmed surfaces (see the module docs) lies in both
    materials at a crossing angle; None otherwise (never a free verdict), and
    always when the context traces curves (a verdict only: ``ctx.curves``
    false, as ``CollisionRequest(curves=False)`` asks)."""
    if ctx.curves:
        return None                       # a traced verdict needs the curves: the search's
    kinds = {a.entity.surface.kind, b.entity.surface.kind}
    if not kinds <= {"plane", "sphere", "cylinder"} or kinds == {"plane"}:
        return None
    cy, other = roles(a, b, "cylinder", next(iter(kinds - {"cylinder"}), "cylinder"))
    if cy is not None:
        x = _on_generators(cy, other)
    else:
        sp, other = roles(a, b, "sphere", next(iter(kinds - {"sphere"}), "sphere"))
        x = _on_circle(sp, other)
    if not len(x):
        return None
    x = x[(_off_surface(a, x) <= _ON * ctx.tol.geometric)
          & (_off_surface(b, x) <= _ON * ctx.tol.geometric)]
    if not len(x):
        return None
    (pa, na), (pb, nb) = _params(a, x), _params(b, x)
    near = _near_rect(a, pa) & _near_rect(b, pb)
    if not near.any():
        return None
    x, pa, pb, na, nb = x[near], pa[near], pb[near], na[near], nb[near]
    ok = (a.material(pa) * b.material(pb)).astype(bool)
    if ok.any():
        sin = np.linalg.norm(np.cross(na[ok], nb[ok]), axis=1)
        good = sin > _CROSSING_SIN
        if good.any():
            return hit("crossing_witness", False, x[ok][good][:1])
    return None
