# Everything runs from .venv, built here from the project's own files.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# the optional compiled hot path (vehicle_agent/accel.py: it lists the modules and checks
# freshness by hash, so depending on every source only costs a rebuild)
ACCEL := vehicle_agent/_accel/sources.json
# Debian's chromium for the browser tests (Playwright drives it; no browser download)
CHROMIUM := /usr/bin/chromium
# both cores: most tests wait on real-time loops, sockets and a browser; a file's tests stay
# together on one worker so that module fixtures (a server, a browser page) start once
XDIST ?= -n 2 --dist loadfile
ACCEL_SRC := $(filter-out vehicle_agent/_accel/%,$(wildcard vehicle_agent/*.py vehicle_agent/*/*.py))

.PHONY: demo test lint typecheck unit bench scenarios clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

$(ACCEL): $(STAMP) $(ACCEL_SRC) vehicle_agent/accel.py
	-$(BIN)/python -m vehicle_agent.accel build

$(CHROMIUM):
	@if [ "$$(id -u)" = 0 ]; then \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; \
	else \
		echo "chromium is missing: run 'sudo apt-get install chromium'" >&2; exit 1; \
	fi

demo: $(STAMP) $(ACCEL)
	$(BIN)/agbot demo --out artifacts/demo

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports  # the layer contracts in pyproject.toml

typecheck: $(STAMP)
	$(BIN)/mypy

unit: $(STAMP) $(ACCEL) $(CHROMIUM)
	AGBOT_REQUIRE_ACCEL=1 $(BIN)/pytest $(XDIST)
	AGBOT_REQUIRE_ACCEL=1 $(BIN)/pytest $(XDIST) -m slow

test: lint typecheck unit

bench: $(STAMP) $(ACCEL)
	$(BIN)/python -m bench.run_all

clean:
	rm -rf $(VENV) artifacts build .pytest_cache .mypy_cache .ruff_cache vehicle_agent/_accel vehicle_agent/_accel__mypyc*
