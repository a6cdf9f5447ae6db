"""Ctrl-C interrupts DAgger training cleanly: KeyboardInterrupt at the next episode boundary."""
import os
import signal
import subprocess
import sys
import time

CHILD = r"""
import sys, cvgnn
config = cvgnn.DaggerConfig(width=4, layers=2, episodes=100000, steps=10, updates_per_episode=2,
                            batch_size=2)
config.env = cvgnn.SwarmConfig(num_agents=10)
trainer = cvgnn.DaggerTrainer(config)
try:
    print("ready", flush=True)
    trainer.train(callback=CALLBACK)
except KeyboardInterrupt:
    print("interrupted after", trainer.episodes_done, flush=True)
    sys.exit(0)
print("finished", flush=True)
sys.exit(1)
"""


def run_and_interrupt(callback):
    env = dict(os.environ)
    child = subprocess.Popen([sys.executable, "-c", CHILD.replace("CALLBACK", callback)], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready"
        time.sleep(1.0)  # by then inside train(), with the GIL released (an episode takes ~1 ms)
        child.send_signal(signal.SIGINT)
        out, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 0, (out, err)
    line = out.strip().splitlines()[-1]
    assert line.startswith("interrupted after")
    assert 0 < int(line.split()[-1]) < 100000


def test_sigint_interrupts_training_without_a_callback():
    run_and_interrupt("None")


def test_sigint_interrupts_training_with_a_callback():
    run_and_interrupt("lambda report: None")
