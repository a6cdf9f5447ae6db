// Data-parallel DAgger over K ranks against the single-process trainer with the same global
// minibatch: for K = 1 the same bits, for K > 1 the same weights to float rounding, and every
// rank holds exactly the same weights.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "cvgnn/sim/train/dagger.h"
#include "cvgnn/sim/distributed/distributed_training.h"
#include "support/mpi_support.h"

using namespace cvgnn::sim;

namespace {
// 24 updates on a replay buffer that keeps every transition, at the library's learning rate.
DaggerConfig small_config(const std::string& arch) {
  const DaggerConfig defaults;
  DaggerConfig c = cvgnn::testing::tiny_dagger_config(arch);
  c.env.num_agents = 12;
  c.episodes = 3;
  c.steps = 15;
  c.updates_per_episode = 8;
  c.batch_size = 7;  // not a multiple of the rank count: shares of different sizes
  c.buffer_capacity = defaults.buffer_capacity;
  c.checkpoint_every = defaults.checkpoint_every;
  c.seed = 5;
  c.learning_rate = defaults.learning_rate;
  return c;
}
}  // namespace

int main() {
  return cvgnn::testing::run("test_mpi_training", [] {
    const MpiContext& world = MpiContext::world();
    for (const std::string arch : {"invariant", "baseline"}) {
      DaggerTrainer single(small_config(arch));
      single.train();
      DaggerTrainer shared(small_config(arch));
      make_data_parallel(shared, world);
      shared.train();
      const auto a = single.flat_parameters(), b = shared.flat_parameters();
      MPI_CHECK(a.size() == b.size());
      double worst = 0;
      for (size_t k = 0; k < std::min(a.size(), b.size()); ++k)
        worst = std::max(worst, std::abs(a[k] - b[k]) / (1e-3 + std::abs(a[k])));
      if (world.size() == 1) {
        MPI_CHECK(a == b);
      } else {
        // The minibatch gradient is summed in another order than one backward sums it: the
        // weights differ by float rounding (a few ulps per update, 24 updates).
        MPI_CHECK(worst < 1e-4);
      }
      MPI_CHECK(a != std::vector<double>(a.size(), 0.0));
      if (world.is_root())
        std::printf("%s: largest relative weight difference %.3g\n", arch.c_str(), worst);
      // Every rank took the same steps: the same bits everywhere.
      std::string mine(reinterpret_cast<const char*>(b.data()), b.size() * sizeof(double));
      const auto all = world.allgather(mine);
      for (const auto& other : all) MPI_CHECK(other == mine);
    }
  });
}
