"""PyTorch interop: modules from model files, and cvgnn's layers as autograd Functions checked
with torch.autograd.gradcheck in double precision. Skipped when torch is not importable."""
import numpy as np
import pytest

import cvgnn
from conftest import random_complex, torch_or_skip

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
