// Writes the seed corpus of the fuzz targets: real small model files and checkpoints, and
// damaged variants of them (the cases of the reliability issue). Run from the source root:
//   build/tests/fuzz/make_fuzz_corpus fuzz/corpus
// Files named valid_* must be accepted by their reader, bad_* refused with core::Error
// (tests/fuzz/test_fuzz_corpus.cpp checks both).
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "cvgnn/fuzz/fuzz_targets.h"
#include "cvgnn/nn/file_io.h"

using namespace cvgnn;
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

void put(const fs::path& dir, const std::string& name, const std::string& text) {
  fs::create_directories(dir);
  nn::write_file_atomically((dir / name).string(), text);
}

// A checkpoint edited and its checksum recomputed (so that only the range checks catch it).
std::string resealed(json state) {
  state.erase("crc32");
  state["crc32"] = nn::crc32_hex(nn::crc32(state.dump()));
  return state.dump();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: make_fuzz_corpus CORPUS_DIR\n";
    return 2;
  }
  const fs::path root = argv[1];
  const fs::path models = root / "model_file", checkpoints = root / "checkpoint";
  const fs::path work = fs::temp_directory_path() / "cvgnn_make_fuzz_corpus";
  fs::remove_all(work);

  core::Generator gen(11);
  put(models, "valid_invariant_L1_W2.json",
      nn::model_to_json<float>(nn::InvariantGNN<float>(2, 1, gen), {"invariant", 3, 2, 1, 1}));
  put(models, "valid_invariant_L2_W3.json",
      nn::model_to_json<float>(nn::InvariantGNN<float>(3, 2, gen), {"invariant", 3, 3, 2, 1},
                               {{"action_scale", 10.0}, {"episodes", 4.0}}));
  put(models, "valid_baseline_L1_W2.json",
      nn::model_to_json<float>(nn::BaselineGNN<float>(2, 1, gen), {"baseline", 6, 2, 1, 2}));
  // One weight changed, the checksum left as it was.
  json changed_weight =
      json::parse(nn::read_file((models / "valid_invariant_L1_W2.json").string()));
  json& weight = changed_weight["parameters"][0]["data"][0];
  weight = weight.get<double>() + 0.5;
  put(models, "bad_checksum_mismatch.json", changed_weight.dump(1));
  put(models, "bad_number.json", "1");
  put(models, "bad_array.json", "[]");
  put(models, "bad_truncated.json", "{\"format\": \"cvgnn-model\", \"version\": 1, \"spec\": {");

  const sim::DaggerConfig config = fuzz::checkpoint_config();
  for (int64_t episodes : {1, 2, 3}) {
    sim::DaggerTrainer trainer(config);
    trainer.train_episodes(episodes, work.string());
    put(checkpoints, "valid_after_" + std::to_string(episodes) + ".json",
        nn::read_file((work / "checkpoint.json").string()));
  }
  const json state = json::parse(nn::read_file((work / "checkpoint.json").string()));
  put(checkpoints, "bad_number.json", "1");
  put(checkpoints, "bad_array.json", "[]");
  auto edited = [&](const std::string& name, auto edit) {
    json s = state;
    edit(s);
    put(checkpoints, name, resealed(s));
  };
  edited("bad_episodes_minus_3.json", [](json& s) { s["episodes_done"] = -3; });
  edited("bad_episodes_1e6.json", [](json& s) { s["episodes_done"] = 1000000; });
  edited("bad_records_logged_0.json", [](json& s) { s["records_logged"] = 0; });
  edited("bad_adam_steps_wrong.json", [](json& s) { s["adam_steps"] = 1; });
  edited("bad_buffer_path.json", [](json& s) { s["buffer"]["file"] = "../buffer-1.bin"; });
  json changed = state;  // one changed moment, checksum not recomputed
  changed["adam_state"][0][0] = changed["adam_state"][0][0].get<double>() + 1;
  put(checkpoints, "bad_adam_moment_changed.json", changed.dump());
  fs::remove_all(work);
  std::cout << "wrote the corpus in " << root << "\n";
  return 0;
}
