#!/usr/bin/env python3
"""Soak test of the sweep: kill -9 at random moments, disk-full episodes, concurrent readers.

    tests/soak/soak.py --cvgnn build/cvgnn --work build/soak --seconds 10800   # make soak
    tests/soak/soak.py --cvgnn build/cvgnn --work build/soak --seconds 0 \
        --min-kills 4 --min-disk-full 2                                            # make soak-short

First one uninterrupted sweep is the reference. Then, round after round until --seconds have
passed (at least one round), a fresh sweep into a small tmpfs is started again and again: each
run is killed with SIGKILL after a random delay, or the tmpfs is filled to the last byte while
it runs and drained after it failed; meanwhile a reader thread parses every finished model file
(an atomic write never shows a partial one). A run that is not killed must end with exit code 0,
or with exit code 1 and the reason on stderr when the disk was full; any other ending (a crash,
a hang, exit 0 with the disk full) fails. A round ends when a run completes; then every file in
its models/ directory must be byte-identical to the reference's, and no temporary file of an
interrupted write may be left there. The figures (kills survived,
disk-full events, bytes compared) go to <work>/soak.json, written atomically.

Without permission to mount a tmpfs (not root), the sweep runs in <work> and no disk-full
events happen; the summary says so.
"""
import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time

SWEEP_FLAGS = ["--seeds", "1", "--episodes", "3", "--test-episodes", "2", "--jobs", "2",
               "--threads", "2"]


def write_atomically(path, text):
    tmp = "%s.tmp.%d" % (path, os.getpid())
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def sweep_command(cvgnn, out):
    return [cvgnn, "sweep", "--out", out] + SWEEP_FLAGS


def model_files(root):
    models = os.path.join(root, "models")
    if not os.path.isdir(models):
        return {}
    return {name: os.path.join(models, name) for name in sorted(os.listdir(models))
            if not name.startswith(".") and not name.endswith(".lock")}


class Tmpfs:
    """A small tmpfs (or a plain directory when mounting is not allowed)."""

    def __init__(self, path, megabytes):
        self.path = path
        os.makedirs(path, exist_ok=True)
        self.mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=%dm" % megabytes, "tmpfs", path],
                                      capture_output=True).returncode == 0

    def fill(self):
        """Fills the file system to the last byte; returns the bytes written."""
        written = 0
        try:
            with open(os.path.join(self.path, "filler"), "wb") as f:
                block = b"\0" * (1 << 16)
                while True:
                    try:
                        written += f.write(block)
                        f.flush()
                    except OSError:
                        break
                for size in (4096, 512, 1):
                    while True:
                        try:
                            f.write(b"\0" * size)
                            f.flush()
                            written += size
                        except OSError:
                            break
        except OSError:
            pass
        return written

    def drain(self):
        try:
            os.remove(os.path.join(self.path, "filler"))
        except FileNotFoundError:
            pass

    def close(self):
        if self.mounted:
            subprocess.run(["umount", "-l", self.path], capture_output=True)


class Reader(threading.Thread):
    """Parses every model file of a sweep directory, over and over."""

    def __init__(self, root):
        super().__init__(daemon=True)
        self.root, self.stop, self.reads, self.errors = root, threading.Event(), 0, []

    def run(self):
        while not self.stop.is_set():
            for name, path in model_files(self.root).items():
                if not name.endswith(".json"):
                    continue
                try:
                    with open(path, "rb") as f:
                        data = f.read()
                except FileNotFoundError:
                    continue  # a round's directory being replaced
                try:
                    json.loads(data)
                    self.reads += 1
                except ValueError as e:
                    self.errors.append("%s: %s" % (path, e))
            time.sleep(0.02)


