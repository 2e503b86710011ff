"""A URDF robot whose links collide as STL meshes, converted by NVIDIA's
``urdf-usd-converter`` and planned in the bundled die set (issue 16).

``assets/robots/mesh_arm.urdf`` (meshes written by ``assets/robots/mesh_arm.py``,
converted by ``make_assets.py``, the USD under ``converted/mesh_urdf``) stands
on the floor in front of ``samples/die_set.usda``. The ground truth is
computed here without cadlink:

- poses: MuJoCo's forward kinematics of the URDF itself (``mj_kinematics``),
  the collision origins and mesh scales read from the URDF's XML;
- geometry: the STL files themselves (the links *are* these polyhedra: no
  tessellation error on the robot's side) and the die set's solids from their
  closed-form dimensions (``samples/make_die_set.py``), each as two manifold3d
  polyhedra that bracket it: an *inner* one inside the solid by at least
  ``BAND`` (inscribed polygons of a radius ``BAND`` smaller; a hole's
  circumscribed polygon of a radius ``BAND`` larger) and an *outer* one that
  contains it with ``BAND`` to spare;
- verdict: a link meeting the inner polyhedron (manifold3d's boolean
  intersection has volume) penetrates the solid by more than ``BAND``; a link
  missing the outer one clears it by more than ``BAND``. The program is chosen
  so that every (link, obstacle) pair at every step is one or the other — no
  near tie — and every pair of links is either clearly overlapping (volume
  above ``MIN_VOLUME``) or clear by more than ``LINK_GAP`` (manifold3d's
  ``min_gap``).

The test cell references the die set at ``/World`` and the robot at
``/World/Robot`` (translated to y = -1.05, turned 90 degrees about z, so the
arm at pan 0 points along +y at the punch). The die set's native Cylinders get
``PhysicsCollisionAPI`` in the cell: the converted robot uses that API, and on
such a stage only prims with it are collision geometry (docs/scene.md).
"""

from __future__ import annotations

import importlib.util
import json
import xml.etree.ElementTree as ET
from functools import cache
from pathlib import Path

import manifold3d
import mujoco
import numpy as np
import trimesh
from pxr import Gf, Usd, UsdGeom, UsdPhysics
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from cadlink import load_program, load_scene
from cadlink.bundled import sample_path
from cadlink.cli import main
from cadlink.usd import new_stage

ROBOTS = Path(__file__).parent / "assets" / "robots"
URDF = ROBOTS / "mesh_arm.urdf"
MESH_USD = ROBOTS / "converted" / "mesh_urdf" / "mesh_arm.usda"
ROBOT_AT = (0.0, -1.05, 0.0)          # /World/Robot's translate
ROBOT_YAW = 90.0                      # and its rotateZ, degrees
JOINTS = ["pan", "lift", "elbow", "wrist"]
LINKS = ["base_link", "turret_link", "upper_link", "fore_link", "tool_link"]
ROBOT_PATH = "/World/Robot/Geometry/base_link/turret_link/upper_link/fore_link/tool_link"
BAND = 1e-4                           # the bracket's margin on each side of a solid's surface
SEGMENTS = 720                        # polygon sides for the brackets' circles
MIN_VOLUME = 1e-9                     # m^3: a link-link overlap this large is no tie
LINK_GAP = 1e-3                       # a free link pair is at least this far apart
DT = 0.5
#: (time, pan, lift, elbow, wrist) in degrees: the arm swings left towards
#: guide post PostB, points its tool's tip (the cone's apex, a mesh vertex) at
#: the post's axis 0.5 mm short of its surface (free), at the next step (the
#: waypoint 2.25, kept between the --dt steps) 0.5 mm into it, then drives
#: into it; dips the tool 15 mm into the sheet; raises its fore link and tool
#: into the ram's punch and its tool into the upper plate; swings sideways,
#: off the die set, and lowers its upper arm into its own base (a link-link
#: collision), raises it again and comes home.
WAYPOINTS = [
    (0.0, 0.0, 0.0, 0.0, 0.0),
    (1.0, -40.0, 0.0, 0.0, 0.0),
    (2.0, -55.4915, -20.0, -29.3682, 49.3682),
    (2.25, -55.4915, -20.0, -29.1792, 49.1792),
    (3.0, -60.0, 5.0, -5.0, 0.0),
    (4.0, 0.0, -25.204, 54.861, 60.343),
    (5.0, 0.0, -10.0, 0.0, 0.0),
    (6.0, 0.0, -55.0, -20.0, 0.0),
    (7.0, 90.0, 0.0, 0.0, 0.0),
    (8.0, 90.0, 60.0, -60.0, 0.0),
    (9.0, 90.0, 0.0, 0.0, 0.0),
    (10.0, 0.0, 0.0, 0.0, 0.0),
]


