// A minimal harness for the tests that run under mpirun (tests/mpi/CMakeLists.txt): MPI_CHECK
// records a failure with its rank and line, and the exit code of rank 0 says whether any rank
// failed. These programs have their own main(), not Catch2's; sim_support.h comes along for
// the shared fixtures (tiny_dagger_config).
#pragma once

#include <cstdio>
#include <exception>
#include <functional>

#include "cvgnn/sim/distributed/mpi_context.h"
#include "support/sim_support.h"

namespace cvgnn::testing {

inline int& failures() {
  static int count = 0;
  return count;
}

#define MPI_CHECK(condition)                                                                  \
  do {                                                                                        \
    if (!(condition)) {                                                                       \
      std::fprintf(stderr, "rank %d: %s:%d: CHECK(%s) failed\n",                              \
                   ::cvgnn::sim::MpiContext::world().rank(), __FILE__, __LINE__, #condition); \
      ++::cvgnn::testing::failures();                                                        \
    }                                                                                         \
  } while (0)

// Runs the test body on every rank; returns 0 when no rank failed a check or threw.
inline int run(const char* name, const std::function<void()>& body) {
  auto& world = ::cvgnn::sim::MpiContext::world();
  try {
    body();
  } catch (const std::exception& e) {
    // The other ranks may be waiting in a collective: end them all rather than hang.
    std::fprintf(stderr, "rank %d: %s threw: %s\n", world.rank(), name, e.what());
    std::fflush(stderr);
    world.abort(1);
  }
  const int64_t total = world.allreduce_sum(int64_t{failures()});
  if (world.is_root())
    std::printf("%s on %d ranks: %s (%lld failed checks)\n", name, world.size(),
                total == 0 ? "passed" : "FAILED", static_cast<long long>(total));
  return total == 0 ? 0 : 1;
}

}  // namespace cvgnn::testing
