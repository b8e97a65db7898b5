# Two commands on a fresh machine: `make demo` and `make test`. Each creates .venv and installs what is
# missing first. torch==2.13.0 is installed before anything that depends on torch (a CPU build on disk).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: demo test install lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/tsigl demo

test: $(STAMP)
	$(BIN)/python -m pytest -x -q

lint: $(STAMP)
	$(BIN)/ruff check tsigl tests benchmarks

bench: $(STAMP)
	$(BIN)/tsigl bench physics --json

clean:
	rm -rf $(VENV) .pytest_cache
