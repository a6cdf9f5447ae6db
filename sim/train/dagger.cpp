#include "cvgnn/sim/train/dagger.h"

#include <fcntl.h>
#include <unistd.h>
#include <chrono>
#include <cmath>
#include <cstring>

#include <algorithm>
#include <cerrno>
#include <deque>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>

#include "cvgnn/core/file_io.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/nn/models/paper_models.h"
#include "cvgnn/nn/optim/full_batch_optimizer.h"
#include "cvgnn/nn/optim/loss.h"
#include "cvgnn/nn/optim/optimizer.h"
#include "cvgnn/sim/env/frames.h"
#include "cvgnn/sim/env/metrics.h"
#include "cvgnn/sim/env/nominal_controller.h"
#include "cvgnn/sim/env/observation.h"
#include "cvgnn/sim/env/swarm.h"
#include "cvgnn/sim/eval/gnn_policy.h"
#include "cvgnn/sim/train/checkpoint.h"
#include "cvgnn/sim/train/training_recipe.h"

namespace cvgnn::sim {

using json = nlohmann::json;
using core::cfloat;

namespace {

// Independent streams for episode e: 0 = environment, 1 = actor choice, 2 = minibatches.
uint64_t stream_seed(uint64_t seed, int64_t episode, uint64_t stream) {
  return episode_stream_seed(seed, episode, stream);
}

// One replay-buffer entry: what the learner sees at one step and the expert's label, in single
// precision; the edge rotations and angles are rebuilt from the frame angles when batched.
struct Transition {
  SwarmState state;  // kept for checkpoints (the buffer is rebuilt from states on resume)
  std::vector<int32_t> src, dst;
  std::vector<double> thetas;
  std::vector<cdouble> units;        // [n]: exp(i theta), computed once for every minibatch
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
  t.units.reserve(state.thetas.size());
  for (double theta : state.thetas) t.units.push_back(std::polar(1.0, theta));
  t.features.reserve(obs.features.numel());
  for (int64_t k = 0; k < obs.features.numel(); ++k) t.features.push_back(cfloat(obs.features[k]));
  t.features_real.reserve(obs.features_real.numel());
  for (int64_t k = 0; k < obs.features_real.numel(); ++k)
    t.features_real.push_back(float(obs.features_real[k]));
  for (const cdouble& u : expert_local) t.label.push_back(cfloat(u / action_scale));
  return t;
}

// Appends the states of `transitions` to `bytes` in the replay log's record layout
// (checkpoint.h): positions, velocities (re, im pairs) and frame angles of n agents.
template <class It>
void append_records(It first, It last, std::string& bytes) {
  for (It it = first; it != last; ++it) {
    const SwarmState& s = it->state;
    bytes.append(reinterpret_cast<const char*>(s.positions.data()),
                 s.positions.size() * sizeof(cdouble));
    bytes.append(reinterpret_cast<const char*>(s.velocities.data()),
                 s.velocities.size() * sizeof(cdouble));
    bytes.append(reinterpret_cast<const char*>(s.thetas.data()), s.thetas.size() * sizeof(double));
  }
}

// Replay logs are compacted (rewritten with just the buffer) when they reach this many times
// the buffer's capacity.
constexpr int64_t kLogCompactionFactor = 2;

}  // namespace

struct DaggerTrainer::State {
  DaggerConfig config;
  std::unique_ptr<GnnPolicy> learner;
  std::unique_ptr<nn::Adam<float>> adam;
  NominalController expert;
  std::deque<Transition> buffer;
  int64_t episodes_done = 0;
  // Model selection (validate_every): the best validated weights so far, as a model file.
  std::string best_model;
  double best_score = 0.0;
  int64_t best_episode = 0;  // 0: none yet
  std::vector<ValidationPoint> validation_curve;
  // The replay log this trainer last wrote (checkpoint.h): in `log_dir`, buffer-<generation>.bin
  // holds the states of records [log_first, log_end) of the run, with CRC-32 log_crc.
  std::string log_dir;
  int64_t log_generation = 0, log_first = 0, log_end = 0;
  uint32_t log_crc = 0;

  explicit State(DaggerConfig c)
      : config(std::move(c)), expert(config.env, ControllerMode::kCentralized) {}

  std::vector<nn::Parameter<float>> parameters() const { return learner->model()->parameters(); }

