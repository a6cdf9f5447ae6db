// A sweep over K ranks against the single-process sweep: every job trained exactly once, the
// same model files byte for byte, the same results.json apart from the wall times.
#include <filesystem>
#include <nlohmann/json.hpp>

#include "cvgnn/core/file_io.h"
#include "cvgnn/sim/distributed/distributed_sweep.h"
#include "cvgnn/sim/experiments/experiments.h"
#include "support/mpi_support.h"

using namespace cvgnn::sim;
namespace fs = std::filesystem;

int main(int argc, char** argv) {
  return cvgnn::testing::run("test_mpi_sweep", [&] {
    const MpiContext& world = MpiContext::world();
    const fs::path work = argc > 1 ? fs::path(argv[1]) : fs::temp_directory_path() / "mpi_sweep";
    SweepOptions o;
    o.episodes = 1;
    o.jobs = 1;
    o.threads = 1;
    o.test_episodes = 2;
    o.layers = {1, 2};
    o.widths = {2, 3};
    o.base.env.num_agents = 12;
    o.base.steps = 10;
    o.base.updates_per_episode = 4;
    o.base.batch_size = 4;
    const fs::path single = work / "single", shared = work / "shared";
    if (world.is_root()) {
      fs::remove_all(work);
      o.out = single.string();
      run_sweep(o);
    }
    world.barrier();
    o.out = shared.string();
    o.job_source = make_mpi_job_source(world);
    run_sweep(o);
    const int64_t taken = o.job_source->jobs_taken();
    MPI_CHECK(world.allreduce_sum(taken) == 8);  // 2 archs x 2 layers x 2 widths, each once
    world.barrier();
    if (!world.is_root()) return;
    int models = 0;
    for (const auto& entry : fs::directory_iterator(single / "models")) {
      const fs::path other = shared / "models" / entry.path().filename();
      MPI_CHECK(fs::exists(other));
      if (fs::exists(other))
        MPI_CHECK(cvgnn::core::read_file(entry.path().string()) ==
                  cvgnn::core::read_file(other.string()));
      ++models;
    }
    MPI_CHECK(models == 16);  // 8 models and their training records
    auto results = [](const fs::path& dir) {
      auto j = nlohmann::json::parse(cvgnn::core::read_file((dir / "results.json").string()));
      j.erase("train_seconds");
      j.erase("total_seconds");
      return j;
    };
    MPI_CHECK(results(single) == results(shared));
    MPI_CHECK(results(single)["models"].size() == 8);
  });
}
