#include "cvgnn/sim/command_line.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <map>
#include <new>
#include <sstream>
#include <thread>

#include "cvgnn/core/thread_pool.h"
#include "cvgnn/nn/file_io.h"
#include "cvgnn/sim/distributed_command.h"
#include "cvgnn/sim/gnn_policy.h"
#include "cvgnn/sim/rollout_html.h"

namespace cvgnn::sim {
namespace {

namespace fs = std::filesystem;

// ---- limits (docs/reliability.md explains each) -----------------------------------

constexpr int64_t kMinAgents = 3;  // N = 2 can never give every agent 2 neighbours
constexpr int64_t kMaxAgents = 1'000'000;
constexpr int64_t kMaxSteps = 10'000'000;
constexpr int64_t kMaxEvalEpisodes = 1'000'000;
constexpr int64_t kMaxTrainEpisodes = 10'000'000;
constexpr int64_t kMaxSweepTestEpisodes = 100'000;
// Velocities, accelerations and radii up to 1e6, dt <= 1 and 10^7 steps keep every state and
// metric below about 1e34, far from overflow, for any actor that obeys |u| <= u_max.
constexpr double kMaxSpeed = 1e6;
constexpr double kMaxRadius = 1e6;
constexpr double kMaxDt = 1.0;
constexpr double kMaxSigmaFrame = 10.0;  // rad per step; beyond pi the frames are uniform anyway
constexpr double kMaxActionScale = 1e6;
constexpr double kMaxLearningRate = 1.0;

struct UsageError {
  std::string message;
};
[[noreturn]] void usage(std::string message) {
  throw UsageError{std::move(message)};
}

// A value as the user typed it, shortened and with control characters escaped, for messages.
std::string as_typed(const std::string& text) {
  std::string out = "\"";
  const size_t shown = std::min<size_t>(text.size(), 40);
  for (size_t i = 0; i < shown; ++i) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    if (c < 0x20 || c == 0x7f) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", c);
      out += buf;
    } else {
      out += static_cast<char>(c);
    }
  }
  if (text.size() > shown) out += "...";
  return out + "\"";
}

std::string readable(double x) {
  std::ostringstream os;
  os << std::setprecision(6) << x;
  return os.str();
}

std::string readable_bytes(double bytes) {
  const char* units[] = {"B", "KB", "MB", "GB", "TB", "PB", "EB"};
  int u = 0;
  while (bytes >= 1000.0 && u < 6) {
    bytes /= 1000.0;
    ++u;
  }
  std::ostringstream os;
  os << std::setprecision(3) << bytes << " " << units[u];
  return os.str();
}

bool looks_like_real(const std::string& text) {
  double value;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  return ptr == end && ec != std::errc::invalid_argument;
}

uint64_t to_seed(const std::string& flag, const std::string& text) {
  const std::string need = " (need an integer in [0, 18446744073709551615])";
  const char* end = text.data() + text.size();
  if (!text.empty() && text[0] == '-') usage(flag + ": " + as_typed(text) + " is negative" + need);
  uint64_t value = 0;
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (ec == std::errc::result_out_of_range)
    usage(flag + ": " + as_typed(text) + " is too large" + need);
  if (ec != std::errc() || ptr != end)
    usage(flag + ": " + as_typed(text) +
          (looks_like_real(text) ? " is not an integer" : " is not a number") + need);
  return value;
}

int64_t to_integer(const std::string& flag, const std::string& text, int64_t lo, int64_t hi,
                   const std::string& why = "") {
  const std::string need = " (need an integer in [" + std::to_string(lo) + ", " +
                           std::to_string(hi) + "]" + (why.empty() ? "" : ": " + why) + ")";
  const char* end = text.data() + text.size();
  int64_t value = 0;
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (ec == std::errc::result_out_of_range)
    usage(flag + ": " + as_typed(text) + " is out of range" + need);
  if (ec != std::errc() || ptr != end)
    usage(flag + ": " + as_typed(text) +
          (looks_like_real(text) ? " is not an integer" : " is not a number") + need);
  if (value < lo || value > hi) usage(flag + ": " + text + " is out of range" + need);
  return value;
}

// lo < x <= hi (lo_open) or lo <= x <= hi.
struct RealRange {
  double lo, hi;
  bool lo_open;
};

double to_real(const std::string& flag, const std::string& text, RealRange range) {
  const std::string name = flag.substr(2);
  const std::string need = " (need " + readable(range.lo) + (range.lo_open ? " < " : " <= ") +
                           name + " <= " + readable(range.hi) + ")";
  std::string_view digits = text;
  if (digits.size() > 1 && digits[0] == '+' && digits[1] != '-') digits.remove_prefix(1);
  const char* end = digits.data() + digits.size();
  double value = 0;
  const auto [ptr, ec] = std::from_chars(digits.data(), end, value);
  if (ec == std::errc::result_out_of_range && ptr == end)
    usage(flag + ": " + as_typed(text) + " is out of range" + need);
  if (ec != std::errc() || ptr != end)
    usage(flag + ": " + as_typed(text) + " is not a number" + need);
  if (std::isnan(value)) usage(flag + ": NaN is not a valid value" + need);
  if (value > range.hi || value < range.lo || (range.lo_open && value == range.lo))
    usage(flag + ": " + as_typed(text) + " is out of range" + need);
  return value;
}

// Value options registered as text, converted by the functions above: CLI11's own conversion
// would wrap "-1" into 2^64 - 1 and report "abc" as out of range.
class Flags {
 public:
  explicit Flags(CLI::App* app) : app_(app) {}

