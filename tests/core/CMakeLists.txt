cvgnn_add_test(test_core
  test_tensor.cpp test_autodiff.cpp test_ops_gradcheck.cpp test_complex_convention.cpp
  test_forward_mode.cpp test_errors.cpp test_activations.cpp test_fast_math.cpp
  test_thread_pool.cpp test_matmul.cpp test_row_chain.cpp test_reduce.cpp)
