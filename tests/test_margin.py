"""Safety margins (``--margin``) on ``cadlink check`` and ``cadlink plan``: each
listed pair carries its exact distance and witness points, free pairs
closer than the margin are ``near`` (JSON, summary, orange in the layer),
and the colliding verdicts do not change."""

import json

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from cadlink.checking import check
from cadlink.cli import main
from cadlink.detector import CollisionRequest
from cadlink.entities import Transform, box_solid, sphere_solid
from cadlink.scene import load_scene
from cadlink.usd import author_solid, new_stage

GAP = 0.02          # sphere (r 0.2) above a box face (z = 0.3): clearance GAP


@pytest.fixture()
def scene(tmp_path):
    path = tmp_path / "cell.usda"
    stage = new_stage(str(path))
    author_solid(stage, box_solid("/World/Box", [1.0, 0.8, 0.6]))
    author_solid(stage, sphere_solid("/World/Ball", 0.2, pose=Transform.from_translation(
        [0.1, -0.15, 0.5 + GAP])))
    author_solid(stage, sphere_solid("/World/Far", 0.2, pose=Transform.from_translation(
        [3.0, 0.0, 0.0])))
    stage.Save()
    return path


@pytest.mark.parametrize("margin, near", [(0.05, True), (0.01, False)])
def test_check_with_a_margin(scene, margin, near):
    run = check(load_scene(str(scene)), [None], CollisionRequest(margin=margin), progress=False)
    assert not run.colliding
    pairs = {(p.a, p.b): p for p in run.frames[0].pairs}
    ball = pairs.get(("/World/Ball", "/World/Box"))
    if margin > GAP:
        # listed: closer than the margin, with the exact clearance and witnesses
        assert ball is not None and ball.near is near
        assert ball.distance == pytest.approx(GAP, abs=1e-9)
        np.testing.assert_allclose(ball.witness, [[0.1, -0.15, 0.3 + GAP], [0.1, -0.15, 0.3]],
                                   atol=1e-7)
    else:
        assert ball is None or not ball.near
    assert ("/World/Box", "/World/Far") not in pairs       # far beyond any margin
    assert len(run.near_pairs()) == int(near)


def test_margin_does_not_change_colliding_verdicts(tmp_path):
    path = tmp_path / "hit.usda"
    stage = new_stage(str(path))
    author_solid(stage, box_solid("/World/Box", [1.0, 0.8, 0.6]))
    author_solid(stage, sphere_solid("/World/Ball", 0.2, pose=Transform.from_translation(
        [0.1, -0.15, 0.45])))
    stage.Save()
    scene = load_scene(str(path))
    plain = check(scene, [None], progress=False)
    with_margin = check(scene, [None], CollisionRequest(margin=0.1), progress=False)
    (a,), (b,) = plain.frames[0].pairs, with_margin.frames[0].pairs
    assert a.colliding and b.colliding and b.distance == 0.0 and not b.near


def test_cli_margin_json_summary_and_layer(scene, tmp_path, capsys):
    out, layer = tmp_path / "r.json", tmp_path / "l.usda"
    code = main(["check", str(scene), "--margin", "0.05", "--json", str(out),
                 "--out", str(layer)])
    assert code == 0
    text = capsys.readouterr().out
    assert "1 near pair" in text and "distance 0.02" in text
    rep = json.loads(out.read_text())
    assert rep["summary"]["margin"] == 0.05 and rep["summary"]["near_pairs"] == 1
    (p,) = [p for p in rep["frames"][0]["pairs"] if p["b"] == "/World/Box"]
    assert p["near"] is True and p["distance"] == pytest.approx(GAP, abs=1e-9)
    assert len(p["witness"]) == 2
    stage = Usd.Stage.Open(str(layer))
    ball = stage.GetPrimAtPath("/World/Ball")
    assert ball.GetAttribute("cadlink:near").Get() is True
    assert ball.GetAttribute("cadlink:colliding").Get() is False
    colours = [UsdGeom.PrimvarsAPI(g).GetPrimvar("displayColor").Get()
               for g in Usd.PrimRange(ball) if g.IsA(UsdGeom.Gprim)
               and UsdGeom.PrimvarsAPI(g).GetPrimvar("displayColor").HasAuthoredValue()]
    assert stage.GetRootLayer().customLayerData["cadlink"]["nearPairs"] == 1
    assert all(tuple(c[0]) == pytest.approx((1.0, 0.55, 0.0)) for c in colours)
    # without a margin there are no distances in the report
    assert main(["check", str(scene), "--json", str(out)]) == 0
    assert all("distance" not in p for p in json.loads(out.read_text())["frames"][0]["pairs"])


def test_margin_is_in_metres_on_a_centimetre_stage(tmp_path):
    """metersPerUnit = 0.01: two balls 1 cm (1 stage unit) apart are near a
    2 cm margin (--margin 0.02) and free of a 5 mm one; the report gives
    both units."""
    stage = new_stage(meters_per_unit=0.01)
    for name, x in (("A", 0.0), ("B", 11.0)):
        s = UsdGeom.Sphere.Define(stage, f"/{name}")
        s.GetRadiusAttr().Set(5.0)
        s.AddTranslateOp().Set((x, 0.0, 0.0))
    scene = tmp_path / "cm.usda"
    stage.GetRootLayer().Export(str(scene))
    for margin, near in ((0.02, True), (0.005, False)):
        out = tmp_path / f"{margin}.json"
        assert main(["check", str(scene), "--margin", str(margin), "--json", str(out),
                     "-q"]) == 0
        rep = json.loads(out.read_text())
        assert rep["units"] == {"meters_per_unit": 0.01, "up_axis": "Z"}
        assert rep["summary"]["margin"] == pytest.approx(margin / 0.01)
        assert rep["summary"]["margin_m"] == pytest.approx(margin)
        assert rep["summary"]["near_pairs"] == int(near)
        if near:
            [pair] = rep["frames"][0]["pairs"]
            assert pair["distance"] == pytest.approx(1.0, abs=1e-9)
            assert pair["distance_m"] == pytest.approx(0.01, abs=1e-11)
