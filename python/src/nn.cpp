// Bindings of nn/: the class tree (Module, ComplexLayer / RealLayer, GraphModel), the paper's two
// models (float32 and float64) and their layers, model specs, the architecture registry, model
// files of any registered architecture, the per-agent runtime of any chain model, optimizers and
// a training step. The toolkit's equivariant layers and Sequential are in toolkit.cpp.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>

#include <cvgnn/core/error.h>
#include <cvgnn/nn/agents/agent_runtime.h>
#include <cvgnn/nn/io/model_file.h>
#include <cvgnn/nn/io/model_registry.h>
#include <cvgnn/nn/models/paper_models.h>
#include <cvgnn/nn/optim/loss.h>
#include <cvgnn/nn/optim/optimizer.h>

#include "exclusive_use.h"
#include "nn_bindings.h"

namespace cvgnn::python {

// Sizes a Python constructor accepts before the library's own checks (which may be tighter):
// what keeps an int from overflowing the C++ sizes.
constexpr int64_t kMaxChannels = int64_t(1) << 24;
constexpr int64_t kMaxModelLayers = 4096;

namespace {

nn::ModelMetadata metadata_from(py::handle obj) {
  return spec_values_from(obj, "metadata");
}

// A ModelSpec argument: a ModelSpec or a dict with the keys of a model file's "spec".
nn::ModelSpec spec_from(py::handle obj) {
  if (py::isinstance<nn::ModelSpec>(obj)) return obj.cast<nn::ModelSpec>();
  if (!py::isinstance<py::dict>(obj))
    throw py::type_error("spec must be a ModelSpec or a dict, got " +
                         py::repr(obj).cast<std::string>());
  py::dict d = obj.cast<py::dict>();
  for (auto item : d) {
    const std::string key = py::str(item.first).cast<std::string>();
    if (key != "arch" && key != "in" && key != "out" && key != "width" && key != "layers" &&
        key != "options")
      throw py::value_error("spec: unknown key \"" + key +
                            "\" (keys: arch, in, out, width, layers, options)");
  }
  if (!d.contains("arch") || !d.contains("in") || !d.contains("out"))
    throw py::value_error("spec needs \"arch\", \"in\" and \"out\"");
  auto get = [&](const char* k) { return d.contains(k) ? d[k].cast<int64_t>() : int64_t(0); };
  return nn::ModelSpec(
      d["arch"].cast<std::string>(), get("in"), get("width"), get("layers"), get("out"),
      spec_values_from(d.contains("options") ? py::object(d["options"]) : py::object(py::none()),
                       "options"));
}

py::dict spec_dict(const nn::ModelSpec& s) {
  py::dict d;
  d["arch"] = s.arch;
  d["in"] = s.in;
  d["width"] = s.width;
  d["layers"] = s.layers;
  d["out"] = s.out;
  d["options"] = spec_values_dict(s.options);
  return d;
}

bool spec_equals(const nn::ModelSpec& a, const nn::ModelSpec& b) {
  return a.arch == b.arch && a.in == b.in && a.out == b.out && a.width == b.width &&
         a.layers == b.layers && a.options == b.options;
}

nn::ModelRequirements requirements(py::handle in, py::handle out, py::handle complex_features) {
  nn::ModelRequirements r;
  if (!in.is_none()) r.in = in.cast<int64_t>();
  if (!out.is_none()) r.out = out.cast<int64_t>();
  if (!complex_features.is_none()) r.complex_features = complex_features.cast<bool>();
  return r;
}

template <class R>
PyVariable wrap_parameter(const nn::Parameter<R>& p) {
  return std::visit([](const auto& v) { return wrap(v); }, p);
}

// ---- optimizers -------------------------------------------------------------------------------

struct PyOptimizer {
  std::variant<std::unique_ptr<nn::Optimizer<float>>, std::unique_ptr<nn::Optimizer<double>>> opt;
  virtual ~PyOptimizer() = default;
  template <class F>
  auto visit(F&& f) {
    return std::visit([&](auto& o) { return f(*o); }, opt);
  }
};
struct PyAdam : PyOptimizer {};
struct PySGD : PyOptimizer {};

template <class R>
nn::Optimizer<R>& optimizer_of(PyOptimizer& o, const std::string& what) {
  if (auto* p = std::get_if<std::unique_ptr<nn::Optimizer<R>>>(&o.opt)) return **p;
  throw py::type_error(what + ": the optimizer's parameters are not " + precision_name<R>());
}

// The parameters of a list of Variables or of a model (anything with .parameters()), all of one
// real precision. Returns float parameters in `f` or double ones in `d`.
void collect_parameters(py::handle params, std::vector<nn::Parameter<float>>& f,
                        std::vector<nn::Parameter<double>>& d) {
  py::object list = py::hasattr(params, "parameters") ? params.attr("parameters")()
                                                      : py::reinterpret_borrow<py::object>(params);
  for (py::handle item : list) {
    if (!py::isinstance<PyVariable>(item))
      throw py::type_error("optimizer parameters must be cvgnn.Variable objects or a model");
    const PyVariable& pv = item.cast<const PyVariable&>();
    std::visit(
        [&](const auto& v) {
          using T = typename std::decay_t<decltype(v.value())>::value_type;
          if (!v.requires_grad()) throw py::value_error("optimizer parameters must require grad");
          if constexpr (std::is_same_v<core::real_t<T>, float>)
            f.push_back(v);
          else
            d.push_back(v);
        },
        pv.v);
  }
  if (!f.empty() && !d.empty())
    throw py::type_error("optimizer parameters mix float32 and float64 precision");
  if (f.empty() && d.empty()) throw py::value_error("optimizer got no parameters");
}

// ---- models -----------------------------------------------------------------------------------

template <class R>
using VarSlot = std::variant<core::Variable<R>*, core::Variable<std::complex<R>>*>;

// The members behind each named parameter, so that a scratch copy of a model can run on
// Variables the caller supplies (forward_with).
template <class R>
std::map<std::string, VarSlot<R>> member_slots(nn::InvariantGNN<R>& m) {
  std::map<std::string, VarSlot<R>> s;
  for (std::size_t l = 0; l < m.convs.size(); ++l)
    s["convs." + std::to_string(l) + ".weight"] = &m.convs[l]->weight;
  for (std::size_t l = 0; l < m.activations.size(); ++l) {
    s["activations." + std::to_string(l) + ".bias"] = &m.activations[l]->bias;
    s["activations." + std::to_string(l) + ".phase"] = &m.activations[l]->phase;
  }
  return s;
}
template <class R>
std::map<std::string, VarSlot<R>> member_slots(nn::BaselineGNN<R>& m) {
  std::map<std::string, VarSlot<R>> s;
  for (std::size_t l = 0; l < m.convs.size(); ++l) {
    s["convs." + std::to_string(l) + ".weight"] = &m.convs[l]->weight;
    s["convs." + std::to_string(l) + ".bias"] = &m.convs[l]->bias;
  }
  return s;
}

template <class M>
std::unique_ptr<M> same_architecture(const nn::ModelSpec& s) {
  core::Generator gen(0);
  return std::make_unique<M>(s.width, s.layers, gen, s.in, s.out);
}

// Points the scratch model's members at the caller's Variables (named_parameters order).
template <class M, class R>
void adopt_parameters(M& scratch, const py::list& params) {
  const auto named = scratch.named_parameters();
  if (params.size() != named.size())
    throw py::value_error("forward_with: expected " + std::to_string(named.size()) +
                          " parameters, got " + std::to_string(params.size()));
  auto slots = member_slots(scratch);
  for (std::size_t k = 0; k < named.size(); ++k) {
    const std::string& name = named[k].name;
    const PyVariable& given = params[k].cast<const PyVariable&>();
    std::visit(
        [&](auto* member) {
          using T = typename std::decay_t<decltype(member->value())>::value_type;
          const core::Variable<T>& v = get_variable<T>(given, "parameter " + name);
          if (v.shape() != member->shape())
            throw py::value_error("parameter " + name + " must have shape " +
                                  member->shape().to_string() + ", got " + v.shape().to_string());
          *member = v;
        },
        slots.at(name));
  }
}

// A training step with an optimizer that holds none of the model's parameters would change
// nothing and report a falling loss never: refused.
template <class R>
void require_optimizer_of(const nn::Module<R>& model, const nn::Optimizer<R>& opt,
                          const char* what) {
  auto node_of = [](const nn::Parameter<R>& p) {
    return std::visit([](const auto& v) -> const void* { return v.node(); }, p);
  };
  std::vector<const void*> own;
  for (const auto& p : opt.parameters()) own.push_back(node_of(p));
  for (const auto& p : model.parameters())
    if (std::find(own.begin(), own.end(), node_of(p)) != own.end()) return;
  throw py::value_error(std::string(what) +
                        ": the optimizer holds none of this model's parameters (build it from "
                        "this model: cvgnn.Adam(model, ...))");
}

// The model and the optimizer held for a whole training call (ExclusiveUse).
struct TrainingUse {
  TrainingUse(const void* model, const void* optimizer, const char* call)
      : model_use(model, "model", call, Access::Write),
        optimizer_use(optimizer, "Optimizer", call, Access::Write) {}
  ExclusiveUse model_use, optimizer_use;
};

template <class T, class M>
double train_step(const M& model, nn::Optimizer<core::real_t<T>>& opt, core::Tensor<T> x,
                  const graph::Graph& g, core::Tensor<T> target) {
  opt.zero_grad();
  core::Variable<T> y = model.forward(core::Variable<T>(std::move(x)), g);
  core::Variable<core::real_t<T>> loss;
  if constexpr (core::is_complex_v<T>)
    loss = nn::mean_squared_modulus(y, core::Variable<T>(std::move(target)));
  else
    loss = nn::mean_squared_norm(y, core::Variable<T>(std::move(target)));
  loss.backward();
  opt.step();
  return static_cast<double>(loss.value().item());
}

// Module<R>: parameters, modes and the precision every layer and model has.
template <class R>
void bind_module(py::module_& m, const std::string& suffix) {
  using M = nn::Module<R>;
  py::class_<M, Holder<M>>(m, ("Module" + suffix).c_str(),
                           "Base of every layer and model: parameters and train / eval mode")
      .def(
          "named_parameters",
          [](const M& self) {
            py::list out;
            for (const auto& np : self.named_parameters())
              out.append(py::make_tuple(np.name, wrap_parameter<R>(np.parameter)));
            return out;
          },
          "(name, Variable) pairs in the order of model files and optimizers; the Variables share "
          "the module's parameters (their .value views are the weights)")
      .def("parameters",
           [](const M& self) {
             py::list out;
             for (const auto& p : self.parameters()) out.append(wrap_parameter<R>(p));
             return out;
           })
      .def_property_readonly("parameter_count", &M::parameter_count)
      .def("zero_grad",
           [](M& self) {
             ExclusiveUse use(&self, "model", "zero_grad", Access::Write);
             py::gil_scoped_release release;
             std::unique_lock graphs(autodiff_mutex());
             self.zero_grad();
           })
      .def("train", &M::train, py::arg("on") = true)
      .def("eval", &M::eval)
      .def_property_readonly("is_training", &M::is_training)
      .def_property_readonly("precision", [](const M&) { return precision_name<R>(); })
      .def(
          "load_parameters",
          [](M& self, const FilePath& path) {
            ExclusiveUse use(&self, "model", "load_parameters", Access::Write);
            py::gil_scoped_release release;
            nn::load_parameters<R>(self, path.value);
          },
          py::arg("path"),
          "Copies the parameters of a model file into this module (names, dtypes and shapes must "
          "be exactly this module's; no registry needed)");
}

// GraphLayer<R, T>: one stage y = f(x, G) (ComplexLayer: complex features, RealLayer: real).
template <class R, class T>
void bind_graph_layer(py::module_& m, const std::string& name) {
  using L = nn::GraphLayer<R, T>;
  py::class_<L, nn::Module<R>, Holder<L>>(m, name.c_str(), R"doc(
A graph layer y = f(x, G): x [N, in_channels] -> [N, out_channels]. forward(x, graph) takes a
NumPy array (returns one) or a Variable (returns a differentiable Variable).)doc")
      .def("forward", &layer_forward<T, L>, py::arg("x"), py::arg("graph"))
      .def("__call__", &layer_forward<T, L>, py::arg("x"), py::arg("graph"))
      .def_property_readonly("in_channels", &L::in_channels)
      .def_property_readonly("out_channels", &L::out_channels)
      .def_property_readonly("uses_neighbours", &L::uses_neighbours)
      .def_property_readonly("complex_features", [](const L&) { return core::is_complex_v<T>; });
}

template <class R>
py::object graph_model_forward(const nn::GraphModel<R>& model, py::handle x,
                               const graph::Graph& g) {
  if (model.complex_features()) return forward_any<std::complex<R>>(model, x, g);
  return forward_any<R>(model, x, g);
}

template <class R>
double graph_model_train_step(const nn::GraphModel<R>& model, nn::Optimizer<R>& o, py::handle x,
                              const graph::Graph& g, py::handle target) {
  const nn::ModelSpec s = model.spec();
  auto run = [&](auto t) {
    using T = decltype(t);
    core::Tensor<T> xt = to_tensor<T>(x, "x", {g.num_nodes(), s.in});
    core::Tensor<T> yt = to_tensor<T>(target, "target", {g.num_nodes(), s.out});
    py::gil_scoped_release release;
    std::shared_lock graphs(autodiff_mutex());
    return train_step<T>(model, o, std::move(xt), g, std::move(yt));
  };
  return model.complex_features() ? run(std::complex<R>{}) : run(R{});
}

template <class R>
py::array run_agents_any(const nn::GraphModel<R>& model, py::handle x, const graph::Graph& g) {
  auto run = [&](auto t) -> py::array {
    using T = decltype(t);
    core::Tensor<T> xt = to_tensor<T>(x, "x", {g.num_nodes(), model.in_channels()});
    core::Tensor<T> y;
    {
      py::gil_scoped_release release;
      // The per-agent runtime runs the stages, not GraphModel::forward: the same input check.
      nn::check_finite_features(xt, "run_agents: " + model.spec().to_string());
      y = nn::run_agents<R, T>(model, xt, g);
    }
    return to_numpy(std::move(y));
  };
  return model.complex_features() ? run(std::complex<R>{}) : run(R{});
}

template <class R>
void bind_graph_model(py::module_& m, const std::string& suffix) {
  using G = nn::GraphModel<R>;
  py::class_<G, nn::Module<R>, Holder<G>>(m, ("GraphModel" + suffix).c_str(), R"doc(
A whole model (any registered architecture): a ModelSpec, a forward on complex or real node
features, model files, a training step and, for chains of layers, the per-agent runtime.)doc")
      .def("forward", &graph_model_forward<R>, py::arg("x"), py::arg("graph"),
           "x: a NumPy array (returns an array, no graph recorded) or a Variable (returns a "
           "differentiable Variable); complex features or real ones as complex_features says")
      .def("__call__", &graph_model_forward<R>, py::arg("x"), py::arg("graph"))
      .def_property_readonly("spec", &G::spec)
      .def_property_readonly("complex_features", &G::complex_features)
      .def_property_readonly("in_channels", &G::in_channels)
      .def_property_readonly("out_channels", &G::out_channels)
      .def_property_readonly(
          "num_stages",
          [](const G& g) {
            return g.complex_features() ? g.complex_stages().size() : g.real_stages().size();
          },
          "Graph layers of the model as a chain (0: not a chain, no per-agent runtime)")
      .def(
          "train_step",
          [](const G& g, PyOptimizer& opt, py::handle x, const graph::Graph& graph,
             py::handle target) {
            nn::Optimizer<R>& o = optimizer_of<R>(opt, "train_step");
            require_optimizer_of<R>(g, o, "train_step");
            const TrainingUse use(static_cast<const nn::Module<R>*>(&g), &opt, "train_step");
            return graph_model_train_step<R>(g, o, x, graph, target);
          },
          py::arg("optimizer"), py::arg("x"), py::arg("graph"), py::arg("target"),
          "One training step in C++: zero_grad, forward, loss (mean squared modulus for complex "
          "features, mean squared norm for real ones), backward, optimizer step. Returns the loss "
          "before the step.")
      .def(
          "_train_step_loop",
          [](const G& g, PyOptimizer& opt, py::handle x, const graph::Graph& graph,
             py::handle target, int64_t iterations) {
            nn::Optimizer<R>& o = optimizer_of<R>(opt, "_train_step_loop");
            require_optimizer_of<R>(g, o, "_train_step_loop");
            const TrainingUse use(static_cast<const nn::Module<R>*>(&g), &opt, "_train_step_loop");
            auto loop = [&](auto t) {
              using T = decltype(t);
              core::Tensor<T> xt = to_tensor<T>(x, "x"), yt = to_tensor<T>(target, "target");
              py::gil_scoped_release release;
              std::shared_lock graphs(autodiff_mutex());
              const auto start = std::chrono::steady_clock::now();
              // Each step copies its inputs once, as a call from Python converts them once.
              for (int64_t k = 0; k < iterations; ++k) train_step<T>(g, o, xt, graph, yt);
              return std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
                  .count();
            };
            return g.complex_features() ? loop(std::complex<R>{}) : loop(R{});
          },
          py::arg("optimizer"), py::arg("x"), py::arg("graph"), py::arg("target"),
          py::arg("iterations"),
          "Benchmark helper: `iterations` train_step calls in a C++ loop; returns the seconds")
      .def(
          "save",
          [](const G& g, const FilePath& path, py::handle metadata) {
            nn::ModelMetadata meta = metadata_from(metadata);
            py::gil_scoped_release release;
            nn::save_model<R>(g, path.value, meta);
          },
          py::arg("path"), py::arg("metadata") = py::none(),
          "Writes the model file (atomically); metadata: {name: number or string}")
      .def(
          "to_json",
          [](const G& g, py::handle metadata) {
            return nn::model_to_json<R>(g, metadata_from(metadata));
          },
          py::arg("metadata") = py::none())
      .def("__repr__", [](const G& g) {
        return "<cvgnn model " + g.spec().to_string() + ", " + precision_name<R>() + ">";
      });
}

template <class R>
void bind_models(py::module_& m, const std::string& suffix) {
  using C = std::complex<R>;

  bind_module<R>(m, suffix);
  bind_graph_layer<R, C>(m, "ComplexLayer" + suffix);
  bind_graph_layer<R, R>(m, "RealLayer" + suffix);
  bind_graph_model<R>(m, suffix);

  py::class_<nn::ComplexSAGEConv<R>, nn::GraphLayer<R, C>, Holder<nn::ComplexSAGEConv<R>>> conv(
      m, ("ComplexSAGEConv" + suffix).c_str(), R"doc(
The frame-equivariant GraphSAGE layer y_i = W [x_i ; mean_{j->i} rot_ij x_j] (no bias), on
channels of rotation order 1.)doc");
  conv.def(py::init([](py::handle in_arg, py::handle out_arg, py::handle seed,
                       const std::string& init) {
             const int64_t in = int_arg(in_arg, "ComplexSAGEConv: in_channels", 1, kMaxChannels);
             const int64_t out = int_arg(out_arg, "ComplexSAGEConv: out_channels", 1, kMaxChannels);
             return with_generator(seed, [&](core::Generator& gen) {
               return std::make_shared<nn::ComplexSAGEConv<R>>(in, out, gen, complex_init(init));
             });
           }),
           py::arg("in_channels"), py::arg("out_channels"), py::arg("seed") = 0,
           py::arg("init") = "he")
      .def_property_readonly("weight",
                             [](const nn::ComplexSAGEConv<R>& c) { return wrap(c.weight); })
      .def_property_readonly("in_orders",
                             [](const nn::ComplexSAGEConv<R>& c) { return c.in_orders(); })
      .def_property_readonly("out_orders",
                             [](const nn::ComplexSAGEConv<R>& c) { return c.out_orders(); });

  py::class_<nn::PhaseAmplitudeTanh<R>, nn::GraphLayer<R, C>, Holder<nn::PhaseAmplitudeTanh<R>>>(
      m, ("PhaseAmplitudeTanh" + suffix).c_str(),
      "sigma(c) = exp(i theta) tanh(|c| + b) c / |c| per channel (any rotation order)")
      .def(py::init([](py::handle channels) {
             return std::make_shared<nn::PhaseAmplitudeTanh<R>>(
                 int_arg(channels, "PhaseAmplitudeTanh: channels", 1, kMaxChannels));
           }),
           py::arg("channels"))
      .def_property_readonly("bias",
                             [](const nn::PhaseAmplitudeTanh<R>& a) { return wrap(a.bias); })
      .def_property_readonly("phase",
                             [](const nn::PhaseAmplitudeTanh<R>& a) { return wrap(a.phase); });

  py::class_<nn::InvariantGNN<R>, nn::GraphModel<R>, Holder<nn::InvariantGNN<R>>> inv(
      m, ("InvariantGNN" + suffix).c_str(), R"doc(
The paper's basis-invariant model: `layers` ComplexSAGEConv layers (in -> width -> ... -> out) with
PhaseAmplitudeTanh between them. Input: [N, in] complex features, each in its node's frame;
output: [N, out] in the same frames.)doc");
  inv.def(py::init([](py::handle width_arg, py::handle layers_arg, py::handle seed,
                      py::handle in_arg, py::handle out_arg, const std::string& init) {
            const int64_t width = int_arg(width_arg, "InvariantGNN: width", 1, kMaxChannels);
            const int64_t layers = int_arg(layers_arg, "InvariantGNN: layers", 1, kMaxModelLayers);
            const int64_t in = int_arg(in_arg, "InvariantGNN: in_features", 1, kMaxChannels);
            const int64_t out = int_arg(out_arg, "InvariantGNN: out_features", 1, kMaxChannels);
            return with_generator(seed, [&](core::Generator& gen) {
              return std::make_shared<nn::InvariantGNN<R>>(width, layers, gen, in, out,
                                                           complex_init(init));
            });
          }),
          py::arg("width"), py::arg("layers"), py::arg("seed") = 0, py::arg("in_features") = 3,
          py::arg("out_features") = 1, py::arg("init") = "he")
      .def_property_readonly(
          "convs",
          [](py::object self) {
            auto& model = self.cast<nn::InvariantGNN<R>&>();
            py::list out;
            for (auto& c : model.convs)
              out.append(py::cast(c.get(), py::return_value_policy::reference_internal, self));
            return out;
          })
      .def_property_readonly("activations", [](py::object self) {
        auto& model = self.cast<nn::InvariantGNN<R>&>();
        py::list out;
        for (auto& a : model.activations)
          out.append(py::cast(a.get(), py::return_value_policy::reference_internal, self));
        return out;
      });

  py::class_<nn::BaselineGNN<R>, nn::GraphModel<R>, Holder<nn::BaselineGNN<R>>> base(
      m, ("BaselineGNN" + suffix).c_str(), R"doc(
The real baseline: `layers` SAGEConv layers with the edge angle in every message and tanh between
them. Input: [N, in] real features (the complex ones as re, im pairs); output: [N, out] reals.)doc");
  base.def(py::init([](py::handle width_arg, py::handle layers_arg, py::handle seed,
                       py::handle in_arg, py::handle out_arg) {
             const int64_t width = int_arg(width_arg, "BaselineGNN: width", 1, kMaxChannels);
             const int64_t layers = int_arg(layers_arg, "BaselineGNN: layers", 1, kMaxModelLayers);
             const int64_t in = int_arg(in_arg, "BaselineGNN: in_features", 1, kMaxChannels);
             const int64_t out = int_arg(out_arg, "BaselineGNN: out_features", 1, kMaxChannels);
             return with_generator(seed, [&](core::Generator& gen) {
               return std::make_shared<nn::BaselineGNN<R>>(width, layers, gen, in, out);
             });
           }),
           py::arg("width"), py::arg("layers"), py::arg("seed") = 0, py::arg("in_features") = 6,
           py::arg("out_features") = 2);

  auto forward_with = [](auto& cls, auto t) {
    using M = typename std::decay_t<decltype(cls)>::type;
    using T = decltype(t);
    cls.def(
        "forward_with",
        [](const M& model, const py::list& params, const PyVariable& x, const graph::Graph& g) {
          auto scratch = same_architecture<M>(model.spec());
          adopt_parameters<M, R>(*scratch, params);
          const core::Variable<T>& v = get_variable<T>(x, "x");
          py::gil_scoped_release release;
          return wrap(scratch->forward(v, g));
        },
        py::arg("parameters"), py::arg("x"), py::arg("graph"),
        "The same architecture evaluated with the given parameter Variables (named_parameters "
        "order) instead of the model's own: gradients land in those Variables");
  };
  forward_with(inv, C{});
  forward_with(base, R{});
}

template <class R>
PyVariable complex_sage_conv_as(const PyVariable& x, const PyVariable& weight,
                                const graph::Graph& g) {
  using C = std::complex<R>;
  const core::Variable<C>& w = get_variable<C>(weight, "weight");
  const core::Variable<C>& v = get_variable<C>(x, "x");
  if (w.shape().rank() != 2 || w.dim(0) % 2 != 0)
    throw py::value_error("complex_sage_conv: weight must be [2 in, out], got " +
                          w.shape().to_string());
  // A layer of the weight's size whose weight is the caller's Variable: the layer's own code
  // runs, and gradients land in the caller's weight.
  core::Generator gen(0);
  nn::ComplexSAGEConv<R> layer(w.dim(0) / 2, w.dim(1), gen);
  layer.weight = w;
  py::gil_scoped_release release;
  if (v.defined()) nn::check_finite_features(v.value(), "complex_sage_conv");
  return wrap(layer.forward(v, g));
}

template <class R>
PyVariable phase_amplitude_tanh_as(const PyVariable& c, const PyVariable& bias,
                                   const PyVariable& phase) {
  const auto& cv = get_variable<std::complex<R>>(c, "c");
  const auto& b = get_variable<R>(bias, "bias");
  const auto& p = get_variable<R>(phase, "phase");
  py::gil_scoped_release release;
  return wrap(nn::phase_amplitude_tanh(cv, b, p));
}

bool single_precision(const PyVariable& v, const char* what) {
  if (std::holds_alternative<core::Variable<cfloat>>(v.v)) return true;
  if (std::holds_alternative<core::Variable<cdouble>>(v.v)) return false;
  throw py::type_error(std::string(what) + " must be a complex64 or complex128 Variable");
}

void bind_model_spec(py::module_& m) {
  py::class_<nn::ModelSpec>(m, "ModelSpec", R"doc(
What a model file records about an architecture: ModelSpec(arch, in_channels, out_channels,
width=0, layers=0, options=None). options: {name: number or string} for whatever else the
architecture needs. spec["in"] etc. read the fields under their model-file names; a ModelSpec
compares equal to the dict of its fields (spec.to_dict()).)doc")
      .def(py::init([](std::string arch, int64_t in, int64_t out, int64_t width, int64_t layers,
                       py::handle options) {
             return nn::ModelSpec(std::move(arch), in, width, layers, out,
                                  spec_values_from(options, "options"));
           }),
           py::arg("arch"), py::arg("in_channels"), py::arg("out_channels"), py::arg("width") = 0,
           py::arg("layers") = 0, py::arg("options") = py::none())
      .def(py::init([](const py::dict& d) { return spec_from(d); }), py::arg("fields"),
           "From a dict with the keys of a model file's \"spec\" (arch, in, out, width, layers, "
           "options)")
      .def_readwrite("arch", &nn::ModelSpec::arch)
      .def_readwrite("in_channels", &nn::ModelSpec::in)
      .def_readwrite("out_channels", &nn::ModelSpec::out)
      .def_readwrite("width", &nn::ModelSpec::width)
      .def_readwrite("layers", &nn::ModelSpec::layers)
      .def_property(
          "options", [](const nn::ModelSpec& s) { return spec_values_dict(s.options); },
          [](nn::ModelSpec& s, py::handle o) { s.options = spec_values_from(o, "options"); },
          "A copy of the options as a dict (assign a dict to change them)")
      .def("to_dict", &spec_dict)
      .def("__getitem__",
           [](const nn::ModelSpec& s, const std::string& key) -> py::object {
             py::dict d = spec_dict(s);
             if (!d.contains(key))
               throw py::key_error("ModelSpec has no field \"" + key +
                                   "\" (arch, in, out, width, layers, options)");
             return d[py::str(key)];
           })
      .def("__eq__",
           [](const nn::ModelSpec& s, py::handle other) {
             if (py::isinstance<nn::ModelSpec>(other))
               return spec_equals(s, other.cast<nn::ModelSpec>());
             if (!py::isinstance<py::dict>(other)) return false;
             py::dict d = spec_dict(s);
             // A dict without "options" matches a spec without options.
             if (!other.cast<py::dict>().contains("options") && s.options.empty())
               PyDict_DelItemString(d.ptr(), "options");
             return d.equal(other);
           })
      .def("__str__", &nn::ModelSpec::to_string)
      .def("__repr__", [](const nn::ModelSpec& s) {
        return "ModelSpec(" + py::repr(spec_dict(s)).cast<std::string>() + ")";
      });
}

}  // namespace

void bind_nn(py::module_& m) {
  bind_model_spec(m);
  bind_models<float>(m, "");
  bind_models<double>(m, "64");

  m.def(
      "complex_sage_conv",
      [](const PyVariable& x, const PyVariable& weight, const graph::Graph& g) {
        return single_precision(x, "x") ? complex_sage_conv_as<float>(x, weight, g)
                                        : complex_sage_conv_as<double>(x, weight, g);
      },
      py::arg("x"), py::arg("weight"), py::arg("graph"),
      "ComplexSAGEConv's forward with a given weight Variable [2 in, out] (differentiable)");
  m.def(
      "phase_amplitude_tanh",
      [](const PyVariable& c, const PyVariable& bias, const PyVariable& phase) {
        return single_precision(c, "c") ? phase_amplitude_tanh_as<float>(c, bias, phase)
                                        : phase_amplitude_tanh_as<double>(c, bias, phase);
      },
      py::arg("c"), py::arg("bias"), py::arg("phase"),
      "sigma(c) = exp(i phase) tanh(|c| + bias) c / |c| per channel (differentiable)");

  m.def("registered_architectures", &nn::registered_architectures,
        "The architecture names model files can hold (sorted)");
  m.def("is_registered_architecture", &nn::is_registered_architecture, py::arg("name"));
  m.def(
      "make_model",
      [](py::handle spec_or_dict, const std::string& precision) {
        const nn::ModelSpec spec = spec_from(spec_or_dict);
        return by_precision(precision, [&](auto r) {
          using R = decltype(r);
          return model_object<R>(nn::make_model<R>(spec));
        });
      },
      py::arg("spec"), py::arg("precision") = "float32",
      "The model a spec (a ModelSpec or a dict) describes, built by its registered architecture "
      "(weights as the "
      "architecture initialises them from a spec)");

  auto load_file = [](const FilePath& path, const std::string& precision, py::handle in,
                      py::handle out, py::handle complex_features, bool with_metadata) {
    const nn::ModelRequirements needs = requirements(in, out, complex_features);
    return by_precision(precision, [&](auto r) -> py::object {
      using R = decltype(r);
      nn::ModelFile<R> file;
      {
        py::gil_scoped_release release;
        file = nn::load_model_file<R>(path.value, needs);
      }
      py::object model = model_object<R>(std::move(file.model));
      if (!with_metadata) return model;
      return py::make_tuple(model, spec_values_dict(file.metadata));
    });
  };
  m.def(
      "load_model",
      [load_file](const FilePath& path, const std::string& precision, py::handle in, py::handle out,
                  py::handle complex_features) {
        return load_file(path, precision, in, out, complex_features, false);
      },
      py::arg("path"), py::arg("precision") = "float32", py::kw_only(),
      py::arg("in_channels") = py::none(), py::arg("out_channels") = py::none(),
      py::arg("complex_features") = py::none(),
      "The model in a model file of any registered architecture (weights converted to "
      "`precision`); in_channels / out_channels / complex_features: what the caller needs, "
      "checked before the model is built. A file of an unregistered architecture raises "
      "cvgnn.Error naming it.");
  m.def(
      "load_model_file",
      [load_file](const FilePath& path, const std::string& precision, py::handle in, py::handle out,
                  py::handle complex_features) {
        return load_file(path, precision, in, out, complex_features, true);
      },
      py::arg("path"), py::arg("precision") = "float32", py::kw_only(),
      py::arg("in_channels") = py::none(), py::arg("out_channels") = py::none(),
      py::arg("complex_features") = py::none(), "(model, metadata dict) of a model file");
  m.def(
      "model_from_json",
      [](const std::string& text, const std::string& precision) {
        return by_precision(precision, [&](auto r) {
          using R = decltype(r);
          return model_object<R>(nn::model_from_json<R>(text));
        });
      },
      py::arg("text"), py::arg("precision") = "float32");
  m.def(
      "run_agents",
      [](py::handle model, py::handle x, const graph::Graph& g) -> py::array {
        if (py::isinstance<nn::GraphModel<float>>(model))
          return run_agents_any<float>(model.cast<const nn::GraphModel<float>&>(), x, g);
        if (py::isinstance<nn::GraphModel<double>>(model))
          return run_agents_any<double>(model.cast<const nn::GraphModel<double>&>(), x, g);
        throw py::type_error("run_agents: model must be a cvgnn GraphModel, got " +
                             py::repr(model).cast<std::string>());
      },
      py::arg("model"), py::arg("x"), py::arg("graph"),
      "One Agent per node exchanging degrees and states in synchronous rounds (what each robot "
      "runs on board), for any model that is a chain of graph layers; returns the [N, out] "
      "outputs, equal to model(x, graph) up to rounding");

  py::class_<PyOptimizer>(m, "Optimizer", "Base of the first-order optimizers (PyTorch semantics)")
      .def("step",
           [](PyOptimizer& o) {
             ExclusiveUse use(&o, "Optimizer", "step", Access::Write);
             py::gil_scoped_release release;
             std::unique_lock graphs(autodiff_mutex());
             o.visit([](auto& opt) { opt.step(); });
           })
      .def("zero_grad",
           [](PyOptimizer& o) {
             ExclusiveUse use(&o, "Optimizer", "zero_grad", Access::Write);
             py::gil_scoped_release release;
             std::unique_lock graphs(autodiff_mutex());
             o.visit([](auto& opt) { opt.zero_grad(); });
           })
      .def_property(
          "learning_rate",
          [](PyOptimizer& o) {
            ExclusiveUse use(&o, "Optimizer", "learning_rate", Access::Read);
            return o.visit([](auto& opt) { return opt.learning_rate(); });
          },
          [](PyOptimizer& o, double lr) {
            ExclusiveUse use(&o, "Optimizer", "learning_rate", Access::Write);
            o.visit([&](auto& opt) { opt.set_learning_rate(lr); });
          })
      .def_property_readonly("steps_taken",
                             [](PyOptimizer& o) {
                               ExclusiveUse use(&o, "Optimizer", "steps_taken", Access::Read);
                               return o.visit([](auto& opt) { return opt.steps_taken(); });
                             })
      .def_property_readonly(
          "precision",
          [](PyOptimizer& o) {
            return std::holds_alternative<std::unique_ptr<nn::Optimizer<float>>>(o.opt) ? "float32"
                                                                                        : "float64";
          })
      .def(
          "state",
          [](PyOptimizer& o) {
            ExclusiveUse use(&o, "Optimizer", "state", Access::Read);
            return o.visit([](auto& opt) {
              py::list out;
              for (auto v : opt.state()) out.append(vector_to_numpy(std::move(v)));
              return out;
            });
          },
          "The optimizer's state buffers as flat real arrays (for checkpoints)")
      .def(
          "load_state",
          [](PyOptimizer& o, const py::list& state, int64_t steps) {
            ExclusiveUse use(&o, "Optimizer", "load_state", Access::Write);
            if (auto* p = std::get_if<std::unique_ptr<nn::Optimizer<float>>>(&o.opt)) {
              std::vector<std::vector<float>> s;
              for (auto a : state) s.push_back(to_vector<float>(a, "state buffer"));
              (*p)->load_state(s, steps);
            } else {
              auto& q = std::get<std::unique_ptr<nn::Optimizer<double>>>(o.opt);
              std::vector<std::vector<double>> s;
              for (auto a : state) s.push_back(to_vector<double>(a, "state buffer"));
              q->load_state(s, steps);
            }
          },
          py::arg("state"), py::arg("steps"));

  py::class_<PyAdam, PyOptimizer>(m, "Adam", "torch.optim.Adam on cvgnn parameters")
      .def(py::init([](py::handle params, double lr, std::pair<double, double> betas, double eps,
                       double weight_decay) {
             std::vector<nn::Parameter<float>> f;
             std::vector<nn::Parameter<double>> d;
             collect_parameters(params, f, d);
             auto o = std::make_unique<PyAdam>();
             auto options = [&](auto r) {
               nn::AdamOptions<decltype(r)> a;
               a.learning_rate = lr;
               a.beta1 = betas.first;
               a.beta2 = betas.second;
               a.eps = eps;
               a.weight_decay = weight_decay;
               return a;
             };
             if (!f.empty())
               o->opt = std::unique_ptr<nn::Optimizer<float>>(
                   std::make_unique<nn::Adam<float>>(std::move(f), options(float{})));
             else
               o->opt = std::unique_ptr<nn::Optimizer<double>>(
                   std::make_unique<nn::Adam<double>>(std::move(d), options(double{})));
             return o;
           }),
           py::arg("parameters"), py::arg("lr") = 1e-3,
           py::arg("betas") = std::pair<double, double>(0.9, 0.999), py::arg("eps") = 1e-8,
           py::arg("weight_decay") = 0.0);

  py::class_<PySGD, PyOptimizer>(m, "SGD", "torch.optim.SGD on cvgnn parameters")
      .def(py::init([](py::handle params, double lr, double momentum, double weight_decay) {
             std::vector<nn::Parameter<float>> f;
             std::vector<nn::Parameter<double>> d;
             collect_parameters(params, f, d);
             auto o = std::make_unique<PySGD>();
             if (!f.empty())
               o->opt = std::unique_ptr<nn::Optimizer<float>>(
                   std::make_unique<nn::SGD<float>>(std::move(f), lr, momentum, weight_decay));
             else
               o->opt = std::unique_ptr<nn::Optimizer<double>>(
                   std::make_unique<nn::SGD<double>>(std::move(d), lr, momentum, weight_decay));
             return o;
           }),
           py::arg("parameters"), py::arg("lr"), py::arg("momentum") = 0.0,
           py::arg("weight_decay") = 0.0);
}

}  // namespace cvgnn::python
