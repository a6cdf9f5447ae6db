#include "cvgnn/sim/train/checkpoint.h"

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

#include "cvgnn/core/error.h"
#include "cvgnn/core/file_io.h"
#include "cvgnn/nn/optim/optimizer.h"
#include "cvgnn/sim/train/training_recipe.h"

namespace cvgnn::sim {

using json = nlohmann::json;

namespace {

constexpr const char* kFormat = "cvgnn-checkpoint";

const char* type_name(const json& j) {
  switch (j.type()) {
    case json::value_t::null:
      return "null";
    case json::value_t::object:
      return "an object";
    case json::value_t::array:
      return "an array";
    case json::value_t::string:
      return "a string";
    case json::value_t::boolean:
      return "a boolean";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned:
      return "an integer";
    case json::value_t::number_float:
      return "a number";
    default:
      return "an invalid value";
  }
}

// Field access that reports what is wrong in words, never as a json::exception.
class Reader {
 public:
  explicit Reader(std::string source) : source_(std::move(source)) {}

  [[noreturn]] void fail(const std::string& what) const {
    throw core::Error(source_ + ": " + what);
  }

  const json& field(const json& object, const std::string& key, const std::string& where) const {
    auto it = object.find(key);
    if (it == object.end()) fail("missing field \"" + where + key + "\"");
    return *it;
  }

  int64_t integer(const json& object, const std::string& key, int64_t lo, int64_t hi,
                  const std::string& where = "") const {
    const json& v = field(object, key, where);
    const std::string name = "\"" + where + key + "\"";
    if (!v.is_number_integer() && !v.is_number_unsigned())
      fail(name + " must be an integer, not " + type_name(v));
    if (v.is_number_unsigned() &&
        v.get<uint64_t>() > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()))
      fail(name + " = " + v.dump() + " is outside [" + std::to_string(lo) + ", " +
           std::to_string(hi) + "]");
    const int64_t x = v.get<int64_t>();
    if (x < lo || x > hi)
      fail(name + " = " + std::to_string(x) + " is outside [" + std::to_string(lo) + ", " +
           std::to_string(hi) + "]");
    return x;
  }

  const std::string& string(const json& object, const std::string& key,
                            const std::string& where = "") const {
    const json& v = field(object, key, where);
    if (!v.is_string())
      fail("\"" + where + key + "\" must be a string, not " + std::string(type_name(v)));
    return v.get_ref<const std::string&>();
  }

  uint32_t crc(const json& object, const std::string& key, const std::string& where = "") const {
    const std::string& text = string(object, key, where);
    uint32_t value = 0;
    if (text.size() != 8) fail("\"" + where + key + "\" must be 8 hex digits");
    for (char c : text) {
      int digit = -1;
      if (c >= '0' && c <= '9') digit = c - '0';
      if (c >= 'a' && c <= 'f') digit = c - 'a' + 10;
      if (digit < 0) fail("\"" + where + key + "\" must be 8 lower-case hex digits");
      value = value * 16 + static_cast<uint32_t>(digit);
    }
    return value;
  }

 private:
  std::string source_;
};

int64_t checked_product(int64_t a, int64_t b, const std::string& what) {
  int64_t out = 0;
  if (__builtin_mul_overflow(a, b, &out)) throw core::Error(what + " overflows a 64-bit count");
  return out;
}

}  // namespace

bool parameters_finite(const std::vector<nn::Parameter<float>>& parameters) {
  std::vector<double> flat(static_cast<std::size_t>(nn::real_size(parameters)));
  nn::gather_values(parameters, flat.data());
  for (double x : flat)
    if (!std::isfinite(x)) return false;
  return true;
}

std::string checkpoint_buffer_file(int64_t generation) {
  return "buffer-" + std::to_string(generation) + ".bin";
}

std::size_t checkpoint_record_bytes(int64_t agents) {
  return static_cast<std::size_t>(5 * agents) * sizeof(double);
}

