"""Hostile input (issue 15): composition errors, the typed contract, broken
defaults, non-finite options, file-system limits and tolerances by pair —
each a clean exit 2 naming what is wrong, with nothing written, or the
verdict the contract promises."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from cadlink.cli import main
from cadlink.detector import CollisionRequest, check_solids
from cadlink.entities import SceneError, Transform, sphere_solid
from cadlink.scene import load_scene
from cadlink.usd import author_solid, new_stage

SPHERES = """#usda 1.0
(
    metersPerUnit = 1
)
def Sphere "A"
{
    double radius = 1
}
def Sphere "B"
{
    double radius = 1
    double3 xformOp:translate = (2.000001, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""


def _write(folder: Path, name: str, text: str) -> Path:
    p = folder / name
    p.write_text(text)
    return p


def _run(capsys, *argv: str) -> tuple[int, str]:
    status = main([*map(str, argv), "--no-progress"] if argv[0] in ("check", "plan")
                  else list(map(str, argv)))
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return status, err


def _stage(head: str = "", body: str = "") -> str:
    return f"#usda 1.0\n(\n{head}\n)\n" + body


BALL = 'def Sphere "Ball" { double radius = 1 }\n'.replace("{ ", "{\n").replace(" }", "\n}")


# ---------------------------------------------------------------- composition
@pytest.mark.parametrize("case, head, body, named", [
    ("sublayer", "subLayers = [@nope.usda@]", BALL, "@nope.usda@"),
    ("reference", "", BALL + 'def Xform "R" (\n references = @gone.usda@\n) {\n}\n',
     "@gone.usda@"),
    ("payload", "", BALL + 'def Xform "P" (\n payload = @gone.usda@\n) {\n}\n', "payload"),
    ("prim path", "", BALL + 'def Xform "Q" (\n references = @ball.usda@</Nope>\n) {\n}\n',
     "</Nope>"),
    ("arc cycle", "", BALL + 'def Xform "C" (\n references = @scene.usda@</C>\n) {\n}\n',
     "Cycle"),
])
def test_composition_errors_are_bad_input(tmp_path, capsys, case, head, body, named):
    _write(tmp_path, "ball.usda", _stage(body=BALL))
    scene = _write(tmp_path, "scene.usda", _stage(head, body))
    out = tmp_path / "out.json"
    status, err = _run(capsys, "check", scene, "--json", out)
    assert status == 2, case
    assert "composition error" in err and named in err and str(scene) in err
    assert not out.exists()
    # listed, not hidden, with --allow-incomplete
    status, _ = _run(capsys, "check", scene, "--json", out, "--allow-incomplete")
    assert status == 0
    listed = json.loads(out.read_text())["incomplete"]
    assert any(r["what"].startswith("composition error") and named in r["why"]
               for r in listed), listed


def test_a_sublayer_cycle_and_a_missing_sublayer_mark_every_pair(tmp_path, capsys):
    _write(tmp_path, "cells.usda", _stage("subLayers = [@scene.usda@]"))
    scene = _write(tmp_path, "scene.usda", _stage(
        "subLayers = [@cells.usda@, @fixtures.usda@]", SPHERES.split(")\n", 1)[1]))
    with pytest.raises(SceneError, match=r"composition error: .* \(and 1 more\)"):
        load_scene(scene)
    out = tmp_path / "out.json"
    # free, but decided without the missing sublayer: every verdict says so
    status, _ = _run(capsys, "check", scene, "--json", out, "--allow-incomplete",
                     "--margin", "0.5")
    assert status == 0
    data = json.loads(out.read_text())
    assert data["summary"]["incomplete"] == 2
    pairs = [p for f in data["frames"] for p in f["pairs"]]
    assert pairs and all(p["complete"] is False for p in pairs)


# ---------------------------------------------------------------- broken stages
def test_a_stage_without_solids_is_bad_input(tmp_path, capsys):
    scene = _write(tmp_path, "empty.usda", _stage(body='def Xform "W" {\n}\n'))
    status, err = _run(capsys, "check", scene, "--json", tmp_path / "o.json")
    assert status == 2 and "no solid" in err and not (tmp_path / "o.json").exists()


def test_a_default_prim_naming_nothing_is_bad_input(tmp_path, capsys):
    scene = _write(tmp_path, "dp.usda", _stage('defaultPrim = "Nope"', BALL))
    status, err = _run(capsys, "check", scene)
    assert status == 2 and "defaultPrim" in err and "'Nope'" in err


ENTITY = """def Xform "S" (
)
{{
    uniform token cadlink:role = "solid"
    def Xform "skin"
    {{
        uniform token cadlink:surface = "sphere"
        {decl}
    }}
}}
"""


@pytest.mark.parametrize("decl, expected", [
    ('string cadlink:radius = "0.5"', "double"),
    ("bool cadlink:radius = 1", "double"),
    ("int cadlink:radius = 1", "double"),
    ("double cadlink:radius = 1\n        double cadlink:uRange = 0", "double2"),
    ('double cadlink:radius = 1\n        string[] cadlink:loops:counts = ["4"]', "int[]"),
])
def test_attributes_of_the_wrong_type_name_the_type_expected(tmp_path, decl, expected):
    scene = _write(tmp_path, "typed.usda", _stage(body=ENTITY.format(decl=decl)))
    with pytest.raises(SceneError, match=f"must be of type {re.escape(expected)}( |$)") as err:
        load_scene(scene)
    assert err.value.prim == "/S/skin" and err.value.attribute.startswith("cadlink:")


@pytest.mark.parametrize("decl", ['string radius = "0.5"', "bool radius = 1", "int radius = 1"])
def test_native_attributes_of_the_wrong_type_are_bad_input(tmp_path, decl):
    scene = _write(tmp_path, "typed.usda", _stage(body=f'def Sphere "S" {{\n {decl}\n}}\n'))
    with pytest.raises(SceneError, match="must be of type double") as err:
        load_scene(scene)
    assert (err.value.prim, err.value.attribute) == ("/S", "radius")


def test_float_and_role_typed_values_are_the_contract_types(tmp_path):
    scene = _write(tmp_path, "typed.usda", _stage(body=ENTITY.format(
        decl="float cadlink:radius = 0.5")))
    assert load_scene(scene).solids[0].solid.size == pytest.approx(1.0)


# ---------------------------------------------------------------- options and outputs
@pytest.mark.parametrize("argv, named", [
    (["--time", "nan"], "--time"), (["--time", "inf"], "--time"),
    (["--tolerance", "1e300"], "--tolerance"), (["--tolerance", "0"], "--tolerance"),
    (["--tolerance-abs", "-1"], "--tolerance-abs"), (["--margin", "nan"], "--margin"),
])
def test_non_finite_or_out_of_range_options_exit_2(tmp_path, capsys, argv, named):
    scene = _write(tmp_path, "s.usda", SPHERES)
    with pytest.raises(SystemExit) as exc:
        main(["check", str(scene), "--json", str(tmp_path / "o.json"), *argv])
    assert exc.value.code == 2 and named in capsys.readouterr().err
    assert not (tmp_path / "o.json").exists()


def test_names_past_the_file_systems_limit_exit_2_before_any_work(tmp_path, capsys):
    scene = _write(tmp_path, "s.usda", SPHERES)
    layer = tmp_path / "ok.usda"
    for long in ("x" * 300 + ".json", "x" * 240 + ".json"):   # the second leaves no room
        status, err = _run(capsys, "check", scene, "--out", layer, "--json", tmp_path / long)
        assert status == 2 and "too long" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.usda"]
    status, err = _run(capsys, "check", scene, "--json", tmp_path / ("d" * 300) / "o.json")
    assert status == 2 and sorted(p.name for p in tmp_path.iterdir()) == ["s.usda"]


# ---------------------------------------------------------------- tolerance by pair
def test_a_far_giant_does_not_change_the_verdict_of_two_small_solids(tmp_path, capsys):
    near = _write(tmp_path, "near.usda", SPHERES)
    giant = _write(tmp_path, "giant.usda", SPHERES + 'def Sphere "Far"\n{\n double radius = 1e6\n'
                   ' double3 xformOp:translate = (1e9, 0, 0)\n'
                   ' uniform token[] xformOpOrder = ["xformOp:translate"]\n}\n')
    for scene in (near, giant):
        status, _ = _run(capsys, "check", scene, "--json", tmp_path / "o.json", "--force")
        assert status == 0, scene.name
        data = json.loads((tmp_path / "o.json").read_text())
    assert data["scale"] == pytest.approx(2e6) and data["geometric_tolerance"] == \
        pytest.approx(2e-3)
    # an absolute tolerance larger than the gap makes them touch, in both scenes
    for scene in (near, giant):
        status, _ = _run(capsys, "check", scene, "--json", tmp_path / "o.json",
                         "--tolerance-abs", "1e-5")
        assert status == 1
    assert json.loads((tmp_path / "o.json").read_text())["tolerance_abs"] == 1e-5


@pytest.mark.parametrize("gap", [3e-9, 1e-9])
def test_the_pair_tolerance_scales_with_the_pair(gap):
    # relative 1e-9 of the pair's size 2 is 2e-9: 3e-9 apart is free, 1e-9 touches,
    # at any scale and wherever the pair is
    for s in (1e-3, 1.0, 1e4):
        for shift in (np.zeros(3), np.array([1e3, -2e3, 5e2])):
            a, b = sphere_solid("a", s), sphere_solid("b", s)
            pa = Transform.from_translation(shift * s)
            pb = Transform.from_translation(shift * s + [s * (2 + gap), 0, 0])
            r = check_solids(a.posed(pa), b.posed(pb), CollisionRequest(curves=False))
            assert r.colliding == (gap < 2e-9), (s, shift)


def test_a_solid_with_omissions_is_incomplete_input(tmp_path, capsys):
    """``cadlink:omitted`` (what ``import-step`` could not map) makes the
    solid incomplete input: refused by default, listed with the flag, and its
    verdicts marked incomplete — a partial import is never checked as whole."""
    path = tmp_path / "partial.usda"
    stage = new_stage(str(path))
    author_solid(stage, sphere_solid("/A", 1.0), "/A",
                 omitted=["face 3 (OtherSurface): no cadlink surface for this kind"])
    author_solid(stage, sphere_solid("/B", 1.0, pose=Transform(translation=[1.5, 0, 0])), "/B")
    stage.GetRootLayer().Save()
    assert main(["check", str(path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "/A: face 3 (OtherSurface)" in err and "--allow-incomplete" in err, err
    scene = load_scene(path, allow_incomplete=True)
    assert [(r.path, r.what) for r in scene.incomplete] == [("/A", "face 3 (OtherSurface)")]
    rep = tmp_path / "r.json"
    assert main(["check", str(path), "--allow-incomplete", "--no-progress", "--json",
                 str(rep)]) == 1
    d = json.loads(rep.read_text())
    assert d["summary"]["incomplete"] == 1
    assert [p["complete"] for f in d["frames"] for p in f["pairs"]] == [False]
