#include "cvgnn/core/memory.h"

#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <iomanip>
#include <limits>
#include <sstream>

namespace cvgnn::core {

namespace {
double read_memory_limit() {
  double limit = static_cast<double>(::sysconf(_SC_PHYS_PAGES)) *
                 static_cast<double>(::sysconf(_SC_PAGE_SIZE));
  if (!(limit > 0)) limit = std::numeric_limits<double>::infinity();
  for (const char* path :
       {"/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"}) {
    std::ifstream in(path);
    double value = 0;
    if (in >> value && value > 0) limit = std::min(limit, value);
  }
  return limit;
}
}  // namespace

double usable_memory_bytes() {
  static const double limit = read_memory_limit();
  return limit;
}

std::string readable_bytes(double bytes) {
  const char* units[] = {"B", "KB", "MB", "GB", "TB", "PB", "EB"};
  int u = 0;
  while (bytes >= 1000.0 && u < 6) {
    bytes /= 1000.0;
    ++u;
  }
  std::ostringstream os;
  os << std::setprecision(3) << bytes << " " << units[u];
  return os.str();
}

}  // namespace cvgnn::core
