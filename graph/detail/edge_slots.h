// Internal (not installed): what the kernels of rotated_aggregate (rotated_kernels.h,
// rotated_weight_gradient.h) and of the attention ops (softmax_kernels.h) share: a CSR's slot
// arrays, a slot's coefficient w_e rot_e^k, prefetching of the scattered rows of an out-CSR pass,
// and the vectors that hold the heads of one slot.
#pragma once

#include <algorithm>
#include <complex>
#include <cstdint>
#include <cstring>

#include "cvgnn/core/dtype.h"
#include "cvgnn/graph/detail/csr_kernels.h"
#include "cvgnn/graph/graph.h"

namespace cvgnn::graph::detail {

// Internal linkage, as the kernels had in the one source file they came from: each graph/ source
// that runs them compiles its own instances, which the compiler inlines and merges within that
// file as it did there (as inline functions with external linkage some were inlined otherwise,
// and a few ops' times moved by up to 13%).
namespace {

using core::cdouble;

// A CSR's arrays as plain pointers, for kernels that take them as parameters (in-CSR: in_ptr,
// in_src, in_edge; out-CSR: out_ptr, out_dst, out_edge).
struct SlotArrays {
  const int64_t *ptr, *other, *edge;
};
inline SlotArrays in_slots(const Topology& t) {
  return {t.in_ptr.data(), t.in_src.data(), t.in_edge.data()};
}
inline SlotArrays out_slots(const Topology& t) {
  return {t.out_ptr.data(), t.out_dst.data(), t.out_edge.data()};
}

struct UnitScale {
  double operator()(int64_t) const { return 1.0; }
};

// The complex coefficient of slot k: w[e, h] * rot_e^|k| (conjugated when kConj), times a
// per-slot scale.
template <bool kWeighted, bool kConj, class R, class SlotScale>
struct SlotCoefficient {
  const int64_t* edge;
  const cdouble* power;
  const R* weight;
  int64_t heads, head;
  SlotScale slot_scale;
  cdouble operator()(int64_t k) const {
    const int64_t e = edge[k];
    const cdouble a = kConj ? std::conj(power[e]) : power[e];
    double s = slot_scale(k);
    if constexpr (kWeighted) s *= double(weight[e * heads + head]);
    return a * s;
  }
};

// In an out-CSR pass (`scattered` in rotated_kernels.h) the slots' edge ids jump around, so a
// slot's rotation and weights, in edge order and written long before, are cache misses the hardware
// prefetcher cannot foresee: ask for those of the slot kPrefetchSlots ahead. (In the in-CSR order
// edge ids mostly ascend, the prefetcher keeps up, and the extra loads would only cost.)
inline constexpr int64_t kPrefetchSlots = 16;
// Row e = edge[k + kPrefetchSlots] of `rows` (`width` elements each), for slot k of `slots`.
// The index is clamped rather than tested, so the loop stays free of branches.
// On x86 an asm statement: GCC 12 drops some __builtin_prefetch calls in these loops (all of
// them in multi_head_csr under a runtime condition).
template <class X>
inline void prefetch_slot_row(const int64_t* edge, int64_t slots, int64_t k, const X* rows,
                              int64_t width) {
  const X* p = rows + edge[std::min(k + kPrefetchSlots, slots - 1)] * width;
#if defined(__x86_64__) || defined(__i386__)
  asm volatile("prefetcht0 %0" : : "m"(*reinterpret_cast<const char*>(p)));
#else
  __builtin_prefetch(p);
#endif
}
// A weighted rotated sum's slot data: the edge's rotation and its `heads` weights.
template <class R>
inline void prefetch_edge(const int64_t* edge, int64_t slots, int64_t k, const cdouble* power,
                          const R* weight, int64_t heads) {
  prefetch_slot_row(edge, slots, k, power, 1);
  prefetch_slot_row(edge, slots, k, weight, heads);
}

}  // namespace
}  // namespace cvgnn::graph::detail
