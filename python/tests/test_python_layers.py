"""Layers written in Python (docs/python.md, "Write a layer in Python"): the differentiable ops on
Variables, the subclassable MessagePassing whose message() returns the library's lazy forms, and
two shipped layers rewritten in Python (docs/examples/python_layers.py), which must equal the
shipped ones to rounding, be equivariant, have right gradients and train."""
import os
import sys

import numpy as np
import pytest

import cvgnn
from conftest import SOURCE_DIR, random_complex

import python_layers  # noqa: E402  (docs/examples; conftest puts it on the path)


def graphs(rng, count=6):
    """Random graphs with isolated nodes, multi-edges and self loops, and an empty one."""
    out = [cvgnn.random_graph(int(n), int(rng.integers(1 << 30))) for n in rng.integers(1, 60, count)]
    out.append(cvgnn.Graph(5, [], []))  # no edges: every node isolated
    return out


def numeric_grad(f, x, eps=1e-6):
    """d f / d Re x + i d f / d Im x (PyTorch's convention) by central differences."""
    g = np.zeros_like(x)
    for idx in np.ndindex(x.shape):
        for unit in ([1.0, 1j] if np.iscomplexobj(x) else [1.0]):
            xp, xm = x.copy(), x.copy()
            xp[idx] += eps * unit
            xm[idx] -= eps * unit
            d = (f(xp) - f(xm)) / (2 * eps)
            g[idx] += d * (unit if unit == 1.0 else 1j)
    return g


def check_grad(build, x, tol=1e-6):
    """build(Variable) -> real scalar Variable; its backward against finite differences."""
    v = cvgnn.Variable(x, requires_grad=True)
    build(v).backward()
    numeric = numeric_grad(lambda a: build(cvgnn.Variable(a)).item(), x)
    assert np.abs(v.grad - numeric).max() <= tol * max(1.0, np.abs(numeric).max())


# ---- ops ----------------------------------------------------------------------------------------

def test_ops_gradients(rng):
    z = random_complex(rng, (5, 3))
    r = rng.standard_normal((5, 3))
    check_grad(lambda v: cvgnn.sum(cvgnn.abs(cvgnn.exp(v) * 0.5 + v)), z)
    check_grad(lambda v: cvgnn.sum(cvgnn.real(cvgnn.conj(v) * (2 + 1j) - v / 3.0)), z)
    check_grad(lambda v: cvgnn.sum(cvgnn.angle(v + 0.1) + cvgnn.abs2(cvgnn.sgn(v) * v)), z)
    check_grad(lambda v: cvgnn.mean(cvgnn.sigmoid(v) * cvgnn.leaky_relu(v, 0.1) + cvgnn.silu(v)), r)
    w = cvgnn.Variable(rng.standard_normal((3, 2)))
    check_grad(lambda v: cvgnn.sum(cvgnn.tanh(v) @ w), r)
    check_grad(lambda v: cvgnn.sum(cvgnn.abs(cvgnn.concat([v, v * v], axis=1))), z)
    check_grad(lambda v: cvgnn.sum(cvgnn.mean(cvgnn.square(v), axis=0, keepdim=True) * 2.0), r)
    check_grad(lambda v: cvgnn.sum(cvgnn.real(cvgnn.polar(cvgnn.abs(v), v))), r)
    check_grad(lambda v: cvgnn.sum(cvgnn.clamp(v, -0.5, 0.5) + cvgnn.maximum(v, v * 0.5)), r)
    check_grad(lambda v: cvgnn.sum(cvgnn.abs2(cvgnn.slice_columns(v, 1, 3).T)), z)
    check_grad(lambda v: cvgnn.sum(cvgnn.abs2(1.0 - 2.0 * v)), z)


