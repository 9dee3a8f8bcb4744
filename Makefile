# Fresh machine: `make demo` or `make test` (each sets up .venv first; see tools/setup_env.sh).
VENV_BIN := .venv/bin
DEMO_CMD := $(VENV_BIN)/omnivo demo
# Idle OpenMP threads spinning on a small shared CPU slow torch several-fold.
export OMP_WAIT_POLICY ?= PASSIVE

.PHONY: setup test test-wheel demo

setup:
	tools/setup_env.sh

# The whole suite: every test, then the wheel's own (tests/distribution: one build, one venv).
test:
	tools/setup_env.sh --test
	$(VENV_BIN)/python -m pytest
	$(VENV_BIN)/python -m pytest -m wheel

# Build the sdist and wheel, install the wheel in a new venv and run it there (tests/distribution).
test-wheel: setup
	$(VENV_BIN)/python -m pytest -m wheel

demo: setup
	$(DEMO_CMD)
