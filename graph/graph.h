// Graph: a directed multigraph on num_nodes nodes whose edge k carries a message from src[k] to
// dst[k] (PyG's "source_to_target" flow). Edge j -> i may carry the unit complex rotation
// rot_ij = exp(i(theta_j - theta_i)) that maps frame-j coordinates into frame i, and the real
// baseline's edge angle phi_ij = wrap(theta_j - theta_i) in (-pi, pi] (SPEC.md section 1).
//
// Edges may also carry attributes: a complex tensor [E, D] with RotationOrders of dim D. By
// convention the attributes of edge j -> i are expressed in the receiving node i's frame, so a
// channel of order k transforms as e^{-i k delta_i} under a frame change (perturb_graph does
// this); a geometric attribute measured in j's frame is brought into i's by rot_ij^k first.
//
// Everything is validated once, at construction, and then immutable: copies of a Graph share
// their data, and the graph ops (scatter.h, rotated_aggregation.h, ...) keep it alive from their
// backward closures through the same shared pointers, so a graph costs nothing per op.
#pragma once

#include <complex>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <string_view>
#include <typeindex>
#include <typeinfo>
#include <vector>

#include "cvgnn/core/dtype.h"
#include "cvgnn/core/index.h"
#include "cvgnn/core/tensor.h"
#include "cvgnn/graph/radius_graph.h"
#include "cvgnn/graph/rotation_orders.h"

namespace cvgnn::graph {

// The edge structure and its two CSR views. A CSR "by destination" lists, for node i, its
// incoming edges in slots in_ptr[i] .. in_ptr[i+1]-1, in ascending edge order (a stable counting
// sort, so sums run in the same order as a scatter over edges 0..E-1). The CSR by source does the
// same for outgoing edges: it is the transpose the backward passes use, so that every gradient
// row is written exactly once (no scatter, deterministic).
struct Topology {
  int64_t num_nodes = 0;
  core::Index src, dst;

  std::vector<int64_t> in_ptr;    // [N + 1]
  std::vector<int64_t> in_edge;   // [E]: edge id of each incoming slot
  std::vector<int64_t> in_src;    // [E]: src[in_edge[k]]
  std::vector<int64_t> out_ptr;   // [N + 1]
  std::vector<int64_t> out_edge;  // [E]: edge id of each outgoing slot
  std::vector<int64_t> out_dst;   // [E]: dst[out_edge[k]]

  std::vector<double> in_count;      // [N]: incoming edges per node, as a real number
  std::vector<double> inv_in_count;  // [N]: 1 / max(in_count, 1) (0 edges -> mean 0)

  int64_t num_edges() const { return src.size(); }
};

// Per-edge frame data in edge order, plus the rotations pre-permuted into the CSR orders the
// kernels stream through. `rotations` and `angles` are each one per edge or empty (absent); the
// permuted arrays are empty when the rotations are.
struct EdgeFrames {
  std::vector<core::cdouble> rotations;    // [E] or empty
  std::vector<double> angles;              // [E] or empty
  std::vector<core::cdouble> in_rotation;  // [E]: rotations[in_edge[k]]
  // [E]: conj(rot_ij) / max(count_i, 1) for outgoing slot k of edge j -> i: the whole backward
  // weight of rotated_mean for that slot.
  std::vector<core::cdouble> out_weight;
  // [N]: mean_{j -> i} phi_ij (0 for a node without incoming edges): a constant of the graph
  // that the real baseline feeds every layer, computed on first use (Graph::in_angle_mean) so
  // that graphs only an invariant model sees never pay for it.
  mutable std::once_flag in_angle_mean_once;
  mutable std::vector<double> in_angle_mean;
  // in_rotation and out_weight rounded to complex<float>, as float kernels round them per slot
  // (so the same bits), made on first use (Graph::float_rotations): a float kernel then reads
  // 8 bytes a slot and converts nothing.
  struct FloatRotations {
    std::vector<std::complex<float>> in_rotation, out_weight;
  };
  mutable std::once_flag float_rotations_once;
  mutable FloatRotations float_rotations;
  // Graph::memo's values, by key (with their type, checked on every lookup).
  struct MemoEntry {
    std::type_index type;
    std::shared_ptr<const void> value;
  };
  mutable std::mutex memo_mutex;
  mutable std::map<std::string, MemoEntry, std::less<>> memo;
};

// Per-edge attributes in edge order and how their channels transform.
struct EdgeAttributes {
  core::Tensor<core::cdouble> values;  // [E, D]
  RotationOrders orders;               // dim D
  // Unique to this set of attributes (never reused): values derived from attributes are kept in
  // Graph::memo under keys that name it, since graphs that share their frames (and so their
  // memo) may carry other attributes.
  uint64_t id = 0;
  // The attributes with a fresh id.
  static std::shared_ptr<const EdgeAttributes> make(core::Tensor<core::cdouble> values,
                                                    RotationOrders orders);
};

class Graph {
 public:
  // Rotations must have modulus 1 to within this (absolute) tolerance.
  static constexpr double kUnitTolerance = 1e-6;

