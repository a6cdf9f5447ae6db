"""The equivariant toolkit from Python: RotationOrders, edge attributes, the shipped layers,
Sequential models and their files, the registry and ModelSpec, assert_equivariant, run_agents."""
import json

import numpy as np
import pytest

import cvgnn
from conftest import random_complex

# Graphs of every kind the property checks draw: empty, a single node, isolated nodes, multi-edges.
GRAPH_SIZES = [0, 1, 7, 16]


def graphs(seed0=0):
    return [cvgnn.random_graph(n, seed0 + k) for k, n in enumerate(GRAPH_SIZES)]


def toolkit_model(cls_suffix="64", seed=0):
    ns = {name: getattr(cvgnn, name + cls_suffix) for name in
          ["EquivariantLinear", "ComplexGCNConv", "ComplexGATConv", "NormGate", "Sequential", "PhaseAmplitudeTanh"]}
    layers = [
        ns["EquivariantLinear"]("3x1", "4x1", seed=seed, bias=True),
        ns["ComplexGCNConv"]("4x1", "4x1", seed=seed + 1, bias=True),
        ns["NormGate"]("4x1"),
        ns["ComplexGATConv"]("4x1", "2x1", seed=seed + 2, heads=2, self_loops=True, bias=True),
        ns["PhaseAmplitudeTanh"](4),
        ns["EquivariantLinear"]("4x1", "1x1", seed=seed + 3),
    ]
    return ns["Sequential"](layers), layers


# ---- RotationOrders and edge attributes --------------------------------------------------------

def test_rotation_orders_parse_print_and_describe_channels():
    o = cvgnn.RotationOrders.parse("2x0+4x1+1x-1")
    assert str(o) == "2x0+4x1+1x-1" and o.dim == 7 and len(o) == 7
    np.testing.assert_array_equal(o.channel_orders(), [0, 0, 1, 1, 1, 1, -1])
    assert o.blocks == [(2, 0), (4, 1), (1, -1)]
    assert o == cvgnn.RotationOrders("2x0 + 4x1 + 1x-1") and o == "2x0+4x1+1x-1"
    assert cvgnn.RotationOrders("1") == "1x1" and cvgnn.RotationOrders("") == cvgnn.RotationOrders()
    assert cvgnn.RotationOrders("2x1+1x1") == "3x1"  # adjacent blocks merge
    assert str(o.negated()) == "2x0+4x-1+1x1"
    assert str(cvgnn.RotationOrders("1x0") + "2x1") == "1x0+2x1"
    assert cvgnn.RotationOrders.uniform(3, 2) == "3x2" and cvgnn.RotationOrders([(1, 0), (2, 1)]) == "1x0+2x1"
    assert cvgnn.RotationOrders("2x0").is_invariant and not o.is_invariant and o.order(6) == -1
    with pytest.raises(cvgnn.Error, match="x"):
        cvgnn.RotationOrders("3y1")
    with pytest.raises(cvgnn.Error):
        o.order(7)