  void push(Transition t) {
    buffer.push_back(std::move(t));
    while (static_cast<int64_t>(buffer.size()) > config.buffer_transitions()) buffer.pop_front();
  }

  // The loss of the learner on the given buffer entries, collated into one disjoint graph.
  core::Variable<float> batch_loss(const std::vector<const Transition*>& batch) const {
    int64_t nodes = 0, edges = 0;
    for (const Transition* t : batch) {
      nodes += static_cast<int64_t>(t->label.size());
      edges += static_cast<int64_t>(t->src.size());
    }
    // Sized once and written by index (push_back's capacity check kept these loops scalar).
    std::vector<int64_t> src(static_cast<size_t>(edges)), dst(static_cast<size_t>(edges));
    // A model that reads rotations only gets them from the stored exp(i theta) (same bits).
    const nn::GraphModel<float>& model = *learner->model();
    const bool units_only = model.frame_parts() == graph::Graph::FrameParts::kRotations;
    std::vector<double> thetas(units_only ? 0 : static_cast<size_t>(nodes));
    std::vector<cdouble> units(units_only ? static_cast<size_t>(nodes) : 0);
    int64_t offset = 0, at_edge = 0;
    for (const Transition* t : batch) {
      const int32_t* ts = t->src.data();
      const int32_t* td = t->dst.data();
      int64_t* bs = src.data() + at_edge;
      int64_t* bd = dst.data() + at_edge;
      const int64_t count = static_cast<int64_t>(t->src.size());
      for (int64_t k = 0; k < count; ++k) {
        bs[k] = offset + ts[k];
        bd[k] = offset + td[k];
      }
      if (units_only)
        std::copy(t->units.begin(), t->units.end(), units.begin() + offset);
      else
        std::copy(t->thetas.begin(), t->thetas.end(), thetas.begin() + offset);
      offset += static_cast<int64_t>(t->label.size());
      at_edge += count;
    }
    graph::EdgeList edge_list{std::move(src), std::move(dst)};
    const graph::Graph g =
        units_only ? graph::Graph::from_unit_orientations(nodes, std::move(edge_list), units)
                   : graph::Graph::from_orientations(nodes, std::move(edge_list), thetas,
                                                     model.frame_parts());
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

  // k distinct buffer entries (all of them if the buffer is smaller), by partial Fisher-Yates
  // on the identity permutation of the buffer's positions. The permutation is kept between
  // calls and its k swaps undone after each draw, so a draw costs O(k), not O(buffer).
  std::vector<const Transition*> sample(int64_t k, core::Generator& gen) const {
    const int64_t size = static_cast<int64_t>(buffer.size());
    while (static_cast<int64_t>(positions.size()) < size)
      positions.push_back(static_cast<int64_t>(positions.size()));
    k = std::min(k, size);
    std::vector<const Transition*> out;
    out.reserve(static_cast<size_t>(k));
    swaps.clear();
    for (int64_t i = 0; i < k; ++i) {
      const int64_t j = i + static_cast<int64_t>(gen.below(static_cast<uint64_t>(size - i)));
      std::swap(positions[i], positions[j]);
      swaps.push_back(j);
      out.push_back(&buffer[positions[i]]);
    }
    for (int64_t i = k - 1; i >= 0; --i) std::swap(positions[i], positions[swaps[i]]);
    return out;
  }
  // sample's scratch: positions[p] = p between calls (entries past the buffer's size unused).
  mutable std::vector<int64_t> positions, swaps;

  double beta(int64_t episode) const {
    return std::max(config.beta_start * std::pow(config.beta_decay, double(episode)),
                    config.beta_min);
  }

  // One DAgger episode and its updates. Returns the report (loss, cost).
  EpisodeReport run_episode() {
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
    // A diverged learner is never saved: no model or checkpoint of it is written.
    if (!std::isfinite(report.loss) || !parameters_finite(parameters()))
      throw core::Error("DAgger episode " + std::to_string(e + 1) + ": training diverged (" +
                        (std::isfinite(report.loss) ? std::string("a weight is not finite")
                                                    : "the loss is not finite") +
                        "); no model or checkpoint of it is written; try a smaller learning "
                        "rate than " +
                        std::to_string(config.learning_rate));
    ++episodes_done;
    report.validation_score = std::numeric_limits<double>::quiet_NaN();
    if (config.validate_every > 0 &&
        (episodes_done % config.validate_every == 0 || episodes_done == config.episodes)) {
      report.validation_score = validation_score(*learner, config);
      validation_curve.push_back({episodes_done, report.validation_score});
      if (best_episode == 0 || report.validation_score < best_score) {
        best_score = report.validation_score;
        best_episode = episodes_done;
        best_model = model_json();
      }
    }
    report.best_episode = best_episode;
    report.episode = episodes_done;
    report.episodes = config.episodes;
    report.buffer_size = static_cast<int64_t>(buffer.size());
    return report;
  }

  // The minibatch loss, with its gradient accumulated into the parameters.
  double gradient(const std::vector<const Transition*>& batch) const {
    core::Variable<float> loss = batch_loss(batch);
    loss.backward();
    return loss.value().item();
  }

  // Data-parallel: this process's share of the gradient, summed over the processes
  // (distributed_training.cpp).
  int parallel_rank = 0, parallel_size = 1;
  std::function<void(std::span<double>)> parallel_sum;
  double shared_gradient(const std::vector<const Transition*>& batch) const;

  double update(int64_t e) {
    core::Generator gen(stream_seed(config.seed, e, 2));
    if (config.optimizer == "adam") {
      double total = 0;
      for (int64_t k = 0; k < config.updates_per_episode; ++k) {
        adam->zero_grad();
        const auto batch = sample(config.batch_size, gen);
        const double value = parallel_sum ? shared_gradient(batch) : gradient(batch);
        // After the ranks' sum, so every rank clips the same gradient the same way.
        if (config.grad_clip_norm > 0)
          clip_gradients_by_global_norm(parameters(), config.grad_clip_norm);
        if (!std::isfinite(value))
          throw core::Error("DAgger episode " + std::to_string(e + 1) +
                            ": training diverged (the loss of update " + std::to_string(k + 1) +
                            " is not finite); no model or checkpoint of it is written; try a "
                            "smaller learning rate than " +
                            std::to_string(config.learning_rate));
        adam->step();
        total += value;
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

  std::string model_json() const { return nn::model_to_json<float>(*learner->model()); }

  int64_t records_done() const { return episodes_done * config.steps; }

  // Brings the replay log in `dir` up to the buffer: appends the records since the last save, or
  // writes a new generation holding just the buffer when there is no log yet (or it cannot be
  // continued) or the log would grow past kLogCompactionFactor * capacity records. The old
  // generation stays until checkpoint.json no longer names it.
  void save_log(const std::string& dir) {
    const int64_t end = records_done();
    const int64_t kept = static_cast<int64_t>(buffer.size());  // = min(capacity, end)
    const int64_t fresh_records = end - log_end;
    const bool continuable = log_dir == dir && fresh_records >= 0 && fresh_records <= kept &&
                             end - log_first <= kLogCompactionFactor * config.buffer_transitions();
    std::string bytes;
    if (!continuable) {
      bytes.reserve(static_cast<std::size_t>(kept) *
                    checkpoint_record_bytes(config.env.num_agents));
      append_records(buffer.begin(), buffer.end(), bytes);
      const int64_t generation =
          std::max(log_dir == dir ? log_generation : 0, newest_generation(dir)) + 1;
      core::write_file_atomically(dir + "/" + checkpoint_buffer_file(generation), bytes);
      log_dir = dir;
      log_generation = generation;
      log_first = end - kept;
      log_end = end;
      log_crc = core::crc32(bytes);
      return;
    }
    append_records(buffer.end() - fresh_records, buffer.end(), bytes);
    const std::string path = dir + "/" + checkpoint_buffer_file(log_generation);
    const auto committed = static_cast<std::uint64_t>(log_end - log_first) *
                           checkpoint_record_bytes(config.env.num_agents);
    // Bytes past the committed records (an append cut short) are dropped first.
    std::error_code ec;
    std::filesystem::resize_file(path, committed, ec);
    if (ec) throw core::Error("cannot truncate the replay log " + path + ": " + ec.message());
    append_to_file(path, bytes);
    sync_file(path);
    log_end = end;
    log_crc = core::crc32(bytes, log_crc);
  }

  // Appends `bytes` to the existing file `path`, reporting the system's reason on failure.
  static void append_to_file(const std::string& path, const std::string& bytes) {
    const int fd = ::open(path.c_str(), O_WRONLY | O_APPEND | O_CLOEXEC | O_NOFOLLOW);
    if (fd < 0)
      throw core::Error("cannot open the replay log " + path + ": " + std::strerror(errno));
    const char* data = bytes.data();
    std::size_t left = bytes.size();
    while (left > 0) {
      const ssize_t n = ::write(fd, data, left);
      if (n < 0) {
        if (errno == EINTR) continue;
        const int error = errno;
        ::close(fd);
        throw core::Error("writing the replay log " + path + " failed: " + std::strerror(error));
      }
      data += n;
      left -= static_cast<std::size_t>(n);
    }
    if (::close(fd) != 0)
      throw core::Error("closing the replay log " + path + " failed: " + std::strerror(errno));
  }

  // Whether `dir` holds a replay log with records in it (an empty one holds nothing to lose).
  static std::string replay_log_in(const std::string& dir) {
    std::error_code ec;
    for (std::filesystem::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
      const std::string name = it->path().filename().string();
      if (name.rfind("buffer", 0) != 0 || name.size() < 4 ||
          name.compare(name.size() - 4, 4, ".bin") != 0)
        continue;
      std::error_code size_error;
      const auto size = std::filesystem::file_size(it->path(), size_error);
      if (size_error || size > 0) return name;
    }
    return "";
  }

  // fsync of a file written through a stream.
  static void sync_file(const std::string& path) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    const bool ok = fd >= 0 && ::fsync(fd) == 0;
    if (fd >= 0) ::close(fd);
    if (!ok) throw core::Error("fsync of " + path + " failed: " + std::strerror(errno));
  }

  // The largest generation of a replay log in `dir` (0 if none; names of more than 9 digits,
  // which this trainer never writes, are ignored and removed as stale).
  static int64_t newest_generation(const std::string& dir) {
    int64_t newest = 0;
    for (const auto& entry : std::filesystem::directory_iterator(dir)) {
      const std::string name = entry.path().filename().string();
      if (name.rfind("buffer-", 0) != 0 || name.size() < 12 || name.size() > 20) continue;
      const std::string digits = name.substr(7, name.size() - 11);
      if (name.substr(name.size() - 4) != ".bin" ||
          digits.find_first_not_of("0123456789") != std::string::npos)
        continue;
      newest = std::max<int64_t>(newest, std::stoll(digits));
    }
    return newest;
  }

  // Removes replay logs other than `keep` (-1: all) and temporary files a killed run left.
  static void remove_stale_files(const std::string& dir, int64_t keep) {
    const std::string kept = keep >= 0 ? checkpoint_buffer_file(keep) : "";
    for (const auto& entry : std::filesystem::directory_iterator(dir)) {
      const std::string name = entry.path().filename().string();
      const bool log = (name.rfind("buffer-", 0) == 0 && name != kept) || name == "buffer.bin";
      const bool temporary =
          name.rfind(".checkpoint.json.tmp.", 0) == 0 || name.rfind(".buffer-", 0) == 0;
      std::error_code ignored;
      if ((log || temporary) && entry.is_regular_file(ignored))
        std::filesystem::remove(entry.path(), ignored);
    }
  }

  void save_checkpoint(const std::string& dir) {
    save_log(dir);
    Checkpoint cp;
    cp.episodes_done = episodes_done;
    cp.records_logged = records_done();
    cp.buffer_generation = log_generation;
    cp.buffer_first_record = log_first;
    cp.buffer_crc32 = log_crc;
    cp.model = model_json();
    cp.best_model = best_model;
    cp.best_score = best_score;
    cp.best_episode = best_episode;
    cp.validation_curve = validation_curve;
    if (adam) {
      cp.adam_steps = adam->steps_taken();
      cp.adam_state = adam->state();
    }
    core::write_file_atomically(dir + "/checkpoint.json", checkpoint_to_json(cp, config));
    remove_stale_files(dir, log_generation);
  }

  // Loads the checkpoint in `dir`; false when `if_present` and the directory holds neither
  // checkpoint.json nor a replay log. Anything else without a usable checkpoint is an error:
  // a resume never silently becomes a fresh start (which would delete the replay log).
  bool load_checkpoint(const std::string& dir, bool if_present) {
    const std::string path = dir + "/checkpoint.json";
    std::error_code ec;
    const auto link = std::filesystem::symlink_status(path, ec);
    const auto target = std::filesystem::status(path, ec);
    if (!std::filesystem::exists(target)) {
      const std::string log = replay_log_in(dir);
      if (if_present && !std::filesystem::exists(link) && log.empty()) return false;
      throw core::Error(
          "cannot resume from checkpoint directory " + dir + ": " +
          (std::filesystem::is_symlink(link) ? "checkpoint.json is a dangling symbolic link"
                                             : std::string("it has no checkpoint.json")) +
          (log.empty() ? "" : " (but a replay log, " + log + ")") +
          "; the checkpoint was removed or damaged; train without --resume (or in another "
          "directory) to start again");
    }
    ValidatedCheckpoint valid = validate_checkpoint_json(core::read_file(path), config, path);
    const Checkpoint& cp = valid.checkpoint;

    // The replay log: the records the checkpoint names, with their checksum, every value finite.
    const std::string log = dir + "/" + checkpoint_buffer_file(cp.buffer_generation);
    const int64_t n = config.env.num_agents;
    const std::size_t record = checkpoint_record_bytes(n);
    const int64_t records = cp.records_logged - cp.buffer_first_record;
    const auto bytes = static_cast<std::uint64_t>(records) * record;
    if (!std::filesystem::is_regular_file(std::filesystem::symlink_status(log, ec)))
      throw core::Error(log + ": the replay log checkpoint.json names is missing");
    const std::uint64_t size = std::filesystem::file_size(log, ec);
    if (ec || size < bytes)
      throw core::Error(log + ": the replay log is shorter (" + std::to_string(size) +
                        " bytes) than checkpoint.json says (" + std::to_string(records) +
                        " records of " + std::to_string(record) + " bytes)");
    const uint32_t crc = core::crc32_of_file(log, bytes);
    if (crc != cp.buffer_crc32)
      throw core::Error(log + ": checksum mismatch (checkpoint.json records " +
                        core::crc32_hex(cp.buffer_crc32) + ", the file has " +
                        core::crc32_hex(crc) + "): the replay log was changed or damaged");

    learner = std::make_unique<GnnPolicy>(std::move(valid.model), config.action_scale);
    make_optimizer();
    if (adam) adam->load_state(cp.adam_state, cp.adam_steps);
    episodes_done = cp.episodes_done;
    best_model = cp.best_model;
    best_score = cp.best_score;
    best_episode = cp.best_episode;
    validation_curve = cp.validation_curve;
    // Records past the checkpoint (of episodes after it, cut short by a kill) are dropped and
    // redone. The replay buffer is rebuilt from the last min(capacity, records) of them.
    std::filesystem::resize_file(log, bytes);
    std::ifstream in(log, std::ios::binary);
    const int64_t first = std::max<int64_t>(0, records - config.buffer_transitions());
    in.seekg(static_cast<std::streamoff>(first * static_cast<int64_t>(record)));
    buffer.clear();
    for (int64_t r = first; r < records; ++r) {
      SwarmState s;
      s.positions.resize(n);
      s.velocities.resize(n);
      s.thetas.resize(n);
      in.read(reinterpret_cast<char*>(s.positions.data()), n * sizeof(cdouble));
      in.read(reinterpret_cast<char*>(s.velocities.data()), n * sizeof(cdouble));
      in.read(reinterpret_cast<char*>(s.thetas.data()), n * sizeof(double));
      if (!in) throw core::Error(log + ": cannot read record " + std::to_string(r));
      auto finite = [](double x) { return std::isfinite(x); };
      auto finite_c = [](cdouble z) { return std::isfinite(z.real()) && std::isfinite(z.imag()); };
      if (!std::all_of(s.positions.begin(), s.positions.end(), finite_c) ||
          !std::all_of(s.velocities.begin(), s.velocities.end(), finite_c) ||
          !std::all_of(s.thetas.begin(), s.thetas.end(), finite))
        throw core::Error(log + ": record " + std::to_string(r) + " holds a non-finite value");
      const Observation obs = observe(s, config.env, 0);
      push(make_transition(s, obs, expert.compute(s, &obs.edges).local, config.action_scale));
    }
    log_dir = dir;
    log_generation = cp.buffer_generation;
    log_first = cp.buffer_first_record;
    log_end = cp.records_logged;
    log_crc = cp.buffer_crc32;
    remove_stale_files(dir, log_generation);
    return true;
  }

  // Runs up to `count` more episodes (never past config.episodes), checkpointing to `dir` (if
  // given) every checkpoint_every episodes and, if asked, after the last one.
  void run_episodes(int64_t count, const std::string& dir, bool checkpoint_at_end,
                    const std::function<void(const EpisodeReport&)>& on_episode) {
    const auto start = std::chrono::steady_clock::now();
    for (int64_t k = 0; k < count && episodes_done < config.episodes; ++k) {
      EpisodeReport report = run_episode();
      report.seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      const bool last = episodes_done == config.episodes;
      if (!dir.empty() &&
          (episodes_done % config.checkpoint_every == 0 || (last && checkpoint_at_end))) {
        save_checkpoint(dir);
      }
      if (on_episode) on_episode(report);
    }
  }

  void make_optimizer() {
    if (config.optimizer == "adam") {
      nn::AdamOptions<float> options;
      options.learning_rate = config.learning_rate;
      adam = std::make_unique<nn::Adam<float>>(parameters(), options);
      // A function of the step count alone, which the checkpoint keeps: resume stays exact.
      if (config.lr_schedule != "constant")
        adam->set_schedule([c = config](int64_t step, double base) {
          return scheduled_learning_rate(c, step, base);
        });
    } else {
      adam.reset();
    }
  }
};

// Rank r of K takes the minibatch entries [B*r/K, B*(r+1)/K). Its mean loss over those entries'
// agents, weighted by their share of the minibatch's agents, sums over the ranks to the loss of
// the whole minibatch, and so do the gradients. The vector summed is every gradient component,
// then one "has a gradient" count per parameter (a parameter no rank reached keeps none, as in
// one process), then the loss.
double DaggerTrainer::State::shared_gradient(const std::vector<const Transition*>& batch) const {
  const auto params = parameters();
  const int64_t size = nn::real_size(params);
  const auto count = static_cast<int64_t>(parameters().size());
  std::vector<double> flat(static_cast<std::size_t>(size + count + 1), 0.0);
  const auto b = static_cast<int64_t>(batch.size());
  const int64_t first = b * parallel_rank / parallel_size,
                last = b * (parallel_rank + 1) / parallel_size;
  if (last > first) {
    const std::vector<const Transition*> share(batch.begin() + first, batch.begin() + last);
    int64_t share_agents = 0, all_agents = 0;
    for (const Transition* t : share) share_agents += static_cast<int64_t>(t->label.size());
    for (const Transition* t : batch) all_agents += static_cast<int64_t>(t->label.size());
    const double weight = double(share_agents) / double(all_agents);
    const double loss = gradient(share);
    nn::gather_grads(params, flat.data());
    for (int64_t k = 0; k < size; ++k) flat[k] *= weight;
    for (int64_t p = 0; p < count; ++p)
      flat[size + p] =
          std::visit([](const auto& v) { return v.has_grad() ? 1.0 : 0.0; }, params[p]);
    flat[size + count] = loss * weight;
  }
  parallel_sum(flat);
  const double* g = flat.data();
  for (int64_t p = 0; p < count; ++p)
    std::visit(
        [&](auto v) {
          using T = typename std::decay_t<decltype(v.value())>::value_type;
          core::Tensor<T> grad(v.shape());
          auto* real = reinterpret_cast<float*>(grad.data());
          const int64_t n = v.numel() * (core::is_complex_v<T> ? 2 : 1);
          for (int64_t k = 0; k < n; ++k) real[k] = static_cast<float>(g[k]);
          g += n;
          v.zero_grad();
          if (flat[size + p] > 0) v.node()->accumulate_grad(std::move(grad));
        },
        params[p]);
  return flat[size + count];
}

DaggerTrainer::DaggerTrainer(DaggerConfig config) {
  config.validate();
  state_ = std::make_unique<State>(std::move(config));
  const DaggerConfig& c = state_->config;
  core::Generator init(stream_seed(c.seed, -1, 3));
  nn::AnyModel<float> model;
  if (c.arch == "invariant")
    model = std::make_unique<nn::InvariantGNN<float>>(c.width, c.layers, init);
  else if (c.arch == "baseline")
    model = std::make_unique<nn::BaselineGNN<float>>(c.width, c.layers, init);
  else
    model = swarm_model(c.arch, c.width, c.layers, c.arch_options);
  state_->learner = std::make_unique<GnnPolicy>(std::move(model), c.action_scale);
  state_->make_optimizer();
}

DaggerTrainer::~DaggerTrainer() = default;

void DaggerTrainer::train(const std::string& checkpoint_dir, bool resume,
                          const std::function<void(const EpisodeReport&)>& on_episode) {
  train(checkpoint_dir, resume ? Resume::kRequired : Resume::kNo, on_episode);
}

void DaggerTrainer::train(const std::string& checkpoint_dir, Resume resume,
                          const std::function<void(const EpisodeReport&)>& on_episode,
                          const core::FileLock* held_lock) {
  State& s = *state_;
  std::optional<core::FileLock> lock;  // held for the whole run: one trainer per directory
  if (!checkpoint_dir.empty()) {
    if (held_lock) {
      if (held_lock->path() != checkpoint_dir + "/.lock")
        throw core::Error("DaggerTrainer::train: the lock given (" + held_lock->path() +
                          ") is not the one of " + checkpoint_dir);
    } else {
      lock.emplace(core::FileLock::directory(checkpoint_dir));
    }
    if (resume == Resume::kNo || !s.load_checkpoint(checkpoint_dir, resume == Resume::kIfPresent)) {
      std::filesystem::remove(checkpoint_dir + "/checkpoint.json");
      State::remove_stale_files(checkpoint_dir, -1);
      s.log_dir.clear();
      // At once, so that a run killed before its first interval leaves a checkpoint to resume
      // rather than a directory that a resume would have to guess about.
      s.save_checkpoint(checkpoint_dir);
    }
  } else if (held_lock) {
    throw core::Error("DaggerTrainer::train: a lock was given without a checkpoint directory");
  }
  s.run_episodes(s.config.episodes, checkpoint_dir, /*checkpoint_at_end=*/true, on_episode);
}

void DaggerTrainer::train_episodes(int64_t episodes, const std::string& checkpoint_dir) {
  std::optional<core::FileLock> lock;
  if (!checkpoint_dir.empty()) lock.emplace(core::FileLock::directory(checkpoint_dir));
  state_->run_episodes(episodes, checkpoint_dir, /*checkpoint_at_end=*/false, {});
}

void DaggerTrainer::set_data_parallel(int rank, int size,
                                      std::function<void(std::span<double>)> sum) {
  if (size < 1 || rank < 0 || rank >= size || !sum)
    throw core::Error("DaggerTrainer::set_data_parallel: rank " + std::to_string(rank) + " of " +
                      std::to_string(size) + (sum ? "" : " without a sum"));
  if (state_->config.optimizer != "adam")
    throw core::Error("data-parallel training needs the adam optimizer, not " +
                      state_->config.optimizer);
  state_->parallel_rank = rank;
  state_->parallel_size = size;
  state_->parallel_sum = std::move(sum);
}

int64_t DaggerTrainer::episodes_done() const {
  return state_->episodes_done;
}
const std::vector<ValidationPoint>& DaggerTrainer::validation_curve() const {
  return state_->validation_curve;
}
const DaggerConfig& DaggerTrainer::config() const {
  return state_->config;
}

void DaggerTrainer::save_model(const std::string& path) const {
  const nn::ModelMetadata meta{{"action_scale", state_->config.action_scale},
                               {"episodes", double(state_->episodes_done)},
                               {"seed", std::to_string(state_->config.seed)}};
  if (!parameters_finite(state_->parameters()))
    throw core::Error("refusing to save a model with a non-finite weight to " + path);
  if (state_->config.validate_every > 0 && state_->best_episode > 0) {
    nn::ModelMetadata selected = meta;
    selected["selected_episode"] = double(state_->best_episode);
    selected["validation_score"] = state_->best_score;
    const nn::ModelFile<float> best = nn::model_file_from_json<float>(state_->best_model);
    nn::save_model(*best.model, path, selected);
    return;
  }
  nn::save_model(*state_->learner->model(), path, meta);
}

std::vector<double> DaggerTrainer::flat_parameters() const {
  const auto params = state_->parameters();
  std::vector<double> flat(nn::real_size(params));
  nn::gather_values(params, flat.data());
  return flat;
}

}  // namespace cvgnn::sim
