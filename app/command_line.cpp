#include "cvgnn/app/command_line.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <iostream>

#include "cvgnn/app/distributed_command.h"
#include "cvgnn/sim/distributed/mpi_context.h"

namespace cvgnn::app {

using namespace cvgnn::sim;  // the application is written in the library's terms

int command_main(int argc, char** argv) noexcept {
  // A closed standard stream would be handed to the next file opened (a lock file, the
  // trajectory), which then receives the messages. /dev/null opened read-only holds its place:
  // writes to it still fail (EBADF), so a closed stdout is reported, not written into a file.
  for (int fd = 0; fd <= 2; ++fd) {
    if (::fcntl(fd, F_GETFD) != -1 || errno != EBADF) continue;
    const int null_fd = ::open("/dev/null", O_RDONLY);
    if (null_fd >= 0 && null_fd != fd) {
      ::dup2(null_fd, fd);
      ::close(null_fd);
    }
  }
  std::vector<std::string> args;
  try {
    for (int i = 1; i < argc; ++i) args.emplace_back(argv[i]);
  } catch (...) {
    std::fputs("cvgnn: out of memory while reading the command line\n", stderr);
    return kExitFailure;
  }
  const ParsedCommand command = parse_command_line(args);
  // Under mpirun (docs/distributed.md) the work is spread over the ranks.
  if (launched_by_mpi()) {
    const int code = run_distributed_command(command, std::cout, std::cerr);
    try {
      return check_written(code, "cvgnn", std::cout, std::cerr);
    } catch (...) {
      return kExitFailure;
    }
  }
  return run_command(command, std::cout, std::cerr);
}

}  // namespace cvgnn::app
