"""Robots converted by NVIDIA's converters, planned in a cell of scaled boxes
(issue 14), against MuJoCo's kinematics and distances from the same MJCF.

The USD assets under ``assets/robots/converted`` were made by
``assets/robots/make_assets.py`` with ``mujoco-usd-converter`` and
``urdf-usd-converter`` (versions in ``converted/VERSIONS``), exactly as a user
converts a robot. MuJoCo (``mj_kinematics``, ``mj_geomDistance``) answers
independently from the MJCF source.
"""

from __future__ import annotations

import json
import re
import shlex
import shutil
from pathlib import Path

import mujoco
import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdPhysics
from scipy.spatial.transform import Rotation

from cadlink import CollisionRequest, load_program, load_scene, plan
from cadlink.cli import main
from cadlink.usd import new_stage

ROBOTS = Path(__file__).parent / "assets" / "robots"
MJCF_USD = ROBOTS / "converted" / "mjcf" / "arm.usda"
URDF_USD = ROBOTS / "converted" / "urdf" / "urdf_arm.usda"
#: Cell obstacles as converters author boxes: a unit Cube, scaled.
OBSTACLES = {"Table": ((0.0, 0.0, -0.06), (1.2, 0.8, 0.1)),
             "Pillar": ((0.45, 0.25, 0.4), (0.1, 0.1, 0.8))}
JOINTS = ["pan", "lift", "elbow", "reach"]


def _cell(tmp_path: Path, robot: Path) -> str:
    """A cell referencing the converted robot at the origin, with the
    obstacles as scaled unit Cubes (with CollisionAPI, as converters do)."""
    stage = new_stage()
    UsdGeom.Xform.Define(stage, "/World")
    r = UsdGeom.Xform.Define(stage, "/World/Robot").GetPrim()
    r.GetReferences().AddReference(str(robot))
    for name, (pos, scale) in OBSTACLES.items():
        c = UsdGeom.Cube.Define(stage, f"/World/{name}")
        c.GetSizeAttr().Set(1.0)
        c.AddTranslateOp().Set(Gf.Vec3d(*pos))
        c.AddOrientOp().Set(Gf.Quatf(1, 0, 0, 0))
        c.AddScaleOp().Set(Gf.Vec3f(*scale))
        UsdPhysics.CollisionAPI.Apply(c.GetPrim())
    path = tmp_path / "cell.usda"
    stage.GetRootLayer().Export(str(path))
    return str(path)


def _program(tmp_path: Path) -> tuple[str, np.ndarray]:
    """A program sweeping the arm through the pillar and down to the table:
    waypoints in radians (metres for the slide), written in degrees."""
    rad = np.array([[0.0, 0.0, 0.0, 0.0],
                    [0.4, 0.3, 0.5, 0.05],
                    [0.9, 0.6, 0.9, 0.15],
                    [1.6, 1.2, 1.4, 0.1],
                    [-0.5, 1.5, 0.8, 0.0]])
    times = np.arange(len(rad), dtype=float)
    rows = ["time," + ",".join(JOINTS)]
    for t, q in zip(times, rad, strict=True):
        rows.append(",".join(f"{v:.12g}" for v in
                             (t, *np.degrees(q[:3]), q[3])))
    path = tmp_path / "program.csv"
    path.write_text("\n".join(rows) + "\n")
    return str(path), rad


def _mujoco_model() -> mujoco.MjModel:
    """The MJCF arm with the cell's obstacles added as world boxes."""
    xml = (ROBOTS / "arm.xml").read_text()
    boxes = "".join(f'<geom name="{n}" type="box" pos="{" ".join(map(str, p))}" '
                    f'size="{" ".join(str(s / 2) for s in sc)}"/>'
                    for n, (p, sc) in OBSTACLES.items())
    return mujoco.MjModel.from_xml_string(xml.replace("<worldbody>", "<worldbody>" + boxes))


