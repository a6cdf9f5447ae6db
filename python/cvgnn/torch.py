"""PyTorch interop (needs torch; `import cvgnn.torch`).

* Module(cvgnn_module): any cvgnn layer or model (shipped or chained by the user, complex or real,
  float32 or float64) as a torch.nn.Module whose forward and backward run in cvgnn, through one
  generic autograd Function (CvgnnFunction); its torch Parameters share memory with the cvgnn
  parameters, so torch optimizers train the cvgnn module. CvgnnModel (flat parameter names) and
  CvgnnComplexSAGEConv are Modules too.
* module_from_model_file(path): a plain torch.nn.Module computing the same outputs as the cvgnn
  model in the file (parameters named as in the file: convs.0.weight, activations.0.bias, ...);
  bridge=True gives the Module of the loaded model instead, for any registered architecture.
* ComplexSAGEConvFunction, PhaseAmplitudeTanhFunction, InvariantGNNFunction: autograd Functions
  of single cvgnn ops on explicit weight tensors.

Gradients follow PyTorch's convention on both sides (SPEC.md section 3: grad = dL/dRe + i dL/dIm),
so cvgnn's backward results are handed to torch unchanged. Tensors cross by NumPy: torch -> cvgnn
copies once (into the cvgnn Variable), cvgnn -> torch copies the output once. Everything runs on
the CPU; complex64 / float32 inputs use cvgnn's single-precision code, complex128 / float64 the
double-precision code. cvgnn's backward is not differentiable again: double backward raises
RuntimeError (DOUBLE_BACKWARD_MESSAGE).
"""

import contextlib
import json
import threading

import numpy as np
import torch as _torch

from . import _cvgnn

