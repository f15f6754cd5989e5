# Quick start: `make demo` and `make test` on a fresh machine with Python 3.11.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
DEMO_SCENARIO ?= paper-s1
DEMO_OUT ?= out/demo

.PHONY: demo test lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

$(VENV)/.installed: $(BIN)/python pyproject.toml
	$(BIN)/pip install --quiet -e '.[viz]'
	touch $@

$(VENV)/.installed-dev: $(BIN)/python pyproject.toml
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $@

demo: $(VENV)/.installed
	$(BIN)/mrpp-mj run $(DEMO_SCENARIO) --out $(DEMO_OUT) --figure $(DEMO_OUT)/run.png
	$(BIN)/mrpp-mj plan $(DEMO_SCENARIO) --figure $(DEMO_OUT)/plan.png
	@echo "Outputs are in $(DEMO_OUT)/ (summary.json, trajectory.npz, events.jsonl, plan.json, scenario.yaml, run.png, plan.png)"

test: $(VENV)/.installed-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -q

# VisiLibity (a bench peer) builds only with swig present and without build isolation
$(VENV)/.installed-bench: $(VENV)/.installed-dev
	$(BIN)/pip install --quiet swig setuptools wheel
	PATH="$(abspath $(BIN)):$$PATH" $(BIN)/pip install --quiet --no-build-isolation visilibity
	touch $@

bench: $(VENV)/.installed-bench
	$(BIN)/python bench/visibility.py
	$(BIN)/python bench/planner.py
	$(BIN)/python bench/simulation.py
	$(BIN)/python bench/faults.py

clean:
	rm -rf $(VENV) out build *.egg-info
