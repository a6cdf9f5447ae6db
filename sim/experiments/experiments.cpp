#include "cvgnn/sim/experiments/experiments.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <limits>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cvgnn/core/thread_pool.h"
#include "cvgnn/nn/io/model_file.h"
#include "cvgnn/sim/eval/feasibility_bounds.h"
#include "cvgnn/sim/eval/gnn_policy.h"
#include "cvgnn/sim/eval/rollout_html.h"
#include "cvgnn/sim/experiments/seed_summary.h"
#include "cvgnn/sim/experiments/sweep_job_source.h"
#include "cvgnn/sim/limits.h"
#include "cvgnn/sim/train/training_recipe.h"

namespace cvgnn::sim {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
std::string format_duration(double s) {
  std::ostringstream os;
  const int64_t total = static_cast<int64_t>(s + 0.5);
  if (total >= 3600) os << total / 3600 << "h";
  if (total >= 60)
    os << std::setw(total >= 3600 ? 2 : 1) << std::setfill('0') << (total / 60) % 60 << "m";
  os << std::setw(total >= 60 ? 2 : 1) << std::setfill('0') << total % 60 << "s";
  return os.str();
}
std::mutex g_stderr_mutex;
}  // namespace

Progress::Progress(std::string label, double plain_every)
    : label_(std::move(label)),
      plain_every_(plain_every),
      tty_(isatty(STDERR_FILENO) == 1),
      start_(now_seconds()),
      last_(-1e300) {}

void Progress::update(int64_t done, int64_t total, const std::string& detail) {
  const double t = now_seconds();
  const double elapsed = t - start_;
  const double eta = done > 0 ? elapsed * double(total - done) / double(done) : 0.0;
  std::lock_guard<std::mutex> lock(g_stderr_mutex);
  if (tty_) {
    const int width = 24;
    const int filled = total > 0 ? static_cast<int>(width * done / total) : width;
    std::fprintf(stderr, "\r%s [%s%s] %lld/%lld %s ETA %s   ", label_.c_str(),
                 std::string(filled, '#').c_str(), std::string(width - filled, '.').c_str(),
                 static_cast<long long>(done), static_cast<long long>(total), detail.c_str(),
                 format_duration(eta).c_str());
    std::fflush(stderr);
  } else if (t - last_ >= plain_every_ || done == total) {
    std::fprintf(stderr, "%s %lld/%lld %s elapsed %s ETA %s\n", label_.c_str(),
                 static_cast<long long>(done), static_cast<long long>(total), detail.c_str(),
                 format_duration(elapsed).c_str(), format_duration(eta).c_str());
    last_ = t;
  }
}

void Progress::finish() {
  std::lock_guard<std::mutex> lock(g_stderr_mutex);
  if (tty_) std::fprintf(stderr, "\n");
}

