"""From kinematic skeleton to animation rig: hierarchy, bone motion, skin weights, re-animation, export.

- :func:`build_rig` turns an extraction result into a :class:`Rig` (bones = skeleton edges), by default a
  kinematic chain (:mod:`kinskel.rig.chain`) with joints oriented along their bones and named by place in
  the tree (:mod:`kinskel.rig.bones`); ``helper_bones=K`` adds up to K joints where the skeleton's parts
  cannot explain the surface (:mod:`kinskel.rig.helpers`; ``"auto"``: as many as the data shows a need for);
- :func:`reconstruction_error` measures how well the rig's skinning reproduces the animation;
- :func:`pose` re-animates the shape with new joint rotations (the paper's Fig. 7);
- :mod:`kinskel.rig.glb` and :mod:`kinskel.rig.bvh` write the rig as glTF 2.0 binary and BVH (the writers
  live in :mod:`kinskel.exchange.gltf` and :mod:`kinskel.exchange.bvh`; these names stay for scripts).
"""

import os

# The rig's compiled kernels run their frames and vertex blocks in numba's OpenMP threads. OpenMP's
# default keeps idle threads spinning between parallel regions; on a machine shared with other jobs the
# spinning threads take the cores the working ones need, and a weight solve of the Cat costs 0.36 s
# instead of 0.015 s (load 12 on 2 cores). Threads that sleep when idle cost microseconds per region.
# Set before the OpenMP runtime starts (at the first parallel call); a user's own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from .core import Rig, build_rig, reconstruction_error, skin  # noqa: E402
from .hierarchy import Hierarchy, bone_hierarchy  # noqa: E402
from .motion import local_rotations, rigid_fit, rotation_angles  # noqa: E402
from .posing import keyframe_rotations, pose, pose_transforms  # noqa: E402
from .weights import diffused_weights, refine_weights  # noqa: E402

__all__ = ["Rig", "build_rig", "reconstruction_error", "skin", "pose", "pose_transforms",
           "keyframe_rotations", "Hierarchy", "bone_hierarchy", "rigid_fit", "local_rotations",
           "rotation_angles", "diffused_weights", "refine_weights"]
