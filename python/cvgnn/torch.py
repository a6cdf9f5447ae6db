"""PyTorch interop (needs torch; `import cvgnn.torch`).

* module_from_model_file(path): a plain torch.nn.Module computing the same outputs as the cvgnn
  model in the file (parameters named as in the file: convs.0.weight, activations.0.bias, ...).
* ComplexSAGEConvFunction, PhaseAmplitudeTanhFunction, InvariantGNNFunction: torch.autograd.Function
  wrappers whose forward and backward run in cvgnn, and the modules CvgnnComplexSAGEConv and
  CvgnnModel built on them, so a PyTorch model can call cvgnn's layers with gradients flowing.

Gradients follow PyTorch's convention on both sides (SPEC.md section 3: grad = dL/dRe + i dL/dIm),
so cvgnn's backward results are handed to torch unchanged. Tensors cross by NumPy: torch -> cvgnn
copies once (into the cvgnn Variable), cvgnn -> torch shares the NumPy array cvgnn returns.
Everything runs on the CPU; complex64 / float32 inputs use cvgnn's single-precision code,
complex128 / float64 the double-precision code.
"""

import json

import numpy as np
import torch as _torch

from . import _cvgnn

__all__ = [
    "GraphTensors", "graph_tensors", "ComplexSAGEConv", "PhaseAmplitudeTanh", "InvariantGNN",
    "SAGEConv", "BaselineGNN", "module_from_model_file", "copy_parameters_to_cvgnn",
    "ComplexSAGEConvFunction", "PhaseAmplitudeTanhFunction", "InvariantGNNFunction",
    "CvgnnComplexSAGEConv", "CvgnnModel",
]

_COMPLEX_OF = {_torch.float32: _torch.complex64, _torch.float64: _torch.complex128}


class GraphTensors:
    """A cvgnn.Graph's edges as torch tensors: src, dst (int64), rot (complex), phi (real) and the
    mean divisor 1 / max(in_degree, 1) per node."""

    def __init__(self, graph, dtype=_torch.float32):
        self.graph = graph  # the cvgnn.Graph, for the autograd Functions
        self.num_nodes = graph.num_nodes
        self.src = _torch.from_numpy(np.array(graph.src, dtype=np.int64))
        self.dst = _torch.from_numpy(np.array(graph.dst, dtype=np.int64))
        complex_dtype = _COMPLEX_OF[dtype]
        self.rot = None if graph.rotations is None else _torch.from_numpy(np.array(graph.rotations)).to(complex_dtype)
        self.phi = None if graph.angles is None else _torch.from_numpy(np.array(graph.angles)).to(dtype)
        count = _torch.bincount(self.dst, minlength=self.num_nodes).clamp(min=1).to(dtype)
        self.inv_count = (1.0 / count)[:, None]

    def mean(self, messages):
        """mean_{j -> i} of per-edge rows, 0 for a node without incoming edges."""
        out = _torch.zeros((self.num_nodes,) + tuple(messages.shape[1:]), dtype=messages.dtype)
        return out.index_add(0, self.dst, messages) * self.inv_count


def graph_tensors(graph, dtype=_torch.float32):
    return graph if isinstance(graph, GraphTensors) else GraphTensors(graph, dtype)


def _cvgnn_graph(graph):
    return graph.graph if isinstance(graph, GraphTensors) else graph


def _real_dtype(t):
    return {_torch.complex64: _torch.float32, _torch.complex128: _torch.float64}.get(t.dtype, t.dtype)


# ---- plain PyTorch versions of cvgnn's models ----------------------------------------------------

class ComplexSAGEConv(_torch.nn.Module):
    """y_i = W [x_i ; mean_{j->i} rot_ij x_j], complex W [2 in, out], no bias."""

    def __init__(self, weight):
        super().__init__()
        self.weight = _torch.nn.Parameter(weight)

    def forward(self, x, graph):
        g = graph_tensors(graph, _real_dtype(x))
        a = g.mean(g.rot[:, None] * x[g.src])
        return _torch.cat([x, a], dim=1) @ self.weight


class PhaseAmplitudeTanh(_torch.nn.Module):
    """sigma(c) = exp(i theta) tanh(|c| + b) c / |c|, sigma(0) = 0."""

    def __init__(self, bias, phase):
        super().__init__()
        self.bias = _torch.nn.Parameter(bias)
        self.phase = _torch.nn.Parameter(phase)

    def forward(self, c):
        u = _torch.polar(_torch.ones_like(self.phase), self.phase)
        return u * _torch.tanh(c.abs() + self.bias) * _torch.sgn(c)


