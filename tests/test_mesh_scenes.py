"""Mesh solids in scenes and files (issue 16): collision ``Mesh`` prims and
``cadlink:meshFile`` solids checked exactly as their triangles, against the
same shapes authored as exact gprims; polygons, orientation and scale;
open meshes as surfaces; bad mesh data named; reports, crossval, layers."""

from __future__ import annotations

import json
import os
from importlib.util import find_spec

import numpy as np
import pytest
import trimesh
from pxr import Usd, UsdGeom, UsdPhysics

from cadlink import check, load_mesh, load_program, load_scene, plan
from cadlink.batch import Job, run_batch
from cadlink.cli import main
from cadlink.crossvalidation import crossval, crossval_report
from cadlink.detector import check_solids
from cadlink.entities import SceneError, Transform, box_solid
from cadlink.meshfiles import solid_triangles, triangulate
from cadlink.planning import plan_report
from cadlink.report import report
from cadlink.schema import validate_report
from cadlink.usd import author_solid, new_stage

# a cube [-h, h]^3: vertex i has x, y, z = bits 0, 1, 2 of i; quads wound
# counter-clockwise seen from outside (right-handed outward normals)
CORNERS = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], float) - 0.5
QUADS = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2],
                  [1, 3, 7, 5]])
TRIANGLES = np.concatenate([QUADS[:, [0, 1, 2]], QUADS[:, [0, 2, 3]]])


def _vec(v) -> str:
    return "(" + ", ".join(repr(float(x)) for x in v) + ")"


def _xform_ops(translate=(0, 0, 0), orient=(1, 0, 0, 0), scale=None) -> str:
    ops = (f"    double3 xformOp:translate = {_vec(translate)}\n"
           f"    quatd xformOp:orient = {_vec(orient)}\n")
    order = ['"xformOp:translate"', '"xformOp:orient"']
    if scale is not None:
        ops += f"    double3 xformOp:scale = {_vec(scale)}\n"
        order.append('"xformOp:scale"')
    return ops + f"    uniform token[] xformOpOrder = [{', '.join(order)}]\n"


def mesh_prim(name: str, points, counts, indices, *, orientation=None, api: str = "",
              extra: str = "", **ops) -> str:
    """A ``def Mesh`` block of a stage (USDA)."""
    pts = ", ".join(_vec(p) for p in np.asarray(points, float).reshape(-1, 3))
    head = f' (\n    prepend apiSchemas = [{api}]\n)' if api else ""
    body = (f"    point3f[] points = [{pts}]\n"
            f"    int[] faceVertexCounts = [{', '.join(str(int(c)) for c in counts)}]\n"
            f"    int[] faceVertexIndices = "
            f"[{', '.join(str(int(i)) for i in np.asarray(indices).ravel())}]\n")
    if orientation:
        body += f'    uniform token orientation = "{orientation}"\n'
    return f'def Mesh "{name}"{head}\n{{\n{body}{extra}{_xform_ops(**ops)}}}\n'


def cube_prim(name: str, size: float = 1.0, api: str = "", **ops) -> str:
    head = f' (\n    prepend apiSchemas = [{api}]\n)' if api else ""
    return f'def Cube "{name}"{head}\n{{\n    double size = {size!r}\n{_xform_ops(**ops)}}}\n'


def stage_text(*prims: str) -> str:
    return '#usda 1.0\n(\n    metersPerUnit = 1\n    upAxis = "Z"\n)\n\n' + "\n".join(prims)


def _write(tmp_path, text: str, name: str = "scene.usda") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _verdicts(path: str) -> list[tuple[str, str, bool, str | None]]:
    run = check(load_scene(path))
    return [(p.a, p.b, bool(p.colliding), p.kind if p.colliding else None)
            for p in run.frames[0].pairs]


