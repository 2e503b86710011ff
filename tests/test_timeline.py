"""The clearance timeline (``cadlink plan --margin M --plot FILE.png`` and
the report's ``plan.clearances``): a link swept towards a thin plate, whose
distance to the plate's near edge is known in closed form at every step."""

import json
import math

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom
from test_continuous import PHI, R_LINK, RHO0, RHO1, SPEED, X_HIT, W, write_cell

from cadlink.cli import main
from cadlink.entities import Transform
from cadlink.schema import validate_report

MARGIN = 0.05
PROGRAM = "time,J1\n0,40\n6,70\n"       # 40° -> 70° through the plate at 60°
DT = 0.25


def edge_distance(t: float) -> float:
    """The link's distance to the plate at time t while it approaches (the
    near vertical edge against the cylinder's side; test_continuous)."""
    x = math.radians(PHI - (40.0 + SPEED * 0.5 * t))
    return RHO0 * math.sin(x) - 0.5 * W * math.cos(x) - R_LINK


def native_plate(cell):
    """The cell's plate as a scaled, turned ``UsdGeom.Cube``: a convex
    primitive, whose distances are the batched closed forms (a fast test)."""
    stage = Usd.Stage.Open(str(cell))
    stage.RemovePrim("/World/Plate")
    phi, mid = math.radians(PHI), 0.5 * (RHO0 + RHO1)
    M = np.diag([RHO1 - RHO0, W, 0.2, 1.0])
    M = Transform.from_rotvec([0, 0, phi], [mid * math.cos(phi), mid * math.sin(phi), 0]
                              ).as_matrix() @ M
    cube = UsdGeom.Cube.Define(stage, "/World/Plate")
    cube.CreateSizeAttr(1.0)
    cube.AddTransformOp().Set(Gf.Matrix4d(M.T.tolist()))
    stage.GetRootLayer().Save()
    return cell


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    d = tmp_path_factory.mktemp("timeline")
    path = native_plate(write_cell(d / "cell.usda"))
    (d / "cell.csv").write_text(PROGRAM)
    return path


def _plan(cell, *extra, plot="clearance.png"):
    out, png = cell.parent / "plan.json", cell.parent / plot
    out.unlink(missing_ok=True)
    png.unlink(missing_ok=True)
    code = main(["plan", str(cell), "--dt", str(DT), "--json", str(out), "--no-progress", "-q",
                 *extra, "--plot", str(png)])
    return code, out, png


@pytest.fixture(scope="module")
def planned(cell):
    code, out, png = _plan(cell, "--margin", str(MARGIN), "--continuous")
    return code, json.loads(out.read_text()), png.read_bytes()


def test_timeline_json_holds_the_closed_form_and_plot_is_written(planned):
    code, doc, png = planned
    assert code == 1                                        # the link goes through the plate
    validate_report(doc)
    series = {(c["a"], c["b"]): c["clearance"] for c in doc["plan"]["clearances"]}
    rows = series[("/World/Link", "/World/Plate")]
    times = [r["time"] for r in rows]
    assert times == sorted(times)
    # every step closer than the margin by the closed form is listed, with
    # the closed form inside its certified interval and equal to the value
    approach = [k * DT for k in range(int(6 / DT) + 1)
                if 40.0 + SPEED * 0.5 * k * DT < PHI - math.degrees(X_HIT) - 0.01]
    close = [t for t in approach if edge_distance(t) < MARGIN]
    assert len(close) >= 4
    by_time = {r["time"]: r for r in rows}
    for t in close:
        r = by_time[t]
        d = edge_distance(t)
        assert r["lower"] - 1e-12 <= d <= r["upper"] + 1e-12
        assert abs(r["upper"] - d) < 1e-9
    # colliding steps are 0, 0 and the timeline reaches them
    frames = {f["time"]: f for f in doc["frames"]}
    hits = [t for t, f in frames.items() if any(p["colliding"] for p in f["pairs"])]
    assert hits and all(by_time[t]["lower"] == by_time[t]["upper"] == 0.0 for t in hits)
    # the continuous check's first contact precedes the first colliding step
    assert doc["summary"]["first_collision_time"] <= min(hits)
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_timeline_agrees_with_the_frames_distances(planned):
    doc = planned[1]
    listed = {}
    for f in doc["frames"]:
        for p in f["pairs"]:
            listed.setdefault((p["a"], p["b"]), []).append((f["time"], p["distance"]))
    for c in doc["plan"]["clearances"]:
        got = [(r["time"], r["upper"]) for r in c["clearance"]]
        assert got == listed[(c["a"], c["b"])]
    uppers = [min(r["upper"] for r in c["clearance"]) for c in doc["plan"]["clearances"]]
    assert uppers == sorted(uppers)                          # closest first
    assert np.all([r["lower"] <= r["upper"] for c in doc["plan"]["clearances"]
                   for r in c["clearance"]])


@pytest.mark.parametrize("args, plot, words", [
    ([], "clearance.png", "--margin"),                       # a plot needs distances
    (["--margin", "0.05"], "timeline.jpg", "PNG"),
])
def test_plot_usage_errors_exit_2_and_write_nothing(cell, capsys, args, plot, words):
    code, out, png = _plan(cell, *args, plot=plot)
    err = capsys.readouterr().err
    assert code == 2 and words in err and "Traceback" not in err
    assert not out.exists() and not png.exists()
