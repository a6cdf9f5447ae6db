// The fuzz targets: each feeds bytes to one reader of untrusted files. A reader may accept the
// input or throw core::Error; any other exception, a crash, a leak or undefined behaviour is a
// bug. Shared by the libFuzzer programs (fuzz_*.cpp, built with -DCVGNN_FUZZ=ON and clang) and
// the regression test that runs every corpus and crash file in the normal test suite
// (tests/fuzz/test_fuzz_corpus.cpp).
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include "cvgnn/app/command_line.h"
#include "cvgnn/core/error.h"
#include "cvgnn/core/file_io.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/nn/io/model_file.h"
#include "cvgnn/sim/eval/gnn_policy.h"
#include "cvgnn/sim/experiments/experiments.h"
#include "cvgnn/sim/train/checkpoint.h"
#include "cvgnn/sim/train/dagger.h"
#include "cvgnn/sim/train/training_recipe.h"
#include "support/scratch_directory.h"

namespace cvgnn::fuzz {

// The training configuration the checkpoint corpus was written with (tests/fuzz/
// make_fuzz_corpus.cpp): small, so that a checkpoint is a few kilobytes.
inline sim::DaggerConfig checkpoint_config() {
  sim::DaggerConfig c = sim::recipe_config("paper-2026", "invariant");
  c.env.num_agents = 6;
  c.arch = "invariant";
  c.layers = 1;
  c.width = 2;
  c.episodes = 3;
  c.steps = 4;
  c.updates_per_episode = 2;
  c.batch_size = 2;
  c.buffer_capacity = 6;
  c.checkpoint_every = 1;
  c.seed = 7;
  return c;
}

// nn::model_file_from_json<float> on the input as text. True if it was accepted.
inline bool model_file_target(const uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const nn::ModelFile<float> file = nn::model_file_from_json<float>(text);
    return nn::model_spec<float>(file.model).width > 0;
  } catch (const core::Error&) {
    return false;
  }
}

// sim::validate_checkpoint_json on the input as checkpoint.json's text for checkpoint_config().
inline bool checkpoint_target(const uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const sim::ValidatedCheckpoint valid = sim::validate_checkpoint_json(text, checkpoint_config());
    return valid.checkpoint.episodes_done >= 0;
  } catch (const core::Error&) {
    return false;
  }
}

// app::parse_command_line on the input as an argument vector (arguments separated by newlines
// or NUL bytes). The parser never throws, reads no file and runs nothing; a refusal must carry
// a message and exit code 2 (or 1 when out of memory). True if the command was accepted.
inline bool command_line_target(const uint8_t* data, std::size_t size) {
  std::vector<std::string> args(1);
  for (std::size_t k = 0; k < size; ++k) {
    const char c = static_cast<char>(data[k]);
    if (c == '\n' || c == '\0')
      args.emplace_back();
    else
      args.back() += c;
  }
  if (args.back().empty()) args.pop_back();
  const app::ParsedCommand command = app::parse_command_line(args);
  if (command.kind == app::CommandKind::kError) {
    if (command.message.empty() || (command.exit_code != 2 && command.exit_code != 1))
      throw std::logic_error("parse_command_line: a refusal without a message or exit code 1/2");
    return false;
  }
  return true;
}

// ---- the sweep's readers: training records and the models they describe ---------------------

// The configuration of the training-record and sweep-model targets: checkpoint_config() trained
// for no episodes, so that its model and record are written in milliseconds.
inline sim::DaggerConfig training_record_config() {
  sim::DaggerConfig c = checkpoint_config();
  c.episodes = 0;
  return c;
}

// The files a finished sweep model leaves (sim::train_model: <model> and <model>.training.json)
// for training_record_config(), made once per process in a scratch directory removed at exit
// (testing::ScratchDirectory, which needs neither Catch2 nor the tests' include path).
// The targets below replace one of the two with the input on every call.
class SweepModelFiles {
 public:
  static SweepModelFiles& get() {
    static SweepModelFiles files;
    return files;
  }
  std::string model_path, record_path;  // in the scratch directory
  std::string model_text, record_text;  // as train_model wrote them

  // Plain writes (no fsync): the targets run thousands of times a second.
  static void put(const std::string& path, const std::string& text) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    if (!out) throw std::runtime_error("fuzz: cannot write " + path);
  }

 private:
  SweepModelFiles() : dir_("fuzz_sweep") {
    sim::TrainJob job;
    job.dagger = training_record_config();
    job.out = (dir_ / "model.json").string();
    job.quiet = true;
    sim::train_model(job);
    model_path = job.out;
    record_path = sim::training_record_path(job.out);
    model_text = core::read_file(model_path);
    record_text = core::read_file(record_path);
  }
  testing::ScratchDirectory dir_;
};

