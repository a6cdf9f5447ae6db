// The default recipe earns its place (docs/results.md, "The training protocol"): a short 2 x 8
// run with every default beats the same run under recipe "paper-2026" on the default recipe's
// validation metric (the mean final velocity variance over its 20 validation episodes, never
// the test episodes). Labelled slow (ctest -L slow): two real trainings of 60 episodes.
#include <catch2/catch.hpp>
#include <filesystem>

#include "cvgnn/sim/eval/gnn_policy.h"
#include "cvgnn/sim/train/dagger.h"
#include "cvgnn/sim/train/training_recipe.h"
#include "support/scratch_directory.h"

using namespace cvgnn;
using namespace cvgnn::sim;

namespace {

// The validation score of a 2 x 8 invariant model trained for `episodes` under `recipe`.
double trained_score(const std::string& recipe, int64_t episodes, const DaggerConfig& scoring) {
  DaggerConfig c = recipe_config(recipe, "invariant");
  c.layers = 2;
  c.width = 8;
  c.episodes = episodes;
  c.seed = 1;
  DaggerTrainer trainer(c);
  trainer.train();
  const testing::ScratchDirectory scratch;
  const std::string path = (scratch / (recipe + ".json")).string();
  trainer.save_model(path);
  return validation_score(GnnPolicy::load(path), scoring);
}

}  // namespace

TEST_CASE("a short run with the defaults beats the same run under recipe paper-2026",
          "[recipe][quality]") {
  const DaggerConfig defaults;
  const double with_defaults = trained_score(kDefaultRecipe, 60, defaults);
  const double paper = trained_score("paper-2026", 60, defaults);
  INFO("mean final variance over " << defaults.validation_episodes
                                   << " validation episodes: defaults " << with_defaults
                                   << ", paper-2026 " << paper);
  CHECK(with_defaults < paper);
}
