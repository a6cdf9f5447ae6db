// Message-passing primitives: values and gradients against naive per-edge loops on many random
// multigraphs (0..200 nodes, multi-edges, self loops, isolated nodes), gradcheck of every op,
// the fused aggregations against the unfused core-op path, and every error path.
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/graph/scatter.h"

#include <cstring>
#include <functional>

#include "cvgnn/core/gradcheck.h"
#include "cvgnn/core/thread_pool.h"
#include "support/graph_support.h"

namespace core = cvgnn::core;
using namespace cvgnn::testing;
using Catch::Contains;
using cvgnn::core::AnyTensor;
using cvgnn::core::AnyVariable;
using cvgnn::core::as_complex;
using cvgnn::core::as_real;
using cvgnn::core::Error;
using cvgnn::core::GradcheckFn;
using cvgnn::core::Index;
using cvgnn::core::NoGradGuard;
using cvgnn::graph::edge_mean;
using cvgnn::graph::EdgeList;
using cvgnn::graph::gather;
using cvgnn::graph::mean_aggregate;
using cvgnn::graph::random_graph;
using cvgnn::graph::RandomGraphOptions;
using cvgnn::graph::rotated_mean;
using cvgnn::graph::scatter_mean;
using cvgnn::graph::scatter_sum;

