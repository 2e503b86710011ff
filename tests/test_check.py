"""``cadlink check``: the check engine, the JSON report, the annotated layer, the CLI."""

from __future__ import annotations

import hashlib
import io
import json
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics

from cadlink.checking import check
from cadlink.cli import _frame_times, _frames, main
from cadlink.detector import CollisionRequest
from cadlink.entities import CadlinkError, Transform, cylinder_solid, sphere_solid
from cadlink.layer import write_layer
from cadlink.report import report
from cadlink.scene import Scene, SceneSolid
from cadlink.trajectory import MAX_STEPS

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class MotionScene(Scene):
    """A scene built in Python: ``motion[path][time]`` poses solids at times."""

    motion: dict = field(default_factory=dict)

    def poses(self, time=None):
        return {s.path: self.motion.get(s.path, {}).get(time, s.solid.pose)
                for s in self.solids}

    def time_samples(self):
        return sorted({t for m in self.motion.values() for t in m if t is not None})


def _b_at(z):
    return Transform.from_translation([0, 0, z])


def crossing_scene(file="", stage=None, filtered=()):
    """Two crossing cylinders (/World/A along x, /World/B along y, raised to
    z = 5 at time 0: free and culled; z = 1.5 at times 1 and 2: crossing)
    and a far sphere."""
    a = cylinder_solid("/World/A", 1.0, 6.0, axis="X")
    b = cylinder_solid("/World/B", 1.0, 6.0, axis="Y")
    s = sphere_solid("/World/Far", 1.0, Transform.from_translation([20, 0, 0]))
    solids = [SceneSolid(x.name, x, [x.name]) for x in (a, b, s)]
    return MotionScene(file, stage, solids, {frozenset(p) for p in filtered},
                       motion={"/World/B": {0.0: _b_at(5.0), 1.0: _b_at(1.5), 2.0: _b_at(1.5),
                                            None: _b_at(5.0)}})


