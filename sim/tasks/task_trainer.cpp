#include "cvgnn/sim/tasks/task_trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <limits>
#include <numbers>

#include <nlohmann/json.hpp>
#include "cvgnn/core/error.h"
#include "cvgnn/core/memory.h"
#include "cvgnn/nn/io/model_file.h"
#include "cvgnn/nn/models/paper_models.h"
#include "cvgnn/nn/optim/loss.h"
#include "cvgnn/nn/optim/optimizer.h"
#include "cvgnn/sim/tasks/task_policy.h"
#include "cvgnn/sim/tasks/task_rollout.h"
#include "cvgnn/sim/train/training_recipe.h"

namespace cvgnn::sim {

using core::cfloat;

namespace {

// Streams of episode e: 0 = the task's reset, 1 = actor choice, 2 = minibatches, 3 = weights.
uint64_t stream_seed(uint64_t seed, int64_t episode, uint64_t stream) {
  return episode_stream_seed(seed, episode, stream);
}

void need(bool ok, const std::string& what) {
  if (!ok) throw core::Error("TaskTrainingConfig: " + what);
}

// One buffer entry: the observation in single precision (edge attributes stay double, as
// graph::Graph keeps them) and the expert's label / action_scale.
struct Transition {
  int64_t num_agents = 0;
  std::vector<int32_t> src, dst;
  std::vector<double> thetas;
  std::vector<cfloat> features;          // [n, F]
  std::vector<cdouble> edge_attributes;  // [e, D]
  std::vector<cfloat> label;             // [n]
};

Transition make_transition(const TaskObservation& obs, const std::vector<cdouble>& expert,
                           double action_scale) {
  Transition t;
  t.num_agents = obs.num_agents;
  t.src.assign(obs.edges.src.begin(), obs.edges.src.end());
  t.dst.assign(obs.edges.dst.begin(), obs.edges.dst.end());
  t.thetas = obs.thetas;
  t.features.reserve(static_cast<size_t>(obs.features.numel()));
  for (int64_t k = 0; k < obs.features.numel(); ++k) t.features.push_back(cfloat(obs.features[k]));
  t.edge_attributes.assign(obs.edge_attributes.data(),
                           obs.edge_attributes.data() + obs.edge_attributes.numel());
  for (const cdouble& u : expert) t.label.push_back(cfloat(u / action_scale));
  return t;
}

}  // namespace

void TaskTrainingConfig::validate() const {
  need(layers >= 1 && layers <= 64, "layers must be in [1, 64]");
  need(width >= 1 && width <= 4096, "width must be in [1, 4096]");
  need(episodes >= 0, "episodes must be >= 0");
  need(steps >= 1, "steps must be >= 1");
  need(beta_decay > 0.0 && beta_decay <= 1.0, "beta_decay must be in (0, 1]");
  need(beta_min >= 0.0 && beta_min <= 1.0, "beta_min must be in [0, 1]");
  need(buffer_capacity >= 0, "buffer_capacity must be >= 0 (0: keep every transition)");
  need(updates_per_episode >= 0, "updates_per_episode must be >= 0");
  need(batch_size >= 1, "batch_size must be >= 1");
  need(learning_rate > 0.0 && learning_rate <= 1.0, "learning_rate must be in (0, 1]");
  need(lr_final_factor >= 0.0 && lr_final_factor <= 1.0, "lr_final_factor must be in [0, 1]");
  need(grad_clip_norm >= 0.0 && std::isfinite(grad_clip_norm), "grad_clip_norm must be >= 0");
  need(validate_every >= 0, "validate_every must be >= 0");
  need(validation_episodes >= 1, "validation_episodes must be >= 1");
  need(validation_first_seed + static_cast<uint64_t>(validation_episodes) <= kFirstTestSeed &&
           validation_first_seed < kFirstTestSeed,
       "validation seeds must stay below the test seeds (" + std::to_string(kFirstTestSeed) + ")");
}

struct TaskTrainer::State {
  TaskTrainingConfig config;
  std::unique_ptr<Task> task;
  std::unique_ptr<TaskPolicy> learner;
  std::unique_ptr<nn::Adam<float>> adam;
  std::deque<Transition> buffer;
  int64_t capacity = 0;
  int64_t episodes_done = 0;
  std::string best_model;
  double best_score = 0.0;
  int64_t best_episode = 0;
  std::vector<ValidationPoint> curve;

