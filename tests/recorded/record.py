"""Record the skeletons that ``tests/test_recorded.py`` compares against.

Run from the project root after a change that is *meant* to change skeletons (and say so in the commit):

    python tests/recorded/record.py            # rewrites tests/recorded/skeletons.npz

A behaviour-preserving change (a refactor) must leave every recorded case as it is.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
SHARED_DATA = HERE.parents[2] / "shared" / "data"
OUT = HERE / "skeletons.npz"

#: generated cases: (name, generate() keywords)
SYNTH = [
    ("hand", dict(shape="hand", faces=5000, frames=10, seed=3)),
    ("humanoid", dict(shape="humanoid", faces=5000, frames=10, seed=4)),
    ("quadruped", dict(shape="quadruped", faces=8000, frames=10, seed=5, noise=0.001)),
    ("snake", dict(shape="snake", faces=5000, frames=10, seed=6)),
    ("ring", dict(shape="ring", faces=5000, frames=10, seed=7)),
]
#: real sets of ../shared/data (the file name without .npz)
SHARED = ["horse-gallop", "cat-poses", "elephant-gallop", "cheburashka-poses-2", "cylinder-poses-1",
          "cesiumman-walk", "samba", "crane"]


def repaired_case():
    """Two creatures as two pieces, one vertex duplicated (a seam), one face repeated and a speck: the
    repair, piece and renumbering paths."""
    from kinskel import synth

    a = synth.generate("snake", faces=3000, frames=6, seed=1)
    b = synth.generate("hand", faces=3000, frames=6, seed=2)
    shift = np.array([3.0 * np.ptp(a.vertices[0], axis=0).max(), 0, 0])
    V = np.concatenate([a.vertices, b.vertices + shift], axis=1)
    F = np.concatenate([a.faces, b.faces + a.vertices.shape[1]])
    # a seam: the first face's first vertex gets a copy
    V = np.concatenate([V, V[:, F[0, :1]]], axis=1)
    F = F.copy()
    F[0, 0] = V.shape[1] - 1
    F = np.concatenate([F, F[1:2]])  # a duplicate face
    speck = V[:, F[5]] + np.array([0, 0, 5.0])  # a tiny lone triangle, left out
    F = np.concatenate([F, V.shape[1] + np.arange(3)[None]])
    V = np.concatenate([V, speck], axis=1)
    return V.astype(np.float64), F


def cases():
    """(name, vertices, faces) for every recorded case whose input is available."""
    from kinskel import synth

    for name, kwargs in SYNTH:
        anim = synth.generate(**kwargs)
        yield name, anim.vertices, anim.faces
    V, F = repaired_case()
    yield "repaired", V, F
    for name in SHARED:
        path = SHARED_DATA / f"{name}.npz"
        if path.exists():
            with np.load(path) as data:
                yield name, data["vertices"], data["faces"]


def summarise(result) -> dict:
    """The arrays that define a result's skeleton."""
    sk = result.skeleton
    positions = sk.positions
    joints = np.full_like(positions, np.nan)
    for node in sk.nodes:
        if node.joint_positions is not None:
            joints[:, node.id] = node.joint_positions
    return {"kinds": np.array([n.kind for n in sk.nodes]),
            "pieces": sk.pieces,
            "edges": np.asarray(sk.edges, dtype=np.int64),
            "positions": positions,
            "joint_positions": joints,
            "segments": np.asarray(result.segments, dtype=np.int32),
            "feature_points": np.asarray(result.feature_points, dtype=np.int64)}


def extract_case(vertices, faces):
    import kinskel

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return kinskel.extract(vertices, faces)


def main() -> int:
    store = {}
    for name, V, F in cases():
        for key, value in summarise(extract_case(V, F)).items():
            store[f"{name}/{key}"] = value
        diag = float(np.linalg.norm(np.ptp(np.asarray(V[0], dtype=np.float64), axis=0)))
        store[f"{name}/diagonal"] = np.array(diag)
        print(f"{name}: {len(store[f'{name}/kinds'])} nodes")
    np.savez_compressed(OUT, **store)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