def _random_placements(rng, n: int):
    """Poses of a small cube B around a unit box A (both rotated): in turn
    near A's centre (B inside A), about A's faces (crossing), anywhere."""
    out = []
    for k in range(n):
        qa, qb = rng.normal(size=4), rng.normal(size=4)
        reach = (0.2, 0.6, 1.5)[k % 3]
        out.append((qa / np.linalg.norm(qa), reach * rng.uniform(-0.9, 0.9, 3),
                    qb / np.linalg.norm(qb)))
    return out


# ----------------------------------------------------------- polygons
@pytest.mark.parametrize("start", range(6))
def test_an_l_shaped_polygon_is_ear_clipped_inside_itself(start):
    L = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0]], float)
    tris = triangulate(L, [6], np.roll(np.arange(6), -start))
    assert tris.shape == (4, 3)
    n = np.cross(L[tris[:, 1]] - L[tris[:, 0]], L[tris[:, 2]] - L[tris[:, 0]])
    assert (n[:, 2] > 0).all()                                # no triangle folded over
    assert np.isclose(0.5 * n[:, 2].sum(), 3.0)               # they tile the L
    centroids = L[tris].mean(axis=1)
    assert not ((centroids[:, 0] > 1) & (centroids[:, 1] > 1)).any()   # none in the notch


def test_convex_polygons_fan_and_left_handed_flips():
    P = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1]], float)
    right = triangulate(P, [4, 3], [0, 1, 2, 3, 0, 1, 4])
    np.testing.assert_array_equal(right, [[0, 1, 2], [0, 2, 3], [0, 1, 4]])
    np.testing.assert_array_equal(triangulate(P, [4, 3], [0, 1, 2, 3, 0, 1, 4], True),
                                  right[:, [0, 2, 1]])


def test_a_polygon_whose_edges_cross_is_refused():
    bowtie = np.array([[0, 0, 0], [1, 1, 0], [1, 0, 0], [0, 1, 0]], float)
    with pytest.raises(SceneError, match="not a simple polygon") as info:
        triangulate(bowtie, [4], range(4), file="f.usda", prim="/M")
    assert info.value.attribute == "faceVertexIndices"


# ----------------------------------------------------------- verdicts
VARIANTS = {
    # name: (counts, indices, orientation, scale)
    "triangles": ([3] * 12, TRIANGLES, None, None),
    "quads": ([4] * 6, QUADS, None, None),
    "leftHanded": ([3] * 12, TRIANGLES[:, [0, 2, 1]], "leftHanded", None),
    "scaled": ([3] * 12, TRIANGLES, None, (1.6, 0.7, 1.1)),
}


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_a_collision_mesh_box_checks_as_the_cube_does(tmp_path, variant):
    counts, indices, orientation, scale = VARIANTS[variant]
    rng = np.random.default_rng(16 + len(variant))
    kinds = set()
    for k, (qa, t, qb) in enumerate(_random_placements(rng, 8)):
        b = cube_prim("B", 0.3, translate=t, orient=qb)
        as_mesh = _write(tmp_path, stage_text(
            mesh_prim("A", CORNERS, counts, indices, orientation=orientation, orient=qa,
                      scale=scale), b), f"mesh{k}.usda")
        as_cube = _write(tmp_path, stage_text(cube_prim("A", 1.0, orient=qa, scale=scale), b),
                         f"cube{k}.usda")
        got, want = _verdicts(as_mesh), _verdicts(as_cube)
        assert got == want, (k, qa, t, qb)
        kinds |= {v[3] for v in want} if any(v[2] for v in want) else {None}
    assert {None, "surface"} <= kinds, kinds                 # the draws mean it
    assert scale is not None or "containment" in kinds, kinds
    [shape] = load_scene(as_mesh).mesh_shapes
    assert (shape.solid, shape.shape, shape.source) == ("/A", "/A", "prim")
    assert (shape.triangles, shape.dropped, shape.closed, shape.problem) == (12, 0, True, None)
    assert shape.polygons == len(counts)