namespace {

template <class T>
double tolerance() {
  return std::is_same_v<cvgnn::core::real_t<T>, float> ? 1e-5 : 1e-12;
}

// Runs backward from y with seed w and returns x's gradient (zeros if none arrived).
template <class T>
Tensor<T> grad_of(Variable<T> y, const Tensor<T>& w, Variable<T>& x) {
  x.zero_grad();
  if (y.requires_grad()) y.backward(w);
  return x.has_grad() ? x.grad() : Tensor<T>(x.shape());
}

// Values and gradients of every op on one random graph against naive loops.
template <class T>
void check_against_naive(const Graph& g, int64_t channels, Generator& gen) {
  const int64_t n = g.num_nodes(), e = g.num_edges();
  const double tol = tolerance<T>();
  const Index& src = g.src();
  const Index& dst = g.dst();
  const auto cnt = naive_counts(dst, n);
  Variable<T> x(random_tensor<T>(Shape{n, channels}, gen), true);
  Variable<T> ev(random_tensor<T>(Shape{e, channels}, gen), true);
  const Tensor<T> wn = random_tensor<T>(Shape{n, channels}, gen);
  const Tensor<T> we = random_tensor<T>(Shape{e, channels}, gen);

  // gather: values are rows; the gradient is the scatter-add of the seed.
  {
    auto y = gather(x, src);
    CHECK(max_abs_diff(y.value(),
                       naive_weighted_mean(x.value(), src, iota(e), e, nullptr, false)) == 0.0);
    CHECK(max_abs_diff(grad_of(y, we, x),
                       naive_weighted_mean(we, iota(e), src, n, nullptr, false)) <= tol);
  }
  // scatter_sum / scatter_mean over dst; gradients gather the seed (divided by the count).
  {
    auto y = scatter_sum(ev, dst, n);
    CHECK(max_abs_diff(y.value(),
                       naive_weighted_mean(ev.value(), iota(e), dst, n, nullptr, false)) <= tol);
    CHECK(max_abs_diff(grad_of(y, wn, ev),
                       naive_weighted_mean(wn, dst, iota(e), e, nullptr, false)) == 0.0);
    auto m = scatter_mean(ev, dst, n);
    CHECK(max_abs_diff(m.value(),
                       naive_weighted_mean(ev.value(), iota(e), dst, n, nullptr, true)) <= tol);
    Tensor<T> expected(Shape{e, channels});
    for (int64_t k = 0; k < e; ++k)
      for (int64_t c = 0; c < channels; ++c)
        expected[k * channels + c] =
            wn[dst[k] * channels + c] / core::real_t<T>(std::max(cnt[dst[k]], 1.0));
    CHECK(max_abs_diff(grad_of(m, wn, ev), expected) <= tol);
    // edge_mean is scatter_mean over dst, fused.
    auto em = edge_mean(ev, g);
    CHECK(max_abs_diff(em.value(), m.value()) <= tol);
    CHECK(max_abs_diff(grad_of(em, wn, ev), expected) <= tol);
  }
  // mean_aggregate: mean of x_j over incoming edges; gradient sum over outgoing edges of g_i/c_i.
  {
    auto y = mean_aggregate(x, g);
    CHECK(max_abs_diff(y.value(), naive_weighted_mean(x.value(), src, dst, n, nullptr, true)) <=
          tol);
    Tensor<T> expected(Shape{n, channels});
    for (int64_t k = 0; k < e; ++k)
      for (int64_t c = 0; c < channels; ++c)
        expected[src[k] * channels + c] +=
            wn[dst[k] * channels + c] / core::real_t<T>(std::max(cnt[dst[k]], 1.0));
    CHECK(max_abs_diff(grad_of(y, wn, x), expected) <= tol);
  }
  // rotated_mean: mean of rot_ij x_j; gradient sum over outgoing edges of conj(rot_ij) g_i / c_i.
  if constexpr (core::is_complex_v<T>) {
    auto y = rotated_mean(x, g);
    CHECK(max_abs_diff(y.value(),
                       naive_weighted_mean(x.value(), src, dst, n, &g.rotations(), true)) <= tol);
    Tensor<T> expected(Shape{n, channels});
    for (int64_t k = 0; k < e; ++k)
      for (int64_t c = 0; c < channels; ++c)
        expected[src[k] * channels + c] += T(std::conj(g.rotations()[k])) *
                                           wn[dst[k] * channels + c] /
                                           core::real_t<T>(std::max(cnt[dst[k]], 1.0));
    CHECK(max_abs_diff(grad_of(y, wn, x), expected) <= tol);
  }
}

void expect_gradcheck(const GradcheckFn& f, const std::vector<AnyTensor>& inputs,
                      const std::string& what) {
  auto result = cvgnn::core::gradcheck(f, inputs);
  INFO(what << "\n" << result.report);
  CHECK(result.ok);
}

// An op applied to whichever dtype the (single) input holds.
template <class Op>
GradcheckFn either_dtype(Op op) {
  return [op](const std::vector<AnyVariable>& in) -> AnyVariable {
    return std::visit([&](const auto& v) -> AnyVariable { return op(v); }, in[0]);
  };
}

// Products out of line, so that no compiler fuses them with the adds (the library's kernels are
// compiled with -ffp-contract=off).
[[gnu::noinline]] float product(float a, float b) {
  return a * b;
}

// The fused aggregations' float arithmetic written out per real, in CSR slot order: for slot k
// with coefficient w = a + ib and input x = xr + i xi, re += a xr + (-b) xi, im += a xi + b xr;
// a real weight w adds w x to each lane; then the row times its scale. The kernels keep this
// order in every lane at every vector width, and take narrow rows two at a time, so they must
// give these bits.
template <class Coefficient, class Scale>
std::vector<float> slot_order_sums(const std::vector<int64_t>& ptr,
                                   const std::vector<int64_t>& other, const std::vector<float>& in,
                                   int64_t len, bool complex, Coefficient coefficient,
                                   Scale scale) {
  const int64_t rows = int64_t(ptr.size()) - 1;
  std::vector<float> out(size_t(rows * len));
  for (int64_t r = 0; r < rows; ++r) {
    std::vector<float> acc(size_t(len), 0.0f);
    for (int64_t k = ptr[size_t(r)]; k < ptr[size_t(r) + 1]; ++k) {
      const float* x = in.data() + other[size_t(k)] * len;
      const std::complex<float> w = coefficient(k);
      for (int64_t c = 0; c < len; c += complex ? 2 : 1) {
        if (complex) {
          acc[size_t(c)] += product(w.real(), x[c]) + product(-w.imag(), x[c + 1]);
          acc[size_t(c) + 1] += product(w.real(), x[c + 1]) + product(w.imag(), x[c]);
        } else {
          acc[size_t(c)] += product(w.real(), x[c]);
        }
      }
    }
    for (int64_t c = 0; c < len; ++c) out[size_t(r * len + c)] = product(acc[size_t(c)], scale(r));
  }
  return out;
}

template <class T>
std::vector<float> floats_of(const Tensor<T>& t) {
  const auto* p = reinterpret_cast<const float*>(t.data());
  return std::vector<float>(p, p + t.numel() * (core::is_complex_v<T> ? 2 : 1));
}

}  // namespace

