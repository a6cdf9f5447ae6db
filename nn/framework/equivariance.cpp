#include "cvgnn/nn/framework/equivariance.h"

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <numeric>

#include "cvgnn/graph/frames.h"

namespace cvgnn::nn {

namespace {

std::string sci(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", x);
  return buf;
}

template <class T>
core::Tensor<T> evaluate(const GraphFunction<T>& f, const core::Tensor<T>& x,
                         const graph::Graph& g) {
  core::NoGradGuard inference;
  return f(core::Variable<T>(x), g).value();
}

std::vector<int64_t> random_permutation(int64_t n, core::Generator& gen) {
  std::vector<int64_t> p(n);
  std::iota(p.begin(), p.end(), 0);
  for (int64_t i = n - 1; i > 0; --i)
    std::swap(p[i], p[static_cast<int64_t>(gen.below(static_cast<uint64_t>(i + 1)))]);
  return p;
}

// Row i of `rows` moved to row permutation[i].
template <class T>
core::Tensor<T> permute_node_rows(const core::Tensor<T>& rows,
                                  const std::vector<int64_t>& permutation) {
  core::Tensor<T> out(rows.shape());
  const int64_t n = rows.rank() == 0 ? 0 : rows.dim(0);
  const int64_t width = n == 0 ? 0 : rows.numel() / n;
  for (int64_t i = 0; i < n; ++i)
    std::copy(rows.data() + i * width, rows.data() + (i + 1) * width,
              out.data() + permutation[i] * width);
  return out;
}

}  // namespace

template <class T>
double relative_error(const core::Tensor<T>& a, const core::Tensor<T>& b, double floor) {
  if (a.shape() != b.shape())
    throw core::Error("relative_error: shapes " + a.shape().to_string() + " and " +
                      b.shape().to_string() + " differ");
  double diff = 0, scale = 0;
  for (int64_t i = 0; i < a.numel(); ++i) {
    diff = std::max(diff, double(std::abs(a[i] - b[i])));
    scale = std::max(scale, double(std::abs(b[i])));
  }
  if (std::isnan(diff)) return diff;
  return diff / std::max(scale, floor);
}

graph::Graph permute_graph(const graph::Graph& g, const std::vector<int64_t>& permutation,
                           const std::vector<int64_t>& edge_order) {
  const int64_t n = g.num_nodes(), e = g.num_edges();
  if (int64_t(permutation.size()) != n || int64_t(edge_order.size()) != e)
    throw core::Error("permute_graph: need one entry per node and per edge");
  // Both must be permutations: every index in range, none twice.
  auto check = [](const std::vector<int64_t>& p, const char* what) {
    std::vector<char> seen(p.size(), 0);
    for (int64_t v : p) {
      if (v < 0 || v >= int64_t(p.size()) || seen[std::size_t(v)])
        throw core::Error(std::string("permute_graph: ") + what + " is not a permutation");
      seen[std::size_t(v)] = 1;
    }
  };
  check(permutation, "the node permutation");
  check(edge_order, "the edge order");
  std::vector<int64_t> src(e), dst(e);
  std::vector<core::cdouble> rot;
  std::vector<double> angle;
  for (int64_t k = 0; k < e; ++k) {
    const int64_t old = edge_order[k];
    src[k] = permutation[g.src()[old]];
    dst[k] = permutation[g.dst()[old]];
    if (g.has_rotations() && e > 0 && !g.rotations().empty()) rot.push_back(g.rotations()[old]);
    if (g.has_angles() && e > 0 && !g.angles().empty()) angle.push_back(g.angles()[old]);
  }
  graph::Graph out(n, core::Index(std::move(src)), core::Index(std::move(dst)), std::move(rot),
                   std::move(angle));
  if (g.has_edge_attributes()) {
    const auto& a = g.edge_attributes();
    const int64_t d = e == 0 ? 0 : a.numel() / e;
    core::Tensor<core::cdouble> pa(a.shape());
    for (int64_t k = 0; k < e; ++k)
      std::copy(a.data() + edge_order[k] * d, a.data() + (edge_order[k] + 1) * d, pa.data() + k * d);
    out = out.with_edge_attributes(std::move(pa), g.edge_attribute_orders());
  }
  return out;
}

template <class T>
EquivarianceResult assert_equivariant(const GraphFunction<T>& f, const core::Tensor<T>& x,
                                      const graph::Graph& g,
                                      const graph::RotationOrders& in_orders,
                                      const graph::RotationOrders& out_orders,
                                      const EquivarianceOptions& options) {
  using R = core::real_t<T>;
  if (x.rank() != 2 || x.dim(0) != g.num_nodes() || x.dim(1) != in_orders.dim())
    throw core::Error("assert_equivariant: x must be [" + std::to_string(g.num_nodes()) + ", " +
                      std::to_string(in_orders.dim()) + "] for orders " + in_orders.to_string() +
                      ", got " + x.shape().to_string());
  if constexpr (!core::is_complex_v<T>)
    if (!in_orders.is_invariant() || !out_orders.is_invariant())
      throw core::Error("assert_equivariant: real features are order 0");
  EquivarianceResult result;
  result.tolerance = options.tolerance >= 0 ? options.tolerance
                                            : (std::is_same_v<R, double> ? 1e-10 : 1e-4);
  core::Generator gen(options.seed);
  const core::Tensor<T> y = evaluate(f, x, g);
  if (y.rank() != 2 || y.dim(0) != g.num_nodes() || y.dim(1) != out_orders.dim())
    throw core::Error("assert_equivariant: the function returned " + y.shape().to_string() +
                      ", expected [" + std::to_string(g.num_nodes()) + ", " +
                      std::to_string(out_orders.dim()) + "] for orders " + out_orders.to_string());
  for (int trial = 0; trial < options.trials; ++trial) {
    if (options.frames) {
      const std::vector<double> delta = graph::random_perturbation(g.num_nodes(), gen);
      const core::Tensor<T> xd = graph::perturb_node_features(x, delta, in_orders);
      const core::Tensor<T> yd = evaluate(f, xd, graph::perturb_graph(g, delta));
      const core::Tensor<T> expected = graph::perturb_node_features(y, delta, out_orders);
      const double err = relative_error(yd, expected);
      result.frame_error = std::isnan(err) ? err : std::max(result.frame_error, err);
    }
    if (options.permutations) {
      const std::vector<int64_t> p = random_permutation(g.num_nodes(), gen);
      const std::vector<int64_t> order = random_permutation(g.num_edges(), gen);
      const core::Tensor<T> yp = evaluate(f, permute_node_rows(x, p), permute_graph(g, p, order));
      const double err = relative_error(yp, permute_node_rows(y, p));
      result.permutation_error = std::isnan(err) ? err : std::max(result.permutation_error, err);
    }
  }
  const bool frames_bad = !(result.frame_error <= result.tolerance);
  const bool perm_bad = !(result.permutation_error <= result.tolerance);
  if (frames_bad || perm_bad)
    throw core::Error("assert_equivariant: " +
                      std::string(frames_bad ? "not equivariant under frame changes" : "") +
                      (frames_bad && perm_bad ? " and " : "") +
                      (perm_bad ? "not equivariant under node permutations" : "") +
                      " (frame error " + sci(result.frame_error) + ", permutation error " +
                      sci(result.permutation_error) + ", tolerance " + sci(result.tolerance) +
                      ", seed " +
                      std::to_string(options.seed) + ", orders " + in_orders.to_string() +
                      " -> " + out_orders.to_string() + ")");
  return result;
}

#define CVGNN_INSTANTIATE(T)                                                                   \
  template double relative_error<T>(const core::Tensor<T>&, const core::Tensor<T>&, double);   \
  template EquivarianceResult assert_equivariant<T>(                                           \
      const GraphFunction<T>&, const core::Tensor<T>&, const graph::Graph&,                    \
      const graph::RotationOrders&, const graph::RotationOrders&, const EquivarianceOptions&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(std::complex<float>)
CVGNN_INSTANTIATE(std::complex<double>)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::nn
