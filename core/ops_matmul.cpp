// Matrix products on cvgnn's row-invariant kernels (row_invariant_product.h: a row's bits depend
// on that row alone, and they outrun Eigen's GEMM on these shapes, bench_gemm): the forward and
// grad_A = G B^H are one kernel, grad_B = A^H G the other; Eigen's GEMM (on row-major maps of the
// tensors' storage) computes grad_B only when G's rows are wider than half a vector and not
// whole half vectors.
// Backward (PyTorch's rule): grad_A = G B^H, grad_B = A^H G (^H = conjugate transpose).
//   matmul(a, b)            = a b
//   matmul_concat(a, b, w)  = [a, b] w = a w_top + b w_bottom (w_top: the first cols(a) rows
//                             of w), without materialising [a, b]: a SAGE layer's [x_i ; a_i] W.
//   grad_a = G w_top^H,  grad_b = G w_bottom^H,  grad_w = [a^H G ; b^H G];
//   matmul_concat({x_1, ..., x_p}, w) the same for 1 to 4 parts.
#include <Eigen/Core>
#include <algorithm>
#include <string>
#include <utility>
#include <vector>

#include "cvgnn/core/ops.h"
#include "cvgnn/core/thread_pool.h"
#include "row_invariant_product.h"

namespace cvgnn::core {

namespace {
template <class T>
using RowMajor = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <class T>
using ConstMap = Eigen::Map<const RowMajor<T>>;
template <class T>
using MutableMap = Eigen::Map<RowMajor<T>>;

template <class T>
ConstMap<T> as_matrix(const Tensor<T>& t) {
  return {t.data(), t.shape()[0], t.shape()[1]};
}
template <class T>
MutableMap<T> as_matrix(Tensor<T>& t) {
  return {t.data(), t.shape()[0], t.shape()[1]};
}
// Rows [begin, begin + count) of a row-major matrix: a contiguous block.
template <class T>
ConstMap<T> rows_of(const Tensor<T>& t, int64_t begin, int64_t count) {
  return {t.data() + begin * t.shape()[1], count, t.shape()[1]};
}
template <class T>
MutableMap<T> rows_of(Tensor<T>& t, int64_t begin, int64_t count) {
  return {t.data() + begin * t.shape()[1], count, t.shape()[1]};
}

// dst += a^H g, dst [k, n], by the row-invariant kernel where it applies. Otherwise by Eigen; for
// a wider than g (k > n: a weight gradient with more inputs than outputs) as
// (g^T conj(a))^T, which Eigen runs faster and which avoids
// a shape-and-alignment case (complex [3200, 64]^H [3200, 32]) where a^H g runs far below
// the GEMM rate.
template <class T>
void add_adjoint_product(MutableMap<T> dst, const ConstMap<T>& a, const ConstMap<T>& g) {
  const int64_t k = a.cols(), n = g.cols();
  if (detail::add_adjoint_row_product(dst.data(), dst.cols(), a.data(), k, k, g.data(), n, n,
                                      a.rows()))
    return;
  if (k > n) {
    Tensor<T> transposed(Shape{n, k});
    as_matrix(transposed).noalias() += g.transpose() * a.conjugate();
    dst += as_matrix(transposed).transpose();
  } else {
    dst.noalias() += a.adjoint() * g;
  }
}

// Large products run as GEMMs on blocks of kGemmRows rows on the library's pool; products of
// fewer than 2 kGemmRows rows stay one GEMM. The blocks depend on the row count only, so the
// bits do not depend on the thread count.
constexpr int64_t kGemmRows = 1024;
int64_t gemm_grain(int64_t rows) {
  return rows < 2 * kGemmRows ? std::max<int64_t>(rows, 1) : kGemmRows;
}
template <class T>
ConstMap<T> block_of(const ConstMap<T>& m, int64_t begin, int64_t count) {
  return {m.data() + begin * m.cols(), count, m.cols()};
}

// The forward: out = sum of the operands' x w on fixed row blocks (the pool's), each block one
// call of the row-invariant kernel (row_invariant_product.h), which writes its rows once.
template <class T>
Tensor<T> row_invariant_blocks(const Shape& shape, std::vector<detail::RowOperand<T>> operands) {
  auto out = Tensor<T>::uninitialized(shape);
  const int64_t rows = shape[0], cols = shape[1];
  int64_t bytes = 0;
  for (const auto& op : operands) bytes += rows * op.w->depth * int64_t(sizeof(T));
  const bool from_memory = bytes > detail::kFromMemoryBytes;
  parallel_for(rows, gemm_grain(rows), [&](int64_t begin, int64_t end) {
    detail::row_invariant_product(out.data(), cols, begin, end, operands.data(),
                                  int(operands.size()), from_memory);
  });
  return out;
}

// grad w = [x_1^H G ; ... ; x_p^H G] added to gw: part q's product goes to gw's rows from
// first[q] on. The sum over rows is split into fixed blocks of rows, each block's products
// computed on their own and the partial products added in block order; every part's product of
// a block runs while that block of G is in cache (a pass over G per part read G from memory p
// times: 25 MB each for a 100k-node layer of 32 complex channels).
template <class T>
void add_adjoint_products_blocked(Tensor<T>& gw, const std::vector<Node<T>*>& parts,
                                  const std::vector<int64_t>& first, const ConstMap<T>& g) {
  const int64_t rows = g.rows(), grain = gemm_grain(rows);
  auto block_products = [&](Tensor<T>& dst, int64_t begin, int64_t count) {
    for (size_t q = 0; q < parts.size(); ++q) {
      const int64_t k = parts[q]->value.dim(1);
      if (k > 0)
        add_adjoint_product<T>(rows_of(dst, first[q], k),
                               block_of(as_matrix(std::as_const(parts[q]->value)), begin, count),
                               block_of(g, begin, count));
    }
  };
  if (rows <= grain) return block_products(gw, 0, rows);
  std::vector<Tensor<T>> partial(size_t(block_count(rows, grain)));
  parallel_for_blocks(rows, grain, [&](int64_t b, int64_t begin, int64_t end) {
    Tensor<T>& part = partial[size_t(b)];
    part = Tensor<T>(gw.shape());
    block_products(part, begin, end - begin);
  });
  for (const Tensor<T>& part : partial) as_matrix(gw) += as_matrix(part);
}

// [x_1, ..., x_p] w from parts already checked (matmul is the product of one part): each
// part's block of w's rows through the forward kernel as one operand, and the same blocks in the
// backward.
template <class T>
Variable<T> concat_product(const std::vector<Variable<T>>& parts, const Variable<T>& w) {
  const Tensor<T>& m = w.value();
  const int64_t n = m.dim(1), rows = parts[0].dim(0);
  std::vector<int64_t> depths, first;  // each part's columns, and its first row of w
  for (int64_t at = 0; const Variable<T>& p : parts) {
    depths.push_back(p.dim(1));
    first.push_back(at);
    at += p.dim(1);
  }
  const std::vector<detail::PaddedWeights<T>> blocks = detail::row_blocks_of(m.data(), n, depths);
  std::vector<detail::RowOperand<T>> operands;
  for (size_t q = 0; q < parts.size(); ++q)
    operands.push_back({parts[q].value().data(), parts[q].dim(1), &blocks[q]});
  Tensor<T> out = row_invariant_blocks<T>(Shape{rows, n}, std::move(operands));
  std::vector<Node<T>*> inputs;
  for (const Variable<T>& p : parts) inputs.push_back(p.node());
  Node<T>* pw = w.node();
  auto backward = [inputs = std::move(inputs), first = std::move(first), pw](Node<T>& self) {
    const auto G = as_matrix(std::as_const(self.grad));
    const Tensor<T>& m = pw->value;
    const int64_t n = m.dim(1);
    Tensor<T> gw = pw->requires_grad ? Tensor<T>(m.shape()) : Tensor<T>();
    for (size_t q = 0; q < inputs.size(); ++q) {
      Node<T>* in = inputs[q];
      const int64_t k = in->value.dim(1);
      // grad x_q = G w_q^H (w_q: the part's block of rows of w), by the forward's kernel.
      if (in->requires_grad) {
        const detail::PaddedWeights<T> adjoint(m.data() + first[q] * n, n, n, k, true);
        in->accumulate_grad(
            row_invariant_blocks<T>(in->value.shape(), {{self.grad.data(), n, &adjoint}}));
      }
    }
    // grad w_q = x_q^H G, every part in one pass over G.
    if (pw->requires_grad) {
      add_adjoint_products_blocked<T>(gw, inputs, first, G);
      pw->accumulate_grad(std::move(gw));
    }
  };
  auto node = std::make_shared<Node<T>>(std::move(out));
  bool any = pw->requires_grad;
  for (const Variable<T>& p : parts) any = any || p.requires_grad();
  if (grad_enabled() && any) {
    node->requires_grad = true;
    for (const Variable<T>& p : parts) node->parents.push_back(p.node_ptr());
    node->parents.push_back(w.node_ptr());
    node->backward_fn = std::move(backward);
  }
  return Variable<T>(std::move(node));
}
}  // namespace

template <class T>
Variable<T> matmul(const Variable<T>& a, const Variable<T>& b) {
  const Tensor<T>&x = a.value(), &y = b.value();
  if (x.rank() != 2 || y.rank() != 2 || x.shape()[1] != y.shape()[0])
    throw Error("matmul: shapes " + x.shape().to_string() + " and " + y.shape().to_string() +
                " are not [m, k] and [k, n]");
  return concat_product<T>({a}, b);  // a product of one part
}

template <class T>
Variable<T> matmul_concat(const Variable<T>& a, const Variable<T>& b, const Variable<T>& w) {
  const Tensor<T>&x = a.value(), &y = b.value(), &m = w.value();
  if (x.rank() != 2 || y.rank() != 2 || m.rank() != 2 || x.dim(0) != y.dim(0) ||
      x.dim(1) + y.dim(1) != m.dim(0))
    throw Error("matmul_concat: shapes " + x.shape().to_string() + ", " + y.shape().to_string() +
                " and " + m.shape().to_string() + " are not [m, k1], [m, k2] and [k1 + k2, n]");
  return concat_product<T>({a, b}, w);
}

template <class T>
Variable<T> matmul_concat(const std::vector<Variable<T>>& parts, const Variable<T>& w) {
  const Tensor<T>& m = w.value();
  std::string shapes;
  bool ok = !parts.empty() && int(parts.size()) <= detail::kMaxOperands && m.rank() == 2;
  int64_t depth = 0;
  for (const Variable<T>& p : parts) {
    shapes += p.shape().to_string() + ", ";
    ok = ok && p.value().rank() == 2 && p.dim(0) == parts[0].dim(0);
    if (p.value().rank() == 2) depth += p.dim(1);
  }
  if (!ok || depth != m.dim(0))
    throw Error("matmul_concat: parts " + shapes + "and w " + m.shape().to_string() +
                " are not 1 to " + std::to_string(detail::kMaxOperands) +
                " parts [m, k_q] and w [sum of k_q, n]");
  return concat_product<T>(parts, w);
}

#define CVGNN_INSTANTIATE(T)                                                                      \
  template Variable<T> matmul(const Variable<T>&, const Variable<T>&);                            \
  template Variable<T> matmul_concat(const Variable<T>&, const Variable<T>&, const Variable<T>&); \
  template Variable<T> matmul_concat(const std::vector<Variable<T>>&, const Variable<T>&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(cfloat)
CVGNN_INSTANTIATE(cdouble)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::core