TEST_CASE("every op equals a naive loop over the edges, values and gradients",
          "[message_passing][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 201);
  for (int trial = 0; trial < 300; ++trial) {
    const int64_t n = trial < 3 ? trial : (trial == 3 ? 200 : random_size(gen));
    const Graph g = random_graph(n, gen);
    const int64_t channels = 1 + int64_t(gen.below(5));
    INFO("trial " << trial << " nodes " << n << " edges " << g.num_edges() << " channels "
                  << channels);
    check_against_naive<double>(g, channels, gen);
    check_against_naive<cdouble>(g, channels, gen);
    check_against_naive<float>(g, channels, gen);
    check_against_naive<cfloat>(g, channels, gen);
  }
}

TEST_CASE("fused rotated_mean equals gather -> multiply -> scatter_mean from core ops",
          "[message_passing][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 202);
  auto compare = [&]<class T>(const Graph& g, int64_t channels) {
    const double tol = tolerance<T>();
    Variable<T> x1(random_tensor<T>(Shape{g.num_nodes(), channels}, gen), true);
    Variable<T> x2(x1.value(), true);
    const Tensor<T> w = random_tensor<T>(Shape{g.num_nodes(), channels}, gen);
    auto fused = rotated_mean(x1, g);
    auto unfused = unfused_rotated_mean(x2, g);
    const double scale = 1.0 + max_abs(unfused.value());
    CHECK(max_abs_diff(fused.value(), unfused.value()) <= tol * scale);
    CHECK(max_abs_diff(grad_of(fused, w, x1), grad_of(unfused, w, x2)) <= tol * scale);
    // And the plain mean against gather -> scatter_mean.
    auto plain = mean_aggregate(x1, g);
    auto plain_unfused = unfused_mean_aggregate(x2, g);
    CHECK(max_abs_diff(plain.value(), plain_unfused.value()) <= tol * scale);
    CHECK(max_abs_diff(grad_of(plain, w, x1), grad_of(plain_unfused, w, x2)) <= tol * scale);
  };
  for (int trial = 0; trial < 200; ++trial) {
    const int64_t n = trial == 0 ? 0 : (trial == 1 ? 200 : random_size(gen));
    const Graph g = random_graph(n, gen);
    for (int64_t channels : {1, 3, 8}) {
      INFO("trial " << trial << " nodes " << n << " edges " << g.num_edges() << " channels "
                    << channels);
      compare.operator()<cdouble>(g, channels);
      compare.operator()<cfloat>(g, channels);
    }
  }
}

