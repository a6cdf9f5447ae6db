#!/usr/bin/env python3
"""A layer written in Python on cvgnn.MessagePassing against the same layer shipped in C++: one
training step each (zero_grad, forward, loss, backward, Adam step, written out in Python for both)
on a batch of swarm graphs, float32, same parameters, same thread count.

Usage: PYTHONPATH=build/python /usr/bin/python3 benchmarks/python_layer_step.py [--graphs 32]
       [--rounds 15] [--steps 20] [--threads 1]

Layers: docs/examples/python_layers.py (PythonGCN, PythonGAT) against ComplexGCNConv and
ComplexGATConv (4 heads of 2 channels), 3 order-1 input channels. Each time is the median over
rounds of the mean over `steps` steps, in microseconds; the runs alternate round by round in a
shuffled order, so both see the same machine conditions. The ratio is Python / C++. The output is
a markdown table, the form benchmarks/render_benchmarks_page.py --import python_layers=FILE reads.
"""
import argparse
import os
import random
import statistics
import sys
import time

import numpy as np

import cvgnn

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "docs", "examples"))
import python_layers  # noqa: E402


def swarm_batch(graphs, agents=100, seed=0):
    config = cvgnn.SwarmConfig(num_agents=agents)
    swarm = cvgnn.Swarm(config)
    parts, xs = [], []
    for k in range(graphs):
        swarm.reset(seed + k)
        obs = cvgnn.observe(swarm, config)
        parts.append(obs.graph())
        xs.append(obs.features.astype(np.complex64))
    batch = cvgnn.GraphBatch(parts)
    return batch.graph, batch.collate_nodes(xs)


def step_runner(layer, x, graph, target):
    opt = cvgnn.Adam(layer.parameters(), lr=1e-3)
    xv, tv = cvgnn.Variable(x), cvgnn.Variable(target)

    def run(steps):
        for _ in range(steps):
            opt.zero_grad()
            loss = cvgnn.mean_squared_modulus(layer.forward(xv, graph), tv)
            loss.backward()
            opt.step()
    return run


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--graphs", type=int, default=32)
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    cvgnn.set_num_threads(args.threads)
    graph, x = swarm_batch(args.graphs)
    rng = np.random.default_rng(0)

    shipped_gcn = cvgnn.ComplexGCNConv("3x1", "8x1", seed=1)
    python_gcn = python_layers.PythonGCN("3x1", "8x1", seed=1)
    python_gcn.linear.weight.value[...] = shipped_gcn.linear.weight.value
    shipped_gat = cvgnn.ComplexGATConv("3x1", "2x1", seed=2, heads=4)
    python_gat = python_layers.PythonGAT("3x1", "2x1", 4, seed=2)
    python_gat.load_shipped(shipped_gat)
    target = (rng.standard_normal((graph.num_nodes, 8)) + 1j * rng.standard_normal((graph.num_nodes, 8))).astype(np.complex64)
    for a, b in [(python_gcn, shipped_gcn), (python_gat, shipped_gat)]:
        ya, yb = a(x, graph), b(x, graph)
        assert np.abs(ya - yb).max() <= 1e-5 * np.abs(yb).max()  # the same layer, to rounding

    runs = {
        "GCN python": step_runner(python_gcn, x, graph, target),
        "GCN C++": step_runner(shipped_gcn, x, graph, target),
        "GAT python": step_runner(python_gat, x, graph, target),
        "GAT C++": step_runner(shipped_gat, x, graph, target),
    }
    for run in runs.values():
        run(3)
    times = {name: [] for name in runs}
    order = list(runs)
    for _ in range(args.rounds):
        random.Random(len(times[order[0]])).shuffle(order)
        for name in order:
            start = time.perf_counter()
            runs[name](args.steps)
            times[name].append((time.perf_counter() - start) / args.steps * 1e6)
    median = {name: statistics.median(t) for name, t in times.items()}
    print("training step, %d graphs (%d nodes, %d edges), float32, %d thread(s), median of %d "
          "rounds of %d steps" % (args.graphs, graph.num_nodes, graph.num_edges, args.threads,
                                  args.rounds, args.steps))
    print()
    print("| layer | written in Python | shipped (C++) | ratio |")
    print("| --- | ---: | ---: | ---: |")
    for layer in ["GCN", "GAT"]:
        python_us, cpp_us = median[layer + " python"], median[layer + " C++"]
        print("| %s | %.1f us | %.1f us | %.2fx |" % (layer, python_us, cpp_us, python_us / cpp_us))


if __name__ == "__main__":
    main()
