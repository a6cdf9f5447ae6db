// Bindings of graph/: Graph, GraphBatch, radius graphs, frame perturbations.
#include <cvgnn/graph/frames.h>
#include <cvgnn/graph/graph.h>
#include <cvgnn/graph/graph_batch.h>
#include <cvgnn/graph/radius_graph.h>

#include "bindings.h"

namespace cvgnn::python {

namespace {

py::tuple edges_to_numpy(graph::EdgeList&& edges) {
  return py::make_tuple(vector_to_numpy(std::move(edges.src)),
                        vector_to_numpy(std::move(edges.dst)));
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

// A Generator argument advances the caller's generator; an int seed uses a fresh one.
template <class F>
auto with_generator(py::handle seed_or_generator, F&& f) {
  if (py::isinstance<core::Generator>(seed_or_generator))
    return f(seed_or_generator.cast<core::Generator&>());
  core::Generator gen(seed_or_generator.cast<uint64_t>());
  return f(gen);
}

}  // namespace

void bind_graph(py::module_& m) {
  py::class_<graph::Graph>(m, "Graph", R"doc(
A directed multigraph: edge k carries a message from src[k] to dst[k], optionally with the unit
rotation rot_ij = exp(i(theta_j - theta_i)) and the angle phi_ij (SPEC.md section 1).
Immutable; copies share the data. Graph(num_nodes, src, dst, rotations=None, angles=None).)doc")
      .def(py::init([](int64_t n, py::handle src, py::handle dst, py::handle rot, py::handle ang) {
             return graph::Graph(n, edges_from(src, dst), optional_rotations(rot),
                                 optional_angles(ang));
           }),
           py::arg("num_nodes"), py::arg("src"), py::arg("dst"), py::arg("rotations") = py::none(),
           py::arg("angles") = py::none())
      .def(py::init<>())
      .def_static(
          "from_orientations",
          [](int64_t n, py::handle src, py::handle dst, py::handle theta) {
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
               (g.has_rotations() ? ", rotations" : "") + (g.has_angles() ? ", angles" : "") + ")";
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
      [](py::handle g, py::handle delta) -> py::array {
        py::array a = as_array(g);
        if (a.ndim() < 1) throw py::value_error("perturb_node_features: features need a node axis");
        const std::vector<double> d = to_vector<double>(delta, "delta", a.shape(0));
        if (py::isinstance<py::array_t<cfloat>>(a))
          return to_numpy(graph::perturb_node_features(to_tensor<cfloat>(a, "features"), d));
        if (py::isinstance<py::array_t<cdouble>>(a))
          return to_numpy(graph::perturb_node_features(to_tensor<cdouble>(a, "features"), d));
        throw py::type_error(
            "perturb_node_features: features must be complex64 or complex128, got " +
            dtype_string_of(a));
      },
      py::arg("features"), py::arg("delta"), "g'_i = exp(-i delta_i) g_i for every row i");
  m.def(
      "random_perturbation",
      [](int64_t n, py::handle seed) {
        return vector_to_numpy(with_generator(
            seed, [&](core::Generator& gen) { return graph::random_perturbation(n, gen); }));
      },
      py::arg("num_nodes"), py::arg("seed") = 0,
      "delta_i ~ U[0, 2 pi), one per node; seed: an int or a Generator (advanced)");
  m.def(
      "random_graph",
      [](int64_t n, py::handle seed, double mean_in_degree, double isolated_fraction,
         double repeat_fraction, bool self_loops, bool rotations, bool angles) {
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
}

}  // namespace cvgnn::python
