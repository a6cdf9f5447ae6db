#!/usr/bin/env python3
"""Figures for a cvgnn experiment directory (written by `cvgnn sweep` or `cvgnn demo`).

Usage: plots.py DIR. Reads DIR/results.json and the per-controller variance.csv files under
DIR/eval, DIR/extended and DIR/radius08, and the trajectories in DIR/rollouts; writes PNGs to
DIR/figures:
  variance.png            velocity variance over time (log scale, mean +- std over the test
                          episodes): nominal vs every invariant model, and vs every baseline model
  extended.png            the 5 s run of the best model of each architecture
  radius08.png            the same at communication radius 0.8 (radius only), and
  radius08_tied.png       with the reset's degree check and D tied to the radius; each test
                          figure also draws the final variance of the (L+1)-hop oracle of the
                          best invariant model and the component floor (dashed lines)
  learning.png            validation score against DAgger episodes (the training records'
                          curves, in results.json "learning"), median over seeds per
                          configuration, with the nominal's score; when any model has a curve
  snapshots_extended.png  swarm at the end of a 5 s rollout: positions, velocity arrows and each
                          agent's body-frame axes, for nominal, invariant and baseline
  snapshots_radius08.png  the same at radius 0.8
With several training seeds per configuration (`cvgnn sweep --seeds S`, S > 1), also:
  seeds.png               per configuration: final variance and cost relative to the nominal,
                          the median over seeds (marker), min-max (bar) and every seed (dots)
  seed_bands.png          velocity variance over time per configuration: the median over seeds
                          of the per-seed mean curve, shaded between the seeds' min and max
variance.png then shows the seed-0 models (the single-seed names) and the best model.

A task's grid (`cvgnn sweep --task T`, results.json with "task"; docs/tasks.md) gets instead:
  task_error.png          the task's error over time per configuration: the median over seeds of
                          each seed's mean over the test episodes, shaded between the seeds' min
                          and max, with the expert's (not for a prediction task); one panel per
                          model size
  task_snapshots.png      the last state of the first test episode (DIR/rollouts/*.csv) of the
                          expert and of the best model of each architecture: positions, velocity
                          arrows and body-frame axes
"""
import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COLORS = {"nominal": "black", "invariant": "tab:blue", "baseline": "tab:red"}


def read_variance(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["time"]) for r in rows])
    mean = np.array([float(r["variance_mean"]) for r in rows])
    std = np.array([float(r["variance_std"]) for r in rows])
    return t, mean, std


def band(ax, t, mean, std, color, label, alpha=0.2, lw=2.0):
    ax.plot(t, mean, color=color, lw=lw, label=label)
    # On a log axis mean - std can reach 0: the band stops at mean / 10 (said in the docs).
    lo = np.maximum(mean - std, mean * 0.1)
    ax.fill_between(t, lo, mean + std, color=color, alpha=alpha, lw=0)


def variance_figure(root, results, out):
    archs = [a for a in ("invariant", "baseline") if any(m["arch"] == a for m in results["models"])]
    fig, axes = plt.subplots(1, len(archs), figsize=(6.5 * len(archs), 4.5), sharey=True, squeeze=False)
    t, m, s = read_variance(os.path.join(root, "eval", "nominal", "variance.csv"))
    cmap = plt.get_cmap("viridis")
    for ax, arch in zip(axes[0], archs):
        band(ax, t, m, s, COLORS["nominal"], "nominal")
        # One curve per configuration (its seed-0 model), plus the best model of any seed.
        models = [x for x in results["models"] if x["arch"] == arch and
                  (x.get("seed_index", 0) == 0 or results.get("best", {}).get(arch) == x["name"])]
        for k, model in enumerate(models):
            tm, mm, sm = read_variance(os.path.join(root, "eval", model["name"], "variance.csv"))
            color = cmap(k / max(1, len(models) - 1)) if len(models) > 1 else COLORS[arch]
            best = results.get("best", {}).get(arch) == model["name"]
            label = f"{model['layers']}x{model['width']}" + (" (best)" if best else "")
            if best or len(models) == 1:
                band(ax, tm, mm, sm, color, label, alpha=0.15, lw=1.8)
            else:
                ax.plot(tm, mm, color=color, lw=1.0, label=label)
        ax.set_yscale("log")
        ax.set_xlabel("time [s]")
        ax.set_title(f"{arch} GNN vs nominal controller")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, ncol=2)
    axes[0][0].set_ylabel("velocity variance (mean ± std)")
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)


