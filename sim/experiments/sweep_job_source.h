// The interface through which a sweep's training workers get their jobs. The sweep
// (experiments.h) needs only this; distributed/distributed_sweep.h implements it over MPI ranks.
#pragma once

#include <cstddef>
#include <cstdint>

namespace cvgnn::sim {

// Where run_sweep's training workers get their jobs (SweepOptions::job_source).
class SweepJobSource {
 public:
  virtual ~SweepJobSource() = default;
  // The next job in [0, count), or count when every job is handed out. Thread-safe.
  virtual std::size_t next(std::size_t count) = 0;
  // After this process's workers are done. True on the process that goes on to evaluate and
  // write the results (rank 0), which first waits for every other rank to finish training.
  virtual bool finish_training() = 0;
  // Jobs this process took.
  virtual int64_t jobs_taken() const = 0;
};

}  // namespace cvgnn::sim