def write_crossing_usd(path: Path) -> Path:
    """The same scene as a USD file (native cylinders and sphere, B animated)."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.Xform.Define(stage, "/World")
    for name, axis in (("A", "X"), ("B", "Y")):
        c = UsdGeom.Cylinder.Define(stage, f"/World/{name}")
        c.CreateRadiusAttr(1.0)
        c.CreateHeightAttr(6.0)
        c.CreateAxisAttr(axis)
        if name == "B":
            op = c.AddTranslateOp()
            op.Set(Gf.Vec3d(0, 0, 5.0))
            op.Set(Gf.Vec3d(0, 0, 5.0), 0.0)
            op.Set(Gf.Vec3d(0, 0, 1.5), 1.0)
            op.Set(Gf.Vec3d(0, 0, 1.5), 2.0)
    sp = UsdGeom.Sphere.Define(stage, "/World/Far")
    sp.CreateRadiusAttr(1.0)
    sp.AddTranslateOp().Set(Gf.Vec3d(20, 0, 0))
    stage.GetRootLayer().Save()
    return path


def run_cli(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "cadlink.cli", "check", *map(str, args)],
                          capture_output=True, text=True, env=env, cwd=cwd, timeout=120)


def sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def crossing_usd(tmp_path_factory):
    return write_crossing_usd(tmp_path_factory.mktemp("scenes") / "cross.usda")


# --- the engine ------------------------------------------------------------------------

def test_check_lists_unculled_pairs_and_counts_the_rest():
    run = check(crossing_scene(), [0.0, 1.0, 2.0], progress=False)
    assert run.times == [0.0, 1.0, 2.0]
    f0, f1, f2 = run.frames
    assert f0.pairs == [] and (f0.pairs_checked, f0.pairs_culled) == (3, 3)
    for f in (f1, f2):
        assert [(p.a, p.b) for p in f.pairs] == [("/World/A", "/World/B")]
        assert (f.pairs_checked, f.pairs_culled) == (3, 2)
        p = f.pairs[0]
        assert p.colliding and p.kind == "surface" and len(p.points) and p.polylines
    assert run.pairs_checked == 9 and run.pairs_culled == 7
    assert run.first_collision_time == 1.0
    assert list(run.colliding_pairs()) == [("/World/A", "/World/B")]
    assert run.collides_with() == {"/World/A": ["/World/B"], "/World/B": ["/World/A"],
                                   "/World/Far": []}


def test_filtered_pairs_are_not_checked_nor_counted():
    run = check(crossing_scene(filtered=[("/World/B", "/World/A")]), [1.0], progress=False)
    assert run.filtered == [("/World/A", "/World/B")]
    f = run.frames[0]
    assert f.pairs == [] and (f.pairs_checked, f.pairs_culled) == (2, 2)
    assert not run.colliding and run.first_collision_time is None


def test_tolerance_is_relative_and_scaled():
    run = check(crossing_scene(), [None], CollisionRequest(tolerance=1e-6), progress=False)
    assert run.tolerance == 1e-6
    assert run.scale == pytest.approx(6.0)          # the largest solid box edge
    assert run.geometric == pytest.approx(6e-6)
    assert run.times == [None] and not run.colliding
    with pytest.raises(CadlinkError):
        check(crossing_scene(), [None], CollisionRequest(tolerance=-1.0))


def test_frames_option():
    def frames(text):
        return _frame_times(_frames(text), MAX_STEPS)

    assert frames("0:48:4") == [float(t) for t in range(0, 49, 4)]
    assert frames("1:2:0.5") == [1.0, 1.5, 2.0]
    assert frames("0:10:4") == [0.0, 4.0, 8.0]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_on_a_terminal_only(capsys, monkeypatch):
    times = [0.0] * 6 + [1.0] * 6
    run = check(crossing_scene(), times, progress=True)       # stderr is not a terminal
    assert len(run.frames) == 12 and run.pairs_checked == 36
    assert capsys.readouterr().err == ""
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    check(crossing_scene(), times, progress=True)
    assert "cadlink check" in term.getvalue()
    term.truncate(0)
    check(crossing_scene(), times, progress=False)
    assert term.getvalue() == ""


def test_containment_in_report_and_layer(crossing_usd, tmp_path):
    big = sphere_solid("/World/Big", 2.0)
    small = sphere_solid("/World/Small", 0.5, Transform.from_translation([0.3, 0, 0]))
    scene = MotionScene(str(crossing_usd), Usd.Stage.Open(str(crossing_usd)),
                        [SceneSolid(x.name, x, []) for x in (big, small)])
    run = check(scene, [None], progress=False)
    (p,) = report(run)["frames"][0]["pairs"]
    assert p["colliding"] and p["kind"] == "containment" and p["inside"] == "/World/Small"
    assert len(p["points"]) == 1
    st = Usd.Stage.Open(str(write_layer(scene, run, tmp_path / "c.usda")))
    kinds = {q.GetAttribute("cadlink:kind").Get() for q in Usd.PrimRange(
        st.GetPrimAtPath("/CadlinkResults")) if q.HasAttribute("cadlink:kind")}
    assert kinds == {"containment"}
    assert st.GetPrimAtPath("/World/Small").GetAttribute("cadlink:colliding").Get() is True


# --- the JSON report -------------------------------------------------------------------

def test_report_shape_follows_the_contract():
    run = check(crossing_scene(filtered=[("/World/Far", "/World/A")]), [0.0, 1.0],
                progress=False)
    d = json.loads(json.dumps(report(run)))
    assert {"scene", "tool", "tolerance", "frames", "filtered", "summary"} <= set(d)
    assert d["tool"] == {"name": "cadlink", "version": "0.1.0"}
    assert isinstance(d["tolerance"], float) and d["tolerance"] == 1e-9
    assert d["filtered"] == [["/World/A", "/World/Far"]]
    assert [f["time"] for f in d["frames"]] == [0.0, 1.0]
    assert d["frames"][0]["pairs"] == []
    (p,) = d["frames"][1]["pairs"]
    assert {"a", "b", "colliding", "kind", "entities", "points"} <= set(p)
    assert p["a"] < p["b"] and (p["a"], p["b"]) == ("/World/A", "/World/B")
    assert p["colliding"] is True and p["kind"] == "surface"
    assert all(isinstance(e, list) and len(e) == 2 and all(isinstance(x, str) for x in e)
               for e in p["entities"])
    assert p["entities"] and all(e[0].startswith("/World/A/") for e in p["entities"])
    assert p["points"] and all(len(q) == 3 and all(isinstance(x, float) for x in q)
                               for q in p["points"])
    assert d["summary"] == {"frames": 2, "pairs_checked": 4, "pairs_culled": 3,
                            "colliding_pairs": 1, "first_collision_time": 1.0,
                            "incomplete": 0}


def test_report_of_a_free_pair_and_the_default_time():
    scene = crossing_scene()
    # boxes overlap, the solids do not (B beyond A's end, raised)
    scene.motion["/World/B"][None] = Transform.from_translation([3.8, 0.0, 1.8])
    d = report(check(scene, [None], progress=False))
    assert d["frames"][0]["time"] is None
    (p,) = d["frames"][0]["pairs"]
    assert p["colliding"] is False and p["kind"] is None and p["points"] == []
    assert d["summary"]["colliding_pairs"] == 0
    assert d["summary"]["first_collision_time"] is None


def test_cli_json_to_stdout_and_exit_codes(crossing_usd, tmp_path, capsys):
    r = run_cli(crossing_usd, "--all-times", "--json", "-")
    assert r.returncode == 1, r.stderr
    d = json.loads(r.stdout)                          # stdout is the JSON alone
    assert d["scene"].endswith("cross.usda")
    assert [f["time"] for f in d["frames"]] == [0.0, 1.0, 2.0]
    assert d["summary"] == {"frames": 3, "pairs_checked": 9, "pairs_culled": 7,
                            "colliding_pairs": 1, "first_collision_time": 1.0,
                            "incomplete": 0}
    assert "colliding pair" in r.stderr and "/World/A" in r.stderr
    assert main(["check", str(crossing_usd), "--time", "0", "--json",
                 str(tmp_path / "r.json")]) == 0
    assert "no collision" in capsys.readouterr().out
    d = json.loads((tmp_path / "r.json").read_text())
    assert d["frames"] == [{"time": 0.0, "pairs": []}]
    assert d["summary"]["pairs_culled"] == 3
    assert main(["check", str(crossing_usd)]) == 0          # default time: B raised
    assert main(["check", str(crossing_usd), "--frames", "0:2:1"]) == 1
    assert "first collision at time 1" in capsys.readouterr().out


# --- the annotated layer ---------------------------------------------------------------

def test_layer_annotates_the_scene(crossing_usd, tmp_path):
    before = sha(crossing_usd)
    out = tmp_path / "results" / "cross_check.usda"
    out.parent.mkdir()
    r = run_cli(crossing_usd, "--all-times", "--out", out)
    assert r.returncode == 1, r.stderr
    assert sha(crossing_usd) == before
    assert not [p for p in out.parent.iterdir() if p != out]      # no temporary left
    layer = Sdf.Layer.FindOrOpen(str(out))
    (sub,) = layer.subLayerPaths
    assert not os.path.isabs(sub)
    assert (out.parent / sub).resolve() == crossing_usd.resolve()
    info = layer.customLayerData["cadlink"]
    assert info["version"] == "0.1.0" and info["tolerance"] == 1e-9
    assert info["frames"] == 3 and info["collidingPairs"] == 1
    assert info["firstCollisionTime"] == 1.0
    for path in ("/World/A", "/World/B", "/World/Far"):
        assert layer.GetPrimAtPath(path).specifier == Sdf.SpecifierOver
    stage = Usd.Stage.Open(str(out))
    a = stage.GetPrimAtPath("/World/A")
    col = a.GetAttribute("cadlink:colliding")
    assert col.GetTimeSamples() == [0.0, 1.0, 2.0]
    assert [col.Get(t) for t in (0.0, 1.0, 2.0)] == [False, True, True]
    assert [str(p) for p in a.GetRelationship("cadlink:collidesWith").GetTargets()] == \
        ["/World/B"]
    far = stage.GetPrimAtPath("/World/Far")
    assert far.GetRelationship("cadlink:collidesWith").GetTargets() == []
    assert not any(far.GetAttribute("cadlink:colliding").Get(t) for t in (0.0, 1.0, 2.0))
    pv = UsdGeom.PrimvarsAPI(a).GetPrimvar("displayColor")
    assert pv.GetInterpolation() == UsdGeom.Tokens.constant
    assert list(pv.Get(1.0)) == [Gf.Vec3f(1, 0, 0)] and list(pv.Get(2.0)) == [Gf.Vec3f(1, 0, 0)]
    assert list(pv.Get(0.0)) != [Gf.Vec3f(1, 0, 0)]
    assert not UsdGeom.PrimvarsAPI(far).GetPrimvar("displayColor").HasAuthoredValue()
    # the source's own prims are composed under the overs
    assert UsdGeom.Cylinder(a).GetRadiusAttr().Get() == 1.0
    res = stage.GetPrimAtPath("/CadlinkResults")
    assert res
    curves = [p for p in Usd.PrimRange(res) if p.IsA(UsdGeom.BasisCurves)]
    points = [p for p in Usd.PrimRange(res) if p.IsA(UsdGeom.Points)]
    assert len(curves) == 1 and len(points) == 1
    for p in (*curves, *points):
        assert [str(t) for t in p.GetRelationship("cadlink:solids").GetTargets()] == \
            ["/World/A", "/World/B"]
        assert p.GetAttribute("cadlink:kind").Get() == "surface"
    bc = UsdGeom.BasisCurves(curves[0])
    assert bc.GetTypeAttr().Get() == UsdGeom.Tokens.linear
    counts = bc.GetCurveVertexCountsAttr()
    assert counts.GetTimeSamples() == [0.0, 1.0, 2.0]
    assert len(counts.Get(0.0)) == 0 and sum(counts.Get(1.0)) == len(bc.GetPointsAttr().Get(1.0))
    assert sum(counts.Get(1.0)) > 2
    # world coordinates: the curve points lie on both cylinders (B raised to z = 1.5)
    for q in bc.GetPointsAttr().Get(1.0):
        assert q[1] ** 2 + q[2] ** 2 == pytest.approx(1.0, abs=1e-4)
        assert q[0] ** 2 + (q[2] - 1.5) ** 2 == pytest.approx(1.0, abs=1e-4)
    wp = UsdGeom.Points(points[0]).GetPointsAttr()
    assert len(wp.Get(0.0)) == 0 and len(wp.Get(1.0)) > 0


def test_existing_layer_needs_force(crossing_usd, tmp_path):
    out = tmp_path / "check.usda"
    assert run_cli(crossing_usd, "--time", 1, "--out", out).returncode == 1
    first = out.read_bytes()
    r = run_cli(crossing_usd, "--all-times", "--out", out)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and str(out) in r.stderr and "--force" in r.stderr
    assert "Traceback" not in r.stderr
    assert out.read_bytes() == first
    r = run_cli(crossing_usd, "--all-times", "--out", out, "--force")
    assert r.returncode == 1, r.stderr
    assert out.read_bytes() != first
    assert Sdf.Layer.OpenAsAnonymous(str(out)).customLayerData["cadlink"]["frames"] == 3
    # never the source, even with --force
    before = sha(crossing_usd)
    r = run_cli(crossing_usd, "--out", crossing_usd, "--force")
    assert r.returncode == 2 and sha(crossing_usd) == before


def test_single_frame_layer_uses_default_values(crossing_usd, tmp_path):
    stage = Usd.Stage.Open(str(crossing_usd))
    scene = crossing_scene(str(crossing_usd), stage)
    run = check(scene, [1.0], progress=False)
    out = write_layer(scene, run, tmp_path / "one.usda")
    with pytest.raises(CadlinkError, match="exists"):
        write_layer(scene, run, out)
    st = Usd.Stage.Open(str(out))
    col = st.GetPrimAtPath("/World/B").GetAttribute("cadlink:colliding")
    assert col.GetTimeSamples() == [] and col.Get() is True
    pv = UsdGeom.PrimvarsAPI(st.GetPrimAtPath("/World/B")).GetPrimvar("displayColor")
    assert list(pv.Get()) == [Gf.Vec3f(1, 0, 0)]
    assert st.GetRootLayer().subLayerPaths[0] == os.path.relpath(crossing_usd, tmp_path)


# --- bad input -------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["missing", "not_usd", "garbage_usda"])
def test_bad_scene_exits_2_with_one_message(tmp_path, kind):
    if kind == "missing":
        scene = tmp_path / "nope.usda"
    elif kind == "not_usd":
        scene = tmp_path / "notes.txt"
        scene.write_text("hello\n")
    else:
        scene = tmp_path / "broken.usda"
        scene.write_text("this is not usd {{{\n")
    out = tmp_path / "out.usda"
    r = run_cli(scene, "--out", out, "--json", tmp_path / "r.json")
    assert r.returncode == 2
    assert r.stderr.startswith("cadlink: error: ") and r.stderr.count("\n") == 1, r.stderr
    assert scene.name in r.stderr and "Traceback" not in r.stderr
    assert not out.exists() and not (tmp_path / "r.json").exists()
    assert r.stdout == ""


def test_bad_scene_data_names_prim_and_attribute(tmp_path):
    path = tmp_path / "bad_radius.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.Sphere.Define(stage, "/World/Ball").CreateRadiusAttr(-1.0)
    stage.GetRootLayer().Save()
    r = run_cli(path, "--out", tmp_path / "o.usda")
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "bad_radius.usda" in r.stderr and "/World/Ball" in r.stderr
    assert "radius" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o.usda").exists()


def test_bad_options_exit_2(crossing_usd, tmp_path, capsys):
    for bad in (["--frames", "4:0:1"], ["--time", "1", "--all-times"], ["--tolerance", "-1"]):
        with pytest.raises(SystemExit) as exc:          # argparse usage errors
            main(["check", str(crossing_usd), *bad])
        assert exc.value.code == 2
    capsys.readouterr()
    for out in (tmp_path / "no" / "dir" / "o.usda", tmp_path / "o.txt"):
        assert main(["check", str(crossing_usd), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("cadlink: error: ") and err.count("\n") == 1
        assert str(out) in err and not out.exists()


# --- the bundled die set ---------------------------------------------------------------

def test_committed_die_set_is_current():
    from cadlink.bundled import sample_path
    from cadlink.samples.make_die_set import build

    stage = build()
    assert sample_path("die_set.usda").read_text() == stage.GetRootLayer().ExportToString()


def test_die_set_structure():
    from cadlink.bundled import sample_path

    stage = Usd.Stage.Open(str(sample_path("die_set.usda")))
    solids = [p for p in stage.Traverse()
              if p.GetAttribute("cadlink:role").Get() == "solid" or p.IsA(UsdGeom.Gprim)]
    assert len(solids) == 8
    lower = stage.GetPrimAtPath("/World/DieSet/LowerDie")
    signs = [c.GetAttribute("cadlink:sign").Get() for c in lower.GetChildren()]
    assert signs.count("negative") == 8                     # 4 holes x top and bottom
    assert sum(c.GetAttribute("cadlink:surface").Get() == "cylinder"
               for c in lower.GetChildren()) == 4           # hole walls
    assert len([p for p in stage.Traverse() if p.IsA(UsdPhysics.FixedJoint)]) == 5
    ram = UsdGeom.Xformable(stage.GetPrimAtPath("/World/DieSet/Ram"))
    assert ram.GetTimeSamples() == [float(t) for t in range(0, 49, 4)]


def test_default_scene_is_the_die_set_and_collides_at_the_end(tmp_path):
    r = run_cli("--all-times", "--json", tmp_path / "die.json", "--no-progress", cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    assert "bundled die set" in r.stdout
    d = json.loads((tmp_path / "die.json").read_text())
    assert d["summary"]["frames"] == 13
    assert d["summary"]["colliding_pairs"] == 1
    assert d["summary"]["first_collision_time"] == 44.0
    hits = [(f["time"], p["a"], p["b"]) for f in d["frames"] for p in f["pairs"]
            if p["colliding"]]
    assert hits == [(t, "/World/DieSet/Ram/Punch", "/World/DieSet/Sheet") for t in (44.0, 48.0)]
    assert len(d["filtered"]) == 6
    # the guide posts slide through the punch holder's holes without touching
    assert all(not p["colliding"] for f in d["frames"] for p in f["pairs"]
               if p["b"].endswith("UpperPlate"))
