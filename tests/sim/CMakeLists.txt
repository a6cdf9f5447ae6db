cvgnn_add_test(test_sim
  test_swarm.cpp test_potential.cpp test_controller.cpp test_observation.cpp test_metrics.cpp
  test_rollout.cpp)
