// The task interface (sim/tasks/): every task's expert is frame-independent (its actions rotate
// with the agents' frames and with the world), every observation transforms by its channels'
// orders, the flocking task is the swarm of sim/env/ bit for bit, and the invariant models
// are equivariant at the policy level while the real baseline is not. Random cases come from
// seeds printed on failure.
#include <catch2/catch.hpp>

#include <cmath>
#include <numbers>

#include "cvgnn/core/random.h"
#include "cvgnn/nn/framework/equivariance.h"
#include "cvgnn/sim/env/frames.h"
#include "cvgnn/sim/env/nominal_controller.h"
#include "cvgnn/sim/env/observation.h"
#include "cvgnn/sim/eval/rollout.h"
#include "cvgnn/sim/tasks/flocking_task.h"
#include "cvgnn/sim/tasks/formation_task.h"
#include "cvgnn/sim/tasks/goal_task.h"
#include "cvgnn/sim/tasks/nbody_task.h"
#include "cvgnn/sim/tasks/task_policy.h"
#include "cvgnn/sim/tasks/task_factory.h"
#include "cvgnn/sim/tasks/task_rollout.h"
#include "cvgnn/sim/tasks/task_trainer.h"

using namespace cvgnn;
using Catch::Contains;
using sim::cdouble;

namespace {

std::unique_ptr<sim::Task> small_task(const std::string& name, sim::ObservationMode mode) {
  sim::TaskConfig c;
  c.name = name;
  c.observation = mode;
  if (name == "flocking" || name == "goal") c.num_agents = 30;
  return sim::make_task(c);
}

// Replaces a task's state; for the goal task also moves the goal by `goal_map`.
void set_state(sim::Task& task, sim::SwarmState s,
               const std::function<cdouble(cdouble)>& goal_map) {
  if (auto* f = dynamic_cast<sim::FlockingTask*>(&task)) {
    f->swarm().set_state(std::move(s));
  } else if (auto* g = dynamic_cast<sim::GoalTask*>(&task)) {
    g->set_state(std::move(s), goal_map(g->goal()), g->informed());
  } else if (auto* fo = dynamic_cast<sim::FormationTask*>(&task)) {
    fo->set_state(std::move(s), fo->target_distances());
  } else if (auto* nb = dynamic_cast<sim::NBodyTask*>(&task)) {
    nb->set_state(std::move(s), nb->charges());
  } else {
    FAIL("unknown task type");
  }
}

double max_gap(const std::vector<cdouble>& a, const std::vector<cdouble>& b) {
  REQUIRE(a.size() == b.size());
  double worst = 0.0, scale = 1e-300;
  for (size_t i = 0; i < a.size(); ++i) {
    worst = std::max(worst, std::abs(a[i] - b[i]));
    scale = std::max(scale, std::abs(b[i]));
  }
  return worst / scale;
}

using Expert = std::function<std::vector<cdouble>(const sim::Task&)>;

// The largest relative change of the expert's actions over `trials` random transformations of
// the task's state after `seed`'s reset and a few steps: (a) every frame turned by its own
// random angle must leave the global actions unchanged, (b) the world (positions, velocities,
// goal) and every frame turned together by one angle, and the world translated, must leave the
// local actions unchanged.
double expert_frame_error(sim::Task& task, const Expert& expert, uint64_t seed, int trials) {
  core::Generator gen(seed);
  double worst = 0.0;
  for (int trial = 0; trial < trials; ++trial) {
    task.reset(seed * 100 + static_cast<uint64_t>(trial));
    for (int k = 0; k < 5; ++k) task.step(task.expert_actions());
    const sim::SwarmState s0 = task.state();
    const std::vector<cdouble> local0 = expert(task);
    std::vector<cdouble> global0(local0.size());
    for (size_t i = 0; i < local0.size(); ++i)
      global0[i] = std::polar(1.0, s0.thetas[i]) * local0[i];
    // (a) frames alone.
    sim::SwarmState s = s0;
    for (double& t : s.thetas)
      t = sim::wrap_angle(t + gen.uniform(-std::numbers::pi, std::numbers::pi));
    set_state(task, s, [](cdouble g) { return g; });
    const std::vector<cdouble> local1 = expert(task);
    std::vector<cdouble> global1(local1.size());
    for (size_t i = 0; i < local1.size(); ++i)
      global1[i] = std::polar(1.0, s.thetas[i]) * local1[i];
    worst = std::max(worst, max_gap(global1, global0));
    // (b) the world and the frames together, and a translation.
    const double alpha = gen.uniform(-std::numbers::pi, std::numbers::pi);
    const cdouble turn = std::polar(1.0, alpha), shift(gen.uniform(-5, 5), gen.uniform(-5, 5));
    s = s0;
    for (size_t i = 0; i < s.positions.size(); ++i) {
      s.positions[i] = turn * s.positions[i] + shift;
      s.velocities[i] = turn * s.velocities[i];
      s.thetas[i] = sim::wrap_angle(s.thetas[i] + alpha);
    }
    set_state(task, s, [&](cdouble g) { return turn * g + shift; });
    worst = std::max(worst, max_gap(expert(task), local0));
    set_state(task, s0, [&](cdouble g) { return (g - shift) / turn; });
  }
  return worst;
}

}  // namespace

