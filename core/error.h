// The one exception type cvgnn throws for misuse: shape, dtype or index mismatches, bad files,
// non-finite inputs. Messages name the operation and the offending shapes or values.
#pragma once

#include <stdexcept>
#include <string>

namespace cvgnn::core {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace cvgnn::core
