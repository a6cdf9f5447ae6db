#include "cvgnn/sim/dagger.h"

#include <chrono>
#include <cmath>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cvgnn/core/ops.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/nn/full_batch_optimizer.h"
#include "cvgnn/nn/loss.h"
#include "cvgnn/nn/optimizer.h"
#include "cvgnn/sim/frames.h"
#include "cvgnn/sim/gnn_policy.h"
#include "cvgnn/sim/metrics.h"
#include "cvgnn/sim/nominal_controller.h"
#include "cvgnn/sim/observation.h"
#include "cvgnn/sim/swarm.h"

namespace cvgnn::sim {

using json = nlohmann::json;
using core::cfloat;

namespace {

uint64_t splitmix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}
// Independent streams for episode e: 0 = environment, 1 = actor choice, 2 = minibatches.
uint64_t stream_seed(uint64_t seed, int64_t episode, uint64_t stream) {
  return splitmix64(splitmix64(splitmix64(seed) + static_cast<uint64_t>(episode)) + stream);
}

// One replay-buffer entry: what the learner sees at one step and the expert's label, in single
// precision; the edge rotations and angles are rebuilt from the frame angles when batched.
struct Transition {
  SwarmState state;  // kept for checkpoints (the buffer is rebuilt from states on resume)
  std::vector<int32_t> src, dst;
  std::vector<double> thetas;
  std::vector<cfloat> features;      // [n, 3]
  std::vector<float> features_real;  // [n, 6]
  std::vector<cfloat> label;         // [n]: expert action in the agent's frame / action_scale
};

Transition make_transition(const SwarmState& state, const Observation& obs,
                           const std::vector<cdouble>& expert_local, double action_scale) {
  Transition t;
  t.state = state;
  t.src.assign(obs.edges.src.begin(), obs.edges.src.end());
  t.dst.assign(obs.edges.dst.begin(), obs.edges.dst.end());
  t.thetas = state.thetas;
  t.features.reserve(obs.features.numel());
  for (int64_t k = 0; k < obs.features.numel(); ++k) t.features.push_back(cfloat(obs.features[k]));
  t.features_real.reserve(obs.features_real.numel());
  for (int64_t k = 0; k < obs.features_real.numel(); ++k)
    t.features_real.push_back(float(obs.features_real[k]));
  for (const cdouble& u : expert_local) t.label.push_back(cfloat(u / action_scale));
  return t;
}

// Record layout of buffer.bin: positions, velocities (re, im pairs) and thetas of n agents.
std::size_t record_bytes(int64_t n) {
  return static_cast<std::size_t>(5 * n) * sizeof(double);
}

void append_states(const std::string& path, const std::vector<SwarmState>& states) {
  std::ofstream out(path, std::ios::binary | std::ios::app);
  if (!out) throw core::Error("cannot open " + path + " for appending");
  for (const SwarmState& s : states) {
    out.write(reinterpret_cast<const char*>(s.positions.data()),
              s.positions.size() * sizeof(cdouble));
    out.write(reinterpret_cast<const char*>(s.velocities.data()),
              s.velocities.size() * sizeof(cdouble));
    out.write(reinterpret_cast<const char*>(s.thetas.data()), s.thetas.size() * sizeof(double));
  }
  out.flush();
  if (!out) throw core::Error("writing " + path + " failed");
}

std::string fingerprint(const DaggerConfig& c) {
  json j{{"arch", c.arch},
         {"layers", c.layers},
         {"width", c.width},
         {"episodes", c.episodes},
         {"steps", c.steps},
         {"beta", {c.beta_start, c.beta_decay, c.beta_min}},
         {"buffer", c.buffer_capacity},
         {"updates", c.updates_per_episode},
         {"batch", c.batch_size},
         {"lr", c.learning_rate},
         {"scale", c.action_scale},
         {"optimizer", c.optimizer},
         {"seed", c.seed},
         {"env",
          {c.env.num_agents, c.env.dt, c.env.comm_radius, c.env.interaction_distance, c.env.vmax,
           c.env.u_max, c.env.sigma_frame, c.env.distance_floor}}};
  return j.dump();
}

}  // namespace

