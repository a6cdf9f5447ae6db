#include "cvgnn/app/distributed_command.h"

#include <iostream>
#include <optional>

#include "cvgnn/app/command_runner.h"
#include "cvgnn/app/demo.h"
#include "cvgnn/app/task_command.h"
#include "cvgnn/core/file_io.h"
#include "cvgnn/core/thread_pool.h"
#include "cvgnn/sim/distributed/distributed_evaluation.h"
#include "cvgnn/sim/distributed/distributed_sweep.h"
#include "cvgnn/sim/distributed/distributed_training.h"

namespace cvgnn::app {

using namespace cvgnn::sim;  // the application is written in the library's terms
namespace {

// Rank 0 checks the paths and locks the output; every rank learns whether that worked.
std::string check_on_root(const ParsedCommand& c, const MpiContext& context,
                          std::optional<core::FileLock>& lock, const std::string& lock_directory,
                          const std::string& lock_file) {
  std::string problem;
  if (context.is_root()) {
    try {
      problem = check_paths(c);
      if (problem.empty()) {
        if (!lock_directory.empty()) lock.emplace(core::FileLock::directory(lock_directory));
        if (!lock_file.empty()) lock.emplace(core::FileLock::output(lock_file));
      }
    } catch (const std::exception& e) {
      problem = e.what();
    }
  }
  context.broadcast(problem);
  return problem;
}

void run_eval(const EvalCommand& e, const MpiContext& context, std::ostream& out) {
  const bool is_model = !e.model.empty();
  DistributedStats stats;
  const EvaluationRun run =
      evaluate_distributed(is_model ? e.model : e.controller, is_model, e.env,
                           test_seeds(e.first_seed, e.episodes), e.options, context, &stats);
  // Per rank and step: the busiest rank's bytes and agents, and the slowest rank's time.
  const double steps = static_cast<double>(std::max<int64_t>(stats.steps, 1));
  const int64_t most_bytes = context.allreduce_max(stats.bytes_sent);
  const int64_t all_bytes = context.allreduce_sum(stats.bytes_sent);
  const int64_t most_owned = context.allreduce_max(stats.max_owned);
  const int64_t most_ghosts = context.allreduce_max(stats.max_ghosts);
  const int64_t migrations = context.allreduce_sum(stats.migrations);
  const int64_t slowest_us = context.allreduce_max(static_cast<int64_t>(stats.seconds * 1e6));
  if (!context.is_root()) return;
  std::vector<std::pair<std::string, std::string>> extra{{"ranks", std::to_string(context.size())}};
  if (is_model) extra.emplace_back("model", e.model);
  write_evaluation(run, e.out, extra);
  out << run.name << ": final variance " << run.summary.final_variance.mean << " +- "
      << run.summary.final_variance.std << ", cost " << run.summary.cost.mean << " +- "
      << run.summary.cost.std << " over " << run.summary.episodes << " episodes ("
      << reset_rejection_name(e.env.reset_rejection) << " reset); wrote " << e.out
      << "/summary.json\n";
  out << "over " << context.size() << " ranks: " << double(slowest_us) * 1e-6 / steps
      << " s per step (slowest rank), bytes sent per step per rank " << double(most_bytes) / steps
      << " (most), " << double(all_bytes) / steps / context.size() << " (mean); at most "
      << most_owned << " owned and " << most_ghosts << " ghost agents on a rank; " << migrations
      << " migrations\n";
}

}  // namespace

int run_distributed_command(const ParsedCommand& c, std::ostream& out, std::ostream& err) noexcept {
  MpiContext& context = MpiContext::world();
  // One rank: the ordinary command, except eval, which then reports its per-step costs as the
  // distributed runs do (the baseline of docs/distributed.md's scaling; same results).
  if (!context.distributed() && c.kind != CommandKind::kEval) return run_command(c, out, err);
  const bool root = context.is_root();
  const bool collective = c.kind == CommandKind::kSweep || c.kind == CommandKind::kTrain ||
                          c.kind == CommandKind::kEval;
  if (!collective) {
    // Help, usage errors, rollout and demo: rank 0 alone.
    const int code = root ? run_command(c, out, err) : kExitSuccess;
    int64_t worst = context.allreduce_max(int64_t{code});
    return static_cast<int>(worst);
  }
  // The task pipeline (sim/tasks/): its sweep's models are handed out to the ranks; its trainer
  // runs in one process, and its evaluation on rank 0.
  if (c.task_pipeline && c.kind == CommandKind::kTrain) {
    if (root)
      err << "cvgnn train: the " << c.task.name << " task's trainer runs in one process; run "
          << "cvgnn train --task " << c.task.name << " without mpirun (or mpirun cvgnn sweep "
          << "--task " << c.task.name << ", which spreads the models over the ranks)\n";
    return kExitUsage;
  }
  if (c.task_pipeline && c.kind == CommandKind::kEval) {
    const int code = root ? run_command(c, out, err) : kExitSuccess;
    return static_cast<int>(context.allreduce_max(int64_t{code}));
  }
  const std::string name = c.kind == CommandKind::kSweep   ? "cvgnn sweep"
                           : c.kind == CommandKind::kTrain ? "cvgnn train"
                                                           : "cvgnn eval";
  // The domain-decomposed rollouts run the nominal and decentralized controllers and models;
  // the oracles and the feasibility references run in one process.
  if (c.kind == CommandKind::kEval &&
      (c.eval.bounds > 0 || (c.eval.model.empty() && c.eval.controller != "nominal" &&
                             c.eval.controller != "decentralized"))) {
    if (root)
      err << name << ": --bounds and --controller oracle:L are not available under mpirun; run "
          << "cvgnn eval without mpirun\n";
    return kExitUsage;
  }
  try {
    for (const auto& w : c.warnings)
      if (root) err << w << "\n";
    std::optional<core::FileLock> lock;
    std::string problem;
    if (c.kind == CommandKind::kSweep)
      problem = check_on_root(c, context, lock, c.sweep.out, "");
    else if (c.kind == CommandKind::kTrain)
      problem = check_on_root(c, context, lock, "", c.train.out);
    else
      problem = check_on_root(c, context, lock, c.eval.out, "");
    if (!problem.empty()) {
      if (root) err << name << ": " << problem << "\n";
      return kExitUsage;
    }
    if (c.kind == CommandKind::kSweep && c.task_pipeline) {
      const std::shared_ptr<SweepJobSource> jobs = make_mpi_job_source(context);
      core::set_num_threads(1);
      run_task_command(c, out, jobs.get());
    } else if (c.kind == CommandKind::kSweep) {
      SweepOptions options = c.sweep;
      options.job_source = make_mpi_job_source(context);
      run_sweep(options);
      if (root) {
        out << "wrote " << c.sweep.out << "/results.md (models trained on " << context.size()
            << " ranks)\n";
        make_figures(c.sweep.out);
      }
    } else if (c.kind == CommandKind::kTrain) {
      train_model_distributed(c.train, context);
      if (root) out << "wrote " << c.train.out << " (trained on " << context.size() << " ranks)\n";
    } else {
      run_eval(c.eval, context, out);
    }
    context.barrier();
    return kExitSuccess;
  } catch (const std::bad_alloc&) {
    err << name << " (rank " << context.rank() << "): out of memory\n";
  } catch (const std::exception& e) {
    err << name << " (rank " << context.rank() << "): " << e.what() << "\n";
  } catch (...) {
    err << name << " (rank " << context.rank() << "): failed with an unknown error\n";
  }
  err.flush();
  context.abort(kExitFailure);
}

}  // namespace cvgnn::app