TEST_CASE("gradcheck of every message-passing op", "[message_passing][gradcheck]") {
  CVGNN_PROPERTY_GENERATOR(gen, 203);
  RandomGraphOptions small;
  small.mean_in_degree = 2.5;
  for (int trial = 0; trial < 60; ++trial) {
    const int64_t n = int64_t(gen.below(10));
    const Graph g = random_graph(n, gen, small);
    const int64_t e = g.num_edges(), c = 2;
    const std::string where =
        "trial " + std::to_string(trial) + " n " + std::to_string(n) + " e " + std::to_string(e);
    const std::vector<AnyTensor> node_real{random_tensor<double>(Shape{n, c}, gen)};
    const std::vector<AnyTensor> node_complex{random_tensor<cdouble>(Shape{n, c}, gen)};
    const std::vector<AnyTensor> edge_real{random_tensor<double>(Shape{e, c}, gen)};
    const std::vector<AnyTensor> edge_complex{random_tensor<cdouble>(Shape{e, c}, gen)};

    auto gather_fn = either_dtype([&](const auto& v) { return gather(v, g.src()); });
    auto sum_fn = either_dtype([&](const auto& v) { return scatter_sum(v, g.dst(), n); });
    auto mean_fn = either_dtype([&](const auto& v) { return scatter_mean(v, g.dst(), n); });
    auto agg_fn = either_dtype([&](const auto& v) { return mean_aggregate(v, g); });
    auto edge_fn = either_dtype([&](const auto& v) { return edge_mean(v, g); });
    GradcheckFn rot_fn = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      return rotated_mean(as_complex(in[0]), g);
    };
    expect_gradcheck(gather_fn, node_real, "gather real " + where);
    expect_gradcheck(gather_fn, node_complex, "gather complex " + where);
    expect_gradcheck(sum_fn, edge_real, "scatter_sum real " + where);
    expect_gradcheck(sum_fn, edge_complex, "scatter_sum complex " + where);
    expect_gradcheck(mean_fn, edge_real, "scatter_mean real " + where);
    expect_gradcheck(mean_fn, edge_complex, "scatter_mean complex " + where);
    expect_gradcheck(agg_fn, node_real, "mean_aggregate real " + where);
    expect_gradcheck(agg_fn, node_complex, "mean_aggregate complex " + where);
    expect_gradcheck(edge_fn, edge_real, "edge_mean real " + where);
    expect_gradcheck(edge_fn, edge_complex, "edge_mean complex " + where);
    expect_gradcheck(rot_fn, node_complex, "rotated_mean " + where);
  }
}

TEST_CASE("a nonlinear function of an aggregation passes gradcheck",
          "[message_passing][gradcheck]") {
  // Guards against backward rules that only hold for linear seeds: |rotated_mean(x)|^2 * x.
  CVGNN_PROPERTY_GENERATOR(gen, 204);
  const Graph g = random_graph(8, gen);
  GradcheckFn f = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
    const auto& x = as_complex(in[0]);
    auto a = rotated_mean(x, g);
    return cvgnn::core::mul(cvgnn::core::mul(a, cvgnn::core::conj(a)), x);
  };
  expect_gradcheck(f, {random_tensor<cdouble>(Shape{8, 3}, gen)}, "|a|^2 x");
}

TEST_CASE("aggregations return exactly num_nodes rows and 0 where nothing arrives",
          "[message_passing]") {
  // Nodes 3 and 4 (trailing) and 1 receive nothing; PyG would drop the trailing ones.
  const Graph g(5, EdgeList{{1, 2, 0}, {0, 0, 2}}, {cdouble(0, 1), cdouble(-1, 0), cdouble(1, 0)});
  Variable<cdouble> x(Tensor<cdouble>(Shape{5, 1}, {1.0, 2.0, 3.0, 4.0, 5.0}));
  const auto y = rotated_mean(x, g).value();
  REQUIRE(y.shape() == Shape{5, 1});
  CHECK(std::abs(y[0] - (cdouble(0, 1) * 2.0 + cdouble(-1, 0) * 3.0) / 2.0) < 1e-15);
  CHECK(y[1] == cdouble(0));
  CHECK(y[2] == cdouble(1.0));
  CHECK(y[3] == cdouble(0));
  CHECK(y[4] == cdouble(0));
  const auto m = mean_aggregate(x, g).value();
  CHECK(m.to_vector() == std::vector<cdouble>{2.5, 0, 1, 0, 0});
  Variable<double> e(Tensor<double>(Shape{3}, {1.0, 2.0, 6.0}));
  CHECK(scatter_mean(e, g.dst(), 5).value().to_vector() == std::vector<double>{1.5, 0, 6, 0, 0});
  CHECK(scatter_sum(e, g.dst(), 5).value().to_vector() == std::vector<double>{3, 0, 6, 0, 0});
  CHECK(edge_mean(e, g).value().to_vector() == std::vector<double>{1.5, 0, 6, 0, 0});
  CHECK(scatter_sum(e, g.dst(), 7).value().shape() == Shape{7});
}

