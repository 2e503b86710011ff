"""Long programs (issue 15): a step limit checked before any array is made,
bad times named, the plan's JSON report streamed frame by frame through the
output transaction, byte for byte the report of the whole run."""

from __future__ import annotations

import json
import time
import tracemalloc

import pytest

from cadlink import planning
from cadlink.bundled import sample_path
from cadlink.cli import main
from cadlink.entities import SceneError
from cadlink.io import Outputs
from cadlink.layer import annotated_layer
from cadlink.planning import plan, plan_report
from cadlink.program import load_program
from cadlink.scene import load_scene
from cadlink.trajectory import MAX_STEPS

CELL = sample_path("robot_cell.usda")
PROGRAM = sample_path("robot_cell.csv")


@pytest.fixture(scope="module")
def cell():
    return load_scene(str(CELL))


def _csv(tmp_path, last_row: str):
    """The bundled program with its last row replaced."""
    rows = PROGRAM.read_text().splitlines()
    path = tmp_path / "program.csv"
    path.write_text("\n".join([*rows[:-1], last_row]) + "\n")
    return path, len(rows)


def test_tiny_dt_is_refused_with_its_count_before_any_allocation(cell, capsys):
    tracemalloc.start()
    t0 = time.perf_counter()
    with pytest.raises(SceneError) as err:
        load_program(cell, PROGRAM, dt=1e-9)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert time.perf_counter() - t0 < 2.0 and peak < 5 * 2**20
    assert "10,000,000,001 steps" in str(err.value)
    assert err.value.file == str(PROGRAM) and "--dt 1e-09" in err.value.message
    assert main(["plan", "--dt", "1e-9", "-q"]) == 2
    text = capsys.readouterr().err
    assert str(PROGRAM) in text and "10,000,000,001 steps" in text and "--max-steps" in text
    assert "Traceback" not in text


def test_absurd_and_non_finite_times_name_file_line_and_column(tmp_path, capsys):
    huge, lines = _csv(tmp_path, "1e300,0,-109.949,136.667,-116.718,-90,0")
    assert main(["plan", str(CELL), "--trajectory", str(huge), "--dt", "0.01", "-q"]) == 2
    text = capsys.readouterr().err
    assert f"{huge}: line {lines}: column 'time':" in text and "1e+302 steps" in text
    assert "Traceback" not in text and "internal error" not in text
    # no --dt: two steps are fine, but 1e308 s is no time code at 24 per second
    far, _ = _csv(tmp_path, "1e308,0,-109.949,136.667,-116.718,-90,0")
    assert main(["plan", str(CELL), "--trajectory", str(far), "-q"]) == 2
    text = capsys.readouterr().err
    assert f"{far}: line {lines}: column 'time':" in text and "time code" in text
    for value in ("nan", "inf"):
        bad, _ = _csv(tmp_path, f"{value},0,-109.949,136.667,-116.718,-90,0")
        assert main(["plan", str(CELL), "--trajectory", str(bad), "--dt", "0.5", "-q"]) == 2
        assert f"line {lines}: column 'time': '{value}'" in capsys.readouterr().err
    bad, _ = _csv(tmp_path, "10,0,nan,136.667,-116.718,-90,0")
    assert main(["plan", str(CELL), "--trajectory", str(bad), "-q"]) == 2
    assert f"line {lines}: column 'Joint2': 'nan'" in capsys.readouterr().err


