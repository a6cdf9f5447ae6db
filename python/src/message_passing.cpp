// Layers written in Python on the library's message-passing base (nn/framework/
// message_passing.h): a Python subclass of cvgnn.MessagePassing defines message(edges) (and,
// optionally, update and forward) in Python and returns the library's lazy message forms, so the
// aggregation still runs as the fused C++ kernel. The classes, per feature type:
//   MessagePassing / MessagePassing64           complex features, float32 / float64
//   RealMessagePassing / RealMessagePassing64   real features
// with their Message and EdgeInputs classes of the same suffixes. message() is called once per
// forward, on the calling thread, with the GIL taken back for it.
#include <cvgnn/core/error.h>
#include <cvgnn/graph/conditioned_aggregation.h>
#include <cvgnn/nn/framework/message.h>
#include <cvgnn/nn/framework/message_passing.h>

#include "bindings.h"
#include "nn_bindings.h"

namespace cvgnn::python {

namespace {

nn::Aggregation aggregation_arg(const std::string& s) {
  for (nn::Aggregation a : {nn::Aggregation::kSum, nn::Aggregation::kMean, nn::Aggregation::kMax,
                            nn::Aggregation::kMin, nn::Aggregation::kSoftmax})
    if (s == nn::aggregation_name(a)) return a;
  throw py::value_error(
      "aggregation must be \"sum\", \"mean\", \"max\", \"min\" or \"softmax\", got \"" + s + "\"");
}

// The Python names of the classes for element type T.
template <class T>
std::string class_name(const std::string& base) {
  using R = core::real_t<T>;
  const std::string suffix = std::is_same_v<R, double> ? "64" : "";
  return (core::is_complex_v<T> ? "" : "Real") + base + suffix;
}

// What message() sees, valid only while message() runs: the library's EdgeInputs refer to the
// forward's graph and features. Afterwards every method raises instead of reading freed memory.
template <class T>
struct EdgeInputsHandle {
  const nn::EdgeInputs<T>* edges = nullptr;
  const nn::EdgeInputs<T>& get() const {
    if (!edges)
      throw py::value_error(class_name<T>("EdgeInputs") +
                            " used after message() returned (it is valid only inside message)");
    return *edges;
  }
};

template <class T>
const core::Variable<T>& variable_of(py::handle obj, const std::string& what) {
  if (!py::isinstance<PyVariable>(obj))
    throw py::type_error(what + " must be a cvgnn.Variable of dtype " + dtype_string<T>() +
                         ", got " + py::repr(obj).cast<std::string>());
  return get_variable<T>(obj.cast<const PyVariable&>(), what);
}

// The library's MessagePassing with its virtual functions dispatched to Python.
template <class R, class T>
class PythonMessagePassing : public nn::MessagePassing<R, T> {
 public:
  using Base = nn::MessagePassing<R, T>;
  using Base::Base;

  core::Variable<T> run_propagate(const graph::Graph& graph, const core::Variable<T>& x,
                                  const graph::RotationOrders& orders) const {
    return this->propagate(graph, x, orders);
  }
  template <class V>
  core::Variable<V> add_parameter(std::string name, core::Tensor<V> value) {
    return this->register_parameter(std::move(name), std::move(value));
  }
  void add_module(std::string name, nn::Module<R>& child) {
    this->register_module(std::move(name), child);
  }

  core::Variable<T> forward(const core::Variable<T>& x, const graph::Graph& graph) const override {
    {
      py::gil_scoped_acquire gil;
      py::function f = py::get_override(this, "forward");
      if (f) {
        py::object y = f(wrap(x), py::cast(graph, py::return_value_policy::copy));
        return variable_of<T>(y, class_name<T>("MessagePassing") + ".forward's result");
      }
    }
    return Base::forward(x, graph);
  }

  core::Variable<T> update(const core::Variable<T>& aggregated, const core::Variable<T>& x,
                           const graph::Graph& graph) const override {
    {
      py::gil_scoped_acquire gil;
      py::function f = py::get_override(this, "update");
      if (f) {
        py::object y = f(wrap(aggregated), wrap(x), py::cast(graph, py::return_value_policy::copy));
        return variable_of<T>(y, class_name<T>("MessagePassing") + ".update's result");
      }
    }
    return Base::update(aggregated, x, graph);
  }

