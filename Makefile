# cobotsafe: `make demo` and `make test` each do all set-up on a fresh machine.
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
BUILD := build/cpp
JOBS ?= $(shell nproc)
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
# Debian packages the C++ tests need (GoogleTest, a JSON reader for the shared test vectors).
APT_PACKAGES := cmake ninja-build g++ googletest libgtest-dev nlohmann-json3-dev libusb-1.0-0 chromium

.PHONY: all demo test test-cpp test-cpp-rounds test-python test-long examples bench system-deps python clean

all: python cpp

system-deps:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then echo "installing Debian packages:$$missing"; \
	  $(SUDO) apt-get update -q && $(SUDO) apt-get install -y -q $$missing; fi

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip

# The package with its extension, and the extras tests and tools need (listed in pyproject.toml).
python: $(PY)
	$(PIP) install -q -e ".[test,tools,monitor,view,physics]"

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

# The C++ example in-tree, then against an install through find_package, then the Python example.
examples: cpp python
	$(BUILD)/cobotsafe_example
	cmake --install $(BUILD) --prefix build/install >/dev/null
	cmake -S examples/consumer -B build/consumer -G Ninja -DCMAKE_PREFIX_PATH=$(CURDIR)/build/install >/dev/null
	cmake --build build/consumer
	build/consumer/consumer
	$(PY) examples/minimal.py

test: test-cpp test-cpp-rounds test-python examples

# Long randomized runs (millions of cases): make test-long CASES=1000000
CASES ?= 200000
test-long: cpp python
	COBOTSAFE_CASES=$(CASES) $(BUILD)/cobotsafe_tests --gtest_brief=1
	$(PY) -m pytest -q --runslow --cases $(CASES)

# The paper's validation in simulation, quick version (<= 60 s); the report path is printed.
demo: python
	$(VENV)/bin/cobotsafe reproduce --quick --out demo-out

bench: cpp python
	$(PY) benchmarks/run_all.py

clean:
	rm -rf build _skbuild
