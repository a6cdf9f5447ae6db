// rotated_aggregate's kernels (graph/detail/rotated_kernels.h, rotated_weight_gradient.h)
// against their scalar reference (graph/detail/rotated_reference.h): every layout of every
// layout list, each run through the library's own dispatch on sizes derived from the layout,
// and a sweep of heads, channels per head, rotation orders (0, negative, several segments),
// sum and mean, weighted and unweighted rows, for float and double, on CSRs with isolated nodes,
// a node of degree 97, a scattered out-CSR, and no nodes at all. The row passes are compared
// bit for bit; the weight gradient bit for bit where its sum order is the reference's (packed
// heads, one channel per head), else within a relative tolerance (see rotated_reference.h).
#include <algorithm>
#include <cmath>
#include <complex>
#include <string>
#include <vector>

#include "cvgnn/core/dtype.h"

namespace cvgnn::testing {
namespace {
// The kernels and layouts that ran since the last clear (CVGNN_ROTATED_LAYOUT_RAN).
struct LayoutRun {
  std::string kernel;
  std::vector<int> values;
  bool operator==(const LayoutRun&) const = default;
};
std::vector<LayoutRun>& layout_runs() {
  static std::vector<LayoutRun> runs;
  return runs;
}
}  // namespace
}  // namespace cvgnn::testing