def test_check_on_the_command_line_matches_two_cubes(tmp_path):
    rng = np.random.default_rng(7)
    statuses = set()
    for k, (qa, t, qb) in enumerate(_random_placements(rng, 4)):
        b = cube_prim("B", 0.3, translate=t, orient=qb)
        as_mesh = _write(tmp_path, stage_text(mesh_prim("A", CORNERS, [3] * 12, TRIANGLES,
                                                        orient=qa), b), f"m{k}.usda")
        as_cube = _write(tmp_path, stage_text(cube_prim("A", 1.0, orient=qa), b), f"c{k}.usda")
        jm, jc = tmp_path / f"m{k}.json", tmp_path / f"c{k}.json"
        sm = main(["check", as_mesh, "--json", str(jm), "-q", "--no-progress"])
        sc = main(["check", as_cube, "--json", str(jc), "-q", "--no-progress"])
        assert sm == sc
        statuses.add(sm)
        rm, rc = json.loads(jm.read_text()), json.loads(jc.read_text())
        strip = [[(p["a"], p["b"], p["colliding"], p["kind"], p["inside"]) for p in f["pairs"]]
                 for f in (rm, rc) for f in f["frames"]]
        assert strip[0] == strip[1]
        assert rc["meshes"] == [] and len(rm["meshes"]) == 1
        assert rm["meshes"][0]["checked_as"] == "solid"
    assert statuses <= {0, 1}


def test_a_box_mesh_under_a_rigid_body_joins_its_other_shapes(tmp_path):
    api = '"PhysicsCollisionAPI"'
    body = ('def Xform "Link" (\n    prepend apiSchemas = ["PhysicsRigidBodyAPI"]\n)\n{\n'
            + _xform_ops(translate=(0, 0, 1))
            + mesh_prim("hull", CORNERS, [4] * 6, QUADS, api=api, translate=(1, 0, 0))
            + cube_prim("knob", 0.5, api=api, translate=(-1, 0, 0)) + "}\n")
    near_mesh = cube_prim("Probe", 0.2, api=api, translate=(1.55, 0, 1))   # touches "hull" only
    path = _write(tmp_path, stage_text(body, near_mesh))
    scene = load_scene(path)
    [shape] = scene.mesh_shapes
    assert (shape.solid, shape.shape) == ("/Link", "/Link/hull")
    link = next(s for s in scene.solids if s.path == "/Link")
    assert len(link.solid.shells) == 2 and not link.solid.mesh_only
    [pair] = check(scene).frames[0].pairs
    assert pair.colliding and pair.kind == "surface"


def test_a_sheared_mesh_is_the_sheared_polyhedron(tmp_path):
    """A box mesh turned under a non-uniform scale (a shear no gprim takes)
    is exactly the parallelepiped ``M @ [-0.5, 0.5]^3``: its bounds, and
    probes clearly inside (containment) or outside (free) it."""
    q = (np.cos(np.pi / 8), 0.0, 0.0, np.sin(np.pi / 8))            # 45 degrees about z
    parent = ('def Xform "P"\n{\n' + _xform_ops(scale=(2.0, 1.0, 0.5))
              + mesh_prim("A", CORNERS, [4] * 6, QUADS, orient=q) + "}\n")
    c, s_ = np.cos(np.pi / 4), np.sin(np.pi / 4)
    M = np.diag([2.0, 1.0, 0.5]) @ np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])
    rng = np.random.default_rng(11)
    seen = set()
    for k, p in enumerate(rng.uniform(-1.3, 1.3, (10, 3)) * [1, 1, 0.4]):
        u = np.abs(np.linalg.solve(M, p)).max()
        reach = 0.02 * np.sqrt(3) * np.linalg.norm(np.linalg.inv(M), 2)   # the probe in u
        if abs(u - 0.5) <= reach:
            continue                                                   # too close to call
        path = _write(tmp_path, stage_text(parent, cube_prim("B", 0.04, translate=p)),
                      f"s{k}.usda")
        scene = load_scene(path)
        got = _verdicts(path)
        want = [("/B", "/P/A", True, "containment")] if u < 0.5 else []
        assert [v for v in got if v[2]] == want, (p, u)
        seen.add(u < 0.5)
    assert seen == {True, False}
    lo, hi = next(s for s in scene.solids if s.path == "/P/A").solid.bounds()
    world = CORNERS @ M.T
    np.testing.assert_allclose(lo, world.min(axis=0), atol=1e-6)   # float orient: 1e-7
    np.testing.assert_allclose(hi, world.max(axis=0), atol=1e-6)


