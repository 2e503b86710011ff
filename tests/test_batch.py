"""``cadlink batch``: many programs on a process pool or a Dask cluster, with the
same answers as ``cadlink plan`` frame for frame, whatever the executor and the
chunk size; bad jobs fail alone, dead workers are retried, ``--resume``."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import psutil
import pytest

from cadlink.batch import (
    MIN_CHUNK,
    Job,
    check_configurations,
    chunk_tasks,
    load_manifest,
    run_batch,
)
from cadlink.cli import main
from cadlink.detector import CollisionRequest
from cadlink.planning import plan, plan_report
from cadlink.program import joint_specs, load_program
from cadlink.scene import load_scene
from cadlink.trajectory import load_trajectory

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"

# the bundled cell's program around its collision (t = 8), as three waypoints: a job
# with a safety margin (exact distances: costly per step) kept short
SHORT = """time,Joint1,Joint2,Joint3,Joint4,Joint5,Joint6
6,0.0000,-67.9150,93.7090,-115.7940,-90.0000,0.0000
8,21.3750,-75.9030,104.7190,-118.8160,-90.0000,0.0000
10,0.0000,-109.9490,136.6670,-116.7180,-90.0000,0.0000
"""

MANIFEST = """scene,trajectory,dt,margin,name
robot_cell.usda,robot_cell.csv,0.5,,fine
robot_cell.usda,robot_cell.csv,1.0,,coarse
robot_cell.usda,short.csv,,0.01,near
"""

MANIFEST_TOML = """[[job]]
scene = "robot_cell.usda"
trajectory = "robot_cell.csv"
dt = 0.5
name = "fine"

[[job]]
scene = "robot_cell.usda"
trajectory = "robot_cell.csv"
dt = 1.0
name = "coarse"

[[job]]
scene = "robot_cell.usda"
trajectory = "short.csv"
margin = 0.01
name = "near"
"""


def _cell(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("robot_cell.usda", "robot_cell.csv"):
        shutil.copy(SAMPLES / name, folder / name)
    (folder / "short.csv").write_text(SHORT)
    (folder / "jobs.csv").write_text(MANIFEST)
    (folder / "jobs.toml").write_text(MANIFEST_TOML)
    return folder


def _reference(job: Job):
    """``cadlink plan``'s run and report of a job (serial)."""
    scene = load_scene(job.scene)
    kin = scene.kinematics()
    traj = load_trajectory(job.trajectory, joint_specs(kin)).sample(job.dt)
    run = plan(load_program(scene, traj), CollisionRequest(margin=job.margin), progress=False)
    return run, json.loads(json.dumps(plan_report(run, job.trajectory)))


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    """The bundled cell in a folder with the manifests, and the serial references."""
    d = _cell(tmp_path_factory.mktemp("cell"))
    jobs = load_manifest(d / "jobs.csv")
    refs = {j.name: _reference(j) for j in jobs}
    return d, jobs, refs


def _out(tmp_path: Path, name: str) -> Path:
    p = tmp_path / name
    p.mkdir()
    return p


def _assert_same(results, jobs, refs, out: Path):
    """Every job ok, its report equal to the serial one (frames and plan section)."""
    assert [r.job for r in results] == list(jobs)
    for r in results:
        assert r.status == "ok", (r.job.name, r.error)
        run, ref = refs[r.job.name]
        assert r.frames == len(ref["frames"])
        assert r.report == str(out / f"{r.job.name}.json")
        assert Path(r.layer).is_file()
        got = json.loads(Path(r.report).read_text())
        assert len(got["frames"]) == len(ref["frames"])
        for k, (a, b) in enumerate(zip(got["frames"], ref["frames"], strict=True)):
            assert a == b, f"{r.job.name}: frame {k} (t = {b['time']}) differs"
        assert got["plan"] == ref["plan"]
        assert got["summary"] == ref["summary"]
        assert r.first_collision_time == run.first_collision_time
        assert r.colliding_pairs == list(run.colliding_pairs())


# ---------------------------------------------------------------------------
# 1. the same answers for every executor and chunk size
# ---------------------------------------------------------------------------
def test_references_are_meaningful(cell):
    """The references exercise what is compared: collisions, several pairs per
    frame, a margin job with distances."""
    _, jobs, refs = cell
    assert [len(refs[j.name][1]["frames"]) for j in jobs] == [21, 11, 3]
    for j in jobs:
        run, rep = refs[j.name]
        assert run.first_collision_time == 8.0
        assert rep["plan"]["colliding_pairs"]
        assert sum(len(f["pairs"]) for f in rep["frames"]) > len(rep["frames"])
    near = refs["near"][1]
    assert near["plan"]["closest_calls"]
    assert all(c["clearance"] is not None for c in near["plan"]["closest_calls"])


