"""UsdGeom.NurbsPatch prims read as exact ``nurbs`` entities: USD's point
order (u fastest), weights, forms, ranges, transforms, trim curves, and every
malformed attribute a clean exit 2 naming it."""

from __future__ import annotations

import re

import numpy as np
import pytest
from pxr import Gf, Sdf, UsdGeom, UsdPhysics, Vt

from cadlink.cli import main
from cadlink.entities import (
    CurveRevolution,
    Entity,
    Nurbs,
    NurbsCurve,
    Offset,
    Region,
    SceneError,
    Solid,
)
from cadlink.scene import load_scene
from cadlink.usd import author_solid, new_stage

W45 = np.sqrt(0.5)


def _net(nu=4, nv=3):
    """A curved, non-square net, ``(nu, nv, 3)``: x from u, y from v."""
    u = np.linspace(0, 3, nu)
    v = np.linspace(0, 2, nv)
    return np.array([[[a, b, 0.2 * np.sin(a + 2 * b)] for b in v] for a in u])


def _patch(stage, path, net, uk, vk, p=2, q=2, weights=None, **extra):
    """Author a NurbsPatch with USD's point order: u varying fastest."""
    nu, nv = net.shape[:2]
    patch = UsdGeom.NurbsPatch.Define(stage, path)
    patch.CreateUVertexCountAttr(nu)
    patch.CreateVVertexCountAttr(nv)
    patch.CreateUOrderAttr(p + 1)
    patch.CreateVOrderAttr(q + 1)
    patch.CreateUKnotsAttr(Vt.DoubleArray(list(map(float, uk))))
    patch.CreateVKnotsAttr(Vt.DoubleArray(list(map(float, vk))))
    pts = net.transpose(1, 0, 2).reshape(-1, 3)          # v slow, u fast
    patch.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, x)) for x in pts]))
    if weights is not None:
        patch.CreatePointWeightsAttr(Vt.DoubleArray(
            list(map(float, np.asarray(weights).T.reshape(-1)))))
    for name, value in extra.items():
        getattr(patch, f"Create{name}Attr")(value)
    return patch


UK = [0, 0, 0, 0.4, 1, 1, 1]
VK = [0, 0, 0, 1, 1, 1]


def _f32(net):
    return net.astype(np.float32).astype(float)


def test_points_are_read_u_fastest_and_agree_with_nurbs(tmp_path):
    net = _net()
    stage = new_stage(str(tmp_path / "patch.usda"))
    _patch(stage, "/World/Sheet", net, UK, VK)
    stage.Save()
    scene = load_scene(tmp_path / "patch.usda")
    (s,) = scene.solids
    assert s.path == "/World/Sheet" and not s.solid.closed
    (e,) = s.solid.entities
    ref = Nurbs(2, 2, UK, VK, _f32(net))
    assert e.surface == ref
    np.testing.assert_array_equal(e.surface.net, _f32(net))
    # corners of a clamped net are its corner points: u runs along x
    np.testing.assert_allclose(e.surface.points([0, 1, 0], [0, 0, 1]),
                               _f32(net)[[0, -1, 0], [0, 0, -1]], atol=1e-15)


def test_weights_forms_ranges_and_transforms(tmp_path):
    # a rational quarter... full cylinder: a periodic (closed) circle in u, a line in v
    ang = np.arange(9) * np.pi / 4
    f = np.where(np.arange(9) % 2, 1 / W45, 1.0)
    circle = np.column_stack([f * np.cos(ang), f * np.sin(ang)])
    net = np.stack([np.column_stack([circle, np.full(9, z)]) for z in (0.0, 2.0)], axis=1)
    w = np.stack([np.where(np.arange(9) % 2, W45, 1.0)] * 2, axis=1)
    uk = [0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4]
    stage = new_stage(str(tmp_path / "cyl.usda"))
    patch = _patch(stage, "/World/Tube", net, uk, [0, 0, 1, 1], 2, 1, w,
                   UForm=UsdGeom.Tokens.periodic, VRange=Gf.Vec2d(0.25, 0.75))
    xf = UsdGeom.Xformable(patch)
    xf.AddTranslateOp().Set(Gf.Vec3d(1, 2, 3))
    xf.AddScaleOp().Set(Gf.Vec3f(2, 2, 3))
    stage.Save()
    (s,) = load_scene(tmp_path / "cyl.usda").solids
    (e,) = s.solid.entities
    assert e.surface.periods[0] == 4.0 and e.surface.periods[1] is None
    assert e.region.v_range == (0.25, 0.75) or tuple(e.region.v_range) == (0.25, 0.75)
    u = np.linspace(0, 4, 33)
    world = s.solid.pose.apply(e.frame.apply(e.surface.points(u, np.full(33, 0.5))))
    # radius 2 (scaled), axis through (1, 2), height 0.5 * 2 * 3 + 3
    np.testing.assert_allclose(np.hypot(world[:, 0] - 1, world[:, 1] - 2), 2.0, rtol=1e-7)
    np.testing.assert_allclose(world[:, 2], 6.0, rtol=1e-7)