__all__ = [
    "GraphTensors", "graph_tensors", "ComplexSAGEConv", "PhaseAmplitudeTanh", "InvariantGNN",
    "SAGEConv", "BaselineGNN", "module_from_model_file", "copy_parameters_to_cvgnn",
    "ComplexSAGEConvFunction", "PhaseAmplitudeTanhFunction", "InvariantGNNFunction",
    "CvgnnComplexSAGEConv", "CvgnnModel", "Module", "CvgnnFunction", "DOUBLE_BACKWARD_MESSAGE",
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


def module_from_model_file(path, precision=None, bridge=False):
    """A torch.nn.Module with the architecture and weights of a cvgnn model file of the paper's
    architectures (invariant, baseline; other architectures raise ValueError), or, with
    bridge=True, the Module (cvgnn's own forward and backward) of the file's model, for any
    registered architecture.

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
    spec = model.spec
    if bridge:
        module = Module(model)
    elif spec["arch"] not in ("invariant", "baseline"):
        raise ValueError("module_from_model_file rebuilds the paper's architectures (invariant, baseline) in "
                         "PyTorch; %s holds a \"%s\" model (pass bridge=True to run it through cvgnn)"
                         % (path, spec["arch"]))
    else:
        named = {name: _torch.from_numpy(p.numpy()) for name, p in model.named_parameters()}
        module = InvariantGNN(named) if spec["arch"] == "invariant" else BaselineGNN(named)
    module.spec, module.metadata = spec, metadata
    return module


def copy_parameters_to_cvgnn(module, model):
    """Copies a torch module's parameters into a cvgnn model of the same architecture (by name)."""
    params = dict(module.named_parameters())
    for name, variable in model.named_parameters():
        np.copyto(variable.value, params[name].detach().cpu().numpy())


# ---- any cvgnn module inside torch autograd ------------------------------------------------------

DOUBLE_BACKWARD_MESSAGE = (
    "cvgnn's backward is not differentiable (double backward / create_graph=True is not supported): "
    "the gradients cvgnn computes are constants to torch. Use finite differences of the first "
    "derivative, or, for the invariant and baseline architectures, the plain-PyTorch module of "
    "cvgnn.torch.module_from_model_file")

# cvgnn keeps gradients in its Variables: one backward at a time reads them (cvgnn's backward is
# serialised anyway, so this costs no parallelism). A forward that writes parameter values into a
# module holds it too, so that another thread cannot change them before that forward has run.
_LOCK = threading.Lock()

_TORCH_DTYPE = {np.dtype(np.float32): _torch.float32, np.dtype(np.float64): _torch.float64,
                np.dtype(np.complex64): _torch.complex64, np.dtype(np.complex128): _torch.complex128}


def _numpy_of(t, what):
    """A CPU tensor's values as a C-contiguous NumPy array (no copy when they already are one)."""
    if not isinstance(t, _torch.Tensor):
        raise TypeError("%s must be a torch.Tensor, got %s" % (what, type(t).__name__))
    if t.device.type != "cpu":
        raise ValueError("%s is on %s; cvgnn runs on the CPU (move it with .cpu())" % (what, t.device))
    # numpy() refuses tensors with a lazy conjugate or negation bit.
    return t.detach().resolve_conj().resolve_neg().contiguous().numpy()


def _graph_of(graph):
    if isinstance(graph, GraphTensors):
        return graph.graph
    if isinstance(graph, _cvgnn.GraphBatch):
        return graph.graph
    if isinstance(graph, _cvgnn.Graph):
        return graph
    raise TypeError("graph must be a cvgnn.Graph, GraphBatch or GraphTensors, got %s" % type(graph).__name__)


def _features_dtype(module):
    """The torch dtype of the module's input and output features."""
    complex_features = bool(module.complex_features)
    if module.precision == "float32":
        return _torch.complex64 if complex_features else _torch.float32
    return _torch.complex128 if complex_features else _torch.float64


def _check_module(module):
    if not isinstance(module, (_cvgnn.Module, _cvgnn.Module64)) or not hasattr(module, "complex_features"):
        raise TypeError("expected a cvgnn layer or model (a ComplexLayer, RealLayer or GraphModel), got %s"
                        % type(module).__name__)


def _check_input(module, x):
    if not isinstance(x, _torch.Tensor):
        raise TypeError("x must be a torch.Tensor, got %s" % type(x).__name__)
    want = _features_dtype(module)
    if x.dtype != want:
        raise TypeError("x has dtype %s; this %s cvgnn %s takes %s (use the %s classes for the other "
                        "precision)" % (x.dtype, module.precision, type(module).__name__, want,
                                        "64" if module.precision == "float32" else "unsuffixed"))


def _shares_memory(t, a):
    return t.data_ptr() == a.ctypes.data and t.is_contiguous() and not t.is_conj() and not t.is_neg()


def _module_parameters(module, parameters):
    """(name, Variable) of the module's parameters (named_parameters order), checked against the
    tensors meant to hold their values."""
    named = module.named_parameters()
    if len(parameters) != len(named):
        raise ValueError("the cvgnn %s has %d parameters, got %d tensors" % (
            type(module).__name__, len(named), len(parameters)))
    variables = []
    for (name, variable), p in zip(named, parameters):
        value = variable.value
        want = _TORCH_DTYPE[value.dtype]
        if not isinstance(p, _torch.Tensor):
            raise TypeError("parameter %s must be a torch.Tensor, got %s" % (name, type(p).__name__))
        if p.dtype != want:
            raise TypeError("parameter %s has dtype %s; the %s cvgnn %s needs %s (a module converted "
                            "with .double() / .float() no longer matches cvgnn's precision: wrap the "
                            "other precision's cvgnn module instead)" % (
                                name, p.dtype, module.precision, type(module).__name__, want))
        if tuple(p.shape) != value.shape:
            raise ValueError("parameter %s must have shape %s, got %s" % (name, value.shape, tuple(p.shape)))
        variables.append((name, variable))
    return variables


def _write_parameters(variables, parameters, which):
    """Copies parameters[k] into the cvgnn parameter variables[k] for each k in `which`."""
    for k in which:
        name, v = variables[k]
        np.copyto(v.value, _numpy_of(parameters[k], "parameter " + name))


class _DoubleBackwardRefused(_torch.autograd.Function):
    """Passes cvgnn's gradients on when torch records the backward (create_graph=True), linked to
    the tensors they depend on, so that differentiating them raises instead of silently treating
    them as constants."""

    @staticmethod
    def forward(ctx, count, *tensors):
        return tuple(tensors[:count])

    @staticmethod
    def backward(ctx, *grads):
        raise RuntimeError(DOUBLE_BACKWARD_MESSAGE)


def _refuse_double_backward(grads, links):
    if not _torch.is_grad_enabled():  # an ordinary backward: nothing records it
        return tuple(grads)
    links = [t for t in links if isinstance(t, _torch.Tensor) and t.requires_grad]
    present = [k for k, g in enumerate(grads) if g is not None]
    if not links or not present:
        return tuple(grads)
    guarded = _DoubleBackwardRefused.apply(len(present), *[grads[k] for k in present], *links)
    if isinstance(guarded, _torch.Tensor):
        guarded = (guarded,)
    out = list(grads)
    for k, g in zip(present, guarded):
        out[k] = g
    return tuple(out)


def _grad_or_none(v, needed):
    if not needed or v.grad is None:
        return None
    return _torch.from_numpy(np.array(v.grad))  # a copy: the next backward reuses cvgnn's buffer


class CvgnnFunction(_torch.autograd.Function):
    """CvgnnFunction.apply(x, graph, module, *parameters): the forward and backward of any cvgnn
    layer or model (complex or real, float32 or float64) as one torch autograd node.

    x: [N, in] features of the module's dtype (complex64 / float32 for the unsuffixed classes,
    complex128 / float64 for the 64 ones); graph: a cvgnn.Graph, GraphBatch or GraphTensors;
    parameters: one tensor per entry of module.named_parameters(), in that order, of its dtype and
    shape. The module computes with those values: a tensor that is not the parameter's own memory
    (a torch.from_numpy view of its .value) is copied into the module's parameter first, and again
    before the backward if another call wrote other values there since. The
    gradient of x and of every parameter is cvgnn's, handed over unchanged (both sides use
    grad = dL/dRe + i dL/dIm). Backward is not differentiable again (DOUBLE_BACKWARD_MESSAGE).
    """

    @staticmethod
    def forward(ctx, x, graph, module, *parameters):
        _check_module(module)
        _check_input(module, x)
        g = _graph_of(graph)
        variables = _module_parameters(module, parameters)
        features = _numpy_of(x, "x")
        copied = [k for k, ((_, v), p) in enumerate(zip(variables, parameters)) if not _shares_memory(p, v.value)]
        with _LOCK if copied else contextlib.nullcontext():
            _write_parameters(variables, parameters, copied)
            if not any(ctx.needs_input_grad):
                return _torch.from_numpy(module.forward(features, g))  # records no cvgnn graph
            xv = _cvgnn.Variable(features, requires_grad=ctx.needs_input_grad[0])
            out = module.forward(xv, g)
        ctx.cvgnn = (module, xv, variables, copied, out)
        ctx.x = x  # only to link a recorded backward to x (create_graph=True); cvgnn holds a copy
        # Saved so that torch refuses the backward if a parameter changed in place since (an
        # optimizer step): cvgnn's graph reads the shared memory.
        ctx.save_for_backward(*parameters)
        return _torch.from_numpy(out.numpy())

    @staticmethod
    def backward(ctx, grad_output):
        module, xv, variables, copied, out = ctx.cvgnn
        parameters = ctx.saved_tensors
        with _LOCK:
            # cvgnn's graph reads the module's parameters: they must hold this forward's values
            # again if a later call with other tensors (gradcheck's perturbations) wrote others.
            _write_parameters(variables, parameters, copied)
            # torch may run backward through the same graph more than once (retain_graph,
            # gradcheck): cvgnn keeps its graph as long as ctx does, and each pass starts from zero.
            xv.zero_grad()
            module.zero_grad()
            if out.requires_grad:
                out.backward(_numpy_of(grad_output, "grad_output"), retain_graph=True)
            grads = [_grad_or_none(xv, ctx.needs_input_grad[0]), None, None]
            grads += [_grad_or_none(v, ctx.needs_input_grad[3 + k]) for k, (_, v) in enumerate(variables)]
        return _refuse_double_backward(grads, [ctx.x, grad_output, *parameters])


class Module(_torch.nn.Module):
    """Module(cvgnn_module): any cvgnn layer or model as a torch.nn.Module whose forward and
    backward run in cvgnn (CvgnnFunction).

    forward(x, graph): x a torch tensor of the module's feature dtype, graph a cvgnn.Graph,
    GraphBatch or GraphTensors; returns a torch tensor. Under torch.no_grad() (or when nothing
    requires grad) it is cvgnn's plain forward, recording nothing.

    The cvgnn parameters are torch Parameters of this module under the same names: a name
    "convs.0.weight" is the Parameter `weight` of the submodule `convs.0`, so named_parameters()
    and state_dict() use cvgnn's (and model files') names. Each Parameter shares memory with the
    cvgnn parameter's .value, so a torch optimizer's in-place step trains the cvgnn module itself;
    a Parameter whose storage torch replaced is copied into cvgnn at each forward instead.
    """

    def __init__(self, module):
        super().__init__()
        _check_module(module)
        self.cvgnn_module = module
        self._torch_names = []
        for name, variable in module.named_parameters():
            self._torch_names.append(self._register(name, _torch.nn.Parameter(_torch.from_numpy(variable.value))))

    def _register(self, name, parameter):
        """Registers a cvgnn parameter; returns its torch name."""
        *path, leaf = name.split(".")
        owner = self
        for part in path:
            if part not in owner._modules:
                owner.add_module(part, _torch.nn.Module())
            owner = owner._modules[part]
        owner.register_parameter(leaf, parameter)
        return name

    @property
    def parameter_names(self):
        """The torch names of the cvgnn parameters, in cvgnn's named_parameters() order."""
        return list(self._torch_names)

    def forward(self, x, graph):
        parameters = [self.get_parameter(name) for name in self._torch_names]
        if not _torch.is_grad_enabled() and isinstance(x, _torch.Tensor):
            # Detached inputs make the Function run cvgnn's forward without recording a graph.
            x, parameters = x.detach(), [p.detach() for p in parameters]
        return CvgnnFunction.apply(x, graph, self.cvgnn_module, *parameters)

    def extra_repr(self):
        return repr(self.cvgnn_module)


class CvgnnModel(Module):
    """Module with the Parameters directly on the module, named like the cvgnn parameters with
    '.' -> '_' (convs_0_weight, ...); otherwise the same (any cvgnn layer or model)."""

    def _register(self, name, parameter):
        key = name.replace(".", "_")
        if key in self._parameters:
            raise ValueError("CvgnnModel: cvgnn parameters %s and another one both map to %s; use "
                             "cvgnn.torch.Module, which keeps cvgnn's names" % (name, key))
        self.register_parameter(key, parameter)
        return key

    @property
    def model(self):
        return self.cvgnn_module

    @property
    def names(self):
        return self.parameter_names


class CvgnnComplexSAGEConv(Module):
    """A torch layer running cvgnn's ComplexSAGEConv (weight initialised by cvgnn from `seed`)."""

    def __init__(self, in_channels, out_channels, seed=0, dtype=_torch.complex64):
        cls = _cvgnn.ComplexSAGEConv if dtype == _torch.complex64 else _cvgnn.ComplexSAGEConv64
        super().__init__(cls(in_channels, out_channels, seed))


# ---- single cvgnn ops as autograd Functions (explicit weight tensors, no module) ----------------

def _to_cvgnn(t, requires_grad):
    return _cvgnn.Variable(_numpy_of(t, "input"), requires_grad=requires_grad)


def _backward(ctx, grad_output, inputs):
    out = ctx.cvgnn_output
    with _LOCK:
        for v in inputs:
            v.zero_grad()
        if out.requires_grad:
            out.backward(_numpy_of(grad_output, "grad_output"), retain_graph=True)
        return [_grad_or_none(v, ctx.needs_input_grad[k]) for k, v in zip(ctx.cvgnn_slots, inputs)]


class ComplexSAGEConvFunction(_torch.autograd.Function):
    """ComplexSAGEConvFunction.apply(x, weight, graph): cvgnn's ComplexSAGEConv forward and backward.
    x [N, in] and weight [2 in, out] complex (complex64 or complex128), graph a cvgnn.Graph."""

    @staticmethod
    def forward(ctx, x, weight, graph):
        vs = [_to_cvgnn(x, ctx.needs_input_grad[0]), _to_cvgnn(weight, ctx.needs_input_grad[1])]
        out = _cvgnn.complex_sage_conv(*vs, _graph_of(graph))
        ctx.cvgnn_inputs, ctx.cvgnn_slots, ctx.cvgnn_output = vs, (0, 1), out
        ctx.links = (x, weight)
        return _torch.from_numpy(out.numpy())

    @staticmethod
    def backward(ctx, grad_output):
        grads = _backward(ctx, grad_output, ctx.cvgnn_inputs) + [None]
        return _refuse_double_backward(grads, [*ctx.links, grad_output])


class PhaseAmplitudeTanhFunction(_torch.autograd.Function):
    """PhaseAmplitudeTanhFunction.apply(c, bias, phase): cvgnn's fused activation."""

    @staticmethod
    def forward(ctx, c, bias, phase):
        vs = [_to_cvgnn(t, ctx.needs_input_grad[k]) for k, t in enumerate((c, bias, phase))]
        out = _cvgnn.phase_amplitude_tanh(*vs)
        ctx.cvgnn_inputs, ctx.cvgnn_slots, ctx.cvgnn_output = vs, (0, 1, 2), out
        ctx.links = (c, bias, phase)
        return _torch.from_numpy(out.numpy())

    @staticmethod
    def backward(ctx, grad_output):
        grads = _backward(ctx, grad_output, ctx.cvgnn_inputs)
        return _refuse_double_backward(grads, [*ctx.links, grad_output])


class InvariantGNNFunction(_torch.autograd.Function):
    """InvariantGNNFunction.apply(x, graph, model, *parameters): the whole InvariantGNN forward and
    backward in cvgnn. `model` (a cvgnn InvariantGNN or InvariantGNN64 of x's precision) gives the
    architecture; `parameters` are torch tensors in model.named_parameters() order (the model's own
    parameters are not used; CvgnnFunction does the same for any model with its own)."""

    @staticmethod
    def forward(ctx, x, graph, model, *parameters):
        xv = _to_cvgnn(x, ctx.needs_input_grad[0])
        pv = [_to_cvgnn(p, ctx.needs_input_grad[3 + k]) for k, p in enumerate(parameters)]
        out = model.forward_with(pv, xv, _graph_of(graph))
        ctx.cvgnn_inputs, ctx.cvgnn_output = [xv, *pv], out
        ctx.cvgnn_slots = (0, *range(3, 3 + len(pv)))
        ctx.links = (x, *parameters)
        return _torch.from_numpy(out.numpy())

    @staticmethod
    def backward(ctx, grad_output):
        gx, *gp = _backward(ctx, grad_output, ctx.cvgnn_inputs)
        return _refuse_double_backward([gx, None, None, *gp], [*ctx.links, grad_output])