def _rpy(rpy) -> np.ndarray:
    """URDF's roll-pitch-yaw: fixed axes x, then y, then z."""
    return Rotation.from_euler("xyz", rpy).as_matrix()


@cache
def _collisions() -> dict[str, tuple[manifold3d.Manifold, np.ndarray]]:
    """Each link's collision mesh as a manifold in its STL frame, and the
    4x4 transform (origin and scale, from the URDF) into the link frame."""
    out = {}
    for link in ET.parse(URDF).getroot().iter("link"):
        col = link.find("collision")
        if col is None:
            continue
        origin, mesh = col.find("origin"), col.find("geometry/mesh")
        M = np.eye(4)
        M[:3, :3] = _rpy([float(v) for v in origin.get("rpy", "0 0 0").split()])
        M[:3, 3] = [float(v) for v in origin.get("xyz", "0 0 0").split()]
        M[:3, :3] = M[:3, :3] * [float(v) for v in mesh.get("scale", "1 1 1").split()]
        tm = trimesh.load(URDF.parent / mesh.get("filename"))   # welded, as STL is not
        man = manifold3d.Manifold(manifold3d.Mesh(np.asarray(tm.vertices, np.float32),
                                                  np.asarray(tm.faces, np.uint32)))
        assert man.status() == manifold3d.Error.NoError and man.volume() > 0, link.get("name")
        out[link.get("name")] = (man, M)
    return out


def _robot_frame() -> np.ndarray:
    R = np.eye(4)
    R[:3, :3] = Rotation.from_euler("z", ROBOT_YAW, degrees=True).as_matrix()
    R[:3, 3] = ROBOT_AT
    return R


def link_poses(q_deg) -> dict[str, np.ndarray]:
    """World 4x4 poses of the links at joint values ``q_deg`` (degrees), by
    MuJoCo's kinematics of the URDF (MuJoCo fuses the base link into its world)."""
    model = _mujoco()
    data = mujoco.MjData(model)
    data.qpos[:] = np.radians(q_deg)
    mujoco.mj_kinematics(model, data)
    out = {"base_link": _robot_frame()}
    for link in LINKS[1:]:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link)
        T = np.eye(4)
        T[:3, :3] = data.xmat[b].reshape(3, 3)
        T[:3, 3] = data.xpos[b]
        out[link] = _robot_frame() @ T
    return out


@cache
def _mujoco() -> mujoco.MjModel:
    model = mujoco.MjModel.from_xml_path(str(URDF))
    assert [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
            for j in range(model.njnt)] == JOINTS
    return model


def posed_links(q_deg) -> dict[str, manifold3d.Manifold]:
    """The links' collision meshes in the world at ``q_deg``."""
    poses = link_poses(q_deg)
    return {name: man.transform((poses[name] @ M)[:3])
            for name, (man, M) in _collisions().items()}


def _cylinder(x: float, y: float, z0: float, z1: float, r: float, grow: float,
              outer: bool) -> manifold3d.Manifold:
    """A z cylinder's polygonal bracket: inscribed polygon of radius r - grow
    (``outer`` False) or circumscribed one of radius r + grow, its ends moved
    by ``grow`` the same way."""
    g = grow if outer else -grow
    rad = (r + g) / (np.cos(np.pi / SEGMENTS) if outer else 1.0)
    c = manifold3d.Manifold.cylinder(z1 - z0 + 2 * g, rad, rad, SEGMENTS)
    return c.translate((x, y, z0 - g))


def _box(lo, hi, grow: float, outer: bool) -> manifold3d.Manifold:
    g = grow if outer else -grow
    lo, hi = np.asarray(lo, float) - g, np.asarray(hi, float) + g
    return manifold3d.Manifold.cube(tuple(hi - lo)).translate(tuple(lo))


def _plate(lo, hi, holes, outer: bool) -> manifold3d.Manifold:
    """A plate with through holes ``(x, y, r)``: the material's bracket (a
    hole's bracket runs the other way: the inner plate has the larger hole)."""
    plate = _box(lo, hi, BAND, outer)
    for x, y, r in holes:
        plate = plate - _cylinder(x, y, lo[2] - 1.0, hi[2] + 1.0, r, BAND, not outer)
    return plate


