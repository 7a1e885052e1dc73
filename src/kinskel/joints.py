"""Joint centres: the point that the rigid motions of the two segments at a motion node share.

A motion node sits on a contour (a motion boundary) between two surface segments that each move almost
rigidly. The contour's barycenter is not the articulation's pivot: on a bent limb the contour is not a
planar cross-section through it. The pivot is the point that both segments' rigid motions carry to the
same place in every frame, a least-squares problem (as motion-capture tools estimate joint centres;
Kirk, O'Brien & Forsyth, CVPR 2005, the paper's ref. [3]):

1. for each of the two segments, the rigid transform (R_t, t_t) from frame 0 to frame t is fitted to
   the segment's vertices that lie away from its ends (the bending zones), by a Kabsch fit batched over
   the frames, refitted once on the vertices that follow it best (trimmed least squares);
2. the centre c (frame-0 coordinates) solves ``(R1_t - R2_t) c = t2_t - t1_t`` stacked over the frames
   in least squares, in the subspace the motion determines; a hinge leaves c free along its axis, where
   it keeps the contour barycenter c0's coordinate;
3. the joint position in frame t is the mean of ``R1_t c + t1_t`` and ``R2_t c + t2_t``.

A centre that lands far from its contour (a segment that is not rigid, a missed articulation inside
it, too little relative motion) is rejected and the node keeps only its barycenter.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rigid_motions", "joint_centre", "refine_joints"]


def rigid_motions(rest: np.ndarray, moving: np.ndarray, weights: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid transforms from ``rest`` (n, 3) to every frame of ``moving`` (T, n, 3).

    Kabsch's method batched over frames: ``moving[t] ~ rest @ R[t].T + trans[t]``.

    Returns
    -------
    R : (T, 3, 3) rotations (det +1)
    trans : (T, 3)
    """
    rest = np.asarray(rest, dtype=np.float64)
    moving = np.asarray(moving, dtype=np.float64)
    w = np.ones(len(rest)) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / max(w.sum(), 1e-300)
    p0 = w @ rest                                     # (3,)
    q0 = np.einsum("n,tnk->tk", w, moving)            # (T, 3)
    P = rest - p0
    Q = moving - q0[:, None]
    H = np.einsum("n,ni,tnj->tij", w, P, Q)           # (T, 3, 3) cross-covariance
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("tij,tjk->tik", U, Vt)))
    d = np.where(d == 0, 1.0, d)
    D = np.ones((len(H), 3))
    D[:, 2] = d
    R = np.einsum("tji,tj,tkj->tik", Vt, D, U)        # V diag(1,1,d) U^T
    trans = q0 - np.einsum("tij,j->ti", R, p0)
    return R, trans


def _robust_motions(rest, moving, keep: float = 0.7):
    """Rigid motions fitted twice: on all points, then on the ``keep`` fraction that fit best."""
    R, trans = rigid_motions(rest, moving)
    if len(rest) < 8 or keep >= 1.0:
        return R, trans
    predicted = np.einsum("tij,nj->tni", R, rest) + trans[:, None]
    residual = np.linalg.norm(predicted - moving, axis=2).mean(axis=0)  # (n,)
    threshold = np.quantile(residual, keep)
    inliers = residual <= threshold
    if inliers.sum() >= 4:
        R, trans = rigid_motions(rest[inliers], moving[:, inliers])
    return R, trans


