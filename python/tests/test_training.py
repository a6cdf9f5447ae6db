"""DAgger from Python with a per-episode callback, evaluation dicts and the sweep."""
import json
import os

import numpy as np
import pytest

import cvgnn


def tiny_dagger(**fields):
    config = cvgnn.DaggerConfig(width=4, layers=2, episodes=3, steps=8, updates_per_episode=3,
                                batch_size=2, seed=3, **fields)
    config.env = cvgnn.SwarmConfig(num_agents=10)
    return config


def test_callback_sees_every_episode():
    trainer = cvgnn.DaggerTrainer(tiny_dagger())
    reports = []
    assert trainer.train(callback=reports.append) == 3
    assert [r["episode"] for r in reports] == [1, 2, 3]
    assert all(r["episodes"] == 3 and r["loss"] >= 0 and r["buffer_size"] == 8 * r["episode"] for r in reports)
    assert reports[0]["beta"] == 1.0


@pytest.mark.parametrize("stop", ["false", "stopiteration"])
def test_callback_stops_training(stop):
    trainer = cvgnn.DaggerTrainer(tiny_dagger())

    def callback(report):
        if stop == "false":
            return False
        raise StopIteration

    assert trainer.train(callback=callback) == 1
    assert trainer.episodes_done == 1
    # train() continues where the stopped run left off, and ends as an uninterrupted run ends.
    assert trainer.train() == 3
    straight = cvgnn.DaggerTrainer(tiny_dagger())
    straight.train()
    np.testing.assert_array_equal(trainer.flat_parameters(), straight.flat_parameters())


def test_callback_exceptions_propagate():
    trainer = cvgnn.DaggerTrainer(tiny_dagger())

    def callback(report):
        raise RuntimeError("logger failed")

    with pytest.raises(RuntimeError, match="logger failed"):
        trainer.train(callback=callback)
    assert trainer.episodes_done == 1


def test_bad_configuration_raises_cvgnn_error():
    with pytest.raises(cvgnn.Error, match="arch"):
        cvgnn.DaggerTrainer(tiny_dagger(arch="transformer"))
    with pytest.raises(TypeError, match="no field"):
        cvgnn.DaggerConfig(widht=8)


def test_trained_model_evaluates_like_its_file(tmp_path):
    trainer = cvgnn.DaggerTrainer(tiny_dagger())
    trainer.train()
    path = str(tmp_path / "inv.json")
    trainer.save_model(path)
    env = cvgnn.SwarmConfig(num_agents=10)
    from_file = cvgnn.evaluate(path, env, episodes=3, steps=10)
    from_policy = cvgnn.evaluate(trainer.policy(), env, episodes=3, steps=10)
    from_model = cvgnn.evaluate(trainer.model(), env, episodes=3, steps=10, action_scale=10.0)
    for other in (from_policy, from_model):
        np.testing.assert_array_equal(other["costs"], from_file["costs"])
    assert from_file["episodes"] == 3 and from_file["variance_mean"].shape == (10,)
    assert from_file["cost_mean"] == pytest.approx(np.mean(from_file["costs"]))
    # A Python callable policy runs through the same rollout.
    policy = trainer.policy()
    from_callable = cvgnn.evaluate(lambda obs: policy.act(obs), env, episodes=3, steps=10)
    np.testing.assert_array_equal(from_callable["costs"], from_file["costs"])


def test_evaluation_summary_matches_rollouts_and_writes_files(tmp_path):
    env = cvgnn.SwarmConfig(num_agents=10)
    summary = cvgnn.evaluate("nominal", env, episodes=4, steps=12, threads=2, out_dir=str(tmp_path / "nom"))
    costs = [cvgnn.rollout("nominal", env, seed=cvgnn.FIRST_TEST_SEED + k, steps=12)["cost"] for k in range(4)]
    np.testing.assert_allclose(summary["costs"], costs, rtol=1e-12)
    assert summary["cost_std"] == pytest.approx(np.std(costs), rel=1e-9)
    with open(tmp_path / "nom" / "summary.json") as f:
        assert json.load(f)["episodes"] == 4
    decentralized = cvgnn.evaluate("decentralized", env, episodes=4, steps=12)
    assert decentralized["name"] == "decentralized"
    assert not np.array_equal(decentralized["costs"], summary["costs"])


def test_python_policy_errors_propagate():
    env = cvgnn.SwarmConfig(num_agents=10)

    def broken(obs):
        raise KeyError("no action")

    with pytest.raises(KeyError, match="no action"):
        cvgnn.evaluate(broken, env, episodes=1, steps=3)
    with pytest.raises(ValueError, match=r"shape"):
        cvgnn.evaluate(lambda obs: np.zeros(3, np.complex128), env, episodes=1, steps=3)


