"""Continuous checking (``cadlink plan --continuous``): a thin plate that a
coarse trajectory steps over is caught between the steps, at the contact
time known in closed form; free motion is certified; and the motion bound
of :meth:`Kinematics.reach` really bounds how far link points move."""

import json
import math

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom
from scenes import hinge, nurbs_box

from cadlink.cli import main
from cadlink.detector import CollisionRequest
from cadlink.detector.kinematics import Joint, Kinematics
from cadlink.detector.solids import context_for
from cadlink.detector.trajectories import certify_motion, covered_gaps
from cadlink.entities import Transform, box_solid, capsule_solid, cylinder_solid, sphere_solid
from cadlink.planning import plan
from cadlink.program import joint_specs, load_program
from cadlink.scene import load_scene
from cadlink.schema import validate_report
from cadlink.trajectory import load_trajectory
from cadlink.usd import author_solid

R_LINK = 0.05                   # link: cylinder of radius R_LINK, length 1 along x
PHI = 60.0                      # the plate lies along the ray at PHI degrees
RHO0, RHO1, W = 0.6, 0.9, 0.004   # radial extent and thickness of the plate
SPEED = 10.0                    # degrees per time unit
SWEEP = "time,J1\n0,0\n9,90\n"  # two waypoints, both clear of the plate

# The link's axis at angle θ first touches the plate at its near vertical edge
# C = RHO0 u(PHI) + (W/2) n (n: the normal towards smaller angles); the edge's
# distance to the axis, RHO0 sin(x) - (W/2) cos(x) with x = PHI - θ, equals
# R_LINK when x = asin(R_LINK / hypot(RHO0, W/2)) + atan2(W/2, RHO0).
X_HIT = math.asin(R_LINK / math.hypot(RHO0, W / 2)) + math.atan2(W / 2, RHO0)
T_HIT = (PHI - math.degrees(X_HIT)) / SPEED


def write_cell(path, plate=box_solid):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.Xform.Define(stage, "/World")
    UsdGeom.Cube.Define(stage, "/World/Base").CreateSizeAttr(0.2)
    c = UsdGeom.Cylinder.Define(stage, "/World/Link")
    c.CreateRadiusAttr(R_LINK)
    c.CreateHeightAttr(1.0)
    c.CreateAxisAttr("X")
    c.AddTranslateOp().Set(Gf.Vec3d(0.5, 0, 0))
    phi = math.radians(PHI)
    mid = 0.5 * (RHO0 + RHO1)
    pose = Transform.from_rotvec([0, 0, phi], [mid * math.cos(phi), mid * math.sin(phi), 0])
    author_solid(stage, plate("/World/Plate", [RHO1 - RHO0, W, 0.2], pose=pose))
    hinge(stage, "/World/J1", "/World/Base", "/World/Link", (-0.5, 0, 0),
          limits=(-170.0, 170.0))
    stage.GetRootLayer().Save()
    return path


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    d = tmp_path_factory.mktemp("plate")
    path = write_cell(d / "cell.usda")
    (d / "cell.csv").write_text(SWEEP)
    return path


def _run(cell, csv, **kw):
    scene = load_scene(str(cell))
    kin = scene.kinematics()
    p = cell.parent / "t.csv"
    p.write_text(csv)
    return plan(load_program(scene, load_trajectory(p, joint_specs(kin))), progress=False, **kw)


def test_coarse_steps_miss_the_plate(cell):
    run = _run(cell, SWEEP)
    assert not run.colliding and run.segments is None


@pytest.mark.parametrize("resolution", [0.05, 0.01])
def test_continuous_finds_the_first_contact(cell, resolution):
    run = _run(cell, SWEEP, continuous=True, resolution=resolution)
    assert run.colliding
    (seg,) = run.segments
    assert not seg.certified
    assert seg.pairs == [("/World/Link", "/World/Plate")]
    # the first colliding sample comes after the contact, within the resolution
    assert T_HIT <= seg.first_collision <= T_HIT + resolution + 1e-9
    assert run.first_contact_time == seg.first_collision


