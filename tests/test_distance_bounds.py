"""Certified lower bounds of general (non-convex) entity pairs: the lower
bound a margin query without witnesses returns (``witness=False``, the
continuous checker's query) never exceeds the true distance, checked
against OpenCASCADE (torus against a plate with a hole) and against dense
material samples and the exact query (a filleted tube of revolution, whose
extents the branch and bound measures last, against a drilled plate)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from cadlink.detector import DistanceRequest, distance, distances
from cadlink.entities import Solid, Transform, plate_with_holes, torus_solid
from cadlink.entities.analytic import Plane
from cadlink.entities.entity import Entity
from cadlink.entities.primitives import circle_loop
from cadlink.entities.regions import Region
from cadlink.entities.splines import Revolution

HOLE = (0.3, -0.1, 0.3)


def _filleted_tube(name: str, r: float = 0.15, h: float = 0.6, f: float = 0.04) -> Solid:
    """A closed tube: a revolution side whose profile rounds into the end
    discs by quarter circles of radius ``f`` (fillets), and the discs."""
    s = np.linspace(0.0, 1.0, 7)
    a = 0.5 * np.pi * s                                  # fillet angle 0 .. 90°
    bottom = np.column_stack([r - f + f * np.sin(a), -h / 2 + f - f * np.cos(a)])
    top = np.column_stack([r - f + f * np.cos(a), h / 2 - f + f * np.sin(a)])[1:]
    side = np.column_stack([np.full(3, r), np.linspace(-h / 2 + f, h / 2 - f, 5)[1:-1]])
    prof = np.vstack([bottom, side, top])
    v = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(prof, axis=0), axis=1))])
    ents = [Entity(Revolution(v, prof), name=f"{name}/side")]
    for z, up in ((h / 2, True), (-h / 2, False)):
        rot = Transform() if up else Transform.from_euler("x", np.pi)
        ents.append(Entity(Plane(), Region(loops=[circle_loop(r - f)]),
                           name=f"{name}/{'top' if up else 'bottom'}",
                           frame=Transform.from_translation([0, 0, z]) @ rot))
    return Solid(name, ents)


def _entity_points(solid: Solid, e, n: int = 160) -> np.ndarray:
    """Dense world points of one entity's material."""
    u0, u1, v0, v1 = e.rect
    g = (np.arange(n) + 0.5) / n
    uu, vv = np.meshgrid(u0 + g * (u1 - u0), v0 + g * (v1 - v0))
    uv = np.column_stack([uu.ravel(), vv.ravel()])
    uv = uv[e.material(uv, solid.holes(e)).astype(bool)]
    return solid.pose.apply(e.points(uv[:, 0], uv[:, 1]))


def _material_points(solid: Solid, n: int = 160) -> np.ndarray:
    """Dense world points of the solid's materials (an upper bound on any
    distance to them is the least over these)."""
    return np.vstack([_entity_points(solid, e, n) for e in solid.positives])


def _check_lowers(a: Solid, b: Solid, poses_a, poses_b, truth: np.ndarray) -> int:
    """Lower bounds of margin queries without witnesses at thresholds above
    and below the truth never exceed it; returns how many were decided."""
    decided = 0
    for t in (0.5, 4.0):
        res = distances(a, b, poses_a, poses_b, DistanceRequest(threshold=t * 0.05,
                                                                witness=False))
        for r, d in zip(res, truth, strict=True):
            assert not r.colliding
            assert r.lower <= d + 1e-9, (r.lower, d, t)
            decided += bool(r.lower >= t * 0.05)
    return decided


