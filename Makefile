# Set-up and everyday commands. Everything lands in .venv; nothing is installed globally.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: demo test test-other-pythons lint typecheck bench firmware clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed-base: pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e .
	touch $@

$(VENV)/.installed-dev: pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e '.[dev,serial,plot,cluster,rerun,mcap,ros2,gpio,firmata,gym,onnx,serve]' -e examples/03_thirdparty_package -e examples/04_sensor_plugin
	touch $@ $(VENV)/.installed-base

demo: $(VENV)/.installed-base
	$(BIN)/subsume run robots/robot4.yaml

test: $(VENV)/.installed-dev
	$(BIN)/ruff check subsume tests bench examples
	$(BIN)/ruff format --check subsume tests bench examples
	$(BIN)/mypy
	$(BIN)/lint-imports
	sh scripts/install-browser.sh
	sh scripts/install-firmware-tools.sh
	$(BIN)/pytest
	sh scripts/test-other-pythons.sh

# The core and simulator tests on Python 3.12 and 3.13 too (each skipped where absent).
test-other-pythons:
	sh scripts/test-other-pythons.sh

firmware:
	$(MAKE) -C firmware

bench: $(VENV)/.installed-dev
	for b in bench/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) .venv-3.* build dist .pytest_cache .mypy_cache .ruff_cache
