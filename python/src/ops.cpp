// The differentiable ops on Python Variables, so that a layer can be written in Python
// (docs/python.md, "Write a layer in Python"): arithmetic with Variables and scalars, the
// elementwise real and complex ops, reductions, shapes, matmul, and the graph's gathers,
// scatters, rotations and edge softmax. Each is the C++ op itself (core/ops.h,
// graph/scatter.h, graph/rotated_aggregation.h, graph/attention.h), recording the same backward
// rules; the GIL is held (one op is short).
#include <cvgnn/core/ops.h>
#include <cvgnn/graph/attention.h>
#include <cvgnn/graph/conditioned_aggregation.h>
#include <cvgnn/graph/graph.h>
#include <cvgnn/graph/rotated_aggregation.h>
#include <cvgnn/graph/rotation_orders.h>
#include <cvgnn/graph/scatter.h>

#include "bindings.h"
#include "nn_bindings.h"

namespace cvgnn::python {

namespace {

template <class T>
using element_of = typename std::decay_t<decltype(std::declval<T>().value())>::value_type;

// A Variable argument: a Variable, or an array (a constant: no gradient flows to it).
PyVariable variable_arg(py::handle obj, const char* what) {
  if (py::isinstance<PyVariable>(obj)) return obj.cast<PyVariable>();
  if (py::isinstance<py::array>(obj) || py::isinstance<py::list>(obj) ||
      py::isinstance<py::tuple>(obj))
    return variable_from(obj, false, what, what);
  throw py::type_error(std::string(what) + " must be a cvgnn.Variable or a NumPy array, got " +
                       py::repr(obj).cast<std::string>());
}

// f(x) for the element types `Allowed` accepts; TypeError naming the op otherwise.
template <class Allowed, class F>
PyVariable apply(const char* name, const PyVariable& a, F&& f) {
  return std::visit(
      [&](const auto& x) -> PyVariable {
        using T = element_of<decltype(x)>;
        if constexpr (Allowed::template ok<T>)
          return wrap(f(x));
        else
          throw py::type_error(std::string(name) + ": " + Allowed::what +
                               " Variable expected, got " + dtype_string<T>());
      },
      a.v);
}
struct AnyType {
  template <class T>
  static constexpr bool ok = true;
  static constexpr const char* what = "a";
};
struct RealType {
  template <class T>
  static constexpr bool ok = !core::is_complex_v<T>;
  static constexpr const char* what = "a real (float32 or float64)";
};
struct ComplexType {
  template <class T>
  static constexpr bool ok = core::is_complex_v<T>;
  static constexpr const char* what = "a complex (complex64 or complex128)";
};

// A Python number as an element of T: a complex number with an imaginary part is a TypeError
// for a real Variable.
template <class T>
T scalar_as(py::handle s, const char* name) {
  if (py::isinstance<py::bool_>(s))
    throw py::type_error(std::string(name) + ": a bool is not a number");
  if constexpr (core::is_complex_v<T>) {
    const std::complex<double> z = s.cast<std::complex<double>>();
    return T(static_cast<core::real_t<T>>(z.real()), static_cast<core::real_t<T>>(z.imag()));
  } else {
    if (PyComplex_Check(s.ptr())) {
      const std::complex<double> z = s.cast<std::complex<double>>();
      if (z.imag() != 0)
        throw py::type_error(std::string(name) + ": a complex number with a real Variable");
      return static_cast<T>(z.real());
    }
    return static_cast<T>(s.cast<double>());
  }
}

bool is_number(py::handle s) {
  return !py::isinstance<py::bool_>(s) &&
         (py::isinstance<py::int_>(s) || py::isinstance<py::float_>(s) ||
          PyComplex_Check(s.ptr()) ||
          (py::hasattr(s, "__complex__") && !py::isinstance<py::array>(s)));
}

// a (op) b for a Variable `a` and a Variable, array or number `b` (numbers broadcast as scalars).
template <class VarOp, class ScalarOp>
py::object binary_arith(const PyVariable& a, py::handle b, const char* name, VarOp vop,
                        ScalarOp sop) {
  if (is_number(b))
    return py::cast(std::visit(
        [&](const auto& x) -> PyVariable {
          using T = element_of<decltype(x)>;
          return wrap(sop(x, scalar_as<T>(b, name)));
        },
        a.v));
  if (!py::isinstance<PyVariable>(b) && !py::isinstance<py::array>(b))
    return py::reinterpret_borrow<py::object>(Py_NotImplemented);
  const PyVariable bv = variable_arg(b, name);
  return py::cast(std::visit(
      [&](const auto& x) -> PyVariable {
        using T = element_of<decltype(x)>;
        return wrap(vop(x, get_variable<T>(bv, std::string(name) + ": right operand")));
      },
      a.v));
}

core::Index index_arg(py::handle obj, const char* what) {
  return core::Index(to_index(obj, what));
}

graph::Reduction reduction_arg(const std::string& s) {
  if (s == "sum") return graph::Reduction::kSum;
  if (s == "mean") return graph::Reduction::kMean;
  throw py::value_error("reduction must be \"sum\" or \"mean\", got \"" + s + "\"");
}

}  // namespace

void bind_ops(py::module_& m) {
  auto variable = py::reinterpret_borrow<py::class_<PyVariable>>(m.attr("Variable"));

  // ---- arithmetic: Variable (op) Variable | array | number, and number (op) Variable ---------
  variable
      .def("__add__",
           [](const PyVariable& a, py::handle b) {
             return binary_arith(
                 a, b, "+", [](const auto& x, const auto& y) { return x + y; },
                 [](const auto& x, auto s) { return x + s; });
           })
      .def("__radd__",
           [](const PyVariable& a, py::handle b) {
             return binary_arith(
                 a, b, "+", [](const auto& x, const auto& y) { return y + x; },
                 [](const auto& x, auto s) { return x + s; });
           })
      .def("__sub__",
           [](const PyVariable& a, py::handle b) {
             return binary_arith(
                 a, b, "-", [](const auto& x, const auto& y) { return x - y; },
                 [](const auto& x, auto s) { return x - s; });
           })
      .def("__rsub__",
           [](const PyVariable& a, py::handle b) {
             return binary_arith(
                 a, b, "-", [](const auto& x, const auto& y) { return y - x; },
                 [](const auto& x, auto s) { return -x + s; });
           })
      .def("__mul__",
           [](const PyVariable& a, py::handle b) {
             return binary_arith(
                 a, b, "*", [](const auto& x, const auto& y) { return x * y; },
                 [](const auto& x, auto s) { return x * s; });
           })
      .def("__rmul__",
           [](const PyVariable& a, py::handle b) {
             return binary_arith(
                 a, b, "*", [](const auto& x, const auto& y) { return y * x; },
                 [](const auto& x, auto s) { return x * s; });
           })
      .def("__truediv__",
           [](const PyVariable& a, py::handle b) {
             return binary_arith(
                 a, b, "/", [](const auto& x, const auto& y) { return x / y; },
                 [](const auto& x, auto s) { return x / s; });
           })
      .def("__rtruediv__",
           [](const PyVariable& a, py::handle b) {
             return binary_arith(
                 a, b, "/", [](const auto& x, const auto& y) { return y / x; },
                 [](const auto& x, auto s) {
                   using T = decltype(s);
                   return core::Variable<T>(core::Tensor<T>::full(x.shape(), s)) / x;
                 });
           })
      .def("__matmul__",
           [](const PyVariable& a, py::handle b) {
             const PyVariable bv = variable_arg(b, "@");
             return std::visit(
                 [&](const auto& x) -> PyVariable {
                   using T = element_of<decltype(x)>;
                   return wrap(core::matmul(x, get_variable<T>(bv, "@: right operand")));
                 },
                 a.v);
           })
      .def("__pow__",
           [](const PyVariable& a, double e) {
             return std::visit(
                 [&](const auto& x) -> PyVariable {
                   return wrap(core::pow(x, static_cast<core::real_t<element_of<decltype(x)>>>(e)));
                 },
                 a.v);
           })
      .def("__abs__",
           [](const PyVariable& a) {
             return std::visit([](const auto& x) -> PyVariable { return wrap(core::abs(x)); }, a.v);
           })
      .def_property_readonly("ndim",
                             [](const PyVariable& a) {
                               return std::visit([](const auto& x) { return x.shape().rank(); },
                                                 a.v);
                             })
      .def_property_readonly(
          "T",
          [](const PyVariable& a) {
            return std::visit([](const auto& x) -> PyVariable { return wrap(core::transpose(x)); },
                              a.v);
          })
      .def("reshape", [](const PyVariable& a, const std::vector<int64_t>& shape) {
        return std::visit(
            [&](const auto& x) -> PyVariable { return wrap(core::reshape(x, core::Shape(shape))); },
            a.v);
      });

  // ---- elementwise ------------------------------------------------------------------------
  auto unary = [&m](const char* name, auto allowed, auto op, const char* doc) {
    using Allowed = decltype(allowed);
    m.def(
        name,
        [name, op](py::handle x) {
          return apply<Allowed>(name, variable_arg(x, name), [&](const auto& v) { return op(v); });
        },
        py::arg("x"), doc);
  };
  unary(
      "exp", AnyType{}, [](const auto& x) { return core::exp(x); }, "e^x");
  unary(
      "log", AnyType{}, [](const auto& x) { return core::log(x); }, "log x (principal branch)");
  unary(
      "sqrt", AnyType{}, [](const auto& x) { return core::sqrt(x); }, "sqrt x");
  unary(
      "tanh", AnyType{}, [](const auto& x) { return core::tanh(x); }, "tanh x");
  unary(
      "square", AnyType{}, [](const auto& x) { return core::square(x); }, "x^2");
  unary(
      "abs", AnyType{}, [](const auto& x) { return core::abs(x); }, "|x| (real result)");
  unary(
      "conj", ComplexType{}, [](const auto& x) { return core::conj(x); }, "conj z");
  unary(
      "sgn", ComplexType{}, [](const auto& x) { return core::sgn(x); }, "z / |z| (0 at 0)");
  unary(
      "angle", ComplexType{}, [](const auto& x) { return core::angle(x); }, "arg z in (-pi, pi]");
  unary(
      "relu", RealType{}, [](const auto& x) { return core::relu(x); }, "max(x, 0)");
  unary(
      "sigmoid", RealType{}, [](const auto& x) { return core::sigmoid(x); }, "1 / (1 + e^-x)");
  unary(
      "silu", RealType{}, [](const auto& x) { return core::silu(x); }, "x sigmoid(x)");
  unary(
      "to_complex", RealType{}, [](const auto& x) { return core::to_complex(x); },
      "x + 0i, of the matching complex dtype");
  m.def(
      "leaky_relu",
      [](py::handle x, double slope) {
        return apply<RealType>("leaky_relu", variable_arg(x, "leaky_relu"), [&](const auto& v) {
          return core::leaky_relu(v, static_cast<element_of<decltype(v)>>(slope));
        });
      },
      py::arg("x"), py::arg("negative_slope") = 0.01, "x if x > 0 else negative_slope * x");
  m.def(
      "clamp",
      [](py::handle x, double lo, double hi) {
        if (!(lo <= hi)) throw py::value_error("clamp: need lo <= hi");
        return apply<RealType>("clamp", variable_arg(x, "clamp"), [&](const auto& v) {
          using T = element_of<decltype(v)>;
          return core::clamp(v, static_cast<T>(lo), static_cast<T>(hi));
        });
      },
      py::arg("x"), py::arg("lo"), py::arg("hi"));
  auto real_pair = [&m](const char* name, auto op, const char* doc) {
    m.def(
        name,
        [name, op](py::handle a, py::handle b) {
          const PyVariable bv = variable_arg(b, name);
          return apply<RealType>(name, variable_arg(a, name), [&](const auto& x) {
            using T = element_of<decltype(x)>;
            return op(x, get_variable<T>(bv, std::string(name) + ": second argument"));
          });
        },
        py::arg("a"), py::arg("b"), doc);
  };
  real_pair(
      "maximum", [](const auto& a, const auto& b) { return core::maximum(a, b); },
      "elementwise max of two real Variables");
  real_pair(
      "minimum", [](const auto& a, const auto& b) { return core::minimum(a, b); },
      "elementwise min of two real Variables");
  real_pair(
      "polar", [](const auto& r, const auto& t) { return core::polar(r, t); }, "r e^{i theta}");
  real_pair(
      "make_complex", [](const auto& re, const auto& im) { return core::make_complex(re, im); },
      "re + i im");

  // ---- reductions and shapes ----------------------------------------------------------------
  m.def(
      "sum",
      [](py::handle x, py::object axis, bool keepdim) {
        return apply<AnyType>("sum", variable_arg(x, "sum"), [&](const auto& v) {
          return axis.is_none() ? core::sum(v) : core::sum(v, axis.cast<int>(), keepdim);
        });
      },
      py::arg("x"), py::arg("axis") = py::none(), py::arg("keepdim") = false,
      "Sum of all elements (rank 0), or along one axis");
  m.def(
      "mean",
      [](py::handle x, py::object axis, bool keepdim) {
        return apply<AnyType>("mean", variable_arg(x, "mean"), [&](const auto& v) {
          return axis.is_none() ? core::mean(v) : core::mean(v, axis.cast<int>(), keepdim);
        });
      },
      py::arg("x"), py::arg("axis") = py::none(), py::arg("keepdim") = false,
      "Mean of all elements (rank 0), or along one axis");
  m.def(
      "matmul",
      [](py::handle a, py::handle b) {
        const PyVariable bv = variable_arg(b, "matmul");
        return apply<AnyType>("matmul", variable_arg(a, "matmul"), [&](const auto& x) {
          return core::matmul(x, get_variable<element_of<decltype(x)>>(bv, "matmul: b"));
        });
      },
      py::arg("a"), py::arg("b"), "a @ b (2-D)");
  m.def(
      "concat",
      [](const py::sequence& parts, int axis) {
        if (parts.size() == 0) throw py::value_error("concat: no parts");
        const PyVariable first = variable_arg(parts[0], "concat");
        return apply<AnyType>("concat", first, [&](const auto& x) {
          using T = element_of<decltype(x)>;
          std::vector<core::Variable<T>> vs;
          for (std::size_t k = 0; k < parts.size(); ++k)
            vs.push_back(get_variable<T>(variable_arg(parts[k], "concat"),
                                         "concat: part " + std::to_string(k)));
          return core::concat(vs, axis);
        });
      },
      py::arg("parts"), py::arg("axis") = 1, "Concatenation along an axis");
  m.def(
      "slice",
      [](py::handle x, int64_t begin, int64_t end) {
        return apply<AnyType>("slice", variable_arg(x, "slice"),
                              [&](const auto& v) { return core::slice(v, begin, end); });
      },
      py::arg("x"), py::arg("begin"), py::arg("end"), "Rows [begin, end)");
  m.def(
      "slice_columns",
      [](py::handle x, int64_t begin, int64_t end) {
        return apply<AnyType>("slice_columns", variable_arg(x, "slice_columns"),
                              [&](const auto& v) { return core::slice_columns(v, begin, end); });
      },
      py::arg("x"), py::arg("begin"), py::arg("end"), "Columns [begin, end) of a 2-D Variable");
  m.def(
      "reshape",
      [](py::handle x, const std::vector<int64_t>& shape) {
        return apply<AnyType>("reshape", variable_arg(x, "reshape"),
                              [&](const auto& v) { return core::reshape(v, core::Shape(shape)); });
      },
      py::arg("x"), py::arg("shape"));
  m.def(
      "transpose",
      [](py::handle x) {
        return apply<AnyType>("transpose", variable_arg(x, "transpose"),
                              [](const auto& v) { return core::transpose(v); });
      },
      py::arg("x"), "The transpose of a 2-D Variable (no conjugation)");
  m.def(
      "index_select",
      [](py::handle x, py::handle index) {
        const core::Index idx = index_arg(index, "index_select: index");
        return apply<AnyType>("index_select", variable_arg(x, "index_select"),
                              [&](const auto& v) { return core::index_select(v, idx); });
      },
      py::arg("x"), py::arg("index"), "Rows x[index]");
  m.def(
      "where",
      [](py::handle condition, py::handle a, py::handle b) {
        const PyVariable bv = variable_arg(b, "where");
        return apply<AnyType>("where", variable_arg(a, "where"), [&](const auto& x) {
          using T = element_of<decltype(x)>;
          core::Tensor<core::real_t<T>> c = to_tensor<core::real_t<T>>(
              as_array(condition, py::dtype::of<core::real_t<T>>()), "where: condition");
          return core::where(c, x, get_variable<T>(bv, "where: b"));
        });
      },
      py::arg("condition"), py::arg("a"), py::arg("b"),
      "a where condition != 0, else b (no gradient to the condition)");

  // ---- graph ops ----------------------------------------------------------------------------
  m.def(
      "gather",
      [](py::handle x, py::handle index) {
        const core::Index idx = index_arg(index, "gather: index");
        return apply<AnyType>("gather", variable_arg(x, "gather"),
                              [&](const auto& v) { return graph::gather(v, idx); });
      },
      py::arg("x"), py::arg("index"), "Rows x[index] (an [E, C] tensor for edge endpoints)");
  m.def(
      "gather_source",
      [](py::handle x, const graph::Graph& g) {
        return apply<AnyType>("gather_source", variable_arg(x, "gather_source"),
                              [&](const auto& v) { return graph::gather_source(v, g); });
      },
      py::arg("x"), py::arg("graph"), "x_j per edge j -> i, in the sender's own frame");
  m.def(
      "gather_target",
      [](py::handle x, const graph::Graph& g) {
        return apply<AnyType>("gather_target", variable_arg(x, "gather_target"),
                              [&](const auto& v) { return graph::gather_target(v, g); });
      },
      py::arg("x"), py::arg("graph"), "x_i per edge j -> i");
  m.def(
      "scatter_sum",
      [](py::handle src, py::handle index, int64_t num_rows) {
        const core::Index idx = index_arg(index, "scatter_sum: index");
        return apply<AnyType>("scatter_sum", variable_arg(src, "scatter_sum"),
                              [&](const auto& v) { return graph::scatter_sum(v, idx, num_rows); });
      },
      py::arg("src"), py::arg("index"), py::arg("num_rows"),
      "out[index[e]] += src[e]: num_rows rows, 0 where nothing arrives");
  m.def(
      "scatter_mean",
      [](py::handle src, py::handle index, int64_t num_rows) {
        const core::Index idx = index_arg(index, "scatter_mean: index");
        return apply<AnyType>("scatter_mean", variable_arg(src, "scatter_mean"),
                              [&](const auto& v) { return graph::scatter_mean(v, idx, num_rows); });
      },
      py::arg("src"), py::arg("index"), py::arg("num_rows"),
      "The mean of the src rows sent to each row (0 where nothing arrives)");
  m.def(
      "edge_sum",
      [](py::handle values, const graph::Graph& g) {
        return apply<AnyType>("edge_sum", variable_arg(values, "edge_sum"),
                              [&](const auto& v) { return graph::edge_sum(v, g); });
      },
      py::arg("edge_values"), py::arg("graph"), "Sum of each node's incoming edge rows [E, C]");
  m.def(
      "edge_mean",
      [](py::handle values, const graph::Graph& g) {
        return apply<AnyType>("edge_mean", variable_arg(values, "edge_mean"),
                              [&](const auto& v) { return graph::edge_mean(v, g); });
      },
      py::arg("edge_values"), py::arg("graph"), "Mean of each node's incoming edge rows [E, C]");
  m.def(
      "rotate_edges",
      [](py::handle values, const graph::Graph& g, py::handle orders) {
        const graph::RotationOrders o = orders_from(orders, "orders");
        return apply<AnyType>("rotate_edges", variable_arg(values, "rotate_edges"),
                              [&](const auto& v) { return graph::rotate_edges(v, g, o); });
      },
      py::arg("edge_values"), py::arg("graph"), py::arg("orders"),
      "rot_ij^k * values[e]: edge rows in the sender's frame brought into the receiver's");
  m.def(
      "rotated_aggregate",
      [](py::handle x, const graph::Graph& g, py::handle orders, const std::string& reduction,
         py::object weights) {
        const graph::RotationOrders o = orders_from(orders, "orders");
        const graph::Reduction r = reduction_arg(reduction);
        const PyVariable xv = variable_arg(x, "rotated_aggregate");
        return apply<AnyType>("rotated_aggregate", xv, [&](const auto& v) {
          using T = element_of<decltype(v)>;
          core::Variable<core::real_t<T>> w;
          if (!weights.is_none())
            w = get_variable<core::real_t<T>>(variable_arg(weights, "rotated_aggregate: weights"),
                                              "rotated_aggregate: weights");
          return graph::rotated_aggregate(v, g, o, r, w);
        });
      },
      py::arg("x"), py::arg("graph"), py::arg("orders"), py::arg("reduction") = "sum",
      py::arg("weights") = py::none(),
      "sum (or mean) over incoming edges of w[e, head] rot_ij^k x_j: one fused kernel");
  m.def(
      "conditioned_orders",
      [](py::handle orders, py::handle powers, int attribute_order) {
        return graph::conditioned_orders(orders_from(orders, "orders"),
                                         orders_from(powers, "powers"), attribute_order);
      },
      py::arg("orders"), py::arg("powers"), py::arg("attribute_order") = 1,
      "The orders k_c + p_c o of channels of orders k times powers p of an order-o attribute");
  m.def(
      "pair_products",
      [](py::handle q, py::handle p, const graph::Graph& g, py::handle orders, int64_t heads,
         py::object powers, int64_t column) {
        const graph::RotationOrders o = orders_from(orders, "orders");
        const PyVariable pv = variable_arg(p, "pair_products");
        return apply<ComplexType>(
            "pair_products", variable_arg(q, "pair_products"), [&](const auto& qv) {
              using T = element_of<decltype(qv)>;
              graph::EdgeAttributePowers attribute;
              if (!powers.is_none())
                attribute = graph::unit_attribute_powers(g, column, orders_from(powers, "powers"));
              return graph::pair_products(qv, get_variable<T>(pv, "pair_products: p"), g, o, heads,
                                          attribute);
            });
      },
      py::arg("q"), py::arg("p"), py::arg("graph"), py::arg("orders"), py::arg("heads") = 1,
      py::arg("powers") = py::none(), py::arg("column") = 0,
      "z[e, h] = sum_{c in head h} conj(q_i[c]) Y_p(r_e) rot_ij^k p_j[c], [E, H] complex, one "
      "fused pass; Re z and |z| are invariant attention logits when q has the conditioned orders");
  m.def(
      "edge_softmax",
      [](py::handle scores, const graph::Graph& g) {
        return apply<RealType>("edge_softmax", variable_arg(scores, "edge_softmax"),
                               [&](const auto& v) { return graph::edge_softmax(v, g); });
      },
      py::arg("scores"), py::arg("graph"),
      "Softmax over each node's incoming edges, per column of scores [E, H]");
}

}  // namespace cvgnn::python
