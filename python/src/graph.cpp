// Bindings of graph/: Graph, GraphBatch, radius graphs, frame perturbations.
#include <cvgnn/graph/frames.h>
#include <cvgnn/graph/graph.h>
#include <cvgnn/graph/graph_batch.h>
#include <cvgnn/graph/graph_transforms.h>
#include <cvgnn/graph/radius_graph.h>
#include <cvgnn/graph/rotation_orders.h>

#include <limits>

#include "bindings.h"

namespace cvgnn::python {

namespace {

py::tuple edges_to_numpy(graph::EdgeList&& edges) {
  return py::make_tuple(vector_to_numpy(std::move(edges.src)),
                        vector_to_numpy(std::move(edges.dst)));
}

// A node count: an integer in [0, 2**63); graph::Graph refuses one too large for memory.
int64_t num_nodes_arg(py::handle obj, const char* fn) {
  return int_arg(obj, std::string(fn) + ": num_nodes", 0, std::numeric_limits<int64_t>::max());
}

graph::EdgeList edges_from(py::handle src, py::handle dst) {
  graph::EdgeList e{to_index(src, "src"), to_index(dst, "dst")};
  if (e.src.size() != e.dst.size())
    throw py::value_error("src and dst must have the same length, got " +
                          std::to_string(e.src.size()) + " and " + std::to_string(e.dst.size()));
  return e;
}

std::vector<cdouble> optional_rotations(py::handle obj) {
  return obj.is_none() ? std::vector<cdouble>{} : to_vector<cdouble>(obj, "rotations");
}
std::vector<double> optional_angles(py::handle obj) {
  return obj.is_none() ? std::vector<double>{} : to_vector<double>(obj, "angles");
}

// radius_graph on [N, 2] float32 / float64 positions or [N] complex128 points.
py::tuple radius_graph_any(py::handle positions, double r, py::object ptr) {
  py::array a = as_array(positions);
  const bool batched = !ptr.is_none();
  const std::vector<int64_t> offsets = batched ? to_index(ptr, "ptr") : std::vector<int64_t>{};
  if (py::isinstance<py::array_t<cdouble>>(a)) {
    if (batched) throw py::value_error("radius_graph: ptr needs [N, 2] real positions");
    const std::vector<cdouble> points = to_vector<cdouble>(a, "positions");
    graph::EdgeList e;
    {
      py::gil_scoped_release release;
      e = graph::radius_graph(points, r);
    }
    return edges_to_numpy(std::move(e));
  }
  auto run = [&](auto tensor) {
    graph::EdgeList e;
    py::gil_scoped_release release;
    e = batched ? graph::radius_graph(tensor, offsets, r) : graph::radius_graph(tensor, r);
    return e;
  };
  if (py::isinstance<py::array_t<float>>(a))
    return edges_to_numpy(run(to_tensor<float>(a, "positions", {-1, 2})));
  if (py::isinstance<py::array_t<double>>(a))
    return edges_to_numpy(run(to_tensor<double>(a, "positions", {-1, 2})));
  throw py::type_error(
      "radius_graph: positions must be float32/float64 of shape (N, 2) or complex128 of shape "
      "(N,), got dtype " +
      dtype_string_of(a));
}

template <class T>
py::list split_nodes(const graph::GraphBatch& b, py::handle nodes) {
  py::list out;
  for (auto& part : b.split_nodes(to_tensor<T>(nodes, "nodes")))
    out.append(to_numpy(std::move(part)));
  return out;
}

template <class T>
py::array collate_nodes(const graph::GraphBatch& b, const py::list& parts) {
  std::vector<core::Tensor<T>> tensors;
  for (std::size_t k = 0; k < parts.size(); ++k)
    tensors.push_back(to_tensor<T>(parts[k], "parts[" + std::to_string(k) + "]"));
  return to_numpy(b.collate_nodes(tensors));
}

// Dispatches on the dtype of `sample` over the four element types.
template <template <class> class F, class... Args>
auto by_dtype(py::handle sample, const char* what, Args&&... args) {
  py::array a = as_array(sample);
  if (py::isinstance<py::array_t<float>>(a)) return F<float>::run(std::forward<Args>(args)...);
  if (py::isinstance<py::array_t<double>>(a)) return F<double>::run(std::forward<Args>(args)...);
  if (py::isinstance<py::array_t<cfloat>>(a)) return F<cfloat>::run(std::forward<Args>(args)...);
  if (py::isinstance<py::array_t<cdouble>>(a)) return F<cdouble>::run(std::forward<Args>(args)...);
  throw py::type_error(std::string(what) +
                       ": dtype must be float32, float64, complex64 or complex128, got " +
                       dtype_string_of(a));
}
template <class T>
struct SplitNodes {
  static py::list run(const graph::GraphBatch& b, py::handle nodes) {
    return split_nodes<T>(b, nodes);
  }
};
template <class T>
struct CollateNodes {
  static py::array run(const graph::GraphBatch& b, const py::list& parts) {
    return collate_nodes<T>(b, parts);
  }
};

graph::RotationOrders orders_arg(py::handle obj, const char* what) {
  if (py::isinstance<graph::RotationOrders>(obj)) return obj.cast<graph::RotationOrders>();
  if (py::isinstance<py::str>(obj)) return graph::RotationOrders::parse(obj.cast<std::string>());
  throw py::type_error(std::string(what) + " must be a RotationOrders or a string such as \"3x1\"");
}

// [E, D] complex128 edge attributes with their orders.
graph::Graph attach_edge_attributes(const graph::Graph& g, py::handle attributes,
                                    py::handle orders) {
  core::Tensor<cdouble> a = to_tensor<cdouble>(attributes, "edge_attributes");
  graph::RotationOrders o = orders.is_none()
                                ? graph::RotationOrders::uniform(a.rank() == 2 ? a.dim(1) : 0, 0)
                                : orders_arg(orders, "edge_attribute_orders");
  return g.with_edge_attributes(std::move(a), std::move(o));
}

void bind_rotation_orders(py::module_& m) {
  using graph::RotationOrders;
  py::class_<RotationOrders>(m, "RotationOrders", R"doc(
How the channels of a feature tensor transform under a change of frame (SPEC.md section 6), like
e3nn's Irreps: a channel of order k at node i becomes exp(-i k delta_i) z. Written as blocks
"multiplicity x order" in channel order: RotationOrders("2x0+4x1") is two invariant channels
followed by four of order 1; a bare "1" is one channel of order 1. Strings are accepted wherever
a RotationOrders is expected.)doc")
      .def(py::init<>())
      .def(py::init([](const std::string& text) { return RotationOrders::parse(text); }),
           py::arg("text"))
      .def(py::init([](const std::vector<std::pair<int64_t, int>>& blocks) {
             std::vector<graph::OrderBlock> b;
             for (const auto& [mult, order] : blocks) b.push_back({mult, order});
             return RotationOrders(std::move(b));
           }),
           py::arg("blocks"), "From (multiplicity, order) pairs")
      .def_static("parse", &RotationOrders::parse, py::arg("text"))
      .def_static("uniform", &RotationOrders::uniform, py::arg("channels"), py::arg("order"),
                  "`channels` channels of order `order`")
      .def_property_readonly("dim", &RotationOrders::dim, "Total channels")
      .def_property_readonly(
          "blocks",
          [](const RotationOrders& o) {
            py::list out;
            for (const auto& b : o.blocks()) out.append(py::make_tuple(b.multiplicity, b.order));
            return out;
          },
          "(multiplicity, order) pairs")
      .def(
          "channel_orders",
          [](const RotationOrders& o) {
            std::vector<int> k = o.channel_orders();
            return vector_to_numpy(std::vector<int64_t>(k.begin(), k.end()));
          },
          "The order of every channel, as an int64 array")
      .def("order", &RotationOrders::order, py::arg("channel"))
      .def_property_readonly("is_invariant", &RotationOrders::is_invariant)
      .def("is_uniform", &RotationOrders::is_uniform, py::arg("order"))
      .def("negated", &RotationOrders::negated, "The orders of conj (k -> -k)")
      .def("__add__", &RotationOrders::operator+)
      .def("__add__", [](const RotationOrders& a,
                         const std::string& b) { return a + RotationOrders::parse(b); })
      .def(
          "slices",
          [](const RotationOrders& o) {
            py::list out;
            for (const graph::OrderSlice& s : o.slices())
              out.append(py::make_tuple(s.order, py::slice(s.begin, s.end, 1)));
            return out;
          },
          "One (order, slice of channels) per block, in channel order")
      .def("count", &RotationOrders::count, py::arg("order"), "Channels of this order")
      .def_property_readonly("distinct_orders", &RotationOrders::distinct_orders,
                             "The orders present, ascending")
      .def_property_readonly("max_abs_order", &RotationOrders::max_abs_order)
      .def("slice", &RotationOrders::slice, py::arg("begin"), py::arg("end"),
           "The orders of channels [begin, end)")
      .def("repeated", &RotationOrders::repeated, py::arg("times"))
      .def("shifted", &RotationOrders::shifted, py::arg("order"),
           "The orders times an edge attribute of this order (k -> k + a)")
      .def("__mul__", &RotationOrders::operator*,
           "The orders of the full planar product: channel c * len(other) + d has k(c) + k(d)")
      .def(
          "sorted",
          [](const RotationOrders& o) {
            auto s = o.sorted();
            return py::make_tuple(s.orders, vector_to_numpy(std::move(s.permutation)));
          },
          "(orders grouped by ascending order, permutation): sorted channel i is channel "
          "permutation[i]")
      .def("__len__", &RotationOrders::dim)
      .def("__eq__", [](const RotationOrders& a, const RotationOrders& b) { return a == b; })
      .def("__eq__", [](const RotationOrders& a,
                        const std::string& b) { return a == RotationOrders::parse(b); })
      .def("__hash__", [](const RotationOrders& o) { return py::hash(py::str(o.to_string())); })
      .def("__str__", &RotationOrders::to_string)
      .def("__repr__",
           [](const RotationOrders& o) { return "RotationOrders(\"" + o.to_string() + "\")"; });
  py::implicitly_convertible<py::str, RotationOrders>();
}

}  // namespace

namespace {

// Graph.constant(key, make): a graph constant computed once per graph (Graph::memo).
template <class T>
py::object graph_constant(const graph::Graph& g, const std::string& key, const py::function& make) {
  // make() runs with the GIL held; memo calls it at most once per graph and key (two threads
  // may both run it; one result is kept).
  std::shared_ptr<const core::Tensor<T>> t =
      g.memo<core::Tensor<T>>("python." + key + "." + dtype_string<T>(), [&] {
        py::object values =
            py::module_::import("numpy").attr("ascontiguousarray")(make(), py::dtype::of<T>());
        return to_tensor<T>(values, "Graph.constant(" + key + ")");
      });
  return py::cast(wrap(core::Variable<T>(core::Tensor<T>(*t))));
}

}  // namespace

void bind_graph(py::module_& m) {
  bind_rotation_orders(m);
  py::class_<graph::Graph>(m, "Graph", R"doc(
A directed multigraph: edge k carries a message from src[k] to dst[k], optionally with the unit
rotation rot_ij = exp(i(theta_j - theta_i)) and the angle phi_ij (SPEC.md section 1).
Immutable; copies share the data. Graph(num_nodes, src, dst, rotations=None, angles=None).)doc")
      .def(py::init([](py::handle num_nodes, py::handle src, py::handle dst, py::handle rot,
                       py::handle ang, py::handle attributes, py::handle attribute_orders) {
             graph::Graph g(num_nodes_arg(num_nodes, "Graph"), edges_from(src, dst),
                            optional_rotations(rot), optional_angles(ang));
             if (!attributes.is_none())
               return attach_edge_attributes(g, attributes, attribute_orders);
             if (!attribute_orders.is_none())
               throw py::value_error("edge_attribute_orders given without edge_attributes");
             return g;
           }),
           py::arg("num_nodes"), py::arg("src"), py::arg("dst"), py::arg("rotations") = py::none(),
           py::arg("angles") = py::none(), py::kw_only(), py::arg("edge_attributes") = py::none(),
           py::arg("edge_attribute_orders") = py::none())
      .def(py::init<>())
      .def_static(
          "from_orientations",
          [](py::handle num_nodes, py::handle src, py::handle dst, py::handle theta) {
            const int64_t n = num_nodes_arg(num_nodes, "Graph.from_orientations");
            const std::vector<double> t = to_vector<double>(theta, "theta", n);
            return graph::Graph::from_orientations(n, edges_from(src, dst), t);
          },
          py::arg("num_nodes"), py::arg("src"), py::arg("dst"), py::arg("theta"),
          "Rotations and angles from per-node orientations theta")
      .def_static(
          "from_positions",
          [](py::handle positions, double r, py::handle theta) {
            py::tuple e = radius_graph_any(positions, r, py::none());
            const py::array p = as_array(positions);
            const int64_t n = p.shape(0);
            if (theta.is_none()) return graph::Graph(n, edges_from(e[0], e[1]));
            return graph::Graph::from_orientations(n, edges_from(e[0], e[1]),
                                                   to_vector<double>(theta, "theta", n));
          },
          py::arg("positions"), py::arg("radius"), py::arg("theta") = py::none(),
          "The radius graph of `positions` (edges j -> i for |p_i - p_j| < radius), with frames "
          "from `theta` when given")
      .def(
          "with_edge_frames",
          [](const graph::Graph& g, py::handle rot, py::handle ang) {
            return g.with_edge_frames(optional_rotations(rot), optional_angles(ang));
          },
          py::arg("rotations"), py::arg("angles") = py::none())
      .def("with_edge_attributes", &attach_edge_attributes, py::arg("edge_attributes"),
           py::arg("orders") = py::none(),
           "The same graph with complex128 edge attributes [E, D] whose channels have `orders` "
           "(default: D invariant channels), expressed in each edge's receiving frame")
      .def("without_edge_attributes", &graph::Graph::without_edge_attributes)
      .def_property_readonly("has_edge_attributes", &graph::Graph::has_edge_attributes)
      .def_property_readonly(
          "edge_attributes",
          [](py::object self) -> py::object {
            const auto& g = self.cast<const graph::Graph&>();
            if (!g.has_edge_attributes()) return py::none();
            return view_numpy(g.edge_attributes(), self, /*writeable=*/false);
          },
          "[E, D] complex128 (read-only view), or None")
      .def_property_readonly("edge_attribute_orders", &graph::Graph::edge_attribute_orders)
      .def_property_readonly("num_nodes", &graph::Graph::num_nodes)
      .def_property_readonly("num_edges", &graph::Graph::num_edges)
      .def_property_readonly("src",
                             [](py::object self) {
                               return vector_view(self.cast<const graph::Graph&>().src().values(),
                                                  self);
                             })
      .def_property_readonly("dst",
                             [](py::object self) {
                               return vector_view(self.cast<const graph::Graph&>().dst().values(),
                                                  self);
                             })
      .def_property_readonly("has_rotations", &graph::Graph::has_rotations)
      .def_property_readonly("has_angles", &graph::Graph::has_angles)
      .def_property_readonly("rotations",
                             [](py::object self) -> py::object {
                               const auto& g = self.cast<const graph::Graph&>();
                               if (!g.has_rotations()) return py::none();
                               return vector_view(g.rotations(), self);
                             })
      .def_property_readonly("angles",
                             [](py::object self) -> py::object {
                               const auto& g = self.cast<const graph::Graph&>();
                               if (!g.has_angles()) return py::none();
                               return vector_view(g.angles(), self);
                             })
      .def_property_readonly("in_degree",
                             [](py::object self) {
                               return vector_view(self.cast<const graph::Graph&>().in_degree(),
                                                  self);
                             })
      .def_property_readonly("in_angle_mean",
                             [](py::object self) {
                               return vector_view(self.cast<const graph::Graph&>().in_angle_mean(),
                                                  self);
                             })
      .def("__repr__", [](const graph::Graph& g) {
        return "Graph(num_nodes=" + std::to_string(g.num_nodes()) +
               ", num_edges=" + std::to_string(g.num_edges()) +
               (g.has_rotations() ? ", rotations" : "") + (g.has_angles() ? ", angles" : "") +
               (g.has_edge_attributes()
                    ? ", edge attributes " + g.edge_attribute_orders().to_string()
                    : std::string()) +
               ")";
      });

  py::class_<graph::GraphBatch>(m, "GraphBatch",
                                "Graphs collated into one disjoint graph, as PyG's Batch")
      .def(py::init<const std::vector<graph::Graph>&>(), py::arg("graphs"))
      .def_property_readonly("graph", &graph::GraphBatch::graph)
      .def_property_readonly("num_graphs", &graph::GraphBatch::num_graphs)
      .def_property_readonly("num_nodes", &graph::GraphBatch::num_nodes)
      .def_property_readonly("num_edges", &graph::GraphBatch::num_edges)
      .def_property_readonly("ptr",
                             [](py::object self) {
                               return vector_view(self.cast<const graph::GraphBatch&>().ptr(),
                                                  self);
                             })
      .def_property_readonly("edge_ptr",
                             [](py::object self) {
                               return vector_view(self.cast<const graph::GraphBatch&>().edge_ptr(),
                                                  self);
                             })
      .def_property_readonly("batch",
                             [](py::object self) {
                               return vector_view(
                                   self.cast<const graph::GraphBatch&>().batch().values(), self);
                             })
      .def(
          "collate_nodes",
          [](const graph::GraphBatch& b, const py::list& parts) {
            if (parts.empty()) throw py::value_error("collate_nodes: no parts");
            return by_dtype<CollateNodes>(parts[0], "collate_nodes", b, parts);
          },
          py::arg("parts"), "Per-graph node arrays [n_b, ...] stacked into [N, ...]")
      .def(
          "split_nodes",
          [](const graph::GraphBatch& b, py::handle nodes) {
            return by_dtype<SplitNodes>(nodes, "split_nodes", b, nodes);
          },
          py::arg("nodes"), "[N, ...] back into one [n_b, ...] array per graph");

  m.def("radius_graph", &radius_graph_any, py::arg("positions"), py::arg("radius"),
        py::arg("ptr") = py::none(),
        "Edges j -> i for every pair with |p_i - p_j| < radius, as (src, dst) int64 arrays sorted "
        "by (dst, src). positions: float (N, 2) or complex128 (N,); ptr: batch offsets.");
  m.def("wrap_angle", &graph::wrap_angle, py::arg("angle"), "The congruent angle in (-pi, pi]");
  m.def(
      "perturb_graph",
      [](const graph::Graph& g, py::handle delta) {
        return graph::perturb_graph(g, to_vector<double>(delta, "delta", g.num_nodes()));
      },
      py::arg("graph"), py::arg("delta"),
      "delta |> G: rot'_ij = exp(i(delta_j - delta_i)) rot_ij, phi'_ij = wrap(phi_ij + delta_j - "
      "delta_i)");
  m.def(
      "perturb_node_features",
      [](py::handle g, py::handle delta, py::handle orders) -> py::array {
        py::array a = as_array(g);
        if (a.ndim() < 1) throw py::value_error("perturb_node_features: features need a node axis");
        const std::vector<double> d = to_vector<double>(delta, "delta", a.shape(0));
        auto run = [&](auto t) {
          using T = decltype(t);
          core::Tensor<T> x = to_tensor<T>(a, "features");
          if (orders.is_none()) return to_numpy(graph::perturb_node_features(x, d));
          return to_numpy(graph::perturb_node_features(x, d, orders_arg(orders, "orders")));
        };
        if (py::isinstance<py::array_t<cfloat>>(a)) return run(cfloat{});
        if (py::isinstance<py::array_t<cdouble>>(a)) return run(cdouble{});
        throw py::type_error(
            "perturb_node_features: features must be complex64 or complex128, got " +
            dtype_string_of(a));
      },
      py::arg("features"), py::arg("delta"), py::arg("orders") = py::none(),
      "g'_i = exp(-i delta_i) g_i for every row i; with orders, channel c of order k gets "
      "exp(-i k delta_i)");
  m.def(
      "add_self_loops",
      [](const graph::Graph& g, py::handle fill) {
        if (fill.is_none()) return graph::add_self_loops(g);
        return graph::add_self_loops(g, to_tensor<cdouble>(fill, "fill"));
      },
      py::arg("graph"), py::arg("fill") = py::none(),
      "G with one edge i -> i per node appended (rotation 1, angle 0; edge attributes `fill` "
      "[D] or zeros)");
  m.def(
      "random_perturbation",
      [](py::handle num_nodes, py::handle seed) {
        const int64_t n = num_nodes_arg(num_nodes, "random_perturbation");
        return vector_to_numpy(with_generator(
            seed, [&](core::Generator& gen) { return graph::random_perturbation(n, gen); }));
      },
      py::arg("num_nodes"), py::arg("seed") = 0,
      "delta_i ~ U[0, 2 pi), one per node; seed: an int or a Generator (advanced)");
  m.def(
      "random_graph",
      [](py::handle num_nodes, py::handle seed, double mean_in_degree, double isolated_fraction,
         double repeat_fraction, bool self_loops, bool rotations, bool angles) {
        const int64_t n = num_nodes_arg(num_nodes, "random_graph");
        graph::RandomGraphOptions o;
        o.mean_in_degree = mean_in_degree;
        o.isolated_fraction = isolated_fraction;
        o.repeat_fraction = repeat_fraction;
        o.self_loops = self_loops;
        o.rotations = rotations;
        o.angles = angles;
        return with_generator(seed,
                              [&](core::Generator& gen) { return graph::random_graph(n, gen, o); });
      },
      py::arg("num_nodes"), py::arg("seed") = 0, py::arg("mean_in_degree") = 4.0,
      py::arg("isolated_fraction") = 0.15, py::arg("repeat_fraction") = 0.2,
      py::arg("self_loops") = true, py::arg("rotations") = true, py::arg("angles") = true,
      "A random multigraph for tests (random edge order, multi-edges, isolated nodes, frames)");
  // Graph constants for layers written in Python (message_passing.cpp).
  py::reinterpret_borrow<py::class_<graph::Graph>>(m.attr("Graph"))
      .def(
          "constant",
          [](const graph::Graph& g, const std::string& key, const py::function& make,
             py::handle dtype) -> py::object {
            const std::string d =
                py::str(py::dtype::from_args(py::reinterpret_borrow<py::object>(dtype)))
                    .cast<std::string>();
            if (d == "float32") return graph_constant<float>(g, key, make);
            if (d == "float64") return graph_constant<double>(g, key, make);
            if (d == "complex64") return graph_constant<cfloat>(g, key, make);
            if (d == "complex128") return graph_constant<cdouble>(g, key, make);
            throw py::type_error(
                "Graph.constant: dtype must be float32, float64, complex64 or "
                "complex128, got " +
                d);
          },
          py::arg("key"), py::arg("make"), py::arg("dtype"),
          "A constant of the graph's topology and frames, such as a GCN's edge weights: make() "
          "(returning an array) runs on the first call with `key` and dtype; later calls, on this "
          "graph or its copies, return the kept values as a Variable without a gradient. make "
          "must not depend on anything but the graph (PyG's cached=True).");
}

}  // namespace cvgnn::python