  std::vector<nn::Parameter<float>> parameters() const { return learner->model()->parameters(); }

  core::Variable<float> batch_loss(const std::vector<const Transition*>& batch) const {
    const nn::GraphModel<float>& model = *learner->model();
    int64_t nodes = 0, edges = 0;
    for (const Transition* t : batch) {
      nodes += t->num_agents;
      edges += static_cast<int64_t>(t->src.size());
    }
    const int64_t f = task->feature_orders().dim(), d = task->edge_attribute_orders().dim();
    std::vector<int64_t> src(static_cast<size_t>(edges)), dst(static_cast<size_t>(edges));
    std::vector<double> thetas(static_cast<size_t>(nodes));
    core::Tensor<cdouble> attributes(core::Shape{edges, d});
    int64_t offset = 0, at = 0;
    for (const Transition* t : batch) {
      for (size_t k = 0; k < t->src.size(); ++k) {
        src[at + k] = offset + t->src[k];
        dst[at + k] = offset + t->dst[k];
      }
      std::copy(t->thetas.begin(), t->thetas.end(), thetas.begin() + offset);
      std::copy(t->edge_attributes.begin(), t->edge_attributes.end(), attributes.data() + at * d);
      offset += t->num_agents;
      at += static_cast<int64_t>(t->src.size());
    }
    graph::Graph g = graph::Graph::from_orientations(
        nodes, graph::EdgeList{std::move(src), std::move(dst)}, thetas, model.frame_parts());
    if (d > 0) g = g.with_edge_attributes(std::move(attributes), task->edge_attribute_orders());
    if (model.complex_features()) {
      core::Tensor<cfloat> x(core::Shape{nodes, f}), y(core::Shape{nodes, 1});
      int64_t row = 0;
      for (const Transition* t : batch) {
        std::copy(t->features.begin(), t->features.end(), x.data() + row * f);
        std::copy(t->label.begin(), t->label.end(), y.data() + row);
        row += t->num_agents;
      }
      return nn::mean_squared_modulus(model.forward(core::Variable<cfloat>(std::move(x)), g),
                                      core::Variable<cfloat>(std::move(y)));
    }
    core::Tensor<float> x(core::Shape{nodes, 2 * f}), y(core::Shape{nodes, 2});
    int64_t row = 0;
    for (const Transition* t : batch) {
      for (size_t k = 0; k < t->features.size(); ++k) {
        x[2 * (row * f + static_cast<int64_t>(k))] = t->features[k].real();
        x[2 * (row * f + static_cast<int64_t>(k)) + 1] = t->features[k].imag();
      }
      for (size_t i = 0; i < t->label.size(); ++i) {
        y[2 * (row + static_cast<int64_t>(i))] = t->label[i].real();
        y[2 * (row + static_cast<int64_t>(i)) + 1] = t->label[i].imag();
      }
      row += t->num_agents;
    }
    return nn::mean_squared_norm(model.forward(core::Variable<float>(std::move(x)), g),
                                 core::Variable<float>(std::move(y)));
  }

  double score() const {
    const TaskActor actor = learner->as_actor();
    const TaskEvaluation ev = evaluate_task(*task, actor, config.validation_first_seed,
                                            config.validation_episodes, config.steps);
    return task->supervised() ? ev.mean_error.mean : ev.final_error.mean;
  }

