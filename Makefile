# cobotsafe: `make demo` and `make test` each do all set-up on a fresh machine.
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
BUILD := build/cpp
JOBS ?= $(shell nproc)
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
# Debian packages the C++ tests need (GoogleTest, a JSON reader for the shared test vectors); stress-ng loads
# the CPUs for test-load.
APT_PACKAGES := cmake ninja-build g++ googletest libgtest-dev nlohmann-json3-dev libusb-1.0-0 chromium stress-ng

.PHONY: all demo test test-cpp test-cpp-rounds test-python test-simd-paths test-load test-long test-reference-long examples bench system-deps python clean

all: python cpp

system-deps:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then echo "installing Debian packages:$$missing"; \
	  $(SUDO) apt-get update -q && $(SUDO) apt-get install -y -q $$missing; fi

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip

# The package with its extension, and the extras tests and tools need (listed in pyproject.toml). Installed again
# only when what the install builds or resolves changed (the C++ sources, the build files, the dependencies): the
# Python sources are an editable install, read in place. A pip install checks every dependency and sets up an
# isolated build even when nothing changed (50 s on 2 cores), which a warm `make demo` should not pay.
PY_STAMP := $(VENV)/.cobotsafe-installed
PY_INPUTS := pyproject.toml CMakeLists.txt $(shell find include src/core bindings -type f 2>/dev/null)
python: $(PY_STAMP)
$(PY_STAMP): $(PY) $(PY_INPUTS)
	$(PIP) install -q -e ".[test,robots,human,sim,monitor,geometry,view,physics,campaign]"
	touch $@

cpp: system-deps
	cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release \
	  -DCOBOTSAFE_BUILD_TESTS=ON -DCOBOTSAFE_BUILD_EXAMPLES=ON -DCOBOTSAFE_BUILD_BENCHMARKS=ON >/dev/null
	cmake --build $(BUILD) -j $(JOBS)

test-cpp: cpp
	$(BUILD)/cobotsafe_tests --gtest_brief=1

# The kernel's tests again with the batched Newton searches cut off after 2 rounds, so that the path that finishes
# them one pair at a time (newton_minimum) is taken for real (no benchmark scene reaches the 40 rounds).
ROUNDS_BUILD := build/cpp-rounds2
test-cpp-rounds: system-deps
	cmake -S . -B $(ROUNDS_BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release -DCOBOTSAFE_BUILD_TESTS=ON \
	  -DCMAKE_CXX_FLAGS=-DCOBOTSAFE_NEWTON_ROUNDS=2 >/dev/null
	cmake --build $(ROUNDS_BUILD) -j $(JOBS) --target cobotsafe_tests
	$(ROUNDS_BUILD)/cobotsafe_tests --gtest_brief=1 \
	  --gtest_filter='RatioEnds.*:Kernel*:Invariants.*:TestVectors.*:RankDeficientMass.*:NearTheAxis.*'

test-python: python
	$(PY) -m pytest -q

# A slice of the Python suite under CPU load (issue 19: a verdict must not depend on how busy the machine is):
# 2 stress-ng workers a core and one more (load about 6 on 2 cores with the tests, as in the report), stopped
# however the tests end (trap), bounded in time by stress-ng's own --timeout and by timeout(1) on the tests
# (a guard against a hang: the slice takes about 3 minutes under that load on 2 cores). The slice: the
# monitor, replay, recording and live tests, whose outputs once depended on compute time, and a sample of
# the kernel's.
LOAD_WORKERS ?= $(shell echo $$((2 * $$(nproc) + 1)))
LOAD_TIMEOUT ?= 420
LOAD_TESTS := tests/python/test_monitor.py tests/python/test_replay.py tests/python/test_recording.py \
  tests/python/test_live.py tests/python/test_cloud_load.py tests/python/test_rtde.py \
  tests/python/test_vectors.py tests/python/test_kernel_threads.py -k "not brute_force and not simbag_command"
test-load: python system-deps
	@stress-ng --cpu $(LOAD_WORKERS) --timeout $$(($(LOAD_TIMEOUT) + 30))s --quiet & load=$$!; \
	trap 'kill $$load 2>/dev/null; wait $$load 2>/dev/null' EXIT INT TERM; \
	echo "test-load: $(LOAD_WORKERS) stress-ng workers on $$(nproc) cores"; \
	timeout -s INT -k 10 $(LOAD_TIMEOUT) $(PY) -m pytest -q -p no:cacheprovider --durations=10 $(LOAD_TESTS); rc=$$?; \
	echo "test-load: load average over the last minute $$(cut -d' ' -f1 /proc/loadavg)"; exit $$rc

# The kernel's C++ suite and its Python vector and boundary tests again on every other SIMD path this CPU has
# (COBOTSAFE_SIMD; test-cpp and test-python ran the best one); the paths the CPU lacks are named, not run.
SIMD_PY_TESTS := tests/python/test_vectors.py tests/python/test_zone_boundaries.py tests/python/test_reference.py \
  tests/python/test_invariants.py
test-simd-paths: cpp python
	@best=$$($(PY) -c "import cobotsafe; print(cobotsafe.best_simd_path())"); \
	have=$$($(PY) -c "import cobotsafe; print(' '.join(cobotsafe.available_simd_paths()))"); \
	for p in portable avx2 avx512; do \
	  case " $$have " in *" $$p "*) ;; *) echo "SIMD path $$p: not on this CPU, not run"; continue;; esac; \
	  if [ "$$p" = "$$best" ]; then echo "SIMD path $$p: the default run's"; continue; fi; \
	  echo "SIMD path $$p:"; \
	  COBOTSAFE_SIMD=$$p $(BUILD)/cobotsafe_tests --gtest_brief=1 || exit 1; \
	  COBOTSAFE_SIMD=$$p $(PY) -m pytest -q -p no:cacheprovider $(SIMD_PY_TESTS) || exit 1; \
	done

