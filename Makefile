# Development tasks. Needs only GNU make and python3 (3.10-3.13); everything else is
# installed into $(VENV) from requirements.txt. No target expects an activated venv.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.stamp
PYTEST_ARGS ?=

# pip prints only errors; a pip configuration naming local indexes that do not exist
# adds "Location ... is ignored" warnings, which are dropped.
PIP := $(BIN)/python -m pip --disable-pip-version-check -q
PIP_FILTER := 2>&1 | { grep -v -e 'is ignored' -e 'because it is not a directory' || true; }

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c

.PHONY: all venv test test-fast demo bench experiments clean

all: test

venv: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg package.xml
	@case "$$(uname -s)-$$(uname -m)" in \
	  Linux-x86_64) ;; \
	  *) echo "warning: the ROS 2 wheels in requirements.txt exist for x86_64 Linux only" >&2 ;; \
	esac
	@if [ ! -x $(BIN)/python ]; then \
	  echo "creating $(VENV) with $$($(PYTHON) --version 2>&1)"; \
	  $(PYTHON) -m venv $(VENV); \
	fi
	@echo "installing requirements into $(VENV) (the first time takes a few minutes and about 850 MB)"
	@$(PIP) install --upgrade pip $(PIP_FILTER)
	@$(PIP) install -r requirements.txt $(PIP_FILTER)
	@PYTHONWARNINGS=ignore $(PIP) install --no-deps --no-build-isolation -e . $(PIP_FILTER)
	@touch $@

# Runs pytest even when ruff finds problems, and fails if either fails.
test: $(STAMP)
	@status=0; \
	echo "+ ruff check ."; \
	$(BIN)/ruff check . || status=$$?; \
	echo "+ pytest test -q $(PYTEST_ARGS)"; \
	$(BIN)/python -m pytest test -q $(PYTEST_ARGS) || status=$$?; \
	exit $$status

# The pure tests only (no process spawns, no colcon, no gcc): a quick check while editing.
test-fast: $(STAMP)
	@status=0; \
	echo "+ ruff check ."; \
	$(BIN)/ruff check . || status=$$?; \
	echo "+ pytest test -q -m 'not slow' $(PYTEST_ARGS)"; \
	$(BIN)/python -m pytest test -q -m "not slow" $(PYTEST_ARGS) || status=$$?; \
	exit $$status

demo: $(STAMP)
	$(BIN)/python -m rcs_planner.tools.demo

bench: $(STAMP)
	$(BIN)/rcs-bench

experiments: $(STAMP)
	$(BIN)/rcs-experiments --out docs

clean:
	rm -rf $(VENV) build install log .pytest_cache .ruff_cache *.egg-info
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
