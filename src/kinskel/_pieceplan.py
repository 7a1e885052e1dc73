"""What :func:`kinskel.bodies.plan_pieces` decides for the pieces of a working surface, and the plan of a
surface in one piece, which needs nothing else of :mod:`kinskel.bodies`: the pipeline imports that
module (some 800 lines a new process would compile) only for a surface of several pieces."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .surface import Surface

__all__ = ["PiecePlan", "one_piece_plan"]


@dataclass
class PiecePlan:
    """What :func:`kinskel.bodies.plan_pieces` decided for every piece of a working surface.

    Attributes
    ----------
    surface : Surface
    role : (P,) str: "analysed" (the single-surface method), "body" (in a rigid body), "follows" (takes
        the segment of the piece it follows), "left out"
    body : (P,) int64, the rigid body of every piece in one (-1 otherwise)
    follows : (P,) int64, the piece that a follower follows (-1 otherwise)
    analysed : (A,) int64, the pieces the single-surface method runs on
    discard : bool, True when no piece needed that method and the largest ran for the pipeline's sake
        (its skeleton is replaced by its body's)
    size : (P,) float64, frame-0 bounding-box diagonal of every piece
    spacing : (P,) float64, mean edge length of every piece in frame 0 (how far apart two touching
        pieces' nearest vertices can be)
    noise : float, the noise level (:func:`kinskel.bodies.noise_level`)
    take : (S,) int64, the test frames (:data:`kinskel.bodies.TEST_FRAMES`); frames : (S, n, 3) float64,
        their positions
    notes : list of str
    """

    surface: Surface
    role: np.ndarray
    body: np.ndarray
    follows: np.ndarray
    analysed: np.ndarray
    discard: bool = False
    size: np.ndarray = None
    spacing: np.ndarray = None
    noise: float = 0.0
    notes: list = field(default_factory=list)
    take: np.ndarray = None
    frames: np.ndarray = field(default=None, repr=False)
    samples: list = field(default_factory=list, repr=False)     # per piece: the vertices fitted
    members: list = field(default_factory=list, repr=False)     # per piece: all its vertices
    motions: dict = field(default_factory=dict, repr=False)     # piece: (R (S, 3, 3), t (S, 3)), test frames
    residual: np.ndarray = None
    near: dict = field(default_factory=dict, repr=False)
    touching: dict = field(default_factory=dict, repr=False)  # near pairs of analysed bending pieces
    trees: dict = field(default_factory=dict, repr=False)

    @property
    def trivial(self) -> bool:
        """True for a surface in one piece: nothing to group."""
        return len(self.role) <= 1

    @property
    def analysed_surface(self) -> Surface:
        """The surface the single-surface method runs on (the kept surface of old when the same)."""
        pieces = self.surface.pieces
        if np.array_equal(np.sort(self.analysed), np.flatnonzero(pieces.kept)):
            return self.surface.kept()
        return self.surface.restrict(self.analysed)

    @property
    def n_bodies(self) -> int:
        return int(self.body.max(initial=-1)) + 1


def one_piece_plan(surface: Surface) -> PiecePlan | None:
    """The plan of a surface with nothing to group (one piece, or no frames to fit), where every piece
    is analysed as it is with no fit; None when :func:`kinskel.bodies.plan_pieces` has pieces to group."""
    P = surface.pieces.n_pieces
    if P > 1 and surface.positions is not None:
        return None
    return PiecePlan(surface, np.array(["analysed"] * P), np.full(P, -1), np.full(P, -1),
                     np.arange(P, dtype=np.int64))
