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
each job's chunks back in order and, as soon as its last chunk is in,
writes its report and layer (:func:`cadlink.planning.plan_report`,
:func:`cadlink.layer.write_layer`), both whole or neither.

Executors: ``local`` (a ``concurrent.futures`` process pool; a chunk whose
worker dies is retried on a fresh pool, up to ``retries`` times) and
``dask`` (``dask.distributed``: the cluster at ``scheduler``, or a
LocalCluster of processes started and stopped here; Dask itself retries a
task whose worker dies). Workers end with the batch: a pool worker is
killed by the kernel when its parent dies, even by SIGKILL (Linux
``PR_SET_PDEATHSIG``; elsewhere a thread watching its parent pid,
:func:`_die_with`), and Dask's worker processes exit when the pipe their
parent holds open closes. A job whose input is bad is reported with its
error and the others go on.

Each job's report records its :func:`provenance`: the SHA-256 of its inputs
(every layer of the scene's stage, the trajectory) and of its options;
``resume`` keeps a report already in the output folder only when it is a
cadlink plan report whose provenance is that of the job now (else the job
runs again, and :attr:`JobResult.rerun` says why). A batch first removes
the temporaries a killed writer left in the output folder
(:func:`cadlink.io.remove_stale_temporaries`).
"""

from __future__ import annotations

import csv
import ctypes
import hashlib
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
import tomllib
import unicodedata
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Ar
from tqdm import tqdm

from cadlink.detector import CollisionRequest
from cadlink.detector.trajectories import plan_frames
from cadlink.entities import CadlinkError, SceneError

from . import __version__
from .io import Outputs, remove_stale_temporaries, validate_outputs
from .layer import annotated_layer, sample_copy, stage_layer
from .planning import plan, plan_report, step_results
from .program import Program, load_program
from .scene import Scene, load_scene
from .schema import ReportError, report_kind, validate_report

__all__ = ["Job", "JobResult", "batch_report", "check_configurations", "load_manifest",
           "provenance", "run_batch"]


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
    rerun: str | None = None          # resume: why the report found was not kept

    def as_dict(self) -> dict:
        return {"name": self.job.name, "scene": self.job.scene,
                "trajectory": self.job.trajectory, "status": self.status,
                "frames": self.frames, "first_collision_time": self.first_collision_time,
                "colliding_pairs": [list(p) for p in self.colliding_pairs],
                "error": self.error, "report": self.report, "layer": self.layer,
                "incomplete": self.incomplete, "rerun": self.rerun}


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
    nothing else (no separator, not hidden, no NUL, short enough)."""
    return bool(name) and not name.startswith(".") and not any(c in name for c in "/\\\0") \
        and len(name.encode("utf-8", "surrogatepass")) <= _NAME_BYTES


def _name_key(name: str) -> str:
    """The file a name stands for on a case-folding file system (macOS,
    Windows): two names of one key would write the same files."""
    return unicodedata.normalize("NFC", name).casefold()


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
    jobs: list[Job] = []
    names: dict[str, tuple[int, str]] = {}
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
                             f"not hidden (a leading '.'), at most {_NAME_BYTES} bytes): the job "
                             "writes <name>.json and <name>.usda inside --out-dir", file,
                             attribute="name")
        key = _name_key(name)
        if key in names:
            other = names[key]
            raise SceneError(f"job {i}: the name {name!r} is used twice (job {other[0]}: "
                             f"{other[1]!r}; names that differ only in case or Unicode form "
                             "name the same files on macOS and Windows)", file,
                             attribute="name")
        names[key] = (i, name)
        allow = _flag(row.get("allow_incomplete"), "allow_incomplete", file, i)
        jobs.append(Job(name, str(base / row["scene"]), str(base / row["trajectory"]),
                        _number(row.get("dt"), "dt", file, i),
                        _number(row.get("margin"), "margin", file, i),
                        allow_incomplete if allow is None else allow))
    if not jobs:
        raise SceneError("the manifest lists no job", file)
    return jobs


# ---------------------------------------------------------------------------
# provenance: what a job's report was computed from
# ---------------------------------------------------------------------------
def _request(job: Job, scene: Scene) -> CollisionRequest:
    """The collision query of every step of a job."""
    return CollisionRequest(margin=scene.stage_length(job.margin))