std::string checkpoint_fingerprint(const DaggerConfig& c) {
  json j{{"arch", c.arch},
         {"layers", c.layers},
         {"width", c.width},
         {"episodes", c.episodes},
         {"steps", c.steps},
         {"beta", {c.beta_start, c.beta_decay, c.beta_min}},
         {"buffer", c.buffer_capacity},
         {"updates", c.updates_per_episode},
         {"batch", c.batch_size},
         {"lr", c.learning_rate},
         {"scale", c.action_scale},
         {"optimizer", c.optimizer},
         {"seed", c.seed},
         {"env",
          {c.env.num_agents, c.env.dt, c.env.comm_radius, c.env.interaction_distance, c.env.vmax,
           c.env.u_max, c.env.sigma_frame, c.env.distance_floor}}};
  // Only when given, so that checkpoints of runs without them stay valid.
  if (!c.arch_options.empty()) j["arch_options"] = spec_options_text(c.arch_options);
  // Only when a recipe option is on, so that checkpoints of runs without it stay valid.
  if (recipe_active(c))
    j["recipe"] = {c.lr_schedule,    c.lr_final_factor,     c.grad_clip_norm,
                   c.validate_every, c.validation_episodes, c.validation_first_seed};
  // Likewise the selection metric only when it is not the first recipe's ("cost").
  if (c.selection_metric != "cost") j["recipe"].push_back(c.selection_metric);
  return j.dump();
}

namespace {
json curve_json(const std::vector<ValidationPoint>& curve) {
  json out = json::array();
  for (const ValidationPoint& p : curve) out.push_back({p.episode, p.score});
  return out;
}
}  // namespace

std::string checkpoint_to_json(const Checkpoint& cp, const DaggerConfig& config) {
  json state;
  state["format"] = kFormat;
  state["version"] = kCheckpointFormatVersion;
  state["fingerprint"] = checkpoint_fingerprint(config);
  state["episodes_done"] = cp.episodes_done;
  state["records_logged"] = cp.records_logged;
  state["buffer"] = {{"file", checkpoint_buffer_file(cp.buffer_generation)},
                     {"first_record", cp.buffer_first_record},
                     {"crc32", core::crc32_hex(cp.buffer_crc32)}};
  state["model"] = cp.model;
  if (config.optimizer == "adam") {
    state["adam_steps"] = cp.adam_steps;
    state["adam_state"] = cp.adam_state;
  }
  if (config.validate_every > 0)
    state["selection"] = {{"best_episode", cp.best_episode},
                          {"best_score", cp.best_score},
                          {"best_model", cp.best_model},
                          {"curve", curve_json(cp.validation_curve)}};
  state["crc32"] = core::crc32_hex(core::crc32(state.dump()));
  return state.dump();
}