# ----------------------------------------------------------- polygons in scenes
def _l_prism():
    """An L-shaped prism (area 3, height 1): two 6-gon caps, eight quads."""
    L = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float)
    pts = np.vstack([np.c_[L, np.zeros(6)], np.c_[L, np.ones(6)]])
    bottom, top = list(range(5, -1, -1)), list(range(6, 12))
    sides = [[i, (i + 1) % 6, (i + 1) % 6 + 6, i + 6] for i in range(6)]
    counts = [6, 6] + [4] * 6
    return pts, counts, np.concatenate([bottom, top, np.ravel(sides)])


def test_a_non_convex_face_stays_one_planar_face_and_the_notch_is_empty(tmp_path):
    pts, counts, idx = _l_prism()
    # in the notch, through the bottom plane: a fan of the bottom cap from
    # its corner (0, 2) would cover (1.4, 1.15)
    in_notch = cube_prim("B", 0.5, translate=(1.4, 1.4, 0.0))
    in_arm = cube_prim("C", 0.5, translate=(1.5, 0.5, 1.0))
    path = _write(tmp_path, stage_text(mesh_prim("L", pts, counts, idx), in_notch, in_arm))
    scene = load_scene(path)
    [shape] = scene.mesh_shapes
    assert (shape.triangles, shape.closed, shape.polygons) == (20, True, 8)
    L = next(s for s in scene.solids if s.path == "/L").solid
    V, F = solid_triangles(L)
    assert np.isclose(trimesh.Trimesh(V, F, process=False).volume, 3.0)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    top = np.isclose(V[F].mean(axis=1)[:, 2], 1.0)
    assert (n[top, 2] > 0).all()                               # no folded cap triangle
    colliding = {(p.a, p.b) for p in check(scene).frames[0].pairs if p.colliding}
    assert ("/C", "/L") in colliding and ("/B", "/L") not in colliding


def test_the_approximation_is_recorded_and_the_triangles_checked(tmp_path):
    pts, counts, idx = _l_prism()
    api = '"PhysicsCollisionAPI", "PhysicsMeshCollisionAPI"'
    approx = '    uniform token physics:approximation = "convexHull"\n'
    path = _write(tmp_path, stage_text(
        mesh_prim("L", pts, counts, idx, api=api, extra=approx),
        cube_prim("B", 0.5, api='"PhysicsCollisionAPI"', translate=(1.5, 1.5, 0.5))))
    scene = load_scene(path)
    assert scene.mesh_shapes[0].approximation == "convexHull"
    assert not any(p.colliding for p in check(scene).frames[0].pairs)   # a hull would hit
    out = tmp_path / "r.json"
    assert main(["check", path, "--json", str(out), "--no-progress"]) == 0
    assert json.loads(out.read_text())["meshes"][0]["approximation"] == "convexHull"


# ----------------------------------------------------------- open and degenerate
def test_an_open_mesh_is_a_surface_solid_said_so(tmp_path, capsys):
    open_box = TRIANGLES[np.r_[0:5, 6:11]]                      # the +x face removed
    inside = cube_prim("B", 0.3)                                # wholly inside the box
    crossing = cube_prim("C", 0.3, translate=(-0.5, 0, 0))      # through the -x face
    through_hole = cube_prim("D", 0.3, translate=(0.5, 0, 0))   # through the missing one
    path = _write(tmp_path, stage_text(mesh_prim("A", CORNERS, [3] * 10, open_box),
                                       inside, crossing, through_hole))
    scene = load_scene(path)
    [shape] = scene.mesh_shapes
    assert not shape.closed and shape.checked_as == "surface"
    assert "open edge" in shape.problem
    colliding = {(p.a, p.b) for p in check(scene).frames[0].pairs if p.colliding}
    assert ("/A", "/C") in colliding and ("/A", "/B") not in colliding   # no containment
    assert ("/A", "/D") not in colliding
    out = tmp_path / "r.json"
    assert main(["check", path, "--json", str(out), "--no-progress"]) == 1
    text = capsys.readouterr().out
    assert "checked as a surface" in text and "no containment" in text
    rep = json.loads(out.read_text())
    assert rep["meshes"][0]["checked_as"] == "surface" and rep["meshes"][0]["problem"]
    validate_report(rep)


