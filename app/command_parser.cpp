#include "cvgnn/app/command_parser.h"

#include <fcntl.h>
#include <limits.h>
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
#include <optional>
#include <sstream>
#include <thread>

#include "cvgnn/core/file_io.h"
#include "cvgnn/core/memory.h"
#include "cvgnn/core/thread_pool.h"
#include "cvgnn/nn/io/model_registry.h"
#include "cvgnn/nn/io/plugin.h"
#include "cvgnn/nn/optim/full_batch_optimizer.h"
#include "cvgnn/sim/eval/controller_names.h"
#include "cvgnn/sim/eval/gnn_policy.h"
#include "cvgnn/sim/eval/rollout_html.h"
#include "cvgnn/sim/limits.h"
#include "cvgnn/sim/train/training_recipe.h"

namespace cvgnn::app {

using namespace cvgnn::sim;  // the application is written in the library's terms
namespace {

namespace fs = std::filesystem;

// ---- limits (docs/reliability.md explains each) -----------------------------------

using namespace limits;  // the numeric ranges, shared with the Python API (sim/limits.h)
// Room left in a file name for the names the command makes from an output file (<out>.lock,
// <out>.training.json, the temporaries .<out>.tmp.XXXXXX and <out>.tmp.<pid>.<n>), and in a
// whole path for the files it writes under an output directory.
constexpr size_t kNameRoom = 40;
constexpr size_t kPathRoom = 256;
constexpr size_t kMaxFileName = NAME_MAX - kNameRoom;
constexpr size_t kMaxPath = PATH_MAX - kPathRoom;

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

// A bound as the help, the messages and docs/reliability.md print it: an integer in full, other
// values with 6 significant digits.
std::string bound_text(double x) {
  if (x == std::floor(x) && std::fabs(x) < 1e15) return std::to_string(static_cast<int64_t>(x));
  return readable(x);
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
  if (!text.empty() && (text[0] == '-' || text[0] == '+')) {
    const bool digits =
        text.size() > 1 && text.find_first_not_of("0123456789", 1) == std::string::npos;
    if (digits && text[0] == '-' && text.find_first_not_of('0', 1) != std::string::npos)
      usage(flag + ": " + as_typed(text) + " is negative" + need);
    if (digits)
      usage(flag + ": " + as_typed(text) + " is not an unsigned integer (write it without a sign)" +
            need);
  }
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
  const std::string need = " (need " + bound_text(range.lo) + (range.lo_open ? " < " : " <= ") +
                           name + " <= " + bound_text(range.hi) + ")";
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

// Ranges as the help and docs/reliability.md state them: "in [lo, hi]", "in (lo, hi]".
std::string range_text(int64_t lo, int64_t hi) {
  return "in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
}
std::string range_text(RealRange r) {
  return std::string("in ") + (r.lo_open ? "(" : "[") + bound_text(r.lo) + ", " + bound_text(r.hi) +
         "]";
}
const std::string kSeedRange = "in [0, 18446744073709551615]";

// What a path flag names: what it may hold depends on what the command makes of it.
enum class PathUse {
  kInput,
  kOutputFile,  // names are made from it: <out>.lock, <out>.training.json, temporaries
  kOutputDirectory,
};

// A path the kernel would refuse (a name longer than NAME_MAX, a path longer than PATH_MAX), once
// the command adds its own names to it, is a usage error naming the flag.
void check_path_text(const std::string& flag, const std::string& path, PathUse use) {
  if (path.empty()) usage(flag + ": the path is empty");
  if (path.find('\0') != std::string::npos) usage(flag + ": the path contains a NUL byte");
  if (path.size() > kMaxPath)
    usage(flag + ": the path is " + std::to_string(path.size()) + " bytes long, more than " +
          std::to_string(kMaxPath) + " (PATH_MAX " + std::to_string(PATH_MAX) +
          " less room for the files written under or beside it)");
  const size_t last_end = path.find_last_not_of('/');
  size_t at = 0;
  while (at < path.size()) {
    const size_t slash = std::min(path.find('/', at), path.size());
    const size_t length = slash - at;
    const bool file_name =
        use == PathUse::kOutputFile && last_end != std::string::npos && slash == last_end + 1;
    if (file_name && length > kMaxFileName)
      usage(flag + ": the file name " + as_typed(path.substr(at, length)) + " is " +
            std::to_string(length) + " bytes long, more than " + std::to_string(kMaxFileName) +
            " (NAME_MAX " + std::to_string(NAME_MAX) +
            " less room for the names made from it, such as <out>.training.json)");
    if (length > NAME_MAX)
      usage(flag + ": the name " + as_typed(path.substr(at, length)) + " is " +
            std::to_string(length) + " bytes long, more than NAME_MAX " + std::to_string(NAME_MAX));
    at = slash + 1;
  }
}

// Value options registered as text, converted by the functions above: CLI11's own conversion
// would wrap "-1" into 2^64 - 1 and report "abc" as out of range. A numeric flag is registered
// with its range, which its help states ("{range}" in the help, else appended) and its reading
// enforces, so the two cannot differ.
class Flags {
 public:
  explicit Flags(CLI::App* app) : app_(app) {}

  CLI::Option* add(const std::string& name, const std::string& help, const std::string& type,
                   const std::string& default_text = "") {
    CLI::Option* option = app_->add_option(name, values_[name], help)->type_name(type);
    if (!default_text.empty()) option->default_str(default_text);
    return option;
  }
  CLI::Option* add_integer(const std::string& name, const std::string& help, int64_t lo, int64_t hi,
                           const std::string& default_text = "", const std::string& why = "") {
    integer_ranges_[name] = {lo, hi, why};
    return add(name, with_range(help, range_text(lo, hi)), "INT", default_text);
  }
  CLI::Option* add_real(const std::string& name, const std::string& help, RealRange range,
                        const std::string& default_text = "") {
    real_ranges_[name] = range;
    return add(name, with_range(help, range_text(range)), "NUM", default_text);
  }
  CLI::Option* add_seed(const std::string& name, const std::string& help,
                        const std::string& default_text) {
    return add(name, with_range(help, kSeedRange), "UINT", default_text);
  }
  // A flag without a value: on when given (CLI11 also reads --name=true / --name=false).
  CLI::Option* add_switch(const std::string& name, const std::string& help) {
    return app_->add_flag(name, switches_[name], help);
  }

  bool given(const std::string& name) const { return app_->count(name) > 0; }
  // Whether this subcommand has the flag at all.
  bool defines(const std::string& name) const { return app_->get_option_no_throw(name) != nullptr; }
  bool on(const std::string& name) const { return switches_.at(name); }
  const std::string& text(const std::string& name) const { return values_.at(name); }

  void integer(const std::string& name, int64_t& target) const {
    const IntegerRange& r = integer_ranges_.at(name);
    if (given(name)) target = to_integer(name, text(name), r.lo, r.hi, r.why);
  }
  void integer(const std::string& name, int& target) const {
    int64_t value = target;
    integer(name, value);
    target = static_cast<int>(value);
  }
  void real(const std::string& name, double& target) const {
    if (given(name)) target = to_real(name, text(name), real_ranges_.at(name));
  }
  void seed(const std::string& name, uint64_t& target) const {
    if (given(name)) target = to_seed(name, text(name));
  }
  void path(const std::string& name, std::string& target, PathUse use) const {
    if (!given(name)) return;
    target = text(name);
    check_path_text(name, target, use);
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
  static std::string with_range(const std::string& help, const std::string& range) {
    const size_t at = help.find("{range}");
    if (at == std::string::npos) return help + ", " + range;
    return help.substr(0, at) + range + help.substr(at + 7);
  }
  struct IntegerRange {
    int64_t lo, hi;
    std::string why;
  };
  CLI::App* app_;
  std::map<std::string, std::string> values_;  // node-based: references stay valid
  std::map<std::string, bool> switches_;
  std::map<std::string, IntegerRange> integer_ranges_;
  std::map<std::string, RealRange> real_ranges_;
};

void add_env_flags(Flags& f) {
  const SwarmConfig defaults;
  f.add_integer(
      "--agents", "number of agents N, {range} (above 100 the reset places agents one at a time)",
      kMinAgents, kMaxAgents, "100", "the reset gives every agent 2 neighbours, so N >= 3");
  f.add_real("--radius", "communication radius R", {defaults.distance_floor, kMaxRadius, true},
             "1");
  f.add_real("--vmax", "reset velocity range", {0.0, kMaxSpeed, false}, "3");
  f.add_real("--umax", "actuator limit |u| <= umax", {0.0, kMaxSpeed, true}, "100");
  f.add_real("--sigma-frame", "body-frame noise per step [rad]", {0.0, kMaxSigmaFrame, false},
             "0.1");
  f.add_real("--dt", "time step [s]", {0.0, kMaxDt, true}, "0.01");
  f.add_switch("--tie-reset-to-radius",
               "the reset's degree check (2 neighbours within 1) and the potential's range D "
               "(1) follow --radius instead (SwarmConfig::tie_reset_to_radius)");
}

void read_env_flags(const Flags& f, SwarmConfig& env) {
  f.integer("--agents", env.num_agents);
  f.real("--radius", env.comm_radius);
  f.real("--vmax", env.vmax);
  f.real("--umax", env.u_max);
  f.real("--sigma-frame", env.sigma_frame);
  f.real("--dt", env.dt);
  if (f.on("--tie-reset-to-radius")) {
    env.tie_reset_to_radius();
    if (!(env.reset_min_distance < env.reset_degree_radius))
      usage("--tie-reset-to-radius: the reset would need 2 neighbours within --radius " +
            readable(env.comm_radius) + " of every agent, no two closer than " +
            readable(env.reset_min_distance) + "; give a radius above " +
            readable(env.reset_min_distance));
  }
  env.choose_reset_for_size();
}

const char* const kTaskHelp =
    "the task: flocking (the paper's), formation (distance-only formation control), goal "
    "(flocking to a goal a few agents know) or nbody (charged N-body prediction); docs/tasks.md";

void add_task_flags(Flags& f) {
  f.add("--task", kTaskHelp, "NAME", "flocking");
  f.add("--observation",
        "engineered (the task's features) or raw (relative positions and velocities as edge "
        "attributes; for a model such as tensor_product)",
        "MODE", "engineered");
}

// Steps of one episode when --steps is not given: 2 s of the swarm tasks, 10 s of formation
// control, 1 s of N-body dynamics.
int64_t default_task_steps(const std::string& task) {
  return task == "nbody" ? 100 : 200;
}

// --task and --observation into p.task; `env` (the swarm flags) goes to the swarm tasks, and
// the formation and N-body tasks refuse the swarm flags other than --agents.
void read_task_flags(const Flags& f, ParsedCommand& p, const SwarmConfig& env,
                     const std::string& command) {
  const auto given = [&](const std::string& flag) { return f.defines(flag) && f.given(flag); };
  p.task.name = given("--task") ? f.text("--task") : "flocking";
  const auto& names = sim::task_names();
  if (std::find(names.begin(), names.end(), p.task.name) == names.end())
    usage("--task: " + as_typed(p.task.name) +
          " is not a task (flocking, formation, goal or nbody)");
  if (given("--observation")) {
    try {
      p.task.observation = sim::parse_observation_mode(f.text("--observation"));
    } catch (const core::Error& e) {
      usage("--observation: " + std::string(e.what()));
    }
  }
  p.task_pipeline =
      p.task.name != "flocking" || p.task.observation != sim::ObservationMode::kEngineered;
  p.task.swarm = env;
  if (given("--agents")) p.task.num_agents = env.num_agents;
  const bool swarm_task = p.task.name == "flocking" || p.task.name == "goal";
  if (!swarm_task)
    for (const char* flag :
         {"--radius", "--vmax", "--umax", "--sigma-frame", "--dt", "--tie-reset-to-radius"})
      if (given(flag))
        usage("cvgnn " + command + ": " + flag +
              " is a flag of the swarm tasks (flocking, goal); " + "the " + p.task.name +
              " task has its own parameters (docs/tasks.md)");
  if (p.task_pipeline) {
    try {
      sim::make_task(p.task);
    } catch (const core::Error& e) {
      usage("cvgnn " + command + " --task " + p.task.name + ": " + e.what());
    }
  }
}

// --controller: "nominal", "decentralized" or "oracle:L" (controller_names.h).
void read_controller(const Flags& f, std::string& controller) {
  if (!f.given("--controller")) return;
  controller = f.text("--controller");
  std::optional<ControllerSpec> spec;
  try {
    spec = parse_controller_name(controller);
  } catch (const core::Error&) {
  }
  if (!spec) usage("--controller: " + as_typed(controller) + " is not " + kControllerNames);
}

// The training recipe and its options (training_recipe.h), for train and sweep. --recipe sets
// every training option; each flag given then overrides one.
void add_recipe_flags(Flags& f) {
  std::string names;
  for (const std::string& n : recipe_names()) names += (names.empty() ? "" : " or ") + n;
  f.add("--recipe",
        names + ": the training options, each overridden by its own flag (docs/results.md)", "NAME",
        kDefaultRecipe);
  f.add_real("--beta-decay",
             "the expert acts with probability max(decay^e, --beta-min) in episode e",
             {0.0, 1.0, true}, "the recipe's");
  f.add_real("--beta-min", "beta's floor", {0.0, 1.0, false}, "the recipe's");
  f.add("--buffer",
        "replay buffer: the last N transitions (swarm states), N >= 1, or all (DAgger's "
        "aggregated data set)",
        "N|all", "the recipe's");
  f.add("--lr-schedule", "constant or cosine (to --lr-final-factor x lr at the last update)",
        "TEXT", "the recipe's");
  f.add_real("--lr-final-factor", "the cosine schedule's last rate / lr", {0.0, 1.0, false},
             "the recipe's");
  f.add_real("--grad-clip", "clip gradients to this global norm (0: off)",
             {0.0, kMaxGradClip, false}, "the recipe's");
  f.add_integer("--validate-every",
                "keep the weights with the best validation score, scored every K episodes (0: off)",
                0, kMaxTrainEpisodes, "the recipe's");
  f.add_integer("--validation-episodes", "validation episodes per score", 1, kMaxValidationEpisodes,
                "the recipe's");
  f.add("--selection-metric",
        "what selection minimises over the validation episodes: cost, final-variance or "
        "late-log-variance (mean ln variance over the last second)",
        "TEXT", "the recipe's");
  // The range with the default recipe's validation episodes: validation seeds stay below the
  // test seeds.
  f.add("--validation-seed",
        "first validation seed, in [0, " +
            std::to_string(kFirstTestSeed - uint64_t(DaggerConfig{}.validation_episodes)) +
            "] (at most " + std::to_string(kFirstTestSeed) +
            " - --validation-episodes: validation seeds stay below the test seeds)",
        "UINT", std::to_string(kFirstValidationSeed));
}

// The recipe named by --recipe applied to `c` (whose arch is set): its learning rate, unless
// --lr was given (`lr_given`), and every option its flag does not override. Returns the recipe's
// name.
std::string read_recipe_flags(const Flags& f, DaggerConfig& c, bool lr_given) {
  std::string recipe = kDefaultRecipe;
  f.choice("--recipe", recipe, recipe_names());
  const double lr = c.learning_rate;
  apply_recipe(c, recipe);
  if (lr_given) c.learning_rate = lr;
  f.real("--beta-decay", c.beta_decay);
  f.real("--beta-min", c.beta_min);
  if (f.given("--buffer")) {
    const std::string& text = f.text("--buffer");
    c.buffer_capacity = text == "all" ? kAggregateAll
                                      : to_integer("--buffer", text, 1, kMaxBufferTransitions,
                                                   "a number of transitions, or all");
  }
  f.choice("--lr-schedule", c.lr_schedule, {"constant", "cosine"});
  f.real("--lr-final-factor", c.lr_final_factor);
  f.real("--grad-clip", c.grad_clip_norm);
  f.integer("--validate-every", c.validate_every);
  f.integer("--validation-episodes", c.validation_episodes);
  f.choice("--selection-metric", c.selection_metric,
           {"cost", "final-variance", "late-log-variance"});
  f.seed("--validation-seed", c.validation_first_seed);
  const uint64_t last_first = kFirstTestSeed - uint64_t(c.validation_episodes);
  if (c.validation_first_seed > last_first)
    usage("--validation-seed: " + std::to_string(c.validation_first_seed) + " with " +
          (f.given("--validation-episodes") ? "--validation-episodes " : "the recipe's ") +
          std::to_string(c.validation_episodes) +
          " validation episodes reaches the test seeds (from " + std::to_string(kFirstTestSeed) +
          "); need a seed in [0, " + std::to_string(last_first) + "]");
  return recipe;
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

void check_memory(ParsedCommand& p, const std::string& command, double bytes,
                  const std::string& how, const std::string& advice) {
  const double limit = core::usable_memory_bytes();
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
  const double degree = c.env.expected_degree();
  // Per agent: state, theta and exp(i theta), features, label; per edge: two int32 indices.
  const double buffer = static_cast<double>(c.buffer_transitions()) * n * (176.0 + 8.0 * degree);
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
    // Controllers, and "oracle:..." entries, which must be oracles; anything else is a model file.
    std::optional<ControllerSpec> controller;
    try {
      controller = parse_controller_name(item);
    } catch (const core::Error&) {
      usage("--compare: " + as_typed(item) +
            " is not an L-hop oracle: need oracle:L with L an integer from 1 to " +
            std::to_string(kMaxOracleHops) + " (write ./" + item + " for a model file)");
    }
    if (!controller) check_path_text("--compare", item, PathUse::kInput);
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
const std::string kThreadsHelp = "threads, {range} (default: CVGNN_NUM_THREADS, else all)";

// --plugin PATH and --plugin=PATH, anywhere and any number of times: each shared object is
// loaded (nn/io/plugin.h) before the rest is read, so that --arch and model files know the
// architectures it registers. Returns the arguments without them.
std::vector<std::string> load_plugins(const std::vector<std::string>& args) {
  std::vector<std::string> rest;
  for (size_t k = 0; k < args.size(); ++k) {
    std::string path;
    if (args[k] == "--plugin") {
      if (k + 1 == args.size() || args[k + 1].empty())
        usage("--plugin: give the path of a shared object of architectures (nn/io/plugin.h)");
      path = args[++k];
    } else if (args[k].rfind("--plugin=", 0) == 0) {
      path = args[k].substr(9);
      if (path.empty()) usage("--plugin: the path is empty");
    } else {
      rest.push_back(args[k]);
      continue;
    }
    // dlopen reads a name without '/' as a library to search for; a file here is a file.
    if (path.find('/') == std::string::npos) path = "./" + path;
    try {
      nn::load_plugin(path);
    } catch (const core::Error& e) {
      usage("--plugin: " + std::string(e.what()));
    }
  }
  return rest;
}

ParsedCommand parse(const std::vector<std::string>& given_args) {
  ParsedCommand p;
  const std::vector<std::string> args = load_plugins(given_args);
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
  // Listed for --help; load_plugins has taken every --plugin out of `args` already.
  std::vector<std::string> plugin_paths;
  app.add_option("--plugin", plugin_paths,
                 "load a shared object of user architectures first (nn/io/plugin.h); may be "
                 "given several times, before or after the subcommand")
      ->type_name("PATH");

  auto* train_cmd =
      app.add_subcommand("train", "train a model by DAgger imitation of the nominal controller");
  Flags train(train_cmd);
  train.add("--arch", "invariant, baseline, or an architecture a --plugin registers", "TEXT")
      ->required();
  train.add_integer("--layers", "GNN layers L", 1, kMaxLayers)->required();
  train.add_integer("--width", "hidden width W", 1, kMaxWidth)->required();
  train.add_integer("--episodes", "DAgger episodes", 0, kMaxTrainEpisodes, "400");
  train.add_seed("--seed", "training seed", "1");
  train.add_real("--lr", "Adam learning rate", {0.0, kMaxLearningRate, true},
                 "the recipe's: 0.003, the baseline's 0.001");
  train.add_real("--action-scale", "the model predicts u / scale",
                 {kMinActionScale, kMaxActionScale, false}, "10");
  train.add("--optimizer",
            "adam or nlopt:<ALGORITHM>, a gradient-based NLopt algorithm (e.g. nlopt:LD_LBFGS)",
            "TEXT", "adam");
  train.add_integer("--updates", "updates per episode", 0, kMaxUpdates, "200");
  train.add_integer("--batch", "transitions per minibatch, {range}", 1, kMaxBatch, "20");
  train.add("--out", "model file to write (and <out>.training.json)", "FILE")->required();
  train.add("--checkpoint", "checkpoint directory", "DIR");
  train.add_integer("--checkpoint-every", "episodes between checkpoints", 1, kMaxTrainEpisodes,
                    "10");
  train_cmd->add_flag("--resume", p.train.resume, "continue from the checkpoint in --checkpoint");
  std::vector<std::string> arch_options;
  train_cmd
      ->add_option("--option", arch_options,
                   "a spec option of the architecture's models, KEY=VALUE (e.g. heads=4); may be "
                   "given several times; not for invariant or baseline")
      ->type_name("KEY=VALUE");
  add_recipe_flags(train);
  train.add_integer("--threads", kThreadsHelp, 1, core::kMaxThreads);
  add_task_flags(train);
  train.add_integer("--steps", "steps per episode", 1, kMaxSteps, "the task's: 200, nbody 100");
  train.add_integer("--agents", "number of agents N (default: the task's)", kMinAgents, kMaxAgents);

  auto* eval_cmd =
      app.add_subcommand("eval", "evaluate a model or a controller on the test episodes");
  Flags eval(eval_cmd);
  auto* model_opt = eval.add("--model", "model file", "FILE");
  const std::string controller_help =
      "nominal, decentralized, or oracle:L (the nominal law with the mean velocity over each "
      "agent's L-hop neighbourhood, L = 1.." +
      std::to_string(kMaxOracleHops) + ")";
  auto* ctrl_opt = eval.add("--controller", controller_help, "TEXT");
  model_opt->excludes(ctrl_opt);
  eval.add_integer("--episodes", "test episodes", 1, kMaxEvalEpisodes, "50");
  eval.add_integer("--steps", "steps per episode", 1, kMaxSteps, "200");
  eval.add_seed("--seed", "first test seed, {range} (the last, seed + episodes - 1, too)",
                std::to_string(kFirstTestSeed));
  eval.add_integer("--threads", kThreadsHelp + "; episodes run side by side", 1, core::kMaxThreads);
  eval.add_integer("--bounds",
                   "also evaluate the nominal controller and the oracles oracle:1..oracle:K on "
                   "the same seeds, and write bounds.json (off by default); K {range}",
                   1, kMaxBoundsHops);
  eval.add("--out", "output directory (summary.json, variance.csv, bounds.json)", "DIR")
      ->required();
  add_env_flags(eval);
  add_task_flags(eval);

  auto* roll_cmd = app.add_subcommand(
      "rollout",
      "one episode: its trajectory (CSV, streamed to disk) and/or a viewer page (--html)");
  Flags roll(roll_cmd);
  auto* rmodel = roll.add("--model", "model file", "FILE");
  auto* rctrl = roll.add("--controller", controller_help, "TEXT");
  rmodel->excludes(rctrl);
  roll.add_integer("--steps", "steps", 1, kMaxSteps, "200");
  roll.add_seed("--seed", "episode seed", std::to_string(kFirstTestSeed));
  roll.add("--out", "trajectory CSV to write", "FILE");
  roll.add("--html", "viewer page to write (self-contained HTML)", "FILE");
  roll.add_integer("--html-every", "the page keeps every K-th step (and the last)", 1, kMaxSteps,
                   "1");
  roll.add("--compare",
           "comma-separated controllers (nominal, decentralized, oracle:L) and model files "
           "shown side by side on the --html page, all from the same seed",
           "LIST")
      ->excludes(rmodel)
      ->excludes(rctrl);
  roll.add_integer("--threads", kThreadsHelp, 1, core::kMaxThreads);
  add_env_flags(roll);
  add_task_flags(roll);

  auto* sweep_cmd = app.add_subcommand(
      "sweep", "the paper's experiments: 18 models, extended run, reduced radius");
  Flags sweep(sweep_cmd);
  sweep.add("--out", "experiment directory", "DIR")->required();
  sweep.add_integer("--jobs",
                    "models trained at once, each on one thread, {range} (1: one on all --threads)",
                    1, kMaxJobs, "2");
  sweep.add_integer("--episodes", "DAgger episodes per model", 0, kMaxTrainEpisodes, "400");
  sweep.add_integer("--updates", "Adam updates per episode", 0, kMaxUpdates, "200");
  sweep.add_integer("--test-episodes", "test episodes", 1, kMaxSweepTestEpisodes, "50");
  sweep.add_integer("--threads", kThreadsHelp + "; evaluation and --jobs 1 training", 1,
                    core::kMaxThreads);
  sweep.add_seed("--seed", "training seed, {range} (the last, seed + seeds - 1, too)", "1");
  sweep.add_integer("--seeds",
                    "training seeds per configuration, {range}: seed, seed + 1, ... (models "
                    "<config>.json, <config>_s1.json, ...)",
                    1, kMaxSeeds, std::to_string(kDefaultSweepSeeds));
  sweep.add_real("--lr", "Adam learning rate", {0.0, kMaxLearningRate, true},
                 "the recipe's invariant rate, 0.003");
  sweep.add_real("--baseline-lr",
                 "Adam learning rate of the baseline models (default: --lr when given, else the "
                 "recipe's, 0.001)",
                 {0.0, kMaxLearningRate, true});
  add_recipe_flags(sweep);
  sweep.add("--task",
            std::string(kTaskHelp) +
                "; any but flocking runs that task's grid (invariant and baseline at 2x16 "
                "and 3x32, and for flocking and formation the raw-observation "
                "tensor_product model)",
            "NAME", "flocking");
  sweep.add_integer("--steps", "steps per training episode", 1, kMaxSteps,
                    "the task's: 200, nbody 100");
  sweep.add_switch("--task-grid",
                   "run the task grid for flocking too, instead of the paper's sweep");

  auto* demo_cmd =
      app.add_subcommand("demo", "train 2x8 invariant and baseline models briefly, compare, plot");
  Flags demo(demo_cmd);
  demo.add("--out", "experiment directory", "DIR", "results/demo");
  demo.add_integer("--episodes", "DAgger episodes per model", 0, kMaxTrainEpisodes, "150");
  demo.add_integer("--test-episodes", "test episodes", 1, kMaxSweepTestEpisodes, "50");
  demo.add_integer("--threads", kThreadsHelp, 1, core::kMaxThreads);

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
    train.integer("--threads", p.threads);
    DaggerConfig& c = p.train.dagger;
    for (const std::string& text : arch_options) {
      try {
        auto [key, value] = parse_spec_option(text);
        if (!c.arch_options.emplace(key, value).second)
          usage("--option: " + key + " is given twice");
      } catch (const core::Error& e) {
        usage("--option: " + std::string(e.what()));
      }
    }
    if (train.given("--arch")) {
      c.arch = train.text("--arch");
      if (!nn::is_registered_architecture(c.arch)) {
        std::string names;
        for (const auto& name : nn::registered_architectures())
          names += (names.empty() ? "" : ", ") + name;
        usage("--arch: " + as_typed(c.arch) + " is not a registered architecture (registered: " +
              names + "; --plugin PATH loads a shared object of others)");
      }
    }
    train.integer("--layers", c.layers);
    train.integer("--width", c.width);
    train.integer("--episodes", c.episodes);
    train.seed("--seed", c.seed);
    train.real("--lr", c.learning_rate);
    train.real("--action-scale", c.action_scale);
    if (train.given("--optimizer")) {
      c.optimizer = train.text("--optimizer");
      const bool nlopt = c.optimizer.rfind("nlopt:", 0) == 0;
      if (c.optimizer != "adam" && !nlopt)
        usage("--optimizer: " + as_typed(c.optimizer) +
              " is not adam or nlopt:<ALGORITHM> (e.g. nlopt:LD_LBFGS)");
      // Checked here, not when training starts: no checkpoint directory is made for a name
      // NLopt does not know.
      const std::string problem =
          nlopt ? nn::full_batch_algorithm_problem(c.optimizer.substr(6)) : "";
      if (!problem.empty())
        usage("--optimizer: " + as_typed(c.optimizer) + ": " + problem +
              " (e.g. nlopt:LD_LBFGS, nlopt:LD_MMA)");
    }
    train.integer("--updates", c.updates_per_episode);
    train.integer("--batch", c.batch_size);
    train.path("--out", p.train.out, PathUse::kOutputFile);
    train.path("--checkpoint", p.train.checkpoint_dir, PathUse::kOutputDirectory);
    train.integer("--checkpoint-every", c.checkpoint_every);
    read_recipe_flags(train, c, train.given("--lr"));
    train.integer("--agents", c.env.num_agents);
    c.env.choose_reset_for_size();
    read_task_flags(train, p, c.env, "train");
    p.task_steps = default_task_steps(p.task.name);
    train.integer("--steps", p.task_steps);
    c.steps = p.task_steps;
    if (p.task_pipeline) {
      for (const char* flag : {"--checkpoint", "--resume", "--optimizer", "--action-scale"})
        if (train.given(flag))
          usage(std::string("cvgnn train: ") + flag +
                " is for the flocking task's own trainer "
                "(engineered features); the " +
                p.task.name + " task's trainer has none");
    }
    if (p.train.resume && p.train.checkpoint_dir.empty())
      usage("cvgnn train: --resume needs --checkpoint DIR (the checkpoint to continue from)");
    validated("cvgnn train", [&] { c.validate(); });
    double parameters = 0;
    const double bytes = train_bytes(c, &parameters);
    check_memory(p, "train", bytes,
                 readable(parameters) + " parameters, a replay buffer of " +
                     std::to_string(c.buffer_transitions()) + " swarm states",
                 "use a smaller --width, --layers, --batch or --buffer");
    p.kind = CommandKind::kTrain;
  } else if (eval_cmd->parsed() || roll_cmd->parsed()) {
    const bool is_eval = eval_cmd->parsed();
    const Flags& f = is_eval ? eval : roll;
    const std::string name = is_eval ? "eval" : "rollout";
    f.integer("--threads", p.threads);
    std::string model, controller;
    f.path("--model", model, PathUse::kInput);
    read_controller(f, controller);
    std::vector<std::string> compare;
    if (!is_eval) compare = read_compare_list(roll);
    if (compare.empty() && model.empty() == controller.empty())
      usage("cvgnn " + name +
            ": give --model MODEL or --controller nominal|decentralized|oracle:L" +
            (is_eval ? "" : " (or --compare LIST with --html)"));
    SwarmConfig env;
    read_env_flags(f, env);
    validated("cvgnn " + name, [&] { env.validate(); });
    read_task_flags(f, p, env, name);
    if (p.task_pipeline) {
      if (!controller.empty() && controller != "nominal")
        usage("cvgnn " + name + ": --controller " + as_typed(controller) +
              " is for the flocking "
              "task; the " +
              p.task.name + " task's controller is its expert, --controller nominal");
      if (is_eval && f.given("--bounds")) usage("cvgnn eval: --bounds is for the flocking task");
      for (const std::string& actor : compare)
        if (actor != "nominal" && parse_controller_name(actor))
          usage("cvgnn rollout: --compare " + as_typed(actor) + " is for the flocking task; the " +
                p.task.name + " task's pages compare its expert (nominal) and model files");
    }
    RolloutOptions options;
    f.integer("--steps", options.steps);
    const double n = static_cast<double>(env.num_agents);
    if (is_eval) {
      EvalCommand& e = p.eval;
      e.model = model;
      e.controller = controller;
      e.env = env;
      e.options = options;
      e.options.record_min_distance = false;
      f.integer("--episodes", e.episodes);
      f.integer("--bounds", e.bounds);
      f.seed("--seed", e.first_seed);
      if (e.first_seed > std::numeric_limits<uint64_t>::max() - uint64_t(e.episodes - 1))
        usage("--seed: " + std::to_string(e.first_seed) + " + " + std::to_string(e.episodes) +
              " episodes passes the largest seed 18446744073709551615");
      e.threads = p.threads;
      f.path("--out", e.out, PathUse::kOutputDirectory);
      // Per (episode, step): four recorded series (32 B), their copy in the summary, the CSV
      // text and the JSON (about 48 B); with --bounds, the records of one reference run too.
      const double records = static_cast<double>(e.episodes) *
                             static_cast<double>(e.options.steps) * 88.0 * (e.bounds > 0 ? 2 : 1);
      const double threads = static_cast<double>(std::min<int64_t>(e.threads, e.episodes));
      check_memory(p, "eval", records + threads * env.memory_bytes(),
                   std::to_string(e.episodes) + " episodes x " + std::to_string(e.options.steps) +
                       " steps x " + (e.bounds > 0 ? "176" : "88") + " B of records, and " +
                       readable(threads) + " swarms of " + readable(n) + " agents",
                   "use fewer --episodes, --steps or --agents");
      p.kind = CommandKind::kEval;
    } else {
      RolloutCommand& r = p.rollout;
      r.model = model;
      r.controller = controller;
      r.env = env;
      r.options = options;
      f.seed("--seed", r.seed);
      f.path("--out", r.out, PathUse::kOutputFile);
      f.path("--html", r.html, PathUse::kOutputFile);
      f.integer("--html-every", r.html_every);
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
      double bytes = env.memory_bytes();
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
    sweep.path("--out", s.out, PathUse::kOutputDirectory);
    sweep.integer("--jobs", s.jobs);
    sweep.integer("--episodes", s.episodes);
    sweep.integer("--updates", s.base.updates_per_episode);
    sweep.integer("--test-episodes", s.test_episodes);
    sweep.integer("--threads", p.threads);
    s.threads = p.threads;
    sweep.seed("--seed", s.base.seed);
    s.seeds = kDefaultSweepSeeds;
    sweep.integer("--seeds", s.seeds);
    if (s.base.seed > std::numeric_limits<uint64_t>::max() - uint64_t(s.seeds - 1))
      usage("--seeds: " + std::to_string(s.base.seed) + " + " + std::to_string(s.seeds - 1) +
            " passes the largest seed 18446744073709551615");
    sweep.real("--lr", s.base.learning_rate);
    const std::string recipe = read_recipe_flags(sweep, s.base, sweep.given("--lr"));
    // The baseline's rate: --baseline-lr, else --lr when given, else the recipe's.
    s.baseline_learning_rate = 0.0;  // the invariant models' rate
    if (!sweep.given("--lr")) {
      DaggerConfig baseline = s.base;
      baseline.arch = "baseline";
      apply_recipe(baseline, recipe);
      if (baseline.learning_rate != s.base.learning_rate)
        s.baseline_learning_rate = baseline.learning_rate;
    }
    sweep.real("--baseline-lr", s.baseline_learning_rate);
    read_task_flags(sweep, p, s.base.env, "sweep");
    if (sweep.on("--task-grid")) p.task_pipeline = true;
    p.task_steps = default_task_steps(p.task.name);
    sweep.integer("--steps", p.task_steps);
    s.base.steps = p.task_steps;
    validated("cvgnn sweep", [&] { s.base.validate(); });
    p.kind = CommandKind::kSweep;
  } else if (demo_cmd->parsed()) {
    DemoOptions& d = p.demo;
    demo.path("--out", d.out, PathUse::kOutputDirectory);
    demo.integer("--episodes", d.episodes);
    demo.integer("--test-episodes", d.test_episodes);
    demo.integer("--threads", p.threads);
    d.threads = p.threads;
    p.kind = CommandKind::kDemo;
  }
  if (p.kind == CommandKind::kError)
    usage("give a subcommand: train, eval, rollout, sweep or demo");
  p.exit_code = kExitSuccess;
  return p;
}

// "cvgnn eval: " for messages about a known subcommand's flags, else "cvgnn: ".
std::string message_prefix(const std::vector<std::string>& args) {
  for (const auto& s : kSubcommands)
    if (!args.empty() && args[0] == s) return "cvgnn " + s + ": ";
  return "cvgnn: ";
}

}  // namespace

std::string readable_bytes(double bytes) {
  return core::readable_bytes(bytes);
}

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

}  // namespace cvgnn::app
