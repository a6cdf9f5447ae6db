#include "cvgnn/graph/graph.h"

#include <atomic>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/core/memory.h"
#include "cvgnn/graph/angle.h"
#include "cvgnn/graph/detail/csr_kernels.h"

namespace cvgnn::graph {

namespace {

using core::cdouble;
using core::Error;

// in_ptr, out_ptr, in_count, inv_in_count and one int64 of sort scratch per node.
constexpr double kBytesPerNode = 48.0;

[[noreturn]] void fail(const std::string& message) {
  throw Error("Graph: " + message);
}

// Stable counting sort of edges by `key` (src or dst): ptr[N+1], slot -> edge id, slot -> other
// endpoint (detail::stable_key_order). Keys already in ascending order (radius_graph's
// destinations, and so every batch of its graphs) make the permutation the identity: then the
// slots are filled by sequential copies.
void build_csr(int64_t n, const core::Index& key, const core::Index& other,
               std::vector<int64_t>& ptr, std::vector<int64_t>& edge,
               std::vector<int64_t>& other_of_slot) {
  const int64_t e = key.size();
  const int64_t* o = other.data();
  detail::stable_key_order(key.data(), e, n, ptr, edge);
  if (edge.empty()) {
    edge.resize(e);
    for (int64_t j = 0; j < e; ++j) edge[j] = j;
    other_of_slot.assign(o, o + e);
    return;
  }
  other_of_slot.resize(e);
  for (int64_t s = 0; s < e; ++s) other_of_slot[s] = o[edge[s]];
}

// The CSR by source when every node sends as many edges as it receives (a symmetric graph:
// radius graphs and their batches): then its offsets are the CSR by destination's, and one pass
// in edge order places every edge at its node's next slot, which is the stable counting sort's
// order without its counting pass. Returns false when the degrees do not balance (a node's
// slots ran past its offsets: checked at the end, writes kept in bounds meanwhile); the caller
// then sorts.
bool build_balanced_out_csr(const Topology& t, std::vector<int64_t>& ptr,
                            std::vector<int64_t>& edge, std::vector<int64_t>& other_of_slot) {
  const int64_t e = t.num_edges(), n = t.num_nodes;
  const int64_t *src = t.src.data(), *dst = t.dst.data();
  std::vector<int64_t> next(t.in_ptr.begin(), t.in_ptr.end() - 1);
  edge.resize(e);
  other_of_slot.resize(e);
  for (int64_t k = 0; k < e; ++k) {
    const int64_t slot = std::min(next[src[k]]++, e - 1);
    edge[slot] = k;
    other_of_slot[slot] = dst[k];
  }
  int64_t off = 0;
  for (int64_t j = 0; j < n; ++j) off |= next[j] ^ t.in_ptr[j + 1];
  if (off != 0) return false;
  ptr = t.in_ptr;
  return true;
}

void check_endpoints(const core::Index& index, int64_t n, const char* name) {
  const int64_t* p = index.data();
  const int64_t e = index.size();
  // One branch-free pass (it vectorises); the slow search for the culprit only on failure.
  int64_t bad = 0;
  for (int64_t k = 0; k < e; ++k) bad |= int64_t(uint64_t(p[k]) >= uint64_t(n));
  if (!bad) return;
  for (int64_t k = 0; k < e; ++k)
    if (p[k] < 0 || p[k] >= n) {
      std::ostringstream msg;
      msg << name << "[" << k << "] = " << p[k] << (p[k] < 0 ? " is negative" : " is out of range")
          << " for a graph of " << n << " nodes";
      fail(msg.str());
    }
}

std::shared_ptr<const Topology> make_topology(int64_t num_nodes, core::Index src, core::Index dst) {
  if (num_nodes < 0) fail("num_nodes = " + std::to_string(num_nodes) + " is negative");
  // The per-node arrays (two CSR offsets, the counts and their inverses, the sorts' scratch)
  // are allocated before anything else could notice: refuse a size memory cannot hold, so a
  // huge num_nodes is named instead of surfacing as std::length_error or bad_alloc.
  const double node_bytes = static_cast<double>(num_nodes) * kBytesPerNode;
  if (node_bytes > core::usable_memory_bytes())
    fail("num_nodes " + std::to_string(num_nodes) + " needs about " +
         core::readable_bytes(node_bytes) + " (" + std::to_string(int(kBytesPerNode)) +
         " bytes per node), more than the " + core::readable_bytes(core::usable_memory_bytes()) +
         " of memory this process may use; too large");
  if (src.size() != dst.size())
    fail("src has " + std::to_string(src.size()) + " entries but dst has " +
         std::to_string(dst.size()));
  check_endpoints(src, num_nodes, "src");
  check_endpoints(dst, num_nodes, "dst");

  auto t = std::make_shared<Topology>();
  t->num_nodes = num_nodes;
  t->src = std::move(src);
  t->dst = std::move(dst);
  build_csr(num_nodes, t->dst, t->src, t->in_ptr, t->in_edge, t->in_src);
  if (!build_balanced_out_csr(*t, t->out_ptr, t->out_edge, t->out_dst))
    build_csr(num_nodes, t->src, t->dst, t->out_ptr, t->out_edge, t->out_dst);
  t->in_count.resize(num_nodes);
  t->inv_in_count.resize(num_nodes);
  for (int64_t i = 0; i < num_nodes; ++i) {
    const double c = double(t->in_ptr[i + 1] - t->in_ptr[i]);
    t->in_count[i] = c;
    t->inv_in_count[i] = 1.0 / std::max(c, 1.0);
  }
  return t;
}

// |r| = 1 to within Graph::kUnitTolerance (false for NaN); |r|^2 - 1 ~ 2 (|r| - 1), so no square
// root is needed.
bool near_unit(cdouble r) {
  return std::abs(std::norm(r) - 1.0) <= 2.0 * Graph::kUnitTolerance;
}

void check_frames(const std::vector<cdouble>& rotations, const std::vector<double>& angles) {
  for (size_t k = 0; k < rotations.size(); ++k) {
    const cdouble r = rotations[k];
    if (!std::isfinite(r.real()) || !std::isfinite(r.imag())) {
      std::ostringstream msg;
      msg << "rotation of edge " << k << " is not finite: " << r;
      fail(msg.str());
    }
    if (!near_unit(r)) {
      std::ostringstream msg;
      msg.precision(17);
      msg << "rotation of edge " << k << " is not a unit complex number: " << r << " has modulus "
          << std::abs(r);
      fail(msg.str());
    }
  }
  for (size_t k = 0; k < angles.size(); ++k) {
    const double a = angles[k];
    if (!(a > -std::numbers::pi && a <= std::numbers::pi)) {
      std::ostringstream msg;
      msg.precision(17);
      msg << "angle of edge " << k << " = " << a
          << (std::isfinite(a) ? " is outside (-pi, pi] (use wrap_angle)" : " is not finite");
      fail(msg.str());
    }
  }
  if (!rotations.empty() && !angles.empty())
    for (size_t k = 0; k < angles.size(); ++k)
      if (!(std::abs(rotations[k] - std::polar(1.0, angles[k])) <= Graph::kUnitTolerance)) {
        std::ostringstream msg;
        msg.precision(17);
        msg << "rotation " << rotations[k] << " of edge " << k << " disagrees with exp(i*angle) "
            << "for its angle " << angles[k];
        fail(msg.str());
      }
}

// rot_ij = u_j conj(u_i) for every edge j -> i.
std::vector<cdouble> rotations_from_units(const Topology& t, const cdouble* u) {
  const int64_t e = t.num_edges();
  const int64_t *src = t.src.data(), *dst = t.dst.data();
  std::vector<cdouble> rotations(e);
  for (int64_t k = 0; k < e; ++k) rotations[k] = u[src[k]] * std::conj(u[dst[k]]);
  return rotations;
}

bool is_identity(const std::vector<int64_t>& permutation) {
  int64_t off = 0;
  for (size_t k = 0; k < permutation.size(); ++k) off |= permutation[k] ^ int64_t(k);
  return off == 0;
}

std::shared_ptr<const EdgeFrames> make_frames(const Topology& t, std::vector<cdouble> rotations,
                                              std::vector<double> angles, bool validate) {
  const int64_t e = t.num_edges();
  if (!rotations.empty() && int64_t(rotations.size()) != e)
    fail(std::to_string(rotations.size()) + " rotations for " + std::to_string(e) + " edges");
  if (!angles.empty() && int64_t(angles.size()) != e)
    fail(std::to_string(angles.size()) + " angles for " + std::to_string(e) + " edges");
  if (validate) check_frames(rotations, angles);

  auto f = std::make_shared<EdgeFrames>();
  if (!rotations.empty()) {
    if (e > 0 && t.in_edge[e - 1] == e - 1 && t.in_edge[0] == 0 && is_identity(t.in_edge)) {
      f->in_rotation = rotations;
    } else {
      f->in_rotation.resize(e);
      for (int64_t k = 0; k < e; ++k) f->in_rotation[k] = rotations[t.in_edge[k]];
    }
    f->out_weight.resize(e);
    for (int64_t k = 0; k < e; ++k)
      f->out_weight[k] = std::conj(rotations[t.out_edge[k]]) * t.inv_in_count[t.out_dst[k]];
  }
  f->rotations = std::move(rotations);
  f->angles = std::move(angles);
  return f;
}

}  // namespace

Graph::Graph() : Graph(0, core::Index(), core::Index()) {}

Graph::Graph(int64_t num_nodes, core::Index src, core::Index dst, std::vector<cdouble> rotations,
             std::vector<double> angles)
    : Graph(make_topology(num_nodes, std::move(src), std::move(dst)), std::move(rotations),
            std::move(angles), true) {}

Graph::Graph(int64_t num_nodes, EdgeList edges, std::vector<cdouble> rotations,
             std::vector<double> angles)
    : Graph(num_nodes, core::Index(std::move(edges.src)), core::Index(std::move(edges.dst)),
            std::move(rotations), std::move(angles)) {}

Graph::Graph(std::shared_ptr<const Topology> topo, std::vector<cdouble> rotations,
             std::vector<double> angles, bool validate_frames)
    : topo_(std::move(topo)),
      frames_(make_frames(*topo_, std::move(rotations), std::move(angles), validate_frames)) {}

Graph Graph::from_orientations(int64_t num_nodes, EdgeList edges, std::span<const double> theta,
                               FrameParts parts) {
  if (int64_t(theta.size()) != num_nodes)
    fail(std::to_string(theta.size()) + " orientations for " + std::to_string(num_nodes) +
         " nodes");
  const int part_bits = static_cast<int>(parts);
  if (part_bits < 1 || part_bits > 3)
    fail("from_orientations: frame parts " + std::to_string(part_bits) +
         " is not kRotations, kAngles or kBoth");
  for (size_t i = 0; i < theta.size(); ++i)
    if (!std::isfinite(theta[i]))
      fail("orientation of node " + std::to_string(i) + " is not finite");
  auto topo = make_topology(num_nodes, core::Index(std::move(edges.src)),
                            core::Index(std::move(edges.dst)));
  const int64_t e = topo->num_edges();
  const int64_t *src = topo->src.data(), *dst = topo->dst.data();
  std::vector<cdouble> rotations;
  std::vector<double> angles;
  if (part_bits & static_cast<int>(FrameParts::kAngles)) {
    angles.resize(e);
    // theta_j - theta_i wrapped by one shift of 2 pi where that suffices (orientations in
    // [0, 2 pi): always), branch-free so the loop vectorises; equal to wrap_angle, which takes
    // the rest.
    constexpr double pi = std::numbers::pi;
    int64_t unwrapped = 0;
    for (int64_t k = 0; k < e; ++k) {
      const double a = theta[src[k]] - theta[dst[k]];
      double r = a > pi ? a - 2.0 * pi : a;
      r = a <= -pi ? a + 2.0 * pi : r;
      angles[k] = r;
      unwrapped += int64_t(r <= -pi) + int64_t(r > pi);
    }
    if (unwrapped > 0)
      for (int64_t k = 0; k < e; ++k)
        if (!(angles[k] > -pi && angles[k] <= pi))
          angles[k] = wrap_angle(theta[src[k]] - theta[dst[k]]);
  }
  if (part_bits & static_cast<int>(FrameParts::kRotations)) {
    // One sincos per node, not per edge.
    std::vector<cdouble> u(num_nodes);
    for (int64_t i = 0; i < num_nodes; ++i) u[i] = std::polar(1.0, theta[i]);
    rotations = rotations_from_units(*topo, u.data());
  }
  // Consistent by construction: skip the per-edge rotation/angle checks.
  return Graph(std::move(topo), std::move(rotations), std::move(angles), false);
}

Graph Graph::from_unit_orientations(int64_t num_nodes, EdgeList edges,
                                    std::span<const cdouble> units) {
  if (int64_t(units.size()) != num_nodes)
    fail("from_unit_orientations: " + std::to_string(units.size()) + " orientations for " +
         std::to_string(num_nodes) + " nodes");
  // Branch-free (it vectorises); the culprit is looked for only on failure.
  bool bad = false;
  for (const cdouble& u : units) bad |= !near_unit(u);
  if (bad)
    for (size_t i = 0; i < units.size(); ++i)
      if (!near_unit(units[i])) {
        std::ostringstream msg;
        msg.precision(17);
        msg << "from_unit_orientations: orientation " << units[i] << " of node " << i
            << (std::isfinite(units[i].real()) && std::isfinite(units[i].imag())
                    ? " is not a unit complex number"
                    : " is not finite");
        fail(msg.str());
      }
  auto topo = make_topology(num_nodes, core::Index(std::move(edges.src)),
                            core::Index(std::move(edges.dst)));
  std::vector<cdouble> rotations = rotations_from_units(*topo, units.data());
  return Graph(std::move(topo), std::move(rotations), {}, false);
}

void Graph::memo_type_mismatch(std::string_view key) {
  fail("memo: the value of key '" + std::string(key) +
       "' was stored with another type (use one key per kind of value)");
}

std::shared_ptr<const EdgeAttributes> EdgeAttributes::make(core::Tensor<cdouble> values,
                                                           RotationOrders orders) {
  static std::atomic<uint64_t> next_id{1};
  auto a = std::make_shared<EdgeAttributes>();
  a->values = std::move(values);
  a->orders = std::move(orders);
  a->id = next_id.fetch_add(1, std::memory_order_relaxed);
  return a;
}

Graph Graph::with_edge_frames(std::vector<cdouble> rotations, std::vector<double> angles) const {
  Graph g(topo_, std::move(rotations), std::move(angles), true);
  g.attributes_ = attributes_;
  return g;
}

Graph Graph::with_edge_attributes(core::Tensor<cdouble> attributes, RotationOrders orders) const {
  const core::Shape& s = attributes.shape();
  if (s.rank() != 2 || s[0] != num_edges() || s[1] != orders.dim())
    fail("with_edge_attributes: attributes of shape " + s.to_string() + " must be [" +
         std::to_string(num_edges()) + ", " + std::to_string(orders.dim()) +
         "] (one row per edge, one column per channel of the orders " + orders.to_string() + ")");
  for (int64_t k = 0; k < attributes.numel(); ++k)
    if (!std::isfinite(attributes[k].real()) || !std::isfinite(attributes[k].imag())) {
      std::ostringstream msg;
      msg << "with_edge_attributes: attribute " << k % std::max<int64_t>(s[1], 1) << " of edge "
          << k / std::max<int64_t>(s[1], 1) << " is not finite: " << attributes[k];
      fail(msg.str());
    }
  return Graph(topo_, frames_, EdgeAttributes::make(std::move(attributes), std::move(orders)));
}

Graph Graph::without_edge_attributes() const {
  return Graph(topo_, frames_);
}

const core::Tensor<cdouble>& Graph::edge_attributes() const {
  if (!attributes_) fail("edge_attributes: this graph has no edge attributes");
  return attributes_->values;
}

const RotationOrders& Graph::edge_attribute_orders() const {
  static const RotationOrders none;
  return attributes_ ? attributes_->orders : none;
}

core::Tensor<cdouble> Graph::rotation_power_tensor(int k) const {
  if (!has_rotations()) fail("rotation_power_tensor: this graph has no edge rotations");
  core::Tensor<cdouble> t(core::Shape{num_edges(), 1});
  // The same products as the aggregation kernels use.
  for (int64_t e = 0; e < num_edges(); ++e) t[e] = detail::unit_power(frames_->rotations[e], k);
  return t;
}

core::Tensor<cdouble> Graph::rotation_tensor() const {
  if (!has_rotations()) fail("rotation_tensor: this graph has no edge rotations");
  return core::Tensor<cdouble>(core::Shape{num_edges(), 1}, frames_->rotations);
}

const std::vector<double>& Graph::in_angle_mean() const {
  if (!has_angles()) fail("in_angle_mean: this graph has no edge angles");
  const EdgeFrames& f = *frames_;
  std::call_once(f.in_angle_mean_once, [&] {
    // Summed in in-CSR slot order, as edge_mean does.
    const Topology& t = *topo_;
    f.in_angle_mean.resize(t.num_nodes);
    for (int64_t i = 0; i < t.num_nodes; ++i) {
      double sum = 0;
      for (int64_t k = t.in_ptr[i]; k < t.in_ptr[i + 1]; ++k) sum += f.angles[t.in_edge[k]];
      f.in_angle_mean[i] = sum * t.inv_in_count[i];
    }
  });
  return f.in_angle_mean;
}

const EdgeFrames::FloatRotations& Graph::float_rotations() const {
  if (!has_rotations()) fail("float_rotations: this graph has no edge rotations");
  const EdgeFrames& f = *frames_;
  std::call_once(f.float_rotations_once, [&] {
    const auto rounded = [](const std::vector<cdouble>& v) {
      std::vector<std::complex<float>> r(v.size());
      for (size_t k = 0; k < v.size(); ++k)
        r[k] = std::complex<float>(float(v[k].real()), float(v[k].imag()));
      return r;
    };
    f.float_rotations.in_rotation = rounded(f.in_rotation);
    f.float_rotations.out_weight = rounded(f.out_weight);
  });
  return f.float_rotations;
}

core::Tensor<double> Graph::angle_tensor() const {
  if (!has_angles()) fail("angle_tensor: this graph has no edge angles");
  return core::Tensor<double>(core::Shape{num_edges(), 1}, frames_->angles);
}

core::Tensor<double> Graph::mean_divisor_tensor() const {
  core::Tensor<double> t(core::Shape{num_nodes(), 1});
  for (int64_t i = 0; i < num_nodes(); ++i) t[i] = std::max(topo_->in_count[i], 1.0);
  return t;
}

}  // namespace cvgnn::graph