def test_graph_edge_attributes(rng):
    g = cvgnn.random_graph(9, 4)
    attrs = random_complex(rng, (g.num_edges, 3))
    ga = g.with_edge_attributes(attrs, "1x0+2x1")
    assert ga.has_edge_attributes and not g.has_edge_attributes and g.edge_attributes is None
    assert ga.edge_attribute_orders == "1x0+2x1"
    np.testing.assert_array_equal(ga.edge_attributes, attrs)
    with pytest.raises(ValueError):
        ga.edge_attributes[0, 0] = 1.0  # a read-only view
    built = cvgnn.Graph(g.num_nodes, g.src, g.dst, g.rotations, g.angles, edge_attributes=attrs,
                        edge_attribute_orders="1x0+2x1")
    np.testing.assert_array_equal(built.edge_attributes, attrs)
    assert not ga.without_edge_attributes().has_edge_attributes
    with pytest.raises(cvgnn.Error):
        g.with_edge_attributes(random_complex(rng, (g.num_edges + 1, 3)), "3x1")
    with pytest.raises(cvgnn.Error):
        g.with_edge_attributes(attrs, "2x1")  # orders of another width
    # A frame change turns an order-k attribute of edge j -> i by exp(-i k delta_i).
    delta = cvgnn.random_perturbation(g.num_nodes, 3)
    moved = cvgnn.perturb_graph(ga, delta)
    k = np.array([0, 1, 1])
    np.testing.assert_allclose(moved.edge_attributes, attrs * np.exp(-1j * k[None, :] * delta[g.dst][:, None]),
                               rtol=1e-12)
    # Self loops append one edge per node with the given attribute row.
    looped = cvgnn.add_self_loops(ga, np.array([1, 0, 0], np.complex128))
    assert looped.num_edges == g.num_edges + g.num_nodes
    np.testing.assert_array_equal(looped.edge_attributes[g.num_edges:], np.tile([1, 0, 0], (g.num_nodes, 1)))
    # permute_graph carries attributes and checks its arguments.
    p, e = rng.permutation(g.num_nodes), rng.permutation(g.num_edges)
    pg = cvgnn.permute_graph(ga, p, e)
    np.testing.assert_array_equal(pg.edge_attributes, attrs[e])
    np.testing.assert_array_equal(pg.dst, p[g.dst[e]])
    with pytest.raises(ValueError, match="permutation"):
        cvgnn.permute_graph(ga, np.zeros(g.num_nodes, np.int64), e)


# ---- layers ------------------------------------------------------------------------------------

def test_rotation_orders_bookkeeping_matches_the_channel_orders():
    o = cvgnn.RotationOrders("2x0+4x1+1x-1")
    k = o.channel_orders()
    assert [(order, (s.start, s.stop)) for order, s in o.slices()] == [(0, (0, 2)), (1, (2, 6)), (-1, (6, 7))]
    for order, s in o.slices():
        assert (k[s] == order).all()
    assert o.count(1) == 4 and o.distinct_orders == [-1, 0, 1] and o.max_abs_order == 1
    assert o.slice(1, 4) == "1x0+2x1" and o.repeated(2) == o + o and o.shifted(1) == "2x1+4x2+1x0"
    y = cvgnn.RotationOrders("1x1+1x-1")
    product = (o * y).channel_orders()
    assert list(product) == [int(a + b) for a in k for b in y.channel_orders()]
    orders, permutation = o.sorted()
    assert orders == "1x-1+2x0+4x1" and list(permutation) == [6, 0, 1, 2, 3, 4, 5]
    with pytest.raises(ValueError, match="not within"):
        o.slice(3, 9)


def test_equivariant_linear_is_x_w_plus_b_and_keeps_orders_apart(rng):
    lin = cvgnn.EquivariantLinear64("2x0+3x1", "1x0+2x1", seed=5, bias=True)
    w, b = lin.weight.value, lin.bias.value
    k_in, k_out = lin.in_orders.channel_orders(), lin.out_orders.channel_orders()
    assert np.all(w[k_in[:, None] != k_out[None, :]] == 0) and np.any(w != 0)
    assert np.all(b[k_out != 0] == 0)
    g = cvgnn.random_graph(6, 1)
    x = random_complex(rng, (6, 5))
    b[...] = random_complex(rng, (3,)) * (k_out == 0)  # a non-zero bias on the order-0 output
    np.testing.assert_allclose(lin(x, g), x @ w + b, rtol=1e-13)
    assert lin.in_channels == 5 and lin.out_channels == 3 and not lin.uses_neighbours
    assert cvgnn.EquivariantLinear64("3x1", "3x1").bias is None
    with pytest.raises(cvgnn.Error, match="order 0"):
        cvgnn.EquivariantLinear64("3x1", "1x0")


