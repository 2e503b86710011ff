"""Closed forms for trimmed spheres and cylinders (fillets, corners), near
contact: an entity placed at a known distance from the core (1e-4 apart or
into it). Core clearance (detector.closed_forms.cores) is free exactly when
the general search says free and never free when it says colliding; the
crossing witness (detector.closed_forms.witness) is never colliding when the
pair is free, and its witness is a point of both surfaces and materials."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from cadlink.detector.closed_forms.cores import core_clearance, core_distance, plane_rect_distance
from cadlink.detector.closed_forms.witness import crossing_witness
from cadlink.detector.core import Context, PosedEntity
from cadlink.detector.pairs import entity_pair
from cadlink.detector.patch_patch import patch_patch
from cadlink.entities import Cylinder, Entity, Nurbs, Plane, Region, Sphere, Transform

CTX = Context(curves=False)
TOL = CTX.tol.geometric
HALF = np.pi / 2


def core_entity(kind: str, rng):
    """A trimmed sphere (an octant) or quarter cylinder at the origin, a
    direction ``n`` into its material and the core point ``q`` nearest to
    ``q + rho n`` (the surface point there), and rho."""
    a, b = rng.uniform(0.25, 0.75, 2)
    if kind == "sphere":
        R = rng.uniform(0.05, 0.5)
        e = Entity(Sphere(R), Region(u_range=(0.0, HALF), v_range=(0.0, HALF)))
        u, v = a * HALF, b * HALF
        n = np.array([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)])
        return e, np.zeros(3), n, R
    r, L = rng.uniform(0.05, 0.3), rng.uniform(0.3, 1.0)
    e = Entity(Cylinder(r), Region(u_range=(0.0, HALF), v_range=(-L, L)))
    u = a * HALF
    return e, np.array([0.0, 0.0, (2 * b - 1) * 0.8 * L]), np.array([np.cos(u), np.sin(u), 0.0]), r


def bowl(k: float, half: float) -> Nurbs:
    """A biquadratic patch ``z = k (x^2 + y^2)`` over ``[-half, half]^2``."""
    knots = [0, 0, 0, 1, 1, 1]
    c = np.array([-half, 0.0, half])
    sq = np.array([half ** 2, -half ** 2, half ** 2])          # x^2 as a Bezier
    x, y = np.meshgrid(c, c, indexing="ij")
    z = k * (sq[:, None] + sq[None, :])
    return Nurbs(2, 2, knots, knots, np.stack([x, y, z], axis=-1))


def other_entity(kind: str, apex: np.ndarray, n: np.ndarray, rng) -> PosedEntity:
    """An entity whose points all satisfy ``n . (x - apex) >= 0``, touching
    that plane at ``apex`` inside its material: so every point is at least
    ``n . (apex - q)`` from a convex core behind the plane through q."""
    t = np.cross(n, rng.normal(size=3))
    t /= np.linalg.norm(t)
    if kind == "plane":
        e = Entity(Plane(), Region(u_range=(-0.2, 0.15), v_range=(-0.1, 0.25)))
        return PosedEntity(e, Transform.from_frame(apex, n))
    if kind == "nurbs":
        return PosedEntity(Entity(bowl(rng.uniform(0.0, 3.0), 0.2)), Transform.from_frame(apex, n))
    rb = rng.uniform(0.05, 0.4)
    centre = apex + rb * n
    if kind == "cylinder":
        e = Entity(Cylinder(rb), Region(u_range=(-0.7, 0.6), v_range=(-0.3, 0.2)))
        return PosedEntity(e, Transform.from_frame(centre, t, -n))
    e = Entity(Sphere(rb), Region(u_range=(-0.6, 0.5), v_range=(-0.4, 0.7)))
    return PosedEntity(e, Transform.from_frame(centre, t, -n))


def pair(seed: int, core_kind: str, other_kind: str, gap: float):
    rng = np.random.default_rng(seed)
    e, q, n, rho = core_entity(core_kind, rng)
    T = Transform(Rotation.random(random_state=rng).as_matrix(), rng.uniform(-2, 2, 3))
    b = other_entity(other_kind, q + (rho + gap) * n, n, rng)
    return PosedEntity(e, T), PosedEntity(b.entity, T @ b.pose)


KINDS = ("plane", "cylinder", "sphere", "nurbs")


@settings(max_examples=12, deadline=None, derandomize=True)
@given(st.integers(0, 2**32 - 1), st.sampled_from(("sphere", "cylinder")),
       st.sampled_from(KINDS))
def test_near_misses_are_free_by_the_core(seed, core_kind, other_kind):
    """1e-4 clear of the core: free by the core test, both argument orders,
    and the general search agrees."""
    a, b = pair(seed, core_kind, other_kind, 1e-4)
    for x, y in ((a, b), (b, a)):
        res = core_clearance(x, y, CTX)
        assert res is not None and not res.colliding and res.method == "core_clearance"
    assert entity_pair(a, b, CTX).method == "core_clearance"
    assert not patch_patch(a, b, CTX).colliding


@settings(max_examples=12, deadline=None, derandomize=True)
@given(st.integers(0, 2**32 - 1), st.sampled_from(("sphere", "cylinder")),
       st.sampled_from(KINDS), st.sampled_from((-1e-4, -1e-7, 0.0)))
def test_contacts_are_never_free(seed, core_kind, other_kind, gap):
    """Into the core's surface or touching it: the core test declines and the
    dispatched verdict is the general search's (colliding)."""
    a, b = pair(seed, core_kind, other_kind, gap)
    assert core_clearance(a, b, CTX) is None and core_clearance(b, a, CTX) is None
    res = entity_pair(a, b, CTX)
    assert res.colliding and res.colliding == patch_patch(a, b, CTX).colliding


