"""Batch checking (``cadlink batch``): many robot programs on a process pool
or a Dask cluster, with the same answers wherever they run.

A manifest lists jobs — a scene, a trajectory, optionally ``dt`` and
``margin`` (metres, as ``--margin``; CSV with those columns, or TOML with
``[[job]]`` tables; paths relative to the manifest). Each job is split into chunks of steps
(``chunk`` frames) so that one long program does not leave workers idle;
a worker loads a job's scene once and keeps it for all the chunks of that
job it gets (:func:`_chunk`). Chunks are decided exactly as ``cadlink
plan`` decides steps (:func:`cadlink.planning.step_results`), so the per-frame
results are identical for any executor and chunk size; the parent puts
each job's chunks back in order and writes its report and layer
(:func:`cadlink.planning.plan_report`, :func:`cadlink.layer.write_layer`), each
whole or not at all.

Executors: ``local`` (a ``concurrent.futures`` process pool; a chunk whose
worker dies is retried on a fresh pool, up to ``retries`` times) and
``dask`` (``dask.distributed``: the cluster at ``scheduler``, or a
LocalCluster of processes started and stopped here; Dask itself retries a
task whose worker dies). A job whose input is bad is reported with its
error and the others go on; ``resume`` skips the jobs whose report is
already in the output folder.
"""

from __future__ import annotations

import csv
import json
import os
import sys
import tomllib
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from cadlink.detector import CollisionRequest
from cadlink.detector.trajectories import plan_frames
from cadlink.entities import CadlinkError, SceneError

from .io import Outputs, validate_outputs
from .layer import annotated_layer, sample_copy, stage_layer
from .planning import plan, plan_report, step_results
from .program import Program, load_program
from .scene import load_scene

__all__ = ["Job", "JobResult", "batch_report", "check_configurations", "load_manifest",
           "run_batch"]


@dataclass(frozen=True)
class Job:
    """One robot program of a manifest."""

    name: str
    scene: str
    trajectory: str
    dt: float | None = None
    margin: float | None = None
    allow_incomplete: bool = False


@dataclass
class JobResult:
    """The outcome of one job."""

    job: Job
    status: str                       # "ok", "error" or "resumed"
    frames: int = 0
    first_collision_time: float | None = None
    colliding_pairs: list[tuple[str, str]] = field(default_factory=list)
    error: str | None = None
    report: str | None = None
    layer: str | None = None
    incomplete: int = 0               # omissions of its scene (allow_incomplete)

    def as_dict(self) -> dict:
        return {"name": self.job.name, "scene": self.job.scene,
                "trajectory": self.job.trajectory, "status": self.status,
                "frames": self.frames, "first_collision_time": self.first_collision_time,
                "colliding_pairs": [list(p) for p in self.colliding_pairs],
                "error": self.error, "report": self.report, "layer": self.layer,
                "incomplete": self.incomplete}


# ---------------------------------------------------------------------------
# manifests
# ---------------------------------------------------------------------------
def _number(value, what: str, file: str, row: int) -> float | None:
    if value in (None, ""):
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise SceneError(f"job {row}: {what} must be a number (got {value!r})", file,
                         attribute=what) from None
    if not np.isfinite(x) or x <= 0:
        raise SceneError(f"job {row}: {what} must be > 0 (got {value!r})", file, attribute=what)
    return x


def _flag(value, what: str, file: str, row: int) -> bool | None:
    if value in (None, ""):
        return None
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in ("true", "yes", "1"):
        return True
    if text in ("false", "no", "0"):
        return False
    raise SceneError(f"job {row}: {what} must be true or false (got {value!r})", file,
                     attribute=what)


_NAME_BYTES = 240  # <name>.json and <name>.usda stay within a 255-byte file name


def _plain_name(name: str) -> bool:
    """Whether a job name is a file name inside the output folder and
    nothing else (no separator, no parent, no NUL, short enough)."""
    return bool(name) and name not in (".", "..") and not any(c in name for c in "/\\\0") \
        and len(name.encode("utf-8", "surrogatepass")) <= _NAME_BYTES


