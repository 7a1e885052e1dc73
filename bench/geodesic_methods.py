"""Evidence for the choice of geodesic method for f: accuracy, smoothness (critical points) and time.

    python bench/geodesic_methods.py

On a unit sphere (exact distance: the great-circle angle) at several resolutions, and on the Horse,
prints for edge-graph Dijkstra and the heat method (potpourri3d): the mean and max relative error, the
number of critical points of the distance from one source (the exact field has one minimum and one
maximum and nothing else: extra ones are artefacts that the Reeb graph must then fold away), and the
median time.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import trimesh

from kinskel.geometry import mesh_edges
from kinskel.geodesic import HeatGeodesics, dijkstra_distances, edge_graph
from kinskel.reeb import critical_points

ROOT = Path(__file__).resolve().parents[1]


def median_time(fn, runs=5):
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return out, float(np.median(times))


def report(name, V, F, source, exact=None):
    edges, _ = mesh_edges(F)
    graph = edge_graph(V, edges)
    d_dij, t_dij = median_time(lambda: dijkstra_distances(graph, source, min_only=True))
    d_heat, t_heat = median_time(lambda: HeatGeodesics(V, F).distances([source]))
    for label, d, t in (("dijkstra", d_dij, t_dij), ("heat", d_heat, t_heat)):
        cp = critical_points(F, d)
        n_crit = len(cp["minima"]) + len(cp["maxima"]) + int(cp["saddle_multiplicity"].sum())
        if exact is not None:
            mask = exact > 0.05
            rel = np.abs(d[mask] - exact[mask]) / exact[mask]
            err = f"{100 * rel.mean():6.2f}% {100 * rel.max():7.2f}%"
        else:
            err = f"{'-':>7} {'-':>8}"
        print(f"{name:<18} {len(V):>7} {label:<9} {err} {n_crit:>9} {t * 1000:>9.1f}")


def main():
    print(f"{'mesh':<18} {'verts':>7} {'method':<9} {'mean err':>7} {'max err':>8} "
          f"{'#critical':>9} {'time ms':>9}")
    for sub in (3, 4, 5):
        sphere = trimesh.creation.icosphere(sub)
        V, F = sphere.vertices, sphere.faces
        source = 0
        exact = np.arccos(np.clip(V @ V[source], -1, 1))
        report(f"sphere (ico {sub})", V, F, source, exact)
    horse = ROOT.parent / "shared" / "data" / "horse-gallop.npz"
    if horse.exists():
        with np.load(horse) as data:
            report("horse (no exact)", data["vertices"][0].astype(float), data["faces"], 0)


if __name__ == "__main__":
    main()
