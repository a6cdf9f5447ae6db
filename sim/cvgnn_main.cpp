// The `cvgnn` command: train, evaluate, roll out, sweep and demo (see docs/results.md).
// Bad flags or values print a message naming them and exit with code 2.
#include <malloc.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>

#include "cvgnn/sim/experiments.h"
#include "cvgnn/sim/gnn_policy.h"

using namespace cvgnn;
using namespace cvgnn::sim;

namespace {

// Environment flags shared by eval and rollout.
void add_env_options(CLI::App* app, SwarmConfig& env) {
  app->add_option("--agents", env.num_agents, "number of agents N")->check(CLI::Range(2, 100000));
  app->add_option("--radius", env.comm_radius, "communication radius R")
      ->check(CLI::PositiveNumber);
  app->add_option("--vmax", env.vmax, "reset velocity range")->check(CLI::NonNegativeNumber);
  app->add_option("--umax", env.u_max, "actuator limit |u| <= umax")->check(CLI::PositiveNumber);
  app->add_option("--sigma-frame", env.sigma_frame, "body-frame noise per step [rad]")
      ->check(CLI::NonNegativeNumber);
  app->add_option("--dt", env.dt, "time step [s]")->check(CLI::PositiveNumber);
}

}  // namespace

int main(int argc, char** argv) {
  // Training allocates and frees the same few hundred KiB-sized buffers thousands of times a
  // second; keeping freed memory in the heap instead of returning it to the OS avoids a page
  // fault storm (page faults are expensive on virtual machines).
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  CLI::App app{"cvgnn: complex-valued, basis-invariant GNNs for planar swarm control"};
  app.require_subcommand(1);
  app.set_help_all_flag("--help-all", "help for every subcommand");

  // ---- train ----
  TrainJob train;
  auto* train_cmd =
      app.add_subcommand("train", "train a model by DAgger imitation of the nominal controller");
  train_cmd->add_option("--arch", train.dagger.arch, "invariant or baseline")
      ->required()
      ->check(CLI::IsMember({"invariant", "baseline"}));
  train_cmd->add_option("--layers", train.dagger.layers, "GNN layers L")
      ->required()
      ->check(CLI::Range(1, 64));
  train_cmd->add_option("--width", train.dagger.width, "hidden width W")
      ->required()
      ->check(CLI::Range(1, 4096));
  train_cmd->add_option("--episodes", train.dagger.episodes, "DAgger episodes")
      ->check(CLI::NonNegativeNumber);
  train_cmd->add_option("--seed", train.dagger.seed, "training seed");
  train_cmd->add_option("--lr", train.dagger.learning_rate, "Adam learning rate")
      ->check(CLI::PositiveNumber);
  train_cmd->add_option("--action-scale", train.dagger.action_scale, "the model predicts u / scale")
      ->check(CLI::PositiveNumber);
  train_cmd->add_option("--optimizer", train.dagger.optimizer,
                        "adam or nlopt:<ALGORITHM> (e.g. nlopt:LD_LBFGS)");
  train_cmd->add_option("--updates", train.dagger.updates_per_episode, "updates per episode")
      ->check(CLI::NonNegativeNumber);
  train_cmd->add_option("--batch", train.dagger.batch_size, "transitions per minibatch")
      ->check(CLI::PositiveNumber);
  train_cmd->add_option("--out", train.out, "model file to write")->required();
  train_cmd->add_option("--checkpoint", train.checkpoint_dir, "checkpoint directory");
  train_cmd
      ->add_option("--checkpoint-every", train.dagger.checkpoint_every,
                   "episodes between checkpoints")
      ->check(CLI::PositiveNumber);
  train_cmd->add_flag("--resume", train.resume, "continue from the checkpoint in --checkpoint");

  // ---- eval ----
  std::string eval_model, eval_controller, eval_out;
  int64_t eval_episodes = 50;
  RolloutOptions eval_options;
  eval_options.record_min_distance = false;
  uint64_t eval_seed = kFirstTestSeed;
  int eval_threads = 2;
  SwarmConfig eval_env;
  auto* eval_cmd =
      app.add_subcommand("eval", "evaluate a model or a controller on the test episodes");
  auto* model_opt =
      eval_cmd->add_option("--model", eval_model, "model file")->check(CLI::ExistingFile);
  auto* ctrl_opt = eval_cmd->add_option("--controller", eval_controller, "nominal or decentralized")
                       ->check(CLI::IsMember({"nominal", "decentralized"}));
  model_opt->excludes(ctrl_opt);
  eval_cmd->add_option("--episodes", eval_episodes, "test episodes")->check(CLI::Range(1, 1000000));
  eval_cmd->add_option("--steps", eval_options.steps, "steps per episode")
      ->check(CLI::Range(1, 10000000));
  eval_cmd->add_option("--seed", eval_seed, "first test seed");
  eval_cmd->add_option("--threads", eval_threads, "worker threads")->check(CLI::Range(1, 256));
  eval_cmd->add_option("--out", eval_out, "output directory")->required();
  add_env_options(eval_cmd, eval_env);

  // ---- rollout ----
  std::string roll_model, roll_controller, roll_out;
  RolloutOptions roll_options;
  uint64_t roll_seed = kFirstTestSeed;
  SwarmConfig roll_env;
  auto* roll_cmd = app.add_subcommand("rollout", "save one episode's trajectory (CSV) for figures");
  auto* rmodel =
      roll_cmd->add_option("--model", roll_model, "model file")->check(CLI::ExistingFile);
  auto* rctrl = roll_cmd->add_option("--controller", roll_controller, "nominal or decentralized")
                    ->check(CLI::IsMember({"nominal", "decentralized"}));
  rmodel->excludes(rctrl);
  roll_cmd->add_option("--steps", roll_options.steps, "steps")->check(CLI::Range(1, 10000000));
  roll_cmd->add_option("--seed", roll_seed, "episode seed");
  roll_cmd->add_option("--out", roll_out, "trajectory CSV to write")->required();
  add_env_options(roll_cmd, roll_env);

  // ---- sweep ----
  SweepOptions sweep;
  auto* sweep_cmd = app.add_subcommand(
      "sweep", "the paper's experiments: 18 models, extended run, reduced radius");
  sweep_cmd->add_option("--out", sweep.out, "experiment directory")->required();
  sweep_cmd->add_option("--jobs", sweep.jobs, "models trained in parallel")
      ->check(CLI::Range(1, 64));
  sweep_cmd->add_option("--episodes", sweep.episodes, "DAgger episodes per model")
      ->check(CLI::NonNegativeNumber);
  sweep_cmd->add_option("--test-episodes", sweep.test_episodes, "test episodes")
      ->check(CLI::Range(1, 100000));
  sweep_cmd->add_option("--threads", sweep.threads, "evaluation threads")
      ->check(CLI::Range(1, 256));
  sweep_cmd->add_option("--seed", sweep.base.seed, "training seed");
  sweep_cmd->add_option("--lr", sweep.base.learning_rate, "Adam learning rate")
      ->check(CLI::PositiveNumber);

  // ---- demo ----
  DemoOptions demo;
  auto* demo_cmd =
      app.add_subcommand("demo", "train 2x8 invariant and baseline models briefly, compare, plot");
  demo_cmd->add_option("--out", demo.out, "experiment directory");
  demo_cmd->add_option("--episodes", demo.episodes, "DAgger episodes per model")
      ->check(CLI::NonNegativeNumber);
  demo_cmd->add_option("--test-episodes", demo.test_episodes, "test episodes")
      ->check(CLI::Range(1, 100000));

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  if (eval_cmd->parsed() && eval_model.empty() && eval_controller.empty()) {
    std::cerr << "cvgnn eval: give --model MODEL or --controller nominal|decentralized\n";
    return 2;
  }
  if (roll_cmd->parsed() && roll_model.empty() && roll_controller.empty()) {
    std::cerr << "cvgnn rollout: give --model MODEL or --controller nominal|decentralized\n";
    return 2;
  }
  try {
    if (train_cmd->parsed()) {
      train.dagger.validate();
      train_model(train);
      std::cout << "wrote " << train.out << "\n";
    } else if (eval_cmd->parsed()) {
      eval_env.validate();
      const bool is_model = !eval_model.empty();
      auto run = evaluate_named(is_model ? eval_model : eval_controller, is_model, eval_env,
                                test_seeds(eval_seed, eval_episodes), eval_options, eval_threads);
      write_evaluation(run, eval_out,
                       is_model
                           ? std::vector<std::pair<std::string, std::string>>{{"model", eval_model}}
                           : std::vector<std::pair<std::string, std::string>>{});
      std::cout << run.name << ": final variance " << run.summary.final_variance.mean << " +- "
                << run.summary.final_variance.std << ", cost " << run.summary.cost.mean << " +- "
                << run.summary.cost.std << " over " << run.summary.episodes << " episodes; wrote "
                << eval_out << "/summary.json\n";
    } else if (roll_cmd->parsed()) {
      roll_env.validate();
      roll_options.record_trajectory = true;
      RolloutResult result;
      if (!roll_model.empty()) {
        const GnnPolicy policy = GnnPolicy::load(roll_model);
        result = rollout(roll_env, roll_seed, policy.as_policy(), roll_options);
      } else {
        const NominalController controller(roll_env, roll_controller == "nominal"
                                                         ? ControllerMode::kCentralized
                                                         : ControllerMode::kDecentralized);
        result = rollout(roll_env, roll_seed, controller, roll_options);
      }
      write_trajectory(result.trajectory, roll_env.dt, roll_out);
      std::cout << "wrote " << roll_out << " (final variance " << result.velocity_variance.back()
                << ")\n";
    } else if (sweep_cmd->parsed()) {
      sweep.base.validate();
      run_sweep(sweep);
      std::cout << "wrote " << sweep.out << "/results.md\n";
      make_figures(sweep.out);
    } else if (demo_cmd->parsed()) {
      run_demo(demo);
    }
  } catch (const std::exception& e) {
    std::cerr << "cvgnn: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
