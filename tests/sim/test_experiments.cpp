// Training records and the sweep's reuse of trained models: a model is reused only when its
// recorded configuration matches, and its architecture is read from the file.
#include <unistd.h>

#include <filesystem>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cvgnn/app/command_line.h"
#include "cvgnn/nn/io/model_file.h"
#include "cvgnn/sim/experiments/experiments.h"
#include "support/sim_support.h"

using namespace cvgnn;
using namespace cvgnn::sim;
using namespace cvgnn::app;
namespace fs = std::filesystem;
using Catch::Contains;

namespace {

// Smaller still than the tiny configuration (one episode of one layer of width 2), with the
// library's learning rate and checkpoint interval: the sweep tests train it over and over.
DaggerConfig tiny_config(const std::string& arch) {
  const DaggerConfig defaults;
  DaggerConfig c = testing::tiny_dagger_config(arch);
  c.env.num_agents = 12;
  c.layers = 1;
  c.width = 2;
  c.episodes = 1;
  c.steps = 10;
  c.updates_per_episode = 2;
  c.batch_size = 2;
  c.buffer_capacity = 20;
  c.checkpoint_every = defaults.checkpoint_every;
  c.seed = 5;
  c.learning_rate = defaults.learning_rate;
  return c;
}

// A fresh path in this process's scratch directory (removed at exit).
fs::path scratch(const std::string& name) {
  static const testing::ScratchDirectory root("experiments");
  fs::path p = root / name;
  fs::remove_all(p);
  return p;
}

void train(const DaggerConfig& config, const std::string& out) {
  TrainJob job;
  job.dagger = config;
  job.out = out;
  job.quiet = true;
  train_model(job);
}

nlohmann::json read_json(const fs::path& path) {
  return nlohmann::json::parse(core::read_file(path.string()));
}

SweepOptions tiny_sweep(const fs::path& out) {
  SweepOptions o;
  o.out = out.string();
  o.episodes = 1;
  o.jobs = 1;
  o.test_episodes = 1;
  o.layers = {1};
  o.widths = {2};
  o.base = tiny_config("invariant");
  o.baseline_learning_rate = 0.0;  // both architectures at the base rate
  o.threads = 1;
  return o;
}

}  // namespace

TEST_CASE("a training record holds every field, the seed exactly", "[experiments]") {
  const fs::path dir = scratch("record");
  fs::create_directories(dir);
  const std::string model = (dir / "m.json").string();
  DaggerConfig c = tiny_config("baseline");
  c.seed = std::numeric_limits<uint64_t>::max() - 1;  // not representable as a double
  train(c, model);
  const auto record = read_json(training_record_path(model));
  CHECK(record["format"] == "cvgnn-training-record");
  CHECK(record["model"] == "m.json");
  CHECK(record["config"]["seed"].get<uint64_t>() == std::numeric_limits<uint64_t>::max() - 1);
  CHECK(record["config"]["arch"] == "baseline");
  CHECK(record["config"]["learning_rate"].get<double>() == c.learning_rate);
  CHECK(record["config"]["env"]["num_agents"] == 12);
  CHECK(record["config"]["env"]["reset"] == "whole-configuration");
  CHECK(training_record_mismatch(model, c).empty());

  // Every training field takes part in the comparison.
  auto differs = [&](auto change, const std::string& field) {
    DaggerConfig other = c;
    change(other);
    const std::string why = training_record_mismatch(model, other);
    INFO(why);
    CHECK_THAT(why, Contains(field));
  };
  differs([](DaggerConfig& o) { o.episodes = 2; }, "episodes");
  differs([](DaggerConfig& o) { o.seed = std::numeric_limits<uint64_t>::max(); }, "seed");
  differs([](DaggerConfig& o) { o.learning_rate = 0.01; }, "learning_rate");
  differs([](DaggerConfig& o) { o.width = 3; }, "width");
  differs([](DaggerConfig& o) { o.arch = "invariant"; }, "arch");
  differs([](DaggerConfig& o) { o.batch_size = 3; }, "batch_size");
  differs([](DaggerConfig& o) { o.optimizer = "nlopt:LD_LBFGS"; }, "optimizer");
  differs([](DaggerConfig& o) { o.beta_decay = 0.9; }, "beta_decay");
  differs([](DaggerConfig& o) { o.env.vmax = 2.0; }, "env.vmax");
  differs([](DaggerConfig& o) { o.env.u_max = std::numeric_limits<double>::infinity(); },
          "env.u_max");

  // No record, or a model file that is not what the record says (architecture from the file).
  const std::string copy = (dir / "copy.json").string();
  fs::copy_file(model, copy);
  CHECK_THAT(training_record_mismatch(copy, c), Contains("no training record"));
  DaggerConfig inv = tiny_config("invariant");
  train(inv, (dir / "inv.json").string());
  fs::copy_file(dir / "inv.json", model, fs::copy_options::overwrite_existing);
  CHECK_THAT(training_record_mismatch(model, c), Contains("holds invariant"));
  core::write_file_atomically(training_record_path(model), "[1, 2]");
  CHECK_THAT(training_record_mismatch(model, c), Contains("not a version 1 training record"));
  fs::remove_all(dir);
}