namespace {

// Doubles as JSON numbers; +-inf and NaN (u_max = +inf disables the clip) as strings, since JSON
// numbers cannot hold them.
json number(double x) {
  if (std::isfinite(x)) return x;
  return std::isnan(x) ? "nan" : (x > 0 ? "inf" : "-inf");
}

json config_json(const DaggerConfig& c) {
  const SwarmConfig& e = c.env;
  json j = {{"arch", c.arch},
            {"layers", c.layers},
            {"width", c.width},
            {"episodes", c.episodes},
            {"steps", c.steps},
            {"beta_start", number(c.beta_start)},
            {"beta_decay", number(c.beta_decay)},
            {"beta_min", number(c.beta_min)},
            {"buffer_capacity", c.buffer_capacity},
            {"updates_per_episode", c.updates_per_episode},
            {"batch_size", c.batch_size},
            {"learning_rate", number(c.learning_rate)},
            {"action_scale", number(c.action_scale)},
            {"optimizer", c.optimizer},
            {"seed", c.seed},
            {"checkpoint_every", c.checkpoint_every},
            {"env",
             {{"num_agents", e.num_agents},
              {"dt", number(e.dt)},
              {"comm_radius", number(e.comm_radius)},
              {"interaction_distance", number(e.interaction_distance)},
              {"vmax", number(e.vmax)},
              {"u_max", number(e.u_max)},
              {"sigma_frame", number(e.sigma_frame)},
              {"distance_floor", number(e.distance_floor)},
              {"reset_disk_radius", number(e.reset_disk_radius)},
              {"reset_degree_radius", number(e.reset_degree_radius)},
              {"reset_min_degree", e.reset_min_degree},
              {"reset_min_distance", number(e.reset_min_distance)},
              {"reset", reset_rejection_name(e.reset_rejection)},
              {"max_reset_attempts", e.max_reset_attempts}}}};
  if (!c.arch_options.empty()) j["arch_options"] = spec_options_text(c.arch_options);
  // The recipe's fields only when one is on: records of runs without it stay as they were, so
  // their models are still reused.
  if (recipe_active(c))
    j["recipe"] = {{"lr_schedule", c.lr_schedule},
                   {"lr_final_factor", number(c.lr_final_factor)},
                   {"grad_clip_norm", number(c.grad_clip_norm)},
                   {"validate_every", c.validate_every},
                   {"validation_episodes", c.validation_episodes},
                   {"validation_first_seed", c.validation_first_seed}};
  if (recipe_active(c) && c.selection_metric != "cost")
    j["recipe"]["selection_metric"] = c.selection_metric;
  return j;
}

constexpr const char* kRecordFormat = "cvgnn-training-record";

// Whether two JSON values are equal as values of the same kind: integers as integers (signed
// or unsigned alike, never through a double), a float never equal to an integer. nlohmann's
// == compares numbers through double, so 2^53 + 1 would equal 9007199254740992.0.
bool same_value(const json& a, const json& b) {
  if (a.is_number_integer() || b.is_number_integer()) {
    if (!a.is_number_integer() || !b.is_number_integer()) return false;
    const bool a_negative = !a.is_number_unsigned() && a.get<int64_t>() < 0;
    const bool b_negative = !b.is_number_unsigned() && b.get<int64_t>() < 0;
    if (a_negative != b_negative) return false;
    return a_negative ? a.get<int64_t>() == b.get<int64_t>()
                      : a.get<uint64_t>() == b.get<uint64_t>();
  }
  if (a.type() != b.type()) return false;
  if (a.is_array()) {
    if (a.size() != b.size()) return false;
    for (std::size_t k = 0; k < a.size(); ++k)
      if (!same_value(a[k], b[k])) return false;
    return true;
  }
  if (a.is_object()) {
    if (a.size() != b.size()) return false;
    for (const auto& [key, value] : a.items())
      if (!b.contains(key) || !same_value(value, b.at(key))) return false;
    return true;
  }
  return a == b;
}

// The first field where `recorded` differs from `wanted` ("" when none), e.g.
// "episodes = 4 (wanted 6)" or "env.vmax = 2 (wanted 3)"; values compare typed (same_value).
std::string first_difference(const json& wanted, const json& recorded, const std::string& at) {
  if (wanted.is_object() && recorded.is_object()) {
    for (const auto& [key, value] : wanted.items()) {
      const std::string name = at.empty() ? key : at + "." + key;
      if (!recorded.contains(key)) return name + " is not recorded";
      std::string diff = first_difference(value, recorded.at(key), name);
      if (!diff.empty()) return diff;
    }
    for (const auto& [key, value] : recorded.items())
      if (!wanted.contains(key)) return (at.empty() ? key : at + "." + key) + " is not a field";
    return "";
  }
  if (same_value(wanted, recorded)) return "";
  return at + " = " + recorded.dump() + " (wanted " + wanted.dump() + ")";
}

}  // namespace

std::string training_record_path(const std::string& model_path) {
  return model_path + ".training.json";
}

std::string training_config_json(const DaggerConfig& config) {
  return config_json(config).dump();
}

void write_training_record(const std::string& model_path, const DaggerConfig& config,
                           const std::vector<ValidationPoint>& validation_curve) {
  json record{{"format", kRecordFormat},
              {"version", 1},
              {"model", fs::path(model_path).filename().string()},
              {"config", config_json(config)}};
  if (!validation_curve.empty()) {
    json curve = json::array();
    for (const ValidationPoint& p : validation_curve)
      curve.push_back({{"episode", p.episode},
                       {"transitions", p.episode * config.steps},
                       {"score", number(p.score)}});
    record["validation_curve"] = std::move(curve);
  }
  core::write_file_atomically(training_record_path(model_path), record.dump(1) + "\n");
}