def test_degenerate_triangles_are_dropped_and_counted(tmp_path):
    pts = np.vstack([CORNERS, (CORNERS[4] + CORNERS[5]) / 2])  # 8: on the 4-5 edge
    extra = np.array([[0, 0, 1], [4, 5, 8]])                    # a repeated index; collinear
    tris = np.concatenate([TRIANGLES, extra])
    path = _write(tmp_path, stage_text(mesh_prim("A", pts, [3] * 14, tris),
                                       cube_prim("B", 0.3, translate=(0.5, 0, 0))))
    scene = load_scene(path)
    [shape] = scene.mesh_shapes
    assert (shape.triangles, shape.dropped, shape.polygons) == (12, 2, 14)
    assert shape.closed
    assert check(scene).frames[0].pairs[0].colliding


# ----------------------------------------------------------- bad input
def _bad_inputs(tmp_path):
    ok = (CORNERS, [3] * 12, TRIANGLES)
    nan = CORNERS.copy()
    nan[3, 1] = np.nan
    wrong = TRIANGLES.copy()
    wrong[5, 2] = 8
    return {
        "index out of range": (mesh_prim("A", CORNERS, [3] * 12, wrong), "faceVertexIndices"),
        "NaN point": (mesh_prim("A", nan, *ok[1:]), "points"),
        "counts not summing": (mesh_prim("A", CORNERS, [3] * 11, TRIANGLES), "faceVertexCounts"),
        "count below 3": (mesh_prim("A", CORNERS, [2, 4] + [3] * 11, TRIANGLES),
                          "faceVertexCounts"),
        "missing mesh file": ('def Xform "A"\n{\n    uniform token cadlink:role = "solid"\n'
                              '    asset cadlink:meshFile = @nowhere.stl@\n}\n',
                              "cadlink:meshFile"),
        "unreadable mesh file": ('def Xform "A"\n{\n    uniform token cadlink:role = "solid"\n'
                                 '    asset cadlink:meshFile = @garbage.stl@\n}\n',
                                 "cadlink:meshFile"),
        "deforming points": (mesh_prim("A", CORNERS, *ok[1:]).replace(
            "    point3f[] points = ",
            f"    point3f[] points.timeSamples = {{ 0: [{', '.join(map(_vec, CORNERS))}], "
            f"1: [{', '.join(map(_vec, 1.1 * CORNERS))}] }}\n    point3f[] unused = "),
            "points"),
    }


@pytest.mark.parametrize("case", sorted(_bad_inputs(None)))
def test_bad_mesh_data_is_exit_2_naming_the_attribute_and_writes_nothing(tmp_path, capsys,
                                                                         case):
    text, attribute = _bad_inputs(tmp_path)[case]
    (tmp_path / "garbage.stl").write_bytes(b"solid x\nfacet normal nonsense\n")
    path = _write(tmp_path, stage_text(text, cube_prim("B", 0.3)))
    out, layer = tmp_path / "r.json", tmp_path / "out.usda"
    status = main(["check", path, "--json", str(out), "--out", str(layer), "--no-progress"])
    err = capsys.readouterr().err
    assert status == 2, err
    assert path in err and "/A" in err and attribute in err, err
    assert "Traceback" not in err
    assert not out.exists() and not layer.exists()


def test_an_empty_collision_mesh_is_listed_never_dropped(tmp_path):
    path = _write(tmp_path, stage_text('def Mesh "A"\n{\n}\n', cube_prim("B", 0.3)))
    with pytest.raises(SceneError, match="/A"):
        load_scene(path)
    scene = load_scene(path, allow_incomplete=True)
    assert [r.path for r in scene.incomplete] == ["/A"]


