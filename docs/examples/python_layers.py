"""Two layers written in Python on cvgnn.MessagePassing (docs/python.md, "Write a layer in
Python"): the shipped ComplexGCNConv and ComplexGATConv rewritten from outside the library. Their
messages are the library's lazy forms (rotated sources, weighted or scored), so the aggregation is
the same fused C++ kernel as the shipped layers'. python/tests/test_python_layers.py checks them
against the shipped layers; benchmarks/python_layer_step.py times them.

Each comes in both precisions: PythonGCN / PythonGAT (float32) and PythonGCN64 / PythonGAT64.
"""
import numpy as np

import cvgnn


def _gcn_class(base, real):
    class PythonGCN(base):
        """y_i = h_i / d_i + sum_{j -> i} rot_ij^k h_j / sqrt(d_i d_j), h = x W, d = in-degree + 1."""

        def __init__(self, in_orders, out_orders, seed=0):
            super().__init__("sum", in_orders, out_orders)
            linear_class = cvgnn.EquivariantLinear64 if real is np.float64 else cvgnn.EquivariantLinear
            self.linear = linear_class(in_orders, out_orders, seed=seed)
            self.register_module("linear", self.linear)

        def forward(self, x, graph):
            return self.propagate(graph, self.linear(x, graph), self.out_orders)

        def message(self, edges):
            # 1 / sqrt(d_j d_i) per edge: order 0, so the message stays equivariant. A constant of
            # the graph: computed once per graph (Graph.constant), and the fused aggregation
            # keeps its per-edge factors under the same key.
            graph = edges.graph

            def norm():
                d = np.bincount(graph.dst, minlength=graph.num_nodes) + 1.0
                return (1.0 / np.sqrt(d[graph.src] * d[graph.dst]))[:, None]
            w = graph.constant("python_gcn.norm", norm, real)
            return edges.rotated_x_j().weighted(w, "python_gcn.norm")

        def update(self, aggregated, h, graph):
            inverse_degree = graph.constant(
                "python_gcn.inverse_degree",
                lambda: 1.0 / (np.bincount(graph.dst, minlength=graph.num_nodes) + 1.0)[:, None],
                h.dtype)
            return aggregated + h * inverse_degree

    return PythonGCN


def _gat_class(base, real):
    class PythonGAT(base):
        """Multi-head attention: y_i = sum_{j -> i} softmax_j(leaky_relu(p_j + q_i)) rot_ij h_j per
        head, h = x W, with the order-0 logits p = |h| a_src and q = |h| a_dst per head."""

        def __init__(self, in_orders, head_orders, heads, seed=0, negative_slope=0.2):
            head = cvgnn.RotationOrders(head_orders) if isinstance(head_orders, str) else head_orders
            out = head.repeated(heads)
            super().__init__("softmax", in_orders, out)
            linear_class = cvgnn.EquivariantLinear64 if real is np.float64 else cvgnn.EquivariantLinear
            self.linear = linear_class(in_orders, out, seed=seed)
            self.register_module("linear", self.linear)
            per, width = head.dim, out.dim
            bound = 1.0 / np.sqrt(per)
            rng = np.random.default_rng(seed)
            self.attention = self.register_parameter(
                "attention", rng.uniform(-bound, bound, (width, 2 * heads)).astype(real))
            # Channel c belongs to head c // per: columns [0, H) are the source terms, [H, 2H) the
            # target terms.
            mask = np.zeros((width, 2 * heads), real)
            mask[np.arange(width), np.arange(width) // per] = 1
            mask[np.arange(width), heads + np.arange(width) // per] = 1
            self.mask = cvgnn.Variable(mask)
            self.heads, self.negative_slope = heads, negative_slope

        def forward(self, x, graph):
            return self.propagate(graph, self.linear(x, graph), self.out_orders)

        def message(self, edges):
            logits = cvgnn.abs(edges.x) @ (self.attention * self.mask)  # [N, 2H], order 0
            return edges.rotated_x_j().scored_additive(logits, self.negative_slope)

        def load_shipped(self, shipped):
            """Copies a shipped ComplexGATConv's parameters (same orders, heads) into this layer."""
            self.linear.weight.value[...] = shipped.linear.weight.value
            width = self.out_orders.dim
            per = width // self.heads
            a = np.zeros((width, 2 * self.heads), self.attention.value.dtype)
            a[np.arange(width), np.arange(width) // per] = shipped.attention_source.value
            a[np.arange(width), self.heads + np.arange(width) // per] = shipped.attention_target.value
            self.attention.value[...] = a

    return PythonGAT


PythonGCN = _gcn_class(cvgnn.MessagePassing, np.float32)
PythonGCN64 = _gcn_class(cvgnn.MessagePassing64, np.float64)
PythonGAT = _gat_class(cvgnn.MessagePassing, np.float32)
PythonGAT64 = _gat_class(cvgnn.MessagePassing64, np.float64)
