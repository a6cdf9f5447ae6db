// docs/tasks.md's worked example: train the invariant model on formation control with the task
// trainer, then evaluate it and the expert on the same test episodes, and write both.
//
//   task_example [episodes]     (default 20; the test runs 3)
#include <cstdio>
#include <cstdlib>

#include "cvgnn/sim/tasks/task_rollout.h"
#include "cvgnn/sim/tasks/task_trainer.h"

int main(int argc, char** argv) {
  using namespace cvgnn::sim;
  const int episodes = argc > 1 ? std::atoi(argv[1]) : 20;
  if (episodes < 1) {
    std::fprintf(stderr, "usage: task_example [episodes >= 1]\n");
    return 2;
  }
  TaskTrainingConfig c;
  c.task.name = "formation";
  c.arch = "invariant";
  c.layers = 2;
  c.width = 8;
  c.episodes = episodes;
  c.updates_per_episode = 20;
  c.validation_episodes = 4;
  TaskTrainer trainer(c);
  trainer.train([](const TaskEpisodeReport& r) {
    if (r.episode == r.episodes)
      std::printf("trained %lld episodes, loss %.3g\n", static_cast<long long>(r.episodes), r.loss);
  });
  trainer.save_model("formation_example.json");

  const TaskPolicy policy = TaskPolicy::load("formation_example.json", trainer.task());
  const TaskEvaluation learned =
      evaluate_task(trainer.task(), policy.as_actor(), kFirstTestSeed, 5, 200);
  const TaskEvaluation expert = evaluate_task(trainer.task(), {}, kFirstTestSeed, 5, 200);
  std::printf("final %s: learned %.4g, expert %.4g\n", learned.error_name.c_str(),
              learned.final_error.mean, expert.final_error.mean);
  // The expert must do its job; a learned model after a few episodes need not yet.
  return expert.final_error.mean < 0.01 && learned.final_error.mean == learned.final_error.mean ? 0
                                                                                                : 1;
}
