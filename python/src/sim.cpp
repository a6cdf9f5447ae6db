// Bindings of sim/: the swarm, the nominal controllers, observations and local features,
// metrics, rollouts, evaluation, DAgger training with a per-episode callback, and the sweep.
//
// Long calls release the GIL. DaggerTrainer.train re-acquires it once per episode to check for
// signals (Ctrl-C raises KeyboardInterrupt there) and to run the Python callback.
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>

#include <cvgnn/core/error.h>
#include <cvgnn/core/memory.h>
#include <cvgnn/core/thread_pool.h>
#include <cvgnn/nn/io/model_file.h>
#include <cvgnn/sim/env/frames.h>
#include <cvgnn/sim/env/metrics.h>
#include <cvgnn/sim/env/nominal_controller.h>
#include <cvgnn/sim/env/observation.h>
#include <cvgnn/sim/env/swarm.h>
#include <cvgnn/sim/eval/controller_names.h>
#include <cvgnn/sim/eval/evaluation.h>
#include <cvgnn/sim/eval/gnn_policy.h>
#include <cvgnn/sim/eval/rollout.h>
#include <cvgnn/sim/experiments/experiments.h>
#include <cvgnn/sim/limits.h>
#include <cvgnn/sim/train/dagger.h>
#include <cvgnn/sim/train/training_recipe.h>

#include "bindings.h"
#include "exclusive_use.h"
#include "nn_bindings.h"