def test_max_steps_lowers_and_raises_the_limit(cell, tmp_path, capsys):
    # the bundled program at --dt 0.5: 21 steps
    assert len(load_program(cell, PROGRAM, dt=0.5, max_steps=21).times) == 21
    with pytest.raises(SceneError, match="21 steps, more than the step limit 20"):
        load_program(cell, PROGRAM, dt=0.5, max_steps=20)
    with pytest.raises(SceneError, match="6 waypoints, more than the step limit 5"):
        load_program(cell, PROGRAM, max_steps=5)
    assert main(["plan", "--dt", "0.5", "--max-steps", "20", "-q"]) == 2
    assert "21 steps, more than the step limit 20" in capsys.readouterr().err
    assert main(["plan", "--max-steps", "6", "-q"]) == 1          # collides at 8 s
    # the default is the documented limit, for plan and crossval alike
    assert main(["plan", "--dt", "1e-6", "-q"]) == 2
    assert f"10,000,001 steps, more than the step limit {MAX_STEPS:,}" in capsys.readouterr().err
    assert main(["crossval", "--dt", "0.5", "--max-steps", "20", "-q"]) == 2
    assert "21 steps" in capsys.readouterr().err
    # --frames of check: the same limit and flag (the frames are made after it)
    die = str(sample_path("die_set.usda"))
    assert main(["check", die, "--frames", "0:2:1", "--max-steps", "2", "-q"]) == 2
    assert "3 frames, more than the step limit 2" in capsys.readouterr().err
    assert main(["check", die, "--frames", "0:2:1", "--max-steps", "3", "-q"]) == 0
    assert main(["check", die, "--frames", "0:1e300:1e-300", "-q"]) == 2
    assert "frames, more than the step limit" in capsys.readouterr().err


@pytest.fixture(scope="module")
def bundled_run(cell):
    return plan(load_program(cell, PROGRAM), progress=False)


def test_streamed_report_is_the_whole_runs_report(bundled_run, tmp_path, capsys):
    want = json.dumps(plan_report(bundled_run, str(PROGRAM)), indent=2) + "\n"
    out = tmp_path / "plan.json"
    assert main(["plan", "--json", str(out), "-q"]) == 1
    assert out.read_text() == want
    assert main(["plan", "--json", "-", "-q"]) == 1
    assert capsys.readouterr().out == want


def test_stream_keeps_no_frame_and_the_layer_needs_only_hits(cell, bundled_run, tmp_path):
    prog = load_program(cell, PROGRAM)
    bare = plan(prog, progress=False, keep="none")
    assert bare.frames == [] and bare.link_transforms == {}
    assert bare.spans() == bundled_run.spans() and bare.closest == bundled_run.closest
    assert bare.nearest() == bundled_run.nearest()
    with pytest.raises(ValueError, match="every frame"):
        plan_report(bare)
    hits = plan(prog, progress=False, keep="hits")
    assert all(p.colliding or p.near for f in hits.frames for p in f.pairs)
    out = tmp_path / "plan.usda"
    layers = [annotated_layer(cell, r, out, r.link_transforms).ExportToString()
              for r in (hits, bundled_run)]
    assert layers[0] == layers[1]


def test_a_failure_mid_stream_leaves_no_file_and_no_temporary(tmp_path, monkeypatch, capsys):
    frames = []
    real = planning.plan_frame

    def failing(run, k, frame):
        if k == 3:
            assert any(tmp_path.iterdir())          # the report was being written
            raise RuntimeError("the detector failed")
        frames.append(k)
        return real(run, k, frame)

    monkeypatch.setattr(planning, "plan_frame", failing)
    out = tmp_path / "plan.json"
    assert main(["plan", "--json", str(out), "-q"]) == 3
    assert "the detector failed" in capsys.readouterr().err
    assert frames == [0, 1, 2] and list(tmp_path.iterdir()) == []


def test_outputs_stream_is_all_or_nothing(tmp_path):
    dest = tmp_path / "report.json"
    with Outputs() as out, out.stream(dest) as fh:
        fh.write("[1,\n")
        fh.write("2]\n")
    assert dest.read_text() == "[1,\n2]\n"
    with pytest.raises(KeyError), Outputs() as out, out.stream(dest) as fh:
        fh.write("partial")
        raise KeyError("stop")
    assert dest.read_text() == "[1,\n2]\n" and [p.name for p in tmp_path.iterdir()] == [
        "report.json"]