  CLI::Option* add(const std::string& name, const std::string& help, const std::string& type,
                   const std::string& default_text = "") {
    CLI::Option* option = app_->add_option(name, values_[name], help)->type_name(type);
    if (!default_text.empty()) option->default_str(default_text);
    return option;
  }
  bool given(const std::string& name) const { return app_->count(name) > 0; }
  const std::string& text(const std::string& name) const { return values_.at(name); }

  void integer(const std::string& name, int64_t& target, int64_t lo, int64_t hi,
               const std::string& why = "") const {
    if (given(name)) target = to_integer(name, text(name), lo, hi, why);
  }
  void integer(const std::string& name, int& target, int64_t lo, int64_t hi) const {
    if (given(name)) target = static_cast<int>(to_integer(name, text(name), lo, hi));
  }
  void real(const std::string& name, double& target, RealRange range) const {
    if (given(name)) target = to_real(name, text(name), range);
  }
  void seed(const std::string& name, uint64_t& target) const {
    if (given(name)) target = to_seed(name, text(name));
  }
  void path(const std::string& name, std::string& target) const {
    if (!given(name)) return;
    target = text(name);
    if (target.empty()) usage(name + ": the path is empty");
    if (target.find('\0') != std::string::npos) usage(name + ": the path contains a NUL byte");
  }
  void choice(const std::string& name, std::string& target,
              const std::vector<std::string>& choices) const {
    if (!given(name)) return;
    target = text(name);
    std::string list;
    for (const auto& c : choices) {
      if (target == c) return;
      list += (list.empty() ? "" : ", ") + c;
    }
    usage(name + ": " + as_typed(target) + " is not one of " + list);
  }

 private:
  CLI::App* app_;
  std::map<std::string, std::string> values_;  // node-based: references stay valid
};

void add_env_flags(Flags& f) {
  f.add("--agents",
        "number of agents N, 3..1000000 (above 100 the reset places agents one at a time)", "INT",
        "100");
  f.add("--radius", "communication radius R, 0.01 < R <= 1e6", "NUM", "1");
  f.add("--vmax", "reset velocity range, 0..1e6", "NUM", "3");
  f.add("--umax", "actuator limit |u| <= umax, 0 < umax <= 1e6", "NUM", "100");
  f.add("--sigma-frame", "body-frame noise per step [rad], 0..10", "NUM", "0.1");
  f.add("--dt", "time step [s], 0 < dt <= 1", "NUM", "0.01");
}

void read_env_flags(const Flags& f, SwarmConfig& env) {
  f.integer("--agents", env.num_agents, kMinAgents, kMaxAgents,
            "the reset gives every agent 2 neighbours, so N >= 3");
  f.real("--radius", env.comm_radius, {env.distance_floor, kMaxRadius, true});
  f.real("--vmax", env.vmax, {0.0, kMaxSpeed, false});
  f.real("--umax", env.u_max, {0.0, kMaxSpeed, true});
  f.real("--sigma-frame", env.sigma_frame, {0.0, kMaxSigmaFrame, false});
  f.real("--dt", env.dt, {0.0, kMaxDt, true});
  env.choose_reset_for_size();
}

// The training recipe's options (training_recipe.h), for train and sweep; all off by default.
void add_recipe_flags(Flags& f) {
  f.add("--lr-schedule", "constant or cosine (to --lr-final-factor x lr at the last update)",
        "TEXT", "constant");
  f.add("--lr-final-factor", "the cosine schedule's last rate / lr, 0..1", "NUM", "0.1");
  f.add("--grad-clip", "clip gradients to this global norm, 0 (off) .. 1e6", "NUM", "0");
  f.add("--validate-every",
        "keep the weights with the best validation cost, scored every K episodes, 0 (off) .. "
        "10000000",
        "INT", "0");
  f.add("--validation-episodes", "validation episodes per score, 1..100000", "INT", "5");
  f.add("--validation-seed",
        "first validation seed (validation seeds stay below the test seeds, 1000000)", "UINT",
        std::to_string(kFirstValidationSeed));
}

void read_recipe_flags(const Flags& f, DaggerConfig& c) {
  f.choice("--lr-schedule", c.lr_schedule, {"constant", "cosine"});
  f.real("--lr-final-factor", c.lr_final_factor, {0.0, 1.0, false});
  f.real("--grad-clip", c.grad_clip_norm, {0.0, 1e6, false});
  f.integer("--validate-every", c.validate_every, 0, kMaxTrainEpisodes);
  f.integer("--validation-episodes", c.validation_episodes, 1, 100000);
  f.seed("--validation-seed", c.validation_first_seed);
}

// A library check (SwarmConfig::validate, DaggerConfig::validate) as a usage error.
template <class Check>
void validated(const std::string& what, Check check) {
  try {
    check();
  } catch (const core::Error& e) {
    usage(what + ": " + e.what());
  }
}

// ---- memory estimates ------------------------------------------------------------------------

// The memory this process may use: physical memory, or a smaller cgroup limit (read once).
double read_memory_limit() {
  double limit = static_cast<double>(::sysconf(_SC_PHYS_PAGES)) *
                 static_cast<double>(::sysconf(_SC_PAGE_SIZE));
  if (!(limit > 0)) limit = std::numeric_limits<double>::infinity();
  for (const char* path :
       {"/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"}) {
    std::ifstream in(path);
    double value = 0;
    if (in >> value && value > 0) limit = std::min(limit, value);
  }
  return limit;
}
double usable_memory_bytes() {
  static const double limit = read_memory_limit();
  return limit;
}

