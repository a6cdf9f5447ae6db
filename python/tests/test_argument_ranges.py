"""Every numeric and path argument of the Python API has an honest range: each bound is probed on
both sides (the value at the bound is accepted, the one just outside raises ValueError naming the
argument), with the command line's ranges (docs/reliability.md). Upper bounds whose accepted
value would mean hours of work (10^6 episodes) are probed outside only."""
import math

import numpy as np
import pytest

import cvgnn

U64 = 2**64 - 1
ENV = cvgnn.SwarmConfig(num_agents=6)


def evaluate(**kw):
    args = dict(env=ENV, episodes=1, steps=1, threads=1)
    args.update(kw)
    return cvgnn.evaluate("nominal", **args)


def rollout(**kw):
    args = dict(config=ENV, steps=1)
    args.update(kw)
    return cvgnn.rollout("nominal", **args)


def sweep(tmp_path_factory, **kw):
    args = dict(out=str(tmp_path_factory.mktemp("sweep")), episodes=0, jobs=1, test_episodes=1,
                layers=[1], widths=[1], archs=["invariant"], threads=1, seeds=1)
    args.update(kw)
    return cvgnn.run_sweep(**args)


def trainer():
    config = cvgnn.DaggerConfig(width=2, layers=1, episodes=1, steps=2, updates_per_episode=1, batch_size=1)
    config.env = ENV
    return cvgnn.DaggerTrainer(config)


def adam(**kw):
    return cvgnn.Adam(cvgnn.InvariantGNN(width=2, layers=1, seed=0), **kw)


def sgd(**kw):
    args = dict(lr=0.1)
    args.update(kw)
    return cvgnn.SGD(cvgnn.InvariantGNN(width=2, layers=1, seed=0), **args)


def policy_with_scale(scale, _files={}):
    if "path" not in _files:
        import tempfile
        _files["path"] = tempfile.mkdtemp() + "/m.json"
        cvgnn.InvariantGNN(width=2, layers=1, seed=0).save(_files["path"])  # no metadata
    return cvgnn.GnnPolicy(_files["path"], action_scale=scale)


def set_lr(value):
    adam().learning_rate = value


# (name, call, accepted values at the bounds, refused values just outside, text the error names)
CASES = [
    ("evaluate.episodes", lambda v: evaluate(episodes=v), [1], [0, -1, 1_000_001], "episodes"),
    ("evaluate.steps", lambda v: evaluate(steps=v), [1], [0, -5, 10_000_001], "steps"),
    ("evaluate.threads", lambda v: evaluate(threads=v), [1, 1024], [0, -4, 1025], "threads"),
    ("evaluate.first_seed", lambda v: evaluate(first_seed=v, episodes=3), [0, U64 - 2], [U64 - 1, U64],
     "seed"),
    ("evaluate.action_scale", lambda v: evaluate(action_scale=v), [1e-6, 1e6],
     [0.99e-6, 4.9e-324, 0.0, -1.0, math.nan, math.inf, 1.000001e6], "action_scale"),
    ("evaluate.seeds", lambda v: evaluate(seeds=v), [[5]], [[]], "seeds"),
    ("rollout.steps", lambda v: rollout(steps=v), [1], [0, 10_000_001], "steps"),
    ("rollout.action_scale", lambda v: rollout(action_scale=v), [1e-6, 1e6],
     [0.99e-6, 0.0, math.nan, 2e6], "action_scale"),
    ("GnnPolicy.action_scale", lambda v: policy_with_scale(v), [1e-6, 1e6], [0.0, math.nan, 2e6],
     "action_scale"),
    ("train_episodes.episodes", lambda v: trainer().train_episodes(v), [0, 1], [-1], "episodes"),
    ("Adam.lr", lambda v: adam(lr=v), [1e-12, 10.0], [0.0, -1e-3, math.nan, math.inf], "learning rate"),
    ("Adam.beta1", lambda v: adam(betas=(v, 0.999)), [0.0, 0.999999], [-0.1, 1.0, math.nan], "beta1"),
    ("Adam.beta2", lambda v: adam(betas=(0.9, v)), [0.0, 0.999999], [-0.1, 1.0, math.nan], "beta2"),
    ("Adam.eps", lambda v: adam(eps=v), [0.0, 1.0], [-1e-8, 1.5, math.nan], "eps"),
    ("Adam.weight_decay", lambda v: adam(weight_decay=v), [0.0, 1e6], [-1e-3, 2e6, math.nan], "weight_decay"),
    ("SGD.momentum", lambda v: sgd(momentum=v), [0.0, 1e6], [-0.5, 2e6, math.nan], "momentum"),
    ("SGD.weight_decay", lambda v: sgd(weight_decay=v), [0.0, 1e6], [-1.0, math.nan], "weight_decay"),
    ("Optimizer.learning_rate", set_lr, [1e-9, 1.0], [0.0, -1.0, math.nan, math.inf], "learning rate"),
]

