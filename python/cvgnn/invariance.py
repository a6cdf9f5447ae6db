"""Equivariance checks, backed by the library's nn::assert_equivariant (nn/framework/equivariance.h).

A layer or model f is equivariant (SPEC.md sections 1 and 6) when
    frames:        f(delta |> x, delta |> G) = delta |> f(x, G)    for random delta per node,
                   a channel of order k at node i picking up exp(-i k delta_i) and rot_ij becoming
                   exp(i (delta_j - delta_i)) rot_ij (angles and edge attributes follow);
    permutations:  f(P x, P G) = P f(x, G)                          for random relabellings.
The paper's invariant model is equivariant with order-1 inputs and outputs; the real baseline is
not (it sees the raw edge angles).
"""

import numpy as np

from . import _cvgnn


def _default_orders(f, x, which):
    """The layer's own orders when it has them, else uniform order 1 (complex) or 0 (real)."""
    orders = getattr(f, which + "_orders", None)
    if orders is not None:
        return orders
    channels = getattr(f, which + "_channels", None)
    if channels is None:
        return None
    return "%dx%d" % (channels, 1 if np.iscomplexobj(x) else 0)


def assert_equivariant(model_or_layer, x, graph, in_orders=None, out_orders=None, trials=4, seed=0,
                       tolerance=None, frames=True, permutations=True):
    """Checks that model_or_layer is equivariant on (x, graph); returns an EquivarianceResult
    (frame_error, permutation_error, tolerance, max_error: the largest relative errors seen) and
    raises cvgnn.Error, naming both errors and the seed, when one exceeds the tolerance.

    model_or_layer: a cvgnn model (InvariantGNN, Sequential, ...), a layer (EquivariantLinear,
    ComplexGCNConv, ...) or any callable (x array, graph) -> array (called with the GIL held).
    x: [N, C] node features of the precision the model takes (float32 / complex64 models are
    checked to 1e-4 by default, float64 / complex128 ones to 1e-10). in_orders / out_orders:
    RotationOrders or text such as "3x1"; by default a layer's own orders, else C channels of
    order 1 for complex features and of order 0 (invariance) for real ones.
    """
    x = np.asarray(x)
    if in_orders is None:
        in_orders = _default_orders(model_or_layer, x, "in")
        if in_orders is None:
            in_orders = "%dx%d" % (x.shape[1], 1 if np.iscomplexobj(x) else 0)
    if out_orders is None:
        out_orders = _default_orders(model_or_layer, x, "out")
        if out_orders is None:
            y = np.asarray(model_or_layer(x, graph))
            out_orders = "%dx%d" % (y.shape[1], 1 if np.iscomplexobj(y) else 0)
    return _cvgnn._assert_equivariant(model_or_layer, x, graph, _cvgnn.RotationOrders(str(in_orders)),
                                      _cvgnn.RotationOrders(str(out_orders)), int(trials), int(seed),
                                      -1.0 if tolerance is None else float(tolerance), bool(frames),
                                      bool(permutations))


def _as_complex(a):
    """Real [N, 2k] arrays (re, im pairs, the baseline's layout) as complex [N, k]."""
    a = np.asarray(a)
    if np.iscomplexobj(a):
        return a.astype(np.complex128), False
    if a.ndim != 2 or a.shape[1] % 2:
        raise ValueError("real features must have shape (N, 2k) (re, im pairs), got %s" % (a.shape,))
    pairs = np.ascontiguousarray(a, dtype=np.float64).reshape(a.shape[0], -1, 2)
    return pairs[..., 0] + 1j * pairs[..., 1], True


def _like(z, real_pairs, dtype):
    if not real_pairs:
        return np.ascontiguousarray(z.astype(dtype))
    out = np.empty((z.shape[0], 2 * z.shape[1]), dtype=dtype)
    out[:, 0::2] = z.real
    out[:, 1::2] = z.imag
    return out


def invariance_error(model, x, graph, delta):
    """max_i |model(delta |> G, delta |> x)_i - exp(-i delta_i) model(G, x)_i|, relative to max |model(G, x)|,
    for one given perturbation delta.

    model: any callable (x, graph) -> outputs, e.g. a cvgnn model; x: [N, in] complex features,
    or real [N, 2k] re/im pairs (the baseline's layout, outputs likewise).
    """
    x = np.asarray(x)
    delta = np.ascontiguousarray(delta, dtype=np.float64)
    y = np.asarray(model(x, graph))
    xz, real_pairs = _as_complex(x)
    x_rotated = _like(_cvgnn.perturb_node_features(np.ascontiguousarray(xz), delta), real_pairs, x.dtype)
    y_rotated = np.asarray(model(x_rotated, _cvgnn.perturb_graph(graph, delta)))
    yz, _ = _as_complex(y)
    expected = _cvgnn.perturb_node_features(np.ascontiguousarray(yz), delta)
    got, _ = _as_complex(y_rotated)
    scale = max(float(np.abs(yz).max(initial=0.0)), 1e-30)
    return float(np.abs(got - expected).max(initial=0.0)) / scale


def assert_invariant(model, x, graph, trials=8, seed=0, rtol=None):
    """The paper's basis-invariance (frame changes only, order-1 features and outputs) through
    assert_equivariant; raises AssertionError when it fails. Real [N, 2k] inputs are read as
    re/im pairs (the baseline's layout; outputs likewise), so the baseline is checked against the
    same property. rtol defaults to 1e-4 for float32 / complex64 inputs and 1e-10 otherwise.
    Returns the largest relative error seen.
    """
    x = np.asarray(x)
    if rtol is None:
        rtol = 1e-4 if x.dtype in (np.float32, np.complex64) else 1e-10
    z, real_pairs = _as_complex(x)
    if real_pairs:
        dtype = x.dtype

        def f(zz, g):
            y = np.asarray(model(_like(zz, True, dtype), g))
            return np.ascontiguousarray(_as_complex(y)[0])

        out = np.asarray(model(x, graph)).shape[1] // 2
        xin = np.ascontiguousarray(z)
    else:
        f, xin = model, x
        out = np.asarray(model(x, graph)).shape[1]
    try:
        result = assert_equivariant(f, xin, graph, "%dx1" % xin.shape[1], "%dx1" % out, trials=trials, seed=seed,
                                    tolerance=rtol, permutations=False)
    except _cvgnn.Error as e:
        raise AssertionError("model is not frame-equivariant: %s (%d nodes, %d edges)"
                             % (e, graph.num_nodes, graph.num_edges)) from None
    return result.frame_error