def test_torus_and_drilled_plate_against_opencascade():
    pytest.importorskip("OCP")
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Transform
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCylinder, BRepPrimAPI_MakeTorus
    from OCP.gp import gp_Ax2, gp_Dir, gp_Pnt, gp_Trsf

    def posed(shape, pose: Transform):
        M = pose.as_matrix()
        trsf = gp_Trsf()
        trsf.SetValues(*M[0], *M[1], *M[2])
        return BRepBuilderAPI_Transform(shape, trsf, True).Shape()

    x, y, rh = HOLE
    box = BRepPrimAPI_MakeBox(gp_Pnt(-1.0, -0.5, -0.1), 2.0, 1.0, 0.2).Shape()
    drill = BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(x, y, -1.0), gp_Dir(0, 0, 1)), rh,
                                     2.0).Shape()
    occ_plate = BRepAlgoAPI_Cut(box, drill).Shape()
    occ_torus = BRepPrimAPI_MakeTorus(0.2, 0.05).Shape()
    plate = plate_with_holes("/Plate", (2.0, 1.0), 0.2, (HOLE,))
    torus = torus_solid("/Torus", 0.2, 0.05)
    rng = np.random.default_rng(18)
    pa, pb, truth = [], [], []
    while len(truth) < 4:
        # the torus near the hole's wall, partly inside the hole, tilted
        c = np.array([x, y, 0.0]) + np.append(rng.uniform(-0.12, 0.12, 2), rng.uniform(-0.35, 0.35))
        tp = Transform(Rotation.random(random_state=rng), c)
        res = distance(plate, torus.posed(tp))
        if res.colliding:
            continue
        ext = BRepExtrema_DistShapeShape(occ_plate, posed(occ_torus, tp))
        assert ext.IsDone()
        d = ext.Value()
        assert res.lower <= d + 1e-9 and res.distance == pytest.approx(d, abs=1e-7)
        pa.append(Transform())
        pb.append(tp)
        truth.append(d)
    assert _check_lowers(plate, torus, pa, pb, np.array(truth)) > 0


def test_filleted_tube_and_drilled_plate_against_samples():
    tube = _filleted_tube("/Tube")
    plate = plate_with_holes("/Plate", (2.0, 1.0), 0.2, (HOLE,))
    plate_pts = cKDTree(_material_points(plate, 200))
    rng = np.random.default_rng(7)
    x, y, _ = HOLE
    pa, pb, upper = [], [], []
    while len(upper) < 4:
        # the tube's rounded end above the hole, tilted into it, or beside a wall
        c = np.array([x, y, 0.0]) + np.append(rng.uniform(-0.25, 0.25, 2), rng.uniform(0.35, 0.5))
        tp = Transform(Rotation.from_rotvec(rng.uniform(-0.6, 0.6, 3)), c)
        if distances(plate, tube, [Transform()], [tp],
                     DistanceRequest(threshold=0.01, witness=False))[0].colliding:
            continue
        # dense material samples: an upper bound on the true distance
        sampled = float(plate_pts.query(_material_points(tube.posed(tp), 100))[0].min())
        if not upper:
            # the exact query (a distance of two material points, certified)
            res = distance(plate, tube.posed(tp), DistanceRequest(rel=1e-4))
            assert res.lower <= res.distance <= sampled + 1e-12
            sampled = res.distance
        pa.append(Transform())
        pb.append(tp)
        upper.append(sampled)
    _check_lowers(plate, tube, pa, pb, np.array(upper))


@pytest.mark.parametrize("offset, tilt", [(0.0499, 0.0), (0.02, 0.02)])
def test_pin_in_a_bore_is_bounded_by_sampling_its_core(offset, tilt):
    """A pin through a plate's hole, 0.05 - offset from its wall: the
    subdivision's boxes overlap across the thin gap; the pin's axis sampled
    against the wall's and the plate's closed-form point distances bounds
    it. The bounds never exceed the truth (the closed form for a parallel
    pin; dense samples when tilted) and prove thresholds below it."""
    from cadlink.detector.closed_forms.ball_distance import sampled_gap
    from cadlink.detector.core import PosedEntity
    from cadlink.entities import cylinder_solid

    plate = plate_with_holes("/plate", holes=[(HOLE[0], HOLE[1], 0.2)])
    pose = Transform.from_rotvec([tilt, 0.0, 0.0], [HOLE[0] + offset, HOLE[1], 0.0])
    pin = cylinder_solid("/pin", 0.15, 0.8, pose=pose)
    truth = 0.05 - offset if tilt == 0.0 else float(
        cKDTree(_material_points(plate, 120)).query(_material_points(pin, 120))[0].min())
    for e in plate.positives:
        pe = _entity_points(plate, e, 120)
        for f in pin.positives:
            g = sampled_gap(PosedEntity(e, plate.pose, plate.holes(e)),
                            PosedEntity(f, pin.pose, pin.holes(f)), 0.5 * truth)
            if len(pe):       # at most the pair's distance: its samples' least
                assert g <= cKDTree(pe).query(_entity_points(pin, f, 120))[0].min() + 1e-12
    r = distance(plate, pin, DistanceRequest(threshold=0.5 * truth, witness=False))
    assert not r.colliding and 0.5 * truth <= r.lower <= truth + 1e-12


