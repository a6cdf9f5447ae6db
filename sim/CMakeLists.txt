# sim/: the planar swarm and the research on it. Builds on nn/.
#   env/          the environment: configuration, swarm, potential, nominal controller,
#                 observations, metrics
#   eval/         rollouts, evaluation of controllers and models, the learned policy, viewer pages
#   train/        DAgger, its configuration, checkpoints and training recipe
#   tasks/        the Task interface and its tasks: flocking, formation, goal, nbody
#   experiments/  sweeps over architectures and seeds, and their summaries
#   distributed/  MPI: the context, distributed sweeps, training, evaluation, agents and the
#                 domain-decomposed swarm
target_sources(cvgnn_sim PRIVATE
  env/swarm_config.cpp env/frames.cpp env/swarm.cpp env/potential.cpp env/potential_autodiff.cpp env/nominal_controller.cpp
  env/observation.cpp env/metrics.cpp
  eval/rollout.cpp eval/evaluation.cpp eval/gnn_policy.cpp eval/rollout_html.cpp
  eval/controller_names.cpp eval/feasibility_bounds.cpp
  train/dagger_config.cpp train/dagger.cpp train/checkpoint.cpp train/training_recipe.cpp
  tasks/task.cpp tasks/flocking_task.cpp tasks/formation_task.cpp tasks/goal_task.cpp
  tasks/nbody_task.cpp tasks/task_policy.cpp tasks/task_rollout.cpp tasks/task_trainer.cpp
  tasks/task_experiments.cpp tasks/task_factory.cpp
  experiments/experiments.cpp experiments/seed_summary.cpp
  distributed/mpi_context.cpp distributed/distributed_sweep.cpp
  distributed/distributed_training.cpp distributed/distributed_evaluation.cpp
  distributed/distributed_agents.cpp distributed/domain_decomposition.cpp)
cvgnn_public_headers(sim
  sim.h limits.h
  env/swarm_config.h env/frames.h env/swarm.h env/potential.h env/potential_autodiff.h
  env/nominal_controller.h env/observation.h env/metrics.h
  eval/rollout.h eval/evaluation.h eval/gnn_policy.h eval/rollout_html.h
  eval/controller_names.h eval/feasibility_bounds.h
  train/dagger_config.h train/dagger.h train/checkpoint.h train/training_recipe.h
  tasks/task.h tasks/flocking_task.h tasks/formation_task.h tasks/goal_task.h tasks/nbody_task.h
  tasks/task_policy.h tasks/task_rollout.h tasks/task_trainer.h tasks/task_experiments.h
  tasks/task_factory.h
  experiments/experiments.h experiments/seed_summary.h experiments/sweep_job_source.h
  distributed/mpi_context.h distributed/distributed_sweep.h distributed/distributed_training.h
  distributed/distributed_evaluation.h distributed/distributed_agents.h
  distributed/domain_decomposition.h)
if(CVGNN_MPI)
  # Only distributed/mpi_context.cpp includes mpi.h; it alone gets MPI's include path and
  # CVGNN_HAVE_MPI, so the other sources compile, and hit ccache, exactly as without MPI.
  set_source_files_properties(distributed/mpi_context.cpp TARGET_DIRECTORY cvgnn_sim PROPERTIES
    COMPILE_DEFINITIONS CVGNN_HAVE_MPI=1
    INCLUDE_DIRECTORIES "${MPI_CXX_INCLUDE_DIRS}")
  target_link_libraries(cvgnn_sim PRIVATE $<LINK_ONLY:MPI::MPI_CXX>)
endif()
find_package(nlohmann_json 3 REQUIRED)
# Header-only and used only inside the layer's sources.
target_link_libraries(cvgnn_sim PRIVATE $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)
