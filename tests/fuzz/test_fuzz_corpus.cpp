// Every seed-corpus and crash input of the fuzz targets (fuzz/corpus/<target>/,
// fuzz/crashes/<target>/) through its reader: accepted or refused with core::Error, never
// another exception or a crash (the ASan build runs this too). Seeds named valid_* must be
// accepted, bad_* refused.
#include <filesystem>

#include "fuzz_targets.h"
#include "cvgnn/core/file_io.h"
#include "support/core_support.h"

using namespace cvgnn;
namespace fs = std::filesystem;

namespace {

using Target = bool (*)(const uint8_t*, std::size_t);

// Runs every file of fuzz/<kind>/<target>/ through `target`; returns how many there were.
int run_directory(const std::string& kind, const std::string& target, Target run) {
  const fs::path dir = fs::path(CVGNN_FUZZ_DIR) / kind / target;
  if (!fs::is_directory(dir)) return 0;
  int files = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (!entry.is_regular_file() || name == "README.md") continue;
    INFO(entry.path().string());
    const std::string bytes = core::read_file(entry.path().string());
    bool accepted = false;
    REQUIRE_NOTHROW(accepted = run(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()));
    if (name.rfind("valid_", 0) == 0) CHECK(accepted);
    if (name.rfind("bad_", 0) == 0) CHECK_FALSE(accepted);
    ++files;
  }
  return files;
}

}  // namespace

TEST_CASE("the model-file fuzz corpus and crash inputs are read safely", "[fuzz]") {
  CHECK(run_directory("corpus", "model_file", fuzz::model_file_target) >= 3);
  run_directory("crashes", "model_file", fuzz::model_file_target);
}

TEST_CASE("the checkpoint fuzz corpus and crash inputs are read safely", "[fuzz]") {
  CHECK(run_directory("corpus", "checkpoint", fuzz::checkpoint_target) >= 3);
  run_directory("crashes", "checkpoint", fuzz::checkpoint_target);
}

TEST_CASE("the command-line fuzz corpus and crash inputs are parsed safely", "[fuzz]") {
  CHECK(run_directory("corpus", "command_line", fuzz::command_line_target) >= 8);
  run_directory("crashes", "command_line", fuzz::command_line_target);
}

TEST_CASE("the training-record fuzz corpus and crash inputs are read safely", "[fuzz]") {
  CHECK(run_directory("corpus", "training_record", fuzz::training_record_target) >= 6);
  run_directory("crashes", "training_record", fuzz::training_record_target);
}

TEST_CASE("the sweep-model fuzz corpus and crash inputs are read safely", "[fuzz]") {
  CHECK(run_directory("corpus", "sweep_model", fuzz::sweep_model_target) >= 5);
  run_directory("crashes", "sweep_model", fuzz::sweep_model_target);
}

TEST_CASE("the model-JSON fuzz corpus and crash inputs are read safely", "[fuzz]") {
  CHECK(run_directory("corpus", "model_json", fuzz::model_json_target) >= 5);
  run_directory("crashes", "model_json", fuzz::model_json_target);
}

TEST_CASE("the graph fuzz corpus and crash inputs are built safely", "[fuzz]") {
  CHECK(run_directory("corpus", "graph", fuzz::graph_target) >= 8);
  run_directory("crashes", "graph", fuzz::graph_target);
}
