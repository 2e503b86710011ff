"""Frames per second of ``cadlink batch`` on N copies of the bundled robot
cell's program, on the local process pool and on Dask, against the serial
baseline (``cadlink plan`` of each job one after the other: load, plan,
report and layer written, as the batch does).

Rows: serial; ``ideal2`` (``--rows``): the serial work split over 2 forked
processes, nothing shared (what 2 cores give this work at the time: the
yardstick of the 2-worker rows on a shared machine); the local pool with
1 and 2 workers; Dask with a LocalCluster of 2 workers started and stopped
by the batch (inside the timing, as ``--executor dask`` alone has it);
Dask on a LocalCluster of 2 worker processes started beforehand in another
process, its workers having imported cadlink (outside the timing, as a
``--scheduler ADDRESS`` user's running cluster has it after its first
batch; that first batch pays the workers' imports, a few seconds).

Columns: wall clock (the whole batch: manifest jobs loaded, chunks run,
reports and layers written), frames/s, the speedup over serial (best wall
over best wall), the overhead per frame ``(workers x wall - serial wall) /
frames`` (what stands between the batch and a ``workers`` x speedup), the
CPU seconds of the batch (its own and its workers': pool children, or the
cluster's processes) and the load average when the row ran. On a machine
shared with other work the wall clock is noisy: the CPU column tells how
much work the batch added to the serial work (``cpu / serial cpu``), which
the load does not change much.

Each run gets fresh copies of the inputs (a scene file per job, as distinct
programs of distinct cells would: a worker caches a job's scene and the
solids' lazily built data for the batch, so copies sharing one file would
flatter it; a fresh scene's first pass costs ~0.15 s more here), and the
rows of one repeat run one after the other (serial first), so a burst of
load hits a repeat, not a row; times are the best of ``--repeat``.

Run: python benchmarks/bench_batch.py [--copies 8] [--dt 0.01] [--chunk auto] [--repeat 2]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

from cadlink.batch import load_manifest, run_batch
from cadlink.bundled import sample_path
from cadlink.detector import CollisionRequest
from cadlink.layer import write_layer
from cadlink.planning import plan, plan_report
from cadlink.program import joint_specs, load_program
from cadlink.scene import load_scene
from cadlink.trajectory import load_trajectory

CLUSTER = """
import importlib
import sys
import dask
from dask.distributed import Client, LocalCluster
# a cluster for cadlink runs without the workers' statistical profiler (it samples
# the task thread's stack every 10 ms: about a tenth of cadlink's Python-heavy work)
dask.config.set({"distributed.worker.profile.enabled": False})
cluster = LocalCluster(n_workers=int(sys.argv[1]), threads_per_worker=1, processes=True,
                       dashboard_address=None, silence_logs=40)
# a running cluster has imported cadlink (at its first batch): so have these workers
with Client(cluster) as client:
    client.run(importlib.import_module, "cadlink.batch")
print(cluster.scheduler_address, flush=True)
sys.stdin.read()
cluster.close()
"""


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _tree_cpu(proc: psutil.Process) -> float:
    """CPU seconds of a live process and its live descendants."""
    total = 0.0
    for p in [proc, *proc.children(recursive=True)]:
        try:
            t = p.cpu_times()
            total += t.user + t.system
        except psutil.Error:
            pass
    return total


def inputs(d: Path, copies: int, dt: float):
    """A folder of fresh inputs: a copy of the scene per job, the manifest's jobs."""
    d.mkdir()
    shutil.copy(sample_path("robot_cell.csv"), d / "robot_cell.csv")
    for i in range(copies):
        shutil.copy(sample_path("robot_cell.usda"), d / f"robot_cell_{i}.usda")
    (d / "jobs.csv").write_text("scene,trajectory,dt,name\n" + "".join(
        f"robot_cell_{i}.usda,robot_cell.csv,{dt},copy{i}\n" for i in range(copies)))
    out = d / "out"
    out.mkdir()
    return load_manifest(d / "jobs.csv"), out


def serial(jobs, out: Path) -> tuple[float, float]:
    """Wall and CPU seconds for the jobs one after the other, as ``cadlink plan`` runs them."""
    c0, t0 = time.process_time(), time.perf_counter()
    for job in jobs:
        scene = load_scene(job.scene)
        kin = scene.kinematics()
        traj = load_trajectory(job.trajectory, joint_specs(kin)).sample(job.dt)
        run = plan(load_program(scene, traj), CollisionRequest(margin=job.margin), progress=False)
        (out / f"{job.name}.json").write_text(
            json.dumps(plan_report(run, job.trajectory), indent=2) + "\n")
        write_layer(scene, run, out / f"{job.name}.usda", force=True,
                    transforms=run.link_transforms)
    return time.perf_counter() - t0, time.process_time() - c0


def _half(jobs, out: Path, k: int, workers: int) -> None:
    serial(jobs[k::workers], out)


