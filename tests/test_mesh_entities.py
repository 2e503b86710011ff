"""Batched triangles against exact entities (detector.mesh_entities).

The oracle is the reference itself: :func:`detector.pairs.entity_pair` on
each triangle as a planar entity; where a closed form exists the tests also
check against it directly (a sphere: the triangle's distance to the centre;
a tessellated peg in a hole: the polygon's radii against the hole's).
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cadlink.detector.core import Context, PosedEntity
from cadlink.detector.mesh_entities import (
    triangle_entity,
    triangles_entity,
    triangles_entity_distance,
)
from cadlink.detector.pairs import entity_pair
from cadlink.detector.triangles import axis_range, closest_on_triangles
from cadlink.entities import (
    Entity,
    GeometryError,
    Loop,
    Plane,
    Region,
    Transform,
    capsule_solid,
    circle_loop,
    cone_solid,
    cylinder_solid,
    mesh_solid,
    plate_with_holes,
    sphere_solid,
)

CTX = Context.for_scale(1.0)
TOL = CTX.tol.geometric
SLOW = settings(max_examples=12, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])
FAST = settings(max_examples=40, deadline=None)

PLATE = plate_with_holes("plate", size=(2.0, 1.0), thickness=0.2,
                         holes=((0.3, 0.0, 0.2), (-0.5, 0.1, 0.15)))
POSE = Transform.from_rotvec([0.3, -0.2, 0.5], [0.1, -0.2, 0.3])


def posed(solid, name: str, pose: Transform | None = None) -> PosedEntity:
    """The solid's positive entity ``name`` at ``pose``, with its holes."""
    s = solid if pose is None else solid.posed(pose)
    e = next(e for e in s.positives if e.name.endswith(name))
    return PosedEntity(e, s.pose, s.holes(e))


def reference(T: np.ndarray, pe: PosedEntity) -> tuple[np.ndarray, np.ndarray]:
    """entity_pair on every triangle entity: (colliding, touching)."""
    col, tou = [], []
    for t in T:
        r = entity_pair(PosedEntity(triangle_entity(t), Transform()), pe, CTX)
        col.append(r.colliding)
        tou.append(r.colliding and r.touching)
    return np.array(col), np.array(tou)


def assert_agrees(T: np.ndarray, pe: PosedEntity, expect_fallback: bool = False):
    hits = triangles_entity(T, pe, CTX)
    col, tou = reference(T, pe)
    bad = np.flatnonzero((hits.colliding != col) | (hits.touching != tou))
    assert not len(bad), (bad, hits.colliding[bad], hits.touching[bad], col[bad], tou[bad])
    assert np.isnan(hits.points[~col]).all()
    assert np.isfinite(hits.points[col]).all()
    if not expect_fallback:
        assert not hits.fallback.any()
    return hits