def joint_centre(R1, t1, R2, t2, c0, regularization: float = 1e-2):
    """The point carried to the same place by both rigid motions, in least squares.

    Minimises ``sum_t ||(R1_t - R2_t) c - (t2_t - t1_t)||^2`` in the directions the motion determines
    (eigenvalues of the normal matrix above the ``regularization`` fraction of the largest) and keeps
    the coordinates of ``c0`` in the others (a hinge's axis): the limit of a Tikhonov term
    ``lambda ||c - c0||^2`` confined to them, without its bias on the determined directions.

    Returns
    -------
    c : (3,) centre in frame-0 coordinates
    positions : (T, 3) its place in every frame (mean of the two segments' images)
    conditioning : float, smallest over largest eigenvalue of the unregularised normal matrix
    """
    A = (R1 - R2).reshape(-1, 3)
    b = (t2 - t1).reshape(-1)
    c0 = np.asarray(c0, dtype=np.float64)
    normal = A.T @ A
    eig, basis = np.linalg.eigh(normal)
    top = max(float(eig[-1]), 1e-300)
    # in the eigenbasis: determined directions are solved exactly, the others (eigenvalue below the
    # ``regularization`` fraction of the largest: a hinge's axis) keep the barycenter's coordinate
    strong = eig > regularization * top
    rhs = basis.T @ (A.T @ b - normal @ c0)
    c = c0 + basis[:, strong] @ (rhs[strong] / eig[strong])
    positions = 0.5 * (np.einsum("tij,j->ti", R1, c) + t1 + np.einsum("tij,j->ti", R2, c) + t2)
    return c, positions, float(eig[0] / top)


def refine_joints(skeleton, segments: np.ndarray, vertices: np.ndarray, f: np.ndarray,
                  margin: float = 1.0, band: float = 3.0, regularization: float = 1e-2,
                  max_shift: float = 1.0, min_points: int = 12) -> int:
    """Fit a joint centre to every motion node of ``skeleton`` and set its ``joint_positions``.

    Parameters
    ----------
    skeleton : Skeleton, modified in place
    segments : (n,) int, skeleton edge of every vertex (:func:`kinskel.skeleton.embed`)
    vertices : (T, n, 3) float
    f : (n,) float
    margin : float
        Vertices closer in f to a segment's end than ``margin`` times the boundary contour's radius are
        in the bending zone and are not used for the fit.
    band : float
        Only vertices within ``margin + band`` radii of the node (in f) are used: the part of the
        segment next to the joint, which a missed articulation farther along does not disturb.
    regularization : float
        See :func:`joint_centre`.
    max_shift : float
        A centre farther than this many contour radii from the barycenter is rejected.
    min_points : int
        Fewest vertices a segment needs for its fit.

    Returns
    -------
    int, the number of motion nodes that received a joint centre
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    segments = np.asarray(segments)
    f = np.asarray(f, dtype=np.float64)
    if vertices.shape[0] < 2:
        return 0
    rest = vertices[0]
    edges = np.asarray(skeleton.edges)
    node_f = np.array([node.f for node in skeleton.nodes])
    fitted = 0
    for node in skeleton.motion_nodes:  # a loop over the few motion nodes
        incident = np.flatnonzero((edges == node.id).any(axis=1))
        if len(incident) != 2:
            continue
        c0 = node.positions[0]
        # radius of the boundary contour: distance from the barycenter to the vertices nearest its level
        near = np.isin(segments, incident)
        if near.sum() < 2 * min_points:
            continue
        df = np.abs(f - node.f)
        close = near & (df <= np.quantile(df[near], min(1.0, 2.0 * min_points / near.sum())))
        radius = float(np.linalg.norm(rest[close] - c0, axis=1).mean())
        if not radius > 0:
            continue
        motions = []
        for edge in incident:
            members = segments == edge
            other = edges[edge, 0] if edges[edge, 1] == node.id else edges[edge, 1]
            # distance in f from this node and from the segment's other end
            d_here = np.abs(f - node.f)
            d_other = np.abs(f - node_f[other]) if skeleton.nodes[other].kind == "motion" else np.inf
            use = members & (d_here >= margin * radius) & (d_here <= (margin + band) * radius) \
                & (d_other >= margin * radius)
            if use.sum() < min_points:  # a short segment: take what is away from this node's zone
                use = members & (d_here >= 0.5 * margin * radius)
            if use.sum() < min_points:
                use = members
            if use.sum() < min_points:
                break
            motions.append(_robust_motions(rest[use], vertices[:, use]))
        if len(motions) != 2:
            continue
        (R1, t1), (R2, t2) = motions
        c, positions, _ = joint_centre(R1, t1, R2, t2, c0, regularization)
        if not np.isfinite(positions).all() or np.linalg.norm(c - c0) > max_shift * radius:
            continue
        node.joint_positions = positions
        fitted += 1
    return fitted