  TaskEpisodeReport run_episode() {
    const int64_t e = episodes_done;
    const double beta =
        task->supervised()
            ? 1.0
            : std::max(std::pow(config.beta_decay, static_cast<double>(e)), config.beta_min);
    task->reset(stream_seed(config.seed, e, 0));
    core::Generator coin(stream_seed(config.seed, e, 1));
    double error_sum = 0.0;
    for (int64_t t = 0; t < config.steps; ++t) {
      const TaskObservation obs = task->observe();
      const std::vector<cdouble> expert = task->expert_actions();
      buffer.push_back(make_transition(obs, expert, task->action_scale()));
      while (static_cast<int64_t>(buffer.size()) > capacity) buffer.pop_front();
      const bool expert_acts = coin.uniform() < beta;
      if (task->supervised()) error_sum += prediction_error(learner->act(obs), expert);
      try {
        if (expert_acts)
          task->step_with_expert();
        else
          task->step(learner->act(obs));
      } catch (const core::Error& err) {
        throw core::Error("training episode " + std::to_string(e + 1) + ", step " +
                          std::to_string(t) + ": " + err.what());
      }
      if (!task->supervised()) error_sum += task->error();
    }
    TaskEpisodeReport report;
    report.beta = beta;
    report.episode_error = error_sum / static_cast<double>(config.steps);
    report.loss = update(e);
    if (!std::isfinite(report.loss))
      throw core::Error("training episode " + std::to_string(e + 1) +
                        ": training diverged (the loss is not finite); no model is written; try "
                        "a smaller learning rate than " +
                        std::to_string(config.learning_rate));
    ++episodes_done;
    report.validation_score = std::numeric_limits<double>::quiet_NaN();
    if (config.validate_every > 0 &&
        (episodes_done % config.validate_every == 0 || episodes_done == config.episodes)) {
      report.validation_score = score();
      curve.push_back({episodes_done, report.validation_score});
      if (best_episode == 0 || report.validation_score < best_score) {
        best_score = report.validation_score;
        best_episode = episodes_done;
        best_model = nn::model_to_json<float>(*learner->model());
      }
    }
    report.best_episode = best_episode;
    report.episode = episodes_done;
    report.episodes = config.episodes;
    report.buffer_size = static_cast<int64_t>(buffer.size());
    return report;
  }

