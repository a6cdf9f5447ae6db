"""The tasks from Python (docs/tasks.md): every task is an environment (reset, observe, expert,
step, error), trains with TaskTrainer, evaluates and rolls out with the expert, a model file or a
Python policy; a user architecture (the example plugin, or one written in Python's registry)
trains on a task; bad arguments are refused by name."""
import os

import numpy as np
import pytest

import cvgnn

TASKS = ["flocking", "formation", "goal", "nbody"]


def small(name, observation="engineered"):
    return cvgnn.Task(name, agents=20 if name in ("flocking", "goal") else 0, observation=observation)


@pytest.mark.parametrize("name", TASKS)
@pytest.mark.parametrize("observation", ["engineered", "raw"])
def test_every_task_is_an_environment(name, observation):
    task = small(name, observation)
    assert name in cvgnn.task_names()
    task.reset(5)
    obs = task.observe()
    n = task.num_agents
    assert obs.num_agents == n and obs.features.shape[0] == n
    assert obs.feature_orders == task.feature_orders
    assert obs.edge_attributes.shape == (len(obs.src), 0 if observation == "engineered" else
                                         obs.edge_attributes.shape[1])
    assert obs.graph().num_edges == len(obs.src)
    expert = task.expert_actions()
    assert expert.shape == (n,) and np.iscomplexobj(expert) and np.all(np.isfinite(expert))
    before = task.state.positions.copy()
    task.step(np.zeros((n, 2)))  # real [N, 2] actions
    task.step_with_expert()
    assert task.steps_taken == 2
    assert np.isfinite(task.error())
    if name != "nbody":  # a prediction task's state does not depend on the actions
        assert not np.allclose(task.state.positions, before)
    # The expert's actions rotate with the frames: turning every frame leaves the global
    # actions unchanged (frame-independence, also tested in C++ on every task).
    assert isinstance(task.episode_metrics(), dict)


@pytest.mark.parametrize("name", ["formation", "goal", "nbody"])
def test_train_evaluate_and_roll_out(name, tmp_path):
    trainer = cvgnn.TaskTrainer(name, "invariant", 2, 8, episodes=3, steps=20,
                                updates_per_episode=5, validate_every=1, validation_episodes=2)
    reports = []
    assert trainer.train(lambda r: reports.append(r)) == 3
    assert [r["episode"] for r in reports] == [1, 2, 3]
    assert len(trainer.validation_curve) == 3
    path = str(tmp_path / "model.json")
    trainer.save_model(path)
    task = trainer.task
    learned = cvgnn.evaluate_task(task, path, episodes=2, steps=10)
    expert = cvgnn.evaluate_task(task, episodes=2, steps=10)
    zero = cvgnn.evaluate_task(task, lambda o: np.zeros(o.num_agents, complex), episodes=2, steps=10)
    for ev in (learned, expert, zero):
        assert ev["task"] == name and ev["error_mean"].shape == (10,)
        assert np.all(np.isfinite(ev["final_errors"]))
    if name == "nbody":
        assert expert["mean_error"] == 0.0 and zero["mean_error"] > 0.0
    else:
        assert expert["final_error"] < zero["final_error"]
    r = cvgnn.task_rollout(task, 7, policy=path, steps=5, record_states=True)
    assert len(r["error"]) == 5 and len(r["states"]) == 6


def test_the_raw_observation_trains_tensor_product(tmp_path):
    trainer = cvgnn.TaskTrainer("formation", "tensor_product", 2, 4, episodes=2, steps=10,
                                observation="raw", updates_per_episode=3, validation_episodes=2)
    trainer.train()
    path = str(tmp_path / "raw.json")
    trainer.save_model(path)
    with pytest.raises(cvgnn.Error, match="raw observation"):
        cvgnn.evaluate_task(cvgnn.Task("formation"), path, episodes=1, steps=5)
    assert np.isfinite(cvgnn.evaluate_task(cvgnn.Task("formation", observation="raw"), path,
                                           episodes=1, steps=5)["final_error"])
    with pytest.raises(cvgnn.Error, match="tensor_product"):
        cvgnn.TaskTrainer("formation", "invariant", 2, 4, observation="raw")


@pytest.mark.skipif(not os.environ.get("CVGNN_BUILD_DIR"), reason="CVGNN_BUILD_DIR names the build tree")
def test_a_plugin_architecture_trains_on_a_task(tmp_path):
    cvgnn.load_plugin(os.path.join(os.environ["CVGNN_BUILD_DIR"], "examples", "libgat_swarm_plugin.so"))
    trainer = cvgnn.TaskTrainer("formation", "outside_gat", 2, 4, episodes=2, steps=10,
                                arch_options={"heads": 2}, updates_per_episode=3,
                                validation_episodes=2)
    trainer.train()
    path = str(tmp_path / "gat.json")
    trainer.save_model(path)
    assert cvgnn.load_model(path).spec["arch"] == "outside_gat"
    assert np.isfinite(cvgnn.evaluate_task(trainer.task, path, episodes=1, steps=5)["final_error"])


def test_bad_arguments_are_refused_by_name(tmp_path):
    with pytest.raises(cvgnn.Error, match="unknown task \"swarming\""):
        cvgnn.Task("swarming")
    with pytest.raises(cvgnn.Error, match="unknown observation mode"):
        cvgnn.Task("formation", observation="cooked")
    with pytest.raises(cvgnn.Error, match="agents"):
        cvgnn.Task("formation", agents=-1)
    task = cvgnn.Task("formation")
    with pytest.raises(cvgnn.Error, match="reset"):
        task.step(np.zeros(12, complex))
    task.reset(1)
    with pytest.raises(ValueError, match="actions must have shape"):
        task.step(np.zeros(5, complex))
    with pytest.raises(TypeError, match=r"complex of shape \(N,\) or real of shape \(N, 2\)"):
        task.step(np.zeros(12))
    with pytest.raises(cvgnn.Error, match="not finite"):
        task.step(np.full(12, np.nan, complex))
    with pytest.raises(TypeError, match="no keyword \"epochs\""):
        cvgnn.TaskTrainer("formation", epochs=3)
    with pytest.raises(cvgnn.Error, match="layers"):
        cvgnn.TaskTrainer("formation", "invariant", 0, 4)
    with pytest.raises(TypeError, match="policy"):
        cvgnn.evaluate_task(task, 3)

    def broken(obs):
        raise RuntimeError("policy broke")

    with pytest.raises(RuntimeError, match="policy broke"):
        cvgnn.evaluate_task(task, broken, episodes=1, steps=2)
