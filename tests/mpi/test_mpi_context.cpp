// MpiContext over K ranks: the ordered allreduce gives on every rank exactly the sum in rank
// order; alltoall and allgather deliver every rank's bytes to the right rank.
#include <cmath>
#include <string>
#include <vector>

#include "cvgnn/core/random.h"
#include "support/mpi_support.h"

using cvgnn::sim::MpiContext;

int main() {
  return cvgnn::testing::run("test_mpi_context", [] {
    const MpiContext& world = MpiContext::world();
    const int k = world.size(), me = world.rank();
    MPI_CHECK(cvgnn::sim::mpi_built());
    // Values of wildly different magnitudes, where the order of addition changes the bits.
    auto contribution = [](int rank, int n) {
      cvgnn::core::Generator gen(1234 + static_cast<uint64_t>(rank));
      std::vector<double> v(n);
      for (double& x : v) x = gen.normal() * std::pow(10.0, gen.uniform(-8.0, 8.0));
      return v;
    };
    const int n = 257;
    std::vector<double> values = contribution(me, n);
    world.allreduce_sum_ordered(values);
    std::vector<double> expected = contribution(0, n);
    for (int r = 1; r < k; ++r) {
      const auto v = contribution(r, n);
      for (int i = 0; i < n; ++i) expected[i] += v[i];
    }
    for (int i = 0; i < n; ++i) MPI_CHECK(values[i] == expected[i]);  // the same bits

    std::vector<std::string> to_rank(k);
    for (int r = 0; r < k; ++r) to_rank[r] = std::string(static_cast<size_t>(r + me), 'a' + me);
    const auto from = world.alltoall(to_rank);
    MPI_CHECK(static_cast<int>(from.size()) == k);
    for (int r = 0; r < k; ++r)
      MPI_CHECK(from[r] == std::string(static_cast<size_t>(r + me), 'a' + r));

    const auto all = world.allgather(std::to_string(me * me));
    for (int r = 0; r < k; ++r) MPI_CHECK(all[r] == std::to_string(r * r));
    std::string message = me == 0 ? "from the root" : "";
    world.broadcast(message);
    MPI_CHECK(message == "from the root");
    MPI_CHECK(world.allreduce_sum(int64_t{me}) == int64_t{k} * (k - 1) / 2);
    MPI_CHECK(world.allreduce_max(int64_t{me}) == k - 1);
  });
}