@pytest.mark.parametrize("chunk", [1, 4, 50])
def test_local_pool_equals_serial_plan(cell, tmp_path, chunk):
    _, jobs, refs = cell
    out = _out(tmp_path, "out")
    results = run_batch(jobs, out, executor="local", workers=2, chunk=chunk)
    _assert_same(results, jobs, refs, out)


def test_dask_local_cluster_equals_serial_plan(cell, tmp_path):
    pytest.importorskip("dask.distributed")
    _, jobs, refs = cell
    out = _out(tmp_path, "out")
    results = run_batch(jobs, out, executor="dask", workers=2, chunk=3)
    _assert_same(results, jobs, refs, out)


def _covers(tasks, steps: dict[int, int]) -> None:
    """Each job's chunks run from 0 to its steps, contiguous, in order; jobs in
    manifest order, each once."""
    ends: dict[int, int] = {}
    for j, a, b in tasks:
        assert ends.get(j, 0) == a and (b > a or steps[j] == 0)
        assert j not in ends or list(ends)[-1] == j             # a job's chunks together
        ends[j] = b
    assert list(ends) == list(steps) and ends == steps


@pytest.mark.parametrize("workers", [1, 2, 3, 8])
def test_chunk_tasks_cut_every_job_once(workers):
    rng = np.random.default_rng(workers)
    for _ in range(20):
        jobs = np.sort(rng.choice(40, 6, replace=False))
        steps = {int(j): int(n) for j, n in zip(jobs, rng.integers(0, 700, 6), strict=True)}
        steps[int(jobs[0])] = 0                                  # a job of no step
        for chunk in (None, 1, 7, MIN_CHUNK, 10_000):
            tasks = chunk_tasks(steps, workers, chunk)
            _covers(tasks, steps)
            for j, a, b in tasks:
                if chunk is not None:
                    assert b - a == min(chunk, steps[j] - a)
                else:
                    assert b - a >= min(MIN_CHUNK, steps[j])
        if workers == 1:
            assert chunk_tasks(steps, 1) == [(j, 0, n) for j, n in steps.items()]


def test_chunk_tasks_whole_jobs_first_small_chunks_last():
    """8 programs of 1001 steps on 2 workers: the first half of the steps go as whole
    jobs, the chunks shrink to MIN_CHUNK at the end (not 168 chunks of 50)."""
    steps = dict.fromkeys(range(8), 1001)
    tasks = chunk_tasks(steps, 2)
    _covers(tasks, steps)
    assert [j for j, a, b in tasks if (a, b) == (0, 1001)] == [0, 1, 2, 3, 4]
    sizes = [b - a for _, a, b in tasks]
    assert sizes[-1] < 2 * MIN_CHUNK and min(sizes) >= MIN_CHUNK and len(tasks) < 30
    assert chunk_tasks(steps, 1) == [(j, 0, 1001) for j in range(8)]


def test_default_chunks_split_a_long_job_and_equal_plan(cell, tmp_path):
    """The batch's own cut (a long job split over the workers, a short one whole):
    reports as the serial plan's; each layer byte for byte ``cadlink plan --out``'s."""
    _, jobs, refs = cell
    long = Job("long", jobs[0].scene, jobs[0].trajectory, 0.05)
    run, ref = _reference(long)
    assert len(run.times) == 201
    assert len(chunk_tasks({0: 201, 1: 21}, 2)) == 4            # 3 chunks, then a whole job
    out = _out(tmp_path, "out")
    results = run_batch([long, jobs[0]], out, workers=2)
    _assert_same(results, [long, jobs[0]], {**refs, "long": (run, ref)}, out)
    plans = _out(tmp_path, "plans")          # as deep as out: the same relative sublayer
    for job in (long, jobs[0]):
        code = main(["plan", job.scene, "--trajectory", job.trajectory, "--dt", str(job.dt),
                     "--out", str(plans / f"{job.name}.usda"), "--json",
                     str(plans / f"{job.name}.json"), "--no-progress", "-q"])
        assert code == 1
        assert (plans / f"{job.name}.usda").read_bytes() == (out / f"{job.name}.usda").read_bytes()
        got = json.loads((out / f"{job.name}.json").read_text())
        assert {k: v for k, v in got.items() if k not in ("provenance", "layer")} == \
            json.loads((plans / f"{job.name}.json").read_text())