def test_a_patch_in_a_cadlink_solid_and_under_a_rigid_body(tmp_path):
    net = _net()
    stage = new_stage(str(tmp_path / "both.usda"))
    solid = UsdGeom.Xform.Define(stage, "/World/Part")
    solid.GetPrim().CreateAttribute("cadlink:role", Sdf.ValueTypeNames.Token).Set("solid")
    solid.GetPrim().CreateAttribute("cadlink:closed", Sdf.ValueTypeNames.Bool).Set(False)
    p = _patch(stage, "/World/Part/Face", net, UK, VK)
    UsdGeom.Xformable(p).AddTranslateOp().Set(Gf.Vec3d(0, 0, 5))
    body = UsdGeom.Xform.Define(stage, "/World/Link")
    UsdPhysics.RigidBodyAPI.Apply(body.GetPrim())
    q = _patch(stage, "/World/Link/Skin", net, UK, VK)
    UsdPhysics.CollisionAPI.Apply(q.GetPrim())
    UsdPhysics.CollisionAPI.Apply(solid.GetPrim())
    stage.Save()
    scene = load_scene(tmp_path / "both.usda")
    by = {s.path: s for s in scene.solids}
    assert set(by) == {"/World/Part", "/World/Link"}
    (a,) = by["/World/Part"].solid.entities
    np.testing.assert_allclose(a.surface.net, _f32(net) + np.array([0, 0, 5.0]))
    (b,) = by["/World/Link"].solid.entities
    assert b.surface == Nurbs(2, 2, UK, VK, _f32(net))


def _ball_and_sheet(tmp_path, z):
    net = np.array([[[x, y, 0.0] for y in (-2.0, 0.0, 2.0)] for x in (-2.0, 0.0, 1.0, 2.0)])
    stage = new_stage(str(tmp_path / f"ball{z}.usda"))
    _patch(stage, "/World/Sheet", net, UK, VK)
    ball = UsdGeom.Sphere.Define(stage, "/World/Ball")
    ball.CreateRadiusAttr(1.0)
    ball.AddTranslateOp().Set(Gf.Vec3d(0.3, -0.2, z))
    stage.Save()
    return tmp_path / f"ball{z}.usda"


@pytest.mark.parametrize("z, status", [(0.5, 1), (1.01, 0)])
def test_a_sheet_through_a_ball_collides(tmp_path, capsys, z, status):
    assert main(["check", str(_ball_and_sheet(tmp_path, z)), "--no-progress"]) == status
    assert "Traceback" not in capsys.readouterr().err


def _trimmed(stage, path, loops, ranges=None):
    """A flat patch over [0, 1]^2 trimmed by ``loops``: lists of NurbsCurve."""
    net = np.array([[[x, y, 0.0] for y in (0.0, 1.0)] for x in (0.0, 1.0)])
    patch = _patch(stage, path, net, [0, 0, 1, 1], [0, 0, 1, 1], 1, 1)
    curves = [c for loop in loops for c in loop]
    patch.CreateTrimCurveCountsAttr(Vt.IntArray([len(lp) for lp in loops]))
    patch.CreateTrimCurveOrdersAttr(Vt.IntArray([c.degree + 1 for c in curves]))
    patch.CreateTrimCurveVertexCountsAttr(Vt.IntArray([len(c.weights) for c in curves]))
    patch.CreateTrimCurveKnotsAttr(Vt.DoubleArray([float(k) for c in curves for k in c.knots]))
    if ranges is None:
        ranges = [c.domain for c in curves]
    patch.CreateTrimCurveRangesAttr(Vt.Vec2dArray([Gf.Vec2d(*r) for r in ranges]))
    hom = [(*(p * w), w) for c in curves for p, w in zip(c.control_points, c.weights,
                                                          strict=True)]
    patch.CreateTrimCurvePointsAttr(Vt.Vec3dArray([Gf.Vec3d(*map(float, h)) for h in hom]))
    return patch


