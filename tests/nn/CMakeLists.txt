cvgnn_add_test(test_nn
  test_modules.cpp test_module_gradcheck.cpp test_invariance.cpp test_optimizers.cpp
  test_model_file.cpp test_agent_runtime.cpp test_model_registry.cpp test_toolkit.cpp
  test_file_io.cpp test_inference.cpp test_fusion.cpp test_open_aggregation.cpp
  test_conditioned_layers.cpp)