TEST_CASE("the sweep reuses a model only when its recorded configuration matches",
          "[experiments][sweep]") {
  const fs::path dir = scratch("sweep");
  SweepOptions o = tiny_sweep(dir);
  run_sweep(o);
  const fs::path inv = dir / "models" / "invariant_L1_W2.json";
  const fs::path base = dir / "models" / "baseline_L1_W2.json";
  REQUIRE(fs::exists(inv));
  REQUIRE(fs::exists(training_record_path(base.string())));
  CHECK(read_json(dir / "results.json")["training"]["seed"] == 5);
  // The viewer pages of the generalisation tests: nominal and the best of each architecture.
  for (const char* page : {"extended.html", "radius08.html"}) {
    const std::string html = core::read_file((dir / "rollouts" / page).string());
    CHECK_THAT(html, Contains("\"name\":\"nominal\""));
    CHECK_THAT(html, Contains("\"name\":\"invariant: invariant_L1_W2\""));
    CHECK_THAT(html, Contains("\"name\":\"baseline: baseline_L1_W2\""));
  }

  // Same options: both models are reused as they are (the stamp survives).
  const auto stamp = fs::file_time_type::clock::now() - std::chrono::hours(24);
  fs::last_write_time(inv, stamp);
  fs::last_write_time(base, stamp);
  run_sweep(o);
  CHECK(fs::last_write_time(inv) == stamp);
  CHECK(fs::last_write_time(base) == stamp);

  // Another --episodes or --seed: retrained, and the record says so.
  o.episodes = 2;
  run_sweep(o);
  CHECK(fs::last_write_time(inv) != stamp);
  CHECK(read_json(training_record_path(inv.string()))["config"]["episodes"] == 2);
  CHECK(nn::load_model_file<float>(inv.string()).metadata.at("episodes") == 2);
  fs::last_write_time(inv, stamp);
  o.base.seed = 6;
  run_sweep(o);
  CHECK(fs::last_write_time(inv) != stamp);
  CHECK(read_json(training_record_path(inv.string()))["config"]["seed"] == 6);

  // An invariant model saved under the baseline's name, with a record claiming a baseline: the
  // file's architecture decides, so it is retrained and reported as the baseline it now is.
  fs::copy_file(inv, base, fs::copy_options::overwrite_existing);
  DaggerConfig claimed = o.base;
  claimed.arch = "baseline";
  claimed.layers = 1;
  claimed.width = 2;
  claimed.episodes = o.episodes;
  write_training_record(base.string(), claimed);
  REQUIRE_THAT(training_record_mismatch(base.string(), claimed), Contains("holds invariant"));
  run_sweep(o);
  CHECK(training_record_mismatch(base.string(), claimed).empty());
  const auto results = read_json(dir / "results.json");
  REQUIRE(results["models"].size() == 2);
  for (const auto& m : results["models"]) {
    const std::string name = m["name"];
    CHECK(m["arch"] == name.substr(0, name.find('_')));
  }
  CHECK(results["best"]["baseline"] == "baseline_L1_W2");
  CHECK(!fs::exists(dir / "checkpoints" / "baseline_L1_W2"));
  fs::remove_all(dir);
}

