// Shared by the graph tests (and, through nn_support.h, the layers above): random features,
// naive per-edge reference loops (independent of the CSR), the unfused gather -> multiply ->
// scatter_mean path built from core ops, and tensor comparison.
#pragma once

#include <algorithm>
#include <cmath>
#include <complex>
#include <vector>

#include "cvgnn/core/ops.h"
#include "cvgnn/graph/frames.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/scatter.h"
#include "support/core_support.h"

namespace cvgnn::testing {

using core::cdouble;
using core::cfloat;
using core::Generator;
using core::Shape;
using core::Tensor;
using core::Variable;
using graph::Graph;

// Entries with real (and imaginary) parts uniform in [-1, 1).
template <class T>
Tensor<T> random_tensor(const Shape& s, Generator& gen) {
  return Tensor<T>::uniform(s, gen, -1.0, 1.0);
}

// A graph assembled from parts (a batch, add_self_loops) has exactly the CSRs, counts and
// permuted frames the Graph constructor builds from the same edges (`fresh`).
inline void check_same_structure(const Graph& g, const Graph& fresh) {
  const auto &a = g.topology(), &b = fresh.topology();
  CHECK(a.src.values() == b.src.values());
  CHECK(a.dst.values() == b.dst.values());
  CHECK(a.in_ptr == b.in_ptr);
  CHECK(a.in_edge == b.in_edge);
  CHECK(a.in_src == b.in_src);
  CHECK(a.out_ptr == b.out_ptr);
  CHECK(a.out_edge == b.out_edge);
  CHECK(a.out_dst == b.out_dst);
  CHECK(a.in_count == b.in_count);
  CHECK(a.inv_in_count == b.inv_in_count);
  CHECK(g.rotations() == fresh.rotations());
  CHECK(g.angles() == fresh.angles());
  CHECK(g.edge_frames().in_rotation == fresh.edge_frames().in_rotation);
  CHECK(g.edge_frames().out_weight == fresh.edge_frames().out_weight);
}

// A random divisor of c (1 for c = 0): a head count for c channels.
inline int64_t random_heads(int64_t c, Generator& gen) {
  std::vector<int64_t> divisors;
  for (int64_t h = 1; h <= c; ++h)
    if (c % h == 0) divisors.push_back(h);
  return divisors.empty() ? 1 : divisors[gen.below(divisors.size())];
}

// A node count in 0..200, biased towards the small sizes where corner cases live.
inline int64_t random_size(Generator& gen) {
  switch (gen.below(4)) {
    case 0:
      return int64_t(gen.below(4));  // 0..3
    case 1:
      return int64_t(gen.below(20));
    default:
      return int64_t(gen.below(201));
  }
}

template <class T>
Tensor<T> cast_tensor(const Tensor<cdouble>& t) {
  Tensor<T> out(t.shape());
  for (int64_t i = 0; i < t.numel(); ++i) {
    if constexpr (core::is_complex_v<T>)
      out[i] = T(t[i]);
    else
      out[i] = T(t[i].real());
  }
  return out;
}
template <class T>
Tensor<T> cast_real_tensor(const Tensor<double>& t) {
  Tensor<T> out(t.shape());
  for (int64_t i = 0; i < t.numel(); ++i) out[i] = T(core::real_t<T>(t[i]));
  return out;
}

// max |a - b| over all elements; +inf when the shapes differ.
template <class T>
double max_abs_diff(const Tensor<T>& a, const Tensor<T>& b) {
  if (a.shape() != b.shape()) return INFINITY;
  double m = 0;
  for (int64_t i = 0; i < a.numel(); ++i) m = std::max(m, double(std::abs(a[i] - b[i])));
  return m;
}
template <class T>
double max_abs(const Tensor<T>& a) {
  double m = 0;
  for (int64_t i = 0; i < a.numel(); ++i) m = std::max(m, double(std::abs(a[i])));
  return m;
}

inline int64_t row_of(const Shape& s) {
  int64_t n = 1;
  for (int i = 1; i < s.rank(); ++i) n *= s[i];
  return n;
}

// ---- naive references: one pass over the edges in edge order -------------------------------

inline std::vector<double> naive_counts(const core::Index& index, int64_t n) {
  std::vector<double> c(n, 0.0);
  for (int64_t k = 0; k < index.size(); ++k) c[index[k]] += 1.0;
  return c;
}

// out[i] = (1 / max(c_i, 1)) sum_{k: dst_k = i} w_k * src_rows[from_k]; w_k = 1 if none given.
template <class T>
Tensor<T> naive_weighted_mean(const Tensor<T>& rows, const core::Index& from, const core::Index& to,
                              int64_t n, const std::vector<cdouble>* weights, bool mean) {
  const int64_t row = row_of(rows.shape());
  Tensor<T> out(rows.shape().with_dim(0, n));
  for (int64_t k = 0; k < to.size(); ++k)
    for (int64_t c = 0; c < row; ++c) {
      T w(1);
      if constexpr (core::is_complex_v<T>)
        if (weights) w = T((*weights)[k]);
      out[to[k] * row + c] += w * rows[from[k] * row + c];
    }
  if (mean) {
    const auto cnt = naive_counts(to, n);
    for (int64_t i = 0; i < n; ++i)
      for (int64_t c = 0; c < row; ++c) out[i * row + c] /= core::real_t<T>(std::max(cnt[i], 1.0));
  }
  return out;
}

inline core::Index iota(int64_t n) {
  std::vector<int64_t> v(n);
  for (int64_t i = 0; i < n; ++i) v[i] = i;
  return v;
}

// ---- the unfused path from core ops ---------------------------------------------------------

// gather -> multiply by rot_ij -> scatter-add -> divide by max(count, 1).
template <class T>
Variable<T> unfused_rotated_mean(const Variable<T>& x, const Graph& g) {
  const int64_t n = g.num_nodes(), c = row_of(x.shape());
  Variable<T> rot(cast_tensor<T>(g.rotation_tensor()));
  Variable<T> messages = core::mul(core::index_select(core::reshape(x, Shape{n, c}), g.src()), rot);
  Variable<T> sum = core::index_add(Variable<T>(Tensor<T>::zeros(Shape{n, c})), g.dst(), messages);
  Variable<T> divisor(cast_real_tensor<T>(g.mean_divisor_tensor()));
  return core::reshape(core::div(sum, divisor), x.shape());
}

template <class T>
Variable<T> unfused_mean_aggregate(const Variable<T>& x, const Graph& g) {
  return graph::scatter_mean(graph::gather(x, g.src()), g.dst(), g.num_nodes());
}

}  // namespace cvgnn::testing
