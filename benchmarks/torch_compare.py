#!/usr/bin/env python3
"""PyTorch's half of the side-by-side comparison (run by `make bench-compare`).

Usage: torch_compare.py DIR [--threads 1 2] [--budget SECONDS] [--cvgnn BENCH_COMPARE]
                          [--rounds R] [--large-rounds R] [--default-malloc]
                          [--cases PREFIX ...]

DIR holds the cases written by build/benchmarks/bench_compare: for each, the graph, features,
targets and cvgnn model weights, cvgnn's output, loss and weight gradients, and cvgnn's times.
This script builds the same models in PyTorch (CPU, float32 / complex64), loads the same
weights (by parameter name), checks that output, loss and every weight gradient agree with cvgnn's (the two really do
the same work), then times forward and one training step (forward + loss + backward + Adam) with
torch.set_num_threads(T), and prints one table row per case with both times and the ratio.

With --cvgnn, every measurement runs in a fresh process (`bench_compare --time CASE` for cvgnn,
this script with --worker for PyTorch), in R rounds that alternate between the two, and each
time is the best round's median: on a shared machine whose speed drifts by tens of percent
between minutes, both sides then see the same conditions. Each row also gets the peak RSS of
its own training process.

The models: the paper's InvariantGNN ("invariant_*") and BaselineGNN ("baseline_*"), and the
equivariant toolkit's ComplexGCNConv ("gcn_*") and multi-head ComplexGATConv ("gat_*") stacks
with NormGate between layers (benchmarks/toolkit_models.h), written here with plain PyTorch ops
as PyTorch Geometric would run them (gather, index_add_, a max-shifted scatter softmax); and
the toolkit's edge-conditioned stacks on graphs with the relative positions r_ij
(SO2TensorProductConv "so2_tp_*", SO2Conv "so2_conv_*", InvariantGatedConv "gated_*",
PairAttentionConv "pair_attention_*"), written as an e3nn / PyG user would: the radial basis and
the per-edge factors Y_p(u_ij) rot_ij^k as cached constants of the graph (as PyG caches
gcn_norm), the radial and gate networks as nn.Linear-style SiLU MLPs over the edges, the
messages as explicit [E, C] tensors gathered by index, index_add_ for the mean.
"""
import argparse
import glob
import json
import math
import os
import statistics
import subprocess
import sys
import time
import warnings

import torch

# scatter_reduce (edge_softmax's max-shift) warns once that its API is in beta.
warnings.filterwarnings("ignore", message="scatter_reduce\\(\\) is in beta")


def complex_tensor(flat, shape):
    t = torch.tensor(flat, dtype=torch.float32).reshape(*shape, 2)
    return torch.view_as_complex(t.contiguous())


# nn/framework/aggregation_order.h: a narrowing layer on a large enough graph applies its neighbour weight
# before the mean (mean_j(w_ij x_j) W_n = mean_j(w_ij (x_j W_n))). Both sides follow the same rule,
# so they do the same arithmetic.
MIN_TRANSFORM_FIRST_SAVING = 16384


def transform_before_aggregation(edges, c_in, c_out):
    return c_out < c_in and edges * (c_in - c_out) >= MIN_TRANSFORM_FIRST_SAVING


class Graph:
    def __init__(self, tensors, n):
        self.n = n
        self.src, self.dst = tensors["src"], tensors["dst"]
        self.rot, self.phi = tensors["rot"], tensors["phi"]
        self.edges = self.src.numel()
        in_degree = torch.bincount(self.dst, minlength=n).to(torch.float32)
        self.inv_count = (1.0 / in_degree.clamp(min=1))[:, None]
        # ComplexGCNConv's normalisation, a constant of the graph (PyG's gcn_norm, cached):
        # d = in-degree + 1, self weight 1 / d_i, edge weight rot_ij / sqrt(d_i d_j).
        d = in_degree + 1
        self.gcn_self = (1.0 / d)[:, None]
        self.gcn_edge = (self.rot * torch.rsqrt(d[self.src] * d[self.dst]))[:, None]
        # Edge-conditioned layers: r_ij (edge attribute column 0, complex128, receiver's frame),
        # its length and unit vector (0 where r = 0); bases and factor tables made on first use
        # and kept (constants of the graph, like PyG's cached gcn_norm).
        self.attr = tensors.get("attr")
        self.rot64 = tensors.get("rot64")
        self._cache = {}

    def column(self, column):
        if self.attr is None:
            sys.exit("torch_compare: an edge-conditioned layer needs a graph with edge attributes")
        r = self.attr[:, column]
        length = r.abs()
        unit = torch.where(length > 0, r / torch.where(length > 0, length, torch.ones_like(length)),
                           torch.zeros_like(r))
        return length, unit

    def radial_basis(self, column, radial):
        key = ("basis", column, radial)
        if key not in self._cache:
            self._cache[key] = radial_basis(self.column(column)[0], radial)
        return self._cache[key]

    def factors(self, column, orders, powers):
        """[E, C] complex64: Y_{p_c}(u_ij) rot_ij^{k_c} for channel c (orders k, powers p)."""
        key = ("factors", column, tuple(orders), tuple(powers))
        if key not in self._cache:
            unit = self.column(column)[1] if any(powers) else None
            cols = []
            for k, p in zip(orders, powers):
                f = int_power(self.rot64, k)
                if p:
                    f = f * int_power(unit, p)
                cols.append(f)
            self._cache[key] = torch.stack(cols, dim=1).to(torch.complex64)
        return self._cache[key]

    def rotations(self, orders):
        """[E, C] complex64: rot_ij^{k_c} (rot_ij itself where every channel has order 1)."""
        if all(k == 1 for k in orders):
            return self.rot[:, None]
        return self.factors(0, orders, [0] * len(orders))

    def aggregate(self, messages, aggregation):
        if aggregation == "mean":
            return self.mean(messages, messages.shape[1], messages.dtype)
        if aggregation == "sum":
            out = torch.zeros(self.n, messages.shape[1], dtype=messages.dtype)
            return out.index_add_(0, self.dst, messages)
        sys.exit(f"torch_compare: no aggregation {aggregation!r}")

    def mean(self, messages, channels, dtype):
        out = torch.zeros(self.n, channels, dtype=dtype)
        return out.index_add_(0, self.dst, messages) * self.inv_count


