"""A C++ architecture built as a plugin (docs/examples/extending/gat_swarm_plugin.cpp) is known to
Python and to the command: cvgnn.load_plugin registers it into the registry the extension shares
with the plugin (one libcvgnn.so), DAgger trains it, model files of it load, and
`cvgnn --plugin` trains and evaluates it; modules that are not plugins are refused by name."""
import os
import pathlib
import subprocess

import numpy as np
import pytest

import cvgnn

BUILD_DIR = os.environ.get("CVGNN_BUILD_DIR")
pytestmark = pytest.mark.skipif(not BUILD_DIR, reason="CVGNN_BUILD_DIR (set by CTest) names the build tree")


def command_env():
    """The environment for running `cvgnn`: a sanitized build's program holds its own sanitizer
    runtime, so the one preloaded into this interpreter is not passed on."""
    return {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}


def example_plugin():
    return os.path.join(BUILD_DIR, "examples", "libgat_swarm_plugin.so")


def test_load_plugin_registers_once():
    added = cvgnn.load_plugin(pathlib.Path(example_plugin()))  # a path-like works
    assert added in (["outside_gat"], [])  # [] if an earlier test loaded it
    assert "outside_gat" in cvgnn.registered_architectures()
    assert cvgnn.load_plugin(example_plugin()) == []
    assert example_plugin() in cvgnn.loaded_plugins()


def test_plugin_architecture_trains_saves_and_reloads(tmp_path, rng):
    cvgnn.load_plugin(example_plugin())
    gat = cvgnn.make_model({"arch": "outside_gat", "in": 3, "width": 6, "layers": 2, "out": 1,
                            "options": {"heads": 3}}, precision="float64")
    g = cvgnn.random_graph(25, 2)
    x = rng.standard_normal((25, 3)) + 1j * rng.standard_normal((25, 3))
    assert cvgnn.assert_equivariant(gat, x, g).max_error < 1e-10
    config = cvgnn.DaggerConfig(arch="outside_gat", layers=1, width=4, episodes=2, steps=30,
                                updates_per_episode=3, seed=2, arch_options={"heads": 2})
    assert config.arch_options == {"heads": 2.0}
    config.env = cvgnn.SwarmConfig(num_agents=12)
    trainer = cvgnn.DaggerTrainer(config)
    assert trainer.train() == 2
    path = str(tmp_path / "gat.json")
    trainer.save_model(path)
    model = cvgnn.load_model(path)
    assert model.spec.arch == "outside_gat" and model.spec.options == {"heads": 2.0}
    with pytest.raises(cvgnn.Error, match="heads dividing the width"):
        bad = cvgnn.DaggerConfig(arch="outside_gat", layers=1, width=4, arch_options={"heads": 3})
        cvgnn.DaggerTrainer(bad)
    with pytest.raises(cvgnn.Error, match="takes none"):
        cvgnn.DaggerTrainer(cvgnn.DaggerConfig(arch="invariant", arch_options={"heads": 3}))
    summary = cvgnn.evaluate(path, cvgnn.SwarmConfig(num_agents=12), episodes=1, steps=20)
    assert np.isfinite(summary["final_variance_mean"])


def test_command_trains_and_evaluates_with_plugin(tmp_path):
    command = os.path.join(BUILD_DIR, "cvgnn")
    out = str(tmp_path / "gat.json")
    subprocess.run([command, "train", "--plugin", example_plugin(), "--arch", "outside_gat",
                    "--layers", "1", "--width", "4", "--episodes", "2", "--option", "heads=2",
                    "--out", out], check=True, capture_output=True, cwd=str(tmp_path), env=command_env())
    assert '"arch_options": "heads=2"' in open(out + ".training.json").read()
    subprocess.run([command, "eval", "--model", out, "--episodes", "1", "--agents", "12",
                    "--out", str(tmp_path / "eval"), "--plugin=" + example_plugin()],
                   check=True, capture_output=True, cwd=str(tmp_path), env=command_env())
    assert (tmp_path / "eval" / "summary.json").stat().st_size > 0
    # Without the plugin the architecture is unknown, named in the message (exit code 1: the
    # file is read when the work starts).
    bad = subprocess.run([command, "eval", "--model", out, "--episodes", "1", "--out",
                          str(tmp_path / "eval2")], capture_output=True, text=True, cwd=str(tmp_path),
                         env=command_env())
    assert bad.returncode != 0 and "outside_gat" in bad.stderr
    missing = subprocess.run([command, "train", "--plugin", str(tmp_path / "none.so"), "--arch",
                              "x", "--layers", "1", "--width", "2", "--out", out],
                             capture_output=True, text=True, env=command_env())
    assert missing.returncode == 2 and "none.so" in missing.stderr


def test_modules_that_are_not_plugins_are_refused(tmp_path):
    with pytest.raises(cvgnn.Error, match="cannot load"):
        cvgnn.load_plugin(str(tmp_path / "missing.so"))
    not_plugin = os.path.join(BUILD_DIR, "tests", "nn", "libtest_plugin_without_entry.so")
    if os.path.exists(not_plugin):
        with pytest.raises(cvgnn.Error, match="is not a cvgnn plugin"):
            cvgnn.load_plugin(not_plugin)
    with pytest.raises(TypeError):
        cvgnn.load_plugin(3)
