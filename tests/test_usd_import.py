"""USD import (cadlink.scene.load_scene) against the scene contract."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics, Vt

from cadlink.entities import (
    Bicubic,
    Catenoid,
    Cone,
    Cylinder,
    Entity,
    Loop,
    Plane,
    Region,
    Revolution,
    Ruled,
    SceneError,
    Solid,
    Sphere,
    Torus,
    Transform,
    circle_loop,
    plate_with_holes,
    rectangle_loop,
)
from cadlink.scene import Scene, load_scene
from cadlink.usd import author_solid, new_stage

POSE = Transform.from_rotvec([0.3, -0.2, 0.5], [0.5, -1.0, 2.0])
FRAME = Transform.from_rotvec([0.1, 0.2, -0.3], [1.0, 2.0, 3.0])


def _save(stage: Usd.Stage, tmp_path, name: str = "scene.usda") -> str:
    path = str(tmp_path / name)
    stage.GetRootLayer().Export(path)
    return path


def _roundtrip(tmp_path, *solids: Solid) -> Scene:
    stage = new_stage()
    for s in solids:
        author_solid(stage, s)
    return load_scene(_save(stage, tmp_path))


# ---------------------------------------------------------------- entities
def _cases() -> dict[str, list[Entity]]:
    t = np.linspace(0.0, 2.0, 7)
    rng = np.random.default_rng(5)
    win = Loop([[0.2, -0.5], [1.5, -0.4], [1.2, 0.8], [0.5, 0.3]], [0.0, 0.4, -0.3, 0.0])
    return {
        "plane ranges": [Entity(Plane(), Region((-1.0, 2.0), (-0.5, 0.5)))],
        "plane loops bulges": [Entity(Plane(), Region(loops=[win]))],
        "plane several loops": [Entity(Plane(), Region(
            (-1.5, 1.5), None, [rectangle_loop(-2, 2, -1, 1), circle_loop(0.4, (0.5, 0.1)),
                                Loop([[-1.5, -0.5], [-0.5, -0.5], [-1.0, 0.5]])]))],
        "cylinder ranges": [Entity(Cylinder(1.2), Region((0.5, 4.0), (-1.0, 1.0)))],
        "cylinder window": [Entity(Cylinder(1.2), Region(loops=[win]))],
        "cone": [Entity(Cone(0.8, 0.3), Region(v_range=(-0.5, 1.0)))],
        "sphere": [Entity(Sphere(1.5), Region(v_range=(0.2, np.pi / 2)))],
        "torus": [Entity(Torus(2.0, 0.6), Region((-1.0, 2.0), (4.0, 6.0)))],
        "catenoid": [Entity(Catenoid(0.5), Region(v_range=(-1.0, 0.8)))],
        "revolution": [Entity(Revolution(t, np.column_stack([1.2 + 0.4 * np.sin(2 * t), t])))],
        "ruled": [Entity(Ruled(t, np.column_stack([np.cos(t), np.sin(t), 0.3 * t]),
                               np.column_stack([0.2 * t, np.ones_like(t), 1 + 0 * t])),
                         Region(v_range=(-0.5, 1.0)))],
        "bezier": [Entity(Bicubic(rng.normal(size=(16, 3)), "bezier"))],
        "hermite": [Entity(Bicubic(rng.normal(size=(16, 3)), "hermite"),
                           Region((0.1, 0.9), (0.0, 0.7)))],
    }


CASES = _cases()


def _compare(py: Entity, got: Entity, py_pose: Transform, got_pose: Transform, seed=0):
    rng = np.random.default_rng(seed)
    assert got.surface == py.surface
    assert got.sign == py.sign
    assert got.kind == py.kind
    np.testing.assert_allclose(got.rect, py.rect, rtol=0, atol=1e-12)
    r = py.rect
    pad = 0.2 * np.array([r[1] - r[0], r[3] - r[2]])
    uv = np.column_stack([rng.uniform(r[0] - pad[0], r[1] + pad[0], 400),
                          rng.uniform(r[2] - pad[1], r[3] + pad[1], 400)])
    inside = py.contains(uv)
    assert inside.any() and not inside.all()
    np.testing.assert_array_equal(got.contains(uv), inside)
    u, v = rng.uniform(r[0], r[1], 50), rng.uniform(r[2], r[3], 50)
    np.testing.assert_allclose(got.points(u, v, got_pose), py.points(u, v, py_pose),
                               rtol=0, atol=1e-10)


@pytest.mark.parametrize("case", sorted(CASES))
def test_entity_roundtrip(tmp_path, case):
    ents = [Entity(e.surface, e.region, name=f"/World/S/e{i}", frame=FRAME)
            for i, e in enumerate(CASES[case])]
    solid = Solid("/World/S", ents, POSE, closed=False)
    scene = _roundtrip(tmp_path, solid)
    [ss] = scene.solids
    assert ss.path == "/World/S" and not ss.solid.closed
    assert ss.solid.pose.isclose(POSE, 1e-12)
    assert scene.poses()["/World/S"].isclose(POSE, 1e-12)
    got = {e.name: e for e in ss.solid.entities}
    assert sorted(got) == sorted(e.name for e in ents)
    for e in ents:
        assert got[e.name].frame.isclose(FRAME, 1e-12)
        _compare(e, got[e.name], POSE, ss.solid.pose)


def test_negative_entities_with_hosts(tmp_path):
    plate = plate_with_holes("/World/Plate", (2.0, 1.0), 0.2,
                             ((-0.5, 0.0, 0.2), (0.5, 0.1, 0.15)), POSE)
    scene = _roundtrip(tmp_path, plate)
    [ss] = scene.solids
    assert ss.solid.closed
    got = {e.name: e for e in ss.solid.entities}
    assert len(ss.solid.negatives) == 4 and len(ss.solid.positives) == 8
    for e in plate.entities:
        g = got[e.name]
        _compare(e, g, POSE, ss.solid.pose)
        if e.is_negative:
            assert g.host is got[e.host.name]
            assert g.frame.isclose(g.host.frame, 0)
            assert [h.name for h in ss.solid.holes(g.host)] == [
                h.name for h in plate.holes(e.host)]


def test_attributes_of_other_namespaces_are_ignored(tmp_path):
    stage = new_stage()
    solid = Solid("/S", [Entity(Sphere(1.0), name="/S/ball")])
    author_solid(stage, solid)
    ball = stage.GetPrimAtPath("/S/ball")
    ball.CreateAttribute("other:radius", Sdf.ValueTypeNames.Double).Set(-5.0)
    ball.CreateAttribute("radius", Sdf.ValueTypeNames.Double).Set(-5.0)
    [ss] = load_scene(_save(stage, tmp_path)).solids
    assert ss.solid.entities[0].surface == Sphere(1.0)
    assert ss.gprims == [] and ss.mesh is None


def test_mesh_and_gprims(tmp_path):
    stage = new_stage()
    author_solid(stage, Solid("/S", [Entity(Sphere(1.0), name="/S/ball")], POSE))
    UsdGeom.Xform.Define(stage, "/S/Geo").AddTranslateOp().Set(Gf.Vec3d(0, 0, 1))
    m = UsdGeom.Mesh.Define(stage, "/S/Geo/mesh")
    m.GetPrim().CreateAttribute("cadlink:role", Sdf.ValueTypeNames.Token, custom=False,
                                variability=Sdf.VariabilityUniform).Set("mesh")
    pts = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0)]
    m.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*p) for p in pts]))
    m.CreateFaceVertexCountsAttr([4, 3])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3, 1, 4, 2])
    UsdGeom.Cube.Define(stage, "/S/Geo/box")          # a gprim under a solid: not a solid
    scene = load_scene(_save(stage, tmp_path))
    [ss] = scene.solids
    assert sorted(ss.gprims) == ["/S/Geo/box", "/S/Geo/mesh"]
    verts, faces = ss.mesh
    np.testing.assert_allclose(verts, np.add(pts, [0, 0, 1]))
    np.testing.assert_array_equal(faces, [[0, 1, 2], [0, 2, 3], [1, 4, 2]])


# ---------------------------------------------------------------- native gprims
ANGLES = [10.0, 20.0, 30.0]
OFFSET = [1.0, 2.0, 3.0]
AXES = {"X": [1.0, 0, 0], "Y": [0, 1.0, 0], "Z": [0, 0, 1.0]}


def _place(gprim) -> Transform:
    x = UsdGeom.Xformable(gprim)
    x.AddTranslateOp().Set(Gf.Vec3d(*OFFSET))
    x.AddRotateXYZOp().Set(Gf.Vec3f(*ANGLES))
    return Transform.from_euler("xyz", ANGLES, degrees=True, translation=OFFSET)


def _closed_form(kind, pose, size=None, radius=None, height=None, axis="Z"):
    R, c = pose.matrix3, pose.translation
    if kind == "cube":
        half = size / 2 * np.abs(R).sum(axis=1)
        return c - half, c + half
    if kind == "sphere":
        return c - radius, c + radius
    a = R @ AXES[axis]
    disc = radius * np.sqrt(np.clip(1 - a * a, 0, None))
    ends = [c + a * height / 2, c - a * height / 2]
    if kind == "cylinder":
        lo, hi = np.minimum(*ends) - disc, np.maximum(*ends) + disc
    elif kind == "capsule":
        lo, hi = np.minimum(*ends) - radius, np.maximum(*ends) + radius
    else:  # cone: apex at +h/2, base disc at -h/2
        apex, base = ends
        lo, hi = np.minimum(apex, base - disc), np.maximum(apex, base + disc)
    return lo, hi


def test_native_cube_and_sphere(tmp_path):
    stage = new_stage()
    cube = UsdGeom.Cube.Define(stage, "/World/Cube")
    cube.CreateSizeAttr(3.0)
    pc = _place(cube)
    sph = UsdGeom.Sphere.Define(stage, "/World/Ball")
    sph.CreateRadiusAttr(2.0)
    ps = _place(sph)
    UsdGeom.Cube.Define(stage, "/World/Unit")            # size fallback 2
    scene = load_scene(_save(stage, tmp_path))
    s = {x.path: x for x in scene.solids}
    assert sorted(s) == ["/World/Ball", "/World/Cube", "/World/Unit"]
    assert len(s["/World/Cube"].solid.entities) == 6
    assert len(s["/World/Ball"].solid.entities) == 1
    assert s["/World/Cube"].gprims == ["/World/Cube"]
    assert s["/World/Cube"].solid.pose.isclose(pc, 1e-7)
    for path, want in (("/World/Cube", _closed_form("cube", pc, size=3.0)),
                       ("/World/Ball", _closed_form("sphere", ps, radius=2.0)),
                       ("/World/Unit", (-np.ones(3), np.ones(3)))):
        got = s[path].solid.bounds()
        np.testing.assert_allclose(got[0], want[0], atol=1e-6)
        np.testing.assert_allclose(got[1], want[1], atol=1e-6)


@pytest.mark.parametrize("axis", ["X", "Y", "Z"])
@pytest.mark.parametrize("kind,schema,count", [("cylinder", UsdGeom.Cylinder, 3),
                                               ("cone", UsdGeom.Cone, 2),
                                               ("capsule", UsdGeom.Capsule, 3)])
def test_native_axisymmetric(tmp_path, kind, schema, count, axis):
    stage = new_stage()
    g = schema.Define(stage, "/World/G")
    g.CreateRadiusAttr(0.7)
    g.CreateHeightAttr(2.5)
    g.CreateAxisAttr(axis)
    pose = _place(g)
    [ss] = load_scene(_save(stage, tmp_path)).solids
    assert len(ss.solid.entities) == count
    lo, hi = ss.solid.bounds()
    want = _closed_form(kind, pose, radius=0.7, height=2.5, axis=axis)
    np.testing.assert_allclose(lo, want[0], atol=1e-6)
    np.testing.assert_allclose(hi, want[1], atol=1e-6)
    # the entities' own (enclosing) boxes hold it; their points stay inside it
    boxes = [e.bounds(ss.solid.pose) for e in ss.solid.entities]
    assert np.all(np.min([b[0] for b in boxes], 0) <= want[0] + 1e-9)
    assert np.all(np.max([b[1] for b in boxes], 0) >= want[1] - 1e-9)
    rng = np.random.default_rng(2)
    for e in ss.solid.entities:
        r = e.rect
        uv = np.column_stack([rng.uniform(r[0], r[1], 300), rng.uniform(r[2], r[3], 300)])
        uv = uv[e.contains(uv)]
        p = e.points(uv[:, 0], uv[:, 1], ss.solid.pose)
        assert np.all(p >= want[0] - 1e-9) and np.all(p <= want[1] + 1e-9)


def test_gprims_under_a_role_are_not_native_solids(tmp_path):
    stage = new_stage()
    x = UsdGeom.Xform.Define(stage, "/M").GetPrim()
    x.CreateAttribute("cadlink:role", Sdf.ValueTypeNames.Token).Set("mesh")
    UsdGeom.Cube.Define(stage, "/M/Cube")
    UsdGeom.Sphere.Define(stage, "/Ball")
    assert [s.path for s in load_scene(_save(stage, tmp_path)).solids] == ["/Ball"]


# ---------------------------------------------------------------- poses and time
def test_animated_poses_and_time_samples(tmp_path):
    stage = new_stage()
    arm = UsdGeom.Xform.Define(stage, "/World/Arm")
    op = arm.AddTranslateOp()
    for t, x in ((0, 0.0), (10, 1.0), (20, 4.0)):
        op.Set(Gf.Vec3d(x, 0, 0), t)
    author_solid(stage, Solid("/World/Arm/Link", [Entity(Sphere(0.5), name="/World/Arm/Link/s")],
                              Transform.from_translation([0, 1, 0])))
    cube = UsdGeom.Cube.Define(stage, "/World/Other")
    cop = cube.AddTranslateOp()
    cop.Set(Gf.Vec3d(0, 0, 0), 15)
    cop.Set(Gf.Vec3d(0, 0, 3), 25)
    UsdGeom.Xform.Define(stage, "/World/Idle").AddTranslateOp().Set(Gf.Vec3d(0, 0, 0), 99)
    scene = load_scene(_save(stage, tmp_path))
    assert scene.time_samples() == [0.0, 10.0, 15.0, 20.0, 25.0]
    for t, x in ((0, 0.0), (10, 1.0), (20, 4.0), (5, 0.5), (15, 2.5)):
        p = scene.poses(t)["/World/Arm/Link"]
        np.testing.assert_allclose(p.translation, [x, 1, 0], atol=1e-12)
        np.testing.assert_allclose(p.matrix3, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(scene.poses(20.0)["/World/Other"].translation, [0, 0, 1.5])
    a, other = scene.posed(10)
    assert a.name == "/World/Arm/Link" and np.allclose(a.pose.translation, [1, 1, 0])
    assert other.name == "/World/Other" and np.allclose(other.pose.translation, 0)
    # the default time (no default value authored): USD holds the first sample
    np.testing.assert_allclose(scene.poses()["/World/Arm/Link"].translation, [0, 1, 0])


def test_nested_solids_are_separate(tmp_path):
    stage = new_stage()
    outer = Solid("/A", [Entity(Sphere(2.0), name="/A/skin")], POSE)
    author_solid(stage, outer)
    author_solid(stage, Solid("/A/B", [Entity(Sphere(0.5), name="/A/B/skin")],
                              Transform.from_translation([0, 0, 1])))
    scene = load_scene(_save(stage, tmp_path))
    s = {x.path: x for x in scene.solids}
    assert [e.name for e in s["/A"].solid.entities] == ["/A/skin"]
    assert [e.name for e in s["/A/B"].solid.entities] == ["/A/B/skin"]
    want = POSE @ Transform.from_translation([0, 0, 1])
    assert s["/A/B"].solid.pose.isclose(want, 1e-12)


def test_reference_and_instances(tmp_path):
    part = new_stage()
    plate = plate_with_holes("/Part", (2.0, 1.0), 0.2, ((0.0, 0.0, 0.2),))
    author_solid(part, plate)
    part.SetDefaultPrim(part.GetPrimAtPath("/Part"))
    ref = _save(part, tmp_path, "part.usda")
    stage = new_stage()
    for name, x, inst in (("Ref", 0.0, False), ("I1", 5.0, True), ("I2", 10.0, True)):
        p = UsdGeom.Xform.Define(stage, f"/World/{name}")
        p.GetPrim().GetReferences().AddReference("./part.usda")
        p.AddTranslateOp().Set(Gf.Vec3d(x, 0, 0))
        p.GetPrim().SetInstanceable(inst)
    assert ref.endswith("part.usda")
    scene = load_scene(_save(stage, tmp_path))
    s = {x.path: x for x in scene.solids}
    assert sorted(s) == ["/World/I1", "/World/I2", "/World/Ref"]
    for name, x in (("Ref", 0.0), ("I1", 5.0), ("I2", 10.0)):
        ss = s[f"/World/{name}"]
        assert len(ss.solid.entities) == len(plate.entities)
        assert len(ss.solid.negatives) == 2
        for e in ss.solid.negatives:
            assert e.host.name.startswith(f"/World/{name}/")
        np.testing.assert_allclose(ss.solid.pose.translation, [x, 0, 0])
        np.testing.assert_allclose(scene.poses()[ss.path].translation, [x, 0, 0])
        got = {e.name.rsplit("/", 1)[1]: e for e in ss.solid.entities}
        for e in plate.entities:
            _compare(e, got[e.name.rsplit("/", 1)[1]],
                     Transform.from_translation([x, 0, 0]), ss.solid.pose)


@pytest.mark.parametrize("mpu,up", [(0.001, "Y"), (1.0, "Z")])
def test_units_and_up_axis(tmp_path, mpu, up):
    stage = new_stage(meters_per_unit=mpu, up_axis=up)
    UsdGeom.Sphere.Define(stage, "/S")
    scene = load_scene(_save(stage, tmp_path))
    assert scene.meters_per_unit == mpu and scene.up_axis == up


def test_uniform_scale_above_a_sphere_is_exact(tmp_path):
    stage = new_stage()
    UsdGeom.Xform.Define(stage, "/W").AddScaleOp().Set(Gf.Vec3f(2, 2, 2))
    UsdGeom.Sphere.Define(stage, "/W/S")
    [s] = load_scene(_save(stage, tmp_path)).solids
    assert s.solid.entities[0].surface.radius == pytest.approx(2.0, rel=1e-7)
    assert s.solid.pose.is_identity


def test_scale_animated_in_later_is_rejected_at_that_time(tmp_path):
    stage = new_stage()
    op = UsdGeom.Sphere.Define(stage, "/S").AddScaleOp()
    op.Set(Gf.Vec3f(1, 1, 1), 0)
    op.Set(Gf.Vec3f(1, 1, 3), 10)
    scene = load_scene(_save(stage, tmp_path))
    scene.poses(0)
    with pytest.raises(SceneError) as info:
        scene.poses(10)
    assert (info.value.prim, info.value.attribute) == ("/S", "xformOpOrder")


# ---------------------------------------------------------------- filters
def _two_solids(stage):
    for name in ("A", "B", "C"):
        author_solid(stage, Solid(f"/W/{name}", [Entity(Sphere(1.0), name=f"/W/{name}/s")]))


def test_filtered_pairs_api(tmp_path):
    stage = new_stage()
    _two_solids(stage)
    api = UsdPhysics.FilteredPairsAPI.Apply(stage.GetPrimAtPath("/W/A"))
    api.CreateFilteredPairsRel().SetTargets([Sdf.Path("/W/B/s")])   # inside a solid
    scene = load_scene(_save(stage, tmp_path))
    assert scene.filtered == {frozenset(("/W/A", "/W/B"))}
    api.CreateFilteredPairsRel().SetTargets([Sdf.Path("/W/C"), Sdf.Path("/W/A")])
    scene = load_scene(_save(stage, tmp_path, "other.usda"))
    assert scene.filtered == {frozenset(("/W/A", "/W/C"))}          # no self pair


def test_reload_of_a_changed_file(tmp_path):
    stage = new_stage()
    UsdGeom.Sphere.Define(stage, "/A")
    path = _save(stage, tmp_path)
    first = load_scene(path)
    UsdGeom.Sphere.Define(stage, "/B")
    _save(stage, tmp_path)
    assert [s.path for s in load_scene(path).solids] == ["/A", "/B"]
    assert first.file == path


@pytest.mark.parametrize("enabled,filtered", [(None, True), (False, True), (True, False)])
def test_joints_filter_unless_collision_enabled(tmp_path, enabled, filtered):
    stage = new_stage()
    _two_solids(stage)
    j = UsdPhysics.RevoluteJoint.Define(stage, "/W/J")
    j.CreateBody0Rel().SetTargets([Sdf.Path("/W/A")])
    j.CreateBody1Rel().SetTargets([Sdf.Path("/W/C")])
    if enabled is not None:
        j.CreateCollisionEnabledAttr(enabled)
    scene = load_scene(_save(stage, tmp_path))
    assert scene.filtered == ({frozenset(("/W/A", "/W/C"))} if filtered else set())


# ---------------------------------------------------------------- bad input
def _bad(tmp_path, edit, solid=None, name="bad.usda"):
    stage = new_stage()
    solid = solid or Solid("/W/S", [Entity(Cylinder(1.0), Region(v_range=(0, 1)),
                                           name="/W/S/side")])
    author_solid(stage, solid)
    edit(stage)
    path = _save(stage, tmp_path, name)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    err = info.value
    assert err.file == path
    assert path in str(err)
    if err.prim is not None:
        assert err.prim in str(err)
    if err.attribute is not None:
        assert err.attribute in str(err)
    return err


def _attr(stage, prim, name):
    return stage.GetPrimAtPath(prim).GetAttribute(name)


def test_bad_unknown_surface(tmp_path):
    err = _bad(tmp_path, lambda st: _attr(st, "/W/S/side", "cadlink:surface").Set("blob"))
    assert (err.prim, err.attribute) == ("/W/S/side", "cadlink:surface")


def test_bad_radius(tmp_path):
    err = _bad(tmp_path, lambda st: _attr(st, "/W/S/side", "cadlink:radius").Set(-1.0))
    assert (err.prim, err.attribute) == ("/W/S/side", "cadlink:radius")
    assert "-1" in err.message


def test_bad_two_vertex_loop(tmp_path):
    solid = Solid("/W/S", [Entity(Plane(), Region(loops=[rectangle_loop(0, 1, 0, 1)]),
                                  name="/W/S/face")])

    def edit(st):
        _attr(st, "/W/S/face", "cadlink:loops:points").Set(
            Vt.Vec2dArray([Gf.Vec2d(0, 0), Gf.Vec2d(1, 0)]))
        _attr(st, "/W/S/face", "cadlink:loops:counts").Set(Vt.IntArray([2]))

    err = _bad(tmp_path, edit, solid)
    assert (err.prim, err.attribute) == ("/W/S/face", "cadlink:loops:points")


def test_bad_negative_without_host(tmp_path):
    plate = plate_with_holes("/W/S")
    neg = plate.negatives[0].name
    err = _bad(tmp_path, lambda st: st.GetPrimAtPath(neg).RemoveProperty("cadlink:host"),
               plate)
    assert (err.prim, err.attribute) == (neg, "cadlink:host")


def test_bad_non_finite_range(tmp_path):
    err = _bad(tmp_path, lambda st: _attr(st, "/W/S/side", "cadlink:vRange").Set(
        Gf.Vec2d(0.0, float("inf"))))
    assert (err.prim, err.attribute) == ("/W/S/side", "cadlink:vRange")


def test_bad_missing_vrange(tmp_path):
    err = _bad(tmp_path, lambda st: st.GetPrimAtPath("/W/S/side").RemoveProperty(
        "cadlink:vRange"))
    assert (err.prim, err.attribute) == ("/W/S/side", "cadlink:vRange")


def test_bad_bicubic_15_points(tmp_path):
    net = np.random.default_rng(1).normal(size=(16, 3))
    solid = Solid("/W/S", [Entity(Bicubic(net, "bezier"), name="/W/S/patch")])
    err = _bad(tmp_path, lambda st: _attr(st, "/W/S/patch", "cadlink:controlPoints").Set(
        Vt.Vec3dArray([Gf.Vec3d(*p) for p in net[:15]])), solid)
    assert (err.prim, err.attribute) == ("/W/S/patch", "cadlink:controlPoints")


def test_bad_sign_and_role_tokens(tmp_path):
    def sign(st):
        st.GetPrimAtPath("/W/S/side").CreateAttribute(
            "cadlink:sign", Sdf.ValueTypeNames.Token).Set("neutral")

    err = _bad(tmp_path, sign)
    assert (err.prim, err.attribute) == ("/W/S/side", "cadlink:sign")
    err = _bad(tmp_path, lambda st: _attr(st, "/W/S", "cadlink:role").Set("solidish"),
               name="role.usda")
    assert (err.prim, err.attribute) == ("/W/S", "cadlink:role")


def test_bad_scaled_entity_and_positive_host(tmp_path):
    solid = plate_with_holes("/W/S")
    top = next(e.name for e in solid.positives if e.name.endswith("zPlus"))

    def scale(st):
        UsdGeom.Xformable(st.GetPrimAtPath(top)).AddScaleOp().Set(Gf.Vec3f(1, 2, 1))

    err = _bad(tmp_path, scale, solid)
    assert (err.prim, err.attribute) == (top, "xformOpOrder")

    def host(st):
        st.GetPrimAtPath("/W/S/side").CreateRelationship("cadlink:host").SetTargets(
            [Sdf.Path("/W/S/side")])

    err = _bad(tmp_path, host, name="host.usda")
    assert (err.prim, err.attribute) == ("/W/S/side", "cadlink:host")


@pytest.mark.parametrize("schema,attr", [(UsdGeom.Cube, "size"), (UsdGeom.Sphere, "radius"),
                                         (UsdGeom.Cylinder, "height"),
                                         (UsdGeom.Capsule, "radius")])
def test_bad_native_dimensions(tmp_path, schema, attr):
    def edit(st):
        schema.Define(st, "/W/G").GetPrim().GetAttribute(attr).Set(0.0)

    err = _bad(tmp_path, edit)
    assert (err.prim, err.attribute) == ("/W/G", attr)


def test_bad_missing_file(tmp_path):
    path = str(tmp_path / "nope.usda")
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert (info.value.file, info.value.prim, info.value.attribute) == (path, None, None)
    assert path in str(info.value)


def test_bad_not_usd(tmp_path):
    path = tmp_path / "garbage.usda"
    path.write_text("this is { not USD at all\n")
    with pytest.raises(SceneError) as info:
        load_scene(str(path))
    assert (info.value.file, info.value.prim, info.value.attribute) == (str(path), None, None)
    assert str(path) in str(info.value)
