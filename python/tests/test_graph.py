"""Graphs: radius graphs, edge lists with frames, batches, frame perturbations."""
import numpy as np
import pytest

import cvgnn
from conftest import random_complex


def brute_force_radius_graph(p, r):
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
    dst, src = np.nonzero((d < r) & ~np.eye(len(p), dtype=bool))
    return src, dst  # sorted by (dst, src), like cvgnn


@pytest.mark.parametrize("n", [0, 1, 7, 60])
def test_radius_graph_matches_brute_force(n, rng):
    p = rng.uniform(0, 3, size=(n, 2))
    src, dst = cvgnn.radius_graph(p, 0.9)
    want_src, want_dst = brute_force_radius_graph(p, 0.9)
    np.testing.assert_array_equal(src, want_src)
    np.testing.assert_array_equal(dst, want_dst)
    assert src.dtype == np.int64
    # The same points as complex numbers and as float32 give the same graph.
    src_c, dst_c = cvgnn.radius_graph(np.ascontiguousarray(p[:, 0] + 1j * p[:, 1]), 0.9)
    np.testing.assert_array_equal(src_c, src)
    np.testing.assert_array_equal(dst_c, dst)


def test_batched_radius_graph_never_joins_graphs(rng):
    p = rng.uniform(0, 1, size=(10, 2))
    src, dst = cvgnn.radius_graph(p, 10.0, ptr=[0, 4, 10])
    assert np.all((src < 4) == (dst < 4))
    assert len(src) == 4 * 3 + 6 * 5


def test_graph_from_orientations_has_the_frame_rotations(rng):
    theta = rng.uniform(-np.pi, np.pi, 5)
    src, dst = np.array([0, 1, 2, 4]), np.array([1, 2, 3, 0])
    g = cvgnn.Graph.from_orientations(5, src, dst, theta)
    np.testing.assert_allclose(g.rotations, np.exp(1j * (theta[src] - theta[dst])), atol=1e-12)
    np.testing.assert_allclose(np.exp(1j * g.angles), g.rotations, atol=1e-12)
    np.testing.assert_array_equal(g.src, src)
    assert not g.src.flags.writeable  # views of the immutable graph
    assert g.num_nodes == 5 and g.num_edges == 4
    np.testing.assert_array_equal(g.in_degree, [1, 1, 1, 1, 0])


def test_graph_from_positions():
    p = np.array([[0.0, 0.0], [0.5, 0.0], [3.0, 0.0]])
    g = cvgnn.Graph.from_positions(p, 1.0, theta=np.zeros(3))
    assert g.num_edges == 2 and g.has_rotations
    np.testing.assert_allclose(g.rotations, [1, 1])


def test_graph_rejects_non_unit_rotations():
    with pytest.raises(cvgnn.Error, match="unit|modulus"):
        cvgnn.Graph(2, [0], [1], rotations=np.array([2.0 + 0j]))


def test_graph_batch_collates_and_splits(rng):
    graphs = [cvgnn.random_graph(n, seed) for seed, n in enumerate([3, 0, 5])]
    b = cvgnn.GraphBatch(graphs)
    assert b.num_graphs == 3 and b.num_nodes == 8
    np.testing.assert_array_equal(b.ptr, [0, 3, 3, 8])
    np.testing.assert_array_equal(b.batch, [0, 0, 0, 2, 2, 2, 2, 2])
    parts = [random_complex(rng, (g.num_nodes, 2)) for g in graphs]
    stacked = b.collate_nodes(parts)
    assert stacked.shape == (8, 2)
    for got, want in zip(b.split_nodes(stacked), parts):
        np.testing.assert_array_equal(got, want)
    # A model on the batch equals the model on each member.
    model = cvgnn.InvariantGNN64(4, 2, seed=5)
    xs = [random_complex(rng, (g.num_nodes, 3)) for g in graphs]
    batched = b.split_nodes(model(b.collate_nodes(xs), b.graph))
    for x, g, y in zip(xs, graphs, batched):
        np.testing.assert_allclose(y, model(x, g), rtol=1e-12, atol=1e-14)


def test_perturbations_follow_spec_section_1(rng):
    g = cvgnn.random_graph(6, 4)
    delta = cvgnn.random_perturbation(6, 9)
    assert delta.shape == (6,) and np.all((delta >= 0) & (delta < 2 * np.pi))
    h = cvgnn.perturb_graph(g, delta)
    src, dst = g.src, g.dst
    np.testing.assert_allclose(h.rotations, np.exp(1j * (delta[src] - delta[dst])) * g.rotations, atol=1e-12)
    x = random_complex(rng, (6, 3))
    np.testing.assert_allclose(cvgnn.perturb_node_features(x, delta), np.exp(-1j * delta)[:, None] * x, atol=1e-12)
    wrapped = np.array([cvgnn.wrap_angle(a) for a in g.angles + delta[src] - delta[dst]])
    np.testing.assert_allclose(h.angles, wrapped, atol=1e-12)