def _mujoco_verdicts(model, q: np.ndarray) -> tuple[set, float]:
    """MuJoCo's colliding solid pairs at joint values ``q`` (a link is its
    body, an obstacle its geom; jointed parent-child bodies filtered as
    UsdPhysics does) and the smallest |distance| (how decided the pose is)."""
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)

    def solid(g: int) -> str:
        b = model.geom_bodyid[g]
        kind = mujoco.mjtObj.mjOBJ_BODY if b else mujoco.mjtObj.mjOBJ_GEOM
        return mujoco.mj_id2name(model, kind, int(b) if b else g)

    hits, margin = set(), np.inf
    for g1 in range(model.ngeom):
        for g2 in range(g1 + 1, model.ngeom):
            b1, b2 = model.geom_bodyid[g1], model.geom_bodyid[g2]
            jointed = bool(b1 and b2 and b1 != b2 and (
                model.body_parentid[b1] == b2 or model.body_parentid[b2] == b1))
            if b1 == b2 or jointed:
                continue
            d = mujoco.mj_geomDistance(model, data, g1, g2, 1.0, None)
            margin = min(margin, abs(d))
            if d < 0:
                hits.add(tuple(sorted((solid(g1), solid(g2)))))
    return hits, margin


def _short(path: str) -> str:
    return path.rsplit("/", 1)[-1]


def test_the_converted_mjcf_arm_is_five_bodies_and_four_joints():
    """Five solids: the flange body has no geometry, but it still carries
    the finger (its slide joint is the fourth moving joint)."""
    scene = load_scene(MJCF_USD)
    assert [_short(s.path) for s in scene.solids] == ["base", "shoulder", "upper", "fore",
                                                       "finger"]
    fore = next(s for s in scene.solids if _short(s.path) == "fore")
    assert len(fore.solid.shells) == 2                    # capsule and box, one body
    kin = scene.kinematics()
    assert [_short(n) for n in kin.joint_names] == JOINTS
    np.testing.assert_allclose(np.radians(kin.upper[:3]), [3, 2, 2.5], rtol=1e-6)


def test_mjcf_arm_kinematics_match_mujoco(tmp_path):
    """cadlink's forward kinematics of the converted USD = MuJoCo's of the MJCF."""
    csv, rad = _program(tmp_path)
    program = load_program(load_scene(_cell(tmp_path, MJCF_USD)), csv)
    model = _mujoco_model()
    data = mujoco.MjData(model)
    for k, q in enumerate(rad):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        poses = program.kinematics.fk(program.values[list(program.times).index(float(k))])
        for path, pose in poses.items():
            b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, _short(path))
            if b < 0:                # the referencing prim /World/Robot: a fixed root
                continue
            np.testing.assert_allclose(pose.translation, data.xpos[b], atol=1e-6)
            want = Rotation.from_quat(np.roll(data.xquat[b], -1)).as_matrix()
            np.testing.assert_allclose(pose.matrix3, want, atol=1e-6)


def test_mjcf_arm_plans_the_verdicts_mujoco_finds(tmp_path):
    """Step by step, the colliding (link, obstacle) pairs are MuJoCo's."""
    csv, _ = _program(tmp_path)
    program = load_program(load_scene(_cell(tmp_path, MJCF_USD)), csv, dt=0.1)
    run = plan(program, CollisionRequest(curves=False), progress=False)  # verdicts only
    model = _mujoco_model()
    times = np.array(program.times)
    seen = 0
    for frame in run.frames:
        k = int(np.flatnonzero(np.isclose(times, frame.time))[0])
        q = np.array(program.values[k], dtype=float)
        q[:3] = np.radians(q[:3])
        want, margin = _mujoco_verdicts(model, q)
        if margin < 1e-4:            # too close to contact to compare with MuJoCo's solver
            continue
        got = {tuple(sorted((_short(p.a), _short(p.b)))) for p in frame.colliding}
        assert got == want, frame.time
        seen += bool(want)
    assert seen >= 5                 # the program does hit the pillar and the table
    assert run.colliding