def test_a_role_mesh_is_never_collision_geometry(tmp_path):
    role = mesh_prim("M", CORNERS, [3] * 12, TRIANGLES).replace(
        "    point3f[]", '    uniform token cadlink:role = "mesh"\n    point3f[]', 1)
    path = _write(tmp_path, stage_text(role, cube_prim("B", 0.3), cube_prim("C", 0.3,
                                                                              translate=(5, 0, 0))))
    scene = load_scene(path)
    assert [s.path for s in scene.solids] == ["/B", "/C"] and scene.mesh_shapes == []


# ----------------------------------------------------------- mesh files
@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".off", ".glb"])
def test_mesh_files_through_cadlink_mesh_file_and_load_mesh(tmp_path, suffix):
    box = trimesh.creation.box(extents=(1000.0, 1000.0, 1000.0))     # millimetres
    f = tmp_path / f"part{suffix}"
    box.export(str(f))
    solid = load_mesh(f, name="part")
    [tm] = solid.meshes
    assert solid.mesh_only and tm.closed and len(tm.triangles) == 12
    probe = box_solid("probe", [300.0, 300.0, 300.0])
    for t in ([600.0, 0, 0], [700.0, 0, 0], [0, 0, 0]):
        want = check_solids(box_solid("cube", [1000.0] * 3), probe, pose_b=Transform(None, t))
        got = check_solids(solid, probe, pose_b=Transform(None, t))
        assert (got.colliding, got.kind) == (want.colliding, want.kind), t
    scene = ('def Xform "A"\n{\n    uniform token cadlink:role = "solid"\n'
             f'    asset cadlink:meshFile = @./part{suffix}@\n'
             '    double3 cadlink:meshScale = (0.001, 0.001, 0.001)\n}\n')
    rng = np.random.default_rng(3)
    for k, (qa, t, qb) in enumerate(_random_placements(rng, 3)):
        b = cube_prim("B", 0.3, translate=t, orient=qb)
        as_file = _write(tmp_path, stage_text(scene.replace("}\n", _xform_ops(orient=qa) + "}\n"),
                                              b), f"file{k}.usda")
        as_cube = _write(tmp_path, stage_text(cube_prim("A", 1.0, orient=qa), b), f"cube{k}.usda")
        assert _verdicts(as_file) == _verdicts(as_cube)
    [shape] = load_scene(as_file).mesh_shapes
    assert shape.source == "file" and os.path.samefile(shape.file, f) and shape.closed


def test_a_mesh_file_solid_is_shown_by_its_own_triangles(tmp_path):
    trimesh.creation.box(extents=(1, 1, 1)).export(str(tmp_path / "part.stl"))
    text = stage_text('def Xform "A"\n{\n    uniform token cadlink:role = "solid"\n'
                      '    asset cadlink:meshFile = @part.stl@\n}\n',
                      mesh_prim("M", CORNERS, [3] * 12, TRIANGLES, translate=(0.8, 0, 0)))
    path = _write(tmp_path, text)
    layer = tmp_path / "out.usda"
    assert main(["check", path, "--out", str(layer), "-q", "--no-progress"]) == 1
    stage = Usd.Stage.Open(str(layer))
    shown = UsdGeom.Mesh(stage.GetPrimAtPath("/A/cadlink_display"))
    assert len(shown.GetFaceVertexCountsAttr().Get()) == 12          # no re-tessellation
    assert not stage.GetPrimAtPath("/M/cadlink_display")              # the Mesh prim itself
    colour = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/M")).GetPrimvar("displayColor").Get()
    assert tuple(colour[0]) == (1.0, 0.0, 0.0)