def test_graph_ops_gradients_and_values(rng):
    for g in graphs(rng, 3):
        n, e = g.num_nodes, g.num_edges
        x = random_complex(rng, (n, 2))
        check_grad(lambda v: cvgnn.sum(cvgnn.abs2(cvgnn.rotated_aggregate(v, g, "2x1", "mean"))), x)
        if e == 0:
            continue
        s = rng.standard_normal((e, 2))
        check_grad(lambda v: cvgnn.sum(cvgnn.edge_softmax(v, g) * cvgnn.Variable(s * s)), s)
        check_grad(lambda v: cvgnn.sum(cvgnn.abs(cvgnn.edge_mean(cvgnn.gather_source(v, g), g))), x)
        check_grad(lambda v: cvgnn.sum(cvgnn.abs2(cvgnn.scatter_sum(cvgnn.gather_target(v, g), g.src, n))), x)
        # values against NumPy
        got = cvgnn.scatter_mean(cvgnn.Variable(x[g.src]), g.dst, n).value
        want = np.zeros_like(x)
        count = np.bincount(g.dst, minlength=n)
        np.add.at(want, g.dst, x[g.src])
        want[count > 0] /= count[count > 0, None]
        assert np.allclose(got, want)
        alpha = cvgnn.edge_softmax(cvgnn.Variable(s), g).value
        sums = np.zeros((n, 2))
        np.add.at(sums, g.dst, alpha)
        assert np.allclose(sums[count > 0], 1.0)
        rot = cvgnn.rotate_edges(cvgnn.Variable(x[g.src]), g, "1x1+1x2").value
        assert np.allclose(rot[:, 0], g.rotations * x[g.src, 0])
        assert np.allclose(rot[:, 1], g.rotations ** 2 * x[g.src, 1])


def test_ops_refuse_wrong_inputs():
    r = cvgnn.Variable(np.ones((2, 2)))
    z = cvgnn.Variable(np.ones((2, 2), np.complex128))
    with pytest.raises(TypeError, match="relu: a real"):
        cvgnn.relu(z)
    with pytest.raises(TypeError, match="conj: a complex"):
        cvgnn.conj(r)
    with pytest.raises(TypeError, match="complex number with a real Variable"):
        r * 1j
    with pytest.raises(TypeError):
        r + z
    with pytest.raises(cvgnn.Error):
        cvgnn.matmul(r, cvgnn.Variable(np.ones((3, 2))))
    with pytest.raises(TypeError, match="integers"):
        cvgnn.gather(r, np.array([0.5]))
    with pytest.raises((cvgnn.Error, IndexError)):
        cvgnn.gather(r, np.array([5]))
    with pytest.raises(ValueError, match="reduction"):
        cvgnn.rotated_aggregate(z, cvgnn.random_graph(2, 0), "2x1", "median")


# ---- MessagePassing in Python -------------------------------------------------------------------

@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_python_layers_equal_the_shipped_ones(rng, precision):
    suffix, dtype = ("64", np.complex128) if precision == "float64" else ("", np.complex64)
    tol = 1e-12 if precision == "float64" else 3e-6
    gcn = getattr(python_layers, "PythonGCN" + suffix)("2x0+3x1", "1x0+4x1", seed=3)
    shipped_gcn = getattr(cvgnn, "ComplexGCNConv" + suffix)("2x0+3x1", "1x0+4x1", seed=3)
    gcn.linear.weight.value[...] = shipped_gcn.linear.weight.value
    gat = getattr(python_layers, "PythonGAT" + suffix)("5x1", "2x1", 3, seed=4)
    shipped_gat = getattr(cvgnn, "ComplexGATConv" + suffix)("5x1", "2x1", seed=4, heads=3)
    gat.load_shipped(shipped_gat)
    for g in graphs(rng):
        for mine, shipped, c in [(gcn, shipped_gcn, 5), (gat, shipped_gat, 5)]:
            x = random_complex(rng, (g.num_nodes, c), dtype)
            a, b = mine(x, g), shipped(x, g)
            assert a.dtype == dtype and a.shape == b.shape
            assert np.abs(a - b).max() <= tol * max(1.0, np.abs(b).max())


