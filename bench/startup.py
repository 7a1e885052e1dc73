"""What a new process pays around the Horse's extraction, each item timed in a fresh interpreter after
what it needs is imported: the CLI's import, the extraction's imports, numba's import and its first call
of a kernel already cached on disk (kinskel's own L_d loop, cache warmed first), and the heat method's
solver on the Horse as f builds it (potpourri3d, robust: an intrinsic Delaunay triangulation) and
without the robust triangulation (with the largest change of f that makes, relative to its maximum).

    python bench/startup.py [--runs 5] [--data ../shared/data/horse-gallop.npz]

Prints the median CPU and wall seconds of each item (numba's two are what a Horse-sized stage that used
it would add to ``kinskel extract``, whatever it saved) and the load average.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXTRACTION = "import kinskel.pipeline, kinskel.exchange, kinskel.articulations, potpourri3d"
HORSE = ("import numpy as np; d = np.load({data!r}); rest = d['vertices'][0].astype(float); "
         "faces = d['faces'].astype(np.int64)")
KERNEL = ("from kinskel.deviation import _compiled_statistics; "
          "_compiled_statistics()(np.zeros((2, 2, 3)), np.array([[0, 1]]), False, False)")
ITEMS = [  # (label, what it needs first, what is timed)
    ("import kinskel.cli", "pass", "import kinskel.cli"),
    ("extraction's imports", "pass", EXTRACTION),
    ("import numba", EXTRACTION, "import numba"),
    ("numba: first cached kernel", EXTRACTION + "; import numba, numpy as np", KERNEL),
    ("heat solver, robust (f's)", EXTRACTION + "; " + HORSE,
     "from kinskel.geodesic import HeatGeodesics; HeatGeodesics(rest, faces)"),
    ("heat solver, not robust", EXTRACTION + "; " + HORSE,
     "potpourri3d.MeshHeatMethodDistanceSolver(rest, faces, use_robust=False)"),
]
TIMED = ("import time\n{setup}\nc, w = time.process_time(), time.perf_counter()\n{item}\n"
         "print(time.process_time() - c, time.perf_counter() - w)")
CHANGE = (EXTRACTION + "; " + HORSE + "\nsources = [0, len(rest) // 2]\n"
          "f = [potpourri3d.MeshHeatMethodDistanceSolver(rest, faces, use_robust=r)"
          ".compute_distance_multisource(sources) for r in (True, False)]\n"
          "print(np.abs(f[0] - f[1]).max() / f[0].max())")


def run(code: str) -> list[float]:
    """The numbers a fresh interpreter prints for ``code``, with this tree's sources first."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True)
    return [float(x) for x in out.stdout.split()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "horse-gallop.npz"))
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    run(TIMED.format(setup=ITEMS[3][1], item=ITEMS[3][2]))  # compiles the kernel into numba's cache once
    times = {label: [] for label, _, _ in ITEMS}
    for _ in range(args.runs):  # the items interleaved, so that the machine's load falls on all alike
        for label, setup, item in ITEMS:
            times[label].append(run(TIMED.format(setup=setup.format(data=args.data), item=item)))
    print(f"median of {args.runs} fresh processes, seconds (load average "
          + " / ".join(f"{x:.1f}" for x in os.getloadavg()) + ")")
    for label, values in times.items():
        cpu, wall = np.median(np.array(values), axis=0)
        print(f"{label:<28} cpu {cpu:6.3f}  wall {wall:6.3f}")
    print(f"f without the robust triangulation: largest change {run(CHANGE.format(data=args.data))[0]:.3f}"
          " of its maximum")


if __name__ == "__main__":
    main()
