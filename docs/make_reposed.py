"""Draw an animation's frame 0 beside a frame of its re-posed mesh (``kinskel pose``): docs/images/horse-reposed.png.

    kinskel extract ../shared/data/horse-gallop.npz -o horse-out
    kinskel pose horse-out docs/horse-poses.json -o horse-posed.npz
    python docs/make_reposed.py ../shared/data/horse-gallop.npz horse-posed.npz docs/images/horse-reposed.png

docs/horse-poses.json names the bones it moves; when the skeleton changes,
``python docs/make_horse_poses.py horse-out docs/horse-poses.json`` finds them again by where they are.

Both meshes are seen by the same camera (kinskel's widest-side view of frame 0) at the same scale, shaded
with kinskel's own painter (:class:`kinskel.render.Scene`).
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from kinskel.exchange import load
    from kinskel.render import Scene, widest_side_view

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("input", help="the animation kinskel extracted (its frame 0 is the rig's rest pose)")
    parser.add_argument("posed", help="the animation `kinskel pose` wrote (.npz, .pc2, ...)")
    parser.add_argument("png", help="the picture to write")
    parser.add_argument("--frame", type=int, default=-1, help="frame of the posed animation (default: the last)")
    args = parser.parse_args()

    original, posed = load(args.input), load(args.posed)
    rest = np.asarray(original.vertices[0], dtype=np.float64)
    frame = np.asarray(posed.vertices[args.frame], dtype=np.float64)
    frame_index = args.frame % posed.n_frames
    view = widest_side_view(rest)
    scenes = [Scene(view, rest, original.faces), Scene(view, frame, posed.faces)]
    titles = ["input, frame 0 (the rig's rest pose)", f"kinskel pose, frame {frame_index}"]
    lo = np.min([s.lo for s in scenes], axis=0)
    hi = np.max([s.hi for s in scenes], axis=0)
    aspect = float((hi - lo)[1] / (hi - lo)[0])
    width = 5.0
    fig = Figure(figsize=(2 * width, width * aspect + 0.5), dpi=100)
    FigureCanvasAgg(fig)
    for k, (scene, title) in enumerate(zip(scenes, titles)):
        ax = fig.add_axes((0.5 * k, 0.0, 0.5, 1.0 - 0.5 / fig.get_figheight()))
        scene.draw_mesh(ax, (0.90, 0.62, 0.40))
        scene.setup_axes(ax, lo=lo, hi=hi)
        ax.set_title(title, fontsize=12)
    fig.savefig(args.png, dpi=100, facecolor="white", pil_kwargs={"compress_level": 9})
    print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