def test_bundled_flange_over_the_bore_is_bounded():
    """The bundled program's flange (Link6) 0.5 mm from the lower shoe's
    bore at t = 4 s: the subdivision alone bounds the pair by 0 (its boxes
    overlap across the gap); the flange's rim axis and top disc sampled
    against the bore wall's and the shoe top's closed-form point distances
    prove it apart, never beyond the witnesses' distance."""
    from cadlink import load_program, load_scene, sample_path
    from cadlink.detector.closed_forms.ball_distance import sampled_gap
    from cadlink.detector.core import PosedEntity
    from cadlink.detector.trajectories import step_pose

    prog = load_program(load_scene(sample_path("robot_cell.usda")), sample_path("robot_cell.csv"))
    solids = {s.path: s.solid for s in prog.scene.solids}
    world = prog.kinematics.fk(prog.values[2:3])["/World/Robot/Link6"][0]
    shoe = solids["/World/DieSet/LowerShoe"]
    flange = solids["/World/Robot/Link6"].posed(step_pose(world))
    exact = distance(shoe, flange)
    assert not exact.colliding and abs(exact.upper - 5e-4) < 1e-6
    r = distance(shoe, flange, DistanceRequest(threshold=0.9 * exact.upper, witness=False))
    assert 0.9 * exact.upper <= r.lower <= exact.upper
    for e in shoe.positives:
        pe = _entity_points(shoe, e, 120)
        for f in flange.positives:
            g = sampled_gap(PosedEntity(e, shoe.pose, shoe.holes(e)),
                            PosedEntity(f, flange.pose, flange.holes(f)), 0.9 * exact.upper)
            if g > 0 and len(pe):
                assert g <= cKDTree(pe).query(_entity_points(flange, f, 120))[0].min() + 1e-12


def test_a_hopeless_sampling_order_stops_at_once():
    """A bore wall's axis against a disc inside the bore: every axis point
    lies nearer the disc than the wall's radius, so no bound of that order
    can pass 0 (its ceiling) and it must stop at its first level instead of
    refining to the finest cells; the other order (the disc's rect against
    the wall) still proves the gap, never beyond it."""
    from cadlink.detector.closed_forms.ball_distance import sampled_gap
    from cadlink.detector.closed_forms.point_bounds import order_bound
    from cadlink.detector.core import PosedEntity
    from cadlink.entities import cylinder_solid

    plate = plate_with_holes("/plate", holes=[(HOLE[0], HOLE[1], 0.2)])
    wall = next(e for e in plate.positives if e.surface.kind == "cylinder")
    pin = cylinder_solid("/pin", 0.15, 0.02, pose=Transform.from_translation([HOLE[0], HOLE[1], 0]))
    disc = next(e for e in pin.positives if e.surface.kind == "plane")
    pw = PosedEntity(wall, plate.pose, plate.holes(wall))
    pd = PosedEntity(disc, pin.pose, pin.holes(disc))
    bound, settled, levels = order_bound(pw, pd, 0.04, 0.0, True)
    assert (bound, settled, levels) == (-np.inf, False, 1)
    # the disc's rect against the wall refines until it proves the gap
    assert order_bound(pd, pw, 0.04, 0.0, True)[2] > 1
    g = sampled_gap(pw, pd, 0.04)
    assert 0.04 <= g <= 0.05 + 1e-12


