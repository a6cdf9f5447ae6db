// The controllers a command line or a --compare list names: "nominal" (the centralized nominal
// law), "decentralized", and "oracle:L" (the L-hop oracle, nominal_controller.h, L in
// [1, kMaxOracleHops]). Any other name is a model file.
#pragma once

#include <optional>
#include <string>

#include "cvgnn/sim/env/nominal_controller.h"

namespace cvgnn::sim {

inline constexpr int kMaxOracleHops = 16;
// The accepted names, for messages (16: kMaxOracleHops).
inline constexpr const char* kControllerNames = "nominal, decentralized or oracle:L (L = 1..16)";

struct ControllerSpec {
  ControllerMode mode = ControllerMode::kCentralized;
  int hops = 0;  // L of the oracle; 0 for the other modes
};

// The controller `name` names, or nullopt when it names none (so it is a model file). A name
// that starts with "oracle:" is always a controller: core::Error when its L is not an integer
// (decimal digits) in [1, kMaxOracleHops] ("oracle:0", "oracle:x", "oracle:").
std::optional<ControllerSpec> parse_controller_name(const std::string& name);

// The same, with core::Error (naming kControllerNames) for a name that is not a controller.
ControllerSpec controller_spec(const std::string& name);

// "nominal", "decentralized" or "oracle:L".
std::string controller_name(const ControllerSpec& spec);

NominalController make_controller(const SwarmConfig& env, const ControllerSpec& spec);

}  // namespace cvgnn::sim
