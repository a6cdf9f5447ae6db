// The attention kernels (graph/detail/softmax_kernels.h, attention_kernels.h) against their
// scalar reference (graph/detail/attention_reference.h), at every layout of their layout lists
// (SoftmaxHeads, VectorHeads, HeadDotLengths; for the generic layout 0 head counts 3 and 6):
// edge_softmax's softmax, additive_attention's forward and backward, attention_aggregate's sink,
// head dots and one-channel passes. Graphs with nodes of in-degree 0, 1 and 97, none at all, edges
// in destination order (so whole chunks of alpha are stored at once) or shuffled, logits that make
// the forward fall back to the node's maximum (-inf, or far spread), slopes of 0, 0.2 and 1.5,
// float and double. Bits wherever the reference promises them; additive_softmax's alpha within
// rounding (attention_reference.h says why).
#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <string>
#include <type_traits>
#include <vector>

#include "cvgnn/graph/detail/attention_kernels.h"
#include "cvgnn/graph/detail/attention_reference.h"
#include "cvgnn/graph/detail/softmax_kernels.h"
#include "cvgnn/graph/graph.h"
#include "kernels/kernel_sweep.h"
#include "kernels/sweep_graph.h"

namespace {

// p + n, or null for the null data() of an empty vector (no arithmetic on a null pointer).
template <class T>
T* at(T* p, int64_t n) {
  return p ? p + n : p;
}

using namespace cvgnn;
namespace kern = graph::detail;
namespace ref = graph::detail::reference;
using testing::differing_bits;
using testing::random_reals;
using testing::sweep_graph;

// Elements further from the reference than a relative 1e-5 (float) or 1e-12 (double): for sums
// whose order the kernel chooses by the vector width.
template <class R>
int64_t beyond_rounding(const std::vector<R>& got, const std::vector<R>& want) {
  if (got.size() != want.size()) return -1;
  const double tol = std::is_same_v<R, float> ? 1e-5 : 1e-12;
  int64_t n = 0;
  for (size_t i = 0; i < got.size(); ++i)
    n += !(std::abs(double(got[i]) - double(want[i])) <= tol * std::abs(double(want[i])));
  return n;
}

struct Setting {
  int64_t nodes;
  bool sorted, paired;   // paired: a and b as one [N, 2H] tensor
  double slope, spread;  // spread: the logits' scale
  bool minus_inf;        // some source logits -inf
};

const Setting kSettings[] = {
    {0, true, false, 0.2, 1, false},   {1, true, true, 0.2, 1, false},
    {2, false, false, 0.2, 1, false},  {12, true, false, 0.2, 1, false},
    {12, false, true, 1.5, 1, false},  {70, true, true, 0.2, 1, false},
    {70, false, false, 0.0, 1, false}, {70, true, false, 0.2, 30, false},
    {70, true, true, 0.2, 1, true},    {40, false, true, 1.5, 30, false},
};

// The head counts that take layout H: H itself, or for the generic layout 0 others.
template <int H>
std::vector<int64_t> heads_of() {
  if constexpr (H > 0)
    return {H};
  else
    return {3, 6};
}

// Logits a and b of `heads` heads, rows ld apart (paired: in one array, b at column `heads`).
template <class R>
struct Logits {
  std::vector<R> a, b;  // b empty when paired
  int64_t ld;
  const R* av() const { return a.data(); }
  const R* bv(int64_t heads) const {
    if (!b.empty()) return b.data();
    return at(a.data(), heads);
  }
};
template <class R>
Logits<R> random_logits(const Setting& s, int64_t heads, core::Generator& gen) {
  Logits<R> l;
  l.ld = s.paired ? 2 * heads : heads;
  l.a = random_reals<R>(s.nodes * l.ld, gen);
  if (!s.paired) l.b = random_reals<R>(s.nodes * heads, gen);
  for (R& x : l.a) x *= R(s.spread);
  for (R& x : l.b) x *= R(s.spread);
  if (s.minus_inf)
    for (int64_t j = 0; j < s.nodes; j += 3)
      l.a[size_t(j * l.ld)] = -std::numeric_limits<R>::infinity();
  return l;
}

template <class R>
std::string describe(const Setting& s, int64_t heads) {
  return std::string(std::is_same_v<R, float> ? "float, " : "double, ") + std::to_string(s.nodes) +
         " nodes (" + (s.sorted ? "sorted" : "shuffled") + ", " +
         (s.paired ? "paired" : "separate") + " logits, slope " + std::to_string(s.slope) +
         ", spread " + std::to_string(s.spread) + (s.minus_inf ? ", -inf" : "") + "), " +
         std::to_string(heads) + " heads";
}

// edge_softmax's softmax (softmax_rows) at layout H.
template <class R, int H>
void check_edge_softmax(const Setting& s, core::Generator& gen) {
  for (const int64_t heads : heads_of<H>()) {
    const graph::Graph g = sweep_graph(s.nodes, s.sorted, gen);
    const graph::Topology& t = g.topology();
    auto scores = random_reals<R>(t.num_edges() * heads, gen);
    for (size_t e = 0; e < scores.size(); e += 7) scores[e] = -std::numeric_limits<R>::infinity();
    const R* sv = scores.data();
    const int64_t* in_edge = t.in_edge.data();
    std::vector<R> got(scores.size(), R(-7)), want(scores.size(), R(-7));
    kern::softmax_rows<R>(
        t,
        [&]<int HH>() {
          return [sv, in_edge, heads](int64_t k, int64_t, int64_t h) {
            return sv[in_edge[k] * (HH > 0 ? HH : heads) + h];
          };
        },
        got.data(), heads);
    ref::edge_softmax<R>(
        t.num_nodes, t.in_ptr.data(), in_edge, heads,
        [&](int64_t k, int64_t, int64_t h) { return sv[in_edge[k] * heads + h]; }, want.data());
    INFO("edge_softmax, layout " << H << ": " << describe<R>(s, heads));
    REQUIRE(differing_bits(got, want) == 0);
  }
}

// additive_attention's forward and backward; `vector`: H is a VectorHeads layout, else a
// SoftmaxHeads one that the generic passes take.
template <class R, int H, bool vector>
void check_additive(const Setting& s, core::Generator& gen) {
  for (const int64_t heads : heads_of<H>()) {
    INFO("additive_attention, " << (vector ? "vector" : "scalar") << " layout " << H << ": "
                                << describe<R>(s, heads));
    const graph::Graph g = sweep_graph(s.nodes, s.sorted, gen);
    const graph::Topology& t = g.topology();
    const Logits<R> l = random_logits<R>(s, heads, gen);
    const R slope = R(s.slope);
    const int64_t n = s.nodes, edges = t.num_edges();
    // The vector passes shift by a bound; the generic ones are edge_softmax's on the scores.
    std::vector<R> want(static_cast<size_t>(edges * heads));
    if (vector)
      ref::additive_softmax<R>(n, t.in_ptr.data(), t.in_src.data(), t.in_edge.data(), l.av(),
                               l.bv(heads), l.ld, heads, slope, want.data());
    else
      ref::edge_softmax<R>(
          n, t.in_ptr.data(), t.in_edge.data(), heads,
          [&](int64_t k, int64_t i, int64_t h) {
            return ref::leaky_relu(l.av()[t.in_src[k] * l.ld + h] + l.bv(heads)[i * l.ld + h],
                                   slope);
          },
          want.data());
    const auto alpha = kern::additive_softmax<R>(t, l.av(), l.bv(heads), l.ld, heads, slope);
    const std::vector<R> got(alpha.data(), alpha.data() + alpha.numel());
    if (vector)
      CHECK(beyond_rounding(got, want) == 0);
    else
      CHECK(differing_bits(got, want) == 0);
    if constexpr (vector) {  // the block kernel on two blocks of nodes, the second from a slot > 0
      R bound[2 * H];
      const bool bounded = kern::source_bounds(l.av(), n, l.ld, int64_t(H), bound, bound + H);
      std::vector<R> blocks(want.size(), R(-7));
      const int64_t middle = n / 3;
      for (auto [first, last] : {std::pair{int64_t(0), middle}, std::pair{middle, n}})
        kern::additive_softmax_block<R, H>(kern::in_slots(t), l.av(), l.bv(heads), l.ld, slope,
                                           bounded ? bound : nullptr, blocks.data(), first, last);
      CHECK(beyond_rounding(blocks, want) == 0);
    }
    // The backward, on the reference's alpha.
    const auto grad = random_reals<R>(edges * heads, gen);
    const int parts = vector ? 2 : 1;
    for (const bool source_gradient : {true, false}) {
      std::vector<R> ga(size_t(n * l.ld), R(-7)), gb(size_t(n * l.ld), R(0));
      std::vector<R> want_ga = ga, want_gb = gb, graw(static_cast<size_t>(edges * heads));
      R* gbv = s.paired ? at(gb.data(), heads) : gb.data();
      R* gav = s.paired ? gb.data() : ga.data();  // paired: a's gradient in the same rows
      kern::additive_softmax_backward<R>(t, want.data(), grad.data(), l.av(), l.bv(heads), l.ld,
                                         heads, slope, source_gradient ? gav : nullptr, gbv);
      R* want_gbv = s.paired ? at(want_gb.data(), heads) : want_gb.data();
      R* want_gav = s.paired ? want_gb.data() : want_ga.data();
      ref::additive_softmax_backward<R>(n, t.in_ptr.data(), t.in_src.data(), t.in_edge.data(),
                                        want.data(), grad.data(), l.av(), l.bv(heads), l.ld, heads,
                                        slope, parts, graw.data(), want_gbv);
      if (source_gradient)
        ref::sum_rows<R>(n, t.out_ptr.data(), t.out_edge.data(), graw.data(), heads, parts,
                         want_gav, l.ld);
      INFO("backward, grad_a " << source_gradient);
      CHECK(differing_bits(ga, want_ga) == 0);
      CHECK(differing_bits(gb, want_gb) == 0);
    }
  }
}

// attention_aggregate's sink at layout H, rows handed over whole (put) or head by head (row).
template <class R, int H>
void check_sink(const Setting& s, core::Generator& gen) {
  using HV = typename kern::HeadVector<R, H>::type;
  const graph::Graph g = sweep_graph(s.nodes, s.sorted, gen);
  const graph::Topology& t = g.topology();
  const int64_t n = s.nodes, edges = t.num_edges();
  const Logits<R> l = random_logits<R>({s.nodes, s.sorted, true, s.slope, s.spread, false}, H, gen);
  const auto alpha = random_reals<R>(edges * H, gen), grad_w = random_reals<R>(edges * H, gen),
             dot = random_reals<R>(n * H, gen);
  const R slope = R(s.slope);
  for (const bool by_row : {false, true}) {
    std::vector<R> graw(size_t(edges * H), R(-7)), gl(size_t(2 * n * H), R(-7));
    std::vector<R> want_graw = graw, want_gl = gl;
    const kern::AttentionSink<R, H> sink{alpha.data(), dot.data(), l.av(),      l.bv(H),
                                         2 * H,        slope,      graw.data(), at(gl.data(), H)};
    for (int64_t i = 0; i < n; ++i) {
      auto node = sink.node(i);
      for (int64_t k = t.in_ptr[i]; k < t.in_ptr[i + 1]; ++k) {
        const int64_t e = t.in_edge[k], j = t.in_src[k];
        if (by_row) {
          std::copy_n(grad_w.data() + e * H, H, node.row(e));
          node.row_done(e, j);
        } else {
          node.put(e, j, kern::load<HV>(grad_w.data() + e * H));
        }
      }
      node.done();
    }
    ref::attention_sink<R>(n, t.in_ptr.data(), t.in_src.data(), t.in_edge.data(), alpha.data(),
                           grad_w.data(), dot.data(), l.av(), l.bv(H), 2 * H, H, slope,
                           want_graw.data(), at(want_gl.data(), H));
    INFO("AttentionSink, layout " << H << (by_row ? " by row" : " by put") << ": "
                                  << describe<R>(s, H));
    CHECK(differing_bits(graw, want_graw) == 0);
    CHECK(differing_bits(gl, want_gl) == 0);
  }
}

// head_dots at layout Len (reals per head; 0: any width), over two ranges of heads.
template <class R, int Len>
void check_head_dots(core::Generator& gen) {
  for (const int64_t len : Len > 0 ? std::vector<int64_t>{Len} : std::vector<int64_t>{1, 3, 6}) {
    const int64_t count = 37;
    const auto gv = random_reals<R>(count * len, gen), ov = random_reals<R>(count * len, gen);
    std::vector<R> got(size_t(count), R(-7)), want = got;
    kern::head_dot_range<R>(gv.data(), ov.data(), got.data(), 0, 10, len);
    kern::head_dot_range<R>(gv.data(), ov.data(), got.data(), 10, count, len);
    ref::head_dots<R>(gv.data(), ov.data(), want.data(), 0, count, len);
    INFO("head_dots, layout " << Len << ", " << len << " reals per head");
    CHECK(differing_bits(got, want) == 0);
  }
}

// One head of one complex channel: the fused forward, and the backward by destination and by
// source, rotations conjugated or not, over two blocks of nodes.
template <class R, bool kConj>
void check_one_channel(const Setting& s, core::Generator& gen) {
  INFO("one channel, conj " << kConj << ": " << describe<R>(s, 1));
  const graph::Graph g = sweep_graph(s.nodes, s.sorted, gen);
  const graph::Topology& t = g.topology();
  const int64_t n = s.nodes, edges = t.num_edges(), middle = n / 2;
  const auto blocks = {std::pair{int64_t(0), middle}, std::pair{middle, n}};
  const Logits<R> l =
      random_logits<R>({s.nodes, s.sorted, true, s.slope, s.spread, s.minus_inf}, 1, gen);
  const R slope = R(s.slope);
  const auto parts = random_reals<double>(2 * edges, gen);
  std::vector<core::cdouble> power(static_cast<size_t>(edges));
  std::vector<std::complex<R>> rotation(static_cast<size_t>(edges));
  for (int64_t e = 0; e < edges; ++e)
    power[size_t(e)] = {parts[size_t(2 * e)], parts[size_t(2 * e + 1)]};
  for (int64_t k = 0; k < edges; ++k)
    rotation[size_t(k)] = std::complex<R>(power[size_t(t.in_edge[k])]);
  const auto x = random_reals<R>(2 * n, gen);
  const kern::SlotArrays in = kern::in_slots(t), out = kern::out_slots(t);

  R bound[2];
  const bool bounded = kern::source_bounds(l.av(), n, 2, 1, bound, bound + 1);
  std::vector<R> alpha(size_t(edges), R(-7)), o(size_t(2 * n), R(-7));
  for (auto [first, last] : blocks)
    kern::one_channel_attention_block<R, kConj>(in, l.av(), slope, bounded ? bound : nullptr,
                                                power.data(), x.data(), alpha.data(), o.data(),
                                                first, last);
  std::vector<R> want_alpha(alpha.size()), want_o(o.size(), R(-7));
  ref::additive_softmax<R>(n, t.in_ptr.data(), t.in_src.data(), t.in_edge.data(), l.av(), l.bv(1),
                           2, 1, slope, want_alpha.data());
  CHECK(beyond_rounding(alpha, want_alpha) == 0);
  // The weighted sum on the kernel's own alpha: bits.
  ref::one_channel_sum<R>(
      n, t.in_ptr.data(), t.in_src.data(),
      [&](int64_t k) {
        const core::cdouble rot = power[size_t(t.in_edge[k])];
        return (kConj ? std::conj(rot) : rot) * double(alpha[size_t(t.in_edge[k])]);
      },
      x.data(), want_o.data());
  CHECK(differing_bits(o, want_o) == 0);

  const auto grad = random_reals<R>(2 * n, gen);
  std::vector<R> graw(size_t(edges), R(-7)), gl(size_t(2 * n), R(-7)), gx(size_t(2 * n), R(-7));
  std::vector<R> want_graw = graw, want_gl = gl, want_gx = gx;
  for (auto [first, last] : blocks)
    kern::one_channel_attention_backward_block<R, kConj>(
        in, l.av(), slope, rotation.data(), x.data(), alpha.data(), grad.data(), o.data(),
        graw.data(), gl.data(), first, last);
  ref::one_channel_attention_backward<R>(
      n, t.in_ptr.data(), t.in_src.data(), t.in_edge.data(), l.av(), slope, rotation.data(), kConj,
      x.data(), alpha.data(), grad.data(), o.data(), want_graw.data(), want_gl.data());
  CHECK(differing_bits(graw, want_graw) == 0);
  for (const bool input_gradient : {true, false}) {
    for (auto [first, last] : blocks)
      kern::one_channel_attention_source_block<R, !kConj>(
          out, power.data(), alpha.data(), graw.data(), grad.data(),
          input_gradient ? gx.data() : nullptr, gl.data(), first, last);
    ref::one_channel_attention_source<R>(n, t.out_ptr.data(), t.out_dst.data(), t.out_edge.data(),
                                         power.data(), !kConj, alpha.data(), want_graw.data(),
                                         grad.data(), input_gradient ? want_gx.data() : nullptr,
                                         want_gl.data());
    INFO("grad_x " << input_gradient);
    CHECK(differing_bits(gl, want_gl) == 0);
    CHECK(differing_bits(gx, want_gx) == 0);
  }
}

template <class R>
void sweep(core::Generator& gen) {
  for (const Setting& s : kSettings) {
    core::kernels::for_each_layout(kern::SoftmaxHeads{}, [&]<int H>() {
      check_edge_softmax<R, H>(s, gen);
      if constexpr (H == 0) check_additive<R, H, false>(s, gen);
    });
    core::kernels::for_each_layout(kern::VectorHeads{}, [&]<int H>() {
      check_additive<R, H, true>(s, gen);
      check_sink<R, H>(s, gen);
    });
    check_one_channel<R, false>(s, gen);
    check_one_channel<R, true>(s, gen);
  }
  core::kernels::for_each_layout(kern::HeadDotLengths{},
                                 [&]<int Len>() { check_head_dots<R, Len>(gen); });
}

}  // namespace

KERNEL_SWEEP_CASE("the attention kernels match their scalar reference at every layout") {
  CVGNN_PROPERTY_GENERATOR(gen, 9202);
  sweep<float>(gen);
  sweep<double>(gen);
}
