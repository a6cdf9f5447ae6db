// Internal (not installed): the forward kernels of the attention ops (attention.cpp,
// attention_aggregate.cpp): softmax over each node's incoming edges, and GAT's additive scores
// with their softmax in one pass (additive_softmax), with the checks of their inputs; and the
// head counts the attention kernels have layouts for (SoftmaxHeads, VectorHeads), which the
// kernel-reference test (tests/kernels/attention_sweep.cpp) runs one by one.
#pragma once

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "cvgnn/core/dtype.h"
#include "cvgnn/core/error.h"
#include "cvgnn/core/fast_math.h"
#include "cvgnn/core/storage.h"
#include "cvgnn/core/tensor.h"
#include "cvgnn/graph/detail/csr_kernels.h"
#include "cvgnn/graph/detail/edge_slots.h"
#include "cvgnn/graph/graph.h"

namespace cvgnn::graph::detail {

// Internal linkage: see edge_slots.h.
namespace {

using core::Error;
using core::Shape;
using core::Tensor;

// Throws unless every value is finite or -inf (NaN and +inf have no softmax weight).
template <class R>
void check_scores(const Tensor<R>& s, int64_t heads, const char* op, const char* what,
                  const char* row) {
  // A branch-free count first (it vectorises); the position only when there is something to
  // report.
  int64_t bad = 0;
  for (int64_t k = 0; k < s.numel(); ++k)
    bad += int64_t(s[k] != s[k]) + int64_t(s[k] == std::numeric_limits<R>::infinity());
  for (int64_t k = 0; bad > 0 && k < s.numel(); ++k)
    if (std::isnan(s[k]) || s[k] == std::numeric_limits<R>::infinity())
      throw Error(std::string(op) + ": " + what + " " + std::to_string(double(s[k])) + " of " +
                  row + " " + std::to_string(k / std::max<int64_t>(heads, 1)) + " is not finite");
}

// alpha = softmax over each node's incoming edges, per head, of score(k, i, h) for slot k of node
// i. The scores are written in slot order (each node's incoming edges contiguous) and shifted by
// the node's maximum, so that the exponentials are one vectorised pass over a contiguous array
// (a scalar exp per edge and head was most of the op), then normalised per node and written back
// in edge order. H > 0: the head count at compile time, so that the per-node maxima and totals
// live in registers (in a heap array they were reloaded after every store to the scores).
template <class R, int H, class Score>
void softmax_node_range(const Topology& t, const Score& score, R* out, int64_t runtime_heads,
                        int64_t first, int64_t last) {
  constexpr R minus_inf = -std::numeric_limits<R>::infinity();
  constexpr int64_t kStack = H > 0 ? H : 1;
  const int64_t heads = H > 0 ? H : runtime_heads;
  const int64_t first_slot = t.in_ptr[first], slots = t.in_ptr[last] - first_slot;
  core::Storage<R> buffer(size_t(slots * heads));
  std::vector<R> heap(H > 0 ? 0 : size_t(heads));
  R stack[kStack];
  R* top = H > 0 ? stack : heap.data();
  R* v = buffer.data();  // slot k of the graph at (k - first_slot) * heads
  if constexpr (H > 0 && requires(int64_t k) { score.row(k); }) {
    // Scores that are rows of H values in memory (edge_softmax's): each slot's H heads as one
    // vector, lane by lane the arithmetic of the per-head loops below (the same bits).
    using V = typename HeadVector<R, H>::type;
    const V zero{}, vminus_inf = zero + minus_inf;
    for (int64_t i = first; i < last; ++i) {
      const int64_t begin = t.in_ptr[i], end = t.in_ptr[i + 1];
      V top = vminus_inf;
      for (int64_t k = begin; k < end; ++k) {
        const V x = detail::load<V>(score.row(k));
        detail::store(v + (k - first_slot) * H, x);
        top = top < x ? x : top;  // std::max(top, x)
      }
      top = top == vminus_inf ? zero : top;
      for (int64_t k = begin; k < end; ++k) {
        R* row = v + (k - first_slot) * H;
        detail::store(row, detail::load<V>(row) - top);
      }
    }
    for (int64_t j = 0, n = slots * H; j < n; ++j) v[j] = core::detail::real_exp(v[j]);
    for (int64_t i = first; i < last; ++i) {
      const int64_t begin = t.in_ptr[i], end = t.in_ptr[i + 1];
      V total = zero;
      for (int64_t k = begin; k < end; ++k) total += detail::load<V>(v + (k - first_slot) * H);
      const V inv = total > zero ? (zero + R(1)) / total : zero;
      for (int64_t k = begin; k < end; ++k)
        detail::store(out + t.in_edge[k] * H, detail::load<V>(v + (k - first_slot) * H) * inv);
    }
    return;
  }
  for (int64_t i = first; i < last; ++i) {
    const int64_t begin = t.in_ptr[i], end = t.in_ptr[i + 1];
    for (int64_t h = 0; h < heads; ++h) top[h] = minus_inf;
    for (int64_t k = begin; k < end; ++k) {
      R* row = v + (k - first_slot) * heads;
      for (int64_t h = 0; h < heads; ++h) {
        const R x = score(k, i, h);
        row[h] = x;
        top[h] = std::max(top[h], x);
      }
    }
    // All -inf: every weight 0 (exp(-inf - -inf) would be NaN; exp(-inf) is 0).
    for (int64_t h = 0; h < heads; ++h) top[h] = top[h] == minus_inf ? R(0) : top[h];
    for (int64_t k = begin; k < end; ++k)
      for (int64_t h = 0; h < heads; ++h) v[(k - first_slot) * heads + h] -= top[h];
  }
  for (int64_t j = 0, n = slots * heads; j < n; ++j) v[j] = core::detail::real_exp(v[j]);
  R* total = top;
  for (int64_t i = first; i < last; ++i) {
    const int64_t begin = t.in_ptr[i], end = t.in_ptr[i + 1];
    for (int64_t h = 0; h < heads; ++h) total[h] = 0;
    for (int64_t k = begin; k < end; ++k)
      for (int64_t h = 0; h < heads; ++h) total[h] += v[(k - first_slot) * heads + h];
    for (int64_t h = 0; h < heads; ++h) total[h] = total[h] > 0 ? R(1) / total[h] : R(0);
    for (int64_t k = begin; k < end; ++k) {
      R* a = out + t.in_edge[k] * heads;
      for (int64_t h = 0; h < heads; ++h) a[h] = v[(k - first_slot) * heads + h] * total[h];
    }
  }
}

// The head counts with a kernel of their own (the per-node maxima and totals in registers), then
// 0: any other count, read at run time. The first layout whose H is the head count (or 0) runs.
using SoftmaxHeads = LayoutList<Layout<1>, Layout<2>, Layout<4>, Layout<8>, Layout<0>>;

// f.template operator()<N>() for the first layout N of `list` that takes `count` (N == count, or
// N == 0 for any count); returns whether one did.
template <class List, class F>
CVGNN_KERNEL_INLINE inline bool dispatch_count(List list, int64_t count, F&& f) {
  return dispatch(list, [&]<int N>() CVGNN_KERNEL_INLINE {
    if (N != 0 && N != count) return false;
    f.template operator()<N>();
    return true;
  });
}
// Whether `count` has a layout in `list`.
template <class List>
bool has_layout(List list, int64_t count) {
  return dispatch_count(list, count, []<int>() CVGNN_KERNEL_INLINE {});
}

// softmax_node_range over blocks of nodes (a block writes the rows of its nodes' incoming
// edges), with the head count fixed at compile time for the common counts (SoftmaxHeads).
template <class R, class MakeScore>
void softmax_rows(const Topology& t, const MakeScore& make_score, R* out, int64_t heads) {
  dispatch_count(SoftmaxHeads{}, heads, [&]<int H>() CVGNN_KERNEL_INLINE {
    const auto score = make_score.template operator()<H>();
    detail::for_row_blocks(t.num_nodes, 8 * heads, [&](int64_t first, int64_t last) {
      softmax_node_range<R, H>(t, score, out, heads, first, last);
    });
  });
}

// additive_attention's passes with the H heads of a slot in one vector (H = 1, 2, 4 or 8): lane by
// lane the arithmetic of the scalar passes, except that sums over a node's slots run in two
// halves (so equal to rounding), in much less time than the per-head scalar loops (which would be
// a large share of a GAT training step).
template <class V>
inline V lane_max(V a, V b) {  // std::max(a, b) per lane
  return a < b ? b : a;
}
template <class V>
inline V lane_min(V a, V b) {  // std::min(a, b) per lane
  return b < a ? b : a;
}
// 1 where x > 0, else 0, per lane. For one head (a scalar) from the bits: the sign bit clear and
// not +0. The compiler turns a scalar's R(x > 0) into a branch on the score's sign, which no
// predictor learns (a one-lane vector keeps the select but costs more elsewhere).
template <class V>
inline V lane_positive(V x) {
  if constexpr (std::is_floating_point_v<V>) {
    using U = std::conditional_t<sizeof(V) == 4, uint32_t, uint64_t>;
    constexpr int top = int(sizeof(U)) * 8 - 1;
    const U u = std::bit_cast<U>(x);
    return V((~u >> top) & ((u | (U(0) - u)) >> top));
  } else {
    return x > V{} ? V{} + 1 : V{};
  }
}

// The passes below run on blocks of nodes through functions whose pointers are parameters (a
// parallel_for lambda's captures live in memory, and every memcpy store of a vector may alias
// them, so the captures would be reloaded after each store, much of the softmax passes' time).

// True if any lane of a comparison's result is set (a scalar's bool for one head).
template <class M>
inline bool any_lane(M mask) {
  if constexpr (std::is_same_v<M, bool>) {
    return mask;
  } else if constexpr (sizeof(M) % sizeof(uint64_t) == 0) {
    // The mask's words ORed: a lane-by-lane test extracted every lane (8 instructions for 4).
    uint64_t words[sizeof(M) / sizeof(uint64_t)], any = 0;
    std::memcpy(words, &mask, sizeof(M));
    for (uint64_t w : words) any |= w;
    return any != 0;
  } else {
    for (int l = 0; l < int(sizeof(M) / sizeof(mask[0])); ++l)
      if (mask[l]) return true;
    return false;
  }
}

// Chunks of S = L / H slots in one wide vector W of L lanes, slot s in lanes [s H, s H + H): the
// softmax passes below take a node's slots a chunk at a time (a node has about as many slots as
// a vector has lanes), where one vector per slot held only H lanes.
template <int Wd, class W, std::size_t... I>
inline W join_first(W a, W b, std::index_sequence<I...>) {  // a's first Wd lanes, then b's
  constexpr int L = int(sizeof...(I));
  return detail::shuffle<W, (int(I) < Wd       ? int(I)
                             : int(I) < 2 * Wd ? L + int(I) - Wd
                                               : 0)...>(a, b);
}
// N vectors whose first Wd lanes hold rows, as one vector of their N Wd lanes (rows[] clobbered).
template <int Wd, int N, class W>
inline W join_rows(W* rows) {
  if constexpr (N == 1) {
    return rows[0];
  } else {
    for (int s = 0; s < N / 2; ++s)
      rows[s] = join_first<Wd>(rows[2 * s], rows[2 * s + 1],
                               std::make_index_sequence<detail::kLanesOf<W>>{});
    return join_rows<2 * Wd, N / 2>(rows);
  }
}
// Lane l of the result: lane l % H of v (the H heads repeated across the chunk's slots).
template <int H, class W, std::size_t... I>
inline W repeat_heads(W v, std::index_sequence<I...>) {
  return detail::shuffle<W, int(I % H)...>(v, v);
}
// Every lane l gets the sum of the lanes congruent to l mod H (the per-head totals of a chunk
// sum, repeated), by halving.
template <int H, class W>
inline W fold_heads(W v) {
  constexpr int L = detail::kLanesOf<W>;
  if constexpr (L / 2 >= H) v += detail::rotate_lanes<L / 2>(v);
  if constexpr (L / 4 >= H) v += detail::rotate_lanes<L / 4>(v);
  if constexpr (L / 8 >= H) v += detail::rotate_lanes<L / 8>(v);
  if constexpr (L / 16 >= H) v += detail::rotate_lanes<L / 16>(v);
  return v;
}
// v with lanes from `count` on set to zero.
template <class W, std::size_t... I>
inline W first_lanes_only(W v, int count, std::index_sequence<I...>) {
  using R = std::remove_cvref_t<decltype(v[0])>;
  const W index{R(I)...};
  return index < R(count) ? v : W{};
}

// lo[h] = min_j a_j[h] and hi[h] = max_j a_j[h] over all N nodes, for additive_softmax_block's
// shifts; false (no bounds) when some a_j is -inf.
template <class R>
bool source_bounds(const R* av, int64_t n, int64_t ld, int64_t heads, R* lo, R* hi) {
  std::fill_n(lo, heads, std::numeric_limits<R>::infinity());
  std::fill_n(hi, heads, -std::numeric_limits<R>::infinity());
  for (int64_t j = 0; j < n; ++j)
    for (int64_t h = 0; h < heads; ++h) {
      lo[h] = std::min(lo[h], av[j * ld + h]);
      hi[h] = std::max(hi[h], av[j * ld + h]);
    }
  for (int64_t h = 0; h < heads; ++h)
    if (!(lo[h] > -std::numeric_limits<R>::infinity())) return false;
  return true;
}

// alpha = softmax over incoming edges of s_e = leaky_relu(a_src + b_dst), H heads per vector,
// for nodes [first, last). Every score is shifted by an upper bound of its node's scores, not by
// their maximum: leaky_relu is piecewise linear with its kink at 0, so over the interval
// [lo + b_i, hi + b_i] that holds every a_j + b_i (`bound` = lo, hi; see source_bounds) it peaks
// at an end or at 0. The maximum would cost a pass and a chain of dependent maxima over the
// slots. A shift only changes the rounding, unless it is so far above the scores that their
// exponentials lose precision: a node whose total falls below kAccept is redone with its
// maximum (as is every node when `bound` is null). Where a wide vector holds S >= 2 slots, the
// scores and the totals go a chunk of S slots at a time (the totals then sum in S interleaved
// parts, equal to rounding).
template <class R, int H>
void additive_softmax_block(SlotArrays in, const R* av, const R* bv, int64_t ld, R slope,
                            const R* bound, R* out, int64_t first, int64_t last) {
  using V = typename HeadVector<R, H>::type;
  const V zero{}, one = zero + R(1), minus_inf = zero - std::numeric_limits<R>::infinity();
  // The largest exponential is then at least kAccept / (in-degree): far above the smallest
  // normal number, so no term that matters to the sum has lost bits.
  const V accept = zero + R(1e-20);
  const int64_t first_slot = in.ptr[first], slots = in.ptr[last] - first_slot;
  using Wide = typename detail::VectorTypes<R>::Wide;
  constexpr int L = detail::kLanesOf<Wide>, S = L / H;
  constexpr bool chunked = S >= 2;
  constexpr auto lanes = std::make_index_sequence<L>{};
  // Edge ids that run on with the slots (a graph whose edges are sorted by destination): whole
  // chunks of alpha are stored at once.
  int64_t jumps = 0;  // counted without an early exit, so that the loop vectorises
  for (int64_t k = first_slot, base = slots > 0 ? in.edge[first_slot] - first_slot : 0;
       k < in.ptr[last]; ++k)
    jumps += int64_t(in.edge[k] != base + k);
  const bool consecutive = chunked && slots > 0 && jumps == 0;
  // One chunk of padding: a node's last chunk is stored whole, over its successor's first slots
  // (written after it) or past the block's last slot.
  // From the storage cache (a kernel's scratch from malloc was returned to the system and
  // faulted back in on every call); never empty, so that v below offsets a real pointer.
  core::Storage<R> buffer(size_t(slots * H + (chunked ? L : 1)));
  R* v = buffer.data() - first_slot * H;  // slot k at v + k * H
  const auto leaky = [slope, zero](V x) { return lane_max(x, zero) + slope * lane_min(x, zero); };
  const auto score = [&](int64_t slot, V b) {
    return leaky(detail::load<V>(av + in.other[slot] * ld) + b);
  };
  // Node i with its maximum: the scores' exponentials, and their total.
  const auto exact = [&](int64_t i, bool exponentials) {
    const V b = detail::load<V>(bv + i * ld);
    const int64_t begin = in.ptr[i], end = in.ptr[i + 1];
    // Two running maxima (even and odd slots; the maximum is exact in any order): a node's
    // slots are a chain of dependent operations, whose latency, not their count, bounds it.
    V top0 = minus_inf, top1 = minus_inf;
    int64_t k = begin;
    for (; k + 1 < end; k += 2) {
      top0 = lane_max(top0, score(k, b));
      top1 = lane_max(top1, score(k + 1, b));
    }
    if (k < end) top0 = lane_max(top0, score(k, b));
    V top = lane_max(top0, top1);
    top = top == minus_inf ? zero : top;
    V total = zero;
    for (k = begin; k < end; ++k) {
      V x = score(k, b) - top;
      if (exponentials) {
        R lanes[H];
        std::memcpy(lanes, &x, sizeof(lanes));
        for (R& e : lanes) e = core::detail::real_exp(e);
        std::memcpy(&x, lanes, sizeof(lanes));
        total += x;
      }
      detail::store(v + k * H, x);
    }
    return total;
  };
  const V lo = bound ? detail::load<V>(bound) : zero,
          hi = bound ? detail::load<V>(bound + H) : zero;
  for (int64_t i = first; i < last; ++i) {
    const V b = detail::load<V>(bv + i * ld);
    V shift = lane_max(leaky(lo + b), leaky(hi + b));
    if (slope > R(1))  // concave: the peak may be the kink
      shift = lane_max(shift, ((lo + b < zero) & (hi + b > zero)) ? zero : minus_inf);
    if (!bound || any_lane(!(shift - shift == zero))) {  // no finite shift
      exact(i, false);
      continue;
    }
    if constexpr (chunked) {
      const Wide bw = repeat_heads<H>(load_first_lanes<Wide, H>(bv + i * ld), lanes);
      const Wide sw =
          repeat_heads<H>(load_first_lanes<Wide, H>(reinterpret_cast<R*>(&shift)), lanes);
      const Wide wzero{};
      for (int64_t k = in.ptr[i], end = in.ptr[i + 1]; k < end; k += S) {
        Wide rows[S];
        for (int s = 0; s < S; ++s)  // the last slot again past the node's end
          rows[s] = load_first_lanes<Wide, H>(av + in.other[std::min(k + s, end - 1)] * ld);
        const Wide x = join_rows<H, S>(rows) + bw;
        detail::store(v + k * H, lane_max(x, wzero) + slope * lane_min(x, wzero) - sw);
      }
      continue;
    }
    for (int64_t k = in.ptr[i], end = in.ptr[i + 1]; k < end; ++k)
      detail::store(v + k * H, score(k, b) - shift);
  }
  R* flat = buffer.data();
  for (int64_t j = 0, n = slots * H; j < n; ++j) flat[j] = core::detail::real_exp(flat[j]);
  for (int64_t i = first; i < last; ++i) {
    const int64_t begin = in.ptr[i], end = in.ptr[i + 1];
    if constexpr (chunked) {
      Wide tw{};
      for (int64_t k = begin; k < end; k += S) {
        const Wide x = detail::load<Wide>(v + k * H);
        tw += k + S <= end ? x : first_lanes_only(x, int(end - k) * H, lanes);
      }
      tw = fold_heads<H>(tw);
      V total = detail::load<V>(reinterpret_cast<const R*>(&tw));
      if (begin < end && any_lane(total < accept)) {
        total = exact(i, true);
        tw = repeat_heads<H>(load_first_lanes<Wide, H>(reinterpret_cast<R*>(&total)), lanes);
      }
      const V scale = total > zero ? one / total : zero;
      const Wide wzero{}, sw = tw > wzero ? (wzero + R(1)) / tw : wzero;
      int64_t k = begin;
      if (consecutive) {
        R* o = out + (in.edge[first_slot] - first_slot) * H;  // slot k's row at o + k * H
        for (; k + S <= end; k += S) detail::store(o + k * H, detail::load<Wide>(v + k * H) * sw);
      }
      for (; k < end; ++k) detail::store(out + in.edge[k] * H, detail::load<V>(v + k * H) * scale);
      continue;
    }
    V total0 = zero, total1 = zero;  // even and odd slots, as the maxima above
    int64_t k = begin;
    for (; k + 1 < end; k += 2) {
      total0 += detail::load<V>(v + k * H);
      total1 += detail::load<V>(v + (k + 1) * H);
    }
    if (k < end) total0 += detail::load<V>(v + k * H);
    V total = total0 + total1;
    if (begin < end && any_lane(total < accept)) total = exact(i, true);
    const V scale = total > zero ? one / total : zero;
    for (int64_t k = begin; k < end; ++k)
      detail::store(out + in.edge[k] * H, detail::load<V>(v + k * H) * scale);
  }
}

// grad_a_j = sum_{e from j} graw_e, by source (out-CSR).
template <class R, int H>
void sum_outgoing_block(SlotArrays out, const R* graw, R* ga, int64_t ld, int64_t first,
                        int64_t last) {
  using V = typename HeadVector<R, H>::type;
  const int64_t slots = out.ptr[last];
  for (int64_t j = first; j < last; ++j) {
    V row0{}, row1{};  // even and odd slots
    int64_t k = out.ptr[j];
    const int64_t end = out.ptr[j + 1];
    for (; k + 1 < end; k += 2) {
      prefetch_slot_row(out.edge, slots, k, graw, H);
      prefetch_slot_row(out.edge, slots, k + 1, graw, H);
      row0 += detail::load<V>(graw + out.edge[k] * H);
      row1 += detail::load<V>(graw + out.edge[k + 1] * H);
    }
    if (k < end) row0 += detail::load<V>(graw + out.edge[k] * H);
    detail::store(ga + j * ld, row0 + row1);
  }
}

// The drivers: node logits a and b with rows `ld` apart (H for separate tensors, 2H for one
// [N, 2H] tensor of both), gradients likewise.
template <class R, int H>
void additive_softmax_heads(const Topology& t, const R* av, const R* bv, int64_t ld, R slope,
                            R* out) {
  const SlotArrays in = in_slots(t);
  R bound[2 * H];
  const R* shift_bound = source_bounds(av, t.num_nodes, ld, H, bound, bound + H) ? bound : nullptr;
  detail::for_row_blocks(t.num_nodes, 8 * H, [=](int64_t first, int64_t last) {
    additive_softmax_block<R, H>(in, av, bv, ld, slope, shift_bound, out, first, last);
  });
}

template <class R, int H>
void sum_outgoing_heads(const Topology& t, const R* graw, R* ga, int64_t ld) {
  const SlotArrays out = out_slots(t);
  detail::for_row_blocks(t.num_nodes, 8 * H, [=](int64_t first, int64_t last) {
    sum_outgoing_block<R, H>(out, graw, ga, ld, first, last);
  });
}

// The head counts with vector passes (a slot's H heads in one vector): additive_softmax_heads,
// its backward, sum_outgoing_heads and attention_aggregate's sink. Other counts take the scalar
// passes (softmax_rows, softmax_backward).
using VectorHeads = LayoutList<Layout<1>, Layout<2>, Layout<4>, Layout<8>>;

// additive_attention on node logits a = av and b = bv, rows `ld` apart, H heads: alpha [E, H].
template <class R>
Tensor<R> additive_softmax(const Topology& t, const R* av, const R* bv, int64_t ld, int64_t heads,
                           R slope) {
  auto out = Tensor<R>::uninitialized(Shape{t.num_edges(), heads});
  const int64_t* in_src = t.in_src.data();
  const bool vectorised = dispatch_count(VectorHeads{}, heads, [&]<int H>() CVGNN_KERNEL_INLINE {
    additive_softmax_heads<R, H>(t, av, bv, ld, slope, out.data());
  });
  if (!vectorised)
    softmax_rows<R>(
        t,
        [&]<int H>() CVGNN_KERNEL_INLINE {
          return [av, bv, in_src, ld, slope](int64_t k, int64_t i, int64_t h) {
            // max(x, 0) + slope min(x, 0): leaky_relu without a branch (a score's sign is
            // unpredictable, and a mispredicted branch per edge cost more than the arithmetic).
            const R x = av[in_src[k] * ld + h] + bv[i * ld + h];
            return std::max(x, R(0)) + slope * std::min(x, R(0));
          };
        },
        out.data(), heads);
  return out;
}

template <class R>
void check_slope(R negative_slope, const char* op) {
  if (!std::isfinite(negative_slope))
    throw Error(std::string(op) + ": negative_slope " + std::to_string(double(negative_slope)) +
                " is not finite");
}

// Checks [N, 2H] logits (and the slope) for additive_attention's paired form; returns H.
template <class R>
int64_t check_paired_logits(const Tensor<R>& ab, int64_t n, R negative_slope, const char* op) {
  if (ab.rank() != 2 || ab.dim(0) != n || ab.dim(1) < 2 || ab.dim(1) % 2 != 0)
    throw Error(std::string(op) + ": logits of shape " + ab.shape().to_string() + " must be [" +
                std::to_string(n) + ", 2H] (per node the H source terms, then the H target terms)");
  check_slope(negative_slope, op);
  const int64_t heads = ab.dim(1) / 2;
  check_scores(ab, 2 * heads, op, "logit", "node");
  return heads;
}

// The target terms' columns of paired logits (or of their gradient); an empty tensor has no
// storage to offset into.
inline auto target_columns(int64_t heads) {
  return [heads](auto* p) { return p ? p + heads : p; };
}

}  // namespace
}  // namespace cvgnn::graph::detail