def test_figure(root, results, test, title, out):
    if test not in results:
        return
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for key in ("nominal", "invariant", "baseline"):
        path = os.path.join(root, test, key, "variance.csv")
        if not os.path.exists(path):
            continue
        t, m, s = read_variance(path)
        label = key if key == "nominal" else f"{key} ({results[test][key]['name']})"
        band(ax, t, m, s, COLORS[key], label)
    bounds = results[test].get("bounds")
    best = results[test].get("invariant")
    if bounds and best and "oracle" in best:
        oracle = next((o for o in bounds["oracles"] if o["name"] == best["oracle"]), None)
        if oracle:
            ax.axhline(oracle["final_variance_mean"], color="tab:green", lw=1, ls="--",
                       label=f"{oracle['name']} final variance")
        if bounds["component_floor"]["mean"] > 0:
            ax.axhline(bounds["component_floor"]["mean"], color="gray", lw=1, ls=":",
                       label="component floor (reset)")
    ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("velocity variance (mean ± std)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)


def learning_figure(results, out):
    learning = results.get("learning", {})
    curves = learning.get("curves", {})
    if not any(curves.values()):
        return
    by_config = {}
    for m in results["models"]:
        curve = curves.get(m["name"], [])
        if curve:
            by_config.setdefault((m["arch"], m["layers"], m["width"]), []).append(curve)
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), sharey=True)
    for ax, arch in zip(axes, ("invariant", "baseline")):
        configs = sorted(k for k in by_config if k[0] == arch)
        cmap = plt.get_cmap("viridis", max(len(configs), 1))
        for k, key in enumerate(configs):
            runs = by_config[key]
            length = min(len(c) for c in runs)
            episodes = [p["episode"] for p in runs[0][:length]]
            scores = np.array([[p["score"] for p in c[:length]] for c in runs], dtype=float)
            ax.plot(episodes, np.median(scores, axis=0), color=cmap(k), lw=1.5,
                    label=f"{key[1]} x {key[2]}")
        ax.axhline(learning["nominal_validation_score"], color="black", lw=1, ls="--", label="nominal")
        if learning.get("selection_metric") != "late-log-variance":
            ax.set_yscale("log")
        ax.set_xlabel("DAgger episodes (x steps per episode: expert-labelled transitions)")
        ax.set_title(f"{arch}: validation {learning.get('selection_metric')}, median over seeds")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)


def seeds_figure(results, out):
    configs = results["configurations"]
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
    names = [c["name"] for c in configs]
    x = np.arange(len(configs))
    for ax, key, title in ((axes[0], "final_variance_ratio", "final variance / nominal"),
                           (axes[1], "cost_ratio", "episode cost / nominal")):
        for k, c in enumerate(configs):
            color = COLORS.get(c["arch"], "gray")
            spread = c[key]
            ax.errorbar([k], [spread["median"]],
                        yerr=[[spread["median"] - spread["min"]], [spread["max"] - spread["median"]]],
                        fmt="o", color=color, capsize=4, ms=6)
            seeds = [m[key] for m in results["models"] if m.get("configuration") == c["name"]]
            ax.scatter([k] * len(seeds), seeds, s=10, color=color, alpha=0.5, zorder=3)
        ax.axhline(1.0, color="black", lw=1, ls="--")
        ax.set_yscale("log")
        ax.set_xticks(x)
        ax.set_xticklabels([n.replace("invariant_", "inv ").replace("baseline_", "base ") for n in names],
                           rotation=60, ha="right", fontsize=8)
        ax.set_title(f"{title}: median, min-max over {results['seeds_per_configuration']} seeds")
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)