std::string training_record_mismatch(const std::string& model_path, const DaggerConfig& config) {
  const std::string record_path = training_record_path(model_path);
  if (!fs::is_regular_file(record_path)) return "it has no training record " + record_path;
  try {
    const json record = json::parse(core::read_file(record_path));
    if (!record.is_object() || !record.contains("format") ||
        !same_value(record["format"], kRecordFormat) || !record.contains("version") ||
        !same_value(record["version"], 1) || !record.contains("config") ||
        !record.contains("model"))
      return record_path + " is not a version 1 training record";
    for (const auto& [key, value] : record.items())
      if (key != "format" && key != "version" && key != "model" && key != "config" &&
          key != "validation_curve")
        return record_path + " has a field \"" + key + "\" that a training record does not";
    const std::string name = fs::path(model_path).filename().string();
    if (!same_value(record["model"], name))
      return record_path + " is the record of model " + record["model"].dump() + ", not of \"" +
             name + "\"";
    // Compared as parsed JSON on both sides, so numbers compare as the same types.
    const std::string diff =
        first_difference(json::parse(training_config_json(config)), record["config"], "");
    if (!diff.empty()) return record_path + " records " + diff;
  } catch (const std::exception& e) {
    return record_path + " is unreadable (" + e.what() + ")";
  }
  // The record matches; the model file must be what it describes.
  try {
    const nn::ModelFile<float> file = nn::load_model_file<float>(model_path);
    const nn::ModelSpec spec = nn::model_spec(file.model);
    if (spec.arch != config.arch || spec.layers != config.layers || spec.width != config.width)
      return model_path + " holds " + spec.to_string() + ", not " + config.arch + " " +
             std::to_string(config.layers) + " x " + std::to_string(config.width);
    for (const auto& [key, wanted] :
         {std::pair<std::string, double>{"episodes", double(config.episodes)},
          {"action_scale", config.action_scale}}) {
      const auto it = file.metadata.find(key);
      const double* value = it == file.metadata.end() ? nullptr : std::get_if<double>(&it->second);
      if (!value || *value != wanted)
        return model_path + "'s metadata " + key + " does not match its training record";
    }
  } catch (const std::exception& e) {
    return model_path + " does not load (" + e.what() + ")";
  }
  return "";
}

void train_model(const TrainJob& job) {
  DaggerTrainer trainer(job.dagger);
  Progress progress("train " + job.dagger.arch + " " + std::to_string(job.dagger.layers) + "x" +
                    std::to_string(job.dagger.width));
  const Resume resume = job.resume_if_present ? Resume::kIfPresent
                        : job.resume          ? Resume::kRequired
                                              : Resume::kNo;
  trainer.train(
      job.checkpoint_dir, resume,
      [&](const EpisodeReport& r) {
        if (job.quiet) return;
        std::ostringstream detail;
        detail << std::setprecision(3) << "beta " << r.beta << " loss " << r.loss << " cost "
               << r.episode_cost;
        progress.update(r.episode, r.episodes, detail.str());
      },
      job.checkpoint_lock);
  if (!job.quiet) progress.finish();
  const fs::path out(job.out);
  if (out.has_parent_path()) fs::create_directories(out.parent_path());
  // The old record goes first: a crash between the two writes then leaves a model without a
  // record (retrained by a sweep), never a new model beside a record of another configuration.
  fs::remove(training_record_path(job.out));
  trainer.save_model(job.out);
  write_training_record(job.out, job.dagger, trainer.validation_curve());
}

EvaluationRun evaluate_named(const std::string& what, bool is_model, const SwarmConfig& env,
                             const std::vector<uint64_t>& seeds, const RolloutOptions& options,
                             int threads) {
  if (!is_model) return evaluate_named_controller(what, env, seeds, options, threads);
  auto policy = std::make_shared<GnnPolicy>(GnnPolicy::load(what));
  return evaluate_policy(
      fs::path(what).stem().string(), env, [policy] { return policy->as_policy(); }, seeds, options,
      threads);
}

