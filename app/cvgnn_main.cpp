// The `cvgnn` command: train, evaluate, roll out, sweep and demo (see docs/results.md). The
// parsing and the runs live in app/command_line.h; exit codes: 0 done, 1 the work failed, 2 a
// bad flag, value or path (docs/reliability.md).
#include <malloc.h>

#include "cvgnn/app/command_line.h"

int main(int argc, char** argv) {
  // Training allocates and frees the same few hundred KiB-sized buffers thousands of times a
  // second; keeping freed memory in the heap instead of returning it to the OS avoids a page
  // fault storm (page faults are expensive on virtual machines).
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  return cvgnn::app::command_main(argc, argv);
}