TEST_CASE("the sweep drops a checkpoint of another configuration instead of failing",
          "[experiments][sweep]") {
  const fs::path dir = scratch("sweep_checkpoint");
  SweepOptions o = tiny_sweep(dir);
  o.archs = {"invariant"};
  // A checkpoint left by an interrupted sweep with other options.
  DaggerConfig old = o.base;
  old.layers = 1;
  old.width = 2;
  old.episodes = 3;
  old.checkpoint_every = 1;
  const fs::path ck = dir / "checkpoints" / "invariant_L1_W2";
  {
    DaggerTrainer interrupted(old);
    interrupted.train_episodes(1, ck.string());
  }
  core::write_file_atomically((ck / "training.json").string(), training_config_json(old));
  REQUIRE(fs::exists(ck / "checkpoint.json"));
  run_sweep(o);
  CHECK(read_json(training_record_path(
            (dir / "models" / "invariant_L1_W2.json").string()))["config"]["episodes"] == 1);
  CHECK(!fs::exists(ck));
  fs::remove_all(dir);
}

TEST_CASE("the sweep trains the baseline at its own learning rate when one is given",
          "[experiments][sweep]") {
  const fs::path dir = scratch("baseline_lr");
  SweepOptions o = tiny_sweep(dir);
  o.base.learning_rate = 0.003;
  o.baseline_learning_rate = 0.0007;
  run_sweep(o);
  const auto record = [&](const char* model) {
    return read_json(training_record_path((dir / "models" / model).string()))["config"];
  };
  CHECK(record("invariant_L1_W2.json")["learning_rate"].get<double>() == 0.003);
  CHECK(record("baseline_L1_W2.json")["learning_rate"].get<double>() == 0.0007);
  CHECK(read_json(dir / "results.json")["baseline_learning_rate"].get<double>() == 0.0007);

  // Back to one rate for both: the baseline's record no longer matches, so it is retrained.
  o.baseline_learning_rate = 0.0;
  run_sweep(o);
  CHECK(record("baseline_L1_W2.json")["learning_rate"].get<double>() == 0.003);
  CHECK(!read_json(dir / "results.json").contains("baseline_learning_rate"));
  fs::remove_all(dir);
}

TEST_CASE("a training record compares typed, names its model and has no other fields",
          "[experiments][record]") {
  const fs::path dir = scratch("typed_record");
  fs::create_directories(dir);
  const std::string model = (dir / "m.json").string();
  DaggerConfig c = tiny_config("invariant");
  c.seed = (uint64_t(1) << 53) + 1;  // the double nearest to it is 2^53
  train(c, model);
  REQUIRE(training_record_mismatch(model, c).empty());
  const std::string good = core::read_file(training_record_path(model));
  auto with_text = [&](const std::string& from, const std::string& to) {
    std::string text = good;
    const std::size_t at = text.find(from);
    REQUIRE(at != std::string::npos);
    text.replace(at, from.size(), to);
    core::write_file_atomically(training_record_path(model), text);
    return training_record_mismatch(model, c);
  };
  auto with_json = [&](const std::function<void(nlohmann::json&)>& change) {
    auto record = nlohmann::json::parse(good);
    change(record);
    core::write_file_atomically(training_record_path(model), record.dump(1));
    return training_record_mismatch(model, c);
  };
  // 2^53 as a float, where the integer 2^53 + 1 is wanted.
  CHECK_THAT(with_text("9007199254740993", "9007199254740992.0"),
             Contains("seed = 9.007199254740992e+15 (wanted 9007199254740993)"));
  CHECK_THAT(with_text("9007199254740993", "9007199254740993.0"), Contains("seed"));
  CHECK_THAT(with_text("\"episodes\": 1", "\"episodes\": 1.0"), Contains("episodes = 1.0"));
  CHECK_THAT(with_json([](auto& r) { r["model"] = "other.json"; }),
             Contains("record of model \"other.json\", not of \"m.json\""));
  CHECK_THAT(with_json([](auto& r) { r.erase("model"); }),
             Contains("not a version 1 training record"));
  CHECK_THAT(with_json([](auto& r) { r["extra"] = 1; }), Contains("\"extra\""));
  CHECK_THAT(with_json([](auto& r) { r["version"] = 1.0; }),
             Contains("not a version 1 training record"));
  CHECK_THAT(with_json([](auto& r) { r["config"]["env"]["extra"] = 1; }),
             Contains("env.extra is not a field"));
  CHECK(with_json([](auto&) {}).empty());
  fs::remove_all(dir);
}