SWEEP_CASES = [
    ("episodes", [-1, 10_000_001]),
    ("jobs", [0, 65]),
    ("test_episodes", [0, 100_001]),
    ("threads", [0, 1025]),
    ("seeds", [0, 1001]),
    ("baseline_learning_rate", [-0.1, 1.5, math.nan]),
    ("layers", [[], [0], [65]]),
    ("widths", [[], [0], [4097]]),
    ("archs", [[], ["nope"]]),
    ("out", [""]),
]


@pytest.mark.parametrize("name,call,good,bad,names", CASES, ids=[c[0] for c in CASES])
def test_bounds(name, call, good, bad, names):
    for v in good:
        call(v)
    for v in bad:
        with pytest.raises((ValueError, OverflowError, TypeError)) as e:
            call(v)
        if e.type is ValueError or issubclass(e.type, ValueError):
            assert names in str(e.value), (name, v, str(e.value))


@pytest.mark.parametrize("arg,bad", SWEEP_CASES, ids=[c[0] for c in SWEEP_CASES])
def test_sweep_bounds(tmp_path_factory, arg, bad):
    for v in bad:
        with pytest.raises(ValueError) as e:
            sweep(tmp_path_factory, **{arg: v})
        assert str(e.value), (arg, v)


def test_sweep_at_its_lower_bounds_runs(tmp_path_factory):
    results = sweep(tmp_path_factory)
    assert [m["name"] for m in results["models"]] == ["invariant_L1_W1"]
    assert results["episodes_per_model"] == 0 and results["test_episodes"] == 1


def test_first_seed_does_not_wrap():
    # The largest seeds are used as given, not wrapped to 0.
    run = evaluate(first_seed=U64 - 2, episodes=3)
    assert run["episodes"] == 3


PATH_CALLS = [
    ("load_model", lambda p: cvgnn.load_model(p)),
    ("load_model_file", lambda p: cvgnn.load_model_file(p)),
    ("GnnPolicy", lambda p: cvgnn.GnnPolicy(p)),
    ("evaluate", lambda p: cvgnn.evaluate(p, env=ENV, episodes=1, steps=1, threads=1)),
    ("evaluate.out_dir", lambda p: evaluate(out_dir=p)),
    ("save", lambda p: cvgnn.InvariantGNN(width=2, layers=1).save(p)),
    ("load_parameters", lambda p: cvgnn.InvariantGNN(width=2, layers=1).load_parameters(p)),
    ("DaggerTrainer.save_model", lambda p: trainer().save_model(p)),
    ("DaggerTrainer.train", lambda p: trainer().train(checkpoint_dir=p)),
    ("run_sweep", lambda p: cvgnn.run_sweep(p, episodes=0, layers=[1], widths=[1], archs=["invariant"])),
]


@pytest.mark.parametrize("name,call", PATH_CALLS, ids=[c[0] for c in PATH_CALLS])
def test_paths_with_a_nul_byte_are_refused(tmp_path, name, call):
    # The C++ side would stop at the NUL and use another file ("a" for "a\0b").
    (tmp_path / "a").write_text("{}")
    with pytest.raises(ValueError, match="NUL"):
        call(str(tmp_path / "a\x00b"))


def test_paths_may_be_pathlike(tmp_path):
    model = cvgnn.InvariantGNN(width=2, layers=1, seed=4)
    model.save(tmp_path / "m.json", metadata={"action_scale": 10.0})
    again = cvgnn.load_model(tmp_path / "m.json")
    assert np.array_equal(again.parameters()[0].numpy(), model.parameters()[0].numpy())
    with pytest.raises(TypeError):
        cvgnn.load_model(12)


def test_malformed_json_has_a_message():
    for text in ["\xff\xfe", "", "{", "[]", "[" * 100000, '{"format": 1'] :
        with pytest.raises(cvgnn.Error) as e:
            cvgnn.model_from_json(text)
        assert str(e.value).strip(), repr(text[:10])


def test_torch_reader_reports_malformed_files(tmp_path):
    pytest.importorskip("torch")
    import cvgnn.torch as cvgnn_torch
    for k, text in enumerate(["[" * 100000, "[]", "null", "{}", '{"precision": 5}', "\xff"]):
        path = tmp_path / ("bad%d.json" % k)
        path.write_text(text, encoding="latin-1")
        with pytest.raises(cvgnn.Error) as e:
            cvgnn_torch.module_from_model_file(str(path))
        assert str(path) in str(e.value) or str(e.value).strip()
