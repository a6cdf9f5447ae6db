// Task: what a planar multi-agent task is, for training, evaluation and rollouts that work on
// any of them (task_rollout.h, task_trainer.h).
//
// Every task has N agents in the plane with positions, velocities and body frames (SwarmState;
// the frames rotate by the task's frame noise), an expert that acts (or, for a prediction task,
// the quantity to predict) one complex number per agent in that agent's own frame, an
// observation made only of what each agent senses in its own frame and what its neighbours
// send (node features and edge attributes, each channel with its rotation order), and an error
// per step (lower is better) that the task's experiments report. Rotating agent i's frame by
// delta multiplies an order-k channel of its observation by exp(-i k delta) and its action by
// exp(-i delta): the expert of every task is frame-independent in this sense (tests check it).
//
// Tasks are made by name (task_factory.h); flocking is the paper's swarm (sim/env/), the others are
// formation control, flocking to a goal and charged N-body prediction (docs/tasks.md).
#pragma once

#include <complex>
#include <cstdint>
#include <map>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "cvgnn/core/random.h"
#include "cvgnn/core/tensor.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/radius_graph.h"
#include "cvgnn/graph/rotation_orders.h"
#include "cvgnn/sim/env/swarm.h"
#include "cvgnn/sim/env/swarm_config.h"

namespace cvgnn::sim {

// What the observation holds.
enum class ObservationMode {
  // The task's engineered features: aggregated nonlinear functions of the local geometry, every
  // channel of order 1 (what the paper's invariant model takes), no edge attributes.
  kEngineered,
  // Raw local geometry: node features [1 (order 0), the agent's own velocity (order 1), the
  // task's own per-agent quantities], edge attributes [T_ij (relative position), rot_ij v_j^(j)
  // (the neighbour's velocity), the task's per-edge quantities], all in the receiver's frame.
  kRaw,
};
const char* observation_mode_name(ObservationMode mode);  // "engineered" or "raw"
// Throws core::Error naming the text and the modes.
ObservationMode parse_observation_mode(const std::string& text);

struct TaskObservation {
  int64_t step = 0;  // steps taken when this was observed
  int64_t num_agents = 0;
  graph::EdgeList edges;  // j -> i: agent i receives from j; sorted by (dst, src)
  // The body frames: only their differences rot_ij = exp(i(theta_j - theta_i)) and
  // phi_ij = wrap(theta_j - theta_i) enter the model (observation_graph).
  std::vector<double> thetas;
  core::Tensor<cdouble> features;  // [N, F] in each agent's own frame
  graph::RotationOrders feature_orders;
  core::Tensor<cdouble> edge_attributes;  // [E, D] in the receiver's frame; D = 0: none
  graph::RotationOrders edge_attribute_orders;
};

// The model's input graph: the edges with the frames `parts` asks for and the edge attributes.
graph::Graph observation_graph(const TaskObservation& observation,
                               graph::Graph::FrameParts parts = graph::Graph::FrameParts::kBoth);
// The features as reals [N, 2F]: Re, Im of each channel (the real baseline's input).
core::Tensor<double> real_features(const core::Tensor<cdouble>& features);

class Task {
 public:
  virtual ~Task() = default;

  virtual std::string name() const = 0;
  virtual int64_t num_agents() const = 0;
  virtual double dt() const = 0;
  virtual ObservationMode observation_mode() const = 0;
  // The shape of every observation: F = feature_orders().dim(), D = edge_attribute_orders().dim().
  virtual graph::RotationOrders feature_orders() const = 0;
  virtual graph::RotationOrders edge_attribute_orders() const = 0;
  // The scale the learner's outputs are multiplied by (it fits expert / action_scale).
  virtual double action_scale() const = 0;
  // True for a prediction task: its state follows its own dynamics, whatever the actions, and
  // the error of a step is the actions' error against the expert's (prediction_error).
  virtual bool supervised() const { return false; }
  // The radius within which the viewer page draws neighbours: the communication radius of the
  // radius-graph tasks, just above the target spacing for formation control.
  virtual double view_radius() const = 0;
  // The name of error() in results ("velocity variance", "formation error", ...).
  virtual std::string error_name() const = 0;

  // Draws a fresh episode from `seed` alone (bit for bit reproducible).
  virtual void reset(uint64_t seed) = 0;
  virtual const SwarmState& state() const = 0;
  virtual int64_t steps_taken() const = 0;
  virtual TaskObservation observe() const = 0;
  // The expert's action per agent in its own frame (DAgger's label), or the quantity to predict.
  virtual std::vector<cdouble> expert_actions() const = 0;
  // One step with one action per agent in its own frame; the task applies its actuator limit.
  // A non-finite action throws core::Error naming the agent. A prediction task ignores them.
  virtual void step(std::span<const cdouble> local_actions) = 0;
  // One step with the expert acting: step(expert_actions()) by default; a task whose expert
  // computes global accelerations applies those directly (no round trip through the agents'
  // frames, so the flocking task's expert episodes are the nominal controller's bit for bit).
  virtual void step_with_expert() { step(expert_actions()); }
  // The task's error at the current state (control tasks; lower is better).
  virtual double error() const = 0;
  // Task-specific numbers of the current state, reported with every episode's end (e.g. the
  // formation's success, the goal's progress); empty by default.
  virtual std::map<std::string, double> episode_metrics() const { return {}; }
  // A fresh copy of the task (same configuration and state), for running episodes side by side.
  virtual std::unique_ptr<Task> clone() const = 0;
};

// A prediction's error: (1/N) sum_i |a_i - e_i|^2 over agents, in the agents' frames (the norm
// does not depend on them).
double prediction_error(std::span<const cdouble> actions, std::span<const cdouble> expert);

// The raw observation (ObservationMode::kRaw) of `state` over `edges`: node features
// [1, v_i^(i), node_extra...], edge attributes [T_ij, rot_ij v_j^(j), edge_extra...], with the
// extras' orders as given (node_extra [N, X] and edge_extra [E, Y], or empty with no orders).
TaskObservation raw_observation(const SwarmState& state, graph::EdgeList edges, int64_t step,
                                const core::Tensor<cdouble>& node_extra = {},
                                const graph::RotationOrders& node_extra_orders = {},
                                const core::Tensor<cdouble>& edge_extra = {},
                                const graph::RotationOrders& edge_extra_orders = {});
// The engineered observation's frame: edges, frames and step, with features to be filled.
TaskObservation observation_skeleton(const SwarmState& state, graph::EdgeList edges, int64_t step);

// The tasks' shared dynamics (the swarm's, SPEC.md section 5): zero-order-hold double
// integrators, p += v dt + u dt^2 / 2, v += u dt, then every frame rotates by
// Normal(0, sigma_frame) drawn from `gen` in agent order. A non-finite result throws core::Error
// naming `task`, the step and the agent, and leaves the state untouched.
void integrate_agents(SwarmState& state, std::span<const cdouble> accelerations, double dt,
                      double sigma_frame, core::Generator& gen, int64_t step, const char* task);
// Local actions to global accelerations exp(i theta_i) a_i, clipped to |u| <= u_max
// (clip_norm); a non-finite action throws core::Error naming `task` and the agent.
std::vector<cdouble> actions_to_global(std::span<const cdouble> local, const SwarmState& state,
                                       double u_max, const char* task);

}  // namespace cvgnn::sim
