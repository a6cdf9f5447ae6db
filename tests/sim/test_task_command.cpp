// `cvgnn train|eval|rollout|sweep --task`: every task trains, evaluates and rolls out through the
// command, a model is refused for another task or observation by name, flags that belong to
// another pipeline are refused, and a user architecture from a plugin trains on a task.
#include <filesystem>
#include <nlohmann/json.hpp>

#include "cvgnn/core/file_io.h"
#include "support/scratch_directory.h"
#include "support/sim_support.h"

using namespace cvgnn;
using Catch::Contains;

namespace {
const char* kTiny =
    "--layers 2 --width 4 --episodes 2 --updates 3 --validate-every 1 "
    "--validation-episodes 2 --steps 20 --threads 1";
}

TEST_CASE("every task trains, evaluates and rolls out through the command", "[cli][tasks]") {
  const testing::ScratchDirectory scratch;
  const std::string dir = scratch.path().string();
  for (const std::string task : {"formation", "goal", "nbody"}) {
    INFO("task " << task);
    const std::string model = dir + "/" + task + ".json";
    auto r =
        testing::run_cli("train --task " + task + " --arch invariant " + kTiny + " --out " + model);
    REQUIRE(r.exit_code == 0);
    CHECK_THAT(r.output, Contains("wrote " + model));
    const auto record = nlohmann::json::parse(core::read_file(model + ".training.json"));
    CHECK(record.at("task") == task);
    CHECK(record.at("validation_curve").size() == 2);
    r = testing::run_cli("eval --task " + task + " --model " + model +
                         " --episodes 2 --steps 10 --threads 1 --out " + dir + "/ev_" + task);
    REQUIRE(r.exit_code == 0);
    const auto summary =
        nlohmann::json::parse(core::read_file(dir + "/ev_" + task + "/summary.json"));
    CHECK(summary.at("task") == task);
    CHECK(summary.at("final_errors").size() == 2);
    CHECK(std::filesystem::exists(dir + "/ev_" + task + "/error.csv"));
    r = testing::run_cli("eval --task " + task +
                         " --controller nominal --episodes 2 --steps 10 "
                         "--threads 1 --out " +
                         dir + "/ex_" + task);
    REQUIRE(r.exit_code == 0);
    CHECK_THAT(r.output, Contains("expert on " + task));
    r = testing::run_cli("rollout --task " + task + " --model " + model + " --steps 5 --out " +
                         dir + "/" + task + ".csv");
    REQUIRE(r.exit_code == 0);
    const std::string csv = core::read_file(dir + "/" + task + ".csv");
    // A header and (steps + 1) x agents rows.
    CHECK(std::count(csv.begin(), csv.end(), '\n') > 6);
  }
  // The raw observation with the tensor_product model, and refusals by name.
  const std::string raw = dir + "/raw.json";
  REQUIRE(testing::run_cli("train --task formation --observation raw --arch tensor_product " +
                           std::string(kTiny) + " --out " + raw)
              .exit_code == 0);
  auto r = testing::run_cli("eval --task formation --model " + raw + " --out " + dir + "/x");
  CHECK(r.exit_code == 1);
  CHECK_THAT(r.output, Contains("raw observation") && Contains("--observation raw"));
  r = testing::run_cli("eval --task goal --model " + dir + "/formation.json --out " + dir + "/x");
  CHECK(r.exit_code == 1);
  CHECK_THAT(r.output, Contains("trained on the formation task") && Contains("--task formation"));
  r = testing::run_cli("train --task formation --observation raw --arch invariant " +
                       std::string(kTiny) + " --out " + dir + "/bad.json");
  CHECK(r.exit_code == 1);
  CHECK_THAT(r.output, Contains("invariant") && Contains("raw observation"));
}

TEST_CASE("task flags are refused where they do not apply", "[cli][tasks][errors]") {
  const struct {
    const char* args;
    const char* message;
  } cases[] = {
      {"train --task swarming --arch invariant --layers 2 --width 4 --out m.json",
       "\"swarming\" is not a task"},
      {"eval --task formation --observation cooked --controller nominal --out x",
       "unknown observation mode \"cooked\""},
      {"eval --task formation --radius 2 --controller nominal --out x",
       "--radius is a flag of the swarm tasks"},
      {"eval --task nbody --bounds 2 --controller nominal --out x", "--bounds is for the flocking"},
      {"eval --task goal --controller decentralized --out x", "its expert, --controller nominal"},
      {"rollout --task goal --compare nominal,decentralized --html p.html",
       "\"decentralized\" is for the flocking task"},
      {"train --task formation --arch invariant --layers 2 --width 4 --out m.json --resume "
       "--checkpoint c",
       "--checkpoint is for the flocking task's own trainer"},
      {"eval --task formation --agents 2 --controller nominal --out x", "--agents"},
  };
  for (const auto& c : cases) {
    INFO(c.args);
    const auto r = testing::run_cli(c.args);
    CHECK(r.exit_code == 2);
    CHECK_THAT(r.output, Contains(c.message));
  }
}

#ifdef CVGNN_EXAMPLE_PLUGIN
TEST_CASE("a user architecture from a plugin trains on a task through the command",
          "[cli][tasks][plugin]") {
  const testing::ScratchDirectory scratch;
  const std::string model = scratch.path().string() + "/gat.json";
  auto r = testing::run_cli(std::string("--plugin ") + CVGNN_EXAMPLE_PLUGIN +
                            " train --task formation --arch outside_gat --option heads=2 " + kTiny +
                            " --out " + model);
  REQUIRE(r.exit_code == 0);
  CHECK(nlohmann::json::parse(core::read_file(model + ".training.json")).at("arch") ==
        "outside_gat");
  r = testing::run_cli(std::string("--plugin ") + CVGNN_EXAMPLE_PLUGIN +
                       " eval --task formation --model " + model +
                       " --episodes 2 --steps 10 "
                       "--out " +
                       scratch.path().string() + "/ev");
  CHECK(r.exit_code == 0);
  CHECK_THAT(r.output, Contains("final formation error"));
}
#endif