TEST_CASE("aggregations act on rows of any shape", "[message_passing]") {
  CVGNN_PROPERTY_GENERATOR(gen, 205);
  const Graph g = random_graph(30, gen);
  Variable<cdouble> x(random_tensor<cdouble>(Shape{30, 2, 3}, gen), true);
  Variable<cdouble> x_flat(x.value().reshape(Shape{30, 6}), true);
  const Tensor<cdouble> w = random_tensor<cdouble>(Shape{30, 2, 3}, gen);
  auto y = rotated_mean(x, g);
  auto y_flat = rotated_mean(x_flat, g);
  CHECK(y.shape() == Shape{30, 2, 3});
  CHECK(max_abs_diff(y.value().reshape(Shape{30, 6}), y_flat.value()) == 0.0);
  CHECK(max_abs_diff(grad_of(y, w, x).reshape(Shape{30, 6}),
                     grad_of(y_flat, w.reshape(Shape{30, 6}), x_flat)) == 0.0);
  // A rank-1 node vector works as a single channel.
  Variable<double> v(random_tensor<double>(Shape{30}, gen));
  Variable<double> v_col(v.value().reshape(Shape{30, 1}));
  CHECK(max_abs_diff(mean_aggregate(v, g).value().reshape(Shape{30, 1}),
                     mean_aggregate(v_col, g).value()) == 0.0);
}

TEST_CASE("the backward closure keeps the graph's data alive", "[message_passing]") {
  CVGNN_PROPERTY_GENERATOR(gen, 206);
  Variable<cdouble> x(random_tensor<cdouble>(Shape{50, 4}, gen), true);
  const Tensor<cdouble> w = random_tensor<cdouble>(Shape{50, 4}, gen);
  Tensor<cdouble> expected;
  Variable<cdouble> y;
  {
    const Graph g = random_graph(50, gen);
    REQUIRE(g.num_edges() > 0);
    Variable<cdouble> x2(x.value(), true);
    expected = grad_of(unfused_rotated_mean(x2, g), w, x2);
    y = rotated_mean(x, g);
  }  // the only Graph handle is gone; the closure's shared pointers remain
  y.backward(w);
  CHECK(max_abs_diff(x.grad(), expected) <= 1e-12);
}

TEST_CASE("no graph is recorded without grad", "[message_passing]") {
  CVGNN_PROPERTY_GENERATOR(gen, 207);
  const Graph g = random_graph(10, gen);
  Variable<cdouble> x(random_tensor<cdouble>(Shape{10, 2}, gen), true);
  {
    NoGradGuard guard;
    CHECK_FALSE(rotated_mean(x, g).requires_grad());
    CHECK_FALSE(mean_aggregate(x, g).requires_grad());
  }
  CHECK(rotated_mean(x, g).requires_grad());
  Variable<cdouble> constant(x.value());
  CHECK_FALSE(rotated_mean(constant, g).requires_grad());
}