def load_manifest(path: str | os.PathLike, allow_incomplete: bool = False) -> list[Job]:
    """The jobs of a CSV (``scene,trajectory[,dt][,margin][,name]
    [,allow_incomplete]``) or TOML (``[[job]]`` tables with those keys)
    manifest; a job without ``allow_incomplete`` gets ``allow_incomplete``.

    Raises
    ------
    SceneError
        A missing or malformed manifest (file, job row and column named).
        Jobs whose files are missing are not errors here: they fail alone.
    """
    file = os.fspath(path)
    if not os.path.isfile(file):
        raise SceneError("no such file", file)
    base = Path(file).resolve().parent
    try:
        if file.lower().endswith(".toml"):
            with open(file, "rb") as f:
                rows = tomllib.load(f).get("job", [])
            if not isinstance(rows, list):
                raise SceneError("[[job]] must be an array of tables", file, attribute="job")
        else:
            with open(file, newline="") as f:
                rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, csv.Error) as exc:
        raise SceneError(f"not a readable manifest ({exc})", file) from None
    jobs, names = [], set()
    for i, row in enumerate(rows, start=1):
        if not isinstance(row, dict):
            raise SceneError(f"job {i}: must be a table of keys (got {type(row).__name__})",
                             file, attribute="job")
        row = {str(k).strip().lower(): (v.strip() if isinstance(v, str) else v)
               for k, v in row.items() if k is not None}
        for key in ("scene", "trajectory"):
            if not row.get(key):
                raise SceneError(f"job {i}: no {key}", file, attribute=key)
            if not isinstance(row[key], str):
                raise SceneError(f"job {i}: {key} must be a path (got {row[key]!r})", file,
                                 attribute=key)
        if row.get("name") is not None and not isinstance(row["name"], str):
            raise SceneError(f"job {i}: name must be text (got {row['name']!r})", file,
                             attribute="name")
        name = str(row.get("name") or f"job{i:03d}_{Path(row['scene']).stem}")
        if not _plain_name(name):
            raise SceneError(f"job {i}: the name {name!r} must be a plain file name (no folder, "
                             f"not '.' or '..', at most {_NAME_BYTES} bytes): the job writes "
                             "<name>.json and <name>.usda inside --out-dir", file,
                             attribute="name")
        if name in names:
            raise SceneError(f"job {i}: the name {name!r} is used twice", file, attribute="name")
        names.add(name)
        allow = _flag(row.get("allow_incomplete"), "allow_incomplete", file, i)
        jobs.append(Job(name, str(base / row["scene"]), str(base / row["trajectory"]),
                        _number(row.get("dt"), "dt", file, i),
                        _number(row.get("margin"), "margin", file, i),
                        allow_incomplete if allow is None else allow))
    if not jobs:
        raise SceneError("the manifest lists no job", file)
    return jobs


# ---------------------------------------------------------------------------
# work on a worker
# ---------------------------------------------------------------------------
_LOADED: dict = {}          # per worker process: the jobs' scenes, loaded once


def _load(job: Job) -> Program:
    key = (job.scene, job.trajectory, job.dt, job.allow_incomplete)
    if key not in _LOADED:
        scene = load_scene(job.scene, allow_incomplete=job.allow_incomplete)
        _LOADED[key] = load_program(scene, job.trajectory, job.dt)
    return _LOADED[key]


def _chunk(job: Job, start: int, stop: int, kill: str | None = None):
    """Steps ``start .. stop - 1`` of a job (runs on a worker)."""
    if kill is not None and not os.path.exists(kill):
        # fault injection for tests: this worker dies once, mid-batch
        Path(kill).write_text("killed")
        os._exit(1)
    prog = _load(job)
    return step_results(prog, start, stop,
                        CollisionRequest(margin=prog.scene.stage_length(job.margin)))


# ---------------------------------------------------------------------------
# executors
# ---------------------------------------------------------------------------
Task = tuple[int, int, int]          # job index, start, stop