// Expected neighbours within R of an agent at the reset density (a swarm that stays together
// keeps about that many).
double expected_degree(const SwarmConfig& env) {
  const double n = static_cast<double>(env.num_agents);
  const double a = env.disk_radius();
  const double area_ratio = (env.comm_radius * env.comm_radius) / (a * a);
  return std::min(n - 1.0, n * area_ratio) + 1.0;
}

// Working memory of one simulated swarm: state, observation, controller scratch and radius
// graphs per agent, and the edge lists (indices, rotations, features) per edge.
double swarm_bytes(const SwarmConfig& env) {
  const double n = static_cast<double>(env.num_agents);
  return n * 1024.0 + n * expected_degree(env) * 192.0;
}

void check_memory(ParsedCommand& p, const std::string& command, double bytes,
                  const std::string& how, const std::string& advice) {
  const double limit = usable_memory_bytes();
  if (bytes > limit)
    usage("cvgnn " + command + ": this run needs about " + readable_bytes(bytes) + " of memory (" +
          how + "), more than the " + readable_bytes(limit) + " available; " + advice);
  if (bytes > 0.5 * limit)
    p.warnings.push_back("cvgnn " + command + ": warning: this run needs about " +
                         readable_bytes(bytes) + " of memory (" + how + ") of the " +
                         readable_bytes(limit) + " available");
}

// Training: the replay buffer, the model with its gradient and Adam moments, and the
// activations of one minibatch kept for the backward pass.
double train_bytes(const DaggerConfig& c, double* parameters) {
  const double n = static_cast<double>(c.env.num_agents);
  const double degree = expected_degree(c.env);
  // Per agent: state, theta and exp(i theta), features, label; per edge: two int32 indices.
  const double buffer = static_cast<double>(c.buffer_capacity) * n * (176.0 + 8.0 * degree);
  const double w = static_cast<double>(c.width), layers = static_cast<double>(c.layers);
  *parameters = layers * 2.0 * (w + 6.0) * (w + 1.0);  // self and neighbour weights, bias
  const double model = *parameters * 8.0 * 4.0;
  const double nodes = static_cast<double>(c.batch_size) * n;
  const double activations = nodes * w * layers * 8.0 * 12.0 + nodes * degree * 64.0;
  return buffer + model + activations;
}

// ---- the subcommands ---------------------------------------------------------------------------

// A page above this many bytes is refused (a browser struggles with it long before).
constexpr double kMaxPageBytes = 256e6;

// `--compare a,b,c`: controllers and model files, in order; empty entries are an error.
std::vector<std::string> read_compare_list(const Flags& f) {
  std::vector<std::string> list;
  if (!f.given("--compare")) return list;
  const std::string& text = f.text("--compare");
  size_t at = 0;
  while (true) {
    const size_t comma = text.find(',', at);
    const std::string item = text.substr(at, comma == std::string::npos ? comma : comma - at);
    if (item.empty())
      usage("--compare: " + as_typed(text) +
            " has an empty entry (give controllers and model files separated by commas)");
    if (item.find('\0') != std::string::npos) usage("--compare: a path contains a NUL byte");
    list.push_back(item);
    if (comma == std::string::npos) break;
    at = comma + 1;
  }
  if (list.size() > 8) usage("--compare: at most 8 controllers on one page");
  return list;
}

const std::vector<std::string> kSubcommands = {"train", "eval", "rollout", "sweep", "demo"};

// The default of --threads: CVGNN_NUM_THREADS, else the machine's hardware thread count.
int default_threads() {
  const int hardware = int(std::min<unsigned>(std::max(1u, std::thread::hardware_concurrency()),
                                              unsigned(core::kMaxThreads)));
  try {
    return core::threads_from_environment(hardware);
  } catch (const core::Error& e) {
    usage(e.what());
  }
}
const std::string kThreadsHelp =
    "threads, 1.." + std::to_string(core::kMaxThreads) + " (default: CVGNN_NUM_THREADS, else all)";

