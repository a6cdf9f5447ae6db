// Runs this build's `cvgnn` binary (CVGNN_CLI_PATH, defined for the test binaries that use it)
// through the shell, for the tests of the command as a user runs it.
#pragma once

#include <sys/wait.h>

#include <cstdio>
#include <string>

#include <catch2/catch.hpp>

namespace cvgnn::sim::testing {

struct CliRun {
  int exit_code;       // -1 when the command did not exit normally
  std::string output;  // stderr, and stdout unless `redirect` sends it elsewhere
};

// `args` is one shell string; `redirect` is applied to stdout after stderr joined the collected
// output (e.g. ">/dev/full", ">&-").
inline CliRun run_cli(const std::string& args, const std::string& redirect = "") {
  const std::string command = std::string(CVGNN_CLI_PATH) + " " + args + " 2>&1 " + redirect;
  std::FILE* pipe = ::popen(command.c_str(), "r");
  REQUIRE(pipe != nullptr);
  std::string output;
  char buffer[4096];
  for (size_t got; (got = std::fread(buffer, 1, sizeof buffer, pipe)) > 0;)
    output.append(buffer, got);
  const int status = ::pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, output};
}

}  // namespace cvgnn::sim::testing