#define CVGNN_ROTATED_LAYOUT_RAN(kernel, ...) \
  ::cvgnn::testing::layout_runs().push_back({#kernel, {__VA_ARGS__}})

#include "cvgnn/graph/detail/rotated_kernels.h"
#include "cvgnn/graph/detail/rotated_reference.h"
#include "cvgnn/graph/detail/rotated_weight_gradient.h"
#include "kernels/kernel_sweep.h"

namespace {

using namespace cvgnn;
using core::cdouble;
using graph::detail::Plan;
using graph::detail::Segment;
using testing::differing_bits;
using testing::layout_runs;
using testing::LayoutRun;
namespace kernels = core::kernels;
namespace reference = graph::detail::reference;

std::string describe(const std::vector<LayoutRun>& runs) {
  std::string s;
  for (const LayoutRun& run : runs) {
    s += run.kernel + "<";
    for (size_t i = 0; i < run.values.size(); ++i)
      s += (i ? ", " : "") + std::to_string(run.values[i]);
    s += "> ";
  }
  return s.empty() ? "no layout" : s;
}

// A graph's CSRs as the kernels read them: in-CSR by destination and out-CSR by source, each
// node's slots in edge order, edge ids a random permutation (so that the out-CSR's are
// scattered); rotation tables rot^m for m = 1, 2, 3 by edge id.
struct SweepGraph {
  graph::Topology t;
  std::vector<std::vector<cdouble>> power;  // power[m - 1][e]
  int64_t edges = 0;
};
SweepGraph sweep_graph(int64_t nodes, bool isolated, core::Generator& gen) {
  SweepGraph g;
  std::vector<int64_t> degree = testing::sweep_degrees(nodes, gen);
  if (isolated) std::fill(degree.begin(), degree.end(), 0);
  std::vector<std::pair<int64_t, int64_t>> edges;  // (src, dst) by edge id
  for (int64_t i = 0; i < nodes; ++i)
    for (int64_t k = 0; k < degree[size_t(i)]; ++k)
      edges.emplace_back(int64_t(gen.below(uint64_t(nodes))), i);
  for (size_t e = edges.size(); e > 1; --e) std::swap(edges[e - 1], edges[gen.below(e)]);
  g.edges = int64_t(edges.size());
  graph::Topology& t = g.t;
  t.num_nodes = nodes;
  const auto csr = [&](bool by_dst, std::vector<int64_t>& ptr, std::vector<int64_t>& edge,
                       std::vector<int64_t>& other) {
    ptr.assign(size_t(nodes + 1), 0);
    for (const auto& [s, d] : edges) ++ptr[size_t((by_dst ? d : s) + 1)];
    for (int64_t i = 0; i < nodes; ++i) ptr[size_t(i + 1)] += ptr[size_t(i)];
    std::vector<int64_t> at(ptr.begin(), ptr.end() - 1);
    edge.resize(edges.size());
    other.resize(edges.size());
    for (int64_t e = 0; e < g.edges; ++e) {
      const auto [s, d] = edges[size_t(e)];
      const int64_t k = at[size_t(by_dst ? d : s)]++;
      edge[size_t(k)] = e;
      other[size_t(k)] = by_dst ? s : d;
    }
  };
  csr(true, t.in_ptr, t.in_edge, t.in_src);
  csr(false, t.out_ptr, t.out_edge, t.out_dst);
  for (int64_t i = 0; i < nodes; ++i) {
    t.in_count.push_back(double(t.in_ptr[size_t(i + 1)] - t.in_ptr[size_t(i)]));
    t.inv_in_count.push_back(1.0 / std::max(t.in_count.back(), 1.0));
  }
  std::vector<double> angle(edges.size());
  for (double& a : angle) a = gen.uniform(-3.2, 3.2);
  for (int m = 1; m <= 3; ++m) {
    std::vector<cdouble> p;
    for (double a : angle) p.push_back(std::polar(1.0, m * a));
    g.power.push_back(std::move(p));
  }
  return g;
}

// The plan make_plan builds for blocks of (multiplicity, order) split into `heads` heads, with
// the sweep graph's rotation tables.
Plan sweep_plan(const std::vector<std::pair<int64_t, int>>& blocks, int64_t heads,
                const SweepGraph& g) {
  Plan plan;
  plan.heads = heads;
  int64_t dim = 0;
  for (const auto& b : blocks) dim += b.first;
  const int64_t per_head = dim / heads;
  int64_t c = 0;
  for (const auto& [multiplicity, order] : blocks) {
    const int magnitude = std::abs(order);
    const cdouble* power = magnitude ? g.power[size_t(magnitude - 1)].data() : nullptr;
    for (int64_t left = multiplicity; left > 0;) {
      const int64_t head = c / per_head, take = std::min(left, (head + 1) * per_head - c);
      plan.segments.push_back({c, take, order, head, power});
      c += take;
      left -= take;
    }
  }
  return plan;
}

std::string describe(const Plan& plan) {
  std::string s = std::to_string(plan.heads) + " heads, segments";
  for (const Segment& seg : plan.segments)
    s += " [" + std::to_string(seg.begin) + " +" + std::to_string(seg.channels) + " order " +
         std::to_string(seg.order) + " head " + std::to_string(seg.head) + "]";
  return s;
}

bool ran(const std::vector<LayoutRun>& runs, const char* kernel) {
  return std::any_of(runs.begin(), runs.end(),
                     [&](const LayoutRun& r) { return r.kernel == kernel; });
}
bool one_order(const Plan& plan) {
  if (int64_t(plan.segments.size()) != plan.heads || plan.segments[0].order == 0) return false;
  for (const Segment& seg : plan.segments)
    if (seg.order != plan.segments[0].order) return false;
  return true;
}

// One problem: rotated_aggregate's forward pass, input gradient and (weighted) weight gradient
// through the library's dispatch, each against the reference of the kernel that ran. Returns
// the layouts that ran, pass by pass.
template <class T, bool kWeighted>
std::vector<std::vector<LayoutRun>> check_problem(const SweepGraph& g, const Plan& plan,
                                                  int64_t channels, bool mean,
                                                  core::Generator& gen) {
  using R = core::real_t<T>;
  constexpr bool complex = core::is_complex_v<T>;
  const graph::Topology& t = g.t;
  const int64_t n = t.num_nodes, heads = plan.heads, stride = (complex ? 2 : 1) * channels;
  const auto x = testing::random_reals<R>(n * stride, gen);
  const auto gy = testing::random_reals<R>(n * stride, gen);
  const auto w = testing::random_reals<R>(g.edges * heads, gen);
  const R* wv = kWeighted ? w.data() : nullptr;
  const T* xt = reinterpret_cast<const T*>(x.data());
  const T* gt = reinterpret_cast<const T*>(gy.data());
  const double* inv = t.inv_in_count.data();
  const int order = plan.segments.empty() ? 0 : plan.segments[0].order;
  std::vector<std::vector<LayoutRun>> all;
  INFO((complex ? "complex " : "real ")
       << (sizeof(R) == 4 ? "float" : "double") << ", " << describe(plan) << ", " << n << " nodes, "
       << g.edges << " edges, mean " << mean << ", weighted " << kWeighted);

  // Forward pass: in-CSR, row_scale 1 / count for a mean.
  {
    std::vector<R> got(x.size(), R(-7)), want(x.size(), R(-7));
    layout_runs().clear();
    graph::detail::aggregate_rows<T, kWeighted>(plan, t, mean, wv, xt,
                                                reinterpret_cast<T*>(got.data()), channels);
    const auto runs = layout_runs();
    const auto row_scale = [&](int64_t r) { return mean ? inv[r] : 1.0; };
    const auto unit = [](int64_t) { return 1.0; };
    if (ran(runs, "packed_head_csr") || ran(runs, "multi_head_csr"))
      reference::multi_head_rows<R>(n, t.in_ptr.data(), t.in_src.data(), t.in_edge.data(),
                                    order < 0, plan.segments[0].power, wv, heads, unit, row_scale,
                                    x.data(), want.data(), stride);
    else
      reference::segmented_rows<R, complex>(plan.segments, heads, n, t.in_ptr.data(),
                                            t.in_src.data(), t.in_edge.data(), false, wv, unit,
                                            row_scale, x.data(), want.data(), stride);
    INFO("forward pass, " << describe(runs));
    REQUIRE(differing_bits(got, want) == 0);
    if constexpr (kWeighted) {
      // The one-segment path's coefficients as Graph::memo keeps them for constant weights.
      if (graph::detail::uses_coefficient_table<T>(plan)) {
        const auto table = graph::detail::coefficient_table<R>(
            plan.segments[0], false, g.edges, t.in_edge.data(), wv, graph::detail::UnitScale{});
        std::vector<R> cached(x.size(), R(-7));
        graph::detail::aggregate_rows<T, kWeighted>(
            plan, t, mean, wv, xt, reinterpret_cast<T*>(cached.data()), channels, table.data());
        REQUIRE(differing_bits(cached, want) == 0);
      }
    }
    all.push_back(runs);
  }
  // Input gradient: out-CSR (scattered edge ids), slot_scale 1 / count of the destination.
  {
    std::vector<R> got(x.size(), R(-7)), want(x.size(), R(-7));
    layout_runs().clear();
    graph::detail::aggregate_input_gradient<T, kWeighted>(
        plan, t, mean, wv, gt, reinterpret_cast<T*>(got.data()), channels);
    const auto runs = layout_runs();
    const int64_t* out_dst = t.out_dst.data();
    const auto slot_scale = [&](int64_t k) { return mean ? inv[out_dst[k]] : 1.0; };
    const auto unit = [](int64_t) { return 1.0; };
    if (ran(runs, "packed_head_csr") || ran(runs, "multi_head_csr"))
      reference::multi_head_rows<R>(n, t.out_ptr.data(), out_dst, t.out_edge.data(), order > 0,
                                    plan.segments[0].power, wv, heads, slot_scale, unit, gy.data(),
                                    want.data(), stride);
    else
      reference::segmented_rows<R, complex>(plan.segments, heads, n, t.out_ptr.data(), out_dst,
                                            t.out_edge.data(), true, wv, slot_scale, unit,
                                            gy.data(), want.data(), stride);
    INFO("input gradient, " << describe(runs));
    REQUIRE(differing_bits(got, want) == 0);
    all.push_back(runs);
  }
  if constexpr (kWeighted) {
    // attention_aggregate's input gradient: the multi-head kernels with the sum over each
    // source's outgoing slots of H values per edge (OutgoingSum).
    kernels::dispatch_value<2, 4, 8>(heads, [&]<int H>() {
      const auto values = testing::random_reals<R>(g.edges * H, gen);
      const int64_t ld = 2 * H + 1;
      std::vector<R> got(x.size(), R(-7)), want(x.size(), R(-7));
      std::vector<R> got_sums(size_t(n * ld), R(-7)), want_sums(got_sums);
      const graph::detail::OutgoingSum<R, H> sum{values.data(), got_sums.data(), ld};
      const auto unit = graph::detail::UnitScale{};
      layout_runs().clear();
      const bool conj = order > 0;
      const bool done =
          conj ? graph::detail::try_multi_head<T, true>(
                     plan, n, t.out_ptr.data(), t.out_dst.data(), t.out_edge.data(), true, wv, unit,
                     unit, gt, reinterpret_cast<T*>(got.data()), channels, sum)
               : graph::detail::try_multi_head<T, false>(
                     plan, n, t.out_ptr.data(), t.out_dst.data(), t.out_edge.data(), true, wv, unit,
                     unit, gt, reinterpret_cast<T*>(got.data()), channels, sum);
      const auto runs = layout_runs();
      INFO("input gradient with outgoing sums, " << describe(runs));
      REQUIRE(done == !runs.empty());
      if (done) {
        reference::multi_head_rows<R>(n, t.out_ptr.data(), t.out_dst.data(), t.out_edge.data(),
                                      conj, plan.segments[0].power, wv, heads, unit, unit,
                                      gy.data(), want.data(), stride, values.data(),
                                      want_sums.data(), ld);
        REQUIRE(differing_bits(got, want) == 0);
        REQUIRE(differing_bits(got_sums, want_sums) == 0);
      }
      all.push_back(runs);
    });
    // Weight gradient: in-CSR, the mean's 1 / count per destination.
    std::vector<R> got(w.size(), R(-7)), want(w.size(), R(-7)), bound(w.size(), R(0));
    const double* row_scale = mean ? inv : nullptr;
    layout_runs().clear();
    graph::detail::weight_gradient<T>(plan, t, row_scale, gt, xt, got.data(), channels);
    const auto runs = layout_runs();
    INFO("weight gradient, " << describe(runs));
    const reference::InSlots in{n, t.in_ptr.data(), t.in_src.data(), t.in_edge.data()};
    const bool complex_one_order = complex && !plan.segments.empty() && one_order(plan);
    if (ran(runs, "packed_head_weight_gradient")) {
      reference::packed_head_weight_gradient<R>(in, row_scale, plan.segments[0].power, order < 0,
                                                heads, gy.data(), x.data(), want.data(), stride);
      REQUIRE(differing_bits(got, want) == 0);
    } else if (runs.empty() && complex_one_order && stride == 2 * heads) {
      reference::one_channel_weight_gradient<R>(in, row_scale, plan.segments[0].power, order < 0,
                                                heads, gy.data(), x.data(), want.data());
      REQUIRE(differing_bits(got, want) == 0);
    } else {
      // Sums across vector lanes, in trees shaped by the vector width: within rounding of the
      // sum of the terms' magnitudes.
      reference::weight_gradient<R, complex>(plan.segments, heads, in, row_scale, gy.data(),
                                             x.data(), want.data(), stride, bound.data());
      const double tol = sizeof(R) == 4 ? 1e-5 : 1e-12;
      int64_t off = 0;
      for (size_t i = 0; i < got.size(); ++i)
        off += !(std::abs(double(got[i]) - double(want[i])) <= tol * double(bound[i]));
      REQUIRE(off == 0);
    }
    all.push_back(runs);
  }
  return all;
}

template <class T>
auto check_problem(bool weighted, const SweepGraph& g, const Plan& plan, int64_t channels,
                   bool mean, core::Generator& gen) {
  return weighted ? check_problem<T, true>(g, plan, channels, mean, gen)
                  : check_problem<T, false>(g, plan, channels, mean, gen);
}

// ---- every layout of every list, reached -----------------------------------------------------

// One entry of a dispatch chain (lists tried in turn): the kernel, its layout, and whether it
// takes a problem of `heads` heads of one order over rows of `reals` reals.
struct ChainEntry {
  LayoutRun run;
  int64_t heads, reals;  // the sizes derived from the layout
  bool any_heads;        // weight_gradient_one_order: every head count
  bool takes(int64_t h, int64_t r) const {
    return (any_heads ? reals / heads * h : reals) == r && (any_heads || heads == h);
  }
};

// The entries make<V...>() gives for the layouts of a list (an entry without a kernel: a layout
// that does not fit).
template <class List, class Make>
void append(std::vector<ChainEntry>& chain, List list, Make make) {
  kernels::for_each_layout(
      list, [&]<int... V>() {
        if (auto entry = make.template operator()<V...>(); entry.run.kernel.size())
          chain.push_back(entry);
      });
}

template <class R>
constexpr int64_t lanes(int bytes) {
  return bytes / int64_t(sizeof(R));
}

template <class R>
std::vector<ChainEntry> packed_entries(const char* kernel) {
  std::vector<ChainEntry> chain;
  append(chain, graph::detail::PackedHeadLayouts{}, [&]<int B, int M, int H>() {
    if constexpr (!graph::detail::packed_layout_fits<R, B, M, H>()) return ChainEntry{};
    return ChainEntry{{kernel, {B, M, H}}, H, M * lanes<R>(B), false};
  });
  return chain;
}

// The forward pass's chain (try_multi_head).
template <class R>
std::vector<ChainEntry> multi_head_chain() {
  auto chain = packed_entries<R>("packed_head_csr");
  append(chain, graph::detail::MultiHeadLayouts{}, [&]<int B, int K, int S>() {
    return ChainEntry{{"multi_head_csr", {B, K, S}}, S, S * K * lanes<R>(B), false};
  });
  return chain;
}

// The weight gradient's chain.
template <class R>
std::vector<ChainEntry> weight_gradient_chain() {
  auto chain = packed_entries<R>("packed_head_weight_gradient");
  append(chain, graph::detail::FixedHeadGradientLayouts{}, [&]<int B, int K, int H>() {
    return ChainEntry{
        {"wide_head_weight_gradient_block", {B, K, H}}, H, H * K * lanes<R>(B), false};
  });
  append(chain, graph::detail::OneOrderGradientLayouts{}, [&]<int B, int K>() {
    return ChainEntry{{"weight_gradient_one_order", {B, K}}, 1, K * lanes<R>(B), true};
  });
  return chain;
}

// The entry of `chain` that takes a problem: the first whose sizes it has.
const ChainEntry* first_taker(const std::vector<ChainEntry>& chain, int64_t heads, int64_t reals) {
  for (const ChainEntry& e : chain)
    if (e.takes(heads, reals)) return &e;
  return nullptr;
}

// Runs every entry's sizes through the library's dispatch (orders 1 and -2, sum and mean) and
// requires that exactly the entry ran, or, where an earlier entry of the chain has the same
// sizes (a layout shadowed at this width), that one. Returns how many entries ran for their own
// sizes.
template <class T>
int check_chain(const std::vector<ChainEntry>& chain, bool weight_gradient, core::Generator& gen) {
  const SweepGraph g = sweep_graph(70, false, gen);
  int own = 0;
  for (const ChainEntry& entry : chain) {
    for (const int64_t heads :
         entry.any_heads ? std::vector<int64_t>{1, 3} : std::vector<int64_t>{entry.heads}) {
      const int64_t reals = entry.any_heads ? entry.reals * heads : entry.reals;
      const ChainEntry* expected = first_taker(chain, heads, reals);
      REQUIRE(expected);
      own += expected == &entry;
      for (const int order : {1, -2}) {
        const Plan plan = sweep_plan({{reals / 2, order}}, heads, g);
        const bool mean = order < 0;
        const auto runs = check_problem<T>(true, g, plan, reals / 2, mean, gen);
        INFO("layout " << describe(std::vector<LayoutRun>{entry.run}) << "for " << heads
                       << " heads of " << reals / heads << " reals, order " << order
                       << ": expected " << describe(std::vector<LayoutRun>{expected->run}));
        if (weight_gradient) {
          REQUIRE(runs.back() == std::vector<LayoutRun>{expected->run});
        } else {
          for (size_t pass = 0; pass + 1 < runs.size(); ++pass)
            REQUIRE(runs[pass] == std::vector<LayoutRun>{expected->run});
        }
      }
    }
  }
  return own;
}

template <class T>
void check_every_layout(core::Generator& gen) {
  using R = core::real_t<T>;
  const auto forward = multi_head_chain<R>();
  const auto gradient = weight_gradient_chain<R>();
  // Each list's entries that fit R; every one of them must run for its own sizes except those
  // an earlier entry shadows, which check_chain accounts for.
  REQUIRE(forward.size() > 0);
  REQUIRE(gradient.size() > 0);
  const int forward_own = check_chain<T>(forward, false, gen);
  const int gradient_own = check_chain<T>(gradient, true, gen);
  CHECK(forward_own > 0);
  CHECK(gradient_own > 0);
}

// ---- the sweep -------------------------------------------------------------------------------

template <class T>
void sweep(core::Generator& gen) {
  constexpr bool complex = core::is_complex_v<T>;
  const std::vector<SweepGraph> graphs = {sweep_graph(0, false, gen), sweep_graph(3, true, gen),
                                          sweep_graph(23, false, gen)};
  for (const SweepGraph& g : graphs)
    for (const int64_t heads : {1, 2, 3, 4, 5, 8})
      for (const int64_t per_head : {1, 2, 3, 4, 8, 16})
        for (int orders = 0; orders < (complex ? 7 : 1); ++orders) {
          const int64_t c = heads * per_head;
          std::vector<std::pair<int64_t, int>> blocks;
          switch (orders) {
            case 0:
              blocks = {{c, 0}};
              break;
            case 1:
              blocks = {{c, 1}};
              break;
            case 2:
              blocks = {{c, -1}};
              break;
            case 3:
              blocks = {{c, 2}};
              break;
            case 4:
              blocks = {{c, -3}};
              break;
            case 5:
              blocks = {{c / 2, 1}, {c - c / 2, -2}};
              break;
            default:
              blocks = {{c / 3, 0}, {c / 3, -1}, {c - 2 * (c / 3), 3}};
              break;
          }
          blocks.erase(std::remove_if(blocks.begin(), blocks.end(),
                                      [](const auto& b) { return b.first == 0; }),
                       blocks.end());
          const Plan plan = sweep_plan(blocks, heads, g);
          for (const bool mean : {false, true})
            for (const bool weighted : {false, true})
              check_problem<T>(weighted, g, plan, c, mean, gen);
        }
}

}  // namespace

KERNEL_SWEEP_CASE("the rotated-aggregation kernels run every layout of their lists") {
  CVGNN_PROPERTY_GENERATOR(gen, 9201);
  check_every_layout<core::cfloat>(gen);
  check_every_layout<core::cdouble>(gen);
}

KERNEL_SWEEP_CASE("the rotated-aggregation kernels give their scalar reference's results") {
  CVGNN_PROPERTY_GENERATOR(gen, 9202);
  sweep<core::cfloat>(gen);
  sweep<core::cdouble>(gen);
  sweep<float>(gen);
  sweep<double>(gen);
}