def test_progress_counts_every_frame(cell, tmp_path):
    _, jobs, refs = cell
    seen = []

    class Bar:
        def __init__(self, total):
            seen.append(("total", total))

        def update(self, n):
            seen.append(("update", n))

        def close(self):
            seen.append(("close", None))

    run_batch(jobs[:2], _out(tmp_path, "out"), workers=2, chunk=4, progress=Bar)
    total = sum(len(refs[j.name][1]["frames"]) for j in jobs[:2])
    assert seen[0] == ("total", total)
    assert sum(n for k, n in seen if k == "update") == total
    assert seen[-1] == ("close", None)


def test_cli_batch_exit_status_and_summary(cell, tmp_path, capsys):
    d, jobs, refs = cell
    out = _out(tmp_path, "out")
    summary = tmp_path / "summary.json"
    code = main(["batch", str(d / "jobs.csv"), "--workers", "2", "--chunk", "5",
                 "--out-dir", str(out), "--json", str(summary), "--no-progress"])
    assert code == 1                                   # the jobs collide
    data = json.loads(summary.read_text())
    assert [j["name"] for j in data["jobs"]] == [j.name for j in jobs]
    for j in data["jobs"]:
        run, ref = refs[j["name"]]
        assert j["status"] == "ok" and j["error"] is None
        assert j["frames"] == len(ref["frames"])
        assert j["first_collision_time"] == run.first_collision_time
        assert j["colliding_pairs"] == [list(p) for p in run.colliding_pairs()]
        got = json.loads((out / f"{j['name']}.json").read_text())
        assert got["frames"] == ref["frames"] and got["plan"] == ref["plan"]
    text = capsys.readouterr().out
    assert "fine" in text and "coarse" in text and "near" in text


def test_cli_batch_exit_0_without_collision(tmp_path, capsys):
    d = _cell(tmp_path / "cell")
    (d / "free.csv").write_text("\n".join(SHORT.splitlines()[:2]) + "\n")   # t = 6 only
    (d / "free_jobs.csv").write_text("scene,trajectory\nrobot_cell.usda,free.csv\n")
    out = _out(tmp_path, "out")
    code = main(["batch", str(d / "free_jobs.csv"), "--workers", "1", "--out-dir", str(out),
                 "--no-progress"])
    assert code == 0, capsys.readouterr()
    rep = json.loads((out / "job001_robot_cell.json").read_text())
    assert rep["plan"]["first_collision_time"] is None


# ---------------------------------------------------------------------------
# 2. bad jobs fail alone; bad manifests exit 2 with one message
# ---------------------------------------------------------------------------
BAD_JOINT = SHORT.replace("Joint6", "Joint9")


def test_bad_jobs_fail_alone(cell, tmp_path, capsys):
    d = _cell(tmp_path / "cell")
    (d / "bad_joint.csv").write_text(BAD_JOINT)
    (d / "mixed.csv").write_text(
        "scene,trajectory,dt,name\n"
        "robot_cell.usda,robot_cell.csv,1.0,good1\n"
        "missing_cell.usda,robot_cell.csv,1.0,noscene\n"
        "robot_cell.usda,bad_joint.csv,,badjoint\n"
        "robot_cell.usda,robot_cell.csv,0.5,good2\n")
    jobs = load_manifest(d / "mixed.csv")
    out = _out(tmp_path, "out")
    results = run_batch(jobs, out, workers=2, chunk=4)
    by = {r.job.name: r for r in results}
    assert [r.job.name for r in results] == ["good1", "noscene", "badjoint", "good2"]
    assert by["noscene"].status == "error" and "missing_cell.usda" in by["noscene"].error
    assert by["badjoint"].status == "error"
    assert "bad_joint.csv" in by["badjoint"].error and "Joint9" in by["badjoint"].error
    for name in ("noscene", "badjoint"):
        assert by[name].report is None and not (out / f"{name}.json").exists()
        assert not (out / f"{name}.usda").exists()
    refs = cell[2]
    for name, ref in (("good1", refs["coarse"][1]), ("good2", refs["fine"][1])):
        r = by[name]
        assert r.status == "ok" and r.error is None
        got = json.loads((out / f"{name}.json").read_text())
        assert got["frames"] == ref["frames"]
        assert got["plan"] == {**ref["plan"], "trajectory": str(d / "robot_cell.csv")}
        assert (out / f"{name}.usda").is_file()

    out2 = _out(tmp_path, "out2")
    code = main(["batch", str(d / "mixed.csv"), "--workers", "2", "--out-dir", str(out2),
                 "--no-progress"])
    cap = capsys.readouterr()
    assert code == 2
    assert "Traceback" not in cap.err + cap.out
    assert "missing_cell.usda" in cap.out and "bad_joint.csv" in cap.out
    assert (out2 / "good1.json").is_file() and (out2 / "good2.json").is_file()