// The training record as the sweep reads it: the input as <model>.training.json beside the
// valid model file, through sim::training_record_mismatch (which reports every problem as its
// result, so nothing may escape it), and the same bytes as the training.json of the sweep's
// checkpoint directory, compared as run_sweep compares it (parsed and compared with
// sim::training_config_json; unparsable means "another configuration"). True if either
// accepted the input.
inline bool training_record_target(const uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  SweepModelFiles& files = SweepModelFiles::get();
  const sim::DaggerConfig config = training_record_config();
  SweepModelFiles::put(files.model_path, files.model_text);
  SweepModelFiles::put(files.record_path, text);
  const bool record_matches = sim::training_record_mismatch(files.model_path, config).empty();
  bool checkpoint_matches = false;
  try {
    checkpoint_matches =
        nlohmann::json::parse(text) == nlohmann::json::parse(sim::training_config_json(config));
  } catch (const nlohmann::json::exception&) {
  }
  return record_matches || checkpoint_matches;
}

// The model file as the sweep reads a finished model: the input as <model> beside a valid
// training record, through sim::training_record_mismatch, and, when that reuses it, loaded as
// the sweep's evaluation loads it (sim::GnnPolicy::load). True if the sweep would reuse and
// evaluate it.
inline bool sweep_model_target(const uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  SweepModelFiles& files = SweepModelFiles::get();
  SweepModelFiles::put(files.model_path, text);
  SweepModelFiles::put(files.record_path, files.record_text);
  if (!sim::training_record_mismatch(files.model_path, training_record_config()).empty())
    return false;
  try {
    const sim::GnnPolicy policy = sim::GnnPolicy::load(files.model_path);
    return policy.spec().layers >= 1;
  } catch (const core::Error&) {
    return false;
  }
}

// ---- the Python-facing parsers ------------------------------------------------------------------

// nn::model_from_json on the input as text, in both precisions (cvgnn.model_from_json), and a
// forward of what loads on a 3-node graph: the output must have the spec's shape. True if the
// float load accepted it.
template <class R>
bool model_json_forward(const std::string& text) {
  nn::AnyModel<R> model;
  try {
    model = nn::model_from_json<R>(text);
  } catch (const core::Error&) {
    return false;
  }
  const nn::ModelSpec spec = model->spec();
  const std::vector<double> theta = {0.0, 2.0, -1.0};
  const graph::Graph g = graph::Graph::from_orientations(
      3, graph::EdgeList{{0, 1, 2, 1}, {1, 2, 0, 0}}, theta, model->frame_parts());
  int64_t rows = 0, cols = 0;
  if (model->complex_features()) {
    using C = std::complex<R>;
    const core::Variable<C> x(core::Tensor<C>(core::Shape{3, spec.in}, C(R(0.5), R(-0.25))));
    const core::Variable<C> y = model->forward(x, g);
    rows = y.value().dim(0);
    cols = y.value().dim(1);
  } else {
    const core::Variable<R> x(core::Tensor<R>(core::Shape{3, spec.in}, R(0.5)));
    const core::Variable<R> y = model->forward(x, g);
    rows = y.value().dim(0);
    cols = y.value().dim(1);
  }
  if (rows != 3 || cols != spec.out)
    throw std::logic_error("model_from_json: a loaded model's forward has the wrong shape");
  return true;
}

inline bool model_json_target(const uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  // Large models load but their forward is slow to no purpose here: the size limits are the
  // model-file target's.
  if (size > 64 * 1024) return model_file_target(data, size);
  const bool accepted = model_json_forward<float>(text);
  model_json_forward<double>(text);
  return accepted;
}

// Reads the input as the arrays a Python caller hands the graph constructors: sizes, node
// indices (any int64, so negative and out of range too), angles and rotations (any double, NaN
// and inf too) and edge attributes, each from the next bytes.
class ByteReader {
 public:
  ByteReader(const uint8_t* data, std::size_t size) : data_(data), size_(size) {}
  uint8_t byte() { return at_ < size_ ? data_[at_++] : 0; }
  // Mostly small values (so that indices are often valid), sometimes any 64-bit value.
  int64_t integer() {
    const uint8_t b = byte();
    if (b < 0xf0) return static_cast<int64_t>(b % 16) - 2;
    int64_t v = 0;
    for (int k = 0; k < 8; ++k) v = (v << 8) | byte();
    return v;
  }
  double real() {
    const uint8_t b = byte();
    switch (b % 8) {
      case 0:
        return std::numeric_limits<double>::quiet_NaN();
      case 1:
        return std::numeric_limits<double>::infinity();
      case 2: {
        uint64_t bits = 0;
        for (int k = 0; k < 8; ++k) bits = (bits << 8) | byte();
        double v;
        std::memcpy(&v, &bits, sizeof v);
        return v;
      }
      default:
        return (static_cast<double>(b) - 128.0) / 32.0;
    }
  }
  std::size_t count(std::size_t most) { return byte() % (most + 1); }
  // A node count: mostly small, sometimes negative or up to 2^20 (larger graphs are a matter of
  // memory, not of parsing).
  int64_t nodes() {
    const uint8_t b = byte();
    if (b < 0xf0) return static_cast<int64_t>(b % 16) - 2;
    const int64_t extremes[] = {std::numeric_limits<int64_t>::min(), -1, 0, int64_t(1) << 20};
    return extremes[b % 4];
  }

