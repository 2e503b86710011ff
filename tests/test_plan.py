"""``cadlink plan``: the time loop, the plan run, its report, layer and CLI."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics

from cadlink.cli import main
from cadlink.detector.gjk import clearance
from cadlink.detector.solids import context_for
from cadlink.detector.trajectories import plan_frames
from cadlink.entities import SceneError, Transform, cylinder_solid
from cadlink.planning import plan, plan_report
from cadlink.program import joint_specs, load_program
from cadlink.scene import load_scene
from cadlink.trajectory import load_trajectory

ROOT = Path(__file__).resolve().parents[1]

# planar two-link arm: links of radius R_LINK and length 1 along x, joined about z
R_LINK, R_OBS, DIST, PHI = 0.1, 0.2, 1.5, 60.0
# the arm (straight, J2 = 0) at angle theta meets the obstacle cylinder (vertical axis at
# distance DIST, azimuth PHI) when the axes' distance DIST sin(PHI - theta) = R_LINK + R_OBS
THETA_HIT = PHI - math.degrees(math.asin((R_LINK + R_OBS) / DIST))
SPEED = 10.0                                  # deg per time unit of the sweep CSV
T_HIT = THETA_HIT / SPEED
J1, J2 = "/World/Joints/J1", "/World/Joints/J2"
BASE, L1, L2, OBS = "/World/Base", "/World/Link1", "/World/Link2", "/World/Obstacle"


def _joint(stage, path, body0, body1, pos0, pos1, lower, upper):
    j = UsdPhysics.RevoluteJoint.Define(stage, path)
    j.CreateBody0Rel().SetTargets([Sdf.Path(body0)])
    j.CreateBody1Rel().SetTargets([Sdf.Path(body1)])
    j.CreateLocalPos0Attr(Gf.Vec3f(*pos0))
    j.CreateLocalPos1Attr(Gf.Vec3f(*pos1))
    j.CreateAxisAttr("Z")
    j.CreateLowerLimitAttr(lower)
    j.CreateUpperLimitAttr(upper)


def write_arm(path: Path) -> Path:
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.Xform.Define(stage, "/World")
    UsdGeom.Cube.Define(stage, BASE).CreateSizeAttr(0.4)
    for name, x in ((L1, 0.5), (L2, 1.5)):
        c = UsdGeom.Cylinder.Define(stage, name)
        c.CreateRadiusAttr(R_LINK)
        c.CreateHeightAttr(1.0)
        c.CreateAxisAttr("X")
        c.AddTranslateOp().Set(Gf.Vec3d(x, 0, 0))
    o = UsdGeom.Cylinder.Define(stage, OBS)
    o.CreateRadiusAttr(R_OBS)
    o.CreateHeightAttr(1.0)
    o.CreateAxisAttr("Z")
    phi = math.radians(PHI)
    o.AddTranslateOp().Set(Gf.Vec3d(DIST * math.cos(phi), DIST * math.sin(phi), 0))
    _joint(stage, J1, BASE, L1, (0, 0, 0), (-0.5, 0, 0), -170.0, 170.0)
    _joint(stage, J2, L1, L2, (0.5, 0, 0), (-0.5, 0, 0), -180.0, 180.0)
    stage.GetRootLayer().Save()
    return path


SWEEP = "time,J1,J2\n0,0,0\n9,90,0\n"          # J1 through the obstacle at T_HIT
FOLD = "time,J1,J2\n0,0,0\n2,0,-180\n"          # link 2 back over link 1 and the base
FREE = "time,J1,J2\n0,0,0\n2,-20,0\n"


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    d = tmp_path_factory.mktemp("arm")
    path = write_arm(d / "arm.usda")
    (d / "arm.csv").write_text(SWEEP)
    return path


def _load(arm_path, csv_text, tmp_path, dt=None):
    scene = load_scene(str(arm_path))
    kin = scene.kinematics()
    p = tmp_path / "traj.csv"
    p.write_text(csv_text)
    return scene, kin, load_trajectory(p, joint_specs(kin)).sample(dt)


def _pairs(run):
    return {(p.a, p.b) for f in run.frames for p in f.pairs}


# --- the engine --------------------------------------------------------------------------

def test_first_collision_within_dt_of_closed_form(arm, tmp_path):
    dt = 0.1
    scene, _, traj = _load(arm, SWEEP, tmp_path, dt)
    run = plan(load_program(scene, traj), progress=False)
    assert run.times == list(traj.times) and len(run.frames) == len(traj.times)
    t = run.first_collision_time
    assert t is not None and T_HIT <= t < T_HIT + dt + 1e-9
    spans = run.spans()
    assert [(s.a, s.b) for s in spans] == [(L2, OBS)]
    # ... and leaves it on the other side, symmetrically about PHI
    t_out = (2 * PHI - THETA_HIT) / SPEED
    assert spans[0].first_time == t and t_out - dt < spans[0].last_time <= t_out
    # the previous step is free, with a clearance that closes towards the contact
    k = run.times.index(t)
    assert not run.frames[k - 1].colliding
    # adjacent links are never listed
    for pair in [(BASE, L1), (L1, L2)]:
        assert pair not in _pairs(run)
    assert set(run.filtered) >= {(BASE, L1), (L1, L2)}
    # frames count every unfiltered pair: 4 solids, 6 pairs, 2 adjacent
    assert all(f.pairs_checked == 4 for f in run.frames)


def test_closest_call_clearance_is_exact_for_convex_pairs(arm, tmp_path):
    # swing the arm up to half a degree short of contact (close enough for the hulls to
    # overlap): free, clearance known in closed form
    theta = THETA_HIT - 0.5
    scene, _, traj = _load(arm, f"time,J1,J2\n0,{theta - 10},0\n1,{theta},0\n", tmp_path,
                             0.25)
    run = plan(load_program(scene, traj), progress=False)
    assert not run.colliding
    calls = {(c.a, c.b): c for c in run.closest}
    c = calls[(L2, OBS)]
    want = DIST * math.sin(math.radians(PHI - theta)) - R_LINK - R_OBS
    assert c.time == 1.0 and c.lower <= want + 1e-9 and c.upper >= want - 1e-9
    assert c.clearance == pytest.approx(want, rel=1e-5)
    a = cylinder_solid("/a", 1.0, 2.0)
    b = cylinder_solid("/b", 1.0, 2.0, pose=Transform.from_translation([3.0, 0, 0]))
    lo, up = clearance(a, b)
    assert lo <= 1.0 <= up and up - lo < 1e-5


def test_self_collision_of_non_adjacent_links(arm, tmp_path):
    scene, _, traj = _load(arm, FOLD, tmp_path, 0.25)
    run = plan(load_program(scene, traj), progress=False)
    pairs = run.colliding_pairs()
    assert (BASE, L2) in pairs
    assert run.frames[-1].colliding and not run.frames[0].colliding
    for pair in [(BASE, L1), (L1, L2)]:
        assert pair not in _pairs(run)
    assert all({c.a, c.b} & {L1, L2} for c in run.closest)


def test_plan_frames_static_pairs_and_free_run(arm, tmp_path):
    scene, kin, traj = _load(arm, FREE, tmp_path, 0.5)
    solids = {s.path: s.solid for s in scene.solids}
    res = plan_frames(solids, kin, traj.times, traj.values, scene.filtered,
                      context_for(list(solids.values())))
    assert len(res) == len(traj.times)
    for listed in res:
        assert all(r.a < r.b and not r.colliding for r in listed)
    run = plan(load_program(scene, traj), progress=False)
    assert not run.colliding and run.first_collision_time is None
    rep = plan_report(run)
    assert len(rep["frames"]) == len(traj.times)
    assert rep["frames"][-1]["joints"] == {J1: -20.0, J2: 0.0}
    assert rep["plan"]["colliding_pairs"] == []
    json.dumps(rep)


# --- the CLI -----------------------------------------------------------------------------

def run_cli(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "cadlink.cli", "plan", *map(str, args)],
                          capture_output=True, text=True, env=env, cwd=cwd, timeout=120)


def test_cli_json_layer_and_exit_codes(arm, tmp_path):
    out = tmp_path / "arm.cadlink.usda"
    # default trajectory: arm.csv next to the scene
    r = run_cli(arm, "--dt", "0.25", "--json", "-", "--out", out, "--no-progress")
    assert r.returncode == 1, r.stderr
    rep = json.loads(r.stdout)
    _, kin, traj = _load(arm, SWEEP, tmp_path, 0.25)
    assert len(rep["frames"]) == len(traj.times) == rep["summary"]["frames"]
    assert [f["time"] for f in rep["frames"]] == pytest.approx(list(traj.times))
    assert T_HIT <= rep["summary"]["first_collision_time"] < T_HIT + 0.25
    assert rep["plan"]["colliding_pairs"][0]["a"] == L2
    assert "colliding pair" in r.stderr and "first collision" in r.stderr
    # the layer: links' world poses time-sampled at the step times (seconds) x 24 (the
    # arm authors no timeCodesPerSecond), equal to fk at those times
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == 24.0
    codes = [24.0 * t for t in traj.times]
    assert [f["timeCode"] for f in rep["frames"]] == pytest.approx(codes)
    W = kin.fk(traj.values)
    for body in (L1, L2):
        prim = stage.GetPrimAtPath(body)
        xf = UsdGeom.Xformable(prim)
        assert xf.GetResetXformStack()
        ops = xf.GetOrderedXformOps()
        assert [op.GetOpType() for op in ops] == [UsdGeom.XformOp.TypeTranslate,
                                                  UsdGeom.XformOp.TypeOrient]
        assert ops[1].GetAttr().GetTimeSamples() == pytest.approx(codes)
        for k in (0, len(traj.times) // 2, len(traj.times) - 1):
            M = np.array(xf.ComputeLocalToWorldTransform(Usd.TimeCode(codes[k]))).T
            np.testing.assert_allclose(M, W[body][k], atol=1e-12)
    hit = stage.GetPrimAtPath(L2).GetAttribute("cadlink:colliding")
    assert hit.Get(Usd.TimeCode(codes[0])) is False
    assert hit.Get(Usd.TimeCode(24.0 * rep["summary"]["first_collision_time"])) is True
    assert hit.Get(Usd.TimeCode(codes[-1])) is False
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (codes[0], codes[-1])
    assert not UsdGeom.Xformable(stage.GetPrimAtPath(OBS)).GetResetXformStack()
    # free trajectory -> 0, summary on stdout
    free = tmp_path / "free.csv"
    free.write_text(FREE)
    r = run_cli(arm, "--trajectory", free, "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "no collision" in r.stdout
    # the scene is never written; an existing --out without --force is refused
    r = run_cli(arm, "--trajectory", free, "--out", out)
    assert r.returncode == 2 and "--force" in r.stderr


@pytest.mark.parametrize("text, words", [
    ("time,J1,wrist\n0,0,0\n", ["unknown joint", "wrist"]),
    ("time,J1\n0,0\n1,5\n", ["no column", J2]),
    ("time,J1,J2\n0,0,0\n1,1,1\n1,2,2\n", ["times must increase", "time 1"]),
    ("time,J1,J2\n0,0,0\n2,175,0\n", [J1, "time 2", "upper limit 170"]),
])
def test_cli_trajectory_errors_exit_2_and_write_nothing(arm, tmp_path, text, words):
    bad = tmp_path / "bad.csv"
    bad.write_text(text)
    out, js = tmp_path / "o.usda", tmp_path / "o.json"
    r = run_cli(arm, "--trajectory", bad, "--out", out, "--json", js)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and r.stdout == ""
    msg = r.stderr
    assert str(bad) in msg
    for w in words:
        assert w in msg
    assert not out.exists() and not js.exists()


def test_cli_missing_trajectory_and_bundled_cell(tmp_path, arm):
    lone = write_arm(tmp_path / "lone.usda")
    r = run_cli(lone)
    assert r.returncode == 2 and "lone.csv" in r.stderr and "--trajectory" in r.stderr
    r = run_cli(arm, "--dt", "0")
    assert r.returncode == 2
    from cadlink.bundled import sample_names

    r = run_cli("--no-progress")
    if "robot_cell.usda" not in sample_names():
        assert r.returncode == 2 and "no bundled robot cell" in r.stderr
    else:                      # the bundled cell and its robot_cell.csv are picked up
        assert r.returncode in (0, 1), r.stderr
        assert "robot_cell.usda" in r.stdout and "robot_cell.csv" in r.stdout


# --- robot programs as users write them: the bundled cell in other units and formats ----

CELL, CELL_CSV = ROOT / "samples" / "robot_cell.usda", ROOT / "samples" / "robot_cell.csv"


def _cell_program():
    """The bundled program: its times and joint names and values (degrees)."""
    rows = CELL_CSV.read_text().split()
    names = rows[0].split(",")[1:]
    data = np.array([[float(x) for x in r.split(",")] for r in rows[1:]])
    return names, data[:, 0], data[:, 1:]


def _verdicts(run):
    """Per step, the colliding pairs and their kinds."""
    return [sorted((p.a, p.b, p.kind) for p in f.colliding) for f in run.frames]


@pytest.fixture(scope="module")
def cell():
    scene = load_scene(str(CELL))
    base = plan(load_program(scene, CELL_CSV), progress=False, closest=False)
    assert any(_verdicts(base)), "the bundled program collides"
    return scene, base


def _same_run(run, base, times=None):
    assert _verdicts(run) == _verdicts(base)
    np.testing.assert_allclose(run.times, base.times if times is None else times)
    np.testing.assert_allclose(run.values, base.values, atol=1e-9)


def _write_csv(path, header, times, values):
    lines = [",".join(header)] + [",".join(repr(float(x)) for x in (t, *row))
                                  for t, row in zip(times, values, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_radians_program_with_angles_rad_is_its_degrees_twin(cell, tmp_path):
    scene, base = cell
    names, times, deg = _cell_program()
    twin = _write_csv(tmp_path / "rad.csv", ["time", *names], times, np.radians(deg))
    prog = load_program(scene, twin, angles="rad")
    assert prog.angles == "rad" and set(prog.units.values()) == {"rad"}
    _same_run(plan(prog, progress=False, closest=False), base)
    # read as degrees (the default) it is another program: the silent wrong answer
    assert _verdicts(plan(load_program(scene, twin), progress=False,
                          closest=False)) != _verdicts(base)
    # header suffixes override --angles, column by column
    mixed = _write_csv(tmp_path / "mixed.csv",
                       ["time", *(f"{n}[rad]" for n in names[:3]), *names[3:]], times,
                       np.column_stack([np.radians(deg[:, :3]), deg[:, 3:]]))
    prog = load_program(scene, mixed, angles="deg")
    assert prog.angles == "mixed"
    _same_run(plan(prog, progress=False, closest=False), base)
    suffixed = _write_csv(tmp_path / "suffixed.csv", ["time", *(f"{n}[deg]" for n in names)],
                          times, deg)
    _same_run(plan(load_program(scene, suffixed, angles="rad"), progress=False,
                   closest=False), base)


def _ros_stamp(seconds: float, ros: int) -> dict:
    sec, nsec = ("sec", "nanosec") if ros == 2 else ("secs", "nsecs")
    return {sec: int(seconds), nsec: round((seconds % 1) * 1e9)}


@pytest.mark.parametrize("suffix, ros", [(".json", 2), (".yaml", 1), (".yml", 2),
                                         (".json", 0)])
def test_joint_trajectory_export_is_its_csv_twin(cell, tmp_path, suffix, ros):
    scene, base = cell
    names, times, deg = _cell_program()
    quarter = times / 4                     # 0, 0.5, 1, ...: the nanoseconds matter
    msg = {"header": {"frame_id": "world"}, "joint_names": names[::-1],
           "points": [{"positions": [float(x) for x in np.radians(row)[::-1]],
                       "velocities": [], "time_from_start": _ros_stamp(t, ros) if ros else t}
                      for t, row in zip(quarter, deg, strict=True)]}
    doc = {"joint_trajectory": msg} if ros else msg
    p = tmp_path / f"moveit{suffix}"
    p.write_text(json.dumps(doc) if suffix == ".json" else yaml.safe_dump(doc))
    prog = load_program(scene, p)
    assert prog.source == str(p) and prog.angles == "rad"
    _same_run(plan(prog, progress=False, closest=False), base, quarter)


def _author_targets(path: Path, times, values, names, per_second=48.0, state=()) -> Path:
    """The bundled cell with its program authored as joint time samples (degrees)."""
    path.write_text(CELL.read_text())
    stage = Usd.Stage.Open(str(path))
    stage.SetTimeCodesPerSecond(per_second)
    joints = {p.GetName(): p for p in stage.Traverse() if p.IsA(UsdPhysics.RevoluteJoint)}
    for k, name in enumerate(names):
        prim = joints[name]
        if name in state:
            attr = prim.CreateAttribute("state:angular:physics:position", Sdf.ValueTypeNames.Float)
        else:
            attr = UsdPhysics.DriveAPI.Apply(prim, "angular").CreateTargetPositionAttr()
        for t, v in zip(times, values[:, k], strict=True):
            attr.Set(float(v), Usd.TimeCode(t * per_second))
    stage.GetRootLayer().Save()
    return path


def test_usd_time_sampled_joint_values_are_the_csv_twin(cell, tmp_path):
    scene, base = cell
    names, times, deg = _cell_program()
    # float time samples: the twin is the CSV rounded to single precision
    twin = _write_csv(tmp_path / "f32.csv", ["time", *names], times, deg.astype(np.float32))
    want = plan(load_program(scene, twin), progress=False, closest=False)
    assert _verdicts(want) == _verdicts(base)
    usd = _author_targets(tmp_path / "cell.usda", times, deg, names, state=("Joint3",))
    authored = load_scene(str(usd))
    for source in (None, usd):                   # no trajectory, or the scene itself
        prog = load_program(authored, source, dt=None)
        assert prog.source == str(usd) and prog.angles == "deg"
        _same_run(plan(prog, progress=False, closest=False), want)
    # a CSV beside the scene comes first; the scene itself still reads its samples
    _write_csv(tmp_path / "cell.csv", ["time", *names], times * 2, deg)
    assert load_program(authored).source == str(tmp_path / "cell.csv")
    assert load_program(authored, usd).times == list(times)
    with pytest.raises(SceneError, match="degrees"):
        load_program(authored, usd, angles="rad")
    with pytest.raises(SceneError, match="only as the scene itself"):
        load_program(authored, CELL)


def test_cli_angles_units_in_the_report_and_wrong_suffix(cell, tmp_path, capsys):
    _, base = cell
    names, times, deg = _cell_program()
    rad = _write_csv(tmp_path / "rad.csv", ["time", *names], times, np.radians(deg))
    rep = tmp_path / "rep.json"
    assert main(["plan", str(CELL), "--trajectory", str(rad), "--angles", "rad", "-q",
                 "--json", str(rep)]) == 1
    data = json.loads(rep.read_text())
    assert data["plan"]["angles"] == "rad" and data["plan"]["trajectory"] == str(rad)
    assert set(data["plan"]["units"].values()) == {"rad"}
    assert [f["joints"][base.joints[1]] for f in data["frames"]] == \
        pytest.approx(list(base.values[:, 1]))          # frame values stay in degrees
    bad = _write_csv(tmp_path / "bad.csv", ["time", "Joint1[mm]", *names[1:]], times, deg)
    assert main(["plan", str(CELL), "--trajectory", str(bad), "-q"]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "'Joint1[mm]'" in err and "revolute" in err
    assert "Traceback" not in err
    # the scene's own time samples, by default and by --trajectory SCENE
    usd = _author_targets(tmp_path / "own.usda", times, deg, names)
    assert main(["plan", str(usd), "-q", "--json", str(rep)]) == 1
    data = json.loads(rep.read_text())
    assert data["plan"]["trajectory"] == str(usd) and data["plan"]["angles"] == "deg"
    assert [f["time"] for f in data["frames"]] == pytest.approx(list(times))
    assert main(["plan", str(usd), "--trajectory", str(usd), "--angles", "rad", "-q"]) == 2
    assert "UsdPhysics joint values are degrees" in capsys.readouterr().err
