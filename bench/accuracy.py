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

Random family (:mod:`kinskel.synth_random`, creatures built independently of the hand-built ones):

    python bench/accuracy.py --heldout             # seeds 1000-1099: the held-out benchmark
    python bench/accuracy.py --heldout --count 40  # its first 40 seeds
    python bench/accuracy.py --tune                # seeds 0-99, for tuning (or --seeds 0:30)

Discipline: parameters are tuned on seeds below 1000 only (--tune); the held-out seeds 1000-1099 are
for reporting, never for choosing a parameter. Each seed runs without noise and with noise of 0.1% of
the bounding-box diagonal, at its own face count (5k-20k, drawn from the seed) and 20 frames. Totals are
pooled per noise level and per builder, skinning model, blending and creature kind; "dbl" counts pairs
of motion nodes whose fitted centres are within 1% of the height of each other (one joint found twice),
and the worst cases are listed at the end with what they miss and double.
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
from kinskel.evaluate import doubled_nodes, evaluate

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
RIGGED = ("cheburashka-poses-2", "cheburashka-poses-3", "cylinder-poses-1", "cylinder-poses-2",
          "cesiumman-walk")
NOISE = 0.001  # 0.1% of the bounding-box diagonal
HELDOUT = range(1000, 1100)
TUNING = range(0, 100)


def _stats(scores):
    matched = [j.distance_error for j in scores.joints if j.node is not None]
    heights = [j.height_error for j in scores.joints if j.node is not None]
    return {"matched": len(matched), "errors": matched, "heights": heights}


def run_case(vertices, faces, truth, **params):
    result = kinskel.extract(vertices, faces, **params)
    ev = evaluate(result.skeleton, truth)
    fit = ev.joint_positions if ev.joint_positions is not None else ev.positions
    return {"n_art": ev.n_articulations, "n_nodes": ev.n_motion_nodes,
            "bary": _stats(ev.positions), "fit": _stats(fit), "eval": ev,
            "doubled": doubled_nodes(result.skeleton, ev.bbox_height)}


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
    total = {"n_art": sum(c["n_art"] for c in cases), "n_nodes": sum(c["n_nodes"] for c in cases),
             "doubled": [pair for c in cases for pair in c.get("doubled", [])]}
    for key in ("bary", "fit"):
        total[key] = {"matched": sum(c[key]["matched"] for c in cases),
                      "errors": [e for c in cases for e in c[key]["errors"]],
                      "heights": [e for c in cases for e in c[key]["heights"]]}
    return total


RANDOM_HEAD = f"{'seed kind builder skin':<34}{'faces':>6}{'noise':>7}{'art':>5}{'nodes':>6}{'dbl':>4} |" + \
    HEAD.split("|", 1)[1]


def _random_label(params) -> str:
    return (f"{params['seed']:<5}{params['kind']:<6}{params['builder']:<9}"
            f"{params['skinning']}/{params['blending']}")


def _random_row(label, faces, noise, case) -> str:
    return (f"{label:<34}{faces:>6}{noise:>7.3g}{case['n_art']:>5}{case['n_nodes']:>6}"
            f"{len(case['doubled']):>4} | {_cells(case, 'bary')} | {_cells(case, 'fit')}")


def _failed_case(anim, error) -> dict:
    """A case whose extraction raised: every articulation missed, no node (and the error kept)."""
    empty = {"matched": 0, "errors": [], "heights": []}
    return {"n_art": int(anim.articulated.sum()), "n_nodes": 0, "bary": dict(empty), "fit": dict(empty),
            "eval": None, "doubled": [], "error": f"{type(error).__name__}: {error}"}


def _what_went_wrong(case, anim) -> str:
    """Missed articulations (by joint name), unmatched nodes and doubled pairs of one case."""
    if case["eval"] is None:
        return case["error"]
    scores = case["eval"].joint_positions or case["eval"].positions
    missed = [j.name for j in scores.joints if j.node is None]
    parts = [f"missed {len(missed)}/{case['n_art']}: {', '.join(missed) or '-'}",
             f"{len(scores.unmatched_nodes)} extra nodes"]
    if case["doubled"]:
        parts.append("doubled " + ", ".join(f"{a}&{b} ({d:.2f}%)" for a, b, d in case["doubled"]))
    return "; ".join(parts)