def ideal(jobs, out: Path, workers: int) -> tuple[float, float]:
    """Wall and CPU seconds of the serial work split over ``workers`` forked
    processes (each plans every ``workers``-th job, nothing shared): what
    ``workers`` cores give this work now, the batch's yardstick when the machine
    is shared (the load slows both alike)."""
    context = multiprocessing.get_context("fork")
    k0 = _children_cpu()
    t0 = time.perf_counter()
    procs = [context.Process(target=_half, args=(jobs, out, k, workers))
             for k in range(workers)]
    for p in procs:
        p.start()
    for p in procs:
        p.join()
        if p.exitcode != 0:
            raise SystemExit(f"ideal: a process exited {p.exitcode}")
    return time.perf_counter() - t0, _children_cpu() - k0


def batched(jobs, out: Path, executor: str, workers: int, chunk: int | None,
            scheduler: str | None = None, cluster: psutil.Process | None = None
            ) -> tuple[float, float]:
    """Wall and CPU seconds (the batch's and its workers') of one batch."""
    c0, k0 = time.process_time(), _children_cpu()
    w0 = _tree_cpu(cluster) if cluster is not None else 0.0
    t0 = time.perf_counter()
    results = run_batch(jobs, out, executor=executor, workers=workers, chunk=chunk,
                        scheduler=scheduler)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0 + _children_cpu() - k0
    if cluster is not None:
        cpu += _tree_cpu(cluster) - w0
    bad = [r for r in results if r.status != "ok"]
    if bad:
        raise SystemExit(f"{bad[0].job.name}: {bad[0].error}")
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--copies", type=int, default=8, help="jobs in the manifest (default 8)")
    ap.add_argument("--dt", type=float, default=0.01, help="trajectory step (default 0.01)")
    ap.add_argument("--chunk", default="auto",
                    help="frames per task (default auto: the batch cuts them)")
    ap.add_argument("--repeat", type=int, default=2, help="best of REPEAT runs (default 2)")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask rows")
    ap.add_argument("--rows", default="serial,local1,local2,dask2,scheduler2",
                    help="rows to run, in order (default serial,local1,local2,dask2,scheduler2)")
    args = ap.parse_args()
    chunk = None if args.chunk == "auto" else int(args.chunk)
    rows = args.rows.split(",")
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        args.no_dask = True
    if args.no_dask:
        rows = [r for r in rows if not r.startswith(("dask", "scheduler"))]
    if "serial" not in rows:
        rows.insert(0, "serial")

    cluster = address = None
    if any(r.startswith("scheduler") for r in rows):
        workers = {int(r[len("scheduler"):]) for r in rows if r.startswith("scheduler")}
        if len(workers) != 1:
            raise SystemExit("one scheduler row only (one cluster)")
        cluster = subprocess.Popen([sys.executable, "-c", CLUSTER, str(workers.pop())],
                                   stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        address = cluster.stdout.readline().strip()
    best: dict[str, tuple[float, float, float]] = {}
    frames = 0
    try:
        with tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
            for k in range(args.repeat):
                ref = None
                for row in rows:
                    jobs, out = inputs(Path(tmp) / f"{row}_{k}", args.copies, args.dt)
                    load = os.getloadavg()[0]
                    if row == "serial":
                        wall, cpu = serial(jobs, out)
                        ref = {j.name: json.loads((out / f"{j.name}.json").read_text())
                               ["frames"] for j in jobs}
                        frames = sum(len(f) for f in ref.values())
                    elif row.startswith("ideal"):
                        wall, cpu = ideal(jobs, out, int(row[5:]))
                    elif row.startswith("scheduler"):
                        wall, cpu = batched(jobs, out, "dask", int(row[9:]), chunk, address,
                                            psutil.Process(cluster.pid))
                    else:
                        executor = "local" if row.startswith("local") else "dask"
                        wall, cpu = batched(jobs, out, executor, int(row[len(executor):]),
                                            chunk)
                    if row != "serial":
                        for j in jobs:
                            b = json.loads((out / f"{j.name}.json").read_text())["frames"]
                            if ref[j.name] != b:
                                raise SystemExit(f"{row}: {j.name}: frames differ from serial")
                    print(f"# repeat {k} {row}: wall {wall:.2f} s, cpu {cpu:.2f} s, "
                          f"load {load:.1f}", file=sys.stderr, flush=True)
                    if row not in best or wall < best[row][0]:
                        best[row] = (wall, cpu, load)
                    shutil.rmtree(out.parent)
    finally:
        if cluster is not None:
            cluster.communicate("", timeout=60)

    print(f"# {args.copies} copies of robot_cell.csv at dt {args.dt}: {frames} frames, "
          f"chunk {args.chunk}, best of {args.repeat}")
    print(f"{'run':<20}{'workers':>8}{'wall [s]':>10}{'frames/s':>10}{'speedup':>9}"
          f"{'overhead [ms/frame]':>21}{'cpu [s]':>9}{'load':>6}")
    base = best["serial"][0]
    names = {"serial": "serial plan", "local": "batch local", "dask": "batch dask",
             "scheduler": "dask --scheduler", "ideal": "serial split"}
    for row in rows:
        wall, cpu, load = best[row]
        kind = row.rstrip("0123456789")
        workers = int(row[len(kind):] or 1)
        over = (workers * wall - base) / frames * 1e3
        print(f"{names[kind]:<20}{workers:>8}{wall:>10.2f}{frames / wall:>10.1f}"
              f"{base / wall:>9.2f}{over:>21.2f}{cpu:>9.2f}{load:>6.1f}")


if __name__ == "__main__":
    main()
