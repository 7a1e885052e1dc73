import numpy as np

from kinskel.geometry import mesh_edges
from kinskel.deviation import edge_length_deviation, edge_lengths
from meshes import bending_tube, random_rigid, torus


def test_rigid_motion_has_zero_deviation():
    V, F = torus()
    edges, _ = mesh_edges(F)
    frames = []
    for t in range(5):
        R, x = random_rigid(t)
        frames.append(V @ R.T + x)
    dev, edge_dev = edge_length_deviation(np.stack(frames), edges)
    assert dev.shape == (len(V),) and edge_dev.shape == (len(edges),)
    assert dev.max() < 1e-20


def test_deviation_is_largest_at_the_bending_joint():
    V, F = bending_tube()
    edges, _ = mesh_edges(F)
    dev, _ = edge_length_deviation(V, edges)
    z = V[0, :, 2]
    joint = np.abs(z) < 0.25
    rigid = np.abs(z) > 0.6
    assert dev[joint].mean() > 100 * max(dev[rigid].max(), 1e-30)
    assert abs(z[np.argmax(dev)]) < 0.25


def test_matches_equation_one_on_a_single_edge():
    V = np.array([[[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [3, 0, 0]], [[0, 0, 0], [2, 0, 0]]], float)
    dev, edge_dev = edge_length_deviation(V, np.array([[0, 1]]), measure="paper")
    # (1 - 3)^2 + (3 - 2)^2 = 5, one neighbour each
    assert np.allclose(dev, 5.0) and np.allclose(edge_dev, 5.0)
    assert np.allclose(edge_lengths(V, np.array([[0, 1]]))[:, 0], [1, 3, 2])


def test_single_frame_gives_zero():
    V, F = torus()
    dev, _ = edge_length_deviation(V[None], mesh_edges(F)[0])
    assert np.all(dev == 0)


def test_variance_measure_on_a_single_edge():
    V = np.array([[[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [3, 0, 0]], [[0, 0, 0], [2, 0, 0]]], float)
    dev, edge_dev = edge_length_deviation(V, np.array([[0, 1]]), measure="variance")
    # lengths 1, 3, 2 around their mean 2: 1 + 1 + 0
    assert np.allclose(dev, 2.0) and np.allclose(edge_dev, 2.0)


def test_variance_measure_is_zero_for_rigid_motion_and_peaks_at_the_joint():
    V, F = torus()
    edges, _ = mesh_edges(F)
    frames = [V @ random_rigid(t)[0].T + random_rigid(t)[1] for t in range(5)]
    assert edge_length_deviation(np.stack(frames), edges, measure="variance")[0].max() < 1e-20
    V, F = bending_tube()
    dev, _ = edge_length_deviation(V, mesh_edges(F)[0], measure="variance")
    z = V[0, :, 2]
    assert dev[np.abs(z) < 0.25].mean() > 100 * max(dev[np.abs(z) > 0.6].max(), 1e-30)


def test_variance_measure_keeps_a_slow_bend_above_the_noise():
    # a joint that bends slowly over many frames, with per-vertex noise: Eq. 1 sees mostly the noise
    V, F = bending_tube(n_frames=40)
    rng = np.random.default_rng(0)
    scale = np.ptp(V[0], axis=0).max()
    noisy = V + rng.normal(scale=2e-4 * scale, size=V.shape)
    edges, _ = mesh_edges(F)
    z = V[0, :, 2]
    joint, rigid = np.abs(z) < 0.25, np.abs(z) > 0.6

    def contrast(measure):
        dev, _ = edge_length_deviation(noisy, edges, measure=measure)
        return dev[joint].mean() / dev[rigid].mean()

    assert contrast("variance") > 3 * contrast("paper")


def test_frame_changes_are_zero_for_rigid_steps_only():
    from kinskel.deviation import frame_changes

    V, F = bending_tube(n_frames=4)
    edges, _ = mesh_edges(F)
    R, x = random_rigid(3)
    frames = np.concatenate([V, (V[-1] @ R.T + x)[None]])  # three bends, then one rigid step
    changes = frame_changes(frames, edges)
    assert changes.shape == (4,)
    assert np.all(changes[:3] > 1e-4) and changes[3] < 1e-12


def test_ring_pairs_of_a_path_and_a_triangle_strip():
    from kinskel.deviation import ring_pairs

    path = np.array([[0, 1], [1, 2], [2, 3]])
    assert ring_pairs(path, 4, 1).tolist() == [[0, 1], [1, 2], [2, 3]]
    assert ring_pairs(path, 4, 2).tolist() == [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]]
    assert len(ring_pairs(path, 4, 3)) == 6  # every pair of the four vertices
    V, F = torus()
    edges, _ = mesh_edges(F)
    pairs = ring_pairs(edges, len(V), 2)
    assert len(pairs) > 2 * len(edges) and (pairs[:, 0] < pairs[:, 1]).all()
    assert len(np.unique(pairs, axis=0)) == len(pairs)


def test_two_ring_distances_keep_a_joint_above_stronger_noise():
    from kinskel.deviation import ring_pairs

    V, F = bending_tube(n_frames=20)
    rng = np.random.default_rng(1)
    noisy = V + rng.normal(scale=1e-3 * np.ptp(V[0], axis=0).max(), size=V.shape)
    edges, _ = mesh_edges(F)
    z = V[0, :, 2]
    joint, rigid = np.abs(z) < 0.25, np.abs(z) > 0.6

    def contrast(pairs):
        dev, _ = edge_length_deviation(noisy, pairs, len(V[0]), measure="variance")
        return dev[joint].mean() / dev[rigid].mean()

    assert contrast(ring_pairs(edges, len(V[0]), 2)) > 1.5 * contrast(edges)