TEST_CASE("every task's expert is frame-independent", "[tasks][equivariance]") {
  for (const std::string& name : sim::task_names()) {
    const uint64_t seed = GENERATE(1, 2, 3);
    INFO("task " << name << ", seed " << seed);
    auto task = small_task(name, sim::ObservationMode::kEngineered);
    const Expert expert = [](const sim::Task& t) { return t.expert_actions(); };
    CHECK(expert_frame_error(*task, expert, seed, 4) < 1e-12);
    // A broken expert, the global actions handed out as if they were local, fails the check.
    const Expert broken = [](const sim::Task& t) {
      std::vector<cdouble> a = t.expert_actions();
      for (size_t i = 0; i < a.size(); ++i) a[i] *= std::polar(1.0, t.state().thetas[i]);
      return a;
    };
    CHECK(expert_frame_error(*task, broken, seed, 4) > 1e-2);
  }
}

TEST_CASE("every observation transforms by its channels' orders", "[tasks][equivariance]") {
  for (const std::string& name : sim::task_names())
    for (const auto mode : {sim::ObservationMode::kEngineered, sim::ObservationMode::kRaw}) {
      const uint64_t seed = GENERATE(4, 5);
      INFO("task " << name << ", " << sim::observation_mode_name(mode) << ", seed " << seed);
      auto task = small_task(name, mode);
      task->reset(seed);
      for (int k = 0; k < 3; ++k) task->step(task->expert_actions());
      const sim::TaskObservation a = task->observe();
      REQUIRE(a.feature_orders == task->feature_orders());
      REQUIRE(a.edge_attribute_orders == task->edge_attribute_orders());
      REQUIRE(a.features.shape() == core::Shape{task->num_agents(), a.feature_orders.dim()});
      REQUIRE(a.edge_attributes.numel() == a.edges.size() * a.edge_attribute_orders.dim());
      CHECK(a.edges.size() > 0);
      core::Generator gen(seed);
      sim::SwarmState s = task->state();
      std::vector<double> delta(s.thetas.size());
      for (size_t i = 0; i < delta.size(); ++i) {
        delta[i] = gen.uniform(-std::numbers::pi, std::numbers::pi);
        s.thetas[i] = sim::wrap_angle(s.thetas[i] + delta[i]);
      }
      set_state(*task, s, [](cdouble g) { return g; });
      const sim::TaskObservation b = task->observe();
      REQUIRE(b.edges == a.edges);
      const int64_t f = a.feature_orders.dim(), d = a.edge_attribute_orders.dim();
      double worst = 0.0;
      for (int64_t i = 0; i < a.num_agents; ++i)
        for (int64_t c = 0; c < f; ++c) {
          const cdouble expected =
              std::polar(1.0, -a.feature_orders.order(c) * delta[i]) * a.features[i * f + c];
          worst = std::max(worst,
                           std::abs(b.features[i * f + c] - expected) / (1.0 + std::abs(expected)));
        }
      for (int64_t k = 0; k < a.edges.size(); ++k)
        for (int64_t c = 0; c < d; ++c) {
          const cdouble expected =
              std::polar(1.0, -a.edge_attribute_orders.order(c) * delta[a.edges.dst[k]]) *
              a.edge_attributes[k * d + c];
          worst = std::max(worst, std::abs(b.edge_attributes[k * d + c] - expected) /
                                      (1.0 + std::abs(expected)));
        }
      CHECK(worst < 1e-12);
    }
}