 protected:
  nn::Message<T> message(const nn::EdgeInputs<T>& edges) const override {
    py::gil_scoped_acquire gil;
    py::function f = py::get_override(this, "message");
    if (!f)
      throw core::Error(class_name<T>("MessagePassing") +
                        ": the subclass defines no message(self, edges)");
    auto handle = std::make_shared<EdgeInputsHandle<T>>();
    handle->edges = &edges;
    struct Expire {
      EdgeInputsHandle<T>& h;
      ~Expire() { h.edges = nullptr; }
    } expire{*handle};
    py::object result = f(handle);
    if (!py::isinstance<nn::Message<T>>(result))
      throw py::type_error(class_name<T>("MessagePassing") + ".message must return a " +
                           class_name<T>("Message") + " (from edges.rotated_x_j(), " +
                           class_name<T>("Message") + ".edges(...), ...), got " +
                           py::repr(result).cast<std::string>());
    return result.cast<nn::Message<T>>();
  }
};

template <class R, class T>
void bind_message_passing_for(py::module_& m) {
  using Message = nn::Message<T>;
  using Handle = EdgeInputsHandle<T>;
  using Layer = PythonMessagePassing<R, T>;
  using graph::RotationOrders;
  const std::string message_name = class_name<T>("Message");

  py::class_<Message>(m, message_name.c_str(), R"doc(
A message of a MessagePassing layer: lazy (the sender's values rotated into the receiver's frame,
aggregated by a fused kernel without an [E, C] tensor) or explicit edge values [E, C]; optionally
weighted per edge and head, or scored for a softmax aggregation. Returned by message().)doc")
      .def_static(
          "rotated_source",
          [](const PyVariable& values, py::handle orders) {
            return Message::rotated_source(get_variable<T>(values, "values"),
                                           orders_from(orders, "orders"));
          },
          py::arg("values"), py::arg("orders"),
          "m_e = rot_ij^k values_j for node values [N, C] of the given orders (lazy)")
      .def_static(
          "edges",
          [](const PyVariable& values, py::handle orders) {
            return Message::edges(get_variable<T>(values, "edge values"),
                                  orders_from(orders, "orders"));
          },
          py::arg("values"), py::arg("orders"),
          "m_e = values[e], an [E, C] tensor already in the receiver's frame")
      .def_static(
          "rotated_product",
          [](const PyVariable& a, py::handle a_orders, const PyVariable& b, py::handle b_orders) {
            return Message::rotated_product(
                get_variable<T>(a, "a"), orders_from(a_orders, "a_orders"), get_variable<T>(b, "b"),
                orders_from(b_orders, "b_orders"));
          },
          py::arg("a"), py::arg("a_orders"), py::arg("b"), py::arg("b_orders"),
          "m_e = (rot^ka a_j) (rot^kb b_j), of orders ka + kb (lazy)")
      .def(
          "weighted",
          [](const Message& msg, const PyVariable& w) {
            return msg.weighted(get_variable<R>(w, "weights"));
          },
          py::arg("weights"), "Scales head h of edge e by weights[e, h] ([E, H], order 0)")
      .def(
          "weighted",
          [](const Message& msg, const PyVariable& w, const std::string& constant_key) {
            return msg.weighted(get_variable<R>(w, "weights"), constant_key);
          },
          py::arg("weights"), py::arg("constant_key"),
          "The same for weights that are a constant of the graph (Graph.constant under "
          "constant_key): the aggregation keeps what it builds from them with the graph")
      .def(
          "scored",
          [](const Message& msg, const PyVariable& s) {
            return msg.scored(get_variable<R>(s, "scores"));
          },
          py::arg("scores"), "Attention logits [E, H] for a softmax aggregation (order 0)")
      .def(
          "scored_additive",
          [](const Message& msg, const PyVariable& logits, double slope) {
            return msg.scored_additive(get_variable<R>(logits, "logits"), slope);
          },
          py::arg("logits"), py::arg("negative_slope") = 0.2,
          "GAT's logits leaky_relu(a_j + b_i) from per-node terms [N, 2H] (a | b), in one kernel")
      .def(
          "scored_additive",
          [](const Message& msg, const PyVariable& source, const PyVariable& target, double slope) {
            return msg.scored_additive(get_variable<R>(source, "source_logits"),
                                       get_variable<R>(target, "target_logits"), slope);
          },
          py::arg("source_logits"), py::arg("target_logits"), py::arg("negative_slope") = 0.2)
      .def_property_readonly("orders", &Message::orders)
      .def_property_readonly("channels", &Message::channels)
      .def_property_readonly("is_lazy", &Message::is_lazy)
      .def_property_readonly("is_scored", &Message::is_scored);

  py::class_<Handle, std::shared_ptr<Handle>> edge_inputs(m, class_name<T>("EdgeInputs").c_str(),
                                                          R"doc(
What message(edges) sees: the graph, the propagated features x and per-edge gathers of them.
Valid only while message() runs.)doc");
  edge_inputs
      .def_property_readonly(
          "graph",
          [](const Handle& h) { return py::cast(h.get().graph(), py::return_value_policy::copy); })
      .def_property_readonly("x", [](const Handle& h) { return wrap(h.get().x()); })
      .def_property_readonly("orders", [](const Handle& h) { return h.get().orders(); })
      .def_property_readonly("num_edges", [](const Handle& h) { return h.get().num_edges(); })
      .def_property_readonly("num_nodes",
                             [](const Handle& h) { return h.get().graph().num_nodes(); })
      .def(
          "rotated_x_j", [](const Handle& h) { return h.get().rotated_x_j(); },
          "Lazy rot_ij^k x_j (the fused path)")
      .def(
          "x_i", [](const Handle& h) { return wrap(h.get().x_i()); },
          "The receiver's row per edge, [E, C]")
      .def(
          "x_j_rotated", [](const Handle& h) { return wrap(h.get().x_j_rotated()); },
          "The sender's row rotated into the receiver's frame, [E, C]")
      .def(
          "gather_source_rotated",
          [](const Handle& h, const PyVariable& v, py::handle orders) {
            return wrap(h.get().gather_source_rotated(get_variable<T>(v, "node_values"),
                                                      orders_from(orders, "orders")));
          },
          py::arg("node_values"), py::arg("orders"))
      .def(
          "gather_target",
          [](const Handle& h, const PyVariable& v) {
            return std::visit(
                [&](const auto& x) -> PyVariable { return wrap(h.get().gather_target(x)); }, v.v);
          },
          py::arg("node_values"), "Rows of any node tensor per edge: the receiver's")
      .def(
          "gather_source",
          [](const Handle& h, const PyVariable& v) {
            return std::visit(
                [&](const auto& x) -> PyVariable { return wrap(h.get().gather_source(x)); }, v.v);
          },
          py::arg("node_values"),
          "Rows of any node tensor per edge: the sender's, in its own frame (combine only "
          "order-0 channels of it freely)")
      .def(
          "edge_attributes", [](const Handle& h) { return wrap(h.get().edge_attributes()); },
          "The graph's edge attributes [E, D] in the receiver's frame")
      .def("source_in_degree", [](const Handle& h) { return wrap(h.get().source_in_degree()); })
      .def("target_in_degree", [](const Handle& h) { return wrap(h.get().target_in_degree()); });
  if constexpr (core::is_complex_v<T>)
    edge_inputs.def(
        "conditioned_x_j",
        [](const Handle& h, py::handle powers, int64_t column, py::object weights) {
          const nn::EdgeInputs<T>& e = h.get();
          core::Variable<T> u;
          if (!weights.is_none())
            u = get_variable<T>(weights.cast<const PyVariable&>(), "complex_weights");
          return e.conditioned_x_j(
              graph::unit_attribute_powers(e.graph(), column, orders_from(powers, "powers")), u);
        },
        py::arg("powers"), py::arg("column") = 0, py::arg("complex_weights") = py::none(),
        "Lazy u_e Y_p(r_e) rot_ij^k x_j: x_j times powers p of the unit vector r_e of edge "
        "attribute `column` (powers: RotationOrders of dim C, e.g. \"2x1+2x-1\"; Y_p = r^p, or "
        "conj(r)^-p for p < 0), optionally times complex per-edge weights u [E, H]; of orders "
        "conditioned_orders(orders, powers, attribute order)");

  py::class_<Layer, nn::GraphLayer<R, T>, Holder<Layer>>(m, class_name<T>("MessagePassing").c_str(),
                                                         R"doc(
The message-passing base for layers written in Python (PyTorch Geometric's vocabulary):

    class MyConv(cvgnn.MessagePassing):
        def __init__(self):
            super().__init__(aggregation="mean", in_orders="3x1", out_orders="3x1")
            self.w = self.register_parameter("w", np.ones((1, 1), np.float32))
        def message(self, edges):                      # edges: EdgeInputs
            return edges.rotated_x_j()                 # a Message; lazy forms stay fused
        def update(self, aggregated, x, graph):        # optional (default: aggregated)
            return aggregated

forward(x, graph) propagates x (override it to transform first, calling
self.propagate(graph, h, orders)). aggregation: sum, mean, max, min or softmax.)doc")
      .def(
          py::init([](const std::string& aggregation, py::handle in_orders, py::handle out_orders) {
            const RotationOrders in = orders_from(in_orders, "in_orders");
            const RotationOrders out =
                out_orders.is_none() ? in : orders_from(out_orders, "out_orders");
            return std::make_shared<Layer>(aggregation_arg(aggregation), in, out);
          }),
          py::arg("aggregation") = "sum", py::arg("in_orders"), py::arg("out_orders") = py::none())
      .def(
          "propagate",
          [](const Layer& self, const graph::Graph& g, py::handle x,
             py::handle orders) -> py::object {
            // A Variable in, a Variable out; an array in, an array out without a recorded graph:
            // the convention of every forward (forward_any), with message() taking the GIL back.
            struct Propagation {
              const Layer& layer;
              RotationOrders orders;
              core::Variable<T> forward(const core::Variable<T>& v,
                                        const graph::Graph& graph) const {
                return layer.run_propagate(graph, v, orders);
              }
            };
            return forward_any<T>(
                Propagation{self,
                            orders.is_none() ? self.in_orders() : orders_from(orders, "orders")},
                x, g);
          },
          py::arg("graph"), py::arg("x"), py::arg("orders") = py::none(),
          "message -> aggregate -> update for x (of the layer's in_orders, or of `orders`)")
      .def(
          "register_parameter",
          [](Layer& self, const std::string& name, py::handle value) -> PyVariable {
            py::array a = as_array(value);
            if (py::isinstance<py::array_t<R>>(a))
              return wrap(self.template add_parameter<R>(name, to_tensor<R>(a, name)));
            if (py::isinstance<py::array_t<std::complex<R>>>(a))
              return wrap(self.template add_parameter<std::complex<R>>(
                  name, to_tensor<std::complex<R>>(a, name)));
            throw py::type_error("register_parameter: \"" + name + "\" must have dtype " +
                                 dtype_string<R>() + " or " + dtype_string<std::complex<R>>() +
                                 " (the layer's precision), got " + dtype_string_of(a));
          },
          py::arg("name"), py::arg("value"),
          "Registers a parameter (a copy of the array) and returns its Variable; it is then in "
          "named_parameters(), optimizers and model files")
      .def(
          "register_module",
          [](Layer& self, const std::string& name, nn::Module<R>& child) {
            self.add_module(name, child);
          },
          py::arg("name"), py::arg("module"), py::keep_alive<1, 3>(),
          "Registers a child module (a cvgnn layer): its parameters become \"name.<param>\"")
      .def_property_readonly("in_orders", &Layer::in_orders)
      .def_property_readonly("out_orders", &Layer::out_orders)
      .def_property_readonly("aggregation", [](const Layer& self) {
        return nn::aggregation_name(self.aggregation());
      });
}

}  // namespace

void bind_message_passing(py::module_& m) {
  bind_message_passing_for<float, cfloat>(m);
  bind_message_passing_for<double, cdouble>(m);
  bind_message_passing_for<float, float>(m);
  bind_message_passing_for<double, double>(m);
}

}  // namespace cvgnn::python
