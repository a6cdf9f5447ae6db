// The `cvgnn` command line, in two steps: parse_command_line turns an argument vector into a
// ParsedCommand (pure: no files touched, no work run, never throws, so a fuzzer can feed it
// anything), and run_command checks the paths and runs it. docs/reliability.md
// lists every flag's range, the exit codes and the limits.
//
//   exit 0: done (or help printed); 1: the work failed (message names what); 2: a bad flag,
//   value or path, found before any work starts.
#pragma once

#include "cvgnn/app/command_parser.h"
#include "cvgnn/app/command_runner.h"

namespace cvgnn::app {

// parse_command_line + run_command on std::cout / std::cerr; under an MPI launcher
// run_distributed_command (distributed_command.h).
int command_main(int argc, char** argv) noexcept;

}  // namespace cvgnn::app