def test_tiny_sweep(tmp_path):
    base = tiny_dagger()
    base.env = cvgnn.SwarmConfig(num_agents=8)
    base.steps = 5
    out = str(tmp_path / "sweep")
    results = cvgnn.run_sweep(out, episodes=1, jobs=1, test_episodes=1, layers=[1], widths=[2],
                              archs=["invariant", "baseline"], base=base, threads=1)
    assert {m["name"] for m in results["models"]} == {"invariant_L1_W2", "baseline_L1_W2"}
    assert "nominal" in results and "extended" in results
    assert os.path.exists(os.path.join(out, "results.md"))


def test_sweep_with_seeds_recipe_and_baseline_rate(tmp_path):
    base = tiny_dagger(lr_schedule="cosine", grad_clip_norm=1.0, validate_every=1, validation_episodes=1)
    base.env = cvgnn.SwarmConfig(num_agents=8)
    base.steps = 5
    out = str(tmp_path / "sweep")
    results = cvgnn.run_sweep(out, episodes=1, jobs=1, test_episodes=1, layers=[1], widths=[2],
                              base=base, threads=1, seeds=2, baseline_learning_rate=1e-3)
    assert {m["name"] for m in results["models"]} == {
        "invariant_L1_W2", "invariant_L1_W2_s1", "baseline_L1_W2", "baseline_L1_W2_s1"}
    assert results["baseline_learning_rate"] == 1e-3
    assert results["training"]["recipe"]["lr_schedule"] == "cosine"
    assert {c["name"] for c in results["configurations"]} == {"invariant_L1_W2", "baseline_L1_W2"}
    with open(os.path.join(out, "models", "baseline_L1_W2_s1.json.training.json")) as f:
        assert json.load(f)["config"]["learning_rate"] == 1e-3
    with pytest.raises(cvgnn.Error, match="seeds"):
        cvgnn.run_sweep(out, seeds=0)
    with pytest.raises(cvgnn.Error, match="baseline_learning_rate"):
        cvgnn.run_sweep(out, baseline_learning_rate=2.0)
    bad = tiny_dagger(lr_schedule="linear")
    with pytest.raises(cvgnn.Error, match="lr_schedule"):
        cvgnn.run_sweep(out, base=bad)


def test_thread_count_is_set_and_checked():
    saved = cvgnn.num_threads()
    try:
        cvgnn.set_num_threads(1)
        assert cvgnn.num_threads() == 1
        with pytest.raises(cvgnn.Error, match="1024|thread"):
            cvgnn.set_num_threads(0)
        assert cvgnn.num_threads() == 1
    finally:
        cvgnn.set_num_threads(saved)


def test_diverging_training_raises_with_the_episode_and_saves_nothing(tmp_path):
    trainer = cvgnn.DaggerTrainer(tiny_dagger(learning_rate=1e30))
    with pytest.raises(cvgnn.Error, match="DAgger episode .*diverged"):
        trainer.train()
    path = str(tmp_path / "m.json")
    with pytest.raises(cvgnn.Error, match="non-finite"):
        trainer.save_model(path)
    assert not os.path.exists(path)


def test_trainer_model_is_a_graph_model():
    trainer = cvgnn.DaggerTrainer(tiny_dagger())
    trainer.train_episodes(1)
    model = trainer.model()
    assert type(model) is cvgnn.InvariantGNN and isinstance(model, cvgnn.GraphModel)
    np.testing.assert_array_equal(np.concatenate([p.numpy().ravel().view(np.float32) if p.numpy().dtype == np.complex64
                                                  else p.numpy().ravel() for p in model.parameters()]),
                                  trainer.flat_parameters())


def test_recipes_from_python():
    assert cvgnn.recipe_names()[0] == cvgnn.DEFAULT_RECIPE == "dagger"
    default = cvgnn.DaggerConfig()
    dagger = cvgnn.recipe_config()
    for field in ["beta_decay", "beta_min", "buffer_capacity", "lr_schedule", "validate_every",
                  "validation_episodes", "selection_metric", "learning_rate"]:
        assert getattr(default, field) == getattr(dagger, field), field
    assert dagger.beta_min == 0.0 and dagger.selection_metric == "final-variance"
    assert cvgnn.recipe_config("dagger", "baseline").learning_rate == 1e-3
    paper = cvgnn.recipe_config("paper-2026", width=4)
    assert (paper.beta_decay, paper.beta_min, paper.buffer_capacity) == (0.993, 0.5, 10000)
    assert paper.validate_every == 0 and paper.selection_metric == "cost" and paper.width == 4
    aggregated = cvgnn.DaggerConfig(buffer_capacity=cvgnn.AGGREGATE_ALL, episodes=7, steps=9)
    assert aggregated.buffer_transitions() == 63
    with pytest.raises(Exception, match="unknown training recipe"):
        cvgnn.recipe_config("adam-2019")
    bad = cvgnn.DaggerConfig(selection_metric="mean")
    with pytest.raises(Exception, match="selection_metric"):
        bad.validate()