def test_continuous_on_a_nurbs_plate(tmp_path):
    """The same sweep past the plate with every face a multi-span NURBS plane:
    continuous checking takes NURBS through the Surface interface and finds
    the same first contact; the free motion is certified."""
    path = write_cell(tmp_path / "cell.usda", plate=nurbs_box)
    assert {e.surface.kind for s in load_scene(str(path)).solids
            if s.path == "/World/Plate" for e in s.solid.entities} == {"nurbs"}
    run = _run(path, SWEEP, continuous=True, resolution=0.05)
    (seg,) = run.segments
    assert run.colliding and seg.pairs == [("/World/Link", "/World/Plate")]
    assert T_HIT <= seg.first_collision <= T_HIT + 0.05 + 1e-9
    free = _run(path, "time,J1\n0,0\n1,-30\n", continuous=True)
    assert not free.colliding and [s.certified for s in free.segments] == [True]


def test_free_motion_is_certified(cell):
    run = _run(cell, "time,J1\n0,0\n1,-30\n2,-60\n", continuous=True)
    assert not run.colliding
    assert [s.certified for s in run.segments] == [True, True]
    assert all(s.first_collision is None for s in run.segments)


def test_reach_bounds_the_motion_of_link_points(cell):
    """Points of the link move at most sum(c |Δq|) between two configurations."""
    scene = load_scene(str(cell))
    kin = scene.kinematics()
    link = next(s.solid for s in scene.solids if s.path == "/World/Link")
    pts = link.hull.vertices
    coeffs = kin.reach("/World/Link", pts)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q0, q1 = rng.uniform(-170, 170, (2, 1))
        bound = sum(c * abs(q1[i] - q0[i]) for i, c in coeffs)
        for s in np.linspace(0, 1, 11):
            q = q0 + s * (q1 - q0)
            m0 = kin.fk(q0)["/World/Link"].as_matrix()
            m = kin.fk(q)["/World/Link"].as_matrix()
            moved = np.linalg.norm(pts @ m[:3, :3].T + m[:3, 3] - (pts @ m0[:3, :3].T
                                                                     + m0[:3, 3]), axis=1)
            assert moved.max() <= bound * s + 1e-12


def test_cli_continuous_json(cell, tmp_path):
    out = tmp_path / "plan.json"
    code = main(["plan", str(cell), "--continuous", "--resolution", "0.02", "--no-progress",
                 "--json", str(out)])
    assert code == 1
    rep = json.loads(out.read_text())
    cont = rep["plan"]["continuous"]
    assert cont["segments"] == 1 and cont["with_collision"] == 1
    assert T_HIT <= cont["first_contact_time"] <= T_HIT + 0.02 + 1e-9
    seg = rep["frames"][0]["segment"]
    assert seg["certified"] is False and seg["to"] == 9.0
    # exit 1 comes with the (continuous) first contact in the summary
    assert seg["status"] == "colliding" and seg["first_collision"] == cont["first_contact_time"]
    assert rep["summary"]["first_collision_time"] == cont["first_contact_time"]
    validate_report(rep)
    assert "segment" not in rep["frames"][-1]
    # without --continuous the same program passes: the plate is stepped over
    assert main(["plan", str(cell), "--no-progress"]) == 0


def test_plan_margin_gives_exact_step_distances(cell):
    """At θ = 90° the link is past the plate: its distance to the plate's
    near edge is RHO0 sin(30°) - (W/2) cos(30°) - R_LINK (closed form)."""
    run = _run(cell, SWEEP, request=CollisionRequest(margin=0.3))
    want = RHO0 * math.sin(math.radians(30)) - W / 2 * math.cos(math.radians(30)) - R_LINK
    (call,) = [c for c in run.closest if c.b == "/World/Plate"]
    assert call.time == 9.0 and call.clearance == pytest.approx(want, abs=1e-9)
    (pair,) = [p for p in run.frames[1].pairs if p.b == "/World/Plate"]
    assert pair.near and pair.distance == pytest.approx(want, abs=1e-9)


