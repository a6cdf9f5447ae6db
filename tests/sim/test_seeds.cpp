// Several training seeds per sweep configuration (sim/experiments/seed_summary.h, `cvgnn sweep --seeds`).
#include <algorithm>
#include <filesystem>
#include <iomanip>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cvgnn/core/file_io.h"
#include "cvgnn/app/command_line.h"
#include "cvgnn/sim/experiments/experiments.h"
#include "cvgnn/sim/experiments/seed_summary.h"
#include "support/sim_support.h"

using namespace cvgnn;
using namespace cvgnn::sim;
using namespace cvgnn::app;
namespace fs = std::filesystem;
using Catch::Contains;

namespace {

nlohmann::json read_json(const fs::path& path) {
  return nlohmann::json::parse(core::read_file(path.string()));
}

std::string three_digits(double x) {
  std::ostringstream os;
  os << std::setprecision(3) << x;
  return os.str();
}

}  // namespace

TEST_CASE("seed spread: median of odd and even counts, min and max", "[seeds]") {
  CVGNN_PROPERTY_GENERATOR(gen, 41);
  for (int trial = 0; trial < 200; ++trial) {
    const size_t n = 1 + gen.below(7);
    std::vector<double> values;
    for (size_t k = 0; k < n; ++k) values.push_back(gen.uniform(-5.0, 5.0));
    const SeedSpread s = seed_spread(values);
    // Independently: the median has as many values at or below it as at or above it.
    size_t below = 0, above = 0;
    for (const double v : values) {
      below += v <= s.median;
      above += v >= s.median;
    }
    CHECK(below >= (n + 1) / 2);
    CHECK(above >= (n + 1) / 2);
    CHECK(s.min == *std::min_element(values.begin(), values.end()));
    CHECK(s.max == *std::max_element(values.begin(), values.end()));
    CHECK(s.min <= s.median);
    CHECK(s.median <= s.max);
  }
  CHECK(seed_spread({3.0, 1.0}).median == 2.0);
  CHECK(seed_spread({3.0, 1.0, 10.0}).median == 3.0);
  CHECK_THROWS_AS(seed_spread({}), core::Error);
  CHECK_THROWS_AS(seed_spread({1.0, std::numeric_limits<double>::quiet_NaN()}), core::Error);
}

TEST_CASE("seed names: index 0 keeps the single-seed name, seeds count up from the base",
          "[seeds]") {
  CHECK(seed_model_name("invariant_L2_W8", 0) == "invariant_L2_W8");
  CHECK(seed_model_name("invariant_L2_W8", 2) == "invariant_L2_W8_s2");
  CHECK(seed_for_index(7, 0) == 7);
  CHECK(seed_for_index(7, 2) == 9);
  const uint64_t top = std::numeric_limits<uint64_t>::max();
  CHECK(seed_for_index(top, 0) == top);
  CHECK_THROWS_AS(seed_for_index(top, 1), core::Error);
  CHECK_THROWS_AS(seed_model_name("x", -1), core::Error);
  // The command: default 3 seeds; a range that would pass the largest seed is refused.
  const ParsedCommand p = parse_command_line({"sweep", "--out", "x"});
  REQUIRE(p.kind == CommandKind::kSweep);
  CHECK(p.sweep.seeds == 3);
  const ParsedCommand two = parse_command_line({"sweep", "--out", "x", "--seeds", "2"});
  CHECK(two.sweep.seeds == 2);
  for (const std::vector<std::string>& bad :
       {std::vector<std::string>{"sweep", "--out", "x", "--seeds", "0"},
        {"sweep", "--out", "x", "--seeds", "1001"},
        {"sweep", "--out", "x", "--seed", "18446744073709551615", "--seeds", "2"}}) {
    const ParsedCommand b = parse_command_line(bad);
    INFO(b.message);
    CHECK(b.kind == CommandKind::kError);
    CHECK_THAT(b.message, Contains("--seeds"));
  }
  CHECK(
      parse_command_line({"sweep", "--out", "x", "--seed", "18446744073709551615", "--seeds", "1"})
          .kind == CommandKind::kSweep);
}