# The C++ example in-tree, then against an install through find_package, then the Python example.
examples: cpp python
	$(BUILD)/cobotsafe_example
	cmake --install $(BUILD) --prefix build/install >/dev/null
	cmake -S examples/consumer -B build/consumer -G Ninja -DCMAKE_PREFIX_PATH=$(CURDIR)/build/install >/dev/null
	cmake --build build/consumer
	build/consumer/consumer
	$(PY) examples/minimal.py

test: test-cpp test-cpp-rounds test-python test-simd-paths examples test-load

# Long randomized runs (millions of cases): make test-long CASES=1000000
CASES ?= 200000
test-long: cpp python
	COBOTSAFE_CASES=$(CASES) $(BUILD)/cobotsafe_tests --gtest_brief=1
	$(PY) -m pytest -q --runslow --cases $(CASES)

# The parser fuzz tests (tests/python/test_fuzz_*.py, docs/fuzzing.md) with FUZZ_EXAMPLES examples per target
# (make test runs them at their own bounded counts, about 40 s); Hypothesis' statistics per target at the end.
FUZZ_EXAMPLES ?= 5000
.PHONY: fuzz-long
fuzz-long: python
	$(PY) -m pytest -q -p no:cacheprovider --fuzz-examples $(FUZZ_EXAMPLES) --hypothesis-show-statistics \
	  tests/python/test_fuzz_messages.py tests/python/test_fuzz_bags.py tests/python/test_fuzz_files.py

# The exact solver against the brute-force reference on REFERENCE_CASES random scenes of each of its 12 variants
# (criterion x radius x human mass; 833,334 each: 10^7 in all), one shard a core, then BOUNDARY_CASES scenes of
# points at the zones' exact boundaries (about 150 point checks each).
REFERENCE_CASES ?= 833334
BOUNDARY_CASES ?= 200000
test-reference-long: cpp
	@for s in $$(seq 0 $$(($(JOBS) - 1))); do \
	  GTEST_TOTAL_SHARDS=$(JOBS) GTEST_SHARD_INDEX=$$s COBOTSAFE_CASES=$(REFERENCE_CASES) $(BUILD)/cobotsafe_tests \
	    --gtest_brief=1 --gtest_filter='Kernel/RandomScenes.AgreeWithReference/*' & \
	done; rc=0; for j in $$(jobs -p); do wait $$j || rc=1; done; [ $$rc = 0 ] || exit 1; \
	COBOTSAFE_CASES=$(BOUNDARY_CASES) $(BUILD)/cobotsafe_tests --gtest_brief=1 --gtest_filter='ZoneBoundary.*'

# The paper's validation in simulation, quick version (<= 30 s from a warm venv on 2 cores): the certified setup, the
# paper's own assumptions and the paper's with the person at natural speed, side by side; the report path is printed.
demo: python
	$(VENV)/bin/cobotsafe reproduce --quick --out demo-out

bench: cpp python
	$(PY) benchmarks/run_all.py

clean:
	rm -rf build _skbuild