  Graph();  // no nodes, no edges

  // Edge k is src[k] -> dst[k]. `rotations` and `angles` are either empty (absent) or one per
  // edge. Throws core::Error naming the problem for: mismatched lengths, a negative or
  // out-of-range node index, num_nodes < 0 or so large that the per-node arrays would not fit
  // in core::usable_memory_bytes(), a non-finite or non-unit rotation, a non-finite angle or
  // one outside (-pi, pi], and a rotation that disagrees with exp(i*angle).
  Graph(int64_t num_nodes, core::Index src, core::Index dst,
        std::vector<core::cdouble> rotations = {}, std::vector<double> angles = {});
  // EdgeList is taken by value: pass a temporary (e.g. radius_graph's result) to move it in.
  Graph(int64_t num_nodes, EdgeList edges, std::vector<core::cdouble> rotations = {},
        std::vector<double> angles = {});

  // Which per-edge frame data from_orientations computes. A model reads one kind (the invariant
  // model the rotations, the real baseline the angles), so building only that saves much of
  // a graph's construction (nn::GraphModel::frame_parts says which one a model reads).
  enum class FrameParts { kRotations = 1, kAngles = 2, kBoth = 3 };

  // Rotations and angles from per-node orientations theta (one per node):
  // rot_ij = exp(i(theta_j - theta_i)), phi_ij = wrap(theta_j - theta_i); only those `parts`
  // asks for (the graph has no rotations, or no angles, otherwise).
  static Graph from_orientations(int64_t num_nodes, EdgeList edges, std::span<const double> theta,
                                 FrameParts parts = FrameParts::kBoth);
  // Rotations only, from the unit orientations u_i = exp(i theta_i) (one per node; finite and of
  // modulus 1 to within kUnitTolerance, else core::Error): rot_ij = u_j conj(u_i), the same bits
  // as from_orientations with u_i = std::polar(1.0, theta_i). For a caller that builds many
  // graphs over the same nodes' orientations (a training minibatch of stored swarm states) and
  // keeps u: the per-node sincos is a large part of a rotations-only construction.
  static Graph from_unit_orientations(int64_t num_nodes, EdgeList edges,
                                      std::span<const core::cdouble> units);

  // The same topology (shared, not copied) with other per-edge rotations and angles; edge
  // attributes are kept.
  Graph with_edge_frames(std::vector<core::cdouble> rotations,
                         std::vector<double> angles = {}) const;
  // The same topology and frames with edge attributes [E, D] whose channels have `orders`
  // (dim D), expressed in each edge's receiving frame (see above). Throws core::Error for a
  // shape other than [E, orders.dim()] or a non-finite entry.
  Graph with_edge_attributes(core::Tensor<core::cdouble> attributes, RotationOrders orders) const;
  // The same graph without edge attributes.
  Graph without_edge_attributes() const;

  int64_t num_nodes() const { return topo_->num_nodes; }
  int64_t num_edges() const { return topo_->num_edges(); }
  const core::Index& src() const { return topo_->src; }
  const core::Index& dst() const { return topo_->dst; }