def test_crossval_compares_a_mesh_solid_as_its_own_mesh(tmp_path):
    path = _write(tmp_path, stage_text(mesh_prim("A", CORNERS, [3] * 12, TRIANGLES),
                                       cube_prim("B", 0.3, translate=(0.55, 0, 0))))
    run = crossval(load_scene(path), [0.1, 0.01], progress=False)
    rep = crossval_report(run)
    validate_report(rep)
    [pair] = rep["frames"][0]["pairs"]
    assert pair["exact"] is True
    assert [m["source"] for m in pair["mesh"]] == ["mesh/tessellation"] * 2
    assert all(m["class"] == "agree" for m in pair["mesh"])


def test_reports_list_mesh_shapes_and_follow_the_schema(tmp_path, capsys):
    path = _write(tmp_path, stage_text(mesh_prim("A", CORNERS, [4] * 6, QUADS),
                                       cube_prim("B", 0.3, translate=(3, 0, 0))))
    rep = report(check(load_scene(path)))
    validate_report(rep)
    [m] = rep["meshes"]
    assert m == {"solid": "/A", "shape": "/A", "source": "prim", "file": None, "polygons": 6,
                 "triangles": 12, "dropped": 0, "closed": True, "problem": None,
                 "approximation": None, "self_intersections": m["self_intersections"],
                 "checked_as": "solid"}
    assert main(["describe", path]) == 0
    out = capsys.readouterr().out
    assert "/A: 12 triangles" in out and "checked as a solid" in out


def test_a_layer_read_back_keeps_its_display_meshes_out_of_the_solids(tmp_path):
    """A rigid body of entity solids gets a display Mesh in an annotated
    layer; read back as a scene (no CollisionAPI: every Mesh would be
    collision geometry) the body is unchanged."""
    stage = new_stage(str(tmp_path / "cell.usda"))
    UsdPhysics.RigidBodyAPI.Apply(UsdGeom.Xform.Define(stage, "/Link").GetPrim())
    author_solid(stage, box_solid("box", [1.0, 1.0, 1.0]), "/Link/box")
    UsdGeom.Cube.Define(stage, "/B").GetSizeAttr().Set(0.3)
    stage.GetRootLayer().Save()
    layer = tmp_path / "out.usda"
    assert main(["check", str(tmp_path / "cell.usda"), "--out", str(layer), "-q",
                 "--no-progress"]) == 1
    assert Usd.Stage.Open(str(layer)).GetPrimAtPath("/Link/cadlink_display").IsA(UsdGeom.Mesh)
    back = load_scene(str(layer))
    assert [s.path for s in back.solids] == ["/B", "/Link"] and back.mesh_shapes == []
    link = next(s for s in back.solids if s.path == "/Link").solid
    assert len(link.shells) == 1 and not link.mesh_only


@pytest.mark.parametrize(("offset", "crossing"), [((0.3, 0.4, 0.2), True), ((1.5, 0, 0), False)])
def test_self_intersecting_meshes_are_reported(tmp_path, offset, crossing):
    """Two boxes in one Mesh prim: each watertight, so the mesh is closed
    edge by edge, but overlapping boxes cross each other's triangles."""
    pytest.importorskip("cadlink.detector.meshes", reason="the mesh detector (issue 16)")
    pts = np.vstack([CORNERS, CORNERS + np.asarray(offset)])
    tris = np.vstack([TRIANGLES, TRIANGLES + 8])
    path = _write(tmp_path, stage_text(mesh_prim("A", pts, [3] * 24, tris),
                                       cube_prim("B", 0.3, translate=(5, 0, 0))))
    [shape] = load_scene(path).mesh_shapes
    assert shape.self_intersections is not None
    assert (shape.self_intersections > 0) == crossing


