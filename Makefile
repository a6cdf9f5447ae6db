# cvgnn: the two commands for a fresh Debian machine are `make demo` and `make test`.
# Everything else here is a thin wrapper around CMake and CTest.

JOBS      ?= 2
BUILD     ?= build
ASAN_DIR  ?= build-asan
CMAKE_ARGS ?=
# ccache, where installed, makes rebuilds in fresh build trees (CI, worktrees) cheap.
CCACHE := $(shell command -v ccache 2>/dev/null)
LAUNCHER := $(if $(CCACHE),-DCMAKE_CXX_COMPILER_LAUNCHER=$(CCACHE))
# Paths below the checkout are hashed relative to it (and the build directory of -g builds not
# at all), so that a clone in another folder hits the same cache entries.
export CCACHE_BASEDIR ?= $(CURDIR)
export CCACHE_NOHASHDIR ?= 1

# Debian packages the build, tests, plots and comparison benchmarks use (chromium: the
# headless test of the rollout viewer page).
DEB_PACKAGES = cmake g++ make libeigen3-dev libnlopt-cxx-dev catch2 libbenchmark-dev \
               nlohmann-json3-dev libcli11-dev zlib1g-dev python3-matplotlib python3-numpy \
               pybind11-dev python3-dev python3-pytest python3-torch python3-setuptools \
               python3-wheel python3-pip python3-venv python3-build \
               libopenmpi-dev openmpi-bin chromium
# The clang build and the fuzzers (libFuzzer and the sanitizers' runtimes) need these too.
CLANG_DEB_PACKAGES = clang libclang-rt-14-dev

.PHONY: all deps deps-clang install-debs configure build test test-asan test-tsan test-clang fuzz demo \
        bench bench-compare soak soak-short clean format

all: build

# Installs only what is missing, so a second `make deps` does nothing.
deps:
	@$(MAKE) --no-print-directory install-debs PACKAGES="$(DEB_PACKAGES)"
deps-clang: deps
	@$(MAKE) --no-print-directory install-debs PACKAGES="$(CLANG_DEB_PACKAGES)"
install-debs:
	@missing=""; for p in $(PACKAGES); do \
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

# The same tests under AddressSanitizer + UndefinedBehaviorSanitizer, built with clang and with
# libFuzzer's coverage instrumentation, so that the same tree also builds the fuzz targets
# (`make fuzz`): one sanitized build serves both, and it is the clang build of the tests too.
# The Python suite runs in it as well: the sanitized extension in /usr/bin/python3 with clang's
# ASan runtime preloaded (python/CMakeLists.txt).
ASAN_CONFIGURE = cmake -S . -B $(ASAN_DIR) -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DCMAKE_CXX_COMPILER=clang++ -DCVGNN_SANITIZE=ON -DCVGNN_FUZZ=ON \
	  -DCVGNN_BUILD_BENCHMARKS=OFF $(LAUNCHER) $(CMAKE_ARGS)
test-asan: deps-clang
	$(ASAN_CONFIGURE)
	cmake --build $(ASAN_DIR) -j$(JOBS)
	cd $(ASAN_DIR) && ASAN_OPTIONS=detect_leaks=1 ctest --output-on-failure -j$(JOBS) -LE slow

# ThreadSanitizer over the threaded tests: the thread pool, the bit-identity tests at several
# thread counts (training, evaluation, kernels, radius graphs), and the whole Python suite (its
# threaded tests among them) in python3-sanitized, the interpreter built as a TSan program
# (python/tools/), with the command and the example plugin its tests run. A report fails the run.
TSAN_DIR ?= build-tsan
TSAN_ENV = TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 history_size=4"
test-tsan: deps-clang
	cmake -S . -B $(TSAN_DIR) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ \
	  -DCVGNN_TSAN=ON -DCVGNN_MPI=OFF -DCVGNN_BUILD_BENCHMARKS=OFF $(LAUNCHER) $(CMAKE_ARGS)
	cmake --build $(TSAN_DIR) -j$(JOBS) --target test_tsan_threads cvgnn_python cvgnn_cli \
	  gat_swarm_plugin
	$(TSAN_ENV) $(TSAN_DIR)/tests/test_tsan_threads
	cd $(TSAN_DIR) && ctest --output-on-failure -R '^python_tests$$'

# The library and tests built with clang without sanitizers (warnings as for GCC), then the tests.
# Not part of CI: the sanitized tree above is a clang build of the same code.
CLANG_DIR ?= build-clang
test-clang: deps-clang
	cmake -S . -B $(CLANG_DIR) -DCMAKE_BUILD_TYPE=Release \
	  -DCMAKE_CXX_COMPILER=clang++ -DCVGNN_BUILD_BENCHMARKS=OFF $(LAUNCHER) $(CMAKE_ARGS)
	cmake --build $(CLANG_DIR) -j$(JOBS)
	cd $(CLANG_DIR) && ctest --output-on-failure -j$(JOBS) -LE slow