# --- closed-form first contacts of certify_motion (batched conservative advancement) ---------

def _slider(body: str, axis: str = "X", frame0: Transform | None = None) -> Kinematics:
    """One prismatic joint from the world to ``body`` (its value: the slide)."""
    return Kinematics([Joint("slide", "prismatic", None, body, frame0 or Transform(),
                             Transform(), axis, lower=-5.0, upper=5.0)])


def _certify(solids, kin, q0, q1, margin=None, resolution=None):
    ctx = context_for(solids.values())
    (seg,) = certify_motion(solids, kin, [0.0, 1.0], [q0, q1], [], ctx,
                            resolution=resolution, margin=margin)
    return seg


def test_sphere_passing_a_plate_first_contact_to_1e6():
    """A ball slides along x through a thin plate at x = 0 between two free
    steps: first contact when x + R = -w/2, i.e. t* = (1 - w/2 - R) / 2."""
    R, w = 0.1, 0.004
    solids = {"ball": sphere_solid("ball", R), "plate": box_solid("plate", [w, 1.0, 1.0])}
    seg = _certify(solids, _slider("ball"), [-1.0], [1.0])
    t_hit = (1.0 - w / 2 - R) / 2.0
    assert seg.status == "colliding" and seg.pairs == [("ball", "plate")]
    assert t_hit <= seg.first_collision <= t_hit + 1e-6
    assert not seg.uncertified


def test_rotating_bar_reaching_a_post_first_contact_to_1e6():
    """A bar (half-width b) turning about z at 10°/s meets a post of radius
    rp at polar (D, φ): its leading face is tangent to the post when
    φ - θ = asin((b + rp) / D)."""
    L, b, rp, D, phi = 1.2, 0.05, 0.04, 0.8, 60.0
    bar = box_solid("bar", [L, 2 * b, 2 * b])
    post = cylinder_solid("post", rp, 1.0, pose=Transform.from_translation(
        [D * math.cos(math.radians(phi)), D * math.sin(math.radians(phi)), 0.0]))
    kin = Kinematics([Joint("turn", "revolute", None, "bar", Transform(),
                            Transform.from_translation([-L / 2, 0.0, 0.0]), "Z")])
    seg = _certify({"bar": bar, "post": post}, kin, [0.0], [90.0])
    theta = phi - math.degrees(math.asin((b + rp) / D))
    t_hit = theta / 90.0
    assert seg.status == "colliding" and seg.pairs == [("bar", "post")]
    assert t_hit <= seg.first_collision <= t_hit + 1e-6


def test_capsule_swept_past_a_box_first_contact_to_1e6():
    """A capsule (radius r, axis segment H) slides diagonally down through a
    thin slab, its axis tilted 45° with the slide: its lowest point is the
    lower end's cap, at height -q/√2 - (H/2)/√2 - r; first contact when that
    reaches the slab's top w/2."""
    r, w, H, q0, q1 = 0.05, 0.01, 0.3, -1.2, 1.2
    frame = Transform.from_rotvec([0.0, math.pi / 4, 0.0])     # slide along (1, 0, -1)/√2
    solids = {"cap": capsule_solid("cap", r, H, axis="X"),
              "slab": box_solid("slab", [4.0, 1.0, w])}
    seg = _certify(solids, _slider("cap", frame0=frame), [q0], [q1])
    q_hit = -math.sqrt(2.0) * (w / 2 + r) - H / 2
    t_hit = (q_hit - q0) / (q1 - q0)
    assert seg.status == "colliding"
    assert t_hit <= seg.first_collision <= t_hit + 1e-6


