// Kernels of the message-passing primitives. The fused aggregations stream a CSR: for each
// output row, a short list of (input row, weight) pairs. Complex rows are handled as interleaved
// real arrays; the complex multiply-add runs on GCC/Clang vector extensions as wide as the target
// allows (16 bytes, so SSE2 or NEON, without -march flags; 64 with AVX-512), which is ~2x faster
// than the loop GCC vectorises itself at the same width and gives bit-identical results.
#include "cvgnn/graph/message_passing.h"

#include <algorithm>
#include <cstring>
#include <string>
#include <type_traits>
#include <utility>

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
// Vectors as wide as the target's registers (-march=native: 64 bytes with AVX-512), and 16-byte
// vectors (SSE2/NEON) for the columns left over. The attribute cannot take a template parameter,
// hence one typedef per precision and width.
#if defined(__AVX512F__)
#define CVGNN_WIDE_BYTES 64
#elif defined(__AVX__)
#define CVGNN_WIDE_BYTES 32
#else
#define CVGNN_WIDE_BYTES 16
#endif
typedef float FloatWide __attribute__((vector_size(CVGNN_WIDE_BYTES)));
typedef double DoubleWide __attribute__((vector_size(CVGNN_WIDE_BYTES)));
typedef float Float4 __attribute__((vector_size(16)));
typedef double Double2 __attribute__((vector_size(16)));
typedef float Float2 __attribute__((vector_size(8)));  // one complex<float>

template <class V>
constexpr int kVecLanes = int(sizeof(V) / sizeof(decltype(V{}[0])));

// The vector types the kernels use for rows of R: full width, 16 bytes, and one complex pair.
template <class R>
struct VectorTypes {
  static constexpr bool single = std::is_same_v<R, float>;
  using Wide = std::conditional_t<single, FloatWide, DoubleWide>;
  using Narrow = std::conditional_t<single, Float4, Double2>;
  using Pair = std::conditional_t<single, Float2, Double2>;
};

// (re, im) pairs -> (im, re) pairs.
template <class V, std::size_t... I>
inline V swap_pairs(V v, std::index_sequence<I...>) {
#if defined(__clang__) || __GNUC__ >= 12
  return __builtin_shufflevector(v, v, (I ^ 1)...);
#else
  using Int = std::conditional_t<sizeof(v[0]) == 4, int, long long>;
  typedef Int IntV __attribute__((vector_size(sizeof(V))));
  return __builtin_shuffle(v, IntV{Int(I ^ 1)...});
#endif
}
template <class V>
inline V swap_pairs(V v) {
  return swap_pairs(v, std::make_index_sequence<kVecLanes<V>>{});
}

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

// Columns [c, c + K lanes) of one output row: the sum over the row's edges k of term(k, x_k)
// (x_k: the same columns of input row other[k]), built in K registers and stored once, scaled.
// Accumulating in memory instead makes every edge wait for the previous edge's store.
template <int K, class V, class R, class Term>
inline void row_tile(int64_t begin, int64_t end, const int64_t* other, const R* __restrict in,
                     int64_t len, int64_t c, R s, R* __restrict o, const Term& term) {
  constexpr int L = kVecLanes<V>;
  V acc[K] = {};
  for (int64_t k = begin; k < end; ++k) {
    const R* x = in + other[k] * len + c;
    const auto coeff = term.coefficients(k);
#pragma GCC unroll 4
    for (int j = 0; j < K; ++j) acc[j] += term.apply(coeff, load<V>(x + j * L));
  }
#pragma GCC unroll 4
  for (int j = 0; j < K; ++j) store(o + c + j * L, acc[j] * s);
}

// A row narrower than one wide vector in a single pass over its edges: K1 vectors V1 and K2
// vectors V2 side by side (walking the edge list once per tier instead costs a pass each).
template <int K1, int K2, class V1, class V2, class R, class Term1, class Term2>
inline void row_tile_mixed(int64_t begin, int64_t end, const int64_t* other, const R* __restrict in,
                           int64_t len, R s, R* __restrict o, const Term1& t1, const Term2& t2) {
  constexpr int L1 = kVecLanes<V1>, L2 = kVecLanes<V2>;
  V1 a[K1 > 0 ? K1 : 1] = {};
  V2 b[K2 > 0 ? K2 : 1] = {};
  for (int64_t k = begin; k < end; ++k) {
    const R* x = in + other[k] * len;
    if constexpr (K1 > 0) {
      const auto c1 = t1.coefficients(k);
#pragma GCC unroll 4
      for (int j = 0; j < K1; ++j) a[j] += t1.apply(c1, load<V1>(x + j * L1));
    }
    if constexpr (K2 > 0) {
      const auto c2 = t2.coefficients(k);
#pragma GCC unroll 4
      for (int j = 0; j < K2; ++j) b[j] += t2.apply(c2, load<V2>(x + K1 * L1 + j * L2));
    }
  }
#pragma GCC unroll 4
  for (int j = 0; j < K1; ++j) store(o + j * L1, a[j] * s);
#pragma GCC unroll 4
  for (int j = 0; j < K2; ++j) store(o + K1 * L1 + j * L2, b[j] * s);
}

