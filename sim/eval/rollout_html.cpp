#include "cvgnn/sim/eval/rollout_html.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "cvgnn/core/error.h"
#include "cvgnn/core/file_io.h"
#include "cvgnn/sim/eval/controller_names.h"
#include "cvgnn/sim/eval/gnn_policy.h"
#include "rollout_page_template.h"

namespace cvgnn::sim {
namespace {

// 4 significant digits ("%.4g"): enough to draw, and it keeps the page small.
void append_number(std::string& out, double x) {
  if (!std::isfinite(x)) throw core::Error("rollout page: a recorded number is not finite");
  char buf[32];
  const int n = std::snprintf(buf, sizeof buf, "%.4g", x);
  out.append(buf, static_cast<size_t>(n));
}

// A JSON string that is safe inside <script>: no "</script>" can appear, since every '<' is
// written as \u003c.
std::string script_safe_json(const nlohmann::json& value) {
  const std::string text = value.dump(-1, ' ', true);
  std::string out;
  out.reserve(text.size());
  for (const char c : text) {
    if (c == '<')
      out += "\\u003c";
    else
      out += c;
  }
  return out;
}

std::string html_escaped(const std::string& text) {
  std::string out;
  for (const char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

// The template with every __CVGNN_<KEY>__ replaced; only the template is scanned, never the
// values put in.
std::string filled(const std::string& page,
                   const std::vector<std::pair<std::string, std::string>>& values) {
  std::string out;
  size_t at = 0;
  while (true) {
    const size_t next = page.find("__CVGNN_", at);
    if (next == std::string::npos) break;
    out.append(page, at, next - at);
    bool found = false;
    for (const auto& [key, value] : values) {
      if (page.compare(next, key.size(), key) == 0) {
        out += value;
        at = next + key.size();
        found = true;
        break;
      }
    }
    if (!found) throw core::Error("rollout page: the template has an unknown placeholder");
  }
  out.append(page, at, std::string::npos);
  return out;
}

}  // namespace

RolloutRecorder::RolloutRecorder(std::string name, int64_t steps, int64_t every)
    : steps_(steps), every_(every) {
  if (every < 1) throw core::Error("rollout page: every = " + std::to_string(every) + " < 1");
  if (steps < 0) throw core::Error("rollout page: steps = " + std::to_string(steps) + " < 0");
  recording_.name = std::move(name);
  recording_.every = every;
}

void RolloutRecorder::record(int64_t step, const SwarmState& state) {
  if (step % every_ != 0 && step != steps_) return;
  recording_.frame_steps.push_back(step);
  recording_.frames.push_back(state);
}

RolloutRecording RolloutRecorder::finish(const RolloutResult& result) {
  if (static_cast<int64_t>(result.velocity_variance.size()) != steps_)
    throw core::Error("rollout page: the rollout recorded " +
                      std::to_string(result.velocity_variance.size()) +
                      " variances, expected one per step (" + std::to_string(steps_) + ")");
  if (recording_.frames.empty()) throw core::Error("rollout page: no state was recorded");
  recording_.variance.clear();
  recording_.variance.push_back(velocity_variance(recording_.frames.front().velocities));
  recording_.variance.insert(recording_.variance.end(), result.velocity_variance.begin(),
                             result.velocity_variance.end());
  recording_.cost = result.cost;
  recording_.final_variance = result.final_variance;
  return std::move(recording_);
}

RolloutRecording record_actor(const std::string& actor, bool is_model, const SwarmConfig& env,
                              uint64_t seed, RolloutOptions options, int64_t every) {
  std::string name = actor;
  std::unique_ptr<GnnPolicy> policy;
  ControllerSpec spec;
  if (is_model) {
    policy = std::make_unique<GnnPolicy>(GnnPolicy::load(actor));
    name = std::filesystem::path(actor).stem().string() + " (" + policy->spec().to_string() + ")";
  } else {
    try {
      spec = controller_spec(actor);
    } catch (const core::Error& e) {
      throw core::Error(std::string("rollout page: ") + e.what());
    }
    name = controller_name(spec);
  }
  RolloutRecorder recorder(name, options.steps, every);
  const auto also = options.on_state;
  options.on_state = [&](int64_t step, const SwarmState& state) {
    recorder.record(step, state);
    if (also) also(step, state);
  };
  options.record_series = true;
  options.record_trajectory = false;
  RolloutResult result;
  if (policy) {
    result = rollout(env, seed, policy->as_policy(), options);
  } else {
    result = rollout(env, seed, make_controller(env, spec), options);
  }
  return recorder.finish(result);
}

RolloutRecording recording_from_result(std::string name, const RolloutResult& result,
                                       int64_t every) {
  const auto& states = result.trajectory.states;
  if (states.empty())
    throw core::Error("rollout page: the rollout of " + name + " kept no trajectory");
  const int64_t steps = static_cast<int64_t>(states.size()) - 1;
  RolloutRecorder recorder(std::move(name), steps, every);
  for (int64_t t = 0; t <= steps; ++t) recorder.record(t, states[static_cast<size_t>(t)]);
  return recorder.finish(result);
}

double rollout_page_bytes(int64_t runs, int64_t frames, int64_t num_agents, int64_t steps) {
  const double r = static_cast<double>(runs);
  return r * static_cast<double>(frames) * static_cast<double>(num_agents) * 36.0 +
         r * static_cast<double>(steps + 1) * 12.0 + 40e3;
}

std::string rollout_page_html(const std::vector<RolloutRecording>& runs, const SwarmConfig& env,
                              uint64_t seed, const std::string& title, const std::string& metric) {
  if (runs.empty()) throw core::Error("rollout page: no recording to show");
  const RolloutRecording& first = runs.front();
  if (first.frames.empty() || first.frame_steps.size() != first.frames.size())
    throw core::Error("rollout page: " + first.name + " has no frames");
  const int64_t steps = static_cast<int64_t>(first.variance.size()) - 1;
  const int64_t every = first.every;
  for (const RolloutRecording& run : runs) {
    if (run.frame_steps != first.frame_steps || run.every != first.every ||
        run.frames.size() != run.frame_steps.size())
      throw core::Error("rollout page: " + run.name + " holds other frames than " + first.name);
    if (static_cast<int64_t>(run.variance.size()) != steps + 1)
      throw core::Error("rollout page: " + run.name + " has " +
                        std::to_string(run.variance.size()) + " variances, " + first.name +
                        " has " + std::to_string(steps + 1));
    for (const SwarmState& s : run.frames)
      if (s.size() != env.num_agents || s.velocities.size() != s.positions.size() ||
          s.thetas.size() != s.positions.size())
        throw core::Error("rollout page: a frame of " + run.name + " does not hold " +
                          std::to_string(env.num_agents) + " agents");
  }
  std::string data;
  data.reserve(static_cast<size_t>(rollout_page_bytes(static_cast<int64_t>(runs.size()),
                                                      static_cast<int64_t>(first.frames.size()),
                                                      env.num_agents, steps)));
  data += "{\"format\":\"cvgnn-rollout-page\",\"version\":1,\"seed\":" + std::to_string(seed) +
          ",\"dt\":";
  append_number(data, env.dt);
  data += ",\"steps\":" + std::to_string(steps) + ",\"every\":" + std::to_string(every) +
          ",\"num_agents\":" + std::to_string(env.num_agents) + ",\"comm_radius\":";
  append_number(data, env.comm_radius);
  // Written only when it is not the swarm's, so flocking pages keep their bytes.
  if (metric != "velocity variance") data += ",\"metric\":" + script_safe_json(metric);
  data += ",\"frame_steps\":[";
  for (size_t f = 0; f < first.frame_steps.size(); ++f) {
    if (f) data += ',';
    data += std::to_string(first.frame_steps[f]);
  }
  data += "],\"runs\":[";
  for (size_t k = 0; k < runs.size(); ++k) {
    const RolloutRecording& run = runs[k];
    data += k ? ",{\"name\":" : "{\"name\":";
    data += script_safe_json(run.name);
    data += ",\"cost\":";
    append_number(data, run.cost);
    data += ",\"final_variance\":";
    append_number(data, run.final_variance);
    data += ",\"variance\":[";
    for (size_t t = 0; t < run.variance.size(); ++t) {
      if (t) data += ',';
      append_number(data, run.variance[t]);
    }
    data += "],\"frames\":[";
    // One flat array per frame: x, y, vx, vy, theta for each agent.
    for (size_t f = 0; f < run.frames.size(); ++f) {
      const SwarmState& s = run.frames[f];
      data += f ? ",[" : "[";
      for (int64_t i = 0; i < s.size(); ++i) {
        const auto a = static_cast<size_t>(i);
        if (i) data += ',';
        append_number(data, s.positions[a].real());
        data += ',';
        append_number(data, s.positions[a].imag());
        data += ',';
        append_number(data, s.velocities[a].real());
        data += ',';
        append_number(data, s.velocities[a].imag());
        data += ',';
        append_number(data, s.thetas[a]);
      }
      data += ']';
    }
    data += "]}";
  }
  data += "]}";
  return filled(detail::kRolloutPageTemplate,
                {{"__CVGNN_TITLE__", html_escaped(title)}, {"__CVGNN_DATA__", data}});
}

void write_rollout_page(const std::string& path, const std::vector<RolloutRecording>& runs,
                        const SwarmConfig& env, uint64_t seed, const std::string& title,
                        const std::string& metric) {
  core::write_file_atomically(path, rollout_page_html(runs, env, seed, title, metric));
}

}  // namespace cvgnn::sim
