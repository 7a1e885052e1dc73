"""Edge-length deviation L_d, the measure of non-rigid motion per vertex: how much the lengths of its edges
change over the animation, as their variance over the frames (the default) or as the paper's squared
frame-to-frame changes (Tierny et al. 2008, Eq. 1)."""

from __future__ import annotations

import functools
import sys

import numpy as np
import scipy.sparse as sp

from ._numba import load as load_numba

__all__ = ["edge_lengths", "edge_length_deviation", "frame_changes", "ring_pairs", "MEASURES"]

MEASURES = ("variance", "paper")


def edge_lengths(vertices: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Length of every edge in every frame.

    Parameters
    ----------
    vertices : (T, n, 3) float
    edges : (E, 2) int

    Returns
    -------
    (T, E) float64
    """
    vertices = np.asarray(vertices)
    if vertices.ndim == 2:
        vertices = vertices[None]
    d = vertices[:, edges[:, 0]] - vertices[:, edges[:, 1]]
    return np.sqrt(np.einsum("tek,tek->te", d, d, dtype=np.float64))


#: Edge lengths per block of frames (at most 4M float64, 32 MB a temporary, and 64 frames): memory stays
#: bounded by one block, whatever the frame count, and a memory-mapped sequence is read a block at a time.
BLOCK_LENGTHS = 1 << 22
BLOCK_FRAMES = 64
#: The variance's blocks (its sums do not depend on them, unlike Eq. 1's sums over each block): 128k
#: lengths, 1 MB a temporary, stay in cache and in the allocator's reused memory, where a block of 10 MB
#: temporaries is new memory each time (a fresh process paid 0.1-0.4 s of page faults on the Horse).
CACHE_LENGTHS = 1 << 17
#: Edge-frames (E T) above which the pass is compiled (numba): numpy's gathers of both ends of every
#: edge cost about 10 times the compiled loop's, which keeps one frame in cache, and above this size
#: that outweighs numba's 0.5 s to import and load. Both give the same sums to the last bit.
COMPILED_ABOVE = 20_000_000


def _length_blocks(vertices: np.ndarray, edges: np.ndarray, lengths: int = BLOCK_LENGTHS):
    """Yield the (b, E) float64 lengths of the edges in consecutive blocks of b frames of ``vertices``
    (T, n, 3), in float64 whatever the frames' precision (float32 frames are not copied whole); a block
    holds at most ``lengths`` lengths (at least one frame) and :data:`BLOCK_FRAMES` frames.

    Per coordinate, the frames' (b, n) values are gathered at both ends of every edge along rows: a
    row of one coordinate of one frame stays in cache while its edges read it, and the lengths come
    out frame-major, with no transposed copy. The sums are those of ``((0 + dx^2) + dy^2) + dz^2``."""
    block = max(1, min(lengths // max(len(edges), 1), BLOCK_FRAMES))
    first, second = np.ascontiguousarray(edges[:, 0]), np.ascontiguousarray(edges[:, 1])
    for start in range(0, vertices.shape[0], block):  # a loop over blocks of frames
        frames = np.asarray(vertices[start:start + block])
        squared = None
        for k in range(3):  # per coordinate: no (b, E, 3) temporary
            values = np.ascontiguousarray(frames[:, :, k], dtype=np.float64)
            d = np.take(values, first, axis=1)
            d -= np.take(values, second, axis=1)
            d *= d
            if squared is None:
                squared = d
            else:
                squared += d
        yield np.sqrt(squared, out=squared)


#: Edges per block of the compiled pass, whose blocks run in parallel (each edge's sums are its own, so
#: they do not depend on the blocks; the changes' sums over the edges add the blocks' in order).
EDGE_BLOCK = 4096


@functools.lru_cache(maxsize=None)
def _compiled_statistics():
    """:func:`_length_statistics` as one compiled loop, frame-major within blocks of edges run in parallel
    (numba, imported when first used)."""
    numba = load_numba()

    @numba.njit(cache=True, nogil=True, parallel=True)
    def statistics(vertices, edges, paper, changes):  # pragma: no cover - compiled
        n_frames, n_edges = vertices.shape[0], edges.shape[0]
        mean, total, previous = np.zeros(n_edges), np.zeros(n_edges), np.zeros(n_edges)
        blocks = (n_edges + EDGE_BLOCK - 1) // EDGE_BLOCK
        partial = np.zeros((blocks, n_frames))
        for b in numba.prange(blocks):
            block_steps = partial[b]
            for t in range(n_frames):  # frame-major: one frame's vertices of the block stay in cache
                frame = vertices[t]
                for e in range(b * EDGE_BLOCK, min(n_edges, (b + 1) * EDGE_BLOCK)):
                    a, c = edges[e, 0], edges[e, 1]
                    dx = np.float64(frame[a, 0]) - frame[c, 0]
                    dy = np.float64(frame[a, 1]) - frame[c, 1]
                    dz = np.float64(frame[a, 2]) - frame[c, 2]
                    length = np.sqrt(dx * dx + dy * dy + dz * dz)
                    if paper:
                        if t > 0:
                            total[e] += (length - previous[e]) ** 2
                    else:
                        delta = length - mean[e]
                        mean[e] += delta / (t + 1)
                        total[e] += delta * (length - mean[e])
                    if changes and t > 0:
                        block_steps[t] += (length - previous[e]) ** 2
                    previous[e] = length
        steps = np.zeros(n_frames)
        for b in range(blocks):
            steps += partial[b]
        return total, steps

    return statistics


def _compiled(size: int, measure: str) -> bool:
    """Whether :func:`_length_statistics` takes the compiled pass for ``size`` edge-frames: above
    :data:`COMPILED_ABOVE`, or, but for the paper's measure, whenever numba is imported already (the rig
    imports it; then the pass costs no import, and samba's 5 M edge-frames take about half of numpy's
    time on one thread). The variance's sums are the same to the last bit either way (the paper's are
    not: numpy adds a block's squared steps in SIMD lanes, so its threshold stays as it was), the
    changes' sums over the edges to about 1e-15."""
    return size > COMPILED_ABOVE or (measure != "paper" and "numba" in sys.modules)


