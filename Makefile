# cvgnn: the two commands for a fresh Debian machine are `make demo` and `make test`.
# Everything else here is a thin wrapper around CMake and CTest.

JOBS      ?= 2
BUILD     ?= build
ASAN_DIR  ?= build-asan
CMAKE_ARGS ?=
# ccache, where installed, makes rebuilds in fresh build trees (CI, worktrees) cheap.
CCACHE := $(shell command -v ccache 2>/dev/null)
LAUNCHER := $(if $(CCACHE),-DCMAKE_CXX_COMPILER_LAUNCHER=$(CCACHE))

# Debian packages the build, tests, plots and comparison benchmarks use.
DEB_PACKAGES = cmake g++ make libeigen3-dev libnlopt-cxx-dev catch2 libbenchmark-dev \
               nlohmann-json3-dev libcli11-dev python3-matplotlib python3-numpy \
               pybind11-dev python3-dev python3-pytest

.PHONY: all deps configure build test test-asan demo bench bench-compare clean format

all: build

# Installs only what is missing, so a second `make deps` does nothing.
deps:
	@missing=""; for p in $(DEB_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q 'install ok installed' || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing:$$missing"; \
	  SUDO=""; [ "$$(id -u)" -ne 0 ] && SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	else echo "all Debian packages present"; fi

configure: deps
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release -DCVGNN_NATIVE=ON $(LAUNCHER) $(CMAKE_ARGS)

build: configure
	cmake --build $(BUILD) -j$(JOBS)

test: build
	cd $(BUILD) && ctest --output-on-failure -j$(JOBS)

# The same tests under AddressSanitizer + UndefinedBehaviorSanitizer.
test-asan: deps
	cmake -S . -B $(ASAN_DIR) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCVGNN_SANITIZE=ON \
	  -DCVGNN_BUILD_BENCHMARKS=OFF $(LAUNCHER) $(CMAKE_ARGS)
	cmake --build $(ASAN_DIR) -j$(JOBS)
	cd $(ASAN_DIR) && ASAN_OPTIONS=detect_leaks=1 ctest --output-on-failure -j$(JOBS) -LE slow

# The main job: trains 2x8 invariant and baseline models briefly, compares them with the nominal
# controller on the test episodes, writes results/demo/results.md and figures.
demo: build
	$(BUILD)/cvgnn demo --out results/demo

bench: build
	@for b in bench_core bench_graph bench_nn bench_sim; do echo "== $$b"; $(BUILD)/benchmarks/$$b; done

# cvgnn against PyTorch on the same graphs, weights and inputs (Debian's python3-torch, CPU),
# after checking that both compute the same outputs and gradients.
COMPARE_DIR ?= $(BUILD)/compare
bench-compare: build
	@dpkg-query -W -f='$${Status}' python3-torch 2>/dev/null | grep -q 'install ok installed' || { \
	  SUDO=""; [ "$$(id -u)" -ne 0 ] && SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq python3-torch; }
	$(BUILD)/benchmarks/bench_compare $(COMPARE_DIR)
	/usr/bin/python3 benchmarks/torch_compare.py $(COMPARE_DIR) --threads 1 2 \
	  --cvgnn $(BUILD)/benchmarks/bench_compare --budget 0.3
	/usr/bin/python3 benchmarks/numpy_sim.py $(BUILD)

format:
	clang-format -i $$(git ls-files '*.h' '*.cpp')

clean:
	rm -rf $(BUILD) $(ASAN_DIR)
