#!/usr/bin/env python3
"""The swarm environment in NumPy, against cvgnn's (run by `make bench-compare`).

Usage: numpy_sim.py BUILD_DIR

One 200-step episode of 100 agents under the centralized nominal controller, each step doing what
cvgnn's benchmark does (communication graph at R, the three features per agent in its own frame,
the controller, the zero-order-hold step with frame noise), written the way a NumPy user would:
dense N x N arrays. It first checks that it computes the same trajectory as cvgnn (from the
initial state of `cvgnn rollout`, the final positions must agree), then times both:
cvgnn's figure is bench_sim's BM_Episode/expert/100 (which also includes a reset).
"""
import csv
import json
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

N, DT, R, D, UMAX, SIGMA, FLOOR = 100, 0.01, 1.0, 1.0, 100.0, 0.1, 0.01


def step(p, v, theta, rng):
    r = p[:, None] - p[None, :]                          # r_ij = p_i - p_j
    d = np.abs(r)
    np.fill_diagonal(d, np.inf)
    # Observation: edges j -> i for |r_ij| < R, features in agent i's frame.
    comm = d < R
    rot_i = np.exp(-1j * theta)
    T = rot_i[:, None] * r
    dT = np.maximum(np.abs(T), FLOOR)
    v_local = rot_i * v
    rot = np.exp(1j * (theta[None, :] - theta[:, None]))  # rot_ij
    f1 = np.where(comm, v_local[:, None] - rot * v_local[None, :], 0).sum(axis=1)
    f2 = np.where(comm, T / dT**4, 0).sum(axis=1)
    f3 = np.where(comm, T / dT**2, 0).sum(axis=1)
    # Centralized nominal controller, clipped by norm.
    near = d < D
    dd = np.maximum(d, FLOOR)
    rr = np.where(d < FLOOR, r / np.where(d > 0, d, 1) * FLOOR, r)
    grad_v = np.where(near, (-2 / dd**4 + 2 / dd**2) * rr, 0)
    u = -(N * v - v.sum()) - grad_v.sum(axis=1)
    norm = np.abs(u)
    u = np.where(norm > UMAX, u * (UMAX / np.maximum(norm, 1e-300)), u)
    p = p + v * DT + 0.5 * u * DT * DT
    v = v + u * DT
    theta = theta + rng.normal(0.0, SIGMA, N)
    return p, v, theta, (f1, f2, f3)


def episode(p, v, theta, steps=200, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        p, v, theta, _ = step(p, v, theta, rng)
    return p, v, theta


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    build = sys.argv[1]
    with tempfile.TemporaryDirectory() as tmp:
        traj = f"{tmp}/traj.csv"
        subprocess.run([f"{build}/cvgnn", "rollout", "--controller", "nominal", "--steps", "200", "--out", traj],
                       check=True, stdout=subprocess.DEVNULL)
        with open(traj) as f:
            rows = list(csv.DictReader(f))
    first = [r for r in rows if r["step"] == "0"]
    last = [r for r in rows if r["step"] == "200"]
    p0 = np.array([float(r["x"]) + 1j * float(r["y"]) for r in first])
    v0 = np.array([float(r["vx"]) + 1j * float(r["vy"]) for r in first])
    th0 = np.array([float(r["theta"]) for r in first])
    p_cvgnn = np.array([float(r["x"]) + 1j * float(r["y"]) for r in last])
    p_np, _, _ = episode(p0, v0, th0)
    err = float(np.abs(p_np - p_cvgnn).max())
    print(f"same trajectory: max |p_numpy - p_cvgnn| after 200 steps = {err:.2e}")
    if err > 1e-6:
        sys.exit("NumPy and cvgnn trajectories differ")

    samples = []
    for _ in range(10):
        t0 = time.perf_counter()
        episode(p0, v0, th0)
        samples.append((time.perf_counter() - t0) * 1e3)
    numpy_ms = statistics.median(samples)
    out = subprocess.run([f"{build}/benchmarks/bench_sim", "--benchmark_filter=BM_Episode/expert/100$",
                          "--benchmark_format=json", "--benchmark_min_time=0.5"],
                         check=True, capture_output=True, text=True).stdout
    bench = json.loads(out)["benchmarks"][0]
    cvgnn_ms = bench["cpu_time"] * {"ms": 1, "us": 1e-3, "ns": 1e-6}[bench["time_unit"]]
    print("| 200-step episode, N = 100, nominal controller | cvgnn | NumPy | ratio |")
    print("|---|---|---|---|")
    print(f"| observe + controller + step, every step | {cvgnn_ms:.2f} ms (incl. reset) | {numpy_ms:.2f} ms | "
          f"{numpy_ms / cvgnn_ms:.1f}x |")


if __name__ == "__main__":
    main()