def test_gcn_layer_matches_the_formula(rng):
    conv = cvgnn.ComplexGCNConv64("2x1", "3x1", seed=2)
    g = cvgnn.random_graph(10, 6)
    x = random_complex(rng, (10, 2))
    h = x @ conv.linear.weight.value
    d = g.in_degree + 1
    expected = h / d[:, None]
    np.add.at(expected, g.dst, (g.rotations / np.sqrt(d[g.dst] * d[g.src]))[:, None] * h[g.src])
    np.testing.assert_allclose(conv(x, g), expected, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("suffix,dtype", [("", np.complex64), ("64", np.complex128)])
def test_layers_forward_on_arrays_and_variables(suffix, dtype, rng):
    g = cvgnn.random_graph(11, 2)
    layers = [getattr(cvgnn, "EquivariantLinear" + suffix)("3x1", "4x1", seed=1),
              getattr(cvgnn, "ComplexGCNConv" + suffix)("3x1", "4x1", seed=1),
              getattr(cvgnn, "ComplexGATConv" + suffix)("3x1", "2x1", seed=1, heads=2),
              getattr(cvgnn, "ComplexGATConv" + suffix)("3x1", "2x1", seed=1, heads=3, concat=False),
              getattr(cvgnn, "NormGate" + suffix)("3x1"),
              getattr(cvgnn, "ComplexSAGEConv" + suffix)(3, 4, seed=1),
              getattr(cvgnn, "OrderProduct" + suffix)("3x1")]
    x = random_complex(rng, (11, 3), dtype)
    for layer in layers:
        y = layer(x, g)
        assert y.dtype == dtype and y.shape == (11, layer.out_channels)
        v = layer.forward(cvgnn.Variable(x, requires_grad=True), g)
        np.testing.assert_array_equal(v.value, y)
        cvgnn.sum(cvgnn.abs2(v)).backward()  # gradients reach the parameters
        assert all(np.isfinite(p.grad).all() for p in layer.parameters())
        with pytest.raises(TypeError, match="dtype"):
            layer(x.astype(np.complex128 if dtype == np.complex64 else np.complex64), g)
        with pytest.raises(cvgnn.Error):
            layer(random_complex(rng, (11, 5), dtype), g)
    assert layers[2].out_channels == 4 and layers[3].out_channels == 2 and layers[6].out_orders == "9x2"
    relu = cvgnn.Activation64("relu", 2)
    np.testing.assert_array_equal(relu(np.array([[-1.0, 2.0]]), cvgnn.random_graph(1, 0)), [[0.0, 2.0]])


# ---- assert_equivariant ------------------------------------------------------------------------

def test_every_shipped_layer_passes_assert_equivariant(rng):
    gate_in = "1x0+2x1+1x-1+1x2"
    for g in graphs(10):
        n = g.num_nodes
        ga = g.with_edge_attributes(random_complex(rng, (g.num_edges, 2)), "1x0+1x1")
        cases = [
            (cvgnn.EquivariantLinear64(gate_in, "2x0+1x1+1x2", seed=n, bias=True), gate_in),
            (cvgnn.ComplexGCNConv64(gate_in, "1x0+3x1+1x-1", seed=n, bias=True), gate_in),
            (cvgnn.ComplexGATConv64(gate_in, "1x0+1x1+1x2", seed=n, heads=3, self_loops=True), gate_in),
            (cvgnn.ComplexGATConv64(gate_in, "2x1", seed=n, heads=2, concat=False, bias=True), gate_in),
            (cvgnn.NormGate64(gate_in), gate_in),
            (cvgnn.ComplexSAGEConv64(3, 5, seed=n), "3x1"),
        ]
        for layer, orders in cases:
            x = random_complex(rng, (n, cvgnn.RotationOrders(orders).dim))
            result = cvgnn.assert_equivariant(layer, x, ga, trials=3, seed=n)
            assert result.max_error <= result.tolerance == 1e-10
        # Products add orders: pass the output orders by hand.
        prod = cvgnn.OrderProduct64("1x1+1x-1")
        r = cvgnn.assert_equivariant(prod, random_complex(rng, (n, 2)), g, "1x1+1x-1", prod.out_orders)
        assert r.frame_error <= 1e-10


def conditioned_layers(suffix="64", seed=0):
    """The edge-conditioned layers, chained: 3 order-1 channels in, 1 out."""
    ns = {name: getattr(cvgnn, name + suffix) for name in
          ["SO2TensorProductConv", "SO2Conv", "InvariantGatedConv", "PairAttentionConv", "NormGate"]}
    return [
        ns["SO2TensorProductConv"]("3x1", "2x0+2x1+1x2", seed=seed, max_power=1,
                                   radial="bessel:6:2", radial_hidden=[8]),
        ns["PairAttentionConv"]("2x0+2x1+1x2", "1x0+1x1", heads=2, seed=seed + 1),
        ns["NormGate"]("1x0+1x1+1x0+1x1"),
        ns["InvariantGatedConv"]("1x0+1x1+1x0+1x1", "2x1+1x0", seed=seed + 2, hidden=[8],
                                 use_lengths=True, radial="gaussian:4:2", aggregation="sum"),
        ns["SO2Conv"]("2x1+1x0", "1x1", seed=seed + 3, max_order_change=1, radial="bessel:6:2",
                      radial_hidden=[8]),
    ]


def with_relative_positions(g, rng):
    """The graph with edge attribute 0 a relative position r_ij (order 1, receiver's frame)."""
    return g.with_edge_attributes(random_complex(rng, (g.num_edges, 1)), "1x1")


def test_edge_conditioned_layers_pass_assert_equivariant(rng):
    for g in graphs(20):
        ga = with_relative_positions(g, rng)
        for layer in conditioned_layers(seed=g.num_nodes):
            x = random_complex(rng, (g.num_nodes, layer.in_orders.dim))
            result = cvgnn.assert_equivariant(layer, x, ga, trials=3, seed=g.num_nodes)
            assert result.max_error <= result.tolerance == 1e-10, type(layer).__name__


def test_edge_conditioned_layers_need_the_relative_position(rng):
    layer = cvgnn.SO2TensorProductConv64("2x1", "2x1")
    g = cvgnn.random_graph(6, 3)
    with pytest.raises(cvgnn.Error, match="relative position"):
        layer(random_complex(rng, (6, 2)), g)
    with pytest.raises(cvgnn.Error, match="no path reaches the output order 3"):
        cvgnn.SO2TensorProductConv64("2x1", "1x3", max_power=1)
    with pytest.raises(ValueError, match="mean.*sum"):
        cvgnn.SO2Conv64("2x1", "2x1", aggregation="max")
    with pytest.raises(cvgnn.Error, match="names no basis"):
        cvgnn.InvariantGatedConv64("2x1", "2x1", radial="cosine:4:1")


@pytest.mark.parametrize("suffix,precision,dtype", [("", "float32", np.complex64), ("64", "float64", np.complex128)])
def test_edge_conditioned_sequential_files_round_trip_and_run_per_agent(suffix, precision, dtype,
                                                                        rng, tmp_path):
    layers = conditioned_layers(suffix, seed=3)
    model = getattr(cvgnn, "Sequential" + suffix)(layers)
    path = str(tmp_path / "conditioned.json")
    model.save(path)
    loaded, _ = cvgnn.load_model_file(path, precision)
    assert loaded.spec == model.spec
    stages = json.load(open(path))["spec"]["options"]
    assert stages["stage.0"].startswith("so2_tensor_product_conv in=3x1 out=2x0+2x1+1x2 max_power=1")
    assert stages["stage.4"].startswith("so2_conv in=2x1+1x0 out=1x1 max_order_change=1")
    g = with_relative_positions(cvgnn.random_graph(15, 2), rng)
    x = random_complex(rng, (15, 3), dtype)
    np.testing.assert_array_equal(loaded(x, g), model(x, g))
    np.testing.assert_allclose(cvgnn.run_agents(model, x, g), model(x, g),
                               rtol=1e-4 if suffix == "" else 1e-12,
                               atol=1e-5 if suffix == "" else 1e-12)


def test_models_pass_and_the_baseline_fails_assert_equivariant(rng):
    for g in graphs(20):
        n = g.num_nodes
        model, _ = toolkit_model("64", seed=n)
        x = random_complex(rng, (n, 3))
        r = cvgnn.assert_equivariant(model, x, g)  # orders default to 3x1 -> 1x1
        assert r.frame_error <= 1e-10 and r.permutation_error <= 1e-10
        r32 = cvgnn.assert_equivariant(toolkit_model("", seed=n)[0], x.astype(np.complex64), g)
        assert r32.tolerance == 1e-4 and r32.max_error <= 1e-4
        assert cvgnn.assert_equivariant(cvgnn.InvariantGNN64(6, 3, seed=n), x, g).max_error <= 1e-10
    g = cvgnn.random_graph(14, 3, isolated_fraction=0.0)
    baseline = cvgnn.BaselineGNN64(8, 2, seed=1)
    # Real features are order 0: the baseline would have to be invariant, and it sees raw angles.
    with pytest.raises(cvgnn.Error, match="not equivariant under frame changes"):
        cvgnn.assert_equivariant(baseline, rng.standard_normal((14, 6)), g)
    # It is still permutation-equivariant (a GNN), which the check confirms on its own.
    r = cvgnn.assert_equivariant(baseline, rng.standard_normal((14, 6)), g, frames=False)
    assert r.permutation_error <= 1e-10 and r.frame_error == 0
    # Read as re/im pairs of order-1 features, it fails too.
    with pytest.raises(AssertionError, match="not frame-equivariant"):
        cvgnn.assert_invariant(baseline, rng.standard_normal((14, 6)), g)


def test_assert_equivariant_catches_broken_callables(rng):
    g = cvgnn.random_graph(12, 5, isolated_fraction=0.0)
    x = random_complex(rng, (12, 2))
    lin = cvgnn.EquivariantLinear64("2x1", "2x1", seed=3)
    r = cvgnn.assert_equivariant(lambda a, graph: lin(a, graph), x, g, "2x1", "2x1")
    assert r.max_error <= 1e-10
    with pytest.raises(cvgnn.Error, match="frame changes") as e:
        cvgnn.assert_equivariant(lambda a, graph: lin(a, graph) + 1.0, x, g, "2x1", "2x1", seed=7)
    assert "seed 7" in str(e.value)
    with pytest.raises(cvgnn.Error, match="node permutations"):
        cvgnn.assert_equivariant(lambda a, graph: np.ascontiguousarray(a[::-1]), x, g, "2x1", "2x1")
    # The orders matter: an order-1 identity is not an order-2 map.
    with pytest.raises(cvgnn.Error):
        cvgnn.assert_equivariant(lambda a, graph: a.copy(), x, g, "2x1", "2x2")
    with pytest.raises(TypeError, match="does not take"):
        cvgnn.assert_equivariant(lin, x.astype(np.complex64), g)
    with pytest.raises(cvgnn.Error, match="x must be"):
        cvgnn.assert_equivariant(lin, x, g, "3x1", "2x1")


# ---- Sequential, model files, the registry -----------------------------------------------------

def test_sequential_shares_its_layers_and_runs_per_agent(rng):
    model, layers = toolkit_model("64", seed=2)
    g = cvgnn.random_graph(15, 8)
    x = random_complex(rng, (15, 3))
    h = x
    for layer in layers:
        h = layer(h, g)
    np.testing.assert_array_equal(model(x, g), h)
    assert model.spec.arch == "sequential" and model.num_stages == 6 and len(model) == 6
    assert model.layers[1] is layers[1] and model[3] is layers[3]
    assert [n for n, _ in model.named_parameters()][:3] == ["0.weight", "0.bias", "1.bias"]
    assert model.parameter_count == sum(layer.parameter_count for layer in layers)
    before = model(x, g)
    layers[-1].weight.value[...] *= 2.0  # the last stage is linear
    np.testing.assert_allclose(model(x, g), 2.0 * before, rtol=1e-12)
    for seed, gg in enumerate(graphs(30)):
        xx = random_complex(rng, (gg.num_nodes, 3))
        np.testing.assert_allclose(cvgnn.run_agents(model, xx, gg), model(xx, gg), rtol=1e-10, atol=1e-12)
    with pytest.raises(cvgnn.Error, match="takes 4 channels"):
        cvgnn.Sequential64([cvgnn.NormGate64("3x1"), cvgnn.NormGate64("4x1")])
    with pytest.raises(cvgnn.Error, match="cannot rebuild"):
        cvgnn.Sequential64([cvgnn.OrderProduct64("2x0")])
    with pytest.raises(TypeError):
        cvgnn.Sequential64([cvgnn.NormGate("3x1")])  # a float32 layer in a float64 model


def test_run_agents_for_the_real_baseline(rng):
    model = cvgnn.BaselineGNN64(5, 3, seed=4)
    for g in graphs(40):
        x = rng.standard_normal((g.num_nodes, 6))
        np.testing.assert_allclose(cvgnn.run_agents(model, x, g), model(x, g), rtol=1e-10, atol=1e-12)


def test_sequential_trains(rng):
    model, _ = toolkit_model("", seed=5)
    g = cvgnn.random_graph(20, 3)
    x = random_complex(rng, (20, 3), np.complex64)
    target = random_complex(rng, (20, 1), np.complex64)
    opt = cvgnn.Adam(model, lr=1e-2)
    losses = [model.train_step(opt, x, g, target) for _ in range(30)]
    assert losses[-1] < 0.9 * losses[0]
    # A 3x1 -> 1x1 float32 model is a swarm policy like the paper's.
    policy = cvgnn.GnnPolicy(model, 2.0)
    assert policy.action_scale == 2.0


@pytest.mark.parametrize("suffix,precision,dtype", [("", "float32", np.complex64), ("64", "float64", np.complex128)])
def test_sequential_model_files_round_trip(suffix, precision, dtype, rng, tmp_path):
    model, _ = toolkit_model(suffix, seed=7)
    path = str(tmp_path / "seq.json")
    model.save(path, metadata={"trained_by": "a notebook", "episodes": 12})
    loaded, meta = cvgnn.load_model_file(path, precision)
    assert type(loaded) is type(model) and loaded.spec == model.spec
    assert meta == {"trained_by": "a notebook", "episodes": 12.0}
    g = cvgnn.random_graph(13, 1)
    x = random_complex(rng, (13, 3), dtype)
    np.testing.assert_array_equal(loaded(x, g), model(x, g))
    for (na, a), (nb, b) in zip(loaded.named_parameters(), model.named_parameters()):
        assert na == nb
        np.testing.assert_array_equal(a.value, b.value)
    again = cvgnn.model_from_json(model.to_json(), precision)
    np.testing.assert_array_equal(again(x, g), model(x, g))
    spec = json.load(open(path))["spec"]
    assert spec["arch"] == "sequential" and spec["layers"] == 6
    assert spec["options"]["stage.3"].startswith("gat_conv in=4x1 head=2x1 heads=2 concat=1")
    # load_parameters copies the weights into an existing module of the same shape.
    fresh, _ = toolkit_model(suffix, seed=99)
    fresh.load_parameters(path)
    np.testing.assert_array_equal(fresh(x, g), model(x, g))


def test_tampered_and_unregistered_model_files_are_refused(tmp_path):
    model, _ = toolkit_model("64", seed=1)
    doc = json.loads(model.to_json())

    def write(d):
        path = str(tmp_path / "bad.json")
        with open(path, "w") as f:
            json.dump(d, f)
        return path

    bad = json.loads(json.dumps(doc))
    bad["spec"]["arch"] = "my_gat"
    with pytest.raises(cvgnn.Error, match="unknown architecture \"my_gat\""):
        cvgnn.load_model(write(bad))
    bad = json.loads(json.dumps(doc))
    bad["spec"]["options"]["stage.2"] = "norm_gate"
    with pytest.raises(cvgnn.Error, match="needs orders="):
        cvgnn.load_model(write(bad), "float64")
    bad = json.loads(json.dumps(doc))
    bad["spec"]["options"]["stage.2"] = "warp_drive orders=4x1"
    with pytest.raises(cvgnn.Error, match="unknown stage kind"):
        cvgnn.load_model(write(bad), "float64")
    bad = json.loads(json.dumps(doc))
    bad["spec"]["options"]["stage.0"] = "equivariant_linear in=3x1 out=100000x1 bias=1"
    bad["spec"]["options"]["stage.1"] = "gcn_conv in=100000x1 out=100000x1 bias=1"
    with pytest.raises(cvgnn.Error, match="more than the limit"):  # refused before it is built
        cvgnn.load_model(write(bad), "float64")
    bad = json.loads(json.dumps(doc))
    bad["spec"]["options"]["stage.5"] = "equivariant_linear in=4x1 out=2x1 bias=0"
    with pytest.raises(cvgnn.Error):
        cvgnn.load_model(write(bad), "float64")
    with pytest.raises(cvgnn.Error, match="the caller feeds 4"):
        cvgnn.load_model(write(doc), "float64", in_channels=4)
    assert cvgnn.load_model(write(doc), "float64", in_channels=3, out_channels=1, complex_features=True)


def test_registry_and_model_spec(tmp_path):
    names = cvgnn.registered_architectures()
    assert names == sorted(names) and {"invariant", "baseline", "sequential"} <= set(names)
    assert cvgnn.is_registered_architecture("invariant") and not cvgnn.is_registered_architecture("my_gat")
    spec = cvgnn.ModelSpec("invariant", 3, 1, width=8, layers=2)
    assert (spec.arch, spec.in_channels, spec.out_channels, spec.width, spec.layers) == ("invariant", 3, 1, 8, 2)
    assert spec["in"] == 3 and spec.options == {} and str(spec) == "invariant 3->8->1, 2 layers"
    assert spec == {"arch": "invariant", "in": 3, "width": 8, "layers": 2, "out": 1}
    assert spec == cvgnn.ModelSpec({"arch": "invariant", "in": 3, "out": 1, "width": 8, "layers": 2})
    with_options = cvgnn.ModelSpec("x", 1, 1, options={"heads": 4, "norm": "gcn"})
    assert with_options.options == {"heads": 4.0, "norm": "gcn"} and with_options != spec
    with pytest.raises(TypeError, match="number or a string"):
        cvgnn.ModelSpec("x", 1, 1, options={"flag": True})
    with pytest.raises(ValueError, match="unknown key"):
        cvgnn.make_model({"arch": "invariant", "in": 3, "out": 1, "wdth": 8})
    model = cvgnn.make_model(spec, "float64")
    assert type(model) is cvgnn.InvariantGNN64 and model.spec == spec
    with pytest.raises(cvgnn.Error, match="unknown architecture"):
        cvgnn.make_model(cvgnn.ModelSpec("my_gat", 3, 1))
    with pytest.raises(TypeError, match="number or a string"):
        model.save(str(tmp_path / "m.json"), metadata={"bad": [1, 2]})
