#include "cvgnn/sim/distributed/distributed_training.h"

#include <filesystem>
#include <iomanip>
#include <sstream>

#include "cvgnn/core/error.h"

namespace cvgnn::sim {

void make_data_parallel(DaggerTrainer& trainer, const MpiContext& context) {
  if (!context.distributed()) return;
  trainer.set_data_parallel(context.rank(), context.size(), [&context](std::span<double> values) {
    context.allreduce_sum_ordered(values);
  });
}

void train_model_distributed(const TrainJob& job, const MpiContext& context) {
  if (!context.distributed()) return train_model(job);
  if (job.resume)
    throw core::Error("resuming a checkpoint over " + std::to_string(context.size()) +
                      " ranks is not supported: resume with one process");
  DaggerTrainer trainer(job.dagger);
  make_data_parallel(trainer, context);
  const bool root = context.is_root();
  Progress progress("train " + job.dagger.arch + " " + std::to_string(job.dagger.layers) + "x" +
                    std::to_string(job.dagger.width) + " on " + std::to_string(context.size()) +
                    " ranks");
  trainer.train(root ? job.checkpoint_dir : "", false, [&](const EpisodeReport& r) {
    if (job.quiet || !root) return;
    std::ostringstream detail;
    detail << std::setprecision(3) << "beta " << r.beta << " loss " << r.loss << " cost "
           << r.episode_cost;
    progress.update(r.episode, r.episodes, detail.str());
  });
  if (!root) return;
  if (!job.quiet) progress.finish();
  const std::filesystem::path out(job.out);
  if (out.has_parent_path()) std::filesystem::create_directories(out.parent_path());
  std::filesystem::remove(training_record_path(job.out));
  trainer.save_model(job.out);
  write_training_record(job.out, job.dagger, trainer.validation_curve());
}

}  // namespace cvgnn::sim
