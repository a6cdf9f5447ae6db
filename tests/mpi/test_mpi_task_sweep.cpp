// A task's sweep (sim/tasks/task_experiments.h) over K ranks against the single-process one:
// every job trained exactly once, the same model files byte for byte, the same results.json
// apart from the wall times.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cvgnn/core/file_io.h"
#include "cvgnn/sim/distributed/distributed_sweep.h"
#include "cvgnn/sim/tasks/task_experiments.h"
#include "support/mpi_support.h"

using namespace cvgnn::sim;
namespace fs = std::filesystem;

int main(int argc, char** argv) {
  return cvgnn::testing::run("test_mpi_task_sweep", [&] {
    const MpiContext& world = MpiContext::world();
    const fs::path work =
        argc > 1 ? fs::path(argv[1]) : fs::temp_directory_path() / "mpi_task_sweep";
    TaskSweepOptions o;
    o.base.task.name = "formation";
    o.base.episodes = 2;
    o.base.steps = 10;
    o.base.updates_per_episode = 3;
    o.base.validate_every = 1;
    o.base.validation_episodes = 2;
    o.seeds = 2;
    o.test_episodes = 2;
    o.grid = {{"invariant", ObservationMode::kEngineered, 1, 2},
              {"baseline", ObservationMode::kEngineered, 1, 2},
              {"tensor_product", ObservationMode::kRaw, 1, 2}};
    std::ostringstream log;
    const fs::path single = work / "single", shared = work / "shared";
    if (world.is_root()) {
      fs::remove_all(work);
      o.out = single.string();
      MPI_CHECK(run_task_sweep(o, log));
    }
    world.barrier();
    o.out = shared.string();
    const auto jobs = make_mpi_job_source(world);
    o.job_source = jobs.get();
    const bool wrote = run_task_sweep(o, log);
    MPI_CHECK(wrote == world.is_root());
    MPI_CHECK(world.allreduce_sum(jobs->jobs_taken()) == 6);  // 3 entries x 2 seeds, each once
    world.barrier();
    if (!world.is_root()) return;
    int models = 0;
    for (const auto& entry : fs::directory_iterator(single)) {
      const std::string name = entry.path().filename().string();
      if (!entry.is_regular_file()) continue;  // rollouts/, compared below
      if (name.find(".training.json") != std::string::npos || name.rfind("results", 0) == 0)
        continue;
      const fs::path other = shared / name;
      MPI_CHECK(fs::exists(other));
      if (fs::exists(other))
        MPI_CHECK(cvgnn::core::read_file(entry.path().string()) ==
                  cvgnn::core::read_file(other.string()));
      ++models;
    }
    MPI_CHECK(models == 6);
    // The best models' trajectories of the first test episode, and the expert's.
    for (const char* csv :
         {"expert.csv", "invariant.csv", "baseline.csv", "tensor_product_raw.csv"})
      MPI_CHECK(cvgnn::core::read_file((single / "rollouts" / csv).string()) ==
                cvgnn::core::read_file((shared / "rollouts" / csv).string()));
    auto results = [](const fs::path& dir) {
      auto j = nlohmann::json::parse(cvgnn::core::read_file((dir / "results.json").string()));
      j.erase("wall_seconds");
      for (auto& [name, m] : j["models"].items()) m.erase("train_seconds");
      return j;
    };
    MPI_CHECK(results(single) == results(shared));
    MPI_CHECK(results(single)["models"].size() == 6);
  });
}