def _run_local(jobs, tasks: list[Task], workers: int, on_done, retries: int, kill):
    todo = list(tasks)
    for _attempt in range(retries + 1):
        failed = []
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(_chunk, jobs[j], a, b, kill): (j, a, b) for j, a, b in todo}
            for fut in as_completed(futures):
                task = futures[fut]
                try:
                    on_done(task, fut.result())
                except BrokenProcessPool:
                    failed.append(task)          # its worker died: retry on a new pool
                except CadlinkError as exc:
                    on_done(task, exc)
        if not failed:
            return
        todo, kill = failed, None
    raise CadlinkError(f"{len(todo)} chunks failed after {retries} retries (workers died)")


def _run_dask(jobs, tasks: list[Task], workers: int, scheduler: str | None, on_done,
              retries: int, kill):
    try:
        from dask.distributed import Client, LocalCluster
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise CadlinkError("--executor dask needs dask.distributed, an optional extra: "
                           "pip install 'cadlink[dask]'") from None
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)
    client = Client(scheduler if scheduler is not None else cluster)
    try:
        futures = {client.submit(_chunk, jobs[j], a, b, kill, pure=False, retries=retries):
                   (j, a, b) for j, a, b in tasks}
        for fut in dask_completed(list(futures)):
            task = futures[fut]
            try:
                on_done(task, fut.result())
            except CadlinkError as exc:
                on_done(task, exc)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# ---------------------------------------------------------------------------
# the batch
# ---------------------------------------------------------------------------
def _steps(job: Job) -> int:
    """The number of steps of a job (its inputs read and checked here)."""
    return len(_load(job).times)


def run_batch(jobs: Sequence[Job], out_dir: str | os.PathLike, executor: str = "local",
              workers: int | None = None, chunk: int = 50, scheduler: str | None = None,
              resume: bool = False, progress: Callable | None = None, retries: int = 2,
              kill: str | None = None) -> list[JobResult]:
    """Run every job; each job's report (``<name>.json``) and layer
    (``<name>.usda``) go to ``out_dir``. Returns one :class:`JobResult` per
    job, in manifest order.

    Parameters
    ----------
    executor : {"local", "dask"}
    workers : int, optional
        Processes (default: all cores).
    chunk : int
        Steps per task.
    resume : bool
        Keep the jobs whose report is already in ``out_dir``.
    progress : callable, optional
        ``progress(total)`` returns an object with ``update(n)`` and
        ``close()`` (a tqdm bar) over all frames of all jobs.
    kill : str, optional
        Tests only: the path of a marker file; the first chunk to run
        without it kills its worker (and writes it).
    """
    out = Path(out_dir)
    if not out.is_dir():
        raise SceneError("no such folder", str(out))
    if chunk < 1:
        raise CadlinkError(f"--chunk must be >= 1 (got {chunk})")
    if workers is not None and workers < 1:
        raise CadlinkError(f"--workers must be >= 1 (got {workers})")
    workers = workers or os.cpu_count() or 1
    # never write over an input: a job's outputs must not be any job's scene
    inputs = {Path(p).resolve() for j in jobs for p in (j.scene, j.trajectory)}
    results: list[JobResult] = []
    tasks: list[Task] = []
    steps: dict[int, int] = {}
    for i, job in enumerate(jobs):
        rep = out / f"{job.name}.json"
        if resume and rep.is_file():
            try:
                data = json.loads(rep.read_text())
                results.append(JobResult(job, "resumed", len(data["frames"]),
                                         data["plan"]["first_collision_time"],
                                         [tuple(p[k] for k in ("a", "b"))
                                          for p in data["plan"]["colliding_pairs"]],
                                         report=str(rep), layer=str(out / f"{job.name}.usda")))
                continue
            except (OSError, ValueError, KeyError, TypeError):
                pass                                # unreadable: redo it
        try:
            for target in (out / f"{job.name}.usda", out / f"{job.name}.json"):
                if target.resolve() in inputs:
                    raise SceneError("the job's output would replace a source file of the "
                                     "batch, a scene or a trajectory (rename the job or use "
                                     "another --out-dir)", str(target))
            n = _steps(job)
            validate_outputs([job.scene, job.trajectory],
                             layers=[out / f"{job.name}.usda"], files=[out / f"{job.name}.json"],
                             force=True)
            sample_copy(job.scene, out / f"{job.name}.usda")
        except CadlinkError as exc:
            results.append(JobResult(job, "error", error=str(exc)))
            continue
        results.append(JobResult(job, "ok", n))
        steps[i] = n
        tasks += [(i, a, min(a + chunk, n)) for a in range(0, n, chunk)]
    parts: dict[int, dict[int, list]] = {i: {} for i in steps}
    errors: dict[int, str] = {}
    bar = progress(sum(steps.values())) if progress is not None else None

    def done(task: Task, value) -> None:
        j, a, b = task
        if isinstance(value, Exception):
            errors[j] = str(value)
        else:
            parts[j][a] = value
        if bar is not None:
            bar.update(b - a)

    try:
        if executor == "local":
            _run_local(jobs, tasks, workers, done, retries, kill)
        elif executor == "dask":
            _run_dask(jobs, tasks, workers, scheduler, done, retries, kill)
        else:
            raise CadlinkError(f"unknown executor {executor!r} (local or dask)")
    finally:
        if bar is not None:
            bar.close()
    for r in results:
        i = jobs.index(r.job)
        if r.status != "ok":
            continue
        if i in errors:
            r.status, r.error = "error", errors[i]
            continue
        prog = _load(r.job)
        frames = [res for a in sorted(parts[i]) for res in parts[i][a]]
        run = plan(prog, CollisionRequest(margin=prog.scene.stage_length(r.job.margin)),
                   progress=False, results=frames)
        rep, lay = out / f"{r.job.name}.json", out / f"{r.job.name}.usda"
        with Outputs() as written:            # the job's layer and report, both or neither
            stage_layer(written, lay, annotated_layer(prog.scene, run, lay, run.link_transforms),
                        prog.scene)
            written.text(rep, json.dumps(plan_report(run, r.job.trajectory), indent=2) + "\n")
        r.incomplete = len(prog.scene.incomplete)
        r.first_collision_time = run.first_collision_time
        r.colliding_pairs = list(run.colliding_pairs())
        r.report, r.layer = str(rep), str(lay)
    return results