  // True when every edge has one (vacuously true for a graph without edges).
  bool has_rotations() const { return frames_->rotations.size() == size_t(num_edges()); }
  bool has_angles() const { return frames_->angles.size() == size_t(num_edges()); }
  const std::vector<core::cdouble>& rotations() const { return frames_->rotations; }
  const std::vector<double>& angles() const { return frames_->angles; }
  // mean_{j -> i} phi_ij per node, computed once on first use (throws without angles).
  const std::vector<double>& in_angle_mean() const;
  // The in-CSR rotations and out-CSR weights of edge_frames() as complex<float>, computed once
  // on first use (throws without rotations).
  const EdgeFrames::FloatRotations& float_rotations() const;
  bool has_edge_attributes() const { return static_cast<bool>(attributes_); }
  // [E, D]; throws if the graph has none.
  const core::Tensor<core::cdouble>& edge_attributes() const;
  // Their orders; no channels if the graph has none.
  const RotationOrders& edge_attribute_orders() const;
  const std::shared_ptr<const EdgeAttributes>& edge_attributes_ptr() const { return attributes_; }

  // As [E, 1] tensors (for building messages from core ops); throw if absent.
  core::Tensor<core::cdouble> rotation_tensor() const;
  // rot_ij^k per edge as [E, 1] (k < 0: conj(rot_ij)^|k|; k = 0: ones); throws without rotations.
  core::Tensor<core::cdouble> rotation_power_tensor(int k) const;
  core::Tensor<double> angle_tensor() const;

  // Incoming edges per node as reals, and max(count, 1): what mean aggregation divides by.
  const std::vector<double>& in_degree() const { return topo_->in_count; }
  core::Tensor<double> mean_divisor_tensor() const;  // [N, 1]

  // A value computed from this graph's topology and frames (never its edge attributes, unless
  // the key names them by EdgeAttributes::id) by make() on the first call with `key`, then shared
  // by every copy of the graph and by the graphs that differ from it only in their edge attributes:
  // PyG's `cached=True` for graph constants such as a GCN layer's edge weights, or the graph with
  // self loops a layer adds on every forward. Thread-safe (two threads may both run make(), one
  // result is kept; make() may use memo itself). Prefix keys with your project's name; the
  // library's start with "cvgnn.". Throws core::Error if `key` was stored with another type T.
  template <class T, class Make>
  std::shared_ptr<const T> memo(std::string_view key, Make&& make) const;

  const Topology& topology() const { return *topo_; }
  const EdgeFrames& edge_frames() const { return *frames_; }
  const std::shared_ptr<const Topology>& topology_ptr() const { return topo_; }
  const std::shared_ptr<const EdgeFrames>& edge_frames_ptr() const { return frames_; }

 private:
  friend class GraphBatch;
  // Builds the looped CSRs from this graph's (no re-sorting, no re-validation).
  friend Graph add_self_loops(const Graph& graph, const core::Tensor<core::cdouble>& fill);
  Graph(std::shared_ptr<const Topology> topo, std::vector<core::cdouble> rotations,
        std::vector<double> angles, bool validate_frames);
  // Parts assembled elsewhere (GraphBatch concatenates its members' CSRs).
  Graph(std::shared_ptr<const Topology> topo, std::shared_ptr<const EdgeFrames> frames,
        std::shared_ptr<const EdgeAttributes> attributes = nullptr)
      : topo_(std::move(topo)), frames_(std::move(frames)), attributes_(std::move(attributes)) {}

  [[noreturn]] static void memo_type_mismatch(std::string_view key);

  std::shared_ptr<const Topology> topo_;
  std::shared_ptr<const EdgeFrames> frames_;
  std::shared_ptr<const EdgeAttributes> attributes_;  // null: none
};

template <class T, class Make>
std::shared_ptr<const T> Graph::memo(std::string_view key, Make&& make) const {
  const EdgeFrames& f = *frames_;
  const auto lookup = [&]() -> std::shared_ptr<const T> {
    const auto it = f.memo.find(key);
    if (it == f.memo.end()) return nullptr;
    if (it->second.type != std::type_index(typeid(T))) memo_type_mismatch(key);
    return std::static_pointer_cast<const T>(it->second.value);
  };
  {
    std::lock_guard<std::mutex> lock(f.memo_mutex);
    if (auto found = lookup()) return found;
  }
  // Computed outside the lock, so that make() may memo other values of this graph.
  auto value = std::make_shared<const T>(std::forward<Make>(make)());
  std::lock_guard<std::mutex> lock(f.memo_mutex);
  if (auto found = lookup()) return found;
  f.memo.emplace(std::string(key), EdgeFrames::MemoEntry{std::type_index(typeid(T)), value});
  return value;
}

}  // namespace cvgnn::graph
