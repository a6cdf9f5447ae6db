// DAgger as published (sim/train/dagger.h, training_recipe.h): beta's schedule and floor, the
// aggregated replay buffer, the selection metrics, the validation curve, and the named recipes
// with their command-line flags.
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cvgnn/app/command_line.h"
#include "cvgnn/core/file_io.h"
#include "cvgnn/sim/eval/gnn_policy.h"
#include "cvgnn/sim/experiments/experiments.h"
#include "cvgnn/sim/train/checkpoint.h"
#include "cvgnn/sim/train/training_recipe.h"
#include "support/sim_support.h"

using namespace cvgnn;
using namespace cvgnn::sim;
using namespace cvgnn::app;
namespace fs = std::filesystem;
using Catch::Contains;

namespace {

using testing::tiny_dagger_config;

std::vector<EpisodeReport> train_reports(DaggerTrainer& trainer, const std::string& dir = "") {
  std::vector<EpisodeReport> reports;
  trainer.train(dir, false, [&](const EpisodeReport& r) { reports.push_back(r); });
  return reports;
}

ParsedCommand parse_train(std::vector<std::string> extra) {
  std::vector<std::string> args = {"train",   "--arch", "invariant", "--layers", "2",
                                   "--width", "8",      "--out",     "m.json"};
  args.insert(args.end(), extra.begin(), extra.end());
  return parse_command_line(args);
}

}  // namespace

TEST_CASE("beta decays to its floor, and the default recipe lets the learner fly alone",
          "[dagger]") {
  DaggerConfig c = tiny_dagger_config();
  c.episodes = 6;
  c.beta_decay = 0.5;
  c.beta_min = 0.1;
  DaggerTrainer trainer(c);
  const auto reports = train_reports(trainer);
  REQUIRE(reports.size() == 6);
  for (size_t e = 0; e < reports.size(); ++e)
    CHECK(reports[e].beta == std::max(std::pow(0.5, double(e)), 0.1));
  // The default recipe's floor is 0: beta falls below any floor the first recipe had.
  const DaggerConfig dagger = recipe_config("dagger");
  CHECK(dagger.beta_min == 0.0);
  CHECK(std::pow(dagger.beta_decay, 200.0) < 0.05);
  const DaggerConfig paper = recipe_config("paper-2026");
  CHECK(paper.beta_min == 0.5);
  CHECK(paper.beta_decay == 0.993);
}

TEST_CASE("the aggregated buffer keeps every transition, the FIFO only its capacity", "[dagger]") {
  DaggerConfig c = tiny_dagger_config();
  c.buffer_capacity = kAggregateAll;
  CHECK(c.buffer_transitions() == c.episodes * c.steps);
  DaggerTrainer all(c);
  const auto reports = train_reports(all);
  for (const EpisodeReport& r : reports) CHECK(r.buffer_size == r.episode * c.steps);
  DaggerConfig fifo = tiny_dagger_config();
  fifo.buffer_capacity = 30;
  DaggerTrainer bounded(fifo);
  const auto fifo_reports = train_reports(bounded);
  for (const EpisodeReport& r : fifo_reports)
    CHECK(r.buffer_size == std::min<int64_t>(30, r.episode * c.steps));
  // Different data, different weights.
  CHECK(all.flat_parameters() != bounded.flat_parameters());
  c.buffer_capacity = -1;
  CHECK_THROWS_WITH(c.validate(), Contains("buffer_capacity"));
}

TEST_CASE("an aggregated run resumes exactly from its checkpoint", "[dagger][checkpoint]") {
  DaggerConfig c = tiny_dagger_config();
  c.buffer_capacity = kAggregateAll;
  c.beta_decay = 0.6;
  c.beta_min = 0.0;
  DaggerTrainer straight(c);
  straight.train();
  const testing::ScratchDirectory scratch;
  const fs::path dir = scratch / "aggregated";
  {
    DaggerTrainer interrupted(c);
    interrupted.train_episodes(3, dir.string());  // checkpoint after episode 2, then "killed"
  }
  DaggerTrainer resumed(c);
  resumed.train(dir.string(), true);
  CHECK(resumed.flat_parameters() == straight.flat_parameters());
}

TEST_CASE("the selection metrics score an episode as documented", "[dagger][recipe]") {
  DaggerConfig c = tiny_dagger_config();
  c.env.dt = 0.25;  // the last second is 4 steps
  c.steps = 6;
  const std::vector<double> v = {5.0, 4.0, 3.0, 2.0, 1.0, 0.5};
  c.selection_metric = "cost";
  CHECK(selection_score(c, v) == 15.5);
  c.selection_metric = "final-variance";
  CHECK(selection_score(c, v) == 0.5);
  c.selection_metric = "late-log-variance";
  CHECK(late_steps(c) == 4);
  CHECK(selection_score(c, v) ==
        Approx((std::log(3.0) + std::log(2.0) + std::log(1.0) + std::log(0.5)) / 4).epsilon(1e-15));
  // Shorter episodes than a second average over all their steps.
  c.steps = 2;
  CHECK(late_steps(c) == 2);
  c.selection_metric = "mean";
  CHECK_THROWS_WITH(c.validate(), Contains("selection_metric"));
  CHECK_THROWS_WITH(selection_score(c, v), Contains("selection_metric"));
}

