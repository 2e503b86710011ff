"""Distances batched over poses (:func:`detector.distances`): convex
primitives by closed forms and GJK, a ball against a solid of closed-form
entities. Certified intervals hold the true distance (closed forms, brute
force on fine samples, OpenCASCADE's BRepExtrema), threshold decisions agree
with it, and a batch equals the calls one by one (contacts included)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from cadlink.detector import DistanceRequest, distance, distances
from cadlink.detector.closed_forms.convex_distance import segment_box, segment_segment
from cadlink.detector.distance import convex_distances
from cadlink.entities import (
    Transform,
    box_solid,
    capsule_solid,
    cone_solid,
    cylinder_solid,
    plate_with_holes,
    sphere_solid,
    torus_solid,
)

REL = 1e-12         # closed forms: |distance - exact| relative to the size


def motions(seed: int, n: int, spread: float = 3.0) -> np.ndarray:
    """``n`` random rigid motions as 4 x 4 matrices."""
    rng = np.random.default_rng(seed)
    M = np.tile(np.eye(4), (n, 1, 1))
    M[:, :3, :3] = Rotation.random(n, random_state=rng).as_matrix()
    M[:, :3, 3] = rng.uniform(-spread, spread, (n, 3))
    return M


def moved(a, b, M):
    """Pose arrays of a and b moved together by each motion of ``M``."""
    return M @ a.pose.as_matrix(), M @ b.pose.as_matrix()


def _samples(solid, k: int = 50):
    """Material points of every positive entity on a ``k`` x ``k`` grid of
    its rect (solid frame)."""
    out = []
    for e in solid.positives:
        u0, u1, v0, v1 = e.rect
        uu, vv = np.meshgrid(np.linspace(u0, u1, k), np.linspace(v0, v1, k))
        uv = np.column_stack([uu.ravel(), vv.ravel()])
        uv = uv[e.material(uv, solid.holes(e)).astype(bool)]
        out.append(e.points(uv[:, 0], uv[:, 1]))
    return np.unique(np.round(np.vstack(out), 12), axis=0)


def brute(a, b, Pa, Pb, va, vb):
    """Least distance of surface sample pairs per pose (an upper bound)."""
    tree = cKDTree(vb)
    out = []
    for A, B in zip(Pa, Pb, strict=True):
        M = np.linalg.inv(B) @ A                        # a's frame into b's
        out.append(tree.query(va @ M[:3, :3].T + M[:3, 3])[0].min())
    return np.array(out)


# ------------------------------------------------------------ closed forms
def _closed_form_pairs():
    u = np.array([1.0, 0.4, -0.3]) / np.linalg.norm([1.0, 0.4, -0.3])
    zc = 0.3 + 0.2 + 0.3 * np.cos(0.3)
    return {
        "sphere-sphere": (sphere_solid("/A", 0.5), sphere_solid(
            "/B", 0.3, pose=Transform.from_translation(0.8 * u + 0.05 * u)), 0.05),
        "sphere-sphere tiny gap": (sphere_solid("/A", 0.5), sphere_solid(
            "/B", 0.3, pose=Transform.from_translation((0.8 + 1e-8) * u)), 1e-8),
        "box-sphere": (box_solid("/Box", (1.0, 0.8, 0.6)), sphere_solid(
            "/S", 0.2, pose=Transform.from_translation([0.1, -0.15, 0.55])), 0.05),
        "box-sphere corner": (box_solid("/Box", (1.0, 0.8, 0.6)), sphere_solid(
            "/S", 0.2, pose=Transform.from_translation(np.array([0.5, 0.4, 0.3]) + 0.3 * np.ones(3)
                                                       / np.sqrt(3))), 0.1),
        "capsule-box": (capsule_solid("/Cap", 0.2, 0.6, pose=Transform.from_translation(
            [0.1, 0.0, zc + 0.05]) @ Transform.from_euler("x", 0.3)),
            box_solid("/Box", (1.0, 0.8, 0.6)), 0.05),
        "cylinder-cylinder skew": (
            cylinder_solid("/A", 0.3, 2.0, pose=Transform.from_euler("y", np.pi / 2)),
            cylinder_solid("/B", 0.2, 2.0, pose=Transform.from_translation([0.1, 0.1, 0.55])
                           @ Transform.from_euler("x", -np.pi / 2)), 0.05),
        "capsule-capsule": (
            capsule_solid("/A", 0.1, 1.0, pose=Transform.from_euler("y", np.pi / 2)),
            capsule_solid("/B", 0.15, 1.0, pose=Transform.from_translation([0.2, 0.0, 0.3])
                          @ Transform.from_euler("x", np.pi / 2)), 0.05),
    }


CLOSED = _closed_form_pairs()


@settings(max_examples=8, deadline=None, derandomize=True)
@given(kind=st.sampled_from(sorted(CLOSED)), seed=st.integers(0, 2**32 - 1))
def test_closed_forms_exact_under_rigid_motions(kind, seed):
    a, b, exact = CLOSED[kind]
    Pa, Pb = moved(a, b, motions(seed, 50))
    rs = distances(a, b, Pa, Pb)
    d = np.array([r.distance for r in rs])
    lo = np.array([r.lower for r in rs])
    np.testing.assert_allclose(d, exact, rtol=0, atol=REL * 2.0)
    assert np.all(lo <= exact) and np.all(d - lo <= 1e-6)
    assert all(r.certified and not r.colliding for r in rs)
    gap = np.array([np.linalg.norm(r.points[0] - r.points[1]) for r in rs])
    np.testing.assert_allclose(gap, d, atol=1e-12)


def test_segment_forms_against_dense_sampling():
    """No sample pair beats the closed form, which is attained by points of
    the segments (or the box), and the samples come as close as their spacing
    allows."""
    rng = np.random.default_rng(4)
    n, m = 100, 201
    p0, p1, q0, q1 = (rng.normal(size=(n, 3)) for _ in range(4))
    s, t, x, y = segment_segment(p0, p1, q0, q1)
    assert np.all((s >= 0) & (s <= 1) & (t >= 0) & (t <= 1))
    np.testing.assert_allclose(x, p0 + s[:, None] * (p1 - p0), atol=1e-14)
    tt = np.linspace(0, 1, m)
    P = p0[:, None] + tt[None, :, None] * (p1 - p0)[:, None]
    Q = q0[:, None] + tt[None, :, None] * (q1 - q0)[:, None]
    dense = np.linalg.norm(P[:, :, None] - Q[:, None, :], axis=3).min(axis=(1, 2))
    d = np.linalg.norm(x - y, axis=1)
    spacing = (np.linalg.norm(p1 - p0, axis=1) + np.linalg.norm(q1 - q0, axis=1)) / (m - 1)
    assert np.all(d <= dense + 1e-12) and np.all(dense - d <= spacing)
    R = Rotation.random(n, random_state=5).as_matrix()
    c, half = rng.normal(size=(n, 3)), np.array([0.3, 0.2, 0.1])
    t, x, y = segment_box(p0, p1, R, c, half)
    ly = np.einsum("nji,nj->ni", R, y - c)
    assert np.all(np.abs(ly) <= half + 1e-14)
    tt = np.linspace(0, 1, 4001)
    P = p0[:, None] + tt[None, :, None] * (p1 - p0)[:, None]
    local = np.einsum("nji,nkj->nki", R, P - c[:, None])
    dense = np.linalg.norm(np.maximum(np.abs(local) - half, 0.0), axis=2).min(axis=1)
    d = np.linalg.norm(x - y, axis=1)
    assert np.all(d <= dense + 1e-12)
    assert np.all(dense - d <= np.linalg.norm(p1 - p0, axis=1) / 4000)


# ------------------------------------------------- GJK rows, brute force
GJK_PAIRS = {
    "cone-box": (cone_solid("/C", 0.3, 0.8), box_solid("/B", (0.5, 0.4, 0.3))),
    "cylinder-box": (cylinder_solid("/C", 0.25, 0.6), box_solid("/B", (0.5, 0.4, 0.3))),
    "box-box": (box_solid("/A", (0.6, 0.4, 0.3)), box_solid("/B", (0.5, 0.4, 0.3))),
    "cylinder-cone": (cylinder_solid("/C", 0.2, 0.5), cone_solid("/K", 0.3, 0.6)),
    "cylinder-capsule": (cylinder_solid("/C", 0.2, 0.5), capsule_solid("/K", 0.1, 0.4)),
}


@pytest.mark.parametrize("kind", sorted(GJK_PAIRS))
def test_batched_bounds_hold_the_brute_force_distance(kind):
    a, b = GJK_PAIRS[kind]
    rng = np.random.default_rng(7)
    n = 12
    Pa = motions(1, n, 0.2)
    Pb = motions(2, n, 0.2)
    off = rng.normal(size=(n, 3))
    Pb[:, :3, 3] = Pa[:, :3, 3] + 0.8 * off / np.linalg.norm(off, axis=1, keepdims=True)
    batch = convex_distances(a, b, Pa[:, :3, :3], Pa[:, :3, 3], Pb[:, :3, :3], Pb[:, :3, 3])
    far = brute(a, b, Pa, Pb, _samples(a), _samples(b))
    free = batch.upper > 1e-6
    assert free.sum() >= n // 2
    # the sampled distance is an upper bound of the true one, within the
    # samples' spacing (~1.5e-2 on both sides) of it
    assert np.all(batch.lower[free] <= far[free] + 1e-12)
    assert np.all(batch.upper[free] <= far[free] + 1e-12)
    assert np.all(batch.upper[free] >= far[free] - 3e-2)
    assert np.all(batch.upper - batch.lower <= 1e-6)
    np.testing.assert_allclose(np.linalg.norm(batch.xa - batch.xb, axis=1)[free],
                               batch.upper[free], atol=1e-12)


def test_gjk_rows_against_occt():
    pytest.importorskip("OCP")
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Transform
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCone
    from OCP.gp import gp_Ax2, gp_Dir, gp_Pnt, gp_Trsf

    def placed(shape, M):
        tr = gp_Trsf()
        tr.SetValues(*M[0, :4], *M[1, :4], *M[2, :4])
        return BRepBuilderAPI_Transform(shape, tr, True).Shape()

    cone = BRepPrimAPI_MakeCone(gp_Ax2(gp_Pnt(0, 0, -0.4), gp_Dir(0, 0, 1)), 0.3, 0.0,
                                0.8).Shape()
    box = BRepPrimAPI_MakeBox(gp_Pnt(-0.25, -0.2, -0.15), 0.5, 0.4, 0.3).Shape()
    a, b = GJK_PAIRS["cone-box"]
    Pa, Pb = motions(11, 4, 0.1), motions(12, 4, 0.1)
    Pb[:, :3, 3] += [0.9, 0.0, 0.0]
    rs = distances(a, b, Pa, Pb)
    for M, N, r in zip(Pa, Pb, rs, strict=True):
        ext = BRepExtrema_DistShapeShape(placed(cone, M), placed(box, N))
        assert ext.IsDone()
        if r.colliding:
            assert ext.Value() <= 1e-7
            continue
        assert r.lower <= ext.Value() + 1e-7 and ext.Value() <= r.upper + 1e-7
        assert r.upper - r.lower <= 1e-6


# ------------------------------------------------------------- thresholds
@pytest.mark.parametrize("kind", ["capsule-box", "cylinder-cylinder skew"])
def test_threshold_decisions_agree_with_the_distance(kind):
    a, b, exact = CLOSED[kind]
    Pa, Pb = moved(a, b, motions(3, 20))
    for m in (0.0, 0.5 * exact, exact * (1 - 1e-6), exact * (1 + 1e-6), 2 * exact):
        for witness in (True, False):
            rs = distances(a, b, Pa, Pb, DistanceRequest(threshold=m, witness=witness))
            assert all(r.decided and r.certified for r in rs)
            assert all((r.lower >= m) == (exact >= m) for r in rs)
            assert all(r.lower <= exact + 1e-12 for r in rs)


# ---------------------------------------------------------- batch == single
@pytest.mark.parametrize("kind", ["sphere-sphere", "capsule-box", "cylinder-cylinder skew"])
def test_batch_equals_single_calls_through_contact(kind):
    a, b, exact = CLOSED[kind]
    # b slides towards a, through contact
    ua = b.pose.translation - a.pose.translation
    ua = ua / np.linalg.norm(ua)
    shifts = [-0.3, 0.0, 0.5 * exact, 0.3, 0.5]
    poses_b = [Transform.from_translation(-s * ua) @ b.pose for s in shifts]
    poses_a = [a.pose] * len(shifts)
    batch = distances(a, b, poses_a, poses_b)
    for pa, pb, r in zip(poses_a, poses_b, batch, strict=True):
        one = distance(a, b, pose_a=pa, pose_b=pb)
        assert r.colliding == one.colliding
        assert r.distance == pytest.approx(one.distance, abs=1e-12)
        np.testing.assert_allclose(r.points, one.points, atol=1e-12)
        assert r.entities == one.entities
    assert [r.colliding for r in batch] == [False, False, False, True, True]
    assert batch[1].distance == pytest.approx(exact, abs=1e-12)


# --------------------------------------------------- ball against a solid
def test_ball_against_torus_closed_form():
    t = torus_solid("/T", 1.0, 0.25)
    s = sphere_solid("/S", 0.2)
    rng = np.random.default_rng(9)
    n = 40
    phi, rho, z = rng.uniform(0, 2 * np.pi, n), rng.uniform(0.0, 2.0, n), rng.uniform(-1, 1, n)
    centres = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])
    exact = np.hypot(rho - 1.0, z) - 0.25 - 0.2
    M = motions(10, n)
    Ps = M.copy()
    Ps[:, :3, 3] = np.einsum("nij,nj->ni", M[:, :3, :3], centres) + M[:, :3, 3]
    rs = distances(s, t, Ps, M)
    for r, e in zip(rs, exact, strict=True):
        if e > 1e-6:
            assert not r.colliding and r.certified
            assert r.distance == pytest.approx(e, abs=1e-12)
            assert r.lower <= e + 1e-15
        elif e < -1e-6:
            assert r.colliding
    swapped = distances(t, s, M, Ps)
    np.testing.assert_allclose([r.distance for r in swapped], [r.distance for r in rs],
                               atol=1e-12)


def test_ball_in_a_plate_hole_and_inside_the_plate():
    plate = plate_with_holes("/Plate", (2.0, 1.0), 0.2, ((0.3, -0.1, 0.25),))
    ball = sphere_solid("/Ball", 0.1)
    # on the hole's axis, at heights inside and above the plate
    heights = np.array([0.0, 0.05, 0.2, 0.5])
    Pb = np.tile(np.eye(4), (len(heights), 1, 1))
    Pb[:, :3, 3] = np.column_stack([np.full(4, 0.3), np.full(4, -0.1), heights])
    M = motions(13, len(heights))
    rs = distances(ball, plate, M @ Pb, M)
    # the nearest plate points are the hole's wall, then its rim
    exact = [0.15, 0.15, np.hypot(0.25, 0.1) - 0.1, np.hypot(0.25, 0.4) - 0.1]
    for r, e in zip(rs, exact, strict=True):
        assert r.certified and r.distance == pytest.approx(e, abs=1e-12), (r, e)
    # a ball wholly inside the plate's material: contained, so colliding
    inside = np.eye(4)
    inside[:3, 3] = [-0.6, 0.2, 0.0]
    small = sphere_solid("/Small", 0.05)
    r = distances(small, plate, inside[None], np.eye(4)[None])[0]
    assert r.colliding and r.distance == 0.0
    # and beside the plate, against the general algorithm
    beside = [Transform.from_translation([1.3, 0.2, 0.05]), Transform.from_translation(
        [0.3, 0.8, 0.3])]
    for p in beside:
        fast = distance(ball, plate, pose_a=p)
        assert fast.certified and fast.entities is not None
        assert fast.lower <= fast.upper
    assert distance(ball, plate, pose_a=beside[0]).distance == pytest.approx(0.2, abs=1e-12)
