#include "cvgnn/core/gradcheck.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace cvgnn::core {

namespace {

// phi(y) = Re sum(conj(w) * y), which is sum(w * y) for real y.
double contract(const AnyVariable& y, const AnyTensor& w) {
  return std::visit(
      [&](const auto& var) -> double {
        const auto& value = var.value();
        using Tn = std::decay_t<decltype(value)>;
        const auto& seed = std::get<Tn>(w);
        double total = 0;
        for (int64_t i = 0, n = seed.numel(); i < n; ++i)
          total += std::real(conj_of(seed[i]) * value[i]);
        return total;
      },
      y);
}

std::vector<AnyVariable> make_inputs(const std::vector<AnyTensor>& values, bool requires_grad) {
  std::vector<AnyVariable> vars;
  vars.reserve(values.size());
  for (const auto& v : values) {
    if (const auto* r = std::get_if<Tensor<double>>(&v))
      vars.emplace_back(Variable<double>(*r, requires_grad));
    else
      vars.emplace_back(Variable<cdouble>(std::get<Tensor<cdouble>>(v), requires_grad));
  }
  return vars;
}

AnyTensor random_seed_like(const AnyVariable& y, Generator& gen) {
  return std::visit(
      [&](const auto& var) -> AnyTensor {
        using Tn = std::decay_t<decltype(var.value())>;
        return Tn::randn(var.value().shape(), gen);
      },
      y);
}

AnyTensor times_i(const AnyTensor& w) {
  Tensor<cdouble> t = std::get<Tensor<cdouble>>(w);
  for (auto& x : t.storage()) x *= cdouble(0, 1);
  return t;
}

struct Mismatch {
  double error;
  std::string where;
};

}  // namespace

GradcheckResult gradcheck(const GradcheckFn& f, const std::vector<AnyTensor>& inputs,
                          const GradcheckOptions& options) {
  GradcheckResult result;
  Generator gen(options.seed);
  std::vector<Mismatch> mismatches;

  // Shape the seeds from one forward pass.
  AnyVariable probe;
  {
    NoGradGuard no_grad;
    probe = f(make_inputs(inputs, false));
  }
  const bool complex_out = std::holds_alternative<Variable<cdouble>>(probe);
  std::vector<AnyTensor> seeds{random_seed_like(probe, gen)};
  if (complex_out) seeds.push_back(times_i(seeds[0]));

  for (std::size_t s = 0; s < seeds.size(); ++s) {
    const AnyTensor& w = seeds[s];
    // Analytic gradients.
    std::vector<AnyVariable> vars = make_inputs(inputs, true);
    AnyVariable y = f(vars);
    std::visit(
        [&](auto& out) {
          using Tn = std::decay_t<decltype(out.value())>;
          if (out.requires_grad()) out.backward(std::get<Tn>(w));
        },
        y);

    // Numeric gradients, one real component at a time.
    for (std::size_t k = 0; k < inputs.size(); ++k) {
      std::visit(
          [&](const auto& var) {
            using Tn = std::decay_t<decltype(var.value())>;
            using T = typename Tn::value_type;
            constexpr int parts = is_complex_v<T> ? 2 : 1;
            const Tn& x0 = std::get<Tn>(inputs[k]);
            for (int64_t i = 0; i < x0.numel(); ++i) {
              for (int part = 0; part < parts; ++part) {
                auto eval = [&](double step) {
                  std::vector<AnyTensor> shifted = inputs;
                  Tn& x = std::get<Tn>(shifted[k]);
                  if constexpr (is_complex_v<T>)
                    x[i] += part == 0 ? T(step, 0) : T(0, step);
                  else
                    x[i] += step;
                  NoGradGuard no_grad;
                  return contract(f(make_inputs(shifted, false)), w);
                };
                const double numeric = (eval(options.eps) - eval(-options.eps)) / (2 * options.eps);
                double analytic = 0;
                if (var.has_grad()) {
                  const T g = var.grad()[i];
                  if constexpr (is_complex_v<T>)
                    analytic = part == 0 ? g.real() : g.imag();
                  else
                    analytic = g;
                }
                const double err = std::abs(analytic - numeric);
                result.max_abs_error = std::max(result.max_abs_error, err);
                if (!(err <= options.atol + options.rtol * std::abs(numeric))) {
                  result.ok = false;
                  std::ostringstream where;
                  where << "input " << k << " element " << i << (part ? " (imag)" : " (real)")
                        << (complex_out ? (s ? " seed i*w" : " seed w") : "") << ": analytic "
                        << analytic << " numeric " << numeric;
                  mismatches.push_back({err, where.str()});
                }
              }
            }
          },
          vars[k]);
    }
  }
  std::sort(mismatches.begin(), mismatches.end(),
            [](const Mismatch& a, const Mismatch& b) { return a.error > b.error; });
  std::ostringstream report;
  for (std::size_t m = 0; m < std::min<std::size_t>(mismatches.size(), 8); ++m)
    report << mismatches[m].where << '\n';
  if (mismatches.size() > 8) report << "(" << mismatches.size() - 8 << " more)\n";
  result.report = report.str();
  return result;
}

}  // namespace cvgnn::core
