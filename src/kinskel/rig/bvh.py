"""A rig's motion as BVH: the writer is :func:`kinskel.exchange.bvh.export_rig`; this module keeps the
name ``kinskel.rig.bvh.export`` that the README documents."""

from ..exchange.bvh import dumps
from ..exchange.bvh import export_rig as export

__all__ = ["export", "dumps"]
