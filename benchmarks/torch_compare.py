#!/usr/bin/env python3
"""PyTorch's half of the side-by-side comparison (run by `make bench-compare`).

Usage: torch_compare.py DIR [--threads 1 2] [--budget SECONDS]

DIR holds the cases written by build/benchmarks/bench_compare: for each, the graph, features,
targets and cvgnn model weights, cvgnn's output, loss and weight gradients, and cvgnn's times.
This script builds the same two models in PyTorch (CPU, float32 / complex64), loads the same
weights, checks that output, loss and every weight gradient agree with cvgnn's (the two really do
the same work), then times forward and one training step (forward + loss + backward + Adam) with
torch.set_num_threads(T), and prints one table row per case with both times and the ratio.
"""
import argparse
import glob
import json
import os
import statistics
import sys
import time

import torch


def complex_tensor(flat, shape):
    t = torch.tensor(flat, dtype=torch.float32).reshape(*shape, 2)
    return torch.view_as_complex(t.contiguous())


class Graph:
    def __init__(self, g, n):
        self.n = n
        self.src = torch.tensor(g["src"], dtype=torch.int64)
        self.dst = torch.tensor(g["dst"], dtype=torch.int64)
        self.rot = torch.complex(torch.tensor(g["rot_re"], dtype=torch.float32),
                                 torch.tensor(g["rot_im"], dtype=torch.float32))
        self.phi = torch.tensor(g["phi"], dtype=torch.float32)
        count = torch.bincount(self.dst, minlength=n).clamp(min=1).to(torch.float32)
        self.inv_count = (1.0 / count)[:, None]

    def mean(self, messages, channels, dtype):
        out = torch.zeros(self.n, channels, dtype=dtype)
        return out.index_add_(0, self.dst, messages) * self.inv_count


class ComplexSAGEConv(torch.nn.Module):
    """y_i = W [x_i ; mean_{j->i} rot_ij x_j], complex W [2 in, out], no bias."""

    def __init__(self, weight):
        super().__init__()
        self.weight = torch.nn.Parameter(weight)

    def forward(self, x, g):
        a = g.mean(g.rot[:, None] * x[g.src], x.shape[1], x.dtype)
        return torch.cat([x, a], dim=1) @ self.weight


class PhaseAmplitudeTanh(torch.nn.Module):
    """sigma(c) = exp(i theta) tanh(|c| + b) c / |c|, sigma(0) = 0."""

    def __init__(self, bias, phase):
        super().__init__()
        self.bias = torch.nn.Parameter(bias)
        self.phase = torch.nn.Parameter(phase)

    def forward(self, c):
        u = torch.polar(torch.ones_like(self.phase), self.phase)
        return u * torch.tanh(c.abs() + self.bias) * torch.sgn(c)


class InvariantGNN(torch.nn.Module):
    def __init__(self, params):
        super().__init__()
        convs, acts = [], []
        k = 0
        while k < len(params):
            convs.append(ComplexSAGEConv(params[k]))
            k += 1
            if k < len(params):
                acts.append(PhaseAmplitudeTanh(params[k], params[k + 1]))
                k += 2
        self.convs = torch.nn.ModuleList(convs)
        self.activations = torch.nn.ModuleList(acts)
        # cvgnn's parameter order (convs.0.weight, activations.0.bias, activations.0.phase, ...)
        self.ordered = []
        for i, conv in enumerate(self.convs):
            self.ordered.append(conv.weight)
            if i < len(self.activations):
                self.ordered += [self.activations[i].bias, self.activations[i].phase]

    def forward(self, x, g):
        for i, conv in enumerate(self.convs):
            x = conv(x, g)
            if i < len(self.activations):
                x = self.activations[i](x)
        return x


class SAGEConv(torch.nn.Module):
    """y_i = W [x_i ; mean_{j->i} x_j ; mean_{j->i} phi_ij] + b."""

    def __init__(self, weight, bias):
        super().__init__()
        self.weight = torch.nn.Parameter(weight)
        self.bias = torch.nn.Parameter(bias)

    def forward(self, x, g, angle_mean):
        a = g.mean(x[g.src], x.shape[1], x.dtype)
        return torch.cat([x, a, angle_mean], dim=1) @ self.weight + self.bias


