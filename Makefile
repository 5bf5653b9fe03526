# Set-up is part of every target: `make run` and `make test` work on a fresh machine with Python.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test test-all lint format clean-venv

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# torch first, pinned: the CPU build 2.13.0 is local; an unpinned torch pulls a CUDA build.
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

run: $(STAMP)
	WANDB_MODE=offline $(BIN)/python run_all.py

test: $(STAMP)
	WANDB_MODE=offline $(BIN)/python -m pytest -m "not slow and not gpu" -q

test-all: $(STAMP)
	WANDB_MODE=offline $(BIN)/python -m pytest -m "not gpu" -q

lint: $(STAMP)
	$(BIN)/ruff check prediflow tests && $(BIN)/ruff format --check prediflow tests

format: $(STAMP)
	$(BIN)/ruff format prediflow tests && $(BIN)/ruff check --fix prediflow tests
