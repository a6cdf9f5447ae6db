"""Builds the cvgnn Python package with CMake (pyproject.toml has the metadata).

The extension cvgnn._cvgnn and the shared library it links, libcvgnn.so, come from a CMake build
of this source tree; both go into the package directory (the extension finds the library next
to itself). Environment:
  CVGNN_CMAKE_ARGS       extra arguments for the CMake configure, e.g. "-DCVGNN_NATIVE=ON"
  CVGNN_CMAKE_BUILD_DIR  a configured build tree of this source to build and take the files from
                         (a developer's tree), instead of a fresh one under build/
  CMAKE_BUILD_PARALLEL_LEVEL  compile jobs (default: the machine's processor count)
"""
import os
import re
import shlex
import shutil
import subprocess
import sys
import sysconfig

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = os.path.dirname(os.path.abspath(__file__))


def project_version():
    with open(os.path.join(ROOT, "CMakeLists.txt")) as f:
        match = re.search(r"project\(cvgnn VERSION ([0-9.]+)", f.read())
    if not match:
        raise RuntimeError("CMakeLists.txt: no project(cvgnn VERSION ...)")
    return match.group(1)


def cache_value(tree, name):
    with open(os.path.join(tree, "CMakeCache.txt")) as f:
        for line in f:
            if line.startswith(name + ":"):
                return line.split("=", 1)[1].strip()
    raise RuntimeError("%s: %s is not set (configure the tree with -DCVGNN_PYTHON=ON)" % (tree, name))


def run(command):
    print(" ".join(shlex.quote(c) for c in command), flush=True)
    subprocess.run(command, check=True)


class CMakeExtension(Extension):
    def __init__(self, name):
        super().__init__(name, sources=[])


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        if shutil.which("cmake") is None:
            raise RuntimeError("building cvgnn needs cmake (Debian: apt install cmake)")
        tree = os.environ.get("CVGNN_CMAKE_BUILD_DIR")
        if tree:
            tree = os.path.abspath(tree)
        else:
            tree = os.path.join(os.path.abspath(self.build_temp), "cmake")
            configure = ["cmake", "-S", ROOT, "-B", tree, "-DCMAKE_BUILD_TYPE=Release",
                         "-DCVGNN_BUILD_TESTS=OFF", "-DCVGNN_BUILD_BENCHMARKS=OFF",
                         "-DCVGNN_PYTHON=ON", "-DPython3_EXECUTABLE=" + sys.executable]
            if shutil.which("ccache"):
                configure.append("-DCMAKE_CXX_COMPILER_LAUNCHER=ccache")
            configure += shlex.split(os.environ.get("CVGNN_CMAKE_ARGS", ""))
            run(configure)
        jobs = os.environ.get("CMAKE_BUILD_PARALLEL_LEVEL") or str(os.cpu_count() or 1)
        run(["cmake", "--build", tree, "--target", "cvgnn_python", "-j", jobs])

        # The files as `cmake --install` lays them out, with the install-time library path.
        staging = os.path.join(os.path.abspath(self.build_temp), "staging")
        shutil.rmtree(staging, ignore_errors=True)
        for component in ["python", "python_bundle"]:
            run(["cmake", "--install", tree, "--prefix", staging, "--component", component])
        package = os.path.join(staging, cache_value(tree, "CVGNN_PYTHON_INSTALL_DIR"), "cvgnn")
        suffix = sysconfig.get_config_var("EXT_SUFFIX")
        extension = "_cvgnn" + suffix
        if not os.path.exists(os.path.join(package, extension)):
            raise RuntimeError("%s holds no %s: the tree is built for another Python than %s"
                               % (tree, extension, sys.executable))
        destination = os.path.dirname(self.get_ext_fullpath(ext.name))
        os.makedirs(destination, exist_ok=True)
        shutil.copyfile(os.path.join(package, extension), self.get_ext_fullpath(ext.name))
        shutil.copymode(os.path.join(package, extension), self.get_ext_fullpath(ext.name))
        # The library under its soname (the name the extension asks for), as a file: wheels
        # hold no symbolic links.
        for name in os.listdir(package):
            path = os.path.join(package, name)
            if name.startswith("libcvgnn.so") and os.path.islink(path):
                shutil.copyfile(path, os.path.join(destination, name))


setup(
    version=project_version(),
    ext_modules=[CMakeExtension("cvgnn._cvgnn")],
    cmdclass={"build_ext": CMakeBuild},
    # The CMake build trees of the source are build*/; setuptools works in build-python/.
    options={"build": {"build_base": "build-python"}, "egg_info": {"egg_base": "build-python"}},
    zip_safe=False,
)
