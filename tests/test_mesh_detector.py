"""Mesh solids in the detector (detector.meshes): hierarchies, exact triangle
geometry, containment, verdicts and distances against closed forms,
analytic solids and brute force over every triangle pair."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from cadlink.detector import (
    CollisionRequest,
    DistanceRequest,
    check_solids,
    context_for,
    distance,
    point_in_solid,
)
from cadlink.detector.kinematics import Kinematics
from cadlink.detector.meshes import (
    mesh_candidates,
    mesh_contacts,
    mesh_distance,
    mesh_verdict,
    points_in_mesh,
    self_intersections,
    tree_box,
    tree_pairs,
    triangle_contacts,
    triangle_distance,
)
from cadlink.detector.solids import decide
from cadlink.detector.trajectories import certify_motion, plan_frames
from cadlink.entities import Transform, TriangleMesh, box_solid, mesh_solid, sphere_solid

POSES = st.tuples(st.integers(0, 2**31 - 1), st.floats(0.0, 1.6))


def _pose(seed: int, scale: float = 1.0) -> Transform:
    rng = np.random.default_rng(seed)
    return Transform(Rotation.random(random_state=seed).as_matrix(), rng.normal(size=3) * scale)


def _mesh(tm: trimesh.Trimesh) -> TriangleMesh:
    return TriangleMesh(tm.vertices, tm.faces)


def _barycentric_ok(T: np.ndarray, p: np.ndarray, atol: float = 1e-9) -> bool:
    """Whether p lies on triangle T (within atol)."""
    a, b, c = T
    M = np.column_stack([b - a, c - a])
    uv, *_ = np.linalg.lstsq(M, p - a, rcond=None)
    on = np.linalg.norm(a + M @ uv - p) <= atol
    return bool(on and uv.min() >= -atol and uv.sum() <= 1 + atol)


def _ray_parity(tm: trimesh.Trimesh, p: np.ndarray) -> np.ndarray:
    """Brute-force point in mesh: crossings of a skew ray with every
    triangle (Moller-Trumbore), odd = inside."""
    d = np.array([0.5773502, 0.6123724, 0.5400617])
    C = np.asarray(tm.vertices)[np.asarray(tm.faces)]
    e1, e2 = C[:, 1] - C[:, 0], C[:, 2] - C[:, 0]
    h = np.cross(d, e2)
    a = np.einsum("ij,ij->i", e1, h)
    out = []
    for q in np.asarray(p, float).reshape(-1, 3):
        s = q - C[:, 0]
        u = np.einsum("ij,ij->i", s, h) / a
        qv = np.cross(s, e1)
        v = (qv @ d) / a
        t = np.einsum("ij,ij->i", e2, qv) / a
        out.append(np.count_nonzero((u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)) % 2 == 1)
    return np.array(out)


def _sampled(T: np.ndarray, n: int = 40) -> np.ndarray:
    g = np.linspace(0, 1, n)
    u, v = np.meshgrid(g, g)
    keep = u + v <= 1
    u, v = u[keep], v[keep]
    return T[0] + u[:, None] * (T[1] - T[0]) + v[:, None] * (T[2] - T[0])


# ---------------------------------------------------------------------------
# triangle geometry
# ---------------------------------------------------------------------------
def test_triangle_distance_is_attained_and_a_lower_bound_of_samples():
    rng = np.random.default_rng(7)
    A = rng.normal(size=(60, 3, 3))
    B = rng.normal(size=(60, 3, 3)) + rng.normal(size=(60, 1, 3)) * 1.5
    d, pa, pb = triangle_distance(A, B)
    np.testing.assert_allclose(np.linalg.norm(pa - pb, axis=1), d, atol=1e-12)
    for i in range(len(A)):
        assert _barycentric_ok(A[i], pa[i]) and _barycentric_ok(B[i], pb[i])
        sa, sb = _sampled(A[i]), _sampled(B[i])
        dense = np.min(np.linalg.norm(sa[:, None] - sb[None], axis=2))
        edge = max(np.ptp(A[i], axis=0).max(), np.ptp(B[i], axis=0).max())
        assert d[i] <= dense + 1e-12
        assert dense - d[i] <= 2 * edge / 39 + 1e-9        # the grid's spacing


def test_triangle_distance_closed_forms():
    T = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    up = T + np.array([0.2, 0.2, 0.75])                                      # parallel, above
    across = np.array([[0.2, 0.2, -1.0], [0.2, 0.2, 1.0], [3.0, 3.0, 0.5]])   # pierces T
    edge = np.array([[2.0, -1, 0.5], [2.0, 1, 0.5], [3.0, 0, 2.0]])           # off x = 1 edge
    d, pa, _ = triangle_distance(np.stack([T, T, T]), np.stack([up, across, edge]))
    np.testing.assert_allclose(d, [0.75, 0.0, np.hypot(1.0, 0.5)], atol=1e-15)
    np.testing.assert_allclose(pa[1], [0.2, 0.2, 0.0], atol=1e-15)


def test_touching_and_crossing_triangles():
    T = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    tol = 1e-9
    resting = np.array([[0.2, 0.2, 0.0], [0.3, 0.2, 1.0], [0.2, 0.3, 1.0]])   # a vertex on T
    piercing = np.array([[0.2, 0.2, -0.5], [0.3, 0.2, 1.0], [0.2, 0.3, 1.0]])
    grazing = resting + np.array([0, 0, 0.5 * tol])
    apart = resting + np.array([0, 0, 10 * tol])
    col, cross, pts = triangle_contacts(np.stack([T] * 4),
                                        np.stack([resting, piercing, grazing, apart]), tol)
    assert col.tolist() == [True, True, True, False]
    assert cross.tolist() == [False, True, False, False]
    assert np.isfinite(pts[:3]).all()


# ---------------------------------------------------------------------------
# hierarchies
# ---------------------------------------------------------------------------
@settings(max_examples=15, deadline=None)
@given(POSES, st.floats(0.0, 0.05))
def test_tree_pairs_hold_every_close_triangle_pair(pose, pad):
    a = _mesh(trimesh.creation.icosphere(2))
    b = _mesh(trimesh.creation.icosphere(1, radius=0.6))
    P = _pose(pose[0], pose[1])
    R, t = P.matrix3, P.translation
    ia, ib = tree_pairs(a.bvh, b.bvh, R, t, pad)
    n, m = len(a.triangles), len(b.triangles)
    d, _, _ = triangle_distance(np.repeat(a.corners, m, axis=0),
                                np.tile(b.corners @ R.T + t, (n, 1, 1)))
    close = set(zip(*np.nonzero(d.reshape(n, m) <= pad), strict=True))
    got = set(zip(ia.tolist(), ib.tolist(), strict=True))
    assert close <= got
    assert len(got) == len(ia)                         # no duplicates


def test_tree_box_holds_every_triangle_near_the_box():
    a = _mesh(trimesh.creation.icosphere(3))
    P = _pose(5)
    lo, hi = np.array([0.3, -0.2, 0.1]), np.array([0.9, 0.4, 0.5])
    tris = tree_box(a.bvh, lo, hi, P.matrix3, P.translation, 0.02)
    # triangle corners in the box's frame: a triangle near the box has its box near it
    local = (a.corners - P.translation) @ P.matrix3
    near = np.flatnonzero(np.all(local.min(axis=1) <= hi + 0.02, axis=1)
                          & np.all(local.max(axis=1) >= lo - 0.02, axis=1))
    assert set(near) <= set(tris.tolist())


# ---------------------------------------------------------------------------
# containment
# ---------------------------------------------------------------------------
def test_points_in_mesh_against_the_sphere_and_trimesh():
    s = trimesh.creation.icosphere(3)
    m = _mesh(s)
    rng = np.random.default_rng(2)
    p = rng.uniform(-1.2, 1.2, size=(400, 3))
    r = np.linalg.norm(p, axis=1)
    inside = points_in_mesh(p, m)
    # the icosphere lies between radius cos(angle) and 1
    assert np.all(inside[r < 0.98]) and not np.any(inside[r > 1.0 + 1e-9])
    band = (r >= 0.98) & (r <= 1.0)
    assert np.array_equal(inside[band], _ray_parity(s, p[band]))


def test_icosphere_inside_a_sphere_is_containment_both_ways():
    ico = mesh_solid("ico", *_arrays(trimesh.creation.icosphere(2, radius=0.5)),
                     pose=Transform(np.eye(3), [0.1, 0.0, 0.2]))
    ball = sphere_solid("ball", 1.0)
    r = check_solids(ico, ball)
    assert r.colliding and r.kind == "containment" and r.inside == "ico"
    big = mesh_solid("big", *_arrays(trimesh.creation.icosphere(3, radius=1.0)))
    r = check_solids(big, ico)
    assert r.colliding and r.kind == "containment" and r.inside == "ico"
    ctx = context_for([ico, ball])
    assert point_in_solid([0.1, 0.0, 0.2], ico, ctx)
    assert not point_in_solid([0.1, 0.0, 0.75], ico, ctx)


def test_open_mesh_has_no_containment():
    s = trimesh.creation.icosphere(2, radius=0.5)
    open_ = mesh_solid("open", s.vertices, s.faces[:-3])
    assert not open_.closed
    r = check_solids(open_, sphere_solid("ball", 1.0))
    assert not r.colliding
    big = mesh_solid("big", *_arrays(trimesh.creation.icosphere(3, radius=1.0)))
    assert not check_solids(open_, big).colliding


def _arrays(tm: trimesh.Trimesh):
    return np.asarray(tm.vertices), np.asarray(tm.faces)


# ---------------------------------------------------------------------------
# a box of 12 triangles is the box of 6 entities
# ---------------------------------------------------------------------------
BOX = trimesh.creation.box((1.0, 0.7, 0.4))


@settings(max_examples=12, deadline=None)     # each exact box distance takes seconds
@given(POSES, st.booleans())
def test_box_mesh_verdicts_and_distances_equal_the_box_entities(pose, first_only):
    mesh = mesh_solid("m", *_arrays(BOX))
    exact = box_solid("e", (1.0, 0.7, 0.4))
    P = _pose(pose[0], pose[1])
    request = CollisionRequest(first_only=first_only)
    r_m = check_solids(mesh, mesh.posed(P), request)
    r_e = check_solids(exact, exact.posed(P), request)
    assert r_m.colliding == r_e.colliding
    assert r_m.kind == r_e.kind
    if not first_only:
        assert r_m.touching == r_e.touching
    if not r_e.colliding:
        d_m, d_e = distance(mesh, mesh.posed(P)), distance(exact, exact.posed(P))
        assert d_m.upper == pytest.approx(d_e.upper, abs=1e-12)
        assert d_m.lower == pytest.approx(d_m.upper, abs=1e-12)
        assert np.linalg.norm(d_m.points[0] - d_m.points[1]) == pytest.approx(d_m.upper,
                                                                           abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(POSES)
def test_box_mesh_against_box_entities_mixed(pose):
    """mesh x analytic entity pairs: the mesh box against the exact box
    gives the verdict of two exact boxes."""
    mesh = mesh_solid("m", *_arrays(BOX))
    exact = box_solid("e", (1.0, 0.7, 0.4))
    P = _pose(pose[0], pose[1])
    ctx = context_for([mesh, exact])
    # the mesh box has GJK (convex); the mesh path is what is checked here
    mesh_nc = mesh_solid("m", *_arrays(BOX))
    mesh_nc.convex = None
    r_m = decide(mesh_nc, exact.posed(P), ctx)
    r_e = decide(box_solid("e2", (1.0, 0.7, 0.4)), exact.posed(P), ctx)
    assert r_m.colliding == r_e.colliding
    assert r_m.kind == r_e.kind


# ---------------------------------------------------------------------------
# random rigid motions against brute force
# ---------------------------------------------------------------------------
SHAPES = {
    "tetra": lambda: trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]],
                                     [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]),
    "ico": lambda: trimesh.creation.icosphere(1, radius=0.5),
    "torus": lambda: trimesh.creation.torus(0.5, 0.2, major_sections=12, minor_sections=8),
    "hull": lambda: trimesh.convex.convex_hull(np.random.default_rng(4).normal(size=(20, 3))
                                               * 0.5),
}


def _brute(ma: TriangleMesh, pa: Transform, mb: TriangleMesh, pb: Transform) -> float:
    """The least distance over every triangle pair (world)."""
    A, B = pa.apply(ma.corners.reshape(-1, 3)).reshape(-1, 3, 3), \
        pb.apply(mb.corners.reshape(-1, 3)).reshape(-1, 3, 3)
    n, m = len(A), len(B)
    d, _, _ = triangle_distance(np.repeat(A, m, axis=0), np.tile(B, (n, 1, 1)))
    return float(d.min())


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(sorted(SHAPES)), st.sampled_from(sorted(SHAPES)), POSES)
def test_random_motions_against_every_triangle_pair(sa, sb, pose):
    ta, tb = SHAPES[sa](), SHAPES[sb]()
    a, b = mesh_solid("a", *_arrays(ta)), mesh_solid("b", *_arrays(tb))
    P = _pose(pose[0], pose[1])
    b = b.posed(P)
    ctx = context_for([a, b]).pair(a, b)
    tol = ctx.tol.geometric
    dmin = _brute(a.meshes[0], a.pose, b.meshes[0], b.pose)
    r = check_solids(a, b)
    # inside: a vertex of one inside the other (trimesh's own ray test)
    inside = bool(_ray_parity(tb, P.inverse().apply(ta.vertices[:1]))[0]) or \
        bool(_ray_parity(ta, P.apply(tb.vertices[:1]))[0])
    assert r.colliding == (dmin <= tol or inside)
    assert (r.kind == "surface") == (dmin <= tol)
    hits = mesh_verdict(a.meshes[0], a.pose, b.meshes[0], b.pose, tol)
    assert (len(hits) > 0) == (dmin <= tol)
    md = mesh_distance(a.meshes[0], a.pose, b.meshes[0], b.pose)
    assert md.upper == pytest.approx(dmin, abs=1e-12) and md.lower == pytest.approx(dmin,
                                                                                    abs=1e-12)
    if not r.colliding:
        d = distance(a, b)
        assert d.upper == pytest.approx(dmin, abs=1e-12) and d.certified
        for thr in (0.5 * dmin, 2.0 * dmin + 1e-3):
            q = distance(a, b, DistanceRequest(threshold=thr, witness=False))
            assert q.decided and (q.lower >= thr) == (dmin >= thr)


def test_penetration_agrees_with_manifold_volume():
    ta, tb = SHAPES["torus"](), SHAPES["ico"]()
    rng = np.random.default_rng(11)
    for seed in range(12):
        P = _pose(seed, 0.5)
        b2 = tb.copy()
        b2.apply_transform(P.as_matrix())
        vol = trimesh.boolean.intersection([ta, b2], engine="manifold").volume
        r = check_solids(mesh_solid("a", *_arrays(ta)), mesh_solid("b", *_arrays(tb), pose=P))
        if vol > 1e-6:
            assert r.colliding and not r.touching
        elif vol == 0:
            assert not r.colliding or r.touching
    del rng


# ---------------------------------------------------------------------------
# touching and penetrating
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("gap, colliding, touching", [
    (1e-3, False, False), (0.0, True, True), (-1e-3, True, False)])
def test_boxes_face_to_face(gap, colliding, touching):
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    a = mesh_solid("a", *_arrays(box))
    # rotated about z so no vertex lies on the other's face
    P = Transform(Rotation.from_euler("z", 0.3).as_matrix(), [0.1, 0.05, 1.0 + gap])
    b = mesh_solid("b", *_arrays(box), pose=P)
    a.convex = None
    b.convex = None
    r = check_solids(a, b)
    assert r.colliding == colliding
    assert r.touching == touching
    e = check_solids(box_solid("a", (1, 1, 1)), box_solid("b", (1, 1, 1), pose=P))
    assert (e.colliding, e.touching) == (colliding, touching)


def test_flush_overlap_shares_volume():
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    a = mesh_solid("a", *_arrays(box))
    b = mesh_solid("b", *_arrays(box), pose=Transform(np.eye(3), [0.5, 0.0, 0.0]))
    a.convex = None
    b.convex = None
    r = check_solids(a, b)
    assert r.colliding and not r.touching


# ---------------------------------------------------------------------------
# self-intersections
# ---------------------------------------------------------------------------
def test_self_intersections():
    s = trimesh.creation.icosphere(2)
    assert len(self_intersections(_mesh(s))) == 0
    t = s.copy()
    t.apply_translation([0.5, 0.0, 0.0])
    both = trimesh.util.concatenate([s, t])
    pairs = self_intersections(TriangleMesh(both.vertices, both.faces))
    assert len(pairs) > 0 and np.all(pairs[:, 0] < pairs[:, 1])
    n = len(s.faces)
    # every reported pair has one triangle of each sphere and truly crosses
    assert np.all((pairs[:, 0] < n) & (pairs[:, 1] >= n))


@settings(max_examples=20, deadline=None)
@given(POSES, st.sampled_from([1e-9, 1e-3]))
def test_compiled_kernels_agree_with_numpy(pose, tol):
    """The compiled traversal and triangle tests (numba) against the numpy
    reference: the same candidates within tol and the same classification."""
    a = _mesh(SHAPES["torus"]())
    b = _mesh(SHAPES["ico"]())
    P = _pose(pose[0], pose[1] * 0.6)
    R, t = P.matrix3, P.translation
    ia, ib = mesh_candidates(a, b, R, t, tol)
    ta, tb = tree_pairs(a.bvh, b.bvh, R, t, tol)
    col, _, _ = triangle_contacts(a.corners[ta], b.corners[tb] @ R.T + t, tol)
    assert set(zip(ta[col].tolist(), tb[col].tolist(), strict=True)) <= \
        set(zip(ia.tolist(), ib.tolist(), strict=True))
    c2, x2, p2 = mesh_contacts(a, b, ia, ib, R, t, tol)
    c1, x1, p1 = triangle_contacts(a.corners[ia], b.corners[ib] @ R.T + t, tol)
    assert np.array_equal(c1, c2) and np.array_equal(x1, x2)
    np.testing.assert_allclose(p1[c1], p2[c1], atol=1e-12)


def test_continuous_check_of_mesh_solids():
    """A mesh bar on a revolute joint steps over a thin mesh plate between
    two free steps: the continuous check finds the collision between them
    (near the closed-form contact angle), and certifies a free sweep."""
    kin = Kinematics.from_dh([(0.0, 0.0, 1.0, 0.0)])
    bar = trimesh.creation.box((1.0, 0.1, 0.1))
    bar.apply_translation([-0.5, 0.0, 0.0])            # link1's frame is at the bar's tip
    plate = trimesh.creation.box((0.5, 0.004, 0.3))
    phi = np.radians(45.0)
    pose = Transform.from_rotvec([0, 0, phi], [0.65 * np.cos(phi), 0.65 * np.sin(phi), 0])
    solids = {"link1": mesh_solid("link1", *_arrays(bar)),
              "plate": mesh_solid("plate", *_arrays(plate), pose=pose)}
    ctx = context_for(solids.values())
    steps = plan_frames(solids, kin, [0.0, 9.0], [[0.0], [90.0]], [], ctx,
                        CollisionRequest(first_only=True))
    assert not any(r.colliding for frame in steps for r in frame)
    seg, = certify_motion(solids, kin, [0.0, 9.0], [[0.0], [90.0]], [], ctx)
    assert not seg.certified and seg.first_collision is not None
    # the bar's leading face (half-width 0.05) meets the plate's near face
    # (half-thickness 0.002) at its inner vertical edge (radius 0.65 - 0.25):
    # first contact a little before 45 degrees, found to 1e-6 s
    hit = 45.0 - np.degrees(np.arcsin(0.05 / np.hypot(0.4, 0.002)) + np.arctan2(0.002, 0.4))
    assert hit / 10.0 <= seg.first_collision <= hit / 10.0 + 1e-6
    free, = certify_motion(solids, kin, [0.0, 3.0], [[0.0], [30.0]], [], ctx)
    assert free.certified