class InvariantGNN(_torch.nn.Module):
    """cvgnn's InvariantGNN in PyTorch: convs with PhaseAmplitudeTanh between them."""

    def __init__(self, named):
        super().__init__()
        layers = sum(1 for name in named if name.endswith(".weight"))
        self.convs = _torch.nn.ModuleList(ComplexSAGEConv(named["convs.%d.weight" % l]) for l in range(layers))
        self.activations = _torch.nn.ModuleList(
            PhaseAmplitudeTanh(named["activations.%d.bias" % l], named["activations.%d.phase" % l])
            for l in range(layers - 1))

    def forward(self, x, graph):
        g = graph_tensors(graph, _real_dtype(x))
        for l, conv in enumerate(self.convs):
            x = conv(x, g)
            if l < len(self.activations):
                x = self.activations[l](x)
        return x


class SAGEConv(_torch.nn.Module):
    """y_i = W [x_i ; mean_{j->i} x_j ; mean_{j->i} phi_ij] + b."""

    def __init__(self, weight, bias):
        super().__init__()
        self.weight = _torch.nn.Parameter(weight)
        self.bias = _torch.nn.Parameter(bias)

    def forward(self, x, g, angle_mean):
        a = g.mean(x[g.src])
        return _torch.cat([x, a, angle_mean], dim=1) @ self.weight + self.bias


class BaselineGNN(_torch.nn.Module):
    """cvgnn's real BaselineGNN in PyTorch: SAGEConv with the edge angle, tanh between layers."""

    def __init__(self, named):
        super().__init__()
        layers = sum(1 for name in named if name.endswith(".weight"))
        self.convs = _torch.nn.ModuleList(
            SAGEConv(named["convs.%d.weight" % l], named["convs.%d.bias" % l]) for l in range(layers))

    def forward(self, x, graph):
        g = graph_tensors(graph, x.dtype)
        angle_mean = g.mean(g.phi[:, None])
        for l, conv in enumerate(self.convs):
            x = conv(x, g, angle_mean)
            if l + 1 < len(self.convs):
                x = _torch.tanh(x)
        return x


def module_from_model_file(path, precision=None):
    """A torch.nn.Module with the architecture and weights of a cvgnn model file of the paper's
    architectures (invariant, baseline; other architectures raise ValueError).

    precision: "float32" or "float64" (default: the file's). The module's forward(x, graph) takes
    a torch tensor x ([N, in], complex for the invariant model, real for the baseline) and a
    cvgnn.Graph (or GraphTensors); it has .spec and .metadata from the file. Its parameter names
    (and state_dict keys) are the file's; torch lists all convs before the activations, where
    cvgnn interleaves them, so match parameters by name.
    """
    # The library reads and validates the file first, so a malformed one raises cvgnn.Error
    # naming it; only then is its precision read here.
    model, metadata = _cvgnn.load_model_file(path, precision or "float64")
    if precision is None:
        with open(path, encoding="utf-8") as f:
            precision = json.load(f).get("precision", "float32")
        if precision != "float64":
            model, metadata = _cvgnn.load_model_file(path, precision)
    named = {name: _torch.from_numpy(p.numpy()) for name, p in model.named_parameters()}
    spec = model.spec
    if spec["arch"] not in ("invariant", "baseline"):
        raise ValueError("module_from_model_file rebuilds the paper's architectures (invariant, baseline) in "
                         "PyTorch; %s holds a \"%s\" model (use cvgnn.load_model for it)" % (path, spec["arch"]))
    module = InvariantGNN(named) if spec["arch"] == "invariant" else BaselineGNN(named)
    module.spec, module.metadata = spec, metadata
    return module


def copy_parameters_to_cvgnn(module, model):
    """Copies a torch module's parameters into a cvgnn model of the same architecture (by name)."""
    params = dict(module.named_parameters())
    for name, variable in model.named_parameters():
        np.copyto(variable.value, params[name].detach().cpu().numpy())


# ---- cvgnn's layers as autograd Functions --------------------------------------------------------

def _to_cvgnn(t, requires_grad):
    return _cvgnn.Variable(t.detach().cpu().contiguous().numpy(), requires_grad=requires_grad)


def _grad_or_none(v, needed):
    if not needed or v.grad is None:
        return None
    return _torch.from_numpy(np.array(v.grad))


def _backward(ctx, grad_output, inputs):
    # torch may run backward through the same graph more than once (retain_graph, gradcheck):
    # cvgnn keeps its graph as long as ctx does, and each pass starts from zero gradients.
    out = ctx.cvgnn_output
    for v in inputs:
        v.zero_grad()
    if out.requires_grad:
        out.backward(grad_output.detach().cpu().contiguous().numpy(), retain_graph=True)


