// The fuzz targets: each feeds bytes to one reader of untrusted files. A reader may accept the
// input or throw core::Error; any other exception, a crash, a leak or undefined behaviour is a
// bug. Shared by the libFuzzer programs (fuzz_*.cpp, built with -DCVGNN_FUZZ=ON and clang) and
// the regression test that runs every corpus and crash file in the normal test suite
// (tests/fuzz/test_fuzz_corpus.cpp).
#pragma once

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "cvgnn/core/error.h"
#include "cvgnn/nn/model_file.h"
#include "cvgnn/sim/checkpoint.h"
#include "cvgnn/sim/command_line.h"
#include "cvgnn/sim/dagger.h"

namespace cvgnn::fuzz {

// The training configuration the checkpoint corpus was written with (tests/fuzz/
// make_fuzz_corpus.cpp): small, so that a checkpoint is a few kilobytes.
inline sim::DaggerConfig checkpoint_config() {
  sim::DaggerConfig c;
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

// sim::parse_command_line on the input as an argument vector (arguments separated by newlines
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
  const sim::ParsedCommand command = sim::parse_command_line(args);
  if (command.kind == sim::CommandKind::kError) {
    if (command.message.empty() || (command.exit_code != 2 && command.exit_code != 1))
      throw std::logic_error("parse_command_line: a refusal without a message or exit code 1/2");
    return false;
  }
  return true;
}

}  // namespace cvgnn::fuzz
