"""``ExtractParams``: the parameters of :func:`kinskel.extract`, each checked where it enters.

Every field carries its rule (a :class:`Range`, :class:`Choice` or :class:`Flag`) in its metadata; the
dataclass checks each value against it when it is made, so that a bad value fails at once with a
:class:`~kinskel.errors.ParameterError` naming the parameter, the value and what is allowed, instead of
deep inside a stage (``contour_spacing=0`` used to ask for 13.8 TiB of contours). The command line
generates its flags from the same fields and rules (:mod:`kinskel.commands._common`).

The module imports nothing heavy, so that ``kinskel --help`` stays fast.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, field, fields

from .errors import ParameterError

__all__ = ["ExtractParams", "Range", "Choice", "Flag", "rule_of"]


@dataclass(frozen=True)
class Range:
    """A finite number between ``low`` and ``high`` (None: unbounded), each end open or closed;
    ``integer`` asks for a whole number. ``unit`` says what the number measures."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    integer: bool = False
    unit: str = ""

    def describe(self) -> str:
        """The allowed values in words: ``"> 0"``, ``"in [0, 1]"``, ``"an integer >= 1"``."""
        if self.high is None:
            text = f"{'>' if self.low_open else '>='} {self.low:g}"
        else:
            text = (f"in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}"
                    f"{')' if self.high_open else ']'}")
        return f"an integer {text}" if self.integer else text

    def check(self, value):
        """``value`` as a Python float (int with ``integer``), or None when it is not allowed."""
        kind = numbers.Integral if self.integer else numbers.Real
        if not isinstance(value, kind) or isinstance(value, bool) or not math.isfinite(value):
            return None
        above = value > self.low if self.low_open else value >= self.low
        below = self.high is None or (value < self.high if self.high_open else value <= self.high)
        if not (above and below):
            return None
        return int(value) if self.integer else float(value)


@dataclass(frozen=True)
class Choice:
    """One of a few strings."""

    options: tuple

    def describe(self) -> str:
        return "one of " + ", ".join(repr(option) for option in self.options)

    def check(self, value):
        return value if isinstance(value, str) and value in self.options else None


@dataclass(frozen=True)
class Flag:
    """True or False (a numpy bool too)."""

    def describe(self) -> str:
        return "True or False"

    def check(self, value):
        numpy_bool = type(value).__module__ == "numpy" and type(value).__name__ in ("bool", "bool_")
        return bool(value) if isinstance(value, bool) or numpy_bool else None


def _param(default, rule):
    return field(default=default, metadata={"rule": rule})


def _fraction(default: float, unit: str = "fraction of the geodesic diameter", low_open: bool = False):
    return _param(default, Range(0.0, 1.0, low_open=low_open, unit=unit))


def rule_of(name: str):
    """The rule of the field ``name`` of :class:`ExtractParams`."""
    return _FIELDS[name].metadata["rule"]


