#include "cvgnn/sim/eval/controller_names.h"

#include <charconv>

#include "cvgnn/core/error.h"

namespace cvgnn::sim {

std::optional<ControllerSpec> parse_controller_name(const std::string& name) {
  if (name == "nominal") return ControllerSpec{ControllerMode::kCentralized, 0};
  if (name == "decentralized") return ControllerSpec{ControllerMode::kDecentralized, 0};
  static const std::string kOracle = "oracle:";
  if (name.rfind(kOracle, 0) != 0) return std::nullopt;
  const std::string digits = name.substr(kOracle.size());
  int hops = 0;
  const char* end = digits.data() + digits.size();
  const auto [ptr, ec] = std::from_chars(digits.data(), end, hops);
  const bool decimal =
      !digits.empty() && digits.find_first_not_of("0123456789") == std::string::npos;
  if (!decimal || ec != std::errc() || ptr != end || hops < 1 || hops > kMaxOracleHops)
    throw core::Error("\"" + name + "\" is not an L-hop oracle: need oracle:L with L an integer " +
                      "from 1 to " + std::to_string(kMaxOracleHops));
  return ControllerSpec{ControllerMode::kLHopOracle, hops};
}

ControllerSpec controller_spec(const std::string& name) {
  const std::optional<ControllerSpec> spec = parse_controller_name(name);
  if (!spec)
    throw core::Error("controller must be " + std::string(kControllerNames) + ", got \"" + name +
                      "\"");
  return *spec;
}

std::string controller_name(const ControllerSpec& spec) {
  switch (spec.mode) {
    case ControllerMode::kCentralized:
      return "nominal";
    case ControllerMode::kDecentralized:
      return "decentralized";
    case ControllerMode::kLHopOracle:
      return "oracle:" + std::to_string(spec.hops);
  }
  return "";
}

NominalController make_controller(const SwarmConfig& env, const ControllerSpec& spec) {
  return NominalController(env, spec.mode, spec.hops);
}

}  // namespace cvgnn::sim