ParsedCommand parse(const std::vector<std::string>& args) {
  ParsedCommand p;
  if (!args.empty() && !args[0].empty() && args[0][0] != '-') {
    bool known = false;
    for (const auto& s : kSubcommands) known = known || args[0] == s;
    if (!known)
      usage("cvgnn: unknown subcommand " + as_typed(args[0]) +
            " (choose train, eval, rollout, sweep or demo; cvgnn --help lists them)");
  }

  CLI::App app{"cvgnn: complex-valued, basis-invariant GNNs for planar swarm control"};
  app.require_subcommand(1);
  app.set_help_all_flag("--help-all", "help for every subcommand");
  app.footer("Exit codes: 0 done, 1 the work failed, 2 a bad flag, value or path.");

  auto* train_cmd =
      app.add_subcommand("train", "train a model by DAgger imitation of the nominal controller");
  Flags train(train_cmd);
  train.add("--arch", "invariant or baseline", "TEXT")->required();
  train.add("--layers", "GNN layers L, 1..64", "INT")->required();
  train.add("--width", "hidden width W, 1..4096", "INT")->required();
  train.add("--episodes", "DAgger episodes, 0..10000000", "INT", "400");
  train.add("--seed", "training seed (unsigned 64-bit)", "UINT", "1");
  train.add("--lr", "Adam learning rate, 0 < lr <= 1", "NUM", "0.003");
  train.add("--action-scale", "the model predicts u / scale, 0 < scale <= 1e6", "NUM", "10");
  train.add("--optimizer", "adam or nlopt:<ALGORITHM> (e.g. nlopt:LD_LBFGS)", "TEXT", "adam");
  train.add("--updates", "updates per episode, 0..1000000", "INT", "200");
  train.add("--batch", "transitions per minibatch, 1..10000", "INT", "20");
  train.add("--out", "model file to write (and <out>.training.json)", "FILE")->required();
  train.add("--checkpoint", "checkpoint directory", "DIR");
  train.add("--checkpoint-every", "episodes between checkpoints", "INT", "10");
  train_cmd->add_flag("--resume", p.train.resume, "continue from the checkpoint in --checkpoint");
  add_recipe_flags(train);
  train.add("--threads", kThreadsHelp, "INT");

  auto* eval_cmd =
      app.add_subcommand("eval", "evaluate a model or a controller on the test episodes");
  Flags eval(eval_cmd);
  auto* model_opt = eval.add("--model", "model file", "FILE");
  auto* ctrl_opt = eval.add("--controller", "nominal or decentralized", "TEXT");
  model_opt->excludes(ctrl_opt);
  eval.add("--episodes", "test episodes, 1..1000000", "INT", "50");
  eval.add("--steps", "steps per episode, 1..10000000", "INT", "200");
  eval.add("--seed", "first test seed (unsigned 64-bit)", "UINT", std::to_string(kFirstTestSeed));
  eval.add("--threads", kThreadsHelp + "; episodes run side by side", "INT");
  eval.add("--out", "output directory (summary.json, variance.csv)", "DIR")->required();
  add_env_flags(eval);

  auto* roll_cmd = app.add_subcommand(
      "rollout",
      "one episode: its trajectory (CSV, streamed to disk) and/or a viewer page (--html)");
  Flags roll(roll_cmd);
  auto* rmodel = roll.add("--model", "model file", "FILE");
  auto* rctrl = roll.add("--controller", "nominal or decentralized", "TEXT");
  rmodel->excludes(rctrl);
  roll.add("--steps", "steps, 1..10000000", "INT", "200");
  roll.add("--seed", "episode seed (unsigned 64-bit)", "UINT", std::to_string(kFirstTestSeed));
  roll.add("--out", "trajectory CSV to write", "FILE");
  roll.add("--html", "viewer page to write (self-contained HTML)", "FILE");
  roll.add("--html-every", "the page keeps every K-th step (and the last), 1..10000000", "INT",
           "1");
  roll.add("--compare",
           "comma-separated controllers (nominal, decentralized) and model files shown side by "
           "side on the --html page, all from the same seed",
           "LIST")
      ->excludes(rmodel)
      ->excludes(rctrl);
  roll.add("--threads", kThreadsHelp, "INT");
  add_env_flags(roll);

  auto* sweep_cmd = app.add_subcommand(
      "sweep", "the paper's experiments: 18 models, extended run, reduced radius");
  Flags sweep(sweep_cmd);
  sweep.add("--out", "experiment directory", "DIR")->required();
  sweep.add("--jobs", "models trained at once, each on one thread (1: one on all --threads)", "INT",
            "2");
  sweep.add("--episodes", "DAgger episodes per model", "INT", "400");
  sweep.add("--test-episodes", "test episodes", "INT", "50");
  sweep.add("--threads", kThreadsHelp + "; evaluation and --jobs 1 training", "INT");
  sweep.add("--seed", "training seed (unsigned 64-bit)", "UINT", "1");
  sweep.add("--seeds",
            "training seeds per configuration, 1..1000: seed, seed + 1, ... (models "
            "<config>.json, <config>_s1.json, ...)",
            "INT", std::to_string(kDefaultSweepSeeds));
  sweep.add("--lr", "Adam learning rate", "NUM", "0.003");
  sweep.add("--baseline-lr", "Adam learning rate of the baseline models (default: --lr)", "NUM");
  add_recipe_flags(sweep);

  auto* demo_cmd =
      app.add_subcommand("demo", "train 2x8 invariant and baseline models briefly, compare, plot");
  Flags demo(demo_cmd);
  demo.add("--out", "experiment directory", "DIR", "results/demo");
  demo.add("--episodes", "DAgger episodes per model", "INT", "150");
  demo.add("--test-episodes", "test episodes", "INT", "50");
  demo.add("--threads", kThreadsHelp, "INT");

  try {
    // CLI11 takes the arguments in reverse order.
    std::vector<std::string> reversed(args.rbegin(), args.rend());
    app.parse(reversed);
  } catch (const CLI::ParseError& e) {
    std::ostringstream out, err;
    const int code = app.exit(e, out, err);
    p.kind = code == 0 ? CommandKind::kHelp : CommandKind::kError;
    p.exit_code = code == 0 ? kExitSuccess : kExitUsage;
    p.message = code == 0 ? out.str() : err.str();
    return p;
  }

  p.threads = default_threads();
  if (train_cmd->parsed()) {
    train.integer("--threads", p.threads, 1, core::kMaxThreads);
    DaggerConfig& c = p.train.dagger;
    train.choice("--arch", c.arch, {"invariant", "baseline"});
    train.integer("--layers", c.layers, 1, 64);
    train.integer("--width", c.width, 1, 4096);
    train.integer("--episodes", c.episodes, 0, kMaxTrainEpisodes);
    train.seed("--seed", c.seed);
    train.real("--lr", c.learning_rate, {0.0, kMaxLearningRate, true});
    train.real("--action-scale", c.action_scale, {0.0, kMaxActionScale, true});
    if (train.given("--optimizer")) {
      c.optimizer = train.text("--optimizer");
      const bool nlopt = c.optimizer.rfind("nlopt:", 0) == 0 && c.optimizer.size() > 6 &&
                         c.optimizer.find_first_not_of("ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_",
                                                       6) == std::string::npos;
      if (c.optimizer != "adam" && !nlopt)
        usage("--optimizer: " + as_typed(c.optimizer) +
              " is not adam or nlopt:<ALGORITHM> (e.g. nlopt:LD_LBFGS)");
    }
    train.integer("--updates", c.updates_per_episode, 0, 1'000'000);
    train.integer("--batch", c.batch_size, 1, c.buffer_capacity);
    train.path("--out", p.train.out);
    train.path("--checkpoint", p.train.checkpoint_dir);
    train.integer("--checkpoint-every", c.checkpoint_every, 1, kMaxTrainEpisodes);
    read_recipe_flags(train, c);
    if (p.train.resume && p.train.checkpoint_dir.empty())
      usage("cvgnn train: --resume needs --checkpoint DIR (the checkpoint to continue from)");
    validated("cvgnn train", [&] { c.validate(); });
    double parameters = 0;
    const double bytes = train_bytes(c, &parameters);
    check_memory(p, "train", bytes,
                 readable(parameters) + " parameters, a replay buffer of " +
                     std::to_string(c.buffer_capacity) + " swarm states",
                 "use a smaller --width, --layers or --batch");
    p.kind = CommandKind::kTrain;
  } else if (eval_cmd->parsed() || roll_cmd->parsed()) {
    const bool is_eval = eval_cmd->parsed();
    const Flags& f = is_eval ? eval : roll;
    const std::string name = is_eval ? "eval" : "rollout";
    f.integer("--threads", p.threads, 1, core::kMaxThreads);
    std::string model, controller;
    f.path("--model", model);
    f.choice("--controller", controller, {"nominal", "decentralized"});
    std::vector<std::string> compare;
    if (!is_eval) compare = read_compare_list(roll);
    if (compare.empty() && model.empty() == controller.empty())
      usage("cvgnn " + name + ": give --model MODEL or --controller nominal|decentralized" +
            (is_eval ? "" : " (or --compare LIST with --html)"));
    SwarmConfig env;
    read_env_flags(f, env);
    validated("cvgnn " + name, [&] { env.validate(); });
    RolloutOptions options;
    f.integer("--steps", options.steps, 1, kMaxSteps);
    const double n = static_cast<double>(env.num_agents);
    if (is_eval) {
      EvalCommand& e = p.eval;
      e.model = model;
      e.controller = controller;
      e.env = env;
      e.options = options;
      e.options.record_min_distance = false;
      f.integer("--episodes", e.episodes, 1, kMaxEvalEpisodes);
      f.seed("--seed", e.first_seed);
      if (e.first_seed > std::numeric_limits<uint64_t>::max() - uint64_t(e.episodes - 1))
        usage("--seed: " + std::to_string(e.first_seed) + " + " + std::to_string(e.episodes) +
              " episodes passes the largest seed 18446744073709551615");
      e.threads = p.threads;
      f.path("--out", e.out);
      // Per (episode, step): four recorded series (32 B), their copy in the summary, the CSV
      // text and the JSON (about 48 B).
      const double records =
          static_cast<double>(e.episodes) * static_cast<double>(e.options.steps) * 88.0;
      const double threads = static_cast<double>(std::min<int64_t>(e.threads, e.episodes));
      check_memory(p, "eval", records + threads * swarm_bytes(env),
                   std::to_string(e.episodes) + " episodes x " + std::to_string(e.options.steps) +
                       " steps x 88 B of records, and " + readable(threads) + " swarms of " +
                       readable(n) + " agents",
                   "use fewer --episodes, --steps or --agents");
      p.kind = CommandKind::kEval;
    } else {
      RolloutCommand& r = p.rollout;
      r.model = model;
      r.controller = controller;
      r.env = env;
      r.options = options;
      f.seed("--seed", r.seed);
      f.path("--out", r.out);
      f.path("--html", r.html);
      f.integer("--html-every", r.html_every, 1, kMaxSteps);
      r.compare = compare;
      if (r.out.empty() && r.html.empty())
        usage(
            "cvgnn rollout: give --out FILE (the trajectory CSV), --html FILE (the viewer "
            "page) or both");
      if (!compare.empty() && r.html.empty())
        usage("cvgnn rollout: --compare shows several controllers on a page: give --html FILE");
      if (!compare.empty() && !r.out.empty())
        usage("cvgnn rollout: --out writes one trajectory; with --compare give only --html");
      if (!f.given("--html") && f.given("--html-every"))
        usage("cvgnn rollout: --html-every needs --html FILE");
      // The trajectory goes to disk as it is produced; only one swarm is in memory, plus the
      // page's frames.
      double bytes = swarm_bytes(env);
      if (!r.html.empty()) {
        const int64_t runs = std::max<int64_t>(1, static_cast<int64_t>(compare.size()));
        const int64_t frames = r.options.steps / r.html_every + 2;
        const double page = rollout_page_bytes(runs, frames, env.num_agents, r.options.steps);
        if (page > kMaxPageBytes)
          usage("cvgnn rollout: the page would be about " + readable_bytes(page) + " (" +
                std::to_string(runs) + " runs x " + std::to_string(frames) + " frames x " +
                readable(n) + " agents), more than " + readable_bytes(kMaxPageBytes) +
                "; keep fewer frames with --html-every K");
        // The frames in memory (40 B per agent and frame) and the page text.
        bytes += page / 36.0 * 40.0 + page;
      }
      check_memory(p, "rollout", bytes, "a swarm of " + readable(n) + " agents",
                   "use fewer --agents");
      p.kind = CommandKind::kRollout;
    }
  } else if (sweep_cmd->parsed()) {
    SweepOptions& s = p.sweep;
    sweep.path("--out", s.out);
    sweep.integer("--jobs", s.jobs, 1, 64);
    sweep.integer("--episodes", s.episodes, 0, kMaxTrainEpisodes);
    sweep.integer("--test-episodes", s.test_episodes, 1, kMaxSweepTestEpisodes);
    sweep.integer("--threads", p.threads, 1, core::kMaxThreads);
    s.threads = p.threads;
    sweep.seed("--seed", s.base.seed);
    s.seeds = kDefaultSweepSeeds;
    sweep.integer("--seeds", s.seeds, 1, 1000);
    if (s.base.seed > std::numeric_limits<uint64_t>::max() - uint64_t(s.seeds - 1))
      usage("--seeds: " + std::to_string(s.base.seed) + " + " + std::to_string(s.seeds - 1) +
            " passes the largest seed 18446744073709551615");
    sweep.real("--lr", s.base.learning_rate, {0.0, kMaxLearningRate, true});
    sweep.real("--baseline-lr", s.baseline_learning_rate, {0.0, kMaxLearningRate, true});
    read_recipe_flags(sweep, s.base);
    validated("cvgnn sweep", [&] { s.base.validate(); });
    p.kind = CommandKind::kSweep;
  } else if (demo_cmd->parsed()) {
    DemoOptions& d = p.demo;
    demo.path("--out", d.out);
    demo.integer("--episodes", d.episodes, 0, kMaxTrainEpisodes);
    demo.integer("--test-episodes", d.test_episodes, 1, kMaxSweepTestEpisodes);
    demo.integer("--threads", p.threads, 1, core::kMaxThreads);
    d.threads = p.threads;
    p.kind = CommandKind::kDemo;
  }
  if (p.kind == CommandKind::kError)
    usage("give a subcommand: train, eval, rollout, sweep or demo");
  p.exit_code = kExitSuccess;
  return p;
}

