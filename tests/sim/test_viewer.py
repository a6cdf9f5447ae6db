#!/usr/bin/env python3
"""The rollout viewer page (`cvgnn rollout --html`) in headless Chromium (ctest label browser).

Writes two pages: one controller with its trajectory CSV beside it, and three controllers side by
side (the nominal controller, an untrained model, the decentralized controller) with a frame
stride. Each page is loaded once in headless Chromium, which prints the DOM after the load
(--dump-dom) and writes a screenshot. Checks:
  - no script error: the page's #viewer-errors is empty, its status says errors=0, and Chromium's
    own log (--enable-logging=stderr) has no console message;
  - the frame count and the agents drawn in every panel match the recording: the CSV's steps and
    agents, and the stride's frame count;
  - the embedded data holds the CSV's states (rounded to 4 significant digits);
  - the screenshot is a PNG of the window size that is not blank.
Standard library only. Usage: test_viewer.py --cvgnn BIN --chromium BIN --work DIR
"""
import argparse
import csv
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import zlib

failures = []


def check(condition, what):
    if not condition:
        failures.append(what)
        print("FAILED:", what)


def run(args, **kwargs):
    print("$", " ".join(args))
    result = subprocess.run(args, capture_output=True, text=True, **kwargs)
    if result.returncode != 0:
        print(result.stdout, result.stderr)
        sys.exit(f"{args[0]} failed with exit code {result.returncode}")
    return result


def page_data(path):
    text = open(path, encoding="utf-8").read()
    m = re.search(r'<script type="application/json" id="cvgnn-data">(.*?)</script>', text, re.S)
    return json.loads(m.group(1))


def load_in_browser(chromium, page, screenshot, fragment):
    """DOM after load and Chromium's log, with a screenshot of the same load."""
    if os.path.exists(screenshot):
        os.remove(screenshot)
    args = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
            "--disable-extensions", "--enable-logging=stderr", "--v=0", "--hide-scrollbars",
            "--window-size=1100,1000", f"--screenshot={screenshot}", "--dump-dom",
            "file://" + os.path.abspath(page) + fragment]
    result = subprocess.run(args, capture_output=True, text=True, timeout=120)
    check(result.returncode == 0, f"chromium exits 0 on {page} (got {result.returncode})")
    return result.stdout, result.stderr


def png_size_and_colors(path):
    """Width, height and the number of distinct pixel byte values of an 8-bit PNG."""
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    width, height = struct.unpack(">II", data[16:24])
    idat, at = b"", 8
    while at < len(data):
        length, kind = struct.unpack(">I4s", data[at:at + 8])
        if kind == b"IDAT":
            idat += data[at + 8:at + 8 + length]
        at += 12 + length
    pixels = zlib.decompress(idat)
    return width, height, len(set(pixels))


