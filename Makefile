# Set-up is part of every target: `make run` and `make test` work on a fresh machine with Python.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test test-all lint format

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# torch first, pinned: the CPU build 2.13.0 is local; an unpinned torch pulls a CUDA build.
	$(BIN)/python -m pip install -q torch==2.13.0
	# The Optuna sweeper is our own plugin (hydra_plugins/); an older venv's hydra-optuna-sweeper
	# would shadow it.
	$(BIN)/python -m pip uninstall -y -q hydra-optuna-sweeper
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

# The main job, end to end on the embedded simulated study (no download, no account, no GPU):
# dataset summary, then the default run (SwiftDiff distilled from TransFusion, then the PrediFlow
# refiner with robot conditioning, CPU recipe), then pictures of test windows and its tables.
RUN_DIR ?= outputs/main
run: $(STAMP)
	WANDB_MODE=offline $(BIN)/python -m prediflow.data.describe data=hrc_sim
	WANDB_MODE=offline $(BIN)/python train.py experiment=cpu hydra.run.dir=$(RUN_DIR)
	$(BIN)/python -m prediflow.viz $(RUN_DIR)
	$(BIN)/python -m prediflow.report $(RUN_DIR)

# The fast suite (what CI runs, .ci/run): every test not marked slow or gpu. It fails when it
# takes longer than PREDIFLOW_FAST_SUITE_BUDGET_S seconds (default 600; tests/conftest.py).
# One torch thread per test process unless OMP_NUM_THREADS says otherwise: the test models are
# tiny, and several tests start subprocesses, so two threads each only oversubscribe 2 cores.
test: $(STAMP)
	WANDB_MODE=offline OMP_NUM_THREADS=$${OMP_NUM_THREADS:-1} $(BIN)/python -m pytest -m "not slow and not gpu" -q

# Every test that needs no GPU: the fast suite plus the slow end-to-end and training-length ones.
test-all: $(STAMP)
	WANDB_MODE=offline OMP_NUM_THREADS=$${OMP_NUM_THREADS:-1} $(BIN)/python -m pytest -m "not gpu" -q

lint: $(STAMP)
	$(BIN)/ruff check prediflow hydra_plugins tests && $(BIN)/ruff format --check prediflow hydra_plugins tests

format: $(STAMP)
	$(BIN)/ruff format prediflow hydra_plugins tests && $(BIN)/ruff check --fix prediflow hydra_plugins tests
