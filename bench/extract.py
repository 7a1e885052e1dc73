"""Time every stage of ``kinskel.extract`` on a real animation, and how each grows with the mesh.

    python bench/extract.py [--data ../shared/data/horse-gallop.npz] [--runs 5] [--no-scaling]

Prints the median of several in-process runs per stage, on the input as it is and subdivided 4x and 16x
(midpoint subdivision of every frame, so the motion is the same), and the median CPU time of a run (on
a loaded machine the wall time waits for other processes; the CPU time much less). Pin to one core for
the paper's comparison: ``taskset -c 0 python bench/extract.py``; ``OPENBLAS_NUM_THREADS=1`` keeps
OpenBLAS from spreading the many small products of the joint fits over busy cores.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from pathlib import Path

import numpy as np

import kinskel
from kinskel.geometry import mesh_edges

ROOT = Path(__file__).resolve().parents[1]


def subdivide(vertices: np.ndarray, faces: np.ndarray):
    """Split every triangle in four at its edge midpoints, in every frame."""
    edges, face_edges = mesh_edges(faces)
    n = vertices.shape[1]
    mids = 0.5 * (vertices[:, edges[:, 0]] + vertices[:, edges[:, 1]])
    a, b, c = faces.T
    ab, bc, ca = (face_edges[:, k] + n for k in range(3))
    new_faces = np.concatenate([np.stack(x, 1) for x in
                                ([a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca])])
    return np.concatenate([vertices, mids], axis=1), new_faces


def time_extract(vertices, faces, runs: int, **params):
    animation = kinskel.Animation(vertices, faces)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kinskel.extract(animation, **params)  # warm-up (imports, caches)
        stages, totals, cpu, result = [], [], [], None
        for _ in range(runs):
            fresh = kinskel.Animation(animation.vertices, animation.faces)
            t, c = time.perf_counter(), time.process_time()
            result = kinskel.extract(fresh, **params)
            totals.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
            stages.append(result.timings)
    median = {k: float(np.median([s[k] for s in stages])) for k in stages[0]}
    return median, float(np.median(totals)), float(np.median(cpu)), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "horse-gallop.npz"))
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--no-scaling", action="store_true", help="skip the 4x and 16x meshes")
    parser.add_argument("--compare", metavar="NAME=VALUE",
                        help="also time the 1x mesh with this ExtractParams field changed (e.g.\n"
                             "articulations=0), interleaved run by run, and print the ratio")
    args = parser.parse_args()
    with np.load(args.data) as data:
        vertices, faces = data["vertices"], data["faces"].astype(np.int64)
    cases = [("1x", vertices, faces)]
    if not args.no_scaling:
        v4, f4 = subdivide(vertices, faces)
        v16, f16 = subdivide(v4, f4)
        cases += [("4x", v4, f4), ("16x", v16, f16)]
    rows = []
    for label, v, f in cases:
        runs = args.runs if len(f) < 100_000 else max(1, args.runs // 2)
        median, total, cpu, result = time_extract(v, f, runs)
        rows.append((label, len(f), v.shape[0], median, total, cpu, result.skeleton.counts()))
    stages = list(rows[0][3])
    load = " / ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"{Path(args.data).name}: median of {args.runs} runs, seconds (load average {load} at the end)")
    print(f"{'mesh':>5} {'faces':>8} {'frames':>6} " + " ".join(f"{s:>10}" for s in stages)
          + f" {'total':>8} {'cpu':>8}  skeleton")
    for label, m, T, median, total, cpu, counts in rows:
        print(f"{label:>5} {m:>8} {T:>6} " + " ".join(f"{median[s]:>10.4f}" for s in stages)
              + f" {total:>8.3f} {cpu:>8.3f}  {counts['motion']} motion, {counts['topological']} topological")
    if args.compare:
        _compare(vertices, faces, args.runs, args.compare)
    if len(rows) > 1:
        print("growth per stage relative to 1x (faces x4 / x16; O(n log n) would be ~4.3 / ~19):")
        for label, m, _, median, total, _, _ in rows[1:]:
            ratio = {s: median[s] / max(rows[0][3][s], 1e-9) for s in stages}
            print(f"{label:>5} " + " ".join(f"{s} {ratio[s]:.1f}" for s in stages)
                  + f" total {total / rows[0][4]:.1f}")


def _compare(vertices, faces, runs: int, item: str) -> None:
    """Median times with the defaults and with one parameter changed, runs alternating so that the
    machine's load falls on both alike."""
    name, _, value = item.partition("=")
    kind = type(getattr(kinskel.ExtractParams(), name))
    changed = {name: value.lower() in ("1", "true") if kind is bool else kind(value)}
    animation = kinskel.Animation(vertices, faces)
    times = {"default": [], item: []}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kinskel.extract(animation, **changed)
        for _ in range(runs):
            for label, params in (("default", {}), (item, changed)):
                t = time.perf_counter()
                kinskel.extract(kinskel.Animation(animation.vertices, animation.faces), **params)
                times[label].append(time.perf_counter() - t)
    default, other = (float(np.median(times[k])) for k in ("default", item))
    print(f"1x, default {default:.3f} s, {item} {other:.3f} s: default / {item} = {default / other:.2f}")


if __name__ == "__main__":
    main()