void DaggerConfig::validate() const {
  env.validate();
  auto need = [](bool ok, const std::string& what) {
    if (!ok) throw core::Error("DaggerConfig: " + what);
  };
  need(arch == "invariant" || arch == "baseline",
       "arch must be \"invariant\" or \"baseline\", got \"" + arch + "\"");
  need(layers >= 1 && layers <= 64, "layers must be in [1, 64]");
  need(width >= 1 && width <= 4096, "width must be in [1, 4096]");
  need(episodes >= 0, "episodes must be >= 0");
  need(steps >= 1, "steps must be >= 1");
  need(beta_start >= 0 && beta_start <= 1 && beta_min >= 0 && beta_min <= 1 && beta_decay > 0 &&
           beta_decay <= 1,
       "beta_start, beta_min in [0, 1] and beta_decay in (0, 1] required");
  need(buffer_capacity >= 1, "buffer_capacity must be >= 1");
  need(updates_per_episode >= 0, "updates_per_episode must be >= 0");
  need(batch_size >= 1, "batch_size must be >= 1");
  need(learning_rate > 0 && std::isfinite(learning_rate), "learning_rate must be positive");
  need(action_scale > 0 && std::isfinite(action_scale), "action_scale must be positive");
  need(optimizer == "adam" || optimizer.rfind("nlopt:", 0) == 0,
       "optimizer must be \"adam\" or \"nlopt:<ALGORITHM>\", got \"" + optimizer + "\"");
  need(checkpoint_every >= 1, "checkpoint_every must be >= 1");
}

struct DaggerTrainer::State {
  DaggerConfig config;
  std::unique_ptr<GnnPolicy> learner;
  std::unique_ptr<nn::Adam<float>> adam;
  NominalController expert;
  std::deque<Transition> buffer;
  int64_t episodes_done = 0;
  int64_t records_logged = 0;       // states appended to buffer.bin
  std::vector<SwarmState> pending;  // states of episodes since the last checkpoint

  explicit State(DaggerConfig c)
      : config(std::move(c)), expert(config.env, ControllerMode::kCentralized) {}

  std::vector<nn::Parameter<float>> parameters() const {
    return learner->model()->parameters();
  }

  void push(Transition t) {
    buffer.push_back(std::move(t));
    while (static_cast<int64_t>(buffer.size()) > config.buffer_capacity) buffer.pop_front();
  }

  // The loss of the learner on the given buffer entries, collated into one disjoint graph.
  core::Variable<float> batch_loss(const std::vector<const Transition*>& batch) const {
    int64_t nodes = 0, edges = 0;
    for (const Transition* t : batch) {
      nodes += static_cast<int64_t>(t->label.size());
      edges += static_cast<int64_t>(t->src.size());
    }
    std::vector<int64_t> src, dst;
    std::vector<double> thetas;
    src.reserve(edges);
    dst.reserve(edges);
    thetas.reserve(nodes);
    int64_t offset = 0;
    for (const Transition* t : batch) {
      for (std::size_t k = 0; k < t->src.size(); ++k) {
        src.push_back(offset + t->src[k]);
        dst.push_back(offset + t->dst[k]);
      }
      thetas.insert(thetas.end(), t->thetas.begin(), t->thetas.end());
      offset += static_cast<int64_t>(t->label.size());
    }
    const graph::Graph g = graph::Graph::from_orientations(
        nodes, graph::EdgeList{std::move(src), std::move(dst)}, thetas);
    const nn::GraphModel<float>& model = *learner->model();
    if (model.complex_features()) {
      core::Tensor<cfloat> x(core::Shape{nodes, 3}), y(core::Shape{nodes, 1});
      int64_t at = 0, row = 0;
      for (const Transition* t : batch) {
        std::copy(t->features.begin(), t->features.end(), x.data() + at);
        std::copy(t->label.begin(), t->label.end(), y.data() + row);
        at += static_cast<int64_t>(t->features.size());
        row += static_cast<int64_t>(t->label.size());
      }
      return nn::mean_squared_modulus(model.forward(core::Variable<cfloat>(std::move(x)), g),
                                      core::Variable<cfloat>(std::move(y)));
    }
    core::Tensor<float> x(core::Shape{nodes, 6}), y(core::Shape{nodes, 2});
    int64_t at = 0, row = 0;
    for (const Transition* t : batch) {
      std::copy(t->features_real.begin(), t->features_real.end(), x.data() + at);
      for (const cfloat& u : t->label) {
        y[row++] = u.real();
        y[row++] = u.imag();
      }
      at += static_cast<int64_t>(t->features_real.size());
    }
    return nn::mean_squared_norm(model.forward(core::Variable<float>(std::move(x)), g),
                                 core::Variable<float>(std::move(y)));
  }

