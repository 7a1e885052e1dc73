"""kinskel.skeleton: embedding the skeleton of a bending tube and labelling its segments."""

import numpy as np

from kinskel.boundaries import motion_boundaries
from kinskel.skeleton import Skeleton, embed
from meshes import bent_tube_reeb


def tube_skeleton():
    V, surface, f, reeb, contour_deviation = bent_tube_reeb()
    boundaries = motion_boundaries(reeb, contour_deviation, surface.diameter)
    return V, surface, f, reeb, boundaries, embed(reeb, boundaries, surface, f)


def test_a_bent_tube_has_two_segments_and_a_joint():
    V, surface, f, reeb, boundaries, (skeleton, segments) = tube_skeleton()
    assert skeleton.counts() == {"nodes": 3, "motion": 1, "topological": 2, "edges": 2}
    assert skeleton.edges.tolist() == [[0, 2], [2, 1]]
    z = V[0, :, 2]
    assert np.all(segments[z < -0.3] == 0) and np.all(segments[z > 0.3] == 1)


def test_tips_on_open_ends_sit_at_the_rims_centres():
    V, surface, f, reeb, boundaries, (skeleton, segments) = tube_skeleton()
    bottom = skeleton.nodes[0]
    assert bottom.critical == "minimum"
    assert np.allclose(bottom.positions[0], [0, 0, -2.0], atol=1e-9)
    # the motion node is the barycenter of its contour, on the tube's axis at the bend, in every frame
    joint = skeleton.motion_nodes[0]
    assert np.linalg.norm(joint.positions[0] - [0, 0, 0]) < 0.15
    assert joint.positions.shape == (V.shape[0], 3)


def test_with_joints_and_renumbered_return_new_skeletons():
    V, surface, f, reeb, boundaries, (skeleton, segments) = tube_skeleton()
    moved = skeleton.with_joints({2: np.zeros((V.shape[0], 3))})
    assert skeleton.nodes[2].joint_positions is None and moved.nodes[2].joint_positions is not None
    shifted = skeleton.renumbered(np.arange(V.shape[1]) + 100, np.array([5]))
    assert shifted.nodes[0].vertex == skeleton.nodes[0].vertex + 100 and shifted.nodes[0].piece == 5
    assert skeleton.nodes[0].piece == 0
    assert isinstance(shifted, Skeleton)


def test_an_embedder_embeds_as_embed_does_round_after_round():
    from kinskel.skeleton import Embedder
    V, surface, f, reeb, boundaries, (skeleton, segments) = tube_skeleton()
    embedder = Embedder(reeb, surface, f)
    for bounds in (boundaries, boundaries[:0], boundaries):
        got, got_segments = embedder(bounds)
        want, want_segments = embed(reeb, bounds, surface, f)
        assert np.array_equal(got_segments, want_segments)
        assert np.array_equal(got.edges, want.edges)
        assert [n.kind for n in got.nodes] == [n.kind for n in want.nodes]
        assert all(np.array_equal(a.positions, b.positions) for a, b in zip(got.nodes, want.nodes))
    assert got.nodes[0].positions is not embedder(boundaries)[0].nodes[0].positions  # copies
