# Two set-up commands a user types (README): `make demo` and `make test`.
# Everything lives in a local virtual environment, .venv/, made on first use.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# The CPU build of torch, installed before the project so that the project's own
# `torch>=2.3` is already satisfied and pip never fetches a multi-GB CUDA build.
TORCH_SPEC ?= torch==2.13.0
PYTEST_ARGS ?=

.PHONY: demo test lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

# A desk install: the stack plus the stand-ins (`hil`) and the review (`review`). A drone
# installs the bare package (`pip install .`): only what flies.
$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet "$(TORCH_SPEC)"
	$(BIN)/pip install --quiet -e '.[hil,review]'
	touch $@

# The test set-up adds the development tools, training (`train`) and Ray (`ray`), so the
# suite runs `a3d study --executor ray` against a local head node.
$(VENV)/.installed-dev: $(VENV)/.installed
	$(BIN)/pip install --quiet -e '.[dev,ray]'
	touch $@

## demo: install, then fly the main job on the embedded defaults: a HIL flight of campus
demo: $(VENV)/.installed
	$(BIN)/a3d hil run

## test: install, lint, type-check and run the fast test suite
test: $(VENV)/.installed-dev lint
	@# pytest exits 5 when it collected nothing: a suite that ran no test has not passed.
	@$(BIN)/python -m pytest $(PYTEST_ARGS); rc=$$?; \
	  if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; fi; exit $$rc

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

## bench: the benchmarks whose numbers the docs quote (minutes; best on a quiet machine)
BENCHES := bench_model bench_renderer bench_env bench_policy bench_allocator bench_edge \
	bench_idle_worker bench_setpoints bench_autopilot bench_autopilot_mavsdk_traps \
	bench_flight bench_pilot bench_study
bench: $(VENV)/.installed-dev
	@for b in $(BENCHES); do echo "== bench/$$b.py"; $(BIN)/python bench/$$b.py || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info