POSTS = {"PostA": (-0.8, -0.5), "PostB": (0.8, -0.5), "PostC": (0.8, 0.5), "PostD": (-0.8, 0.5)}


@cache
def obstacles() -> dict[str, tuple[manifold3d.Manifold, manifold3d.Manifold]]:
    """The die set at its default time (the ram up, frame 0), by name:
    (inner, outer) brackets, from samples/make_die_set.py's dimensions."""
    out = {}
    for outer in (False, True):
        solids = {"LowerDie": _plate((-1.0, -0.7, 0.0), (1.0, 0.7, 0.2),
                                     [(x, y, 0.1) for x, y in POSTS.values()], outer),
                  "Ram/UpperPlate": _plate((-1.0, -0.7, 1.2), (1.0, 0.7, 1.4),
                                           [(x, y, 0.11) for x, y in POSTS.values()], outer),
                  "Ram/Punch": _cylinder(0.0, 0.0, 0.4, 1.2, 0.15, BAND, outer),
                  "Sheet": _box((-0.4, -0.3, 0.2), (0.4, 0.3, 0.24), BAND, outer)}
        solids.update({name: _cylinder(x, y, 0.0, 1.6, 0.1, BAND, outer)
                       for name, (x, y) in POSTS.items()})
        for name, man in solids.items():
            out.setdefault(name, []).append(man)
    return {name: tuple(pair) for name, pair in out.items()}


#: link pairs that are checked: not parent and child (jointed pairs are filtered)
LINK_PAIRS = [(a, b) for i, a in enumerate(LINKS) for b in LINKS[i + 2:]]


def _overlap(a: manifold3d.Manifold, b: manifold3d.Manifold) -> float:
    (alo, ahi), (blo, bhi) = (np.reshape(m.bounding_box(), (2, 3)) for m in (a, b))
    if np.any(alo > bhi) or np.any(blo > ahi):
        return 0.0
    return (a ^ b).volume()


def truth(q_deg) -> tuple[set[tuple[str, str]], list[str]]:
    """The colliding (link, solid) pairs at ``q_deg`` (solid names are the
    die set's relative to /World/DieSet, or link names) and the pairs that
    are too close to call (must be empty for the program to be a test)."""
    links = posed_links(q_deg)
    hits, ties = set(), []
    for link, man in links.items():
        for name, (inner, outer) in obstacles().items():
            if _overlap(man, inner) > 0:
                hits.add((link, name))
            elif _overlap(man, outer) > 0:
                ties.append(f"{link}/{name}")
    for a, b in LINK_PAIRS:
        v = _overlap(links[a], links[b])
        if v > MIN_VOLUME:
            hits.add((a, b))
        elif v > 0 or links[a].min_gap(links[b], LINK_GAP) < LINK_GAP:
            ties.append(f"{a}/{b}")
    return hits, ties


def program() -> tuple[np.ndarray, np.ndarray]:
    """The program's steps as ``cadlink plan --dt DT`` makes them (times
    t0 + k DT and the waypoints' own, joint values interpolated linearly):
    times (n,), values (n, 4)."""
    way = np.array(WAYPOINTS)
    grid = way[0, 0] + DT * np.arange(round((way[-1, 0] - way[0, 0]) / DT) + 1)
    times = np.union1d(grid, way[:, 0])
    return times, np.column_stack([np.interp(times, way[:, 0], way[:, k])
                                   for k in range(1, 5)])


def write_cell(folder: Path) -> tuple[Path, Path]:
    """The test cell (die set + robot) and the program's CSV in ``folder``."""
    stage = new_stage()
    world = UsdGeom.Xform.Define(stage, "/World").GetPrim()
    world.GetReferences().AddReference(str(sample_path("die_set.usda")))
    stage.SetDefaultPrim(world)
    for name in [*POSTS, "Ram/Punch"]:
        UsdPhysics.CollisionAPI.Apply(stage.OverridePrim(f"/World/DieSet/{name}"))
    robot = UsdGeom.Xform.Define(stage, "/World/Robot")
    robot.GetPrim().GetReferences().AddReference(str(MESH_USD))
    robot.AddTranslateOp().Set(Gf.Vec3d(*ROBOT_AT))
    robot.AddRotateZOp().Set(ROBOT_YAW)
    cell = folder / "mesh_cell.usda"
    stage.GetRootLayer().Export(str(cell))
    csv = folder / "mesh_program.csv"
    csv.write_text("time," + ",".join(JOINTS) + "\n" + "".join(
        ",".join(f"{v:.12g}" for v in row) + "\n" for row in WAYPOINTS))
    return cell, csv


