// Feasibility references: the reset graph each rollout records and the summaries of it, the tied
// reset, the controller names (oracle:L), feasibility_bounds against evaluations of the same
// controllers, its ratios and bounds.json.
#include "cvgnn/sim/eval/feasibility_bounds.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "cvgnn/core/file_io.h"
#include "cvgnn/sim/env/swarm.h"
#include "cvgnn/sim/eval/controller_names.h"
#include "cvgnn/sim/eval/rollout_html.h"
#include "support/sim_support.h"

using namespace cvgnn;
using namespace cvgnn::sim;
namespace fs = std::filesystem;
using Catch::Contains;

namespace {

// 20 agents: episodes of a few steps cost little. At R = 0.8 with the reset's degree check at
// 1.0 ("radius only") the reset graph has several components now and then.
SwarmConfig small_env(double radius = 1.0) {
  SwarmConfig env;
  env.num_agents = 20;
  env.comm_radius = radius;
  env.choose_reset_for_size();
  return env;
}

RolloutOptions short_options(int64_t steps = 8) {
  RolloutOptions options;
  options.steps = steps;
  options.record_min_distance = false;
  return options;
}

bool same_bits(double a, double b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}

void require_same(const MeanStd& a, const MeanStd& b) {
  REQUIRE(same_bits(a.mean, b.mean));
  REQUIRE(same_bits(a.std, b.std));
}

}  // namespace

TEST_CASE("rollouts record the reset graph, summaries and summary.json report it",
          "[sim][bounds][evaluation]") {
  const SwarmConfig env = small_env(0.8);
  const std::vector<uint64_t> seeds = test_seeds(40, 12);
  const EvaluationRun run =
      evaluate_controller("nominal", env, ControllerMode::kCentralized, seeds, short_options(), 2);
  std::vector<double> floors, components, isolated, final_components;
  for (size_t k = 0; k < seeds.size(); ++k) {
    INFO("seed " << seeds[k]);
    const RolloutResult& r = run.results[k];
    REQUIRE(r.reset_components.has_value());
    Swarm swarm(env);
    swarm.reset(seeds[k]);
    const ComponentStats expected =
        component_stats(swarm.state().positions, swarm.state().velocities, env.comm_radius);
    CHECK(r.reset_components->components == expected.components);
    CHECK(r.reset_components->isolated == expected.isolated);
    CHECK(same_bits(r.reset_components->floor, expected.floor));
    floors.push_back(expected.floor);
    components.push_back(double(expected.components));
    isolated.push_back(double(expected.isolated));
    final_components.push_back(double(r.components.back()));
  }
  // Radius only: some reset graphs fall apart at R = 0.8.
  CHECK(*std::max_element(components.begin(), components.end()) > 1);
  REQUIRE(run.summary.reset_components.has_value());
  require_same(run.summary.reset_components->floor, mean_std(floors));
  require_same(run.summary.reset_components->components, mean_std(components));
  require_same(run.summary.reset_components->isolated, mean_std(isolated));
  REQUIRE(run.summary.components_final.has_value());
  require_same(*run.summary.components_final, mean_std(final_components));

  const testing::ScratchDirectory dir("bounds_summary");
  write_evaluation(run, (dir / "run").string());
  const auto summary = nlohmann::json::parse(core::read_file((dir / "run/summary.json").string()));
  CHECK(summary["component_floor_mean"].get<double>() == run.summary.reset_components->floor.mean);
  CHECK(summary["component_floor_std"].get<double>() == run.summary.reset_components->floor.std);
  CHECK(summary["components_at_reset_mean"].get<double>() ==
        run.summary.reset_components->components.mean);
  CHECK(summary["isolated_at_reset_mean"].get<double>() ==
        run.summary.reset_components->isolated.mean);
  CHECK(summary["components_final_mean"].get<double>() == run.summary.components_final->mean);
  CHECK(summary["config"]["reset_degree_radius"].get<double>() == 1.0);
  CHECK(summary["config"]["interaction_distance"].get<double>() == 1.0);
  CHECK(summary["config"]["radius"].get<double>() == 0.8);

  // Rollouts that did not record them (as the domain-decomposed ones): no such fields.
  EvaluationRun bare = run;
  for (RolloutResult& r : bare.results) {
    r.reset_components.reset();
    r.components.clear();
  }
  bare.summary = summarize(bare.results);
  CHECK_FALSE(bare.summary.reset_components.has_value());
  CHECK_FALSE(bare.summary.components_final.has_value());
  write_evaluation(bare, (dir / "bare").string());
  const auto without = nlohmann::json::parse(core::read_file((dir / "bare/summary.json").string()));
  for (const char* key : {"component_floor_mean", "component_floor_std", "components_at_reset_mean",
                          "isolated_at_reset_mean", "components_final_mean"})
    CHECK_FALSE(without.contains(key));
  CHECK(without["cost_mean"] == summary["cost_mean"]);
  CHECK_FALSE(summarize({}).reset_components.has_value());
}

