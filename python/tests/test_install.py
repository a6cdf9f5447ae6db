"""The package installs the ways users install packages, and imports from there (not from the
build tree): `cmake --install --prefix P`, `pip install --no-build-isolation .` into a fresh venv
and under `--prefix`, and `python3 -m build --wheel --no-isolation`. pip builds from a copy of the
source; setup.py reuses this build tree (CVGNN_CMAKE_BUILD_DIR) instead of compiling it again."""
import glob
import os
import re
import shutil
import subprocess
import sys
import zipfile

import pytest

from conftest import SOURCE_DIR

BUILD_DIR = os.environ.get("CVGNN_BUILD_DIR")
# Packaging is checked in the ordinary build; a sanitized extension loads only with its runtime.
needs_build_tree = pytest.mark.skipif(
    not BUILD_DIR or bool(os.environ.get("CVGNN_SANITIZED")),
    reason="needs CVGNN_BUILD_DIR (set by CTest), an unsanitized build")
# The interpreter the build tree's extension is for.
PYTHON = "/usr/bin/python3" if os.path.exists("/usr/bin/python3") else sys.executable

# Imports cvgnn, runs a model, loads nothing from the build tree, and says where it came from.
PROBE = ("import cvgnn, numpy as np; g = cvgnn.random_graph(5, 1); "
         "y = cvgnn.InvariantGNN(4, 2)(np.ones((5, 3), np.complex64), g); "
         "lib = [l.split()[-1] for l in open('/proc/self/maps') if 'libcvgnn.so' in l][0]; "
         "print(cvgnn.__file__); print(lib); print(y.shape)")


def clean_env(**extra):
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "CVGNN_BUILD_DIR", "PYTHONUSERBASE", "VIRTUAL_ENV")}
    env.update(extra)
    return env


def probe(python, cwd, **env):
    out = subprocess.run([python, "-c", PROBE], env=clean_env(**env), cwd=str(cwd), check=True,
                         capture_output=True, text=True).stdout.split("\n")
    assert out[2] == "(5, 1)"
    for path in out[:2]:
        assert not path.startswith(os.path.realpath(BUILD_DIR)), path
    return os.path.realpath(out[0]), os.path.realpath(out[1])


def cache_value(name):
    with open(os.path.join(BUILD_DIR, "CMakeCache.txt")) as f:
        for line in f:
            m = re.match(r"%s:[A-Z]+=(.*)$" % name, line.strip())
            if m:
                return m.group(1)
    raise KeyError(name)


@pytest.fixture(scope="module")
def source_copy(tmp_path_factory):
    """The checkout's files (what a clean clone has), without build trees."""
    dest = tmp_path_factory.mktemp("source") / "cvgnn"
    listed = subprocess.run(["git", "-C", SOURCE_DIR, "ls-files", "-co", "--exclude-standard"],
                            capture_output=True, text=True)
    if listed.returncode == 0:
        for name in listed.stdout.splitlines():
            source = os.path.join(SOURCE_DIR, name)
            if os.path.isfile(source):
                os.makedirs(os.path.dirname(os.path.join(dest, name)), exist_ok=True)
                shutil.copy2(source, os.path.join(dest, name))
    else:
        shutil.copytree(SOURCE_DIR, dest, ignore=shutil.ignore_patterns("build*", ".git"))
    return dest


def pip_env(**extra):
    return clean_env(CVGNN_CMAKE_BUILD_DIR=BUILD_DIR, PIP_NO_INDEX="1",
                     PIP_DISABLE_PIP_VERSION_CHECK="1", **extra)


@needs_build_tree
def test_cmake_install_prefix_holds_the_package(tmp_path):
    prefix = tmp_path / "prefix"
    subprocess.run(["cmake", "--install", BUILD_DIR, "--prefix", str(prefix)], check=True,
                   stdout=subprocess.DEVNULL)
    site = cache_value("CVGNN_PYTHON_INSTALL_DIR")
    assert not os.path.isabs(site)
    installed = prefix / site
    assert (installed / "cvgnn" / "__init__.py").is_file()
    module, library = probe(PYTHON, tmp_path, PYTHONPATH=str(installed))
    assert module.startswith(str(installed)) and library.startswith(str(prefix / "lib"))


