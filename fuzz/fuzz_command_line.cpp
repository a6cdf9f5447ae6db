// libFuzzer target: the command-line parser (app::parse_command_line).
#include "fuzz_targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  cvgnn::fuzz::command_line_target(data, size);
  return 0;
}
