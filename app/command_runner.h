// Runs a ParsedCommand in this process: checks its paths, locks its output and does the work.
#pragma once

#include <iosfwd>
#include <string>

#include "cvgnn/app/parsed_command.h"

namespace cvgnn::app {

// The problem with the command's paths, or "" when none: an output that is empty, a directory
// where a file is expected (or the reverse), a device node or other non-regular file, a
// directory that cannot be created or written, a trajectory larger than the free space; an
// input model file that does not exist or is not a regular file. Creates the output
// directories (and removes a probe file it writes into each).
std::string check_paths(const ParsedCommand& command);

// Prints help or the parse error, or checks the paths (exit 2 on a problem) and runs the work
// (exit 1 with a message on failure, "out of memory: ..." for std::bad_alloc). Never throws.
int run_command(const ParsedCommand& command, std::ostream& out, std::ostream& err) noexcept;

// `code`, or a failure when what was written to `out` or `err` did not all arrive: a report
// that was not seen (stdout on a full disk, a closed pipe) is not a success. `name` prefixes
// the message ("cvgnn train").
int check_written(int code, const std::string& name, std::ostream& out, std::ostream& err);

}  // namespace cvgnn::app
