"""How `kinskel extract` grows with the mesh and the frames, as whole processes.

    python bench/scale.py [--quick] [--data ../shared/data/elephant-gallop.npz] [--cases 1x 4x ...]
                          [--tmp DIR] [-- EXTRA kinskel extract FLAGS]

The elephant (42k vertices, 49 frames) at 1x, 4x and 16x midpoint subdivision (every frame subdivided the
same way, so the motion is the same), its frames x2 and x4 (forward, then back), and one case of at least
1M vertices x 100 frames (16x, then a third of the faces split at their centroid). Every case is written
as a memory-mapped .npy of frames (T, n, 3) float32 and a base mesh into a temporary folder, and extracted
by `kinskel extract` in a fresh process. Printed per case: wall time, CPU seconds (user + system: on a
loaded machine, about the wall time it would take alone) and peak RSS of that process (/usr/bin/time),
the size of its frames, the slowest stage (the pipeline's timings), the node counts, and how far the
nodes of frame 0 lie from their matches in the 1x result, one to one, as fractions of the 1x mesh's
height: the median over the topological nodes other than the tips, the median and max over the tips
(feature points), the median over the motion nodes at their boundaries' barycenters (where the motion
boundaries are: this tells the Reeb graph and L_d profiles apart from the joint fits), the median and max
over the joint centres (motion nodes, where the rig puts its joints), how many joints moved by more
than 5% (the tolerance within which bench/accuracy.py counts a joint found; a joint left unmatched
counts, and makes the max inf), and whether the diameter's ends came out of the farthest-point sweeps in
1x's order (``ends``: the other tips are maxima of the map from one of them; swapped, a tip on a sole or
an ear rim is elsewhere). Then the growth exponents fitted in vertices (1x, 4x, 16x) and in frames (x1,
x2, x4 at 4x), total and per stage.
``--nodes`` prints every motion node of 1x with its barycenter's and joint centre's offsets.
``--quick`` runs 1x, 4x and 1x with frames x2 and x4 (under a minute). Nothing is kept unless ``--tmp``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from kinskel.geometry import mesh_edges  # noqa: E402
from kinskel.simplify import VERTEX_BUDGET  # noqa: E402

#: name: (midpoint subdivisions, frames factor, total frames or None, vertices to reach by centroids)
CASES = {
    "1x": (0, 1, None, 0), "4x": (1, 1, None, 0), "16x": (2, 1, None, 0),
    "1x-frames-x2": (0, 2, None, 0), "1x-frames-x4": (0, 4, None, 0),
    "4x-frames-x2": (1, 2, None, 0), "4x-frames-x4": (1, 4, None, 0),
    "16x-frames-x2": (2, 2, None, 0), "1M-x100": (2, 2, 100, 1_000_000),
}
QUICK = ("1x", "4x", "1x-frames-x2", "1x-frames-x4")
BLOCK = 8  # frames written at a time: the generator stays small too


def _midpoint_plan(faces: np.ndarray, n: int):
    """(edges (E, 2), faces (4m, 3)) of one midpoint subdivision: vertex n + e is the middle of edge e."""
    edges, face_edges = mesh_edges(faces)
    a, b, c = faces.T
    ab, bc, ca = (face_edges[:, k] + n for k in range(3))
    new = np.concatenate([np.stack(x, 1) for x in ([a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca])])
    return edges, new


def _centroid_plan(faces: np.ndarray, n: int, target: int):
    """(split faces (k,), faces (m + 2k, 3)): k faces, spread evenly, split in three at their centroid
    (vertex n + i for the i-th), so that the mesh reaches ``target`` vertices; no edge is cut, so the
    mesh stays conforming."""
    k = max(0, min(len(faces), target - n))
    split = np.linspace(0, len(faces) - 1, k).astype(np.int64) if k else np.zeros(0, dtype=np.int64)
    g = n + np.arange(k)
    a, b, c = faces[split].T
    kept = np.delete(faces, split, axis=0)
    return split, np.concatenate([kept, np.stack([a, b, g], 1), np.stack([b, c, g], 1), np.stack([c, a, g], 1)])


def make_case(vertices, faces, levels: int, factor: int, frames: int | None, target: int, folder: Path):
    """Write ``folder``/anim.npy (T, n', 3) float32 and base.npz (frame 0 and the faces); returns (n', T)."""
    plans, n = [], vertices.shape[1]
    for _ in range(levels):
        edges, faces = _midpoint_plan(faces, n)
        plans.append(("mid", edges))
        n += len(edges)
    if target:
        split, new_faces = _centroid_plan(faces, n, target)
        plans.append(("centroid", faces[split]))
        faces, n = new_faces, n + len(split)
    order = np.concatenate([np.arange(len(vertices)) if k % 2 == 0 else np.arange(len(vertices))[::-1]
                            for k in range(factor)])
    if frames is not None:
        order = np.resize(order, frames)
    out = np.lib.format.open_memmap(folder / "anim.npy", mode="w+", dtype=np.float32, shape=(len(order), n, 3))
    for start in range(0, len(order), BLOCK):  # a block of frames at a time
        block = np.asarray(vertices[order[start:start + BLOCK]], dtype=np.float32)
        for kind, index in plans:
            extra = block[:, index].mean(axis=2) if kind == "centroid" else \
                0.5 * (block[:, index[:, 0]] + block[:, index[:, 1]])
            block = np.concatenate([block, extra.astype(np.float32)], axis=1)
        out[start:start + len(block)] = block
    np.savez(folder / "base.npz", vertices=np.asarray(out[0]), faces=faces.astype(np.int32))
    out.flush()
    del out
    return n, len(order)


def run_case(folder: Path, extra: list[str]) -> dict:
    """`kinskel extract` on the case in ``folder``, in a fresh process: wall seconds, peak RSS, timings,
    the skeleton."""
    out = folder / "out"
    # /usr/bin/time measures the process alone: a child forked from this one would count the pages
    # this process holds (the frames it wrote) in its own peak
    command = ["/usr/bin/time", "-f", "maxrss %M cpu %U %S", sys.executable, "-m", "kinskel", "extract",
               str(folder / "anim.npy"), "--mesh", str(folder / "base.npz"), "-o", str(out), "-q",
               "--overwrite", *extra]
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    start = time.perf_counter()
    proc = subprocess.run(command, env=env, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"{folder.name}: kinskel extract failed ({proc.returncode}): {proc.stderr.strip()}")
    words = proc.stderr.strip().splitlines()[-1].split()
    rss, cpu = int(words[1]) * 1024, float(words[3]) + float(words[4])
    skeleton = json.loads((out / "skeleton.json").read_text())
    positions = np.array([node["position"] for node in skeleton["nodes"]], dtype=float).reshape(-1, 3)
    joints = np.array([node.get("joint_position") or node["position"] for node in skeleton["nodes"]],
                      dtype=float).reshape(-1, 3)
    # a tip (a feature point, a minimum of f) is told apart from the other topological nodes: its place
    # is one vertex, where a saddle's is a contour's barycenter
    kinds = ["tip" if node["kind"] == "topological" and node.get("critical") == "minimum" else node["kind"]
             for node in skeleton["nodes"]]
    with np.load(folder / "base.npz") as base:  # the diameter's ends (b, a), as the sweeps ordered them
        ends = np.asarray(base["vertices"][np.asarray(skeleton["feature_points"][:2], dtype=np.int64)],
                          dtype=float)
    return {"wall": wall, "cpu": cpu, "rss": rss, "timings": skeleton["timings"],
            "counts": skeleton["counts"], "positions": positions, "joints": joints, "kinds": kinds, "ends": ends}


def node_offsets(result: dict, reference: dict, kind: str, at: str = "joints") -> np.ndarray:
    """Distance from every node of ``kind`` of ``reference`` to its match among those of ``result``, one
    to one (a node matched once: the nearest-node distance let two nodes share one match and hid a joint
    that moved). Motion nodes are compared at their joint centres where fitted, as the rig places its
    joints (``joint_position``, else the barycenter; ``at="positions"``: the barycenters); a node left
    unmatched is at inf."""
    from scipy.optimize import linear_sum_assignment

    ours = [k for k, found in enumerate(reference["kinds"]) if found == kind]
    theirs = [k for k, found in enumerate(result["kinds"]) if found == kind]
    distance = np.linalg.norm(reference[at][ours][:, None] - result[at][theirs][None], axis=2)
    offsets = np.full(len(ours), np.inf)
    rows, cols = linear_sum_assignment(distance)
    offsets[rows] = distance[rows, cols]
    return offsets


def offset_summary(row: dict, reference: dict, height: float) -> dict:
    """Offsets over the height: median of the other topological nodes' (saddles, maxima), median and
    max of the tips' and of the joint centres', and the joints moved by more than 5% of the height
    (the accuracy benchmark's tolerance for a joint found; a joint of ``reference`` left unmatched
    counts as moved, at inf)."""
    offsets = {kind: node_offsets(row, reference, kind) / height for kind in ("topological", "tip", "motion")}
    empty = np.zeros(1)
    topological, tips, joints = (offsets[k] if len(offsets[k]) else empty
                                 for k in ("topological", "tip", "motion"))
    bary = node_offsets(row, reference, "motion", at="positions") / height
    # the other tips are maxima of the map from the end a: with the ends swapped, a sole's or an ear
    # rim's tip is the maximum of the other map
    first = row["ends"][0]
    swapped = np.linalg.norm(first - reference["ends"][1]) < np.linalg.norm(first - reference["ends"][0])
    return {"ends": "swapped" if swapped else "same", "topo": float(np.median(topological)),
            "tip": float(np.median(tips)), "tip max": float(tips.max()),
            "bary": float(np.median(bary)) if len(bary) else 0.0,
            "joint": float(np.median(joints)), "joint max": float(joints.max()), "moved": int((joints > 0.05).sum())}


def _print_nodes(row: dict, reference: dict, height: float) -> None:
    """Every motion node of ``reference``, matched one to one at the barycenters: the offsets of its
    barycenter and of its joint centre over ``height``, and how far its joint centre lies from its own
    barycenter in ``reference`` (a fit far from its boundary moves most)."""
    from scipy.optimize import linear_sum_assignment

    ours = [k for k, kind in enumerate(reference["kinds"]) if kind == "motion"]
    theirs = [k for k, kind in enumerate(row["kinds"]) if kind == "motion"]
    distance = np.linalg.norm(reference["positions"][ours][:, None] - row["positions"][theirs][None], axis=2)
    rows, cols = linear_sum_assignment(distance)
    matched = dict(zip(rows.tolist(), cols.tolist()))
    for i, k in enumerate(ours):  # a loop over the few motion nodes
        fit = np.linalg.norm(reference["joints"][k] - reference["positions"][k]) / height
        if i not in matched:
            print(f"{'':>16}node at {np.round(reference['positions'][k], 3)}: unmatched (fit {fit:.4f} from it)")
            continue
        j = theirs[matched[i]]
        joint = np.linalg.norm(reference["joints"][k] - row["joints"][j]) / height
        print(f"{'':>16}node at {np.round(reference['positions'][k], 3)}: barycenter "
              f"{distance[i, matched[i]] / height:.4f}, joint centre {joint:.4f} (fit {fit:.4f} from the "
              "barycenter at 1x)")


def exponent(sizes, values) -> float:
    """Least-squares slope of log(values) against log(sizes)."""
    return float(np.polyfit(np.log(sizes), np.log(np.maximum(values, 1e-6)), 1)[0])


def _print_growth(rows: dict) -> None:
    for axis, names, key in (("vertices", ("1x", "4x", "16x"), "vertices"),
                             ("frames", ("4x", "4x-frames-x2", "4x-frames-x4"), "frames"),
                             ("frames", ("1x", "1x-frames-x2", "1x-frames-x4"), "frames")):
        have = [rows[n] for n in names if n in rows]
        if len(have) < 2:
            continue
        sizes = [r[key] for r in have]
        stages = {s: exponent(sizes, [r["timings"][s] for r in have]) for s in have[0]["timings"]}
        print(f"growth in {axis} ({', '.join(n for n in names if n in rows)}): time ~ {axis}^"
              f"{exponent(sizes, [r['wall'] for r in have]):.2f}, peak RSS ~ {axis}^"
              f"{exponent(sizes, [r['rss'] for r in have]):.2f}; per stage: "
              + ", ".join(f"{s} {e:.2f}" for s, e in stages.items()))
    # both simplified (the elephant's 1x is not; the Horse's 4x is not either): the growth per 4x of
    # faces alone
    if "4x" in rows and "16x" in rows and rows["4x"]["vertices"] > VERTEX_BUDGET:
        low, high = rows["4x"], rows["16x"]
        print("16x / 4x (both on the simplified surface): CPU x"
              f"{high['cpu'] / max(low['cpu'], 1e-9):.2f}; per stage (wall): "
              + ", ".join(f"{s} x{high['timings'][s] / max(low['timings'][s], 1e-9):.2f}"
                          for s in low["timings"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "elephant-gallop.npz"))
    parser.add_argument("--quick", action="store_true", help="1x, 4x, and 1x with frames x2, x4")
    parser.add_argument("--cases", nargs="+", choices=list(CASES), help="the cases to run (default all)")
    parser.add_argument("--tmp", help="write the cases here and keep them (default: a temporary folder)")
    parser.add_argument("--nodes", action="store_true",
                        help="per motion node of 1x: its barycenter's and joint centre's offsets")
    parser.add_argument("extra", nargs="*", help="after --: flags for kinskel extract")
    args = parser.parse_args()
    names = args.cases or (QUICK if args.quick else list(CASES))
    if "1x" not in names:
        names = ["1x", *names]
    with np.load(args.data) as data:
        vertices, faces = data["vertices"], data["faces"].astype(np.int64)
    height = float(np.ptp(vertices[0][:, 1]))
    base = Path(args.tmp) if args.tmp else Path(tempfile.mkdtemp(prefix="kinskel-scale-"))
    rows = {}
    print(f"{Path(args.data).name}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; "
          f"offsets: fraction of the 1x height {height:.3f}")
    print(f"{'case':>14} {'vertices':>9} {'frames':>6} {'frames MB':>9} {'wall s':>7} {'CPU s':>6} "
          f"{'RSS GB':>7} {'slowest stage':>20} {'nodes':>5} {'motion':>6} {'topo off':>8} {'tip off':>7} "
          f"{'tip max':>7} {'bary off':>8} {'joint off':>9} {'joint max':>9} {'moved':>5} {'ends':>7}")
    try:
        for name in names:
            folder = base / name
            folder.mkdir(parents=True, exist_ok=True)
            n, T = make_case(vertices, faces, *CASES[name], folder)
            row = run_case(folder, args.extra)
            row.update(vertices=n, frames=T, size=T * n * 12)
            rows[name] = row
            off = offset_summary(row, rows["1x"], height)
            slow = max(row["timings"], key=row["timings"].get)
            print(f"{name:>14} {n:>9} {T:>6} {row['size'] / 1e6:>9.0f} {row['wall']:>7.2f} {row['cpu']:>6.1f} "
                  f"{row['rss'] / 1e9:>7.2f} {slow + ' ' + format(row['timings'][slow], '.2f'):>20} "
                  f"{row['counts']['nodes']:>5} {row['counts']['motion']:>6} {off['topo']:>8.4f} "
                  f"{off['tip']:>7.4f} {off['tip max']:>7.4f} {off['bary']:>8.4f} {off['joint']:>9.4f} "
                  f"{off['joint max']:>9.4f} {off['moved']:>5} {off['ends']:>7}", flush=True)
            if args.nodes and name != "1x":
                _print_nodes(row, rows["1x"], height)
            print(f"{'':>14} stages: " + ", ".join(f"{k} {v:.2f}" for k, v in row["timings"].items()))
            if not args.tmp:
                shutil.rmtree(folder)
    finally:
        if not args.tmp:
            shutil.rmtree(base, ignore_errors=True)
    _print_growth(rows)


if __name__ == "__main__":
    main()
