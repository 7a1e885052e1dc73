"""A rig as glTF 2.0 binary (``.glb``): the writer is :func:`kinskel.exchange.gltf.export_rig`; this module
keeps the name ``kinskel.rig.glb.export`` that the README documents."""

from ..exchange.gltf import export_rig as export
from ..exchange.gltf import matrices_to_quaternions
from ..geometry import vertex_normals

__all__ = ["export", "vertex_normals", "matrices_to_quaternions"]
