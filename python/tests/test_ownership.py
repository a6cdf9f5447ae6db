"""Python objects own what they expose, and objects that are not thread-safe refuse concurrent use.

Each memory case runs in its own interpreter: on a broken build it dies (SIGSEGV, "double free")
or silently corrupts another tensor, and a child process reports both as a failure without taking
the suite down. PYTHONMALLOC=malloc sends every allocation through the C allocator, so that the
sanitized run (make test-asan) sees each one.
"""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import cvgnn

PRELUDE = """
import threading
import numpy as np
import cvgnn

rng = np.random.default_rng(7)
positions = rng.uniform(0, 3, size=(20, 2))
theta = rng.uniform(-np.pi, np.pi, size=20)
src, dst = cvgnn.radius_graph(positions, 1.2)
graph = cvgnn.Graph.from_orientations(20, src, dst, theta)
model = cvgnn.InvariantGNN(width=8, layers=2, seed=1)
x = (rng.standard_normal((20, 3)) + 1j * rng.standard_normal((20, 3))).astype(np.complex64)
target = (0.1 * rng.standard_normal((20, 1)) + 0.1j * rng.standard_normal((20, 1))).astype(np.complex64)
opt = cvgnn.Adam(model, lr=1e-3)
model.train_step(opt, x, graph, target)
name, weight = model.named_parameters()[0]
"""


def run_child(body, timeout=120):
    env = dict(os.environ, PYTHONMALLOC="malloc")
    code = PRELUDE + textwrap.dedent(body) + '\nprint("ok", flush=True)\n'
    child = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                           timeout=timeout)
    assert child.returncode == 0 and child.stdout.strip().endswith("ok"), (
        "child exited %d\nstdout:\n%s\nstderr:\n%s" % (child.returncode, child.stdout, child.stderr[-4000:]))
    return child.stdout


def test_grad_view_survives_further_training_steps():
    # The view outlives zero_grad (inside train_step) and the next backward: it stays the
    # parameter's gradient buffer, so writing into it is safe and the next step overwrites it.
    run_child("""
        g = weight.grad
        for _ in range(5):
            model.train_step(opt, x, graph, target)
            g[...] = 0            # writes into memory the parameter still owns
            assert np.array_equal(weight.grad, g)
        model.train_step(opt, x, graph, target)
        assert np.all(np.isfinite(g)) and np.any(g != 0)   # the last step's gradient
    """)


def test_grad_view_after_zero_grad_corrupts_nothing():
    # zero_grad used to free the buffer to the allocator, which handed it to the next tensor of
    # that size: the old view then wrote into an unrelated Variable.
    run_child("""
        views = [p.grad for _, p in model.named_parameters()]
        opt.zero_grad()
        assert all(p.grad is None for _, p in model.named_parameters())
        others = [cvgnn.Variable(np.full(v.shape, 3, dtype=v.dtype)) for v in views]
        for v in views:
            v[...] = -11
        for o in others:
            assert np.all(o.value == 3), "an unrelated Variable changed"
        # The next backward fills the same buffers with the new gradient.
        loss = cvgnn.mean_squared_modulus(model.forward(cvgnn.Variable(x), graph), cvgnn.Variable(target))
        loss.backward()
        for v, (_, p) in zip(views, model.named_parameters()):
            assert np.array_equal(v, p.grad) and not np.all(v == -11)
    """)


def test_grad_view_read_after_zero_grad_in_another_thread():
    run_child("""
        g = weight.grad
        before = g.copy()
        t = threading.Thread(target=opt.zero_grad)
        t.start(); t.join()
        fillers = [np.ones(g.shape, dtype=g.dtype) * 5 for _ in range(50)]
        junk = [cvgnn.Variable(f) for f in fillers]
        assert np.array_equal(g, before)     # the buffer is still the parameter's, unchanged
        assert all(np.all(j.value == 5) for j in junk)
    """)


def test_variable_grad_view_survives_its_own_zero_grad():
    run_child("""
        v = cvgnn.Variable(np.arange(6.0).reshape(2, 3), requires_grad=True)
        cvgnn.sum(v * v).backward()
        g = v.grad
        v.zero_grad()
        assert v.grad is None
        w = cvgnn.Variable(np.full((2, 3), 9.0))
        g[...] = 1.0
        assert np.all(w.value == 9.0)
        cvgnn.sum(v * v).backward()
        assert np.array_equal(g, 2 * np.arange(6.0).reshape(2, 3))
    """)


