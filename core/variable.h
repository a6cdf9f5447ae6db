// Reverse-mode autodiff: Variable<T> is a handle to a Node<T> in the computation graph.
//
// A node holds its value, its gradient (once one arrives), the nodes it was computed from
// (`parents`) and a backward closure that turns the node's gradient into contributions to its
// parents' gradients. Ops (ops.h) are free functions that compute a value and call make_result
// with the backward closure. backward() orders the graph with an iterative depth-first search,
// runs the closures from the output back to the leaves, and frees the graph.
//
// Complex gradients follow PyTorch: for a real loss L of z = x + i y, grad(z) = dL/dx + i dL/dy.
#pragma once

#include <functional>
#include <memory>
#include <vector>

#include "cvgnn/core/tensor.h"

namespace cvgnn::core {

// The type-erased part of a node: what the topological sort and graph freeing need.
class NodeBase {
 public:
  virtual ~NodeBase();  // iterative: destroying a 10^6-node chain must not recurse

  std::vector<std::shared_ptr<NodeBase>> parents;
  bool requires_grad = false;
  bool retains_grad = false;    // keep this non-leaf's gradient after backward
  bool graph_released = false;  // its closure was freed by a backward pass
  uint64_t visit_mark = 0;      // scratch for the topological sort

  bool is_leaf() const { return !has_backward(); }
  virtual bool has_backward() const = 0;
  virtual bool has_grad() const = 0;
  virtual void apply_backward() = 0;  // push this node's gradient to its parents
  virtual void release_graph() = 0;   // drop the closure and the parents
  virtual void release_grad() = 0;
};

template <class T>
class Node final : public NodeBase {
 public:
  using BackwardFn = std::function<void(Node<T>& self)>;

  explicit Node(Tensor<T> v) : value(std::move(v)) {}

  Tensor<T> value;
  Tensor<T> grad;
  bool grad_defined = false;
  BackwardFn backward_fn;

  // Shares the gradient's buffer with a view outside the engine (a NumPy array): from then on
  // the node never frees or moves that buffer while it lives. Forgetting the gradient
  // (release_grad, zero_grad) only marks it undefined, and the next gradient is written into the
  // same buffer, so a live view reads the current gradient or the last one, never freed memory.
  void pin_grad();
  bool grad_pinned() const { return grad_pinned_; }

  // Adds g (same shape as value) into this node's gradient.
  void accumulate_grad(Tensor<T>&& g);
  void accumulate_grad(const Tensor<T>& g);
  // Adds g [rows, w] into columns [begin, begin + w) of this node's [rows, cols] gradient: in
  // place when it has one, else into a new one that is zero outside those columns. Slices of
  // one tensor (slice_columns' backward) then fill its gradient without a full-size temporary
  // and a full-size add each.
  void accumulate_grad_columns(int64_t begin, const Tensor<T>& g);

  bool has_backward() const override { return static_cast<bool>(backward_fn); }
  bool has_grad() const override { return grad_defined; }
  void apply_backward() override { backward_fn(*this); }
  void release_graph() override {
    if (backward_fn) graph_released = true;
    backward_fn = nullptr;
    parents.clear();
  }
  void release_grad() override {
    if (!grad_pinned_) grad = Tensor<T>();
    grad_defined = false;
  }

 private:
  // The buffer a first gradient is written into (every element is overwritten): the pinned
  // buffer when it fits value's shape, else a new one (a pinned buffer that no longer fits is
  // kept in retired_grads_ until the node dies).
  Tensor<T>& grad_to_overwrite();

  bool grad_pinned_ = false;
  std::vector<Tensor<T>> retired_grads_;
};

template <class T>
class Variable {
 public:
  Variable() = default;  // undefined handle
  explicit Variable(Tensor<T> value, bool requires_grad = false);
  explicit Variable(std::shared_ptr<Node<T>> node) : node_(std::move(node)) {}