def random_triangles(seed: int, n: int, centre, spread: float, size: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    c = np.asarray(centre, float) + rng.uniform(-spread, spread, (n, 1, 3))
    return c + rng.normal(0.0, size, (n, 3, 3))


def witness_on_triangle(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distance of points ``p (n, 3)`` to triangles ``(n, 3, 3)`` by dense
    barycentric sampling (an upper bound on the true one)."""
    g = np.linspace(0.0, 1.0, 41)
    a, b = np.meshgrid(g, g)
    keep = a + b <= 1.0
    a, b = a[keep], b[keep]
    S = (T[:, None, 0] + a[None, :, None] * (T[:, None, 1] - T[:, None, 0])
         + b[None, :, None] * (T[:, None, 2] - T[:, None, 0]))
    return np.linalg.norm(S - p[:, None], axis=2).min(axis=1)


def off_triangle(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    """How far points ``p (n, 3)`` are from lying in triangles ``(n, 3, 3)``:
    the larger of the distance to the plane and how far the barycentric
    coordinates fall below 0 (times the longest edge)."""
    E = np.stack([T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]], axis=2)       # (n, 3, 2)
    G = np.einsum("nki,nkj->nij", E, E)
    st = np.linalg.solve(G, np.einsum("nki,nk->ni", E, p - T[:, 0])[..., None])[..., 0] \
        if len(T) else np.zeros((0, 2))
    res = np.linalg.norm(np.einsum("nij,nj->ni", E, st) - (p - T[:, 0]), axis=1)
    bary = np.column_stack([1.0 - st.sum(axis=1), st])
    edge = np.linalg.norm(E, axis=1).max(axis=1)
    return np.maximum(res, np.maximum(-bary.min(axis=1), 0.0) * edge)


# ---------------------------------------------------------------------------
# random triangles against the reference
# ---------------------------------------------------------------------------
@FAST
@given(st.integers(0, 2**32 - 1))
def test_random_triangles_against_a_sphere(seed):
    pe = posed(sphere_solid("ball", 0.7), "surface", POSE)
    T = random_triangles(seed, 20, POSE.translation, 0.9, 0.4)
    hits = assert_agrees(T, pe)
    # witnesses lie on the sphere and on their triangle
    c = POSE.translation
    k = hits.colliding
    assert np.allclose(np.linalg.norm(hits.points[k] - c, axis=1), 0.7, atol=1e-9)
    assert (off_triangle(T[k], hits.points[k]) < 1e-9).all()


@FAST
@given(st.integers(0, 2**32 - 1))
def test_random_triangles_against_plate_faces(seed):
    T = random_triangles(seed, 20, POSE.apply([0.0, 0.0, 0.1]), 0.8, 0.3)
    for face in ("zPlus", "zMinus", "xPlus", "yMinus"):
        hits = assert_agrees(T, posed(PLATE, face, POSE))
        assert (off_triangle(T[hits.colliding], hits.points[hits.colliding]) < 1e-9).all()


def odd_faces() -> list[PosedEntity]:
    """Planar entities of other regions: ranges only, and three nested loops
    with arcs (even-odd: an annulus with an island) plus a hole."""
    ranged = Entity(Plane(), Region(u_range=(-0.6, 0.8), v_range=(-0.4, 0.5)), name="ranged",
                    frame=Transform.from_rotvec([0.2, 0.1, 0.0], [0.0, 0.0, 0.1]))
    loops = [Loop([[-0.7, -0.6], [0.7, -0.6], [0.7, 0.2], [0.0, 0.6], [-0.7, 0.2]],
                  [0.0, 0.0, 0.3, -0.2, 0.0]),
             circle_loop(0.35, (0.0, 0.0)), circle_loop(0.12, (0.05, 0.0))]
    nested = Entity(Plane(), Region(loops=loops), name="nested",
                    frame=Transform.from_rotvec([0.0, 0.3, 0.2], [0.1, 0.0, 0.0]))
    hole = Entity(region=Region(loops=[circle_loop(0.08, (-0.45, -0.3))]), sign="negative",
                  host=nested, name="nestedHole")
    return [PosedEntity(ranged, POSE), PosedEntity(nested, POSE, (hole,))]


@FAST
@given(st.integers(0, 2**32 - 1))
def test_random_triangles_against_other_planar_regions(seed):
    T = random_triangles(seed, 20, POSE.apply([0.0, 0.0, 0.1]), 0.6, 0.25)
    for pe in odd_faces():
        hits = assert_agrees(T, pe)
        assert (off_triangle(T[hits.colliding], hits.points[hits.colliding]) < 1e-9).all()


@SLOW
@given(st.integers(0, 2**32 - 1))
def test_random_triangles_against_a_cylinder(seed):
    # the reference for an oblique plane is the subdivision (slow): few triangles
    pe = posed(cylinder_solid("post", 0.5, 2.0), "side", POSE)
    T = random_triangles(seed, 3, POSE.translation, 0.9, 0.5)
    hits = assert_agrees(T, pe)
    x = POSE.inverse().apply(hits.points[hits.colliding])
    assert np.allclose(np.hypot(x[:, 0], x[:, 1]), 0.5, atol=1e-9)
    # on the side, within the tolerance band of its rims (rounding included:
    # seed 15075 puts a witness 1.0000003e-9 past the rim)
    assert (np.abs(x[:, 2]) <= 1.0 + TOL * (1 + 1e-6)).all()


@SLOW
@given(st.integers(0, 2**32 - 1))
def test_random_triangles_against_a_hole_wall(seed):
    pe = posed(PLATE, "wall0", POSE)
    T = random_triangles(seed, 3, POSE.apply([0.3, 0.0, 0.0]), 0.3, 0.2)
    assert_agrees(T, pe)


@SLOW
@given(st.integers(0, 2**32 - 1), st.sampled_from(["top", "bottom"]))
def test_random_triangles_against_a_capsule_cap(seed, cap):
    solid = capsule_solid("capsule", 0.3, 0.6, pose=POSE)
    pe = posed(solid, cap)
    centre = POSE.apply(pe.entity.frame.translation)
    T = random_triangles(seed, 3, centre, 0.35, 0.15)
    hits = assert_agrees(T, pe)
    # witnesses on the sphere, on the material's side of the rim plane
    x = (POSE @ pe.entity.frame).inverse().apply(hits.points[hits.colliding])
    assert np.allclose(np.linalg.norm(x, axis=1), 0.3, atol=1e-9)
    assert (x[:, 2] * (1 if cap == "top" else -1) >= -2 * TOL).all()     # within the band


@pytest.mark.parametrize("dz, colliding", [(-3.0, False), (-0.5, True), (0.5, True)])
def test_triangle_at_a_capsule_rim(dz, colliding):
    """A horizontal triangle holding the rim circle of the top cap, just below
    (outside the cap's material), at or just above the rim plane: a contact
    within tolerance, so touching (as :func:`plane_cylinder` calls a disc at
    a cylinder's rim). The reference (the subdivision, for a partial sphere)
    agrees on the verdict; it calls a boundary hit with crossing normals a
    penetration whatever its depth, so its touching flag is not compared."""
    solid = capsule_solid("capsule", 0.3, 0.6, pose=POSE)
    pe = posed(solid, "top")
    a = np.array([0.3, 2.2, 4.3])
    local = np.column_stack([np.cos(a), np.sin(a), np.full(3, dz * TOL)])[None]
    T = (POSE @ pe.entity.frame).apply(local.reshape(-1, 3)).reshape(1, 3, 3)
    hits = triangles_entity(T, pe, CTX)
    assert hits.colliding[0] == colliding == reference(T, pe)[0][0]
    assert hits.touching[0] == colliding
    assert not hits.fallback.any()


def test_a_cone_goes_to_the_reference():
    pe = posed(cone_solid("cone", 0.5, 1.0), "side")
    T = random_triangles(7, 6, [0.0, 0.0, 0.0], 0.6, 0.3)
    hits = assert_agrees(T, pe, expect_fallback=True)
    assert hits.colliding.any() and not hits.colliding.all()


# ---------------------------------------------------------------------------
# grazing within tolerance
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("gap, colliding, touching", [
    (3.0, False, False), (0.5, True, True), (-0.5, True, True), (-1e6, True, False)])
def test_grazing_a_sphere(gap, colliding, touching):
    R = 0.7
    pe = posed(sphere_solid("ball", R), "surface", POSE)
    z = R + gap * TOL
    local = np.array([[[-0.1, -0.1, z], [0.2, -0.1, z], [0.0, 0.2, z]]])
    T = POSE.apply(local.reshape(-1, 3)).reshape(1, 3, 3)
    hits = assert_agrees(T, pe)
    assert hits.colliding[0] == colliding and hits.touching[0] == touching


@pytest.mark.parametrize("gap, colliding, touching", [
    (3.0, False, False), (0.5, True, True), (-0.5, True, True), (-1e6, True, False)])
def test_grazing_a_cylinder_along_its_side(gap, colliding, touching):
    r = 0.5
    pe = posed(cylinder_solid("post", r, 2.0), "side", POSE)
    x = r + gap * TOL
    local = np.array([[[x, -0.1, -0.3], [x, 0.2, -0.2], [x, 0.0, 0.4]]])
    T = POSE.apply(local.reshape(-1, 3)).reshape(1, 3, 3)
    hits = assert_agrees(T, pe)
    assert hits.colliding[0] == colliding and hits.touching[0] == touching


@pytest.mark.parametrize("gap, colliding", [(3.0, False), (0.5, True), (-0.5, True)])
def test_triangle_corner_resting_on_a_face(gap, colliding):
    pe = posed(PLATE, "zPlus", POSE)
    z = 0.1 + gap * TOL
    local = np.array([[[-0.6, -0.3, z], [-0.4, -0.3, 0.5], [-0.6, -0.1, 0.4]]])
    T = POSE.apply(local.reshape(-1, 3)).reshape(1, 3, 3)
    hits = assert_agrees(T, pe)
    assert hits.colliding[0] == colliding
    assert hits.touching[0] == colliding


# ---------------------------------------------------------------------------
# holes and the face plane
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("half, colliding", [(0.19, False), (0.21, True)])
def test_triangle_through_a_hole(half, colliding):
    # a vertical triangle through hole 0 (centre (0.3, 0), radius 0.2): its
    # cut with the top face is a segment of half length `half` about the centre
    pe = posed(PLATE, "zPlus", POSE)
    local = np.array([[[0.3 - 2 * half, 0.0, -0.1], [0.3 + 2 * half, 0.0, -0.1],
                       [0.3, 0.0, 0.3]]])
    T = POSE.apply(local.reshape(-1, 3)).reshape(1, 3, 3)
    hits = assert_agrees(T, pe)
    assert hits.colliding[0] == colliding
    assert not hits.touching[0] if colliding else True


@pytest.mark.parametrize("where, colliding", [
    ("material", True), ("hole", False), ("straddle", True), ("outside", False)])
def test_triangle_in_the_face_plane(where, colliding):
    pe = posed(PLATE, "zPlus", POSE)
    centre = {"material": (-0.1, 0.3), "hole": (0.3, 0.0), "straddle": (0.45, 0.0),
              "outside": (1.5, 0.0)}[where]
    c = np.array([*centre, 0.1])
    local = c + np.array([[[-0.05, -0.05, 0.0], [0.06, -0.04, 0.0], [0.0, 0.07, 0.0]]])
    T = POSE.apply(local.reshape(-1, 3)).reshape(1, 3, 3)
    hits = assert_agrees(T, pe, expect_fallback=True)
    assert hits.colliding[0] == colliding
    assert hits.touching[0] == colliding
    if where in ("material", "hole", "outside"):
        assert not hits.fallback[0]


def test_many_triangles_in_the_face_plane():
    pe = posed(PLATE, "zMinus", POSE)
    rng = np.random.default_rng(3)
    c = np.column_stack([rng.uniform(-1.1, 1.1, 60), rng.uniform(-0.6, 0.6, 60),
                         np.full(60, -0.1)])
    local = c[:, None] + rng.normal(0.0, 0.08, (60, 3, 3)) * [1.0, 1.0, 0.0]
    T = POSE.apply(local.reshape(-1, 3)).reshape(-1, 3, 3)
    hits = assert_agrees(T, pe, expect_fallback=True)
    assert hits.colliding.any() and not hits.colliding.all()
    assert hits.fallback.mean() < 0.5


def prism(k: int, radius: float, z0: float, z1: float, pose: Transform) -> np.ndarray:
    """The side of a k-gonal prism (vertices on the circle ``radius``) as
    ``2k`` world triangles."""
    a = np.linspace(0.0, 2 * np.pi, k + 1)[:-1] + 0.1
    ring = np.column_stack([radius * np.cos(a), radius * np.sin(a)])
    nxt = np.roll(ring, -1, axis=0)
    lo = lambda p: np.column_stack([p, np.full(k, z0)])  # noqa: E731
    hi = lambda p: np.column_stack([p, np.full(k, z1)])  # noqa: E731
    T = np.concatenate([np.stack([lo(ring), lo(nxt), hi(nxt)], 1),
                        np.stack([lo(ring), hi(nxt), hi(ring)], 1)])
    return pose.apply(T.reshape(-1, 3)).reshape(-1, 3, 3)


@pytest.mark.parametrize("circum", [0.199, 0.2005, 0.2020, 0.215])
def test_tessellated_peg_through_a_hole(circum):
    """A 12-gonal peg through hole 0 (radius 0.2): the top face is hit iff a
    vertex reaches beyond the hole (circumradius > 0.2); the hole's wall iff
    the hole's radius lies between the facets' inradius and circumradius."""
    k = 12
    inner = circum * np.cos(np.pi / k)
    at = POSE @ Transform.from_translation([0.3, 0.0, 0.0])
    T = prism(k, circum, -0.3, 0.3, at)
    face = triangles_entity(T, posed(PLATE, "zPlus", POSE), CTX)
    assert face.colliding.any() == (circum > 0.2)
    assert not face.fallback.any()
    wall = triangles_entity(T, posed(PLATE, "wall0", POSE), CTX)
    assert wall.colliding.any() == (inner <= 0.2 <= circum)
    # the reference agrees facet by facet (a few, the oblique reference is slow)
    for pe in (posed(PLATE, "zPlus", POSE), posed(PLATE, "wall0", POSE)):
        hits = triangles_entity(T[:3], pe, CTX)
        assert (reference(T[:3], pe)[0] == hits.colliding).all()


# ---------------------------------------------------------------------------
# distances
# ---------------------------------------------------------------------------
@FAST
@given(st.integers(0, 2**32 - 1))
def test_sphere_distance_against_brute_force(seed):
    R = 0.4
    pe = posed(sphere_solid("ball", R), "surface", POSE)
    T = random_triangles(seed, 5, POSE.translation, 1.5, 0.2)
    c = POSE.translation
    lo, up, pa, pb, i = triangles_entity_distance(T, pe, CTX)
    # brute force: the distance of each triangle to the centre, sampled
    d_centre = witness_on_triangle(T, np.broadcast_to(c, (len(T), 3)))
    far = np.linalg.norm(T - c, axis=2).max(axis=1)
    gap = np.where(d_centre > R, d_centre - R, np.where(far < R, R - far, 0.0))
    assert lo <= up + 1e-15
    assert up <= gap.min() + 1e-12
    assert up >= gap.min() - 5e-3                     # the sampling's resolution
    assert up - lo <= 1e-12
    if up > 0:
        assert np.isclose(np.linalg.norm(pa - pb), up, atol=1e-12)
        assert np.isclose(np.linalg.norm(pb - c), R, atol=1e-12)
        assert off_triangle(T[i:i + 1], pa[None])[0] < 1e-12


def test_cylinder_distance_is_certified():
    r = 0.5
    pe = posed(cylinder_solid("post", r, 2.0), "side", POSE)
    rng = np.random.default_rng(11)
    for _ in range(10):
        T = random_triangles(int(rng.integers(1 << 30)), 4, POSE.translation, 1.6, 0.15)
        lo, up, pa, pb, _i = triangles_entity_distance(T, pe, CTX)
        # brute force: sampled triangle points to the patch, exactly
        L = POSE.inverse().apply(T.reshape(-1, 3)).reshape(T.shape)
        g = np.linspace(0.0, 1.0, 61)
        a, b = np.meshgrid(g, g)
        keep = a + b <= 1.0
        S = (L[:, None, 0] + a[keep][None, :, None] * (L[:, None, 1] - L[:, None, 0])
             + b[keep][None, :, None] * (L[:, None, 2] - L[:, None, 0])).reshape(-1, 3)
        rho = np.hypot(S[:, 0], S[:, 1])
        dz = np.maximum(np.abs(S[:, 2]) - 1.0, 0.0)
        brute = float(np.hypot(rho - r, dz).min())
        assert lo <= brute + 1e-12
        assert up >= lo
        assert up <= brute + 1e-12 or up - lo <= 1e-6 * 4.0
        if up > 0:
            assert np.isclose(np.linalg.norm(pa - pb), up, atol=1e-9)


def test_plane_distance_above_a_face():
    pe = posed(PLATE, "zPlus", POSE)
    local = np.array([[[-0.6, -0.3, 0.35], [-0.4, -0.3, 0.5], [-0.6, -0.1, 0.4]],
                      [[0.6, 0.3, 0.45], [0.4, 0.3, 0.5], [0.6, 0.1, 0.4]]])
    T = POSE.apply(local.reshape(-1, 3)).reshape(-1, 3, 3)
    lo, up, pa, pb, i = triangles_entity_distance(T, pe, CTX)
    assert np.isclose(lo, 0.25) and np.isclose(up, 0.25) and i == 0
    assert np.allclose(POSE.inverse().apply(pb), [-0.6, -0.3, 0.1])
    # over a hole the foot is not material: the reference bounds it
    local = np.array([[[0.3, 0.0, 0.2], [0.35, 0.02, 0.3], [0.31, 0.05, 0.3]]])
    T = POSE.apply(local.reshape(-1, 3)).reshape(-1, 3, 3)
    lo, up, pa, pb, i = triangles_entity_distance(T, pe, CTX)
    # brute force: sampled triangle points to the hole's rim (every foot
    # point is in the hole, so the nearest material is on the rim)
    g = np.linspace(0.0, 1.0, 201)
    a, b = np.meshgrid(g, g)
    keep = a + b <= 1.0
    S = local[0, 0] + a[keep, None] * (local[0, 1] - local[0, 0]) + \
        b[keep, None] * (local[0, 2] - local[0, 0])
    brute = np.hypot(S[:, 2] - 0.1, 0.2 - np.hypot(S[:, 0] - 0.3, S[:, 1])).min()
    assert lo <= brute + 1e-12
    assert brute - 1e-4 <= up <= brute + 1e-9
    assert np.isclose(np.linalg.norm(pa - pb), up)


def test_distance_threshold_and_collision():
    pe = posed(sphere_solid("ball", 0.5), "surface")
    T = np.array([[[0.6, 0.0, 0.0], [0.7, 0.1, 0.0], [0.7, 0.0, 0.1]],
                  [[0.45, 0.0, 0.0], [0.8, 0.1, 0.0], [0.8, 0.0, 0.1]]])
    lo, up, pa, pb, i = triangles_entity_distance(T[:1], pe, CTX, threshold=0.2)
    assert np.isclose(lo, 0.1) and np.isclose(up, 0.1)
    assert np.allclose(pa, [0.6, 0.0, 0.0]) and np.allclose(pb, [0.5, 0.0, 0.0])
    lo, up, pa, _, i = triangles_entity_distance(T, pe, CTX)
    assert lo == up == 0.0 and i == 1
    assert np.isclose(np.linalg.norm(pa), 0.5)


@pytest.mark.parametrize("size, z, colliding, touching", [
    (3.0, 0.3, True, False),       # the triangle holds the whole section circle
    (0.2, 0.3, False, False),      # wholly inside the tube, about the axis
    (3.0, 1.0 + 0.5e-9, True, True),   # at the rim, within tolerance
    (3.0, 1.0 + 3e-9, False, False)])  # just beyond the rim
def test_triangle_across_the_axis(size, z, colliding, touching):
    pe = posed(cylinder_solid("post", 0.5, 2.0), "side", POSE)
    a = np.array([0.3, 2.2, 4.3])
    local = np.column_stack([size * np.cos(a), size * np.sin(a), np.full(3, z)])[None]
    T = POSE.apply(local.reshape(-1, 3)).reshape(1, 3, 3)
    hits = assert_agrees(T, pe)
    assert hits.colliding[0] == colliding and hits.touching[0] == touching


def test_triangle_cutting_the_rim():
    pe = posed(cylinder_solid("post", 0.5, 2.0), "side", POSE)
    local = np.array([[[0.45, 0.0, 0.8], [0.6, 0.05, 1.2], [0.55, -0.1, 1.1]],
                      [[0.2, 0.0, 0.9], [0.3, 0.05, 1.2], [0.25, -0.1, 1.1]]])
    T = POSE.apply(local.reshape(-1, 3)).reshape(-1, 3, 3)
    hits = assert_agrees(T, pe)
    assert hits.colliding.tolist() == [True, False]


def test_no_triangles():
    for pe in (posed(PLATE, "zPlus"), posed(PLATE, "wall0"), posed(sphere_solid("b"), "surface"),
               posed(cone_solid("c"), "side")):
        hits = triangles_entity(np.zeros((0, 3, 3)), pe, CTX)
        assert hits.colliding.shape == (0,) and hits.points.shape == (0, 3)


@pytest.mark.parametrize("radius, colliding, touching", [
    (1.0 + 3e-9, False, False),      # every vertex inside by more than the tolerance
    (1.0 + 0.5e-9, True, True),      # the vertices touch
    (0.999, True, False)])           # the vertices poke through
def test_icosphere_mesh_inside_a_sphere(radius, colliding, touching):
    """A mesh solid's triangles (entities.mesh_solid, vertices on the unit
    sphere) against a sphere entity of ``radius``: the verdict follows the
    vertices (the polyhedron's circumradius), the facets lying inside."""
    ico = trimesh.creation.icosphere(subdivisions=2)
    mesh = mesh_solid("ico", ico.vertices, ico.faces, pose=POSE).meshes[0]
    T = mesh.placed(POSE).corners
    pe = posed(sphere_solid("ball", radius), "surface", POSE)
    hits = triangles_entity(T, pe, CTX)
    assert hits.colliding.any() == colliding
    assert hits.colliding.all() == colliding              # every facet has vertices
    assert (hits.touching[hits.colliding] == touching).all()
    col, tou = reference(T[:4], pe)
    assert (col == hits.colliding[:4]).all() and (tou == hits.touching[:4]).all()


def test_a_sliver_too_thin_for_a_loop_is_named():
    """A mesh may keep a sliver far thinner than its own length; where only
    the reference can decide it (a cone), the error names the triangle."""
    pe = posed(cone_solid("cone", 0.5, 1.0), "side")
    T = np.array([[[0.0, 0.0, -0.6], [1e-3, 1e-3, 0.6], [5e-4 + 1e-14, 5e-4 - 1e-14, 0.0]]])
    with pytest.raises(GeometryError, match="triangle 0"):
        triangles_entity(T, pe, CTX)


@pytest.mark.parametrize("face", ["zPlus", "wall0"])
def test_peg_clearance_in_a_hole(face):
    """A 12-gonal peg of circumradius 0.15 through hole 0 (radius 0.2): its
    clearance to the face's rim and to the hole's wall is 0.05 (the vertical
    edges at the circumradius), certified both ways."""
    at = POSE @ Transform.from_translation([0.3, 0.0, 0.0])
    T = prism(12, 0.15, -0.3, 0.3, at)
    pe = posed(PLATE, face, POSE)
    lo, up, pa, pb, i = triangles_entity_distance(T, pe, CTX)
    assert lo <= 0.05 + 1e-12 and up >= 0.05 - 1e-12
    assert up - lo <= 1e-6
    assert np.isclose(np.linalg.norm(pa - pb), up)
    assert off_triangle(T[i:i + 1], pa[None])[0] < 1e-9
    lo, up, *_ = triangles_entity_distance(T, pe, CTX, threshold=0.045)
    assert lo >= 0.045
    lo, up, *_ = triangles_entity_distance(T, pe, CTX, threshold=0.055)
    assert up < 0.055


def plate_top_distance(x: np.ndarray) -> np.ndarray:
    """Exact distance of points ``(m, 3)`` (plate frame) to the top face's
    material: the rectangle [-1, 1] x [-0.5, 0.5] at z = 0.1 minus the holes."""
    u, v, h = x[:, 0], x[:, 1], x[:, 2] - 0.1
    du = np.maximum(np.abs(u) - 1.0, 0.0)
    dv = np.maximum(np.abs(v) - 0.5, 0.0)
    planar = np.hypot(du, dv)
    for cx, cy, r in ((0.3, 0.0, 0.2), (-0.5, 0.1, 0.15)):
        rho = np.hypot(u - cx, v - cy)
        planar = np.where(rho < r, r - rho, planar)
    return np.hypot(h, planar)


@FAST
@given(st.integers(0, 2**32 - 1))
def test_plane_distance_bounds_against_brute_force(seed):
    """The closed-form bounds alone (threshold 0: nothing refined) for free
    triangles crossing the top face's plane or hovering over it."""
    pe = posed(PLATE, "zPlus", POSE)
    local = random_triangles(seed, 12, [0.0, 0.0, 0.1], 1.2, 0.1)
    T = POSE.apply(local.reshape(-1, 3)).reshape(-1, 3, 3)
    free = ~triangles_entity(T, pe, CTX).colliding
    g = np.linspace(0.0, 1.0, 41)
    a, b = np.meshgrid(g, g)
    keep = a + b <= 1.0
    for t, tl in zip(T[free], local[free], strict=True):
        lo, up, pa, pb, _ = triangles_entity_distance(t[None], pe, CTX, threshold=0.0)
        S = tl[0] + a[keep, None] * (tl[1] - tl[0]) + b[keep, None] * (tl[2] - tl[0])
        brute = plate_top_distance(S).min()
        assert lo <= brute + 1e-12
        if np.isfinite(up):
            assert up >= brute - 0.02 * np.ptp(tl, axis=0).max()
            assert np.isclose(np.linalg.norm(pa - pb), up)


def test_capsule_cap_distance():
    """Triangles above a capsule's top cap: the distance is the sphere's;
    beside the cap's rim plane the whole sphere's is only a lower bound."""
    solid = capsule_solid("capsule", 0.3, 0.6)
    pe = posed(solid, "top")                       # centre (0, 0, 0.3), radius 0.3
    T = np.array([[[-0.1, -0.1, 0.8], [0.1, -0.1, 0.8], [0.0, 0.1, 0.8]]])
    lo, up, pa, pb, i = triangles_entity_distance(T, pe, CTX)
    assert np.isclose(lo, 0.2) and np.isclose(up, 0.2) and i == 0
    assert np.allclose(pa, [0.0, 0.0, 0.8]) and np.allclose(pb, [0.0, 0.0, 0.6])
    # a triangle beside the side, below the rim plane: the cap's nearest
    # point is on its rim (z = 0.3), not where the whole sphere's is
    T = np.array([[[0.5, -0.05, 0.0], [0.5, 0.05, 0.0], [0.5, 0.0, 0.1]]])
    lo, up, pa, pb, _ = triangles_entity_distance(T, pe, CTX)
    exact = np.hypot(0.2, 0.2)                      # vertex (0.5, 0, 0.1) to the rim
    assert lo <= exact + 1e-9 <= up + 2e-9
    assert up - lo <= 1e-3
    assert np.isclose(np.linalg.norm(pa - pb), up)
    assert np.allclose(pb, [0.3, 0.0, 0.3], atol=1e-3)


# ---------------------------------------------------------------------------
# the triangle kernels against sampling
# ---------------------------------------------------------------------------
def samples(T: np.ndarray, m: int = 81) -> np.ndarray:
    """Points ``(n, s, 3)`` of triangles on a barycentric grid."""
    g = np.linspace(0.0, 1.0, m)
    a, b = np.meshgrid(g, g)
    keep = a + b <= 1.0
    a, b = a[keep], b[keep]
    return (T[:, None, 0] + a[None, :, None] * (T[:, None, 1] - T[:, None, 0])
            + b[None, :, None] * (T[:, None, 2] - T[:, None, 0]))


@FAST
@given(st.integers(0, 2**32 - 1))
def test_closest_points_and_axis_ranges_against_sampling(seed):
    rng = np.random.default_rng(seed)
    T = rng.normal(0.0, 1.0, (30, 3, 3))
    p = rng.normal(0.0, 1.0, (30, 3))
    S = samples(T)
    q = closest_on_triangles(T, p)
    d = np.linalg.norm(q - p, axis=1)
    brute = np.linalg.norm(S - p[:, None], axis=2).min(axis=1)
    assert (d <= brute + 1e-12).all()
    assert (off_triangle(T, q) < 1e-9).all()
    # the distance to the z axis over the triangles clipped to a slab
    z0, z1 = -0.3, 0.5
    dmin, dmax, pmin, pmax = axis_range(T, z0, z1)
    rho = np.hypot(S[..., 0], S[..., 1])
    inside = (S[..., 2] >= z0) & (S[..., 2] <= z1)
    lo = np.where(inside, rho, np.inf).min(axis=1)
    hi = np.where(inside, rho, -np.inf).max(axis=1)
    has = inside.any(axis=1)
    assert (dmin[has] <= lo[has] + 1e-12).all() and (dmax[has] >= hi[has] - 1e-12).all()
    assert np.allclose(np.hypot(pmin[has, 0], pmin[has, 1]), dmin[has])
    assert np.allclose(np.hypot(pmax[has, 0], pmax[has, 1]), dmax[has])
    # the attaining points lie in the clipped triangles
    for x in (pmin[has], pmax[has]):
        assert (off_triangle(T[has], x) < 1e-9).all()
        assert ((x[:, 2] >= z0 - 1e-12) & (x[:, 2] <= z1 + 1e-12)).all()
    # sampling is within its resolution of the exact range
    step = np.linalg.norm(T - T[:, [1, 2, 0]], axis=2).max(axis=1) / 80
    assert (lo[has] - dmin[has] <= 4 * step[has]).all()