  // k distinct buffer entries (all of them if the buffer is smaller), by partial Fisher-Yates.
  std::vector<const Transition*> sample(int64_t k, core::Generator& gen) const {
    const int64_t size = static_cast<int64_t>(buffer.size());
    std::vector<int64_t> index(size);
    for (int64_t i = 0; i < size; ++i) index[i] = i;
    k = std::min(k, size);
    std::vector<const Transition*> out;
    for (int64_t i = 0; i < k; ++i) {
      const int64_t j = i + static_cast<int64_t>(gen.below(static_cast<uint64_t>(size - i)));
      std::swap(index[i], index[j]);
      out.push_back(&buffer[index[i]]);
    }
    return out;
  }

  double beta(int64_t episode) const {
    return std::max(config.beta_start * std::pow(config.beta_decay, double(episode)),
                    config.beta_min);
  }

  // One DAgger episode and its updates. Returns the report (loss, cost).
  EpisodeReport run_episode(std::vector<SwarmState>* new_states) {
    const int64_t e = episodes_done;
    const double b = beta(e);
    Swarm swarm(config.env);
    swarm.reset(stream_seed(config.seed, e, 0));
    core::Generator coin(stream_seed(config.seed, e, 1));
    std::vector<double> variance;
    for (int64_t t = 0; t < config.steps; ++t) {
      const SwarmState& s = swarm.state();
      const Observation obs = observe(s, config.env, t);
      const NominalActions label = expert.compute(s, &obs.edges);
      push(make_transition(s, obs, label.local, config.action_scale));
      if (new_states) new_states->push_back(s);
      std::vector<cdouble> u;
      if (coin.uniform() < b) {
        u = label.global;
      } else {
        u = to_global_frame(learner->act(obs), s.thetas);
        for (std::size_t i = 0; i < u.size(); ++i) {
          if (!std::isfinite(u[i].real()) || !std::isfinite(u[i].imag()))
            throw core::Error("DAgger episode " + std::to_string(e + 1) +
                              ": learner action of agent " + std::to_string(i) + " at step " +
                              std::to_string(t) + " is not finite");
          u[i] = clip_norm(u[i], config.env.u_max);
        }
      }
      swarm.step(u);
      variance.push_back(velocity_variance(swarm.state().velocities));
    }
    EpisodeReport report;
    report.beta = b;
    report.episode_cost = episode_cost(variance);
    report.loss = update(e);
    ++episodes_done;
    report.episode = episodes_done;
    report.episodes = config.episodes;
    report.buffer_size = static_cast<int64_t>(buffer.size());
    return report;
  }