def seed_bands_figure(root, results, out):
    configs = results["configurations"]
    archs = [a for a in ("invariant", "baseline") if any(c["arch"] == a for c in configs)]
    fig, axes = plt.subplots(1, len(archs), figsize=(6.5 * len(archs), 4.5), sharey=True, squeeze=False)
    t, m, _ = read_variance(os.path.join(root, "eval", "nominal", "variance.csv"))
    cmap = plt.get_cmap("viridis")
    for ax, arch in zip(axes[0], archs):
        ax.plot(t, m, color="black", lw=2, label="nominal")
        mine = [c for c in configs if c["arch"] == arch]
        for k, c in enumerate(mine):
            curves = [read_variance(os.path.join(root, "eval", mm["name"], "variance.csv"))[1]
                      for mm in results["models"] if mm.get("configuration") == c["name"]]
            curves = np.array(curves)
            color = cmap(k / max(1, len(mine) - 1)) if len(mine) > 1 else COLORS[arch]
            ax.plot(t, np.median(curves, axis=0), color=color, lw=1.4, label=f"{c['layers']}x{c['width']}")
            ax.fill_between(t, curves.min(axis=0), curves.max(axis=0), color=color, alpha=0.15, lw=0)
        ax.set_yscale("log")
        ax.set_xlabel("time [s]")
        ax.set_title(f"{arch}: median over seeds, band min-max")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, ncol=2)
    axes[0][0].set_ylabel("velocity variance (mean over test episodes)")
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)


def read_final_state(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    last = max(int(r["step"]) for r in rows)
    rows = [r for r in rows if int(r["step"]) == last]
    cols = {k: np.array([float(r[k]) for r in rows]) for k in ("x", "y", "vx", "vy", "theta")}
    return cols, float(rows[0]["time"])


def snapshot_figure(root, test, title, out):
    panels = [k for k in ("nominal", "invariant", "baseline")
              if os.path.exists(os.path.join(root, "rollouts", f"{test}_{k}.csv"))]
    if not panels:
        return
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 5.5), squeeze=False)
    for ax, key in zip(axes[0], panels):
        s, time = read_final_state(os.path.join(root, "rollouts", f"{test}_{key}.csv"))
        x, y = s["x"] - s["x"].mean(), s["y"] - s["y"].mean()  # centred on the swarm
        axis = 0.25
        c, sn = np.cos(s["theta"]), np.sin(s["theta"])
        ax.quiver(x, y, axis * c, axis * sn, color="red", alpha=0.35, angles="xy", scale_units="xy", scale=1,
                  width=0.003)
        ax.quiver(x, y, -axis * sn, axis * c, color="green", alpha=0.35, angles="xy", scale_units="xy", scale=1,
                  width=0.003)
        ax.quiver(x, y, s["vx"], s["vy"], color="magenta", angles="xy", scale_units="xy", scale=4, width=0.004)
        ax.scatter(x, y, s=10, color="black", zorder=3)
        ax.set_aspect("equal")
        ax.set_title(f"{key}, t = {time:.2f} s")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("x - mean(x)")
    axes[0][0].set_ylabel("y - mean(y)")
    fig.suptitle(title + " (magenta: velocity / 4; red, green: body x, y axes)")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


TASK_COLORS = {"invariant": "tab:blue", "baseline": "tab:red", "tensor_product_raw": "tab:green"}


