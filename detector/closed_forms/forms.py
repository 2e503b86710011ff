"""The closed forms and their table, keyed by the two surface kinds."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from cadlink.entities import SURFACES
from cadlink.entities.surface import TWO_PI

from ..core import Context, EntityPairResult, PosedEntity
from .common import (
    ALIGN,
    axis_of,
    circle3,
    free,
    full_sphere,
    hit,
    perp_basis,
    ranged_cylinder,
    roles,
    sqrt_diff,
    unit,
)
from .cores import core_clearance, cores_apart
from .planar_material import (
    PlaneFrame,
    circle_curve,
    pieces_meet_annulus,
    pieces_meet_strip,
    planar_verdict,
    plane_ok,
    plane_pieces,
    point_curve,
    segment_curve,
)
from .profiles import meet, profile
from .witness import crossing_witness

__all__ = [
    "CLOSED_FORMS",
    "ClosedForm",
    "coaxial",
    "parallel_cylinders",
    "plane_cylinder",
    "plane_sphere",
    "sphere_cylinder",
    "sphere_sphere",
]

#: Samples of the angle in a sphere-cylinder intersection polyline.
_CURVE_SAMPLES = 256

ClosedForm = Callable[[PosedEntity, PosedEntity, Context], EntityPairResult | None]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of two 3-vectors, the same products and differences
    (bit for bit) without its per-call overhead (these forms call it a few
    times per entity pair)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


# sphere - sphere
# ---------------------------------------------------------------------------
def sphere_sphere(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult | None:
    """Two full spheres.

    Sphere B's points are at distances ``[|d - R2|, d + R2]`` from A's
    center, so the surfaces meet within ``tol`` iff that interval meets
    ``[R1 - tol, R1 + tol]``, and cross iff ``|R1 - R2| + tol < d <
    R1 + R2 - tol``. Coincident spheres are touching.

    Returns
    -------
    EntityPairResult or None
        None unless both entities are positive spheres over their whole
        domain without holes. Crossing: the intersection circle (witness and
        polyline); touching: the contact point; one sphere inside the other
        without contact: free.
    """
    method = "sphere_sphere"
    if not (full_sphere(a) and full_sphere(b)):
        return None
    tol = ctx.tol.geometric
    c1, c2 = a.world.translation, b.world.translation
    R1, R2 = a.entity.surface.radius, b.entity.surface.radius
    D = np.asarray(c2 - c1, float)
    d = float(np.linalg.norm(D))
    lo, hi = abs(d - R2), d + R2
    if lo > R1 + tol or hi < R1 - tol:
        return free(method)
    e = D / d if d > 0 else np.array([1.0, 0.0, 0.0])
    if abs(R1 - R2) + tol < d < R1 + R2 - tol:
        x = (d * d + R1 * R1 - R2 * R2) / (2.0 * d)
        rho = sqrt_diff(R1, x)
        center = c1 + x * e
        e1, _ = perp_basis(e)
        polys = [circle3(center, e, rho)] if ctx.curves else []
        return hit(method, False, center + rho * e1, polys)
    # contact within tolerance: the pair of nearest (or farthest) points
    if abs(d - (R1 + R2)) <= tol:
        p, q = c1 + R1 * e, c2 - R2 * e
    elif R1 >= R2:
        p, q = c1 + R1 * e, c2 + R2 * e
    else:
        p, q = c1 - R1 * e, c2 - R2 * e
    return hit(method, True, 0.5 * (p + q))


# ---------------------------------------------------------------------------
# plane - sphere
# ---------------------------------------------------------------------------
def _plane_against(a: PosedEntity, b: PosedEntity, kind: str,
                   accept: Callable[[PosedEntity], bool]):
    """``(plane, other, plane frame)`` when one is a positive plane and the
    other of ``kind`` and accepted; ``(None, None, None)`` otherwise."""
    pl, other = roles(a, b, "plane", kind)
    if pl is None or not plane_ok(pl) or not accept(other):
        return None, None, None
    return pl, other, PlaneFrame.of(pl)


def plane_sphere(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult | None:
    """A trimmed plane (loops, ranges, holes) against a full sphere.

    The plane at distance h from the center cuts the sphere in the circle of
    radius ``sqrt(R^2 - h^2)`` about the foot point. The circle is classified
    exactly against the material (see the module docstring): a sub-arc inside
    the material by more than the band is a crossing; contact only at the
    material's boundary is touching. Plane points within ``tol`` of the sphere
    form the annulus (a disc when the plane is tangent within ``tol``)
    ``sqrt((R - tol)^2 - h^2) <= |x - foot| <= sqrt((R + tol)^2 - h^2)``:
    its two boundary circles (or the foot point) are tested for touching.

    Returns
    -------
    EntityPairResult or None
        None unless one entity is a positive plane and the other a full
        sphere; None also when no tested curve meets the material but a
        boundary piece enters the tolerance annulus (an island of material
        smaller than the annulus could hide there).
    """
    method = "plane_sphere"
    pl, sp, fr = _plane_against(a, b, "sphere", full_sphere)
    if pl is None:
        return None
    tol = band = ctx.tol.geometric
    c3 = np.array(sp.world.translation)
    R = sp.entity.surface.radius
    h = abs(fr.height(c3))
    if h > R + tol:
        return free(method)
    c = fr.uv(c3)
    P = plane_pieces(pl)
    hi = sqrt_diff(R + tol, h)
    lo = sqrt_diff(R - tol, h) if h < R - tol else 0.0
    crossing, touch = [], [lambda Q: circle_curve(Q, c, hi, False)]
    if h < R - tol:
        rho = sqrt_diff(R, h)
        crossing.append(lambda Q: circle_curve(Q, c, rho, ctx.curves))
    if lo > 0:
        touch.append(lambda Q: circle_curve(Q, c, lo, False))
    else:
        touch.append(lambda Q: point_curve(c))
    return planar_verdict(method, pl, P, fr, band, crossing, touch,
                           lambda m: pieces_meet_annulus(P, c, lo - m, hi + m))


# ---------------------------------------------------------------------------
# plane - cylinder
# ---------------------------------------------------------------------------
def plane_cylinder(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult | None:
    """A trimmed plane against a v-ranged cylinder, perpendicular or parallel.

    *Perpendicular* (axis along the normal): the plane at axial position t
    cuts the cylinder in the circle of radius r about the axis point when
    ``v0 <= t <= v1``; it is a crossing when t is inside the v-range by more
    than ``tol``, a rim contact (touching) within ``tol`` of an end. Plane
    points within ``tol`` of the cylinder form the annulus ``|s - r| <= w``.

    *Parallel* (axis in the plane's direction, at height h): the plane cuts the
    side in the two lines at in-plane offsets ``±sqrt(r^2 - h^2)`` from the
    axis' projection, clipped to the v-range; within ``tol`` of tangency the
    contact is the strip ``|offset| <= sqrt((r + tol)^2 - h^2)``. Each line is
    classified exactly as a segment against the material.

    Returns
    -------
    EntityPairResult or None
        None unless one entity is a positive plane and the other a positive
        cylinder with a whole u period, a v-range and no holes; None when the
        axis is neither perpendicular nor parallel to the plane (within
        ``ALIGN * tol`` of point displacement), or when a boundary piece
        enters the tolerance set while no tested curve meets the material.
    """
    method = "plane_cylinder"
    pl, cy, fr = _plane_against(a, b, "cylinder", ranged_cylinder)
    if pl is None:
        return None
    tol = band = ctx.tol.geometric
    slack = ALIGN * tol
    p0, ax = axis_of(cy)
    r = cy.entity.surface.radius
    v0, v1 = cy.entity.effective_region.v_range
    cos = float(ax @ fr.n)
    sin = float(np.linalg.norm(_cross(ax, fr.n)))
    P = plane_pieces(pl)
    if sin * r <= slack * abs(cos):
        # perpendicular: the plane meets the axis at axial position t
        t = -fr.height(p0) / cos
        out = max(v0 - t, t - v1, 0.0)
        if out > tol:
            return free(method)
        c = fr.uv(p0 + t * ax)
        interior = v0 + tol < t < v1 - tol
        w = tol if out == 0 else sqrt_diff(tol, out)
        crossing, touch = [], []
        (crossing if interior else touch).append(lambda Q: circle_curve(Q, c, r, ctx.curves))
        touch += [lambda Q: circle_curve(Q, c, r + w, False),
                  lambda Q: circle_curve(Q, c, max(r - w, 0.0), False)]
        return planar_verdict(method, pl, P, fr, band, crossing, touch,
                               lambda m: pieces_meet_annulus(P, c, r - w - m, r + w + m))
    if abs(cos) * (v1 - v0) <= slack:
        # parallel: the axis runs at height h above the plane
        tm = 0.5 * (v0 + v1)
        h = abs(fr.height(p0 + tm * ax))
        if h > r + tol:
            return free(method)
        q0 = fr.uv(p0)
        w2 = fr.uv(fr.o + ax)
        w2 = w2 / np.linalg.norm(w2)
        wp = np.array([-w2[1], w2[0]])

        def seg(off):
            return q0 + v0 * w2 + off * wp, q0 + v1 * w2 + off * wp

        s_hi = sqrt_diff(r + tol, h)
        crossing, touch = [], []
        if h < r - tol:
            s = sqrt_diff(r, h)
            s_lo = sqrt_diff(r - tol, h)
            for off in (s, -s):
                crossing.append(lambda Q, off=off: segment_curve(Q, *seg(off), ctx.curves))
            offsets = (s_lo, -s_lo, s_hi, -s_hi)

            def near(m):
                return (pieces_meet_strip(P, q0, w2, v0 - m, v1 + m, s_lo - m, s_hi + m)
                        or pieces_meet_strip(P, q0, w2, v0 - m, v1 + m, -s_hi - m, -s_lo + m))
        else:
            offsets = (0.0, s_hi, -s_hi)

            def near(m):
                return pieces_meet_strip(P, q0, w2, v0 - m, v1 + m, -s_hi - m, s_hi + m)
        for off in offsets:
            touch.append(lambda Q, off=off: segment_curve(Q, *seg(off), False))
        return planar_verdict(method, pl, P, fr, band, crossing, touch, near)
    return None


# ---------------------------------------------------------------------------
# sphere - cylinder
# ---------------------------------------------------------------------------
def sphere_cylinder(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult | None:
    """A full sphere against a v-ranged cylinder (whole u period), any pose.

    With the sphere's center at distance ρ from the axis and axial position z,
    the cylinder point at angle φ (from the center's direction) and height v
    is at distance ``sqrt(ρ^2 + r^2 - 2 ρ r cos φ + (v - z)^2)`` from the
    center. Over the patch this ranges exactly over
    ``[dmin, dmax] = [hypot(ρ - r, dist(z, [v0, v1])),
    hypot(ρ + r, max |v_i - z|)]`` (the patch is connected), so the surfaces
    meet within ``tol`` iff ``[dmin, dmax]`` meets ``[R - tol, R + tol]``, and
    cross iff ``dmin < R - tol`` and ``dmax > R + tol`` (patch points both
    inside and outside the sphere by more than ``tol``). This covers the clear
    misses, the side crossings, the cylinder wholly inside the sphere, the
    sphere wholly inside the tube and the rim contacts alike.

    Returns
    -------
    EntityPairResult or None
        None unless one entity is a full sphere and the other a positive
        cylinder with a whole u period, a v-range and no holes. Crossing: a
        point of the intersection curve and its polylines
        ``v = z ± sqrt(R^2 - ρ^2 - r^2 + 2 ρ r cos φ)`` clipped to the v-range.
    """
    method = "sphere_cylinder"
    sp, cy = roles(a, b, "sphere", "cylinder")
    if sp is None or not full_sphere(sp) or not ranged_cylinder(cy):
        return None
    tol = ctx.tol.geometric
    R = sp.entity.surface.radius
    r = cy.entity.surface.radius
    v0, v1 = cy.entity.effective_region.v_range
    c = np.array(sp.world.translation)
    p0, ax = axis_of(cy)
    w = c - p0
    z = float(w @ ax)
    radial = w - z * ax
    rho = float(np.linalg.norm(radial))
    e1, e2 = perp_basis(ax, radial if rho > 0 else None)
    vn = min(max(z, v0), v1)
    vf = v0 if abs(v0 - z) >= abs(v1 - z) else v1
    dmin = float(np.hypot(rho - r, vn - z))
    dmax = float(np.hypot(rho + r, vf - z))

    def point(phi, v):
        return p0 + v * ax + r * (np.cos(phi) * e1 + np.sin(phi) * e2)

    if dmin > R + tol or dmax < R - tol:
        return free(method)
    if not (dmin < R - tol and dmax > R + tol):
        if dmin >= R - tol:
            return hit(method, True, point(0.0, vn))
        return hit(method, True, point(np.pi, vf))
    # a point at distance R: along phi at v = vn, then along v at phi = pi
    g_pi = (rho + r) ** 2 + (vn - z) ** 2
    if g_pi >= R * R and rho > 0:
        cphi = (rho * rho + r * r + (vn - z) ** 2 - R * R) / (2.0 * rho * r)
        wit = point(float(np.arccos(np.clip(cphi, -1.0, 1.0))), vn)
    else:
        dv = sqrt_diff(R, rho + r)
        wit = point(np.pi, z + np.copysign(dv, vf - z))
    polys = []
    if ctx.curves:
        phi = np.linspace(0.0, TWO_PI, _CURVE_SAMPLES + 1)
        rad = R * R - rho * rho - r * r + 2.0 * rho * r * np.cos(phi)
        sq = np.sqrt(np.maximum(rad, 0.0))
        for sgn in (1.0, -1.0):
            v = z + sgn * sq
            ok = (rad >= 0) & (v >= v0) & (v <= v1)
            polys += [point(phi[idx][:, None], v[idx][:, None]) for idx in _runs(ok)]
    return hit(method, False, wit, [p for p in polys if len(p) >= 2])


def _runs(mask: np.ndarray) -> list[np.ndarray]:
    """Index arrays of the maximal runs of True in a closed sample sequence
    (the last sample repeats the first)."""
    m = mask[:-1]
    n = len(m)
    if not m.any():
        return []
    if m.all():
        return [np.arange(n + 1)]
    start = int(np.flatnonzero(~m)[0])
    order = (np.arange(n) + start) % n
    out, cur = [], []
    for i in order:
        if m[i]:
            cur.append(i)
        elif cur:
            out.append(np.array(cur))
            cur = []
    if cur:
        out.append(np.array(cur))
    return out


def coaxial(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult | None:
    """Two surfaces of revolution (cylinder, cone, sphere, torus) on one axis.

    Coaxial surfaces of revolution meet exactly in the parallel circles through
    the intersection points of their meridian profiles (segments for cylinders
    and cones, arcs for spheres and tori, over their profile ranges), and their
    distance is the distance of the profiles (two points at different angles
    are farther apart than at the same angle). The profiles are intersected in
    closed form: segment-segment, segment-arc, arc-arc, with tangencies, end
    contacts and coincident pieces reported as touching. A full sphere has no
    preferred axis: it is coaxial with any axis through its center.

    Returns
    -------
    EntityPairResult or None
        None unless both are positive, untrimmed (no loops, no holes), cover
        their whole angular period (u; v for the torus) and share their axis:
        every point moves by at most ``ALIGN * tol`` when one axis is laid
        onto the other. Colliding: the intersection circles (witness points
        and polylines).
    """
    method = "coaxial"
    pa, pb = profile(a), profile(b)
    if pa is None or pb is None:
        return None
    tol = ctx.tol.geometric
    slack = ALIGN * tol
    oa, aa = axis_of(a)
    ob, ab = axis_of(b)
    (pieces_a, free_a), (pieces_b, free_b) = pa, pb
    if not free_a:
        o, ax = oa, aa
    elif not free_b:
        o, ax = ob, ab
    else:
        D = ob - oa
        o = oa
        ax = unit(D) if np.linalg.norm(D) > 0 else np.array([0.0, 0.0, 1.0])
    placed = []
    for pieces, free_axis, oi, ai in ((pieces_a, free_a, oa, aa), (pieces_b, free_b, ob, ab)):
        rel = oi - o
        dz = float(rel @ ax)
        lateral = float(np.linalg.norm(rel - dz * ax))
        if free_axis:
            if lateral > slack:
                return None
            s = 1.0
        else:
            cosang = float(ai @ ax)
            tilt = float(np.linalg.norm(_cross(ai, ax)))
            extent = max(p.norm() for p in pieces)
            if cosang == 0 or tilt * extent + lateral > slack:
                return None
            s = 1.0 if cosang > 0 else -1.0
        placed.append([p.moved(s, dz) for p in pieces])
    cross, touch = [], []
    for A in placed[0]:
        for B in placed[1]:
            c_, t_ = meet(A, B, tol)
            cross += c_
            touch += t_
    if not cross and not touch:
        return free(method)
    pts = cross if cross else touch
    e1, _ = perp_basis(ax)
    witness = [o + p[1] * ax + max(p[0], 0.0) * e1 for p in pts]
    polys = []
    if ctx.curves:
        polys = [circle3(o + p[1] * ax, ax, p[0]) for p in pts if p[0] > tol]
    return hit(method, not cross, witness, polys)


# ---------------------------------------------------------------------------
# parallel cylinders
# ---------------------------------------------------------------------------
def parallel_cylinders(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult | None:
    """Two v-ranged cylinders (whole u period) on parallel, distinct axes: a
    peg beside a hole wall, a pin in a bore, two posts.

    In a plane across both axes the cylinders are circles of radii ``ra``,
    ``rb`` whose centres are ``e`` apart, the same at every height; the
    surfaces meet only over the common axial range ``[lo, hi]``, and no two
    of their points are closer than ``max(e - ra - rb, |ra - rb| - e, 0)``
    or than the axial gap. So: free when either exceeds ``tol``; crossing
    (two lines along the axes, over ``[lo, hi]``) when
    ``|ra - rb| + tol < e < ra + rb - tol`` and the common range is longer
    than ``2 tol``; touching along a line when the circles are tangent
    within ``tol``.

    Returns
    -------
    EntityPairResult or None
        None unless both are positive, untrimmed, whole-period v-ranged
        cylinders whose axes are parallel (a tilt moving no point by more
        than ``ALIGN * tol``) and more than that apart (coaxial ones are
        :func:`coaxial`'s), and None for contacts of the end rims only (the
        common range within ``2 tol``), which the general path decides.
    """
    method = "parallel_cylinders"
    if not (ranged_cylinder(a) and ranged_cylinder(b)):
        return None
    tol = ctx.tol.geometric
    slack = ALIGN * tol
    oa, aa = axis_of(a)
    ob, ab = axis_of(b)
    (a0, a1), (b0, b1) = a.entity.effective_region.v_range, b.entity.effective_region.v_range
    if float(np.linalg.norm(_cross(aa, ab))) * max(a1 - a0, b1 - b0) > slack:
        return None
    mid = ob + 0.5 * (b0 + b1) * ab - oa          # b's mid-axis point, from a's origin
    zm = float(mid @ aa)
    w = mid - zm * aa
    e = float(np.linalg.norm(w))
    if e <= slack:
        return None
    half = 0.5 * (b1 - b0)
    lo, hi = max(a0, zm - half), min(a1, zm + half)
    ra, rb = a.entity.surface.radius, b.entity.surface.radius
    if max(e - ra - rb, abs(ra - rb) - e, lo - hi) > tol:
        return free(method)
    if hi - lo <= 2.0 * tol:
        return None
    ew = w / e
    ep = _cross(aa, ew)
    zc = 0.5 * (lo + hi)
    if abs(ra - rb) + tol < e < ra + rb - tol:
        x = (e * e + ra * ra - rb * rb) / (2.0 * e)
        y = sqrt_diff(ra, x)
        lines = [oa + x * ew + s * y * ep for s in (1.0, -1.0)]
        polys = [np.array([p + lo * aa, p + hi * aa]) for p in lines] if ctx.curves else []
        return hit(method, False, lines[0] + zc * aa, polys)
    # tangent within tol, outside (e ~ ra + rb) or inside (e ~ |ra - rb|)
    outside = abs(e - ra - rb) <= abs(e - abs(ra - rb))
    side = 1.0 if (outside or ra >= rb) else -1.0
    return hit(method, True, oa + zc * aa + side * ra * ew)


# ---------------------------------------------------------------------------
# table
# ---------------------------------------------------------------------------
def _first_of(*fns: ClosedForm) -> ClosedForm:
    """A closed form that tries ``fns`` in turn (the first non-None answer)."""

    def chain(a: PosedEntity, b: PosedEntity, ctx: Context) -> EntityPairResult | None:
        for fn in fns:
            res = fn(a, b, ctx)
            if res is not None:
                return res
        return None

    chain.__name__ = "_or_".join(f.__name__ for f in fns)
    chain.__doc__ = "Try " + ", then ".join(f"``{f.__name__}``" for f in fns) + "."
    return chain


#: (kind a, kind b) -> closed form, keyed by ``entity.surface.kind``. Every
#: function accepts its entities in either order; each unordered pair appears
#: once (the dispatcher tries the swapped key). Where two closed forms apply
#: (a full sphere against a cylinder, spheres that are caps) they are chained.
CLOSED_FORMS: dict[tuple[str, str], ClosedForm] = {
    ("sphere", "sphere"): _first_of(sphere_sphere, coaxial),
    ("plane", "sphere"): plane_sphere,
    ("plane", "cylinder"): plane_cylinder,
    ("sphere", "cylinder"): _first_of(sphere_cylinder, coaxial),
    ("cylinder", "cylinder"): _first_of(coaxial, parallel_cylinders),
    ("cylinder", "cone"): coaxial,
    ("cylinder", "torus"): coaxial,
    ("cone", "cone"): coaxial,
    ("cone", "torus"): coaxial,
    ("torus", "torus"): coaxial,
    ("sphere", "cone"): coaxial,
    ("sphere", "torus"): coaxial,
}


# A sphere or cylinder against anything, after the closed forms above (which
# take the untrimmed cases exactly): free when the other entity stays clear
# of its core (:mod:`.cores`; any trim, any kind, the near misses of fillets).
_seen: set[frozenset[str]] = set()
for _kind in SURFACES:
    for _core_kind in ("sphere", "cylinder"):
        if frozenset((_core_kind, _kind)) in _seen:
            continue
        _seen.add(frozenset((_core_kind, _kind)))
        _key = (_kind, _core_kind) if (_kind, _core_kind) in CLOSED_FORMS else (_core_kind, _kind)
        CLOSED_FORMS[_key] = (_first_of(CLOSED_FORMS[_key], core_clearance)
                              if _key in CLOSED_FORMS else core_clearance)
del _seen

# Trimmed planes, spheres and cylinders: cores apart (instant), then an exact
# crossing point in both materials decides a colliding pair before any
# search (:mod:`.witness`), then the core clearance's subdivision.
for _key, _fns in {("plane", "sphere"): (plane_sphere,),
                   ("plane", "cylinder"): (plane_cylinder,),
                   ("sphere", "sphere"): (sphere_sphere, coaxial),
                   ("sphere", "cylinder"): (sphere_cylinder, coaxial),
                   ("cylinder", "cylinder"): (coaxial, parallel_cylinders)}.items():
    CLOSED_FORMS[_key] = _first_of(*_fns, cores_apart, crossing_witness, core_clearance)