TEST_CASE("message-passing ops validate their inputs", "[message_passing][errors]") {
  const Graph g(3, EdgeList{{0, 1}, {1, 2}}, {cdouble(1, 0), cdouble(0, 1)});
  const Graph bare(3, EdgeList{{0, 1}, {1, 2}});
  Variable<cdouble> x(Tensor<cdouble>(Shape{3, 2}));
  Variable<cdouble> wrong(Tensor<cdouble>(Shape{4, 2}));
  Variable<cdouble> scalar(Tensor<cdouble>::scalar(1.0));
  Variable<double> e(Tensor<double>(Shape{2, 1}));

  CHECK_THROWS_WITH(rotated_mean(wrong, g),
                    Contains("rotated_mean: x of shape [4, 2] must have 3 rows"));
  CHECK_THROWS_WITH(rotated_mean(scalar, g), Contains("rotated_mean: x of shape []"));
  CHECK_THROWS_WITH(rotated_mean(x, bare),
                    Contains("rotated_mean: the graph has no edge rotations"));
  CHECK_THROWS_WITH(mean_aggregate(wrong, g), Contains("mean_aggregate: x of shape [4, 2]"));
  CHECK_THROWS_WITH(edge_mean(x, g),
                    Contains("edge_mean: edge_values of shape [3, 2] must have 2 rows"));

  CHECK_THROWS_WITH(scatter_sum(e, Index{0, 3}, 3),
                    Contains("scatter_sum: index[1] = 3 is out of range for 3 nodes"));
  CHECK_THROWS_WITH(scatter_sum(e, Index{-1, 0}, 3), Contains("index[0] = -1 is out of range"));
  CHECK_THROWS_WITH(scatter_sum(e, Index{0}, 3),
                    Contains("scatter_sum: src of shape [2, 1] must have 1 rows"));
  CHECK_THROWS_WITH(scatter_sum(e, Index{0, 0}, -1), Contains("num_nodes = -1 is negative"));
  CHECK_THROWS_WITH(scatter_mean(e, Index{0, 5}, 3),
                    Contains("scatter_mean: index[1] = 5 is out of range for 3 nodes"));
  CHECK_THROWS_WITH(scatter_mean(e, Index{0, 0, 0}, 3),
                    Contains("scatter_mean: src of shape [2, 1]"));
  CHECK_THROWS_WITH(scatter_mean(e, Index{0, 0}, -2), Contains("num_nodes = -2 is negative"));
  CHECK_THROWS_WITH(gather(x, Index{0, 3}), Contains("index 3 at position 1 out of range"));
  CHECK_THROWS_WITH(gather(scalar, Index{0}), Contains("rank-0"));
  // Empty index lists are fine and give zero rows / zero sums.
  Variable<double> none(Tensor<double>(Shape{0, 1}));
  CHECK(scatter_sum(none, Index{}, 4).value().to_vector() == std::vector<double>{0, 0, 0, 0});
  CHECK(gather(x, Index{}).shape() == Shape{0, 2});
}

TEST_CASE("large scatters equal the serial loop bit for bit at 1, 2 and 3 threads",
          "[message_passing][threads]") {
  // scatter_sum and scatter_mean run on core::index_add; scatter_mean's division and every
  // backward gather run in blocks on the pool. Each node must still add its rows in index order,
  // as the serial loop does, and every block must land where it belongs.
  CVGNN_PROPERTY_GENERATOR(gen, 7331);
  const int saved = core::num_threads();
  for (int trial = 0; trial < 6; ++trial) {
    const int64_t nodes = trial == 0 ? 1 : 1 + int64_t(gen.below(4000));
    const int64_t sources = 70000 + int64_t(gen.below(40000)), row = 1 + int64_t(gen.below(6));
    INFO("trial " << trial << ": " << sources << " rows of " << row << " into " << nodes);
    std::vector<int64_t> idx(static_cast<size_t>(sources));
    // Half the nodes receive nothing on odd trials (isolated nodes).
    for (auto& i : idx) i = int64_t(gen.below(uint64_t(trial % 2 ? (nodes + 1) / 2 : nodes)));
    const Index index(idx);
    const auto src = core::Tensor<float>::randn({sources, row}, gen);
    const auto seed = core::Tensor<float>::randn({nodes, row}, gen);
    // The serial definitions.
    std::vector<float> sum(size_t(nodes * row), 0.0f), count(size_t(nodes), 0.0f);
    for (int64_t k = 0; k < sources; ++k) {
      count[size_t(idx[size_t(k)])] += 1.0f;
      for (int64_t c = 0; c < row; ++c) sum[size_t(idx[size_t(k)] * row + c)] += src[k * row + c];
    }
    std::vector<float> mean(sum.size());
    for (int64_t i = 0; i < nodes; ++i)
      for (int64_t c = 0; c < row; ++c)
        mean[size_t(i * row + c)] = sum[size_t(i * row + c)] / std::max(count[size_t(i)], 1.0f);
    for (int threads : {1, 2, 3}) {
      core::set_num_threads(threads);
      INFO("threads " << threads);
      core::Variable<float> x(src, true);
      const auto s = scatter_sum(x, index, nodes);
      const auto m = scatter_mean(x, index, nodes);
      REQUIRE(s.value().to_vector() == sum);
      REQUIRE(m.value().to_vector() == mean);
      core::sum(m * core::Variable<float>(seed)).backward();
      int64_t wrong = 0;  // grad_x[k] = seed[idx[k]] / count: a gather, exact
      for (int64_t k = 0; k < sources; ++k) {
        const int64_t i = idx[size_t(k)];
        for (int64_t c = 0; c < row; ++c)
          wrong += x.grad()[k * row + c] != seed[i * row + c] / std::max(count[size_t(i)], 1.0f);
      }
      REQUIRE(wrong == 0);
    }
  }
  core::set_num_threads(saved);
}