  double update(int64_t e) {
    core::Generator gen(stream_seed(config.seed, e, 2));
    if (config.optimizer == "adam") {
      double total = 0;
      for (int64_t k = 0; k < config.updates_per_episode; ++k) {
        adam->zero_grad();
        core::Variable<float> loss = batch_loss(sample(config.batch_size, gen));
        loss.backward();
        adam->step();
        total += loss.value().item();
      }
      return config.updates_per_episode ? total / double(config.updates_per_episode) : 0.0;
    }
    if (config.updates_per_episode == 0) return 0.0;
    nn::FullBatchOptions options;
    options.algorithm = config.optimizer.substr(6);
    options.max_evaluations = static_cast<int>(config.updates_per_episode);
    options.relative_tolerance = 1e-8;
    const auto batch =
        sample(std::max<int64_t>(1, config.updates_per_episode * config.batch_size / 10), gen);
    nn::FullBatchOptimizer<float> opt(parameters(), options);
    return opt.minimize([&] { return batch_loss(batch); }).loss;
  }

  // ---- checkpoints ---------------------------------------------------------------------------

  std::string model_json() const {
    return nn::model_to_json<float>(*learner->model());
  }

  void save_checkpoint(const std::string& dir, const std::vector<SwarmState>& new_states) {
    std::filesystem::create_directories(dir);
    const std::string log = dir + "/buffer.bin";
    if (records_logged == 0) std::filesystem::remove(log);
    append_states(log, new_states);
    records_logged += static_cast<int64_t>(new_states.size());
    json state;
    state["fingerprint"] = fingerprint(config);
    state["episodes_done"] = episodes_done;
    state["records_logged"] = records_logged;
    state["model"] = model_json();
    if (adam) {
      state["adam_steps"] = adam->steps_taken();
      state["adam_state"] = adam->state();
    }
    nn::write_file_atomically(dir + "/checkpoint.json", state.dump());
  }

  bool load_checkpoint(const std::string& dir) {
    const std::string path = dir + "/checkpoint.json";
    if (!std::filesystem::exists(path)) return false;
    json state;
    try {
      state = json::parse(nn::read_file(path));
    } catch (const json::exception& e) {
      throw core::Error(path + ": unreadable checkpoint (" + e.what() + ")");
    }
    if (state.value("fingerprint", std::string()) != fingerprint(config))
      throw core::Error(path +
                        ": the checkpoint belongs to a different training configuration; "
                        "use another --checkpoint directory or drop --resume");
    nn::ModelFile<float> file =
        nn::model_file_from_json<float>(state.at("model").get<std::string>());
    learner = std::make_unique<GnnPolicy>(std::move(file.model), config.action_scale);
    make_optimizer();
    if (adam)
      adam->load_state(state.at("adam_state").get<std::vector<std::vector<float>>>(),
                       state.at("adam_steps").get<int64_t>());
    episodes_done = state.at("episodes_done").get<int64_t>();
    records_logged = state.at("records_logged").get<int64_t>();
    pending.clear();
    // Rebuild the replay buffer from the last buffer_capacity logged states (the log may hold
    // states of episodes after the checkpoint: they are cut off and redone).
    const std::string log = dir + "/buffer.bin";
    const int64_t n = config.env.num_agents;
    const std::size_t bytes = record_bytes(n);
    if (!std::filesystem::exists(log) || std::filesystem::file_size(log) < bytes * records_logged)
      throw core::Error(log + ": replay log is shorter than the checkpoint says");
    std::filesystem::resize_file(log, bytes * records_logged);
    std::ifstream in(log, std::ios::binary);
    const int64_t first = std::max<int64_t>(0, records_logged - config.buffer_capacity);
    in.seekg(static_cast<std::streamoff>(first * bytes));
    buffer.clear();
    for (int64_t r = first; r < records_logged; ++r) {
      SwarmState s;
      s.positions.resize(n);
      s.velocities.resize(n);
      s.thetas.resize(n);
      in.read(reinterpret_cast<char*>(s.positions.data()), n * sizeof(cdouble));
      in.read(reinterpret_cast<char*>(s.velocities.data()), n * sizeof(cdouble));
      in.read(reinterpret_cast<char*>(s.thetas.data()), n * sizeof(double));
      if (!in) throw core::Error(log + ": truncated record " + std::to_string(r));
      const Observation obs = observe(s, config.env, 0);
      push(make_transition(s, obs, expert.compute(s, &obs.edges).local, config.action_scale));
    }
    return true;
  }

