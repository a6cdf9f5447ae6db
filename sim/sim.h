// Umbrella header for the swarm environment.
#pragma once

#include "cvgnn/sim/frames.h"
#include "cvgnn/sim/metrics.h"
#include "cvgnn/sim/nominal_controller.h"
#include "cvgnn/sim/observation.h"
#include "cvgnn/sim/potential.h"
#include "cvgnn/sim/rollout.h"
#include "cvgnn/sim/swarm.h"
#include "cvgnn/sim/swarm_config.h"
