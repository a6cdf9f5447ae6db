// `cvgnn eval` under mpirun (the command's distributed path, app/distributed_command.h) against
// the single-process evaluation: the same episode costs within 1e-12, the summary written once.
#include <cmath>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "cvgnn/core/file_io.h"
#include "cvgnn/app/command_parser.h"
#include "cvgnn/app/distributed_command.h"
#include "support/mpi_support.h"

using namespace cvgnn::sim;
using namespace cvgnn::app;
namespace fs = std::filesystem;

int main(int argc, char** argv) {
  return cvgnn::testing::run("test_mpi_command", [&] {
    const MpiContext& world = MpiContext::world();
    const fs::path work = argc > 1 ? fs::path(argv[1]) : fs::temp_directory_path() / "mpi_cmd";
    if (world.is_root()) fs::remove_all(work);
    world.barrier();
    const std::string out = (work / "eval").string();
    for (const char* controller : {"nominal", "decentralized"}) {
      const ParsedCommand command =
          parse_command_line({"eval", "--controller", controller, "--agents", "40", "--episodes",
                              "3", "--steps", "60", "--out", out});
      MPI_CHECK(command.kind == CommandKind::kEval);
      MPI_CHECK(run_distributed_command(command, std::cout, std::cerr) == kExitSuccess);
      world.barrier();
      if (!world.is_root()) continue;
      const EvaluationRun single =
          evaluate_named(controller, false, command.eval.env,
                         test_seeds(command.eval.first_seed, 3), command.eval.options, 1);
      const auto summary =
          nlohmann::json::parse(cvgnn::core::read_file((fs::path(out) / "summary.json").string()));
      MPI_CHECK(summary["episodes"] == 3);
      MPI_CHECK(summary["costs"].size() == 3);
      for (size_t k = 0; k < 3 && k < summary["costs"].size(); ++k) {
        const double cost = summary["costs"][k].get<double>();
        MPI_CHECK(std::abs(cost - single.results[k].cost) <= 1e-12 * single.results[k].cost);
      }
    }
  });
}
