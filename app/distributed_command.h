// The `cvgnn` command under an MPI launcher (docs/distributed.md): sweep, train and eval run over
// all ranks; rollout and demo run on rank 0 alone. With one rank it is run_command (eval runs
// its episodes one after another on the domain-decomposed swarm of one slab, same results).
#pragma once

#include <iosfwd>

#include "cvgnn/app/parsed_command.h"
#include "cvgnn/sim/distributed/mpi_context.h"

namespace cvgnn::app {

// Collective: every rank calls it with the same command. Output and messages come from rank 0
// (a rank's own failure is reported by that rank, then every rank ends with exit code 1).
int run_distributed_command(const ParsedCommand& command, std::ostream& out,
                            std::ostream& err) noexcept;

}  // namespace cvgnn::app