def _length_statistics(vertices: np.ndarray, edges: np.ndarray, measure: str, changes: bool = False):
    """One pass over blocks of frames: (E,) the inner sum of ``measure`` for every edge, and with
    ``changes`` the (T,) sum over the edges of the squared length changes into each frame (0 first).

    The variance is Welford's running mean and sum of squares (stable for long sequences), frame by frame
    within each block: each step is one vector operation over the edges, and the sums are those of a
    compiled loop to the last bit (:func:`_compiled_statistics`, which large inputs use)."""
    if _compiled(vertices.shape[0] * len(edges), measure):
        total, steps = _compiled_statistics()(np.ascontiguousarray(vertices), edges, measure == "paper",
                                              changes)
        return total, (steps if changes else None)
    t, mean, total = 0, np.zeros(len(edges)), np.zeros(len(edges))
    previous, step_sums = None, []
    for lengths in _length_blocks(vertices, edges, BLOCK_LENGTHS if measure == "paper" else CACHE_LENGTHS):
        if measure == "paper" or (changes and previous is not None):
            steps = np.diff(lengths, axis=0, prepend=lengths[:1] if previous is None else previous[None])
            previous = lengths[-1]
            if changes:
                step_sums.append(_row_squares(steps))
            if measure == "paper":
                total += np.einsum("te,te->e", steps, steps)
        elif changes:  # the first block: no step into its first frame, and no copy of it to prepend one
            steps = lengths[1:] - lengths[:-1]
            previous = lengths[-1]
            step_sums += [np.zeros(1), _row_squares(steps)]
        if measure == "variance":
            for length in lengths:  # per frame, vectorised over the edges
                t += 1
                delta = length - mean
                mean += delta / t
                total += delta * (length - mean)
    return total, (np.concatenate(step_sums) if changes else None)


def _row_squares(steps: np.ndarray) -> np.ndarray:
    """(b,) the sum of squares of each row of ``steps`` (b, E), row by row: a row's sum is then the same
    whatever block of frames holds it (numpy's buffered reductions over a 2-D block are not)."""
    return np.array([np.einsum("e,e->", row, row) for row in steps])  # a loop over a block's frames