// ---- paths -----------------------------------------------------------------------------------

std::atomic<uint64_t> g_probes{0};

std::string errno_text(int error) {
  return std::strerror(error);
}

// Creates `dir` (and its parents) if needed and writes and removes a probe file in it.
std::string check_writable_directory(const std::string& flag, const std::string& dir) {
  struct stat st;
  if (::stat(dir.c_str(), &st) == 0) {
    if (!S_ISDIR(st.st_mode)) return flag + ": " + dir + " exists and is not a directory";
  } else {
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec) return flag + ": cannot create the directory " + dir + ": " + ec.message();
  }
  const std::string probe = (fs::path(dir) / (".cvgnn-write-test." + std::to_string(::getpid()) +
                                              "." + std::to_string(g_probes++)))
                                .string();
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
  if (fd < 0) return flag + ": cannot write into " + dir + ": " + errno_text(errno);
  ::close(fd);
  ::unlink(probe.c_str());
  return "";
}

// A file the run will write (atomically, by renaming a temporary file onto it).
std::string check_output_file(const std::string& flag, const std::string& path) {
  if (path.empty()) return flag + ": the path is empty";
  struct stat st;
  if (::stat(path.c_str(), &st) == 0) {
    if (S_ISDIR(st.st_mode)) return flag + ": " + path + " is a directory; give a file name";
    if (!S_ISREG(st.st_mode))
      return flag + ": " + path +
             " is not a regular file (a device, FIFO or socket); refusing to replace it";
  }
  std::string parent = fs::path(path).parent_path().string();
  if (parent.empty()) parent = ".";
  return check_writable_directory(flag, parent);
}