@pytest.mark.parametrize("name, text", [
    ("nocol.csv", "scene,dt\nrobot_cell.usda,0.5\n"),
    ("dup.csv", "scene,trajectory,name\nrobot_cell.usda,robot_cell.csv,a\n"
                "robot_cell.usda,robot_cell.csv,a\n"),
    ("negdt.csv", "scene,trajectory,dt\nrobot_cell.usda,robot_cell.csv,-1\n"),
    ("textdt.csv", "scene,trajectory,dt\nrobot_cell.usda,robot_cell.csv,fast\n"),
    ("empty.csv", "scene,trajectory\n"),
    ("broken.toml", "[[job]\nscene = 'robot_cell.usda'\n"),
    ("negdt.toml", "[[job]]\nscene = 'robot_cell.usda'\ntrajectory = 'robot_cell.csv'\n"
                   "dt = -1\n"),
    ("dup.toml", "[[job]]\nscene = 'robot_cell.usda'\ntrajectory = 'robot_cell.csv'\n"
                 "name = 'x'\n[[job]]\nscene = 'robot_cell.usda'\n"
                 "trajectory = 'robot_cell.csv'\nname = 'x'\n"),
    ("table.toml", "[job]\nscene = 'robot_cell.usda'\ntrajectory = 'robot_cell.csv'\n"),
    ("binary.csv", b"\xff\xfe\x00\x81scene\n"),
    # a job's name is its output files' name: never a path out of --out-dir
    ("escape.csv", "scene,trajectory,name\nrobot_cell.usda,robot_cell.csv,../escaped\n"),
    ("absolute.toml", "[[job]]\nscene = 'robot_cell.usda'\ntrajectory = 'robot_cell.csv'\n"
                      "name = '/tmp/cadlink_abs_job'\n"),
    ("dotdot.csv", "scene,trajectory,name\nrobot_cell.usda,robot_cell.csv,..\n"),
    ("long.csv", "scene,trajectory,name\nrobot_cell.usda,robot_cell.csv," + "n" * 300 + "\n"),
    ("hidden.csv", "scene,trajectory,name\nrobot_cell.usda,robot_cell.csv,.arm\n"),
    # names that macOS and Windows file systems take for one file
    ("case.csv", "scene,trajectory,name\nrobot_cell.usda,robot_cell.csv,Arm\n"
                 "robot_cell.usda,short.csv,arm\n"),
    ("nfc.toml", "[[job]]\nscene = 'robot_cell.usda'\ntrajectory = 'robot_cell.csv'\n"
                 "name = 'r\u00e9sum\u00e9'\n[[job]]\nscene = 'robot_cell.usda'\n"
                 "trajectory = 'short.csv'\nname = 'RE\u0301SUME\u0301'\n"),
])
def test_bad_manifest_exits_2_with_one_message(tmp_path, capsys, name, text):
    d = _cell(tmp_path / "cell")
    m = d / name
    if isinstance(text, bytes):
        m.write_bytes(text)
    else:
        m.write_text(text)
    out = _out(tmp_path, "out")
    code = main(["batch", str(m), "--out-dir", str(out), "--no-progress"])
    cap = capsys.readouterr()
    assert code == 2
    assert "Traceback" not in cap.err
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cadlink: error: ") and name in lines[0]
    assert list(out.iterdir()) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cell", "out"]   # nothing beside
    assert not Path("/tmp/cadlink_abs_job.json").exists()


def test_missing_manifest_exits_2(tmp_path, capsys):
    code = main(["batch", str(tmp_path / "nope.csv"), "--out-dir", str(tmp_path),
                 "--no-progress"])
    cap = capsys.readouterr()
    assert code == 2 and "nope.csv" in cap.err and "Traceback" not in cap.err


@pytest.mark.parametrize("text", [
    "[[job]]\nscene = 3\ntrajectory = 'robot_cell.csv'\n",
    "job = [1, 2]\n",
])
def test_bad_toml_values_exit_2(tmp_path, capsys, text):
    d = _cell(tmp_path / "cell")
    (d / "typed.toml").write_text(text)
    code = main(["batch", str(d / "typed.toml"), "--out-dir", str(tmp_path), "--no-progress"])
    assert code == 2


