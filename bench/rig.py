"""Rig benchmark: how well the rig's skinning reproduces the animation, and how fast, side by side with
Dem Bones (PyPI ``py-dem-bones``, ``solve_skinning``) given the same bone count that kinskel found.

    /work/venv/bin/python bench/rig.py [--quick] [--repeat 3] [--dem-iterations 30] [--no-dem] [--only samba,crane]
                                       [--dem-cache FILE] [--pivot-pull 1e-5] [--helper-bones auto]
    /work/venv/bin/python bench/rig.py --curve [--dem-cache FILE] [--plot docs/images/rig-curve.png]

Errors are in % of the frame-0 bounding-box diagonal: RMS over all vertices and frames, and the maximum.
kinskel's rig is the default kinematic chain (joints only rotate, constant offsets); its free-bone
variant (``build_rig(..., chain=False)``, every bone its own rigid motion) is reported beside it.
kinskel's time is split into the extraction (skeleton, segmentation) and the rig (motion + weights),
the rig's also as process CPU time (all threads: on a shared machine the least noisy of the two);
the generated creatures also report the angle error of the recovered bone rotations against the truth
(global: world rotation per true bone; local: relative to the parent bone).

Fairness: Dem Bones gets the same rest pose (frame 0), frames and faces, the bone count kinskel found,
at most 4 influences (as kinskel) and its own defaults otherwise (30 iterations, as ``solve_skinning``).
Each case runs both ``--repeat`` times, interleaved, and the times are medians (the machine may be
shared); the speed-up is the ratio of the medians. A warm-up on a small creature first loads kinskel's
compiled (numba) kernels, a once-per-process cost that is printed, not counted.

``--curve``: RMS against bone count on the Horse and samba, kinskel's chain rig with 0, 4, 8 and 16
helper bones (``build_rig(..., helper_bones=H)``) beside Dem Bones at the same counts; a table, and a
plot (``--plot``). Dem Bones' results can be kept in a JSON file (``--dem-cache``, keyed
``case:bones``, for the table too), as they take minutes each and do not depend on kinskel's code; a
cached result keeps the time of the run that made it (under that run's load).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import kinskel  # noqa: E402
import kinskel.rig as kr  # noqa: E402
from kinskel.rig.compare import rotation_errors  # noqa: E402
from kinskel.synth import generate  # noqa: E402

DATA = ROOT.parent / "shared" / "data"


REAL = ("horse-gallop", "cat-poses", "samba", "crane", "cesiumman-walk")
CURVE_CASES = ("horse-gallop", "samba")
CURVE_HELPERS = (0, 4, 8, 16)


def cases(quick: bool, only=None):
    for name in REAL:
        if only and name not in only:
            continue
        path = DATA / f"{name}.npz"
        if path.exists():
            with np.load(path) as d:
                yield name, np.asarray(d["vertices"], np.float64), d["faces"], None
    faces, frames = (3000, 8) if quick else (8000, 24)
    for shape in ("hand", "humanoid", "quadruped", "snake", "ring"):
        if only and f"synth-{shape}" not in only:
            continue
        creature = generate(shape, faces=faces, frames=frames, seed=1)
        yield f"synth-{shape}", creature.vertices, creature.faces, creature


def dem_bones(vertices, faces, bones: int, iterations: int):
    """RMS/max error (% diag), time and bone count of Dem Bones' decomposition, or the reason it failed."""
    try:
        import py_dem_bones
    except ImportError as exc:
        return {"error": f"py_dem_bones not importable ({exc})"}
    start = time.perf_counter()
    try:
        result = py_dem_bones.solve_skinning(vertices[0], vertices, bones, faces=faces, max_influences=4,
                                             iterations=iterations)
    except Exception as exc:  # noqa: BLE001 - report whatever the native solver raises
        return {"error": f"{type(exc).__name__}: {exc}"}
    seconds = time.perf_counter() - start
    W = np.asarray(result.weights, dtype=np.float64)           # (B, n)
    M = np.asarray(result.transforms, dtype=np.float64)        # (T, B, 4, 4)
    rest_h = np.append(vertices[0], np.ones((len(vertices[0]), 1)), axis=1)
    blended = np.einsum("bn,tbij->tnij", W, M[:, :, :3, :])
    skinned = np.einsum("tnij,nj->tni", blended, rest_h)
    diag = np.linalg.norm(vertices[0].max(0) - vertices[0].min(0))
    err = np.linalg.norm(skinned - vertices, axis=-1)
    used = int(np.sum(W.max(axis=1) > 0))
    return {"rms": 100 * np.sqrt(np.mean(err ** 2)) / diag, "max": 100 * err.max() / diag, "time": seconds,
            "bones": int(W.shape[0]), "used": used,
            "influences": int((W > 0).sum(axis=0).max())}


