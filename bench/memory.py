"""Peak memory of long sequences: a small mesh (about 500 vertices) over 1,000 to 10,000 frames.

    python bench/memory.py [--frames 1000 10000] [--vertices 500] [--format npy pc2 mdd npz]

Every case runs in a fresh interpreter, which reads the animation from a file (the way ``kinskel extract``
does) and extracts its skeleton. Printed per case: the size of the input (T x n x 3 float32 or float64),
the peak of Python's traced allocations (numpy arrays included) while reading and while extracting, and
the process's maximum resident set size. "Bounded" means the peaks grow like the input, with no multiple
of it: a memory-mapped cache (.npy, .pc2, .mdd) is paged in, not copied, so reading it costs no traced
memory, and the extraction's temporaries are per frame or per node, not (T, n, 3).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

FORMATS = ("npy", "pc2", "mdd", "npz")


def tube(n_vertices: int, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """An open tube of about ``n_vertices`` vertices bending at its middle, over ``n_frames`` frames
    (float32, as the caches store it)."""
    nu = 20
    nz = max(3, round(n_vertices / nu))
    u, z = np.meshgrid(np.linspace(0, 2 * np.pi, nu, endpoint=False), np.linspace(-2, 2, nz), indexing="ij")
    rest = np.stack([0.4 * np.cos(u), 0.4 * np.sin(u), z], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nz - 1), indexing="ij")
    a, b = i * nz + j, ((i + 1) % nu) * nz + j
    c, d = ((i + 1) % nu) * nz + j + 1, i * nz + j + 1
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    weight = np.clip((rest[:, 2] + 0.3) / 0.6, 0, 1)[:, None]
    vertices = np.empty((n_frames, len(rest), 3), dtype=np.float32)
    for t in range(n_frames):  # one frame at a time: the generator itself stays small
        theta = 1.2 * np.sin(2 * np.pi * t / 97.0)
        cos, sin = np.cos(theta), np.sin(theta)
        turned = rest @ np.array([[1, 0, 0], [0, cos, -sin], [0, sin, cos]]).T
        vertices[t] = (1 - weight) * rest + weight * turned
    return vertices, faces


def write(kind: str, vertices, faces, folder: Path) -> tuple[Path, dict]:
    from kinskel.animation import Animation
    from kinskel.exchange import mdd, npz, obj, pc2

    animation = Animation(vertices, faces)
    base = folder / "base.obj"
    obj.export_mesh(base, vertices[0], faces)
    path = folder / f"anim.{kind}"
    if kind == "npy":
        np.save(path, vertices)
    elif kind == "pc2":
        pc2.export(animation, path)
    elif kind == "mdd":
        mdd.export(animation, path)
    else:
        npz.export(animation, path)
    return path, ({} if kind == "npz" else {"mesh": str(base)})


def measure_one(path: str, options: dict) -> dict:
    """In this process: trace reading ``path`` and extracting, return the peaks (bytes)."""
    import tracemalloc
    import warnings

    import kinskel
    from kinskel.exchange import load

    # compile and import everything on a tiny case first, so that the peaks are the data's
    small, small_faces = tube(100, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kinskel.extract(small, small_faces)
    tracemalloc.start()
    start = time.perf_counter()
    animation = load(path, **options)
    read_peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.reset_peak()
    read_seconds = time.perf_counter() - start
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = kinskel.extract(animation)
    extract_peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return {"frames": animation.n_frames, "vertices": animation.n_vertices,
            "input_bytes": int(animation.vertices.nbytes), "read_peak": read_peak,
            "extract_peak": extract_peak, "read_seconds": read_seconds,
            "extract_seconds": time.perf_counter() - start,
            "nodes": result.skeleton.counts()["nodes"],
            "max_rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, nargs="+", default=[1000, 10000])
    parser.add_argument("--vertices", type=int, default=500)
    parser.add_argument("--format", nargs="+", default=list(FORMATS), choices=FORMATS)
    parser.add_argument("--one", nargs=2, metavar=("PATH", "OPTIONS"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(measure_one(args.one[0], json.loads(args.one[1]))))
        return
    mb = 1e6
    print(f"{'format':>6} {'frames':>6} {'n':>4} {'input MB':>9} {'read peak':>10} {'extract peak':>13} "
          f"{'peak/input':>10} {'max RSS MB':>11} {'read s':>7} {'extract s':>9}")
    with tempfile.TemporaryDirectory() as tmp:
        for frames in args.frames:
            vertices, faces = tube(args.vertices, frames)
            for kind in args.format:
                folder = Path(tmp) / f"{kind}-{frames}"
                folder.mkdir()
                path, options = write(kind, vertices, faces, folder)
                proc = subprocess.run([sys.executable, __file__, "--one", str(path), json.dumps(options)],
                                      capture_output=True, text=True, check=True)
                r = json.loads(proc.stdout.strip().splitlines()[-1])
                peak = max(r["read_peak"], r["extract_peak"])
                print(f"{kind:>6} {r['frames']:>6} {r['vertices']:>4} {r['input_bytes'] / mb:>9.1f} "
                      f"{r['read_peak'] / mb:>10.1f} {r['extract_peak'] / mb:>13.1f} "
                      f"{peak / r['input_bytes']:>10.2f} {r['max_rss'] / mb:>11.0f} "
                      f"{r['read_seconds']:>7.2f} {r['extract_seconds']:>9.2f}", flush=True)
                for file in folder.iterdir():
                    file.unlink()
            del vertices


if __name__ == "__main__":
    main()