# ---------------------------------------------------------------------------
# 3. a worker dies mid-batch: its chunk is retried
# ---------------------------------------------------------------------------
def test_killed_local_worker_is_retried(cell, tmp_path):
    _, jobs, refs = cell
    marker = tmp_path / "marker"
    out = _out(tmp_path, "out")
    results = run_batch(jobs, out, executor="local", workers=2, chunk=4, kill=str(marker))
    assert marker.read_text() == "killed"              # the kill happened
    _assert_same(results, jobs, refs, out)


def test_killed_local_worker_without_retries_fails_loudly(cell, tmp_path):
    """With no retry left the batch says so (never a silent partial report)."""
    from cadlink.entities import CadlinkError

    _, jobs, _ = cell
    out = _out(tmp_path, "out")
    with pytest.raises(CadlinkError, match="retries"):
        run_batch(jobs[:2], out, workers=2, chunk=4, retries=0, kill=str(tmp_path / "m"))
    assert not list(out.glob("*.json"))


def test_killed_dask_worker_is_retried(cell, tmp_path):
    pytest.importorskip("dask.distributed")
    _, jobs, refs = cell
    marker = tmp_path / "marker"
    out = _out(tmp_path, "out")
    results = run_batch(jobs[:2], out, executor="dask", workers=2, chunk=4, kill=str(marker))
    assert marker.read_text() == "killed"
    _assert_same(results, jobs[:2], refs, out)


# ---------------------------------------------------------------------------
# 4. resume
# ---------------------------------------------------------------------------
def test_resume_keeps_reports_and_redoes_missing_or_corrupt(cell, tmp_path):
    d, jobs, refs = cell
    jobs = [*jobs[:2], Job("again", jobs[0].scene, jobs[0].trajectory, 2.0)]
    out = _out(tmp_path, "out")
    first = run_batch(jobs, out, workers=2, chunk=50)
    assert [r.status for r in first] == ["ok"] * 3
    text = {j.name: (out / f"{j.name}.json").read_text() for j in jobs}
    kept = out / "fine.json"
    stamp = kept.stat().st_mtime_ns
    (out / "coarse.json").unlink()
    (out / "again.json").write_text("{not json")
    second = run_batch(jobs, out, workers=2, chunk=50, resume=True)
    by = {r.job.name: r for r in second}
    assert [r.job.name for r in second] == [j.name for j in jobs]
    assert by["fine"].status == "resumed"
    assert kept.stat().st_mtime_ns == stamp and kept.read_text() == text["fine"]
    assert by["coarse"].status == "ok" and by["again"].status == "ok"
    for name in ("coarse", "again"):
        assert (out / f"{name}.json").read_text() == text[name]
    for a, b in zip(first, second, strict=True):
        assert (a.frames, a.first_collision_time, a.colliding_pairs, a.report, a.layer) == \
               (b.frames, b.first_collision_time, b.colliding_pairs, b.report, b.layer)

    # the CLI's --resume: everything is kept now, nothing rewritten
    stamps = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    code = main(["batch", str(d / "jobs.csv"), "--out-dir", str(out), "--resume",
                 "--workers", "1", "--no-progress", "--chunk", "50"])
    assert code == 1
    assert json.loads((out / "near.json").read_text())["plan"] == refs["near"][1]["plan"]
    for name in ("fine.json", "coarse.json", "fine.usda", "coarse.usda"):
        assert (out / name).stat().st_mtime_ns == stamps[name]


def test_without_resume_reports_are_recomputed(cell, tmp_path):
    _, jobs, refs = cell
    out = _out(tmp_path, "out")
    (out / "coarse.json").write_text("{not json")
    results = run_batch(jobs[1:2], out, workers=1)
    assert results[0].status == "ok"
    assert json.loads((out / "coarse.json").read_text())["frames"] == refs["coarse"][1]["frames"]


def _jobs(d: Path, *names: str, trajectory: str = "short.csv", dt: float = 2.0) -> list[Job]:
    return [Job(n, str(d / "robot_cell.usda"), str(d / trajectory), dt) for n in names]


