"""Characters of many pieces (issue 17): one skeleton per character, its joints against the truth, the rig.

Families (:mod:`kinskel.synth_pieces`): mannequins of rigid pieces with ball joints (humanoid,
quadruped, hand: fingers side by side), skinned creatures with separate eyes and teeth (eyes-*: the eyes turn in their sockets, two
more articulations), a robot arm on hinges, skinned creatures cut into pieces that all bend (cut-*: the
humanoid's arms separate from its torso at the shoulders, the quadruped's head from its neck; split-*: the
humanoid's arms cut across the middle of the upper arm, a cut that is no articulation), each followed by
its creature uncut (uncut-*: the single-surface figures they are to match). Each seed draws the
proportions and the motion; each runs without noise and with noise of 0.1% of the bounding-box diagonal.

    python bench/pieces.py             # held-out seeds 100-119 (report only, never tune on them)
    python bench/pieces.py --tune      # seeds 0-9, where the thresholds of kinskel.bodies were looked at
    python bench/pieces.py --count 5 --families robot mannequin-humanoid

Columns: "sk" connected skeletons (1 is one character), recall, precision, mean 3D error of the fitted
joint centres (% of the height; the scoring of bench/accuracy.py), the rig's RMS error (% of the
diagonal, bench/rig.py's measure: kinskel.rig.reconstruction_error of build_rig's defaults) and the
extraction's seconds. Totals are pooled per family and noise level. Issue 17's targets (mannequins):
one skeleton, R >= 0.95, P >= 0.9, 3D <= 0.5%, rig RMS <= 0.2% (without noise: with noise, the rig
keeps the motion and leaves the noise, whose RMS is sqrt(6) x 0.1% of the diagonal in frame and rest).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "bench"))

import kinskel  # noqa: E402
import kinskel.rig as kr  # noqa: E402
from kinskel import synth  # noqa: E402
from kinskel.synth_pieces import PIECE_FAMILIES, generate_pieces  # noqa: E402
from accuracy import NOISE, _cells, _pool, run_case  # noqa: E402

HELDOUT = range(100, 120)
TUNING = range(0, 10)
SIZES = {"mannequin-humanoid": dict(faces=6000, frames=16), "mannequin-quadruped": dict(faces=6000, frames=16),
         "mannequin-hand": dict(faces=6000, frames=16),
         "parts-humanoid": dict(faces=5000, frames=12), "parts-quadruped": dict(faces=5000, frames=12),
         "eyes-quadruped": dict(faces=5000, frames=12),
         "robot": dict(faces=4000, frames=16),
         "cut-humanoid": dict(faces=5000, frames=12), "cut-quadruped": dict(faces=5000, frames=12),
         "split-humanoid": dict(faces=5000, frames=12)}
UNCUT = {"cut-humanoid": "humanoid", "cut-quadruped": "quadruped", "split-humanoid": None}
"""The creature a cut family is scored against (once per creature: split-humanoid's is cut-humanoid's)."""
HEAD = (f"{'family':<21}{'seed':>5}{'noise':>7}{'art':>5}{'nodes':>6}{'sk':>4} |{'bary: R':>7}{'P':>6}"
        f"{'3D%':>7}{'h%':>7} |{'fit: R':>7}{'P':>6}{'3D%':>7}{'h%':>7} |{'rig%':>7}{'s':>6}")


def _skeletons(skeleton) -> int:
    n = len(skeleton.nodes)
    edges = np.asarray(skeleton.edges).reshape(-1, 2)
    return connected_components(coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])),
                                           shape=(n, n)), directed=False)[0]


def run(family: str, seed: int, noise: float) -> dict:
    if family.startswith("uncut-"):  # the single surface a cut family is to match
        anim = synth.generate(family.split("-", 1)[1], seed=seed, noise=noise, **SIZES[f"cut-{family[6:]}"])
    else:
        anim = generate_pieces(family, seed=seed, noise=noise, **SIZES[family])
    start = time.perf_counter()
    case = run_case(anim.vertices, anim.faces, anim)
    case["seconds"] = time.perf_counter() - start
    result = kinskel.extract(anim.vertices, anim.faces)
    case["skeletons"] = _skeletons(result.skeleton)
    rig = kr.build_rig(anim.vertices, anim.faces, result)
    case["rig"] = kr.reconstruction_error(rig, anim.vertices)["rms"]
    return case


def _row(label: str, seed, noise: float, case: dict) -> str:
    return (f"{label:<21}{seed:>5}{noise:>7.3g}{case['n_art']:>5}{case['n_nodes']:>6}{case['skeletons']:>4} |"
            f" {_cells(case, 'bary')} | {_cells(case, 'fit')} |{case['rig']:>7.3f}{case['seconds']:>6.1f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tune", action="store_true", help="seeds 0-9 (the ones thresholds were looked at on)")
    parser.add_argument("--count", type=int, help="only the first N seeds")
    parser.add_argument("--families", nargs="*", default=list(PIECE_FAMILIES), choices=PIECE_FAMILIES)
    args = parser.parse_args(argv)
    seeds = TUNING if args.tune else HELDOUT
    if args.count is not None:
        seeds = seeds[:max(1, args.count)]
    warnings.simplefilter("ignore")
    groups = defaultdict(list)
    print(HEAD)
    print("-" * len(HEAD))
    families = [f for family in args.families
                for f in [family] + ([f"uncut-{UNCUT[family]}"] if UNCUT.get(family) else [])]
    for family in families:
        for noise in (0.0, NOISE):
            for seed in seeds:
                case = run(family, seed, noise)
                groups[(family, noise)].append(case)
                print(_row(family, seed, noise, case), flush=True)
    print("-" * len(HEAD))
    print(f"totals (pooled over seeds {seeds.start}-{seeds.stop - 1}); sk: cases with one skeleton / cases; "
          "rig%, s: median")
    for (family, noise), cases in groups.items():
        total = _pool(cases)
        one = sum(c["skeletons"] == 1 for c in cases)
        total["skeletons"] = f"{one}/{len(cases)}"
        total["rig"] = float(np.median([c["rig"] for c in cases]))
        total["seconds"] = float(np.median([c["seconds"] for c in cases]))
        print(_row(family, "", noise, total).replace(f"{total['skeletons']:>4}", f"{total['skeletons']:>6}", 1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
