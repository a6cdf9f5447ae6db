// Plugins (nn/io/plugin.h): docs/extending.md's example plugin registers its architecture into
// this process's registry, its models are equivariant and survive a model file; a module that is
// not a plugin, was built for another interface, or whose entry point throws is refused with an
// error naming it, and nothing is loaded twice.
#include <algorithm>
#include <filesystem>

#include "cvgnn/graph/frames.h"
#include "cvgnn/nn/framework/equivariance.h"
#include "cvgnn/nn/io/model_file.h"
#include "cvgnn/nn/io/model_registry.h"
#include "cvgnn/nn/io/plugin.h"
#include "support/nn_support.h"

using namespace cvgnn;
using Catch::Contains;

namespace {

bool contains(const std::vector<std::string>& names, const std::string& name) {
  return std::find(names.begin(), names.end(), name) != names.end();
}

}  // namespace

TEST_CASE("the example plugin registers its architecture once", "[plugin]") {
  const bool before = nn::is_registered_architecture("outside_gat");
  const std::vector<std::string> added = nn::load_plugin(CVGNN_EXAMPLE_PLUGIN);
  if (!before) CHECK(added == std::vector<std::string>{"outside_gat"});
  REQUIRE(nn::is_registered_architecture("outside_gat"));
  CHECK(nn::load_plugin(CVGNN_EXAMPLE_PLUGIN).empty());  // the same object again: nothing new
  CHECK(contains(nn::loaded_plugins(), CVGNN_EXAMPLE_PLUGIN));
}

TEST_CASE("a plugin's models are equivariant and round-trip through a model file", "[plugin]") {
  nn::load_plugin(CVGNN_EXAMPLE_PLUGIN);
  const uint64_t seed = testing::test_seed();
  INFO("seed " << seed);
  core::Generator gen(seed);
  nn::ModelSpec spec("outside_gat", 3, 8, 2, 1, {{"heads", 2.0}, {"seed", 5.0}});
  auto model = nn::make_model<double>(spec);
  CHECK(model->spec().arch == "outside_gat");
  CHECK(model->complex_features());
  for (int trial = 0; trial < 5; ++trial) {
    const graph::Graph g = graph::random_graph(10 + 15 * trial, gen);  // isolated nodes too
    const auto x = core::Tensor<core::cdouble>::randn({g.num_nodes(), 3}, gen);
    nn::GraphFunction<core::cdouble> f = [&](const core::Variable<core::cdouble>& v,
                                             const graph::Graph& graph) {
      return model->forward(v, graph);
    };
    const auto report = nn::assert_equivariant(f, x, g, graph::RotationOrders::uniform(3, 1),
                                               graph::RotationOrders::uniform(1, 1));
    CHECK(report.max_error() < 1e-10);
  }
  const std::string path =
      (std::filesystem::temp_directory_path() / ("plugin_model_" + std::to_string(seed) + ".json"))
          .string();
  nn::save_model(*model, path);
  auto loaded = nn::load_model<double>(path);
  std::filesystem::remove(path);
  const graph::Graph g = graph::random_graph(30, gen);
  const auto x = core::Variable<core::cdouble>(core::Tensor<core::cdouble>::randn({30, 3}, gen));
  const auto a = model->forward(x, g).value(), b = loaded->forward(x, g).value();
  for (int64_t k = 0; k < a.numel(); ++k) CHECK(a[k] == b[k]);
}

TEST_CASE("modules that are not working plugins are refused with the reason", "[plugin]") {
  CHECK_THROWS_WITH(nn::load_plugin("/nonexistent/libnothing.so"),
                    Contains("cannot load \"/nonexistent/libnothing.so\""));
  CHECK_THROWS_WITH(nn::load_plugin(CVGNN_PLUGIN_WITHOUT_ENTRY),
                    Contains("is not a cvgnn plugin") && Contains("CVGNN_PLUGIN"));
  CHECK_THROWS_WITH(nn::load_plugin(CVGNN_PLUGIN_OTHER_INTERFACE), Contains("plugin interface 2"));
  CHECK_FALSE(nn::is_registered_architecture("other_interface_invariant"));
  CHECK_THROWS_WITH(
      nn::load_plugin(CVGNN_PLUGIN_FAILING),
      Contains(CVGNN_PLUGIN_FAILING) && Contains("\"invariant\" is already registered"));
  // What it registered before failing stays registered (its code stays loaded) ...
  CHECK(nn::is_registered_architecture("failing_plugin_invariant"));
  // ... and it is not entered again.
  CHECK(nn::load_plugin(CVGNN_PLUGIN_FAILING).empty());
  CHECK_THROWS_WITH(nn::load_plugin(""), Contains("empty"));
}
