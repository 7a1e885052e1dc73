"""Small generated meshes for the tests: tori, a double torus, a star, a bending tube."""

from __future__ import annotations

import numpy as np


def torus(R=2.0, r=0.7, nu=60, nv=30):
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, nu, endpoint=False),
                       np.linspace(0, 2 * np.pi, nv, endpoint=False), indexing="ij")
    V = np.stack([(R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u), r * np.sin(v)],
                 -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return V, F


def implicit_mesh(field, lo, hi, spacing):
    """Marching cubes of field(points) = 0 (inside negative) on a grid."""
    from skimage.measure import marching_cubes

    axes = [np.arange(lo[k], hi[k] + spacing, spacing) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    values = field(grid.reshape(-1, 3)).reshape(grid.shape[:3])
    V, F, _, _ = marching_cubes(values, 0.0, spacing=(spacing,) * 3)
    return V + np.asarray(lo), F.astype(np.int64)


def double_torus(spacing=0.06):
    """A genus-2 surface: two tori side by side, fused."""
    def torus_field(p, cx):
        q = p - np.array([cx, 0, 0])
        return (np.hypot(q[:, 0], q[:, 1]) - 1.0) ** 2 + q[:, 2] ** 2 - 0.35 ** 2

    def field(p):
        a, b = torus_field(p, -1.1), torus_field(p, 1.1)
        k = 0.2
        h = np.clip(0.5 + 0.5 * (b - a) / k, 0, 1)
        return b * (1 - h) + a * h - k * h * (1 - h)  # smooth union
    return implicit_mesh(field, (-2.6, -1.5, -0.7), (2.6, 1.5, 0.7), spacing)


def star(n_tips=6, seed=0, subdivisions=5):
    """A sphere with ``n_tips`` spikes; returns vertices, faces, and the tip directions."""
    import trimesh

    rng = np.random.default_rng(seed)
    sphere = trimesh.creation.icosphere(subdivisions)
    V = sphere.vertices.copy()
    dirs = rng.normal(size=(n_tips, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    # Keep directions well apart.
    while (dirs @ dirs.T - np.eye(n_tips)).max() > 0.5:
        dirs = rng.normal(size=(n_tips, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    cos = V @ dirs.T
    bump = np.clip((cos - 0.94) / 0.06, 0, 1) ** 1.5  # thin spikes, like fingers
    V *= (1 + 1.5 * bump.max(axis=1))[:, None]
    return V, sphere.faces, dirs


def bending_tube(n_frames=6, angle=60.0, length=4.0, radius=0.4, nu=32, nz=80):
    """An open tube along z, bent at z = 0 by up to ``angle`` degrees (the upper half rotates rigidly
    about the x axis through the origin, with a short smooth blend)."""
    u, z = np.meshgrid(np.linspace(0, 2 * np.pi, nu, endpoint=False),
                       np.linspace(-length / 2, length / 2, nz), indexing="ij")
    V0 = np.stack([radius * np.cos(u), radius * np.sin(u), z], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nz - 1), indexing="ij")
    a, b = i * nz + j, ((i + 1) % nu) * nz + j
    c, d = ((i + 1) % nu) * nz + j + 1, i * nz + j + 1
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    frames = []
    for t in range(n_frames):
        theta = np.radians(angle) * t / max(n_frames - 1, 1)
        w = np.clip((V0[:, 2] + 0.2) / 0.4, 0, 1)[:, None]  # 0 below the joint, 1 above
        c_, s_ = np.cos(theta), np.sin(theta)
        rot = np.array([[1, 0, 0], [0, c_, -s_], [0, s_, c_]])
        frames.append((1 - w) * V0 + w * (V0 @ rot.T))
    return np.stack(frames), F


def random_rigid(seed=0):
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    return Rotation.random(random_state=seed).as_matrix(), rng.normal(size=3)


def bent_tube_reeb():
    """A bending tube as a Surface, f the height above its lower rim, the Reeb graph of f with contours
    every half edge length, and the contours' mean L_d: (vertices, surface, f, reeb, contour_deviation)."""
    from kinskel.deviation import edge_length_deviation
    from kinskel.reeb import reeb_graph
    from kinskel.surface import Surface

    V, F = bending_tube(n_frames=8, angle=70.0)
    surface = Surface(F, V)
    f = V[0, :, 2] - V[0, :, 2].min()
    reeb = reeb_graph(surface, f, spacing=0.5 * surface.mean_edge_length)
    deviation, _ = edge_length_deviation(V, surface.edges)
    return V, surface, f, reeb, reeb.contours.mean(surface.rest, deviation)