std::string check_output_directory(const std::string& flag, const std::string& dir,
                                   const std::vector<std::string>& files = {}) {
  if (dir.empty()) return flag + ": the path is empty";
  std::string problem = check_writable_directory(flag, dir);
  if (!problem.empty()) return problem;
  for (const std::string& name : files) {
    problem = check_output_file(flag, (fs::path(dir) / name).string());
    if (!problem.empty()) return problem;
  }
  return "";
}

std::string check_input_file(const std::string& flag, const std::string& path) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) return flag + ": " + path + ": " + errno_text(errno);
  if (!S_ISREG(st.st_mode)) return flag + ": " + path + " is not a regular file";
  return "";
}

// Bytes of one trajectory CSV row at least ("step,time,agent,x,y,vx,vy,theta" with typical
// 10-digit values is about 90).
constexpr double kTrajectoryRowBytes = 60.0;

std::string check_free_space(const std::string& flag, const std::string& path, double bytes) {
  std::string dir = fs::path(path).parent_path().string();
  if (dir.empty()) dir = ".";
  struct statvfs vfs;
  if (::statvfs(dir.c_str(), &vfs) != 0) return "";
  const double free_bytes = static_cast<double>(vfs.f_bavail) * static_cast<double>(vfs.f_frsize);
  if (bytes > free_bytes)
    return flag + ": the trajectory needs at least " + readable_bytes(bytes) + " but " + dir +
           " has " + readable_bytes(free_bytes) + " free; use fewer --steps or --agents";
  return "";
}

// The page's actors in order, each with whether it is a model file: the --compare list
// ("nominal" and "decentralized" are controllers, anything else a model file), or the one
// --model / --controller.
std::vector<std::pair<std::string, bool>> page_actors(const RolloutCommand& r) {
  std::vector<std::pair<std::string, bool>> actors;
  for (const std::string& a : r.compare)
    actors.emplace_back(a, a != "nominal" && a != "decentralized");
  if (r.compare.empty())
    actors.emplace_back(r.model.empty() ? r.controller : r.model, !r.model.empty());
  return actors;
}