@pytest.mark.parametrize("core_kind", ["sphere", "cylinder"])
def test_bound_is_exact_on_samples(core_kind):
    """A free verdict is a claim about every point of the other's rect:
    dense samples of it are all farther than rho + tol from the core."""
    for seed in range(6):
        a, b = pair(seed, core_kind, "sphere", 2e-4)
        assert core_clearance(a, b, CTX) is not None
        u0, u1, v0, v1 = b.entity.rect
        uu, vv = np.meshgrid(np.linspace(u0, u1, 200), np.linspace(v0, v1, 200))
        x = b.world.apply(b.entity.surface.points(uu.ravel(), vv.ravel()))
        w = a.world
        local = (x - w.translation) @ w.matrix3
        rho = a.entity.surface.radius
        if core_kind == "sphere":
            d = np.linalg.norm(local, axis=1)
        else:
            _, _, s0, s1 = a.entity.rect
            d = np.hypot(np.hypot(local[:, 0], local[:, 1]),
                         local[:, 2] - np.clip(local[:, 2], s0, s1))
        assert d.min() > rho + TOL
        assert d.min() < rho + 3e-4          # and the sampled approach is that close


QUADRICS = ("plane", "cylinder", "sphere")


def surface_gap(pe: PosedEntity, x: np.ndarray) -> np.ndarray:
    """Distance of world points to the surface point at their own parameters
    (the parametrization's inverse: angle and height, latitude, or the plane's
    coordinates), evaluated through the surface itself."""
    w = pe.world
    q = (x - w.translation) @ w.matrix3
    kind = pe.entity.surface.kind
    ang = np.arctan2(q[:, 1], q[:, 0])
    if kind == "plane":
        u, v = q[:, 0], q[:, 1]
    elif kind == "sphere":
        u, v = ang, np.arctan2(q[:, 2], np.hypot(q[:, 0], q[:, 1]))
    else:
        u, v = ang, q[:, 2]
    return np.linalg.norm(q - pe.entity.surface.points(u, v), axis=1)


@pytest.mark.parametrize("core_kind", ["sphere", "cylinder"])
@pytest.mark.parametrize("other_kind", QUADRICS)
def test_crossing_witness(core_kind, other_kind):
    """1e-4 into the core's surface: a witness on both surfaces (to rounding)
    and in both materials, for most placements; 1e-4 clear: never one."""
    found = 0
    for seed in range(8):
        a, b = pair(seed, core_kind, other_kind, -1e-4)
        for x, y in ((a, b), (b, a)):
            res = crossing_witness(x, y, CTX)
            if res is None:
                continue
            found += 1
            assert res.colliding and not res.touching and res.method == "crossing_witness"
            p = res.points
            assert surface_gap(a, p).max() < 1e-12 and surface_gap(b, p).max() < 1e-12
            for pe in (a, b):
                w = pe.world
                q = (p - w.translation) @ w.matrix3
                if pe.entity.surface.kind == "plane":
                    uv = q[:, :2]
                else:
                    s = q[:, 2] if pe.entity.surface.kind == "cylinder" else \
                        np.arcsin(q[:, 2] / pe.entity.surface.radius)
                    uv = np.column_stack([np.arctan2(q[:, 1], q[:, 0]), s])
                assert pe.material(uv).all()
        a, b = pair(seed, core_kind, other_kind, 1e-4)
        assert crossing_witness(a, b, CTX) is None and crossing_witness(b, a, CTX) is None
    assert found >= 8


