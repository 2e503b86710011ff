"""Rigid bodies as solids, UsdPhysics collision semantics and scale
(issue 14): scenes authored the way converters and DCC tools write them."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics

from cadlink import CollisionRequest, check, load_program, plan, sample_path
from cadlink.detector import check_solids, point_in_solid
from cadlink.entities import (
    SceneError,
    Solid,
    Transform,
    box_solid,
    plate_with_holes,
    sphere_solid,
)
from cadlink.scene import load_scene
from cadlink.usd import author_solid, new_stage


def _save(stage: Usd.Stage, tmp_path, name: str = "scene.usda") -> str:
    path = str(tmp_path / name)
    stage.GetRootLayer().Export(path)
    return path


def _xform(stage, path, translate=(0, 0, 0), orient=(1, 0, 0, 0), scale=(1, 1, 1)):
    """An Xformable with translate/orient/scale ops as converters author them."""
    x = UsdGeom.Xform.Define(stage, path) if not stage.GetPrimAtPath(path) else \
        UsdGeom.Xformable(stage.GetPrimAtPath(path))
    x.AddTranslateOp().Set(Gf.Vec3d(*translate))
    x.AddOrientOp().Set(Gf.Quatf(*orient))
    x.AddScaleOp().Set(Gf.Vec3f(*scale))
    return x


def _shape(stage, kind, path, collision=True, **ops):
    g = getattr(UsdGeom, kind).Define(stage, path)
    _xform(stage, path, **ops)
    if collision:
        UsdPhysics.CollisionAPI.Apply(g.GetPrim())
    return g


def _body(stage, path, **ops):
    x = _xform(stage, path, **ops)
    UsdPhysics.RigidBodyAPI.Apply(x.GetPrim())
    return x


def _arm(stage):
    """A link of two overlapping shapes, a child link jointed to it, a wall."""
    _body(stage, "/World/Link", translate=(0, 0, 1))
    cap = _shape(stage, "Capsule", "/World/Link/rod", translate=(0.5, 0, 0),
                 orient=(0.70710678, 0, 0.70710678, 0))
    cap.GetRadiusAttr().Set(0.1)
    cap.GetHeightAttr().Set(1.0)
    _shape(stage, "Cube", "/World/Link/block", translate=(1.0, 0, 0), scale=(0.15, 0.15, 0.15))
    vis = UsdGeom.Mesh.Define(stage, "/World/Link/visual")        # display only
    vis.CreatePurposeAttr("render")
    _body(stage, "/World/Link/Tip", translate=(1.2, 0, 0))
    _shape(stage, "Sphere", "/World/Link/Tip/ball").GetRadiusAttr().Set(0.1)
    joint = UsdPhysics.RevoluteJoint.Define(stage, "/World/Link/Tip/joint")
    joint.CreateBody0Rel().SetTargets(["/World/Link"])
    joint.CreateBody1Rel().SetTargets(["/World/Link/Tip"])
    joint.CreateLocalPos0Attr(Gf.Vec3f(1.2, 0, 0))
    joint.CreateAxisAttr("Z")
    return stage


def test_a_rigid_body_is_one_solid_of_its_collision_shapes(tmp_path):
    scene = load_scene(_save(_arm(new_stage()), tmp_path))
    assert [s.path for s in scene.solids] == ["/World/Link", "/World/Link/Tip"]
    link = scene.solids[0]
    assert len(link.solid.shells) == 2                       # capsule, cube
    assert "/World/Link/visual" in link.gprims               # coloured with its link
    assert scene.filter_reasons == {frozenset(("/World/Link", "/World/Link/Tip")): ["joint"]}
    # the shapes are placed exactly in the body frame: the cube's far face at x = 1.15
    lo, hi = link.solid.bounds()
    np.testing.assert_allclose(hi, [1.15, 0.15, 1.15], atol=1e-6)
    np.testing.assert_allclose(lo, [-0.1, -0.15, 0.85], atol=1e-6)
    assert scene.kinematics().joint_names == ["/World/Link/Tip/joint"]


def test_shapes_of_one_body_are_never_checked_against_each_other(tmp_path):
    scene = load_scene(_save(_arm(new_stage()), tmp_path))
    run = check(scene)
    assert run.frames[0].colliding == []          # the rod and the block overlap: one body


def test_a_union_contains_what_lies_in_either_shape():
    a = box_solid("/a", (1, 1, 1))
    b = box_solid("/b", (1, 1, 1))
    body = Solid.union("/body", [(a, Transform()), (b, Transform.from_translation([0.8, 0, 0]))])
    req = CollisionRequest()
    ctx = req.context(2.0)
    assert point_in_solid([1.1, 0, 0], body, ctx)         # only in the second box
    assert point_in_solid([0.65, 0, 0], body, ctx)        # in both (parity would say out)
    assert not point_in_solid([1.4, 0, 0], body, ctx)
    inner = sphere_solid("/s", 0.05, Transform.from_translation([1.1, 0.2, 0.2]))
    res = check_solids(body, inner, request=req)
    assert res.colliding and res.kind == "containment" and res.inside == "/s"


def test_a_wall_hit_by_the_tip_and_groups_that_filter_it(tmp_path):
    stage = _arm(new_stage())
    _shape(stage, "Cube", "/World/Wall", translate=(1.25, 0, 1), scale=(0.02, 1, 1))
    path = _save(stage, tmp_path)
    run = check(load_scene(path))
    assert [(p.a, p.b) for p in run.frames[0].colliding] == [("/World/Link/Tip", "/World/Wall")]
    # a collision group of the wall filtering the links' group
    walls = UsdPhysics.CollisionGroup.Define(stage, "/Groups/walls")
    links = UsdPhysics.CollisionGroup.Define(stage, "/Groups/links")
    walls.GetCollidersCollectionAPI().GetIncludesRel().AddTarget("/World/Wall")
    links.GetCollidersCollectionAPI().GetIncludesRel().AddTarget("/World/Link")
    walls.CreateFilteredGroupsRel().AddTarget("/Groups/links")
    scene = load_scene(_save(stage, tmp_path, "grouped.usda"))
    assert scene.filter_reasons[frozenset(("/World/Link/Tip", "/World/Wall"))] == ["group"]
    assert check(scene).frames[0].colliding == []
    # inverted: the walls collide only with the links
    walls.CreateInvertFilteredGroupsAttr(True)
    scene = load_scene(_save(stage, tmp_path, "inverted.usda"))
    assert frozenset(("/World/Link/Tip", "/World/Wall")) not in scene.filtered


def test_collision_enabled_false_and_display_prims(tmp_path):
    stage = _arm(new_stage())
    _shape(stage, "Cube", "/World/Wall", translate=(1.25, 0, 1), scale=(0.02, 1, 1))
    api = UsdPhysics.CollisionAPI(stage.GetPrimAtPath("/World/Link/Tip/ball"))
    api.CreateCollisionEnabledAttr(False)
    # a guide-purpose, invisible collision shape is collision geometry
    g = _shape(stage, "Sphere", "/World/Link/Tip/hidden", translate=(-0.05, 0, 0))
    g.CreatePurposeAttr("guide")
    g.MakeInvisible()
    g.GetRadiusAttr().Set(0.02)
    # a visual cube without CollisionAPI is not
    _shape(stage, "Cube", "/World/Link/Tip/visual", collision=False)
    scene = load_scene(_save(stage, tmp_path))
    assert scene.disabled == ["/World/Link/Tip/ball"]
    tip = next(s for s in scene.solids if s.path == "/World/Link/Tip")
    assert [e.name for e in tip.solid.entities] == ["/World/Link/Tip/hidden/surface"]
    assert check(scene).frames[0].colliding == []         # the hidden ball stops at 1.17


def test_without_collision_api_render_and_proxy_are_display_only(tmp_path):
    stage = new_stage()
    UsdGeom.Sphere.Define(stage, "/A")
    UsdGeom.Sphere.Define(stage, "/B").CreatePurposeAttr("render")
    UsdGeom.Sphere.Define(stage, "/C").CreatePurposeAttr("proxy")
    UsdGeom.Xform.Define(stage, "/D").CreatePurposeAttr("render")
    UsdGeom.Sphere.Define(stage, "/D/E")                  # inherits render
    UsdGeom.Sphere.Define(stage, "/F").CreatePurposeAttr("guide")
    assert [s.path for s in load_scene(_save(stage, tmp_path)).solids] == ["/A", "/F"]


def test_a_collision_mesh_is_never_dropped_quietly(tmp_path):
    stage = _arm(new_stage())
    m = UsdGeom.Mesh.Define(stage, "/World/Link/Tip/mesh")
    UsdPhysics.CollisionAPI.Apply(m.GetPrim())
    path = _save(stage, tmp_path)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert "/World/Link/Tip/mesh" in str(info.value) and "--allow-incomplete" in str(info.value)
    scene = load_scene(path, allow_incomplete=True)
    [miss] = scene.incomplete
    assert miss.path == "/World/Link/Tip" and "/World/Link/Tip/mesh" in miss.what
    assert "/World/Link/Tip" in [s.path for s in scene.solids]     # its other shapes


def test_a_loose_mesh_on_a_stage_without_physics_is_refused(tmp_path):
    stage = new_stage()
    UsdGeom.Sphere.Define(stage, "/A")
    UsdGeom.Mesh.Define(stage, "/Loose")
    UsdGeom.Mesh.Define(stage, "/Shown").CreatePurposeAttr("render")
    with pytest.raises(SceneError, match="/Loose"):
        load_scene(_save(stage, tmp_path))


# ---------------------------------------------------------------- scale
def _bounds(tmp_path, stage, name):
    scene = load_scene(_save(stage, tmp_path, f"{name.strip('/')}.usda"))
    s = next(s for s in scene.solids if s.path == name)
    return s.solid.bounds()


def test_a_converter_box_is_a_scaled_unit_cube(tmp_path):
    stage = new_stage()
    c = UsdGeom.Cube.Define(stage, "/Table")
    c.GetSizeAttr().Set(1.0)
    _xform(stage, "/Table", translate=(0, 0, 0.7), orient=(0.9238795, 0, 0, 0.3826834),
           scale=(1.2, 0.8, 0.1))
    lo, hi = _bounds(tmp_path, stage, "/Table")
    R = Transform.from_euler("z", 45, degrees=True).matrix3
    half = np.abs(R) @ [0.6, 0.4, 0.05]
    np.testing.assert_allclose(hi, np.add([0, 0, 0.7], half), atol=1e-6)
    np.testing.assert_allclose(lo, np.subtract([0, 0, 0.7], half), atol=1e-6)


def test_cylinder_scaled_across_and_along_its_axis(tmp_path):
    stage = new_stage()
    c = UsdGeom.Cylinder.Define(stage, "/C")
    c.GetAxisAttr().Set("X")
    _xform(stage, "/C", scale=(3, 2, 2))                  # radius 2, height 6
    lo, hi = _bounds(tmp_path, stage, "/C")
    np.testing.assert_allclose(hi, [3, 2, 2], atol=1e-9)
    np.testing.assert_allclose(lo, [-3, -2, -2], atol=1e-9)
    c.GetAxisAttr().Set("Z")                              # now scaled unequally across
    with pytest.raises(SceneError) as info:
        load_scene(_save(stage, tmp_path, "bad.usda"))
    assert (info.value.prim, info.value.attribute) == ("/C", "xformOp:scale")


@pytest.mark.parametrize("kind", ["Sphere", "Capsule"])
def test_round_shapes_refuse_non_uniform_scale(tmp_path, kind):
    stage = new_stage()
    getattr(UsdGeom, kind).Define(stage, "/S")
    _xform(stage, "/S", scale=(1, 1, 2))
    with pytest.raises(SceneError, match="uniform") as info:
        load_scene(_save(stage, tmp_path))
    assert info.value.prim == "/S"


def test_a_shear_is_refused_naming_the_shape(tmp_path):
    stage = new_stage()
    _xform(stage, "/W", scale=(1, 2, 1))
    UsdGeom.Cube.Define(stage, "/W/Box")
    _xform(stage, "/W/Box", orient=(0.9659258, 0, 0, 0.2588190))   # 30 degrees about z
    with pytest.raises(SceneError, match="sheared") as info:
        load_scene(_save(stage, tmp_path))
    assert info.value.prim == "/W/Box"


def test_a_mirror_is_refused(tmp_path):
    stage = new_stage()
    UsdGeom.Cube.Define(stage, "/M")
    _xform(stage, "/M", scale=(-1, 1, 1))
    with pytest.raises(SceneError, match="mirrored") as info:
        load_scene(_save(stage, tmp_path))
    assert (info.value.prim, info.value.attribute) == ("/M", "xformOpOrder")


def test_scale_on_a_body_is_carried_by_its_shapes(tmp_path):
    """A robot scaled uniformly from millimetres: the body's pose is rigid,
    its shapes are scaled exactly, and the verdict is the unscaled one."""
    out = {}
    for s in (1.0, 0.001):
        stage = new_stage()
        _body(stage, "/R", scale=(s, s, s))
        _shape(stage, "Sphere", "/R/ball", translate=(0, 0, 0)).GetRadiusAttr().Set(1.0)
        _shape(stage, "Cube", "/R/box", translate=(1.5, 0, 0))
        _shape(stage, "Sphere", "/Other", translate=(3.1 * s, 0, 0)).GetRadiusAttr().Set(s)
        scene = load_scene(_save(stage, tmp_path, f"s{s}.usda"))
        body = next(b for b in scene.solids if b.path == "/R")
        assert body.solid.pose.is_identity
        np.testing.assert_allclose(body.solid.bounds()[1], [2.5 * s, s, s], rtol=1e-6)
        out[s] = [(p.a, p.b) for p in check(scene).frames[0].colliding]
    assert out[1.0] == out[0.001] == [("/Other", "/R")]


def test_a_sphere_entity_takes_a_uniform_scale_only(tmp_path):
    stage = new_stage()
    x = _xform(stage, "/S", scale=(2, 2, 2))
    x.GetPrim().CreateAttribute("cadlink:role", Sdf.ValueTypeNames.Token).Set("solid")
    e = UsdGeom.Xform.Define(stage, "/S/skin")
    e.AddTranslateOp().Set(Gf.Vec3d(0, 0, 1))
    e = e.GetPrim()
    e.CreateAttribute("cadlink:surface", Sdf.ValueTypeNames.Token).Set("sphere")
    e.CreateAttribute("cadlink:radius", Sdf.ValueTypeNames.Double).Set(1.0)
    [s] = load_scene(_save(stage, tmp_path)).solids
    assert s.solid.entities[0].surface.radius == pytest.approx(2.0)
    np.testing.assert_allclose(s.solid.bounds()[1], [2, 2, 4], atol=1e-9)
    x.GetOrderedXformOps()[2].Set(Gf.Vec3f(2, 2, 1))
    with pytest.raises(SceneError, match="uniform") as info:
        load_scene(_save(stage, tmp_path, "bad.usda"))
    assert (info.value.prim, info.value.attribute) == ("/S/skin", "cadlink:surface")
    assert "[2.0, 2.0, 1.0]" in str(info.value)


def _scaled_plate(tmp_path, scale):
    """A plate with two holes (planar faces with circular negative entities,
    cylinder walls) as a cadlink solid whose prim is scaled."""
    stage = new_stage()
    solid = plate_with_holes("/P", (2.0, 1.0), 0.2, ((-0.5, 0.0, 0.2), (0.5, 0.1, 0.15)))
    prim = author_solid(stage, solid)
    UsdGeom.Xformable(prim).AddScaleOp().Set(Gf.Vec3f(*scale))
    return solid, _save(stage, tmp_path, f"plate{scale}.usda")


def test_a_cadlink_solid_scaled_along_its_holes_is_exact(tmp_path):
    """Scaled 2.5 times along the hole axes: the top faces keep their
    circles, the walls stay cylinders; a point p is in the plate exactly
    when D p is in the scaled plate (ray parity on the exact entities)."""
    D = np.diag([1.0, 1.0, 2.5])
    plate, path = _scaled_plate(tmp_path, np.diag(D))
    [scaled] = load_scene(path).solids
    ctx = CollisionRequest().context(2.0)
    rng = np.random.default_rng(7)
    pts = rng.uniform([-1.1, -0.6, -0.15], [1.1, 0.6, 0.15], (150, 3))
    for p in pts:
        assert point_in_solid(p, plate, ctx) == point_in_solid(D @ p, scaled.solid, ctx), p
    np.testing.assert_allclose(scaled.solid.bounds()[1], [1.0, 0.5, 0.25], atol=1e-9)


def test_a_scale_that_makes_ellipses_is_refused_naming_the_entity(tmp_path):
    _, path = _scaled_plate(tmp_path, (1.5, 1.0, 1.0))
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert info.value.prim.startswith("/P/") and "[1.5, 1.0, 1.0]" in str(info.value)
    assert info.value.attribute in ("cadlink:loops:bulges", "cadlink:radius")


def test_a_box_of_planar_entities_takes_any_scale(tmp_path):
    stage = new_stage()
    prim = author_solid(stage, box_solid("/B", (1.0, 1.0, 1.0)))
    UsdGeom.Xformable(prim).AddScaleOp().Set(Gf.Vec3f(1.2, 0.8, 0.1))
    [b] = load_scene(_save(stage, tmp_path)).solids
    np.testing.assert_allclose(b.solid.bounds()[1], [0.6, 0.4, 0.05], atol=1e-9)
    # a cube of edge 0.1 at x = 0.66 clears the face at x = 0.6 by 0.01; at 0.64 it is in
    apart = box_solid("/C", (0.1, 0.1, 0.1), Transform.from_translation([0.66, 0, 0]))
    assert not check_solids(b.solid, apart).colliding
    into = box_solid("/D", (0.1, 0.1, 0.1), Transform.from_translation([0.64, 0, 0]))
    assert check_solids(b.solid, into).colliding


def test_the_bundled_cell_in_millimetres_plans_as_in_metres(tmp_path):
    """The robot cell (cadlink entity solids of every kind, UsdPhysics
    joints) referenced under a scale of 1000 on a millimetre stage: every
    step's verdicts are those of the cell in metres."""
    stage = new_stage(meters_per_unit=0.001)
    root = _xform(stage, "/Cell", scale=(1000, 1000, 1000)).GetPrim()
    root.GetReferences().AddReference(str(sample_path("robot_cell.usda")))
    path = _save(stage, tmp_path, "mm.usda")
    runs = {}
    for name, scene_path in (("m", sample_path("robot_cell.usda")), ("mm", path)):
        prog = load_program(load_scene(scene_path), sample_path("robot_cell.csv"))
        runs[name] = plan(prog, progress=False)
    m, mm = runs["m"], runs["mm"]

    def verdicts(run, prefix):
        return [sorted((p.a.removeprefix(prefix), p.b.removeprefix(prefix), p.kind)
                       for p in f.colliding) for f in run.frames]

    assert verdicts(m, "/World") == verdicts(mm, "/Cell") and any(verdicts(m, "/World"))
