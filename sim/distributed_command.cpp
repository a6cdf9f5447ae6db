#include "cvgnn/sim/distributed_command.h"

#include <iostream>
#include <optional>

#include "cvgnn/nn/file_io.h"
#include "cvgnn/sim/distributed_sweep.h"
#include "cvgnn/sim/distributed_training.h"

namespace cvgnn::sim {
namespace {

// Rank 0 checks the paths and locks the output; every rank learns whether that worked.
std::string check_on_root(const ParsedCommand& c, const MpiContext& context,
                          std::optional<nn::FileLock>& lock, const std::string& lock_directory,
                          const std::string& lock_file) {
  std::string problem;
  if (context.is_root()) {
    try {
      problem = check_paths(c);
      if (problem.empty()) {
        if (!lock_directory.empty()) lock.emplace(nn::FileLock::directory(lock_directory));
        if (!lock_file.empty()) lock.emplace(nn::FileLock::output(lock_file));
      }
    } catch (const std::exception& e) {
      problem = e.what();
    }
  }
  context.broadcast(problem);
  return problem;
}

}  // namespace

int run_distributed_command(const ParsedCommand& c, std::ostream& out, std::ostream& err) noexcept {
  MpiContext& context = MpiContext::world();
  if (!context.distributed()) return run_command(c, out, err);
  const bool root = context.is_root();
  const bool collective = c.kind == CommandKind::kSweep || c.kind == CommandKind::kTrain;
  if (!collective) {
    // Help, usage errors, rollout and demo: rank 0 alone.
    const int code = root ? run_command(c, out, err) : kExitSuccess;
    int64_t worst = context.allreduce_max(int64_t{code});
    return static_cast<int>(worst);
  }
  const std::string name = c.kind == CommandKind::kSweep   ? "cvgnn sweep"
                           : c.kind == CommandKind::kTrain ? "cvgnn train"
                                                           : "cvgnn eval";
  try {
    for (const auto& w : c.warnings)
      if (root) err << w << "\n";
    std::optional<nn::FileLock> lock;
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
    if (c.kind == CommandKind::kSweep) {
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

}  // namespace cvgnn::sim
