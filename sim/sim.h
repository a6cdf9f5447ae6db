// Umbrella header for the swarm environment.
#pragma once

#include "cvgnn/sim/env/frames.h"
#include "cvgnn/sim/env/metrics.h"
#include "cvgnn/sim/env/nominal_controller.h"
#include "cvgnn/sim/env/observation.h"
#include "cvgnn/sim/env/potential.h"
#include "cvgnn/sim/eval/rollout.h"
#include "cvgnn/sim/env/swarm.h"
#include "cvgnn/sim/env/swarm_config.h"
