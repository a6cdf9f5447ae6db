// libFuzzer target: a finished sweep model as the sweep reads it (sim::training_record_mismatch,
// sim::GnnPolicy::load).
#include "fuzz_targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  cvgnn::fuzz::sweep_model_target(data, size);
  return 0;
}