  double update(int64_t e) {
    if (config.updates_per_episode == 0 || buffer.empty()) return 0.0;
    core::Generator gen(stream_seed(config.seed, e, 2));
    const int64_t size = static_cast<int64_t>(buffer.size());
    double total = 0.0;
    // batch_size distinct entries by partial Fisher-Yates on the identity permutation of the
    // buffer's positions, its swaps undone after each draw: O(batch) per update, not O(buffer).
    std::vector<int64_t> positions(static_cast<size_t>(size)), swaps;
    for (int64_t p = 0; p < size; ++p) positions[p] = p;
    for (int64_t k = 0; k < config.updates_per_episode; ++k) {
      adam->zero_grad();
      const int64_t count = std::min(config.batch_size, size);
      std::vector<const Transition*> batch;
      swaps.clear();
      for (int64_t i = 0; i < count; ++i) {
        const int64_t j = i + static_cast<int64_t>(gen.below(static_cast<uint64_t>(size - i)));
        std::swap(positions[i], positions[j]);
        swaps.push_back(j);
        batch.push_back(&buffer[positions[i]]);
      }
      for (int64_t i = count - 1; i >= 0; --i) std::swap(positions[i], positions[swaps[i]]);
      core::Variable<float> loss = batch_loss(batch);
      loss.backward();
      const double value = loss.value().item();
      if (!std::isfinite(value)) return value;
      if (config.grad_clip_norm > 0)
        clip_gradients_by_global_norm(parameters(), config.grad_clip_norm);
      adam->step();
      total += value;
    }
    return total / static_cast<double>(config.updates_per_episode);
  }
};

TaskTrainer::TaskTrainer(TaskTrainingConfig config) {
  config.validate();
  state_ = std::make_unique<State>();
  State& s = *state_;
  s.config = std::move(config);
  const TaskTrainingConfig& c = s.config;
  s.task = make_task(c.task);
  const int64_t f = s.task->feature_orders().dim();
  core::Generator init(stream_seed(c.seed, -1, 3));
  nn::AnyModel<float> model;
  const bool order_one = s.task->feature_orders().is_uniform(1);
  if (c.arch == "invariant" && order_one && c.arch_options.empty())
    model = std::make_unique<nn::InvariantGNN<float>>(c.width, c.layers, init, f, 1);
  else if (c.arch == "baseline" && order_one && c.arch_options.empty())
    model = std::make_unique<nn::BaselineGNN<float>>(c.width, c.layers, init, 2 * f, 2);
  else {
    nn::SpecOptions options = c.arch_options;
    // The built-in tensor_product model draws its weights from its "seed" option.
    if (c.arch == "tensor_product" && !options.count("seed"))
      options["seed"] = static_cast<int64_t>(c.seed & ((uint64_t(1) << 53) - 1));
    model = task_model(c.arch, *s.task, c.width, c.layers, options);
  }
  s.learner = std::make_unique<TaskPolicy>(std::move(model), *s.task);
  // The buffer's size, estimated before anything is allocated.
  s.capacity = c.buffer_capacity == kAggregateAll ? c.episodes * c.steps : c.buffer_capacity;
  {
    s.task->reset(c.validation_first_seed);
    const TaskObservation obs = s.task->observe();
    const double per = static_cast<double>(obs.num_agents) * (8.0 * static_cast<double>(f) + 16.0) +
                       static_cast<double>(obs.edges.size()) *
                           (8.0 + 16.0 * static_cast<double>(obs.edge_attribute_orders.dim()));
    const double bytes = per * static_cast<double>(std::max<int64_t>(s.capacity, 1));
    if (bytes > core::usable_memory_bytes())
      throw core::Error("TaskTrainer: the replay buffer of " + std::to_string(s.capacity) +
                        " transitions would need about " + core::readable_bytes(bytes) +
                        ", more than the " + core::readable_bytes(core::usable_memory_bytes()) +
                        " this machine can give; pass a buffer capacity");
  }
  nn::AdamOptions<float> options;
  options.learning_rate = c.learning_rate;
  s.adam = std::make_unique<nn::Adam<float>>(s.parameters(), options);
  const int64_t total = c.episodes * c.updates_per_episode;
  const double final_factor = c.lr_final_factor;
  s.adam->set_schedule([total, final_factor](int64_t step, double base) {
    if (total <= 1) return base;
    const double progress =
        std::clamp(static_cast<double>(step - 1) / static_cast<double>(total - 1), 0.0, 1.0);
    return base * (final_factor +
                   (1.0 - final_factor) * 0.5 * (1.0 + std::cos(std::numbers::pi * progress)));
  });
}

TaskTrainer::~TaskTrainer() = default;

void TaskTrainer::train(const std::function<void(const TaskEpisodeReport&)>& on_episode) {
  const auto start = std::chrono::steady_clock::now();
  while (state_->episodes_done < state_->config.episodes) {
    TaskEpisodeReport report = state_->run_episode();
    report.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (on_episode) on_episode(report);
  }
}

void TaskTrainer::save_model(const std::string& path) const {
  const State& s = *state_;
  nn::ModelMetadata metadata{{"task", s.task->name()},
                             {"observation", observation_mode_name(s.task->observation_mode())},
                             {"action_scale", s.task->action_scale()},
                             {"episodes", s.episodes_done},
                             {"trained_by", "task-dagger"}};
  if (s.best_episode > 0) {
    metadata["selected_episode"] = s.best_episode;
    metadata["validation_score"] = s.best_score;
    nn::ModelFile<float> best = nn::model_file_from_json<float>(s.best_model);
    nn::save_model<float>(*best.model, path, metadata);
    return;
  }
  nn::save_model<float>(*s.learner->model(), path, metadata);
}

std::string task_training_record(const TaskTrainer& trainer, double seconds) {
  const TaskTrainingConfig& c = trainer.config();
  nlohmann::ordered_json j;
  j["task"] = c.task.name;
  j["observation"] = observation_mode_name(c.task.observation);
  j["agents"] = trainer.task().num_agents();
  j["arch"] = c.arch;
  for (const auto& [k, v] : c.arch_options) {
    if (const double* x = std::get_if<double>(&v))
      j["arch_options"][k] = *x;
    else
      j["arch_options"][k] = std::get<std::string>(v);
  }
  j["layers"] = c.layers;
  j["width"] = c.width;
  j["episodes"] = c.episodes;
  j["steps"] = c.steps;
  j["beta_decay"] = c.beta_decay;
  j["beta_min"] = c.beta_min;
  j["buffer_capacity"] = c.buffer_capacity;
  j["updates_per_episode"] = c.updates_per_episode;
  j["batch_size"] = c.batch_size;
  j["learning_rate"] = c.learning_rate;
  j["lr_final_factor"] = c.lr_final_factor;
  j["grad_clip_norm"] = c.grad_clip_norm;
  j["validate_every"] = c.validate_every;
  j["validation_episodes"] = c.validation_episodes;
  j["seed"] = c.seed;
  j["seconds"] = seconds;
  for (const ValidationPoint& p : trainer.validation_curve())
    j["validation_curve"].push_back({p.episode, p.score});
  return j.dump(1) + "\n";
}

const std::vector<ValidationPoint>& TaskTrainer::validation_curve() const {
  return state_->curve;
}
int64_t TaskTrainer::episodes_done() const {
  return state_->episodes_done;
}
const TaskTrainingConfig& TaskTrainer::config() const {
  return state_->config;
}
const Task& TaskTrainer::task() const {
  return *state_->task;
}
double TaskTrainer::validation_score() const {
  return state_->score();
}

}  // namespace cvgnn::sim
