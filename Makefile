# Front door: `make demo` runs the node set, `make test` runs every test. Both set themselves up.
SHELL := bash
.SHELLFLAGS := -e -o pipefail -c
.DEFAULT_GOAL := help

PYTEST_ARGS ?=
# the ROS setup scripts read unset variables, so no -u here; scripts/env.sh does the sourcing
ENV := source scripts/env.sh

.PHONY: help setup build test demo bench

help:
	@echo "make setup   create .venv (Python 3.11, pinned packages) and build ros2_ws (idempotent)"
	@echo "make test    set up, then run every test (extra pytest arguments: PYTEST_ARGS='-k name -x')"
	@echo "make demo    set up, then run the node set and show the live health state"
	@echo "make bench   set up, then print the performance figures as JSON"
	@echo "afterwards:  source .venv/bin/activate && source ros2_ws/install/setup.bash"

setup:
	scripts/setup_env.sh

# force a colcon build even when its inputs look unchanged
build:
	EHAFDI_FORCE_BUILD=1 scripts/setup_env.sh

test: setup
	$(ENV) && python -m pytest tests $(PYTEST_ARGS)

demo: setup
	scripts/demo.sh

bench: setup
	$(ENV) && ehafdi-bench