TEST_CASE("the sweep resumes a checkpoint only when its record matches, typed",
          "[experiments][sweep]") {
  const fs::path dir = scratch("sweep_typed_checkpoint");
  SweepOptions o = tiny_sweep(dir);
  o.archs = {"invariant"};
  o.base.seed = (uint64_t(1) << 53) + 1;
  o.base.checkpoint_every = 1;
  // A checkpoint of seed 2^53 (all else equal) whose record writes that seed as a float.
  DaggerConfig old = o.base;
  old.layers = 1;
  old.width = 2;
  old.episodes = o.episodes;
  old.seed = uint64_t(1) << 53;
  const fs::path ck = dir / "checkpoints" / "invariant_L1_W2";
  {
    DaggerTrainer interrupted(old);
    interrupted.train_episodes(1, ck.string());
  }
  std::string record = training_config_json(old);
  const std::size_t at = record.find("9007199254740992");
  REQUIRE(at != std::string::npos);
  record.replace(at, 16, "9007199254740992.0");
  core::write_file_atomically((ck / "training.json").string(), record);
  REQUIRE_NOTHROW(run_sweep(o));
  CHECK(read_json(training_record_path(
            (dir / "models" / "invariant_L1_W2.json").string()))["config"]["seed"]
            .get<uint64_t>() == o.base.seed);
  CHECK(!fs::exists(ck));
  fs::remove_all(dir);
}

TEST_CASE("the sweep leaves a checkpoint directory that another trainer holds untouched",
          "[experiments][sweep][lock]") {
  const fs::path dir = scratch("sweep_locked_checkpoint");
  SweepOptions o = tiny_sweep(dir);
  o.archs = {"invariant"};
  const fs::path ck = dir / "checkpoints" / "invariant_L1_W2";
  // A cvgnn train on the sweep's checkpoint directory (here: a lock of this process).
  const core::FileLock held = core::FileLock::directory(ck.string());
  core::write_file_atomically((ck / "checkpoint.json").string(), "the other run's checkpoint");
  CHECK_THROWS_WITH(run_sweep(o), Contains("directory " + ck.string()) &&
                                      Contains("in use by another cvgnn process (pid " +
                                               std::to_string(::getpid()) + ")"));
  CHECK(core::read_file((ck / "checkpoint.json").string()) == "the other run's checkpoint");
  CHECK(fs::exists(ck / ".lock"));
  CHECK_FALSE(fs::exists(dir / "models" / "invariant_L1_W2.json"));
  fs::remove_all(dir);
}

TEST_CASE("the sweep writes no model whose output another process holds",
          "[experiments][sweep][lock]") {
  const fs::path dir = scratch("sweep_locked_model");
  SweepOptions o = tiny_sweep(dir);
  o.archs = {"invariant"};
  fs::create_directories(dir / "models");
  const std::string model = (dir / "models" / "invariant_L1_W2.json").string();
  {
    // A cvgnn train --out on the sweep's model file.
    const core::FileLock held = core::FileLock::output(model);
    CHECK_THROWS_WITH(run_sweep(o), Contains(model + " is in use by another cvgnn process (pid " +
                                             std::to_string(::getpid()) + ")"));
    CHECK_FALSE(fs::exists(model));
    CHECK_FALSE(fs::exists(training_record_path(model)));
    CHECK_FALSE(fs::exists(dir / "checkpoints" / "invariant_L1_W2" / "checkpoint.json"));
  }
  REQUIRE_NOTHROW(run_sweep(o));
  CHECK(fs::exists(model));
  fs::remove_all(dir);
}

TEST_CASE("the sweep removes the temporaries that interrupted writes of its models left",
          "[experiments][sweep][stale]") {
  const fs::path dir = scratch("sweep_stale");
  SweepOptions o = tiny_sweep(dir);
  o.archs = {"invariant"};
  const fs::path models = dir / "models";
  fs::create_directories(models);
  const std::vector<std::string> stale = {".invariant_L1_W2.json.tmp.Ab12Cd",
                                          ".invariant_L1_W2.json.training.json.tmp.x9Y8z7"};
  const std::string unrelated = ".invariant_L1_W2.json.tmp.Ab12Cd.keep";
  for (const auto& name : stale) core::write_file_atomically((models / name).string(), "partial");
  core::write_file_atomically((models / unrelated).string(), "not ours");
  run_sweep(o);
  for (const auto& name : stale) CHECK_FALSE(fs::exists(models / name));
  CHECK(fs::exists(models / unrelated));
  fs::remove_all(dir);
}