class ComplexSAGEConv(torch.nn.Module):
    """y_i = W [x_i ; mean_{j->i} rot_ij x_j], complex W [2 in, out], no bias."""

    def __init__(self, weight):
        super().__init__()
        self.weight = torch.nn.Parameter(weight)

    def forward(self, x, g):
        c_in, c_out = x.shape[1], self.weight.shape[1]
        if transform_before_aggregation(g.edges, c_in, c_out):
            z = x @ torch.cat([self.weight[:c_in], self.weight[c_in:]], dim=1)
            z_self, z_neighbour = z[:, :c_out], z[:, c_out:]
            return z_self + g.mean(g.rot[:, None] * z_neighbour[g.src], c_out, x.dtype)
        a = g.mean(g.rot[:, None] * x[g.src], c_in, x.dtype)
        return torch.cat([x, a], dim=1) @ self.weight


class PhaseAmplitudeTanh(torch.nn.Module):
    """sigma(c) = exp(i theta) tanh(|c| + b) c / |c|, sigma(0) = 0."""

    def __init__(self, bias, phase):
        super().__init__()
        self.bias = torch.nn.Parameter(bias)
        self.phase = torch.nn.Parameter(phase)

    def forward(self, c):
        u = torch.polar(torch.ones_like(self.phase), self.phase)
        return u * torch.tanh(c.abs() + self.bias) * torch.sgn(c)


class InvariantGNN(torch.nn.Module):
    def __init__(self, params):
        super().__init__()
        convs, acts = [], []
        k = 0
        while k < len(params):
            convs.append(ComplexSAGEConv(params[k]))
            k += 1
            if k < len(params):
                acts.append(PhaseAmplitudeTanh(params[k], params[k + 1]))
                k += 2
        self.convs = torch.nn.ModuleList(convs)
        self.activations = torch.nn.ModuleList(acts)
        # cvgnn's parameter order (convs.0.weight, activations.0.bias, activations.0.phase, ...)
        self.ordered = []
        for i, conv in enumerate(self.convs):
            self.ordered.append(conv.weight)
            if i < len(self.activations):
                self.ordered += [self.activations[i].bias, self.activations[i].phase]

    def forward(self, x, g):
        for i, conv in enumerate(self.convs):
            x = conv(x, g)
            if i < len(self.activations):
                x = self.activations[i](x)
        return x


class SAGEConv(torch.nn.Module):
    """y_i = W [x_i ; mean_{j->i} x_j ; mean_{j->i} phi_ij] + b."""

    def __init__(self, weight, bias):
        super().__init__()
        self.weight = torch.nn.Parameter(weight)
        self.bias = torch.nn.Parameter(bias)

    def forward(self, x, g, angle_mean):
        c_in, c_out = x.shape[1], self.weight.shape[1]
        if transform_before_aggregation(g.edges, c_in, c_out):
            z = x @ torch.cat([self.weight[:c_in], self.weight[c_in:2 * c_in]], dim=1)
            z_root, z_neighbour = z[:, :c_out], z[:, c_out:]
            return (z_root + g.mean(z_neighbour[g.src], c_out, x.dtype)
                    + angle_mean * self.weight[2 * c_in:] + self.bias)
        a = g.mean(x[g.src], c_in, x.dtype)
        return torch.cat([x, a, angle_mean], dim=1) @ self.weight + self.bias


class BaselineGNN(torch.nn.Module):
    def __init__(self, params):
        super().__init__()
        self.convs = torch.nn.ModuleList(SAGEConv(params[k], params[k + 1]) for k in range(0, len(params), 2))
        self.ordered = [p for conv in self.convs for p in (conv.weight, conv.bias)]

    def forward(self, x, g):
        angle_mean = g.mean(g.phi[:, None], 1, x.dtype)
        for i, conv in enumerate(self.convs):
            x = conv(x, g, angle_mean)
            if i + 1 < len(self.convs):
                x = torch.tanh(x)
        return x


class EquivariantLinear(torch.nn.Module):
    """h = x W; all channels here have order 1, so W has no mask."""

    def __init__(self, c_in, c_out):
        super().__init__()
        self.weight = torch.nn.Parameter(torch.zeros(c_in, c_out, dtype=torch.complex64))

    def forward(self, x):
        return x @ self.weight


class ComplexGCNConv(torch.nn.Module):
    """y_i = h_i / d_i + sum_{j->i} rot_ij h_j / sqrt(d_i d_j), h = x W, d = in-degree + 1."""

    def __init__(self, c_in, c_out):
        super().__init__()
        self.linear = EquivariantLinear(c_in, c_out)

    def forward(self, x, g):
        h = self.linear(x)
        out = torch.zeros(g.n, h.shape[1], dtype=h.dtype)
        return h * g.gcn_self + out.index_add_(0, g.dst, g.gcn_edge * h[g.src])


def edge_softmax(s, g):
    """Softmax of the scores s [E, H] over each node's incoming edges (PyG's softmax)."""
    with torch.no_grad():  # the shift does not change the result, so it carries no gradient
        shift = torch.full((g.n, s.shape[1]), -math.inf, dtype=s.dtype).scatter_reduce(
            0, g.dst[:, None].expand_as(s), s, "amax", include_self=True)
    e = (s - shift[g.dst]).exp()
    total = torch.zeros(g.n, s.shape[1], dtype=s.dtype).index_add_(0, g.dst, e)
    return e / total[g.dst]


