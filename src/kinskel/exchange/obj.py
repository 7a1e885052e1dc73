"""Wavefront OBJ: a fast vectorised reader of one mesh, and writers (plain, and one group per segment).

Only ``v`` and ``f`` records matter for an animation frame: texture and normal indices
(``f 1/1/1 2/2/2 3/3/3``) are dropped, polygons are split into fans, negative (relative) indices are
resolved, and ``#`` comments are ignored.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..animation import Animation
from ..errors import FormatError, InputError
from ._meshout import export_obj as export_mesh, export_segmented_obj
from ._text import fan_triangulate, parse_numbers, ragged_rows, split_lines

__all__ = ["load", "read_mesh", "parse", "export", "export_mesh", "export_segmented_obj", "READERS"]


def read_bytes(path) -> bytes:
    """The bytes of ``path``, or :class:`InputError` when it cannot be read."""
    path = Path(path)
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot be read ({exc.strerror or exc})") from None


def parse(buffer: bytes, source: str = "<obj>") -> tuple[np.ndarray, np.ndarray]:
    """The vertices and triangles of OBJ text.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64, 0-based
    """
    lines = split_lines(buffer)
    if b"#" in buffer:
        lines.blank_from(ord("#"))
    is_v = lines.keyword(b"v")
    is_f = lines.keyword(b"f")
    if not is_v.any():
        raise FormatError(f"{source}: no vertices ('v' lines) in this OBJ file")
    if not is_f.any():
        raise FormatError(f"{source}: no faces ('f' lines) in this OBJ file")
    tokens = lines.token_counts()
    lines.blank_keywords(is_v | is_f, 1)
    vertices = _parse_vertices(lines, is_v, tokens[is_v] - 1, source)
    faces = _parse_faces(lines, is_v, is_f, tokens[is_f] - 1, len(vertices), source)
    return vertices, faces


def _parse_vertices(lines, is_v, counts, source) -> np.ndarray:
    short = counts < 3
    if short.any():
        line = np.flatnonzero(is_v)[np.argmax(short)]
        raise FormatError(f"{source}: line {line + 1}: a vertex with {counts[np.argmax(short)]} "
                          "coordinates (need 3)")
    flat = parse_numbers(lines.select(is_v), np.float64, int(counts.sum()), f"{source}: vertex lines")
    if np.all(counts == 3):
        return flat.reshape(-1, 3)
    offsets, _ = ragged_rows(counts)  # 'v x y z w' or 'v x y z r g b': keep x y z
    return flat[offsets[:, None] + np.arange(3)]


def _parse_faces(lines, is_v, is_f, counts, n_vertices, source) -> np.ndarray:
    face_lines = np.flatnonzero(is_f)
    short = counts < 3
    if short.any():
        line = face_lines[np.argmax(short)]
        raise FormatError(f"{source}: line {line + 1}: a face with {counts[np.argmax(short)]} corners")
    text = lines.select(is_f)
    slash = text == ord("/")
    if slash.any():
        # keep the vertex index of each 'v/vt/vn' corner: blank from a '/' to the next blank
        index = np.arange(len(text))
        blank = (text == 32) | (text == 9) | (text == 10) | (text == 13)
        last_slash = np.maximum.accumulate(np.where(slash, index, -1))
        last_blank = np.maximum.accumulate(np.where(blank, index, -1))
        text[last_slash > last_blank] = 32
    flat = parse_numbers(text, np.int64, int(counts.sum()), f"{source}: face lines")
    if (flat <= 0).any():
        zero = flat == 0
        if zero.any():
            line = np.repeat(face_lines, counts)[np.argmax(zero)]
            raise FormatError(f"{source}: line {line + 1}: a face refers to vertex 0 (OBJ counts from 1)")
        # negative indices count back from the last vertex defined before the face
        defined = np.cumsum(is_v)[face_lines]
        flat = np.where(flat > 0, flat - 1, np.repeat(defined, counts) + flat)
    else:
        flat = flat - 1
    bad = (flat < 0) | (flat >= n_vertices)
    if bad.any():
        k = np.argmax(bad)
        line = np.repeat(face_lines, counts)[k]
        raise FormatError(f"{source}: line {line + 1}: a face refers to a vertex that does not exist "
                          f"(vertex {int(flat[k]) + 1} of {n_vertices}, counting from 1)")
    offsets, _ = ragged_rows(counts)
    return fan_triangulate(flat, offsets, counts)


def read_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """The vertices (n, 3) float64 and triangles (m, 3) int64 of an OBJ file."""
    return parse(read_bytes(path), str(path))


def load(path, **_options) -> Animation:
    """A one-frame :class:`Animation` from an OBJ file (a folder or pattern of frames: see ``frames``)."""
    vertices, faces = read_mesh(path)
    return Animation(vertices, faces, source=str(path))


def export(animation: Animation, path, frame: int = 0) -> None:
    """Write one frame of ``animation`` as OBJ (all frames: :func:`kinskel.exchange.frames.export`)."""
    export_mesh(path, animation.vertices[frame], animation.faces)


READERS = {".obj": load}
"""The file extensions this module reads."""
