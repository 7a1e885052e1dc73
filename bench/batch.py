"""Batch benchmark: ``kinskel batch`` in this process, on a local Dask cluster of 1 and of 2 workers.

    python bench/batch.py [--data ../shared/data] [--creatures 40] [--faces 2000] [--frames 6] [--no-data]
                          [--repeat 3]

The inputs are the animations of the shared data (each .npz there) plus ``--creatures`` generated ones
(small synthetic creatures, the case where the scheduler's cost per task shows most). Each engine runs
the whole batch ``--repeat`` times (interleaved with the others; medians shown) into a fresh folder, as ``kinskel batch`` does; the clusters are started by the
bench, as the batch starts its own (``kinskel._cluster.connect``), and joined with ``--scheduler``, so
their start-up is timed apart. The first task on a fresh worker also loads kinskel (numpy, scipy,
numba kernels) there: that is in the batch time and in the sum of the task times, as it is for a user
(the median task time leaves it out); the in-process run is warmed up first. The scheduler's overhead per task is measured on its own with tasks that do nothing (2000 on
2 workers), against a ``ProcessPoolExecutor`` of 2 spawned processes (the pool the batch had before).
The machine may be shared: say its load beside the numbers (``uptime`` is printed).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from kinskel import synth  # noqa: E402
from kinskel.cli import main as kinskel  # noqa: E402
from kinskel.commands import _cluster  # noqa: E402
from kinskel.exchange import npz  # noqa: E402

SHAPES = ("snake", "hand", "humanoid", "quadruped", "ring")


def make_inputs(folder: Path, data: Path | None, creatures: int, faces: int, frames: int) -> list[str]:
    """Links to the shared animations and ``creatures`` generated ones in ``folder``; their names."""
    if data is not None:
        for path in sorted(data.glob("*.npz")):
            (folder / path.name).symlink_to(path.resolve())
    for k in range(creatures):
        shape = SHAPES[k % len(SHAPES)]
        npz.export(synth.generate(shape, faces=faces, frames=frames, seed=k).animation(),
                   folder / f"{shape}-{k:02d}.npz")
    return sorted(p.name for p in folder.iterdir())


def run_batch(inputs: Path, out: Path, *flags: str) -> dict:
    """One batch; its wall time and what batch.json says."""
    start = time.perf_counter()
    code = kinskel(["batch", str(inputs), "-o", str(out), "-q", *flags])
    wall = time.perf_counter() - start
    doc = json.loads((out / "batch.json").read_text())
    tasks = [row["seconds"] for row in doc["inputs"] if row["status"] == "done"]
    shutil.rmtree(out)
    return {"wall": wall, "code": code, "counts": doc["counts"], "task_seconds": sum(tasks),
            "median_task": statistics.median(tasks) if tasks else float("nan"), "n": len(doc["inputs"])}


def median_run(runs: list[tuple[float, dict]]) -> tuple[float, dict]:
    """The median start-up and the run of median wall time (its other columns with it)."""
    ordered = sorted(runs, key=lambda run: run[1]["wall"])
    return statistics.median(up for up, _ in runs), ordered[len(ordered) // 2][1]


def nothing(task):
    """A task that does nothing (for the scheduler's own cost)."""
    return {"status": "done"}


def overhead(client, count: int) -> float:
    """Seconds per task of ``count`` tasks that do nothing, on ``client`` as the batch submits them."""
    tasks = [{"input": f"x{k}", "output": f"x{k}", "options": {}} for k in range(count)]
    list(_cluster.run_on_cluster(client, tasks[:20], nothing))  # connections and pickling warmed up
    start = time.perf_counter()
    rows = list(_cluster.run_on_cluster(client, tasks, nothing))
    assert len(rows) == count
    return (time.perf_counter() - start) / count


def pool_overhead(count: int) -> float:
    with ProcessPoolExecutor(2, mp_context=get_context("spawn")) as pool:
        list(pool.map(nothing, range(20)))
        start = time.perf_counter()
        list(pool.map(nothing, range(count)))
        return (time.perf_counter() - start) / count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--no-data", action="store_true", help="generated creatures only")
    parser.add_argument("--creatures", type=int, default=40)
    parser.add_argument("--faces", type=int, default=2000)
    parser.add_argument("--frames", type=int, default=6)
    parser.add_argument("--overhead-tasks", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=1, help="runs of each engine; the medians are shown")
    args = parser.parse_args()

    print("load:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    work = Path(tempfile.mkdtemp(prefix="kinskel-bench-batch-"))
    try:
        inputs = work / "inputs"
        inputs.mkdir()
        names = make_inputs(inputs, None if args.no_data else args.data, args.creatures, args.faces,
                            args.frames)
        print(f"{len(names)} inputs ({args.creatures} generated creatures of {args.faces} faces, "
              f"{args.frames} frames)")
        kinskel(["batch", str(inputs / names[-1]), "-o", str(work / "warm"), "-q", "--jobs", "1"])
        runs, per_task = {}, {"dask": [], "pool": []}
        for _ in range(args.repeat):  # interleaved, so that a change of load hits every engine
            runs.setdefault("in this process", []).append((0.0, run_batch(inputs, work / "out", "--jobs", "1")))
            for workers in (1, 2):
                start = time.perf_counter()
                with _cluster.connect(None, workers, 1, 30) as cluster:
                    up = time.perf_counter() - start
                    address = cluster.client.scheduler.address
                    runs.setdefault(f"local cluster, {workers} worker{'s' * (workers > 1)}", []).append(
                        (up, run_batch(inputs, work / "out", "--scheduler", address)))
                    if workers == 2:
                        per_task["dask"].append(overhead(cluster.client, args.overhead_tasks))
            per_task["pool"].append(pool_overhead(args.overhead_tasks))
        results = {name: median_run(each) for name, each in runs.items()}
        per_task = {name: statistics.median(each) for name, each in per_task.items()}
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print_table(results, per_task, os.cpu_count())


def print_table(results: dict, per_task: dict, cores) -> None:
    base = results["in this process"][1]["wall"]
    print("\n| engine | start s | batch s | inputs/s | speed-up | sum of task s | median task s | status |")
    print("|---|---|---|---|---|---|---|---|")
    for name, (up, r) in results.items():
        status = ", ".join(f"{v} {k}" for k, v in r["counts"].items() if v)
        print(f"| {name} | {up:.1f} | {r['wall']:.1f} | {r['n'] / r['wall']:.2f} | {base / r['wall']:.2f} | "
              f"{r['task_seconds']:.1f} | {r['median_task']:.3f} | {status} |")
    print(f"\nscheduler overhead per task (tasks that do nothing, 2 workers): dask "
          f"{per_task['dask'] * 1000:.2f} ms, ProcessPoolExecutor(2) {per_task['pool'] * 1000:.2f} ms "
          f"({cores} cores)")


if __name__ == "__main__":
    main()