class ComplexGATConv(torch.nn.Module):
    """h = x W [N, H C]; s_e,h = leaky_relu(a_src,h . |h_j,h| + a_dst,h . |h_i,h|);
    alpha = softmax of s over the edges into i; y_i,h = sum_{j->i} alpha_e,h rot_ij h_j,h,
    heads concatenated."""

    def __init__(self, c_in, c_out, heads, negative_slope):
        super().__init__()
        self.heads, self.negative_slope = heads, negative_slope
        self.linear = EquivariantLinear(c_in, c_out)
        self.attention_source = torch.nn.Parameter(torch.zeros(c_out))
        self.attention_target = torch.nn.Parameter(torch.zeros(c_out))

    def forward(self, x, g):
        h = self.linear(x)
        n, hc = h.shape
        heads, c = self.heads, hc // self.heads
        modulus = h.abs()
        source = (modulus * self.attention_source).view(n, heads, c).sum(2)
        target = (modulus * self.attention_target).view(n, heads, c).sum(2)
        s = torch.nn.functional.leaky_relu(source[g.src] + target[g.dst], self.negative_slope)
        alpha = edge_softmax(s, g)
        m = (g.rot[:, None] * h[g.src]).view(-1, heads, c) * alpha[:, :, None]
        out = torch.zeros(n, hc, dtype=h.dtype)
        return out.index_add_(0, g.dst, m.view(-1, hc))


def int_power(z, p):
    """z^p for p >= 0, conj(z)^-p for p < 0 (z unit or 0), in z's precision."""
    out = torch.ones_like(z)
    base = z if p >= 0 else z.conj()
    for _ in range(abs(p)):
        out = out * base
    return out


def parse_orders(text):
    """RotationOrders::to_string's form, "2x0+4x1+2x2", as (multiplicity, order) blocks."""
    blocks = []
    for token in filter(None, (t.strip() for t in text.split("+"))):
        if "x" in token:
            m, k = token.split("x", 1)
            blocks.append((int(m), int(k)))
        else:
            blocks.append((1, int(token)))
    return blocks


def channel_orders(blocks):
    return [k for m, k in blocks for _ in range(m)]


def slices(blocks):
    """(order, begin, end) per block, in channel order."""
    out, at = [], 0
    for m, k in blocks:
        out.append((k, at, at + m))
        at += m
    return out


def distinct_orders(blocks):
    return sorted({k for m, k in blocks if m > 0})


def count(blocks, k):
    return sum(m for m, kk in blocks if kk == k)


def radial_basis(length, radial):
    """radial_basis.h: "bessel:B:c" or "gaussian:B:c" of the lengths [E] (float64) times the
    polynomial cutoff (p = 6), as [E, B] float32."""
    kind, b, c = radial.split(":")
    b, c = int(b), float(c)
    d = length / c
    p = 6.0
    u = (1 - (p + 1) * (p + 2) / 2 * d ** p + p * (p + 2) * d ** (p + 1)
         - p * (p + 1) / 2 * d ** (p + 2))
    u = torch.where(d < 1, u, torch.zeros_like(u))
    n = torch.arange(1, b + 1, dtype=torch.float64)
    l = length[:, None]
    if kind == "bessel":
        w = n * math.pi / c
        safe = torch.where(l > 0, l, torch.ones_like(l))
        v = math.sqrt(2.0 / c) * torch.where(l > 0, torch.sin(w * l) / safe, w.expand_as(l * w))
    elif kind == "gaussian":
        mu = c * (n - 1) / (b - 1) if b > 1 else torch.zeros_like(n)
        s = c / b
        v = torch.exp(-(l - mu) ** 2 / (2 * s * s))
    else:
        sys.exit(f"torch_compare: no radial basis {radial!r}")
    return (v * u[:, None]).to(torch.float32)


class Affine(torch.nn.Module):
    """x W + b, W [in, out] (cvgnn's layout), as one nn.Linear."""

    def __init__(self, c_in, c_out):
        super().__init__()
        self.weight = torch.nn.Parameter(torch.zeros(c_in, c_out))
        self.bias = torch.nn.Parameter(torch.zeros(c_out))

    def forward(self, x):
        return torch.addmm(self.bias, x, self.weight)


class InvariantMLP(torch.nn.Module):
    """Linear layers "layer<k>" with SiLU between them, none after the last."""

    def __init__(self, widths):
        super().__init__()
        self.layers = []
        for k in range(len(widths) - 1):
            layer = Affine(widths[k], widths[k + 1])
            self.add_module(f"layer{k}", layer)
            self.layers.append(layer)

    def forward(self, x):
        for k, layer in enumerate(self.layers):
            x = layer(x)
            if k + 1 < len(self.layers):
                x = torch.nn.functional.silu(x)
        return x


class MaskedLinear(torch.nn.Module):
    """EquivariantLinear on any orders: h = x (W * M), M[c, o] = 1 where the orders of input c
    and output o agree (no mask where they all do)."""

    def __init__(self, in_blocks, out_blocks):
        super().__init__()
        ki, ko = channel_orders(in_blocks), channel_orders(out_blocks)
        self.weight = torch.nn.Parameter(torch.zeros(len(ki), len(ko), dtype=torch.complex64))
        mask = torch.tensor([[1.0 if a == b else 0.0 for b in ko] for a in ki])
        self.mask = None if bool((mask == 1).all()) else mask.to(torch.complex64)

    def forward(self, x):
        return x @ (self.weight if self.mask is None else self.weight * self.mask)