def _short(path: str) -> str:
    """A solid's name in the truth: a link's prim name, a die-set solid's
    path below /World/DieSet."""
    return (path.rsplit("/", 1)[-1] if path.startswith("/World/Robot/")
            else path.removeprefix("/World/DieSet/"))


def _stl_world(link: str) -> np.ndarray:
    """(m, 3, 3) triangle corners of a link's STL file as written (no
    welding), in the robot frame at the home pose (all joints 0), placed by
    the URDF's own origin and scale."""
    _, M = _collisions()[link]
    mesh = ET.parse(URDF).getroot().find(f"link[@name='{link}']/collision/geometry/mesh")
    corners = np.asarray(trimesh.load(URDF.parent / mesh.get("filename"), process=False)
                         .triangles, float)
    A = np.linalg.inv(_robot_frame()) @ link_poses(np.zeros(4))[link] @ M
    return corners @ A[:3, :3].T + A[:3, 3]


def _same_triangles(got: np.ndarray, want: np.ndarray, atol: float) -> None:
    """Assert two (m, 3, 3) triangle sets are equal up to order and a cyclic
    turn of each triangle's corners (so orientation must agree)."""
    assert got.shape == want.shape
    dist, k = cKDTree(want.mean(axis=1)).query(got.mean(axis=1))
    assert np.all(dist < atol) and len(np.unique(k)) == len(k)
    turns = np.stack([np.abs(got - np.roll(want[k], r, axis=1)).max(axis=(1, 2))
                      for r in range(3)])
    assert turns.min(axis=0).max() < atol


def test_the_committed_stl_files_are_what_mesh_arm_py_writes():
    """The STL assets are closed, outward and reproducible: mesh_arm.py makes
    the same solids (volume, box; compared as geometry, not bytes, so a new
    trimesh or manifold3d triangulating differently does not matter), with
    the triangle counts its docstring gives."""
    spec = importlib.util.spec_from_file_location("mesh_arm", ROBOTS / "mesh_arm.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    made = module.meshes()
    files = {name: trimesh.load(ROBOTS / "meshes" / f"{name}.stl") for name in made}
    assert {k: len(m.faces) for k, m in files.items()} == {
        "base": 256, "turret": 192, "upper": 2304, "fore": 1660, "tool_mm": 96}
    for name, mesh in files.items():
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0, name
        assert abs(mesh.volume / made[name].volume - 1) < 1e-6, name
        np.testing.assert_allclose(mesh.bounds, made[name].bounds, atol=1e-6 * mesh.scale)


def test_the_converter_writes_each_stl_as_a_collision_mesh_prim():
    """What urdf-usd-converter authors for a mesh collision: one UsdGeom.Mesh
    per URDF collision (guide purpose, PhysicsCollisionAPI and
    PhysicsMeshCollisionAPI with ``physics:approximation = "convexHull"``) whose
    triangles, moved by the prim's translate/orient/scale (the URDF origin and
    mesh scale), are the STL's triangles, same orientation; the turret's visual
    copy of the same STL is a second Mesh without CollisionAPI."""
    stage = Usd.Stage.Open(str(MESH_USD))
    cache = UsdGeom.XformCache()
    collision = {}
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh) and prim.HasAPI(UsdPhysics.CollisionAPI):
            collision[prim.GetParent().GetName()] = prim
            assert UsdGeom.Imageable(prim).GetPurposeAttr().Get() == "guide"
            assert prim.HasAPI(UsdPhysics.MeshCollisionAPI)
            assert (UsdPhysics.MeshCollisionAPI(prim).GetApproximationAttr().Get()
                    == "convexHull")
    assert sorted(collision) == sorted(LINKS)
    turret = stage.GetPrimAtPath(collision["turret_link"].GetParent().GetPath())
    visual = [p for p in turret.GetChildren() if p.IsA(UsdGeom.Mesh)
              and not p.HasAPI(UsdPhysics.CollisionAPI)]
    assert len(visual) == 1
    for link, prim in collision.items():
        mesh = UsdGeom.Mesh(prim)
        assert set(mesh.GetFaceVertexCountsAttr().Get()) == {3}
        assert mesh.GetOrientationAttr().Get() == "rightHanded"
        points = np.array(mesh.GetPointsAttr().Get(), float)
        tri = np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        M = np.array(cache.GetLocalToWorldTransform(prim)).T      # USD: row vectors
        corners = (points @ M[:3, :3].T + M[:3, 3])[tri]
        # the converter's float32 quaternion turns the meshes by up to ~1e-7
        _same_triangles(corners, _stl_world(link), 2e-6)


