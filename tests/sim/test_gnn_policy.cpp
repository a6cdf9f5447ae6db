// GnnPolicy checks the model's input and output sizes at construction, so a model file whose
// shapes are consistent but do not fit the swarm (a baseline with one output, an invariant
// model with two or eight) is refused with a message instead of reading past the output or
// giving silently wrong actions.
#include <filesystem>

#include "cvgnn/sim/eval/gnn_policy.h"
#include "support/sim_support.h"

using namespace cvgnn;
using Catch::Contains;

TEST_CASE("a policy refuses models whose sizes do not fit the swarm", "[policy][errors]") {
  core::Generator gen(61);
  const testing::ScratchDirectory scratch;
  const std::string dir = scratch.path().string();
  struct Case {
    std::unique_ptr<nn::GraphModel<float>> model;
    const char* message;
  };
  std::vector<Case> cases;
  cases.push_back(
      {std::make_unique<nn::BaselineGNN<float>>(8, 2, gen, 6, 1), "6 input and returns 2"});
  cases.push_back({std::make_unique<nn::BaselineGNN<float>>(8, 2, gen, 6, 4), "returns 2"});
  cases.push_back({std::make_unique<nn::BaselineGNN<float>>(8, 2, gen, 5, 2), "takes 6 input"});
  cases.push_back(
      {std::make_unique<nn::InvariantGNN<float>>(8, 2, gen, 3, 2), "3 input and returns 1"});
  cases.push_back({std::make_unique<nn::InvariantGNN<float>>(8, 2, gen, 3, 8), "returns 1"});
  cases.push_back({std::make_unique<nn::InvariantGNN<float>>(8, 2, gen, 4, 1), "takes 3 input"});
  for (auto& c : cases) {
    const std::string path = dir + "/model.json";
    nn::save_model(*c.model, path, {{"action_scale", 10.0}});
    CHECK_THROWS_WITH(sim::GnnPolicy::load(path), Contains(path) && Contains(c.message));
    CHECK_THROWS_WITH(sim::GnnPolicy(std::move(c.model), 1.0), Contains(c.message));
  }
  // The sizes the swarm needs load and act.
  nn::save_model(nn::InvariantGNN<float>(8, 2, gen), dir + "/ok.json", {{"action_scale", 10.0}});
  CHECK_NOTHROW(sim::GnnPolicy::load(dir + "/ok.json"));
  CHECK_THROWS_WITH(sim::GnnPolicy(nullptr, 1.0), Contains("no model"));
}

TEST_CASE("a model file without its action scale is refused as a policy", "[policy][errors]") {
  core::Generator gen(62);
  const testing::ScratchDirectory scratch;
  const std::string dir = scratch.path().string();
  const std::string bare = dir + "/bare.json";
  nn::save_model(nn::InvariantGNN<float>(8, 2, gen), bare);  // no metadata at all
  CHECK_THROWS_WITH(sim::GnnPolicy::load(bare), Contains(bare) && Contains("action_scale") &&
                                                    Contains("pass the action scale explicitly"));
  const std::string other = dir + "/other.json";
  nn::save_model(nn::InvariantGNN<float>(8, 2, gen), other, {{"episodes", 400.0}});
  CHECK_THROWS_WITH(sim::GnnPolicy::load(other), Contains(other) && Contains("action_scale"));
}

TEST_CASE("an explicit action scale is used as given, the file's otherwise", "[policy]") {
  core::Generator gen(63);
  const testing::ScratchDirectory scratch;
  const std::string dir = scratch.path().string();
  const std::string bare = dir + "/bare.json";
  nn::save_model(nn::InvariantGNN<float>(8, 2, gen), bare);
  CHECK(sim::GnnPolicy::load(bare, 10.0).action_scale() == 10.0);
  const std::string scaled = dir + "/scaled.json";
  nn::save_model(nn::InvariantGNN<float>(8, 2, gen), scaled, {{"action_scale", 7.0}});
  CHECK(sim::GnnPolicy::load(scaled).action_scale() == 7.0);
  CHECK(sim::GnnPolicy::load(scaled, 3.0).action_scale() == 3.0);
  CHECK_THROWS_WITH(sim::GnnPolicy::load(bare, -1.0), Contains(bare) && Contains("positive"));
}