def _badness(case) -> tuple:
    fit = case["fit"]
    wrong = (case["n_art"] - fit["matched"]) + (case["n_nodes"] - fit["matched"]) + len(case["doubled"])
    return wrong, float(np.mean(fit["errors"])) if fit["errors"] else 0.0


def run_random(seeds, params, frames: int, worst: int = 5) -> None:
    """The random-family benchmark over ``seeds``: rows, pooled totals per group, the worst cases."""
    groups, cases = defaultdict(list), []
    start = time.perf_counter()
    print(RANDOM_HEAD)
    print("-" * len(RANDOM_HEAD))
    for seed in seeds:
        for noise in (0.0, NOISE):
            anim = synth.generate_random(seed, frames=frames, noise=noise)
            p = anim.params
            try:
                case = run_case(anim.vertices, anim.faces, anim, **params)
            except Exception as error:  # a crash is a result of the benchmark, not its end
                case = _failed_case(anim, error)
            label = _random_label(p)
            print(_random_row(label, len(anim.faces), noise, case), flush=True)
            cases.append((label, noise, case, anim))
            groups[f"noise {noise:g}"].append(case)
            for key in ("builder", "skinning", "blending", "kind"):
                groups[f"{p[key]}, noise {noise:g}"].append(case)
    print("-" * len(RANDOM_HEAD))
    print("totals (pooled)")
    order = ["noise"] + [v for values in (synth.RANDOM_BUILDERS, synth.RANDOM_SKINNINGS,
                                          synth.RANDOM_BLENDINGS, synth.RANDOM_KINDS) for v in values]
    for label in sorted(groups, key=lambda g: (g.split(", ")[-1], order.index(g.split(" ")[0].strip(",")))):
        total = _pool(groups[label])
        print(_random_row(f"{label} ({len(groups[label])})", 0, 0.0, total).replace(
            f"{0:>6}{0:>7.3g}", " " * 13))
    for level in (0.0, NOISE):
        print(f"\nworst {worst} cases at noise {level:g} (misses + extra nodes + doubled pairs, fitted):")
        ranked = sorted((c for c in cases if c[1] == level), key=lambda c: _badness(c[2]), reverse=True)
        for label, noise, case, anim in ranked[:worst]:
            print(f"  {label}: {_what_went_wrong(case, anim)}")
    print(f"\n{time.perf_counter() - start:.0f} s; issue 11 targets (held-out, fitted): R >= 0.97, "
          f"P >= 0.95, 3D <= 0.25%; noise {NOISE:g}: R >= 0.93, P >= 0.90; no doubled nodes")


def _seed_range(text: str) -> range:
    first, _, last = text.partition(":")
    try:
        return range(int(first), int(last))
    except ValueError:
        raise SystemExit(f"--seeds {text!r}: expected FIRST:STOP, e.g. 0:30") from None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="one seed, 5k and 20k faces")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--shapes", nargs="*", default=list(synth.SHAPES))
    parser.add_argument("--no-real", action="store_true", help="skip the rigged sets of ../shared/data")
    parser.add_argument("--verbose", action="store_true", help="per-joint table of the rigged sets")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="an ExtractParams field to change, e.g. --param deviation=paper")
    family = parser.add_mutually_exclusive_group()
    family.add_argument("--heldout", action="store_true",
                        help="the random family on the held-out seeds 1000-1099 (report only, never tune)")
    family.add_argument("--tune", action="store_true",
                        help="the random family on tuning seeds 0-99 (or --seeds); tune on seeds < 1000")
    parser.add_argument("--seeds", metavar="FIRST:STOP", help="with --tune: a seed range below 1000")
    parser.add_argument("--count", type=int, help="with --heldout or --tune: only the first N seeds")
    args = parser.parse_args(argv)
    params = {}
    for item in args.param:
        name, _, value = item.partition("=")
        kind = type(getattr(kinskel.ExtractParams(), name))
        params[name] = value.lower() in ("1", "true") if kind is bool else kind(value)
    if args.heldout or args.tune:
        seeds = HELDOUT if args.heldout else (_seed_range(args.seeds) if args.seeds else TUNING)
        if args.tune and seeds.stop > 1000:
            parser.error(f"--seeds {args.seeds}: tuning seeds must be below 1000 (1000-1099 are held out)")
        if args.count is not None:
            if args.count < 1:
                parser.error(f"--count {args.count}: at least one seed")
            seeds = seeds[:args.count]
        run_random(seeds, params, args.frames)
        return 0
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
