"""Annotated layers that play right in a viewer (docs/layer.md): the source's
time codes per second and range, a plan's seconds as time codes, rigid poses
between samples, colours that step, display meshes for entity solids, and
annotations on solids inside instances. Every check reopens the layer with pxr."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom
from scenes import hinge

import cadlink
from cadlink.checking import CheckRun, FrameResult, check
from cadlink.cli import main
from cadlink.entities import GeometryError, Solid, Transform, box_solid
from cadlink.layer import write_layer
from cadlink.planning import plan, plan_report
from cadlink.program import load_program
from cadlink.scene import Scene, SceneSolid, load_scene

RED = Gf.Vec3f(1, 0, 0)


def _colour(prim: Usd.Prim, t: float):
    return list(UsdGeom.PrimvarsAPI(prim).GetPrimvar("displayColor").Get(Usd.TimeCode(t)))


def _rigid_at(prim: Usd.Prim, t: float) -> np.ndarray:
    """The world rotation of ``prim`` at ``t``, checked to be a rotation."""
    M = np.array(UsdGeom.XformCache(Usd.TimeCode(t)).GetLocalToWorldTransform(prim)).T
    R = M[:3, :3]
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-6)
    return R


# --- a 60 fps source: check's times are its time codes ----------------------------------

@pytest.fixture(scope="module")
def sixty(tmp_path_factory):
    """Two spheres at 60 time codes per second; B moves into A at time code 24."""
    path = tmp_path_factory.mktemp("sixty") / "sixty.usda"
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetTimeCodesPerSecond(60)
    stage.SetFramesPerSecond(60)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(100)
    UsdGeom.Xform.Define(stage, "/World")
    UsdGeom.Sphere.Define(stage, "/World/A").CreateRadiusAttr(1.0)
    b = UsdGeom.Sphere.Define(stage, "/World/B")
    b.CreateRadiusAttr(1.0)
    op = b.AddTranslateOp()
    for t, x in ((0, 5.0), (12, 3.0), (24, 1.5), (36, 3.0)):
        op.Set(Gf.Vec3d(x, 0, 0), Usd.TimeCode(t))
    stage.GetRootLayer().Save()
    return path


def test_check_layer_keeps_the_source_rate_and_range(sixty, tmp_path):
    scene = load_scene(sixty)
    run = check(scene, scene.time_samples(), progress=False)
    assert run.first_collision_time == 24.0
    out = write_layer(scene, run, tmp_path / "sixty_check.usda")
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == 60.0 and stage.GetFramesPerSecond() == 60.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 100.0)
    assert stage.GetRootLayer().customLayerData["cadlink"]["timeCodesPerSecond"] == 60.0
    # the sublayer is not rescaled: B is where the source has it when the layer says so
    b = stage.GetPrimAtPath("/World/B")
    assert UsdGeom.XformCache(24.0).GetLocalToWorldTransform(b).ExtractTranslation()[0] == \
        pytest.approx(1.5)
    assert b.GetAttribute("cadlink:colliding").Get(24.0) is True
    assert b.GetAttribute("cadlink:colliding").Get(12.0) is False


def test_colours_and_flags_step_between_checked_times(sixty, tmp_path):
    scene = load_scene(sixty)
    run = check(scene, scene.time_samples(), progress=False)
    stage = Usd.Stage.Open(str(write_layer(scene, run, tmp_path / "step.usda")))
    b = stage.GetPrimAtPath("/World/B")
    grey = _colour(b, 12.0)
    assert grey != [RED] and _colour(b, 24.0) == [RED]
    flag = b.GetAttribute("cadlink:colliding")
    for t in (12.5, 18.0, 23.9, 23.999):          # before the change: the previous value
        assert _colour(b, t) == pytest.approx(grey) and flag.Get(t) is False
    for t in (24.0, 30.0, 35.99):                 # held until the next checked time
        assert _colour(b, t) == [RED] and flag.Get(t) is True
    assert _colour(b, 36.0) == pytest.approx(grey) and flag.Get(36.0) is False


# --- a plan over a 60 fps arm: seconds x 60 ---------------------------------------------

def _arm(path, rate: float):
    """A link on a revolute joint about z sweeping into a post, at ``rate``
    time codes per second."""
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetTimeCodesPerSecond(rate)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.Xform.Define(stage, "/World")
    UsdGeom.Cube.Define(stage, "/World/Base").CreateSizeAttr(0.2)
    link = UsdGeom.Cylinder.Define(stage, "/World/Link")
    link.CreateRadiusAttr(0.05)
    link.CreateHeightAttr(1.0)
    link.CreateAxisAttr("X")
    link.AddTranslateOp().Set(Gf.Vec3d(0.6, 0, 0))
    post = UsdGeom.Cylinder.Define(stage, "/World/Post")
    post.CreateRadiusAttr(0.1)
    post.CreateHeightAttr(1.0)
    post.AddTranslateOp().Set(Gf.Vec3d(0, 0.7, 0))
    hinge(stage, "/World/J", "/World/Base", "/World/Link", (-0.6, 0, 0))
    stage.GetRootLayer().Save()
    csv = path.with_suffix(".csv")
    csv.write_text("time,J\n0,0\n1,120\n")
    return path, csv


def test_plan_layer_maps_seconds_to_time_codes_and_stays_rigid(tmp_path):
    path, csv = _arm(tmp_path / "arm60.usda", 60.0)
    prog = load_program(load_scene(path), csv, dt=0.25)
    run = plan(prog, progress=False)
    assert run.colliding
    rep = plan_report(run, str(csv))
    (tmp_path / "arm60.json").write_text(json.dumps(rep))      # validated by conftest
    codes = [60.0 * t for t in prog.times]
    assert [f["timeCode"] for f in rep["frames"]] == pytest.approx(codes)
    out = write_layer(prog.scene, run, tmp_path / "arm60_plan.usda",
                      transforms=run.link_transforms)
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == 60.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 60.0)
    info = stage.GetRootLayer().customLayerData["cadlink"]
    assert list(info["times"]) == pytest.approx(codes)
    assert list(info["seconds"]) == pytest.approx(prog.times)
    assert info["firstCollisionTime"] == pytest.approx(60.0 * run.first_collision_time)
    link = stage.GetPrimAtPath("/World/Link")
    names = list(UsdGeom.Xformable(link).GetXformOpOrderAttr().Get())
    assert names == ["!resetXformStack!", "xformOp:translate", "xformOp:orient"]
    W = run.link_transforms["/World/Link"]
    for k, code in enumerate(codes):
        M = np.array(UsdGeom.XformCache(code).GetLocalToWorldTransform(link)).T
        np.testing.assert_allclose(M, W[k], atol=1e-12)
    # between samples (half a step): still a rotation, by the angle halfway
    for k in range(len(codes) - 1):
        mid = 0.5 * (codes[k] + codes[k + 1])
        R = _rigid_at(link, mid)
        angle = np.degrees(np.arctan2(R[1, 0], R[0, 0]))
        assert angle == pytest.approx(0.5 * (prog.values[k, 0] + prog.values[k + 1, 0]),
                                      abs=1e-9)
    hit = 60.0 * run.first_collision_time
    assert link.GetAttribute("cadlink:colliding").Get(hit) is True
    assert _colour(link, hit) == [RED]


def test_moving_link_keeps_its_constant_scale(tmp_path):
    """A prim the source scales keeps that scale under the posed translate
    and orient (``xformOp:scale`` after them)."""
    path = tmp_path / "scaled.usda"
    stage = Usd.Stage.CreateNew(str(path))
    box = UsdGeom.Cube.Define(stage, "/Box")
    box.AddScaleOp().Set(Gf.Vec3f(2.0, 1.0, 0.5))
    stage.GetRootLayer().Save()
    scene = Scene(str(path), Usd.Stage.Open(str(path)),
                  [SceneSolid("/Box", box_solid("/Box", (4.0, 2.0, 1.0)), ["/Box"])])
    poses = [Transform(), Transform.from_rotvec([0, 0, np.pi / 2], [1.0, 2.0, 3.0])]
    run = CheckRun(scene, 1e-9, 1e-9, 1.0, [FrameResult(t, [], 0, 0) for t in (0.0, 1.0)])
    out = write_layer(scene, run, tmp_path / "scaled_plan.usda",
                      transforms={"/Box": np.array([p.as_matrix() for p in poses])})
    layer_stage = Usd.Stage.Open(str(out))
    prim = layer_stage.GetPrimAtPath("/Box")
    ops = UsdGeom.Xformable(prim).GetOrderedXformOps()
    assert [op.GetOpName() for op in ops] == ["xformOp:translate", "xformOp:orient",
                                              "xformOp:scale"]
    assert ops[2].GetAttr().GetTimeSamples() == []
    for t, p in zip((0.0, 1.0), poses, strict=True):
        M = np.array(UsdGeom.XformCache(t).GetLocalToWorldTransform(prim)).T
        np.testing.assert_allclose(M, p.as_matrix() @ np.diag([2.0, 1.0, 0.5, 1.0]), atol=1e-12)


# --- the bundled robot cell: entity solids drawn -----------------------------------------

@pytest.fixture(scope="module")
def cell_plan(tmp_path_factory):
    scene = load_scene(cadlink.sample_path("robot_cell.usda"))
    prog = load_program(scene, cadlink.sample_path("robot_cell.csv"))
    run = plan(prog, progress=False, closest=False)
    out = tmp_path_factory.mktemp("cell") / "cell_plan.usda"
    write_layer(scene, run, out, transforms=run.link_transforms)
    return scene, run, Usd.Stage.Open(str(out))


def test_entity_solids_get_display_meshes_that_move_and_turn_red(cell_plan):
    scene, run, stage = cell_plan
    entity_solids = [s for s in scene.solids if not s.gprims]
    assert len(entity_solids) >= 7                 # the robot's links, base, die shoes
    hit = 24.0 * run.first_collision_time
    t0 = 24.0 * run.times[0]
    for s in entity_solids:
        prim = stage.GetPrimAtPath(f"{s.path}/cadlink_display")
        assert prim.IsA(UsdGeom.Mesh) and prim.IsDefined()
        assert prim.GetAttribute("cadlink:display").Get() is True
        assert UsdGeom.Imageable(prim).ComputePurpose() == UsdGeom.Tokens.default_
        assert UsdGeom.Imageable(prim).ComputeVisibility(t0) == UsdGeom.Tokens.inherited
        mesh = UsdGeom.Mesh(prim)
        pts = np.array(mesh.GetPointsAttr().Get(), dtype=float)
        assert len(pts) > 20 and sum(mesh.GetFaceVertexCountsAttr().Get()) == \
            len(mesh.GetFaceVertexIndicesAttr().Get())
        # in world coordinates the mesh is on the solid where the plan has it
        W = (run.link_transforms[s.path][0] if s.path in run.link_transforms
             else s.solid.pose.as_matrix())
        M = np.array(UsdGeom.XformCache(t0).GetLocalToWorldTransform(prim)).T
        world = pts @ M[:3, :3].T + M[:3, 3]
        expect = s.solid.tessellate(3e-3 * run.scale, Transform.from_matrix(W)).vertices
        np.testing.assert_allclose(world, expect, atol=1e-6 * run.scale)
        lo, hi = s.solid.posed(Transform.from_matrix(W)).bounds()
        assert np.all(world >= lo - 1e-6) and np.all(world <= hi + 1e-6)
    (a, b), = run.colliding_pairs()
    link = a if a.startswith("/World/Robot") else b
    shown = stage.GetPrimAtPath(f"{link}/cadlink_display")
    assert _colour(shown, hit) == [RED] and _colour(shown, t0) != [RED]
    # native gprims draw themselves: no display mesh for them
    posts = [s for s in scene.solids if s.gprims]
    assert posts and not any(stage.GetPrimAtPath(f"{s.path}/cadlink_display") for s in posts)


def test_cell_links_turn_rigidly_between_steps(cell_plan):
    _, run, stage = cell_plan
    codes = [24.0 * t for t in run.times]
    for path in run.link_transforms:
        prim = stage.GetPrimAtPath(path)
        for k in range(len(codes) - 1):
            _rigid_at(prim, 0.5 * (codes[k] + codes[k + 1]))


# --- instances ------------------------------------------------------------------------------

def test_solids_inside_instances_are_annotated(tmp_path):
    """Two instances of one prototype holding a ball, a box through the first:
    the layer makes the instances non-instanceable, so the overs on the balls
    compose and the first ball reads back colliding and red."""
    path = tmp_path / "instances.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.Xform.Define(stage, "/World")
    proto = stage.CreateClassPrim("/Prototype")
    UsdGeom.Sphere.Define(stage, "/Prototype/Ball").CreateRadiusAttr(0.5)
    for name, x in (("inst_1", 0.0), ("inst_2", 5.0)):
        inst = UsdGeom.Xform.Define(stage, f"/World/{name}")
        inst.AddTranslateOp().Set(Gf.Vec3d(x, 0, 0))
        inst.GetPrim().GetInherits().AddInherit(proto.GetPath())
        inst.GetPrim().SetInstanceable(True)
    UsdGeom.Cube.Define(stage, "/World/Box").AddTranslateOp().Set(Gf.Vec3d(0.8, 0, 0))
    stage.GetRootLayer().Save()
    scene = load_scene(path)
    paths = [s.path for s in scene.solids]
    assert paths == ["/World/Box", "/World/inst_1/Ball", "/World/inst_2/Ball"]
    assert scene.stage.GetPrimAtPath("/World/inst_1/Ball").IsInstanceProxy()
    run = check(scene, progress=False)
    assert list(run.colliding_pairs()) == [("/World/Box", "/World/inst_1/Ball")]
    st = Usd.Stage.Open(str(write_layer(scene, run, tmp_path / "instances_check.usda")))
    for name in ("inst_1", "inst_2"):
        assert not st.GetPrimAtPath(f"/World/{name}").IsInstance()
    one, two = (st.GetPrimAtPath(f"/World/{n}/Ball") for n in ("inst_1", "inst_2"))
    assert not one.IsInstanceProxy()
    assert one.GetAttribute("cadlink:colliding").Get() is True
    assert [str(t) for t in one.GetRelationship("cadlink:collidesWith").GetTargets()] == \
        ["/World/Box"]
    assert list(UsdGeom.PrimvarsAPI(one).GetPrimvar("displayColor").Get()) == [RED]
    assert two.GetAttribute("cadlink:colliding").Get() is False
    assert not UsdGeom.PrimvarsAPI(two).GetPrimvar("displayColor").HasAuthoredValue()
    # the balls are still where their instances put them
    assert UsdGeom.XformCache().GetLocalToWorldTransform(two).ExtractTranslation()[0] == 5.0


# --- the bundled samples: a layer that travels with its sample ----------------------------

def test_layer_over_a_bundled_sample_sublayers_a_copy_beside_it(tmp_path, capsys):
    """``cadlink check --out`` over the bundled die set (no SCENE) writes the
    sample's copy beside the layer and sublayers it by name, so the pair,
    moved together (or the layer moved beside any copy of the sample), opens."""
    sample = cadlink.sample_path("die_set.usda")
    out = tmp_path / "made" / "die_check.usda"
    out.parent.mkdir()
    assert main(["check", "--out", str(out), "--quiet"]) == 0
    copy = out.parent / "die_set.usda"
    assert copy.read_bytes() == sample.read_bytes()
    assert Sdf.Layer.OpenAsAnonymous(str(out)).subLayerPaths == ["die_set.usda"]
    # again, with --force: the copy there is the sample, kept as it is
    assert main(["check", "--out", str(out), "--force", "--quiet"]) == 0
    for moved in ("both", "beside another copy"):
        dest = tmp_path / moved.replace(" ", "_")
        dest.mkdir()
        shutil.copy(out, dest / out.name)
        shutil.copy(copy if moved == "both" else sample, dest / "die_set.usda")
        stage = Usd.Stage.Open(str(dest / out.name))
        shoe = stage.GetPrimAtPath("/World/DieSet/LowerDie")
        assert shoe.GetTypeName() == "Xform" and shoe.GetAttribute("cadlink:role").Get()
        assert shoe.GetAttribute("cadlink:colliding").Get() is False
        assert stage.GetPrimAtPath("/World/DieSet/LowerDie/cadlink_display").IsA(UsdGeom.Mesh)
    # another file of the sample's name beside the layer: refused before any work
    other = tmp_path / "clash"
    other.mkdir()
    (other / "die_set.usda").write_text("#usda 1.0\n")
    capsys.readouterr()
    assert main(["check", "--out", str(other / "o.usda")]) == 2
    assert "die_set.usda" in capsys.readouterr().err
    assert sorted(p.name for p in other.iterdir()) == ["die_set.usda"]


def test_layer_over_a_scene_of_the_user_keeps_the_relative_path(sixty, tmp_path):
    """Any other source is sublayered by its path relative to the layer: the
    two open together wherever they are moved keeping their relative place."""
    scene = load_scene(sixty)
    (tmp_path / "sub").mkdir()
    out = write_layer(scene, check(scene, progress=False), tmp_path / "sub" / "l.usda")
    layer = Sdf.Layer.OpenAsAnonymous(str(out))
    (sub,) = layer.subLayerPaths
    assert sub == f"../../{sixty.parent.name}/sixty.usda"
    assert not (out.parent / "sixty.usda").exists()


def test_a_solid_that_cannot_be_tessellated_is_annotated_without_a_picture(
        tmp_path, monkeypatch):
    scene = load_scene(cadlink.sample_path("die_set.usda"))
    run = check(scene, progress=False)

    def fails(self, tolerance, pose=None):
        raise GeometryError("cannot triangulate the parameter region (test)", "region",
                            self.name)

    monkeypatch.setattr(Solid, "tessellate", fails)
    stage = Usd.Stage.Open(str(write_layer(scene, run, tmp_path / "undrawn.usda")))
    entity_solids = [s.path for s in scene.solids if not s.gprims]
    assert entity_solids
    for path in entity_solids:
        prim = stage.GetPrimAtPath(path)
        assert "cannot triangulate" in prim.GetAttribute("cadlink:displayError").Get()
        assert not stage.GetPrimAtPath(f"{path}/cadlink_display")
        assert prim.GetAttribute("cadlink:colliding").Get() is False


def test_solids_inside_nested_instances_are_annotated(tmp_path):
    """A rack instance holding two slot instances of a ball: the colliding
    ball's rack and slot are both made non-instanceable."""
    path = tmp_path / "nested.usda"
    stage = Usd.Stage.CreateNew(str(path))
    ball = stage.CreateClassPrim("/Ball")
    UsdGeom.Sphere.Define(stage, "/Ball/Sphere").CreateRadiusAttr(0.5)
    rack = stage.CreateClassPrim("/Rack")
    for name, y in (("slot_a", 0.0), ("slot_b", 3.0)):
        slot = UsdGeom.Xform.Define(stage, f"/Rack/{name}")
        slot.AddTranslateOp().Set(Gf.Vec3d(0, y, 0))
        slot.GetPrim().GetInherits().AddInherit(ball.GetPath())
        slot.GetPrim().SetInstanceable(True)
    UsdGeom.Xform.Define(stage, "/World")
    r = UsdGeom.Xform.Define(stage, "/World/rack_1").GetPrim()
    r.GetInherits().AddInherit(rack.GetPath())
    r.SetInstanceable(True)
    UsdGeom.Cube.Define(stage, "/World/Box").AddTranslateOp().Set(Gf.Vec3d(0.8, 0, 0))
    stage.GetRootLayer().Save()
    scene = load_scene(path)
    hit = "/World/rack_1/slot_a/Sphere"
    assert {s.path for s in scene.solids} == {"/World/Box", hit, "/World/rack_1/slot_b/Sphere"}
    run = check(scene, progress=False)
    assert list(run.colliding_pairs()) == [("/World/Box", hit)]
    st = Usd.Stage.Open(str(write_layer(scene, run, tmp_path / "nested_check.usda")))
    sphere = st.GetPrimAtPath(hit)
    assert not sphere.IsInstanceProxy()
    assert sphere.GetAttribute("cadlink:colliding").Get() is True
    assert list(UsdGeom.PrimvarsAPI(sphere).GetPrimvar("displayColor").Get()) == [RED]


def test_crossval_along_a_program_uses_the_plan_time_codes(tmp_path):
    path, csv = _arm(tmp_path / "arm50.usda", 50.0)
    js, out = tmp_path / "cv.json", tmp_path / "cv.usda"
    code = main(["crossval", str(path), "--trajectory", str(csv), "--dt", "0.5", "--chord",
                 "1e-2", "--json", str(js), "--out", str(out), "--quiet"])
    assert code in (0, 1)
    rep = json.loads(js.read_text())
    assert [f["time"] for f in rep["frames"]] == [0.0, 0.5, 1.0]
    assert [f["timeCode"] for f in rep["frames"]] == [0.0, 25.0, 50.0]
    stage = Usd.Stage.Open(str(out))
    info = stage.GetRootLayer().customLayerData["cadlink"]
    assert info["timeCodesPerSecond"] == 50.0 and list(info["seconds"]) == [0.0, 0.5, 1.0]
    link = stage.GetPrimAtPath("/World/Link")
    orient = link.GetAttribute("xformOp:orient")
    assert orient.GetTimeSamples() == [0.0, 25.0, 50.0]
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 50.0)
    _rigid_at(link, 12.5)