TEST_CASE("the tied reset follows the communication radius", "[sim][bounds][reset]") {
  SwarmConfig radius_only = small_env(0.8);
  CHECK(radius_only.reset_degree_radius == 1.0);
  CHECK(radius_only.interaction_distance == 1.0);
  SwarmConfig tied = radius_only;
  tied.tie_reset_to_radius();
  CHECK(tied.reset_degree_radius == 0.8);
  CHECK(tied.interaction_distance == 0.8);
  CHECK(tied.comm_radius == 0.8);
  CHECK_NOTHROW(tied.validate());
  // Every agent of a tied reset has 2 neighbours within R: no isolated agent at the reset.
  const std::vector<uint64_t> seeds = test_seeds(70, 10);
  const EvaluationRun run = evaluate_controller("nominal", tied, ControllerMode::kCentralized,
                                                seeds, short_options(2), 2);
  CHECK(run.summary.reset_components->isolated.mean == 0.0);
  Swarm swarm(tied);
  for (uint64_t seed : seeds) {
    swarm.reset(seed);
    const auto edges = graph::radius_graph(swarm.state().positions, 0.8);
    const graph::IncomingEdges in = graph::incoming_edges(edges, tied.num_agents);
    for (int64_t i = 0; i < tied.num_agents; ++i) REQUIRE(in.ptr[i + 1] - in.ptr[i] >= 2);
  }
  // Too small a radius for the reset's spacing of 0.1: validate() says so.
  SwarmConfig tiny = small_env(0.05);
  tiny.tie_reset_to_radius();
  CHECK_THROWS_WITH(tiny.validate(), Contains("reset_min_distance"));
}

TEST_CASE("controller names: nominal, decentralized, oracle:L", "[sim][bounds][names]") {
  CHECK(parse_controller_name("nominal")->mode == ControllerMode::kCentralized);
  CHECK(parse_controller_name("decentralized")->mode == ControllerMode::kDecentralized);
  for (int hops : {1, 2, 9, 16}) {
    const auto spec = parse_controller_name("oracle:" + std::to_string(hops));
    REQUIRE(spec.has_value());
    CHECK(spec->mode == ControllerMode::kLHopOracle);
    CHECK(spec->hops == hops);
    CHECK(controller_name(*spec) == "oracle:" + std::to_string(hops));
    CHECK(make_controller(small_env(), *spec).hops() == hops);
  }
  CHECK(controller_name(*parse_controller_name("oracle:03")) == "oracle:3");
  for (const char* bad : {"oracle:0", "oracle:17", "oracle:x", "oracle:", "oracle:-1", "oracle:+2",
                          "oracle: 3", "oracle:3 ", "oracle:3.0", "oracle:99999999999999999999"}) {
    INFO(bad);
    CHECK_THROWS_WITH(parse_controller_name(bad),
                      Contains("need oracle:L with L an integer from 1 to 16"));
  }
  for (const char* model : {"model.json", "Oracle:3", "oracle", "./oracle:3", "nominal.json", ""})
    CHECK_FALSE(parse_controller_name(model).has_value());
  CHECK_THROWS_WITH(controller_spec("central"),
                    Contains("nominal, decentralized or oracle:L (L = 1..16), got \"central\""));

  // Evaluated and recorded under their names, as the controllers themselves.
  const SwarmConfig env = small_env();
  const std::vector<uint64_t> seeds = test_seeds(3, 2);
  const EvaluationRun named =
      evaluate_named_controller("oracle:02", env, seeds, short_options(), 1);
  CHECK(named.name == "oracle:2");
  const EvaluationRun direct = evaluate_controller(
      "x", env, NominalController(env, ControllerMode::kLHopOracle, 2), seeds, short_options(), 1);
  require_same(named.summary.cost, direct.summary.cost);
  CHECK_THROWS_WITH(evaluate_named_controller("oracle:0", env, seeds, short_options(), 1),
                    Contains("oracle:0"));
  const RolloutRecording page = record_actor("oracle:2", false, env, seeds[0], short_options(), 1);
  CHECK(page.name == "oracle:2");
  CHECK(same_bits(page.cost, direct.results[0].cost));
  CHECK_THROWS_WITH(record_actor("oracle:x", false, env, seeds[0], short_options(), 1),
                    Contains("rollout page"));
}

