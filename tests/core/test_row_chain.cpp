// core::RowChain runs a chain of row-local stages (products and maps) over tiles of rows: its
// result must have the bits of the same ops applied one at a time (matmul_concat, the map on
// the whole tensor, matmul, ...), for every dtype, row counts around the tile edges (and 0),
// 1 to 4 input parts and 1 and 2 threads; and each misuse must be a clear error.
#include <catch2/catch.hpp>
#include <complex>
#include <string>
#include <vector>

#include "cvgnn/core/ops.h"
#include "cvgnn/core/row_chain.h"
#include "cvgnn/core/thread_pool.h"
#include "support/core_support.h"

using namespace cvgnn;
using namespace cvgnn::core;

namespace {

// The op-by-op twin of a map stage: core::tanh, or a row-local map that mixes a row's columns
// (out[r, j] = in[r, j] + 2 in[r, (j + 1) % cols]) applied to the whole tensor at once.
template <class T>
Tensor<T> mix_rows(const Tensor<T>& x) {
  auto out = Tensor<T>::uninitialized(x.shape());
  const int64_t rows = x.dim(0), cols = x.dim(1);
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t j = 0; j < cols; ++j)
      out[r * cols + j] = x[r * cols + j] + T(2) * x[r * cols + (j + 1) % cols];
  return out;
}
template <class T>
RowMap<T> mix_map(int64_t cols) {
  return [cols](const T* in, T* out, int64_t rows) {
    for (int64_t r = 0; r < rows; ++r)
      for (int64_t j = 0; j < cols; ++j)
        out[r * cols + j] = in[r * cols + j] + T(2) * in[r * cols + (j + 1) % cols];
  };
}

template <class T>
void check_chains(Generator& gen) {
  for (int trial = 0; trial < 60; ++trial) {
    // Rows: 0, a few, around a tile (8 .. 256 rows) and past a 1024-row parallel block.
    const int64_t sizes[] = {0, 1, 7, 64, 65, 1023, 1500, 2600};
    const int64_t rows = trial < 8 ? sizes[trial] : int64_t(gen.below(trial % 3 ? 300 : 3000));
    const int parts_count = 1 + int(gen.below(4));
    std::vector<Variable<T>> parts;
    int64_t in = 0;
    for (int q = 0; q < parts_count; ++q) {
      const int64_t k = int64_t(gen.below(q == 0 ? 9 : 6));  // a part may have no columns
      parts.emplace_back(Tensor<T>::randn(Shape{rows, k}, gen));
      in += k;
    }
    const int stages = 1 + int(gen.below(4));
    INFO("trial " << trial << ": rows " << rows << ", " << parts_count << " parts of " << in
                  << " columns, " << stages << " stages");
    RowChain<T> chain(parts);
    Variable<T> h;
    int64_t cols = in;
    for (int s = 0; s < stages; ++s) {
      const bool product = s == 0 ? parts_count > 1 || gen.below(3) > 0 : gen.below(2) == 0;
      if (product) {
        const int64_t n = int64_t(gen.below(s % 2 ? 5 : 40));  // narrow and wide, and 0
        const Variable<T> w(Tensor<T>::randn(Shape{cols, n}, gen));
        h = s == 0 ? matmul_concat(parts, w) : matmul(h, w);
        chain.then_product(w);
        cols = n;
      } else {
        if (s == 0) h = parts[0];
        if (gen.below(2) == 0) {
          h = tanh(h);
          chain.then_map(tanh_map<T>(cols));
        } else {
          h = Variable<T>(mix_rows(h.value()));
          chain.then_map(mix_map<T>(cols));
        }
      }
    }
    CHECK(chain.rows() == rows);
    CHECK(chain.cols() == cols);
    for (int threads : {1, 2}) {
      ScopedThreadCount use(threads);
      INFO(threads << " threads");
      CHECK(testing::differing_elements(chain.run().value(), h.value()) == 0);
    }
  }
}

}  // namespace

TEST_CASE("a row chain has the bits of its ops applied one at a time", "[row_chain]") {
  CVGNN_PROPERTY_GENERATOR(gen, 4101);
  check_chains<float>(gen);
  check_chains<double>(gen);
  check_chains<cfloat>(gen);
  check_chains<cdouble>(gen);
}

TEST_CASE("a row chain of 100k rows from memory matches the op-by-op product", "[row_chain]") {
  // Parts past 2 MiB take the prefetching path of the first product.
  CVGNN_PROPERTY_GENERATOR(gen, 4102);
  using C = cfloat;
  const int64_t rows = 100000;
  const Variable<C> x(Tensor<C>::randn(Shape{rows, 3}, gen)),
      a(Tensor<C>::randn(Shape{rows, 3}, gen));
  const Variable<C> w1(Tensor<C>::randn(Shape{6, 32}, gen)),
      w2(Tensor<C>::randn(Shape{32, 2}, gen));
  const Tensor<C> reference = matmul(tanh(matmul_concat(x, a, w1)), w2).value();
  RowChain<C> chain({x, a});
  chain.then_product(w1).then_map(tanh_map<C>(32)).then_product(w2);
  for (int threads : {1, 2}) {
    ScopedThreadCount use(threads);
    CHECK(testing::differing_elements(chain.run().value(), reference) == 0);
  }
}

TEST_CASE("a row chain without stages is its input, and an empty map list keeps the columns",
          "[row_chain]") {
  const Variable<float> x(Tensor<float>::ones(Shape{5, 3}));
  const RowChain<float> chain({x});
  CHECK(chain.empty());
  CHECK(chain.run().node() == x.node());
}

TEST_CASE("row chain misuse is a clear error", "[row_chain][errors]") {
  using Catch::Matchers::Contains;
  const Variable<float> x(Tensor<float>::ones(Shape{4, 3})), y(Tensor<float>::ones(Shape{5, 2}));
  CHECK_THROWS_WITH(RowChain<float>(std::vector<Variable<float>>{}),
                    Contains("1 to 4 input parts"));
  CHECK_THROWS_WITH(RowChain<float>({x, x, x, x, x}), Contains("1 to 4 input parts"));
  CHECK_THROWS_WITH(RowChain<float>({x, y}), Contains("4 and 5 rows"));
  CHECK_THROWS_WITH(RowChain<float>({Variable<float>(Tensor<float>::ones(Shape{4}))}),
                    Contains("must be [N, C]"));
  CHECK_THROWS_WITH(RowChain<float>({Variable<float>()}), Contains("undefined"));
  RowChain<float> chain({x});
  CHECK_THROWS_WITH(chain.then_product(Variable<float>(Tensor<float>::ones(Shape{2, 4}))),
                    Contains("needs a weight [3, n], got [2, 4]"));
  CHECK_THROWS_WITH(chain.then_map(RowMap<float>()), Contains("empty function"));
  RowChain<float> two({x, x});
  CHECK_THROWS_WITH(two.then_map(tanh_map<float>(6)), Contains("must start with a product"));
  CHECK_THROWS_WITH(two.run(), Contains("no product to combine them"));
  CHECK_THROWS_WITH(tanh_map<float>(-1), Contains("negative column count"));
  // Inference only: under grad mode an input that requires grad would lose its gradient.
  const Variable<float> w(Tensor<float>::ones(Shape{3, 2}), true);
  RowChain<float> trained({x});
  trained.then_product(w);
  CHECK_THROWS_WITH(trained.run(), Contains("inference only"));
  NoGradGuard inference;
  CHECK(trained.run().shape() == Shape{4, 2});
}
