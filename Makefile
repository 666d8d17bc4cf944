# Two entry points for a fresh clone: `make demo` (main job) and `make test` (test suite).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

export RERUN_STRICT ?= 1
export RERUN_TELEMETRY_ENABLED ?= false

.PHONY: setup demo test lint bench docs clean

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c constraints.txt torch
	$(BIN)/pip install -q -c constraints.txt -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/slamirl reproduce --quick --out logs/quick

# Two pytest-xdist workers, one per core here. loadfile runs each test file whole on one worker: a module's
# fixtures are built once (test_ray.py's one local Ray instance, test_failures.py's collection and models).
# Files go out in collection order, the longest first (tests/conftest.py), not by their number of tests.
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(STAMP)
	for b in scripts/bench_*.py; do [ $$b = scripts/bench_navigation.py ] || $(BIN)/python $$b || exit 1; done
	@# The decision benchmark needs learnt models: those of the full reproduction.
	if [ -f logs/full/irl/summary.json ]; then $(BIN)/python scripts/bench_navigation.py; \
	else echo "bench_navigation.py skipped: run slamirl reproduce --profile full --out logs/full first"; fi

docs: $(STAMP)
	@# docs/results.md and the README's results table, from docs/results/*_report.json
	$(BIN)/python scripts/write_results_docs.py

clean:
	rm -rf $(VENV) build *.egg-info