# The libFuzzer targets (clang, ASan + UBSan) in the sanitized tree of test-asan, each run for
# FUZZ_SECONDS on a working copy of its seed corpus (fuzz/corpus/<target> is not changed). A
# crash fails the target; its input is written to $(ASAN_DIR)/crashes/<target>/: keep it in
# fuzz/crashes/<target>/ once fixed.
FUZZ_SECONDS ?= 60
FUZZ_TARGETS = model_file checkpoint command_line training_record sweep_model model_json graph
fuzz: deps-clang
	$(ASAN_CONFIGURE)
	cmake --build $(ASAN_DIR) -j$(JOBS) --target $(addprefix fuzz_,$(FUZZ_TARGETS))
	@for t in $(FUZZ_TARGETS); do \
	  mkdir -p $(ASAN_DIR)/work/$$t $(ASAN_DIR)/crashes/$$t; \
	  echo "== fuzz_$$t for $(FUZZ_SECONDS) s"; \
	  $(ASAN_DIR)/fuzz/fuzz_$$t $(ASAN_DIR)/work/$$t fuzz/corpus/$$t \
	    -max_total_time=$(FUZZ_SECONDS) -timeout=20 -rss_limit_mb=4096 -print_final_stats=1 \
	    -artifact_prefix=$(ASAN_DIR)/crashes/$$t/ 2>$(ASAN_DIR)/fuzz_$$t.log \
	    || { tail -n 60 $(ASAN_DIR)/fuzz_$$t.log; echo "fuzz_$$t failed: see $(ASAN_DIR)/crashes/$$t/"; exit 1; }; \
	  grep -E '^(#[0-9]+.*DONE|stat::number_of_executed_units)' $(ASAN_DIR)/fuzz_$$t.log || true; \
	done

# The soak test of the sweep (tests/soak/soak.py): kill -9 at random moments, disk-full episodes
# on a small tmpfs and concurrent readers, every model byte-identical to an uninterrupted sweep.
# `make soak` goes on for SOAK_SECONDS (3 h); CI runs `make soak-short` (until 4 kills and 2
# disk-full events are survived and one round is compared, about 1 min).
SOAK_SECONDS ?= 10800
soak: build
	/usr/bin/python3 tests/soak/soak.py --cvgnn $(BUILD)/cvgnn --work $(BUILD)/soak --seconds $(SOAK_SECONDS)
soak-short: build
	/usr/bin/python3 tests/soak/soak.py --cvgnn $(BUILD)/cvgnn --work $(BUILD)/soak-short --seconds 0 \
	  --min-kills 4 --min-disk-full 2

# The main job: trains 2x8 invariant and baseline models briefly, compares them with the nominal
# controller on the test episodes, writes results/demo/results.md and figures.
demo: build
	$(BUILD)/cvgnn demo --out results/demo

# `make bench` and `make bench-compare` record their run: the programs' output goes to
# $(BENCH_DIR) / $(COMPARE_DIR), and benchmarks/render_benchmarks_page.py imports it into
# benchmarks/results/<date>-<host>.json and re-renders docs/benchmarks.md (review, then commit
# both). BENCH_ARGS go to every Google Benchmark program (e.g. --benchmark_min_time=0.3).
BENCH_DIR  ?= $(BUILD)/bench
BENCH_HOST ?= $(shell hostname -s)
BENCH_ARGS ?=
RECORD_RUN = /usr/bin/python3 benchmarks/render_benchmarks_page.py --build $(BUILD) --host $(BENCH_HOST)

# A program that fails is reported and left out of the recorded run.
bench: build
	@mkdir -p $(BENCH_DIR); imports=""; \
	for s in core graph nn sim; do \
	  echo "== bench_$$s"; rm -f $(BENCH_DIR)/bench_$$s.json; \
	  if $(BUILD)/benchmarks/bench_$$s --benchmark_out=$(BENCH_DIR)/bench_$$s.json \
	       --benchmark_out_format=json $(BENCH_ARGS); then \
	    imports="$$imports $$s=$(BENCH_DIR)/bench_$$s.json"; \
	  else echo "bench_$$s failed: not recorded"; rm -f $(BENCH_DIR)/bench_$$s.json; fi; \
	done; \
	if [ -n "$$imports" ]; then $(RECORD_RUN) --import $$imports; fi

# cvgnn against PyTorch on the same graphs, weights and inputs (Debian's python3-torch, CPU),
# after checking that both compute the same outputs and gradients. First bench_gemm measures
# this machine's peaks (the GEMM rate of a plain Eigen program and the copy bandwidth) and
# core::matmul against them; the floors in torch_compare.py are computed from those peaks.
COMPARE_DIR ?= $(BUILD)/compare
bench-compare: build
	@dpkg-query -W -f='$${Status}' python3-torch 2>/dev/null | grep -q 'install ok installed' || { \
	  SUDO=""; [ "$$(id -u)" -ne 0 ] && SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq python3-torch; }
	mkdir -p $(COMPARE_DIR)
	$(BUILD)/benchmarks/bench_gemm --peaks $(COMPARE_DIR)/peaks.txt > $(COMPARE_DIR)/gemm.txt; \
	  rc=$$?; cat $(COMPARE_DIR)/gemm.txt; exit $$rc
	$(BUILD)/benchmarks/bench_compare $(COMPARE_DIR)
	{ /usr/bin/python3 benchmarks/torch_compare.py $(COMPARE_DIR) --threads 1 2 \
	    --cvgnn $(BUILD)/benchmarks/bench_compare --budget 0.3 $$(cat $(COMPARE_DIR)/peaks.txt); \
	  echo $$? > $(COMPARE_DIR)/torch_compare.rc; } | tee $(COMPARE_DIR)/torch_compare.txt; \
	  exit $$(cat $(COMPARE_DIR)/torch_compare.rc)
	/usr/bin/python3 benchmarks/numpy_sim.py $(BUILD) | tee $(COMPARE_DIR)/numpy_sim.txt; \
	  grep -q '^| observe' $(COMPARE_DIR)/numpy_sim.txt
	$(RECORD_RUN) --import gemm=$(COMPARE_DIR)/gemm.txt compare=$(COMPARE_DIR)/torch_compare.txt \
	  numpy_sim=$(COMPARE_DIR)/numpy_sim.txt

format:
	clang-format -i $$(git ls-files '*.h' '*.cpp')

clean:
	rm -rf $(BUILD) $(ASAN_DIR) $(CLANG_DIR) $(TSAN_DIR)