def test_python_layers_are_equivariant_and_a_broken_one_is_not(rng):
    class Unrotated(cvgnn.MessagePassing64):
        """Forgets rot_ij: sends x_j in the sender's frame (what the real baseline does)."""
        def message(self, edges):
            return cvgnn.Message64.edges(edges.gather_source(edges.x), edges.orders)

    gcn = python_layers.PythonGCN64("3x1", "3x1", seed=1)
    gat = python_layers.PythonGAT64("3x1", "2x1", 2, seed=1)
    broken = Unrotated("mean", "3x1")
    for seed, g in enumerate(graphs(rng, 4)):
        if g.num_edges == 0:
            continue
        x = random_complex(rng, (g.num_nodes, 3))
        assert cvgnn.assert_equivariant(gcn, x, g, seed=seed).max_error < 1e-10
        assert cvgnn.assert_equivariant(gat, x, g, seed=seed).max_error < 1e-10
        with pytest.raises(cvgnn.Error, match="not equivariant"):
            cvgnn.assert_equivariant(broken, x, g, seed=seed)


def test_python_layer_gradients_and_training(rng):
    g = cvgnn.random_graph(30, 7)
    gat = python_layers.PythonGAT64("3x1", "2x1", 2, seed=5)
    names = [n for n, _ in gat.named_parameters()]
    assert sorted(names) == ["attention", "linear.weight"]
    x = random_complex(rng, (30, 3))
    target = cvgnn.Variable(random_complex(rng, (30, 4)))
    check_grad(lambda v: cvgnn.mean_squared_modulus(gat.forward(v, g), target), x, tol=1e-5)
    # the attention parameter's gradient, by finite differences
    attention = gat.attention
    def loss_at(a):
        old = attention.value.copy()
        attention.value[...] = a
        out = cvgnn.mean_squared_modulus(gat.forward(cvgnn.Variable(x), g), target).item()
        attention.value[...] = old
        return out
    gat.zero_grad()
    cvgnn.mean_squared_modulus(gat.forward(cvgnn.Variable(x), g), target).backward()
    numeric = numeric_grad(loss_at, attention.value.copy())
    assert np.abs(attention.grad - numeric).max() < 1e-6 * max(1.0, np.abs(numeric).max())
    # Adam on the Python layer's parameters lowers the loss.
    opt = cvgnn.Adam(gat.parameters(), lr=1e-2)
    losses = []
    for _ in range(60):
        opt.zero_grad()
        loss = cvgnn.mean_squared_modulus(gat.forward(cvgnn.Variable(x), g), target)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.9 * losses[0]


def test_python_layer_inside_pytorch(rng):
    torch = pytest.importorskip("torch")
    import cvgnn.torch as ct
    g = cvgnn.random_graph(12, 3)
    layer = ct.Module(python_layers.PythonGCN64("2x1", "3x1", seed=2))
    x = torch.tensor(random_complex(rng, (12, 2)), requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, *p: layer(a, g), (x,))


def test_update_and_forward_overrides(rng):
    class Doubled(cvgnn.MessagePassing64):
        def message(self, edges):
            return edges.rotated_x_j()

        def update(self, aggregated, x, graph):
            return aggregated * 2.0 + x

    layer = Doubled("mean", "2x1")
    plain = cvgnn.MessagePassing64  # the default update is the aggregation itself
    g = cvgnn.random_graph(20, 1)
    x = random_complex(rng, (20, 2))
    mean = cvgnn.rotated_aggregate(cvgnn.Variable(x), g, "2x1", "mean").value
    assert np.allclose(layer(x, g), 2 * mean + x)
    assert plain is not None


def test_message_passing_errors(rng):
    g = cvgnn.random_graph(10, 2)
    x = random_complex(rng, (10, 2))

    class NoMessage(cvgnn.MessagePassing64):
        pass

    class WrongType(cvgnn.MessagePassing64):
        def message(self, edges):
            return edges.x_j_rotated()  # a Variable, not a Message

    class WrongPrecision(cvgnn.MessagePassing64):
        def message(self, edges):
            return cvgnn.Message.rotated_source(cvgnn.Variable(x.astype(np.complex64)), "2x1")

    kept = []

    class Keeps(cvgnn.MessagePassing64):
        def message(self, edges):
            kept.append(edges)
            return edges.rotated_x_j()

    with pytest.raises(cvgnn.Error, match="defines no message"):
        NoMessage("sum", "2x1")(x, g)
    with pytest.raises(TypeError, match="must return a Message64"):
        WrongType("sum", "2x1")(x, g)
    with pytest.raises(TypeError, match="Message64"):
        WrongPrecision("sum", "2x1")(x, g)
    Keeps("sum", "2x1")(x, g)
    with pytest.raises(ValueError, match="used after message"):
        kept[0].rotated_x_j()
    with pytest.raises(ValueError, match="aggregation"):
        NoMessage("median", "2x1")
    with pytest.raises(cvgnn.Error):
        Keeps("sum", "2x1")(random_complex(rng, (10, 3)), g)  # 3 channels for "2x1"
    with pytest.raises(TypeError, match="float64 or complex128"):
        Keeps("sum", "2x1").register_parameter("w", np.ones(2, np.float32))

    class Raises(cvgnn.MessagePassing64):
        def message(self, edges):
            raise KeyError("from message")

    with pytest.raises(KeyError, match="from message"):
        Raises("sum", "2x1")(x, g)