def edge_length_deviation(vertices: np.ndarray, edges: np.ndarray,
                          n_vertices: int | None = None, measure: str = "variance",
                          changes: bool = False) -> tuple[np.ndarray, ...]:
    """Quadratic edge-length deviation L_d of every vertex: the mean over its edges of each edge's measure.

    With the paper's measure (Eq. 1), L_d(v) = sum over frames t and neighbours u of v of
    (|p_t(v) p_t(u)| - |p_{t+1}(v) p_{t+1}(u)|)^2 / |N(v)|, the sum of frame-to-frame squared changes of
    the lengths of v's edges, averaged over them. Either measure is zero for any rigid motion and largest
    where the surface stretches: at the articulations.
    Cost O(n T) in one pass over blocks of frames (numpy), with no (T, E) temporary: numba would take a
    new process 0.5 s to import and load, twice the Horse's whole extraction.

    Parameters
    ----------
    vertices : (T, n, 3) float
    edges : (E, 2) int, unique undirected edges
    n_vertices : int, optional (default ``vertices.shape[1]``)
    measure : {"variance", "paper"}
        ``"paper"``: Eq. 1, squared changes between consecutive frames. ``"variance"`` (default, as
        :class:`kinskel.ExtractParams`): squared
        departures of each edge's length from its mean over the sequence, sum_t (l_t - mean l)^2, also
        zero for rigid motion and largest at the articulations. Per-vertex noise of deviation s adds
        about 4 s^2 per frame to Eq. 1 and 2 s^2 to the variance, but Eq. 1 sees a smooth motion only through its small
        frame-to-frame steps (a signal of order A^2 / T for a length that swings by A over T frames)
        where the variance sees its whole swing (order A^2 T): on noisy captures it keeps the
        articulations far above the noise (``bench/accuracy.py``).
    changes : bool
        Also return :func:`frame_changes` of ``edges``, from the same pass over the frames.

    Returns
    -------
    vertex_deviation : (n,) float64, L_d per vertex (units: length squared); 0 for a single frame
    edge_deviation : (E,) float64, the inner sum of the measure for each edge
    changes : (T - 1,) float64, with ``changes`` only

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [2, 0, 0]]], float)
    >>> edge_length_deviation(V, np.array([[0, 1]]), measure="paper")[0]
    array([1., 1.])
    >>> edge_length_deviation(V, np.array([[0, 1]]))[0]
    array([0.5, 0.5])
    """
    vertices = np.asarray(vertices)
    n = vertices.shape[-2] if n_vertices is None else n_vertices
    if vertices.ndim == 2:
        vertices = vertices[None]
    if measure not in MEASURES:
        raise ValueError(f"measure must be one of {MEASURES}, not {measure!r}")
    edges = np.asarray(edges, dtype=np.int64)
    edge_dev, steps = _length_statistics(vertices, edges, measure, changes)
    ends = edges.ravel()
    total = np.bincount(ends, weights=np.repeat(edge_dev, 2), minlength=n)
    degree = np.bincount(ends, minlength=n)
    vertex_dev = np.divide(total, degree, out=np.zeros(n), where=degree > 0)
    if changes:
        return vertex_dev, edge_dev, _rms_changes(steps, len(edges))
    return vertex_dev, edge_dev


def frame_changes(vertices: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(T - 1,) RMS change of the edge lengths from each frame to the next: zero for a step that moves
    the mesh rigidly (or not at all). One pass over blocks of frames, no (T, E) array."""
    vertices = np.asarray(vertices)
    if vertices.ndim == 2 or len(edges) == 0:
        return np.zeros(max(vertices.shape[0] - 1, 0) if vertices.ndim == 3 else 0)
    edges = np.asarray(edges, dtype=np.int64)
    return _rms_changes(_length_statistics(vertices, edges, "", changes=True)[1], len(edges))


def _rms_changes(step_sums: np.ndarray, n_edges: int) -> np.ndarray:
    return np.sqrt(step_sums[1:] / max(n_edges, 1))


def ring_pairs(edges: np.ndarray, n_vertices: int, rings: int = 2) -> np.ndarray:
    """Every pair of vertices at most ``rings`` edges apart, once each: (P, 2) int64, sorted.

    Their distances are as rigid-invariant as the edges' lengths, but span ``rings`` edges: a joint's
    strain changes them ``rings`` times as much, and its square ``rings**2`` times, while per-vertex noise
    changes any distance by the same amount. ``rings=1`` gives the edges themselves.
    """
    edges = np.asarray(edges, dtype=np.int64)
    if rings <= 1 or len(edges) == 0:
        pairs = np.sort(edges, axis=1)
        return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    adjacency = sp.coo_matrix((np.ones(2 * len(edges), dtype=np.float32),
                               (edges.ravel(), edges[:, ::-1].ravel())), shape=(n_vertices, n_vertices)).tocsr()
    reach = adjacency.copy()
    frontier = adjacency
    for _ in range(rings - 1):  # a loop over the (few) rings
        frontier = frontier @ adjacency
        frontier.data[:] = 1.0
        reach = reach + frontier
    pairs = sp.triu(reach, k=1).tocoo()
    order = np.lexsort((pairs.col, pairs.row))
    return np.stack([pairs.row[order], pairs.col[order]], axis=1).astype(np.int64)
