# Quick start: `make demo` (the main job) and `make test` (the test suite).
# Each target sets itself up: it creates .venv if absent and installs the package with its extras.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup demo test test-slow lint bench clean

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	$(BIN)/python -c "import torch, sys; sys.exit(0 if '+cpu' in torch.__version__ or not torch.cuda.is_available() else 1)"
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/bt-manip demo --out out

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow || [ $$? -eq 5 ]

lint: $(STAMP)
	$(BIN)/ruff check bt_manip sim_world tests
	$(BIN)/mypy bt_manip sim_world

clean:
	rm -rf out build *.egg-info