def test_resume_keeps_only_reports_whose_provenance_matches(tmp_path):
    """A report is kept when it records the job's inputs and options as they
    are now; a forged, foreign, stale or layer-less one runs again, saying why."""
    d = _cell(tmp_path / "cell")
    shutil.copy(d / "short.csv", d / "own.csv")
    jobs = [*_jobs(d, "kept", "forged", "foreign", "nolayer", "planted", "margin"),
            *_jobs(d, "edited", trajectory="own.csv")]
    out = _out(tmp_path, "out")
    first = run_batch(jobs, out, workers=1)
    assert [r.status for r in first] == ["ok"] * len(jobs)
    text = {j.name: (out / f"{j.name}.json").read_text() for j in jobs}
    record = json.loads(text["kept"])["provenance"]
    assert record["scene"] == [{"file": str((d / "robot_cell.usda").resolve()),
                                "sha256": hashlib.sha256(
                                    (d / "robot_cell.usda").read_bytes()).hexdigest()}]
    assert record["options"] == {"dt": 2.0, "margin": None, "allow_incomplete": False,
                                 "tolerance": None}
    stamp = (out / "kept.json").stat().st_mtime_ns

    forged = json.loads(text["forged"])
    forged["provenance"]["sha256"] = "0" * 64
    forged["plan"]["first_collision_time"] = None              # what a forger wants
    (out / "forged.json").write_text(json.dumps(forged))
    # JSON that looks enough like a report for the old --resume, but is not cadlink's
    (out / "foreign.json").write_text(json.dumps(
        {"frames": [], "plan": {"first_collision_time": None, "colliding_pairs": []}}))
    (out / "nolayer.usda").unlink()
    layer = json.loads(text["planted"])["layer"]
    assert layer == {"file": "planted.usda",
                     "sha256": hashlib.sha256((out / "planted.usda").read_bytes()).hexdigest()}
    (out / "planted.usda").write_text("#usda 1.0\n")          # a genuine report, another layer
    # the job changed since (its margin), and so did another job's trajectory (its bytes)
    jobs[5] = Job("margin", jobs[5].scene, jobs[5].trajectory, 2.0, margin=0.01)
    (d / "own.csv").write_bytes((d / "own.csv").read_bytes().replace(b"\n", b"\r\n"))

    second = run_batch(jobs, out, workers=1, resume=True)
    by = {r.job.name: r for r in second}
    assert by["kept"].status == "resumed" and by["kept"].rerun is None
    assert (out / "kept.json").stat().st_mtime_ns == stamp
    for name, why in (("forged", "provenance"), ("foreign", "not a cadlink report"),
                      ("nolayer", "layer is missing"), ("planted", "not the one written"),
                      ("margin", "provenance"),
                      ("edited", "provenance")):
        assert by[name].status == "ok", (name, by[name].error)
        assert why in by[name].rerun, (name, by[name].rerun)
    for name in ("forged", "foreign", "nolayer", "planted"):
        assert (out / f"{name}.json").read_text() == text[name]
    assert json.loads((out / "margin.json").read_text())["provenance"]["options"]["margin"] \
        == 0.01
    edited = json.loads((out / "edited.json").read_text())["provenance"]
    assert edited["trajectory"]["sha256"] != json.loads(text["edited"])[
        "provenance"]["trajectory"]["sha256"]
    assert edited["sha256"] != json.loads(text["edited"])["provenance"]["sha256"]


def test_cli_resume_says_which_jobs_ran_again(tmp_path, capsys):
    d = _cell(tmp_path / "cell")
    (d / "two.csv").write_text("scene,trajectory,dt,name\nrobot_cell.usda,short.csv,2,a\n"
                               "robot_cell.usda,short.csv,2,b\n")
    out = _out(tmp_path, "out")
    args = ["batch", str(d / "two.csv"), "--out-dir", str(out), "--workers", "1",
            "--no-progress"]
    assert main(args) == 1
    (out / "b.json").write_text("{}")
    summary = tmp_path / "summary.json"
    assert main([*args, "--resume", "--json", str(summary)]) == 1
    text = capsys.readouterr().out
    assert "b: ran again, not resumed: its report is not a cadlink report" in text
    assert "a: ran again" not in text
    jobs = {j["name"]: j for j in json.loads(summary.read_text())["jobs"]}
    assert jobs["a"]["status"] == "resumed" and jobs["a"]["rerun"] is None
    assert jobs["b"]["status"] == "ok" and "not a cadlink report" in jobs["b"]["rerun"]


