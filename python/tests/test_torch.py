"""PyTorch interop: modules from model files, and cvgnn's layers as autograd Functions checked
with torch.autograd.gradcheck in double precision. Skipped when torch is not importable."""
import numpy as np
import pytest

import cvgnn
from conftest import random_complex, torch_or_skip

import python_layers  # docs/examples (conftest puts it on the path)

torch, ct = torch_or_skip()


def test_module_from_model_file_matches_cvgnn(tmp_path, rng):
    for arch, cls in [("invariant", cvgnn.InvariantGNN), ("baseline", cvgnn.BaselineGNN),
                      ("invariant", cvgnn.InvariantGNN64)]:
        model = cls(8, 3, seed=2)
        path = str(tmp_path / ("%s.json" % arch))
        model.save(path, metadata={"action_scale": 10.0})
        module = ct.module_from_model_file(path)
        assert isinstance(module, torch.nn.Module)
        assert module.metadata == {"action_scale": 10.0} and module.spec == model.spec
        assert sorted(n for n, _ in module.named_parameters()) == sorted(n for n, _ in model.named_parameters())
        for seed in range(3):
            g = cvgnn.random_graph(25, seed)
            if arch == "invariant":
                dtype = np.complex64 if model.precision == "float32" else np.complex128
                x = random_complex(rng, (25, 3), dtype)
            else:
                x = rng.standard_normal((25, 6)).astype(np.float32)
            with torch.no_grad():
                y = module(torch.from_numpy(x), g).numpy()
            tol = 1e-5 if model.precision == "float32" else 1e-12
            np.testing.assert_allclose(y, model(x, g), rtol=tol, atol=tol)


def test_module_from_model_file_names_architectures_it_cannot_rebuild(tmp_path):
    model = cvgnn.Sequential([cvgnn.ComplexGCNConv("3x1", "1x1", seed=1)])
    path = str(tmp_path / "seq.json")
    model.save(path)
    with pytest.raises(ValueError, match="\"sequential\" model"):
        ct.module_from_model_file(path)


def test_module_gradients_match_cvgnn(tmp_path, rng):
    model = cvgnn.InvariantGNN64(6, 2, seed=4)
    path = str(tmp_path / "m.json")
    model.save(path)
    module = ct.module_from_model_file(path)
    g = cvgnn.random_graph(15, 1)
    x = random_complex(rng, (15, 3))
    target = random_complex(rng, (15, 1))
    loss = (module(torch.from_numpy(x), g) - torch.from_numpy(target)).abs().pow(2).mean()
    loss.backward()
    ours = cvgnn.mean_squared_modulus(model.forward(cvgnn.Variable(x), g), cvgnn.Variable(target))
    ours.backward()
    assert loss.item() == pytest.approx(ours.item(), rel=1e-12)
    torch_params = dict(module.named_parameters())
    for name, q in model.named_parameters():
        np.testing.assert_allclose(torch_params[name].grad.numpy(), q.grad, rtol=1e-10, atol=1e-12, err_msg=name)


def complex_input(rng, shape):
    return torch.from_numpy(random_complex(rng, shape)).requires_grad_(True)


def test_complex_sage_conv_function_gradcheck(rng):
    for seed in range(3):
        g = cvgnn.random_graph([1, 6, 9][seed], seed)  # includes a single node
        x = complex_input(rng, (g.num_nodes, 3))
        w = complex_input(rng, (6, 4))
        assert torch.autograd.gradcheck(lambda x, w: ct.ComplexSAGEConvFunction.apply(x, w, g), (x, w),
                                        eps=1e-6, atol=1e-7, rtol=1e-5)


def test_phase_amplitude_tanh_function_gradcheck(rng):
    c = complex_input(rng, (7, 3))
    bias = torch.from_numpy(rng.uniform(-0.5, 0.5, 3)).requires_grad_(True)
    phase = torch.from_numpy(rng.uniform(-3, 3, 3)).requires_grad_(True)
    assert torch.autograd.gradcheck(ct.PhaseAmplitudeTanhFunction.apply, (c, bias, phase), eps=1e-6, atol=1e-7)


def test_invariant_gnn_function_gradcheck(rng):
    model = cvgnn.InvariantGNN64(4, 3, seed=5)
    g = cvgnn.random_graph(8, 2)
    x = complex_input(rng, (8, 3))
    params = [torch.from_numpy(p.numpy()).requires_grad_(True) for p in model.parameters()]
    fn = lambda x, *ps: ct.InvariantGNNFunction.apply(x, g, model, *ps)  # noqa: E731
    assert torch.autograd.gradcheck(fn, (x, *params), eps=1e-6, atol=1e-7, rtol=1e-5)


