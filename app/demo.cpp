#include "cvgnn/app/demo.h"

#include <cstdlib>
#include <iostream>
#include <system_error>

#include "cvgnn/core/file_io.h"
#include "cvgnn/sim/experiments/experiments.h"

namespace cvgnn::app {

using namespace cvgnn::sim;  // the application is written in the library's terms

namespace fs = std::filesystem;

void run_demo(const DemoOptions& o) {
  sim::SweepOptions s;
  s.out = o.out;
  s.episodes = o.episodes;
  s.test_episodes = o.test_episodes;
  s.layers = {2};
  s.widths = {8};
  s.jobs = 2;
  s.threads = o.threads;
  sim::run_sweep(s);
  std::cout << core::read_file((fs::path(o.out) / "results.md").string());
  if (make_figures(o.out))
    std::cout << "\nFigures: " << (fs::path(o.out) / "figures").string() << "/*.png\n";
  std::cout << "Results: " << (fs::path(o.out) / "results.md").string() << "\n";
}

fs::path find_plot_script(const fs::path& program) {
  if (const char* env = std::getenv("CVGNN_PLOT_SCRIPT"); env != nullptr && *env != '\0')
    return fs::path(env);
  const fs::path bin = program.parent_path();
  for (const fs::path& candidate :
       {bin / ".." / "share" / "cvgnn" / "plots.py", bin / "share" / "cvgnn" / "plots.py"}) {
    std::error_code error;
    if (fs::is_regular_file(candidate, error)) return candidate.lexically_normal();
  }
  return {};
}

namespace {
// A path inside single quotes for /bin/sh: every ' becomes '\''.
std::string shell_quoted(const std::string& text) {
  std::string quoted = "'";
  for (char c : text) quoted += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return quoted + "'";
}
}  // namespace

bool make_figures(const std::string& dir) {
  std::error_code error;
  const fs::path script = find_plot_script(fs::read_symlink("/proc/self/exe", error));
  if (script.empty()) {
    std::cerr << "figures skipped: plots.py not found next to this program (share/cvgnn/); set "
              << "CVGNN_PLOT_SCRIPT to its path\n";
    return false;
  }
  const std::string python = fs::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
  if (std::system((python + " -c 'import matplotlib' >/dev/null 2>&1").c_str()) != 0) {
    std::cerr << "figures skipped: " << python << " with matplotlib is not available "
              << "(Debian: apt-get install python3-matplotlib)\n";
    return false;
  }
  const std::string command =
      python + " " + shell_quoted(script.string()) + " " + shell_quoted(dir);
  if (std::system(command.c_str()) != 0) {
    std::cerr << "figures: " << command << " failed\n";
    return false;
  }
  return true;
}

}  // namespace cvgnn::app