# ----------------------------------------------------------- plan and batch
def _hinged_cell(folder, link: str) -> str:
    """A link (a unit box scaled to a 1 x 0.1 x 0.1 bar) hinged at its end
    on a base, a post in its sweep at 45 degrees: ``link`` is ``"mesh"`` (a
    collision Mesh) or ``"cube"`` (the same bar as a scaled Cube)."""
    stage = Usd.Stage.CreateNew(str(folder / f"{link}.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.Xform.Define(stage, "/World")
    UsdGeom.Cube.Define(stage, "/World/Base").CreateSizeAttr(0.2)
    if link == "mesh":
        m = UsdGeom.Mesh.Define(stage, "/World/Link")
        m.CreatePointsAttr([tuple(p) for p in CORNERS])
        m.CreateFaceVertexCountsAttr([4] * 6)
        m.CreateFaceVertexIndicesAttr(QUADS.ravel().tolist())
        bar = UsdGeom.Xformable(m)
    else:
        cube = UsdGeom.Cube.Define(stage, "/World/Link")
        cube.CreateSizeAttr(1.0)
        bar = UsdGeom.Xformable(cube)
    bar.AddTranslateOp().Set((0.5, 0.0, 0.0))
    bar.AddScaleOp().Set((1.0, 0.1, 0.1))
    post = UsdGeom.Cube.Define(stage, "/World/Post")
    post.CreateSizeAttr(0.1)
    post.AddTranslateOp().Set((0.7 * np.cos(np.pi / 4), 0.7 * np.sin(np.pi / 4), 0.0))
    j = UsdPhysics.RevoluteJoint.Define(stage, "/World/J1")
    j.CreateBody0Rel().SetTargets(["/World/Base"])
    j.CreateBody1Rel().SetTargets(["/World/Link"])
    j.CreateLocalPos0Attr((0.0, 0.0, 0.0))
    j.CreateLocalPos1Attr((-0.5, 0.0, 0.0))
    j.CreateAxisAttr("Z")
    stage.GetRootLayer().Save()
    (folder / "sweep.csv").write_text("time,J1\n0,0\n18,90\n")
    return str(folder / f"{link}.usda")


def test_a_mesh_link_plans_and_batches_as_the_cube_link(tmp_path):
    runs = {}
    for link in ("mesh", "cube"):
        scene = load_scene(_hinged_cell(tmp_path, link))
        runs[link] = plan(load_program(scene, str(tmp_path / "sweep.csv"), dt=1.0),
                          progress=False)
    steps = {k: [sorted((p.a, p.b) for p in f.pairs if p.colliding) for f in r.frames]
             for k, r in runs.items()}
    assert steps["mesh"] == steps["cube"]
    hit = [k for k, s in enumerate(steps["mesh"]) if s]
    assert hit and hit[0] > 0 and hit[-1] < len(steps["mesh"]) - 1   # it hits, in the middle
    first = {}
    for link in ("mesh", "cube"):
        scene = load_scene(str(tmp_path / f"{link}.usda"))
        run = plan(load_program(scene, str(tmp_path / "sweep.csv"), dt=6.0), progress=False,
                   continuous=True, resolution=0.1)
        first[link] = [seg.first_collision for seg in run.segments]
    assert first["mesh"] == first["cube"] and any(t is not None for t in first["mesh"])
    out = tmp_path / "batch"
    out.mkdir()
    job = Job(scene=str(tmp_path / "mesh.usda"), trajectory=str(tmp_path / "sweep.csv"),
              dt=1.0, margin=None, name="mesh")
    [res] = run_batch([job], out, workers=1, chunk=4)
    assert res.status == "ok", res.error
    got = json.loads((out / "mesh.json").read_text())
    ref = json.loads(json.dumps(plan_report(runs["mesh"], job.trajectory)))
    assert got["frames"] == ref["frames"] and got["meshes"] == ref["meshes"]
    assert got["meshes"][0]["solid"] == "/World/Link"


def test_a_dae_file_needs_pycollada_and_says_so(tmp_path):
    """DAE goes through trimesh's pycollada reader (``cadlink[dae]``);
    without it the error names the package."""
    f = tmp_path / "part.dae"
    if find_spec("collada") is None:
        f.write_text('<?xml version="1.0"?><COLLADA '
                     'xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1"/>')
        with pytest.raises(SceneError, match="pycollada"):
            load_mesh(f)
        return
    trimesh.creation.box(extents=(1, 1, 1)).export(str(f))
    [tm] = load_mesh(f).meshes
    assert tm.closed and len(tm.triangles) == 12