class SO2TensorProductConv(torch.nn.Module):
    """m_e[p, u] = R_{p,u}(l_ij) Y_{a_p}(u_ij) rot_ij^{k_p} x_j[u]; a = mean_e m_e; y = a W."""

    def __init__(self, layer):
        super().__init__()
        in_b, out_b = parse_orders(layer["in_orders"]), parse_orders(layer["out_orders"])
        targets = distinct_orders(out_b)
        a_max = layer["max_power"]
        # Every (input block, power) whose order is among the outputs, by power, then by block.
        self.paths = [(k, a, b, e) for a in range(-a_max, a_max + 1) for (k, b, e) in slices(in_b)
                      if k + a in targets]
        theirs = [(p["order"], p["power"], p["begin"], p["end"]) for p in layer["paths"]]
        if self.paths != theirs:
            sys.exit(f"torch_compare: so2_tp paths differ: cvgnn {theirs}, here {self.paths}")
        self.index = torch.tensor([c for (_, _, b, e) in self.paths for c in range(b, e)])
        self.source = [k for (k, _, b, e) in self.paths for _ in range(b, e)]
        self.powers = [a for (_, a, b, e) in self.paths for _ in range(b, e)]
        product = [(e - b, k + a) for (k, a, b, e) in self.paths]
        self.column, self.basis = layer["attribute_column"], layer["radial"]
        self.aggregation = layer["aggregation"]
        self.radial = InvariantMLP([int(self.basis.split(":")[1])] + layer["radial_hidden"]
                                   + [max(len(self.source), 1)])
        self.linear = MaskedLinear(product, out_b)

    def forward(self, x, g):
        inputs = x[:, self.index]                                  # each path's channels [N, P]
        weights = self.radial(g.radial_basis(self.column, self.basis))          # [E, P]
        factors = g.factors(self.column, self.source, self.powers)              # [E, P]
        messages = (weights * factors) * inputs[g.src]
        return self.linear(g.aggregate(messages, self.aggregation))


class SO2Conv(torch.nn.Module):
    """h = x W onto the paths (k -> k'); m_e = R(l_ij) Y_{k'-k}(u_ij) rot_ij^k h_j; a = mean;
    y[k'] = sum over the paths into k' of a."""

    def __init__(self, layer):
        super().__init__()
        in_b, out_b = parse_orders(layer["in_orders"]), parse_orders(layer["out_orders"])
        change = layer["max_order_change"]
        self.paths = [(k, kp) for kp in distinct_orders(out_b) for k in distinct_orders(in_b)
                      if abs(kp - k) <= change]
        theirs = [(p["in_order"], p["out_order"]) for p in layer["paths"]]
        if self.paths != theirs:
            sys.exit(f"torch_compare: so2_conv paths differ: cvgnn {theirs}, here {self.paths}")
        source = [(count(out_b, kp), k) for (k, kp) in self.paths]
        self.source = channel_orders(source)
        self.powers = channel_orders([(count(out_b, kp), kp - k) for (k, kp) in self.paths])
        self.out_b = out_b
        self.column, self.basis = layer["attribute_column"], layer["radial"]
        self.aggregation = layer["aggregation"]
        self.linear = MaskedLinear(in_b, source)
        self.radial = InvariantMLP([int(self.basis.split(":")[1])] + layer["radial_hidden"]
                                   + [max(len(self.source), 1)])

    def forward(self, x, g):
        h = self.linear(x)
        scales = self.radial(g.radial_basis(self.column, self.basis))
        factors = g.factors(self.column, self.source, self.powers)
        a = g.aggregate((scales * factors) * h[g.src], self.aggregation)
        summed, at = {}, 0
        for (k, kp) in self.paths:
            width = count(self.out_b, kp)
            part = a[:, at:at + width]
            summed[kp] = summed[kp] + part if kp in summed else part
            at += width
        blocks, used = [], {}
        for (k, b, e) in slices(self.out_b):
            u = used.get(k, 0)
            blocks.append(summed[k] if count(self.out_b, k) == e - b else summed[k][:, u:u + e - b])
            used[k] = u + e - b
        return blocks[0] if len(blocks) == 1 else torch.cat(blocks, dim=1)


class InvariantGatedConv(torch.nn.Module):
    """h = x W; s_e = [|x_i|, |x_j|, Re(conj(x_i) rot_ij^k x_j), b(l_ij)]; g_e = MLP(s_e);
    y_i = mean_e g_e rot_ij^k h_j."""

    def __init__(self, layer):
        super().__init__()
        in_b, out_b = parse_orders(layer["in_orders"]), parse_orders(layer["out_orders"])
        self.in_orders, self.out_orders = channel_orders(in_b), channel_orders(out_b)
        self.use_lengths = layer["use_lengths"]
        self.column, self.basis = layer["attribute_column"], layer["radial"]
        self.aggregation = layer["aggregation"]
        extra = int(self.basis.split(":")[1]) if self.use_lengths else 0
        self.linear = MaskedLinear(in_b, out_b)
        self.gate = InvariantMLP([3 * len(self.in_orders) + extra] + layer["hidden"]
                                 + [len(self.out_orders)])

    def forward(self, x, g):
        h = self.linear(x)
        modulus = x.abs()
        x_i = x[g.dst]
        x_j = g.rotations(self.in_orders) * x[g.src]
        parts = [modulus[g.dst], modulus[g.src], (x_i.conj() * x_j).real]
        if self.use_lengths:
            parts.append(g.radial_basis(self.column, self.basis))
        gates = self.gate(torch.cat(parts, dim=1))
        messages = gates * (g.rotations(self.out_orders) * h[g.src])
        return g.aggregate(messages, self.aggregation)


