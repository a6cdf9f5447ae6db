#!/usr/bin/env python3
"""A training step of the paper's models called from Python, against the same step run in a C++
loop (the per-call overhead of the bindings) and against PyTorch (CPU).

Usage: PYTHONPATH=build/python /usr/bin/python3 benchmarks/python_overhead.py [--rounds R] [--steps S]

Every case is one DAgger minibatch: `batch` swarm states of 100 agents collated into one disjoint
graph, a 2 x 8 model, Adam. Rows:
  C++ loop         model._train_step_loop: the step repeated inside C++ (no Python per step)
  train_step       model.train_step(...) called once per step from Python
  composed         the step written in Python on cvgnn Variables (zero_grad, forward, loss,
                   backward, optimizer step: five calls into the extension)
  torch            the same model in plain PyTorch (cvgnn.torch.module_from_model_file) with
                   torch.optim.Adam, torch.set_num_threads(1)
  torch + cvgnn    PyTorch driving cvgnn's forward and backward (cvgnn.torch.CvgnnModel)
Each time is the median over rounds of the mean over `steps` steps, in microseconds; the runs
alternate round by round, in a shuffled order. "overhead per call" is the median over rounds of train_step - C++ loop.
"""
import argparse
import os
import platform
import random
import statistics
import tempfile
import time

import numpy as np

import cvgnn


def minibatch(batch, agents=100, seed=0):
    config = cvgnn.SwarmConfig(num_agents=agents)
    swarm = cvgnn.Swarm(config)
    expert = cvgnn.NominalController(config)
    graphs, xs, xr, ys = [], [], [], []
    for k in range(batch):
        swarm.reset(seed + k)
        obs = cvgnn.observe(swarm, config)
        graphs.append(obs.graph())
        xs.append(obs.features.astype(np.complex64))
        xr.append(obs.features_real.astype(np.float32))
        ys.append((expert(swarm)["local"] / 10.0).astype(np.complex64)[:, None])
    b = cvgnn.GraphBatch(graphs)
    y = b.collate_nodes(ys)
    y_real = np.ascontiguousarray(np.concatenate([y.real, y.imag], axis=1).astype(np.float32))
    return b.graph, b.collate_nodes(xs), b.collate_nodes(xr), y, y_real


def timed(runs, steps, rounds):
    """Median microseconds per step of each run; the runs alternate round by round, so that all of
    them see the same machine conditions (a shared machine drifts between minutes). Also returns
    the per-round times."""
    for run in runs.values():
        run(2)  # warm-up (allocator caches, branch predictors)
    times = {name: [] for name in runs}
    order = list(runs)
    shuffle = random.Random(0).shuffle
    for _ in range(rounds):
        shuffle(order)  # no run always follows the same one (caches, clock boosts)
        for name in order:
            run = runs[name]
            start = time.perf_counter()
            run(steps)
            times[name].append((time.perf_counter() - start) / steps * 1e6)
    return {name: statistics.median(t) for name, t in times.items()}, times


def bench_case(arch, batch, steps, rounds, torch):
    g, x_c, x_r, y_c, y_r = minibatch(batch)
    x, y = (x_c, y_c) if arch == "invariant" else (x_r, y_r)
    make = cvgnn.InvariantGNN if arch == "invariant" else cvgnn.BaselineGNN
    loss_fn = cvgnn.mean_squared_modulus if arch == "invariant" else cvgnn.mean_squared_norm
    runs = {}

    model = make(8, 2, seed=1)
    opt = cvgnn.Adam(model, lr=1e-3)
    runs["C++ loop"] = lambda n: model._train_step_loop(opt, x, g, y, n)

    def python_calls(n):
        for _ in range(n):
            model.train_step(opt, x, g, y)
    runs["train_step"] = python_calls

    def composed(n):
        for _ in range(n):
            opt.zero_grad()
            loss = loss_fn(model.forward(cvgnn.Variable(x), g), cvgnn.Variable(y))
            loss.backward()
            opt.step()
    runs["composed"] = composed

    if torch is not None:
        import cvgnn.torch as ct
        torch.set_num_threads(1)
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "m.json")
            make(8, 2, seed=1).save(path)
            module = ct.module_from_model_file(path)
        tg = ct.GraphTensors(g)
        tx, ty = torch.from_numpy(x), torch.from_numpy(y)

        def torch_steps(module, graph):
            topt = torch.optim.Adam(module.parameters(), lr=1e-3)

            def run(n):
                for _ in range(n):
                    topt.zero_grad()
                    out = module(tx, graph)
                    if arch == "invariant":
                        loss = ((out - ty).abs() ** 2).mean()
                    else:
                        loss = ((out - ty) ** 2).sum(1).mean()
                    loss.backward()
                    topt.step()
            return run
        runs["torch"] = torch_steps(module, tg)
        if arch == "invariant":
            runs["torch + cvgnn"] = torch_steps(ct.CvgnnModel(make(8, 2, seed=1)), tg)
    medians, times = timed(runs, steps, rounds)
    overhead = statistics.median(a - b for a, b in zip(times["train_step"], times["C++ loop"]))
    return g, medians, overhead


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--steps", type=int, default=20)
    args = parser.parse_args()
    try:
        import torch
    except ImportError:
        torch = None
        print("(PyTorch not importable: its rows are skipped)")
    cpu = platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    print("machine: %s, %d cores, Python %s, %s" % (cpu, os.cpu_count(),
                                                    platform.python_version(), "torch " + torch.__version__ if torch else "no torch"))
    print("| model | batch (nodes, edges) | C++ loop | train_step | overhead per call | composed | torch | torch + cvgnn |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for arch in ["invariant", "baseline"]:
        for batch in [1, 20]:
            g, rows, overhead = bench_case(arch, batch, args.steps, args.rounds, torch)
            fmt = lambda k: ("%.0f us" % rows[k]) if k in rows else "-"  # noqa: E731
            print("| %s 2x8 | %d (%d, %d) | %s | %s | %+.1f us | %s | %s | %s |" % (
                arch, batch, g.num_nodes, g.num_edges, fmt("C++ loop"), fmt("train_step"),
                overhead, fmt("composed"), fmt("torch"), fmt("torch + cvgnn")))


if __name__ == "__main__":
    main()