def check_page(name, chromium, page, work, runs, frames, agents, fragment):
    dom, log = load_in_browser(chromium, page, os.path.join(work, name + ".png"), fragment)
    status = re.search(r'<div id="viewer-status">([^<]*)</div>', dom)
    check(status is not None, f"{name}: the page wrote its status (a script failed before?)")
    errors = re.search(r'<div id="viewer-errors"[^>]*>([^<]*)</div>', dom)
    check(errors is not None and errors.group(1).strip() == "",
          f"{name}: no script errors on the page: {errors.group(1) if errors else '?'}")
    console = [line for line in log.splitlines() if ":CONSOLE" in line]
    check(not console, f"{name}: no console messages in chromium's log: {console}")
    if status:
        fields = dict(kv.split("=", 1) for kv in status.group(1).split())
        print(f"{name}: status {fields}")
        check(fields.get("errors") == "0", f"{name}: errors=0 in the status")
        check(fields.get("runs") == str(runs), f"{name}: {runs} runs, got {fields.get('runs')}")
        check(fields.get("frames") == str(frames),
              f"{name}: {frames} frames, got {fields.get('frames')}")
        check(fields.get("agents") == ",".join([str(agents)] * runs),
              f"{name}: {agents} agents drawn in each of {runs} panels, got {fields.get('agents')}")
    shot = os.path.join(work, name + ".png")
    check(os.path.exists(shot), f"{name}: the screenshot was written")
    if os.path.exists(shot):
        width, height, colors = png_size_and_colors(shot)
        print(f"{name}: screenshot {width}x{height}, {colors} distinct byte values")
        check((width, height) == (1100, 1000), f"{name}: screenshot of the window size")
        check(colors > 50, f"{name}: the screenshot is not blank")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--cvgnn", required=True)
    parser.add_argument("--chromium", required=True)
    parser.add_argument("--work", required=True)
    a = parser.parse_args()
    shutil.rmtree(a.work, ignore_errors=True)
    os.makedirs(a.work)
    w = lambda name: os.path.join(a.work, name)

    # 1. One controller, its trajectory CSV beside the page: the page must show that recording.
    agents, steps = 20, 40
    run([a.cvgnn, "rollout", "--controller", "nominal", "--agents", str(agents), "--steps",
         str(steps), "--seed", "5", "--out", w("one.csv"), "--html", w("one.html")])
    with open(w("one.csv")) as f:
        rows = list(csv.DictReader(f))
    csv_steps = sorted({int(r["step"]) for r in rows})
    csv_agents = sorted({int(r["agent"]) for r in rows})
    check(csv_steps == list(range(steps + 1)), "the CSV holds every step")
    data = page_data(w("one.html"))
    check(data["frame_steps"] == csv_steps, "the page holds the CSV's steps")
    check(data["num_agents"] == len(csv_agents), "the page holds the CSV's agents")
    frame = data["runs"][0]["frames"]
    for r in rows:
        t, i = int(r["step"]), int(r["agent"])
        got = frame[t][5 * i:5 * i + 5]
        want = [float("%.4g" % float(r[k])) for k in ("x", "y", "vx", "vy", "theta")]
        if got != want:
            check(False, f"step {t} agent {i}: the page has {got}, the CSV {want}")
            break
    check_page("one", a.chromium, w("one.html"), a.work, 1, len(csv_steps), len(csv_agents),
               "#frame=last&edges")

    # 2. Three controllers side by side from the same seed, every 4th step (and the last).
    agents, steps, every = 12, 30, 4
    run([a.cvgnn, "train", "--arch", "invariant", "--layers", "1", "--width", "4", "--episodes",
         "0", "--out", w("untrained.json")])
    run([a.cvgnn, "rollout", "--compare", "nominal," + w("untrained.json") + ",decentralized",
         "--agents", str(agents), "--steps", str(steps), "--html-every", str(every), "--html",
         w("compare.html")])
    frames = len(range(0, steps + 1, every)) + (1 if steps % every else 0)
    data = page_data(w("compare.html"))
    check(data["frame_steps"] == list(range(0, steps + 1, every)) + [steps],
          "the compare page's frame steps")
    check([len(r["variance"]) for r in data["runs"]] == [steps + 1] * 3,
          "every run's variance curve has every step")
    first = [run_["frames"][0] for run_ in data["runs"]]
    check(first[0] == first[1] == first[2], "every run starts from the same state")
    check_page("compare", a.chromium, w("compare.html"), a.work, 3, frames, agents, "")

    # 3. Another task: formation control's expert and a model trained on it, the curve named
    #    after the task's error.
    run([a.cvgnn, "train", "--task", "formation", "--arch", "invariant", "--layers", "1",
         "--width", "4", "--episodes", "1", "--updates", "2", "--validate-every", "0",
         "--steps", "10", "--out", w("formation.json")])
    steps = 25
    run([a.cvgnn, "rollout", "--task", "formation", "--compare", "nominal," + w("formation.json"),
         "--steps", str(steps), "--html", w("formation.html")])
    data = page_data(w("formation.html"))
    check(data.get("metric") == "formation error", "the formation page names its error")
    check([len(r["variance"]) for r in data["runs"]] == [steps + 1] * 2,
          "every formation run's error curve has every step")
    check(data["num_agents"] == 12, "the formation page holds the task's 12 agents")
    check_page("formation", a.chromium, w("formation.html"), a.work, 2, steps + 1, 12, "#edges")

    if failures:
        sys.exit(f"{len(failures)} checks failed")
    print("all viewer checks passed")


if __name__ == "__main__":
    main()