def test_cvgnn_model_in_a_torch_training_loop_matches_pure_torch(tmp_path, rng):
    model = cvgnn.InvariantGNN64(6, 2, seed=7)
    path = str(tmp_path / "m.json")
    model.save(path)
    fast, reference = ct.CvgnnModel(model), ct.module_from_model_file(path)
    opt_fast = torch.optim.Adam(fast.parameters(), lr=1e-2)
    opt_ref = torch.optim.Adam(reference.parameters(), lr=1e-2)
    g = cvgnn.random_graph(20, 3)
    x = torch.from_numpy(random_complex(rng, (20, 3)))
    target = torch.from_numpy(random_complex(rng, (20, 1)))
    for _ in range(4):
        losses = []
        for module, opt in [(fast, opt_fast), (reference, opt_ref)]:
            opt.zero_grad()
            loss = (module(x, g) - target).abs().pow(2).mean()
            loss.backward()
            opt.step()
            losses.append(loss.item())
        assert losses[0] == pytest.approx(losses[1], rel=1e-10)
    ref = dict(reference.named_parameters())
    for name, _ in model.named_parameters():
        np.testing.assert_allclose(getattr(fast, name.replace(".", "_")).detach().numpy(),
                                   ref[name].detach().numpy(), rtol=1e-9, atol=1e-12, err_msg=name)


def test_torch_layer_composes_with_torch_ops(rng):
    layer = ct.CvgnnComplexSAGEConv(3, 5, seed=1, dtype=torch.complex128)
    g = cvgnn.random_graph(10, 4)
    x = complex_input(rng, (10, 3))
    y = torch.tanh(layer(x, g).abs()).sum()
    y.backward()
    assert x.grad is not None and layer.weight.grad.shape == (6, 5)
    # Single precision runs cvgnn's float32 code.
    single = ct.CvgnnComplexSAGEConv(3, 5, seed=1)
    out = single(x.detach().to(torch.complex64), g)
    assert out.dtype == torch.complex64
    np.testing.assert_allclose(out.detach().numpy(), layer(x, g).detach().numpy(), rtol=1e-4, atol=1e-5)


# ---- the generic bridge: any cvgnn layer or model as a torch module ------------------------------

ABSTRACT = {"Module", "ComplexLayer", "RealLayer", "GraphModel"}


def exported_modules():
    """Every concrete layer and model class cvgnn exports, by name without the "64" suffix."""
    names = set()
    for name in dir(cvgnn):
        cls = getattr(cvgnn, name)
        if isinstance(cls, type) and issubclass(cls, (cvgnn.Module, cvgnn.Module64)):
            base = name[:-2] if name.endswith("64") else name
            if base not in ABSTRACT:
                names.add(base)
    return names


def layer_factories(suffix):
    """A small instance of every exported layer and model (by name), for a graph whose edge
    attribute 0 is the relative position (order 1)."""
    ns = lambda name: getattr(cvgnn, name + suffix)  # noqa: E731
    edge = dict(radial="bessel:3:2", radial_hidden=[3])
    return {
        "ComplexSAGEConv": lambda: ns("ComplexSAGEConv")(2, 2, seed=1),
        "PhaseAmplitudeTanh": lambda: randomised(ns("PhaseAmplitudeTanh")(2)),
        "EquivariantLinear": lambda: ns("EquivariantLinear")("1x0+2x1", "1x0+1x1", seed=2, bias=True),
        "ComplexGCNConv": lambda: ns("ComplexGCNConv")("2x1", "2x1", seed=3, bias=True),
        "ComplexGATConv": lambda: ns("ComplexGATConv")("2x1", "1x1", seed=4, heads=2, self_loops=True, bias=True),
        "NormGate": lambda: randomised(ns("NormGate")("1x0+1x1")),
        "OrderProduct": lambda: ns("OrderProduct")("1x1", "1x1"),
        "Activation": lambda: ns("Activation")("tanh", 2),
        "SO2TensorProductConv": lambda: ns("SO2TensorProductConv")("2x1", "1x0+1x1", seed=5, max_power=1, **edge),
        "SO2Conv": lambda: ns("SO2Conv")("2x1", "1x1", seed=6, max_order_change=1, **edge),
        "InvariantGatedConv": lambda: ns("InvariantGatedConv")("2x1", "1x1", seed=7, hidden=[3], use_lengths=True,
                                                               radial="gaussian:3:2"),
        "PairAttentionConv": lambda: ns("PairAttentionConv")("2x1", "1x1", heads=2, seed=8),
        "InvariantGNN": lambda: randomised(ns("InvariantGNN")(3, 2, seed=9, in_features=2, out_features=1)),
        "BaselineGNN": lambda: ns("BaselineGNN")(3, 2, seed=10, in_features=2, out_features=2),
        "Sequential": lambda: ns("Sequential")([
            ns("ComplexGCNConv")("2x1", "2x1", seed=11),
            randomised(ns("NormGate")("2x1")),
            ns("SO2Conv")("2x1", "1x0+1x1", seed=12, **edge),
            ns("EquivariantLinear")("1x0+1x1", "1x1", seed=13),
        ]),
        # The bases of layers written in Python: one such layer each (complex and real).
        "MessagePassing": lambda: getattr(python_layers, "PythonGAT" + suffix)("2x1", "1x1", 2, seed=14),
        "RealMessagePassing": lambda: real_python_layer(ns("RealMessagePassing")),
    }


