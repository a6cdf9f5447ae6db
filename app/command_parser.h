// Reads the `cvgnn` command line into a ParsedCommand. Pure: no files touched, no work run,
// never throws, so a fuzzer can feed it anything. docs/reliability.md lists every flag's range.
#pragma once

#include <string>
#include <vector>

#include "cvgnn/app/parsed_command.h"

namespace cvgnn::app {

// `args` without the program name. Checks every value against its range, the flags against each
// other (--resume needs --checkpoint; --model or --controller) and the memory the run would need
// against this machine's memory; reads nothing but the memory limit.
ParsedCommand parse_command_line(const std::vector<std::string>& args) noexcept;

// A byte count for messages, in decimal units to three digits ("1.5 GB").
std::string readable_bytes(double bytes);

}  // namespace cvgnn::app
