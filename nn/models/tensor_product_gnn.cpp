#include "cvgnn/nn/models/tensor_product_gnn.h"

#include <algorithm>
#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/core/ops.h"

namespace cvgnn::nn {

namespace {

const char* kKnownOptions[] = {"in_orders", "edge_orders", "cutoff", "basis", "max_power", "seed"};

void check_spec(const ModelSpec& s) {
  if (s.arch != "tensor_product")
    throw core::Error("a \"tensor_product\" model cannot be built from a \"" + s.arch + "\" spec");
  if (s.in <= 0 || s.width <= 0 || s.out <= 0 || s.layers < 1 || s.layers > 64 || s.width > 4096)
    throw core::Error(
        "TensorProductGNN: sizes must be positive, width <= 4096 and layers in "
        "[1, 64], got " +
        s.to_string());
  for (const auto& [key, value] : s.options) {
    bool known = false;
    for (const char* k : kKnownOptions) known = known || key == k;
    if (!known)
      throw core::Error("TensorProductGNN: unknown spec option \"" + key +
                        "\" (in_orders, edge_orders, cutoff, basis, max_power, seed)");
  }
}

graph::RotationOrders orders_option(const ModelSpec& s, const char* key,
                                    const graph::RotationOrders& fallback) {
  if (!s.options.count(key)) return fallback;
  return graph::RotationOrders::parse(s.string(key));
}

}  // namespace

template <class R>
TensorProductGNN<R>::TensorProductGNN(const ModelSpec& spec) : spec_(spec) {
  check_spec(spec_);
  in_orders_ = orders_option(spec_, "in_orders", graph::RotationOrders::uniform(spec_.in, 1));
  edge_orders_ = orders_option(spec_, "edge_orders", graph::RotationOrders::uniform(1, 1));
  if (in_orders_.dim() != spec_.in)
    throw core::Error("TensorProductGNN: in_orders " + in_orders_.to_string() + " has " +
                      std::to_string(in_orders_.dim()) + " channels, the spec's in is " +
                      std::to_string(spec_.in));
  if (edge_orders_.dim() < 1 || edge_orders_.order(0) != 1)
    throw core::Error(
        "TensorProductGNN: edge attribute column 0 must be the relative position "
        "(order 1), got edge_orders " +
        edge_orders_.to_string());
  TensorProductOptions options;
  options.aggregation = Aggregation::kSum;
  options.max_power = static_cast<int>(spec_.integer("max_power", 2));
  options.radial.cutoff = spec_.number("cutoff", 1.0);
  options.radial.count = spec_.integer("basis", 8);
  options.radial.check();
  for (int64_t c = 1; c < edge_orders_.dim(); ++c)
    if (edge_orders_.order(c) == 0) options.invariant_columns.push_back(c);
  core::Generator gen(static_cast<uint64_t>(spec_.integer("seed", 0)));
  const graph::RotationOrders hidden({{spec_.width, 0}, {spec_.width, 1}});
  const graph::RotationOrders out = graph::RotationOrders::uniform(spec_.out, 1);
  graph::RotationOrders in = in_orders_;
  for (int64_t l = 0; l < spec_.layers; ++l) {
    const graph::RotationOrders& o = l + 1 == spec_.layers ? out : hidden;
    convs.push_back(std::make_unique<SO2TensorProductConv<R>>(in, o, gen, options));
    this->register_module("conv" + std::to_string(l), *convs.back());
    // The agent's own term, when each output order has input channels of that order (a first
    // layer on order-1 features alone has none for the hidden order-0 channels: then the
    // messages make them).
    bool own_orders = true;
    const std::vector<int> have = in.distinct_orders();
    for (int k : o.distinct_orders())
      own_orders = own_orders && std::find(have.begin(), have.end(), k) != have.end();
    self_terms.push_back(own_orders ? std::make_unique<EquivariantLinear<R>>(in, o, gen) : nullptr);
    if (own_orders) this->register_module("self" + std::to_string(l), *self_terms.back());
    if (l + 1 < spec_.layers) {
      gates.push_back(std::make_unique<NormGate<R>>(o));
      this->register_module("gate" + std::to_string(l), *gates.back());
    }
    in = o;
  }
}

template <class R>
core::Variable<std::complex<R>> TensorProductGNN<R>::forward(const core::Variable<C>& x,
                                                             const graph::Graph& graph) const {
  if (x.value().shape() != core::Shape{graph.num_nodes(), spec_.in})
    throw core::Error("TensorProductGNN: features " + x.value().shape().to_string() +
                      " for a graph of " + std::to_string(graph.num_nodes()) + " nodes and in " +
                      std::to_string(spec_.in));
  check_finite_features(x.value(), "TensorProductGNN");
  if (!graph.has_edge_attributes() || graph.edge_attribute_orders() != edge_orders_)
    throw core::Error("TensorProductGNN: the graph's edge attributes must have the orders " +
                      edge_orders_.to_string() + " (spec option edge_orders), got " +
                      (graph.has_edge_attributes()
                           ? "\"" + graph.edge_attribute_orders().to_string() + "\""
                           : std::string("none")));
  core::Variable<C> h = x;
  for (size_t l = 0; l < convs.size(); ++l) {
    h = self_terms[l] ? core::add(convs[l]->forward(h, graph), self_terms[l]->forward(h))
                      : convs[l]->forward(h, graph);
    if (l < gates.size()) h = gates[l]->forward(h);
  }
  return h;
}

template class TensorProductGNN<float>;
template class TensorProductGNN<double>;

}  // namespace cvgnn::nn