def test_threshold_bounds_are_as_wide_as_proven():
    """A threshold query's lower bound is what the search proved, not cut
    at the threshold (the continuous checker's steps grow with it): at
    least the threshold for a pair proven beyond it, never above the true
    distance (the pin's closed form)."""
    from cadlink.entities import cylinder_solid

    plate = plate_with_holes("/plate", holes=[(HOLE[0], HOLE[1], 0.2)])
    pin = cylinder_solid("/pin", 0.15, 0.8,
                         pose=Transform.from_translation([HOLE[0] + 0.03, HOLE[1], 0.0]))
    for t in (0.001, 0.01, 0.019):
        r = distance(plate, pin, DistanceRequest(threshold=t, witness=False))
        assert not r.colliding and t <= r.lower <= 0.02 + 1e-12
    # aimed at 0.001, the bound proved more (its first level's cells)
    assert distance(plate, pin, DistanceRequest(threshold=0.001, witness=False)).lower > 0.002


@pytest.mark.parametrize("tilt, lift", [(0.0, 0.0), (0.05, 0.01), (0.3, -0.02)])
def test_two_planes_are_bounded_on_their_boundaries(tilt, lift):
    """A thin disc in a plate's hole, coplanar or tilted and lifted: two
    planes' disjoint materials are nearest at a boundary point of one, so
    their boundary pieces sampled against the other plane bound the pair —
    the exact gap ``R - r`` when coplanar and centred, at most the dense
    samples' least distance when tilted, and within a tenth of it."""
    from cadlink.detector.closed_forms.ball_distance import sampled_gap
    from cadlink.detector.core import PosedEntity
    from cadlink.entities import cylinder_solid

    plate = plate_with_holes("/plate", holes=[(HOLE[0], HOLE[1], 0.2)])
    top = next(e for e in plate.positives if e.name.endswith("zPlus"))
    z = top.frame.translation[2]
    pose = Transform.from_rotvec([tilt, 0.0, 0.0], [HOLE[0] + 0.01, HOLE[1], z + lift])
    disc_solid = cylinder_solid("/disc", 0.15, 0.001, pose=pose)
    disc = max((e for e in disc_solid.positives if e.surface.kind == "plane"),
               key=lambda e: disc_solid.pose.apply(e.frame.translation)[2])
    pa = PosedEntity(top, plate.pose, plate.holes(top))
    pb = PosedEntity(disc, disc_solid.pose, disc_solid.holes(disc))
    truth = float(cKDTree(_entity_points(plate, top, 400)).query(
        _entity_points(disc_solid, disc, 120))[0].min())
    if tilt == 0.0 and lift == 0.0:
        truth = 0.2 - 0.15 - 0.01          # the hole's and the disc's rims, coplanar
    for aim in (0.5 * truth, 0.9 * truth, 2.0 * truth):
        g = sampled_gap(pa, pb, aim)
        assert g <= truth + 1e-12
        assert g >= min(aim, 0.9 * truth)


def test_revolution_point_bounds_hold_and_are_tight():
    """A whole-turn surface of revolution's point distances as bounds (its
    profile's chords less their certified deviation): never above the
    surface's dense samples' least distance, within their spacing of it;
    exact for a straight profile (a cylinder, radial offset and axial
    excess)."""
    from cadlink.detector.closed_forms.ball_distance import point_entity_distance
    from cadlink.detector.core import PosedEntity

    tube = _filleted_tube("/tube")
    side = next(e for e in tube.positives if e.surface.kind == "revolution")
    pe = PosedEntity(side, Transform(), ())
    rng = np.random.default_rng(7)
    p = rng.uniform(-0.4, 0.4, (300, 3))
    lb = point_entity_distance(pe, p, witness=False)[0]
    u0, u1, v0, v1 = side.rect
    uu, vv = np.meshgrid(np.linspace(u0, u1, 1441), np.linspace(v0, v1, 801))
    pts = side.points(uu.ravel(), vv.ravel())
    near = cKDTree(pts).query(p)[0]
    spacing = max(np.abs(np.diff(pts.reshape(801, 1441, 3), axis=0)).max(),
                  np.abs(np.diff(pts.reshape(801, 1441, 3), axis=1)).max())
    assert np.all(lb <= near + 1e-12)
    assert np.all(lb >= near - spacing)
    assert point_entity_distance(pe, p) is None         # no witnesses for it

    straight = Entity(Revolution([0.0, 0.5, 1.0], [[0.1, -0.5], [0.1, 0.0], [0.1, 0.5]]),
                      name="/straight")
    q = np.column_stack([rng.uniform(-1, 1, (200, 2)), rng.uniform(-1, 1, 200)])
    rho = np.hypot(q[:, 0], q[:, 1])
    exact = np.hypot(rho - 0.1, np.maximum(np.abs(q[:, 2]) - 0.5, 0.0))
    got = point_entity_distance(PosedEntity(straight, Transform(), ()), q, witness=False)[0]
    assert np.allclose(got, exact, atol=1e-12)


