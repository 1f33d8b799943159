# Two entry points for a fresh machine: `make run` (main job on the embedded default) and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $@

.PHONY: run test bench
run: $(BIN)/.installed
	$(BIN)/abm run n_seeds=16 sim.duration_s=900

test: $(BIN)/.installed
	$(BIN)/python -m pytest -q -x

bench: $(BIN)/.installed
	$(BIN)/abm bench
