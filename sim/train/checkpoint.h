// Training checkpoints of DaggerTrainer: the format of checkpoint.json and its validation.
//
// A checkpoint directory holds
//   checkpoint.json   what is below, written atomically;
//   buffer-<g>.bin    the replay log: swarm states (positions, velocities as re/im pairs, frame
//                     angles of N agents; 5 N doubles each) of records [first_record,
//                     records_logged) of the run, from which the replay buffer is rebuilt;
//   .lock             held (flock) by the process training in the directory.
// checkpoint.json:
//   { "format": "cvgnn-checkpoint", "version": 2, "fingerprint": "<training configuration>",
//     "episodes_done": E, "records_logged": E * steps,
//     "buffer": { "file": "buffer-<g>.bin", "first_record": F, "crc32": "<hex>" },
//     "model": "<model file JSON>", "adam_steps": E * updates_per_episode,
//     "adam_state": [[m of each parameter]..., [v of each parameter]...],
//     "selection": { "best_episode": B, "best_score": S, "best_model": "<model file JSON>",
//                    "curve": [[episode, score], ...] }   (with validate_every only)
//     "crc32": "<hex>" }
// The outer "crc32" covers the object without it (as nlohmann::json::dump writes it), the
// buffer's covers the log's bytes of those records. Every field is range-checked against the
// configuration that resumes, so a changed digit, a flipped byte, an out-of-range count or a
// file of another configuration is an error naming the file and the field, never a different
// model.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "cvgnn/nn/io/model_file.h"
#include "cvgnn/sim/train/dagger_config.h"

namespace cvgnn::sim {

inline constexpr int kCheckpointFormatVersion = 2;

struct Checkpoint {
  int64_t episodes_done = 0;
  int64_t records_logged = 0;     // swarm states recorded since the start: episodes_done * steps
  int64_t buffer_generation = 0;  // the log is buffer-<generation>.bin
  int64_t buffer_first_record = 0;
  uint32_t buffer_crc32 = 0;  // of the log's first (records_logged - first_record) records
  std::string model;          // the learner as a model file (nn/io/model_file.h)
  int64_t adam_steps = 0;
  std::vector<std::vector<float>> adam_state;  // Adam's moments; empty for an NLopt run
  // Model selection (validate_every > 0; "selection" in checkpoint.json): the best validated
  // weights so far as a model file ("" before the first validation), their mean validation
  // cost and episode (0: none yet).
  std::string best_model;
  double best_score = 0.0;
  int64_t best_episode = 0;
  // Every validation so far ("selection.curve"; absent in older checkpoints, then empty).
  std::vector<ValidationPoint> validation_curve;
};

// The replay log's file name of a generation, and the bytes of one record for n agents.
std::string checkpoint_buffer_file(int64_t generation);
std::size_t checkpoint_record_bytes(int64_t agents);
// The training configuration a checkpoint belongs to, as compared on resume.
std::string checkpoint_fingerprint(const DaggerConfig& config);

// Whether every value of the parameters is finite (what training checks after each episode).
bool parameters_finite(const std::vector<nn::Parameter<float>>& parameters);

// checkpoint.json's text for `checkpoint` of a run of `config`.
std::string checkpoint_to_json(const Checkpoint& checkpoint, const DaggerConfig& config);

// Parses and checks checkpoint.json's text for a run of `config`: syntax, format and version,
// the fingerprint, every field's type and range, the model (parsed, its architecture that of
// `config`, every value finite), Adam's state (sizes, finite, second moments >= 0) and the
// checksum. Throws core::Error "<source>: <what is wrong>". The replay log is checked by the
// trainer against the returned crc32 and counts.
struct ValidatedCheckpoint {
  Checkpoint checkpoint;
  nn::AnyModel<float> model;
};
ValidatedCheckpoint validate_checkpoint_json(const std::string& text, const DaggerConfig& config,
                                             const std::string& source = "checkpoint.json");

}  // namespace cvgnn::sim
