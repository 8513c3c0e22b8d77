# Two commands do all the set-up on a fresh machine:
#   make run    install, then run the main job on the simulated conveyor (Ctrl-C to stop)
#   make test   install with the test extras, lint (make lint: ruff and mypy), then run every test
#               (but the training smoke test)
# Training needs PyTorch and Ultralytics (about 6 GB): `make test-train` installs them into a
# venv of their own, .venv-train, and runs the training smoke test there.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
TRAIN_VENV ?= .venv-train
TRAIN_BIN := $(TRAIN_VENV)/bin
ARGS ?=

.PHONY: run lint test test-train bench evaluate snapshot dashboard-screenshot config-docs setup setup-dev \
	setup-train system-deps clean

run: setup
	$(BIN)/parcelorient run $(ARGS)

# ruff and mypy read their settings from pyproject.toml (mypy checks src/)
lint: setup-dev
	$(BIN)/ruff check src tests
	$(BIN)/mypy

test: setup-dev
	$(MAKE) --no-print-directory lint
	$(BIN)/python -m pytest -q $(ARGS)

# the training smoke test, in its own venv (opencv-python-headless only: Ultralytics is installed
# without its dependencies, which would add the GUI build opencv-python over it)
test-train: setup-train
	$(TRAIN_BIN)/python -m pytest -q tests/test_train.py $(ARGS)

bench: setup
	$(BIN)/parcelorient bench --json docs/bench.json

evaluate: setup-dev
	$(BIN)/parcelorient evaluate --suite all --report docs/evaluation --json docs/evaluation/evaluation.json

snapshot: setup
	$(BIN)/parcelorient sim snapshot --scenario default --frame 335 --out docs/snapshot

# the README's picture of the dashboard: the browser tests' screenshot, kept in docs/
dashboard-screenshot: setup-dev
	PARCELORIENT_ARTIFACTS=docs $(BIN)/python -m pytest -q tests/dashboard/test_browser.py

# docs/CONFIG.md, the reference of every config key, made from the config dataclasses' field metadata
config-docs: setup
	$(BIN)/python -m parcelorient.config_doc docs/CONFIG.md

setup: $(VENV)/.installed

setup-dev: $(VENV)/.installed-dev

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e .
	touch $@

# pyrealsense2 needs Debian's libusb-1.0-0; without it the RealSense tests skip (they say why).
# The dashboard's browser tests drive Debian's chromium through Playwright (never a downloaded browser).
$(VENV)/.installed-dev: $(VENV)/.installed
	$(MAKE) --no-print-directory system-deps
	$(BIN)/python -m pip install --quiet -e '.[dev,realsense,eval]'
	touch $@

setup-train: $(TRAIN_VENV)/.installed

$(TRAIN_VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(TRAIN_VENV)
	$(TRAIN_BIN)/python -m pip install --quiet --upgrade pip
	$(TRAIN_BIN)/python -m pip install --quiet -e '.[dev,train]'
	$(TRAIN_BIN)/python -m pip install --quiet --no-deps 'ultralytics>=8.3,<8.5'
	touch $@

system-deps:
	@if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    (apt-get update -qq && apt-get install -y -qq libusb-1.0-0) >/dev/null || echo "warning: could not install libusb-1.0-0"; \
	  else echo "warning: libusb-1.0-0 is missing (apt-get install libusb-1.0-0); RealSense tests will skip"; fi; \
	fi
	@if ! command -v chromium >/dev/null 2>&1; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) >/dev/null \
	      || echo "warning: could not install chromium"; \
	  else echo "warning: chromium is missing (apt-get install chromium); the dashboard's browser tests will skip"; fi; \
	fi

clean:
	rm -rf $(VENV) $(TRAIN_VENV) .pytest_cache .hypothesis .ruff_cache .mypy_cache
