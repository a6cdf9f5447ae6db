// Bindings of the equivariant toolkit (docs/extending.md): the shipped layers on channels typed
// by rotation order (EquivariantLinear, ComplexGCNConv, ComplexGATConv, NormGate, OrderProduct,
// Activation, and the edge-conditioned SO2TensorProductConv, SO2Conv, InvariantGatedConv and
// PairAttentionConv), Sequential (a GraphModel chained from layers chosen in Python, registered as
// the architecture "sequential" so that its model files load back), and assert_equivariant.
//
// Sequential model files: the spec's options hold one entry per stage, "stage.K", a description
// such as "gat_conv in=3x1 head=4x1 heads=2 concat=1 negative_slope=0.2 self_loops=0 bias=0";
// loading rebuilds the stages from them and then reads the weights. The architecture is
// registered when the Python package is imported, so only Python (or a C++ program registering
// the same builder) can load these files.
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include <cvgnn/core/error.h>
#include <cvgnn/nn/framework/equivariance.h>
#include <cvgnn/nn/io/model_registry.h>
#include <cvgnn/nn/layers/activations.h>
#include <cvgnn/nn/layers/complex_gat_conv.h>
#include <cvgnn/nn/layers/complex_gcn_conv.h>
#include <cvgnn/nn/layers/complex_sage_conv.h>
#include <cvgnn/nn/layers/equivariant_linear.h>
#include <cvgnn/nn/layers/invariant_gated_conv.h>
#include <cvgnn/nn/layers/norm_gate.h>
#include <cvgnn/nn/layers/order_product.h>
#include <cvgnn/nn/layers/pair_attention_conv.h>
#include <cvgnn/nn/layers/phase_amplitude_tanh.h>
#include <cvgnn/nn/layers/so2_conv.h>
#include <cvgnn/nn/layers/so2_tensor_product_conv.h>

#include "nn_bindings.h"

namespace cvgnn::python {

namespace {

constexpr const char* kSequentialArch = "sequential";

template <class R>
bool has_parameter(const nn::Module<R>& m, const std::string& name) {
  for (const auto& p : m.named_parameters())
    if (p.name == name) return true;
  return false;
}

std::string number_text(double x) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

// The first `dim` channels of `orders` (one head of a repeated block).
graph::RotationOrders leading_orders(const graph::RotationOrders& orders, int64_t dim) {
  const std::vector<int> k = orders.channel_orders();
  std::vector<graph::OrderBlock> blocks;
  for (int64_t c = 0; c < dim; ++c) blocks.push_back({1, k[std::size_t(c)]});
  return graph::RotationOrders(std::move(blocks));
}

// A stage's description for a model file; throws for a layer type model files cannot rebuild.
template <class R>
std::string describe_stage(const nn::GraphLayer<R, std::complex<R>>& layer, std::size_t index) {
  auto flag = [](bool b) { return b ? std::string("1") : std::string("0"); };
  if (auto* l = dynamic_cast<const nn::EquivariantLinear<R>*>(&layer))
    return "equivariant_linear in=" + l->in_orders().to_string() +
           " out=" + l->out_orders().to_string() + " bias=" + flag(l->bias.defined());
  if (auto* l = dynamic_cast<const nn::ComplexGCNConv<R>*>(&layer))
    return "gcn_conv in=" + l->in_orders().to_string() + " out=" + l->out_orders().to_string() +
           " bias=" + flag(has_parameter(*l, "bias"));
  if (auto* l = dynamic_cast<const nn::ComplexGATConv<R>*>(&layer)) {
    const nn::GATOptions& o = l->options();
    const graph::RotationOrders& all = l->linear.out_orders();
    return "gat_conv in=" + l->in_orders().to_string() +
           " head=" + leading_orders(all, all.dim() / o.heads).to_string() +
           " heads=" + std::to_string(o.heads) + " concat=" + flag(o.concat) +
           " negative_slope=" + number_text(o.negative_slope) +
           " self_loops=" + flag(o.self_loops) + " bias=" + flag(o.bias);
  }
  if (auto* l = dynamic_cast<const nn::NormGate<R>*>(&layer))
    return "norm_gate orders=" + l->orders().to_string();
  const auto widths = [](const std::vector<int64_t>& w) {
    std::string s;
    for (std::size_t k = 0; k < w.size(); ++k) {
      if (k) s += ',';
      s += std::to_string(w[k]);
    }
    return s.empty() ? std::string("-") : s;
  };
  const auto aggregation = [](nn::Aggregation a) { return std::string(nn::aggregation_name(a)); };
  if (auto* l = dynamic_cast<const nn::SO2TensorProductConv<R>*>(&layer)) {
    const nn::TensorProductOptions& o = l->options();
    return "so2_tensor_product_conv in=" + l->in_orders().to_string() +
           " out=" + l->out_orders().to_string() + " max_power=" + std::to_string(o.max_power) +
           " column=" + std::to_string(o.attribute_column) + " radial=" + o.radial.to_string() +
           " hidden=" + widths(o.radial_hidden) + " aggregation=" + aggregation(o.aggregation);
  }
  if (auto* l = dynamic_cast<const nn::SO2Conv<R>*>(&layer)) {
    const nn::SO2ConvOptions& o = l->options();
    return "so2_conv in=" + l->in_orders().to_string() + " out=" + l->out_orders().to_string() +
           " max_order_change=" + std::to_string(o.max_order_change) +
           " column=" + std::to_string(o.attribute_column) + " radial=" + o.radial.to_string() +
           " hidden=" + widths(o.radial_hidden) + " aggregation=" + aggregation(o.aggregation);
  }
  if (auto* l = dynamic_cast<const nn::InvariantGatedConv<R>*>(&layer)) {
    const nn::GatedConvOptions& o = l->options();
    return "invariant_gated_conv in=" + l->in_orders().to_string() +
           " out=" + l->out_orders().to_string() + " hidden=" + widths(o.hidden) +
           " lengths=" + flag(o.use_lengths) + " column=" + std::to_string(o.attribute_column) +
           " radial=" + o.radial.to_string() + " aggregation=" + aggregation(o.aggregation);
  }
  if (auto* l = dynamic_cast<const nn::PairAttentionConv<R>*>(&layer))
    return "pair_attention_conv in=" + l->in_orders().to_string() +
           " head=" + l->head_orders().to_string() + " heads=" + std::to_string(l->heads());
  if (auto* l = dynamic_cast<const nn::ComplexSAGEConv<R>*>(&layer))
    return "sage_conv in=" + std::to_string(l->in_channels()) +
           " out=" + std::to_string(l->out_channels());
  if (auto* l = dynamic_cast<const nn::PhaseAmplitudeTanh<R>*>(&layer))
    return "phase_amplitude_tanh channels=" + std::to_string(l->in_channels());
  throw core::Error("Sequential: stage " + std::to_string(index) +
                    " is a layer model files cannot rebuild (use EquivariantLinear, "
                    "ComplexGCNConv, ComplexGATConv, NormGate, ComplexSAGEConv, "
                    "PhaseAmplitudeTanh, SO2TensorProductConv, SO2Conv, InvariantGatedConv or "
                    "PairAttentionConv)");
}

struct StageText {
  std::string kind;
  std::map<std::string, std::string> fields;
  std::string where;

