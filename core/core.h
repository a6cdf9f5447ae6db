// Umbrella header for cvgnn's engine: tensors, variables, ops and gradcheck.
#pragma once

#include "cvgnn/core/gradcheck.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/core/row_chain.h"
#include "cvgnn/core/tensor.h"
#include "cvgnn/core/thread_pool.h"
#include "cvgnn/core/variable.h"