def test_cadlink_kinematics_of_the_converted_arm_match_mujoco(tmp_path):
    """The converted joints pose the links as MuJoCo's kinematics of the URDF
    does, at every step of the program (the links' meshes are not needed:
    the scene is read with ``allow_incomplete`` so this holds before meshes
    are solids too)."""
    cell, csv = write_cell(tmp_path)
    prog = load_program(load_scene(cell, allow_incomplete=True), str(csv), dt=DT)
    times, values = program()
    np.testing.assert_allclose(prog.times, times, atol=1e-12)
    np.testing.assert_allclose(np.asarray(prog.values, float), values, atol=1e-9)
    for q in values[::3]:
        poses = prog.kinematics.fk(q)
        want = link_poses(q)
        for path, pose in poses.items():
            if path.endswith("_link"):
                T = want[path.rsplit("/", 1)[-1]]
                np.testing.assert_allclose(pose.translation, T[:3, 3], atol=1e-6)
                np.testing.assert_allclose(pose.matrix3, T[:3, :3], atol=1e-6)


def test_the_program_is_decided_at_every_step():
    """The ground truth itself: no step is a near tie, and the program meets
    every kind of obstacle (post, sheet, punch, upper plate), its own base,
    and passes the post 0.5 mm clear one step before it is 0.5 mm in."""
    times, values = program()
    seen = set()
    for t, q in zip(times, values, strict=True):
        hits, ties = truth(q)
        assert not ties, (t, ties)
        seen |= hits
        if t in (2.0, 2.25):
            assert hits == (set() if t == 2.0 else {("tool_link", "PostB")}), t
    assert {("tool_link", "PostB"), ("fore_link", "PostB"), ("tool_link", "Sheet"),
            ("tool_link", "Ram/Punch"), ("tool_link", "Ram/UpperPlate"),
            ("base_link", "upper_link")} <= seen


def test_the_mesh_links_are_closed_mesh_solids(tmp_path):
    """Each link is one closed mesh solid with its STL's triangles (the
    turret's visual copy is not collision geometry), bounds those of the
    posed STL."""
    cell, _ = write_cell(tmp_path)
    scene = load_scene(cell)
    links = {s.path.rsplit("/", 1)[-1]: s for s in scene.solids
             if s.path.startswith("/World/Robot/")}
    assert sorted(links) == sorted(LINKS)
    for name, s in links.items():
        assert s.solid.mesh_only, name
        [mesh] = s.solid.meshes
        assert mesh.closed, (name, mesh.problem)
        assert len(mesh.triangles) == len(_stl_world(name)), name
        corners = _stl_world(name).reshape(-1, 3) @ _robot_frame()[:3, :3].T + ROBOT_AT
        lo, hi = s.solid.bounds()
        np.testing.assert_allclose(lo, corners.min(axis=0), atol=1e-6)
        np.testing.assert_allclose(hi, corners.max(axis=0), atol=1e-6)


def test_cadlink_plan_finds_exactly_the_colliding_steps(tmp_path):
    """``cadlink plan`` of the mesh robot in the die set: at every step the
    colliding pairs are the ground truth's, and it exits 1."""
    cell, csv = write_cell(tmp_path)
    out = tmp_path / "plan.json"
    assert main(["plan", str(cell), "--trajectory", str(csv), "--dt", str(DT), "--json",
                 str(out), "-q"]) == 1
    frames = json.loads(out.read_text())["frames"]
    times, values = program()
    assert len(frames) == len(times)
    for frame, t, q in zip(frames, times, values, strict=True):
        assert abs(frame["time"] - t) < 1e-9
        got = {tuple(sorted((_short(p["a"]), _short(p["b"])))) for p in frame["pairs"]
               if p["colliding"]}
        want = {tuple(sorted(pair)) for pair in truth(q)[0]}
        assert got == want, t