def _sha256(file: str | os.PathLike) -> str:
    with open(file, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _file_record(file: str) -> dict:
    path = os.path.realpath(file)
    return {"file": path, "sha256": _sha256(path)}


def provenance(job: Job, scene: Scene) -> dict:
    """What a job's report is computed from (its ``provenance``,
    docs/report.md): the SHA-256 of each file of the scene's layer stack
    (``scene``: the scene's file, then every other layer its stage uses,
    sorted; a layer inside a package: the package), of the trajectory, and
    the options that change the results (``dt``, ``margin``,
    ``allow_incomplete``, ``tolerance``; not the executor, chunk or
    workers), with cadlink's version; ``sha256`` digests all of them (the
    canonical JSON of the other fields: sorted keys, no spaces).

    Raises
    ------
    SceneError
        When one of the files cannot be read.
    """
    layers = {os.path.realpath(Ar.SplitPackageRelativePathOuter(layer.realPath)[0])
              for layer in scene.stage.GetUsedLayers() if not layer.anonymous}
    root = os.path.realpath(job.scene)
    request = _request(job, scene)
    try:
        record = {"cadlink": __version__,
                  "scene": [_file_record(f) for f in [root, *sorted(layers - {root})]],
                  "trajectory": _file_record(job.trajectory),
                  "options": {"dt": job.dt, "margin": job.margin,
                              "allow_incomplete": job.allow_incomplete,
                              "tolerance": request.tolerance}}
    except OSError as exc:
        raise SceneError(f"cannot read an input of the job ({exc.strerror})",
                         exc.filename or job.scene) from None
    text = json.dumps(record, sort_keys=True, separators=(",", ":"))
    return {"sha256": hashlib.sha256(text.encode()).hexdigest(), **record}


def _kept(job: Job, rep: Path, lay: Path, record: dict) -> tuple[JobResult | None, str | None]:
    """With ``resume``: the job's report already in the output folder when it
    may be kept (else None), and why it is not kept (None when there is none)."""
    if not rep.exists():
        return None, None
    try:
        data = json.loads(rep.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None, "its report was not readable JSON"
    try:
        validate_report(data)
    except ReportError as exc:
        return None, f"its report is not a cadlink report ({exc})"
    if report_kind(data) != "plan":
        return None, "its report is not a plan report"
    if data.get("provenance") != record:
        return None, "its report was computed from other inputs or options (provenance)"
    if not lay.is_file():
        return None, "its layer is missing"
    if data.get("layer") != {"file": lay.name, "sha256": _sha256(lay)}:
        return None, "its layer is not the one written with the report"
    return JobResult(job, "resumed", len(data["frames"]), data["plan"]["first_collision_time"],
                     [(p["a"], p["b"]) for p in data["plan"]["colliding_pairs"]],
                     report=str(rep), layer=str(lay),
                     incomplete=len(data.get("incomplete", []))), None


# ---------------------------------------------------------------------------
# work on a worker
# ---------------------------------------------------------------------------
_PR_SET_PDEATHSIG = 1       # linux/prctl.h


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def _die_with(parent: int) -> None:
    """Pool worker initializer: this process ends when its parent, the batch
    (pid ``parent``), does, even killed by SIGKILL: on Linux the kernel
    kills it (``prctl(PR_SET_PDEATHSIG, SIGKILL)``), elsewhere a thread
    watching its parent pid does."""
    libc = ctypes.CDLL(None, use_errno=True) if sys.platform == "linux" else None
    if libc is None or libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    if os.getppid() != parent:          # the parent died before it could be asked
        os._exit(1)


_LOADED: dict = {}          # per process: the jobs' scenes and programs, loaded once


def _load(job: Job) -> Program:
    """The job's program, on its scene loaded once for every job of that
    scene (so the parent tessellates its display meshes once)."""
    key = (job.scene, job.trajectory, job.dt, job.allow_incomplete)
    if key not in _LOADED:
        where = ("scene", job.scene, job.allow_incomplete)
        if where not in _LOADED:
            _LOADED[where] = load_scene(job.scene, allow_incomplete=job.allow_incomplete)
        _LOADED[key] = load_program(_LOADED[where], job.trajectory, job.dt)
    return _LOADED[key]


def _chunk(job: Job, start: int, stop: int, kill: str | None = None):
    """Steps ``start .. stop - 1`` of a job (runs on a worker)."""
    if kill is not None and not os.path.exists(kill):
        # fault injection for tests: this worker dies once, mid-batch
        Path(kill).write_text("killed")
        os._exit(1)
    prog = _load(job)
    return step_results(prog, start, stop, _request(job, prog.scene))


# ---------------------------------------------------------------------------
# executors
# ---------------------------------------------------------------------------
Task = tuple[int, int, int]          # job index, start, stop


# forked workers inherit the scenes the batch loaded; elsewhere fork is unsafe. Either way
# a worker's parent is the batch (which _die_with checks)
_POOL_START = "fork" if sys.platform == "linux" else "spawn"


def _run_local(jobs, tasks: list[Task], workers: int, on_done, retries: int, kill):
    todo = list(tasks)
    context = multiprocessing.get_context(_POOL_START)
    for _attempt in range(retries + 1):
        failed = []
        with ProcessPoolExecutor(max_workers=workers, mp_context=context,
                                 initializer=_die_with, initargs=(os.getpid(),)) as pool:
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
        Keep the jobs whose report is already in ``out_dir`` and records
        the job's :func:`provenance` as it is now (else run them again:
        :attr:`JobResult.rerun` says why).
    progress : callable, optional
        ``progress(total)`` returns an object with ``update(n)`` and
        ``close()`` (a tqdm bar) over all frames of all jobs.
    kill : str, optional
        Tests only: the path of a marker file; the first chunk to run
        without it kills its worker (and writes it).
    """
    out = Path(out_dir)
    try:
        is_dir = out.is_dir()
    except OSError as exc:         # e.g. a name past NAME_MAX
        raise SceneError(f"cannot be the output folder: {exc.strerror}", str(out)) from None
    if not is_dir:
        raise SceneError("no such folder", str(out))
    if chunk < 1:
        raise CadlinkError(f"--chunk must be >= 1 (got {chunk})")
    if workers is not None and workers < 1:
        raise CadlinkError(f"--workers must be >= 1 (got {workers})")
    workers = workers or os.cpu_count() or 1
    remove_stale_temporaries(out)
    _LOADED.clear()                 # the inputs as they are now, not as an earlier batch read them
    # never write over an input: a job's outputs must not be any job's scene
    inputs = {Path(p).resolve() for j in jobs for p in (j.scene, j.trajectory)}
    folder = out.resolve()
    results: list[JobResult] = []
    records: dict[int, dict] = {}
    tasks: list[Task] = []
    steps: dict[int, int] = {}
    for i, job in enumerate(jobs):
        rep, lay = out / f"{job.name}.json", out / f"{job.name}.usda"
        rerun = None
        try:
            for target in (lay, rep):
                if target.resolve().parent != folder:
                    raise SceneError(f"is a symbolic link out of --out-dir {out} (to "
                                     f"{target.resolve()}); the job writes only in it",
                                     str(target))
                if target.resolve() in inputs:
                    raise SceneError("the job's output would replace a source file of the "
                                     "batch, a scene or a trajectory (rename the job or use "
                                     "another --out-dir)", str(target))
            n = _steps(job)
            records[i] = provenance(job, _load(job).scene)
            if resume:
                kept, rerun = _kept(job, rep, lay, records[i])
                if kept is not None:
                    results.append(kept)
                    continue
            validate_outputs([job.scene, job.trajectory], layers=[lay], files=[rep], force=True)
            sample_copy(job.scene, lay)
        except CadlinkError as exc:
            results.append(JobResult(job, "error", error=str(exc), rerun=rerun))
            continue
        results.append(JobResult(job, "ok", n, rerun=rerun))
        steps[i] = n
        tasks += [(i, a, min(a + chunk, n)) for a in range(0, n, chunk)]
    parts: dict[int, dict[int, list]] = {i: {} for i in steps}
    left = {i: len(range(0, n, chunk)) for i, n in steps.items()}
    errors: dict[int, str] = {}
    bar = progress(sum(steps.values())) if progress is not None else None

    def finish(j: int) -> None:
        """A job whose chunks are all in: its outputs written now (so that a
        batch killed later keeps them for ``resume``), or its error."""
        r = results[j]
        left.pop(j)
        try:
            if j in errors:
                raise CadlinkError(errors[j])
            _write_job(r, parts.pop(j), out, records[j])
        except CadlinkError as exc:
            r.status, r.error = "error", str(exc)

    def done(task: Task, value) -> None:
        j, a, b = task
        if isinstance(value, Exception):
            errors[j] = str(value)
        else:
            parts[j][a] = value
        left[j] -= 1
        if left[j] == 0:
            finish(j)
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
    for j in [j for j, n in left.items() if n == 0]:       # jobs of no step
        finish(j)
    return results


def _write_job(r: JobResult, parts: dict[int, list], out: Path, record: dict) -> None:
    """Write a job's layer and report (both or neither) from its chunks'
    results (``parts``: first step -> results) and fill in ``r``."""
    prog = _load(r.job)
    frames = [res for a in sorted(parts) for res in parts[a]]
    run = plan(prog, _request(r.job, prog.scene), progress=False, results=frames)
    rep, lay = out / f"{r.job.name}.json", out / f"{r.job.name}.usda"
    report = {**plan_report(run, r.job.trajectory), "provenance": record}
    with Outputs() as written:
        stage_layer(written, lay, annotated_layer(prog.scene, run, lay, run.link_transforms),
                    prog.scene)
        report["layer"] = {"file": lay.name, "sha256": _sha256(written.staged(lay))}
        written.text(rep, json.dumps(report, indent=2, allow_nan=False) + "\n")
    r.incomplete = len(prog.scene.incomplete)
    r.first_collision_time = run.first_collision_time
    r.colliding_pairs = list(run.colliding_pairs())
    r.report, r.layer = str(rep), str(lay)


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