def real_python_layer(base):
    """A real layer written in Python: y_i = sum_{j -> i} sigmoid(x_j w) * x_j."""
    class Gated(base):
        def __init__(self):
            super().__init__("sum", "2x0")
            dtype = np.float64 if base is cvgnn.RealMessagePassing64 else np.float32
            self.w = self.register_parameter("w", np.array([[0.7], [-0.4]], dtype))

        def message(self, edges):
            x_j = edges.gather_source(edges.x)
            return cvgnn.RealMessage64.edges(cvgnn.sigmoid(x_j @ self.w) * x_j, "2x0") \
                if base is cvgnn.RealMessagePassing64 else \
                cvgnn.RealMessage.edges(cvgnn.sigmoid(x_j @ self.w) * x_j, "2x0")
    return Gated()


def randomised(module, seed=0):
    """The module with its real parameters (biases, phases, gate scales: zeros or ones as
    initialised) drawn at random, so that gradcheck sees a generic point."""
    rng = np.random.default_rng(seed)
    for _, p in module.named_parameters():
        if not np.iscomplexobj(p.value):
            p.value[...] = rng.uniform(-1, 1, p.value.shape)
    return module


def graph_with_isolated_node(num_nodes=6):
    """A random multigraph with frames, angles, relative positions and at least one isolated node."""
    for seed in range(100):
        g = cvgnn.random_graph(num_nodes, seed, mean_in_degree=1.5)
        ends = set(np.asarray(g.src)) | set(np.asarray(g.dst))
        if len(ends) < num_nodes and g.num_edges > 0:
            rng = np.random.default_rng(seed)
            return g.with_edge_attributes(random_complex(rng, (g.num_edges, 1)), "1x1")
    raise AssertionError("no graph with an isolated node")


def features(rng, module, num_nodes, dtype=None):
    complex_features = module.complex_features
    dtype = dtype or {("float64", True): np.complex128, ("float64", False): np.float64,
                      ("float32", True): np.complex64, ("float32", False): np.float32}[
        (module.precision, complex_features)]
    shape = (num_nodes, module.in_channels)
    x = random_complex(rng, shape, dtype) if complex_features else rng.standard_normal(shape).astype(dtype)
    return torch.from_numpy(x)


def registry_models(tmp_path):
    """One float64 model of every registered architecture, saved and loaded back through the bridge."""
    made = {
        "invariant": lambda: randomised(cvgnn.InvariantGNN64(3, 2, seed=1, in_features=2, out_features=1)),
        "baseline": lambda: cvgnn.BaselineGNN64(3, 2, seed=2, in_features=2, out_features=1),
        "sequential": lambda: layer_factories("64")["Sequential"](),
        "tensor_product": lambda: randomised(cvgnn.make_model(
            {"arch": "tensor_product", "in": 2, "width": 2, "layers": 2, "out": 1,
             "options": {"edge_orders": "1x1", "seed": 1}}, precision="float64")),
    }
    # A plugin loaded by another test of this process (test_plugin.py) brings its architecture.
    if "outside_gat" in cvgnn.registered_architectures():
        made["outside_gat"] = lambda: cvgnn.make_model(
            {"arch": "outside_gat", "in": 2, "width": 2, "layers": 1, "out": 1}, precision="float64")
    assert set(made) == set(cvgnn.registered_architectures()), "add the new architecture here"
    out = {}
    for arch, make in made.items():
        path = str(tmp_path / ("%s.json" % arch))
        make().save(path, metadata={"k": 1.0})
        out[arch] = ct.module_from_model_file(path, bridge=True)
        assert out[arch].spec["arch"] == arch and out[arch].metadata == {"k": 1.0}
    return out


