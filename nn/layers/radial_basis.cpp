#include "cvgnn/nn/layers/radial_basis.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "cvgnn/core/error.h"
#include "cvgnn/graph/conditioned_aggregation.h"

namespace cvgnn::nn {

void RadialBasis::check() const {
  if (count < 1) throw core::Error("RadialBasis: count must be >= 1, got " + std::to_string(count));
  if (!std::isfinite(cutoff) || cutoff <= 0)
    throw core::Error("RadialBasis: the cutoff must be finite and > 0, got " +
                      std::to_string(cutoff));
}

std::string RadialBasis::to_string() const {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", cutoff);
  return std::string(kind == RadialBasisKind::kBessel ? "bessel" : "gaussian") + ":" +
         std::to_string(count) + ":" + buf;
}

RadialBasis RadialBasis::parse(const std::string& text) {
  const auto bad = [&](const std::string& why) -> RadialBasis {
    throw core::Error("RadialBasis: \"" + text + "\" " + why +
                      " (expected kind:count:cutoff, kind bessel or gaussian)");
  };
  const size_t a = text.find(':'), b = a == std::string::npos ? a : text.find(':', a + 1);
  if (b == std::string::npos) return bad("has not three parts");
  RadialBasis basis;
  const std::string kind = text.substr(0, a);
  if (kind == "bessel")
    basis.kind = RadialBasisKind::kBessel;
  else if (kind == "gaussian")
    basis.kind = RadialBasisKind::kGaussian;
  else
    return bad("names no basis");
  try {
    size_t used = 0;
    const std::string count = text.substr(a + 1, b - a - 1), cutoff = text.substr(b + 1);
    basis.count = std::stoll(count, &used);
    if (used != count.size()) return bad("has a bad count");
    basis.cutoff = std::stod(cutoff, &used);
    if (used != cutoff.size()) return bad("has a bad cutoff");
  } catch (const std::logic_error&) {
    return bad("has a bad number");
  }
  basis.check();
  return basis;
}

double radial_cutoff(double length, double cutoff) {
  const double d = length / cutoff;
  if (!(d < 1.0)) return 0.0;
  constexpr double p = 6;
  const double dp = std::pow(d, p);
  return 1.0 - (p + 1) * (p + 2) / 2 * dp + p * (p + 2) * dp * d - p * (p + 1) / 2 * dp * d * d;
}

template <class R>
core::Tensor<R> radial_basis(const core::Tensor<double>& lengths, const RadialBasis& basis) {
  basis.check();
  const int64_t e = lengths.numel(), b = basis.count;
  const double c = basis.cutoff;
  core::Tensor<R> out(core::Shape{e, b});
  for (int64_t k = 0; k < e; ++k) {
    const double l = lengths[k];
    if (!std::isfinite(l) || l < 0)
      throw core::Error("radial_basis: edge " + std::to_string(k) + " has length " +
                        std::to_string(l) + " (lengths must be finite and >= 0)");
    const double u = radial_cutoff(l, c);
    for (int64_t n = 1; n <= b; ++n) {
      double v;
      if (basis.kind == RadialBasisKind::kBessel) {
        const double w = double(n) * std::numbers::pi / c;
        v = std::sqrt(2.0 / c) * (l > 0 ? std::sin(w * l) / l : w);
      } else {
        const double mu = b > 1 ? c * double(n - 1) / double(b - 1) : 0.0, s = c / double(b);
        v = std::exp(-(l - mu) * (l - mu) / (2 * s * s));
      }
      out[k * b + n - 1] = R(v * u);
    }
  }
  return out;
}

template <class R>
std::shared_ptr<const core::Tensor<R>> edge_radial_basis(const graph::Graph& graph, int64_t column,
                                                         const RadialBasis& basis) {
  basis.check();
  const auto lengths = graph::edge_attribute_length(graph, column);
  // The key names the attributes (EdgeAttributes::id): graphs sharing the memo may carry others.
  return graph.memo<core::Tensor<R>>("cvgnn.radial_basis." + basis.to_string() + ".attributes" +
                                         std::to_string(graph.edge_attributes_ptr()->id) +
                                         ".column" + std::to_string(column) +
                                         (sizeof(R) == 4 ? ".f32" : ".f64"),
                                     [&] { return radial_basis<R>(*lengths, basis); });
}

std::vector<int64_t> radial_network_widths(const RadialBasis& basis,
                                           const std::vector<int64_t>& hidden, int64_t outputs) {
  basis.check();
  std::vector<int64_t> widths{basis.count};
  widths.insert(widths.end(), hidden.begin(), hidden.end());
  widths.push_back(std::max<int64_t>(outputs, 1));
  return widths;
}

void check_relative_position(const graph::Graph& graph, int64_t column, const char* layer) {
  if (!graph.has_edge_attributes())
    throw core::Error(std::string(layer) + ": the graph needs edge attributes holding the " +
                      "relative position r_ij (column " + std::to_string(column) +
                      "), and has none");
  const graph::RotationOrders& orders = graph.edge_attribute_orders();
  if (column < 0 || column >= orders.dim())
    throw core::Error(std::string(layer) + ": the relative position's column " +
                      std::to_string(column) + " is outside the graph's " +
                      std::to_string(orders.dim()) + " edge attribute columns");
  if (orders.order(column) != 1)
    throw core::Error(std::string(layer) + ": edge attribute column " + std::to_string(column) +
                      " has order " + std::to_string(orders.order(column)) +
                      "; the relative position has order 1");
}

template core::Tensor<float> radial_basis(const core::Tensor<double>&, const RadialBasis&);
template core::Tensor<double> radial_basis(const core::Tensor<double>&, const RadialBasis&);
template std::shared_ptr<const core::Tensor<float>> edge_radial_basis(const graph::Graph&, int64_t,
                                                                      const RadialBasis&);
template std::shared_ptr<const core::Tensor<double>> edge_radial_basis(const graph::Graph&, int64_t,
                                                                       const RadialBasis&);

}  // namespace cvgnn::nn