def _pillar_hits_2d(angles_deg: np.ndarray) -> list[float]:
    """Brute force in the plane z = 0.15 (both links' height, inside the
    pillar's): the steps at which the URDF fore link's box (0.3 x 0.06 from
    the elbow at x = 0.4, turning about z) or its tool ball (radius 0.03,
    centre 0.33 from the elbow) overlaps the pillar's square."""
    lo, hi = np.array([0.4, 0.2]), np.array([0.5, 0.3])
    g = np.linspace(0.0, 1.0, 301)
    xs, ys = np.meshgrid(0.3 * g, -0.03 + 0.06 * g)
    box = np.column_stack([xs.ravel(), ys.ravel()])
    out = []
    for k, a in enumerate(np.radians(angles_deg)):
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        pts = box @ R.T + [0.4, 0.0]
        ball = R @ [0.33, 0.0] + [0.4, 0.0]
        in_box = np.any(np.all((pts > lo) & (pts < hi), axis=1))
        in_ball = np.linalg.norm(ball - np.clip(ball, lo, hi)) < 0.03
        if in_box or in_ball:
            out.append(float(k))
    return out


def test_the_converted_urdf_arm_plans(tmp_path):
    """URDF: visual geometry (no CollisionAPI) is not checked, size-1 Cubes
    scaled by the converter are exact boxes, and an elbow sweep meets the
    pillar at the steps brute force finds."""
    scene = load_scene(_cell(tmp_path, URDF_USD))
    names = [_short(s.path) for s in scene.solids]
    assert names == ["Pillar", "base_link", "upper_link", "fore_link", "tool_link", "Table"]
    fore = next(s for s in scene.solids if _short(s.path) == "fore_link")
    assert len(fore.solid.entities) == 6                  # one box: the visual is not there
    lo, hi = fore.solid.bounds()
    np.testing.assert_allclose(hi - lo, [0.3, 0.06, 0.06], atol=1e-6)
    angles = np.linspace(-60, 60, 25)
    rows = ["time,shoulder,elbow,slide"] + [f"{k},0,{a},0" for k, a in enumerate(angles)]
    csv = tmp_path / "urdf.csv"
    csv.write_text("\n".join(rows) + "\n")
    run = plan(load_program(scene, str(csv)), progress=False)
    hit = [f.time for f in run.frames if any("Pillar" in (p.a + p.b) for p in f.colliding)]
    assert hit == _pillar_hits_2d(angles) and hit


def _readme_section(heading: str) -> str:
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    start = text.index(heading)
    return text[start:text.index("\n## ", start + 1)]


def test_the_readme_workflow_runs_as_written(tmp_path, monkeypatch):
    """convert (the committed MJCF conversion) -> place (the README's
    cell.usda) -> plan (its program and command) -> the layer opens."""
    section = _readme_section("## Robots from MJCF and URDF")
    block = {lang: re.findall(rf"```{lang}\n(.*?)```", section, re.S)
             for lang in ("usda", "csv", "bash")}
    shutil.copytree(MJCF_USD.parent, tmp_path / "arm")
    (tmp_path / "cell.usda").write_text(block["usda"][0])
    (tmp_path / "program.csv").write_text(block["csv"][0])
    [command] = [line for b in block["bash"] for line in b.splitlines()
                 if line.startswith("cadlink plan")]
    monkeypatch.chdir(tmp_path)
    assert main([*shlex.split(command)[1:], "-q"]) == 1
    rep = json.loads((tmp_path / "plan.json").read_text())
    assert any("Pillar" in p["a"] + p["b"] for f in rep["frames"] for p in f["pairs"]
               if p["colliding"])
    layer = Usd.Stage.Open(str(tmp_path / "cell_plan.usda"))
    assert layer.GetPrimAtPath("/World/Robot/Geometry/base/shoulder/upper/fore")


def test_meshes_of_multi_shape_links_agree_with_the_exact_verdicts(tmp_path):
    """crossval along the program: a link of a capsule and a box (two
    overlapping shells) is meshed as the union of its shells, and manifold3d
    agrees with every exact verdict at the finest chordal tolerance."""
    csv, _ = _program(tmp_path)
    out = tmp_path / "cv.json"
    assert main(["crossval", _cell(tmp_path, MJCF_USD), "--trajectory", csv, "--chord",
                 "1e-2,1e-3", "--json", str(out), "-q"]) == 0
    rep = json.loads(out.read_text())
    fore = [m for f in rep["frames"] for p in f["pairs"] if p["a"].endswith("/fore")
            or p["b"].endswith("/fore") for m in p["mesh"] if m["colliding"]]
    assert fore and all(m["volume"] > 0 for m in fore)