 private:
  const uint8_t* data_;
  std::size_t size_, at_ = 0;
};

// graph::Graph from arrays decoded from the input, by the constructors Python calls (Graph(n,
// src, dst, rotations, angles), from_orientations, from_unit_orientations), then
// with_edge_frames, with_edge_attributes (attributes of any shape, orders parsed from text) and
// the derived per-node data. Every outcome is a graph or core::Error. True if a graph was built.
inline bool graph_target(const uint8_t* data, std::size_t size) {
  ByteReader in(data, size);
  const uint8_t mode = in.byte();
  const int64_t num_nodes = in.nodes();
  const std::size_t edges = in.count(24);
  std::vector<int64_t> src, dst;
  const std::size_t src_size = (mode & 0x10) ? in.count(24) : edges;
  for (std::size_t k = 0; k < src_size; ++k) src.push_back(in.integer());
  for (std::size_t k = 0; k < edges; ++k) dst.push_back(in.integer());
  auto reals = [&](std::size_t n) {
    std::vector<double> v;
    for (std::size_t k = 0; k < n; ++k) v.push_back(in.real());
    return v;
  };
  auto complexes = [&](std::size_t n) {
    std::vector<core::cdouble> v;
    for (std::size_t k = 0; k < n; ++k) {
      const double a = in.real();
      // Any complex number, or a unit one from an angle (NaN and inf angles too).
      const double b = (mode & 0x20) ? in.real() : 0.0;
      v.push_back((mode & 0x20) ? core::cdouble(a, b) : std::polar(1.0, a));
    }
    return v;
  };
  try {
    graph::Graph g;
    switch (mode % 4) {
      case 0: {
        const std::size_t rotations = (mode & 0x40) ? in.count(24) : 0;
        const std::size_t angles = (mode & 0x80) ? in.count(24) : 0;
        std::vector<core::cdouble> r = complexes(rotations);
        std::vector<double> a = reals(angles);
        g = graph::Graph(num_nodes, core::Index(src), core::Index(dst), std::move(r), std::move(a));
        break;
      }
      case 1: {
        const std::vector<double> theta = reals(in.count(24));
        const auto parts = static_cast<graph::Graph::FrameParts>(1 + in.byte() % 3);
        g = graph::Graph::from_orientations(num_nodes, graph::EdgeList{src, dst}, theta, parts);
        break;
      }
      case 2: {
        const std::vector<core::cdouble> units = complexes(in.count(24));
        g = graph::Graph::from_unit_orientations(num_nodes, graph::EdgeList{src, dst}, units);
        break;
      }
      default:
        g = graph::Graph(num_nodes, graph::EdgeList{src, dst});
        break;
    }
    if (in.byte() % 2) {
      // One per edge, or one too few or too many.
      const std::size_t n = static_cast<std::size_t>(
          std::max<int64_t>(0, g.num_edges() + static_cast<int64_t>(in.count(2)) - 1));
      std::vector<core::cdouble> r = complexes(n);
      std::vector<double> a = (mode & 0x40) ? reals(n) : std::vector<double>{};
      g = g.with_edge_frames(std::move(r), std::move(a));
    }
    if (in.byte() % 2) {
      std::string orders;
      for (std::size_t k = in.count(12); k > 0; --k) orders += static_cast<char>(in.byte());
      const int64_t rows = g.num_edges() + static_cast<int64_t>(in.count(2)) - 1;
      const int64_t cols = static_cast<int64_t>(in.count(4));
      std::vector<core::cdouble> values;
      for (int64_t k = 0; k < std::max<int64_t>(rows, 0) * cols; ++k) {
        const double re = in.real();
        values.emplace_back(re, in.real());
      }
      g = g.with_edge_attributes(
          core::Tensor<core::cdouble>(core::Shape{std::max<int64_t>(rows, 0), cols}, values),
          graph::RotationOrders::parse(orders));
    }
    if (g.has_angles() && g.num_edges() > 0) (void)g.in_angle_mean();
    if (g.has_rotations() && g.num_edges() > 0) (void)g.float_rotations();
    (void)g.mean_divisor_tensor();
    return true;
  } catch (const core::Error&) {
    return false;
  }
}

}  // namespace cvgnn::fuzz
