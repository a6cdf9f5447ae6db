"""Models: forward, model files, per-agent runtime, optimizers, training steps, invariance."""
import numpy as np
import pytest

import cvgnn
from conftest import random_complex


def features(rng, g, arch, dtype):
    if arch == "invariant":
        return random_complex(rng, (g.num_nodes, 3), dtype)
    return rng.standard_normal((g.num_nodes, 6)).astype(dtype)


MODELS = [
    ("invariant", cvgnn.InvariantGNN, np.complex64),
    ("invariant", cvgnn.InvariantGNN64, np.complex128),
    ("baseline", cvgnn.BaselineGNN, np.float32),
    ("baseline", cvgnn.BaselineGNN64, np.float64),
]


@pytest.mark.parametrize("arch,cls,dtype", MODELS)
def test_forward_on_arrays_equals_forward_on_variables(arch, cls, dtype, rng):
    g = cvgnn.random_graph(15, 7)
    model = cls(8, 2, seed=3)
    x = features(rng, g, arch, dtype)
    y = model(x, g)
    v = model.forward(cvgnn.Variable(x), g)
    assert isinstance(v, cvgnn.Variable)
    np.testing.assert_array_equal(v.value, y)
    assert y.shape == (15, 1 if arch == "invariant" else 2)


@pytest.mark.parametrize("arch,cls,dtype", MODELS)
def test_model_file_round_trip(arch, cls, dtype, rng, tmp_path):
    g = cvgnn.random_graph(10, 2)
    model = cls(8, 3, seed=4)
    path = str(tmp_path / "m.json")
    model.save(path, metadata={"action_scale": 10.0, "episodes": 3})
    precision = model.precision
    loaded, meta = cvgnn.load_model_file(path, precision)
    assert meta == {"action_scale": 10.0, "episodes": 3.0}
    assert type(loaded) is cls and loaded.spec == model.spec
    assert loaded.spec == {"arch": arch, "in": 3 if arch == "invariant" else 6, "width": 8, "layers": 3,
                           "out": 1 if arch == "invariant" else 2}
    x = features(rng, g, arch, dtype)
    np.testing.assert_array_equal(loaded(x, g), model(x, g))
    again = cvgnn.model_from_json(model.to_json(), precision)
    np.testing.assert_array_equal(again(x, g), model(x, g))


def test_named_parameters_share_the_weights(rng):
    model = cvgnn.InvariantGNN64(4, 2, seed=1)
    names = [name for name, _ in model.named_parameters()]
    assert names == ["convs.0.weight", "activations.0.bias", "activations.0.phase", "convs.1.weight"]
    g = cvgnn.random_graph(8, 1)
    x = random_complex(rng, (8, 3))
    before = model(x, g)
    weight = dict(model.named_parameters())["convs.1.weight"]
    weight.value[...] *= 2.0  # writing the view changes the model (the last layer is linear)
    np.testing.assert_allclose(model(x, g), 2.0 * before, rtol=1e-12)
    assert model.parameter_count == 2 * (6 * 4) + 4 + 4 + 2 * (8 * 1)


def test_run_agents_equals_the_centralised_forward(rng):
    for seed in range(5):
        g = cvgnn.random_graph(12, seed)
        model = cvgnn.InvariantGNN64(6, 3, seed=seed)
        x = random_complex(rng, (12, 3))
        np.testing.assert_allclose(cvgnn.run_agents(model, x, g), model(x, g), rtol=1e-10, atol=1e-12)


def test_train_step_equals_the_step_composed_in_python(rng):
    g = cvgnn.random_graph(20, 3)
    x = random_complex(rng, (20, 3), np.complex64)
    target = random_complex(rng, (20, 1), np.complex64)
    fast, composed = cvgnn.InvariantGNN(8, 2, seed=6), cvgnn.InvariantGNN(8, 2, seed=6)
    opt_fast, opt_composed = cvgnn.Adam(fast, lr=1e-2), cvgnn.Adam(composed.parameters(), lr=1e-2)
    losses = []
    for _ in range(5):
        losses.append(fast.train_step(opt_fast, x, g, target))
        opt_composed.zero_grad()
        loss = cvgnn.mean_squared_modulus(composed.forward(cvgnn.Variable(x), g), cvgnn.Variable(target))
        loss.backward()
        opt_composed.step()
        assert loss.item() == pytest.approx(losses[-1], rel=0, abs=0)
    assert losses[-1] < losses[0]
    for (_, a), (_, b) in zip(fast.named_parameters(), composed.named_parameters()):
        np.testing.assert_array_equal(a.value, b.value)
    assert opt_fast.steps_taken == 5 and len(opt_fast.state()) == 2 * len(fast.parameters())


