#include "cvgnn/nn/framework/graph_model.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <type_traits>

namespace cvgnn::nn {

namespace {
const SpecValue& option(const SpecOptions& options, const std::string& arch,
                        const std::string& key) {
  auto it = options.find(key);
  if (it == options.end())
    throw core::Error("model spec \"" + arch + "\" has no option \"" + key + "\"");
  return it->second;
}
double as_number(const SpecValue& v, const std::string& arch, const std::string& key) {
  if (const double* x = std::get_if<double>(&v)) return *x;
  throw core::Error("model spec \"" + arch + "\" option \"" + key + "\" is not a number");
}
int64_t as_integer(double x, const std::string& arch, const std::string& key) {
  // 2^53: beyond it not every integer is a double.
  if (!(std::abs(x) <= 9007199254740992.0) || x != std::floor(x))
    throw core::Error("model spec \"" + arch + "\" option \"" + key + "\" = " + std::to_string(x) +
                      " is not a whole number");
  return static_cast<int64_t>(x);
}
}  // namespace

std::string ModelSpec::to_string() const {
  std::string s = arch + " " + std::to_string(in) + "->";
  if (width > 0) s += std::to_string(width) + "->";
  s += std::to_string(out);
  if (layers > 0) s += ", " + std::to_string(layers) + " layers";
  return s;
}

double ModelSpec::number(const std::string& key) const {
  return as_number(option(options, arch, key), arch, key);
}
double ModelSpec::number(const std::string& key, double fallback) const {
  return options.count(key) ? number(key) : fallback;
}
int64_t ModelSpec::integer(const std::string& key) const {
  return as_integer(number(key), arch, key);
}
int64_t ModelSpec::integer(const std::string& key, int64_t fallback) const {
  return options.count(key) ? integer(key) : fallback;
}
const std::string& ModelSpec::string(const std::string& key) const {
  if (const auto* s = std::get_if<std::string>(&option(options, arch, key))) return *s;
  throw core::Error("model spec \"" + arch + "\" option \"" + key + "\" is not a string");
}

namespace {
// GraphLayer::check_input on the shape of a layer's input rows, a tensor's or a fused chain's.
void check_layer_input(const core::Shape& shape, int64_t in_channels, const graph::Graph& graph,
                       const char* layer) {
  if (shape.rank() != 2 || shape[1] != in_channels)
    throw core::Error(std::string(layer) + ": expects input [N, " + std::to_string(in_channels) +
                      "], got " + shape.to_string());
  if (shape[0] != graph.num_nodes())
    throw core::Error(std::string(layer) + ": input has " + std::to_string(shape[0]) +
                      " rows but the graph has " + std::to_string(graph.num_nodes()) + " nodes");
}
}  // namespace

template <class R, class T>
void GraphLayer<R, T>::check_input(const core::Variable<T>& x, const graph::Graph& graph,
                                   const char* layer) const {
  check_layer_input(x.shape(), in_channels(), graph, layer);
}

template <class R, class T>
void GraphLayer<R, T>::check_input(const core::RowChain<T>& chain, const graph::Graph& graph,
                                   const char* layer) const {
  check_layer_input(core::Shape{chain.rows(), chain.cols()}, in_channels(), graph, layer);
}

template <class T>
void check_finite_features(const core::Tensor<T>& x, const std::string& who) {
  const T* p = x.data();
  const int64_t n = x.numel();
  // x * 0 is 0 for finite x and NaN for inf and NaN: one branch-free pass that vectorises; the
  // search for the culprit only on failure.
  using Real = typename core::real_of<T>::type;
  Real probe = 0;
  for (int64_t k = 0; k < n; ++k) {
    if constexpr (std::is_same_v<T, Real>) {
      probe += p[k] * Real(0);
    } else {
      probe += p[k].real() * Real(0) + p[k].imag() * Real(0);
    }
  }
  if (probe == Real(0)) return;
  const int64_t cols = x.rank() >= 2 ? x.numel() / std::max<int64_t>(x.dim(0), 1) : 1;
  for (int64_t k = 0; k < n; ++k) {
    bool finite;
    if constexpr (std::is_same_v<T, Real>)
      finite = std::isfinite(p[k]);
    else
      finite = std::isfinite(p[k].real()) && std::isfinite(p[k].imag());
    if (!finite) {
      std::ostringstream msg;
      msg << who << ": node feature at row " << k / cols << ", column " << k % cols << " is "
          << p[k] << "; node features must be finite";
      throw core::Error(msg.str());
    }
  }
}

template <class R, class T>
core::Variable<T> run_stages(const std::vector<const GraphLayer<R, T>*>& stages,
                             const core::Variable<T>& x, const graph::Graph& graph) {
  if (stages.empty()) throw core::Error("run_stages: no stages");
  // A fused chain holds rank-2 rows; any other input goes op by op, so that the first layer
  // names what is wrong with it.
  if (!core::grad_enabled() && x.defined() && x.value().rank() == 2) {
    core::RowChain<T> chain({x});
    for (const GraphLayer<R, T>* stage : stages) stage->fuse(chain, graph);
    return chain.run();
  }
  core::Variable<T> h = x;
  for (const GraphLayer<R, T>* stage : stages) h = stage->forward(h, graph);
  return h;
}

template <class R>
core::Variable<std::complex<R>> GraphModel<R>::forward(const core::Variable<C>& x,
                                                       const graph::Graph& graph) const {
  if (!complex_features())
    throw core::Error(spec().to_string() + ": this model takes real features, not complex ones");
  if (x.defined()) check_finite_features(x.value(), spec().to_string());
  const std::vector<const GraphLayer<R, C>*> stages = complex_stages();
  if (stages.empty())
    throw core::Error(spec().to_string() +
                      ": the model is not a chain of layers and has no "
                      "forward on complex features");
  return run_stages<R, C>(stages, x, graph);
}
template <class R>
core::Variable<R> GraphModel<R>::forward(const core::Variable<R>& x,
                                         const graph::Graph& graph) const {
  if (complex_features())
    throw core::Error(spec().to_string() + ": this model takes complex features, not real ones");
  if (x.defined()) check_finite_features(x.value(), spec().to_string());
  const std::vector<const GraphLayer<R, R>*> stages = real_stages();
  if (stages.empty())
    throw core::Error(spec().to_string() +
                      ": the model is not a chain of layers and has no "
                      "forward on real features");
  return run_stages<R, R>(stages, x, graph);
}

template class GraphLayer<float, float>;
template class GraphLayer<double, double>;
template class GraphLayer<float, std::complex<float>>;
template class GraphLayer<double, std::complex<double>>;
template class GraphModel<float>;
template core::Variable<float> run_stages(const std::vector<const GraphLayer<float, float>*>&,
                                          const core::Variable<float>&, const graph::Graph&);
template core::Variable<double> run_stages(const std::vector<const GraphLayer<double, double>*>&,
                                           const core::Variable<double>&, const graph::Graph&);
template core::Variable<std::complex<float>> run_stages(
    const std::vector<const GraphLayer<float, std::complex<float>>*>&,
    const core::Variable<std::complex<float>>&, const graph::Graph&);
template core::Variable<std::complex<double>> run_stages(
    const std::vector<const GraphLayer<double, std::complex<double>>*>&,
    const core::Variable<std::complex<double>>&, const graph::Graph&);
template class GraphModel<double>;
template void check_finite_features(const core::Tensor<float>&, const std::string&);
template void check_finite_features(const core::Tensor<double>&, const std::string&);
template void check_finite_features(const core::Tensor<std::complex<float>>&, const std::string&);
template void check_finite_features(const core::Tensor<std::complex<double>>&, const std::string&);

}  // namespace cvgnn::nn
