"""Vectorised parsing of line-oriented text meshes (OBJ, ASCII PLY, OFF, ASCII STL).

The text is held as one ``uint8`` array; lines, their first words and their token counts are found with
array operations, and the numbers of many lines are parsed in one call to :func:`numpy.fromstring`, so no
Python loop runs over vertices or faces.
"""

from __future__ import annotations

import numpy as np

from ..errors import FormatError

_SPACE = ord(" ")
_NEWLINE = ord("\n")
# Bytes that separate tokens: space, tab, CR, LF, vertical tab, form feed.
_WHITESPACE = np.zeros(256, dtype=bool)
_WHITESPACE[[9, 10, 11, 12, 13, 32]] = True


class Lines:
    """The lines of a text buffer.

    Attributes
    ----------
    data : (N,) uint8
        The bytes (a private, writable copy that parsers may blank out).
    start, end : (L,) int64
        Byte range ``[start, end)`` of every line, newline excluded.
    first : (L,) int64
        Index of the first non-blank byte of every line (``end`` when the line is blank).
    """

    def __init__(self, data: np.ndarray):
        self.data = data
        newlines = np.flatnonzero(data == _NEWLINE)
        self.start = np.concatenate([[0], newlines + 1]).astype(np.int64)
        self.end = np.concatenate([newlines, [len(data)]]).astype(np.int64)
        self.first = self._first_nonblank()
        self._starts = None  # byte index of every token start, found on first use

    def __len__(self) -> int:
        return len(self.start)

    def _first_nonblank(self) -> np.ndarray:
        data, start, end = self.data, self.start, self.end
        first = start.copy()
        inside = start < end
        indented = np.zeros(len(start), dtype=bool)
        indented[inside] = _WHITESPACE[data[start[inside]]]
        first[~inside] = end[~inside]
        if indented.any():
            nonblank = np.append(np.flatnonzero(~_WHITESPACE[data]), len(data))
            found = nonblank[np.searchsorted(nonblank, start[indented])]
            first[indented] = np.minimum(found, end[indented])
        return first

    def first_byte(self, offset: int = 0) -> np.ndarray:
        """(L,) uint8 the byte at ``first + offset`` of every line, 0 past the line's end."""
        pos = self.first + offset
        inside = pos < self.end
        out = np.zeros(len(pos), dtype=np.uint8)
        out[inside] = self.data[pos[inside]]
        return out

    def keyword(self, word: bytes) -> np.ndarray:
        """(L,) bool lines whose first token is exactly ``word``."""
        match = np.ones(len(self), dtype=bool)
        for k, byte in enumerate(word):  # loop over the letters of a keyword, not over lines
            match &= self.first_byte(k) == byte
        after = self.first + len(word)
        ends_word = np.ones(len(self), dtype=bool)
        inside = after < self.end
        ends_word[inside] = _WHITESPACE[self.data[after[inside]]]
        return match & ends_word

    def token_counts(self, lines: np.ndarray | None = None) -> np.ndarray:
        """Number of whitespace-separated tokens on every line (or on the chosen lines, a bool mask)."""
        token_starts = self._token_starts()
        begin, stop = (self.start, self.end) if lines is None else (self.start[lines], self.end[lines])
        return np.searchsorted(token_starts, stop) - np.searchsorted(token_starts, begin)

    def _token_starts(self) -> np.ndarray:
        if self._starts is None:
            blank = _WHITESPACE[self.data]
            starts = ~blank
            starts[1:] &= blank[:-1]
            self._starts = np.flatnonzero(starts)
        return self._starts

    def blank_from(self, byte: int) -> None:
        """Blank out every ``byte`` and the rest of its line (comments)."""
        data = self.data
        index = np.arange(len(data))
        last_mark = np.maximum.accumulate(np.where(data == byte, index, -1))
        last_newline = np.maximum.accumulate(np.where(data == _NEWLINE, index, -1))
        data[last_mark > last_newline] = _SPACE
        self.first = self._first_nonblank()
        self._starts = None

    def blank_keywords(self, lines: np.ndarray, length: int) -> None:
        """Blank the first ``length`` bytes (the keyword) of the chosen lines."""
        first = self.first[lines]
        for k in range(length):
            self.data[first + k] = _SPACE
        self._starts = None

    def select(self, lines: np.ndarray) -> np.ndarray:
        """The bytes of the chosen lines (a bool mask over lines), newlines kept as separators.

        A view of the buffer when the lines are consecutive (as the records of a mesh file usually are),
        else a copy.
        """
        chosen = np.flatnonzero(lines)
        if len(chosen) == 0:
            return self.data[:0]
        if chosen[-1] - chosen[0] + 1 == len(chosen):
            return self.block(int(chosen[0]), len(chosen))
        lengths = np.diff(np.append(self.start, len(self.data) + 1))  # each line with its newline
        return self.data[np.repeat(lines, lengths)[:len(self.data)]]

    def block(self, first_line: int, n_lines: int) -> np.ndarray:
        """The bytes of ``n_lines`` consecutive lines from ``first_line`` (a view)."""
        if n_lines == 0:
            return self.data[:0]
        begin = self.start[first_line]
        stop = self.end[first_line + n_lines - 1]
        return self.data[begin:stop]


