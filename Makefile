# Two commands do everything on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup test test-fast lint demo bench clean

setup: $(STAMP)

# [dev] is every extra (sim, train, ray, robot: pyproject.toml) and the test tools.
$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip==26.3
	$(PY) -m pip install --quiet -c constraints.txt -e ".[dev]"
	@touch $@

LINTED := spotbench tests scripts benchmarks

test: setup lint
	$(PY) -m pytest -q

lint: setup
	$(VENV)/bin/ruff check $(LINTED)
	$(VENV)/bin/ruff format --check $(LINTED)
	$(VENV)/bin/mypy

test-fast: setup
	$(PY) -m pytest -q -m "not slow"

demo: setup
	$(VENV)/bin/spotbench walk --episodes 1 --gif demo/walk.gif
	$(VENV)/bin/spotbench study --preset quick --out demo/quick-study

bench: setup
	$(VENV)/bin/spotbench bench

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