def batch_report(manifest: str, executor: str, results: Sequence[JobResult]) -> dict:
    """The JSON report of a batch (``cadlink batch --json``, docs/report.md):
    the manifest, the executor and one entry per job, in manifest order."""
    return {"command": "batch", "manifest": manifest, "executor": executor,
            "jobs": [r.as_dict() for r in results]}


def check_configurations(scene, kin, q, tolerance: float | None = None,
                         workers: int = 1) -> np.ndarray:
    """Whether each configuration of a robot collides: ``q (n, dof)`` joint
    vectors (``kin.joint_names`` order) -> bool ``(n,)``. The entry point for
    sampling planners; ``workers > 1`` splits the array over a process pool
    (same verdicts)."""
    Q = np.atleast_2d(np.asarray(q, dtype=float))
    if Q.shape[1] != kin.dof:
        raise CadlinkError(f"q must have {kin.dof} columns (got {Q.shape[1]})")
    if workers > 1 and len(Q) > 1:
        # the workers load the scene from its file (a USD stage does not pickle)
        parts = np.array_split(Q, workers)
        with ProcessPoolExecutor(max_workers=workers) as pool:
            outs = list(pool.map(_configurations, [scene.file] * len(parts), parts,
                                 [tolerance] * len(parts)))
        return np.concatenate(outs)
    request = CollisionRequest(tolerance=tolerance, curves=False, first_only=True)
    ctx = scene.context(request)
    skip = {frozenset(p) for p in scene.skipped_pairs(kin.adjacent_pairs())}
    solids = {s.path: s.solid for s in scene.solids}
    res = plan_frames(solids, kin, list(range(len(Q))), Q, skip, ctx, request)
    return np.array([any(p.colliding for p in step) for step in res], dtype=bool)


def _configurations(file: str, q: np.ndarray, tolerance: float | None) -> np.ndarray:
    scene = load_scene(file)
    return check_configurations(scene, scene.kinematics(), q, tolerance)


def stderr_bar(total: int):
    """A progress bar over ``total`` frames on standard error (only when it
    is a terminal)."""
    return tqdm(total=total, desc="cadlink batch", unit="frame", file=sys.stderr, leave=False,
                disable=None)
