# Two entry points for a fresh machine: `make run` (main job on the embedded default) and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

# abm (what `make run` needs); the test extra and the example plug-in (whose tests run too) for `make test`
# --no-compile: pip would byte-compile every module of numpy, scipy, polars, pyarrow and hydra one by one
# (about 20 s of CPU); `make run` compiles the ones abm imports as it first imports them (it writes them even
# where PYTHONDONTWRITEBYTECODE is set), and `make test` compiles the rest on every core
$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --no-compile -e .
	touch $@

# the two simulation kernels compile into numba's cache in the background meanwhile (tests/warm_kernels.py):
# the test workers then load them instead of each compiling both
$(BIN)/.tested: $(BIN)/.installed examples/strategy_plugin/pyproject.toml
	$(BIN)/python tests/warm_kernels.py events & e=$$!; $(BIN)/python tests/warm_kernels.py stepped & s=$$!; \
	$(BIN)/python -m pip install -q --no-compile -e '.[test]' -e examples/strategy_plugin && \
	$(BIN)/python -m compileall -qq -j 0 $(VENV)/lib abm examples/strategy_plugin; rc=$$?; \
	wait $$e || rc=1; wait $$s || rc=1; exit $$rc
	touch $@

$(BIN)/.notebook: $(BIN)/.tested
	$(BIN)/python -m pip install -q -e '.[test,notebook]'
	touch $@

.PHONY: run test bench notebook
run: $(BIN)/.installed
	env -u PYTHONDONTWRITEBYTECODE $(BIN)/abm run n_seeds=16 sim.duration_s=900

# one test worker more than the cores: many tests wait on processes they start (2 cores: 214 s against 228 s)
test: $(BIN)/.tested
	$(BIN)/python -m pytest -q -x -n $$(( $$(nproc) + 1 )) --dist loadfile tests examples/strategy_plugin/tests

bench: $(BIN)/.installed
	$(BIN)/abm bench

# JupyterLab over notebooks/ (paper_figures, difficulty, strategies), reading ABM_STORE / ABM_CAMPAIGN
notebook: $(BIN)/.notebook
	$(BIN)/jupyter lab --notebook-dir=notebooks $(JUPYTER_ARGS)
