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
Each time is the median over rounds of the mean over `steps` steps, in microseconds.
"""
import argparse
import os
import platform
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


def timed(run, steps, rounds):
    run(2)  # warm-up (allocator caches, branch predictors)
    per_round = []
    for _ in range(rounds):
        start = time.perf_counter()
        run(steps)
        per_round.append((time.perf_counter() - start) / steps * 1e6)
    return statistics.median(per_round)


def bench_case(arch, batch, steps, rounds, torch):
    g, x_c, x_r, y_c, y_r = minibatch(batch)
    x, y = (x_c, y_c) if arch == "invariant" else (x_r, y_r)
    make = cvgnn.InvariantGNN if arch == "invariant" else cvgnn.BaselineGNN
    loss_fn = cvgnn.mean_squared_modulus if arch == "invariant" else cvgnn.mean_squared_norm
    rows = {}

    model = make(8, 2, seed=1)
    opt = cvgnn.Adam(model, lr=1e-3)
    rows["C++ loop"] = timed(lambda n: model._train_step_loop(opt, x, g, y, n), steps, rounds)

    def python_calls(n):
        for _ in range(n):
            model.train_step(opt, x, g, y)
    rows["train_step"] = timed(python_calls, steps, rounds)

    def composed(n):
        for _ in range(n):
            opt.zero_grad()
            loss = loss_fn(model.forward(cvgnn.Variable(x), g), cvgnn.Variable(y))
            loss.backward()
            opt.step()
    rows["composed"] = timed(composed, steps, rounds)

    if torch is not None:
        import cvgnn.torch as ct
        torch.set_num_threads(1)
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "m.json")
            make(8, 2, seed=1).save(path)
            module = ct.module_from_model_file(path)
        tg = ct.GraphTensors(g)
        tx, ty = torch.from_numpy(x), torch.from_numpy(y)
        topt = torch.optim.Adam(module.parameters(), lr=1e-3)

        def torch_steps(n, module=module, topt=topt):
            for _ in range(n):
                topt.zero_grad()
                out = module(tx, tg)
                loss = ((out - ty).abs() ** 2).mean() if arch == "invariant" else ((out - ty) ** 2).sum(1).mean()
                loss.backward()
                topt.step()
        rows["torch"] = timed(torch_steps, steps, rounds)
        if arch == "invariant":
            wrapped = ct.CvgnnModel(make(8, 2, seed=1))
            wopt = torch.optim.Adam(wrapped.parameters(), lr=1e-3)
            rows["torch + cvgnn"] = timed(lambda n: torch_steps(n, wrapped, wopt), steps, rounds)
    return g, rows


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
    print("machine: %s, %d cores, Python %s, %s" % (platform.processor() or platform.machine(), os.cpu_count(),
                                                    platform.python_version(), "torch " + torch.__version__ if torch else "no torch"))
    print("| model | batch (nodes, edges) | C++ loop | train_step | overhead per call | composed | torch | torch + cvgnn |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for arch in ["invariant", "baseline"]:
        for batch in [1, 20]:
            g, rows = bench_case(arch, batch, args.steps, args.rounds, torch)
            fmt = lambda k: ("%.0f us" % rows[k]) if k in rows else "-"  # noqa: E731
            print("| %s 2x8 | %d (%d, %d) | %s | %s | %+.1f us | %s | %s | %s |" % (
                arch, batch, g.num_nodes, g.num_edges, fmt("C++ loop"), fmt("train_step"),
                rows["train_step"] - rows["C++ loop"], fmt("composed"), fmt("torch"), fmt("torch + cvgnn")))


if __name__ == "__main__":
    main()
