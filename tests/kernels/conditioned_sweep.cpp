// The edge-conditioned kernels (graph/detail/conditioned_kernels.h) against their scalar
// reference (graph/detail/conditioned_reference.h): random segment plans (heads 1 to 8 and one
// per channel, segments with and without a factor table, factors that are not unit), no weights,
// real and complex weights, every conjugation of the row pass, by destination and by source
// (scattered), sum and mean scales, for float and double, at row widths past four wide vectors,
// on CSRs with isolated nodes, a node of degree 97 and no nodes at all. The row passes are
// compared bit for bit, the edge dots within a relative tolerance (their lane sums follow the
// vector width), except with one head per channel, where the kernels take their per-channel
// passes and owe those references their bits too.
#include <algorithm>
#include <cmath>
#include <complex>
#include <string>
#include <type_traits>
#include <vector>

#include <utility>

namespace cvgnn::testing {
namespace {
// The packed layouts that ran since the last clear (CVGNN_CONDITIONED_LAYOUT_RAN).
std::vector<std::pair<int, int>>& packed_runs() {
  static std::vector<std::pair<int, int>> runs;
  return runs;
}
}  // namespace
}  // namespace cvgnn::testing

#define CVGNN_CONDITIONED_LAYOUT_RAN(kernel, m, lh) \
  ::cvgnn::testing::packed_runs().push_back({m, lh})

#include "cvgnn/graph/detail/conditioned_kernels.h"
#include "cvgnn/graph/detail/conditioned_reference.h"
#include "kernels/kernel_sweep.h"
#include "kernels/sweep_graph.h"