// One output row over all its columns: tiles of four, two and one wide vectors, then 16-byte
// vectors, then (float) one 8-byte pair, then scalars for what is left. The narrower tiers matter
// for the paper's odd widths: 3 input features and 1 output are complex rows of 6 and 2 floats.
template <class R, class WideTerm, class NarrowTerm, class PairTerm>
inline void csr_row(int64_t begin, int64_t end, const int64_t* other, const R* __restrict in,
                    int64_t len, R s, R* __restrict o, const WideTerm& wide,
                    const NarrowTerm& narrow, const PairTerm& pair) {
  using Wide = typename VectorTypes<R>::Wide;
  using Narrow = typename VectorTypes<R>::Narrow;
  using Pair = typename VectorTypes<R>::Pair;
  constexpr int64_t L = kVecLanes<Wide>, N = kVecLanes<Narrow>, P = kVecLanes<Pair>;
  if constexpr (N < L && P < N && 4 * N >= L) {
    if (len < L) {  // up to three narrow vectors and a pair, in one pass
      const int64_t narrow_count = len / N;
      const bool with_pair = len % N >= P;
      const int64_t done = narrow_count * N + (with_pair ? P : 0);
      switch (narrow_count * 2 + (with_pair ? 1 : 0)) {
        case 1:
          row_tile_mixed<0, 1, Narrow, Pair>(begin, end, other, in, len, s, o, narrow, pair);
          break;
        case 2:
          row_tile_mixed<1, 0, Narrow, Pair>(begin, end, other, in, len, s, o, narrow, pair);
          break;
        case 3:
          row_tile_mixed<1, 1, Narrow, Pair>(begin, end, other, in, len, s, o, narrow, pair);
          break;
        case 4:
          row_tile_mixed<2, 0, Narrow, Pair>(begin, end, other, in, len, s, o, narrow, pair);
          break;
        case 5:
          row_tile_mixed<2, 1, Narrow, Pair>(begin, end, other, in, len, s, o, narrow, pair);
          break;
        case 6:
          row_tile_mixed<3, 0, Narrow, Pair>(begin, end, other, in, len, s, o, narrow, pair);
          break;
        case 7:
          row_tile_mixed<3, 1, Narrow, Pair>(begin, end, other, in, len, s, o, narrow, pair);
          break;
        default:
          break;
      }
      for (int64_t c = done; c < len; c += WideTerm::scalar_step)
        wide.scalar(begin, end, other, in, len, c, s, o);
      return;
    }
  }
  int64_t c = 0;
  for (; c + 4 * L <= len; c += 4 * L) row_tile<4, Wide>(begin, end, other, in, len, c, s, o, wide);
  if (c + 2 * L <= len) {
    row_tile<2, Wide>(begin, end, other, in, len, c, s, o, wide);
    c += 2 * L;
  }
  if (c + L <= len) {
    row_tile<1, Wide>(begin, end, other, in, len, c, s, o, wide);
    c += L;
  }
  if constexpr (N < L) {
    if (c + 2 * N <= len) {
      row_tile<2, Narrow>(begin, end, other, in, len, c, s, o, narrow);
      c += 2 * N;
    }
    if (c + N <= len) {
      row_tile<1, Narrow>(begin, end, other, in, len, c, s, o, narrow);
      c += N;
    }
  }
  if constexpr (P < N) {
    if (c + P <= len) {
      row_tile<1, Pair>(begin, end, other, in, len, c, s, o, pair);
      c += P;
    }
  }
  for (; c < len; c += WideTerm::scalar_step) wide.scalar(begin, end, other, in, len, c, s, o);
}
#else
#define CVGNN_GRAPH_VECTORS 0
#endif

// The CSR kernels below compute, for every row r and rows of `len` reals,
//   out_row(r) = scale(r) * sum_{k in [ptr[r], ptr[r+1])} weight(k) * in_row(other[k]).
// Results are bit-identical across vector widths: every lane adds the same terms in edge order.

// Real weights (per slot) and real scales (per row).
template <class R, class Weight>
struct RealTerm {
  Weight weight;
  static constexpr int64_t scalar_step = 1;
  R coefficients(int64_t k) const { return weight(k); }
  template <class V>
  V apply(R w, V x) const {
    return w * x;
  }
  void scalar(int64_t begin, int64_t end, const int64_t* other, const R* in, int64_t len, int64_t c,
              R s, R* o) const {
    R a = 0;
    for (int64_t k = begin; k < end; ++k) a += weight(k) * in[other[k] * len + c];
    o[c] = a * s;
  }
};

template <class R, class Weight, class Scale>
void csr_real_weighted(int64_t rows, const int64_t* ptr, const int64_t* other, Weight weight,
                       Scale scale, const R* __restrict in, R* __restrict out, int64_t len) {
  const RealTerm<R, Weight> term{weight};
  for (int64_t r = 0; r < rows; ++r) {
#if CVGNN_GRAPH_VECTORS
    csr_row<R>(ptr[r], ptr[r + 1], other, in, len, scale(r), out + r * len, term, term, term);
#else
    for (int64_t c = 0; c < len; ++c)
      term.scalar(ptr[r], ptr[r + 1], other, in, len, c, scale(r), out + r * len);
#endif
  }
}

