// First-order optimizers with PyTorch's semantics. A complex parameter is optimised as its two
// real components (what torch.optim does through view_as_real), which is right because the
// engine's complex gradient is dL/dRe + i dL/dIm.
#pragma once

#include <functional>
#include <vector>

#include "cvgnn/nn/framework/module.h"

namespace cvgnn::nn {

template <class R>
class Optimizer {
 public:
  explicit Optimizer(std::vector<Parameter<R>> parameters, double learning_rate);
  virtual ~Optimizer() = default;

  // One update from the parameters' current gradients (a parameter without one is skipped).
  void step();
  void zero_grad();

  double learning_rate() const { return learning_rate_; }
  void set_learning_rate(double lr);  // positive and finite, else core::Error
  // Called before every step with the step number (from 1) and the base learning rate; its
  // result is the rate for that step.
  void set_schedule(std::function<double(int64_t step, double base_lr)> schedule) {
    schedule_ = std::move(schedule);
  }
  int64_t steps_taken() const { return steps_; }
  const std::vector<Parameter<R>>& parameters() const { return parameters_; }

  // Optimizer state as flat real vectors, for checkpoints (one entry per state buffer).
  virtual std::vector<std::vector<R>> state() const = 0;
  virtual void load_state(const std::vector<std::vector<R>>& state, int64_t steps) = 0;

 protected:
  // Updates `n` real components in place from their gradients; `slot` numbers the parameter.
  virtual void update(std::size_t slot, R* value, const R* grad, int64_t n, double lr) = 0;
  int64_t steps_ = 0;

 private:
  std::vector<Parameter<R>> parameters_;
  double learning_rate_;
  std::function<double(int64_t, double)> schedule_;
};

template <class R>
struct AdamOptions {
  double learning_rate = 1e-3;
  double beta1 = 0.9, beta2 = 0.999, eps = 1e-8;
  double weight_decay = 0.0;  // L2 penalty added to the gradient (torch.optim.Adam, not AdamW)
};

template <class R>
class Adam final : public Optimizer<R> {
 public:
  Adam(std::vector<Parameter<R>> parameters, AdamOptions<R> options = {});
  std::vector<std::vector<R>> state() const override;
  void load_state(const std::vector<std::vector<R>>& state, int64_t steps) override;

 private:
  void update(std::size_t slot, R* value, const R* grad, int64_t n, double lr) override;
  AdamOptions<R> options_;
  std::vector<std::vector<R>> m_, v_;  // first and second moments per parameter
};

template <class R>
class SGD final : public Optimizer<R> {
 public:
  SGD(std::vector<Parameter<R>> parameters, double learning_rate, double momentum = 0.0,
      double weight_decay = 0.0);
  std::vector<std::vector<R>> state() const override { return buffers_; }
  void load_state(const std::vector<std::vector<R>>& state, int64_t steps) override;

 private:
  void update(std::size_t slot, R* value, const R* grad, int64_t n, double lr) override;
  double momentum_, weight_decay_;
  std::vector<std::vector<R>> buffers_;
};

// Flattening helpers shared with the full-batch optimizer: parameters as one real vector.
template <class R>
int64_t real_size(const std::vector<Parameter<R>>& parameters);
template <class R>
void gather_values(const std::vector<Parameter<R>>& parameters, double* out);
template <class R>
void scatter_values(const std::vector<Parameter<R>>& parameters, const double* in);
template <class R>
void gather_grads(const std::vector<Parameter<R>>& parameters, double* out);

extern template class Optimizer<float>;
extern template class Optimizer<double>;
extern template class Adam<float>;
extern template class Adam<double>;
extern template class SGD<float>;
extern template class SGD<double>;

}  // namespace cvgnn::nn