class ComplexSAGEConvFunction(_torch.autograd.Function):
    """ComplexSAGEConvFunction.apply(x, weight, graph): cvgnn's ComplexSAGEConv forward and backward.
    x [N, in] and weight [2 in, out] complex (complex64 or complex128), graph a cvgnn.Graph."""

    @staticmethod
    def forward(ctx, x, weight, graph):
        xv = _to_cvgnn(x, ctx.needs_input_grad[0])
        wv = _to_cvgnn(weight, ctx.needs_input_grad[1])
        out = _cvgnn.complex_sage_conv(xv, wv, _cvgnn_graph(graph))
        ctx.cvgnn_inputs, ctx.cvgnn_output = (xv, wv), out
        return _torch.from_numpy(out.numpy())

    @staticmethod
    @_torch.autograd.function.once_differentiable
    def backward(ctx, grad_output):
        xv, wv = ctx.cvgnn_inputs
        _backward(ctx, grad_output, (xv, wv))
        return _grad_or_none(xv, ctx.needs_input_grad[0]), _grad_or_none(wv, ctx.needs_input_grad[1]), None


class PhaseAmplitudeTanhFunction(_torch.autograd.Function):
    """PhaseAmplitudeTanhFunction.apply(c, bias, phase): cvgnn's fused activation."""

    @staticmethod
    def forward(ctx, c, bias, phase):
        vs = [_to_cvgnn(t, ctx.needs_input_grad[k]) for k, t in enumerate((c, bias, phase))]
        out = _cvgnn.phase_amplitude_tanh(*vs)
        ctx.cvgnn_inputs, ctx.cvgnn_output = vs, out
        return _torch.from_numpy(out.numpy())

    @staticmethod
    @_torch.autograd.function.once_differentiable
    def backward(ctx, grad_output):
        _backward(ctx, grad_output, ctx.cvgnn_inputs)
        return tuple(_grad_or_none(v, ctx.needs_input_grad[k]) for k, v in enumerate(ctx.cvgnn_inputs))


class InvariantGNNFunction(_torch.autograd.Function):
    """InvariantGNNFunction.apply(x, graph, model, *parameters): the whole InvariantGNN forward and
    backward in cvgnn. `model` (a cvgnn InvariantGNN or InvariantGNN64 of x's precision) gives the
    architecture; `parameters` are torch tensors in model.named_parameters() order."""

    @staticmethod
    def forward(ctx, x, graph, model, *parameters):
        xv = _to_cvgnn(x, ctx.needs_input_grad[0])
        pv = [_to_cvgnn(p, ctx.needs_input_grad[3 + k]) for k, p in enumerate(parameters)]
        out = model.forward_with(pv, xv, _cvgnn_graph(graph))
        ctx.cvgnn_inputs, ctx.cvgnn_output = (xv, pv), out
        return _torch.from_numpy(out.numpy())

    @staticmethod
    @_torch.autograd.function.once_differentiable
    def backward(ctx, grad_output):
        xv, pv = ctx.cvgnn_inputs
        _backward(ctx, grad_output, [xv, *pv])
        grads = [_grad_or_none(v, ctx.needs_input_grad[3 + k]) for k, v in enumerate(pv)]
        return (_grad_or_none(xv, ctx.needs_input_grad[0]), None, None, *grads)


class CvgnnComplexSAGEConv(_torch.nn.Module):
    """A torch layer running cvgnn's ComplexSAGEConv (weight initialised by cvgnn from `seed`)."""

    def __init__(self, in_channels, out_channels, seed=0, dtype=_torch.complex64):
        super().__init__()
        layer = (_cvgnn.ComplexSAGEConv if dtype == _torch.complex64 else _cvgnn.ComplexSAGEConv64)(
            in_channels, out_channels, seed)
        self.weight = _torch.nn.Parameter(_torch.from_numpy(layer.weight.numpy()))

    def forward(self, x, graph):
        return ComplexSAGEConvFunction.apply(x, self.weight, graph)


class CvgnnModel(_torch.nn.Module):
    """A torch module whose forward and backward are a cvgnn InvariantGNN's, with the weights as
    torch Parameters (initialised from `model`, named like its parameters with '.' -> '_')."""

    def __init__(self, model):
        super().__init__()
        if model.spec["arch"] != "invariant":
            raise ValueError("CvgnnModel wraps an InvariantGNN, got %s" % model.spec["arch"])
        self.model = model
        self.names = []
        for name, variable in model.named_parameters():
            key = name.replace(".", "_")
            self.register_parameter(key, _torch.nn.Parameter(_torch.from_numpy(variable.numpy())))
            self.names.append(key)

    def forward(self, x, graph):
        return InvariantGNNFunction.apply(x, graph, self.model, *[getattr(self, k) for k in self.names])
