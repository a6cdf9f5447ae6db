#include "cvgnn/app/command_runner.h"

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

#include "cvgnn/app/command_parser.h"
#include "cvgnn/app/demo.h"
#include "cvgnn/app/task_command.h"
#include "cvgnn/core/file_io.h"
#include "cvgnn/core/thread_pool.h"
#include "cvgnn/nn/optim/full_batch_optimizer.h"
#include "cvgnn/sim/eval/controller_names.h"
#include "cvgnn/sim/eval/feasibility_bounds.h"
#include "cvgnn/sim/eval/gnn_policy.h"
#include "cvgnn/sim/eval/rollout_html.h"
#include "cvgnn/sim/limits.h"

namespace cvgnn::app {

using namespace cvgnn::sim;  // the application is written in the library's terms
namespace {
namespace fs = std::filesystem;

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

// Whether a --compare entry is a controller ("nominal", "decentralized", "oracle:L"; an
// "oracle:..." entry always is, the parser checked its L) rather than a model file.
bool names_controller(const std::string& actor) {
  try {
    return parse_controller_name(actor).has_value();
  } catch (const core::Error&) {
    return true;
  }
}

// The page's actors in order, each with whether it is a model file: the --compare list
// (controllers, names_controller, and model files), or the one --model / --controller.
std::vector<std::pair<std::string, bool>> page_actors(const RolloutCommand& r) {
  std::vector<std::pair<std::string, bool>> actors;
  for (const std::string& a : r.compare) actors.emplace_back(a, !names_controller(a));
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

// `cvgnn eval --bounds K`: each reference and the evaluated run's ratios against it.
void print_bounds(const FeasibilityBounds& b, const EvaluationRun& run, const std::string& path,
                  std::ostream& out) {
  const BoundRatios r = bound_ratios(b, run.summary);
  // A ratio over a reference of 0 is NaN (left out of bounds.json).
  const auto ratio = [](double x) {
    std::ostringstream text;
    if (std::isnan(x))
      text << "none (the reference is 0)";
    else
      text << x;
    return text.str();
  };
  const auto line = [&](const ReferenceResult& ref, double variance_ratio, double cost_ratio) {
    out << "  " << ref.name << ": final variance " << ref.final_variance.mean << " +- "
        << ref.final_variance.std << ", cost " << ref.cost.mean << " +- " << ref.cost.std << "; "
        << run.name << " / " << ref.name << ": " << ratio(variance_ratio) << " (final variance), "
        << ratio(cost_ratio) << " (cost)\n";
  };
  out << "feasibility references on the same seeds:\n";
  line(b.nominal, r.final_variance_over_nominal, r.cost_over_nominal);
  for (size_t k = 0; k < b.oracles.size(); ++k)
    line(b.oracles[k], r.final_variance_over_oracle[k], r.cost_over_oracle[k]);
  const ResetComponentsSummary& c = b.reset_components;
  out << "  component floor at the reset: " << c.floor.mean << " +- " << c.floor.std << " ("
      << c.components.mean << " components, " << c.isolated.mean
      << " isolated agents per episode); " << run.name
      << " / floor: " << ratio(r.final_variance_over_floor) << " (final variance)\n";
  out << "wrote " << path << "\n";
}

int run(const ParsedCommand& c, std::ostream& out) {
  if (c.threads >= 1) core::set_num_threads(c.threads);
  if (c.task_pipeline && c.kind != CommandKind::kDemo) {
    run_task_command(c, out);
    return kExitSuccess;
  }
  switch (c.kind) {
    case CommandKind::kTrain:
      train_model(c.train);
      out << "wrote " << c.train.out << " and " << training_record_path(c.train.out) << "\n";
      break;
    case CommandKind::kEval: {
      const EvalCommand& e = c.eval;
      const bool is_model = !e.model.empty();
      const std::vector<uint64_t> seeds = test_seeds(e.first_seed, e.episodes);
      const EvaluationRun run = evaluate_named(is_model ? e.model : e.controller, is_model, e.env,
                                               seeds, e.options, e.threads);
      std::optional<FeasibilityBounds> bounds;
      if (e.bounds > 0)
        bounds = feasibility_bounds(e.env, seeds, static_cast<int>(e.bounds), e.options, e.threads);
      // A bounds.json of an earlier run in this directory does not describe this one.
      const std::string bounds_path = (fs::path(e.out) / "bounds.json").string();
      const fs::file_status old_bounds = fs::symlink_status(bounds_path);
      if (fs::is_regular_file(old_bounds) || fs::is_symlink(old_bounds)) fs::remove(bounds_path);
      write_evaluation(run, e.out,
                       is_model
                           ? std::vector<std::pair<std::string, std::string>>{{"model", e.model}}
                           : std::vector<std::pair<std::string, std::string>>{});
      if (bounds) write_feasibility_bounds(*bounds, run, bounds_path);
      out << run.name << ": final variance " << run.summary.final_variance.mean << " +- "
          << run.summary.final_variance.std << ", cost " << run.summary.cost.mean << " +- "
          << run.summary.cost.std << " over " << run.summary.episodes << " episodes ("
          << reset_rejection_name(e.env.reset_rejection) << " reset); wrote " << e.out
          << "/summary.json\n";
      if (bounds) print_bounds(*bounds, run, bounds_path, out);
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
        result =
            rollout(r.env, r.seed, make_controller(r.env, controller_spec(r.controller)), options);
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

core::FileLock lock_output(const ParsedCommand& c) {
  switch (c.kind) {
    case CommandKind::kTrain:
      return core::FileLock::output(c.train.out);
    case CommandKind::kEval:
      return core::FileLock::directory(c.eval.out);
    case CommandKind::kRollout:
      return core::FileLock::output(c.rollout.out.empty() ? c.rollout.html : c.rollout.out);
    case CommandKind::kSweep:
      return core::FileLock::directory(c.sweep.out);
    case CommandKind::kDemo:
      return core::FileLock::directory(c.demo.out);
    default:
      throw core::Error("no output to lock");
  }
}

// `code`, or a failure when what was written to `out` or `err` did not all arrive: a report
}  // namespace

// that was not seen (stdout on a full disk, a closed pipe) is not a success.
int check_written(int code, const std::string& name, std::ostream& out, std::ostream& err) {
  errno = 0;
  out.flush();
  const int out_error = errno;
  if (!out) {
    err << name << ": cannot write to standard output"
        << (out_error != 0 ? std::string(": ") + errno_text(out_error) : std::string()) << "\n";
    err.flush();
    return code == kExitSuccess ? kExitFailure : code;
  }
  err.flush();
  if (!err) return code == kExitSuccess ? kExitFailure : code;
  return code;
}

// Under the output's lock no other cvgnn writes these files, so temporaries of their atomic

namespace {
// writes (core::write_file_atomically) are left by an interrupted run and can go.
void remove_stale_temporaries(const ParsedCommand& c, const std::string& name, std::ostream& err) {
  std::vector<std::string> files;
  const auto in = [](const std::string& dir, const char* file) { return dir + "/" + file; };
  if (c.kind == CommandKind::kTrain) files = {c.train.out, training_record_path(c.train.out)};
  if (c.kind == CommandKind::kEval)
    files = {in(c.eval.out, "summary.json"), in(c.eval.out, "variance.csv"),
             in(c.eval.out, "bounds.json"), in(c.eval.out, "error.csv")};
  if (c.kind == CommandKind::kRollout && c.task_pipeline) files = {c.rollout.out};
  if (c.kind == CommandKind::kRollout && !c.rollout.html.empty()) files = {c.rollout.html};
  if (c.kind == CommandKind::kSweep)
    files = {in(c.sweep.out, "results.json"), in(c.sweep.out, "results.md")};
  if (c.kind == CommandKind::kDemo)
    files = {in(c.demo.out, "results.json"), in(c.demo.out, "results.md")};
  for (const std::string& file : files)
    for (const std::string& removed : core::remove_stale_temporaries(file))
      err << name << ": removed " << removed << ", a temporary file of an interrupted write\n";
}
}  // namespace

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
      std::vector<std::string> files = {"summary.json", "variance.csv"};
      if (c.task_pipeline) files = {"summary.json", "error.csv"};
      if (c.eval.bounds > 0) files.push_back("bounds.json");
      return check_output_directory("--out", c.eval.out, files);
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

int run_command(const ParsedCommand& c, std::ostream& out, std::ostream& err) noexcept {
  const std::string name = c.kind == CommandKind::kHelp || c.kind == CommandKind::kError
                               ? std::string("cvgnn")
                               : std::string("cvgnn ") + command_name(c.kind);
  try {
    if (c.kind == CommandKind::kHelp) {
      out << c.message;
      return check_written(kExitSuccess, name, out, err);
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
    const core::FileLock output_lock = lock_output(c);
    remove_stale_temporaries(c, name, err);
    return check_written(run(c, out), name, out, err);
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

}  // namespace cvgnn::app