class PairAttentionConv(torch.nn.Module):
    """[q | k | v] = x W; s_e,h = Re(sum_{c in h} conj(q_i[c]) rot_ij^k k_j[c]) / sqrt(D);
    alpha = softmax over the edges into i; y_i = sum_e alpha_e,h rot_ij^k v_j (heads
    concatenated)."""

    def __init__(self, layer):
        super().__init__()
        in_b, head_b = parse_orders(layer["in_orders"]), parse_orders(layer["head_orders"])
        self.heads = layer["heads"]
        self.orders = channel_orders(head_b) * self.heads
        self.linear = MaskedLinear(in_b, head_b * (3 * self.heads))

    def forward(self, x, g):
        qkv = self.linear(x)
        w, heads = len(self.orders), self.heads
        d = w // heads
        q, k, v = qkv[:, :w], qkv[:, w:2 * w], qkv[:, 2 * w:]
        rot = g.rotations(self.orders)
        s = (q[g.dst].conj() * (rot * k[g.src])).real.view(-1, heads, d).sum(2)
        alpha = edge_softmax(s * (1 / math.sqrt(d)), g)
        m = (rot * v[g.src]).view(-1, heads, d) * alpha[:, :, None]
        out = torch.zeros(g.n, w, dtype=qkv.dtype)
        return out.index_add_(0, g.dst, m.view(-1, w))


CONDITIONED = {"so2_tp": SO2TensorProductConv, "so2_conv": SO2Conv,
               "gated": InvariantGatedConv, "pair_attention": PairAttentionConv}
TOOLKIT_ARCHS = ("gcn", "gat") + tuple(CONDITIONED)


class NormGate(torch.nn.Module):
    """y = sigmoid(w |z| + b) z."""

    def __init__(self, channels):
        super().__init__()
        self.scale = torch.nn.Parameter(torch.ones(channels))
        self.bias = torch.nn.Parameter(torch.zeros(channels))

    def forward(self, z, g):
        return z * torch.sigmoid(z.abs() * self.scale + self.bias)


class ToolkitModel(torch.nn.Module):
    """The layer stack bench_compare describes (case["stack"]), its weights loaded by cvgnn's
    parameter names ("0.linear.weight", "0.attention_source", "1.scale", ...)."""

    def __init__(self, stack, params, names):
        super().__init__()
        shapes = dict(zip(names, (p.shape for p in params)))
        layers = []
        for i, layer in enumerate(stack):
            kind = layer["type"]
            if kind == "gcn":
                layers.append(ComplexGCNConv(*shapes[f"{i}.linear.weight"]))
            elif kind == "gat":
                layers.append(ComplexGATConv(*shapes[f"{i}.linear.weight"], layer["heads"],
                                             layer["negative_slope"]))
            elif kind == "norm_gate":
                layers.append(NormGate(shapes[f"{i}.scale"][0]))
            elif kind in CONDITIONED:
                layers.append(CONDITIONED[kind](layer))
            else:
                sys.exit(f"torch_compare: no PyTorch layer for stack entry {i}: {kind!r}")
        for i, layer in enumerate(layers):  # named "0", "1", ... as in cvgnn's Sequential
            self.add_module(str(i), layer)
        self.layers = layers
        mine = dict(self.named_parameters())
        if set(mine) != set(names):
            sys.exit(f"torch_compare: parameter names differ: cvgnn has {sorted(names)}, "
                     f"PyTorch {sorted(mine)}")
        with torch.no_grad():
            for name, p in zip(names, params):
                if mine[name].shape != p.shape:
                    sys.exit(f"torch_compare: {name} is {list(p.shape)} in cvgnn, "
                             f"{list(mine[name].shape)} here")
                mine[name].copy_(p)
        self.ordered = [mine[name] for name in names]  # cvgnn's order, for the gradient check

    def forward(self, x, g):
        for layer in self.layers:
            x = layer(x, g)
        return x


def load_params(model_json):
    params, names = [], []
    for p in model_json["parameters"]:
        if p["dtype"].startswith("complex"):
            params.append(complex_tensor(p["data"], p["shape"]))
        else:
            params.append(torch.tensor(p["data"], dtype=torch.float32).reshape(p["shape"]))
        names.append(p["name"])
    return params, names


# The machine's peaks: the complex<float> [3200, 64] x [64, 32] GEMM rate of a plain Eigen
# program and the copy bandwidth (bytes read + written), which `make bench-compare` measures
# with build/benchmarks/bench_gemm and passes in as --gflops / --bandwidth. These defaults, for
# runs without them, are of the order of the development machine's (benchmarks/results/).
PEAK_FLOPS = 157e9
PEAK_BYTES = 30e9