@settings(max_examples=8, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_face_pairs_of_two_boxes_apart_are_bounded(seed):
    """Two boxes at random rigid poses, apart: every pair of their faces
    (planes with range sides, disjoint) is bounded by its boundary pieces
    at most the least distance of the faces' dense samples, and, aimed
    beyond it, within its sampling of it."""
    from cadlink.detector.closed_forms.ball_distance import sampled_gap
    from cadlink.detector.core import PosedEntity
    from cadlink.entities import box_solid

    rng = np.random.default_rng(seed)
    a = box_solid("/a", rng.uniform(0.1, 0.5, 3),
                  pose=Transform.from_rotvec(Rotation.random(random_state=rng).as_rotvec()))
    b = box_solid("/b", rng.uniform(0.1, 0.5, 3),
                  pose=Transform.from_rotvec(Rotation.random(random_state=rng).as_rotvec(),
                                             rng.normal(size=3) * 0.2 + [0.8, 0.0, 0.0]))
    if distance(a, b).colliding:
        return
    for e in a.positives:
        pa = _entity_points(a, e, 40)
        for f in b.positives:
            near = float(cKDTree(pa).query(_entity_points(b, f, 40))[0].min())
            g = sampled_gap(PosedEntity(e, a.pose, a.holes(e)),
                            PosedEntity(f, b.pose, b.holes(f)), 2.0 * near)
            assert 0.0 < g <= near + 1e-12
            assert g >= 0.98 * near - 0.02          # the samples' spacing (1/40 of 0.5) apart


@settings(max_examples=6, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_compiled_point_distances_match_the_closed_forms(seed):
    """The compiled point distances of the sampled bounds (planes trimmed
    by lines and arcs with their holes, cylinders, tori, spheres) equal the
    numpy closed forms with witnesses, points near and far, on the planes
    and across their holes' and outlines' edges."""
    from cadlink import load_scene, sample_path
    from cadlink.detector.closed_forms.ball_distance import point_entity_distance
    from cadlink.detector.core import PosedEntity
    from cadlink.entities import sphere_solid

    rng = np.random.default_rng(seed)
    shoe = next(s.solid for s in load_scene(sample_path("robot_cell.usda")).solids
                if s.path == "/World/DieSet/LowerShoe")
    solids = [shoe, plate_with_holes("/plate", holes=[(HOLE[0], HOLE[1], 0.2), (-0.5, 0.2, 0.1)]),
              torus_solid("/torus", 0.4, 0.1), sphere_solid("/ball", 0.3)]
    checked = 0
    for s in solids:
        for e in s.positives:
            pe = PosedEntity(e, Transform(), s.holes(e))
            got = point_entity_distance(pe, np.zeros((1, 3)), witness=False)
            if got is None or e.surface.kind == "revolution":
                continue
            u0, u1, v0, v1 = (np.clip(x, -2.0, 2.0) for x in e.rect)
            uv = np.column_stack([rng.uniform(u0 - 0.1, u1 + 0.1, 400),
                                  rng.uniform(v0 - 0.1, v1 + 0.1, 400)])
            w = rng.normal(size=(400, 3)) * rng.choice([1e-4, 0.05, 0.5], size=(400, 1))
            w[:100] = 0.0                                   # on the surface itself
            p = e.points(uv[:, 0], uv[:, 1]) + w
            exact = point_entity_distance(pe, p)[0]
            lower = point_entity_distance(pe, p, witness=False)[0]
            np.testing.assert_allclose(lower, exact, rtol=0, atol=1e-12)
            checked += 1
    assert checked >= 10


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_a_trimmed_torus_is_bounded_by_its_core_circle(seed):
    """A fillet (a quarter of a torus's tube, no closed form of its own)
    against a ball: every torus point lies within the minor radius of the
    core circle, so the circle's cells against the ball's closed form bound
    the pair — never above the fillet's sampled distance, and up to the aim
    of the whole torus's distance (the order's ceiling)."""
    from cadlink.detector.closed_forms.ball_distance import sampled_gap
    from cadlink.detector.core import PosedEntity
    from cadlink.entities import Entity, Torus, sphere_solid

    rng = np.random.default_rng(seed)
    R, r, rb = 0.4, 0.1, 0.15
    fillet = Entity(Torus(R, r), Region(u_range=(0.0, 0.5 * np.pi)), name="/fillet")
    pose = Transform(Rotation.random(random_state=seed).as_matrix(), rng.normal(size=3) * 0.2)
    c = pose.apply(np.array([R, 0.0, 0.0]))
    direction = rng.normal(size=3)
    c = c + direction / np.linalg.norm(direction) * rng.uniform(r + rb + 0.01, r + rb + 0.4)
    ball = sphere_solid("/ball", rb, pose=Transform.from_translation(c))
    # the whole torus's distance (closed form) and the fillet's (dense samples)
    x = pose.inverse().apply(c)
    q = R * np.array([*x[:2], 0.0]) / np.hypot(*x[:2])
    whole = np.linalg.norm(x - q) - r - rb
    uu, vv = np.meshgrid(np.linspace(0.0, 0.5 * np.pi, 200), np.linspace(0.0, 2 * np.pi, 800))
    pts = pose.apply(fillet.points(uu.ravel(), vv.ravel()))
    part = np.linalg.norm(pts - c, axis=1).min() - rb
    for aim in (0.5 * whole, 2.0 * whole):
        g = sampled_gap(PosedEntity(fillet, pose, ()),
                        PosedEntity(ball.positives[0], ball.pose, ()), aim)
        assert g <= max(part, 0.0) + 1e-12          # 0 where the ball meets the tube
        if whole > 0:
            assert g >= min(aim, 0.98 * whole) - 1e-12


def test_threshold_bounds_of_a_solid_inside_another_are_contact():
    """A torus wholly inside a drilled plate's material: their surfaces are
    far apart (the cheap bounds prove it), yet the solids collide, so a
    threshold query without witnesses answers contact; lifted clear of the
    plate the same query proves the threshold."""
    plate = plate_with_holes("/plate", holes=[(HOLE[0], HOLE[1], 0.2)])
    for z, inside in ((0.0, True), (0.2, False)):
        ring = torus_solid("/ring", 0.1, 0.02, pose=Transform.from_translation([-0.6, 0.2, z]))
        r = distance(plate, ring, DistanceRequest(threshold=0.01, witness=False))
        assert r.colliding is inside
        assert (r.lower == 0.0) if inside else (0.01 <= r.lower <= 0.08 + 1e-12)


@pytest.mark.parametrize("threshold", [0.0, 1e-9, 0.01])
def test_a_verdict_only_threshold_query_reports_contact(threshold):
    """A threshold of 0 asks for the verdict alone (the continuous check's
    contact bisection): a ring crossing a drilled plate's top, or wholly
    inside its material, is contact at every threshold, even where the
    hulls' gap (0) trivially reaches the threshold; 1e-7 clear of the top,
    it is free with its bound."""
    plate = plate_with_holes("/plate", holes=[(HOLE[0], HOLE[1], 0.2)])
    for z, inside in ((0.1, True), (0.0, True), (0.12 + 1e-7, False)):
        ring = torus_solid("/ring", 0.1, 0.02, pose=Transform.from_translation([-0.6, 0.2, z]))
        r = distance(plate, ring, DistanceRequest(threshold=threshold, witness=False))
        assert r.colliding is inside
        assert r.lower == 0.0 if inside else 0.0 <= r.lower <= 1e-7 + 1e-12