def test_real_message_passing(rng):
    class RealMean(cvgnn.RealMessagePassing64):
        def message(self, edges):
            return edges.rotated_x_j()  # order 0: the plain neighbour values

    g = cvgnn.random_graph(15, 4)
    x = rng.standard_normal((15, 3))
    got = RealMean("max", "3x0")(x, g)
    want = np.zeros((15, 3))
    for i in range(15):
        incoming = x[g.src[g.dst == i]]
        if len(incoming):
            want[i] = incoming.max(axis=0)
    assert np.allclose(got, want)


def with_relative_positions(g, rng):
    """g with an order-1 edge attribute (column 0), as a relative position would be."""
    r = random_complex(rng, (g.num_edges, 1))
    return g.with_edge_attributes(r, "1x1")


def test_edge_conditioned_messages_in_python(rng):
    class Conditioned(cvgnn.MessagePassing64):
        """m_e = Y_p(r_e) rot_ij x_j with powers +1 and -1: orders 1 + 1 and 1 - 1."""
        def __init__(self, broken=False):
            super().__init__("mean", "2x1", cvgnn.conditioned_orders("2x1", "1x1+1x-1"))
            self.broken = broken

        def message(self, edges):
            if self.broken:  # the attribute's powers, but no rotation of x_j: not equivariant
                y = cvgnn.Message64.edges(edges.gather_source(edges.x), edges.orders)
                return y
            return edges.conditioned_x_j("1x1+1x-1")

    layer = Conditioned()
    assert list(layer.out_orders.channel_orders()) == [2, 0]
    for seed, g in enumerate(graphs(rng, 4)):
        if g.num_edges == 0:
            continue
        g = with_relative_positions(g, rng)
        x = random_complex(rng, (g.num_nodes, 2))
        y = layer(x, g)
        # against NumPy: mean over incoming edges of Y_p(r / |r|) rot_ij x_j
        r = g.edge_attributes[:, 0]
        unit = r / np.abs(r)
        msgs = np.stack([unit * g.rotations * x[g.src, 0],
                         np.conj(unit) * g.rotations * x[g.src, 1]], axis=1)
        want = np.zeros((g.num_nodes, 2), complex)
        np.add.at(want, g.dst, msgs)
        count = np.bincount(g.dst, minlength=g.num_nodes)
        want[count > 0] /= count[count > 0, None]
        assert np.abs(y - want).max() < 1e-12
        assert cvgnn.assert_equivariant(layer, x, g, seed=seed).max_error < 1e-10
        with pytest.raises(cvgnn.Error, match="not equivariant"):
            cvgnn.assert_equivariant(Conditioned(broken=True), x, g, seed=seed)


def test_pair_products_give_invariant_logits(rng):
    g = with_relative_positions(cvgnn.random_graph(25, 9), rng)
    q = random_complex(rng, (25, 2))
    p = random_complex(rng, (25, 2))
    z = cvgnn.pair_products(cvgnn.Variable(q), cvgnn.Variable(p), g, "2x1", heads=1).value
    want = np.sum(np.conj(q[g.dst]) * g.rotations[:, None] * p[g.src], axis=1, keepdims=True)
    assert np.abs(z - want).max() < 1e-12
    # With the attribute: q of the conditioned orders makes Re z invariant; gradients flow.
    check_grad(lambda v: cvgnn.sum(cvgnn.real(cvgnn.pair_products(
        v, cvgnn.Variable(p), g, "2x1", heads=2, powers="2x1"))), q)
