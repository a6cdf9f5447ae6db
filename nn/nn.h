// Umbrella header for cvgnn's neural-network layer.
#pragma once

#include "cvgnn/nn/agent_runtime.h"
#include "cvgnn/nn/full_batch_optimizer.h"
#include "cvgnn/nn/loss.h"
#include "cvgnn/nn/model_file.h"
#include "cvgnn/nn/models.h"
#include "cvgnn/nn/optimizer.h"