const char* command_name(CommandKind kind) {
  switch (kind) {
    case CommandKind::kTrain:
      return "train";
    case CommandKind::kEval:
      return "eval";
    case CommandKind::kRollout:
      return "rollout";
    case CommandKind::kSweep:
      return "sweep";
    case CommandKind::kDemo:
      return "demo";
    default:
      return "";
  }
}

// `cvgnn rollout --html`: every actor from the same seed, the page, and the CSV of the one actor
// when --out is given too.
void write_page(const RolloutCommand& r, std::ostream& out) {
  std::unique_ptr<TrajectoryCsvWriter> writer;
  RolloutOptions options = r.options;
  if (!r.out.empty()) {
    writer = std::make_unique<TrajectoryCsvWriter>(r.out, r.env.dt);
    options.on_state = writer->callback();
  }
  std::vector<RolloutRecording> runs;
  for (const auto& [actor, is_model] : page_actors(r)) {
    runs.push_back(record_actor(actor, is_model, r.env, r.seed, options, r.html_every));
    out << runs.back().name << ": final variance " << runs.back().final_variance << ", cost "
        << runs.back().cost << "\n";
  }
  std::ostringstream title;
  title << "cvgnn rollout: seed " << r.seed << ", " << r.env.num_agents << " agents, "
        << r.options.steps << " steps";
  write_rollout_page(r.html, runs, r.env, r.seed, title.str());
  if (writer) writer->commit();
  out << "wrote " << r.html << " (" << runs.front().frames.size() << " frames x " << runs.size()
      << (runs.size() == 1 ? " run" : " runs") << ", " << fs::file_size(r.html) << " bytes)";
  if (writer) out << " and " << r.out;
  out << "\n";
}

int run(const ParsedCommand& c, std::ostream& out) {
  if (c.threads >= 1) core::set_num_threads(c.threads);
  switch (c.kind) {
    case CommandKind::kTrain:
      train_model(c.train);
      out << "wrote " << c.train.out << " and " << training_record_path(c.train.out) << "\n";
      break;
    case CommandKind::kEval: {
      const EvalCommand& e = c.eval;
      const bool is_model = !e.model.empty();
      const EvaluationRun run =
          evaluate_named(is_model ? e.model : e.controller, is_model, e.env,
                         test_seeds(e.first_seed, e.episodes), e.options, e.threads);
      write_evaluation(run, e.out,
                       is_model
                           ? std::vector<std::pair<std::string, std::string>>{{"model", e.model}}
                           : std::vector<std::pair<std::string, std::string>>{});
      out << run.name << ": final variance " << run.summary.final_variance.mean << " +- "
          << run.summary.final_variance.std << ", cost " << run.summary.cost.mean << " +- "
          << run.summary.cost.std << " over " << run.summary.episodes << " episodes ("
          << reset_rejection_name(e.env.reset_rejection) << " reset); wrote " << e.out
          << "/summary.json\n";
      break;
    }
    case CommandKind::kRollout: {
      const RolloutCommand& r = c.rollout;
      if (!r.html.empty()) {
        write_page(r, out);
        break;
      }
      RolloutOptions options = r.options;
      options.record_trajectory = false;
      options.record_series = false;
      TrajectoryCsvWriter writer(r.out, r.env.dt);
      options.on_state = writer.callback();
      RolloutResult result;
      if (!r.model.empty()) {
        const GnnPolicy policy = GnnPolicy::load(r.model);
        result = rollout(r.env, r.seed, policy.as_policy(), options);
      } else {
        const NominalController controller(r.env, r.controller == "nominal"
                                                      ? ControllerMode::kCentralized
                                                      : ControllerMode::kDecentralized);
        result = rollout(r.env, r.seed, controller, options);
      }
      writer.commit();
      out << "wrote " << r.out << " (final variance " << result.final_variance << ", "
          << reset_rejection_name(r.env.reset_rejection) << " reset)\n";
      break;
    }
    case CommandKind::kSweep:
      run_sweep(c.sweep);
      out << "wrote " << c.sweep.out << "/results.md\n";
      make_figures(c.sweep.out);
      break;
    case CommandKind::kDemo:
      run_demo(c.demo);
      break;
    default:
      break;
  }
  return kExitSuccess;
}

// "cvgnn eval: " for messages about a known subcommand's flags, else "cvgnn: ".
std::string message_prefix(const std::vector<std::string>& args) {
  for (const auto& s : kSubcommands)
    if (!args.empty() && args[0] == s) return "cvgnn " + s + ": ";
  return "cvgnn: ";
}

}  // namespace

ParsedCommand parse_command_line(const std::vector<std::string>& args) noexcept {
  try {
    try {
      ParsedCommand p = parse(args);
      if (p.kind == CommandKind::kError) p.message = message_prefix(args) + p.message;
      return p;
    } catch (const UsageError& e) {
      ParsedCommand p;
      p.message = (e.message.rfind("cvgnn", 0) == 0 ? "" : message_prefix(args)) + e.message + "\n";
      return p;
    }
  } catch (const std::bad_alloc&) {
  } catch (...) {
  }
  // Out of memory (or an unexpected failure) while parsing: nothing is left to allocate with, so
  // the message is a literal.
  ParsedCommand p;
  p.exit_code = kExitFailure;
  try {
    p.message = "cvgnn: out of memory while reading the command line\n";
  } catch (...) {
  }
  return p;
}

