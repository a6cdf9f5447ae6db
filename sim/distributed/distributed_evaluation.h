// Evaluation of a controller or a model over MPI ranks, one domain-decomposed rollout per test
// episode (domain_decomposition.h): what `mpirun -n K cvgnn eval ...` runs.
#pragma once

#include <string>
#include <vector>

#include "cvgnn/sim/distributed/domain_decomposition.h"
#include "cvgnn/sim/eval/evaluation.h"

namespace cvgnn::sim {

// As evaluate_named ("nominal", "decentralized" or a model file), collectively over `context`'s
// ranks; every rank returns the same run. `stats` (optional): this rank's totals over the
// episodes (steps, bytes sent, most owned and ghost agents, migrations, seconds).
EvaluationRun evaluate_distributed(const std::string& model_or_controller, bool is_model,
                                   const SwarmConfig& env, const std::vector<uint64_t>& seeds,
                                   const RolloutOptions& options, const MpiContext& context,
                                   DistributedStats* stats = nullptr);

}  // namespace cvgnn::sim