def test_sgd_step_is_plain_gradient_descent(rng):
    model = cvgnn.BaselineGNN64(4, 2, seed=2)
    g = cvgnn.random_graph(9, 2)
    x, target = rng.standard_normal((9, 6)), rng.standard_normal((9, 2))
    before = [p.numpy() for p in model.parameters()]
    opt = cvgnn.SGD(model, lr=0.1)
    opt.zero_grad()
    loss = cvgnn.mean_squared_norm(model.forward(cvgnn.Variable(x), g), cvgnn.Variable(target))
    loss.backward()
    grads = [p.grad.copy() for p in model.parameters()]
    opt.step()
    for p, b, gr in zip(model.parameters(), before, grads):
        np.testing.assert_allclose(p.value, b - 0.1 * gr, rtol=1e-14)


def test_optimizer_rejects_bad_parameters(rng):
    with pytest.raises(TypeError, match="mix"):
        cvgnn.Adam(cvgnn.InvariantGNN(2, 1).parameters() + cvgnn.InvariantGNN64(2, 1).parameters())
    with pytest.raises(ValueError, match="require grad"):
        cvgnn.Adam([cvgnn.Variable(np.zeros(3))])
    with pytest.raises(TypeError, match="float32"):
        model = cvgnn.InvariantGNN(2, 1)
        g = cvgnn.random_graph(3, 0)
        model.train_step(cvgnn.Adam(cvgnn.InvariantGNN64(2, 1)), random_complex(rng, (3, 3), np.complex64), g,
                         random_complex(rng, (3, 1), np.complex64))


def test_forward_with_puts_gradients_in_the_given_variables(rng):
    model = cvgnn.InvariantGNN64(5, 2, seed=8)
    g = cvgnn.random_graph(10, 5)
    x = random_complex(rng, (10, 3))
    mine = [cvgnn.Variable(p.numpy(), requires_grad=True) for p in model.parameters()]
    loss = cvgnn.sum(cvgnn.abs2(model.forward_with(mine, cvgnn.Variable(x), g)))
    loss.backward()
    own = cvgnn.sum(cvgnn.abs2(model.forward(cvgnn.Variable(x), g)))
    own.backward()
    for a, b in zip(mine, model.parameters()):
        np.testing.assert_allclose(a.grad, b.grad, rtol=1e-12)
    with pytest.raises(ValueError, match="expected 4 parameters"):
        model.forward_with(mine[:2], cvgnn.Variable(x), g)


@pytest.mark.parametrize("dtype,cls", [(np.complex64, cvgnn.InvariantGNN), (np.complex128, cvgnn.InvariantGNN64)])
def test_invariant_model_passes_the_invariance_assertion(dtype, cls, rng):
    for seed in range(4):
        n = [0, 1, 9, 30][seed]  # includes the empty graph and a single node
        g = cvgnn.random_graph(n, seed)
        model = cls(8, 3, seed=seed)
        err = cvgnn.assert_invariant(model, random_complex(rng, (n, 3), dtype), g, trials=4, seed=seed)
        assert err <= (1e-4 if dtype == np.complex64 else 1e-10)


def test_baseline_and_a_broken_model_fail_the_invariance_assertion(rng):
    g = cvgnn.random_graph(12, 3, isolated_fraction=0.0)
    with pytest.raises(AssertionError, match="not frame-equivariant"):
        cvgnn.assert_invariant(cvgnn.BaselineGNN64(8, 2, seed=1), rng.standard_normal((12, 6)), g)
    model = cvgnn.InvariantGNN64(8, 2, seed=1)
    # A model that ignores the edge rotations is not equivariant.
    unrotated = g.with_edge_frames(np.ones(g.num_edges, np.complex128))
    with pytest.raises(AssertionError):
        cvgnn.assert_invariant(lambda x, graph: model(x, unrotated if graph is g else graph.with_edge_frames(
            np.ones(graph.num_edges, np.complex128))), random_complex(rng, (12, 3)), g)


def test_layers_are_bound(rng):
    conv = cvgnn.ComplexSAGEConv64(3, 4, seed=1)
    g = cvgnn.random_graph(7, 1)
    x = random_complex(rng, (7, 3))
    w = conv.weight.value
    a = np.zeros((7, 3), np.complex128)
    np.add.at(a, g.dst, g.rotations[:, None] * x[g.src])
    a /= np.maximum(g.in_degree, 1)[:, None]
    np.testing.assert_allclose(conv(x, g), np.concatenate([x, a], 1) @ w, rtol=1e-12)
    np.testing.assert_allclose(cvgnn.complex_sage_conv(cvgnn.Variable(x), conv.weight, g).value, conv(x, g), rtol=1e-14)
    model = cvgnn.InvariantGNN(4, 3)
    assert len(model.convs) == 3 and len(model.activations) == 2
    assert model.convs[1].in_channels == 4