@settings(max_examples=25, deadline=None, derandomize=True)
@given(st.integers(0, 2**32 - 1))
def test_core_distance_against_samples(seed):
    """Point / segment cores (parallel, crossing, degenerate): the closed-form
    distance is attained by sampled points and no sample pair is closer."""
    rng = np.random.default_rng(seed)

    def core():
        o = rng.normal(size=3)
        if rng.random() < 0.3:
            return o, None, 0.0, 0.0, 0.1
        ax = rng.normal(size=3)
        ax /= np.linalg.norm(ax)
        s0 = rng.uniform(-1, 0.5)
        return o, ax, s0, s0 + rng.uniform(0, 1.5) * (rng.random() < 0.9), 0.1

    ca, cb = core(), core()
    if rng.random() < 0.3 and ca[1] is not None:     # parallel segments
        cb = (cb[0], ca[1], cb[2], cb[3], cb[4])
    s = np.linspace(0, 1, 2001)

    def points(c):
        o, ax, s0, s1, _ = c
        return o[None] if ax is None else o + (s0 + s * (s1 - s0))[:, None] * ax

    pa, pb = points(ca), points(cb)
    d2 = (np.einsum("ij,ij->i", pa, pa)[:, None] + np.einsum("ij,ij->i", pb, pb)[None]
          - 2 * pa @ pb.T)
    sampled = float(np.sqrt(max(d2.min(), 0.0)))
    exact = core_distance(ca, cb)
    assert exact <= sampled + 1e-12
    assert exact >= sampled - 3e-3           # the sample spacing


def test_cores_apart_are_free():
    """A trimmed sphere and cylinder facing each other, their cores a little
    farther apart than the two radii: free; a little closer: declined."""
    sph = Entity(Sphere(0.1), Region(u_range=(0.0, HALF), v_range=(0.0, HALF)))
    cyl = Entity(Cylinder(0.05), Region(u_range=(np.pi - 0.5, np.pi + 0.5), v_range=(-0.3, 0.3)))
    for gap, free_by_cores in ((1e-4, True), (-1e-4, False)):
        a = PosedEntity(sph, Transform())
        b = PosedEntity(cyl, Transform.from_frame([0.15 + gap, 0.0, 0.0], [0.0, 0.0, 1.0]))
        res = core_clearance(a, b, CTX)
        assert (res is not None) == free_by_cores


@settings(max_examples=25, deadline=None, derandomize=True)
@given(st.integers(0, 2**32 - 1))
def test_plane_rect_distance_against_samples(seed):
    """A point or segment core (crossing the rectangle, parallel to it, off
    its sides) against a plane rect: attained by samples, none closer."""
    rng = np.random.default_rng(seed)
    pose = Transform(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))
    plane = PosedEntity(Entity(Plane(), Region(u_range=(-0.3, 0.4), v_range=(-0.2, 0.1))), pose)
    o = plane.world.apply(np.append(rng.uniform(-0.6, 0.6, 2), rng.uniform(-0.3, 0.3)))
    if rng.random() < 0.25:
        core = (o, None, 0.0, 0.0, 0.1)
    else:
        ax = rng.normal(size=3) if rng.random() < 0.7 else plane.world.matrix3[:, 0] * 1.0
        ax /= np.linalg.norm(ax)
        core = (o, ax, rng.uniform(-0.5, 0.0), rng.uniform(0.0, 0.5), 0.1)
    s = np.linspace(0, 1, 401)
    o, ax, s0, s1, _ = core
    seg = o[None] if ax is None else o + (s0 + s * (s1 - s0))[:, None] * ax
    uu, vv = np.meshgrid(np.linspace(-0.3, 0.4, 71), np.linspace(-0.2, 0.1, 31))
    rect = plane.world.apply(np.column_stack([uu.ravel(), vv.ravel(), np.zeros(uu.size)]))
    d2 = (np.einsum("ij,ij->i", seg, seg)[:, None] + np.einsum("ij,ij->i", rect, rect)[None]
          - 2 * seg @ rect.T)
    sampled = float(np.sqrt(max(d2.min(), 0.0)))
    exact = plane_rect_distance(core, plane)
    assert exact <= sampled + 1e-9
    assert exact >= sampled - 1e-2           # the sample spacing
