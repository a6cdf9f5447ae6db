#include "cvgnn/graph/graph_batch.h"

#include <algorithm>
#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/core/ops.h"

namespace cvgnn::graph {

namespace {

using core::Error;
using core::Tensor;

template <class T>
std::vector<Tensor<T>> split_rows(const Tensor<T>& t, const std::vector<int64_t>& offsets,
                                  const char* op, const char* what) {
  if (t.rank() < 1 || t.dim(0) != offsets.back())
    throw Error(std::string("GraphBatch::") + op + ": tensor of shape " + t.shape().to_string() +
                " must have " + std::to_string(offsets.back()) + " rows (the batch's " + what +
                ")");
  std::vector<Tensor<T>> parts;
  parts.reserve(offsets.size() - 1);
  for (size_t b = 0; b + 1 < offsets.size(); ++b)
    parts.push_back(t.slice(offsets[b], offsets[b + 1]));
  return parts;
}

// dst[k] = src[k] + offset for a block of indices.
void append_offset(std::vector<int64_t>& dst, size_t at, const int64_t* src, size_t n,
                   int64_t offset) {
  for (size_t k = 0; k < n; ++k) dst[at + k] = src[k] + offset;
}

template <class V>
void append(V& dst, size_t at, const V& src) {
  std::copy(src.begin(), src.end(), dst.begin() + at);
}

}  // namespace

GraphBatch::GraphBatch() : ptr_{0}, edge_ptr_{0} {}

GraphBatch::GraphBatch(const std::vector<Graph>& graphs) {
  const size_t count = graphs.size();
  ptr_.assign(count + 1, 0);
  edge_ptr_.assign(count + 1, 0);
  bool rotations = true, angles = true;
  for (size_t b = 0; b < count; ++b) {
    ptr_[b + 1] = ptr_[b] + graphs[b].num_nodes();
    edge_ptr_[b + 1] = edge_ptr_[b] + graphs[b].num_edges();
    rotations = rotations && graphs[b].has_rotations();
    angles = angles && graphs[b].has_angles();
    if (graphs[b].has_edge_attributes() != graphs[0].has_edge_attributes() ||
        graphs[b].edge_attribute_orders() != graphs[0].edge_attribute_orders()) {
      const auto describe = [&](size_t m) {
        return graphs[m].has_edge_attributes()
                   ? "edge attributes of orders '" + graphs[m].edge_attribute_orders().to_string() +
                         "'"
                   : std::string("no edge attributes");
      };
      throw Error("GraphBatch: graph " + std::to_string(b) + " has " + describe(b) +
                  " but graph 0 has " + describe(0) +
                  " (every member needs the same edge attribute orders, or none)");
    }
  }
  const int64_t n = ptr_.back(), e = edge_ptr_.back();

  // The members are valid and no edge crosses graphs, so the union's CSRs are the members' CSRs
  // with node and edge offsets added: sequential copies, no sort, no re-validation.
  auto t = std::make_shared<Topology>();
  t->num_nodes = n;
  std::vector<int64_t> src(e), dst(e), batch(n);
  t->in_ptr.resize(n + 1);
  t->out_ptr.resize(n + 1);
  for (auto* v : {&t->in_edge, &t->in_src, &t->out_edge, &t->out_dst}) v->resize(e);
  t->in_count.resize(n);
  t->inv_in_count.resize(n);
  auto f = std::make_shared<EdgeFrames>();
  if (rotations) {
    f->rotations.resize(e);
    f->in_rotation.resize(e);
    f->out_weight.resize(e);
  }
  if (angles) f->angles.resize(e);

  for (size_t b = 0; b < count; ++b) {
    const Topology& m = graphs[b].topology();
    const EdgeFrames& mf = graphs[b].edge_frames();
    const int64_t off = ptr_[b], eo = edge_ptr_[b];
    const size_t nb = size_t(m.num_nodes), eb = size_t(m.num_edges());
    append_offset(src, eo, m.src.data(), eb, off);
    append_offset(dst, eo, m.dst.data(), eb, off);
    append_offset(t->in_ptr, off, m.in_ptr.data(), nb, eo);
    append_offset(t->out_ptr, off, m.out_ptr.data(), nb, eo);
    append_offset(t->in_edge, eo, m.in_edge.data(), eb, eo);
    append_offset(t->in_src, eo, m.in_src.data(), eb, off);
    append_offset(t->out_edge, eo, m.out_edge.data(), eb, eo);
    append_offset(t->out_dst, eo, m.out_dst.data(), eb, off);
    append(t->in_count, off, m.in_count);
    append(t->inv_in_count, off, m.inv_in_count);
    // An edgeless member may have empty (vacuous) rotations: nothing to copy then.
    if (rotations && eb > 0) {
      append(f->rotations, eo, mf.rotations);
      append(f->in_rotation, eo, mf.in_rotation);
      append(f->out_weight, eo, mf.out_weight);
    }
    if (angles && eb > 0) append(f->angles, eo, mf.angles);
    std::fill(batch.begin() + off, batch.begin() + off + int64_t(nb), int64_t(b));
  }
  t->in_ptr[n] = e;
  t->out_ptr[n] = e;
  t->src = core::Index(std::move(src));
  t->dst = core::Index(std::move(dst));
  std::shared_ptr<const EdgeAttributes> attributes;
  if (count > 0 && graphs[0].has_edge_attributes()) {
    const RotationOrders& orders = graphs[0].edge_attribute_orders();
    const int64_t d = orders.dim();
    auto values = Tensor<core::cdouble>::uninitialized(core::Shape{e, d});
    for (size_t b = 0; b < count; ++b) {
      const Tensor<core::cdouble>& member = graphs[b].edge_attributes();
      std::copy_n(member.data(), member.numel(), values.data() + edge_ptr_[b] * d);
    }
    attributes = EdgeAttributes::make(std::move(values), orders);
  }
  graph_ = Graph(std::move(t), std::move(f), std::move(attributes));
  batch_ = core::Index(std::move(batch));
}

template <class T>
Tensor<T> GraphBatch::collate_nodes(const std::vector<Tensor<T>>& parts) const {
  if (int64_t(parts.size()) != num_graphs())
    throw Error("GraphBatch::collate_nodes: " + std::to_string(parts.size()) +
                " tensors for a batch of " + std::to_string(num_graphs()) + " graphs");
  for (size_t b = 0; b < parts.size(); ++b)
    if (parts[b].rank() < 1 || parts[b].dim(0) != graph_num_nodes(int64_t(b)))
      throw Error("GraphBatch::collate_nodes: tensor " + std::to_string(b) + " of shape " +
                  parts[b].shape().to_string() + " must have " +
                  std::to_string(graph_num_nodes(int64_t(b))) + " rows (its graph's nodes)");
  if (parts.empty()) return Tensor<T>();
  return Tensor<T>::concat(parts, 0);
}

template <class T>
std::vector<Tensor<T>> GraphBatch::split_nodes(const Tensor<T>& nodes) const {
  return split_rows(nodes, ptr_, "split_nodes", "nodes");
}

template <class T>
std::vector<core::Variable<T>> GraphBatch::split_nodes(const core::Variable<T>& nodes) const {
  if (nodes.value().rank() < 1 || nodes.dim(0) != num_nodes())
    throw Error("GraphBatch::split_nodes: variable of shape " + nodes.shape().to_string() +
                " must have " + std::to_string(num_nodes()) + " rows (the batch's nodes)");
  std::vector<core::Variable<T>> parts;
  parts.reserve(num_graphs());
  for (int64_t b = 0; b < num_graphs(); ++b)
    parts.push_back(core::slice(nodes, ptr_[b], ptr_[b + 1]));
  return parts;
}

template <class T>
std::vector<Tensor<T>> GraphBatch::split_edges(const Tensor<T>& edges) const {
  return split_rows(edges, edge_ptr_, "split_edges", "edges");
}

#define CVGNN_INSTANTIATE(T)                                                                       \
  template Tensor<T> GraphBatch::collate_nodes(const std::vector<Tensor<T>>&) const;               \
  template std::vector<Tensor<T>> GraphBatch::split_nodes(const Tensor<T>&) const;                 \
  template std::vector<core::Variable<T>> GraphBatch::split_nodes(const core::Variable<T>&) const; \
  template std::vector<Tensor<T>> GraphBatch::split_edges(const Tensor<T>&) const;
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(core::cfloat)
CVGNN_INSTANTIATE(core::cdouble)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::graph