def cached_dem_bones(args, name: str, vertices, faces, bones: int) -> dict:
    """:func:`dem_bones` of a case, or its result from the JSON file ``args.dem_cache`` (keyed
    ``case:bones``; a new result is added to it); ``{"error": "skipped"}`` with ``--no-dem`` and no cached
    result."""
    import json

    path = Path(args.dem_cache) if args.dem_cache else None
    key = f"{name}:{bones}"
    cache = json.loads(path.read_text()) if path and path.exists() else {}  # re-read: another run may add
    if key not in cache and not args.no_dem:
        cache[key] = dem_bones(vertices, faces, bones, args.dem_iterations)
        if path:
            path.write_text(json.dumps(cache, indent=1, default=float))
    return cache.get(key, {"error": "skipped"})


def curve(args) -> None:
    """The table (and plot) of ``--curve``: RMS against bone count, kinskel with helper bones and Dem Bones."""
    print(f"{'case':<14}{'helpers':>8}{'bones':>6} | {'chain rms%':>10}{'max%':>7}{'rig s':>7} | {'free rms%':>9}"
          f"{'rig s':>7} | {'dem rms%':>9}{'max%':>7}{'time s':>8}")
    rows = []
    for name in CURVE_CASES:
        with np.load(DATA / f"{name}.npz") as d:
            vertices, faces = np.asarray(d["vertices"], np.float64), d["faces"]
        result = kinskel.extract(vertices, faces)
        for helpers in CURVE_HELPERS:
            start = time.perf_counter()
            rig = kr.build_rig(vertices, faces, result, helper_bones=helpers)
            seconds = time.perf_counter() - start
            error = kr.reconstruction_error(rig, vertices)
            start = time.perf_counter()
            free = kr.build_rig(vertices, faces, result, helper_bones=helpers, chain=False)
            free_seconds = time.perf_counter() - start
            free_rms = kr.reconstruction_error(free, vertices)["rms"]
            dem = cached_dem_bones(args, name, vertices, faces, rig.n_joints)
            rows.append((name, rig.n_joints, error["rms"], free_rms if free.n_joints == rig.n_joints else None,
                         dem.get("rms")))
            tail = (f"{dem['rms']:>9.3f}{dem['max']:>7.2f}{dem['time']:>8.1f}" if "rms" in dem else
                    f"  {dem['error']}")
            print(f"{name:<14}{rig.helpers:>8}{rig.n_joints:>6} | {error['rms']:>10.3f}{error['max']:>7.2f}"
                  f"{seconds:>7.1f} | {free_rms:>9.3f}{free_seconds:>7.1f} | " + tail, flush=True)
    if args.plot:
        plot_curve(rows, Path(args.plot))


