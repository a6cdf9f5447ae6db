// Bindings of sim/tasks/: every task (flocking, formation, goal, nbody) as an environment, its
// observations, the task trainer, evaluation and rollouts.
//
// TaskTrainer.train, evaluate_task and task_rollout release the GIL; evaluate_task and
// task_rollout run on a copy of the task made before, so the task object passed in is never
// read while another thread steps it. A Python policy is called with the GIL held.
#include <cmath>
#include <memory>

#include <cvgnn/core/error.h>
#include <cvgnn/sim/limits.h>
#include <cvgnn/sim/tasks/task_factory.h>
#include <cvgnn/sim/tasks/task_policy.h>
#include <cvgnn/sim/tasks/task_rollout.h>
#include <cvgnn/sim/tasks/task_trainer.h>

#include "bindings.h"
#include "exclusive_use.h"
#include "nn_bindings.h"

namespace cvgnn::python {

namespace {

using namespace sim::limits;  // the command line's ranges

// The actor of evaluate_task / task_rollout: None (the expert), a model file, or a callable.
struct TaskActorHolder {
  std::unique_ptr<sim::TaskPolicy> model;
  py::object python;
  std::shared_ptr<PythonErrorSlot> slot = std::make_shared<PythonErrorSlot>();
  sim::TaskActor actor() {
    if (model) return model->as_actor();
    if (python.is_none()) return {};
    py::handle fn = python;
    auto slot_copy = slot;
    return [fn, slot_copy](const sim::TaskObservation& obs) {
      py::gil_scoped_acquire gil;
      try {
        return actions_from(fn(sim::TaskObservation(obs)), obs.num_agents, "policy output");
      } catch (...) {
        slot_copy->error = std::current_exception();
      }
      throw Unwind{};
    };
  }
};

TaskActorHolder actor_of(py::handle policy, const sim::Task& task) {
  TaskActorHolder h;
  h.python = py::none();
  if (policy.is_none()) return h;
  if (py::isinstance<py::str>(policy) || py::hasattr(policy, "__fspath__")) {
    h.model = std::make_unique<sim::TaskPolicy>(
        sim::TaskPolicy::load(file_path(policy, "policy").value, task));
    return h;
  }
  if (!PyCallable_Check(policy.ptr()))
    throw py::type_error(
        "policy must be None (the expert), a model file path or a callable "
        "observation -> actions");
  h.python = py::reinterpret_borrow<py::object>(policy);
  return h;
}

py::dict evaluation_dict(const sim::TaskEvaluation& ev) {
  py::dict d;
  d["task"] = ev.task;
  d["error_name"] = ev.error_name;
  d["episodes"] = ev.episodes;
  d["steps"] = ev.steps;
  d["first_seed"] = ev.first_seed;
  d["error_mean"] = vector_to_numpy(std::vector<double>(ev.error.mean));
  d["error_std"] = vector_to_numpy(std::vector<double>(ev.error.std));
  d["mean_error"] = ev.mean_error.mean;
  d["final_error"] = ev.final_error.mean;
  d["final_error_std"] = ev.final_error.std;
  d["final_errors"] = vector_to_numpy(std::vector<double>(ev.final_errors));
  py::dict metrics;
  for (const auto& [k, ms] : ev.metrics) metrics[py::str(k)] = ms.mean;
  d["metrics"] = metrics;
  return d;
}

std::shared_ptr<sim::Task> new_task(const std::string& name, py::handle agents,
                                    const std::string& observation,
                                    const std::optional<sim::SwarmConfig>& swarm) {
  sim::TaskConfig c;
  c.name = name;
  c.num_agents = int_arg(agents, "Task: agents", 0, kMaxAgents);
  if (c.num_agents != 0 && c.num_agents < 2)
    throw core::Error("Task: agents must be 0 (the task's default) or >= 2");
  c.observation = sim::parse_observation_mode(observation);
  if (swarm) c.swarm = *swarm;
  return std::shared_ptr<sim::Task>(sim::make_task(c));
}

}  // namespace

void bind_tasks(py::module_& m) {
  m.def("task_names", &sim::task_names, "The tasks make_task knows (docs/tasks.md)");

  py::class_<sim::TaskObservation>(m, "TaskObservation", R"doc(
What the agents of a task know at one step (sim/tasks/task.h): the graph j -> i (src, dst), the
body frames (only their differences enter a model), node features [N, F] in each agent's frame
and edge attributes [E, D] in the receiver's, each with its rotation orders. The arrays are
copies.)doc")
      .def_readonly("step", &sim::TaskObservation::step)
      .def_readonly("num_agents", &sim::TaskObservation::num_agents)
      .def_property_readonly("src",
                             [](const sim::TaskObservation& o) {
                               return vector_to_numpy(std::vector<int64_t>(o.edges.src));
                             })
      .def_property_readonly("dst",
                             [](const sim::TaskObservation& o) {
                               return vector_to_numpy(std::vector<int64_t>(o.edges.dst));
                             })
      .def_property_readonly("thetas",
                             [](const sim::TaskObservation& o) {
                               return vector_to_numpy(std::vector<double>(o.thetas));
                             })
      .def_property_readonly(
          "features",
          [](const sim::TaskObservation& o) { return to_numpy(core::Tensor<cdouble>(o.features)); })
      .def_property_readonly("edge_attributes",
                             [](const sim::TaskObservation& o) {
                               return to_numpy(core::Tensor<cdouble>(o.edge_attributes));
                             })
      .def_property_readonly(
          "feature_orders",
          [](const sim::TaskObservation& o) { return o.feature_orders.to_string(); })
      .def_property_readonly(
          "edge_attribute_orders",
          [](const sim::TaskObservation& o) { return o.edge_attribute_orders.to_string(); })
      .def(
          "graph", [](const sim::TaskObservation& o) { return sim::observation_graph(o); },
          "The model's input graph: the edges, rot_ij, phi_ij and the edge attributes");

  py::class_<sim::Task, std::shared_ptr<sim::Task>>(m, "Task", R"doc(
A planar multi-agent task (docs/tasks.md): Task("formation"), Task("goal", agents=30),
Task("flocking", observation="raw"), Task("nbody"). reset(seed), observe(), expert_actions()
(complex [N], each agent's frame), step(actions) (complex [N] or real [N, 2] in the agents'
frames), step_with_expert(), error() (lower is better), episode_metrics(). The swarm tasks
(flocking, goal) take a SwarmConfig as `swarm`.)doc")
      .def(py::init(&new_task), py::arg("name") = "flocking", py::arg("agents") = 0,
           py::arg("observation") = "engineered", py::arg("swarm") = std::nullopt)
      .def_property_readonly("name", &sim::Task::name)
      .def_property_readonly("num_agents", &sim::Task::num_agents)
      .def_property_readonly("dt", &sim::Task::dt)
      .def_property_readonly("observation",
                             [](const sim::Task& t) {
                               return std::string(sim::observation_mode_name(t.observation_mode()));
                             })
      .def_property_readonly("feature_orders",
                             [](const sim::Task& t) { return t.feature_orders().to_string(); })
      .def_property_readonly(
          "edge_attribute_orders",
          [](const sim::Task& t) { return t.edge_attribute_orders().to_string(); })
      .def_property_readonly("action_scale", &sim::Task::action_scale)
      .def_property_readonly("supervised", &sim::Task::supervised)
      .def_property_readonly("error_name", &sim::Task::error_name)
      .def_property_readonly("steps_taken", &sim::Task::steps_taken)
      .def_property_readonly("state", [](const sim::Task& t) { return sim::SwarmState(t.state()); })
      .def(
          "reset", [](sim::Task& t, py::handle seed) { t.reset(seed_arg(seed)); }, py::arg("seed"))
      .def("observe", &sim::Task::observe)
      .def("expert_actions", [](const sim::Task& t) { return vector_to_numpy(t.expert_actions()); })
      .def(
          "step",
          [](sim::Task& t, py::handle actions) {
            if (t.state().size() == 0) throw core::Error(t.name() + ": call reset(seed) first");
            t.step(actions_from(actions, t.num_agents(), t.name() + ".step: actions"));
          },
          py::arg("actions"))
      .def("step_with_expert",
           [](sim::Task& t) {
             if (t.state().size() == 0) throw core::Error(t.name() + ": call reset(seed) first");
             t.step_with_expert();
           })
      .def("error", &sim::Task::error)
      .def("episode_metrics", &sim::Task::episode_metrics)
      .def("clone", [](const sim::Task& t) { return std::shared_ptr<sim::Task>(t.clone()); })
      .def("__repr__", [](const sim::Task& t) {
        return "Task(\"" + t.name() + "\", agents=" + std::to_string(t.num_agents()) +
               ", observation=\"" + sim::observation_mode_name(t.observation_mode()) + "\")";
      });

  m.def(
      "evaluate_task",
      [](const sim::Task& task, py::handle policy, py::handle first_seed, py::handle episodes,
         py::handle steps) {
        const std::shared_ptr<sim::Task> copy(task.clone());
        TaskActorHolder h = actor_of(policy, *copy);
        const uint64_t seed = seed_arg(first_seed, "evaluate_task: first_seed");
        const int64_t n = int_arg(episodes, "evaluate_task: episodes", 1, kMaxEvalEpisodes);
        const int64_t s = int_arg(steps, "evaluate_task: steps", 1, kMaxSteps);
        const sim::TaskActor actor = h.actor();
        return evaluation_dict(
            run_released(h.slot, [&] { return sim::evaluate_task(*copy, actor, seed, n, s); }));
      },
      py::arg("task"), py::arg("policy") = py::none(), py::arg("first_seed") = sim::kFirstTestSeed,
      py::arg("episodes") = 20, py::arg("steps") = 200,
      "Episodes first_seed, first_seed + 1, ... of the task with the policy (None: the expert, "
      "a model file, or a callable observation -> actions); a dict of the task's errors");

  m.def(
      "task_rollout",
      [](const sim::Task& task, py::handle seed_arg_, py::handle policy, py::handle steps,
         bool record_states) {
        const std::shared_ptr<sim::Task> copy(task.clone());
        TaskActorHolder h = actor_of(policy, *copy);
        const uint64_t seed = seed_arg(seed_arg_, "task_rollout: seed");
        const int64_t s = int_arg(steps, "task_rollout: steps", 0, kMaxSteps);
        const sim::TaskActor actor = h.actor();
        const sim::TaskRolloutResult r = run_released(
            h.slot, [&] { return sim::task_rollout(*copy, seed, actor, s, record_states); });
        py::dict d;
        d["seed"] = r.seed;
        d["error"] = vector_to_numpy(std::vector<double>(r.error));
        d["mean_error"] = r.mean_error;
        d["final_error"] = r.final_error;
        d["metrics"] = r.metrics;
        d["states"] = r.states;
        return d;
      },
      py::arg("task"), py::arg("seed"), py::arg("policy") = py::none(), py::arg("steps") = 200,
      py::arg("record_states") = false,
      "One episode from `seed`: the error per step, its mean and last value, the task's metrics "
      "and, with record_states, the states (SwarmState) after the reset and every step");

  py::class_<sim::TaskTrainer>(m, "TaskTrainer", R"doc(
DAgger (control tasks) or supervised learning (nbody) of a task's expert for any registered
architecture (sim/tasks/task_trainer.h):
    TaskTrainer(task="formation", arch="invariant", layers=2, width=16, episodes=100, ...)
Keywords: observation, agents, arch_options (dict), steps, beta_decay, beta_min,
buffer_capacity (0: every transition), updates_per_episode, batch_size, learning_rate,
lr_final_factor, grad_clip_norm, validate_every, validation_episodes, validation_first_seed,
seed. train(callback=None) calls callback(dict) after every episode (False stops).)doc")
      .def(py::init([](const std::string& task, const std::string& arch, py::handle layers,
                       py::handle width, py::handle episodes, const py::kwargs& kw) {
             sim::TaskTrainingConfig c;
             c.task.name = task;
             c.arch = arch;
             c.layers = int_arg(layers, "TaskTrainer: layers", 1, kMaxLayers);
             c.width = int_arg(width, "TaskTrainer: width", 1, kMaxWidth);
             c.episodes = int_arg(episodes, "TaskTrainer: episodes", 0, kMaxTrainEpisodes);
             c.steps = task == "nbody" ? 100 : 200;
             for (const auto& item : kw) {
               const std::string key = item.first.cast<std::string>();
               const std::string what = "TaskTrainer: " + key;
               py::handle v = item.second;
               if (key == "observation")
                 c.task.observation = sim::parse_observation_mode(v.cast<std::string>());
               else if (key == "agents")
                 c.task.num_agents = int_arg(v, what, 0, kMaxAgents);
               else if (key == "swarm")
                 c.task.swarm = v.cast<sim::SwarmConfig>();
               else if (key == "arch_options")
                 c.arch_options = spec_values_from(v, "arch_options");
               else if (key == "steps")
                 c.steps = int_arg(v, what, 1, kMaxSteps);
               else if (key == "beta_decay")
                 c.beta_decay = real_arg(v, what);
               else if (key == "beta_min")
                 c.beta_min = real_arg(v, what);
               else if (key == "buffer_capacity")
                 c.buffer_capacity = int_arg(v, what, 0, kMaxBufferTransitions);
               else if (key == "updates_per_episode")
                 c.updates_per_episode = int_arg(v, what, 0, kMaxUpdates);
               else if (key == "batch_size")
                 c.batch_size = int_arg(v, what, 1, kMaxBatch);
               else if (key == "learning_rate")
                 c.learning_rate = real_arg(v, what);
               else if (key == "lr_final_factor")
                 c.lr_final_factor = real_arg(v, what);
               else if (key == "grad_clip_norm")
                 c.grad_clip_norm = real_arg(v, what);
               else if (key == "validate_every")
                 c.validate_every = int_arg(v, what, 0, kMaxTrainEpisodes);
               else if (key == "validation_episodes")
                 c.validation_episodes = int_arg(v, what, 1, kMaxEvalEpisodes);
               else if (key == "validation_first_seed")
                 c.validation_first_seed = seed_arg(v, what);
               else if (key == "seed")
                 c.seed = seed_arg(v, what);
               else
                 throw py::type_error("TaskTrainer has no keyword \"" + key + "\"");
             }
             return std::make_unique<sim::TaskTrainer>(std::move(c));
           }),
           py::arg("task") = "flocking", py::arg("arch") = "invariant", py::arg("layers") = 2,
           py::arg("width") = 16, py::arg("episodes") = 100)
      .def(
          "train",
          [](sim::TaskTrainer& t, py::object callback) {
            ExclusiveUse use(&t, "TaskTrainer", "train", Access::Write);
            auto slot = std::make_shared<PythonErrorSlot>();
            auto on_episode = [&](const sim::TaskEpisodeReport& r) {
              py::gil_scoped_acquire gil;
              bool go_on = true;
              try {
                if (PyErr_CheckSignals() != 0) throw py::error_already_set();
                if (!callback.is_none()) {
                  py::dict d;
                  d["episode"] = r.episode;
                  d["episodes"] = r.episodes;
                  d["beta"] = r.beta;
                  d["loss"] = r.loss;
                  d["episode_error"] = r.episode_error;
                  d["validation_score"] = r.validation_score;
                  d["best_episode"] = r.best_episode;
                  d["seconds"] = r.seconds;
                  go_on = callback(d).ptr() != Py_False;
                }
              } catch (...) {
                slot->error = std::current_exception();
                go_on = false;
              }
              if (!go_on) throw Unwind{};
            };
            try {
              py::gil_scoped_release release;
              t.train(on_episode);
            } catch (const Unwind&) {
            }
            if (slot->error) std::rethrow_exception(slot->error);
            return t.episodes_done();
          },
          py::arg("callback") = py::none(),
          "Trains the remaining episodes (or until the callback returns False); returns "
          "episodes_done")
      .def(
          "save_model",
          [](const sim::TaskTrainer& t, const FilePath& path) {
            ExclusiveUse use(&t, "TaskTrainer", "save_model", Access::Read);
            py::gil_scoped_release release;
            t.save_model(path.value);
          },
          py::arg("path"),
          "The learner (its best validated weights) with metadata task, observation, "
          "action_scale")
      .def_property_readonly("episodes_done",
                             [](const sim::TaskTrainer& t) {
                               ExclusiveUse use(&t, "TaskTrainer", "episodes_done", Access::Read);
                               return t.episodes_done();
                             })
      .def_property_readonly("task",
                             [](const sim::TaskTrainer& t) {
                               ExclusiveUse use(&t, "TaskTrainer", "task", Access::Read);
                               return std::shared_ptr<sim::Task>(t.task().clone());
                             })
      .def_property_readonly("validation_curve", [](const sim::TaskTrainer& t) {
        ExclusiveUse use(&t, "TaskTrainer", "validation_curve", Access::Read);
        py::list out;
        for (const auto& p : t.validation_curve()) out.append(py::make_tuple(p.episode, p.score));
        return out;
      });
}

}  // namespace cvgnn::python