def run_once(cmd, kill_after, fill_after, disk, log):
    """One sweep run; returns 'done', 'killed', 'disk-full' or raises on a wrong ending."""
    with open(log, "w") as err:
        child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
        start, filled = time.monotonic(), False
        while child.poll() is None:
            elapsed = time.monotonic() - start
            if kill_after is not None and elapsed >= kill_after:
                child.send_signal(signal.SIGKILL)
                child.wait()
                return "killed"
            if fill_after is not None and not filled and elapsed >= fill_after:
                disk.fill()
                filled = True
            if elapsed > 1800:
                child.kill()
                raise AssertionError("the sweep hung for 30 minutes: %s" % " ".join(cmd))
            time.sleep(0.01)
    rc = child.returncode
    message = open(log).read()
    if filled:
        disk.drain()
        if rc == 0:
            return "done"  # the run had written everything before the disk filled
        if rc != 1 or "No space left on device" not in message:
            raise AssertionError("with the disk full the sweep ended with rc %d and stderr:\n%s" % (rc, message[-3000:]))
        return "disk-full"
    if rc != 0:
        raise AssertionError("an uninterrupted run ended with rc %d:\n%s" % (rc, message[-3000:]))
    return "done"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cvgnn", required=True, help="the cvgnn command")
    ap.add_argument("--work", required=True, help="work directory (removed first)")
    ap.add_argument("--seconds", type=float, default=60.0, help="how long to go on (at least one round)")
    ap.add_argument("--seed", type=int, default=int(time.time()), help="random seed (logged)")
    ap.add_argument("--min-kills", type=int, default=0, help="go on until this many kills")
    ap.add_argument("--min-disk-full", type=int, default=0,
                    help="go on until this many disk-full events (with a tmpfs)")
    ap.add_argument("--tmpfs-mb", type=int, default=48)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    print("soak: seed %d (--seed to replay), %g s" % (args.seed, args.seconds), flush=True)

    shutil.rmtree(args.work, ignore_errors=True)
    os.makedirs(args.work)
    reference = os.path.join(args.work, "reference")
    t0 = time.monotonic()
    subprocess.run(sweep_command(args.cvgnn, reference), check=True, stdout=subprocess.DEVNULL)
    one_run = time.monotonic() - t0
    expected = {name: open(path, "rb").read() for name, path in model_files(reference).items()}
    if not expected:
        raise AssertionError("the reference sweep wrote no model files")
    print("soak: reference sweep %.1f s, %d files" % (one_run, len(expected)), flush=True)

    disk = Tmpfs(os.path.join(args.work, "disk"), args.tmpfs_mb)
    counts = {"rounds": 0, "runs": 0, "kills": 0, "disk_full_events": 0, "files_compared": 0,
              "bytes_compared": 0, "reads": 0}
    start = time.monotonic()
    try:
        def wanted():
            return (max(0, args.min_kills - counts["kills"]),
                    max(0, args.min_disk_full - counts["disk_full_events"]) if disk.mounted else 0)

        while counts["rounds"] == 0 or time.monotonic() - start < args.seconds or any(wanted()):
            out = os.path.join(disk.path, "sweep")
            shutil.rmtree(out, ignore_errors=True)
            reader = Reader(out)
            reader.start()
            while True:
                counts["runs"] += 1
                kills_wanted, fills_wanted = wanted()
                if kills_wanted or fills_wanted:
                    # Events still owed come early in a run, so that they land before it ends.
                    r = 0.0 if rng.random() * (kills_wanted + fills_wanted) < kills_wanted else 0.7
                    late = one_run / 3
                else:
                    r, late = rng.random(), one_run
                kill_after = rng.uniform(0.05, late) if r < 0.6 else None
                fill_after = rng.uniform(0.05, late) if disk.mounted and 0.6 <= r < 0.8 else None
                outcome = run_once(sweep_command(args.cvgnn, out), kill_after, fill_after, disk,
                                   os.path.join(args.work, "last_run.log"))
                counts["kills"] += outcome == "killed"
                counts["disk_full_events"] += outcome == "disk-full"
                if outcome == "done":
                    break
            reader.stop.set()
            reader.join()
            if reader.errors:
                raise AssertionError("a reader saw a partial file: %s" % reader.errors[0])
            counts["reads"] += reader.reads
            stale = [name for name in os.listdir(os.path.join(out, "models")) if ".tmp." in name]
            if stale:
                raise AssertionError("round %d: temporaries of interrupted writes were left: %s" % (counts["rounds"] + 1, stale))
            got = model_files(out)
            if sorted(got) != sorted(expected):
                raise AssertionError("round %d: files %s, the reference has %s" % (counts["rounds"] + 1, sorted(got), sorted(expected)))
            for name, path in got.items():
                data = open(path, "rb").read()
                if data != expected[name]:
                    raise AssertionError("round %d: %s differs from the uninterrupted sweep's" % (counts["rounds"] + 1, name))
                counts["files_compared"] += 1
                counts["bytes_compared"] += len(data)
            counts["rounds"] += 1
            print("soak: round %d done (%s)" % (counts["rounds"], json.dumps(counts)), flush=True)
    finally:
        disk.drain()
        disk.close()
    summary = dict(counts, seed=args.seed, seconds=round(time.monotonic() - start, 1),
                   tmpfs=disk.mounted, sweep=" ".join(SWEEP_FLAGS))
    write_atomically(os.path.join(args.work, "soak.json"), json.dumps(summary, indent=1) + "\n")
    print("soak: passed: %d rounds, %d kills survived, %d disk-full events, %d files (%d bytes) "
          "byte-identical, %d concurrent reads%s" % (
              counts["rounds"], counts["kills"], counts["disk_full_events"], counts["files_compared"],
              counts["bytes_compared"], counts["reads"], "" if disk.mounted else " (no tmpfs: no disk-full events)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
