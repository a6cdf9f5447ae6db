#include "cvgnn/nn/framework/parameter_gradcheck.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>

namespace cvgnn::nn {

namespace {

std::vector<int64_t> entries_to_check(int64_t numel, int64_t max_entries, core::Generator& gen) {
  std::vector<int64_t> all(numel);
  std::iota(all.begin(), all.end(), 0);
  if (numel <= max_entries) return all;
  for (int64_t i = 0; i < max_entries; ++i)
    std::swap(all[i], all[i + int64_t(gen.below(uint64_t(numel - i)))]);
  all.resize(max_entries);
  return all;
}

}  // namespace

core::GradcheckResult gradcheck_parameters(const Module<double>& module,
                                           const std::function<core::Variable<double>()>& loss,
                                           const ParameterGradcheckOptions& options) {
  const auto params = module.named_parameters();
  for (const auto& p : params) std::visit([](auto v) { v.zero_grad(); }, p.parameter);
  {
    core::Variable<double> l = loss();
    if (l.numel() != 1) throw core::Error("gradcheck_parameters: the loss must be a scalar");
    l.backward();
  }
  auto value = [&] {
    core::NoGradGuard no_grad;
    return loss().value()[0];
  };
  core::GradcheckResult result;
  core::Generator gen(options.seed);
  std::vector<std::pair<double, std::string>> worst;
  for (const auto& np : params) {
    std::visit(
        [&](auto v) {
          using T = typename std::decay_t<decltype(v.value())>::value_type;
          constexpr bool complex = core::is_complex_v<T>;
          const int64_t numel = v.numel();
          const bool has = v.has_grad();
          for (int64_t k : entries_to_check(numel, options.max_entries_per_parameter, gen)) {
            for (int part = 0; part < (complex ? 2 : 1); ++part) {
              T& entry = v.mutable_value()[k];
              const T saved = entry;
              T plus = saved, minus = saved;
              if constexpr (complex) {
                const T d = part == 0 ? T(options.eps, 0) : T(0, options.eps);
                plus = saved + d;
                minus = saved - d;
              } else {
                plus = saved + T(options.eps);
                minus = saved - T(options.eps);
              }
              entry = plus;
              const double lp = value();
              entry = minus;
              const double lm = value();
              entry = saved;
              const double numeric = (lp - lm) / (2 * options.eps);
              double analytic = 0;
              if (has) {
                if constexpr (complex)
                  analytic = part == 0 ? v.grad()[k].real() : v.grad()[k].imag();
                else
                  analytic = v.grad()[k];
              }
              const double err = std::abs(analytic - numeric);
              result.max_abs_error = std::max(result.max_abs_error, err);
              if (!(err <= options.atol + options.rtol * std::abs(numeric))) {
                result.ok = false;
                char line[256];
                std::snprintf(line, sizeof line, "%s[%lld]%s: analytic %.9g, numeric %.9g",
                              np.name.c_str(), static_cast<long long>(k),
                              complex ? (part == 0 ? ".re" : ".im") : "", analytic, numeric);
                worst.emplace_back(err, line);
              }
            }
          }
        },
        np.parameter);
  }
  std::sort(worst.begin(), worst.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  for (std::size_t i = 0; i < worst.size() && i < 10; ++i) result.report += worst[i].second + "\n";
  return result;
}

}  // namespace cvgnn::nn
