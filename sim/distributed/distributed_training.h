// Data-parallel DAgger over MPI ranks: `mpirun -n K cvgnn train ...` (docs/distributed.md).
//
// Every rank runs the same episodes (an episode is one sequential trajectory of the swarm, a
// small part of the work) and draws the same minibatches; each rank differentiates its share of
// every minibatch, and the gradients are summed with a fixed-order allreduce
// (MpiContext::allreduce_sum_ordered), so every rank takes the same Adam step and a run is
// deterministic. With one rank this is the single-process trainer; with K ranks and the same
// global minibatch the weights agree with it to float rounding. Rank 0 writes the model, its
// training record and the checkpoints.
#pragma once

#include "cvgnn/sim/experiments/experiments.h"
#include "cvgnn/sim/distributed/mpi_context.h"

namespace cvgnn::sim {

// Makes `trainer` data-parallel over `context`'s ranks (nothing to do for one rank).
void make_data_parallel(DaggerTrainer& trainer, const MpiContext& context);

// train_model over `context`'s ranks (collective). Resuming a checkpoint needs one rank.
void train_model_distributed(const TrainJob& job, const MpiContext& context);

}  // namespace cvgnn::sim