class BaselineGNN(torch.nn.Module):
    def __init__(self, params):
        super().__init__()
        self.convs = torch.nn.ModuleList(SAGEConv(params[k], params[k + 1]) for k in range(0, len(params), 2))
        self.ordered = [p for conv in self.convs for p in (conv.weight, conv.bias)]

    def forward(self, x, g):
        angle_mean = g.mean(g.phi[:, None], 1, x.dtype)
        for i, conv in enumerate(self.convs):
            x = conv(x, g, angle_mean)
            if i + 1 < len(self.convs):
                x = torch.tanh(x)
        return x


def load_params(model_json):
    params, names = [], []
    for p in model_json["parameters"]:
        if p["dtype"].startswith("complex"):
            params.append(complex_tensor(p["data"], p["shape"]))
        else:
            params.append(torch.tensor(p["data"], dtype=torch.float32).reshape(p["shape"]))
        names.append(p["name"])
    return params, names


# The machine's measured rates (docs/benchmarks.md): complex<float> GEMM in bench_core and
# a NumPy copy of 512 MB. Override with --gflops / --bandwidth.
PEAK_FLOPS = 84e9
PEAK_BYTES = 30e9


def floor_us(spec, nodes, edges):
    """Lower bound of one forward pass: max(flops / GEMM rate, bytes / copy bandwidth).

    Counts, per layer with c_in -> c_out channels: the aggregation (a multiply-add per edge and
    channel, reading one neighbour row per edge), the concatenation, the GEMM and the activation.
    A training step does about three times the forward's work (backward = two products per GEMM).
    """
    complex_model = spec["arch"] == "invariant"
    scalar = 8 if complex_model else 4          # bytes per element (complex64 or float32)
    mac = 8 if complex_model else 2              # flops per multiply-add
    widths = [spec["in"]] + [spec["width"]] * (spec["layers"] - 1) + [spec["out"]]
    flops = bytes_ = 0.0
    for l in range(spec["layers"]):
        c_in, c_out = widths[l], widths[l + 1]
        k = 2 * c_in + (0 if complex_model else 1)
        flops += edges * c_in * mac + nodes * k * c_out * mac
        bytes_ += edges * (c_in * scalar + 16) + nodes * (c_in + 2 * k + c_out) * scalar
        if l + 1 < spec["layers"]:
            flops += nodes * c_out * 30
            bytes_ += 2 * nodes * c_out * scalar
    return max(flops / PEAK_FLOPS, bytes_ / PEAK_BYTES) * 1e6


def rel_err(a, b):
    a, b = torch.as_tensor(a).flatten(), torch.as_tensor(b).flatten()
    return float((a - b).abs().max() / max(float(b.abs().max()), 1e-30))


def median_us(f, budget):
    f()
    samples, start = [], time.perf_counter()
    while len(samples) < 5 or (time.perf_counter() - start < budget and len(samples) < 10000):
        t0 = time.perf_counter()
        f()
        samples.append((time.perf_counter() - t0) * 1e6)
    return statistics.median(samples)


