"""NumPy in and out: dtypes, zero-copy outputs and views, clear errors."""
import numpy as np
import pytest

import cvgnn
from conftest import random_complex


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.complex64, np.complex128])
def test_variable_round_trips_every_dtype(dtype, rng):
    a = random_complex(rng, (4, 3)).astype(dtype) if np.dtype(dtype).kind == "c" else rng.standard_normal((4, 3)).astype(dtype)
    v = cvgnn.Variable(a)
    assert v.dtype == np.dtype(dtype)
    assert v.shape == (4, 3)
    np.testing.assert_array_equal(v.value, a)
    assert not np.shares_memory(v.value, a)  # NumPy -> cvgnn copies once


def test_variable_value_is_a_view_of_the_node(rng):
    v = cvgnn.Variable(rng.standard_normal((3, 2)))
    view = v.value
    view[0, 0] = 42.0
    assert v.value[0, 0] == 42.0
    assert np.shares_memory(v.value, view)
    assert np.shares_memory(v.value, v.value)


def test_outputs_own_their_tensor_without_copy(rng):
    g = cvgnn.random_graph(9, 3)
    model = cvgnn.InvariantGNN64(4, 2, seed=2)
    y = model(random_complex(rng, (9, 3)), g)
    # The array owns the C++ tensor through a capsule: no NumPy-allocated buffer behind it.
    assert y.base is not None and type(y.base).__name__ == "PyCapsule"
    assert y.flags.c_contiguous and y.dtype == np.complex128


def test_gradients_flow_and_follow_the_pytorch_convention(rng):
    z = random_complex(rng, (5,))
    v = cvgnn.Variable(z, requires_grad=True)
    loss = cvgnn.sum(cvgnn.abs2(v))  # L = sum |z|^2: grad = dL/dRe + i dL/dIm = 2 z
    assert v.grad is None
    loss.backward()
    np.testing.assert_allclose(v.grad, 2 * z, rtol=1e-14)


def test_wrong_dtype_is_a_type_error(rng):
    model = cvgnn.InvariantGNN(4, 2)
    g = cvgnn.random_graph(6, 1)
    with pytest.raises(TypeError, match="complex64"):
        model(random_complex(rng, (6, 3), np.complex128), g)
    with pytest.raises(TypeError, match="dtype"):
        cvgnn.Variable(np.arange(4))  # integers are not a cvgnn element type
    with pytest.raises(TypeError, match="integers"):
        cvgnn.Graph(3, [0.0, 1.0], [1, 2])


def test_wrong_shape_is_a_value_error(rng):
    model = cvgnn.InvariantGNN(4, 2)
    g = cvgnn.random_graph(6, 1)
    opt = cvgnn.Adam(model, lr=1e-3)
    with pytest.raises(ValueError, match=r"shape \(6, 3\)"):
        model.train_step(opt, random_complex(rng, (6, 2), np.complex64), g, random_complex(rng, (6, 1), np.complex64))
    with pytest.raises(ValueError, match="same length"):
        cvgnn.Graph(3, [0, 1], [1])


def test_non_contiguous_input_is_a_value_error(rng):
    g = cvgnn.random_graph(6, 1)
    x = random_complex(rng, (6, 6), np.complex64)[:, ::2]
    assert not x.flags.c_contiguous
    with pytest.raises(ValueError, match="C-contiguous"):
        cvgnn.InvariantGNN(4, 2)(x, g)
    np.testing.assert_array_equal(cvgnn.InvariantGNN(4, 2)(np.ascontiguousarray(x), g).shape, (6, 1))


def test_library_errors_raise_cvgnn_error():
    assert issubclass(cvgnn.Error, ValueError)
    with pytest.raises(cvgnn.Error, match="out of range|node"):
        cvgnn.Graph(2, [0, 5], [1, 0])
    with pytest.raises(cvgnn.Error):
        cvgnn.load_model("/nonexistent/model.json")
    with pytest.raises(cvgnn.Error):
        cvgnn.SwarmConfig(num_agents=-3).validate()


def test_backward_needs_a_seed_of_the_right_shape(rng):
    v = cvgnn.Variable(random_complex(rng, (3, 2)), requires_grad=True)
    y = v * v
    with pytest.raises(ValueError, match=r"shape \(3, 2\)"):
        y.backward(np.ones((2, 3), np.complex128))
    y.backward(np.ones((3, 2), np.complex128))
    np.testing.assert_allclose(v.grad, 2 * np.conj(v.value), rtol=1e-14)
