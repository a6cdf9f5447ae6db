// The row-local kernels of core/kernels/ against their scalar reference
// (core/kernels/row_kernels_reference.h), bit for bit, at every layout their dispatch chooses:
//  - the row-invariant product (row_invariant_product_kernels.h): rows of 1 to past four wide
//    vectors of reals (blocks of two wide vectors, whole and partial; one vector; half a vector;
//    at 64 bytes the packed kernel of float rows of at most four reals), 0 to 31 rows and 53 (every
//    tile of 12, 6 and 3 rows and every shorter last tile; the packed tiles of 24 and 4 rows and
//    their 1 to 3 last rows, with and without prefetching), 1 to 4 terms of depth 0 to 40 (every
//    remainder of four reals in the packed kernel), real and complex, float and double, w padded
//    as given and as the adjoint;
//  - its weight gradient: rows of g of 1 to past eight wide vectors (blocks of four, two and one
//    vectors and half a vector, and the across-k kernel of 1 to 7 narrow columns, in tiles of
//    four or two vectors and single, partial ones), every tile of k and last tile, and the
//    shapes it declines;
//  - the attention logits per head (head_logits.h): 1 to 8 heads of 1 to 9 channels, P = 0 and
//    P = the channels per head where the library picks a kernel for it (1, 2, 4, 8);
//  - the phase-amplitude tanh and the norm gate: 0 to past two patterns of elements (every
//    stage tail and whole stage), channels dividing 64 and not, and |z| = 0.
// Every kernel promises its reference's bits: each element is the same operations in the same
// order in every lane and layout, and the sums over rows follow the order the kernel states.
#include <complex>
#include <vector>

#include "cvgnn/core/kernels/dispatch.h"
#include "cvgnn/core/kernels/head_logits.h"
#include "cvgnn/core/kernels/norm_gate.h"
#include "cvgnn/core/kernels/phase_amplitude_tanh.h"
#include "cvgnn/core/kernels/row_invariant_product_kernels.h"
#include "cvgnn/core/kernels/row_kernels_reference.h"
#include "kernels/kernel_sweep.h"