def plot_curve(rows: list, path: Path) -> None:
    """RMS (% of the diagonal) against bone count, one panel per case: rows of (case, bones, kinskel's chain
    rms, its free bones' rms (or None), Dem Bones' rms (or None))."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    names = list(dict.fromkeys(row[0] for row in rows))
    figure = Figure(figsize=(4.2 * len(names), 3.2), dpi=110)
    FigureCanvasAgg(figure)
    for i, name in enumerate(names):
        axes = figure.add_subplot(1, len(names), i + 1)
        mine = [row for row in rows if row[0] == name]
        bones = [row[1] for row in mine]
        axes.plot(bones, [row[2] for row in mine], "o-", label="kinskel, chain (skeleton + 0/4/8/16 helpers)")
        for column, style, label in ((3, "^:", "kinskel, free bones"), (4, "s--", "Dem Bones")):
            points = [(row[1], row[column]) for row in mine if row[column] is not None]
            if points:
                axes.plot(*zip(*points), style, label=label)
        axes.set_title({"horse-gallop": "Horse"}.get(name, name))
        axes.set_xlabel("bones")
        axes.set_ylabel("RMS, % of the diagonal")
        axes.set_ylim(bottom=0)
        axes.grid(alpha=0.3)
        axes.legend(fontsize=7)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="small generated creatures (3000 faces, 8 frames)")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each case (median times)")
    parser.add_argument("--dem-iterations", type=int, default=30, help="Dem Bones' default")
    parser.add_argument("--no-dem", action="store_true")
    parser.add_argument("--only", help="comma-separated case names (e.g. samba,crane,synth-hand)")
    parser.add_argument("--curve", action="store_true", help="RMS against bone count (helper bones), Horse and samba")
    parser.add_argument("--dem-cache", help="JSON file of Dem Bones' results, read and extended (a cached result's "
                        "time is the one it was run in)")
    parser.add_argument("--pivot-pull", type=float, default=0.0, help="the chain rig's pull of its pivots toward "
                        "the skeleton's joints (build_rig's pivot_pull; 0: none)")
    parser.add_argument("--pivots", choices=("determined", "fitted", "centres"), default="determined",
                        help="the chain rig's pivots (build_rig's pivots)")
    parser.add_argument("--helper-bones", default="0", help="the chain rig's helper bones (build_rig's "
                        "helper_bones: a count or 'auto'; Dem Bones gets the resulting bone count)")
    parser.add_argument("--plot", help="with --curve: write the plot here (e.g. docs/images/rig-curve.png)")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    if args.curve:
        curve(args)
        return
    small = generate("snake", faces=600, frames=4, seed=0)
    start = time.perf_counter()  # once per process: numba's compiled kernels load from the cache (or compile)
    kr.build_rig(small.vertices, small.faces, kinskel.extract(small.vertices, small.faces))
    print(f"warm-up (compiled kernels loaded or compiled, once per process, not in the times): "
          f"{time.perf_counter() - start:.2f} s\n")
    header = (f"{'case':<16}{'n':>6}{'T':>4}{'bones':>6} | {'chain rms%':>10}{'max%':>7}{'free rms%':>10}"
              f"{'extract s':>10}"
              f"{'rig s':>7}{'cpu s':>7} | {'rot° glob':>9}{'loc':>6}{'max':>6} | {'dem rms%':>9}{'max%':>7}{'time s':>8}"
              f"{'bones':>8} | {'speed-up':>8}")
    print(header)
    print("-" * len(header))
    met = []
    helpers = args.helper_bones if args.helper_bones == "auto" else int(args.helper_bones)
    only = set(args.only.split(",")) if args.only else None
    for name, vertices, faces, creature in cases(args.quick, only):
        t_extract, t_rig, c_rig, t_dem, dem = [], [], [], [], None
        for _ in range(max(1, args.repeat)):  # interleaved, so both see the same load
            start = time.perf_counter()
            result = kinskel.extract(vertices, faces)
            t_extract.append(time.perf_counter() - start)
            start, cpu = time.perf_counter(), time.process_time()
            rig = kr.build_rig(vertices, faces, result, pivot_pull=args.pivot_pull, pivots=args.pivots,
                               helper_bones=helpers)
            t_rig.append(time.perf_counter() - start)
            c_rig.append(time.process_time() - cpu)
            if not args.no_dem or args.dem_cache:  # a cached result counts with the time it was run in
                dem = cached_dem_bones(args, name, vertices, faces, rig.n_joints)
                t_dem.append(dem.get("time", np.nan))
                if "error" in dem:
                    break
        t_extract, t_rig, c_rig = float(np.median(t_extract)), float(np.median(t_rig)), float(np.median(c_rig))
        error = kr.reconstruction_error(rig, vertices)
        free = kr.reconstruction_error(kr.build_rig(vertices, faces, result, chain=False, helper_bones=helpers),
                                       vertices)
        rot = f"{'':>9}{'':>6}{'':>6}"
        if creature is not None:
            e = rotation_errors(rig, creature.transforms, creature.joint_parents, creature.skin_indices,
                                creature.skin_weights)
            rot = f"{e['global_mean']:>9.2f}{e['local_mean']:>6.2f}{e['global_max']:>6.1f}"
        line = (f"{name:<16}{vertices.shape[1]:>6}{vertices.shape[0]:>4}{rig.n_joints:>6} | "
                f"{error['rms']:>10.3f}{error['max']:>7.2f}{free['rms']:>10.3f}{t_extract:>10.2f}{t_rig:>7.2f}{c_rig:>7.2f} | "
                f"{rot} | ")
        if dem is None:
            print(line + "(skipped)", flush=True)
            continue
        if "error" in dem:
            print(line + dem["error"], flush=True)
            continue
        speed = float(np.median(t_dem)) / (t_extract + t_rig)
        met.append((name, error["rms"] <= dem["rms"], speed >= 10.0))
        print(line + f"{dem['rms']:>9.3f}{dem['max']:>7.2f}{np.median(t_dem):>8.2f}{dem.get('used', '?'):>4}/{dem['bones']:<3} | "
              f"{speed:>7.1f}x", flush=True)
    print("\nbones: Dem Bones' bones with non-zero weight / returned, for the bone count kinskel found "
          "(it may return fewer); speed-up: Dem Bones' median time / kinskel's (extract + rig).")
    for name, rms_ok, speed_ok in met:
        print(f"{name:<16} chain rms no worse: {'yes' if rms_ok else 'NO'}   >= 10x faster: "
              f"{'yes' if speed_ok else 'NO'}")


if __name__ == "__main__":
    main()