def conditioned_floor_us(case):
    """floor_us for the edge-conditioned stacks, from their layer stack and weight shapes: per
    layer the node GEMM (x W), the real GEMMs of the radial or gate network on every edge, and
    one complex multiply-add per edge and message channel (plus the score dots for attention);
    bytes as floor_us. The [E, P] network outputs are taken as never written (a lower bound)."""
    nodes, edges = case["nodes"], case["edges"]
    shapes = {p["name"]: p["shape"] for p in case["model"]["parameters"]}
    flops = bytes_ = 0.0
    for i, layer in enumerate(case["stack"]):
        kind = layer["type"]
        if kind == "norm_gate":
            c = shapes[f"{i}.scale"][0]
            flops += nodes * c * 30
            bytes_ += nodes * c * 8
            continue
        ci, co = shapes[f"{i}.linear.weight"]
        flops += nodes * ci * co * 8
        net = "gate" if kind == "gated" else "radial"
        flops += 2 * edges * sum(shape[0] * shape[1] for name, shape in shapes.items()
                                 if name.startswith(f"{i}.{net}.") and name.endswith(".weight"))
        if kind == "so2_tp":          # the P path channels go through the edges, then W
            edge_channels = ci
        elif kind == "so2_conv":      # x W onto the P path channels, then the edges
            edge_channels = co
        elif kind == "gated":         # the pair products of x, then the gated messages
            edge_channels = ci + co
        else:                         # pair_attention: the q k scores and the v messages
            edge_channels = 2 * (co // 3)
            flops += edges * layer["heads"] * 10
        flops += edges * edge_channels * 8
        c_in = sum(m for m, _ in parse_orders(layer["in_orders"]))
        c_out = co // 3 if kind == "pair_attention" else co
        bytes_ += edges * 16 + nodes * (c_in + c_out) * 8
    return max(flops / PEAK_FLOPS, bytes_ / PEAK_BYTES) * 1e6


def case_floor_us(case):
    if case["spec"]["arch"] in CONDITIONED:
        return conditioned_floor_us(case)
    return floor_us(case["spec"], case["nodes"], case["edges"])


def floor_us(spec, nodes, edges):
    """Lower bound of one forward pass: max(flops / GEMM rate, bytes / copy bandwidth).

    Counts, per layer with c_in -> c_out channels, the work the layer cannot avoid: the
    aggregation over w = c_out channels if the layer transforms first, else c_in (a multiply-add
    per edge and channel), the GEMM, and the activation; bytes are every tensor read or written
    once plus the edge arrays (index and weight, 16 bytes per edge). Neighbour rows read again
    by later edges are taken as cache hits, which is what a spatially ordered graph achieves.
    A training step does about three times the forward's work (backward = two products per GEMM).
    """
    arch = spec["arch"]
    complex_model = arch != "baseline"
    scalar = 8 if complex_model else 4          # bytes per element (complex64 or float32)
    mac = 8 if complex_model else 2              # flops per multiply-add
    widths = [spec["in"]] + [spec["width"]] * (spec["layers"] - 1) + [spec["out"]]
    flops = bytes_ = 0.0
    for l in range(spec["layers"]):
        c_in, c_out = widths[l], widths[l + 1]
        if arch in ("gcn", "gat"):  # x W first, then the sum over edges of the C_out products
            k, w = c_in, c_out
        else:
            k = 2 * c_in + (0 if complex_model else 1)
            w = c_out if transform_before_aggregation(edges, c_in, c_out) else c_in
        flops += edges * w * mac + nodes * k * c_out * mac
        if arch == "gat":  # |h| and the two score dots per channel; per edge and head the
            flops += nodes * c_out * 8  # leaky ReLU, exp and normalisation (about 10 flops)
            flops += edges * (4 if l + 1 < spec["layers"] else 1) * 10
        bytes_ += edges * 16 + nodes * (c_in + w + c_out) * scalar
        if l + 1 < spec["layers"]:
            flops += nodes * c_out * 30
            bytes_ += nodes * c_out * scalar   # written once more: the activation's output
    return max(flops / PEAK_FLOPS, bytes_ / PEAK_BYTES) * 1e6


def rel_err(a, b, floor=1e-30):
    a, b = torch.as_tensor(a).flatten(), torch.as_tensor(b).flatten()
    return float((a - b).abs().max() / max(float(b.abs().max()), floor))


# A weight gradient below this fraction of the model's largest one is compared against that
# fraction instead of its own size: it is roundoff around an exact zero. (GAT's a_dst gets one
# when every edge into a node scores on the same side of the leaky ReLU: the softmax does not
# change when a constant is added to all of a node's scores, so a_dst . |h_i| drops out.)
GRAD_SCALE_FLOOR = 1e-4


def median_us(f, budget):
    f()
    samples, start = [], time.perf_counter()
    while len(samples) < 5 or (time.perf_counter() - start < budget and len(samples) < 10000):
        t0 = time.perf_counter()
        f()
        samples.append((time.perf_counter() - t0) * 1e6)
    return statistics.median(samples)


def case_tensors(case):
    """The tensors of a case written by bench_compare, as saved for the worker processes."""
    n, g = case["nodes"], case["graph"]
    arch = case["spec"]["arch"]
    params, names = load_params(case["model"])
    if arch != "baseline":
        x, target = complex_tensor(case["x"], (n, 3)), complex_tensor(case["target"], (n, 1))
    else:
        x = torch.tensor(case["x"], dtype=torch.float32).reshape(n, 6)
        target = torch.tensor(case["target"], dtype=torch.float32).reshape(n, 2)
    tensors = {"src": torch.tensor(g["src"], dtype=torch.int64),
               "dst": torch.tensor(g["dst"], dtype=torch.int64),
               "rot": torch.complex(torch.tensor(g["rot_re"], dtype=torch.float32),
                                    torch.tensor(g["rot_im"], dtype=torch.float32)),
               "rot64": torch.complex(torch.tensor(g["rot_re"], dtype=torch.float64),
                                      torch.tensor(g["rot_im"], dtype=torch.float64)),
               "phi": torch.tensor(g["phi"], dtype=torch.float32)}
    if "attr_re" in g:  # [E, D] edge attributes (r_ij in column 0), kept in double
        tensors["attr"] = torch.complex(torch.tensor(g["attr_re"], dtype=torch.float64),
                                        torch.tensor(g["attr_im"], dtype=torch.float64)).reshape(
                                            case["edges"], -1)
    return {"arch": arch, "n": n, "stack": case.get("stack"), "names": names, "params": params,
            "x": x, "target": target, "graph": tensors}


def build(t):
    g = Graph(t["graph"], t["n"])
    params = [p.clone() for p in t["params"]]
    if t["arch"] in TOOLKIT_ARCHS:
        model = ToolkitModel(t["stack"], params, t["names"])

        def loss_fn(y):
            return (y - t["target"]).abs().square().mean()
    elif t["arch"] == "invariant":
        model = InvariantGNN(params)

        def loss_fn(y):
            return (y - t["target"]).abs().square().mean()
    else:
        model = BaselineGNN(params)

        def loss_fn(y):
            return (y - t["target"]).square().sum(dim=1).mean()
    return model, g, loss_fn


def check_case(case, t):
    """Output, loss and every weight gradient against cvgnn's: the same computation?"""
    model, g, loss_fn = build(t)
    y = model(t["x"], g)
    loss = loss_fn(y)
    loss.backward()
    ref = case["reference"]
    out = torch.view_as_real(y.detach()).flatten() if y.is_complex() else y.detach().flatten()
    errors = {"output": rel_err(out, torch.tensor(ref["output"])),
              "loss": abs(float(loss) - ref["loss"]) / max(abs(ref["loss"]), 1e-30)}
    largest = max(max(abs(v) for v in ref["grads"][name]) for name in t["names"])
    worst_grad, worst_name = 0.0, None
    for name, p in zip(t["names"], model.ordered):
        grad = torch.view_as_real(p.grad).flatten() if p.grad.is_complex() else p.grad.flatten()
        err = rel_err(grad, torch.tensor(ref["grads"][name]), GRAD_SCALE_FLOOR * largest)
        if err >= worst_grad:
            worst_grad, worst_name = err, name
    errors["grads"], errors["worst_grad"] = worst_grad, worst_name
    return errors


def time_case(t, threads, budget):
    torch.set_num_threads(threads)
    model, g, loss_fn = build(t)
    x = t["x"]
    with torch.no_grad():
        fwd = median_us(lambda: model(x, g), budget)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)

    def step():
        opt.zero_grad()
        loss_fn(model(x, g)).backward()
        opt.step()

    return fwd, median_us(step, budget)