namespace {

using namespace cvgnn;
namespace kernels = core::kernels;
namespace reference = core::kernels::reference;
using testing::differing_bits;

template <class T>
std::vector<T> random_values(int64_t n, core::Generator& gen) {
  using R = core::real_t<T>;
  const auto parts = testing::random_reals<R>((core::is_complex_v<T> ? 2 : 1) * n, gen);
  std::vector<T> v(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    if constexpr (core::is_complex_v<T>)
      v[size_t(i)] = T(parts[size_t(2 * i)], parts[size_t(2 * i + 1)]);
    else
      v[size_t(i)] = parts[size_t(i)];
  }
  return v;
}

template <class T>
const core::real_t<T>* reals(const T* p) {
  return reinterpret_cast<const core::real_t<T>*>(p);
}
template <class T>
core::real_t<T>* reals(T* p) {
  return reinterpret_cast<core::real_t<T>*>(p);
}

// ---- the row-invariant product ----------------------------------------------------------------

template <class T>
void check_product(int64_t rows, int64_t cols, const std::vector<int64_t>& depths, bool adjoint,
                   bool from_memory, core::Generator& gen) {
  using R = core::real_t<T>;
  constexpr bool C = core::is_complex_v<T>;
  constexpr int64_t scale = C ? 2 : 1;
  const int count = int(depths.size());
  std::vector<std::vector<T>> xs, ws, sources;
  std::vector<std::vector<R>> padded(depths.size()), turned(depths.size());
  std::vector<kernels::row_invariant::Operand<R>> ops;
  std::vector<reference::ProductTerm<T>> terms;
  for (int q = 0; q < count; ++q) {
    const int64_t depth = depths[size_t(q)], ldx = depth + 1;
    xs.push_back(random_values<T>(rows * ldx, gen));
    sources.push_back(random_values<T>(depth * cols, gen));
    // w [depth, cols]: the source itself, or the adjoint of the source read as [cols, depth].
    std::vector<T> w = sources.back();
    if (adjoint)
      for (int64_t k = 0; k < depth; ++k)
        for (int64_t j = 0; j < cols; ++j)
          w[size_t(k * cols + j)] = kernels::row_invariant::conj_of(sources.back()[j * depth + k]);
    ws.push_back(w);
    const int64_t stride =
        kernels::row_invariant::pad_weights(sources.back().data(), adjoint ? depth : cols, depth,
                                            cols, adjoint, padded[size_t(q)], turned[size_t(q)]);
    ops.push_back({reals(xs.back().data()), scale * ldx,
                   depth == 0 ? nullptr : padded[size_t(q)].data(),
                   C && depth > 0 ? turned[size_t(q)].data() : nullptr, stride, depth});
  }
  for (int q = 0; q < count; ++q)
    terms.push_back(
        {xs[size_t(q)].data(), depths[size_t(q)] + 1, ws[size_t(q)].data(), depths[size_t(q)]});
  const int64_t ldo = cols + 2;
  std::vector<T> got(size_t(rows * ldo), T(-7)), want = got;
  kernels::row_invariant::product<R, C>(ops.data(), count, rows, reals(got.data()), scale * ldo,
                                        scale * cols, from_memory);
  reference::row_invariant_product(want.data(), ldo, rows, cols, terms);
  INFO("row-invariant product: " << rows << " rows of " << cols << (C ? " complex" : " real")
                                 << " columns, " << count << " terms (first of depth " << depths[0]
                                 << "), float: " << (std::is_same_v<R, float>) << ", adjoint: "
                                 << adjoint << ", from memory: " << from_memory);
  REQUIRE(differing_bits(got, want) == 0);
}

template <class T>
void sweep_product(core::Generator& gen) {
  constexpr int64_t scale = core::is_complex_v<T> ? 2 : 1;
  // Past four wide vectors of floats at 64 bytes (64 reals), so that every column block is
  // reached at every width.
  const int64_t max_reals = 4 * 16 + 3;
  const std::vector<std::vector<int64_t>> depths = {{1}, {6}, {0, 5}, {3, 2, 7, 4}, {0}};
  int config = 0;
  for (int64_t cols = 1; scale * cols <= max_reals; ++cols) {
    for (int64_t rows = 0; rows <= 31; ++rows) {
      const auto& d = depths[size_t(config++ % depths.size())];
      check_product<T>(rows, cols, d, rows % 3 == 1, rows % 2 == 1, gen);
    }
    for (const auto& d : depths) check_product<T>(53, cols, d, false, true, gen);
  }
  // Complex rows of 256 bytes and more from memory: the packed kernel prefetches.
  for (int64_t cols : {1, 2}) check_product<T>(53, cols, {40}, false, true, gen);
}

// ---- its weight gradient ---------------------------------------------------------------------

template <class T>
void check_adjoint(int64_t rows, int64_t depth, int64_t cols, core::Generator& gen) {
  using R = core::real_t<T>;
  constexpr bool C = core::is_complex_v<T>;
  constexpr int64_t scale = C ? 2 : 1;
  const int64_t ldx = depth + 1, ldg = cols + 1, ldo = cols + 3;
  const auto x = random_values<T>(rows * ldx, gen);
  const auto g = random_values<T>(rows * ldg, gen);
  const auto start = random_values<T>(depth * ldo, gen);
  std::vector<T> got = start, want = start;
  const bool took = kernels::row_invariant::add_adjoint_product<R, C>(
      reals(got.data()), ldo, reals(x.data()), scale * ldx, depth, reals(g.data()), scale * ldg,
      cols, rows);
  // The shapes the kernel takes: rows of g of whole half vectors, or narrower than half a vector
  // and at most 7 columns.
  const int64_t half = kernels::row_invariant::kRowBytes / 2 / int64_t(sizeof(R));
  const int64_t total = scale * cols;
  INFO("weight gradient: " << rows << " rows, depth " << depth << ", " << cols
                           << (C ? " complex" : " real")
                           << " columns, float: " << (std::is_same_v<R, float>));
  REQUIRE(took == (total % half == 0 || (total < half && cols <= 7)));
  if (took)
    reference::add_adjoint_product(want.data(), ldo, x.data(), ldx, depth, g.data(), ldg, cols,
                                   rows);
  REQUIRE(differing_bits(got, want) == 0);
}

template <class T>
void sweep_adjoint(core::Generator& gen) {
  constexpr int64_t scale = core::is_complex_v<T> ? 2 : 1;
  // Past eight wide vectors of floats at 64 bytes (a block of four, two, one and half a vector).
  const int64_t max_reals = 8 * 16 + 9;
  for (int64_t cols = 1; scale * cols <= max_reals; ++cols) {
    // Every tile of k (3, 6 or 12) and every last tile; 70 reals for the across-k tiles of four
    // vectors (64 floats at 64 bytes) and a partial one after it.
    for (int64_t depth = 1; depth <= 13; ++depth)
      check_adjoint<T>(int64_t(depth % 3) * 4 + 1, depth, cols, gen);
    for (int64_t depth : {25, 70}) check_adjoint<T>(3, depth, cols, gen);
  }
  check_adjoint<T>(0, 5, 4, gen);  // no rows
  check_adjoint<T>(5, 0, 4, gen);  // no k
}

// ---- the attention logits per head -----------------------------------------------------------

template <class R, int P>
void check_heads(int64_t n, int64_t heads, int64_t per_head, core::Generator& gen) {
  namespace kernel = kernels::head_logits;
  const int64_t width = heads * per_head;
  const auto m = testing::random_reals<R>(n * width, gen);
  const auto as = testing::random_reals<R>(width, gen), ad = testing::random_reals<R>(width, gen);
  const auto g = testing::random_reals<R>(n * 2 * heads, gen);
  INFO("head logits: " << n << " rows, " << heads << " heads of " << per_head
                       << " channels, P = " << P << ", float: " << (std::is_same_v<R, float>));
  std::vector<R> got(size_t(n * 2 * heads), R(-7)), want = got;
  kernel::head_dots<R, P>(m.data(), as.data(), ad.data(), n, width, heads, got.data());
  reference::head_dots(m.data(), as.data(), ad.data(), n, width, heads, want.data());
  REQUIRE(differing_bits(got, want) == 0);
  for (const bool with_u : {true, false}) {
    auto gs = testing::random_reals<R>(width, gen), gd = testing::random_reals<R>(width, gen);
    std::vector<R> gs_want = gs, gd_want = gd, u(size_t(n * width), R(-7)), u_want = u;
    kernel::accumulate_gradients<R, P>(g.data(), m.data(), as.data(), ad.data(), n, width, heads,
                                       gs.data(), gd.data(), with_u ? u.data() : nullptr);
    reference::head_gradients(g.data(), m.data(), as.data(), ad.data(), n, width, heads,
                              gs_want.data(), gd_want.data(), with_u ? u_want.data() : nullptr);
    REQUIRE(differing_bits(gs, gs_want) == 0);
    REQUIRE(differing_bits(gd, gd_want) == 0);
    REQUIRE(differing_bits(u, u_want) == 0);
  }
}

template <class R>
void sweep_heads(core::Generator& gen) {
  for (int64_t heads = 1; heads <= 8; ++heads)
    for (int64_t per_head : {1, 2, 3, 4, 5, 8, 9})
      for (int64_t n : {0, 1, 5, 13}) {
        check_heads<R, 0>(n, heads, per_head, gen);
        // The kernel the library picks for this many channels a head (complex_gat_conv.cpp).
        kernels::dispatch_value<1, 2, 4, 8>(
            per_head, [&]<int P>() { check_heads<R, P>(n, heads, per_head, gen); });
      }
  // The second pass, with h = 0 at some elements.
  for (int64_t count = 0; count <= 70; ++count) {
    const auto u = testing::random_reals<R>(count, gen);
    auto z = testing::random_reals<R>(2 * count, gen);
    std::vector<R> m(static_cast<size_t>(count));
    for (int64_t k = 0; k < count; ++k) {
      if (k % 5 == 2) z[size_t(2 * k)] = z[size_t(2 * k + 1)] = R(0);
      m[size_t(k)] = std::hypot(z[size_t(2 * k)], z[size_t(2 * k + 1)]);
    }
    std::vector<R> got(size_t(2 * count), R(-7)), want = got;
    kernels::head_logits::scale_by_phase(u.data(), m.data(), z.data(), got.data(), count);
    reference::scale_by_phase(u.data(), m.data(), z.data(), want.data(), count);
    INFO("scale by phase: " << count << " values, float: " << (std::is_same_v<R, float>));
    REQUIRE(differing_bits(got, want) == 0);
  }
}

// ---- the phase-amplitude tanh and the norm gate ----------------------------------------------

// Interleaved complex values, every seventh one 0.
template <class R>
std::vector<R> complex_rows(int64_t m, core::Generator& gen) {
  auto x = testing::random_reals<R>(2 * m, gen);
  for (int64_t e = 3; e < m; e += 7) x[size_t(2 * e)] = x[size_t(2 * e + 1)] = R(0);
  return x;
}

template <class R>
void check_phase_amplitude(int64_t rows, int64_t channels, core::Generator& gen) {
  namespace kernel = kernels::phase_amplitude_tanh;
  const int64_t m = rows * channels;
  const auto bias = testing::random_reals<R>(channels, gen);
  const auto theta = testing::random_reals<R>(channels, gen);
  const kernel::ChannelPattern<R> pattern(channels, bias.data(), theta.data());
  const auto x = complex_rows<R>(m, gen);
  INFO("phase-amplitude tanh: " << rows << " rows of " << channels
                                << " channels, float: " << (std::is_same_v<R, float>));
  std::vector<R> y(size_t(2 * m), R(-7)), y_want = y, t(size_t(m), R(-7)), t_want = t;
  kernel::forward<true, R>(m, pattern, x.data(), t.data(), y.data());
  reference::phase_amplitude_tanh(m, channels, bias.data(), theta.data(), x.data(), t_want.data(),
                                  y_want.data());
  REQUIRE(differing_bits(y, y_want) == 0);
  REQUIRE(differing_bits(t, t_want) == 0);
  std::vector<R> y_only(size_t(2 * m), R(-7));
  kernel::forward<false, R>(m, pattern, x.data(), nullptr, y_only.data());
  REQUIRE(differing_bits(y_only, y_want) == 0);

  const auto g = testing::random_reals<R>(2 * m, gen);
  for (const bool want_c : {true, false}) {
    auto gb = testing::random_reals<R>(pattern.period, gen);
    auto gt = testing::random_reals<R>(pattern.period, gen);
    std::vector<R> gb_want = gb, gt_want = gt, gc(size_t(2 * m), R(-7)), gc_want = gc;
    if (want_c)
      kernel::backward<true, R>(m, pattern, x.data(), g.data(), t.data(), gc.data(), gb.data(),
                                gt.data());
    else
      kernel::backward<false, R>(m, pattern, x.data(), g.data(), t.data(), nullptr, gb.data(),
                                 gt.data());
    reference::phase_amplitude_tanh_backward(m, channels, pattern.period, theta.data(), x.data(),
                                             g.data(), t.data(), want_c ? gc_want.data() : nullptr,
                                             gb_want.data(), gt_want.data());
    REQUIRE(differing_bits(gc, gc_want) == 0);
    REQUIRE(differing_bits(gb, gb_want) == 0);
    REQUIRE(differing_bits(gt, gt_want) == 0);
  }
}

template <class R>
void check_norm_gate(int64_t rows, int64_t channels, core::Generator& gen) {
  namespace kernel = kernels::norm_gate;
  const int64_t m = rows * channels;
  const auto w = testing::random_reals<R>(channels, gen);
  const auto b = testing::random_reals<R>(channels, gen);
  const auto x = complex_rows<R>(m, gen);
  INFO("norm gate: " << rows << " rows of " << channels
                     << " channels, float: " << (std::is_same_v<R, float>));
  std::vector<R> y(size_t(2 * m), R(-7)), y_want = y, p(size_t(m), R(-7)), p_want = p;
  kernel::gate_rows(x.data(), w.data(), b.data(), p.data(), y.data(), rows, channels);
  reference::norm_gate(x.data(), w.data(), b.data(), p_want.data(), y_want.data(), rows, channels);
  REQUIRE(differing_bits(y, y_want) == 0);
  REQUIRE(differing_bits(p, p_want) == 0);

  const auto g = testing::random_reals<R>(2 * m, gen);
  for (const bool want_z : {true, false}) {
    auto gw = testing::random_reals<R>(channels, gen), gb = testing::random_reals<R>(channels, gen);
    std::vector<R> gw_want = gw, gb_want = gb, gz(size_t(2 * m), R(-7)), gz_want = gz;
    if (want_z)
      kernel::gate_rows_backward<true>(x.data(), g.data(), p.data(), w.data(), gz.data(), gw.data(),
                                       gb.data(), rows, channels);
    else
      kernel::gate_rows_backward<false>(x.data(), g.data(), p.data(), w.data(), gz.data(),
                                        gw.data(), gb.data(), rows, channels);
    reference::norm_gate_backward(x.data(), g.data(), p.data(), w.data(),
                                  want_z ? gz_want.data() : nullptr, gw_want.data(), gb_want.data(),
                                  rows, channels);
    REQUIRE(differing_bits(gz, gz_want) == 0);
    REQUIRE(differing_bits(gw, gw_want) == 0);
    REQUIRE(differing_bits(gb, gb_want) == 0);
  }
}

template <class R>
void sweep_elementwise(core::Generator& gen) {
  // 0 to past two patterns (periods of 64 elements and more) of elements: every stage tail.
  for (int64_t channels : {1, 2, 3, 5, 8, 13, 64, 65})
    for (int64_t rows = 0; rows * channels <= 140 || rows < 3; ++rows) {
      check_phase_amplitude<R>(rows, channels, gen);
      check_norm_gate<R>(rows, channels, gen);
    }
}

}  // namespace

KERNEL_SWEEP_CASE("the row-invariant product gives its scalar reference's bits at every layout") {
  CVGNN_PROPERTY_GENERATOR(gen, 9201);
  sweep_product<float>(gen);
  sweep_product<double>(gen);
  sweep_product<core::cfloat>(gen);
  sweep_product<core::cdouble>(gen);
}

KERNEL_SWEEP_CASE("the row-invariant weight gradient gives its scalar reference's bits") {
  CVGNN_PROPERTY_GENERATOR(gen, 9202);
  sweep_adjoint<float>(gen);
  sweep_adjoint<double>(gen);
  sweep_adjoint<core::cfloat>(gen);
  sweep_adjoint<core::cdouble>(gen);
}

KERNEL_SWEEP_CASE("the attention-logit kernels give their scalar reference's bits") {
  CVGNN_PROPERTY_GENERATOR(gen, 9203);
  sweep_heads<float>(gen);
  sweep_heads<double>(gen);
}

KERNEL_SWEEP_CASE("the phase-amplitude tanh and norm gate give their reference's bits") {
  CVGNN_PROPERTY_GENERATOR(gen, 9204);
  sweep_elementwise<float>(gen);
  sweep_elementwise<double>(gen);
}