def task_error_figure(results, out):
    configs = list(results["configurations"])
    sizes = sorted({c.rsplit("_", 1)[1] for c in configs}, key=lambda s: int(s.split("x")[0]))
    fig, axes = plt.subplots(1, len(sizes), figsize=(6.5 * len(sizes), 4.5), sharey=True, squeeze=False)
    dt_steps = len(results["expert"]["error_mean_per_step"])
    for ax, size in zip(axes[0], sizes):
        if not results.get("supervised"):
            e = np.array(results["expert"]["error_mean_per_step"])
            ax.plot(np.arange(1, len(e) + 1), e, color="black", lw=2, label="expert")
        for config in configs:
            if not config.endswith("_" + size):
                continue
            kind = config[: -len(size) - 1]
            curves = np.array([m["error_mean_per_step"] for name, m in results["models"].items()
                               if name == config or name.startswith(config + "_s")])
            steps = np.arange(1, curves.shape[1] + 1)
            color = TASK_COLORS.get(kind, None)
            ax.plot(steps, np.median(curves, axis=0), color=color, lw=2, label=kind)
            ax.fill_between(steps, curves.min(axis=0), curves.max(axis=0), color=color, alpha=0.2, lw=0)
        ax.set_yscale("log")
        ax.set_xlabel("step")
        ax.set_title(f"{results['task']}, L x W = {size}")
        ax.grid(True, alpha=0.3)
        ax.legend()
    axes[0][0].set_ylabel(results["error"] + " (median over seeds; min-max shaded)")
    del dt_steps
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)


def task_snapshot_figure(root, results, out):
    names = ["expert"] + sorted(results.get("best", {}))
    names = [n for n in names if os.path.exists(os.path.join(root, "rollouts", n + ".csv"))]
    if not names:
        return
    fig, axes = plt.subplots(1, len(names), figsize=(5 * len(names), 5), squeeze=False)
    for ax, name in zip(axes[0], names):
        s, time = read_final_state(os.path.join(root, "rollouts", name + ".csv"))
        x, y = s["x"] - s["x"].mean(), s["y"] - s["y"].mean()
        span = max(np.ptp(x), np.ptp(y), 1e-9)
        axis = 0.04 * span
        c, sn = np.cos(s["theta"]), np.sin(s["theta"])
        ax.quiver(x, y, axis * c, axis * sn, color="red", alpha=0.4, angles="xy", scale_units="xy", scale=1,
                  width=0.004)
        ax.quiver(x, y, -axis * sn, axis * c, color="green", alpha=0.4, angles="xy", scale_units="xy", scale=1,
                  width=0.004)
        ax.quiver(x, y, s["vx"], s["vy"], color="magenta", angles="xy", scale_units="xy", width=0.004)
        ax.scatter(x, y, s=12, color="black", zorder=3)
        ax.set_aspect("equal")
        label = results.get("best", {}).get(name, name)
        ax.set_title(f"{label}, t = {time:.2f} s")
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{results['task']}: the last state of the first test episode "
                 "(magenta: velocity; red, green: body x, y axes)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    root = sys.argv[1]
    with open(os.path.join(root, "results.json")) as f:
        results = json.load(f)
    figures = os.path.join(root, "figures")
    os.makedirs(figures, exist_ok=True)
    if "task" in results:
        task_error_figure(results, os.path.join(figures, "task_error.png"))
        task_snapshot_figure(root, results, os.path.join(figures, "task_snapshots.png"))
        print("figures written to", figures)
        return
    variance_figure(root, results, os.path.join(figures, "variance.png"))
    if results.get("seeds_per_configuration", 1) > 1 and results.get("configurations"):
        seeds_figure(results, os.path.join(figures, "seeds.png"))
        seed_bands_figure(root, results, os.path.join(figures, "seed_bands.png"))
    test_figure(root, results, "extended", "Extended run (5 s), best models", os.path.join(figures, "extended.png"))
    test_figure(root, results, "radius08", "Communication radius 0.8, best models",
                os.path.join(figures, "radius08.png"))
    test_figure(root, results, "radius08_tied",
                "Communication radius 0.8, reset degree check and D tied to it, best models",
                os.path.join(figures, "radius08_tied.png"))
    learning_figure(results, os.path.join(figures, "learning.png"))
    snapshot_figure(root, "extended", "End of a 5 s rollout", os.path.join(figures, "snapshots_extended.png"))
    snapshot_figure(root, "radius08", "End of a 2 s rollout at radius 0.8", os.path.join(figures, "snapshots_radius08.png"))
    print("figures written to", figures)


if __name__ == "__main__":
    main()