@dataclass
class ExtractParams:
    """Parameters of :func:`kinskel.extract`. Lengths are fractions of the geodesic diameter of frame 0,
    so that they mean the same at every scale and mesh resolution; the defaults work on
    ../shared/data. Every value is checked when the parameters are made (:class:`ParameterError`).

    Attributes
    ----------
    deviation : {"variance", "paper"}
        The measure of non-rigid motion per vertex (see :func:`kinskel.deviation.edge_length_deviation`):
        each edge's squared departures from its mean length over the sequence (default), or the
        paper's Eq. 1, squared changes between consecutive frames, which per-vertex noise swamps on a
        slow motion.
    deviation_rings : int, >= 1
        L_d is measured on the distances between vertices at most this many edges apart (see
        :func:`kinskel.deviation.ring_pairs`). 1 (default): the edges, as in the paper. 2 quadruples a
        joint's signal against per-vertex noise, which matters most on fine meshes, whose edges are short:
        the choice for noisy captures (``bench/accuracy.py``); on clean animations it loses weak, spread-out
        bends (the Cat's tail, the Horse's neck).
    feature_radius : float, in (0, 1]
        A feature point is the farthest point of a geodesic ball of this radius (see
        :func:`kinskel.features.feature_points`).
    feature_tolerance : float, in [0, 1]
        How far apart the maxima of the two diameter maps may be and still mark one tip.
    geodesic : {"heat", "dijkstra"}
        Method for f. The heat method (default) gives round level lines; edge-path distances overestimate
        and give polygonal ones (see ``bench/geodesic_methods.py``).
    contour_spacing : float, > 0
        Spacing of the contours along the arcs, in mean edge lengths of frame 0: the resolution at which
        motion boundaries are looked for.
    persistence : float, in [0, 1]
        Leaf arcs and loops of the Reeb graph shorter than this (in f) are noise and are folded away.
    boundary_prominence : float, in [0, 1]
        A motion boundary's peak of mean L_d must stand out by this fraction of the range of contour
        means (see :func:`kinskel.boundaries.motion_boundaries`).
    boundary_smoothing : float, in [0, 1]
        Width (standard deviation, as a fraction of the geodesic diameter) of the Gaussian that smooths
        each profile of contour deviation before its peaks are looked for: noise makes bumps a contour or
        two wide, an articulation's bending zone is about a limb wide. 0 for none.
    fold_maxima : bool
        Fold the Reeb graph's leaves that end at a maximum of f: every tip of the shape is a feature
        point, hence a minimum of f, so a maximum is only where the fronts from several tips die out.
    refine_joints : bool
        Fit a joint centre to every motion node from the rigid motions of the two segments it joins and
        store it as the node's ``joint_positions`` (see :mod:`kinskel.joints`); the contour
        barycenters stay in ``positions``.
    articulations : bool
        With ``refine_joints``: test the motion itself for articulations the L_d profiles miss (at the
        junctions of the Reeb graph, inside segments that hold two rigid parts), drop motion nodes whose
        parts do not turn against each other, and merge nodes that stand for one joint (see
        :mod:`kinskel.articulations`). False: the paper's motion boundaries alone.
    min_bend : float, in [0, 180]
        Degrees: a motion node is an articulation when the rotation between its two rigid parts varies
        by more over the animation (the angle by which ``kinskel evaluate`` defines an articulation).
    min_piece_area : float, in [0, 1]
        A connected piece of the mesh with less than this fraction of the total surface area (or fewer
        than :data:`kinskel.repair.MIN_PIECE_FACES` faces) does not run the single-surface method: it is
        grouped with the pieces it moves with, joined to them at a joint, follows its nearest neighbour,
        or (far from all and too small or flat to fit) is left out and reported (see
        :mod:`kinskel.bodies`, :class:`kinskel.surface.Pieces`).

    Examples
    --------
    >>> from kinskel import ExtractParams
    >>> ExtractParams(persistence=0.02).persistence
    0.02
    >>> ExtractParams(contour_spacing=0)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    kinskel.errors.ParameterError: contour_spacing=0: must be > 0 (mean edge lengths of frame 0; 0.5 ...
    """

    deviation: str = _param("variance", Choice(("variance", "paper")))
    deviation_rings: int = _param(1, Range(1, integer=True, unit="edges between the vertices of a pair"))
    feature_radius: float = _fraction(0.03, low_open=True)
    feature_tolerance: float = _fraction(0.15)
    geodesic: str = _param("heat", Choice(("heat", "dijkstra")))
    contour_spacing: float = _param(0.5, Range(0.0, low_open=True, unit="mean edge lengths of frame 0"))
    persistence: float = _fraction(0.01)
    boundary_prominence: float = _fraction(0.1, unit="fraction of the range of contour deviation")
    boundary_smoothing: float = _fraction(0.006)
    fold_maxima: bool = _param(True, Flag())
    refine_joints: bool = _param(True, Flag())
    articulations: bool = _param(True, Flag())
    min_bend: float = _param(5.0, Range(0.0, 180.0, unit="degrees"))
    min_piece_area: float = _fraction(0.01, unit="fraction of the surface area")

    def __post_init__(self):
        for fld in fields(self):
            rule = fld.metadata["rule"]
            value = getattr(self, fld.name)
            checked = rule.check(value)
            if checked is None:
                unit = getattr(rule, "unit", "")
                why = f"({unit + '; ' if unit else ''}{fld.default!r} by default)"
                raise ParameterError(fld.name, value, f"must be {rule.describe()} {why}")
            setattr(self, fld.name, checked)

    def to_dict(self) -> dict:
        return asdict(self)


_FIELDS = {fld.name: fld for fld in fields(ExtractParams)}
