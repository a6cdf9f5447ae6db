// Python threads may call into one C++ object at once only where the object allows it. A
// trainer, an optimizer and a model being trained do not (their calls release the GIL and
// mutate shared state), so each such call holds an ExclusiveUse on the object: a call from
// another thread while it runs raises RuntimeError naming both calls, instead of racing.
//
//   ExclusiveUse use(&trainer, "DaggerTrainer", "train", Access::Write);
//
// Access::Write refuses any other holder, also a re-entrant call from a callback on the same
// thread (training from inside the training's own callback). Access::Read (episodes_done,
// saving a copy) is refused only while another thread writes; reads from the writing thread
// itself (a callback asking for progress) are allowed.
//
// Separately, the autodiff graphs Python builds may share nodes (a model's parameters) across
// threads, so whole-graph operations run under one process-wide lock: backward and the
// optimizers' step / zero_grad exclusively, training steps (whose model and optimizer are held
// with ExclusiveUse) shared. Both are taken with the GIL released.
#pragma once

#include <mutex>
#include <shared_mutex>
#include <string>
#include <thread>

namespace cvgnn::python {

enum class Access { Read, Write };

class ExclusiveUse {
 public:
  // `kind` names the object's class ("DaggerTrainer"), `call` the method ("train").
  ExclusiveUse(const void* object, const char* kind, const char* call, Access access);
  ~ExclusiveUse();
  ExclusiveUse(const ExclusiveUse&) = delete;
  ExclusiveUse& operator=(const ExclusiveUse&) = delete;

 private:
  const void* object_;
  Access access_;
};

// The process-wide lock of whole-graph autodiff operations started from Python.
std::shared_mutex& autodiff_mutex();

}  // namespace cvgnn::python
