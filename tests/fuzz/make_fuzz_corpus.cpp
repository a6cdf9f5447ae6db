// Writes the seed corpus of the fuzz targets: real small model files, checkpoints, training
// records and graphs, and damaged variants of them (the cases of the reliability issue). The
// command-line corpus is written by hand. Run from the source root:
//   build/tests/fuzz/make_fuzz_corpus fuzz/corpus
// Files named valid_* must be accepted by their reader, bad_* refused with core::Error
// (tests/fuzz/test_fuzz_corpus.cpp checks both).
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "fuzz_targets.h"
#include "cvgnn/core/file_io.h"

using namespace cvgnn;
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

void put(const fs::path& dir, const std::string& name, const std::string& text) {
  fs::create_directories(dir);
  core::write_file_atomically((dir / name).string(), text);
}

// A checkpoint edited and its checksum recomputed (so that only the range checks catch it).
std::string resealed(json state) {
  state.erase("crc32");
  state["crc32"] = core::crc32_hex(core::crc32(state.dump()));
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
  const testing::ScratchDirectory scratch("make_fuzz_corpus");
  const fs::path work = scratch / "checkpoint";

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
      json::parse(core::read_file((models / "valid_invariant_L1_W2.json").string()));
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
        core::read_file((work / "checkpoint.json").string()));
  }
  const json state = json::parse(core::read_file((work / "checkpoint.json").string()));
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

  // The sweep's readers: the record and model file train_model writes, and damaged variants.
  const fs::path records = root / "training_record", sweep_models = root / "sweep_model";
  const fuzz::SweepModelFiles& files = fuzz::SweepModelFiles::get();
  const json record = json::parse(files.record_text);
  put(records, "valid_record.json", files.record_text);
  put(records, "valid_checkpoint_training.json",
      sim::training_config_json(fuzz::training_record_config()));
  auto edited_record = [&](const std::string& name, auto edit) {
    json r = record;
    edit(r);
    put(records, name, r.dump(1));
  };
  edited_record("bad_episodes.json", [](json& r) { r["config"]["episodes"] = 1; });
  edited_record("bad_seed_negative.json", [](json& r) { r["config"]["seed"] = -1; });
  // Neither valid_ nor bad_: the record comparison (nlohmann's ==) takes 7.0 for 7, so this
  // record is accepted today; a typed comparison refuses it.
  edited_record("seed_as_double.json", [](json& r) { r["config"]["seed"] = 7.0; });
  edited_record("bad_env_vmax.json", [](json& r) { r["config"]["env"]["vmax"] = "3"; });
  edited_record("bad_extra_field.json", [](json& r) { r["config"]["extra"] = 1; });
  edited_record("bad_format.json", [](json& r) { r["format"] = "cvgnn-model"; });
  edited_record("bad_version_2.json", [](json& r) { r["version"] = 2; });
  edited_record("bad_config_array.json", [](json& r) { r["config"] = json::array(); });
  put(records, "bad_number.json", "1");
  put(records, "bad_array.json", "[]");
  put(records, "bad_truncated.json", files.record_text.substr(0, files.record_text.size() / 2));
  put(records, "bad_deep_nesting.json", std::string(20000, '['));

  put(sweep_models, "valid_model.json", files.model_text);
  json model = json::parse(files.model_text);
  auto edited_model = [&](const std::string& name, auto edit) {
    json m = model;
    edit(m);
    put(sweep_models, name, m.dump());
  };
  edited_model("bad_episodes_metadata.json", [](json& m) { m["metadata"]["episodes"] = 5.0; });
  edited_model("bad_no_metadata.json", [](json& m) { m.erase("metadata"); });
  edited_model("bad_width.json", [](json& m) { m["spec"]["width"] = 3; });
  put(sweep_models, "bad_baseline.json",
      nn::model_to_json<float>(nn::BaselineGNN<float>(2, 1, gen), {"baseline", 6, 2, 1, 2},
                               {{"action_scale", 10.0}, {"episodes", 0.0}}));
  put(sweep_models, "bad_number.json", "1");
  put(sweep_models, "bad_truncated.json", files.model_text.substr(0, files.model_text.size() / 2));

  // Model JSON as Python hands it over (the same loader as the model-file target, in both
  // precisions and with a forward).
  const fs::path model_json = root / "model_json";
  for (const char* name :
       {"valid_invariant_L1_W2.json", "valid_invariant_L2_W3.json", "valid_baseline_L1_W2.json"})
    put(model_json, name, core::read_file((models / name).string()));
  put(model_json, "valid_sweep_model.json", files.model_text);
  put(model_json, "bad_number.json", "1");
  put(model_json, "bad_truncated.json", files.model_text.substr(0, files.model_text.size() / 3));
  json nan_weight = model;
  nan_weight["parameters"][0]["data"][0] = "NaN";
  put(model_json, "bad_nan_weight.json", nan_weight.dump());

  // Graphs from arrays, in fuzz::graph_target's encoding: mode, nodes, edges, src, dst, the
  // mode's arrays, then whether to replace the frames and whether to add edge attributes. A
  // small index i is the byte i + 2; a real (b - 128) / 32 is the byte b (b % 8 >= 3).
  const fs::path graphs = root / "graph";
  auto bytes = [](std::initializer_list<int> values) {
    std::string text;
    for (int v : values) text += static_cast<char>(v);
    return text;
  };
  put(graphs, "valid_edge_list", bytes({3, 5, 3, 2, 3, 4, 3, 4, 2, 0, 0}));
  put(graphs, "valid_orientations_with_attributes",
      bytes({1, 5,   2,   2,   3, 3, 4,   3,   131, 140, 163, 2,   0,   1,
             3, '2', 'x', '0', 1, 2, 131, 131, 131, 131, 131, 131, 131, 131}));
  put(graphs, "valid_unit_orientations", bytes({2, 4, 1, 2, 3, 2, 131, 139, 0, 0}));
  put(graphs, "valid_rotations_and_angles", bytes({0xc0, 4, 1, 2, 3, 1, 1, 131, 131, 0, 0}));
  put(graphs, "valid_new_frames", bytes({3, 4, 1, 2, 3, 1, 1, 131, 0}));
  put(graphs, "valid_empty", bytes({3, 2, 0, 0, 0}));
  put(graphs, "bad_index_out_of_range", bytes({3, 4, 1, 7, 2, 0, 0}));
  put(graphs, "bad_index_negative", bytes({3, 4, 1, 1, 2, 0, 0}));
  put(graphs, "bad_index_int64_max",
      bytes({3, 4, 1, 0xff, 0x7f, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 2, 0, 0}));
  put(graphs, "bad_nodes_negative", bytes({3, 0, 0, 0, 0}));
  put(graphs, "bad_nodes_int64_min", bytes({3, 0xf0, 0, 0, 0}));
  put(graphs, "bad_nan_angle", bytes({1, 4, 1, 2, 3, 2, 128, 131, 2, 0, 0}));
  put(graphs, "bad_theta_length", bytes({1, 4, 1, 2, 3, 1, 131, 2, 0, 0}));
  put(graphs, "bad_lengths_mismatch", bytes({0x13, 5, 2, 1, 2, 3, 4, 0, 0}));
  put(graphs, "bad_non_unit_rotation", bytes({0x60, 4, 1, 2, 3, 1, 163, 163, 0, 0}));
  put(graphs, "bad_attribute_shape",
      bytes({1, 5,   2,   2,   3, 3, 4,   3,   131, 140, 163, 2,   0,   1,
             3, '3', 'x', '0', 1, 2, 131, 131, 131, 131, 131, 131, 131, 131}));
  put(graphs, "bad_orders_text", bytes({3, 4, 1, 2, 3, 0, 1, 2, 'x', '!', 1, 0}));
  std::cout << "wrote the corpus in " << root << "\n";
  return 0;
}