// Complex weights w[k] (held in double, cast to R) on rows of `channels` complex numbers stored
// as interleaved reals. Per pair, for w = a + i b:
//   Re o += a Re x - b Im x,  Im o += a Im x + b Re x,
// i.e. o += a x + b (-Im x, Re x): a broadcast, and b times the pair-swapped x with a sign.
template <class R>
void complex_pair(const core::cdouble* w, int64_t begin, int64_t end, const int64_t* other,
                  const R* in, int64_t len, int64_t c, R s, R* o) {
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

#if CVGNN_GRAPH_VECTORS
template <class R, class V>
struct ComplexTerm {
  const core::cdouble* w;
  V sign;  // -1 on real lanes, +1 on imaginary lanes
  static constexpr int64_t scalar_step = 2;
  explicit ComplexTerm(const core::cdouble* weights) : w(weights) {
    for (int i = 0; i < kVecLanes<V>; ++i) sign[i] = i % 2 ? R(1) : R(-1);
  }
  std::pair<V, V> coefficients(int64_t k) const {
    return {V{} + R(w[k].real()), R(w[k].imag()) * sign};
  }
  V apply(const std::pair<V, V>& ab, V x) const { return ab.first * x + ab.second * swap_pairs(x); }
  void scalar(int64_t begin, int64_t end, const int64_t* other, const R* in, int64_t len, int64_t c,
              R s, R* o) const {
    complex_pair(w, begin, end, other, in, len, c, s, o);
  }
};
#endif

// scale (real, per row) may be null.
template <class R>
void csr_complex_weighted(int64_t rows, const int64_t* ptr, const int64_t* other,
                          const core::cdouble* w, const double* scale, const R* __restrict in,
                          R* __restrict out, int64_t channels) {
  const int64_t len = 2 * channels;
#if CVGNN_GRAPH_VECTORS
  const ComplexTerm<R, typename VectorTypes<R>::Wide> wide(w);
  const ComplexTerm<R, typename VectorTypes<R>::Narrow> narrow(w);
  const ComplexTerm<R, typename VectorTypes<R>::Pair> pair(w);
#endif
  for (int64_t r = 0; r < rows; ++r) {
    const R s = scale ? R(scale[r]) : R(1);
#if CVGNN_GRAPH_VECTORS
    csr_row<R>(ptr[r], ptr[r + 1], other, in, len, s, out + r * len, wide, narrow, pair);
#else
    for (int64_t c = 0; c < len; c += 2)
      complex_pair(w, ptr[r], ptr[r + 1], other, in, len, c, s, out + r * len);
#endif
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
        auto g = Tensor<T>::uninitialized(ps->value.shape());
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
        auto g = Tensor<T>::uninitialized(ps->value.shape());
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
  auto out = Tensor<T>::uninitialized(xv.shape());
  csr_complex_weighted<R>(t.num_nodes, t.in_ptr.data(), t.in_src.data(), f.in_rotation.data(),
                          t.inv_in_count.data(), reals(xv.data()), reals(out.data()), channels);
  Node<T>* px = x.node();
  return core::make_result<T>(
      std::move(out),
      [px, topo = graph.topology_ptr(), frames = graph.edge_frames_ptr(), channels](Node<T>& self) {
        // grad_x_j = sum over edges j -> i of conj(rot_ij) / max(count_i, 1) * g_i
        auto g = Tensor<T>::uninitialized(px->value.shape());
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
  auto out = Tensor<T>::uninitialized(xv.shape());
  const double* inv = t.inv_in_count.data();
  csr_real_weighted<R>(
      t.num_nodes, t.in_ptr.data(), t.in_src.data(), [](int64_t) { return R(1); },
      [inv](int64_t r) { return R(inv[r]); }, reals(xv.data()), reals(out.data()), len);
  Node<T>* px = x.node();
  return core::make_result<T>(
      std::move(out),
      [px, topo = graph.topology_ptr(), len](Node<T>& self) {
        auto g = Tensor<T>::uninitialized(px->value.shape());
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
  auto out = Tensor<T>::uninitialized(ev.shape().with_dim(0, t.num_nodes));
  const double* inv = t.inv_in_count.data();
  csr_real_weighted<R>(
      t.num_nodes, t.in_ptr.data(), t.in_edge.data(), [](int64_t) { return R(1); },
      [inv](int64_t r) { return R(inv[r]); }, reals(ev.data()), reals(out.data()), len);
  Node<T>* pe = edge_values.node();
  return core::make_result<T>(
      std::move(out),
      [pe, topo = graph.topology_ptr(), len](Node<T>& self) {
        // Each edge row is the gradient of its destination's row, scaled: one write per edge.
        auto g = Tensor<T>::uninitialized(pe->value.shape());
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