def test_a_graze_1e5_below_the_margin_is_found():
    """A ball slides along y past a plate's face at a clearance 1e-5 below
    the margin M: within M first where the ball reaches the plate's edge
    line (closed form), and proven free of contact."""
    R, w, M = 0.002, 0.02, 0.005       # a small ball: the graze is less flat in time
    c = M - 1e-5
    x = -(w / 2 + R + c)
    solids = {"ball": sphere_solid("ball", R),
              "plate": box_solid("plate", [w, 0.2, 1.0])}
    kin = _slider("ball", "Y", Transform.from_translation([x, 0.0, 0.0]))
    seg = _certify(solids, kin, [-0.12], [0.0], margin=M)
    assert seg.first_collision is None and not seg.uncertified
    dy = math.sqrt((R + M) ** 2 - (R + c) ** 2)
    t_near = (0.12 - 0.1 - dy) / 0.12               # y = -0.12 + 0.12 t reaches -0.1 - dy
    assert seg.status == "near" and seg.near_pairs == [("ball", "plate")]
    assert t_near <= seg.first_near <= t_near + 1e-6


def test_free_motion_with_a_margin_is_certified():
    """The same ball kept 2 margins away from the plate the whole way."""
    R, w, M = 0.1, 0.02, 0.005
    kin = _slider("ball", "Y", Transform.from_translation([-(w / 2 + R + 2 * M), 0, 0]))
    seg = _certify({"ball": sphere_solid("ball", R), "plate": box_solid("plate", [w, 0.2, 1])},
                   kin, [-1.0], [1.0], margin=M)
    assert seg.certified and seg.status == "certified" and seg.first_near is None


def test_covered_gaps_against_brute_force():
    rng = np.random.default_rng(5)
    for _ in range(20):
        c = np.sort(rng.uniform(0, 1, 6))
        r = rng.uniform(-0.05, 0.12, 6)
        gaps = covered_gaps(0.0, 1.0, c, r)
        t = np.linspace(0, 1, 2001)
        inside = np.any((np.abs(t[:, None] - c[None]) <= r[None]) & (r[None] >= 0), axis=1)
        in_gap = np.any([(t > a) & (t < b) for a, b in gaps], axis=0) if gaps else \
            np.zeros_like(t, bool)
        assert not np.any(inside & in_gap)
        assert np.all(inside | in_gap | np.isin(t, [0.0, 1.0]) |
                      np.any([np.isclose(t, e, atol=1e-3) for g in gaps for e in g], axis=0)
                      if gaps else inside | (t == 0))


def test_rotating_bar_comes_within_the_margin_to_1e6():
    """The bar turning onto the post with a margin M: within M first when
    its leading face is M from the post, φ - θ = asin((b + rp + M) / D),
    then the contact (the stalled end of each search is closed on the
    distance's values for the margin, on verdicts for the contact)."""
    L, b, rp, D, phi, M = 1.2, 0.05, 0.04, 0.8, 60.0, 0.005
    bar = box_solid("bar", [L, 2 * b, 2 * b])
    post = cylinder_solid("post", rp, 1.0, pose=Transform.from_translation(
        [D * math.cos(math.radians(phi)), D * math.sin(math.radians(phi)), 0.0]))
    kin = Kinematics([Joint("turn", "revolute", None, "bar", Transform(),
                            Transform.from_translation([-L / 2, 0.0, 0.0]), "Z")])
    seg = _certify({"bar": bar, "post": post}, kin, [0.0], [90.0], margin=M)
    t_near = (phi - math.degrees(math.asin((b + rp + M) / D))) / 90.0
    t_hit = (phi - math.degrees(math.asin((b + rp) / D))) / 90.0
    assert seg.status == "colliding" and seg.near_pairs == [("bar", "post")]
    assert t_near <= seg.first_near <= t_near + 1e-6
    assert t_hit <= seg.first_collision <= t_hit + 1e-6