  // Runs up to `count` more episodes (never past config.episodes), checkpointing to `dir` (if
  // given) every checkpoint_every episodes and, if asked, after the last one. States logged
  // since the last checkpoint wait in `pending`.
  void run_episodes(int64_t count, const std::string& dir, bool checkpoint_at_end,
                    const std::function<void(const EpisodeReport&)>& on_episode) {
    const auto start = std::chrono::steady_clock::now();
    for (int64_t k = 0; k < count && episodes_done < config.episodes; ++k) {
      EpisodeReport report = run_episode(dir.empty() ? nullptr : &pending);
      report.seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      const bool last = episodes_done == config.episodes;
      if (!dir.empty() &&
          (episodes_done % config.checkpoint_every == 0 || (last && checkpoint_at_end))) {
        save_checkpoint(dir, pending);
        pending.clear();
      }
      if (on_episode) on_episode(report);
    }
  }

  void make_optimizer() {
    if (config.optimizer == "adam") {
      nn::AdamOptions<float> options;
      options.learning_rate = config.learning_rate;
      adam = std::make_unique<nn::Adam<float>>(parameters(), options);
    } else {
      adam.reset();
    }
  }
};

DaggerTrainer::DaggerTrainer(DaggerConfig config) {
  config.validate();
  state_ = std::make_unique<State>(std::move(config));
  const DaggerConfig& c = state_->config;
  core::Generator init(stream_seed(c.seed, -1, 3));
  nn::AnyModel<float> model;
  if (c.arch == "invariant")
    model = std::make_unique<nn::InvariantGNN<float>>(c.width, c.layers, init);
  else
    model = std::make_unique<nn::BaselineGNN<float>>(c.width, c.layers, init);
  state_->learner = std::make_unique<GnnPolicy>(std::move(model), c.action_scale);
  state_->make_optimizer();
}

DaggerTrainer::~DaggerTrainer() = default;

void DaggerTrainer::train(const std::string& checkpoint_dir, bool resume,
                          const std::function<void(const EpisodeReport&)>& on_episode) {
  State& s = *state_;
  if (!checkpoint_dir.empty() && resume) s.load_checkpoint(checkpoint_dir);
  if (!checkpoint_dir.empty() && !resume) {
    std::filesystem::remove(checkpoint_dir + "/checkpoint.json");
    s.records_logged = 0;
    s.pending.clear();
  }
  s.run_episodes(s.config.episodes, checkpoint_dir, /*checkpoint_at_end=*/true, on_episode);
}

void DaggerTrainer::train_episodes(int64_t episodes, const std::string& checkpoint_dir) {
  state_->run_episodes(episodes, checkpoint_dir, /*checkpoint_at_end=*/false, {});
}

int64_t DaggerTrainer::episodes_done() const {
  return state_->episodes_done;
}
const DaggerConfig& DaggerTrainer::config() const {
  return state_->config;
}

void DaggerTrainer::save_model(const std::string& path) const {
  const nn::ModelMetadata meta{{"action_scale", state_->config.action_scale},
                               {"episodes", double(state_->episodes_done)},
                               {"seed", std::to_string(state_->config.seed)}};
  nn::save_model(*state_->learner->model(), path, meta);
}

std::vector<double> DaggerTrainer::flat_parameters() const {
  const auto params = state_->parameters();
  std::vector<double> flat(nn::real_size(params));
  nn::gather_values(params, flat.data());
  return flat;
}

}  // namespace cvgnn::sim
