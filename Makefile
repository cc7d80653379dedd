# The two set-up commands of the README. Each creates .venv on first use (Python 3.11).
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
DEMO_SECONDS ?= 21

.PHONY: demo demo-ego demo-bus test lint bench

$(BIN)/physpose: pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "needs $(PYTHON) (set PYTHON=...)"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $@

# Training (and the tests that compare PyTorch with the exported ONNX) needs torch: pinned, so that pip
# takes the CPU build rather than several GB of CUDA, and installed before the [train] extra.
$(VENV)/.train: $(BIN)/physpose
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[dev,train]'
	@touch $@

# The main job on bundled defaults: the whole mission (launch/physpose.launch.yaml) on the demo bag (20 s of a
# held-out walk seen by a head camera and a third-person camera; the duration counts from when every node
# is up), one summary screen a second; no router, no device, no network beyond loopback.
demo: $(BIN)/physpose
	$(BIN)/physpose launch physpose.launch.yaml --duration $(DEMO_SECONDS)

# Ego-pose estimation alone, one process (the demo before the whole graph).
demo-ego: $(BIN)/physpose
	$(BIN)/physpose launch ego.launch.yaml --duration $(DEMO_SECONDS)

# The runtime's toy graph: a camera process, a relay and a listener in a container; rates only.
demo-bus: $(BIN)/physpose
	$(BIN)/physpose launch demo.launch.yaml --duration 10

# Two workers (pytest-xdist), a test file per worker at a time: the suite's processes mostly wait on each
# other, so two files at once take about 0.7 of the time on two cores. TEST_WORKERS=0 runs it serially.
TEST_WORKERS ?= 2
test: $(VENV)/.train
	$(BIN)/python -m pytest -q $(if $(filter 0,$(TEST_WORKERS)),,-n $(TEST_WORKERS) --dist loadfile)

# mypy checks the training modules too, so it needs torch's type information: the same venv as the tests.
lint: $(VENV)/.train
	$(BIN)/ruff check physpose nodes tests benchmarks examples docs
	$(BIN)/ruff format --check physpose nodes tests benchmarks examples docs
	$(BIN)/mypy

bench: $(BIN)/physpose
	$(BIN)/python benchmarks/bus.py