TEST_CASE("a sweep with 2 seeds trains both and its table matches the per-seed summaries",
          "[seeds][experiments]") {
  const testing::ScratchDirectory scratch;
  const fs::path dir = scratch / "sweep";
  SweepOptions o;
  o.out = dir.string();
  o.episodes = 1;
  o.jobs = 2;
  o.test_episodes = 3;
  o.layers = {1};
  o.widths = {2};
  o.seeds = 2;
  o.threads = 1;
  o.base.env.num_agents = 12;
  o.base.steps = 10;
  o.base.updates_per_episode = 2;
  o.base.batch_size = 2;
  o.base.buffer_capacity = 20;
  o.base.seed = 5;
  run_sweep(o);

  const nlohmann::json results = read_json(dir / "results.json");
  CHECK(results["seeds_per_configuration"] == 2);
  const double nominal_variance =
      read_json(dir / "eval" / "nominal" / "summary.json")["final_variance_mean"];
  const double nominal_cost = read_json(dir / "eval" / "nominal" / "summary.json")["cost_mean"];
  const std::string md = core::read_file((dir / "results.md").string());
  REQUIRE(results["configurations"].size() == 2);
  for (const std::string config : {"invariant_L1_W2", "baseline_L1_W2"}) {
    INFO(config);
    // Per-seed models with their own seeds, the first under the single-seed name.
    std::vector<double> variance, cost;
    for (const auto& [name, seed] :
         std::vector<std::pair<std::string, uint64_t>>{{config, 5}, {config + "_s1", 6}}) {
      const fs::path model = dir / "models" / (name + ".json");
      REQUIRE(fs::exists(model));
      CHECK(read_json(training_record_path(model.string()))["config"]["seed"] == seed);
      const nlohmann::json summary = read_json(dir / "eval" / name / "summary.json");
      variance.push_back(summary["final_variance_mean"].get<double>() / nominal_variance);
      cost.push_back(summary["cost_mean"].get<double>() / nominal_cost);
    }
    CHECK(variance[0] != variance[1]);  // the seeds trained different models
    const nlohmann::json* entry = nullptr;
    for (const auto& c : results["configurations"])
      if (c["name"] == config) entry = &c;
    REQUIRE(entry != nullptr);
    CHECK((*entry)["seeds"] == nlohmann::json::array({5, 6}));
    const auto& fv = (*entry)["final_variance_ratio"];
    const auto& cr = (*entry)["cost_ratio"];
    CHECK(fv["median"].get<double>() == Approx(0.5 * (variance[0] + variance[1])).epsilon(1e-12));
    CHECK(fv["min"].get<double>() == Approx(std::min(variance[0], variance[1])).epsilon(1e-12));
    CHECK(fv["max"].get<double>() == Approx(std::max(variance[0], variance[1])).epsilon(1e-12));
    CHECK(cr["median"].get<double>() == Approx(0.5 * (cost[0] + cost[1])).epsilon(1e-12));
    CHECK(cr["min"].get<double>() == Approx(std::min(cost[0], cost[1])).epsilon(1e-12));
    CHECK(cr["max"].get<double>() == Approx(std::max(cost[0], cost[1])).epsilon(1e-12));
    // The table row says the same, to 3 digits.
    CHECK_THAT(md,
               Contains("| " + config + " | 5, 6 | " + three_digits(fv["median"].get<double>()) +
                        " [" + three_digits(std::min(variance[0], variance[1])) + ", " +
                        three_digits(std::max(variance[0], variance[1])) + "] | " +
                        three_digits(cr["median"].get<double>()) + " ["));
  }
  // The best model of an architecture is its lowest-cost model over every seed.
  for (const std::string arch : {"invariant", "baseline"}) {
    double best = std::numeric_limits<double>::infinity();
    std::string best_name;
    for (const auto& m : results["models"])
      if (m["arch"] == arch && m["cost_mean"].get<double>() < best) {
        best = m["cost_mean"].get<double>();
        best_name = m["name"];
      }
    CHECK(results["best"][arch] == best_name);
  }

  // One seed: the same models and names as before seeds existed; they are reused, not retrained.
  SweepOptions one = o;
  one.seeds = 1;
  const auto stamp = fs::file_time_type::clock::now() - std::chrono::hours(24);
  fs::last_write_time(dir / "models" / "invariant_L1_W2.json", stamp);
  run_sweep(one);
  CHECK(fs::last_write_time(dir / "models" / "invariant_L1_W2.json") == stamp);
  const nlohmann::json single = read_json(dir / "results.json");
  CHECK(single["models"].size() == 2);
  CHECK(single["models"][0]["name"] == "invariant_L1_W2");
  CHECK(single["models"][0]["seed"] == 5);
}
