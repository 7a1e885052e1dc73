"""The mesh-animation model: one triangle mesh whose vertex positions change over T frames.

An :class:`Animation` holds ``vertices`` (T, n, 3) and ``faces`` (m, 3); its topology (edges, the faces of
each edge, boundary edges) is computed once, on first use, and cached.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import InputError
from .surface import Surface

__all__ = ["Animation", "as_animation", "validate", "check_coordinates", "LARGEST_COORDINATE"]


@dataclass(eq=False)
class Animation:
    """A triangle mesh with constant connectivity and T frames of vertex positions.

    Parameters
    ----------
    vertices : (T, n, 3) float
        Vertex positions, one row of n vertices per frame.
    faces : (m, 3) int
        Triangles, 0-based indices into the n vertices, the same for every frame.
    source : str
        Where the animation came from (a file name), used in error messages and provenance.
    times : (T,) float, optional
        Time of every frame in seconds, when the source had a clock.
    """

    vertices: np.ndarray
    faces: np.ndarray
    source: str = "<arrays>"
    times: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.vertices, self.faces = validate(self.vertices, self.faces, self.source)
        if self.times is not None:
            self.times = np.asarray(self.times, dtype=np.float64).reshape(-1)
            if len(self.times) != self.n_frames:
                raise InputError(
                    f"{self.source}: {len(self.times)} frame times for {self.n_frames} frames")

    @property
    def n_frames(self) -> int:
        return self.vertices.shape[0]

    @property
    def n_vertices(self) -> int:
        return self.vertices.shape[1]

    @property
    def n_faces(self) -> int:
        return self.faces.shape[0]

    @property
    def rest(self) -> np.ndarray:
        """(n, 3) float64 positions of frame 0, on which the topology of f is computed."""
        return self.vertices[0].astype(np.float64)

    @cached_property
    def surface(self) -> Surface:
        """The mesh as read, as a :class:`~kinskel.surface.Surface` (before any repair): its topology
        is computed there, once, on first use."""
        return Surface(self.faces, self.vertices)

    @property
    def edges(self) -> np.ndarray:
        """(E, 2) int64 unique undirected edges, rows sorted."""
        return self.surface.edges

    @property
    def face_edges(self) -> np.ndarray:
        """(m, 3) int64 edge index of each face side (corner k to corner k+1)."""
        return self.surface.face_edges

    @property
    def edge_face_count(self) -> np.ndarray:
        """(E,) number of faces on each edge: 1 on a boundary, 2 inside, more where non-manifold."""
        return self.surface.edge_face_count

    @property
    def boundary_edges(self) -> np.ndarray:
        """(B, 2) the edges that belong to a single face."""
        return self.surface.boundary_edges

    @property
    def bbox_diagonal(self) -> float:
        """Diagonal of frame 0's bounding box."""
        rest = self.rest
        return float(np.linalg.norm(rest.max(0) - rest.min(0)))

    def summary(self) -> dict:
        """A small JSON-friendly description of the input (for provenance)."""
        return {
            "source": self.source,
            "frames": int(self.n_frames),
            "vertices": int(self.n_vertices),
            "faces": int(self.n_faces),
            "boundary_edges": int(len(self.boundary_edges)),
        }


