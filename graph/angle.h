// Angles of edges and frames, wrapped to one interval (SPEC.md section 1).
#pragma once

namespace cvgnn::graph {

// The angle congruent to `a` modulo 2*pi in (-pi, pi] (pi being std::numbers::pi); NaN for
// non-finite input.
double wrap_angle(double a);

}  // namespace cvgnn::graph