def run_case(case, threads, budget):
    arch = case["spec"]["arch"]
    n = case["nodes"]
    g = Graph(case["graph"], n)
    params, names = load_params(case["model"])
    if arch == "invariant":
        model = InvariantGNN(params)
        x = complex_tensor(case["x"], (n, 3))
        target = complex_tensor(case["target"], (n, 1))

        def loss_fn(y):
            return (y - target).abs().square().mean()
    else:
        model = BaselineGNN(params)
        x = torch.tensor(case["x"], dtype=torch.float32).reshape(n, 6)
        target = torch.tensor(case["target"], dtype=torch.float32).reshape(n, 2)

        def loss_fn(y):
            return (y - target).square().sum(dim=1).mean()

    # The same computation? Output, loss and every weight gradient against cvgnn's.
    y = model(x, g)
    loss = loss_fn(y)
    loss.backward()
    ref = case["reference"]
    out = torch.view_as_real(y.detach()).flatten() if y.is_complex() else y.detach().flatten()
    errors = {"output": rel_err(out, torch.tensor(ref["output"])),
              "loss": abs(float(loss) - ref["loss"]) / max(abs(ref["loss"]), 1e-30)}
    worst_grad = 0.0
    for name, p in zip(names, model.ordered):
        grad = torch.view_as_real(p.grad).flatten() if p.grad.is_complex() else p.grad.flatten()
        worst_grad = max(worst_grad, rel_err(grad, torch.tensor(ref["grads"][name])))
    errors["grads"] = worst_grad

    timings = {}
    for t in threads:
        torch.set_num_threads(t)
        with torch.no_grad():
            fwd = median_us(lambda: model(x, g), budget)
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)

        def step():
            opt.zero_grad()
            loss_fn(model(x, g)).backward()
            opt.step()

        timings[t] = (fwd, median_us(step, budget))
    return errors, timings


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--budget", type=float, default=0.5, help="seconds of timing per measurement")
    ap.add_argument("--gflops", type=float, default=PEAK_FLOPS / 1e9, help="measured GEMM rate")
    ap.add_argument("--bandwidth", type=float, default=PEAK_BYTES / 1e9, help="measured GB/s")
    args = ap.parse_args()
    globals()["PEAK_FLOPS"], globals()["PEAK_BYTES"] = args.gflops * 1e9, args.bandwidth * 1e9
    files = sorted(glob.glob(os.path.join(args.dir, "*.json")))
    if not files:
        sys.exit(f"no cases in {args.dir}: run build/benchmarks/bench_compare {args.dir} first")
    print(f"PyTorch {torch.__version__}, CPU; cvgnn single-threaded; times are medians in microseconds")
    header = "| case | nodes | edges | check (output / grads rel. err) | cvgnn fwd | "
    header += " | ".join(f"torch fwd T={t} | ratio" for t in args.threads)
    header += " | cvgnn step | " + " | ".join(f"torch step T={t} | ratio" for t in args.threads)
    header += " | floor fwd / step | cvgnn / floor |"
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    failed = False
    results = []
    for path in files:
        with open(path) as f:
            case = json.load(f)
        errors, timings = run_case(case, args.threads, args.budget)
        ok = errors["output"] < 1e-4 and errors["grads"] < 1e-3 and errors["loss"] < 1e-4
        failed |= not ok
        row = f"| {case['name']} | {case['nodes']} | {case['edges']} | "
        row += f"{errors['output']:.1e} / {errors['grads']:.1e}{'' if ok else ' MISMATCH'} | {case['cvgnn_forward_us']:.1f} | "
        row += " | ".join(f"{timings[t][0]:.1f} | {timings[t][0] / case['cvgnn_forward_us']:.1f}x" for t in args.threads)
        row += f" | {case['cvgnn_train_step_us']:.1f} | "
        row += " | ".join(f"{timings[t][1]:.1f} | {timings[t][1] / case['cvgnn_train_step_us']:.1f}x" for t in args.threads)
        floor = floor_us(case["spec"], case["nodes"], case["edges"])
        row += f" | {floor:.1f} / {3 * floor:.1f} | {case['cvgnn_forward_us'] / floor:.1f}x / "
        row += f"{case['cvgnn_train_step_us'] / (3 * floor):.1f}x"
        print(row + " |", flush=True)
        results.append({"case": case["name"], "errors": errors, "torch": timings,
                        "cvgnn": [case["cvgnn_forward_us"], case["cvgnn_train_step_us"]]})
    with open(os.path.join(args.dir, "comparison.json.out"), "w") as f:
        json.dump(results, f, indent=1)
    if failed:
        sys.exit("some cases do not compute the same function in both (MISMATCH above)")


if __name__ == "__main__":
    main()
