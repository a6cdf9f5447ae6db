"""Every ```python block of docs/python.md, run in order in one namespace (a notebook)."""
import os
import re

import pytest

from conftest import SOURCE_DIR

DOC = os.path.join(SOURCE_DIR, "docs", "python.md")


def python_blocks(path):
    with open(path) as f:
        text = f.read()
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_docs_have_snippets():
    assert len(python_blocks(DOC)) >= 6


def torch_importable():
    try:
        import torch  # noqa: F401
        return True
    except ImportError:
        return False


def test_docs_snippets_run_in_order(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    # The plugin section loads the example plugin and runs the command of this build tree.
    build_dir = os.environ.get("CVGNN_BUILD_DIR", os.path.join(SOURCE_DIR, "build"))
    monkeypatch.setenv("CVGNN_EXAMPLES_DIR", os.path.join(build_dir, "examples"))
    monkeypatch.setenv("CVGNN_COMMAND", os.path.join(build_dir, "cvgnn"))
    # A sanitized `cvgnn` holds its own sanitizer runtime; the one preloaded into this interpreter
    # (CMakeLists.txt, the sanitized Python tests) must not be preloaded into it as well.
    monkeypatch.delenv("LD_PRELOAD", raising=False)
    namespace = {"__name__": "docs_python_md"}
    skipped = []
    for k, block in enumerate(python_blocks(DOC)):
        if "import torch" in block and not torch_importable():
            skipped.append(k + 1)  # the PyTorch snippets; the others still run
            continue
        code = compile(block, "%s [python block %d]" % (DOC, k + 1), "exec")
        exec(code, namespace)
    for artefact in ["swarm.png", "variance.png", "invariant_2x8.json", "hand_trained.json", "toolkit_net.json"]:
        assert (tmp_path / artefact).stat().st_size > 0, artefact
    if skipped:
        pytest.skip("PyTorch is not importable: python block(s) %s not run" % skipped)