TEST_CASE("feasibility_bounds: the nominal and the oracles as evaluated alone, and bounds.json",
          "[sim][bounds]") {
  cvgnn::testing::ThreadCountGuard guard;
  const SwarmConfig env = small_env(0.8);
  const std::vector<uint64_t> seeds = test_seeds(40, 6);
  const RolloutOptions options = short_options(10);
  const FeasibilityBounds b = feasibility_bounds(env, seeds, 3, options, 2);
  CHECK(b.seeds == seeds);
  CHECK(b.steps == 10);
  const EvaluationRun nominal =
      evaluate_controller("nominal", env, ControllerMode::kCentralized, seeds, options, 1);
  CHECK(b.nominal.name == "nominal");
  CHECK(b.nominal.hops == 0);
  require_same(b.nominal.final_variance, nominal.summary.final_variance);
  require_same(b.nominal.cost, nominal.summary.cost);
  require_same(b.reset_components.floor, nominal.summary.reset_components->floor);
  require_same(b.reset_components.components, nominal.summary.reset_components->components);
  require_same(b.reset_components.isolated, nominal.summary.reset_components->isolated);
  REQUIRE(b.oracles.size() == 3);
  std::vector<EvaluationRun> oracles;
  for (int hops = 1; hops <= 3; ++hops) {
    INFO("hops " << hops);
    const ReferenceResult& o = b.oracles[size_t(hops - 1)];
    CHECK(o.name == "oracle:" + std::to_string(hops));
    CHECK(o.hops == hops);
    oracles.push_back(evaluate_controller(
        "o", env, NominalController(env, ControllerMode::kLHopOracle, hops), seeds, options, 1));
    require_same(o.final_variance, oracles.back().summary.final_variance);
    require_same(o.cost, oracles.back().summary.cost);
  }
  // More hops, closer to the nominal (on these episodes).
  CHECK(b.oracles[0].cost.mean > b.oracles[2].cost.mean);
  CHECK(b.oracles[2].cost.mean > b.nominal.cost.mean);
  // The same bits at another thread count.
  const FeasibilityBounds one = feasibility_bounds(env, seeds, 3, options, 1);
  require_same(one.oracles[2].cost, b.oracles[2].cost);
  require_same(one.nominal.final_variance, b.nominal.final_variance);

  // Ratios of a run (here the 2-hop oracle) against each reference.
  const EvaluationRun& run = oracles[1];
  const BoundRatios r = bound_ratios(b, run.summary);
  CHECK(r.final_variance_over_nominal ==
        run.summary.final_variance.mean / b.nominal.final_variance.mean);
  CHECK(r.cost_over_nominal == run.summary.cost.mean / b.nominal.cost.mean);
  CHECK(r.cost_over_oracle[1] == 1.0);
  CHECK(r.final_variance_over_oracle[1] == 1.0);
  CHECK(r.cost_over_oracle[0] < 1.0);
  REQUIRE(b.reset_components.floor.mean > 0.0);  // some episodes start in pieces
  CHECK(r.final_variance_over_floor ==
        run.summary.final_variance.mean / b.reset_components.floor.mean);

  const testing::ScratchDirectory dir("bounds_json");
  const std::string path = (dir / "bounds.json").string();
  write_feasibility_bounds(b, run, path);
  for (const auto& entry : fs::directory_iterator(dir.path()))
    CHECK(entry.path().filename() == "bounds.json");  // no temporary left
  const auto j = nlohmann::json::parse(core::read_file(path));
  CHECK(j["format"] == "cvgnn-feasibility-bounds");
  CHECK(j["episodes"] == 6);
  CHECK(j["steps"] == 10);
  CHECK(j["max_hops"] == 3);
  CHECK(j["evaluated"]["name"] == "o");
  CHECK(j["evaluated"]["cost_mean"].get<double>() == run.summary.cost.mean);
  CHECK(j["nominal"]["final_variance_mean"].get<double>() == b.nominal.final_variance.mean);
  CHECK(j["nominal"]["final_variance_std"].get<double>() == b.nominal.final_variance.std);
  CHECK(j["nominal"]["cost_mean"].get<double>() == b.nominal.cost.mean);
  CHECK(j["nominal"]["cost_std"].get<double>() == b.nominal.cost.std);
  REQUIRE(j["oracles"].size() == 3);
  for (size_t k = 0; k < 3; ++k) {
    CHECK(j["oracles"][k]["hops"] == int(k) + 1);
    CHECK(j["oracles"][k]["name"] == b.oracles[k].name);
    CHECK(j["oracles"][k]["cost_mean"].get<double>() == b.oracles[k].cost.mean);
    CHECK(j["oracles"][k]["final_variance_mean"].get<double>() == b.oracles[k].final_variance.mean);
    CHECK(j["ratios"]["final_variance_over_oracle_" + std::to_string(k + 1)].get<double>() ==
          r.final_variance_over_oracle[k]);
    CHECK(j["ratios"]["cost_over_oracle_" + std::to_string(k + 1)].get<double>() ==
          r.cost_over_oracle[k]);
  }
  CHECK(j["component_floor"]["mean"].get<double>() == b.reset_components.floor.mean);
  CHECK(j["component_floor"]["std"].get<double>() == b.reset_components.floor.std);
  CHECK(j["component_floor"]["components_at_reset_mean"].get<double>() ==
        b.reset_components.components.mean);
  CHECK(j["component_floor"]["isolated_at_reset_mean"].get<double>() ==
        b.reset_components.isolated.mean);
  CHECK(j["ratios"]["final_variance_over_nominal"].get<double>() == r.final_variance_over_nominal);
  CHECK(j["ratios"]["cost_over_nominal"].get<double>() == r.cost_over_nominal);
  CHECK(j["ratios"]["final_variance_over_floor"].get<double>() == r.final_variance_over_floor);
  CHECK(j["config"]["seeds"].get<std::vector<uint64_t>>() == seeds);
  CHECK(j["config"]["radius"].get<double>() == 0.8);
  CHECK(j["config"]["reset_degree_radius"].get<double>() == 1.0);

  // A floor of 0 (every reset graph connected) has no ratio.
  FeasibilityBounds connected = b;
  connected.reset_components.floor = MeanStd{};
  CHECK(std::isnan(bound_ratios(connected, run.summary).final_variance_over_floor));
  const auto no_floor = nlohmann::json::parse(feasibility_bounds_json(connected, run));
  CHECK_FALSE(no_floor["ratios"].contains("final_variance_over_floor"));
  CHECK(no_floor["ratios"].contains("final_variance_over_nominal"));

  // The run must be on the bounds' seeds, steps and environment.
  EvaluationRun other = run;
  other.seeds.back() += 1;
  CHECK_THROWS_WITH(feasibility_bounds_json(b, other), Contains("other seeds"));
  other = run;
  other.options.steps = 11;
  CHECK_THROWS_WITH(feasibility_bounds_json(b, other), Contains("11 steps"));
  other = run;
  other.env.tie_reset_to_radius();
  CHECK_THROWS_WITH(feasibility_bounds_json(b, other), Contains("another environment"));
  CHECK_THROWS_WITH(feasibility_bounds(env, seeds, -1, options, 1), Contains("max_hops = -1"));
  CHECK_THROWS_WITH(feasibility_bounds(env, {}, 2, options, 1), Contains("no seeds"));
  CHECK(feasibility_bounds(env, seeds, 0, options, 1).oracles.empty());
}