namespace {

std::string model_name(const std::string& arch, int64_t layers, int64_t width) {
  return arch + "_L" + std::to_string(layers) + "_W" + std::to_string(width);
}

// Removes everything in `dir` but its lock file (which the caller holds): the checkpoint
// record training.json first, so that a sweep killed part-way finds no record and clears the
// rest again.
void clear_locked_directory(const fs::path& dir) {
  fs::remove(dir / "training.json");
  std::vector<fs::path> entries;
  for (const auto& entry : fs::directory_iterator(dir))
    if (entry.path().filename() != ".lock") entries.push_back(entry.path());
  for (const fs::path& entry : entries) fs::remove_all(entry);
}

void report_removed(const std::vector<std::string>& removed) {
  if (removed.empty()) return;
  std::lock_guard<std::mutex> lock(g_stderr_mutex);
  for (const std::string& path : removed)
    std::cerr << "sweep: removed " << path << ", a temporary file of an interrupted write\n";
}

json summary_json(const EvaluationRun& run) {
  json j = {{"final_variance_mean", run.summary.final_variance.mean},
            {"final_variance_std", run.summary.final_variance.std},
            {"cost_mean", run.summary.cost.mean},
            {"cost_std", run.summary.cost.std},
            {"near_collisions", run.summary.near_collisions}};
  // The median over episodes beside the mean: a few split swarms dominate the mean.
  std::vector<double> finals;
  for (const RolloutResult& r : run.results) finals.push_back(r.final_variance);
  if (!finals.empty()) j["final_variance_median"] = seed_spread(finals).median;
  if (run.summary.components_final) j["components_final_mean"] = run.summary.components_final->mean;
  if (run.summary.component_floor_final)
    j["component_floor_final_mean"] = run.summary.component_floor_final->mean;
  return j;
}

// The references of a test (feasibility_bounds.h) as results.json holds them.
json bounds_json(const FeasibilityBounds& b) {
  auto reference = [](const ReferenceResult& r) {
    return json{{"name", r.name},
                {"hops", r.hops},
                {"final_variance_mean", r.final_variance.mean},
                {"final_variance_std", r.final_variance.std},
                {"cost_mean", r.cost.mean},
                {"cost_std", r.cost.std}};
  };
  json j{{"nominal", reference(b.nominal)}, {"oracles", json::array()}};
  for (const ReferenceResult& r : b.oracles) j["oracles"].push_back(reference(r));
  j["component_floor"] = {{"mean", b.reset_components.floor.mean},
                          {"std", b.reset_components.floor.std},
                          {"components_at_reset_mean", b.reset_components.components.mean},
                          {"isolated_at_reset_mean", b.reset_components.isolated.mean}};
  return j;
}

// The oracle an L-layer model is compared with: L + 1 hops (SPEC.md section 8), or the widest
// one evaluated.
const ReferenceResult& oracle_for_layers(const FeasibilityBounds& b, int64_t layers) {
  const size_t k = static_cast<size_t>(std::min<int64_t>(layers + 1, int64_t(b.oracles.size())));
  return b.oracles.at(k - 1);
}

// A model's ratios to the references of its test, added to its results.json entry.
void add_reference_ratios(json& entry, const EvaluationRun& run, const FeasibilityBounds& b,
                          int64_t layers) {
  const ReferenceResult& oracle = oracle_for_layers(b, layers);
  entry["oracle"] = oracle.name;
  entry["final_variance_over_oracle"] =
      run.summary.final_variance.mean / oracle.final_variance.mean;
  entry["cost_over_oracle"] = run.summary.cost.mean / oracle.cost.mean;
  if (b.nominal.final_variance.std > 0)
    entry["final_variance_std_ratio"] =
        run.summary.final_variance.std / b.nominal.final_variance.std;
  if (b.reset_components.floor.mean > 0)
    entry["final_variance_over_floor"] =
        run.summary.final_variance.mean / b.reset_components.floor.mean;
  // Against the floor of its own last state: how much of its final variance lies between the
  // components it ended in.
  if (run.summary.component_floor_final && run.summary.component_floor_final->mean > 0)
    entry["final_variance_over_final_floor"] =
        run.summary.final_variance.mean / run.summary.component_floor_final->mean;
}

// A model's learning curve from its training record ("validation_curve"; empty when absent).
json learning_curve(const std::string& model_path) {
  try {
    const json record = json::parse(core::read_file(training_record_path(model_path)));
    if (record.contains("validation_curve")) return record["validation_curve"];
  } catch (const std::exception&) {
  }
  return json::array();
}

}  // namespace