def validate(vertices, faces, source: str = "<arrays>") -> tuple[np.ndarray, np.ndarray]:
    """Check and normalise the arrays of an animation; raise :class:`InputError` naming what is wrong.

    Returns ``vertices`` as a float (T, n, 3) array (a single (n, 3) frame becomes T = 1; float16 is
    promoted to float32, integers to float64; float32 and float64 arrays are kept, not copied, so a
    memory-mapped cache stays mapped) and ``faces`` as int64 (m, 3).

    Raises :class:`InputError` naming the first frame and vertex whose coordinate is NaN, infinite or
    beyond :data:`LARGEST_COORDINATE`, the first face whose index is out of range, or a mesh whose
    vertices are all at one point.
    """
    try:
        vertices = np.asarray(vertices)
        faces = np.asarray(faces)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{source}: vertices or faces are not numeric arrays ({exc})") from None
    if vertices.ndim == 2:
        vertices = vertices[None]
    if vertices.ndim != 3 or vertices.shape[2] != 3:
        raise InputError(f"{source}: vertices must have shape (T, n, 3), got {vertices.shape}")
    if not np.issubdtype(vertices.dtype, np.number) or np.iscomplexobj(vertices):
        raise InputError(f"{source}: vertices must be real numbers, got dtype {vertices.dtype}")
    if vertices.dtype.kind == "f" and vertices.dtype.itemsize in (4, 8):
        if not vertices.dtype.isnative:  # a big-endian file: one native copy, in the same precision
            vertices = vertices.astype(vertices.dtype.newbyteorder("="))
    elif vertices.dtype == np.float16:
        vertices = vertices.astype(np.float32)
    else:  # integers, long double
        vertices = vertices.astype(np.float64)
    T, n, _ = vertices.shape
    if T == 0 or n == 0:
        raise InputError(f"{source}: no vertices ({T} frames of {n} vertices)")
    check_coordinates(vertices, source)
    if faces.size == 0:
        raise InputError(f"{source}: the mesh has no faces")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise InputError(f"{source}: faces must have shape (m, 3) (triangles), got {faces.shape}")
    if not np.issubdtype(faces.dtype, np.integer):
        if np.issubdtype(faces.dtype, np.floating) and np.all(np.mod(faces, 1) == 0):
            faces = faces.astype(np.int64)
        else:
            raise InputError(f"{source}: face indices must be integers, got dtype {faces.dtype}")
    faces = faces.astype(np.int64, copy=False)
    bad = (faces < 0) | (faces >= n)
    if bad.any():
        face, corner = np.argwhere(bad)[0]
        raise InputError(f"{source}: face {face} refers to vertex {faces[face, corner]}, "
                         f"out of range for {n} vertices")
    extent = vertices[0].max(axis=0) - vertices[0].min(axis=0)
    if not np.any(extent > 0):
        raise InputError(f"{source}: all {n} vertices of frame 0 are at one point {vertices[0, 0].tolist()}: "
                         "the mesh has no extent")
    return vertices, faces


LARGEST_COORDINATE = 1e30
"""Coordinates must be finite and at most this in magnitude: the stages square lengths (areas, the heat
method's time step) and multiply those, which must stay far from float64's overflow."""


def check_coordinates(vertices: np.ndarray, source: str = "<arrays>", first_frame: int = 0,
                      chunk: int = 1 << 18) -> None:
    """Raise :class:`InputError` naming the first frame and vertex of ``vertices`` (T, n, 3) with a NaN,
    infinite or too large (beyond :data:`LARGEST_COORDINATE`) coordinate; frames are numbered from
    ``first_frame``.

    Checked a block of frames at a time, so that a long animation needs no (T, n, 3) temporary.
    """
    per_block = max(1, chunk // max(vertices.shape[1] * 3, 1))
    for begin in range(0, len(vertices), per_block):  # a few blocks, each one vectorised check
        block = vertices[begin:begin + per_block]
        ok = np.abs(block) <= LARGEST_COORDINATE  # False for NaN too
        if ok.all():
            continue
        frame, vertex = (int(k) for k in np.argwhere(~ok.all(axis=2))[0])
        value = block[frame, vertex]
        where = f"{source}: frame {first_frame + begin + frame}, vertex {vertex}"
        if not np.isfinite(value).all():
            raise InputError(f"{where} has a NaN or infinite coordinate {value.tolist()}")
        raise InputError(f"{where} has a coordinate beyond {LARGEST_COORDINATE:g} {value.tolist()} "
                         "(too large to compute lengths and areas with)")


def as_animation(vertices, faces=None, source: str = "<arrays>") -> Animation:
    """An :class:`Animation` from arrays, or the argument itself when it already is one."""
    if isinstance(vertices, Animation):
        return vertices
    if faces is None:
        raise InputError(f"{source}: faces are required with a vertex array")
    return Animation(vertices, faces, source=source)
