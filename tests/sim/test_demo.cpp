// The application finds its plotting script relative to the program, not through a source path:
// <bin>/../share/cvgnn/plots.py once installed, <bin>/share/cvgnn/plots.py in the build tree.
#include <catch2/catch.hpp>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>

#include "cvgnn/app/demo.h"
#include "support/scratch_directory.h"

namespace fs = std::filesystem;
using cvgnn::app::find_plot_script;

namespace {

// CVGNN_PLOT_SCRIPT set or unset for one scope, restored afterwards.
class PlotScriptVariable {
 public:
  explicit PlotScriptVariable(const char* value) {
    if (const char* old = std::getenv("CVGNN_PLOT_SCRIPT")) saved_ = old;
    if (value)
      ::setenv("CVGNN_PLOT_SCRIPT", value, 1);
    else
      ::unsetenv("CVGNN_PLOT_SCRIPT");
  }
  ~PlotScriptVariable() {
    if (saved_)
      ::setenv("CVGNN_PLOT_SCRIPT", saved_->c_str(), 1);
    else
      ::unsetenv("CVGNN_PLOT_SCRIPT");
  }

 private:
  std::optional<std::string> saved_;
};

void touch(const fs::path& file) {
  fs::create_directories(file.parent_path());
  std::ofstream(file) << "\n";
}

}  // namespace

TEST_CASE("the build tree's cvgnn finds the copied plots.py beside it", "[app]") {
  PlotScriptVariable unset(nullptr);
  const fs::path script = find_plot_script(CVGNN_CLI_PATH);
  REQUIRE_FALSE(script.empty());
  CHECK(script.filename() == "plots.py");
  CHECK(fs::is_regular_file(script));
  CHECK(fs::equivalent(script.parent_path(),
                       fs::path(CVGNN_CLI_PATH).parent_path() / "share" / "cvgnn"));
}

TEST_CASE("an installed cvgnn finds share/cvgnn/plots.py next to bin/", "[app]") {
  PlotScriptVariable unset(nullptr);
  const fs::path prefix =
      fs::temp_directory_path() / ("cvgnn-test-plot-script-" + std::to_string(::getpid()));
  fs::remove_all(prefix);
  touch(prefix / "bin" / "cvgnn");
  CHECK(find_plot_script(prefix / "bin" / "cvgnn").empty());  // nothing installed yet
  touch(prefix / "share" / "cvgnn" / "plots.py");
  CHECK(find_plot_script(prefix / "bin" / "cvgnn") == prefix / "share" / "cvgnn" / "plots.py");
  {
    PlotScriptVariable set("/somewhere/else/plots.py");
    CHECK(find_plot_script(prefix / "bin" / "cvgnn") == "/somewhere/else/plots.py");
  }
}
