# msbs: the README's commands. `make demo` runs the strategy comparison, `make test` the test suite;
# both set the workspace up first (make setup is idempotent and quick on a set-up tree).
SHELL := /bin/bash
.DEFAULT_GOAL := help
ENV := source scripts/env.sh &&
PYTEST_ARGS ?=

.PHONY: help setup test demo lint bench clean

help:
	@echo "make setup   create .venv, install ROS 2 Jazzy wheels + deps (pinned), colcon build"
	@echo "make test    run the whole test suite (unit, node, graph, linters)"
	@echo "make demo    run all scenarios through the ROS graph, analyse the bags, write results/report.md"
	@echo "make bench   run the benchmarks: results/performance.json + .md, the README's table"
	@echo "             (quick mode: make bench BENCH_ARGS=--quick)"
	@echo "make clean   remove build/, install/ and results/ (keeps .venv)"

setup:
	@bash scripts/setup.sh

test: setup
	@$(ENV) python -m pytest $(PYTEST_ARGS)

demo: setup
	@$(ENV) python -m msbs_bringup.demo $(DEMO_ARGS)

lint: setup
	@$(ENV) python -m pytest -m linter $(PYTEST_ARGS)

# The README's Performance table is the block that --update-readme rewrites from the run.
bench: setup
	@$(ENV) python benchmarks/run_all.py --update-readme README.md $(BENCH_ARGS)

clean:
	rm -rf build install log results
