#include "cvgnn/graph/angle.h"

#include <cmath>
#include <numbers>

namespace cvgnn::graph {

double wrap_angle(double a) {
  constexpr double pi = std::numbers::pi;
  if (a > -pi && a <= pi) return a;
  // Differences of two angles in [0, 2*pi) need one shift by 2*pi. For |a| in [pi, 4*pi] the
  // shift is exact (Sterbenz), so this agrees with the exact remainder below, which costs more.
  if (a > pi && a <= 4.0 * pi) {
    const double r = a - 2.0 * pi;
    if (r <= pi) return r;
  } else if (a <= -pi && a >= -4.0 * pi) {
    const double r = a + 2.0 * pi;
    if (r > -pi) return r;
  }
  // remainder is exact: the result is a - n * (2*pi) for the nearest integer n, in [-pi, pi].
  double r = std::remainder(a, 2.0 * pi);
  if (r <= -pi) r += 2.0 * pi;
  if (r > pi) r -= 2.0 * pi;
  return r;
}

}  // namespace cvgnn::graph