namespace cvgnn::python {

namespace {
// `values`, after checking that each is finite (ValueError naming the first that is not): inf
// would otherwise come back as NaN from the arithmetic, with nothing saying where it entered.
template <class T>
std::vector<T> finite_values(std::vector<T> values, const std::string& what) {
  for (std::size_t k = 0; k < values.size(); ++k) {
    const bool finite = [&] {
      if constexpr (core::is_complex_v<T>)
        return std::isfinite(values[k].real()) && std::isfinite(values[k].imag());
      else
        return std::isfinite(values[k]);
    }();
    if (!finite)
      throw py::value_error(what + ": entry " + std::to_string(k) + " is " +
                            std::string(py::str(py::repr(py::cast(values[k])))) +
                            "; the values must be finite");
  }
  return values;
}
}  // namespace

namespace {

using sim::cdouble;

using namespace sim::limits;  // the command line's ranges

// Applies keyword arguments to a config object's attributes; an unknown name is a TypeError.
void apply_kwargs(py::object self, const py::kwargs& kwargs, const char* type) {
  for (auto item : kwargs) {
    const std::string name = item.first.cast<std::string>();
    if (!py::hasattr(self, name.c_str()))
      throw py::type_error(std::string(type) + " has no field \"" + name + "\"");
    self.attr(name.c_str()) = item.second;
  }
}

std::vector<cdouble> complex_vector(py::handle obj, const std::string& what, int64_t n) {
  return to_vector<cdouble>(obj, what, n);
}

// Refuses (cvgnn.Error) a swarm whose reset cannot succeed (SwarmConfig::check_reset_feasible)
// or whose working memory, `copies` times (one swarm per thread), exceeds what this process may
// use: at construction, at once, instead of a reset that spins through max_reset_attempts or
// an allocation that fails (or swaps) on the way.
void check_swarm_feasible(const sim::SwarmConfig& c, const std::string& who, double copies = 1.0) {
  c.validate();
  c.check_reset_feasible();
  const double bytes = copies * c.memory_bytes(), limit = core::usable_memory_bytes();
  if (bytes > limit) {
    std::ostringstream msg;
    msg << who << ": " << (copies > 1.0 ? std::to_string(int64_t(copies)) + " swarms" : "a swarm")
        << " of " << c.num_agents << " agents needs about " << core::readable_bytes(bytes)
        << " of memory (SwarmConfig.memory_bytes: 1024 bytes per agent and 192 per expected "
           "neighbour, "
        << c.expected_degree() - 1.0 << " here), more than the " << core::readable_bytes(limit)
        << " this process may use; use fewer agents, a smaller comm_radius or a larger "
           "reset_disk_radius";
    throw core::Error(msg.str());
  }
}

const sim::SwarmState& state_of(py::handle obj) {
  if (py::isinstance<sim::Swarm>(obj)) return obj.cast<const sim::Swarm&>().state();
  return obj.cast<const sim::SwarmState&>();
}

// "centralized" (= "nominal"), "decentralized" or "oracle:L" (sim/eval/controller_names.h).
sim::ControllerSpec controller_mode(const std::string& mode) {
  if (mode == "centralized") return {sim::ControllerMode::kCentralized, 0};
  std::optional<sim::ControllerSpec> spec;
  try {
    spec = sim::parse_controller_name(mode);
  } catch (const core::Error& e) {
    throw py::value_error(e.what());
  }
  if (!spec)
    throw py::value_error(
        "mode must be \"centralized\", \"decentralized\" or \"oracle:L\" (L = "
        "1..16), got \"" +
        mode + "\"");
  return *spec;
}

py::dict actions_dict(sim::NominalActions&& a) {
  py::dict d;
  d["global"] = vector_to_numpy(std::move(a.global));
  d["local"] = vector_to_numpy(std::move(a.local));
  d["saturated"] = a.saturated;
  d["near_collisions"] = a.near_collisions;
  return d;
}

// [T, N] complex or real arrays from per-step vectors.
template <class T, class Get>
py::array_t<T> stack(std::size_t rows, std::size_t cols, Get get) {
  py::array_t<T> out({rows, cols});
  auto w = out.template mutable_unchecked<2>();
  for (std::size_t t = 0; t < rows; ++t) {
    const std::vector<T>& row = get(t);
    for (std::size_t i = 0; i < cols; ++i) w(t, i) = row[i];
  }
  return out;
}

py::dict rollout_dict(sim::RolloutResult&& r) {
  py::dict d;
  d["seed"] = r.seed;
  d["reset_attempts"] = r.reset_attempts;
  d["velocity_variance"] = vector_to_numpy(std::move(r.velocity_variance));
  d["min_distance"] = vector_to_numpy(std::move(r.min_distance));
  d["components"] = vector_to_numpy(std::move(r.components));
  d["near_collisions"] = vector_to_numpy(std::move(r.near_collisions));
  d["saturated"] = vector_to_numpy(std::move(r.saturated));
  d["cost"] = r.cost;
  d["total_near_collisions"] = r.total_near_collisions;
  const auto& states = r.trajectory.states;
  if (!states.empty()) {
    const std::size_t n = states.front().positions.size();
    py::dict traj;
    traj["positions"] = stack<cdouble>(
        states.size(), n, [&](std::size_t t) -> const auto& { return states[t].positions; });
    traj["velocities"] = stack<cdouble>(
        states.size(), n, [&](std::size_t t) -> const auto& { return states[t].velocities; });
    traj["thetas"] = stack<double>(
        states.size(), n, [&](std::size_t t) -> const auto& { return states[t].thetas; });
    const auto& actions = r.trajectory.actions;
    traj["actions"] = stack<cdouble>(
        actions.size(), n, [&](std::size_t t) -> const auto& { return actions[t]; });
    d["trajectory"] = traj;
  }
  return d;
}

py::dict evaluation_dict(sim::EvaluationRun&& run) {
  py::dict d;
  d["name"] = run.name;
  d["episodes"] = run.summary.episodes;
  d["steps"] = run.options.steps;
  d["seeds"] = vector_to_numpy(std::vector<uint64_t>(run.seeds));
  d["variance_mean"] = vector_to_numpy(std::move(run.summary.variance.mean));
  d["variance_std"] = vector_to_numpy(std::move(run.summary.variance.std));
  d["cost_mean"] = run.summary.cost.mean;
  d["cost_std"] = run.summary.cost.std;
  d["final_variance_mean"] = run.summary.final_variance.mean;
  d["final_variance_std"] = run.summary.final_variance.std;
  d["near_collisions"] = run.summary.near_collisions;
  std::vector<double> costs, finals;
  for (const auto& r : run.results) {
    costs.push_back(r.cost);
    finals.push_back(r.velocity_variance.empty() ? 0.0 : r.velocity_variance.back());
  }
  d["costs"] = vector_to_numpy(std::move(costs));
  d["final_variances"] = vector_to_numpy(std::move(finals));
  // The communication graph at the reset and after the last step (SPEC.md section 8).
  if (run.summary.reset_components) {
    d["component_floor_mean"] = run.summary.reset_components->floor.mean;
    d["components_at_reset_mean"] = run.summary.reset_components->components.mean;
    d["isolated_at_reset_mean"] = run.summary.reset_components->isolated.mean;
  }
  if (run.summary.component_floor_final)
    d["component_floor_final_mean"] = run.summary.component_floor_final->mean;
  return d;
}

// A rollout Policy calling a Python function(observation) -> local actions. The function is held
// by the caller for the whole run; the Policy keeps only a non-owning handle, so copying and
// destroying it (which the library does without the GIL) touches no reference count.
sim::Policy python_policy(py::handle fn, std::shared_ptr<PythonErrorSlot> slot) {
  return [fn, slot](const sim::Observation& obs) {
    py::gil_scoped_acquire gil;
    try {
      py::object out = fn(sim::Observation(obs));
      return actions_from(out, obs.num_agents, "policy output");
    } catch (...) {
      slot->error = std::current_exception();
    }
    throw Unwind{};
  };
}

// What the evaluation and rollout functions accept as an actor.
struct Actor {
  std::optional<sim::ControllerSpec> mode;
  std::shared_ptr<sim::GnnPolicy> gnn;
  py::function python;
  std::string name;
};

// A copy of the model (through its model file, so any registered architecture works).
std::shared_ptr<sim::GnnPolicy> policy_from_model(const nn::GraphModel<float>& model,
                                                  double action_scale) {
  const std::string text = nn::model_to_json<float>(model);
  return std::make_shared<sim::GnnPolicy>(nn::model_from_json<float>(text), action_scale);
}

Actor actor_from(py::handle obj, double action_scale) {
  Actor a;
  if (py::isinstance<py::str>(obj)) {
    const std::string s = file_path(obj, "controller").value;
    if (s == "centralized" || s.rfind("oracle:", 0) == 0 || sim::parse_controller_name(s)) {
      a.mode = controller_mode(s);
      a.name = sim::controller_name(*a.mode);
      return a;
    }
    py::gil_scoped_release release;
    a.gnn = std::make_shared<sim::GnnPolicy>(sim::GnnPolicy::load(s));
    a.name = std::filesystem::path(s).stem().string();
    return a;
  }
  if (py::isinstance<sim::GnnPolicy>(obj)) {
    a.gnn = obj.cast<std::shared_ptr<sim::GnnPolicy>>();
    a.name = a.gnn->spec().to_string();
    return a;
  }
  if (py::isinstance<nn::GraphModel<float>>(obj)) {
    a.gnn = policy_from_model(obj.cast<const nn::GraphModel<float>&>(), action_scale);
  } else if (py::isinstance<nn::GraphModel<double>>(obj)) {
    throw py::type_error(
        "a policy runs in float32: pass a float32 model (InvariantGNN, BaselineGNN, Sequential)");
  } else if (py::isinstance<py::function>(obj) || py::hasattr(obj, "__call__")) {
    a.python = py::reinterpret_borrow<py::function>(obj);
    a.name = py::str(py::getattr(obj, "__name__", py::str("python policy"))).cast<std::string>();
    return a;
  } else {
    throw py::type_error(
        "controller must be \"nominal\", \"decentralized\", a model file path, a GnnPolicy, a "
        "float32 model (InvariantGNN, BaselineGNN, Sequential, ...) or a callable(observation) -> "
        "local actions");
  }
  a.name = a.gnn->spec().to_string();
  return a;
}

sim::RolloutOptions rollout_options(int64_t steps, bool record_trajectory, bool clip,
                                    bool record_min_distance) {
  sim::RolloutOptions o;
  o.steps = steps;
  o.record_trajectory = record_trajectory;
  o.clip_policy_actions = clip;
  o.record_min_distance = record_min_distance;
  return o;
}

py::dict report_dict(const sim::EpisodeReport& r) {
  py::dict d;
  d["episode"] = r.episode;
  d["episodes"] = r.episodes;
  d["beta"] = r.beta;
  d["loss"] = r.loss;
  d["episode_cost"] = r.episode_cost;
  d["buffer_size"] = r.buffer_size;
  d["seconds"] = r.seconds;
  return d;
}

// Signals first (Ctrl-C -> KeyboardInterrupt), then the user's callback. Returns false to stop.
bool episode_boundary(const py::object& callback, const sim::EpisodeReport* report) {
  if (PyErr_CheckSignals() != 0) throw py::error_already_set();
  if (callback.is_none() || !report) return true;
  try {
    py::object result = callback(report_dict(*report));
    return !(result.ptr() == Py_False);
  } catch (py::error_already_set& e) {
    if (e.matches(PyExc_StopIteration)) return false;
    throw;
  }
}

std::string temp_model_path() {
  static std::atomic<uint64_t> counter{0};
  const auto dir = std::filesystem::temp_directory_path();
  return (dir /
          ("cvgnn-model-" + std::to_string(::getpid()) + "-" + std::to_string(counter++) + ".json"))
      .string();
}

}  // namespace

void bind_sim(py::module_& m) {
  py::enum_<sim::ResetRejection>(m, "ResetRejection")
      .value("whole_configuration", sim::ResetRejection::kWholeConfiguration)
      .value("per_agent", sim::ResetRejection::kPerAgent);

  py::class_<sim::SwarmConfig> swarm_config(m, "SwarmConfig", R"doc(
Every parameter of the planar flocking environment (SPEC.md section 5), reference defaults.
SwarmConfig(num_agents=20, comm_radius=1.0, ...): keyword arguments set fields, and the result is
validated (SwarmConfig.validate) before it is returned. Integer fields refuse floats (TypeError)
and values outside their range (cvgnn.Error); num_agents is in [1, MAX_AGENTS].)doc");
  swarm_config.def(py::init([](const py::kwargs& kwargs) {
    auto c = std::make_unique<sim::SwarmConfig>();
    py::object self = py::cast(c.get(), py::return_value_policy::reference);
    apply_kwargs(self, kwargs, "SwarmConfig");
    // Checked here, with the fields the caller gave, rather than at the first reset.
    if (!kwargs.empty()) c->validate();
    return c;
  }));
  constexpr int64_t kInt64Max = std::numeric_limits<int64_t>::max();
  int_field(swarm_config, "SwarmConfig", "num_agents", &sim::SwarmConfig::num_agents, 1,
            kMaxAgents);
  {
    using S = sim::SwarmConfig;
    const std::pair<const char*, double S::*> reals[] = {
        {"dt", &S::dt},
        {"comm_radius", &S::comm_radius},
        {"interaction_distance", &S::interaction_distance},
        {"vmax", &S::vmax},
        {"u_max", &S::u_max},
        {"sigma_frame", &S::sigma_frame},
        {"distance_floor", &S::distance_floor},
        {"reset_disk_radius", &S::reset_disk_radius},
        {"reset_degree_radius", &S::reset_degree_radius},
        {"reset_min_distance", &S::reset_min_distance}};
    for (const auto& [name, member] : reals) real_field(swarm_config, "SwarmConfig", name, member);
  }
  int_field(swarm_config, "SwarmConfig", "reset_min_degree", &sim::SwarmConfig::reset_min_degree, 0,
            kMaxAgents);
  int_field(swarm_config, "SwarmConfig", "max_reset_attempts",
            &sim::SwarmConfig::max_reset_attempts, 1, kInt64Max);
  swarm_config.def_readwrite("reset_rejection", &sim::SwarmConfig::reset_rejection)
      .def("validate", &sim::SwarmConfig::validate)
      .def("disk_radius", &sim::SwarmConfig::disk_radius)
      .def("choose_reset_for_size", &sim::SwarmConfig::choose_reset_for_size,
           "The reset SPEC.md section 7 prescribes for num_agents: the paper's up to 100 agents, "
           "per-agent placement in a disk of radius sqrt(N / 10) above (what `cvgnn` uses)")
      .def("tie_reset_to_radius", &sim::SwarmConfig::tie_reset_to_radius,
           "reset_degree_radius = interaction_distance = comm_radius (the \"tied\" variant)")
      .def("check_reset_feasible", &sim::SwarmConfig::check_reset_feasible,
           "Raises cvgnn.Error when reset() could not succeed (spacing disks that cannot fit, or "
           "a hopeless whole-configuration rejection)")
      .def("memory_bytes", &sim::SwarmConfig::memory_bytes,
           "The estimated working memory of one swarm (the command line's estimate)")
      .def("copy", [](const sim::SwarmConfig& c) { return sim::SwarmConfig(c); })
      .def("__repr__", [](const sim::SwarmConfig& c) {
        std::ostringstream s;
        s << "SwarmConfig(num_agents=" << c.num_agents << ", dt=" << c.dt
          << ", comm_radius=" << c.comm_radius << ", u_max=" << c.u_max
          << ", sigma_frame=" << c.sigma_frame << ")";
        return s.str();
      });

  py::class_<sim::DaggerConfig> dagger_config(m, "DaggerConfig", R"doc(
DAgger's training configuration (sim/train/dagger.h); keyword arguments set fields, `env` is a
SwarmConfig. Integer fields refuse floats (TypeError) and values outside the command line's
ranges (cvgnn.Error); seeds are in [0, 2**64).)doc");
  dagger_config.def(py::init([](const py::kwargs& kwargs) {
    auto c = std::make_unique<sim::DaggerConfig>();
    py::object self = py::cast(c.get(), py::return_value_policy::reference);
    apply_kwargs(self, kwargs, "DaggerConfig");
    return c;
  }));
  {
    using D = sim::DaggerConfig;
    const char* t = "DaggerConfig";
    int_field(dagger_config, t, "layers", &D::layers, 1, kMaxLayers);
    int_field(dagger_config, t, "width", &D::width, 1, kMaxWidth);
    int_field(dagger_config, t, "episodes", &D::episodes, 0, kMaxTrainEpisodes);
    int_field(dagger_config, t, "steps", &D::steps, 1, kMaxSteps);
    int_field(dagger_config, t, "buffer_capacity", &D::buffer_capacity, 0, kMaxBufferTransitions);
    int_field(dagger_config, t, "updates_per_episode", &D::updates_per_episode, 0, kMaxUpdates);
    int_field(dagger_config, t, "batch_size", &D::batch_size, 1, kMaxBatch);
    int_field(dagger_config, t, "checkpoint_every", &D::checkpoint_every, 1, kMaxTrainEpisodes);
    int_field(dagger_config, t, "validate_every", &D::validate_every, 0, kMaxTrainEpisodes);
    int_field(dagger_config, t, "validation_episodes", &D::validation_episodes, 1,
              kMaxValidationEpisodes);
    seed_field(dagger_config, t, "seed", &D::seed);
    seed_field(dagger_config, t, "validation_first_seed", &D::validation_first_seed);
    const std::pair<const char*, double D::*> reals[] = {{"beta_start", &D::beta_start},
                                                         {"beta_decay", &D::beta_decay},
                                                         {"beta_min", &D::beta_min},
                                                         {"learning_rate", &D::learning_rate},
                                                         {"action_scale", &D::action_scale},
                                                         {"lr_final_factor", &D::lr_final_factor},
                                                         {"grad_clip_norm", &D::grad_clip_norm}};
    for (const auto& [name, member] : reals) real_field(dagger_config, t, name, member);
  }
  dagger_config.def_readwrite("env", &sim::DaggerConfig::env)
      .def_readwrite("arch", &sim::DaggerConfig::arch)
      .def_property(
          "arch_options",
          [](const sim::DaggerConfig& c) { return spec_values_dict(c.arch_options); },
          [](sim::DaggerConfig& c, py::handle options) {
            c.arch_options = spec_values_from(options, "arch_options");
          },
          "Spec options of the architecture's models ({str: number or str}, e.g. {\"heads\": 4})")
      .def_readwrite("optimizer", &sim::DaggerConfig::optimizer)
      .def_readwrite("lr_schedule", &sim::DaggerConfig::lr_schedule)
      .def_readwrite("selection_metric", &sim::DaggerConfig::selection_metric)
      .def("buffer_transitions", &sim::DaggerConfig::buffer_transitions)
      .def("validate", &sim::DaggerConfig::validate)
      .def("copy", [](const sim::DaggerConfig& c) { return sim::DaggerConfig(c); });

  m.attr("DEFAULT_RECIPE") = sim::kDefaultRecipe;
  m.attr("AGGREGATE_ALL") = sim::kAggregateAll;
  m.def("recipe_names", &sim::recipe_names, "The training recipes' names, the default first");
  m.def(
      "recipe_config",
      [](const std::string& name, const std::string& arch, const py::kwargs& kwargs) {
        auto c = std::make_unique<sim::DaggerConfig>(sim::recipe_config(name, arch));
        py::object self = py::cast(c.get(), py::return_value_policy::reference);
        apply_kwargs(self, kwargs, "recipe_config");
        return c;
      },
      py::arg("name") = std::string(sim::kDefaultRecipe), py::arg("arch") = "invariant",
      "A DaggerConfig of `arch` with every training option of the recipe `name` (\"dagger\", the "
      "default of DaggerConfig(), or \"paper-2026\"); keyword arguments then set fields");

  py::class_<sim::SwarmState>(m, "SwarmState",
                              "Global positions, velocities (complex x + iy) and frame angles; "
                              "the properties are copies")
      .def(py::init([](py::handle p, py::handle v, py::handle t) {
             sim::SwarmState s;
             s.positions = to_vector<cdouble>(p, "positions");
             const int64_t n = static_cast<int64_t>(s.positions.size());
             s.velocities = complex_vector(v, "velocities", n);
             s.thetas = to_vector<double>(t, "thetas", n);
             return s;
           }),
           py::arg("positions"), py::arg("velocities"), py::arg("thetas"))
      .def_property_readonly("positions",
                             [](const sim::SwarmState& s) {
                               return vector_to_numpy(std::vector<cdouble>(s.positions));
                             })
      .def_property_readonly("velocities",
                             [](const sim::SwarmState& s) {
                               return vector_to_numpy(std::vector<cdouble>(s.velocities));
                             })
      .def_property_readonly(
          "thetas",
          [](const sim::SwarmState& s) { return vector_to_numpy(std::vector<double>(s.thetas)); })
      .def("__len__", &sim::SwarmState::size);

  py::class_<sim::Swarm>(m, "Swarm", "N holonomic double integrators with rotating body frames")
      .def(py::init([](const sim::SwarmConfig& c) {
             check_swarm_feasible(c, "Swarm");
             return sim::Swarm(c);
           }),
           py::arg("config") = sim::SwarmConfig(),
           "Refuses (cvgnn.Error) a configuration whose reset cannot succeed or whose swarm "
           "would not fit in memory")
      .def(
          "reset",
          [](sim::Swarm& s, py::handle seed) {
            const uint64_t value = seed_arg(seed, "Swarm.reset: seed");
            py::gil_scoped_release release;
            s.reset(value);
          },
          py::arg("seed"), "A fresh episode drawn from `seed` (an integer in [0, 2**64)) alone")
      .def(
          "step",
          [](sim::Swarm& s, py::handle u) {
            const std::vector<cdouble> a = complex_vector(u, "accelerations", s.num_agents());
            s.step(a);
          },
          py::arg("accelerations"),
          "One step with global accelerations u (complex128 [N]); u is not clipped here")
      .def("set_state", &sim::Swarm::set_state, py::arg("state"))
      .def_property_readonly("state",
                             [](const sim::Swarm& s) { return sim::SwarmState(s.state()); })
      .def_property_readonly("positions",
                             [](const sim::Swarm& s) {
                               return vector_to_numpy(std::vector<cdouble>(s.state().positions));
                             })
      .def_property_readonly("velocities",
                             [](const sim::Swarm& s) {
                               return vector_to_numpy(std::vector<cdouble>(s.state().velocities));
                             })
      .def_property_readonly("thetas",
                             [](const sim::Swarm& s) {
                               return vector_to_numpy(std::vector<double>(s.state().thetas));
                             })
      .def_property_readonly("config", &sim::Swarm::config)
      .def_property_readonly("num_agents", &sim::Swarm::num_agents)
      .def_property_readonly("steps_taken", &sim::Swarm::steps_taken)
      .def_property_readonly("reset_attempts", &sim::Swarm::reset_attempts)
      .def_property_readonly("seed", &sim::Swarm::seed);

  py::class_<sim::NominalController>(m, "NominalController", R"doc(
The nominal flocking controller u_i = -sum_j (v_i - v_j) - sum_j grad V(r_ij), clipped to u_max.
mode "centralized" (the expert: every other agent), "decentralized" (communication neighbours) or
"oracle:L" (the L-hop oracle: the centralized law with the mean velocity over each agent's L-hop
neighbourhood, docs/sim.md "Feasibility bounds").
Calling it on a Swarm or SwarmState returns {"global", "local", "saturated", "near_collisions"}.)doc")
      .def(py::init([](const sim::SwarmConfig& c, const std::string& mode) {
             return sim::make_controller(c, controller_mode(mode));
           }),
           py::arg("config"), py::arg("mode") = "centralized")
      .def(
          "__call__",
          [](const sim::NominalController& c, py::handle state) {
            const sim::SwarmState& s = state_of(state);
            sim::NominalActions a;
            {
              py::gil_scoped_release release;
              a = c(s);
            }
            return actions_dict(std::move(a));
          },
          py::arg("state"))
      .def_property_readonly("mode", [](const sim::NominalController& c) {
        return c.mode() == sim::ControllerMode::kCentralized
                   ? std::string("centralized")
                   : sim::controller_name({c.mode(), c.hops()});
      });

  py::class_<sim::Observation>(m, "Observation", R"doc(
What the agents know at one step, each in its own frame: the communication graph (src, dst),
rot_ij and phi_ij per edge, features [N, 3] complex (F1, F2, F3) and features_real [N, 6].
The array properties are read-only views.)doc")
      .def_readonly("step", &sim::Observation::step)
      .def_readonly("num_agents", &sim::Observation::num_agents)
      .def_readonly("near_collisions", &sim::Observation::near_collisions)
      .def_property_readonly("src",
                             [](py::object self) {
                               return vector_view(self.cast<const sim::Observation&>().edges.src,
                                                  self);
                             })
      .def_property_readonly("dst",
                             [](py::object self) {
                               return vector_view(self.cast<const sim::Observation&>().edges.dst,
                                                  self);
                             })
      .def_property_readonly("rot",
                             [](py::object self) {
                               return vector_view(self.cast<const sim::Observation&>().rot, self);
                             })
      .def_property_readonly("phi",
                             [](py::object self) {
                               return vector_view(self.cast<const sim::Observation&>().phi, self);
                             })
      .def_property_readonly("features",
                             [](py::object self) {
                               return view_numpy(self.cast<const sim::Observation&>().features,
                                                 self, false);
                             })
      .def_property_readonly("features_real",
                             [](py::object self) {
                               return view_numpy(self.cast<const sim::Observation&>().features_real,
                                                 self, false);
                             })
      .def("graph", &sim::observation_graph, "The GNN input graph: the edges with rot and phi");

  m.def(
      "observe",
      [](py::handle state, const sim::SwarmConfig& config, py::object step) {
        int64_t t = 0;
        if (!step.is_none())
          t = int_arg(step, "observe: step", 0, std::numeric_limits<int64_t>::max());
        else if (py::isinstance<sim::Swarm>(state))
          t = state.cast<const sim::Swarm&>().steps_taken();
        const sim::SwarmState& s = state_of(state);
        py::gil_scoped_release release;
        return sim::observe(s, config, t);
      },
      py::arg("state"), py::arg("config"), py::arg("step") = py::none(),
      "The observation of a Swarm or SwarmState: graph, rotations, local features");
  m.def("observation_graph", &sim::observation_graph, py::arg("observation"));

  m.def(
      "clip_norm",
      [](py::handle u, double u_max) {
        if (!(u_max >= 0) || !std::isfinite(u_max))
          throw py::value_error("clip_norm: u_max must be a finite number >= 0, got " +
                                py::repr(py::float_(u_max)).cast<std::string>());
        std::vector<cdouble> v = finite_values(to_vector<cdouble>(u, "u"), "clip_norm: u");
        for (auto& x : v) x = sim::clip_norm(x, u_max);
        return vector_to_numpy(std::move(v));
      },
      py::arg("u"), py::arg("u_max"), "u * min(1, u_max / |u|) elementwise (complex128 [N])");
  m.def(
      "to_agent_frames",
      [](py::handle w, py::handle thetas) {
        const auto t =
            finite_values(to_vector<double>(thetas, "thetas"), "to_agent_frames: thetas");
        return vector_to_numpy(sim::to_agent_frames(
            finite_values(complex_vector(w, "vectors", t.size()), "to_agent_frames: vectors"), t));
      },
      py::arg("vectors"), py::arg("thetas"), "w^(i) = exp(-i theta_i) w_i");
  m.def(
      "to_global_frame",
      [](py::handle w, py::handle thetas) {
        const auto t =
            finite_values(to_vector<double>(thetas, "thetas"), "to_global_frame: thetas");
        return vector_to_numpy(sim::to_global_frame(
            finite_values(complex_vector(w, "vectors", t.size()), "to_global_frame: vectors"), t));
      },
      py::arg("vectors"), py::arg("thetas"), "w_i = exp(i theta_i) w^(i)");

  m.def(
      "velocity_variance",
      [](py::handle v) {
        return sim::velocity_variance(
            finite_values(to_vector<cdouble>(v, "velocities"), "velocity_variance: velocities"));
      },
      py::arg("velocities"), "(1/N) sum_i |v_i - mean(v)|^2");
  m.def(
      "episode_cost",
      [](py::handle v) { return sim::episode_cost(to_vector<double>(v, "variances")); },
      py::arg("variance_per_step"));
  m.def(
      "min_pairwise_distance",
      [](py::handle p) { return sim::min_pairwise_distance(to_vector<cdouble>(p, "positions")); },
      py::arg("positions"));
  m.def(
      "connected_components",
      [](py::handle num_nodes, py::handle src, py::handle dst) {
        const int64_t n = int_arg(num_nodes, "connected_components: num_nodes", 0,
                                  std::numeric_limits<int64_t>::max());
        return sim::connected_components(
            n, graph::EdgeList{to_index(src, "src"), to_index(dst, "dst")});
      },
      py::arg("num_nodes"), py::arg("src"), py::arg("dst"));

  py::class_<sim::GnnPolicy, std::shared_ptr<sim::GnnPolicy>>(m, "GnnPolicy", R"doc(
A trained model as a swarm policy: act(observation) returns each agent's acceleration in its own
frame, action_scale * model output. GnnPolicy(path) loads a model file (its metadata sets the
scale; a file without it needs GnnPolicy(path, action_scale=S)); GnnPolicy(model, action_scale)
copies a float32 model.)doc")
      .def(
          py::init([](const FilePath& path, std::optional<double> action_scale) {
            if (action_scale)
              require_in("GnnPolicy", "action_scale", *action_scale, kMinActionScale,
                         kMaxActionScale);
            py::gil_scoped_release release;
            return std::make_shared<sim::GnnPolicy>(sim::GnnPolicy::load(path.value, action_scale));
          }),
          py::arg("path"), py::arg("action_scale") = py::none())
      .def(py::init([](const nn::GraphModel<float>& model, double scale) {
             return policy_from_model(model, scale);
           }),
           py::arg("model"), py::arg("action_scale"))
      .def(
          "act",
          [](const sim::GnnPolicy& p, const sim::Observation& obs) {
            std::vector<cdouble> u;
            {
              py::gil_scoped_release release;
              u = p.act(obs);
            }
            return vector_to_numpy(std::move(u));
          },
          py::arg("observation"))
      .def("__call__",
           [](const sim::GnnPolicy& p, const sim::Observation& obs) {
             std::vector<cdouble> u;
             {
               py::gil_scoped_release release;
               u = p.act(obs);
             }
             return vector_to_numpy(std::move(u));
           })
      .def_property_readonly("action_scale", &sim::GnnPolicy::action_scale)
      .def_property_readonly("spec", [](const sim::GnnPolicy& p) {
        const nn::ModelSpec s = p.spec();
        py::dict d;
        d["arch"] = s.arch;
        d["in"] = s.in;
        d["width"] = s.width;
        d["layers"] = s.layers;
        d["out"] = s.out;
        return d;
      });

  m.attr("FIRST_TEST_SEED") = sim::kFirstTestSeed;
  // The command line's ranges that pure-Python code (cvgnn.env) checks against.
  m.attr("MAX_AGENTS") = kMaxAgents;
  m.attr("MAX_STEPS") = kMaxSteps;
  m.def(
      "test_seeds",
      [](py::handle first_seed, py::handle episodes) {
        return sim::test_seeds(seed_arg(first_seed, "test_seeds: first_seed"),
                               int_arg(episodes, "test_seeds: episodes", 0, kMaxEvalEpisodes));
      },
      py::arg("first_seed"), py::arg("episodes"));

  m.def(
      "rollout",
      [](py::handle controller, const sim::SwarmConfig& config, py::handle seed_arg_,
         py::handle steps_arg, bool record_trajectory, bool clip, bool record_min_distance,
         double action_scale) {
        const uint64_t seed = seed_arg(seed_arg_, "rollout: seed");
        const int64_t steps = int_arg(steps_arg, "rollout: steps", 1, kMaxSteps);
        check_swarm_feasible(config, "rollout");
        require_in("rollout", "action_scale", action_scale, kMinActionScale, kMaxActionScale);
        Actor a = actor_from(controller, action_scale);
        const sim::RolloutOptions o =
            rollout_options(steps, record_trajectory, clip, record_min_distance);
        auto slot = std::make_shared<PythonErrorSlot>();
        sim::RolloutResult r = run_released(slot, [&] {
          if (a.mode) return sim::rollout(config, seed, sim::make_controller(config, *a.mode), o);
          if (a.gnn) return sim::rollout(config, seed, a.gnn->as_policy(), o);
          sim::Policy p;
          {
            py::gil_scoped_acquire gil;
            p = python_policy(a.python, slot);
          }
          return sim::rollout(config, seed, p, o);
        });
        return rollout_dict(std::move(r));
      },
      py::arg("controller"), py::arg("config") = sim::SwarmConfig(), py::arg("seed") = 0,
      py::arg("steps") = 200, py::arg("record_trajectory") = false,
      py::arg("clip_policy_actions") = true, py::arg("record_min_distance") = true,
      py::arg("action_scale") = 10.0,
      "One episode; returns per-step metrics (and the trajectory when recorded) as a dict");

  m.def(
      "evaluate",
      [](py::handle controller, const sim::SwarmConfig& env, py::handle episodes_arg,
         py::object seeds, py::handle first_seed_arg, py::handle steps_arg, py::handle threads_arg,
         const FilePath& out_dir, double action_scale, bool record_min_distance) {
        const uint64_t first_seed = seed_arg(first_seed_arg, "evaluate: first_seed");
        const int64_t steps = int_arg(steps_arg, "evaluate: steps", 1, kMaxSteps);
        const int threads = int(int_arg(threads_arg, "evaluate: threads", 1, core::kMaxThreads));
        require_in("evaluate", "action_scale", action_scale, kMinActionScale, kMaxActionScale);
        const int64_t episodes =
            seeds.is_none() ? int_arg(episodes_arg, "evaluate: episodes", 1, kMaxEvalEpisodes) : 0;
        Actor a = actor_from(controller, action_scale);
        std::vector<uint64_t> s;
        if (seeds.is_none()) {
          s = sim::test_seeds(first_seed, episodes);
        } else {
          for (py::handle seed : seeds) s.push_back(seed_arg(seed, "evaluate: every seed"));
        }
        if (s.empty()) throw py::value_error("evaluate: seeds is empty (need at least one)");
        check_swarm_feasible(env, "evaluate",
                             static_cast<double>(std::min<int64_t>(threads, int64_t(s.size()))));
        const sim::RolloutOptions o = rollout_options(steps, false, true, record_min_distance);
        auto slot = std::make_shared<PythonErrorSlot>();
        sim::EvaluationRun run = run_released(slot, [&] {
          if (a.mode)
            return sim::evaluate_controller(a.name, env, sim::make_controller(env, *a.mode), s, o,
                                            threads);
          if (a.gnn) {
            auto policy = a.gnn;
            return sim::evaluate_policy(
                a.name, env, [policy] { return policy->as_policy(); }, s, o, threads);
          }
          sim::Policy p;
          {
            py::gil_scoped_acquire gil;
            p = python_policy(a.python, slot);
          }
          // One worker: every call needs the GIL anyway.
          return sim::evaluate_policy(
              a.name, env, [p] { return p; }, s, o, 1);
        });
        if (!out_dir.empty()) {
          py::gil_scoped_release release;
          sim::write_evaluation(run, out_dir.value);
        }
        return evaluation_dict(std::move(run));
      },
      py::arg("controller"), py::arg("env") = sim::SwarmConfig(), py::arg("episodes") = 10,
      py::arg("seeds") = py::none(), py::arg("first_seed") = sim::kFirstTestSeed,
      py::arg("steps") = 200, py::arg("threads") = 2, py::arg("out_dir") = "",
      py::arg("action_scale") = 10.0, py::arg("record_min_distance") = true,
      R"doc(Evaluates a controller on the test episodes (seeds first_seed, first_seed + 1, ...).
controller: "nominal", "decentralized", "oracle:L", a model file path, a GnnPolicy, a float32 model (scaled
by action_scale) or a Python callable(observation) -> local actions (run on one thread). Returns
the summary as a dict; out_dir also writes variance.csv and summary.json there.)doc");

  py::class_<sim::DaggerTrainer>(m, "DaggerTrainer", R"doc(
DAgger imitation of the centralized nominal controller (sim/train/dagger.h).

train(callback=None) runs the remaining episodes. After every episode the callback receives a
dict (episode, episodes, beta, loss, episode_cost, buffer_size, seconds); returning False or
raising StopIteration stops training after that episode (train returns normally, and a later
train() continues from there). Any other exception propagates. Ctrl-C (SIGINT) raises
KeyboardInterrupt at the next episode boundary, with or without a callback; the finished episodes
are kept. The GIL is released while an episode runs.)doc")
      .def(py::init([](sim::DaggerConfig c) {
             check_swarm_feasible(c.env, "DaggerTrainer");
             return std::make_unique<sim::DaggerTrainer>(std::move(c));
           }),
           py::arg("config"))
      .def(
          "train",
          [](sim::DaggerTrainer& t, py::object callback, const FilePath& checkpoint_dir,
             bool resume) {
            ExclusiveUse use(&t, "DaggerTrainer", "train", Access::Write);
            auto slot = std::make_shared<PythonErrorSlot>();
            auto on_episode = [&](const sim::EpisodeReport& r) {
              py::gil_scoped_acquire gil;
              bool go_on = false;
              try {
                go_on = episode_boundary(callback, &r);
              } catch (...) {
                slot->error = std::current_exception();
              }
              if (!go_on) throw Unwind{};
            };
            try {
              py::gil_scoped_release release;
              t.train(checkpoint_dir.value, resume, on_episode);
            } catch (const Unwind&) {
            }
            if (slot->error) std::rethrow_exception(slot->error);
            return t.episodes_done();
          },
          py::arg("callback") = py::none(), py::arg("checkpoint_dir") = "",
          py::arg("resume") = false,
          "Trains until config.episodes are done or the callback stops it; returns episodes_done")
      .def(
          "train_episodes",
          [](sim::DaggerTrainer& t, py::handle episodes_arg, const FilePath& checkpoint_dir) {
            const int64_t episodes =
                int_arg(episodes_arg, "train_episodes: episodes", 0, kMaxTrainEpisodes);
            ExclusiveUse use(&t, "DaggerTrainer", "train_episodes", Access::Write);
            for (int64_t k = 0; k < episodes && t.episodes_done() < t.config().episodes; ++k) {
              episode_boundary(py::none(), nullptr);
              py::gil_scoped_release release;
              t.train_episodes(1, checkpoint_dir.value);
            }
            return t.episodes_done();
          },
          py::arg("episodes"), py::arg("checkpoint_dir") = "",
          "At most `episodes` more episodes (Ctrl-C is checked between them)")
      .def_property_readonly("episodes_done",
                             [](const sim::DaggerTrainer& t) {
                               ExclusiveUse use(&t, "DaggerTrainer", "episodes_done", Access::Read);
                               return t.episodes_done();
                             })
      .def_property_readonly("config",
                             [](const sim::DaggerTrainer& t) {
                               ExclusiveUse use(&t, "DaggerTrainer", "config", Access::Read);
                               return t.config();
                             })
      .def(
          "save_model",
          [](const sim::DaggerTrainer& t, const FilePath& path) {
            ExclusiveUse use(&t, "DaggerTrainer", "save_model", Access::Read);
            py::gil_scoped_release release;
            t.save_model(path.value);
          },
          py::arg("path"),
          "Writes the learner's model file with metadata (action_scale, episodes, seed)")
      .def("flat_parameters",
           [](const sim::DaggerTrainer& t) {
             ExclusiveUse use(&t, "DaggerTrainer", "flat_parameters", Access::Read);
             return vector_to_numpy(t.flat_parameters());
           })
      .def(
          "policy",
          [](const sim::DaggerTrainer& t) {
            ExclusiveUse use(&t, "DaggerTrainer", "policy", Access::Read);
            const std::string path = temp_model_path();
            t.save_model(path);
            auto p = std::make_shared<sim::GnnPolicy>(sim::GnnPolicy::load(path));
            std::filesystem::remove(path);
            return p;
          },
          "A GnnPolicy with a copy of the current learner (and its action scale)")
      .def(
          "model",
          [](const sim::DaggerTrainer& t) -> py::object {
            ExclusiveUse use(&t, "DaggerTrainer", "model", Access::Read);
            const std::string path = temp_model_path();
            t.save_model(path);
            nn::AnyModel<float> model = nn::load_model<float>(path);
            std::filesystem::remove(path);
            return py::cast(std::shared_ptr<nn::GraphModel<float>>(std::move(model)));
          },
          "A float32 copy of the current learner (InvariantGNN or BaselineGNN)");

  m.def(
      "run_sweep",
      [](const FilePath& out, py::handle episodes_arg, py::handle jobs_arg,
         py::handle test_episodes_arg, std::vector<int64_t> layers, std::vector<int64_t> widths,
         std::vector<std::string> archs, py::object base, py::handle threads_arg,
         py::handle seeds_arg, double baseline_learning_rate) {
        if (out.empty()) throw py::value_error("run_sweep: out is empty");
        const int64_t episodes = int_arg(episodes_arg, "run_sweep: episodes", 0, kMaxTrainEpisodes);
        const int jobs = int(int_arg(jobs_arg, "run_sweep: jobs", 1, kMaxJobs));
        const int64_t test_episodes =
            int_arg(test_episodes_arg, "run_sweep: test_episodes", 1, kMaxSweepTestEpisodes);
        const int threads = int(int_arg(threads_arg, "run_sweep: threads", 1, core::kMaxThreads));
        if (layers.empty() || widths.empty() || archs.empty())
          throw py::value_error("run_sweep: layers, widths and archs must each be non-empty");
        for (int64_t l : layers)
          require_range("run_sweep", "every entry of layers", l, 1, kMaxLayers);
        for (int64_t w : widths)
          require_range("run_sweep", "every entry of widths", w, 1, kMaxWidth);
        for (const std::string& arch : archs)
          if (arch != "invariant" && arch != "baseline")
            throw py::value_error(
                "run_sweep: archs entries must be \"invariant\" or "
                "\"baseline\", got \"" +
                arch + "\"");
        sim::SweepOptions o;
        o.out = out.value;
        o.episodes = episodes;
        o.jobs = jobs;
        o.test_episodes = test_episodes;
        o.layers = std::move(layers);
        o.widths = std::move(widths);
        o.archs = std::move(archs);
        if (!base.is_none()) o.base = base.cast<sim::DaggerConfig>();
        o.threads = threads;
        const int64_t seeds = int_arg(seeds_arg, "run_sweep: seeds", 1, 1000);
        if (!(baseline_learning_rate >= 0.0 && baseline_learning_rate <= 1.0))
          throw core::Error("run_sweep: baseline_learning_rate is " +
                            std::to_string(baseline_learning_rate) +
                            ", need 0 (the base rate) or 0 < rate <= 1");
        o.seeds = seeds;
        o.baseline_learning_rate = baseline_learning_rate;
        o.base.validate();
        {
          py::gil_scoped_release release;
          sim::run_sweep(o);
        }
        py::module_ json = py::module_::import("json");
        std::ifstream in(out.value + "/results.json");
        std::stringstream text;
        text << in.rdbuf();
        return json.attr("loads")(text.str());
      },
      py::arg("out"), py::arg("episodes") = 400, py::arg("jobs") = 2, py::arg("test_episodes") = 50,
      py::arg("layers") = std::vector<int64_t>{2, 3, 4},
      py::arg("widths") = std::vector<int64_t>{8, 16, 32},
      py::arg("archs") = std::vector<std::string>{"invariant", "baseline"},
      py::arg("base") = py::none(), py::arg("threads") = 2, py::arg("seeds") = 1,
      py::arg("baseline_learning_rate") = sim::SweepOptions{}.baseline_learning_rate,
      "The paper's sweep (sim/experiments/experiments.h) into `out` with `seeds` training seeds "
      "per "
      "configuration and the baseline at `baseline_learning_rate` (0: base's rate; the default "
      "is recipe dagger's); returns "
      "results.json as a dict. Not "
      "interruptible from Python (it runs to the end once started).");
}

}  // namespace cvgnn::python
