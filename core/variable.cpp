#include "cvgnn/core/variable.h"

#include <algorithm>
#include <atomic>
#include <utility>

#include "cvgnn/core/thread_pool.h"

namespace cvgnn::core {

NodeBase::~NodeBase() {
  // Release the chain of parents without recursion: a parent whose last owner is this node is
  // emptied onto a local stack before it is destroyed.
  std::vector<std::shared_ptr<NodeBase>> stack = std::move(parents);
  while (!stack.empty()) {
    std::shared_ptr<NodeBase> p = std::move(stack.back());
    stack.pop_back();
    if (p.use_count() == 1) {
      for (auto& q : p->parents) stack.push_back(std::move(q));
      p->parents.clear();
      p->release_graph();  // its closure may hold nothing heavy, but free it now
    }
  }
}

template <class T>
void Node<T>::pin_grad() {
  grad_pinned_ = true;
}

template <class T>
Tensor<T>& Node<T>::grad_to_overwrite() {
  if (!grad_pinned_ || grad.shape() != value.shape()) {
    if (grad_pinned_ && grad.numel() > 0) retired_grads_.push_back(std::move(grad));
    grad = Tensor<T>::uninitialized(value.shape());
  }
  grad_defined = true;
  return grad;
}

template <class T>
void Node<T>::accumulate_grad(Tensor<T>&& g) {
  if (g.shape() != value.shape())
    throw Error("backward: gradient of shape " + g.shape().to_string() +
                " does not match value of shape " + value.shape().to_string());
  if (!grad_defined && !grad_pinned_) {
    grad = std::move(g);
    grad_defined = true;
    return;
  }
  if (!grad_defined) return accumulate_grad(static_cast<const Tensor<T>&>(g));  // into the pin
  T* dst = grad.data();
  const T* src = g.data();
  parallel_elementwise(grad.numel(), [&](int64_t i) { dst[i] += src[i]; });
}

template <class T>
void Node<T>::accumulate_grad(const Tensor<T>& g) {
  if (g.shape() != value.shape()) return accumulate_grad(Tensor<T>(g));  // throws the mismatch
  const bool first = !grad_defined;
  if (first) grad_to_overwrite();  // copied on the pool (Tensor's copy is one memcpy here)
  T* dst = grad.data();
  const T* src = g.data();
  if (first)
    parallel_elementwise(grad.numel(), [&](int64_t i) { dst[i] = src[i]; });
  else
    parallel_elementwise(grad.numel(), [&](int64_t i) { dst[i] += src[i]; });
}

template <class T>
void Node<T>::accumulate_grad_columns(int64_t begin, const Tensor<T>& g) {
  const int64_t width = g.rank() == 2 ? g.dim(1) : -1;
  if (value.rank() != 2 || width < 0 || g.dim(0) != value.dim(0) || begin < 0 ||
      begin + width > value.dim(1))
    throw Error("backward: gradient of shape " + g.shape().to_string() + " at column " +
                std::to_string(begin) + " does not fit value of shape " +
                value.shape().to_string());
  const int64_t rows = value.dim(0), cols = value.dim(1);
  const bool first = !grad_defined;
  if (first) grad_to_overwrite();
  T* dst = grad.data();
  const T* src = g.data();
  const int64_t grain = std::max<int64_t>(1, kElementsPerBlock / std::max<int64_t>(cols, 1));
  // Narrow rows (a narrowing layer's [self | neighbour] columns) element by element: fill and
  // copy calls of a few elements a row cost more than the copy.
  const bool narrow = cols * int64_t(sizeof(T)) <= 256;
  parallel_for(rows, grain, [&](int64_t first_row, int64_t last_row) {
    for (int64_t i = first_row; i < last_row; ++i) {
      T* row = dst + i * cols + begin;
      const T* in = src + i * width;
      if (first && narrow) {
        for (int64_t c = 0; c < cols; ++c) {
          const bool inside = c >= begin && c < begin + width;
          dst[i * cols + c] = inside ? in[inside ? c - begin : 0] : T(0);
        }
      } else if (first) {
        std::fill(dst + i * cols, row, T(0));
        std::copy_n(in, width, row);
        std::fill(row + width, dst + (i + 1) * cols, T(0));
      } else {
        for (int64_t c = 0; c < width; ++c) row[c] += in[c];
      }
    }
  });
}

// ---- Variable ------------------------------------------------------------------------------

template <class T>
Variable<T>::Variable(Tensor<T> value, bool requires_grad)
    : node_(std::make_shared<Node<T>>(std::move(value))) {
  node_->requires_grad = requires_grad;
}

template <class T>
Node<T>* Variable<T>::checked() const {
  if (!node_) throw Error("Variable: use of an undefined variable");
  return node_.get();
}

template <class T>
Variable<T>& Variable<T>::set_requires_grad(bool flag) {
  if (!checked()->is_leaf())
    throw Error("set_requires_grad: only leaf variables (not results of ops) can change it");
  node_->requires_grad = flag;
  return *this;
}

template <class T>
Variable<T>& Variable<T>::retain_grad() {
  checked()->retains_grad = true;
  return *this;
}

template <class T>
const Tensor<T>& Variable<T>::grad() const {
  if (!checked()->grad_defined)
    throw Error("grad: no gradient has been computed for this variable of shape " +
                node_->value.shape().to_string() +
                (node_->requires_grad ? "" : " (it does not require grad)"));
  return node_->grad;
}

template <class T>
void Variable<T>::zero_grad() {
  checked()->release_grad();
}

template <class T>
void Variable<T>::backward(bool retain_graph) {
  const Tensor<T>& v = value();
  if constexpr (is_complex_v<T>) {
    throw Error("backward: output of dtype " + std::string(dtype_name<T>()) +
                " is complex; backward without a seed needs a real scalar (pass a seed)");
  } else {
    if (v.numel() != 1)
      throw Error("backward: output of shape " + v.shape().to_string() +
                  " is not a scalar; pass a seed of the same shape");
    backward(Tensor<T>(v.shape(), T(1)), retain_graph);
  }
}

template <class T>
void Variable<T>::backward(const Tensor<T>& seed, bool retain_graph) {
  Node<T>* root = checked();
  if (seed.shape() != root->value.shape())
    throw Error("backward: seed of shape " + seed.shape().to_string() +
                " does not match output of shape " + root->value.shape().to_string());
  if (!root->requires_grad)
    throw Error(
        "backward: output does not require grad (no input requires grad, or it was "
        "computed under NoGradGuard)");
  if (root->graph_released)
    throw Error(
        "backward: the graph was already freed by an earlier backward; pass "
        "retain_graph = true to the first backward to run it twice");
  root->accumulate_grad(seed);
  run_backward(root, retain_graph);
}

template <class T>
Variable<T> Variable<T>::detach() const {
  return Variable<T>(value(), false);
}

// ---- grad mode and the backward pass -------------------------------------------------------

namespace {
thread_local bool g_grad_enabled = true;
std::atomic<uint64_t> g_visit_epoch{0};
}  // namespace

bool grad_enabled() {
  return g_grad_enabled;
}
NoGradGuard::NoGradGuard() : previous_(g_grad_enabled) {
  g_grad_enabled = false;
}
NoGradGuard::~NoGradGuard() {
  g_grad_enabled = previous_;
}

void run_backward(NodeBase* root, bool retain_graph) {
  // Iterative post-order DFS over nodes that require grad: `order` ends with the root, and
  // every node comes after all of its parents.
  const uint64_t mark = ++g_visit_epoch;
  std::vector<NodeBase*> order;
  // Owns every visited node until the pass ends, so releasing a node's parents mid-pass
  // cannot destroy a node still waiting in `order`.
  std::vector<std::shared_ptr<NodeBase>> keep_alive;
  std::vector<std::pair<NodeBase*, std::size_t>> stack;
  root->visit_mark = mark;
  stack.emplace_back(root, 0);
  while (!stack.empty()) {
    auto& [node, next] = stack.back();
    if (node->graph_released)
      throw Error(
          "backward: the graph was already freed by an earlier backward; pass "
          "retain_graph = true to the first backward to run it twice");
    if (next < node->parents.size()) {
      const std::shared_ptr<NodeBase>& parent = node->parents[next++];
      NodeBase* p = parent.get();
      if (p->requires_grad && p->visit_mark != mark) {
        p->visit_mark = mark;
        keep_alive.push_back(parent);
        stack.emplace_back(p, 0);
      }
    } else {
      order.push_back(node);
      stack.pop_back();
    }
  }
  // Walk from the root towards the leaves. A non-leaf's gradient is complete once every
  // consumer (all later in `order`) has run.
  for (auto it = order.rbegin(); it != order.rend(); ++it) {
    NodeBase* node = *it;
    if (node->is_leaf()) continue;
    if (node->has_grad()) node->apply_backward();
    if (!node->retains_grad) node->release_grad();
    if (!retain_graph) node->release_graph();
  }
}

template class Node<float>;
template class Node<double>;
template class Node<cfloat>;
template class Node<cdouble>;
template class Variable<float>;
template class Variable<double>;
template class Variable<cfloat>;
template class Variable<cdouble>;

}  // namespace cvgnn::core
