// libFuzzer target: the sweep's training-record reader (sim::training_record_mismatch) and its
// checkpoint's training.json comparison.
#include "fuzz_targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  cvgnn::fuzz::training_record_target(data, size);
  return 0;
}