def bridged_parameters(wrapper):
    return [wrapper.get_parameter(name) for name in wrapper.parameter_names]


def gradcheck_bridge(wrapper, x, graph, parameters=None):
    parameters = bridged_parameters(wrapper) if parameters is None else parameters
    module = wrapper.cvgnn_module
    fn = lambda x, *ps: ct.CvgnnFunction.apply(x, graph, module, *ps)  # noqa: E731
    return torch.autograd.gradcheck(fn, (x.requires_grad_(True), *parameters), eps=1e-6, atol=1e-7, rtol=1e-5)


def test_every_exported_layer_and_model_has_a_bridge_test():
    assert exported_modules() == set(layer_factories("")) == set(layer_factories("64"))


def test_bridge_gradcheck_for_every_layer_and_model(rng, tmp_path):
    g = graph_with_isolated_node()
    modules = {name: make() for name, make in layer_factories("64").items()}
    modules.update({"file:" + arch: m.cvgnn_module for arch, m in registry_models(tmp_path).items()})
    modules["Activation relu"] = cvgnn.Activation64("relu", 2)
    modules["Activation leaky_relu"] = cvgnn.Activation64("leaky_relu", 2, slope=0.1)
    modules["Activation sigmoid"] = cvgnn.Activation64("sigmoid", 2)
    for name, module in modules.items():
        wrapper = ct.Module(module)
        x = features(rng, module, g.num_nodes)
        # The same outputs as cvgnn's forward, bit for bit, with or without a recorded graph.
        y = wrapper(x.requires_grad_(True), g)
        np.testing.assert_array_equal(y.detach().numpy(), module(x.detach().numpy(), g), err_msg=name)
        with torch.no_grad():
            np.testing.assert_array_equal(wrapper(x, g).numpy(), y.detach().numpy(), err_msg=name)
        assert gradcheck_bridge(wrapper, x, g), name
        # Every parameter gets a gradient (the graph reaches them all).
        y.abs().sum().backward()
        for pname, p in wrapper.named_parameters():
            assert p.grad is not None and torch.isfinite(p.grad).all(), (name, pname)


def test_bridge_with_parameter_tensors_of_its_own(rng):
    # Tensors that are not the cvgnn parameters' memory are copied into the module at each forward,
    # and back before each backward (gradcheck's perturbations write others in between).
    g = graph_with_isolated_node()
    model = layer_factories("64")["InvariantGNN"]()
    params = [torch.from_numpy(p.numpy()).requires_grad_(True) for p in model.parameters()]
    x = features(rng, model, g.num_nodes)
    assert gradcheck_bridge(ct.Module(model), x, g, params)
    # A later forward with other values does not change an earlier forward's gradients.
    first = ct.CvgnnFunction.apply(x, g, model, *params).abs().sum()
    expected = torch.autograd.grad(first, params, retain_graph=True)
    ct.CvgnnFunction.apply(x, g, model, *[p.detach() * 2 for p in params])
    for a, b in zip(torch.autograd.grad(first, params), expected):
        np.testing.assert_array_equal(a.numpy(), b.numpy())