std::string check_paths(const ParsedCommand& c) {
  switch (c.kind) {
    case CommandKind::kTrain: {
      std::string problem = check_output_file("--out", c.train.out);
      if (problem.empty()) problem = check_output_file("--out", training_record_path(c.train.out));
      if (problem.empty() && !c.train.checkpoint_dir.empty())
        problem = check_output_directory("--checkpoint", c.train.checkpoint_dir);
      return problem;
    }
    case CommandKind::kEval: {
      if (!c.eval.model.empty()) {
        std::string problem = check_input_file("--model", c.eval.model);
        if (!problem.empty()) return problem;
      }
      return check_output_directory("--out", c.eval.out, {"summary.json", "variance.csv"});
    }
    case CommandKind::kRollout: {
      const RolloutCommand& r = c.rollout;
      if (!r.model.empty()) {
        std::string problem = check_input_file("--model", r.model);
        if (!problem.empty()) return problem;
      }
      for (const auto& [actor, is_model] : page_actors(r)) {
        if (!is_model) continue;
        std::string problem = check_input_file("--compare", actor);
        if (!problem.empty()) return problem;
      }
      if (!r.html.empty()) {
        std::string problem = check_output_file("--html", r.html);
        if (!problem.empty()) return problem;
        if (!r.out.empty() && fs::weakly_canonical(r.out) == fs::weakly_canonical(r.html))
          return "--html: " + r.html + " is also the --out trajectory";
      }
      if (r.out.empty()) return "";
      std::string problem = check_output_file("--out", r.out);
      if (!problem.empty()) return problem;
      return check_free_space("--out", r.out,
                              static_cast<double>(r.options.steps + 1) *
                                  static_cast<double>(r.env.num_agents) * kTrajectoryRowBytes);
    }
    case CommandKind::kSweep:
      return check_output_directory("--out", c.sweep.out, {"results.md", "results.json"});
    case CommandKind::kDemo:
      return check_output_directory("--out", c.demo.out, {"results.md", "results.json"});
    default:
      return "";
  }
}

namespace {
nn::FileLock lock_output(const ParsedCommand& c) {
  switch (c.kind) {
    case CommandKind::kTrain:
      return nn::FileLock::output(c.train.out);
    case CommandKind::kEval:
      return nn::FileLock::directory(c.eval.out);
    case CommandKind::kRollout:
      return nn::FileLock::output(c.rollout.out.empty() ? c.rollout.html : c.rollout.out);
    case CommandKind::kSweep:
      return nn::FileLock::directory(c.sweep.out);
    case CommandKind::kDemo:
      return nn::FileLock::directory(c.demo.out);
    default:
      throw core::Error("no output to lock");
  }
}

// Under the output's lock no other cvgnn writes these files, so temporaries of their atomic
// writes (nn::write_file_atomically) are left by an interrupted run and can go.
void remove_stale_temporaries(const ParsedCommand& c, const std::string& name, std::ostream& err) {
  std::vector<std::string> files;
  const auto in = [](const std::string& dir, const char* file) { return dir + "/" + file; };
  if (c.kind == CommandKind::kTrain) files = {c.train.out, training_record_path(c.train.out)};
  if (c.kind == CommandKind::kEval)
    files = {in(c.eval.out, "summary.json"), in(c.eval.out, "variance.csv")};
  if (c.kind == CommandKind::kRollout && !c.rollout.html.empty()) files = {c.rollout.html};
  if (c.kind == CommandKind::kSweep)
    files = {in(c.sweep.out, "results.json"), in(c.sweep.out, "results.md")};
  if (c.kind == CommandKind::kDemo)
    files = {in(c.demo.out, "results.json"), in(c.demo.out, "results.md")};
  for (const std::string& file : files)
    for (const std::string& removed : nn::remove_stale_temporaries(file))
      err << name << ": removed " << removed << ", a temporary file of an interrupted write\n";
}
}  // namespace

int run_command(const ParsedCommand& c, std::ostream& out, std::ostream& err) noexcept {
  const std::string name = std::string("cvgnn ") + command_name(c.kind);
  try {
    if (c.kind == CommandKind::kHelp) {
      out << c.message;
      return kExitSuccess;
    }
    if (c.kind == CommandKind::kError) {
      err << c.message;
      return c.exit_code;
    }
    for (const auto& w : c.warnings) err << w << "\n";
    const std::string problem = check_paths(c);
    if (!problem.empty()) {
      err << name << ": " << problem << "\n";
      return kExitUsage;
    }
    // One cvgnn process per output for the whole run: a second one on the same output fails
    // at once ("... is in use by another cvgnn process (pid N)") instead of interleaving.
    const nn::FileLock output_lock = lock_output(c);
    remove_stale_temporaries(c, name, err);
    return run(c, out);
  } catch (const std::bad_alloc&) {
    try {
      err << name << ": out of memory: the run needed more memory than it could get; use fewer "
          << "agents, steps or episodes, or a smaller model\n";
    } catch (...) {
    }
  } catch (const std::exception& e) {
    try {
      err << name << ": " << e.what() << "\n";
    } catch (...) {
    }
  } catch (...) {
    try {
      err << name << ": failed with an unknown error\n";
    } catch (...) {
    }
  }
  return kExitFailure;
}

int command_main(int argc, char** argv) noexcept {
  std::vector<std::string> args;
  try {
    for (int i = 1; i < argc; ++i) args.emplace_back(argv[i]);
  } catch (...) {
    std::fputs("cvgnn: out of memory while reading the command line\n", stderr);
    return kExitFailure;
  }
  const ParsedCommand command = parse_command_line(args);
  // Under mpirun (docs/distributed.md) the work is spread over the ranks.
  if (launched_by_mpi()) return run_distributed_command(command, std::cout, std::cerr);
  return run_command(command, std::cout, std::cerr);
}

}  // namespace cvgnn::sim
