"""Batch checking (``cadlink batch``): many robot programs on a process pool
or a Dask cluster, with the same answers wherever they run.

A manifest lists jobs — a scene, a trajectory, optionally ``dt`` and
``margin`` (metres, as ``--margin``; CSV with those columns, or TOML with
``[[job]]`` tables; paths relative to the manifest). The jobs' steps are
cut into chunks (:func:`chunk_tasks`: ``chunk`` steps each, or by default
whole jobs first and smaller chunks toward the end, so that one long
program does not leave workers idle and short ones cost one task each),
handed out in manifest order as workers free up. A worker loads a job's
scene once and keeps it for all the chunks of that job it gets
(:func:`_chunk`; for the batch only: a long-lived Dask worker drops what an
earlier batch loaded). Chunks are decided exactly as ``cadlink plan``
decides steps (:func:`cadlink.planning.step_results`), so the per-frame
results are identical for any executor and chunk size. A chunk that is its
whole job writes the job's report and layer on its worker; otherwise, as
soon as a job's last chunk is in, a worker is given its chunks' results
in order (on Dask they go worker to worker, never through the batch) and
writes them (:func:`cadlink.planning.plan_report`,
:func:`cadlink.layer.annotated_layer`), both whole or neither (temporaries
renamed into place). So the workers must reach the output folder by its
absolute path, as they reach the inputs.

Executors: ``local`` (a ``concurrent.futures`` process pool; when a worker
dies the tasks that were out are retried on a fresh pool, up to
``retries`` times) and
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
import uuid
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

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

__all__ = ["MIN_CHUNK", "Job", "JobResult", "batch_report", "check_configurations", "chunk_tasks",
           "load_manifest", "provenance", "run_batch"]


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


#: per process: the programs and scenes loaded for the jobs of one batch, under the batch's
#: token (a long-lived Dask worker serves many batches: a new token drops what an earlier one
#: loaded, so a scene edited between batches is read again)
_LOADED: dict = {}


def _load(job: Job, token: str | None = None) -> Program:
    """The job's program, on its scene loaded once for every job of that
    scene (so a process tessellates its display meshes once), cached for
    the batch ``token`` (default: the one this process holds)."""
    if token is not None and _LOADED.get("token") != token:
        _LOADED.clear()
        _LOADED["token"] = token
    key = (job.scene, job.trajectory, job.dt, job.allow_incomplete)
    if key not in _LOADED:
        where = ("scene", job.scene, job.allow_incomplete)
        if where not in _LOADED:
            _LOADED[where] = load_scene(job.scene, allow_incomplete=job.allow_incomplete)
        _LOADED[key] = load_program(_LOADED[where], job.trajectory, job.dt)
    return _LOADED[key]


class _Written(NamedTuple):
    """What the batch summary says of a job whose outputs were written."""

    incomplete: int
    first_collision_time: float | None
    colliding_pairs: list[tuple[str, str]]


def _chunk(token: str, job: Job, start: int, stop: int, kill: str | None = None,
           write: tuple[str, dict] | None = None):
    """Steps ``start .. stop - 1`` of a job (runs on a worker): their pair
    results, or, with ``write`` (the output folder and the job's
    provenance) for a chunk that is the whole job, its outputs written
    here (:func:`_write_job`) and their summary."""
    if kill is not None and not os.path.exists(kill):
        # fault injection for tests: this worker dies once, mid-batch
        Path(kill).write_text("killed")
        os._exit(1)
    prog = _load(job, token)
    results = step_results(prog, start, stop, _request(job, prog.scene))
    if write is None:
        return results
    return _write_job(job, prog, [results], *write)


def _write(token: str, job: Job, folder: str, record: dict, *parts: list) -> _Written:
    """A job's outputs from its chunks' results, in step order (runs on a worker)."""
    return _write_job(job, _load(job, token), parts, folder, record)


def _write_job(job: Job, prog: Program, parts: Sequence[list], folder: str,
               record: dict) -> _Written:
    """Write a job's layer and report (both or neither: :class:`Outputs`
    stages them in temporaries renamed into place at the end) from its
    chunks' results (``parts``, in step order)."""
    frames = [res for part in parts for res in part]
    run = plan(prog, _request(job, prog.scene), progress=False, results=frames)
    out = Path(folder)
    rep, lay = out / f"{job.name}.json", out / f"{job.name}.usda"
    report = {**plan_report(run, job.trajectory), "provenance": record}
    with Outputs() as written:
        stage_layer(written, lay, annotated_layer(prog.scene, run, lay, run.link_transforms),
                    prog.scene)
        report["layer"] = {"file": lay.name, "sha256": _sha256(written.staged(lay))}
        written.text(rep, json.dumps(report, indent=2, allow_nan=False) + "\n")
    return _Written(len(prog.scene.incomplete), run.first_collision_time,
                    list(run.colliding_pairs()))