def test_bridge_parameters_share_memory_and_keep_cvgnn_names(tmp_path, rng):
    model = cvgnn.InvariantGNN64(4, 3, seed=1)
    wrapper = ct.Module(model)
    names = [name for name, _ in model.named_parameters()]
    assert wrapper.parameter_names == names
    assert sorted(n for n, _ in wrapper.named_parameters()) == sorted(names)
    assert sorted(wrapper.state_dict()) == sorted(names)
    for name, v in model.named_parameters():
        p = wrapper.get_parameter(name)
        assert p.dtype == (torch.complex128 if np.iscomplexobj(v.value) else torch.float64)
        with torch.no_grad():
            p.mul_(2)  # in place, as optimizers update
        np.testing.assert_array_equal(v.value, p.detach().numpy())
    # state_dicts cross between the bridge and the plain-PyTorch rebuild (the same names).
    path = str(tmp_path / "m.json")
    cvgnn.InvariantGNN64(4, 3, seed=2).save(path)
    plain = ct.module_from_model_file(path)
    wrapper.load_state_dict(plain.state_dict())
    g = graph_with_isolated_node()
    x = features(rng, model, g.num_nodes)
    with torch.no_grad():
        np.testing.assert_allclose(wrapper(x, g).numpy(), plain(x, g).numpy(), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(model(x.numpy(), g), cvgnn.load_model(path, "float64")(x.numpy(), g))
    flat = ct.CvgnnModel(model)
    assert flat.parameter_names == [n.replace(".", "_") for n in names] and flat.model is model


def test_adam_through_the_bridge_trains_the_cvgnn_module_like_cvgnn_adam(rng):
    layers = layer_factories("64")
    torch_side, cvgnn_side = layers["Sequential"](), layers["Sequential"]()
    wrapper = ct.Module(torch_side)
    g = graph_with_isolated_node(8)
    x = features(rng, torch_side, g.num_nodes)
    with torch.no_grad():
        target = 2 * wrapper(x, g)  # reachable: twice the last layer's weights
    start = [p.numpy() for p in torch_side.parameters()]
    opt = torch.optim.Adam(wrapper.parameters(), lr=3e-2)
    ours = cvgnn.Adam(cvgnn_side, lr=3e-2)
    losses = []
    for _ in range(30):
        opt.zero_grad()
        loss = (wrapper(x, g) - target).abs().pow(2).mean()
        loss.backward()
        opt.step()
        losses.append(loss.item())
        assert cvgnn_side.train_step(ours, x.numpy(), g, target.numpy()) == pytest.approx(losses[-1], rel=1e-9)
    assert losses[-1] < 0.5 * losses[0]
    for (name, a), b, s in zip(torch_side.named_parameters(), cvgnn_side.parameters(), start):
        np.testing.assert_array_equal(a.value, wrapper.get_parameter(name).detach().numpy())  # shared
        np.testing.assert_allclose(a.value, b.value, rtol=1e-8, atol=1e-10, err_msg=name)
        assert not np.array_equal(a.value, s), name


def test_user_written_sequential_in_a_torch_model(rng):
    # A toolkit chain in single precision between two torch layers, trained by torch.
    net = cvgnn.Sequential([cvgnn.ComplexGATConv("2x1", "2x1", seed=1, heads=2),
                            cvgnn.NormGate("4x1"), cvgnn.EquivariantLinear("4x1", "1x1", seed=2)])
    g = graph_with_isolated_node(8)

    class Hybrid(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.embed = torch.nn.Parameter(torch.eye(2, dtype=torch.complex64))
            self.gnn = ct.CvgnnModel(net)

        def forward(self, x, graph):
            return self.gnn(x @ self.embed, graph)

    model = Hybrid()
    x = features(rng, net, g.num_nodes)
    target = torch.from_numpy(random_complex(rng, (g.num_nodes, 1), np.complex64))
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    losses = []
    for _ in range(20):
        opt.zero_grad()
        loss = (model(x, g) - target).abs().pow(2).mean()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0]
    assert model.embed.grad is not None and not torch.equal(model.embed.detach(), torch.eye(2, dtype=torch.complex64))
    with torch.no_grad():
        np.testing.assert_allclose(model(x, g).numpy(), net((x @ model.embed).numpy(), g), rtol=1e-6, atol=1e-6)


def test_float32_path_matches_float64(rng):
    g = graph_with_isolated_node()
    single, double = layer_factories(""), layer_factories("64")
    for name in single:
        m32, m64 = single[name](), double[name]()
        for (pname, a), (_, b) in zip(m32.named_parameters(), m64.named_parameters()):
            a.value[...] = b.value  # the same weights in both precisions
        w32, w64 = ct.Module(m32), ct.Module(m64)
        x64 = features(rng, m64, g.num_nodes)
        x32 = x64.to(torch.complex64 if m32.complex_features else torch.float32).requires_grad_(True)
        y32, y64 = w32(x32, g), w64(x64.requires_grad_(True), g)
        assert y32.dtype == (torch.complex64 if m32.complex_features else torch.float32), name
        np.testing.assert_allclose(y32.detach().numpy(), y64.detach().numpy(), rtol=1e-4, atol=1e-4, err_msg=name)
        y32.abs().sum().backward()
        y64.abs().sum().backward()
        assert x32.grad.dtype == x32.dtype
        np.testing.assert_allclose(x32.grad.numpy(), x64.grad.numpy(), rtol=1e-3, atol=1e-3, err_msg=name)
        for pname in w32.parameter_names:
            p32, p64 = w32.get_parameter(pname), w64.get_parameter(pname)
            assert p32.grad.dtype == p32.dtype
            np.testing.assert_allclose(p32.grad.numpy(), p64.grad.numpy(), rtol=1e-3, atol=1e-3, err_msg=name)


def test_cvgnn_model_takes_any_model_and_graph_batches(rng, tmp_path):
    net = layer_factories("64")["Sequential"]()
    fast = ct.CvgnnModel(net)  # was: "CvgnnModel wraps an InvariantGNN, got sequential"
    graphs = [graph_with_isolated_node(5), graph_with_isolated_node(7)]
    batch = cvgnn.GraphBatch(graphs)
    x = features(rng, net, batch.num_nodes)
    np.testing.assert_array_equal(fast(x, batch).detach().numpy(), net(x.numpy(), batch.graph))
    np.testing.assert_array_equal(fast(x, ct.GraphTensors(batch.graph)).detach().numpy(),
                                  net(x.numpy(), batch.graph))
    path = str(tmp_path / "seq.json")
    net.save(path)
    loaded = ct.CvgnnModel(cvgnn.load_model(path, "float64"))
    np.testing.assert_array_equal(loaded(x, batch).detach().numpy(), net(x.numpy(), batch.graph))


def test_double_backward_is_refused_with_a_clear_error(rng):
    g = graph_with_isolated_node()
    wrapper = ct.Module(layer_factories("64")["InvariantGNN"]())
    x = features(rng, wrapper.cvgnn_module, g.num_nodes).requires_grad_(True)
    loss = wrapper(x, g).abs().pow(2).sum()
    gx, gw = torch.autograd.grad(loss, [x, wrapper.get_parameter("convs.0.weight")], create_graph=True)
    # The first derivatives are right and usable as values ...
    x2 = x.detach().requires_grad_(True)
    wrapper(x2, g).abs().pow(2).sum().backward()
    np.testing.assert_array_equal(gx.detach().numpy(), x2.grad.numpy())
    # ... but differentiating them again raises, by torch.autograd.grad and by backward.
    message = r"cvgnn's backward is not differentiable \(double backward / create_graph=True is not supported\)"
    with pytest.raises(RuntimeError, match=message):
        torch.autograd.grad(gx.abs().sum(), x)
    with pytest.raises(RuntimeError, match=message):
        (gx.abs().sum() + gw.abs().sum()).backward()
    with pytest.raises(RuntimeError, match=message):
        torch.autograd.gradgradcheck(lambda x: wrapper(x, g), (x,))
    # The single-op Functions refuse the same way.
    w = torch.from_numpy(random_complex(rng, (4, 2))).requires_grad_(True)
    y = ct.ComplexSAGEConvFunction.apply(x, w, g)
    gw, = torch.autograd.grad(y.abs().sum(), w, create_graph=True)
    with pytest.raises(RuntimeError, match=message):
        gw.abs().sum().backward()


def test_bridge_refuses_what_it_cannot_compute_right(rng):
    g = graph_with_isolated_node()
    model = cvgnn.InvariantGNN(4, 2, seed=1, in_features=2)
    wrapper = ct.Module(model)
    x = features(rng, model, g.num_nodes)
    with pytest.raises(TypeError, match="takes torch.complex64"):
        wrapper(x.to(torch.complex128), g)
    with pytest.raises(TypeError, match="graph must be a cvgnn.Graph"):
        wrapper(x, None)
    with pytest.raises(TypeError, match="expected a cvgnn layer or model"):
        ct.Module(torch.nn.Linear(2, 2))
    # An optimizer step between a forward and its backward: torch's in-place check refuses it.
    opt = torch.optim.SGD(wrapper.parameters(), lr=0.1)
    loss = wrapper(x, g).abs().sum()
    loss.backward(retain_graph=True)
    opt.step()
    with pytest.raises(RuntimeError, match="modified by an inplace operation"):
        loss.backward()
    # .double() leaves cvgnn's precision behind.
    with pytest.raises(TypeError, match="no longer matches cvgnn's precision"):
        wrapper.double()(x, g)