TEST_CASE("a command removes the temporaries of interrupted writes of its outputs",
          "[cli][stale]") {
  const fs::path dir = scratch("cli_stale");
  fs::create_directories(dir);
  const std::string stale = (dir / ".summary.json.tmp.Zq8Wx1").string();
  core::write_file_atomically(stale, "partial");
  const ParsedCommand c =
      parse_command_line({"eval", "--controller", "nominal", "--episodes", "1", "--agents", "10",
                          "--steps", "5", "--out", dir.string()});
  REQUIRE(c.kind == CommandKind::kEval);
  std::ostringstream out, err;
  CHECK(run_command(c, out, err) == kExitSuccess);
  INFO(err.str());
  CHECK_FALSE(fs::exists(stale));
  CHECK_THAT(err.str(), Contains("removed " + stale));
  CHECK(fs::exists(dir / "summary.json"));
  fs::remove_all(dir);
}

TEST_CASE(
    "the sweep reports the references, the learning curves, and picks its generalisation "
    "models on validation episodes",
    "[experiments][sweep]") {
  const fs::path dir = scratch("sweep_references");
  SweepOptions o = tiny_sweep(dir);
  o.widths = {2, 3};
  o.episodes = 2;
  o.base.validate_every = 1;
  o.base.validation_episodes = 3;
  o.base.selection_metric = "final-variance";
  run_sweep(o);
  const auto results = read_json(dir / "results.json");
  // The oracles up to L + 1 = 2 hops and the floor, on the test episodes and each test.
  for (const char* test : {"bounds"}) {
    REQUIRE(results[test]["oracles"].size() == 2);
    CHECK(results[test]["oracles"][1]["name"] == "oracle:2");
    CHECK(results[test]["nominal"]["final_variance_mean"] ==
          results["nominal"]["final_variance_mean"]);
    CHECK(results[test]["component_floor"]["mean"].get<double>() >= 0);
  }
  for (const char* test : {"extended", "radius08", "radius08_tied"}) {
    INFO(test);
    REQUIRE(results[test].contains("bounds"));
    CHECK(results[test]["invariant"]["oracle"] == "oracle:2");
    const double over = results[test]["invariant"]["final_variance_over_oracle"].get<double>();
    const double oracle =
        results[test]["bounds"]["oracles"][1]["final_variance_mean"].get<double>();
    CHECK(over == Approx(results[test]["invariant"]["final_variance_mean"].get<double>() / oracle));
  }
  // The tied variant is another environment: its nominal differs from the radius-only one's.
  CHECK(results["radius08_tied"]["nominal"]["cost_mean"] !=
        results["radius08"]["nominal"]["cost_mean"]);
  // Every model: its ratios to the 2-hop oracle, its learning curve, its validation score; the
  // best of each architecture is the lowest validation score, whatever its test cost.
  std::map<std::string, std::pair<double, std::string>> best;
  for (const auto& m : results["models"]) {
    const std::string name = m["name"];
    INFO(name);
    CHECK(m["oracle"] == "oracle:2");
    CHECK(m["final_variance_over_oracle"].get<double>() ==
          Approx(m["final_variance_mean"].get<double>() /
                 results["bounds"]["oracles"][1]["final_variance_mean"].get<double>()));
    const auto& curve = results["learning"]["curves"][name];
    REQUIRE(curve.size() == 2);
    CHECK(curve[1]["episode"] == 2);
    CHECK(curve[1]["transitions"] == 2 * o.base.steps);
    const double score = m["validation_score"].get<double>();
    const std::string arch = m["arch"];
    if (!best.count(arch) || score < best[arch].first) best[arch] = {score, name};
  }
  REQUIRE(best.size() == 2);
  for (const auto& [arch, score_name] : best) CHECK(results["best"][arch] == score_name.second);
  CHECK(results["learning"]["nominal_validation_score"].get<double>() > 0);
  REQUIRE(results["configurations"].size() == 4);
  CHECK(results["configurations"][0].contains("final_variance_over_oracle"));
  const std::string md = core::read_file((dir / "results.md").string());
  for (const char* part :
       {"References on the test episodes", "oracle:2", "component floor", "Data efficiency",
        "the reset's degree check and D tied to it", "ratio to (L+1)-hop oracle"})
    CHECK_THAT(md, Contains(part));
  fs::remove_all(dir);
}