def _circle(center, r):
    ang = np.arange(9) * np.pi / 4
    f = np.where(np.arange(9) % 2, 1 / W45, 1.0)
    pts = np.asarray(center) + r * np.column_stack([f * np.cos(ang), f * np.sin(ang)])
    return NurbsCurve(2, [0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4], pts,
                      np.where(np.arange(9) % 2, W45, 1.0))


def test_trim_curves_become_nurbs_loops(tmp_path):
    stage = new_stage(str(tmp_path / "trim.usda"))
    hole = _circle([0.5, 0.5], 0.3)
    _trimmed(stage, "/World/Washer", [[hole]])
    stage.Save()
    (s,) = load_scene(tmp_path / "trim.usda").solids
    (e,) = s.solid.entities
    (loop,) = e.region.loops
    assert loop.has_curves and len(loop.points) >= 3
    inside = e.region.contains(np.array([[0.5, 0.5], [0.5, 0.79], [0.05, 0.05], [0.5, 0.81]]))
    assert list(np.asarray(inside, dtype=bool)) == [True, True, False, False]


def test_a_trim_range_takes_part_of_a_curve(tmp_path):
    # a loop of two pieces of one circle (the ranges split it at t = 1.5)
    stage = new_stage(str(tmp_path / "half.usda"))
    c = _circle([0.5, 0.5], 0.3)
    _trimmed(stage, "/World/Cut", [[c, c]], ranges=[(0.0, 1.5), (1.5, 4.0)])
    stage.Save()
    (s,) = load_scene(tmp_path / "half.usda").solids
    (loop,) = s.solid.entities[0].region.loops
    assert len(loop.points) >= 3
    np.testing.assert_allclose(loop.points[0], [0.8, 0.5], atol=1e-15)


# --------------------------------------------------------------------------
# malformed attributes: exit 2 naming the attribute
# --------------------------------------------------------------------------
def _set(patch, name, value, type_name=None):
    if type_name is None:
        patch.GetPrim().GetAttribute(name).Set(value)


def _retype(path, name, value, type_name):
    """Author ``name`` as ``type_name`` in the file (USD's API refuses to
    author a schema attribute with another type)."""
    line = f"{type_name} {name} = {value}"
    text, n = re.subn(rf"\n(\s*)(uniform )?\S+ {re.escape(name)} = [^\n]*",
                      lambda m: f"\n{m.group(1)}{line}", path.read_text())
    if not n:
        text = re.sub(r"(def NurbsPatch \"\w+\"\n\s*\{)", lambda m: f"{m.group(1)}\n{line}",
                      text)
    assert line in text
    path.write_text(text)


BAD = [
    ("uVertexCount", 5, None, "points"),
    ("uVertexCount", 1, None, "uVertexCount"),
    ("uOrder", 1, None, "uOrder"),
    ("vOrder", 9, None, "vKnots"),
    ("uKnots", Vt.DoubleArray([0, 0, 0, 0.4, 1, 1]), None, "uKnots"),
    ("uKnots", Vt.DoubleArray([0, 0, 0, 1.4, 1, 1, 1]), None, "uKnots"),
    ("vKnots", Vt.DoubleArray([0, 0, 0, float("nan"), 1, 1]), None, "vKnots"),
    ("pointWeights", Vt.DoubleArray([1.0] * 11), None, "pointWeights"),
    ("pointWeights", Vt.DoubleArray([1.0] * 11 + [-1.0]), None, "pointWeights"),
    ("uForm", "periodic", None, "uForm"),
    ("uForm", '"wobbly"', "uniform token", "uForm"),
    ("uRange", Gf.Vec2d(0.5, 1.5), None, "uRange"),
    ("uOrder", '"three"', "string", "uOrder"),
    ("uKnots", '"many"', "string", "uKnots"),
    ("points", '[(0, 0)]', "float2[]", "points"),
]


@pytest.mark.parametrize("name, value, type_name, named", BAD)
def test_malformed_patch_attributes_exit_2_naming_them(tmp_path, capsys, name, value,
                                                       type_name, named):
    stage = new_stage(str(tmp_path / "bad.usda"))
    patch = _patch(stage, "/World/Sheet", _net(), UK, VK)
    _set(patch, name, value, type_name)
    stage.Save()
    if type_name is not None:
        _retype(tmp_path / "bad.usda", name, value, type_name)
    with pytest.raises(SceneError) as err:
        load_scene(tmp_path / "bad.usda")
    assert err.value.attribute == named and err.value.prim == "/World/Sheet", str(err.value)
    status = main(["check", str(tmp_path / "bad.usda"), "--no-progress"])
    out = capsys.readouterr().err
    assert status == 2 and named in out and "/World/Sheet" in out and "Traceback" not in out