namespace {
// rotated_mean and mean_aggregate, forward and backward, against slot_order_sums bit for bit on
// `trials` random graphs (the first four: no nodes, one node, two of `big` to 2 `big` nodes,
// several blocks), rows of each of `channel_counts` complex channels (and as many real lanes as
// their reals), at each of `thread_counts` for the large graphs. With `hubs`, the large graphs
// also have a few nodes of 64 to 300 incoming edges.
void check_slot_order(Generator& gen, int trials, int64_t big,
                      std::initializer_list<int64_t> channel_counts,
                      std::initializer_list<int> thread_counts, bool hubs = false) {
  const int saved = core::num_threads();
  for (int trial = 0; trial < trials; ++trial) {
    const int64_t n = trial == 0   ? 0
                      : trial == 1 ? 1
                      : trial < 4  ? big + int64_t(gen.below(uint64_t(big)))
                                   : random_size(gen);
    RandomGraphOptions options;
    options.mean_in_degree = 1.0 + gen.uniform(0.0, 9.0);
    Graph g = random_graph(n, gen, options);
    if (hubs && n >= big) {
      std::vector<int64_t> src(g.src().data(), g.src().data() + g.num_edges());
      std::vector<int64_t> dst(g.dst().data(), g.dst().data() + g.num_edges());
      std::vector<cdouble> rotations = g.rotations();
      for (int h = 0; h < 5; ++h) {
        const int64_t hub = int64_t(gen.below(uint64_t(n)));
        for (int64_t e = 64 + int64_t(gen.below(240)); e > 0; --e) {
          src.push_back(int64_t(gen.below(uint64_t(n))));
          dst.push_back(hub);
          rotations.push_back(std::polar(1.0, gen.uniform(-3.14159, 3.14159)));
        }
      }
      g = Graph(n, Index(std::move(src)), Index(std::move(dst)), std::move(rotations));
    }
    const auto& t = g.topology();
    const auto& rounded = g.float_rotations();
    const auto inv = [&](int64_t r) { return float(t.inv_in_count[size_t(r)]); };
    const auto one = [](int64_t) { return 1.0f; };
    for (int64_t channels : channel_counts) {
      INFO("trial " << trial << " nodes " << n << " edges " << g.num_edges() << " channels "
                    << channels);
      const auto x = random_tensor<cfloat>(Shape{n, channels}, gen);
      const auto seed = random_tensor<cfloat>(Shape{n, channels}, gen);
      const int64_t len = 2 * channels;
      const auto expected = slot_order_sums(
          t.in_ptr, t.in_src, floats_of(x), len, true,
          [&](int64_t k) { return rounded.in_rotation[size_t(k)]; }, inv);
      const auto expected_grad = slot_order_sums(
          t.out_ptr, t.out_dst, floats_of(seed), len, true,
          [&](int64_t k) { return rounded.out_weight[size_t(k)]; }, one);
      // The same numbers as real rows of 2 channels' lanes: mean_aggregate's weights are 1 and,
      // backward, 1 / count of the slot's destination.
      const auto xr = random_tensor<float>(Shape{n, len}, gen);
      const auto seed_r = random_tensor<float>(Shape{n, len}, gen);
      const auto expected_r = slot_order_sums(
          t.in_ptr, t.in_src, floats_of(xr), len, false,
          [](int64_t) { return std::complex<float>(1.0f); }, inv);
      const auto expected_grad_r = slot_order_sums(
          t.out_ptr, t.out_dst, floats_of(seed_r), len, false,
          [&](int64_t k) { return std::complex<float>(inv(t.out_dst[size_t(k)])); }, one);
      for (int threads : thread_counts) {
        if (trial >= 4 && threads > 1) break;  // small graphs are one block
        core::set_num_threads(threads);
        INFO("threads " << threads);
        // Counts of differing floats (not the vectors: a failure would print millions of them).
        const auto differing = [](const std::vector<float>& a, const std::vector<float>& b) {
          if (a.size() != b.size()) return int64_t(-1);
          int64_t count = 0;
          for (size_t i = 0; i < a.size(); ++i)
            count += std::memcmp(&a[i], &b[i], sizeof(float)) != 0;
          return count;
        };
        Variable<cfloat> xv(x, true);
        const auto y = rotated_mean(xv, g);
        CHECK(differing(floats_of(y.value()), expected) == 0);
        CHECK(differing(floats_of(grad_of(y, seed, xv)), expected_grad) == 0);
        Variable<float> xrv(xr, true);
        const auto yr = mean_aggregate(xrv, g);
        CHECK(differing(floats_of(yr.value()), expected_r) == 0);
        CHECK(differing(floats_of(grad_of(yr, seed_r, xrv)), expected_grad_r) == 0);
      }
    }
  }
  core::set_num_threads(saved);
}
}  // namespace

