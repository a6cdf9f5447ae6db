cvgnn_add_test(test_sim
  test_swarm.cpp test_potential.cpp test_controller.cpp test_observation.cpp test_metrics.cpp
  test_rollout.cpp test_gnn_policy.cpp)
cvgnn_add_test(test_training test_training.cpp)
target_compile_definitions(test_training PRIVATE CVGNN_CLI_PATH="$<TARGET_FILE:cvgnn_cli>")
add_dependencies(test_training cvgnn_cli)
find_package(nlohmann_json 3 REQUIRED)
target_link_libraries(test_training PRIVATE nlohmann_json::nlohmann_json)
cvgnn_add_test(test_checkpoint test_checkpoint.cpp)
target_link_libraries(test_checkpoint PRIVATE nlohmann_json::nlohmann_json)
cvgnn_add_test(test_command_line test_command_line.cpp test_experiments.cpp)
target_compile_definitions(test_command_line PRIVATE CVGNN_CLI_PATH="$<TARGET_FILE:cvgnn_cli>")
add_dependencies(test_command_line cvgnn_cli)
target_link_libraries(test_command_line PRIVATE nlohmann_json::nlohmann_json)