def test_a_missing_attribute_is_named(tmp_path):
    stage = new_stage(str(tmp_path / "bad.usda"))
    patch = _patch(stage, "/World/Sheet", _net(), UK, VK)
    patch.GetPrim().RemoveProperty("vKnots")
    stage.Save()
    with pytest.raises(SceneError) as err:
        load_scene(tmp_path / "bad.usda")
    assert err.value.attribute == "vKnots"


TRIM_BAD = [
    ("trimCurve:counts", Vt.IntArray([0]), "trimCurve:counts"),
    ("trimCurve:orders", Vt.IntArray([3, 3]), "trimCurve:orders"),
    ("trimCurve:orders", Vt.IntArray([1]), "trimCurve:orders"),
    ("trimCurve:vertexCounts", Vt.IntArray([8]), "trimCurve:vertexCounts"),
    ("trimCurve:knots", Vt.DoubleArray([0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4]), "trimCurve:knots"),
    ("trimCurve:knots", Vt.DoubleArray([0, 0, 0, 1, 1, 2, 0, 3, 3, 4, 4, 4]), "trimCurve:knots"),
    ("trimCurve:ranges", Vt.Vec2dArray([Gf.Vec2d(0, 5)]), "trimCurve:ranges"),
    ("trimCurve:ranges", Vt.Vec2dArray([Gf.Vec2d(0, 3)]), "trimCurve:points"),   # open loop
    ("trimCurve:points", Vt.Vec3dArray([Gf.Vec3d(0.5, 0.5, 1)] * 8), "trimCurve:points"),
    ("trimCurve:points", Vt.Vec3dArray([Gf.Vec3d(0.5, 0.5, 1)] * 8 + [Gf.Vec3d(0.5, 0.5, 0)]),
     "trimCurve:points"),
]


@pytest.mark.parametrize("name, value, named", TRIM_BAD)
def test_malformed_trim_curves_exit_2_naming_them(tmp_path, capsys, name, value, named):
    stage = new_stage(str(tmp_path / "bad.usda"))
    patch = _trimmed(stage, "/World/Washer", [[_circle([0.5, 0.5], 0.3)]])
    _set(patch, name, value)
    stage.Save()
    status = main(["check", str(tmp_path / "bad.usda"), "--no-progress"])
    out = capsys.readouterr().err
    assert status == 2 and named in out and "/World/Washer" in out and "Traceback" not in out, out


def test_curve_revolution_and_offset_entities_round_trip_through_usd(tmp_path):
    c = _circle([3.0, 0.0], 0.8)           # a torus: the circle in the xz plane, revolved
    ring = np.column_stack([c.control_points[:, 0], np.zeros(9), c.control_points[:, 1]])
    torus = CurveRevolution(2, c.knots, ring, c.weights, curve_periodic=True)
    sheet = Offset(Nurbs(2, 2, UK, VK, _net()), -0.25)
    solid = Solid("/World/Ring", [Entity(torus, Region(), name="/World/Ring/skin"),
                                  Entity(sheet, Region(), name="/World/Ring/sheet")],
                  closed=False)
    stage = new_stage(str(tmp_path / "ring.usda"))
    author_solid(stage, solid)
    stage.Save()
    (s,) = load_scene(tmp_path / "ring.usda").solids
    assert [e.surface for e in s.solid.entities] == [torus, sheet]


def _segment(a, b):
    return NurbsCurve(1, [0, 0, 1, 1], [a, b])


@pytest.mark.parametrize("centre, status", [((0.5, 0.5), 0), ((0.12, 0.12), 1)])
def test_a_ball_in_a_washers_hole_is_free(tmp_path, capsys, centre, status):
    corners = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    outer = [_segment(corners[i], corners[(i + 1) % 4]) for i in range(4)]
    stage = new_stage(str(tmp_path / "washer.usda"))
    _trimmed(stage, "/World/Washer", [outer, [_circle([0.5, 0.5], 0.3)]])
    ball = UsdGeom.Sphere.Define(stage, "/World/Ball")
    ball.CreateRadiusAttr(0.1)
    ball.AddTranslateOp().Set(Gf.Vec3d(*centre, 0.0))
    stage.Save()
    assert main(["check", str(tmp_path / "washer.usda"), "--no-progress"]) == status
    assert "Traceback" not in capsys.readouterr().err