def peak_rss_kib():
    """VmHWM of this process: the peak RSS of its own address space. (getrusage's ru_maxrss
    would also count the parent's pages that a forked child holds before exec.)"""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    return 0


# glibc's malloc returns freed memory above 128 KiB to the OS, and on a virtual machine the page
# faults of getting it back can dominate a training step and would distort the comparison.
# The cvgnn command sets the same with mallopt; both workers run with it.
MALLOC_TUNING = ("glibc.malloc.trim_threshold=1073741824:glibc.malloc.mmap_threshold=33554432:"
                 "glibc.malloc.top_pad=67108864")


def run_measured(cmd):
    """Runs cmd; returns its last stdout line parsed as JSON, with "peak_rss_kib" in MiB."""
    env = dict(os.environ)
    if MALLOC_TUNING:
        env["GLIBC_TUNABLES"] = MALLOC_TUNING
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, env=env)
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed with exit code {proc.returncode}")
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    return result, result["peak_rss_kib"] / 1024.0


def worker(path, threads, budget):
    if path == "idle":  # the interpreter with torch imported: the floor of every PyTorch RSS
        print(json.dumps({"peak_rss_kib": peak_rss_kib()}))
        return
    fwd, step = time_case(torch.load(path), threads, budget)
    print(json.dumps({"forward_us": fwd, "step_us": step, "peak_rss_kib": peak_rss_kib()}))


def measure_rounds(args, case, pt_path):
    """Best-of-rounds medians for cvgnn and each PyTorch thread count, alternating processes."""
    best = {"cvgnn": [math.inf, math.inf, 0.0]}
    for t in args.threads:
        best[t] = [math.inf, math.inf, 0.0]
    rounds = args.rounds if case["nodes"] <= 10000 else args.large_rounds
    # Large cases: cvgnn at every thread count too (the strong-scaling table).
    cvgnn_threads = args.threads if case["nodes"] > 10000 else [1]
    for t in cvgnn_threads:
        best[("cvgnn", t)] = [math.inf, math.inf, 0.0]
    for _ in range(rounds):
        for t in cvgnn_threads:
            cmd = [args.cvgnn, "--time", case["name"], "--budget", str(args.budget),
                   "--threads", str(t)]
            r, rss = run_measured(cmd)
            for key in (("cvgnn", t), "cvgnn") if t == 1 else (("cvgnn", t),):
                b = best[key]
                b[0], b[1] = min(b[0], r["forward_us"]), min(b[1], r["step_us"])
                b[2] = max(b[2], rss)
        if pt_path is None:
            continue
        for t in args.threads:
            cmd = [sys.executable, os.path.abspath(__file__), args.dir, "--worker", pt_path,
                   "--threads", str(t), "--budget", str(args.budget)]
            r, rss = run_measured(cmd)
            b = best[t]
            b[0], b[1], b[2] = min(b[0], r["forward_us"]), min(b[1], r["step_us"]), max(b[2], rss)
    return best


