// The subcommands on the task pipeline (sim/tasks/): `cvgnn train|eval|rollout|sweep --task`
// for any task but flocking with its engineered features, which stays on the swarm pipeline.
#pragma once

#include <ostream>

#include "cvgnn/app/parsed_command.h"
#include "cvgnn/sim/experiments/sweep_job_source.h"

namespace cvgnn::app {

// Runs c (train, eval, rollout or sweep with c.task_pipeline); throws core::Error on failure. A
// sweep takes its training jobs from `jobs` when given (MPI ranks, distributed_sweep.h).
void run_task_command(const ParsedCommand& c, std::ostream& out,
                      sim::SweepJobSource* jobs = nullptr);

}  // namespace cvgnn::app