void run_sweep(const SweepOptions& o) {
  const fs::path root(o.out);
  fs::create_directories(root / "models");
  const auto start = now_seconds();
  // 1. Train every model not already there (an interrupted sweep resumes here; a killed model
  //    resumes from its checkpoint).
  struct Job {
    std::string name, arch;
    int64_t layers, width;
    std::string configuration;
    int64_t seed_index;
  };
  std::vector<Job> jobs;
  for (const auto& arch : o.archs)
    for (int64_t L : o.layers)
      for (int64_t W : o.widths)
        for (int64_t s = 0; s < std::max<int64_t>(1, o.seeds); ++s)
          jobs.push_back(
              {seed_model_name(model_name(arch, L, W), s), arch, L, W, model_name(arch, L, W), s});
  // Trained longest first (a step's cost grows about as layers x width; the baseline's and the
  // invariant model's are alike), so that with --jobs J > 1 the last model to finish is a small
  // one and no worker idles through a large one at the end. Results keep the order of `jobs`.
  std::vector<size_t> training_order(jobs.size());
  for (size_t k = 0; k < jobs.size(); ++k) training_order[k] = k;
  std::stable_sort(training_order.begin(), training_order.end(), [&](size_t a, size_t b) {
    return jobs[a].layers * jobs[a].width > jobs[b].layers * jobs[b].width;
  });
  std::atomic<size_t> next{0};
  std::atomic<int64_t> finished{0};
  std::mutex error_mutex;
  std::exception_ptr error;
  Progress progress("sweep: training", 30.0);
  auto worker = [&] {
    auto next_job = [&] { return o.job_source ? o.job_source->next(jobs.size()) : next++; };
    for (size_t k; (k = next_job()) < jobs.size();) {
      const Job& j = jobs[training_order[k]];
      const std::string model_path = (root / "models" / (j.name + ".json")).string();
      try {
        TrainJob t;
        t.dagger = o.base;
        t.dagger.arch = j.arch;
        t.dagger.layers = j.layers;
        t.dagger.width = j.width;
        t.dagger.episodes = o.episodes;
        t.dagger.seed = seed_for_index(o.base.seed, j.seed_index);
        if (j.arch == "baseline" && o.baseline_learning_rate > 0.0)
          t.dagger.learning_rate = o.baseline_learning_rate;
        // Each file of the model is touched only under its lock: first the model's (the one
        // cvgnn train --out takes), then its checkpoint directory's. A cvgnn train holding
        // either makes this job fail, naming its pid, instead of losing or overwriting its work.
        const core::FileLock model_lock = core::FileLock::output(model_path);
        report_removed(core::remove_stale_temporaries(model_path));
        report_removed(core::remove_stale_temporaries(training_record_path(model_path)));
        bool reuse = false;
        if (fs::exists(model_path)) {
          const std::string why = training_record_mismatch(model_path, t.dagger);
          reuse = why.empty();
          if (!reuse) {
            std::lock_guard<std::mutex> lock(g_stderr_mutex);
            std::cerr << "sweep: retraining " << j.name << ": " << why << "\n";
          }
        }
        if (!reuse) {
          t.out = model_path;
          t.checkpoint_dir = (root / "checkpoints" / j.name).string();
          t.resume_if_present = true;
          t.quiet = true;
          {
            const core::FileLock checkpoint_lock = core::FileLock::directory(t.checkpoint_dir);
            t.checkpoint_lock = &checkpoint_lock;
            // The checkpoint directory is the sweep's own: a checkpoint of another
            // configuration (an earlier sweep with other options) is dropped, not resumed.
            const std::string record = t.checkpoint_dir + "/training.json";
            bool same = false;
            if (fs::is_regular_file(record)) {
              try {
                same = first_difference(json::parse(training_config_json(t.dagger)),
                                        json::parse(core::read_file(record)), "")
                           .empty();
              } catch (const std::exception&) {
              }
            }
            if (!same) clear_locked_directory(t.checkpoint_dir);
            core::write_file_atomically(record, training_config_json(t.dagger));
            train_model(t);
            clear_locked_directory(t.checkpoint_dir);
            t.checkpoint_lock = nullptr;
          }
          // Released (and its lock file removed) first: only an empty directory is removed, so
          // one that another process has just locked again stays.
          std::error_code ignored;
          fs::remove(t.checkpoint_dir, ignored);
        }
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
      }
      progress.update(++finished, static_cast<int64_t>(jobs.size()), j.name);
    }
  };
  {
    // --jobs J > 1: J models at once, each on one of J threads of the library's pool (the
    // kernels inside a model then run inline, so J jobs use J threads); --jobs 1: one model at a
    // time on all the library's threads.
    const int at_once = int(std::min<int64_t>(std::max(1, o.jobs), int64_t(jobs.size())));
    if (at_once <= 1) {
      worker();
    } else {
      const core::ScopedThreadCount scoped(at_once);
      core::parallel_for(at_once, 1, [&](int64_t, int64_t) { worker(); });
    }
  }
  progress.finish();
  // Over MPI ranks only rank 0 goes on, once every rank has trained its share.
  const bool evaluates = !o.job_source || o.job_source->finish_training();
  if (error) std::rethrow_exception(error);
  if (!evaluates) return;
  const double train_seconds = now_seconds() - start;

  // 2. The standard test: every model and the nominal controller on the same episodes.
  SwarmConfig env = o.base.env;
  const auto seeds = test_seeds(kFirstTestSeed, o.test_episodes);
  RolloutOptions standard;
  standard.steps = o.base.steps;
  standard.record_min_distance = false;
  DaggerConfig training = o.base;
  training.episodes = o.episodes;
  json training_fields = json::parse(training_config_json(training));
  for (const char* per_model : {"arch", "layers", "width"}) training_fields.erase(per_model);
  json results{{"episodes_per_model", o.episodes},
               {"seeds_per_configuration", std::max<int64_t>(1, o.seeds)},
               {"test_episodes", o.test_episodes},
               {"steps", standard.steps},
               {"training", training_fields}};
  if (o.baseline_learning_rate > 0.0)
    results["baseline_learning_rate"] = number(o.baseline_learning_rate);
  auto nominal = evaluate_named("nominal", false, env, seeds, standard, o.threads);
  write_evaluation(nominal, (root / "eval" / "nominal").string());
  results["nominal"] = summary_json(nominal);
  // The references (SPEC.md section 8): the oracles up to L + 1 hops of the deepest model.
  const int max_hops = int(std::min<int64_t>(
      *std::max_element(o.layers.begin(), o.layers.end()) + 1, limits::kMaxBoundsHops));
  const FeasibilityBounds bounds = feasibility_bounds(env, seeds, max_hops, standard, o.threads);
  results["bounds"] = bounds_json(bounds);
  // The learning curves' reference: the nominal on the validation episodes, same metric.
  const EvaluationRun nominal_validation =
      evaluate_named("nominal", false, env, validation_seeds(o.base), standard, o.threads);
  const double nominal_validation_score = mean_selection_score(o.base, nominal_validation.results);
  results["learning"] = {{"selection_metric", o.base.selection_metric},
                         {"validation_episodes", o.base.validation_episodes},
                         {"nominal_validation_score", number(nominal_validation_score)},
                         {"curves", json::object()}};
  // arch -> (name, validation score): the generalisation tests' model of each architecture is
  // the one with the best score on the validation episodes (never the test episodes).
  std::map<std::string, std::pair<std::string, double>> best;
  const std::vector<uint64_t> validation = validation_seeds(o.base);
  Progress eval_progress("sweep: evaluating", 30.0);
  int64_t evaluated = 0;
  std::vector<SeedRun> seed_runs;
  for (const Job& j : jobs) {
    const std::string path = (root / "models" / (j.name + ".json")).string();
    // What is reported and compared is the model in the file, not what its name says.
    auto policy = std::make_shared<GnnPolicy>(GnnPolicy::load(path));
    const nn::ModelSpec spec = policy->spec();
    auto run = evaluate_policy(
        j.name, env, [policy] { return policy->as_policy(); }, seeds, standard, o.threads);
    write_evaluation(run, (root / "eval" / j.name).string(), {{"model", path}});
    json entry = summary_json(run);
    entry.update({{"name", j.name},
                  {"arch", spec.arch},
                  {"layers", spec.layers},
                  {"width", spec.width},
                  {"final_variance_ratio",
                   run.summary.final_variance.mean / nominal.summary.final_variance.mean},
                  {"cost_ratio", run.summary.cost.mean / nominal.summary.cost.mean},
                  {"configuration", j.configuration},
                  {"seed_index", j.seed_index},
                  {"seed", seed_for_index(o.base.seed, j.seed_index)}});
    add_reference_ratios(entry, run, bounds, spec.layers);
    results["models"].push_back(entry);
    SeedRun seed_run{j.configuration,
                     spec.arch,
                     spec.layers,
                     spec.width,
                     j.seed_index,
                     seed_for_index(o.base.seed, j.seed_index),
                     entry["final_variance_ratio"].get<double>(),
                     entry["cost_ratio"].get<double>()};
    seed_run.has_references = true;
    seed_run.final_variance_over_oracle = entry["final_variance_over_oracle"].get<double>();
    seed_run.cost_over_oracle = entry["cost_over_oracle"].get<double>();
    seed_run.final_variance_std_ratio = entry.contains("final_variance_std_ratio")
                                            ? entry["final_variance_std_ratio"].get<double>()
                                            : std::numeric_limits<double>::quiet_NaN();
    seed_runs.push_back(seed_run);
    results["learning"]["curves"][j.name] = learning_curve(path);
    const EvaluationRun validated = evaluate_policy(
        j.name, env, [policy] { return policy->as_policy(); }, validation, standard, o.threads);
    const double score = mean_selection_score(o.base, validated.results);
    results["models"].back()["validation_score"] = number(score);
    if (!best.count(spec.arch) || score < best[spec.arch].second) best[spec.arch] = {j.name, score};
    eval_progress.update(++evaluated, static_cast<int64_t>(jobs.size()), j.name);
  }
  eval_progress.finish();
  const std::vector<ConfigurationSummary> configurations = summarize_seeds(seed_runs);
  results["configurations"] = json::parse(seed_summaries_json(configurations));

  // 3. Generalisation: the best model of each architecture (lowest validation score) for 5 s,
  //    and at communication radius 0.8; plus 5 s rollouts of the first test episode for
  //    snapshots.
  RolloutOptions extended = standard;
  extended.steps = 500;
  SwarmConfig reduced = env;
  reduced.comm_radius = 0.8;
  // The reduced radius twice (SPEC.md section 8): the radius alone, and with the reset's degree
  // check and the potential's range D tied to it.
  SwarmConfig reduced_tied = reduced;
  reduced_tied.tie_reset_to_radius();
  const std::vector<std::pair<std::string, SwarmConfig>> tests = {
      {"extended", env}, {"radius08", reduced}, {"radius08_tied", reduced_tied}};
  for (const auto& [test, test_env] : tests) {
    const RolloutOptions& opts = test == "extended" ? extended : standard;
    auto nom = evaluate_named("nominal", false, test_env, seeds, opts, o.threads);
    write_evaluation(nom, (root / test / "nominal").string());
    results[test]["nominal"] = summary_json(nom);
    const FeasibilityBounds test_bounds =
        feasibility_bounds(test_env, seeds, max_hops, opts, o.threads);
    results[test]["bounds"] = bounds_json(test_bounds);
    for (const auto& [arch, name_cost] : best) {
      const std::string path = (root / "models" / (name_cost.first + ".json")).string();
      auto run = evaluate_named(path, true, test_env, seeds, opts, o.threads);
      write_evaluation(run, (root / test / arch).string(), {{"model", path}});
      json entry = summary_json(run);
      entry["name"] = name_cost.first;
      entry["final_variance_ratio"] =
          run.summary.final_variance.mean / nom.summary.final_variance.mean;
      entry["cost_ratio"] = run.summary.cost.mean / nom.summary.cost.mean;
      add_reference_ratios(entry, run, test_bounds, GnnPolicy::load(path).spec().layers);
      results[test][arch] = entry;
    }
  }
  fs::create_directories(root / "rollouts");
  for (const auto& test : {std::string("extended"), std::string("radius08")}) {
    const SwarmConfig& test_env = test == "extended" ? env : reduced;
    RolloutOptions snap = test == "extended" ? extended : standard;
    snap.record_trajectory = true;
    // The same episodes on a viewer page (rollout_html.h), every 2nd step of the 5 s run.
    const int64_t page_every = test == "extended" ? 2 : 1;
    std::vector<RolloutRecording> page;
    const NominalController nominal_controller(test_env);
    const RolloutResult nominal_run = rollout(test_env, seeds.front(), nominal_controller, snap);
    write_trajectory(nominal_run.trajectory, env.dt,
                     (root / "rollouts" / (test + "_nominal.csv")).string());
    page.push_back(recording_from_result("nominal", nominal_run, page_every));
    for (const std::string arch : {"invariant", "baseline"}) {  // the figures' order
      if (!best.count(arch)) continue;
      const auto& name_cost = best.at(arch);
      const GnnPolicy policy =
          GnnPolicy::load((root / "models" / (name_cost.first + ".json")).string());
      const RolloutResult run = rollout(test_env, seeds.front(), policy.as_policy(), snap);
      write_trajectory(run.trajectory, env.dt,
                       (root / "rollouts" / (test + "_" + arch + ".csv")).string());
      page.push_back(recording_from_result(arch + ": " + name_cost.first, run, page_every));
    }
    write_rollout_page(
        (root / "rollouts" / (test + ".html")).string(), page, test_env, seeds.front(),
        "cvgnn sweep: " + std::string(test == "extended" ? "the 5 s run" : "radius R = 0.8") +
            ", first test episode (seed " + std::to_string(seeds.front()) + ")");
  }
  for (const auto& [arch, name_cost] : best) results["best"][arch] = name_cost.first;
  results["train_seconds"] = train_seconds;
  results["total_seconds"] = now_seconds() - start;
  core::write_file_atomically((root / "results.json").string(), results.dump(1));

  // 4. The table.
  std::ostringstream md;
  md << std::setprecision(3);
  md << "# Sweep results\n\n"
     << o.episodes << " DAgger episodes per model; " << o.test_episodes << " test episodes of "
     << standard.steps << " steps (seeds from " << kFirstTestSeed << ").\n\n";
  // The references of a test: nominal, the oracles and the component floor.
  const auto references_table = [&md](const json& b) {
    md << "| reference | final variance (mean +- std) | cost (mean +- std) |\n|---|---|---|\n";
    const auto row = [&md](const json& r) {
      md << "| " << r["name"].get<std::string>() << " | " << r["final_variance_mean"].get<double>()
         << " +- " << r["final_variance_std"].get<double>() << " | " << r["cost_mean"].get<double>()
         << " +- " << r["cost_std"].get<double>() << " |\n";
    };
    row(b["nominal"]);
    for (const json& r : b["oracles"]) row(r);
    const json& f = b["component_floor"];
    md << "| component floor (reset graph; " << f["components_at_reset_mean"].get<double>()
       << " components, " << f["isolated_at_reset_mean"].get<double>()
       << " isolated agents on average) | " << f["mean"].get<double>() << " +- "
       << f["std"].get<double>() << " | |\n";
  };
  md << "| model | final variance (mean +- std) | ratio to nominal | ratio to (L+1)-hop oracle | "
        "cost (mean +- std) | cost / nominal | cost / oracle |\n|---|---|---|---|---|---|---|\n";
  md << "| nominal | " << nominal.summary.final_variance.mean << " +- "
     << nominal.summary.final_variance.std << " | 1 | | " << nominal.summary.cost.mean << " +- "
     << nominal.summary.cost.std << " | 1 | |\n";
  for (const auto& m : results["models"])
    md << "| " << m["name"].get<std::string>() << " | " << m["final_variance_mean"].get<double>()
       << " +- " << m["final_variance_std"].get<double>() << " | "
       << m["final_variance_ratio"].get<double>() << " | "
       << m["final_variance_over_oracle"].get<double>() << " (" << m["oracle"].get<std::string>()
       << ") | " << m["cost_mean"].get<double>() << " +- " << m["cost_std"].get<double>() << " | "
       << m["cost_ratio"].get<double>() << " | " << m["cost_over_oracle"].get<double>() << " |\n";
  md << "\n## References on the test episodes\n\n"
     << "The L-hop oracles (the nominal law with the mean velocity over each agent's L-hop "
        "neighbourhood; an L-layer model sees L + 1 hops) and the component floor (docs/sim.md, "
        "\"Feasibility bounds\").\n\n";
  references_table(results["bounds"]);
  if (o.seeds > 1)
    md << "\n## Across " << o.seeds << " training seeds (seed " << o.base.seed << " + s)\n\n"
       << "Per configuration, over its seeds: the median and the range [min, max] of the mean "
          "final variance and the mean cost relative to the nominal controller's and to the "
          "(L+1)-hop oracle's, and of the final variance's standard deviation over the test "
          "episodes relative to the nominal's.\n\n"
       << seed_summaries_markdown(configurations);
  // The learning curves: the first validated episode whose score is within 3x the nominal's.
  {
    const json& learning = results["learning"];
    const double nominal_score = nominal_validation_score;
    const bool ratio_metric = o.base.selection_metric != "late-log-variance";
    md << "\n## Data efficiency\n\n"
       << "Validation score (" << o.base.selection_metric << " over " << o.base.validation_episodes
       << " validation episodes) after every validated episode, "
       << "in the training records; the nominal controller scores " << nominal_score
       << ". Episodes (and expert-labelled transitions, one a swarm state) until a model first "
          "scores within "
       << (ratio_metric ? "3x the nominal's" : "ln 3 of the nominal's") << ".\n\n"
       << "| model | validated points | best score | episodes to threshold | transitions |\n"
          "|---|---|---|---|---|\n";
    const double threshold = ratio_metric ? 3.0 * nominal_score : nominal_score + std::log(3.0);
    for (const auto& [name, curve] : learning["curves"].items()) {
      double best_score = INFINITY;
      int64_t reached = -1, transitions = -1;
      for (const json& point : curve) {
        if (!point["score"].is_number()) continue;
        const double score = point["score"].get<double>();
        best_score = std::min(best_score, score);
        if (reached < 0 && score <= threshold) {
          reached = point["episode"].get<int64_t>();
          transitions = point["transitions"].get<int64_t>();
        }
      }
      md << "| " << name << " | " << curve.size() << " | ";
      if (curve.empty())
        md << " | | |\n";
      else
        md << best_score << " | "
           << (reached < 0 ? std::string("not reached") : std::to_string(reached)) << " | "
           << (reached < 0 ? std::string("") : std::to_string(transitions)) << " |\n";
    }
  }
  for (const auto& test :
       {std::string("extended"), std::string("radius08"), std::string("radius08_tied")}) {
    md << "\n## "
       << (test == "extended"   ? "Extended run (5 s)"
           : test == "radius08" ? "Reduced radius (0.8), the radius only"
                                : "Reduced radius (0.8), the reset's degree check and D tied to it")
       << "\n\n";
    md << "| controller | final variance (mean +- std) | ratio to nominal | median over episodes "
          "/ nominal's | ratio to (L+1)-hop oracle | ratio to the component floor (reset) | "
          "ratio to its own final component floor | cost (mean +- std) | cost / nominal "
          "|\n|---|---|---|---|---|---|---|---|---|\n";
    const double nominal_median = results[test]["nominal"]["final_variance_median"].get<double>();
    for (const auto& [key, value] : results[test].items()) {
      if (key == "bounds") continue;
      const bool nom = key == "nominal";
      md << "| " << (nom ? key : key + " (" + value["name"].get<std::string>() + ")") << " | "
         << value["final_variance_mean"].get<double>() << " +- "
         << value["final_variance_std"].get<double>() << " | "
         << (nom ? 1.0 : value["final_variance_ratio"].get<double>()) << " | "
         << value["final_variance_median"].get<double>() / nominal_median << " | ";
      if (!nom)
        md << value["final_variance_over_oracle"].get<double>() << " ("
           << value["oracle"].get<std::string>() << ")";
      md << " | ";
      if (!nom && value.contains("final_variance_over_floor"))
        md << value["final_variance_over_floor"].get<double>();
      md << " | ";
      if (!nom && value.contains("final_variance_over_final_floor"))
        md << value["final_variance_over_final_floor"].get<double>();
      md << " | " << value["cost_mean"].get<double>() << " +- " << value["cost_std"].get<double>()
         << " | " << (nom ? 1.0 : value["cost_ratio"].get<double>()) << " |\n";
    }
    md << "\n";
    references_table(results[test]["bounds"]);
  }
  md << "\nTraining took " << format_duration(train_seconds) << ", everything "
     << format_duration(now_seconds() - start) << ".\n";
  core::write_file_atomically((root / "results.md").string(), md.str());
}

}  // namespace cvgnn::sim
