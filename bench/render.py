"""Time of drawing all figures of the Horse (kinskel.render.render_figures); the target is <= 5 s.

    python bench/render.py [--runs 5] [--data ../shared/data/horse-gallop.npz] [--movie]

Prints the per-figure times of one run and the median of the whole over several runs; with --movie,
also the time of one GIF and one MP4 of every frame (the MP4 when imageio-ffmpeg is installed). The
extraction itself is not timed.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import kinskel
from kinskel.render import figures as F
from kinskel.render.camera import widest_side_view
from kinskel.render.surface import Scene

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "horse-gallop.npz"))
    parser.add_argument("--movie", action="store_true", help="also time the GIF and MP4 movies")
    args = parser.parse_args()
    data = np.load(args.data)
    animation = kinskel.Animation(data["vertices"], data["faces"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = kinskel.extract(animation)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        F.render_figures(out, animation, result)  # warm-up: imports, fonts
        view = widest_side_view(animation.vertices[0][np.unique(animation.faces)])
        scene = Scene(view, animation.vertices[0], animation.faces)
        steps = [("1 deviation", lambda: F.figure_deviation(scene, result, out / "1.png")),
                 ("2 levels", lambda: F.figure_levels(scene, animation, result, out / "2.png")),
                 ("3 boundaries", lambda: F.figure_boundaries(scene, animation, result, out / "3.png")),
                 ("4 skeleton", lambda: F.figure_skeleton(scene, result, out / "4.png")),
                 ("5 segmentation", lambda: F.figure_segments(scene, result, out / "5.png")),
                 ("6 frames", lambda: F.figure_frames(view, animation, result, out / "6.png"))]
        print(f"{Path(args.data).name}: {animation.n_vertices} vertices, {animation.n_faces} faces, "
              f"{animation.n_frames} frames")
        print(f"{'figure':<16}{'seconds':>8}")
        for name, fn in steps:
            start = time.perf_counter()
            fn()
            print(f"{name:<16}{time.perf_counter() - start:8.3f}")
        totals = []
        for _ in range(args.runs):
            start = time.perf_counter()
            F.render_figures(out, animation, result)
            totals.append(time.perf_counter() - start)
        movies = []
        if args.movie:
            from kinskel.render.movie import render_movie

            for fmt in ("gif", "mp4"):
                try:
                    start = time.perf_counter()
                    path = render_movie(out / f"movie.{fmt}", animation, result, fmt=fmt)
                    movies.append(f"{fmt} {time.perf_counter() - start:.1f} s "
                                  f"({path.stat().st_size / 1e6:.1f} MB)")
                except kinskel.errors.KinskelError as exc:
                    movies.append(f"{fmt}: {exc}")
    print(f"render_figures, all 6: median {statistics.median(totals):.2f} s over {args.runs} runs "
          f"(min {min(totals):.2f}, max {max(totals):.2f}); target <= 5 s")
    if movies:
        print(f"movie of all {animation.n_frames} frames, 640 px wide: " + "; ".join(movies))


if __name__ == "__main__":
    main()
