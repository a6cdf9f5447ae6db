// Sweeps over MPI ranks: `mpirun -n K cvgnn sweep ...` trains the sweep's models on all ranks
// and evaluates them on rank 0 (docs/distributed.md).
//
// Jobs are handed out on request (dynamic assignment, so one slow model does not leave the other
// ranks idle): a server thread on rank 0 answers each request with the next untrained job index,
// and rank 0's own workers take from the same counter. Each model's training is determined by its
// configuration alone, so which rank trains it changes nothing: the models, tables and figures
// equal those of the single-process sweep. Model files, checkpoints and results go to the same
// directory, which must be on a file system all ranks share. A sweep interrupted and restarted
// (with any number of ranks) resumes as the single-process one does.
#pragma once

#include <atomic>
#include <cstddef>
#include <memory>
#include <mutex>
#include <thread>

#include "cvgnn/sim/distributed/mpi_context.h"
#include "cvgnn/sim/experiments/sweep_job_source.h"

namespace cvgnn::sim {

// The job source of `context`'s ranks (every rank must make one, collectively).
std::shared_ptr<SweepJobSource> make_mpi_job_source(const MpiContext& context);

}  // namespace cvgnn::sim
