# Entry points of ros2_residual_ik (see README.md).
#   make run    set up the environment, start the node, solve the paper's example through
#               the service, keep the node running until Ctrl-C
#   make test   set up the environment, run the test suite
#   make bench  set up the environment, run the IK benchmark (BENCH_ARGS=--quick for a
#               short run)
#   make lint   ruff over the whole tree (ruff.toml)
VENV ?= .venv
PYTHON := $(VENV)/bin/python
BENCH_ARGS ?=

export VENV

.PHONY: setup run test bench lint clean

setup:
	@bash scripts/setup_env.sh

run: setup
	@SKIP_SETUP=1 bash scripts/run_demo.sh

test: setup
	$(PYTHON) -m pytest -q

lint: setup
	@$(PYTHON) -m ruff --version >/dev/null 2>&1 || $(PYTHON) -m pip install --quiet ruff
	$(PYTHON) -m ruff check .

bench: setup
	$(PYTHON) bench/ik_bench.py $(BENCH_ARGS)

# Removes the CMake build of the interface package and colcon's folders; the venv stays.
clean:
	rm -rf build/venv-cmake install log