TEST_CASE("float aggregations of wide rows equal the slot-order loop bit for bit",
          "[message_passing][property][threads]") {
  // Rows of exactly one or two wide vectors (8 and 16 complex channels, 16 and 32 real lanes
  // with AVX-512; 2 and 4 complex channels with 16-byte vectors) run two rows side by side
  // (row_tile_two); each lane must still add its slot terms in CSR order. 1500 rows and more:
  // blocks of 512 rows.
  CVGNN_PROPERTY_GENERATOR(gen, 8118);
  check_slot_order(gen, 16, 1500, {2, 4, 8, 16}, {1, 2});
}

TEST_CASE("float aggregations of large graphs equal the slot-order loop bit for bit",
          "[message_passing][property][threads]") {
  // From 2^14 nodes the float rotated_mean and mean_aggregate read a copy of the CSR stored in
  // their rows' visiting order (windows of 1024 rows by slot count); each row must still add its
  // slot terms in the graph's CSR order, and land in its own row: 20 000 to 40 000 nodes,
  // with hubs of 64 to 300 incoming edges (the counting sort's last bin), at 1, 2 and 3 threads.
  CVGNN_PROPERTY_GENERATOR(gen, 8119);
  check_slot_order(gen, 4, 20000, {1, 3, 8}, {1, 2, 3}, true);
}

TEST_CASE("float aggregations equal the slot-order loop bit for bit, narrow rows included",
          "[message_passing][property][threads]") {
  // Rows of 1 and 3 complex channels (and of 2 and 6 real lanes) run two rows side by side in one
  // vector; every other width one row at a time. Either way each lane must add its slot terms in
  // CSR order, so rotated_mean and mean_aggregate, forward and backward, give the loop's bits:
  // odd row counts, isolated nodes, rows of different degrees, and graphs of several blocks
  // (9000 rows and more: blocks of 8192).
  CVGNN_PROPERTY_GENERATOR(gen, 8117);
  check_slot_order(gen, 60, 9000, {1, 2, 3, 4}, {1, 2, 3});
}