namespace {

// The message of a json::exception without its "[json.exception.parse_error.101] " tag.
std::string json_message(const json::exception& e) {
  std::string what = e.what();
  const std::size_t bracket = what.find("] ");
  return bracket == std::string::npos ? what : what.substr(bracket + 2);
}

ValidatedCheckpoint validate_checkpoint(const std::string& text, const DaggerConfig& config,
                                        const Reader& r, const std::string& source) {
  json state;
  try {
    state = json::parse(text);
  } catch (const json::exception& e) {
    r.fail("not valid JSON (" + json_message(e) + "); the checkpoint is damaged");
  }
  if (!state.is_object())
    r.fail("not a cvgnn checkpoint (expected a JSON object, got " + std::string(type_name(state)) +
           ")");
  const auto format = state.find("format");
  if (format == state.end() || !format->is_string() || format->get<std::string>() != kFormat)
    r.fail("not a cvgnn checkpoint (\"format\" is not \"" + std::string(kFormat) +
           "\"); it may be from an older cvgnn: train again without --resume");
  const int64_t version = r.integer(state, "version", 0, std::numeric_limits<int64_t>::max());
  if (version != kCheckpointFormatVersion)
    r.fail("checkpoint format version " + std::to_string(version) + " is not supported (expected " +
           std::to_string(kCheckpointFormatVersion) + ")");
  if (r.string(state, "fingerprint") != checkpoint_fingerprint(config))
    r.fail(
        "the checkpoint belongs to a different training configuration; "
        "use another --checkpoint directory or drop --resume");

  Checkpoint cp;
  cp.episodes_done = r.integer(state, "episodes_done", 0, config.episodes);
  const int64_t expected_records =
      checked_product(cp.episodes_done, config.steps, source + ": episodes_done * steps");
  cp.records_logged = r.integer(state, "records_logged", 0, std::numeric_limits<int64_t>::max());
  if (cp.records_logged != expected_records)
    r.fail("records_logged = " + std::to_string(cp.records_logged) + " does not match " +
           std::to_string(cp.episodes_done) + " episodes of " + std::to_string(config.steps) +
           " steps (" + std::to_string(expected_records) + ")");

  const json& buffer = r.field(state, "buffer", "");
  if (!buffer.is_object())
    r.fail("\"buffer\" must be an object, not " + std::string(type_name(buffer)));
  // The log must hold at least the records the replay buffer keeps.
  const int64_t kept = std::min(config.buffer_transitions(), cp.records_logged);
  cp.buffer_first_record =
      r.integer(buffer, "first_record", 0, cp.records_logged - kept, "buffer.");
  const std::string& file = r.string(buffer, "file", "buffer.");
  // Only a plain name of the form buffer-<g>.bin: never a path out of the directory.
  const std::string prefix = "buffer-", suffix = ".bin";
  bool plain = file.size() > prefix.size() + suffix.size() && file.size() <= 32 &&
               file.compare(0, prefix.size(), prefix) == 0 &&
               file.compare(file.size() - suffix.size(), suffix.size(), suffix) == 0;
  const std::string digits =
      plain ? file.substr(prefix.size(), file.size() - prefix.size() - suffix.size()) : "";
  for (char c : digits) plain = plain && c >= '0' && c <= '9';
  if (!plain || digits.size() > 18 || (digits.size() > 1 && digits[0] == '0'))
    r.fail("\"buffer.file\" must be a name buffer-<number>.bin, got \"" + file + "\"");
  cp.buffer_generation = std::stoll(digits);
  cp.buffer_crc32 = r.crc(buffer, "crc32", "buffer.");

  // The model: a valid model file of this configuration's architecture, every value finite.
  cp.model = r.string(state, "model");
  ValidatedCheckpoint out;
  try {
    nn::ModelFile<float> model_file = nn::model_file_from_json<float>(cp.model);
    out.model = std::move(model_file.model);
  } catch (const core::Error& e) {
    r.fail(std::string("the learner's model: ") + e.what());
  }
  const nn::ModelSpec spec = nn::model_spec<float>(out.model);
  if (spec.arch != config.arch || spec.layers != config.layers || spec.width != config.width)
    r.fail("the learner's model is " + spec.to_string() + ", not the configuration's " +
           config.arch + " of " + std::to_string(config.layers) + " layers of width " +
           std::to_string(config.width));
  const std::vector<nn::Parameter<float>> parameters = out.model->parameters();
  if (!parameters_finite(parameters)) r.fail("the learner's model has a non-finite weight");

  if (config.optimizer == "adam") {
    cp.adam_steps = r.integer(state, "adam_steps", 0, std::numeric_limits<int64_t>::max());
    const int64_t expected_steps = checked_product(cp.episodes_done, config.updates_per_episode,
                                                   source + ": episodes_done * updates");
    if (cp.adam_steps != expected_steps)
      r.fail("adam_steps = " + std::to_string(cp.adam_steps) + " does not match " +
             std::to_string(cp.episodes_done) + " episodes of " +
             std::to_string(config.updates_per_episode) + " updates (" +
             std::to_string(expected_steps) + ")");
    // The expected layout: Adam's own state for these parameters (first moments, then second).
    const std::vector<std::vector<float>> layout = nn::Adam<float>(parameters).state();
    const json& moments = r.field(state, "adam_state", "");
    if (!moments.is_array() || moments.size() != layout.size())
      r.fail("\"adam_state\" must be an array of " + std::to_string(layout.size()) + " arrays");
    cp.adam_state.resize(layout.size());
    for (std::size_t k = 0; k < layout.size(); ++k) {
      const json& buffer_k = moments[k];
      const std::string name = "adam_state[" + std::to_string(k) + "]";
      if (!buffer_k.is_array() || buffer_k.size() != layout[k].size())
        r.fail("\"" + name + "\" must be an array of " + std::to_string(layout[k].size()) +
               " numbers");
      const bool second_moment = k >= layout.size() / 2;
      cp.adam_state[k].reserve(layout[k].size());
      for (const json& x : buffer_k) {
        if (!x.is_number()) r.fail("\"" + name + "\" holds " + std::string(type_name(x)));
        const double value = x.get<double>();
        const auto f = static_cast<float>(value);
        if (!std::isfinite(value) || !std::isfinite(f))
          r.fail("\"" + name + "\" holds a value that is not finite in single precision");
        if (second_moment && f < 0) r.fail("\"" + name + "\" holds a negative second moment");
        cp.adam_state[k].push_back(f);
      }
    }
  } else if (state.contains("adam_steps") || state.contains("adam_state")) {
    r.fail("Adam's state in a checkpoint of an " + config.optimizer + " run");
  }

  if (config.validate_every > 0) {
    const json& selection = r.field(state, "selection", "");
    if (!selection.is_object()) r.fail("\"selection\" must be an object");
    cp.best_episode = r.integer(selection, "best_episode", 0, cp.episodes_done, "selection.");
    const json& score = r.field(selection, "best_score", "selection.");
    // A log-variance score may be negative; the other metrics never are.
    const bool signed_score = config.selection_metric == "late-log-variance";
    if (!score.is_number() || !std::isfinite(score.get<double>()) ||
        (!signed_score && score.get<double>() < 0))
      r.fail(std::string("\"selection.best_score\" must be a finite number") +
             (signed_score ? "" : " >= 0"));
    cp.best_score = score.get<double>();
    cp.best_model = r.string(selection, "best_model", "selection.");
    if (selection.contains("curve")) {
      const json& curve = selection["curve"];
      if (!curve.is_array()) r.fail("\"selection.curve\" must be an array");
      int64_t last = 0;
      for (const json& point : curve) {
        if (!point.is_array() || point.size() != 2 || !point[0].is_number_integer() ||
            !point[1].is_number() || !std::isfinite(point[1].get<double>()))
          r.fail("\"selection.curve\" must hold [episode, finite score] pairs");
        const int64_t episode = point[0].get<int64_t>();
        if (episode <= last || episode > cp.episodes_done)
          r.fail("\"selection.curve\" episodes must increase within [1, episodes_done]");
        last = episode;
        cp.validation_curve.push_back({episode, point[1].get<double>()});
      }
    }
    if (cp.best_episode == 0 && !cp.best_model.empty())
      r.fail("\"selection.best_model\" is set but no episode was selected");
    if (cp.best_episode > 0) {
      nn::AnyModel<float> best;
      try {
        best = nn::model_file_from_json<float>(cp.best_model).model;
      } catch (const core::Error& e) {
        r.fail(std::string("the selected model: ") + e.what());
      }
      const nn::ModelSpec best_spec = nn::model_spec<float>(best);
      if (best_spec.arch != config.arch || best_spec.layers != config.layers ||
          best_spec.width != config.width)
        r.fail("the selected model is " + best_spec.to_string() + ", not the configuration's");
      if (!parameters_finite(best->parameters()))
        r.fail("the selected model has a non-finite weight");
    }
  } else if (state.contains("selection")) {
    r.fail("a model selection in a checkpoint of a run without validation");
  }

  // Last, so that the checks above explain a damaged field where they can.
  const uint32_t recorded = r.crc(state, "crc32");
  json body = state;
  body.erase("crc32");
  const uint32_t actual = core::crc32(body.dump());
  if (recorded != actual)
    r.fail("checksum mismatch (recorded " + core::crc32_hex(recorded) + ", content " +
           core::crc32_hex(actual) + "): the checkpoint was changed or damaged");
  out.checkpoint = std::move(cp);
  return out;
}

}  // namespace

ValidatedCheckpoint validate_checkpoint_json(const std::string& text, const DaggerConfig& config,
                                             const std::string& source) {
  const Reader r(source);
  try {
    return validate_checkpoint(text, config, r, source);
  } catch (const json::exception& e) {  // not expected: every access above is checked first
    r.fail("malformed checkpoint (" + json_message(e) + ")");
  }
}

}  // namespace cvgnn::sim
