"""The frame-invariance check, written on top of the bound frame functions (graph/frames.h).

A basis-invariant model Theta satisfies Theta(delta |> G, delta |> x)_i = exp(-i delta_i) Theta(G, x)_i
for every frame perturbation delta (SPEC.md section 1): rotating every body frame by delta_i
rotates each node's features and outputs by exp(-i delta_i) and each edge's rotation by
exp(i (delta_j - delta_i)).
"""

import numpy as np

from . import _cvgnn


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
    """max_i |model(delta |> G, delta |> x)_i - exp(-i delta_i) model(G, x)_i|, relative to max |model(G, x)|.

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
    """Raises AssertionError unless model is frame-equivariant on (x, graph) for `trials` random
    perturbations delta_i ~ U[0, 2 pi) (drawn by cvgnn.random_perturbation from `seed`).

    rtol (relative to max |output|) defaults to 1e-4 for float32 / complex64 inputs and 1e-10
    otherwise. Returns the largest relative error seen.
    """
    x = np.asarray(x)
    if rtol is None:
        rtol = 1e-4 if x.dtype in (np.float32, np.complex64) else 1e-10
    generator = _cvgnn.Generator(seed)
    worst = 0.0
    for trial in range(trials):
        delta = _cvgnn.random_perturbation(graph.num_nodes, generator)
        err = invariance_error(model, x, graph, delta)
        worst = max(worst, err)
        if not err <= rtol:
            raise AssertionError(
                "model is not frame-equivariant: relative error %.3g > %.3g on trial %d "
                "(seed %d, %d nodes, %d edges)" % (err, rtol, trial, seed, graph.num_nodes, graph.num_edges))
    return worst
