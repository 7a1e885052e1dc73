"""kinskel: kinematic skeletons and rigs from mesh animations.

The method is Tierny, Vandeborre and Daoudi, "Fast and precise kinematic skeleton extraction of 3D
dynamic meshes" (ICPR 2008). The main entry points:

- :func:`extract` computes the kinematic skeleton of arrays ``vertices`` (T, n, 3), ``faces`` (m, 3);
- :func:`load` reads an animation from a file;
- :func:`save` writes a result folder, :func:`load_result` reads it back.
- :class:`Surface` (:func:`working_surface`) is the working surface the stages share, and
  :mod:`kinskel.geometry` holds the free functions on mesh arrays.

The names are imported when first used (PEP 562), so that ``import kinskel.cli`` (and ``kinskel
--help``) does not pay for numba and scipy.signal, which the stages import.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ._lazy import lazy_names
from ._version import __version__

if TYPE_CHECKING:
    from .animation import Animation
    from .errors import FormatError, InputError, KinskelError, OutputError, ParameterError
    from .exchange import load
    from .params import ExtractParams
    from .pipeline import ExtractionResult, extract
    from .result import SavedResult, load_result, save
    from .skeleton import Skeleton, SkeletonNode
    from .surface import Surface, working_surface

_HOME = {"Animation": "animation", "load": "exchange", "extract": "pipeline", "ExtractParams": "params",
         "ExtractionResult": "pipeline", "Skeleton": "skeleton", "SkeletonNode": "skeleton",
         "KinskelError": "errors", "InputError": "errors", "FormatError": "errors",
         "OutputError": "errors", "ParameterError": "errors",
         "save": "result", "load_result": "result", "SavedResult": "result",
         "Surface": "surface", "working_surface": "surface"}

__all__ = ["__version__", "Animation", "load", "extract", "ExtractParams", "ExtractionResult",
           "Skeleton", "SkeletonNode", "KinskelError", "InputError", "FormatError", "OutputError",
           "ParameterError", "save", "load_result", "SavedResult", "Surface", "working_surface"]


__getattr__, __dir__ = lazy_names(__name__, _HOME, __all__)