  bool defined() const { return static_cast<bool>(node_); }
  const Tensor<T>& value() const { return checked()->value; }
  // In-place access for optimizers and initialisers. Changing a value that a graph built
  // before the change still needs for backward gives that backward the new value.
  Tensor<T>& mutable_value() { return checked()->value; }
  const Shape& shape() const { return value().shape(); }
  int64_t numel() const { return value().numel(); }
  int64_t dim(int axis) const { return value().dim(axis); }

  bool requires_grad() const { return checked()->requires_grad; }
  // Only leaves may change this flag.
  Variable& set_requires_grad(bool flag);
  // Keep the gradient of this non-leaf after backward (leaves always keep theirs).
  Variable& retain_grad();

  bool has_grad() const { return checked()->grad_defined; }
  // The accumulated gradient; throws if none has arrived.
  const Tensor<T>& grad() const;
  void zero_grad();  // forget the gradient (the next backward starts from zero)

  // Backward from a real one-element output with seed 1.
  void backward(bool retain_graph = false);
  // Backward with an explicit seed of the output's shape (required for complex or non-scalar
  // outputs; the seed is dL/dRe + i dL/dIm of whatever real function is being differentiated).
  void backward(const Tensor<T>& seed, bool retain_graph = false);

  // A new leaf with a copy of the value and no history.
  Variable detach() const;

  Node<T>* node() const { return node_.get(); }
  const std::shared_ptr<Node<T>>& node_ptr() const { return node_; }

 private:
  Node<T>* checked() const;
  std::shared_ptr<Node<T>> node_;
};

// ---- grad mode -----------------------------------------------------------------------------

// Whether ops record the graph (per thread; on by default).
bool grad_enabled();

// RAII guard that turns graph recording off (inference), restoring the previous mode.
class NoGradGuard {
 public:
  NoGradGuard();
  ~NoGradGuard();
  NoGradGuard(const NoGradGuard&) = delete;
  NoGradGuard& operator=(const NoGradGuard&) = delete;

 private:
  bool previous_;
};

// ---- building ops --------------------------------------------------------------------------

// Runs backward from `root` (whose gradient is already seeded): topological order, closures,
// then frees the graph unless retain_graph. Used by Variable::backward.
void run_backward(NodeBase* root, bool retain_graph);

namespace detail {
inline bool any_requires_grad() {
  return false;
}
template <class V, class... Vs>
bool any_requires_grad(const V& v, const Vs&... vs) {
  return v.requires_grad() || any_requires_grad(vs...);
}
}  // namespace detail

// Wraps an op's result. If grad mode is on and any input requires grad, the result records the
// inputs as parents and `backward` as its closure; the closure receives the result node (its
// `grad` is dL/d(result)) and calls accumulate_grad on the inputs that require grad. Closures
// should capture input nodes as raw pointers (Variable::node()): the parents list owns them.
template <class T, class... Inputs>
Variable<T> make_result(Tensor<T> value, typename Node<T>::BackwardFn backward,
                        const Inputs&... inputs) {
  auto node = std::make_shared<Node<T>>(std::move(value));
  if (grad_enabled() && detail::any_requires_grad(inputs...)) {
    node->requires_grad = true;
    node->parents.reserve(sizeof...(inputs));
    (node->parents.push_back(inputs.node_ptr()), ...);
    node->backward_fn = std::move(backward);
  }
  return Variable<T>(std::move(node));
}

// Accumulates g into `input` if it takes part in differentiation.
template <class T>
inline void send_grad(Node<T>* input, Tensor<T>&& g) {
  if (input->requires_grad) input->accumulate_grad(std::move(g));
}

extern template class Node<float>;
extern template class Node<double>;
extern template class Node<cfloat>;
extern template class Node<cdouble>;
extern template class Variable<float>;
extern template class Variable<double>;
extern template class Variable<cfloat>;
extern template class Variable<cdouble>;

}  // namespace cvgnn::core
