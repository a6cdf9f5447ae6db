// Training records and the sweep's reuse of trained models: a model is reused only when its
// recorded configuration matches, and its architecture is read from the file.
#include <unistd.h>

#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>

#include "cvgnn/nn/model_file.h"
#include "cvgnn/sim/experiments.h"
#include "test_support.h"

using namespace cvgnn;
using namespace cvgnn::sim;
namespace fs = std::filesystem;
using Catch::Contains;

namespace {

DaggerConfig tiny_config(const std::string& arch) {
  DaggerConfig c;
  c.env.num_agents = 12;
  c.arch = arch;
  c.layers = 1;
  c.width = 2;
  c.episodes = 1;
  c.steps = 10;
  c.updates_per_episode = 2;
  c.batch_size = 2;
  c.buffer_capacity = 20;
  c.seed = 5;
  return c;
}

fs::path scratch(const std::string& name) {
  // Per process, so concurrent test runs never share a directory.
  fs::path p =
      fs::temp_directory_path() / ("cvgnn_experiments_" + name + "_" + std::to_string(::getpid()));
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
  return nlohmann::json::parse(nn::read_file(path.string()));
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
  nn::write_file_atomically(training_record_path(model), "[1, 2]");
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
    const std::string html = nn::read_file((dir / "rollouts" / page).string());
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
  nn::write_file_atomically((ck / "training.json").string(), training_config_json(old));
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
