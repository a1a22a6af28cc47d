# The README's two commands. Both create .venv and install the project first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
export MUJOCO_GL ?= egl

.PHONY: run test test-fast bench bench-stabilizers clean mutants check-viewer

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[test]"
	touch $@

run: $(BIN)/.installed
	$(BIN)/ptz-twin run boat

test: $(BIN)/.installed
	CI=$${CI:-1} $(BIN)/python -m pytest -q

test-fast: $(BIN)/.installed   # unit + integration tiers (no slow regression tier)
	CI=$${CI:-1} $(BIN)/python -m pytest -q -m "not slow"

mutants: $(BIN)/.installed   # curated mutation check (slow, not in `make test`): docs/mutants.md
	CI=$${CI:-1} $(BIN)/python tests/mutation/mutants.py $(MUTANTS_ARGS)

check-viewer: $(BIN)/.installed   # by hand when the recording changes (docs/viewer.md): rerun's web viewer in headless Chromium (apt-get install chromium), ~2-3 min
	$(BIN)/python tests/viewer/check_viewer.py $(CHECK_VIEWER_ARGS)

bench: $(BIN)/.installed
	$(BIN)/python bench/bench_realtime.py
	$(BIN)/python bench/bench_controllers.py
	$(BIN)/python bench/bench_gym.py

bench-stabilizers: $(BIN)/.installed   # every controller x the stabilization scenarios, seeds 0-4 (~8 min on 2 cores)
	$(BIN)/python bench/bench_stabilizers.py

clean:
	rm -rf $(VENV) runs build *.egg-info
