"""kinskel: kinematic skeletons and rigs from mesh animations.

The method is Tierny, Vandeborre and Daoudi, "Fast and precise kinematic skeleton extraction of 3D
dynamic meshes" (ICPR 2008). The main entry points:

- :func:`extract` computes the kinematic skeleton of arrays ``vertices`` (T, n, 3), ``faces`` (m, 3);
- :func:`load` reads an animation from a file;
- :class:`Surface` (:func:`working_surface`) is the working surface the stages share, and
  :mod:`kinskel.geometry` holds the free functions on mesh arrays.
"""

from ._version import __version__
from .animation import Animation
from .errors import FormatError, InputError, KinskelError, OutputError
from .exchange import load
from .pipeline import ExtractionResult, ExtractParams, extract
from .skeleton import Skeleton, SkeletonNode
from .surface import Surface, working_surface

__all__ = ["__version__", "Animation", "load", "extract", "ExtractParams", "ExtractionResult",
           "Skeleton", "SkeletonNode", "Surface", "working_surface", "KinskelError", "InputError", "FormatError", "OutputError"]