def test_outputs_through_a_symlink_out_of_out_dir_are_refused(tmp_path):
    d = _cell(tmp_path / "cell")
    out = _out(tmp_path, "out")
    outside = tmp_path / "outside.json"
    outside.write_text("precious")
    (out / "a.json").symlink_to(outside)
    results = run_batch(_jobs(d, "a", "b"), out, workers=1)
    assert results[0].status == "error" and "symbolic link out of --out-dir" in results[0].error
    assert results[1].status == "ok"
    assert outside.read_text() == "precious" and not (out / "a.usda").exists()


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_temporaries_of_dead_writers_are_removed_and_nothing_else(tmp_path):
    from cadlink.io import remove_stale_temporaries

    dead, alive = _dead_pid(), os.getpid()
    stale = [f".a.usda.tmp.{dead}.0123abcd.usda", f".a.json.tmp.{dead}.89abcdef.json",
             f".a.usda.old.{dead}.00ff00ff.usda",
             f".a.usda.tmp.{dead}.0123abcd.Vam01A"]     # USD's own temporary of ours
    others = [f".a.usda.tmp.{alive}.0123abcd.usda",         # a live writer's
              f"a.usda.tmp.{dead}.0123abcd.usda",            # not hidden
              f".a.usda.tmp.{dead}.0123abcd.json",           # not its destination's suffix
              f".a.usda.tmp.{dead}.0123abcz.usda", ".keep", "a.json",
              f".a.json.tmp.{dead}.89abcdef.Vam01A"]   # USD writes no report
    for name in stale + others:
        (tmp_path / name).write_text("x")
    removed = remove_stale_temporaries(tmp_path)
    assert sorted(p.name for p in removed) == sorted(stale)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(others)


# ---------------------------------------------------------------------------
# 4b. kill -9 of a running batch, then --resume
# ---------------------------------------------------------------------------
KILL_JOBS = 4


@pytest.fixture(scope="module")
def killcell(tmp_path_factory):
    """The cell with a manifest of many short jobs, and an uninterrupted run's
    outputs (in a folder as deep as the killed runs' ones: the layers
    sublayer the scene by a relative path)."""
    base = tmp_path_factory.mktemp("kill")
    d = _cell(base / "cell")
    (d / "many.csv").write_text("scene,trajectory,dt,name\n" + "".join(
        f"robot_cell.usda,short.csv,0.5,j{k:02d}\n" for k in range(KILL_JOBS)))
    ref = base / "ref"
    ref.mkdir()
    run_batch(load_manifest(d / "many.csv"), ref, workers=2, chunk=3)
    return base, d, ref


def _marked(marker: str) -> list[psutil.Process]:
    """The live processes that inherited the environment variable set for a test."""
    found = []
    for proc in psutil.process_iter():
        try:
            if proc.status() != psutil.STATUS_ZOMBIE and \
                    proc.environ().get("CADLINK_TEST_KILL") == marker:
                found.append(proc)
        except psutil.Error:
            pass
    return found


