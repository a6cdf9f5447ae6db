#include "cvgnn/nn/optim/optimizer.h"

#include <cmath>

namespace cvgnn::nn {

namespace {

// Calls f(slot, value, grad, n) with the real components of each parameter's value and
// gradient (grad is null when the parameter has none). std::complex<R> is layout-compatible
// with R[2] (the standard guarantees it), so a complex tensor is 2n reals.
template <class R, class F>
void for_each_real_view(const std::vector<Parameter<R>>& parameters, F f) {
  for (std::size_t slot = 0; slot < parameters.size(); ++slot)
    std::visit(
        [&](auto p) {  // a copy of the handle shares the node, so writes reach the parameter
          using T = typename std::decay_t<decltype(p.value())>::value_type;
          constexpr int parts = core::is_complex_v<T> ? 2 : 1;
          R* value = reinterpret_cast<R*>(p.mutable_value().data());
          const R* grad = p.has_grad() ? reinterpret_cast<const R*>(p.grad().data()) : nullptr;
          f(slot, value, grad, p.numel() * parts);
        },
        parameters[slot]);
}

}  // namespace

template <class R>
int64_t real_size(const std::vector<Parameter<R>>& parameters) {
  int64_t n = 0;
  for_each_real_view(parameters, [&](std::size_t, R*, const R*, int64_t k) { n += k; });
  return n;
}

template <class R>
void gather_values(const std::vector<Parameter<R>>& parameters, double* out) {
  for_each_real_view(parameters, [&](std::size_t, R* v, const R*, int64_t k) {
    for (int64_t i = 0; i < k; ++i) *out++ = v[i];
  });
}

template <class R>
void scatter_values(const std::vector<Parameter<R>>& parameters, const double* in) {
  for_each_real_view(parameters, [&](std::size_t, R* v, const R*, int64_t k) {
    for (int64_t i = 0; i < k; ++i) v[i] = static_cast<R>(*in++);
  });
}

template <class R>
void gather_grads(const std::vector<Parameter<R>>& parameters, double* out) {
  for_each_real_view(parameters, [&](std::size_t, R*, const R* g, int64_t k) {
    for (int64_t i = 0; i < k; ++i) *out++ = g ? g[i] : 0.0;
  });
}

// ---- Optimizer -----------------------------------------------------------------------------

namespace {

void require_learning_rate(double lr) {
  if (!(lr > 0) || !std::isfinite(lr))
    throw core::Error("optimizer: learning rate must be positive and finite, got " +
                      std::to_string(lr));
}

// torch.optim's checks: a hyperparameter outside [lo, hi) (or NaN) is refused by name.
void require_hyperparameter(const char* optimizer, const char* name, double value, double lo,
                            double hi, bool hi_included = true) {
  const bool ok = value >= lo && (hi_included ? value <= hi : value < hi) && std::isfinite(value);
  if (!ok)
    throw core::Error(std::string(optimizer) + ": " + name + " must be in [" + std::to_string(lo) +
                      ", " + std::to_string(hi) + (hi_included ? "]" : ")") + ", got " +
                      std::to_string(value));
}

}  // namespace

template <class R>
Optimizer<R>::Optimizer(std::vector<Parameter<R>> parameters, double learning_rate)
    : parameters_(std::move(parameters)), learning_rate_(learning_rate) {
  require_learning_rate(learning_rate);
}

template <class R>
void Optimizer<R>::set_learning_rate(double lr) {
  require_learning_rate(lr);
  learning_rate_ = lr;
}

template <class R>
void Optimizer<R>::step() {
  ++steps_;
  const double lr = schedule_ ? schedule_(steps_, learning_rate_) : learning_rate_;
  for_each_real_view(parameters_, [&](std::size_t slot, R* v, const R* g, int64_t n) {
    if (g) update(slot, v, g, n, lr);
  });
}

template <class R>
void Optimizer<R>::zero_grad() {
  for (auto& p : parameters_) std::visit([](auto& v) { v.zero_grad(); }, p);
}

// ---- Adam ----------------------------------------------------------------------------------

template <class R>
Adam<R>::Adam(std::vector<Parameter<R>> parameters, AdamOptions<R> options)
    : Optimizer<R>(std::move(parameters), options.learning_rate), options_(options) {
  require_hyperparameter("Adam", "beta1", options.beta1, 0.0, 1.0, false);
  require_hyperparameter("Adam", "beta2", options.beta2, 0.0, 1.0, false);
  require_hyperparameter("Adam", "eps", options.eps, 0.0, 1.0);
  require_hyperparameter("Adam", "weight_decay", options.weight_decay, 0.0, 1e6);
  for_each_real_view(this->parameters(), [&](std::size_t, R*, const R*, int64_t n) {
    m_.emplace_back(n, R(0));
    v_.emplace_back(n, R(0));
  });
}

template <class R>
void Adam<R>::update(std::size_t slot, R* value, const R* grad, int64_t n, double lr) {
  // torch.optim.Adam: m <- b1 m + (1 - b1) g, v <- b2 v + (1 - b2) g^2,
  // p <- p - lr * (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps).
  const double b1 = options_.beta1, b2 = options_.beta2, wd = options_.weight_decay;
  const double c1 = 1.0 - std::pow(b1, double(this->steps_));
  const double c2 = 1.0 - std::pow(b2, double(this->steps_));
  const double step_size = lr / c1, root_c2 = std::sqrt(c2);
  R* m = m_[slot].data();
  R* v = v_[slot].data();
  for (int64_t i = 0; i < n; ++i) {
    const double g = double(grad[i]) + wd * double(value[i]);
    m[i] = static_cast<R>(b1 * m[i] + (1 - b1) * g);
    v[i] = static_cast<R>(b2 * v[i] + (1 - b2) * g * g);
    const double denom = std::sqrt(double(v[i])) / root_c2 + options_.eps;
    value[i] = static_cast<R>(value[i] - step_size * m[i] / denom);
  }
}

template <class R>
std::vector<std::vector<R>> Adam<R>::state() const {
  std::vector<std::vector<R>> s = m_;
  s.insert(s.end(), v_.begin(), v_.end());
  return s;
}

template <class R>
void Adam<R>::load_state(const std::vector<std::vector<R>>& state, int64_t steps) {
  if (state.size() != 2 * m_.size())
    throw core::Error("Adam::load_state: expected " + std::to_string(2 * m_.size()) +
                      " buffers, got " + std::to_string(state.size()));
  for (std::size_t k = 0; k < m_.size(); ++k)
    if (state[k].size() != m_[k].size() || state[m_.size() + k].size() != v_[k].size())
      throw core::Error("Adam::load_state: buffer " + std::to_string(k) + " has the wrong size");
  std::copy(state.begin(), state.begin() + m_.size(), m_.begin());
  std::copy(state.begin() + m_.size(), state.end(), v_.begin());
  this->steps_ = steps;
}

// ---- SGD -----------------------------------------------------------------------------------

template <class R>
SGD<R>::SGD(std::vector<Parameter<R>> parameters, double learning_rate, double momentum,
            double weight_decay)
    : Optimizer<R>(std::move(parameters), learning_rate),
      momentum_(momentum),
      weight_decay_(weight_decay) {
  require_hyperparameter("SGD", "momentum", momentum, 0.0, 1e6);
  require_hyperparameter("SGD", "weight_decay", weight_decay, 0.0, 1e6);
  for_each_real_view(this->parameters(),
                     [&](std::size_t, R*, const R*, int64_t n) { buffers_.emplace_back(n, R(0)); });
}

template <class R>
void SGD<R>::update(std::size_t slot, R* value, const R* grad, int64_t n, double lr) {
  // torch.optim.SGD (dampening 0): buf <- momentum buf + g (buf = g on the first step).
  R* buf = buffers_[slot].data();
  for (int64_t i = 0; i < n; ++i) {
    double g = double(grad[i]) + weight_decay_ * double(value[i]);
    if (momentum_ > 0) {
      buf[i] = static_cast<R>(this->steps_ == 1 ? g : momentum_ * buf[i] + g);
      g = buf[i];
    }
    value[i] = static_cast<R>(value[i] - lr * g);
  }
}

template <class R>
void SGD<R>::load_state(const std::vector<std::vector<R>>& state, int64_t steps) {
  if (state.size() != buffers_.size())
    throw core::Error("SGD::load_state: expected " + std::to_string(buffers_.size()) + " buffers");
  for (std::size_t k = 0; k < state.size(); ++k)
    if (state[k].size() != buffers_[k].size())
      throw core::Error("SGD::load_state: buffer " + std::to_string(k) + " has the wrong size");
  buffers_ = state;
  this->steps_ = steps;
}

#define CVGNN_INSTANTIATE(R)                                                     \
  template class Optimizer<R>;                                                   \
  template class Adam<R>;                                                        \
  template class SGD<R>;                                                         \
  template int64_t real_size(const std::vector<Parameter<R>>&);                  \
  template void gather_values(const std::vector<Parameter<R>>&, double*);        \
  template void scatter_values(const std::vector<Parameter<R>>&, const double*); \
  template void gather_grads(const std::vector<Parameter<R>>&, double*);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::nn