@needs_build_tree
def test_pip_install_into_a_fresh_venv_runs_the_walk_through(tmp_path, source_copy):
    venv = tmp_path / "venv"
    subprocess.run([PYTHON, "-m", "venv", "--system-site-packages", str(venv)], check=True)
    python = str(venv / "bin" / "python")
    subprocess.run([python, "-m", "pip", "install", "-q", "--no-build-isolation", str(source_copy)],
                   env=pip_env(), check=True, cwd=str(tmp_path))
    module, library = probe(python, tmp_path)
    assert module.startswith(str(venv)) and library.startswith(str(venv))
    shown = subprocess.run([python, "-m", "pip", "show", "cvgnn"], env=clean_env(),
                           capture_output=True, text=True, check=True).stdout
    assert "Name: cvgnn" in shown and "Version: " in shown
    # docs/python.md's walk-through, in the venv, from the installed package.
    work = tmp_path / "walk"
    work.mkdir()
    script = ("import re, sys; text = open(sys.argv[1]).read(); ns = {'__name__': 'walk'}\n"
              "for k, block in enumerate(re.findall(r'^```python\\n(.*?)^```', text, flags=re.S | re.M)):\n"
              "    exec(compile(block, 'python.md block %d' % (k + 1), 'exec'), ns)\n"
              "print('walk-through done')\n")
    out = subprocess.run([python, "-c", script, os.path.join(SOURCE_DIR, "docs", "python.md")],
                         env=clean_env(MPLBACKEND="Agg", CVGNN_EXAMPLES_DIR=os.path.join(BUILD_DIR, "examples"),
                                       CVGNN_COMMAND=os.path.join(BUILD_DIR, "cvgnn")),
                         cwd=str(work), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "walk-through done" in out.stdout
    subprocess.run([python, "-m", "pip", "uninstall", "-q", "-y", "cvgnn"], env=clean_env(), check=True)
    # Gone from the venv (a system-wide cvgnn may still be importable through the system site).
    left = subprocess.run([python, "-c", "import cvgnn; print(cvgnn.__file__)"], env=clean_env(),
                          cwd=str(tmp_path), capture_output=True, text=True)
    assert left.returncode != 0 or not os.path.realpath(left.stdout.strip()).startswith(str(venv))


@needs_build_tree
def test_pip_install_under_a_prefix(tmp_path, source_copy):
    prefix = tmp_path / "prefix"
    subprocess.run([PYTHON, "-m", "pip", "install", "-q", "--no-build-isolation", "--no-deps",
                    "--prefix", str(prefix), str(source_copy)],
                   env=pip_env(PIP_BREAK_SYSTEM_PACKAGES="1"), check=True, cwd=str(tmp_path))
    inits = glob.glob(str(prefix / "**" / "cvgnn" / "__init__.py"), recursive=True)
    assert len(inits) == 1
    site = os.path.dirname(os.path.dirname(inits[0]))
    module, library = probe(PYTHON, tmp_path, PYTHONPATH=site)
    assert module.startswith(str(prefix)) and library.startswith(str(prefix))


@needs_build_tree
def test_pip_install_user(tmp_path, source_copy):
    # --user, with the user base in a scratch directory (Debian's pip needs to be told that a
    # user install beside the system's packages is meant).
    user = tmp_path / "user"
    subprocess.run([PYTHON, "-m", "pip", "install", "-q", "--no-build-isolation", "--no-deps",
                    "--user", str(source_copy)],
                   env=pip_env(PYTHONUSERBASE=str(user), PIP_BREAK_SYSTEM_PACKAGES="1"), check=True,
                   cwd=str(tmp_path))
    module, library = probe(PYTHON, tmp_path, PYTHONUSERBASE=str(user))
    assert module.startswith(str(user)) and library.startswith(str(user))


@needs_build_tree
def test_build_wheel_without_isolation(tmp_path, source_copy):
    if subprocess.run([PYTHON, "-c", "import build"], capture_output=True).returncode != 0:
        pytest.skip("python3-build is not installed (make deps installs it)")
    dist = tmp_path / "dist"
    subprocess.run([PYTHON, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(dist),
                    str(source_copy)], env=pip_env(), check=True, cwd=str(tmp_path),
                   stdout=subprocess.DEVNULL)
    wheels = glob.glob(str(dist / "cvgnn-*.whl"))
    assert len(wheels) == 1
    names = zipfile.ZipFile(wheels[0]).namelist()
    for expected in ["cvgnn/__init__.py", "cvgnn/torch.py", "cvgnn/env.py"]:
        assert expected in names
    assert any(re.match(r"cvgnn/_cvgnn\..*\.so$", n) for n in names)
    assert any(re.match(r"cvgnn/libcvgnn\.so\.\d+\.\d+$", n) for n in names)
    assert any(n.endswith(".dist-info/METADATA") for n in names)
