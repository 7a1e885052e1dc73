"""Accuracy benchmark: motion nodes against known articulations (the paper's section 5 experiment).

Cases: every shape of :mod:`kinskel.synth` at several resolutions, noise levels and motion seeds, and
the rigged sets of ../shared/data (truth: the ``joints``/``joint_parents`` they hold). One row per case
gives recall, precision, mean 3D error and mean height error (both in % of the frame-0 bounding-box
height) for the contour barycenters ("bary") and for the fitted joint centres ("fit", see
:mod:`kinskel.joints`); then totals per group, pooled over the cases of the group (recall = matched /
articulations, precision = matched / motion nodes, errors = mean over all matched articulations).

    python bench/accuracy.py            # full suite (a few minutes)
    python bench/accuracy.py --quick    # one seed, 5k and 20k faces
    python bench/accuracy.py --quick --param deviation=paper --param boundary_smoothing=0  # the paper's
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

import kinskel
from kinskel import synth
from kinskel.evaluate import evaluate

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
RIGGED = ("cheburashka-poses-2", "cheburashka-poses-3", "cylinder-poses-1", "cylinder-poses-2",
          "cesiumman-walk")
NOISE = 0.001  # 0.1% of the bounding-box diagonal


def _stats(scores):
    matched = [j.distance_error for j in scores.joints if j.node is not None]
    heights = [j.height_error for j in scores.joints if j.node is not None]
    return {"matched": len(matched), "errors": matched, "heights": heights}


def run_case(vertices, faces, truth, **params):
    result = kinskel.extract(vertices, faces, **params)
    ev = evaluate(result.skeleton, truth)
    fit = ev.joint_positions if ev.joint_positions is not None else ev.positions
    return {"n_art": ev.n_articulations, "n_nodes": ev.n_motion_nodes,
            "bary": _stats(ev.positions), "fit": _stats(fit), "eval": ev}


def _cells(case, key):
    s = case[key]
    recall = s["matched"] / case["n_art"] if case["n_art"] else 1.0
    precision = s["matched"] / case["n_nodes"] if case["n_nodes"] else float(case["n_art"] == 0)
    err = np.mean(s["errors"]) if s["errors"] else np.nan
    hgt = np.mean(s["heights"]) if s["heights"] else np.nan
    return f"{recall:>6.2f}{precision:>6.2f}{err:>7.3f}{hgt:>7.3f}"


HEAD = (f"{'case':<22}{'faces':>7}{'noise':>7}{'seed':>5}{'art':>5}{'nodes':>6} |"
        f"{'bary: R':>7}{'P':>6}{'3D%':>7}{'h%':>7} |{'fit: R':>7}{'P':>6}{'3D%':>7}{'h%':>7}")


def _row(name, faces, noise, seed, case):
    return (f"{name:<22}{faces:>7}{noise:>7.3g}{seed:>5}{case['n_art']:>5}{case['n_nodes']:>6} |"
            f" {_cells(case, 'bary')} | {_cells(case, 'fit')}")


def _pool(cases):
    total = {"n_art": sum(c["n_art"] for c in cases), "n_nodes": sum(c["n_nodes"] for c in cases)}
    for key in ("bary", "fit"):
        total[key] = {"matched": sum(c[key]["matched"] for c in cases),
                      "errors": [e for c in cases for e in c[key]["errors"]],
                      "heights": [e for c in cases for e in c[key]["heights"]]}
    return total


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="one seed, 5k and 20k faces")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--shapes", nargs="*", default=list(synth.SHAPES))
    parser.add_argument("--no-real", action="store_true", help="skip the rigged sets of ../shared/data")
    parser.add_argument("--verbose", action="store_true", help="per-joint table of the rigged sets")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="an ExtractParams field to change, e.g. --param deviation=paper")
    args = parser.parse_args(argv)
    params = {}
    for item in args.param:
        name, _, value = item.partition("=")
        kind = type(getattr(kinskel.ExtractParams(), name))
        params[name] = value.lower() in ("1", "true") if kind is bool else kind(value)
    seeds = [0] if args.quick else [0, 1, 2]
    resolutions = [5000, 20000] if args.quick else [5000, 20000, 50000]
    noises = [0.0, NOISE]
    start = time.perf_counter()
    groups = defaultdict(list)
    print(HEAD)
    print("-" * len(HEAD))
    for shape in args.shapes:
        for faces in resolutions:
            for noise in noises:
                for seed in seeds:
                    anim = synth.generate(shape, faces=faces, frames=args.frames, noise=noise, seed=seed)
                    case = run_case(anim.vertices, anim.faces, anim.truth(), **params)
                    print(_row(shape, faces, noise, seed, case), flush=True)
                    groups[f"noise {noise:g}"].append(case)
                    groups[f"noise {noise:g}, {faces} faces"].append(case)
                    groups[f"{shape}, noise {noise:g}"].append(case)
    real = []
    if not args.no_real:
        for name in RIGGED:
            path = DATA / f"{name}.npz"
            if not path.is_file():
                print(f"{name:<22} (missing: {path})")
                continue
            anim = kinskel.load(path)
            case = run_case(anim.vertices, anim.faces, str(path), **params)
            real.append((name, case))
            groups["rigged sets"].append(case)
            print(_row(name, anim.n_faces if hasattr(anim, "n_faces") else len(anim.faces), 0.0, 0,
                       case), flush=True)
    print("-" * len(HEAD))
    print("totals (pooled)")
    for label in sorted(groups, key=lambda g: (not g.startswith("noise"), "," in g, g)):
        print(_row(label[:22], 0, 0.0, 0, _pool(groups[label])).replace(f"{0:>7}{0:>7.3g}{0:>5}",
                                                                       " " * 19))
    if args.verbose:
        for name, case in real:
            print()
            print(case["eval"].format_table())
    print(f"\n{time.perf_counter() - start:.0f} s; targets: noise-free 3D <= 0.3%, R >= 0.95, P >= 0.90; "
          f"noise {NOISE:g}: R >= 0.90, P >= 0.85")
    return 0


if __name__ == "__main__":
    sys.exit(main())
