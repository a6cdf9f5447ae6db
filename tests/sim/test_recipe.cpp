// The training recipe's options (sim/train/training_recipe.h): gradient clipping by global norm,
// the cosine learning-rate schedule, model selection on validation episodes, their checkpoints.
#include <cmath>
#include <filesystem>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>

#include "cvgnn/app/command_line.h"
#include "cvgnn/core/file_io.h"
#include "cvgnn/nn/io/model_file.h"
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

DaggerConfig tiny_recipe_config() {
  DaggerConfig c = tiny_dagger_config();
  c.lr_schedule = "cosine";
  c.grad_clip_norm = 0.5;
  c.validate_every = 1;
  c.validation_episodes = 2;
  return c;
}

double global_norm(const std::vector<nn::Parameter<float>>& parameters) {
  double sum = 0;
  for (const auto& parameter : parameters)
    std::visit(
        [&](const auto& p) {
          if (!p.has_grad()) return;
          for (int64_t k = 0; k < p.grad().numel(); ++k) sum += std::norm(p.grad()[k]);
        },
        parameter);
  return std::sqrt(sum);
}

}  // namespace

TEST_CASE("clipping by global norm bounds the gradient and keeps its direction", "[recipe]") {
  CVGNN_PROPERTY_GENERATOR(gen, 91);
  for (int trial = 0; trial < 100; ++trial) {
    std::vector<nn::Parameter<float>> parameters;
    std::vector<std::vector<core::cfloat>> before;
    const int count = 1 + static_cast<int>(gen.below(4));
    const double scale = std::pow(10.0, gen.uniform(-3.0, 3.0));
    for (int k = 0; k < count; ++k) {
      const int64_t n = 1 + static_cast<int64_t>(gen.below(6));
      std::vector<core::cfloat> g;
      if (gen.below(2)) {
        core::Variable<float> v(core::Tensor<float>(core::Shape{n}), true);
        core::Tensor<float> grad(core::Shape{n});
        for (int64_t i = 0; i < n; ++i) grad[i] = float(scale * gen.uniform(-1.0, 1.0));
        for (int64_t i = 0; i < n; ++i) g.emplace_back(grad[i], 0.0f);
        v.node()->accumulate_grad(grad);
        parameters.emplace_back(v);
      } else {
        core::Variable<core::cfloat> v(core::Tensor<core::cfloat>(core::Shape{n}), true);
        core::Tensor<core::cfloat> grad(core::Shape{n});
        for (int64_t i = 0; i < n; ++i)
          grad[i] = core::cfloat(float(scale * gen.uniform(-1.0, 1.0)),
                                 float(scale * gen.uniform(-1.0, 1.0)));
        for (int64_t i = 0; i < n; ++i) g.push_back(grad[i]);
        v.node()->accumulate_grad(grad);
        parameters.emplace_back(v);
      }
      before.push_back(g);
    }
    // A parameter without a gradient is skipped.
    parameters.emplace_back(core::Variable<float>(core::Tensor<float>(core::Shape{3}), true));
    const double norm = global_norm(parameters);
    const double max_norm = gen.uniform(0.01, 2.0) * norm;
    INFO("norm " << norm << " max " << max_norm);
    CHECK(clip_gradients_by_global_norm(parameters, max_norm) == Approx(norm).epsilon(1e-9));
    const double after = global_norm(parameters);
    CHECK(after <= max_norm * (1 + 1e-5));
    const double factor = std::min(1.0, max_norm / norm);
    CHECK(after == Approx(norm * factor).epsilon(1e-5));
    for (size_t k = 0; k < before.size(); ++k)
      std::visit(
          [&](const auto& p) {
            for (int64_t i = 0; i < p.grad().numel(); ++i)
              CHECK(std::abs(core::cfloat(p.grad()[i]) - before[k][i] * float(factor)) <=
                    1e-5 * scale);
          },
          parameters[k]);
  }
}

TEST_CASE("the cosine schedule runs from the base rate to its final factor", "[recipe]") {
  DaggerConfig c = tiny_dagger_config();
  c.episodes = 5;  // 25 updates: update 13 is half way
  const int64_t total = c.episodes * c.updates_per_episode;
  CHECK(scheduled_learning_rate(c, 7, 0.01) == 0.01);  // constant
  c.lr_schedule = "cosine";
  c.lr_final_factor = 0.2;
  CHECK(scheduled_learning_rate(c, 1, 0.01) == Approx(0.01));
  CHECK(scheduled_learning_rate(c, total, 0.01) == Approx(0.002));
  CHECK(scheduled_learning_rate(c, 13, 0.01) == Approx(0.006));
  for (int64_t step = 2; step <= total; ++step)
    CHECK(scheduled_learning_rate(c, step, 0.01) < scheduled_learning_rate(c, step - 1, 0.01));
}

