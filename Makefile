# Fresh machine: `make demo` or `make test` (each sets up .venv first; see tools/setup_env.sh).
VENV_BIN := .venv/bin
REAL_SEQUENCE := ../shared/data/360sdnet_realworld/room
DEMO_SEQUENCE := $(if $(wildcard $(REAL_SEQUENCE)/calib.yaml),$(REAL_SEQUENCE),sequences/sample)
DEMO_CMD := $(VENV_BIN)/omnivo info $(DEMO_SEQUENCE)

.PHONY: setup test demo

setup:
	tools/setup_env.sh

test: setup
	$(VENV_BIN)/python -m pytest

demo: setup
	$(DEMO_CMD)