namespace {

using namespace cvgnn;
using core::cdouble;
namespace kern = graph::detail;
namespace ref = graph::detail::reference;
using testing::differing_bits;
using testing::random_reals;
using testing::sweep_graph;

// A plan of `channels` in `heads` heads: segments of 1 to 5 channels within each head, each with
// one of the tables or none.
kern::ConditionedPlan random_plan(int64_t channels, int64_t heads,
                                  const std::vector<std::vector<cdouble>>& tables,
                                  core::Generator& gen) {
  kern::ConditionedPlan plan;
  plan.heads = heads;
  const int64_t per_head = channels / heads;
  for (int64_t c = 0; c < channels;) {
    const int64_t head = c / per_head, head_end = (head + 1) * per_head;
    const int64_t take = std::min<int64_t>(head_end - c, 1 + int64_t(gen.below(5)));
    const size_t t = gen.below(tables.size() + 1);
    plan.segments.push_back({c, take, head, t < tables.size() ? tables[t].data() : nullptr});
    c += take;
  }
  return plan;
}

template <class R>
std::vector<std::complex<R>> random_complex(int64_t n, core::Generator& gen) {
  const auto re = random_reals<R>(2 * n, gen);
  std::vector<std::complex<R>> v(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) v[size_t(i)] = {re[size_t(2 * i)], re[size_t(2 * i + 1)]};
  return v;
}

template <class R>
int64_t beyond_rounding(const std::vector<R>& got, const std::vector<R>& want, double scale) {
  if (got.size() != want.size()) return -1;
  const double tol = (std::is_same_v<R, float> ? 2e-5 : 1e-12) * scale;
  int64_t n = 0;
  for (size_t i = 0; i < got.size(); ++i)
    n += !(std::abs(double(got[i]) - double(want[i])) <= tol * (1 + std::abs(double(want[i]))));
  return n;
}
template <class R>
std::vector<R> as_reals(const std::vector<std::complex<R>>& v) {
  std::vector<R> r;
  for (const auto& z : v) {
    r.push_back(z.real());
    r.push_back(z.imag());
  }
  return r;
}

// One plan and one weight kind W (R, complex<R>, or no weights when `weighted` is false).
template <class R, class W>
void check_plan(const graph::Graph& g, const kern::ConditionedPlan& plan, int64_t channels,
                bool weighted, core::Generator& gen) {
  using C = std::complex<R>;
  const graph::Topology& t = g.topology();
  const int64_t n = t.num_nodes, e = t.num_edges(), heads = plan.heads;
  const auto x = random_complex<R>(n * channels, gen);
  const auto y = random_complex<R>(n * channels, gen);
  std::vector<W> w(static_cast<size_t>(e * heads));
  if constexpr (core::is_complex_v<W>)
    w = random_complex<R>(e * heads, gen);
  else
    w = random_reals<R>(e * heads, gen);
  const W* wp = weighted ? w.data() : nullptr;
  const double* inv = t.inv_in_count.data();
  std::vector<double> out_scale;  // the mean's per-slot scale of the out-CSR
  for (int64_t k = 0; k < e; ++k) out_scale.push_back(inv[t.out_dst[size_t(k)]]);
  const double* os = out_scale.data();
  const auto in_row_scale = [inv](int64_t r) { return inv[r]; };
  const auto out_slot_scale = [os](int64_t k) { return os[k]; };
  const auto in = kern::in_slots(t), out = kern::out_slots(t);
  std::vector<C> got(static_cast<size_t>(n * channels)), want = got;
  const auto reals_of = [](std::vector<C>& v) { return reinterpret_cast<R*>(v.data()); };
  const auto creals_of = [](const std::vector<C>& v) {
    return reinterpret_cast<const R*>(v.data());
  };
  // With one head per channel (and weights) the kernels run their per-channel passes.
  const bool per_channel = kern::per_channel_plan(plan, channels);
  const auto reference_rows = [&](const kern::SlotArrays& s, bool conj_factor, bool conj_weight,
                                  const double* slot_scale, const double* row_scale) {
    if (per_channel && wp)
      ref::per_channel_rows<R>(plan.segments, n, s.ptr, s.other, s.edge, wp, conj_factor,
                               conj_weight, slot_scale, row_scale, creals_of(x), reals_of(want),
                               channels);
    else
      ref::conditioned_rows<R>(plan.segments, heads, n, s.ptr, s.other, s.edge, wp, conj_factor,
                               conj_weight, slot_scale, row_scale, creals_of(x), reals_of(want),
                               channels);
  };
  // Forward (in-CSR, mean's row scale) and input gradient (out-CSR, conjugated, slot scale).
  kern::conditioned_rows<R, false, false>(plan, n, in, wp, kern::UnitScale{}, in_row_scale,
                                          x.data(), got.data(), channels);
  reference_rows(in, false, false, nullptr, inv);
  REQUIRE(differing_bits(as_reals(got), as_reals(want)) == 0);
  kern::conditioned_rows<R, true, true>(plan, n, out, wp, out_slot_scale, kern::UnitScale{},
                                        x.data(), got.data(), channels);
  reference_rows(out, true, true, os, nullptr);
  REQUIRE(differing_bits(as_reals(got), as_reals(want)) == 0);
  if constexpr (core::is_complex_v<W>) {
    // The pair products' input gradients: one factor conjugated, not the other.
    kern::conditioned_rows<R, false, true>(plan, n, in, wp, kern::UnitScale{}, kern::UnitScale{},
                                           x.data(), got.data(), channels);
    reference_rows(in, false, true, nullptr, nullptr);
    REQUIRE(differing_bits(as_reals(got), as_reals(want)) == 0);
    kern::conditioned_rows<R, true, false>(plan, n, out, wp, kern::UnitScale{}, kern::UnitScale{},
                                           x.data(), got.data(), channels);
    reference_rows(out, true, false, nullptr, nullptr);
    REQUIRE(differing_bits(as_reals(got), as_reals(want)) == 0);
  }
  // The edge dots: the weight gradient (mean's row scale) in W, the pair products in complex.
  const double scale = double(channels + 1);
  std::vector<W> gw(static_cast<size_t>(e * heads)), want_gw = gw;
  kern::edge_dots<R, kern::EdgeDot::kWeightGradient>(plan, n, in, in_row_scale, y.data(), x.data(),
                                                     gw.data(), channels);
  if (per_channel) {
    ref::per_channel_dots<R>(plan.segments, n, in.ptr, in.other, in.edge, false, inv, creals_of(y),
                             creals_of(x), want_gw.data(), channels);
    if constexpr (core::is_complex_v<W>)
      REQUIRE(differing_bits(as_reals(gw), as_reals(want_gw)) == 0);
    else
      REQUIRE(differing_bits(gw, want_gw) == 0);
  } else {
    ref::edge_dots<R>(plan.segments, heads, n, in.ptr, in.other, in.edge, false, inv, y.data(),
                      x.data(), want_gw.data(), channels);
    if constexpr (core::is_complex_v<W>)
      CHECK(beyond_rounding(as_reals(gw), as_reals(want_gw), scale) == 0);
    else
      CHECK(beyond_rounding(gw, want_gw, scale) == 0);
  }
  std::vector<C> z(static_cast<size_t>(e * heads)), want_z = z;
  kern::edge_dots<R, kern::EdgeDot::kPairProduct>(plan, n, in, kern::UnitScale{}, y.data(),
                                                  x.data(), z.data(), channels);
  if (per_channel) {
    ref::per_channel_dots<R>(plan.segments, n, in.ptr, in.other, in.edge, true, nullptr,
                             creals_of(y), creals_of(x), want_z.data(), channels);
    REQUIRE(differing_bits(as_reals(z), as_reals(want_z)) == 0);
  } else {
    ref::edge_dots<R>(plan.segments, heads, n, in.ptr, in.other, in.edge, true, nullptr, y.data(),
                      x.data(), want_z.data(), channels);
    CHECK(beyond_rounding(as_reals(z), as_reals(want_z), scale) == 0);
  }
}

template <class R>
void sweep(core::Generator& gen) {
  for (int64_t nodes : {0, 1, 12, 40}) {
    for (bool sorted : {true, false}) {
      const graph::Graph g = sweep_graph(nodes, sorted, gen);
      const int64_t e = g.num_edges();
      // Two factor tables of non-unit values (rot^k Y_p(r) for a general attribute r).
      std::vector<std::vector<cdouble>> tables(2);
      for (auto& table : tables)
        for (int64_t k = 0; k < e; ++k) table.push_back({gen.normal(), gen.normal()});
      for (int64_t channels : {1, 2, 3, 8, 16, 17, 40, 67}) {
        std::vector<int64_t> head_counts = {1, channels};
        for (int64_t h : {2, 4, 8})
          if (channels % h == 0) head_counts.push_back(h);
        for (int64_t heads : head_counts) {
          INFO(nodes << " nodes, sorted " << sorted << ", " << channels << " channels, " << heads
                     << " heads");
          const auto plan = random_plan(channels, heads, tables, gen);
          check_plan<R, R>(g, plan, channels, false, gen);
          check_plan<R, R>(g, plan, channels, true, gen);
          check_plan<R, std::complex<R>>(g, plan, channels, true, gen);
        }
      }
    }
  }
}

// Every layout of PackedDotLayouts that fits this width: heads of Lh reals, one segment each, in
// rows of M wide vectors, with and without factor tables; the layout must be the one that ran.
template <class R>
void sweep_packed(core::Generator& gen) {
  constexpr int L = core::kernels::kLanesOf<typename core::kernels::VectorTypes<R>::Wide>;
  int ran = 0, fitting = 0;
  core::kernels::for_each_layout(kern::PackedDotLayouts{}, [&]<int M, int Lh>() {
    if constexpr (Lh <= L && L % Lh == 0) {
      ++fitting;
      const int64_t channels = M * L / 2, heads = 2 * channels / Lh;
      for (int64_t nodes : {0, 12, 40}) {
        const graph::Graph g = sweep_graph(nodes, nodes % 2 == 0, gen);
        std::vector<std::vector<cdouble>> tables(2);
        for (auto& table : tables)
          for (int64_t k = 0; k < g.num_edges(); ++k) table.push_back({gen.normal(), gen.normal()});
        kern::ConditionedPlan plan;
        plan.heads = heads;
        for (int64_t h = 0; h < heads; ++h) {
          const size_t t = gen.below(3);
          plan.segments.push_back(
              {h * (channels / heads), channels / heads, h, t < 2 ? tables[t].data() : nullptr});
        }
        INFO("packed layout <" << M << ", " << Lh << ">, " << nodes << " nodes");
        testing::packed_runs().clear();
        check_plan<R, R>(g, plan, channels, true, gen);
        check_plan<R, std::complex<R>>(g, plan, channels, true, gen);
        const std::pair<int, int> layout{M, Lh};
        REQUIRE(!testing::packed_runs().empty());
        for (const auto& run : testing::packed_runs()) REQUIRE(run == layout);
        ++ran;
      }
    }
  });
  // Three graphs per layout that fits this width (for 16-byte vectors of double, none do).
  CHECK(ran == 3 * fitting);
  if (sizeof(R) == 4) CHECK(fitting > 0);
}

}  // namespace

KERNEL_SWEEP_CASE("conditioned kernels equal their scalar reference, packed heads") {
  CVGNN_PROPERTY_GENERATOR(gen, 3802);
  sweep_packed<float>(gen);
  sweep_packed<double>(gen);
}

KERNEL_SWEEP_CASE("conditioned kernels equal their scalar reference") {
  CVGNN_PROPERTY_GENERATOR(gen, 3801);
  sweep<float>(gen);
  sweep<double>(gen);
}