@pytest.mark.parametrize("executor", ["local", "dask"])
def test_killed_batch_leaves_nothing_behind_and_resumes(killcell, executor):
    """kill -9 of ``cadlink batch`` mid-run: no worker survives it; a
    temporary its writer left is removed; ``--resume`` keeps the jobs done
    and ends with outputs byte for byte those of an uninterrupted run."""
    if executor == "dask":
        pytest.importorskip("dask.distributed")
    base, d, ref = killcell
    out = base / f"out_{executor}"
    out.mkdir()
    marker = uuid.uuid4().hex
    cli = [sys.executable, "-c", "import sys; from cadlink.cli import main; sys.exit(main())",
           "batch", str(d / "many.csv"), "--out-dir", str(out), "--workers", "2",
           "--chunk", "3", "--no-progress"]
    proc = subprocess.Popen([*cli, "--executor", executor],
                            env={**os.environ, "CADLINK_TEST_KILL": marker},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not list(out.glob("*.json")):          # mid-run: the first job is written
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        workers = [p for p in _marked(marker) if p.pid != proc.pid]
        assert len(workers) >= 2                      # the pool is there to leave behind
    finally:
        proc.kill()
        proc.wait()
    done = {p.name: p.stat().st_mtime_ns for p in out.glob("*.json")}
    assert 0 < len(done) < KILL_JOBS
    deadline = time.monotonic() + 10
    while _marked(marker) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _marked(marker) == []
    # what a writer killed mid-write leaves: its temporary, named with its pid
    stale = out / f".j09.usda.tmp.{proc.pid}.0123abcd.usda"
    stale.write_text("#usda 1.0\n(half")
    # the executor does not change results: resume on the (faster) local pool
    resumed = subprocess.run([*cli, "--resume"], env={**os.environ, "CADLINK_TEST_KILL": marker},
                             capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 1, resumed.stderr                 # the jobs collide
    assert "ran again" not in resumed.stdout
    assert not stale.exists()
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.json") if p.name in done} == done
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in ref.iterdir())
    for p in ref.iterdir():
        assert (out / p.name).read_bytes() == p.read_bytes(), p.name
    assert _marked(marker) == []


# ---------------------------------------------------------------------------
# 5. check_configurations
# ---------------------------------------------------------------------------
def test_check_configurations_equals_plan_verdicts(cell):
    _, jobs, refs = cell
    job = jobs[0]
    run, _ = refs[job.name]
    scene = load_scene(job.scene)
    kin = scene.kinematics()
    expected = np.array([bool(f.colliding) for f in run.frames])
    assert expected.any() and not expected.all()
    Q = np.asarray(run.values)
    assert Q.shape == (len(run.frames), kin.dof)
    got = check_configurations(scene, kin, Q)
    assert got.dtype == bool and got.shape == expected.shape
    assert np.array_equal(got, expected)
    assert np.array_equal(check_configurations(scene, kin, Q, workers=2), expected)
    # one joint vector: an array of one verdict
    k = int(np.argmax(expected))
    assert check_configurations(scene, kin, Q[k]).tolist() == [True]


def test_check_configurations_rejects_wrong_width(cell):
    from cadlink.entities import CadlinkError

    _, jobs, _ = cell
    scene = load_scene(jobs[0].scene)
    kin = scene.kinematics()
    with pytest.raises(CadlinkError, match="columns"):
        check_configurations(scene, kin, np.zeros((2, kin.dof + 1)))


# ---------------------------------------------------------------------------
# 6. TOML manifests
# ---------------------------------------------------------------------------
def test_toml_manifest_equals_csv(cell, tmp_path):
    d, jobs, refs = cell
    assert load_manifest(d / "jobs.toml") == jobs
    # relative to the manifest, not to the working directory
    assert all(Path(j.scene) == d / "robot_cell.usda" for j in jobs)
    out = _out(tmp_path, "out")
    results = run_batch(load_manifest(d / "jobs.toml")[:2], out, workers=2, chunk=7)
    _assert_same(results, jobs[:2], refs, out)


def test_default_names(tmp_path):
    d = _cell(tmp_path / "cell")
    (d / "n.csv").write_text("scene,trajectory\nrobot_cell.usda,robot_cell.csv\n"
                             "robot_cell.usda,short.csv\n")
    (d / "n.toml").write_text("[[job]]\nscene = 'robot_cell.usda'\n"
                              "trajectory = 'robot_cell.csv'\n[[job]]\n"
                              "scene = 'robot_cell.usda'\ntrajectory = 'short.csv'\n")
    names = [j.name for j in load_manifest(d / "n.csv")]
    assert names == ["job001_robot_cell", "job002_robot_cell"]
    assert load_manifest(d / "n.toml") == load_manifest(d / "n.csv")


# ---------------------------------------------------------------------------
# the sources are never written to
# ---------------------------------------------------------------------------
def test_a_job_named_like_its_scene_does_not_overwrite_it(tmp_path):
    d = _cell(tmp_path / "cell")
    (d / "self.csv").write_text("scene,trajectory,name\nrobot_cell.usda,short.csv,robot_cell\n")
    before = (d / "robot_cell.usda").read_bytes()
    results = run_batch(load_manifest(d / "self.csv"), d, workers=1)
    assert results[0].status == "error" and "source" in results[0].error
    assert (d / "robot_cell.usda").read_bytes() == before


def test_a_job_named_like_another_jobs_scene_does_not_overwrite_it(tmp_path):
    d = _cell(tmp_path / "cell")
    shutil.copy(d / "robot_cell.usda", d / "other_cell.usda")
    (d / "cross.csv").write_text("scene,trajectory,name\n"
                                 "other_cell.usda,short.csv,robot_cell\n"
                                 "robot_cell.usda,short.csv,b\n")
    before = (d / "robot_cell.usda").read_bytes()
    run_batch(load_manifest(d / "cross.csv"), d, workers=1)
    assert (d / "robot_cell.usda").read_bytes() == before


# ---------------------------------------------------------------------------
# usage errors
# ---------------------------------------------------------------------------
def test_chunk_0_exits_2(cell, tmp_path, capsys):
    d, _, _ = cell
    code = main(["batch", str(d / "jobs.csv"), "--chunk", "0", "--out-dir", str(tmp_path),
                 "--no-progress"])
    cap = capsys.readouterr()
    assert code == 2 and "--chunk" in cap.err and "Traceback" not in cap.err
    assert list(tmp_path.iterdir()) == []


def test_negative_workers_exits_2(cell, tmp_path, capsys):
    d, _, _ = cell
    code = main(["batch", str(d / "jobs.csv"), "--workers", "-1", "--out-dir", str(tmp_path),
                 "--no-progress"])
    assert code == 2