  const std::string& get(const std::string& key) const {
    auto it = fields.find(key);
    if (it == fields.end()) throw core::Error(where + ": \"" + kind + "\" needs " + key + "=");
    return it->second;
  }
  graph::RotationOrders orders(const std::string& key) const {
    return graph::RotationOrders::parse(get(key));
  }
  int64_t integer(const std::string& key, int64_t lo, int64_t hi) const {
    const std::string& s = get(key);
    std::size_t used = 0;
    int64_t v = 0;
    try {
      v = std::stoll(s, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != s.size() || s.empty() || v < lo || v > hi)
      throw core::Error(where + ": " + key + "=" + s + " is not an integer in [" +
                        std::to_string(lo) + ", " + std::to_string(hi) + "]");
    return v;
  }
  bool flag(const std::string& key) const { return integer(key, 0, 1) == 1; }
  // "16,16" (or "-" for none): hidden widths of 1 to kMaxWidth each.
  std::vector<int64_t> widths(const std::string& key) const {
    const std::string& s = get(key);
    std::vector<int64_t> out;
    if (s == "-") return out;
    std::size_t at = 0;
    while (at <= s.size()) {
      const std::size_t comma = std::min(s.find(',', at), s.size());
      const std::string part = s.substr(at, comma - at);
      std::size_t used = 0;
      int64_t v = 0;
      try {
        v = std::stoll(part, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (part.empty() || used != part.size() || v < 1 || v > (int64_t(1) << 16) ||
          out.size() >= 64)
        throw core::Error(where + ": " + key + "=" + s +
                          " is not a list of widths such as 16,16 (each 1 to 65536) or -");
      out.push_back(v);
      at = comma + 1;
    }
    return out;
  }
  nn::RadialBasis radial(const std::string& key) const {
    try {
      return nn::RadialBasis::parse(get(key));
    } catch (const core::Error& e) {
      throw core::Error(where + ": " + e.what());
    }
  }
  nn::Aggregation aggregation(const std::string& key) const {
    const std::string& s = get(key);
    if (s == "mean") return nn::Aggregation::kMean;
    if (s == "sum") return nn::Aggregation::kSum;
    throw core::Error(where + ": " + key + "=" + s + " is not mean or sum");
  }
  double number(const std::string& key) const {
    const std::string& s = get(key);
    std::size_t used = 0;
    double v = 0;
    try {
      v = std::stod(s, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != s.size() || s.empty() || !std::isfinite(v))
      throw core::Error(where + ": " + key + "=" + s + " is not a finite number");
    return v;
  }
};

StageText parse_stage(const nn::ModelSpec& spec, int64_t index) {
  StageText t;
  t.where = "sequential model stage " + std::to_string(index);
  const std::string& text = spec.string("stage." + std::to_string(index));
  std::istringstream in(text);
  std::string token;
  if (!(in >> t.kind)) throw core::Error(t.where + ": empty description");
  while (in >> token) {
    const auto eq = token.find('=');
    if (eq == std::string::npos || eq == 0)
      throw core::Error(t.where + ": \"" + token + "\" is not key=value");
    t.fields[token.substr(0, eq)] = token.substr(eq + 1);
  }
  return t;
}

constexpr int64_t kMaxChannels = int64_t(1) << 24;
constexpr int64_t kMaxHeads = 1 << 12;

// Real scalars of a stage, from its description alone (an upper bound is enough to refuse
// a huge model before allocating it; build_stage gives the exact count).
double stage_scalars_bound(const StageText& t) {
  auto dim = [&](const std::string& key) { return double(t.orders(key).dim()); };
  if (t.kind == "equivariant_linear" || t.kind == "gcn_conv")
    return 2 * dim("in") * dim("out") + 2 * dim("out");
  if (t.kind == "gat_conv") {
    const double h = double(t.integer("heads", 1, kMaxHeads)), hc = h * dim("head");
    return 2 * dim("in") * hc + 4 * hc;
  }
  if (t.kind == "norm_gate") return 2 * dim("orders");
  // An MLP of these widths: its weights and biases.
  const auto mlp = [](std::vector<double> w) {
    double n = 0;
    for (std::size_t k = 0; k + 1 < w.size(); ++k) n += w[k] * w[k + 1] + w[k + 1];
    return n;
  };
  const auto with = [&](double first, const std::vector<int64_t>& hidden, double last) {
    std::vector<double> w{first};
    for (int64_t h : hidden) w.push_back(double(h));
    w.push_back(last);
    return w;
  };
  if (t.kind == "so2_tensor_product_conv") {
    const double paths = double(2 * t.integer("max_power", 0, 64) + 1) * dim("in");
    return mlp(with(double(t.radial("radial").count), t.widths("hidden"), paths)) +
           2 * paths * dim("out");
  }
  if (t.kind == "so2_conv") {
    const double paths = double(t.orders("in").distinct_orders().size()) * dim("out");
    t.integer("max_order_change", 0, std::numeric_limits<int>::max());
    return 2 * dim("in") * paths +
           mlp(with(double(t.radial("radial").count), t.widths("hidden"), paths));
  }
  if (t.kind == "invariant_gated_conv")
    return 2 * dim("in") * dim("out") + mlp(with(3 * dim("in") + double(t.radial("radial").count),
                                                 t.widths("hidden"), dim("out")));
  if (t.kind == "pair_attention_conv")
    return 6 * dim("in") * double(t.integer("heads", 1, kMaxHeads)) * dim("head");
  if (t.kind == "sage_conv")
    return 4 * double(t.integer("in", 1, kMaxChannels)) * double(t.integer("out", 1, kMaxChannels));
  if (t.kind == "phase_amplitude_tanh") return 2 * double(t.integer("channels", 1, kMaxChannels));
  throw core::Error(t.where + ": unknown stage kind \"" + t.kind + "\"");
}

template <class R>
std::shared_ptr<nn::GraphLayer<R, std::complex<R>>> build_stage(const StageText& t,
                                                                core::Generator& gen) {
  if (t.kind == "equivariant_linear")
    return std::make_shared<nn::EquivariantLinear<R>>(t.orders("in"), t.orders("out"), gen,
                                                      t.flag("bias"));
  if (t.kind == "gcn_conv")
    return std::make_shared<nn::ComplexGCNConv<R>>(t.orders("in"), t.orders("out"), gen,
                                                   t.flag("bias"));
  if (t.kind == "gat_conv") {
    nn::GATOptions o;
    o.heads = t.integer("heads", 1, kMaxHeads);
    o.concat = t.flag("concat");
    o.negative_slope = t.number("negative_slope");
    o.self_loops = t.flag("self_loops");
    o.bias = t.flag("bias");
    return std::make_shared<nn::ComplexGATConv<R>>(t.orders("in"), t.orders("head"), gen, o);
  }
  if (t.kind == "norm_gate") return std::make_shared<nn::NormGate<R>>(t.orders("orders"));
  if (t.kind == "so2_tensor_product_conv") {
    nn::TensorProductOptions o;
    o.max_power = int(t.integer("max_power", 0, 64));
    o.attribute_column = t.integer("column", 0, kMaxChannels);
    o.radial = t.radial("radial");
    o.radial_hidden = t.widths("hidden");
    o.aggregation = t.aggregation("aggregation");
    return std::make_shared<nn::SO2TensorProductConv<R>>(t.orders("in"), t.orders("out"), gen, o);
  }
  if (t.kind == "so2_conv") {
    nn::SO2ConvOptions o;
    o.max_order_change = int(t.integer("max_order_change", 0, std::numeric_limits<int>::max()));
    o.attribute_column = t.integer("column", 0, kMaxChannels);
    o.radial = t.radial("radial");
    o.radial_hidden = t.widths("hidden");
    o.aggregation = t.aggregation("aggregation");
    return std::make_shared<nn::SO2Conv<R>>(t.orders("in"), t.orders("out"), gen, o);
  }
  if (t.kind == "invariant_gated_conv") {
    nn::GatedConvOptions o;
    o.hidden = t.widths("hidden");
    o.use_lengths = t.flag("lengths");
    o.attribute_column = t.integer("column", 0, kMaxChannels);
    o.radial = t.radial("radial");
    o.aggregation = t.aggregation("aggregation");
    return std::make_shared<nn::InvariantGatedConv<R>>(t.orders("in"), t.orders("out"), gen, o);
  }
  if (t.kind == "pair_attention_conv")
    return std::make_shared<nn::PairAttentionConv<R>>(t.orders("in"), t.orders("head"),
                                                      t.integer("heads", 1, kMaxHeads), gen);
  if (t.kind == "sage_conv")
    return std::make_shared<nn::ComplexSAGEConv<R>>(t.integer("in", 1, kMaxChannels),
                                                    t.integer("out", 1, kMaxChannels), gen);
  if (t.kind == "phase_amplitude_tanh")
    return std::make_shared<nn::PhaseAmplitudeTanh<R>>(t.integer("channels", 1, kMaxChannels));
  throw core::Error(t.where + ": unknown stage kind \"" + t.kind + "\"");
}

// A GraphModel on complex features chained from graph layers: y = f_n(... f_1(x, G) ..., G).
// The layers are shared (with Python and with other models), not copied; their parameters are
// registered under "0.", "1.", ...
template <class R>
class SequentialModel : public nn::GraphModel<R> {
 public:
  using C = std::complex<R>;
  using Layer = nn::GraphLayer<R, C>;

  explicit SequentialModel(std::vector<Holder<Layer>> layers) : layers_(std::move(layers)) {
    if (layers_.empty()) throw core::Error("Sequential: no layers");
    nn::SpecOptions options;
    for (std::size_t k = 0; k < layers_.size(); ++k) {
      if (!layers_[k]) throw core::Error("Sequential: layer " + std::to_string(k) + " is None");
      if (k > 0 && layers_[k]->in_channels() != layers_[k - 1]->out_channels())
        throw core::Error("Sequential: layer " + std::to_string(k) + " takes " +
                          std::to_string(layers_[k]->in_channels()) +
                          " channels, the previous one returns " +
                          std::to_string(layers_[k - 1]->out_channels()));
      options["stage." + std::to_string(k)] = describe_stage<R>(*layers_[k], k);
    }
    spec_ =
        nn::ModelSpec(kSequentialArch, layers_.front()->in_channels(), 0, int64_t(layers_.size()),
                      layers_.back()->out_channels(), std::move(options));
    register_layers();
  }

  // From a model file's spec: the stages its options describe, weights random until loaded.
  explicit SequentialModel(const nn::ModelSpec& spec) : spec_(spec) {
    if (spec.arch != kSequentialArch)
      throw core::Error("SequentialModel built from a \"" + spec.arch + "\" spec");
    check_stage_count(spec);
    core::Generator gen(0);
    for (int64_t k = 0; k < spec.layers; ++k) {
      layers_.push_back(build_stage<R>(parse_stage(spec, k), gen));
      if (k > 0 && layers_[k]->in_channels() != layers_[k - 1]->out_channels())
        throw core::Error("sequential model stage " + std::to_string(k) + " takes " +
                          std::to_string(layers_[k]->in_channels()) +
                          " channels, the previous one returns " +
                          std::to_string(layers_[k - 1]->out_channels()));
    }
    if (layers_.front()->in_channels() != spec.in || layers_.back()->out_channels() != spec.out)
      throw core::Error("sequential model: its stages take " +
                        std::to_string(layers_.front()->in_channels()) + " and return " +
                        std::to_string(layers_.back()->out_channels()) +
                        " channels, the spec says " + spec.to_string());
    register_layers();
  }

  static void check_stage_count(const nn::ModelSpec& spec) {
    if (spec.layers < 1 || spec.layers > 4096)
      throw core::Error("sequential model: " + std::to_string(spec.layers) +
                        " stages (1 to 4096 allowed)");
    if (spec.width != 0) throw core::Error("sequential model: width must be 0");
    if (int64_t(spec.options.size()) != spec.layers)
      throw core::Error("sequential model: " + std::to_string(spec.options.size()) +
                        " options for " + std::to_string(spec.layers) +
                        " stages (one \"stage.K\" each)");
  }

  // What a file of this spec must hold; huge models are refused before they are built.
  static int64_t spec_parameter_count(const nn::ModelSpec& spec) {
    check_stage_count(spec);
    double bound = 0;
    for (int64_t k = 0; k < spec.layers; ++k) bound += stage_scalars_bound(parse_stage(spec, k));
    if (bound > double(nn::ModelFileLimits{}.max_parameters))
      return bound >= 9e18 ? std::numeric_limits<int64_t>::max() / 2 : int64_t(bound);
    return SequentialModel<float>(spec).parameter_count();
  }

  // No forward of its own: GraphModel's runs the stages, fused for inference (GraphLayer::fuse).
  nn::ModelSpec spec() const override { return spec_; }
  bool complex_features() const override { return true; }
  std::vector<const Layer*> complex_stages() const override {
    std::vector<const Layer*> out;
    for (const auto& layer : layers_) layer->append_stages(out);
    return out;
  }
  const std::vector<Holder<Layer>>& layers() const { return layers_; }

 private:
  void register_layers() {
    for (std::size_t k = 0; k < layers_.size(); ++k)
      this->register_module(std::to_string(k), *layers_[k]);
  }

  std::vector<Holder<Layer>> layers_;
  nn::ModelSpec spec_;
};

template <class R>
py::object optional_variable(const core::Variable<R>& v) {
  return v.defined() ? py::cast(wrap(v)) : py::none();
}
template <class R>
py::object optional_variable(const core::Variable<std::complex<R>>& v) {
  return v.defined() ? py::cast(wrap(v)) : py::none();
}

// A sub-module of `self` (kept alive by it).
template <class M, class Sub>
py::object member(py::object self, Sub M::*field) {
  M& m = self.cast<M&>();
  return py::cast(&(m.*field), py::return_value_policy::reference_internal, self);
}

nn::ActivationKind activation_kind(const std::string& s) {
  if (s == "tanh") return nn::ActivationKind::kTanh;
  if (s == "relu") return nn::ActivationKind::kReLU;
  if (s == "leaky_relu") return nn::ActivationKind::kLeakyReLU;
  if (s == "sigmoid") return nn::ActivationKind::kSigmoid;
  throw py::value_error(
      "activation kind must be \"tanh\", \"relu\", \"leaky_relu\" or "
      "\"sigmoid\", got \"" +
      s + "\"");
}

template <class R>
void bind_toolkit_layers(py::module_& m, const std::string& suffix) {
  using C = std::complex<R>;
  using CL = nn::GraphLayer<R, C>;
  using graph::RotationOrders;

  using Linear = nn::EquivariantLinear<R>;
  py::class_<Linear, CL, Holder<Linear>>(m, ("EquivariantLinear" + suffix).c_str(), R"doc(
y = x W (+ b): mixes only channels of equal rotation order; the bias only on order-0 outputs.
EquivariantLinear(in_orders, out_orders, seed=0, bias=False, init="he"); orders as
RotationOrders or text ("2x0+4x1").)doc")
      .def(py::init([](const RotationOrders& in, const RotationOrders& out, py::handle seed,
                       bool bias, const std::string& init) {
             return with_generator(seed, [&](core::Generator& gen) {
               return std::make_shared<Linear>(in, out, gen, bias, complex_init(init));
             });
           }),
           py::arg("in_orders"), py::arg("out_orders"), py::arg("seed") = 0,
           py::arg("bias") = false, py::arg("init") = "he")
      .def_property_readonly("in_orders", &Linear::in_orders)
      .def_property_readonly("out_orders", &Linear::out_orders)
      .def_property_readonly("weight", [](const Linear& l) { return wrap(l.weight); })
      .def_property_readonly("bias", [](const Linear& l) { return optional_variable<R>(l.bias); });

  using GCN = nn::ComplexGCNConv<R>;
  py::class_<GCN, CL, Holder<GCN>>(m, ("ComplexGCNConv" + suffix).c_str(), R"doc(
Kipf and Welling's graph convolution on channels typed by rotation order:
y_i = h_i / d_i + sum_{j -> i} rot_ij^k h_j / sqrt(d_i d_j) with h = x W, d = in-degree + 1.
ComplexGCNConv(in_orders, out_orders, seed=0, bias=False).)doc")
      .def(py::init(
               [](const RotationOrders& in, const RotationOrders& out, py::handle seed, bool bias) {
                 return with_generator(seed, [&](core::Generator& gen) {
                   return std::make_shared<GCN>(in, out, gen, bias);
                 });
               }),
           py::arg("in_orders"), py::arg("out_orders"), py::arg("seed") = 0,
           py::arg("bias") = false)
      .def_property_readonly("in_orders", [](const GCN& l) { return l.in_orders(); })
      .def_property_readonly("out_orders", [](const GCN& l) { return l.out_orders(); })
      .def_property_readonly(
          "linear", [](py::object self) { return member<GCN, Linear>(self, &GCN::linear); });

  using GAT = nn::ComplexGATConv<R>;
  py::class_<GAT, CL, Holder<GAT>>(m, ("ComplexGATConv" + suffix).c_str(), R"doc(
Multi-head graph attention on channels typed by rotation order, with scores from the moduli
(order 0). ComplexGATConv(in_orders, head_orders, seed=0, heads=1, concat=True,
negative_slope=0.2, self_loops=False, bias=False): each head returns head_orders; the layer
returns `heads` copies of them (concat) or their average.)doc")
      .def(py::init([](const RotationOrders& in, const RotationOrders& head, py::handle seed,
                       int64_t heads, bool concat, double slope, bool self_loops, bool bias) {
             nn::GATOptions o;
             o.heads = heads;
             o.concat = concat;
             o.negative_slope = slope;
             o.self_loops = self_loops;
             o.bias = bias;
             return with_generator(seed, [&](core::Generator& gen) {
               return std::make_shared<GAT>(in, head, gen, o);
             });
           }),
           py::arg("in_orders"), py::arg("head_orders"), py::arg("seed") = 0, py::arg("heads") = 1,
           py::arg("concat") = true, py::arg("negative_slope") = 0.2, py::arg("self_loops") = false,
           py::arg("bias") = false)
      .def_property_readonly("in_orders", [](const GAT& l) { return l.in_orders(); })
      .def_property_readonly("out_orders", [](const GAT& l) { return l.out_orders(); })
      .def_property_readonly("heads", [](const GAT& l) { return l.options().heads; })
      .def_property_readonly(
          "linear", [](py::object self) { return member<GAT, Linear>(self, &GAT::linear); })
      .def_property_readonly("attention_source",
                             [](const GAT& l) { return wrap(l.attention_source); })
      .def_property_readonly("attention_target",
                             [](const GAT& l) { return wrap(l.attention_target); });

  using Gate = nn::NormGate<R>;
  py::class_<Gate, CL, Holder<Gate>>(m, ("NormGate" + suffix).c_str(), R"doc(
y_c = sigmoid(w_c |z_c| + b_c) z_c: an equivariant nonlinearity for channels of any order.
NormGate(orders).)doc")
      .def(py::init([](const RotationOrders& orders) { return std::make_shared<Gate>(orders); }),
           py::arg("orders"))
      .def_property_readonly("in_orders", &Gate::orders)
      .def_property_readonly("out_orders", &Gate::orders)
      .def_property_readonly("scale", [](const Gate& g) { return wrap(g.scale); })
      .def_property_readonly("bias", [](const Gate& g) { return wrap(g.bias); });

  using Product = nn::OrderProduct<R>;
  py::class_<Product, CL, Holder<Product>>(m, ("OrderProduct" + suffix).c_str(), R"doc(
Products of channels, whose orders add. OrderProduct(left, right=None, kind="outer",
conjugate_right=False): as a stage it takes x = [a | b] (a of orders left, b of orders right)
and returns a (x) b; without `right` it returns x (x) x. kind: "outer" or "elementwise".
(Not storable in a Sequential model file.))doc")
      .def(py::init([](const RotationOrders& left, py::handle right, const std::string& kind,
                       bool conjugate_right) {
             nn::ProductKind k;
             if (kind == "outer")
               k = nn::ProductKind::kOuter;
             else if (kind == "elementwise")
               k = nn::ProductKind::kElementwise;
             else
               throw py::value_error("kind must be \"outer\" or \"elementwise\", got \"" + kind +
                                     "\"");
             if (right.is_none()) return std::make_shared<Product>(left, k, conjugate_right);
             return std::make_shared<Product>(left, orders_from(right, "right"), k,
                                              conjugate_right);
           }),
           py::arg("left"), py::arg("right") = py::none(), py::arg("kind") = "outer",
           py::arg("conjugate_right") = false)
      .def_property_readonly("out_orders", &Product::out_orders);

  using Act = nn::Activation<R>;
  py::class_<Act, nn::GraphLayer<R, R>, Holder<Act>>(m, ("Activation" + suffix).c_str(),
                                                     "A pointwise activation on real features: "
                                                     "Activation(kind, channels, slope=0.01), "
                                                     "kind tanh | relu | leaky_relu | sigmoid")
      .def(py::init([](const std::string& kind, int64_t channels, double slope) {
             return std::make_shared<Act>(activation_kind(kind), channels, R(slope));
           }),
           py::arg("kind"), py::arg("channels"), py::arg("slope") = 0.01);

  const auto aggregation_of = [](const std::string& s) {
    if (s == "mean") return nn::Aggregation::kMean;
    if (s == "sum") return nn::Aggregation::kSum;
    throw py::value_error("aggregation must be \"mean\" or \"sum\", got \"" + s + "\"");
  };
  using TP = nn::SO2TensorProductConv<R>;
  py::class_<TP, CL, Holder<TP>>(m, ("SO2TensorProductConv" + suffix).c_str(), R"doc(
The planar tensor-product convolution (NequIP / e3nn's FullyConnectedTensorProduct in SO(2)):
each input block of order k times Y_a(u_ij), the powers |a| <= max_power of the edge's unit
direction (edge attribute column `attribute_column` holds r_ij, order 1), weighted per channel
by a radial MLP of |r_ij|, averaged (or summed) over incoming edges, then an EquivariantLinear.
SO2TensorProductConv(in_orders, out_orders, seed=0, max_power=2, attribute_column=0,
radial="bessel:8:1", radial_hidden=[16], aggregation="mean").)doc")
      .def(py::init([aggregation_of](const RotationOrders& in, const RotationOrders& out,
                                     py::handle seed, int max_power, int64_t column,
                                     const std::string& radial, std::vector<int64_t> hidden,
                                     const std::string& aggregation) {
             nn::TensorProductOptions o;
             o.max_power = max_power;
             o.attribute_column = column;
             o.radial = nn::RadialBasis::parse(radial);
             o.radial_hidden = std::move(hidden);
             o.aggregation = aggregation_of(aggregation);
             return with_generator(
                 seed, [&](core::Generator& gen) { return std::make_shared<TP>(in, out, gen, o); });
           }),
           py::arg("in_orders"), py::arg("out_orders"), py::arg("seed") = 0,
           py::arg("max_power") = 2, py::arg("attribute_column") = 0,
           py::arg("radial") = "bessel:8:1", py::arg("radial_hidden") = std::vector<int64_t>{16},
           py::arg("aggregation") = "mean")
      .def_property_readonly("in_orders", [](const TP& l) { return l.in_orders(); })
      .def_property_readonly("out_orders", [](const TP& l) { return l.out_orders(); })
      .def_property_readonly("path_orders", &TP::path_orders)
      .def_property_readonly("linear",
                             [](py::object self) { return member<TP, Linear>(self, &TP::linear); });

  using SO2 = nn::SO2Conv<R>;
  py::class_<SO2, CL, Holder<SO2>>(m, ("SO2Conv" + suffix).c_str(), R"doc(
The eSCN-style SO(2) convolution in the plane: messages rotated into the edge's frame, mixed
from each input order k to each output order k' (|k' - k| <= max_order_change) by complex linear
maps scaled by a radial MLP of |r_ij|, rotated back, and averaged (or summed).
SO2Conv(in_orders, out_orders, seed=0, max_order_change=None, attribute_column=0,
radial="bessel:8:1", radial_hidden=[16], aggregation="mean").)doc")
      .def(py::init([aggregation_of](const RotationOrders& in, const RotationOrders& out,
                                     py::handle seed, py::object max_change, int64_t column,
                                     const std::string& radial, std::vector<int64_t> hidden,
                                     const std::string& aggregation) {
             nn::SO2ConvOptions o;
             if (!max_change.is_none()) o.max_order_change = max_change.cast<int>();
             o.attribute_column = column;
             o.radial = nn::RadialBasis::parse(radial);
             o.radial_hidden = std::move(hidden);
             o.aggregation = aggregation_of(aggregation);
             return with_generator(seed, [&](core::Generator& gen) {
               return std::make_shared<SO2>(in, out, gen, o);
             });
           }),
           py::arg("in_orders"), py::arg("out_orders"), py::arg("seed") = 0,
           py::arg("max_order_change") = py::none(), py::arg("attribute_column") = 0,
           py::arg("radial") = "bessel:8:1", py::arg("radial_hidden") = std::vector<int64_t>{16},
           py::arg("aggregation") = "mean")
      .def_property_readonly("in_orders", [](const SO2& l) { return l.in_orders(); })
      .def_property_readonly("out_orders", [](const SO2& l) { return l.out_orders(); })
      .def_property_readonly(
          "linear", [](py::object self) { return member<SO2, Linear>(self, &SO2::linear); });

  using Gated = nn::InvariantGatedConv<R>;
  py::class_<Gated, CL, Holder<Gated>>(m, ("InvariantGatedConv" + suffix).c_str(), R"doc(
Messages rot_ij^k (x W)_j gated per channel by an MLP of the edge's invariants |x_i|, |x_j|,
Re(conj(x_i) rot_ij^k x_j) (and, with use_lengths, a radial basis of |r_ij|), the nonlinearity
before the aggregation (EGNN / PaiNN). InvariantGatedConv(in_orders, out_orders, seed=0,
hidden=[32], use_lengths=False, attribute_column=0, radial="bessel:8:1", aggregation="mean").)doc")
      .def(py::init([aggregation_of](const RotationOrders& in, const RotationOrders& out,
                                     py::handle seed, std::vector<int64_t> hidden, bool use_lengths,
                                     int64_t column, const std::string& radial,
                                     const std::string& aggregation) {
             nn::GatedConvOptions o;
             o.hidden = std::move(hidden);
             o.use_lengths = use_lengths;
             o.attribute_column = column;
             o.radial = nn::RadialBasis::parse(radial);
             o.aggregation = aggregation_of(aggregation);
             return with_generator(seed, [&](core::Generator& gen) {
               return std::make_shared<Gated>(in, out, gen, o);
             });
           }),
           py::arg("in_orders"), py::arg("out_orders"), py::arg("seed") = 0,
           py::arg("hidden") = std::vector<int64_t>{32}, py::arg("use_lengths") = false,
           py::arg("attribute_column") = 0, py::arg("radial") = "bessel:8:1",
           py::arg("aggregation") = "mean")
      .def_property_readonly("in_orders", [](const Gated& l) { return l.in_orders(); })
      .def_property_readonly("out_orders", [](const Gated& l) { return l.out_orders(); })
      .def_property_readonly(
          "linear", [](py::object self) { return member<Gated, Linear>(self, &Gated::linear); });

  using Pair = nn::PairAttentionConv<R>;
  py::class_<Pair, CL, Holder<Pair>>(m, ("PairAttentionConv" + suffix).c_str(), R"doc(
Multi-head attention on the invariant pair scores Re(conj(q_i) rot_ij^k k_j) / sqrt(D) of the
two ends of an edge (SE(3)-Transformer / Equiformer style): y_i = sum_j softmax(s) rot_ij^k v_j.
PairAttentionConv(in_orders, head_orders, heads=1, seed=0); returns `heads` copies of
head_orders.)doc")
      .def(py::init([](const RotationOrders& in, const RotationOrders& head, int64_t heads,
                       py::handle seed) {
             return with_generator(seed, [&](core::Generator& gen) {
               return std::make_shared<Pair>(in, head, heads, gen);
             });
           }),
           py::arg("in_orders"), py::arg("head_orders"), py::arg("heads") = 1, py::arg("seed") = 0)
      .def_property_readonly("in_orders", [](const Pair& l) { return l.in_orders(); })
      .def_property_readonly("out_orders", [](const Pair& l) { return l.out_orders(); })
      .def_property_readonly("heads", &Pair::heads)
      .def_property_readonly(
          "linear", [](py::object self) { return member<Pair, Linear>(self, &Pair::linear); });

  using Seq = SequentialModel<R>;
  py::class_<Seq, nn::GraphModel<R>, Holder<Seq>>(m, ("Sequential" + suffix).c_str(), R"doc(
A GraphModel chained from complex graph layers chosen in Python: Sequential([layer, ...]).
y = f_n(... f_1(x, G) ..., G). The layers are shared, not copied (training the model trains
them); parameters are named "0.weight", "1.scale", ... Its model files (architecture
"sequential") record every stage, so load_model rebuilds it; run_agents runs it per agent.)doc")
      .def(py::init([](std::vector<Holder<nn::GraphLayer<R, C>>> layers) {
             return std::make_shared<Seq>(std::move(layers));
           }),
           py::arg("layers"))
      .def_property_readonly("layers",
                             [](const Seq& s) {
                               py::list out;
                               for (const auto& l : s.layers()) out.append(py::cast(l));
                               return out;
                             })
      .def("__len__", [](const Seq& s) { return s.layers().size(); })
      .def("__getitem__", [](const Seq& s, std::size_t k) {
        if (k >= s.layers().size()) throw py::index_error("Sequential index out of range");
        return s.layers()[k];
      });
}

// ---- assert_equivariant ----------------------------------------------------------------------

template <class T>
nn::EquivarianceResult equivariance_of(py::handle f, py::handle x, const graph::Graph& g,
                                       const graph::RotationOrders& in,
                                       const graph::RotationOrders& out,
                                       const nn::EquivarianceOptions& options) {
  using R = core::real_t<T>;
  const core::Tensor<T> xt = to_tensor<T>(x, "x");
  if (py::isinstance<nn::GraphModel<R>>(f)) {
    const auto& model = f.cast<const nn::GraphModel<R>&>();
    if (model.complex_features() != core::is_complex_v<T>)
      throw py::type_error(std::string("assert_equivariant: the model takes ") +
                           (model.complex_features() ? "complex" : "real") + " features, x is " +
                           dtype_string<T>());
    py::gil_scoped_release release;
    return nn::assert_equivariant<T>(
        [&](const core::Variable<T>& v, const graph::Graph& h) { return model.forward(v, h); }, xt,
        g, in, out, options);
  }
  if (py::isinstance<nn::GraphLayer<R, T>>(f)) {
    const auto& layer = f.cast<const nn::GraphLayer<R, T>&>();
    py::gil_scoped_release release;
    return nn::assert_equivariant<R, T>(layer, xt, g, in, out, options);
  }
  if (py::isinstance<nn::GraphModel<float>>(f) || py::isinstance<nn::GraphModel<double>>(f) ||
      py::isinstance<nn::Module<float>>(f) || py::isinstance<nn::Module<double>>(f))
    throw py::type_error("assert_equivariant: x has dtype " + dtype_string<T>() +
                         ", which this model or layer does not take (precision " +
                         py::str(f.attr("precision")).cast<std::string>() + ")");
  if (!PyCallable_Check(f.ptr()))
    throw py::type_error(
        "assert_equivariant: expected a cvgnn model, a layer or a callable "
        "(x, graph) -> array, got " +
        py::repr(f).cast<std::string>());
  // Any Python callable (x array, graph) -> array: called with the GIL held.
  py::object fn = py::reinterpret_borrow<py::object>(f);
  py::gil_scoped_release release;
  return nn::assert_equivariant<T>(
      [&](const core::Variable<T>& v, const graph::Graph& h) {
        py::gil_scoped_acquire acquire;
        core::Tensor<T> copy = v.value();  // a copy: Python may keep the array
        py::object y = fn(to_numpy(std::move(copy)), h);
        return core::Variable<T>(to_tensor<T>(as_array(y), "the function's output"));
      },
      xt, g, in, out, options);
}

void require_permutation(const std::vector<int64_t>& p, const char* what) {
  std::vector<bool> seen(p.size(), false);
  for (int64_t v : p) {
    if (v < 0 || v >= int64_t(p.size()) || seen[std::size_t(v)])
      throw py::value_error(std::string(what) + " must be a permutation of 0.." +
                            std::to_string(int64_t(p.size()) - 1));
    seen[std::size_t(v)] = true;
  }
}

}  // namespace

void bind_toolkit(py::module_& m) {
  bind_toolkit_layers<float>(m, "");
  bind_toolkit_layers<double>(m, "64");

  nn::register_architecture<SequentialModel>(kSequentialArch);

  py::class_<nn::EquivarianceResult>(m, "EquivarianceResult",
                                     "The largest relative errors of assert_equivariant's checks")
      .def_readonly("frame_error", &nn::EquivarianceResult::frame_error)
      .def_readonly("permutation_error", &nn::EquivarianceResult::permutation_error)
      .def_readonly("tolerance", &nn::EquivarianceResult::tolerance)
      .def_property_readonly("max_error", &nn::EquivarianceResult::max_error)
      .def("__repr__", [](const nn::EquivarianceResult& r) {
        return "EquivarianceResult(frame_error=" + number_text(r.frame_error) +
               ", permutation_error=" + number_text(r.permutation_error) +
               ", tolerance=" + number_text(r.tolerance) + ")";
      });

  m.def(
      "_assert_equivariant",
      [](py::handle f, py::handle x, const graph::Graph& g, const graph::RotationOrders& in,
         const graph::RotationOrders& out, int trials, uint64_t seed, double tolerance, bool frames,
         bool permutations) {
        if (trials < 1) throw py::value_error("assert_equivariant: trials must be >= 1");
        nn::EquivarianceOptions o;
        o.trials = trials;
        o.seed = seed;
        o.tolerance = tolerance;
        o.frames = frames;
        o.permutations = permutations;
        py::array a = as_array(x);
        if (py::isinstance<py::array_t<float>>(a))
          return equivariance_of<float>(f, a, g, in, out, o);
        if (py::isinstance<py::array_t<double>>(a))
          return equivariance_of<double>(f, a, g, in, out, o);
        if (py::isinstance<py::array_t<cfloat>>(a))
          return equivariance_of<cfloat>(f, a, g, in, out, o);
        if (py::isinstance<py::array_t<cdouble>>(a))
          return equivariance_of<cdouble>(f, a, g, in, out, o);
        throw py::type_error(
            "assert_equivariant: x must be float32, float64, complex64 or "
            "complex128, got " +
            dtype_string_of(a));
      },
      py::arg("f"), py::arg("x"), py::arg("graph"), py::arg("in_orders"), py::arg("out_orders"),
      py::arg("trials"), py::arg("seed"), py::arg("tolerance"), py::arg("frames"),
      py::arg("permutations"), "nn::assert_equivariant (use cvgnn.assert_equivariant)");
  m.def(
      "permute_graph",
      [](const graph::Graph& g, py::handle permutation, py::handle edge_order) {
        const std::vector<int64_t> p = to_index(permutation, "permutation", g.num_nodes());
        const std::vector<int64_t> e = to_index(edge_order, "edge_order", g.num_edges());
        require_permutation(p, "permutation");
        require_permutation(e, "edge_order");
        return nn::permute_graph(g, p, e);
      },
      py::arg("graph"), py::arg("permutation"), py::arg("edge_order"),
      "The graph relabelled by `permutation` (node i becomes permutation[i]) with edge k being "
      "old edge edge_order[k]; frames and edge attributes follow");
}

}  // namespace cvgnn::python
