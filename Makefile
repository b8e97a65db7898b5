# Two commands on a fresh machine: `make demo` and `make test`. Each creates .venv and installs what is
# missing first. torch==2.13.0 is installed before anything that depends on torch (a CPU build on disk).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
# The versions every dependency had when the tests passed and the README's figures were made (`make lock`
# rewrites it). `make install LOCK=` resolves the newest versions pyproject.toml allows instead.
LOCK ?= constraints.txt

.PHONY: demo test install lint bench lock clean

$(STAMP): pyproject.toml $(wildcard $(LOCK))
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q $(if $(LOCK),-c $(LOCK)) -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/tsigl demo

# the tests in one process per core (pytest-xdist): most are single-threaded simulations
test: $(STAMP)
	$(BIN)/python -m pytest -x -n auto

lint: $(STAMP)
	$(BIN)/ruff check tsigl tests benchmarks

bench: $(STAMP)
	$(BIN)/tsigl bench physics --json

# torch is left out: it is pinned on its own above, and its build label (+cpu, +cu…) differs per machine
lock:
	test -x $(BIN)/pip || { echo "make lock: no $(VENV); run make install first"; exit 1; }
	{ echo "# pip constraints: the versions of tsigl's dependencies its tests and figures were made with,"; \
	  echo "# with $$($(BIN)/python --version). Written by \`make lock\`; used by \`make install\`."; \
	  $(BIN)/pip freeze --exclude-editable | grep -v -i -E '^(torch|tsigl)=='; } > constraints.txt

clean:
	rm -rf $(VENV) .pytest_cache