TEST_CASE("validation seeds are disjoint from the test seeds", "[recipe]") {
  DaggerConfig c = tiny_dagger_config();
  for (const uint64_t seed : validation_seeds(c)) CHECK(seed < kFirstTestSeed);
  CHECK(validation_seeds(c).size() == 5);
  c.validation_first_seed = kFirstTestSeed - 5;
  CHECK_NOTHROW(c.validate());
  c.validation_first_seed = kFirstTestSeed - 4;
  CHECK_THROWS_WITH(c.validate(), Contains("below the test seeds"));
  c.validation_first_seed = kFirstTestSeed;
  c.validation_episodes = 1;
  CHECK_THROWS_WITH(c.validate(), Contains("below the test seeds"));
  const ParsedCommand p =
      parse_command_line({"train", "--arch", "invariant", "--layers", "2", "--width", "8", "--out",
                          "m.json", "--validation-seed", "999999"});
  CHECK(p.kind == CommandKind::kError);
  CHECK_THAT(p.message, Contains("test seeds"));
  const ParsedCommand ok = parse_command_line(
      {"train", "--arch", "invariant", "--layers", "2", "--width", "8", "--out", "m.json",
       "--validate-every", "10", "--grad-clip", "1", "--lr-schedule", "cosine"});
  REQUIRE(ok.kind == CommandKind::kTrain);
  CHECK(ok.train.dagger.validate_every == 10);
  CHECK(ok.train.dagger.grad_clip_norm == 1.0);
  CHECK(ok.train.dagger.lr_schedule == "cosine");
  // Off in recipe "paper-2026": the records and checkpoints of runs made before the recipe
  // existed are unchanged, so their models are still reused.
  const DaggerConfig paper = sim::recipe_config("paper-2026");
  CHECK_FALSE(recipe_active(paper));
  CHECK(training_config_json(paper).find("recipe") == std::string::npos);
  CHECK(checkpoint_fingerprint(paper).find("recipe") == std::string::npos);
  CHECK(training_config_json(tiny_recipe_config()).find("\"recipe\"") != std::string::npos);
}

TEST_CASE("model selection saves the weights with the best validation score", "[recipe]") {
  // Learning rate 0.3 and seed 4: the best weights come before the last episode's.
  DaggerConfig c = tiny_recipe_config();
  c.learning_rate = 0.3;
  c.seed = 4;
  DaggerTrainer trainer(c);
  std::vector<double> scores;
  int64_t best_reported = 0;
  trainer.train("", false, [&](const EpisodeReport& r) {
    scores.push_back(r.validation_score);
    best_reported = r.best_episode;
  });
  REQUIRE(scores.size() == 4);
  for (const double s : scores) CHECK(std::isfinite(s));
  const auto best = std::min_element(scores.begin(), scores.end()) - scores.begin() + 1;
  CHECK(best_reported == best);
  REQUIRE(best < 4);
  const testing::ScratchDirectory scratch;
  const fs::path path = scratch / "selected.json";
  trainer.save_model(path.string());
  const nn::ModelFile<float> file = nn::load_model_file<float>(path.string());
  CHECK(nn::metadata_number(file.metadata, "selected_episode", -1) == double(best));
  CHECK(nn::metadata_number(file.metadata, "episodes", -1) == 4.0);
  // Scored again independently, the saved model is the best one.
  const GnnPolicy saved = GnnPolicy::load(path.string());
  CHECK(validation_score(saved, c) == Approx(scores[size_t(best - 1)]).epsilon(1e-9));
  CHECK(validation_score(saved, c) < scores.back());
  fs::remove(path);
  // Every K episodes and after the last: K = 3 of 4 scores episodes 3 and 4.
  DaggerConfig every3 = c;
  every3.validate_every = 3;
  std::vector<int64_t> scored;
  DaggerTrainer t3(every3);
  t3.train("", false, [&](const EpisodeReport& r) {
    if (std::isfinite(r.validation_score)) scored.push_back(r.episode);
  });
  CHECK(scored == std::vector<int64_t>{3, 4});
}

TEST_CASE("a run with the recipe resumes exactly, its selection included", "[recipe][checkpoint]") {
  // A seed whose best validated weights come before the checkpoint (episode 1 or 2), so that
  // the resumed run must carry the selection over to save the same model.
  DaggerConfig c = tiny_recipe_config();
  std::vector<double> scores;
  std::unique_ptr<DaggerTrainer> straight_run;
  // (A large learning rate makes later episodes worse often enough.)
  c.learning_rate = 0.3;
  for (c.seed = 3; c.seed < 40; ++c.seed) {
    scores.clear();
    straight_run = std::make_unique<DaggerTrainer>(c);
    straight_run->train("", false,
                        [&](const EpisodeReport& r) { scores.push_back(r.validation_score); });
    if (std::min(scores[0], scores[1]) < std::min(scores[2], scores[3])) break;
  }
  INFO("seed " << c.seed);
  REQUIRE(std::min(scores[0], scores[1]) < std::min(scores[2], scores[3]));
  DaggerTrainer& straight = *straight_run;
  const testing::ScratchDirectory scratch;
  const fs::path dir = scratch / "resume";
  {
    DaggerTrainer interrupted(c);
    interrupted.train_episodes(3, dir.string());  // checkpoint after episode 2, then "killed"
  }
  const nlohmann::json cp =
      nlohmann::json::parse(core::read_file((dir / "checkpoint.json").string()));
  const int64_t best_of_two = scores[0] <= scores[1] ? 1 : 2;
  CHECK(cp["selection"]["best_episode"] == best_of_two);
  CHECK(cp["selection"]["best_score"].get<double>() ==
        Approx(std::min(scores[0], scores[1])).epsilon(1e-12));
  DaggerTrainer resumed(c);
  resumed.train(dir.string(), true);
  CHECK(resumed.flat_parameters() == straight.flat_parameters());
  const fs::path a = dir / "a.json", b = dir / "b.json";
  straight.save_model(a.string());
  resumed.save_model(b.string());
  CHECK(core::read_file(a.string()) == core::read_file(b.string()));
  // A checkpoint of the run without the recipe is of another configuration.
  DaggerTrainer plain(tiny_dagger_config());
  CHECK_THROWS_WITH(plain.train(dir.string(), true), Contains("different training configuration"));
}