def split_lines(buffer: bytes | np.ndarray) -> Lines:
    """The :class:`Lines` of a text buffer (bytes or a uint8 array), on a private copy of the bytes."""
    if isinstance(buffer, (bytes, bytearray, memoryview)):
        data = np.frombuffer(buffer, dtype=np.uint8).copy()
    else:
        data = np.array(buffer, dtype=np.uint8)
    return Lines(data)


def parse_numbers(text: np.ndarray, dtype, count: int, where: str) -> np.ndarray:
    """Parse ``count`` whitespace-separated numbers from the bytes ``text``.

    Raises :class:`FormatError` naming ``where`` when a token is not a number or the count is wrong.
    """
    if count == 0:
        return np.zeros(0, dtype=dtype)
    try:
        values = np.fromstring(text.tobytes(), dtype=dtype, sep=" ")
    except ValueError:
        raise FormatError(f"{where}: a value that is not a number") from None
    if len(values) != count:
        raise FormatError(f"{where}: expected {count} numbers, found {len(values)}")
    return values


def ragged_rows(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Offsets of rows of ``counts`` items in a flat array: ``(offsets, total)``."""
    counts = np.asarray(counts, dtype=np.int64)
    offsets = np.zeros(len(counts), dtype=np.int64)
    np.cumsum(counts[:-1], out=offsets[1:])
    return offsets, int(counts.sum())


def fan_triangulate(flat: np.ndarray, offsets: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """Triangles of polygons given as runs of a flat index array, each split as a fan.

    Parameters
    ----------
    flat : (K,) int
        The corners of all polygons, one after the other.
    offsets, sizes : (P,) int
        Where each polygon starts in ``flat`` and how many corners it has (each >= 3).

    Returns
    -------
    (sum(sizes - 2), 3) of ``flat``'s dtype, the fan ``(c0, c[j], c[j+1])`` of each polygon, in polygon order.
    """
    sizes = np.asarray(sizes, dtype=np.int64)
    offsets = np.asarray(offsets, dtype=np.int64)
    if len(sizes) and np.all(sizes == 3):
        take = offsets[:, None] + np.arange(3)
        return flat[take]
    n_tri = sizes - 2
    polygon = np.repeat(np.arange(len(sizes)), n_tri)
    tri_offsets, total = ragged_rows(n_tri)
    j = np.arange(total) - tri_offsets[polygon] + 1
    base = offsets[polygon]
    return np.stack([flat[base], flat[base + j], flat[base + j + 1]], axis=1)