# ---------------------------------------------------------------------------
# chunks
# ---------------------------------------------------------------------------
Task = tuple[int, int, int]          # job index, start, stop

#: the fewest steps of a chunk when the batch cuts them (``chunk=None``), but for a job's
#: last one when the job is shorter
MIN_CHUNK = 50


def chunk_tasks(steps: Mapping[int, int], workers: int, chunk: int | None = None
                ) -> list[Task]:
    """The chunks of a batch, ``(job, start, stop)`` in the order they are
    handed out, for jobs of ``steps`` (job index -> steps, in manifest
    order): every job cut into runs of ``chunk`` steps, or (``None``) by
    guided self-scheduling — each chunk takes ``1 / (2 x workers)`` of the
    steps not handed out yet, at least :data:`MIN_CHUNK`, at most the rest of
    its job (and the rest when less than :data:`MIN_CHUNK` would be left) —
    so the first jobs go whole to one worker each (one load, its outputs
    written there, nothing sent back) and the chunks shrink toward the end,
    where they even out the workers' finish. A job of no step is one
    empty chunk (its outputs are still written)."""
    tasks: list[Task] = []
    left = sum(steps.values())
    for j, n in steps.items():
        if n == 0:
            tasks.append((j, 0, 0))
            continue
        a = 0
        while a < n:
            if chunk is not None:
                b = min(a + chunk, n)
            elif workers <= 1:
                b = n
            else:
                b = a + max(MIN_CHUNK, -(-left // (2 * workers)))
                b = n if n - b < MIN_CHUNK else b
            tasks.append((j, a, b))
            left -= b - a
            a = b
    return tasks


class _Chunks:
    """The parent's side of a batch's chunks: which are in, per job, and the
    write of a job whose chunks are all in (on a worker). ``value`` of a
    chunk is its results (or, on Dask, their future: they stay on the
    cluster)."""

    def __init__(self, jobs: Sequence[Job], results: list[JobResult], steps: dict[int, int],
                 records: dict[int, dict], out: Path, token: str, bar) -> None:
        self.jobs, self.results, self.steps, self.records = jobs, results, steps, records
        # workers write in the folder by its absolute path (a worker's working folder may be
        # another); the results name the outputs in the folder as the caller named it
        self.out, self.folder = out, os.path.abspath(out)
        self.token, self.bar = token, bar
        self.parts: dict[int, dict[int, object]] = {j: {} for j in steps}
        self.left: dict[int, int] = {}
        self.errors: dict[int, str] = {}

    def plan(self, tasks: list[Task]) -> None:
        """Count each job's chunks."""
        for j, _, _ in tasks:
            self.left[j] = self.left.get(j, 0) + 1

    def whole(self, task: Task) -> bool:
        """Whether a chunk is its whole job (its worker writes the outputs)."""
        j, a, b = task
        return a == 0 and b == self.steps[j]

    def chunk_args(self, task: Task, kill: str | None) -> tuple:
        """The arguments of :func:`_chunk` for a task."""
        j, a, b = task
        write = (self.folder, self.records[j]) if self.whole(task) else None
        return self.token, self.jobs[j], a, b, kill, write

    def write_args(self, j: int) -> tuple:
        """The arguments of :func:`_write` for a job whose chunks are all in."""
        parts = self.parts.pop(j)
        return (self.token, self.jobs[j], self.folder, self.records[j],
                *[parts[a] for a in sorted(parts)])

    def chunk_done(self, task: Task, value) -> bool:
        """Record a chunk's outcome (its results, a summary when it wrote its
        job, or a :class:`CadlinkError`); True when its job's chunks are
        all in and its outputs are to be written now."""
        j, a, b = task
        if self.bar is not None:
            self.bar.update(b - a)
        if isinstance(value, Exception):
            self.errors[j] = str(value)
        elif self.whole(task):
            self.written(j, value)
            return False
        else:
            self.parts[j][a] = value
        self.left[j] -= 1
        if self.left[j] > 0:
            return False
        if j in self.errors:
            self.written(j, CadlinkError(self.errors[j]))
            return False
        return True

    def written(self, j: int, value: _Written | Exception) -> None:
        """A job's outputs written (so that a batch killed later keeps them
        for ``resume``), or its error."""
        r = self.results[j]
        self.left.pop(j, None)
        self.parts.pop(j, None)
        if isinstance(value, Exception):
            r.status, r.error = "error", str(value)
            return
        r.incomplete, r.first_collision_time = value.incomplete, value.first_collision_time
        r.colliding_pairs = list(value.colliding_pairs)
        r.report = str(self.out / f"{r.job.name}.json")
        r.layer = str(self.out / f"{r.job.name}.usda")


# ---------------------------------------------------------------------------
# executors
# ---------------------------------------------------------------------------
# forked workers inherit the scenes the batch loaded; elsewhere fork is unsafe. Either way
# a worker's parent is the batch (which _die_with checks)
_POOL_START = "fork" if sys.platform == "linux" else "spawn"


def _hand_out(pool: ProcessPoolExecutor, todo: deque, out: dict, state: _Chunks,
              limit: int, kill: str | None) -> None:
    """Submit the next tasks of ``todo`` until ``limit`` are out."""
    while todo and len(out) < limit:
        item = todo.popleft()
        kind, what = item
        fut = (pool.submit(_chunk, *state.chunk_args(what, kill)) if kind == "chunk"
               else pool.submit(_write, *what[1]))
        out[fut] = item


def _run_local(state: _Chunks, tasks: list[Task], workers: int, retries: int,
               kill: str | None) -> None:
    """The chunks on a process pool, handed out as workers free up (one
    task more than the workers is out, so none waits for the parent), a
    job's write before any further chunk; when a worker dies the tasks that
    were out go to a fresh pool, up to ``retries`` times."""
    todo: deque = deque(("chunk", t) for t in tasks)
    context = multiprocessing.get_context(_POOL_START)
    for _attempt in range(retries + 1):
        failed: list = []
        out: dict = {}
        with ProcessPoolExecutor(max_workers=workers, mp_context=context,
                                 initializer=_die_with, initargs=(os.getpid(),)) as pool:
            _hand_out(pool, todo, out, state, workers + 1, kill)
            while out:
                finished, _ = wait(out, return_when=FIRST_COMPLETED)
                for fut in finished:
                    item = out.pop(fut)
                    kind, what = item
                    try:
                        value = fut.result()
                    except BrokenProcessPool:
                        failed.append(item)          # its worker died: retry on a new pool
                        continue
                    except CadlinkError as exc:
                        value = exc
                    if kind == "write":
                        state.written(what[0], value)
                    elif state.chunk_done(what, value):
                        todo.appendleft(("write", (what[0], state.write_args(what[0]))))
                if not failed:
                    _hand_out(pool, todo, out, state, workers + 1, kill)
        if not failed:
            return
        todo.extendleft(reversed(failed))
        kill = None
    raise CadlinkError(f"{len(todo)} chunks failed after {retries} retries (workers died)")


def _run_dask(state: _Chunks, workers: int, chunk: int | None, scheduler: str | None,
              retries: int, kill: str | None) -> None:
    """The chunks on a Dask cluster (cut for its workers' threads): all
    submitted at once, in order; a job whose chunks are all in is written by
    a worker from their results, which stay on the cluster (its priority
    puts it before further chunks)."""
    try:
        import dask
        from dask.distributed import Client, LocalCluster
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise CadlinkError("--executor dask needs dask.distributed, an optional extra: "
                           "pip install 'cadlink[dask]'") from None
    cluster = None
    if scheduler is None:
        # the workers' statistical profiler samples the task thread's stack every 10 ms:
        # about a tenth of cadlink's (Python-heavy) work; nobody reads it here
        with dask.config.set({"distributed.worker.profile.enabled": False}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=40)
    client = Client(scheduler if scheduler is not None else cluster)
    try:
        if scheduler is not None:
            workers = sum(client.nthreads().values()) or workers
        tasks = chunk_tasks(state.steps, workers, chunk)
        state.plan(tasks)
        futures = {client.submit(_chunk, *state.chunk_args(t, kill), pure=False,
                                 retries=retries): ("chunk", t) for t in tasks}
        running = dask_completed(list(futures))
        for fut in running:
            kind, what = futures.pop(fut)
            if fut.status == "error":
                exc = fut.exception()
                if not isinstance(exc, CadlinkError):
                    raise exc
                value = exc
            elif kind == "chunk" and not state.whole(what):
                value = fut                     # its results stay on the cluster
            else:
                value = fut.result()
            if kind == "write":
                state.written(what, value)
            elif state.chunk_done(what, value):
                j = what[0]
                w = client.submit(_write, *state.write_args(j), pure=False, retries=retries,
                                  priority=1)
                futures[w] = ("write", j)
                running.add(w)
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
              workers: int | None = None, chunk: int | None = None,
              scheduler: str | None = None, resume: bool = False,
              progress: Callable | None = None, retries: int = 2,
              kill: str | None = None) -> list[JobResult]:
    """Run every job; each job's report (``<name>.json``) and layer
    (``<name>.usda``) go to ``out_dir``, written by the worker that
    finishes the job. Returns one :class:`JobResult` per job, in manifest
    order.

    Parameters
    ----------
    executor : {"local", "dask"}
    workers : int, optional
        Processes (default: all cores).
    chunk : int, optional
        Steps per task (default: cut by the batch, :func:`chunk_tasks`).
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
    if chunk is not None and chunk < 1:
        raise CadlinkError(f"--chunk must be >= 1 (got {chunk})")
    if workers is not None and workers < 1:
        raise CadlinkError(f"--workers must be >= 1 (got {workers})")
    workers = workers or os.cpu_count() or 1
    remove_stale_temporaries(out)
    # the inputs as they are now, not as an earlier batch read them (a worker of an earlier
    # batch drops its programs when it sees another token)
    token = uuid.uuid4().hex
    _LOADED.clear()
    _LOADED["token"] = token
    # never write over an input: a job's outputs must not be any job's scene
    inputs = {Path(p).resolve() for j in jobs for p in (j.scene, j.trajectory)}
    folder = out.resolve()
    results: list[JobResult] = []
    records: dict[int, dict] = {}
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
    bar = progress(sum(steps.values())) if progress is not None else None
    state = _Chunks(jobs, results, steps, records, out, token, bar)
    try:
        if executor == "local":
            tasks = chunk_tasks(steps, workers, chunk)
            state.plan(tasks)
            _run_local(state, tasks, workers, retries, kill)
        elif executor == "dask":
            _run_dask(state, workers, chunk, scheduler, retries, kill)
        else:
            raise CadlinkError(f"unknown executor {executor!r} (local or dask)")
    finally:
        if bar is not None:
            bar.close()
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
