// DAgger training: determinism, checkpoint/resume equivalence, learning on a small problem,
// configuration errors; and the cvgnn command's exit codes and outputs.
#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "cvgnn/nn/io/model_file.h"
#include "cvgnn/sim/train/dagger.h"
#include "cvgnn/sim/eval/evaluation.h"
#include "cvgnn/sim/eval/gnn_policy.h"
#include "support/sim_support.h"

using namespace cvgnn;
using namespace cvgnn::sim;
namespace fs = std::filesystem;

namespace {

using testing::tiny_dagger_config;

// A fresh path in this process's scratch directory (removed at exit).
fs::path scratch(const std::string& name) {
  static const testing::ScratchDirectory root("training");
  fs::path p = root / name;
  fs::remove_all(p);
  return p;
}

}  // namespace

TEST_CASE("training is deterministic for a seed and differs across seeds", "[training]") {
  for (const std::string arch : {"invariant", "baseline"}) {
    DaggerTrainer a(tiny_dagger_config(arch)), b(tiny_dagger_config(arch));
    a.train();
    b.train();
    CHECK(a.flat_parameters() == b.flat_parameters());
    auto other = tiny_dagger_config(arch);
    other.seed = 4;
    DaggerTrainer c(other);
    c.train();
    CHECK(c.flat_parameters() != a.flat_parameters());
  }
}

TEST_CASE("an interrupted and resumed run ends with the same weights as an uninterrupted one",
          "[training]") {
  for (const std::string arch : {"invariant", "baseline"}) {
    const fs::path dir = scratch("resume_" + arch);
    DaggerTrainer straight(tiny_dagger_config(arch));
    straight.train();
    {
      DaggerTrainer interrupted(tiny_dagger_config(arch));
      interrupted.train_episodes(3, dir.string());  // checkpoint after episode 2, then "killed"
      REQUIRE(interrupted.episodes_done() == 3);
    }
    REQUIRE(fs::exists(dir / "checkpoint.json"));
    DaggerTrainer resumed(tiny_dagger_config(arch));
    int64_t first_episode = -1;
    resumed.train(dir.string(), /*resume=*/true, [&](const EpisodeReport& r) {
      if (first_episode < 0) first_episode = r.episode;
    });
    CHECK(first_episode == 3);  // episode 3 is redone from the checkpoint of episode 2
    CHECK(resumed.flat_parameters() == straight.flat_parameters());

    // A checkpoint of another configuration is refused.
    auto other = tiny_dagger_config(arch);
    other.learning_rate = 0.5;
    DaggerTrainer mismatched(other);
    CHECK_THROWS_WITH(mismatched.train(dir.string(), true),
                      Catch::Contains("different training configuration"));
    fs::remove_all(dir);
  }
}

TEST_CASE("the learner improves on the expert's labels", "[training]") {
  auto c = tiny_dagger_config("invariant");
  c.episodes = 6;
  c.updates_per_episode = 40;
  c.learning_rate = 3e-3;
  std::vector<double> losses;
  DaggerTrainer trainer(c);
  trainer.train("", false, [&](const EpisodeReport& r) { losses.push_back(r.loss); });
  REQUIRE(losses.size() == 6);
  CHECK(losses.back() < 0.7 * losses.front());
}

TEST_CASE("saved models carry their action scale and drive rollouts", "[training]") {
  const fs::path dir = scratch("model");
  fs::create_directories(dir);
  auto c = tiny_dagger_config("baseline");
  c.action_scale = 7.5;
  DaggerTrainer trainer(c);
  trainer.train();
  const std::string path = (dir / "m.json").string();
  trainer.save_model(path);
  const GnnPolicy policy = GnnPolicy::load(path);
  CHECK(policy.action_scale() == 7.5);
  CHECK(policy.spec().arch == "baseline");
  RolloutOptions options;
  options.steps = 10;
  auto run = evaluate_policy(
      "m", c.env, [&] { return policy.as_policy(); }, test_seeds(5, 3), options, 2);
  CHECK(run.summary.episodes == 3);
  CHECK(run.results[0].velocity_variance.size() == 10);
  // The same test set in one thread gives the same numbers.
  auto single = evaluate_policy(
      "m", c.env, [&] { return policy.as_policy(); }, test_seeds(5, 3), options, 1);
  CHECK(single.summary.cost.mean == run.summary.cost.mean);
  fs::remove_all(dir);
}

TEST_CASE("bad training configurations name the field", "[training][errors]") {
  auto c = tiny_dagger_config("invariant");
  c.arch = "gcn";
  CHECK_THROWS_WITH(DaggerTrainer(c), Catch::Contains("arch"));
  c = tiny_dagger_config("invariant");
  c.batch_size = 0;
  CHECK_THROWS_WITH(DaggerTrainer(c), Catch::Contains("batch_size"));
  c = tiny_dagger_config("invariant");
  c.optimizer = "rmsprop";
  CHECK_THROWS_WITH(DaggerTrainer(c), Catch::Contains("optimizer"));
  c = tiny_dagger_config("invariant");
  c.env.dt = -1;
  CHECK_THROWS(DaggerTrainer(c));
}

TEST_CASE("the NLopt optimizer option trains too", "[training][nlopt]") {
  auto c = tiny_dagger_config("invariant");
  c.optimizer = "nlopt:LD_LBFGS";
  c.episodes = 2;
  DaggerTrainer a(c), b(c);
  a.train();
  b.train();
  CHECK(a.flat_parameters() == b.flat_parameters());
}

#ifdef CVGNN_CLI_PATH
namespace {
int run(const std::string& args) {
  const int status =
      std::system((std::string(CVGNN_CLI_PATH) + " " + args + " >/dev/null 2>&1").c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}
}  // namespace

TEST_CASE("the cvgnn command rejects bad flags with exit code 2", "[cli]") {
  CHECK(run("") == 2);
  CHECK(run("--help") == 0);
  CHECK(run("train --help") == 0);
  CHECK(run("frobnicate") == 2);
  CHECK(run("train --arch gcn --layers 2 --width 8 --out /tmp/x.json") == 2);
  CHECK(run("train --arch invariant --layers 0 --width 8 --out /tmp/x.json") == 2);
  CHECK(run("train --arch invariant --layers 2 --width 8") == 2);  // no --out
  CHECK(run("eval --out /tmp/cvgnn_eval_x") == 2);                 // neither model nor controller
  CHECK(run("eval --controller nominal --model m.json --out /tmp/x") == 2);
  CHECK(run("eval --controller nominal --episodes -3 --out /tmp/x") == 2);
  CHECK(run("eval --controller nominal --radius abc --out /tmp/x") == 2);
  CHECK(run("eval --model /nonexistent.json --out /tmp/x") == 2);
}

TEST_CASE("cvgnn eval writes the summary the docs promise", "[cli]") {
  const fs::path dir = scratch("eval");
  REQUIRE(run("eval --controller nominal --episodes 3 --steps 15 --agents 20 --out " +
              dir.string()) == 0);
  auto summary = nlohmann::json::parse(core::read_file((dir / "summary.json").string()));
  for (const char* key :
       {"variance_mean", "variance_std", "final_variance_mean", "final_variance_std", "cost_mean",
        "cost_std", "episodes", "steps", "config"})
    CHECK(summary.contains(key));
  CHECK(summary["variance_mean"].size() == 15);
  CHECK(summary["episodes"] == 3);
  CHECK(summary["config"]["agents"] == 20);
  CHECK(fs::exists(dir / "variance.csv"));
  fs::remove_all(dir);
}
#endif
