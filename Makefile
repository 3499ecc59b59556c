# Two entry points, each doing its own set-up on a fresh Debian 12 machine with Python 3.11:
#   make demo   - spray the bundled example row in simulation and write the report to out/demo
#   make test   - lint, type-check and run every test
# The virtual environment is made from Debian's /usr/bin/python3 (with system site packages, so the
# ROS adapter can see Debian's rospy) when it exists, else from python3 on PATH.
PYTHON ?= $(shell test -x /usr/bin/python3 && echo /usr/bin/python3 || echo python3)
VENV ?= .venv
BIN := $(VENV)/bin
ROW ?= examples/rows/paper_row.yaml
OUT ?= out/demo

.PHONY: demo test test-fast lint bench venv clean

$(BIN)/.installed: pyproject.toml
	@if ! $(PYTHON) -c "import venv, ensurepip" 2>/dev/null; then \
	  echo "installing python3-venv (needs root)"; apt-get update -qq && apt-get install -y -qq python3-venv; fi
	$(PYTHON) -m venv --system-site-packages $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[test]"
	@touch $@

venv: $(BIN)/.installed

demo: venv
	$(BIN)/vinespray run $(ROW) --out $(OUT)

lint: venv
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/ruff format --check src tests benchmarks examples
	$(BIN)/mypy

test: lint
	$(BIN)/python -m pytest -q

test-fast: venv
	$(BIN)/python -m pytest -q -m "not slow and not ros"

bench: venv
	$(BIN)/vinespray bench mpc
	$(BIN)/vinespray bench tsc

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache
