"""Shared fixtures. The suite runs against the package in the build tree (CTest sets PYTHONPATH to
build/python); run it by hand with
    PYTHONPATH=build/python /usr/bin/python3 -m pytest python/tests
"""
import os
import sys

import numpy as np
import pytest

import cvgnn

# In a sanitized run (make test-asan, make test-tsan) the sanitizer's runtime must really be in
# this process, or the run would pass without checking anything.
SANITIZED = os.environ.get("CVGNN_SANITIZED", "")
if SANITIZED:
    import ctypes
    symbol = {"asan": "__asan_init", "tsan": "__tsan_init"}[SANITIZED]
    if not hasattr(ctypes.CDLL(None), symbol):
        raise RuntimeError("CVGNN_SANITIZED=%s but %s is not in this process" % (SANITIZED, symbol))

SOURCE_DIR = os.environ.get("CVGNN_SOURCE_DIR", os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..")))
# docs/examples/python_layers.py: layers written in Python, used by several tests.
sys.path.insert(0, os.path.join(SOURCE_DIR, "docs", "examples"))


def random_complex(rng, shape, dtype=np.complex128):
    return (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)).astype(dtype)


@pytest.fixture
def rng(request):
    # One logged seed per test, so a failure can be replayed.
    seed = int(os.environ.get("CVGNN_TEST_SEED", "12345"))
    print("numpy seed", seed, "(set CVGNN_TEST_SEED to change it)")
    return np.random.default_rng(seed)


@pytest.fixture
def small_config():
    return cvgnn.SwarmConfig(num_agents=12)


def torch_or_skip():
    try:
        import torch  # noqa: F401
    except ImportError as e:  # pragma: no cover - torch is installed on the CI machine
        pytest.skip("PyTorch is not importable (%s): install python3-torch" % e, allow_module_level=True)
    import cvgnn.torch as cvgnn_torch
    return torch, cvgnn_torch
