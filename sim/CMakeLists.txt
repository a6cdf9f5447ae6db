# sim/: the planar swarm environment, nominal controller, observations, metrics and rollouts.
target_sources(cvgnn PRIVATE
  swarm_config.cpp frames.cpp swarm.cpp potential.cpp nominal_controller.cpp observation.cpp
  metrics.cpp rollout.cpp gnn_policy.cpp dagger.cpp checkpoint.cpp evaluation.cpp experiments.cpp
  command_line.cpp mpi_context.cpp distributed_sweep.cpp distributed_training.cpp
  distributed_command.cpp domain_decomposition.cpp distributed_evaluation.cpp
  distributed_agents.cpp rollout_html.cpp seed_summary.cpp training_recipe.cpp)
if(CVGNN_MPI)
  set_source_files_properties(mpi_context.cpp TARGET_DIRECTORY cvgnn PROPERTIES
    COMPILE_DEFINITIONS CVGNN_HAVE_MPI=1
    INCLUDE_DIRECTORIES "${MPI_CXX_INCLUDE_DIRS}")
endif()
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
# Both header-only and used only inside the library's sources.
target_link_libraries(cvgnn PRIVATE $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>
  $<BUILD_INTERFACE:CLI11::CLI11>)
set(CVGNN_PUBLIC_HEADERS ${CVGNN_PUBLIC_HEADERS}
  sim/swarm_config.h sim/frames.h sim/swarm.h sim/potential.h sim/potential_autodiff.h
  sim/nominal_controller.h sim/observation.h sim/metrics.h sim/rollout.h sim/sim.h
  sim/gnn_policy.h sim/dagger.h sim/checkpoint.h sim/evaluation.h sim/experiments.h
  sim/command_line.h sim/mpi_context.h sim/distributed_sweep.h sim/distributed_training.h
  sim/distributed_command.h sim/domain_decomposition.h sim/distributed_evaluation.h
  sim/distributed_agents.h sim/rollout_html.h sim/seed_summary.h sim/training_recipe.h
  sim/limits.h PARENT_SCOPE)
target_compile_definitions(cvgnn PRIVATE CVGNN_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/plots.py")

# The `cvgnn` command (its parser and runs are sim/command_line.cpp, in the library).
add_executable(cvgnn_cli cvgnn_main.cpp)
set_target_properties(cvgnn_cli PROPERTIES OUTPUT_NAME cvgnn RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
target_link_libraries(cvgnn_cli PRIVATE cvgnn)
target_compile_options(cvgnn_cli PRIVATE -Wall -Wextra)
install(TARGETS cvgnn_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