TEST_CASE("the flocking task is the swarm of sim/env/ bit for bit", "[tasks][flocking]") {
  sim::SwarmConfig config;
  config.num_agents = 40;
  sim::FlockingTask task(config);
  const uint64_t seed = GENERATE(11, 12);
  INFO("seed " << seed);
  task.reset(seed);
  sim::Swarm swarm(config);
  swarm.reset(seed);
  const sim::NominalController nominal(config);
  for (int t = 0; t < 20; ++t) {
    const sim::Observation o = sim::observe(swarm.state(), config, t);
    const sim::TaskObservation to = task.observe();
    REQUIRE(to.edges == o.edges);
    REQUIRE(to.features.numel() == o.features.numel());
    for (int64_t k = 0; k < o.features.numel(); ++k) REQUIRE(to.features[k] == o.features[k]);
    const sim::NominalActions a = nominal(swarm.state());
    const std::vector<cdouble> expert = task.expert_actions();
    REQUIRE(expert == a.local);
    task.step_with_expert();
    swarm.step(a.global);
    REQUIRE(task.state().positions == swarm.state().positions);
    REQUIRE(task.state().thetas == swarm.state().thetas);
  }
  // The task's expert rollout records the same variances as rollout() with the nominal.
  sim::RolloutOptions options;
  options.steps = 30;
  const sim::RolloutResult reference = sim::rollout(config, seed, nominal, options);
  const sim::TaskRolloutResult r = sim::task_rollout(task, seed, {}, 30);
  CHECK(r.error == reference.velocity_variance);
}

TEST_CASE("invariant models are equivariant at the policy level, the baseline is not",
          "[tasks][equivariance][policy]") {
  for (const std::string& name : sim::task_names())
    for (const auto mode : {sim::ObservationMode::kEngineered, sim::ObservationMode::kRaw}) {
      INFO("task " << name << ", " << sim::observation_mode_name(mode));
      auto task = small_task(name, mode);
      task->reset(21);
      for (int k = 0; k < 3; ++k) task->step(task->expert_actions());
      const sim::TaskObservation obs = task->observe();
      const graph::Graph g = sim::observation_graph(obs);
      core::Tensor<std::complex<double>> x = obs.features;
      nn::EquivarianceOptions options;
      options.seed = 21;
      const std::string arch = mode == sim::ObservationMode::kRaw ? "tensor_product" : "invariant";
      nn::SpecOptions spec_options;
      if (arch == "tensor_product") spec_options["seed"] = 3;
      // Double precision models built by the registry from the float model's spec.
      const nn::ModelSpec spec = sim::task_model(arch, *task, 8, 2, spec_options)->spec();
      const nn::AnyModel<double> model = nn::make_model<double>(spec);
      const nn::GraphFunction<std::complex<double>> policy =
          [&](const core::Variable<std::complex<double>>& v, const graph::Graph& graph) {
            return model->forward(v, graph);
          };
      const graph::RotationOrders out = graph::RotationOrders::uniform(1, 1);
      CHECK_NOTHROW(nn::assert_equivariant(policy, x, g, obs.feature_orders, out, options));
      if (mode == sim::ObservationMode::kEngineered) {
        // The real baseline on the same features as reals, its two outputs read as one action.
        const nn::ModelSpec base_spec = sim::task_model("baseline", *task, 8, 2)->spec();
        const nn::AnyModel<double> baseline = nn::make_model<double>(base_spec);
        const nn::GraphFunction<std::complex<double>> base_policy =
            [&](const core::Variable<std::complex<double>>& v, const graph::Graph& graph) {
              const core::Tensor<double> real = sim::real_features(v.value());
              const core::Tensor<double> y =
                  baseline->forward(core::Variable<double>(real), graph).value();
              core::Tensor<std::complex<double>> z(core::Shape{y.shape()[0], 1});
              for (int64_t i = 0; i < y.shape()[0]; ++i) z[i] = {y[2 * i], y[2 * i + 1]};
              return core::Variable<std::complex<double>>(z);
            };
        options.permutations = false;
        CHECK_THROWS_WITH(
            nn::assert_equivariant(base_policy, x, g, obs.feature_orders, out, options),
            Contains("frame"));
      }
    }
}
