#include "cvgnn/sim/env/potential_autodiff.h"

namespace cvgnn::sim {

// The paper's potential, its gradient by forward-mode autodiff of the one generic definition.
Potential flocking_potential() {
  return make_potential("flocking", FlockingPotential{});
}

}  // namespace cvgnn::sim
