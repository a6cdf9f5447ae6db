// Reshape, transpose, slicing, concatenation and row gather / scatter-add.
// Their backward rules move gradients back to where the values came from; index_select and
// index_add are each other's adjoints, which is what graph/'s message passing builds on.
#include <algorithm>
#include <vector>

#include "cvgnn/core/ops.h"
#include "cvgnn/core/thread_pool.h"

namespace cvgnn::core {

namespace {

// Elements per row along the first axis (1 for a rank-1 tensor).
int64_t row_size(const Shape& s) {
  int64_t n = 1;
  for (int i = 1; i < s.rank(); ++i) n *= s[i];
  return n;
}

void check_indices(const Index& index, int64_t rows, const char* op, const Shape& shape) {
  const int64_t* idx = index.data();
  for (int64_t k = 0, n = index.size(); k < n; ++k)
    if (idx[k] < 0 || idx[k] >= rows)
      throw Error(std::string(op) + ": index " + std::to_string(idx[k]) + " at position " +
                  std::to_string(k) + " out of range for " + std::to_string(rows) +
                  " rows (shape " + shape.to_string() + ")");
}

// dst[index[k]] += src[k] for rows of length `row`, serially: each element summed over k in
// order. (Two ways of splitting it run slower on two threads than this loop does on one:
// grouping the sources by destination, which makes their reads random, and splitting the
// columns between threads, which halves the work per source row.)
template <class T>
void scatter_add_rows(T* dst, const T* src, const Index& index, int64_t row) {
  const int64_t* idx = index.data();
  for (int64_t k = 0, n = index.size(); k < n; ++k) {
    T* d = dst + idx[k] * row;
    const T* s = src + k * row;
    for (int64_t c = 0; c < row; ++c) d[c] += s[c];
  }
}

// dst[k] = src[index[k]] for rows of length `row`, in blocks of rows on the pool.
template <class T>
void gather_rows(T* dst, const T* src, const Index& index, int64_t row) {
  const int64_t* idx = index.data();
  parallel_for(index.size(), std::max<int64_t>(1, kElementsPerBlock / std::max<int64_t>(row, 1)),
               [&](int64_t begin, int64_t end) {
                 for (int64_t k = begin; k < end; ++k)
                   std::copy(src + idx[k] * row, src + (idx[k] + 1) * row, dst + k * row);
               });
}

}  // namespace

template <class T>
Variable<T> reshape(const Variable<T>& a, const Shape& shape) {
  Node<T>* pa = a.node();
  return make_result<T>(
      a.value().reshape(shape),
      [pa](Node<T>& self) { send_grad(pa, self.grad.reshape(pa->value.shape())); }, a);
}

template <class T>
Variable<T> transpose(const Variable<T>& a) {
  Node<T>* pa = a.node();
  return make_result<T>(
      a.value().transpose(), [pa](Node<T>& self) { send_grad(pa, self.grad.transpose()); }, a);
}

template <class T>
Variable<T> slice(const Variable<T>& a, int64_t begin, int64_t end) {
  Node<T>* pa = a.node();
  return make_result<T>(
      a.value().slice(begin, end),
      [pa, begin](Node<T>& self) {
        Tensor<T> g(pa->value.shape());
        const int64_t row = row_size(g.shape());
        std::copy(self.grad.data(), self.grad.data() + self.grad.numel(), g.data() + begin * row);
        send_grad(pa, std::move(g));
      },
      a);
}

template <class T>
Variable<T> slice_columns(const Variable<T>& a, int64_t begin, int64_t end) {
  const Tensor<T>& x = a.value();
  if (x.rank() != 2) throw Error("slice_columns: needs a 2-D tensor, got " + x.shape().to_string());
  const int64_t rows = x.dim(0), cols = x.dim(1), width = end - begin;
  if (begin < 0 || end < begin || end > cols)
    throw Error("slice_columns: columns [" + std::to_string(begin) + ", " + std::to_string(end) +
                ") out of range for shape " + x.shape().to_string());
  auto out = Tensor<T>::uninitialized(Shape{rows, width});
  const T* xs = x.data();
  T* os = out.data();
  // Row blocks of about kElementsPerBlock elements on the library's pool (disjoint rows).
  const int64_t grain = std::max<int64_t>(1, kElementsPerBlock / std::max<int64_t>(cols, 1));
  // Narrow rows (GAT's per-head logit columns) element by element: a copy call per row of a few
  // numbers cost more than the copy.
  const bool narrow = cols * int64_t(sizeof(T)) <= 256;
  parallel_for(rows, grain, [&](int64_t first, int64_t last) {
    if (narrow) {
      for (int64_t i = first; i < last; ++i)
        for (int64_t c = 0; c < width; ++c) os[i * width + c] = xs[i * cols + begin + c];
    } else {
      for (int64_t i = first; i < last; ++i)
        std::copy_n(xs + i * cols + begin, width, os + i * width);
    }
  });
  Node<T>* pa = a.node();
  return make_result<T>(
      std::move(out),
      [pa, begin](Node<T>& self) {
        if (pa->requires_grad) pa->accumulate_grad_columns(begin, self.grad);
      },
      a);
}

template <class T>
Variable<T> concat(const std::vector<Variable<T>>& parts, int axis) {
  std::vector<Tensor<T>> values;
  values.reserve(parts.size());
  for (const auto& p : parts) values.push_back(p.value());
  Tensor<T> out = Tensor<T>::concat(values, axis);
  const int ax = out.shape().normalize_axis(axis, "concat");
  auto node = std::make_shared<Node<T>>(std::move(out));
  bool any = false;
  for (const auto& p : parts) any = any || p.requires_grad();
  if (grad_enabled() && any) {
    node->requires_grad = true;
    std::vector<Node<T>*> inputs;
    for (const auto& p : parts) {
      node->parents.push_back(p.node_ptr());
      inputs.push_back(p.node());
    }
    node->backward_fn = [inputs = std::move(inputs), ax](Node<T>& self) {
      const Shape& s = self.grad.shape();
      int64_t outer = 1, inner = 1;
      for (int i = 0; i < ax; ++i) outer *= s[i];
      for (int i = ax + 1; i < s.rank(); ++i) inner *= s[i];
      const int64_t total = s[ax] * inner;
      int64_t offset = 0;
      for (Node<T>* in : inputs) {
        const int64_t chunk = in->value.shape()[ax] * inner;
        if (in->requires_grad) {
          Tensor<T> g(in->value.shape());
          for (int64_t o = 0; o < outer; ++o)
            std::copy(self.grad.data() + o * total + offset,
                      self.grad.data() + o * total + offset + chunk, g.data() + o * chunk);
          in->accumulate_grad(std::move(g));
        }
        offset += chunk;
      }
    };
  }
  return Variable<T>(std::move(node));
}

template <class T>
Variable<T> index_select(const Variable<T>& a, const Index& index) {
  const Tensor<T>& x = a.value();
  if (x.rank() < 1) throw Error("index_select: cannot gather rows of a rank-0 tensor");
  check_indices(index, x.shape()[0], "index_select", x.shape());
  const int64_t row = row_size(x.shape());
  Tensor<T> out(x.shape().with_dim(0, index.size()));
  gather_rows(out.data(), x.data(), index, row);
  Node<T>* pa = a.node();
  return make_result<T>(
      std::move(out),
      [pa, index, row](Node<T>& self) {
        // adjoint of a gather is a scatter-add
        Tensor<T> g(pa->value.shape());
        scatter_add_rows(g.data(), self.grad.data(), index, row);
        send_grad(pa, std::move(g));
      },
      a);
}

template <class T>
Variable<T> index_add(const Variable<T>& dst, const Index& index, const Variable<T>& src) {
  const Tensor<T>&d = dst.value(), &s = src.value();
  if (d.rank() < 1 || s.rank() != d.rank() || s.shape()[0] != index.size() ||
      row_size(s.shape()) != row_size(d.shape()) ||
      s.shape().without_dim(0) != d.shape().without_dim(0))
    throw Error("index_add: source of shape " + s.shape().to_string() + " with " +
                std::to_string(index.size()) + " indices does not fit destination of shape " +
                d.shape().to_string());
  check_indices(index, d.shape()[0], "index_add", d.shape());
  const int64_t row = row_size(d.shape());
  Tensor<T> out = d;
  scatter_add_rows(out.data(), s.data(), index, row);
  Node<T>*pd = dst.node(), *ps = src.node();
  return make_result<T>(
      std::move(out),
      [pd, ps, index, row](Node<T>& self) {
        if (pd->requires_grad) pd->accumulate_grad(self.grad);
        if (ps->requires_grad) {
          // adjoint of a scatter-add is a gather
          Tensor<T> g(ps->value.shape());
          gather_rows(g.data(), self.grad.data(), index, row);
          ps->accumulate_grad(std::move(g));
        }
      },
      dst, src);
}

#define CVGNN_INSTANTIATE(T)                                                \
  template Variable<T> reshape(const Variable<T>&, const Shape&);           \
  template Variable<T> transpose(const Variable<T>&);                       \
  template Variable<T> slice(const Variable<T>&, int64_t, int64_t);         \
  template Variable<T> slice_columns(const Variable<T>&, int64_t, int64_t); \
  template Variable<T> concat(const std::vector<Variable<T>>&, int);        \
  template Variable<T> index_select(const Variable<T>&, const Index&);      \
  template Variable<T> index_add(const Variable<T>&, const Index&, const Variable<T>&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(cfloat)
CVGNN_INSTANTIATE(cdouble)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::core
