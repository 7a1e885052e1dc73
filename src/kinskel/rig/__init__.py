"""From kinematic skeleton to animation rig: hierarchy, bone motion, skin weights, re-animation, export.

- :func:`build_rig` turns an extraction result into a :class:`Rig` (bones = skeleton edges), by default a
  kinematic chain (:mod:`kinskel.rig.chain`) with joints oriented along their bones and named by place in
  the tree (:mod:`kinskel.rig.bones`); ``helper_bones=K`` adds up to K joints where the skeleton's parts
  cannot explain the surface (:mod:`kinskel.rig.helpers`);
- :func:`reconstruction_error` measures how well the rig's skinning reproduces the animation;
- :func:`pose` re-animates the shape with new joint rotations (the paper's Fig. 7);
- :mod:`kinskel.rig.glb` and :mod:`kinskel.rig.bvh` write the rig as glTF 2.0 binary and BVH (the writers
  live in :mod:`kinskel.exchange.gltf` and :mod:`kinskel.exchange.bvh`; these names stay for scripts).
"""

from .core import Rig, build_rig, reconstruction_error, skin
from .hierarchy import Hierarchy, bone_hierarchy
from .motion import local_rotations, rigid_fit, rotation_angles
from .posing import keyframe_rotations, pose, pose_transforms
from .weights import diffused_weights, refine_weights

__all__ = ["Rig", "build_rig", "reconstruction_error", "skin", "pose", "pose_transforms",
           "keyframe_rotations", "Hierarchy", "bone_hierarchy", "rigid_fit", "local_rotations",
           "rotation_angles", "diffused_weights", "refine_weights"]