TEST_CASE(
    "selection by final variance keeps the weights with the best validation score, and "
    "the curve survives a resume",
    "[dagger][recipe][checkpoint]") {
  for (const std::string metric : {"final-variance", "late-log-variance"}) {
    INFO(metric);
    DaggerConfig c = tiny_dagger_config();
    c.validate_every = 1;
    c.validation_episodes = 3;
    c.selection_metric = metric;
    c.learning_rate = 0.3;  // later episodes are often worse
    DaggerTrainer straight(c);
    const auto reports = train_reports(straight);
    REQUIRE(straight.validation_curve().size() == 4);
    double best = INFINITY;
    int64_t best_episode = 0;
    for (size_t k = 0; k < reports.size(); ++k) {
      CHECK(straight.validation_curve()[k].episode == int64_t(k) + 1);
      CHECK(straight.validation_curve()[k].score == reports[k].validation_score);
      if (reports[k].validation_score < best) {
        best = reports[k].validation_score;
        best_episode = int64_t(k) + 1;
      }
    }
    CHECK(reports.back().best_episode == best_episode);
    const testing::ScratchDirectory scratch;
    const std::string path = (scratch / "m.json").string();
    straight.save_model(path);
    CHECK(validation_score(GnnPolicy::load(path), c) == Approx(best).epsilon(1e-9));
    // The log-variance of a small variance is negative; its checkpoint is still valid.
    const fs::path dir = scratch / "resume";
    {
      DaggerTrainer interrupted(c);
      interrupted.train_episodes(3, dir.string());
    }
    DaggerTrainer resumed(c);
    resumed.train(dir.string(), true);
    REQUIRE(resumed.validation_curve().size() == 4);
    for (size_t k = 0; k < 4; ++k)
      CHECK(resumed.validation_curve()[k].score == straight.validation_curve()[k].score);
    // The training record carries the curve, and the sweep's reuse check accepts it.
    write_training_record(path, c, resumed.validation_curve());
    const auto record = nlohmann::json::parse(core::read_file(training_record_path(path)));
    REQUIRE(record["validation_curve"].size() == 4);
    CHECK(record["validation_curve"][2]["episode"] == 3);
    CHECK(record["validation_curve"][2]["transitions"] == 3 * c.steps);
    CHECK(record["validation_curve"][2]["score"].get<double>() ==
          straight.validation_curve()[2].score);
    CHECK(record["config"]["recipe"]["selection_metric"] == metric);
    CHECK(training_record_mismatch(path, c).empty());
    DaggerConfig by_cost = c;
    by_cost.selection_metric = "cost";
    CHECK_THAT(training_record_mismatch(path, by_cost), Contains("selection_metric"));
  }
}

TEST_CASE("recipe paper-2026 reproduces the first reproduction's defaults exactly", "[recipe]") {
  const DaggerConfig paper = recipe_config("paper-2026");
  CHECK(paper.beta_start == 1.0);
  CHECK(paper.beta_decay == 0.993);
  CHECK(paper.beta_min == 0.5);
  CHECK(paper.buffer_capacity == 10000);
  CHECK(paper.learning_rate == 3e-3);
  CHECK(paper.lr_schedule == "constant");
  CHECK(paper.grad_clip_norm == 0.0);
  CHECK(paper.validate_every == 0);
  CHECK(paper.selection_metric == "cost");
  CHECK_FALSE(recipe_active(paper));
  // Its record has no recipe block: the models of earlier sweeps are reused under it.
  CHECK(training_config_json(paper).find("recipe") == std::string::npos);
  // The default recipe is the configuration's default, the baseline at its own rate.
  const DaggerConfig defaults;
  CHECK(training_config_json(recipe_config(kDefaultRecipe)) == training_config_json(defaults));
  CHECK(recipe_config("dagger", "baseline").learning_rate == 1e-3);
  CHECK(recipe_names().front() == kDefaultRecipe);
  CHECK_THROWS_WITH(recipe_config("adam-2019"), Contains("unknown training recipe"));
}

