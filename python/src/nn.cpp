// Bindings of nn/: the paper's two models (float32 and float64), their layers, model files, the
// per-agent runtime, optimizers and a training step. Everything model-related lives in this file
// so that further architectures bind next to these.
#include <chrono>
#include <map>

#include <cvgnn/core/error.h>
#include <cvgnn/nn/agent_runtime.h>
#include <cvgnn/nn/loss.h>
#include <cvgnn/nn/model_file.h>
#include <cvgnn/nn/models.h>
#include <cvgnn/nn/optimizer.h>

#include "bindings.h"

namespace cvgnn::python {

namespace {

template <class R>
std::string precision_name() {
  return std::is_same_v<R, float> ? "float32" : "float64";
}

nn::ComplexInit complex_init(const std::string& name) {
  if (name == "he") return nn::ComplexInit::He;
  if (name == "glorot") return nn::ComplexInit::Glorot;
  throw py::value_error("init must be \"he\" or \"glorot\", got \"" + name + "\"");
}

// An int seed or a cvgnn.Generator (which the call advances).
template <class F>
auto with_generator(py::handle seed, F&& f) {
  if (py::isinstance<core::Generator>(seed)) return f(seed.cast<core::Generator&>());
  core::Generator gen(seed.cast<uint64_t>());
  return f(gen);
}

py::dict spec_dict(const nn::ModelSpec& s) {
  py::dict d;
  d["arch"] = s.arch;
  d["in"] = s.in;
  d["width"] = s.width;
  d["layers"] = s.layers;
  d["out"] = s.out;
  return d;
}

nn::ModelMetadata metadata_from(py::handle obj) {
  nn::ModelMetadata meta;
  if (obj.is_none()) return meta;
  for (auto item : obj.cast<py::dict>())
    meta[item.first.cast<std::string>()] = item.second.cast<double>();
  return meta;
}
py::dict metadata_dict(const nn::ModelMetadata& meta) {
  py::dict d;
  for (const auto& [k, v] : meta) d[py::str(k)] = v;
  return d;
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

template <class R, class M>
void bind_module_common(py::class_<M>& c) {
  c.def(
       "named_parameters",
       [](const M& m) {
         py::list out;
         for (const auto& np : m.named_parameters())
           out.append(py::make_tuple(np.name, wrap_parameter<R>(np.parameter)));
         return out;
       },
       "(name, Variable) pairs in the order of model files and optimizers; the Variables share "
       "the model's parameters (their .value views are the weights)")
      .def("parameters",
           [](const M& m) {
             py::list out;
             for (const auto& p : m.parameters()) out.append(wrap_parameter<R>(p));
             return out;
           })
      .def_property_readonly("parameter_count", &M::parameter_count)
      .def("zero_grad", &M::zero_grad)
      .def("train", &M::train, py::arg("on") = true)
      .def("eval", &M::eval)
      .def_property_readonly("is_training", &M::is_training)
      .def_property_readonly("precision", [](const M&) { return precision_name<R>(); });
}

// forward on a NumPy array (no graph recorded, GIL released) or on a Variable (differentiable).
template <class T, class M>
py::object forward_any(const M& m, py::handle x, const graph::Graph& g) {
  if (py::isinstance<PyVariable>(x)) {
    const core::Variable<T>& v = get_variable<T>(x.cast<const PyVariable&>(), "x");
    core::Variable<T> y;
    {
      py::gil_scoped_release release;
      y = m.forward(v, g);
    }
    return py::cast(wrap(std::move(y)));
  }
  core::Variable<T> v(to_tensor<T>(x, "x"));
  core::Tensor<T> y;
  {
    py::gil_scoped_release release;
    core::NoGradGuard no_grad;
    y = m.forward(v, g).value();
  }
  return to_numpy(std::move(y));
}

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

template <class T, class M>
void bind_model_io(py::class_<M>& c) {
  using R = core::real_t<T>;
  c.def("forward", &forward_any<T, M>, py::arg("x"), py::arg("graph"),
        "x: a NumPy array (returns an array, no graph recorded) or a Variable (returns a "
        "differentiable Variable)")
      .def("__call__", &forward_any<T, M>, py::arg("x"), py::arg("graph"))
      .def(
          "forward_with",
          [](const M& m, const py::list& params, const PyVariable& x, const graph::Graph& g) {
            auto scratch = same_architecture<M>(m.spec());
            adopt_parameters<M, R>(*scratch, params);
            const core::Variable<T>& v = get_variable<T>(x, "x");
            py::gil_scoped_release release;
            return wrap(scratch->forward(v, g));
          },
          py::arg("parameters"), py::arg("x"), py::arg("graph"),
          "The same architecture evaluated with the given parameter Variables (named_parameters "
          "order) instead of the model's own: gradients land in those Variables")
      .def(
          "train_step",
          [](const M& m, PyOptimizer& opt, py::handle x, const graph::Graph& g, py::handle target) {
            nn::Optimizer<R>& o = optimizer_of<R>(opt, "train_step");
            core::Tensor<T> xt = to_tensor<T>(x, "x", {g.num_nodes(), m.spec().in});
            core::Tensor<T> yt = to_tensor<T>(target, "target", {g.num_nodes(), m.spec().out});
            py::gil_scoped_release release;
            return train_step<T>(m, o, std::move(xt), g, std::move(yt));
          },
          py::arg("optimizer"), py::arg("x"), py::arg("graph"), py::arg("target"),
          "One training step in C++: zero_grad, forward, loss (mean squared modulus for the "
          "invariant model, mean squared norm for the baseline), backward, optimizer step. "
          "Returns the loss before the step.")
      .def(
          "_train_step_loop",
          [](const M& m, PyOptimizer& opt, py::handle x, const graph::Graph& g, py::handle target,
             int64_t iterations) {
            nn::Optimizer<R>& o = optimizer_of<R>(opt, "_train_step_loop");
            core::Tensor<T> xt = to_tensor<T>(x, "x"), yt = to_tensor<T>(target, "target");
            py::gil_scoped_release release;
            const auto start = std::chrono::steady_clock::now();
            // Each step copies its inputs once, as a call from Python converts them once.
            for (int64_t k = 0; k < iterations; ++k) train_step<T>(m, o, xt, g, yt);
            return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
          },
          py::arg("optimizer"), py::arg("x"), py::arg("graph"), py::arg("target"),
          py::arg("iterations"),
          "Benchmark helper: `iterations` train_step calls in a C++ loop; returns the seconds")
      .def_property_readonly("spec", [](const M& m) { return spec_dict(m.spec()); })
      .def(
          "save",
          [](const M& m, const std::string& path, py::handle metadata) {
            nn::save_model(m, path, metadata_from(metadata));
          },
          py::arg("path"), py::arg("metadata") = py::none(),
          "Writes the model file (atomically); metadata: {name: number}")
      .def(
          "to_json",
          [](const M& m, py::handle metadata) {
            return nn::model_to_json<R>(m, m.spec(), metadata_from(metadata));
          },
          py::arg("metadata") = py::none())
      .def("__repr__", [](const M& m) {
        return "<cvgnn model " + m.spec().to_string() + ", " + precision_name<R>() + ">";
      });
}

template <class R>
void bind_models(py::module_& m, const std::string& suffix) {
  using C = std::complex<R>;

  py::class_<nn::ComplexSAGEConv<R>> conv(m, ("ComplexSAGEConv" + suffix).c_str(), R"doc(
The frame-equivariant GraphSAGE layer y_i = W [x_i ; mean_{j->i} rot_ij x_j] (no bias).)doc");
  conv.def(py::init([](int64_t in, int64_t out, py::handle seed, const std::string& init) {
             return with_generator(seed, [&](core::Generator& gen) {
               return std::make_unique<nn::ComplexSAGEConv<R>>(in, out, gen, complex_init(init));
             });
           }),
           py::arg("in_channels"), py::arg("out_channels"), py::arg("seed") = 0,
           py::arg("init") = "he")
      .def_property_readonly("weight",
                             [](const nn::ComplexSAGEConv<R>& c) { return wrap(c.weight); })
      .def_property_readonly("in_channels", &nn::ComplexSAGEConv<R>::in_channels)
      .def_property_readonly("out_channels", &nn::ComplexSAGEConv<R>::out_channels)
      .def("forward", &forward_any<C, nn::ComplexSAGEConv<R>>, py::arg("x"), py::arg("graph"))
      .def("__call__", &forward_any<C, nn::ComplexSAGEConv<R>>, py::arg("x"), py::arg("graph"));
  bind_module_common<R>(conv);

  py::class_<nn::PhaseAmplitudeTanh<R>> act(m, ("PhaseAmplitudeTanh" + suffix).c_str(),
                                            "sigma(c) = exp(i theta) tanh(|c| + b) c / |c|");
  act.def(py::init<int64_t>(), py::arg("channels"))
      .def_property_readonly("bias",
                             [](const nn::PhaseAmplitudeTanh<R>& a) { return wrap(a.bias); })
      .def_property_readonly("phase",
                             [](const nn::PhaseAmplitudeTanh<R>& a) { return wrap(a.phase); });
  bind_module_common<R>(act);

  py::class_<nn::InvariantGNN<R>> inv(m, ("InvariantGNN" + suffix).c_str(), R"doc(
The paper's basis-invariant model: `layers` ComplexSAGEConv layers (in -> width -> ... -> out) with
PhaseAmplitudeTanh between them. Input: [N, in] complex features, each in its node's frame;
output: [N, out] in the same frames.)doc");
  inv.def(py::init([](int64_t width, int64_t layers, py::handle seed, int64_t in, int64_t out,
                      const std::string& init) {
            return with_generator(seed, [&](core::Generator& gen) {
              return std::make_unique<nn::InvariantGNN<R>>(width, layers, gen, in, out,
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
  bind_module_common<R>(inv);
  bind_model_io<C>(inv);

  py::class_<nn::BaselineGNN<R>> base(m, ("BaselineGNN" + suffix).c_str(), R"doc(
The real baseline: `layers` SAGEConv layers with the edge angle in every message and tanh between
them. Input: [N, in] real features (the complex ones as re, im pairs); output: [N, out] reals.)doc");
  base.def(py::init([](int64_t width, int64_t layers, py::handle seed, int64_t in, int64_t out) {
             return with_generator(seed, [&](core::Generator& gen) {
               return std::make_unique<nn::BaselineGNN<R>>(width, layers, gen, in, out);
             });
           }),
           py::arg("width"), py::arg("layers"), py::arg("seed") = 0, py::arg("in_features") = 6,
           py::arg("out_features") = 2);
  bind_module_common<R>(base);
  bind_model_io<R>(base);

  m.def(
      "run_agents",
      [](const nn::InvariantGNN<R>& model, py::handle x, const graph::Graph& g) {
        core::Tensor<C> xt = to_tensor<C>(x, "x", {g.num_nodes(), model.spec().in});
        core::Tensor<C> y;
        {
          py::gil_scoped_release release;
          y = nn::run_agents(model, xt, g);
        }
        return to_numpy(std::move(y));
      },
      py::arg("model"), py::arg("x"), py::arg("graph"),
      "One InvariantAgent per node exchanging messages in synchronous rounds (what each robot "
      "runs on board); returns the [N, out] outputs");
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

template <class R>
py::object model_object(nn::AnyModel<R>&& model) {
  return std::visit([](auto&& p) { return py::cast(std::move(p)); }, std::move(model));
}

template <class F>
py::object by_precision(const std::string& precision, F&& f) {
  if (precision == "float32") return f(float{});
  if (precision == "float64") return f(double{});
  throw py::value_error("precision must be \"float32\" or \"float64\", got \"" + precision + "\"");
}

}  // namespace

void bind_nn(py::module_& m) {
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

  m.def(
      "load_model",
      [](const std::string& path, const std::string& precision) {
        return by_precision(precision, [&](auto r) {
          using R = decltype(r);
          nn::ModelFile<R> file;
          {
            py::gil_scoped_release release;
            file = nn::load_model_file<R>(path);
          }
          return model_object(std::move(file.model));
        });
      },
      py::arg("path"), py::arg("precision") = "float32",
      "The model in a model file (weights converted to `precision`)");
  m.def(
      "load_model_file",
      [](const std::string& path, const std::string& precision) {
        return by_precision(precision, [&](auto r) -> py::object {
          using R = decltype(r);
          nn::ModelFile<R> file;
          {
            py::gil_scoped_release release;
            file = nn::load_model_file<R>(path);
          }
          py::dict meta = metadata_dict(file.metadata);
          return py::make_tuple(model_object(std::move(file.model)), meta);
        });
      },
      py::arg("path"), py::arg("precision") = "float32", "(model, metadata dict) of a model file");
  m.def(
      "model_from_json",
      [](const std::string& text, const std::string& precision) {
        return by_precision(precision, [&](auto r) {
          using R = decltype(r);
          return model_object(nn::model_from_json<R>(text));
        });
      },
      py::arg("text"), py::arg("precision") = "float32");

  py::class_<PyOptimizer>(m, "Optimizer", "Base of the first-order optimizers (PyTorch semantics)")
      .def("step",
           [](PyOptimizer& o) {
             py::gil_scoped_release release;
             o.visit([](auto& opt) { opt.step(); });
           })
      .def("zero_grad", [](PyOptimizer& o) { o.visit([](auto& opt) { opt.zero_grad(); }); })
      .def_property(
          "learning_rate",
          [](PyOptimizer& o) { return o.visit([](auto& opt) { return opt.learning_rate(); }); },
          [](PyOptimizer& o, double lr) { o.visit([&](auto& opt) { opt.set_learning_rate(lr); }); })
      .def_property_readonly(
          "steps_taken",
          [](PyOptimizer& o) { return o.visit([](auto& opt) { return opt.steps_taken(); }); })
      .def_property_readonly(
          "precision",
          [](PyOptimizer& o) {
            return std::holds_alternative<std::unique_ptr<nn::Optimizer<float>>>(o.opt) ? "float32"
                                                                                        : "float64";
          })
      .def(
          "state",
          [](PyOptimizer& o) {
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