def test_two_threads_training_one_trainer():
    # One trainer from two threads: the second call comes while the first is inside train() (from
    # its first episode's callback, so the overlap is certain) and is refused at once; the first
    # trains to the end, exactly as a trainer used from one thread.
    run_child("""
        config = cvgnn.DaggerConfig(width=4, layers=2, episodes=20, steps=8, updates_per_episode=2,
                                    batch_size=2, seed=3)
        config.env = cvgnn.SwarmConfig(num_agents=10)
        trainer = cvgnn.DaggerTrainer(config)
        errors, results = [], []
        def second():
            try:
                results.append(trainer.train())
            except RuntimeError as e:
                errors.append(str(e))
        def callback(report):
            if report["episode"] == 1:
                t = threading.Thread(target=second)
                t.start(); t.join()
        results.append(trainer.train(callback=callback))
        assert results == [20] and len(errors) == 1, (results, errors)
        assert "DaggerTrainer.train" in errors[0] and "another thread" in errors[0], errors[0]
        assert trainer.episodes_done == 20
        straight = cvgnn.DaggerTrainer(config)
        straight.train()
        assert np.array_equal(trainer.flat_parameters(), straight.flat_parameters())
    """)


def test_two_threads_racing_on_one_trainer():
    # The race as users write it: whichever call loses is refused or finds the work done; the
    # process never crashes and the trainer ends exactly at the configured episode count.
    run_child("""
        config = cvgnn.DaggerConfig(width=4, layers=2, episodes=20, steps=8, updates_per_episode=2,
                                    batch_size=2, seed=3)
        config.env = cvgnn.SwarmConfig(num_agents=10)
        for trial in range(3):
            trainer = cvgnn.DaggerTrainer(config)
            outcomes = []
            start = threading.Barrier(2)
            def train():
                start.wait()
                try:
                    outcomes.append(trainer.train())
                except RuntimeError as e:
                    assert "another thread" in str(e)
                    outcomes.append("refused")
            threads = [threading.Thread(target=train) for _ in range(2)]
            for t in threads: t.start()
            for t in threads: t.join()
            assert sorted(map(str, outcomes)) in (["20", "20"], ["20", "refused"]), outcomes
            assert trainer.episodes_done == 20
    """)


def make_problem(seed=0):
    rng = np.random.default_rng(seed)
    positions = rng.uniform(0, 3, size=(16, 2))
    src, dst = cvgnn.radius_graph(positions, 1.2)
    graph = cvgnn.Graph.from_orientations(16, src, dst, rng.uniform(-np.pi, np.pi, size=16))
    x = (rng.standard_normal((16, 3)) + 1j * rng.standard_normal((16, 3))).astype(np.complex64)
    target = (0.1 * rng.standard_normal((16, 1))).astype(np.complex64)
    return graph, x, target


def test_trainer_refuses_training_from_its_own_callback():
    config = cvgnn.DaggerConfig(width=4, layers=2, episodes=2, steps=4, updates_per_episode=1,
                                batch_size=2, seed=1)
    config.env = cvgnn.SwarmConfig(num_agents=8)
    trainer = cvgnn.DaggerTrainer(config)
    seen = []

    def callback(report):
        seen.append(trainer.episodes_done)  # reading from the callback is allowed
        trainer.train()

    with pytest.raises(RuntimeError, match="inside DaggerTrainer.train"):
        trainer.train(callback=callback)
    assert seen == [1]


def test_optimizer_busy_in_another_thread_is_refused():
    import threading
    graph, x, target = make_problem()
    model = cvgnn.InvariantGNN(width=32, layers=4, seed=2)
    opt = cvgnn.Adam(model, lr=1e-3)
    started, errors = threading.Event(), []

    def long_training():
        started.set()
        model._train_step_loop(opt, x, graph, target, 400)

    t = threading.Thread(target=long_training)
    t.start()
    started.wait()
    while t.is_alive() and not errors:
        try:
            opt.step()
        except RuntimeError as e:
            errors.append(str(e))
    t.join()
    assert errors and "Optimizer.step" in errors[0] and "another thread" in errors[0]
    # Once the other call returned, the optimizer is free again.
    opt.zero_grad()
    model.train_step(opt, x, graph, target)


def test_train_step_with_another_models_optimizer_is_refused():
    graph, x, target = make_problem()
    model, other = cvgnn.InvariantGNN(width=4, layers=2, seed=1), cvgnn.InvariantGNN(width=4, layers=2, seed=2)
    with pytest.raises(ValueError, match="none of this model's parameters"):
        model.train_step(cvgnn.Adam(other, lr=1e-2), x, graph, target)
    # A subset of the model's parameters is a legitimate optimizer.
    first = model.parameters()[:1]
    before = [p.numpy() for p in model.parameters()]
    model.train_step(cvgnn.SGD(first, lr=1e-2), x, graph, target)
    after = [p.numpy() for p in model.parameters()]
    assert not np.array_equal(before[0], after[0])
    assert all(np.array_equal(b, a) for b, a in zip(before[1:], after[1:]))