TEST_CASE("cvgnn train's recipe flags: the default, paper-2026, and each override",
          "[cli][recipe]") {
  const ParsedCommand d = parse_train({});
  REQUIRE(d.kind == CommandKind::kTrain);
  CHECK(training_config_json(d.train.dagger) ==
        training_config_json(recipe_config(kDefaultRecipe)));
  const ParsedCommand base = parse_command_line(
      {"train", "--arch", "baseline", "--layers", "2", "--width", "8", "--out", "m.json"});
  REQUIRE(base.kind == CommandKind::kTrain);
  CHECK(base.train.dagger.learning_rate == 1e-3);
  const ParsedCommand paper = parse_train({"--recipe", "paper-2026"});
  REQUIRE(paper.kind == CommandKind::kTrain);
  CHECK(training_config_json(paper.train.dagger) ==
        training_config_json(recipe_config("paper-2026")));
  const ParsedCommand over = parse_train(
      {"--recipe", "paper-2026", "--beta-decay", "0.9", "--beta-min", "0", "--buffer", "all",
       "--selection-metric", "late-log-variance", "--validate-every", "5", "--lr", "0.01"});
  REQUIRE(over.kind == CommandKind::kTrain);
  CHECK(over.train.dagger.beta_decay == 0.9);
  CHECK(over.train.dagger.beta_min == 0.0);
  CHECK(over.train.dagger.buffer_capacity == kAggregateAll);
  CHECK(over.train.dagger.selection_metric == "late-log-variance");
  CHECK(over.train.dagger.validate_every == 5);
  CHECK(over.train.dagger.learning_rate == 0.01);
  CHECK(over.train.dagger.lr_schedule == "constant");  // the recipe's, not overridden
  CHECK(parse_train({"--buffer", "123"}).train.dagger.buffer_capacity == 123);
  for (const auto& [flag, value] :
       std::vector<std::pair<std::string, std::string>>{{"--recipe", "adam"},
                                                        {"--buffer", "0"},
                                                        {"--buffer", "some"},
                                                        {"--buffer", "-3"},
                                                        {"--beta-decay", "0"},
                                                        {"--beta-min", "1.5"},
                                                        {"--selection-metric", "mean"}}) {
    const ParsedCommand bad = parse_train({flag, value});
    INFO(flag << " " << value << ": " << bad.message);
    CHECK(bad.kind == CommandKind::kError);
    CHECK(bad.exit_code == kExitUsage);
    CHECK_THAT(bad.message, Contains(flag + ":"));
  }
  // The aggregated buffer counts in the memory estimate: enough agents and episodes refuse.
  const ParsedCommand huge = parse_train({"--episodes", "10000000", "--buffer", "all"});
  CHECK(huge.kind == CommandKind::kError);
  CHECK_THAT(huge.message, Contains("memory"));
}

TEST_CASE("cvgnn sweep: the recipe's baseline rate unless --lr or --baseline-lr is given",
          "[cli][recipe]") {
  const ParsedCommand d = parse_command_line({"sweep", "--out", "s"});
  REQUIRE(d.kind == CommandKind::kSweep);
  CHECK(d.sweep.base.learning_rate == 3e-3);
  CHECK(d.sweep.baseline_learning_rate == 1e-3);
  CHECK(training_config_json(d.sweep.base) == training_config_json(recipe_config("dagger")));
  const ParsedCommand lr = parse_command_line({"sweep", "--out", "s", "--lr", "0.002"});
  CHECK(lr.sweep.baseline_learning_rate == 0.0);  // both at --lr
  const ParsedCommand paper = parse_command_line({"sweep", "--out", "s", "--recipe", "paper-2026"});
  CHECK(paper.sweep.baseline_learning_rate == 0.0);
  const ParsedCommand both = parse_command_line({"sweep", "--out", "s", "--baseline-lr", "0.0005"});
  CHECK(both.sweep.baseline_learning_rate == 0.0005);
  const ParsedCommand updates = parse_command_line({"sweep", "--out", "s", "--updates", "50"});
  REQUIRE(updates.kind == CommandKind::kSweep);
  CHECK(updates.sweep.base.updates_per_episode == 50);
}

TEST_CASE("architecture options are read, written and checked", "[dagger][options]") {
  CHECK(parse_spec_option("heads=4").second == nn::SpecValue(4.0));
  CHECK(parse_spec_option("norm=gcn").second == nn::SpecValue(std::string("gcn")));
  CHECK(parse_spec_option("scale=1e-3").second == nn::SpecValue(1e-3));
  CHECK(parse_spec_option("name=").second == nn::SpecValue(std::string("")));
  CHECK(parse_spec_option("x=nan").second == nn::SpecValue(std::string("nan")));  // not a number
  CHECK_THROWS_WITH(parse_spec_option("heads"), Catch::Contains("key=value"));
  CHECK_THROWS_WITH(parse_spec_option("=4"), Catch::Contains("key=value"));
  nn::SpecOptions options{{"seed", 7.0}, {"heads", 2.0}, {"norm", std::string("gcn")}};
  CHECK(spec_options_text(options) == "heads=2 norm=gcn seed=7");
  // The text reads back as the same options.
  nn::SpecOptions again;
  std::istringstream in(spec_options_text(options));
  for (std::string item; in >> item;) again.insert(parse_spec_option(item));
  CHECK(again == options);

  DaggerConfig c;
  c.arch_options = {{"heads", 2.0}};
  CHECK_THROWS_WITH(c.validate(), Catch::Contains("\"invariant\" takes none"));
  c.arch = "no_such_architecture";
  CHECK_THROWS_WITH(c.validate(), Catch::Contains("not a registered architecture") &&
                                      Catch::Contains("invariant"));
  // Checkpoints and records of runs without options are as before; with them, they differ.
  DaggerConfig plain, with;
  with.arch_options = {{"heads", 2.0}};
  CHECK(checkpoint_fingerprint(plain).find("arch_options") == std::string::npos);
  CHECK(checkpoint_fingerprint(with) != checkpoint_fingerprint(plain));
}
