"""`cmake --install` puts an importable package into CVGNN_PYTHON_INSTALL_DIR (by default the
interpreter's site-packages). Installed here under a DESTDIR staging root, then imported from there."""
import os
import re
import subprocess
import sys

import pytest

BUILD_DIR = os.environ.get("CVGNN_BUILD_DIR")


def cache_value(name):
    with open(os.path.join(BUILD_DIR, "CMakeCache.txt")) as f:
        for line in f:
            m = re.match(r"%s:[A-Z]+=(.*)$" % name, line.strip())
            if m:
                return m.group(1)
    raise KeyError(name)


@pytest.mark.skipif(not BUILD_DIR, reason="CVGNN_BUILD_DIR (set by CTest) names the build tree")
def test_installed_package_imports(tmp_path):
    stage = str(tmp_path / "stage")
    env = dict(os.environ, DESTDIR=stage)
    subprocess.run(["cmake", "--install", BUILD_DIR, "--component", "python"], env=env, check=True, stdout=subprocess.DEVNULL)
    site = cache_value("CVGNN_PYTHON_INSTALL_DIR")
    if not os.path.isabs(site):
        site = os.path.join(cache_value("CMAKE_INSTALL_PREFIX"), site)
    installed = stage + site
    assert os.path.isfile(os.path.join(installed, "cvgnn", "__init__.py"))
    code = ("import cvgnn, numpy as np; g = cvgnn.random_graph(5, 1); "
            "y = cvgnn.InvariantGNN(4, 2)(np.ones((5, 3), np.complex64), g); "
            "print(cvgnn.__file__, y.shape)")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = installed
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=str(tmp_path), check=True,
                         capture_output=True, text=True).stdout
    assert out.startswith(installed) and out.strip().endswith("(5, 1)")


@pytest.mark.skipif(not BUILD_DIR, reason="CVGNN_BUILD_DIR (set by CTest) names the build tree")
def test_default_install_dir_is_on_the_interpreters_path():
    site = cache_value("CVGNN_PYTHON_INSTALL_DIR")
    default = subprocess.run([cache_value("Python3_EXECUTABLE"), "-c",
                              "import sysconfig; print(sysconfig.get_path('platlib'))"],
                             capture_output=True, text=True, check=True).stdout.strip()
    if site != default:
        pytest.skip("CVGNN_PYTHON_INSTALL_DIR was set to %s" % site)
    on_path = subprocess.run([cache_value("Python3_EXECUTABLE"), "-c", "import sys; print('\\n'.join(sys.path))"],
                             capture_output=True, text=True, check=True).stdout.split("\n")
    assert site in on_path
