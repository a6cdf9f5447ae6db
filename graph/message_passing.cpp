// Kernels of the message-passing primitives. The fused aggregations stream a CSR: for each
// output row, a short list of (input row, weight) pairs. Complex rows are handled as interleaved
// real arrays; the complex multiply-add runs on 16-byte vectors (GCC/Clang vector extensions, so
// SSE2 or NEON without -march flags), which is ~2x faster than the loop GCC vectorises itself
// and gives bit-identical results.
#include "cvgnn/graph/message_passing.h"

#include <algorithm>
#include <cstring>
#include <string>
#include <type_traits>

#include "cvgnn/core/error.h"
#include "cvgnn/core/ops.h"

namespace cvgnn::graph {

namespace {

using core::Error;
using core::Node;
using core::Shape;
using core::Tensor;
using core::Variable;

// Elements per row along the first axis (1 for a rank-1 tensor).
int64_t row_size(const Shape& s) {
  int64_t n = 1;
  for (int i = 1; i < s.rank(); ++i) n *= s[i];
  return n;
}

void check_rows(const Shape& s, int64_t rows, const char* op, const char* what) {
  if (s.rank() < 1 || s[0] != rows)
    throw Error(std::string(op) + ": " + what + " of shape " + s.to_string() + " must have " +
                std::to_string(rows) + " rows");
}

void check_index(const core::Index& index, int64_t num_nodes, const char* op) {
  if (num_nodes < 0)
    throw Error(std::string(op) + ": num_nodes = " + std::to_string(num_nodes) + " is negative");
  const int64_t* p = index.data();
  for (int64_t k = 0, n = index.size(); k < n; ++k)
    if (p[k] < 0 || p[k] >= num_nodes)
      throw Error(std::string(op) + ": index[" + std::to_string(k) + "] = " + std::to_string(p[k]) +
                  " is out of range for " + std::to_string(num_nodes) + " nodes");
}

// Real view of a row-major tensor: complex rows become 2x as many interleaved reals.
template <class T>
constexpr int64_t kLanes = core::is_complex_v<T> ? 2 : 1;
template <class T>
core::real_t<T>* reals(T* p) {
  return reinterpret_cast<core::real_t<T>*>(p);
}
template <class T>
const core::real_t<T>* reals(const T* p) {
  return reinterpret_cast<const core::real_t<T>*>(p);
}

#if defined(__GNUC__) || defined(__clang__)
#define CVGNN_GRAPH_VECTORS 1
// The attribute cannot be applied to a template parameter, hence one typedef per precision.
typedef float Float4 __attribute__((vector_size(16)));
typedef double Double2 __attribute__((vector_size(16)));
// (re, im) pairs -> (im, re) pairs.
inline Float4 swap_pairs(Float4 v) {
#if defined(__clang__) || __GNUC__ >= 12
  return __builtin_shufflevector(v, v, 1, 0, 3, 2);
#else
  typedef int Int4 __attribute__((vector_size(16)));
  return __builtin_shuffle(v, Int4{1, 0, 3, 2});
#endif
}
inline Double2 swap_pairs(Double2 v) {
#if defined(__clang__) || __GNUC__ >= 12
  return __builtin_shufflevector(v, v, 1, 0);
#else
  typedef long long Long2 __attribute__((vector_size(16)));
  return __builtin_shuffle(v, Long2{1, 0});
#endif
}

template <class R>
using Vec = std::conditional_t<std::is_same_v<R, float>, Float4, Double2>;
template <class R>
constexpr int64_t kVecLanes = 16 / int64_t(sizeof(R));

template <class V, class R>
inline V load(const R* p) {
  V v;
  std::memcpy(&v, p, sizeof(V));
  return v;
}
template <class V, class R>
inline void store(R* p, V v) {
  std::memcpy(p, &v, sizeof(V));
}
#else
#define CVGNN_GRAPH_VECTORS 0
#endif

// The CSR kernels below compute, for every row r and rows of `len` reals,
//   out_row(r) = scale(r) * sum_{k in [ptr[r], ptr[r+1])} weight(k) * in_row(other[k]).
// Each output row is built in registers, a tile of four vectors at a time, and stored once:
// accumulating in memory instead makes every edge wait for the previous edge's store.

// Real weights (per slot) and real scales (per row).
template <class R, class Weight, class Scale>
void csr_real_weighted(int64_t rows, const int64_t* ptr, const int64_t* other, Weight weight,
                       Scale scale, const R* __restrict in, R* __restrict out, int64_t len) {
  for (int64_t r = 0; r < rows; ++r) {
    const int64_t begin = ptr[r], end = ptr[r + 1];
    const R s = scale(r);
    R* __restrict o = out + r * len;
    int64_t c = 0;
#if CVGNN_GRAPH_VECTORS
    using V = Vec<R>;
    constexpr int64_t L = kVecLanes<R>;
    for (; c + 4 * L <= len; c += 4 * L) {
      V a0{}, a1{}, a2{}, a3{};
      for (int64_t k = begin; k < end; ++k) {
        const R* x = in + other[k] * len + c;
        const R w = weight(k);
        a0 += w * load<V>(x);
        a1 += w * load<V>(x + L);
        a2 += w * load<V>(x + 2 * L);
        a3 += w * load<V>(x + 3 * L);
      }
      store(o + c, a0 * s);
      store(o + c + L, a1 * s);
      store(o + c + 2 * L, a2 * s);
      store(o + c + 3 * L, a3 * s);
    }
    for (; c + L <= len; c += L) {
      V a{};
      for (int64_t k = begin; k < end; ++k) a += weight(k) * load<V>(in + other[k] * len + c);
      store(o + c, a * s);
    }
#endif
    for (; c < len; ++c) {
      R a = 0;
      for (int64_t k = begin; k < end; ++k) a += weight(k) * in[other[k] * len + c];
      o[c] = a * s;
    }
  }
}

// Complex weights w[k] (held in double, cast to R) on rows of `channels` complex numbers stored
// as interleaved reals; scale (real, per row) may be null. Per pair:
//   Re o += a Re x - b Im x,  Im o += a Im x + b Re x   for w = a + i b.
template <class R>
void csr_complex_weighted(int64_t rows, const int64_t* ptr, const int64_t* other,
                          const core::cdouble* w, const double* scale, const R* __restrict in,
                          R* __restrict out, int64_t channels) {
  const int64_t len = 2 * channels;
  for (int64_t r = 0; r < rows; ++r) {
    const int64_t begin = ptr[r], end = ptr[r + 1];
    const R s = scale ? R(scale[r]) : R(1);
    R* __restrict o = out + r * len;
    int64_t c = 0;
#if CVGNN_GRAPH_VECTORS
    using V = Vec<R>;
    constexpr int64_t L = kVecLanes<R>;
    V sign;  // multiplies b: -b on real lanes, +b on imaginary lanes
    if constexpr (L == 4)
      sign = V{-1, 1, -1, 1};
    else
      sign = V{-1, 1};
    for (; c + 4 * L <= len; c += 4 * L) {
      V a0{}, a1{}, a2{}, a3{};
      for (int64_t k = begin; k < end; ++k) {
        const R* x = in + other[k] * len + c;
        const V A = V{} + R(w[k].real()), B = R(w[k].imag()) * sign;
        const V x0 = load<V>(x), x1 = load<V>(x + L), x2 = load<V>(x + 2 * L),
                x3 = load<V>(x + 3 * L);
        a0 += A * x0 + B * swap_pairs(x0);
        a1 += A * x1 + B * swap_pairs(x1);
        a2 += A * x2 + B * swap_pairs(x2);
        a3 += A * x3 + B * swap_pairs(x3);
      }
      store(o + c, a0 * s);
      store(o + c + L, a1 * s);
      store(o + c + 2 * L, a2 * s);
      store(o + c + 3 * L, a3 * s);
    }
    for (; c + L <= len; c += L) {
      V a{};
      for (int64_t k = begin; k < end; ++k) {
        const V A = V{} + R(w[k].real()), B = R(w[k].imag()) * sign;
        const V x = load<V>(in + other[k] * len + c);
        a += A * x + B * swap_pairs(x);
      }
      store(o + c, a * s);
    }
#endif
    for (; c < len; c += 2) {
      R re = 0, im = 0;
      for (int64_t k = begin; k < end; ++k) {
        const R a = R(w[k].real()), b = R(w[k].imag());
        const R* x = in + other[k] * len + c;
        re += a * x[0] - b * x[1];
        im += a * x[1] + b * x[0];
      }
      o[c] = re * s;
      o[c + 1] = im * s;
    }
  }
}

}  // namespace

template <class T>
Variable<T> gather(const Variable<T>& x, const core::Index& index) {
  return core::index_select(x, index);
}

template <class T>
Variable<T> scatter_sum(const Variable<T>& src, const core::Index& index, int64_t num_nodes) {
  const Tensor<T>& s = src.value();
  check_rows(s.shape(), index.size(), "scatter_sum", "src");
  check_index(index, num_nodes, "scatter_sum");
  const int64_t row = row_size(s.shape());
  Tensor<T> out(s.shape().with_dim(0, num_nodes));
  const int64_t* idx = index.data();
  for (int64_t k = 0, e = index.size(); k < e; ++k) {
    T* o = out.data() + idx[k] * row;
    const T* x = s.data() + k * row;
    for (int64_t c = 0; c < row; ++c) o[c] += x[c];
  }
  Node<T>* ps = src.node();
  return core::make_result<T>(
      std::move(out),
      [ps, index, row](Node<T>& self) {
        Tensor<T> g(ps->value.shape());
        const int64_t* idx = index.data();
        for (int64_t k = 0, e = index.size(); k < e; ++k)
          std::copy_n(self.grad.data() + idx[k] * row, row, g.data() + k * row);
        core::send_grad(ps, std::move(g));
      },
      src);
}

template <class T>
Variable<T> scatter_mean(const Variable<T>& src, const core::Index& index, int64_t num_nodes) {
  using R = core::real_t<T>;
  const Tensor<T>& s = src.value();
  check_rows(s.shape(), index.size(), "scatter_mean", "src");
  check_index(index, num_nodes, "scatter_mean");
  const int64_t row = row_size(s.shape());
  const int64_t* idx = index.data();
  auto count = std::make_shared<std::vector<R>>(num_nodes, R(0));
  for (int64_t k = 0, e = index.size(); k < e; ++k) (*count)[idx[k]] += R(1);
  for (R& c : *count) c = std::max(c, R(1));  // now the divisor
  Tensor<T> out(s.shape().with_dim(0, num_nodes));
  for (int64_t k = 0, e = index.size(); k < e; ++k) {
    T* o = out.data() + idx[k] * row;
    const T* x = s.data() + k * row;
    for (int64_t c = 0; c < row; ++c) o[c] += x[c];
  }
  for (int64_t i = 0; i < num_nodes; ++i)
    for (int64_t c = 0; c < row; ++c) out[i * row + c] /= (*count)[i];
  Node<T>* ps = src.node();
  return core::make_result<T>(
      std::move(out),
      [ps, index, row, count = std::move(count)](Node<T>& self) {
        Tensor<T> g(ps->value.shape());
        const int64_t* idx = index.data();
        for (int64_t k = 0, e = index.size(); k < e; ++k) {
          const T* gi = self.grad.data() + idx[k] * row;
          const R d = (*count)[idx[k]];
          for (int64_t c = 0; c < row; ++c) g[k * row + c] = gi[c] / d;
        }
        core::send_grad(ps, std::move(g));
      },
      src);
}

template <class T>
Variable<T> rotated_mean(const Variable<T>& x, const Graph& graph) {
  static_assert(core::is_complex_v<T>, "rotated_mean needs complex node features");
  using R = core::real_t<T>;
  const Tensor<T>& xv = x.value();
  check_rows(xv.shape(), graph.num_nodes(), "rotated_mean", "x");
  if (!graph.has_rotations())
    throw Error(
        "rotated_mean: the graph has no edge rotations (build it with rotations or "
        "Graph::from_orientations)");
  const int64_t channels = row_size(xv.shape());
  const Topology& t = graph.topology();
  const EdgeFrames& f = graph.edge_frames();
  Tensor<T> out(xv.shape());
  csr_complex_weighted<R>(t.num_nodes, t.in_ptr.data(), t.in_src.data(), f.in_rotation.data(),
                          t.inv_in_count.data(), reals(xv.data()), reals(out.data()), channels);
  Node<T>* px = x.node();
  return core::make_result<T>(
      std::move(out),
      [px, topo = graph.topology_ptr(), frames = graph.edge_frames_ptr(), channels](Node<T>& self) {
        // grad_x_j = sum over edges j -> i of conj(rot_ij) / max(count_i, 1) * g_i
        Tensor<T> g(px->value.shape());
        csr_complex_weighted<R>(topo->num_nodes, topo->out_ptr.data(), topo->out_dst.data(),
                                frames->out_weight.data(), nullptr, reals(self.grad.data()),
                                reals(g.data()), channels);
        core::send_grad(px, std::move(g));
      },
      x);
}

template <class T>
Variable<T> mean_aggregate(const Variable<T>& x, const Graph& graph) {
  using R = core::real_t<T>;
  const Tensor<T>& xv = x.value();
  check_rows(xv.shape(), graph.num_nodes(), "mean_aggregate", "x");
  const int64_t len = kLanes<T> * row_size(xv.shape());
  const Topology& t = graph.topology();
  Tensor<T> out(xv.shape());
  const double* inv = t.inv_in_count.data();
  csr_real_weighted<R>(
      t.num_nodes, t.in_ptr.data(), t.in_src.data(), [](int64_t) { return R(1); },
      [inv](int64_t r) { return R(inv[r]); }, reals(xv.data()), reals(out.data()), len);
  Node<T>* px = x.node();
  return core::make_result<T>(
      std::move(out),
      [px, topo = graph.topology_ptr(), len](Node<T>& self) {
        Tensor<T> g(px->value.shape());
        const double* inv = topo->inv_in_count.data();
        const int64_t* out_dst = topo->out_dst.data();
        csr_real_weighted<R>(
            topo->num_nodes, topo->out_ptr.data(), out_dst,
            [inv, out_dst](int64_t k) { return R(inv[out_dst[k]]); }, [](int64_t) { return R(1); },
            reals(self.grad.data()), reals(g.data()), len);
        core::send_grad(px, std::move(g));
      },
      x);
}

template <class T>
Variable<T> edge_mean(const Variable<T>& edge_values, const Graph& graph) {
  using R = core::real_t<T>;
  const Tensor<T>& ev = edge_values.value();
  check_rows(ev.shape(), graph.num_edges(), "edge_mean", "edge_values");
  const int64_t len = kLanes<T> * row_size(ev.shape());
  const Topology& t = graph.topology();
  Tensor<T> out(ev.shape().with_dim(0, t.num_nodes));
  const double* inv = t.inv_in_count.data();
  csr_real_weighted<R>(
      t.num_nodes, t.in_ptr.data(), t.in_edge.data(), [](int64_t) { return R(1); },
      [inv](int64_t r) { return R(inv[r]); }, reals(ev.data()), reals(out.data()), len);
  Node<T>* pe = edge_values.node();
  return core::make_result<T>(
      std::move(out),
      [pe, topo = graph.topology_ptr(), len](Node<T>& self) {
        // Each edge row is the gradient of its destination's row, scaled: one write per edge.
        Tensor<T> g(pe->value.shape());
        const R* gi = reals(self.grad.data());
        R* ge = reals(g.data());
        const int64_t* dst = topo->dst.data();
        for (int64_t k = 0, e = topo->num_edges(); k < e; ++k) {
          const R s = R(topo->inv_in_count[dst[k]]);
          const R* row = gi + dst[k] * len;
          for (int64_t c = 0; c < len; ++c) ge[k * len + c] = s * row[c];
        }
        core::send_grad(pe, std::move(g));
      },
      edge_values);
}

#define CVGNN_INSTANTIATE(T)                                                          \
  template Variable<T> gather(const Variable<T>&, const core::Index&);                \
  template Variable<T> scatter_sum(const Variable<T>&, const core::Index&, int64_t);  \
  template Variable<T> scatter_mean(const Variable<T>&, const core::Index&, int64_t); \
  template Variable<T> mean_aggregate(const Variable<T>&, const Graph&);              \
  template Variable<T> edge_mean(const Variable<T>&, const Graph&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(core::cfloat)
CVGNN_INSTANTIATE(core::cdouble)
#undef CVGNN_INSTANTIATE
template Variable<core::cfloat> rotated_mean(const Variable<core::cfloat>&, const Graph&);
template Variable<core::cdouble> rotated_mean(const Variable<core::cdouble>&, const Graph&);

}  // namespace cvgnn::graph
