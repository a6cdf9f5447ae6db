#include "cvgnn/sim/env/observation.h"

#include <cmath>
#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/core/thread_pool.h"
#include "cvgnn/sim/env/frames.h"

namespace cvgnn::sim {
namespace {

// Plain complex product: std::complex's operator* also handles inf/nan corner cases (Annex G)
// at a branch per call, which the per-edge loops below can do without (inputs are finite).
inline cdouble mul(cdouble a, cdouble b) {
  return {a.real() * b.real() - a.imag() * b.imag(), a.real() * b.imag() + a.imag() * b.real()};
}

// Blocks of the library's pool (core::parallel_for): every agent's and every edge's outputs are
// written by one block, so the results are the same bits at any thread count.
constexpr int64_t kAgentGrain = 2048, kEdgeGrain = 8192;

}  // namespace

LocalMeasurements measure(const SwarmState& state, const graph::EdgeList& edges) {
  LocalMeasurements m;
  measure(state, edges, m);
  return m;
}

void measure(const SwarmState& state, const graph::EdgeList& edges, LocalMeasurements& m) {
  const int64_t n = state.size(), e = edges.size();
  if (static_cast<int64_t>(edges.src.size()) != e)
    throw core::Error("measure: edge list has " + std::to_string(edges.src.size()) +
                      " sources and " + std::to_string(e) + " destinations");
  if (static_cast<int64_t>(state.velocities.size()) != n ||
      static_cast<int64_t>(state.thetas.size()) != n)
    throw core::Error("measure: state has " + std::to_string(n) + " positions, " +
                      std::to_string(state.velocities.size()) + " velocities and " +
                      std::to_string(state.thetas.size()) + " frames");
  // One sine and cosine per agent, not per edge: exp(-i*theta_i) for each frame, and the edge
  // rotation as the product exp(i*theta_j) * exp(-i*theta_i).
  thread_local std::vector<cdouble> to_frame;
  to_frame.resize(n);
  m.own_velocity.resize(n);
  cdouble* frame = to_frame.data();
  core::parallel_for(n, kAgentGrain, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      frame[i] = std::polar(1.0, -state.thetas[i]);
      m.own_velocity[i] = mul(frame[i], state.velocities[i]);
    }
  });
  for (int64_t k = 0; k < e; ++k) {
    const int64_t i = edges.dst[k], j = edges.src[k];
    if (i < 0 || i >= n || j < 0 || j >= n)
      throw core::Error("measure: edge " + std::to_string(k) + " (" + std::to_string(j) + " -> " +
                        std::to_string(i) + ") is out of range for " + std::to_string(n) +
                        " agents");
  }
  m.relative_position.resize(e);
  m.neighbour_velocity.resize(e);
  m.rot.resize(e);
  m.phi.resize(e);
  core::parallel_for(e, kEdgeGrain, [&](int64_t begin, int64_t end) {
    for (int64_t k = begin; k < end; ++k) {
      const int64_t i = edges.dst[k], j = edges.src[k];
      m.relative_position[k] = mul(frame[i], state.positions[i] - state.positions[j]);
      m.neighbour_velocity[k] = m.own_velocity[j];
      m.phi[k] = wrap_angle(state.thetas[j] - state.thetas[i]);
      m.rot[k] = mul(std::conj(frame[j]), frame[i]);
    }
  });
}

LocalFeatures local_features(const LocalMeasurements& m, const graph::EdgeList& edges,
                             int64_t num_agents, double distance_floor) {
  const int64_t e = edges.size();
  if (static_cast<int64_t>(m.own_velocity.size()) != num_agents ||
      static_cast<int64_t>(m.relative_position.size()) != e ||
      static_cast<int64_t>(m.neighbour_velocity.size()) != e ||
      static_cast<int64_t>(m.rot.size()) != e)
    throw core::Error("local_features: measurements do not match " + std::to_string(num_agents) +
                      " agents and " + std::to_string(e) + " edges");
  LocalFeatures out;
  out.complex_features = core::Tensor<cdouble>({num_agents, 3});
  cdouble* f = out.complex_features.data();
  const double floor2 = distance_floor * distance_floor;
  // Edge k's terms, added to its receiver's row; returns 1 for a near collision counted once
  // per pair (on the edge with i < j).
  const auto add_edge = [&](int64_t k) -> int64_t {
    const int64_t i = edges.dst[k], j = edges.src[k];
    int64_t near = 0;
    f[3 * i] += m.own_velocity[i] - mul(m.rot[k], m.neighbour_velocity[k]);
    cdouble t = m.relative_position[k];
    double t2 = std::norm(t);
    if (t2 < floor2) {
      t = t2 > 0.0 ? t * (distance_floor / std::sqrt(t2))
                   : cdouble(i > j ? distance_floor : -distance_floor, 0.0);
      t2 = floor2;
      near = i < j;
    }
    const double inv_t2 = 1.0 / t2;
    f[3 * i + 1] += t * (inv_t2 * inv_t2);
    f[3 * i + 2] += t * inv_t2;
    return near;
  };
  // Blocks of receivers in parallel, each row summed in edge order as a serial pass over the
  // edges would (graph::incoming_edges), so the bits do not depend on the thread count.
  const graph::IncomingEdges in = graph::incoming_edges(edges, num_agents, "agents");
  out.near_collisions = core::parallel_reduce(
      num_agents, kAgentGrain, int64_t(0),
      [&](int64_t begin, int64_t end) {
        int64_t near = 0;
        for (int64_t s = in.ptr[size_t(begin)]; s < in.ptr[size_t(end)]; ++s)
          near += add_edge(in.edge(s));
        return near;
      },
      [](int64_t a, int64_t b) { return a + b; });
  out.real_features = core::Tensor<double>({num_agents, 6});
  double* g = out.real_features.data();
  for (int64_t q = 0; q < 3 * num_agents; ++q) {
    g[2 * q] = f[q].real();
    g[2 * q + 1] = f[q].imag();
  }
  return out;
}

Observation observe(const SwarmState& state, const SwarmConfig& config, int64_t step) {
  Observation obs;
  observe(state, config, step, obs);
  return obs;
}

void observe(const SwarmState& state, const SwarmConfig& config, int64_t step, Observation& obs) {
  obs.step = step;
  obs.num_agents = state.size();
  graph::radius_graph(state.positions, config.comm_radius, obs.edges);
  thread_local LocalMeasurements m;
  measure(state, obs.edges, m);
  LocalFeatures features = local_features(m, obs.edges, obs.num_agents, config.distance_floor);
  obs.rot.assign(m.rot.begin(), m.rot.end());
  obs.phi.assign(m.phi.begin(), m.phi.end());
  obs.features = std::move(features.complex_features);
  obs.features_real = std::move(features.real_features);
  obs.near_collisions = features.near_collisions;
}

}  // namespace cvgnn::sim