def print_scaling(scaling, threads):
    """cvgnn alone at each thread count on the large cases, with the speed-up over one thread
    and, where the case has a floor, the one-thread times against it."""
    print()
    print("cvgnn at " + ", ".join(f"T={t}" for t in threads) +
          " threads (bench_compare --time CASE --threads T; best of the same rounds):")
    header = "| case | nodes | edges | " + " | ".join(f"fwd T={t}" for t in threads)
    header += " | fwd speed-up | " + " | ".join(f"step T={t}" for t in threads)
    header += " | step speed-up | T=1 / floor fwd, step |"
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    for case, best in scaling:
        fwd = [best[("cvgnn", t)][0] for t in threads]
        step = [best[("cvgnn", t)][1] for t in threads]
        row = f"| {case['name']} | {case['nodes']} | {case['edges']} | "
        row += " | ".join(f"{v:.1f}" for v in fwd) + f" | {fwd[0] / fwd[-1]:.2f}x | "
        row += " | ".join(f"{v:.1f}" for v in step) + f" | {step[0] / step[-1]:.2f}x | "
        if "spec" in case:
            floor = case_floor_us(case)
            row += f"{fwd[0] / floor:.1f}x, {step[0] / (3 * floor):.1f}x |"
        else:
            row += " |"
        print(row, flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--budget", type=float, default=0.5, help="seconds of timing per measurement")
    ap.add_argument("--cvgnn", help="bench_compare binary: time both sides in alternating processes")
    ap.add_argument("--rounds", type=int, default=5, help="alternating rounds with --cvgnn")
    ap.add_argument("--large-rounds", type=int, default=2,
                    help="rounds for cases of more than 10 000 nodes (each takes minutes)")
    ap.add_argument("--gflops", type=float, default=PEAK_FLOPS / 1e9, help="measured GEMM rate")
    ap.add_argument("--bandwidth", type=float, default=PEAK_BYTES / 1e9, help="measured GB/s")
    ap.add_argument("--default-malloc", action="store_true",
                    help="run the workers without the malloc tuning (see MALLOC_TUNING)")
    ap.add_argument("--cases", nargs="+", metavar="PREFIX",
                    help="only the cases whose names start with one of these")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.budget <= 0 or min(args.rounds, args.large_rounds) < 1 or min(args.threads) < 1:
        ap.error("--budget must be positive, --rounds, --large-rounds and --threads at least 1")
    if args.worker:
        return worker(args.worker, args.threads[0], args.budget)
    if args.cvgnn and not os.access(args.cvgnn, os.X_OK):
        ap.error(f"--cvgnn {args.cvgnn}: not an executable")
    globals()["PEAK_FLOPS"], globals()["PEAK_BYTES"] = args.gflops * 1e9, args.bandwidth * 1e9
    if args.default_malloc:
        globals()["MALLOC_TUNING"] = ""
    files = sorted(glob.glob(os.path.join(args.dir, "*.json")))
    if args.cases:
        files = [f for f in files if os.path.basename(f).startswith(tuple(args.cases))]
    if not files:
        sys.exit(f"no cases in {args.dir}: run build/benchmarks/bench_compare {args.dir} first")
    print(f"PyTorch {torch.__version__}, CPU; cvgnn single-threaded; times are medians in microseconds",
          flush=True)
    if args.cvgnn:
        _, idle = run_measured([sys.executable, os.path.abspath(__file__), args.dir,
                                "--worker", "idle"])
        print(f"best of {args.rounds} alternating rounds ({args.large_rounds} above 10 000 nodes), "
              f"one process per measurement; "
              f"peak RSS of the training process in MiB (Python with torch imported: {idle:.0f} MiB); "
              f"GLIBC_TUNABLES={MALLOC_TUNING or '(default)'}")
    header = "| case | nodes | edges | check (output / grads rel. err) | cvgnn fwd | "
    header += " | ".join(f"torch fwd T={t} | ratio" for t in args.threads)
    header += " | cvgnn step | " + " | ".join(f"torch step T={t} | ratio" for t in args.threads)
    if args.cvgnn:
        header += " | peak RSS cvgnn / torch T=1"
    header += " | floor fwd / step | cvgnn / floor |"
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    failed = False
    results = []
    scaling = []  # (case, best) of the large cases, for the thread table
    for path in files:
        with open(path) as f:
            case = json.load(f)
        if case.get("cvgnn_only"):
            if args.cvgnn:
                best = measure_rounds(args, case, None)
                case["cvgnn_forward_us"], case["cvgnn_train_step_us"] = best["cvgnn"][:2]
            print(f"| {case['name']} (cvgnn only) | {case['nodes']} | {case['edges']} | | "
                  f"{case['cvgnn_forward_us']:.1f} | {'| ' * (2 * len(args.threads))}"
                  f"{case['cvgnn_train_step_us']:.1f} |", flush=True)
            results.append({"case": case["name"],
                            "cvgnn": [case["cvgnn_forward_us"], case["cvgnn_train_step_us"]]})
            if args.cvgnn:
                scaling.append((case, best))
            continue
        t = case_tensors(case)
        errors = check_case(case, t)
        ok = errors["output"] < 1e-4 and errors["grads"] < 1e-3 and errors["loss"] < 1e-4
        failed |= not ok
        if not ok:
            print(f"MISMATCH in {case['name']}: output {errors['output']:.1e}, loss "
                  f"{errors['loss']:.1e}, gradient of {errors['worst_grad']} {errors['grads']:.1e}",
                  file=sys.stderr, flush=True)
        if args.cvgnn:
            pt_path = os.path.join(args.dir, case["name"] + ".pt")
            torch.save(t, pt_path)
            best = measure_rounds(args, case, pt_path)
            os.remove(pt_path)
            if case["nodes"] > 10000:
                scaling.append((case, best))
            cv_fwd, cv_step, cv_rss = best["cvgnn"]
            timings = {th: best[th] for th in args.threads}
        else:
            cv_fwd, cv_step, cv_rss = case["cvgnn_forward_us"], case["cvgnn_train_step_us"], None
            timings = {th: time_case(t, th, args.budget) + (None,) for th in args.threads}
        row = f"| {case['name']} | {case['nodes']} | {case['edges']} | "
        row += f"{errors['output']:.1e} / {errors['grads']:.1e}{'' if ok else ' MISMATCH'} | {cv_fwd:.1f} | "
        row += " | ".join(f"{timings[th][0]:.1f} | {timings[th][0] / cv_fwd:.1f}x" for th in args.threads)
        row += f" | {cv_step:.1f} | "
        row += " | ".join(f"{timings[th][1]:.1f} | {timings[th][1] / cv_step:.1f}x" for th in args.threads)
        if args.cvgnn:
            row += f" | {cv_rss:.0f} / {timings[args.threads[0]][2]:.0f}"
        floor = case_floor_us(case)
        row += f" | {floor:.1f} / {3 * floor:.1f} | {cv_fwd / floor:.1f}x / {cv_step / (3 * floor):.1f}x"
        print(row + " |", flush=True)
        results.append({"case": case["name"], "errors": errors, "floor_forward_us": floor,
                        "torch": {th: list(timings[th]) for th in args.threads},
                        "cvgnn": [cv_fwd, cv_step, cv_rss]})
    if scaling:
        print_scaling(scaling, args.threads)
        for case, best in scaling:
            for r in results:
                if r["case"] == case["name"]:
                    r["cvgnn_threads"] = {t: best[("cvgnn", t)][:2] for t in args.threads}
    with open(os.path.join(args.dir, "comparison.json.out"), "w") as f:
        json.dump(results, f, indent=1)
    if failed:
        sys.exit("some cases do not compute the same function in both (MISMATCH above)")


if __name__ == "__main__":
    main()
