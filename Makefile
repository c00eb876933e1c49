# The README's two commands: `make demo` and `make test`. Both are idempotent.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEVSTAMP := $(VENV)/.installed-dev
export PYTENSOR_FLAGS ?= base_compiledir=$(CURDIR)/.cache/pytensor
export MPLBACKEND ?= Agg
# Python's own default: a module is compiled once and its bytecode kept. Where the shell
# sets PYTHONDONTWRITEBYTECODE, every process (each pytest worker, notebook kernel and
# command run by a test) would compile all of PyMC, ArviZ and SciPy from source again
# (about 11 s of CPU each on 2 cores)
unexport PYTHONDONTWRITEBYTECODE

.PHONY: demo test lint format data notebooks clean wheel-check

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# --no-compile: no bytecode for the whole dependency tree (about half of the install
# time); Python compiles the modules that are imported, on their first import
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --no-compile --quiet -e .
	@touch $@

$(DEVSTAMP): pyproject.toml $(STAMP)
	$(BIN)/python -m pip install --no-compile --quiet -e ".[dev]"
	@touch $@

demo: $(STAMP)
	$(BIN)/motionpatterns demo

test: $(DEVSTAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	@mkdir -p .cache
	# one pool for the tests and the executed notebooks (listed first: the longest items
	# start first and the short tests fill in around them); mypy and the wheel check,
	# one process each, run beside it, their output shown when they end
	@PYTHON=$(BIN)/python .ci/wheel-check >.cache/wheel-check.log 2>&1 & wheel=$$!; \
	$(BIN)/python -m mypy >.cache/mypy.log 2>&1 & types=$$!; \
	$(BIN)/python -m pytest -n auto --durations=30 --nbmake notebooks tests; tests=$$?; \
	wait $$types; types=$$?; echo "$(BIN)/python -m mypy"; cat .cache/mypy.log; \
	wait $$wheel; wheel=$$?; echo ".ci/wheel-check"; cat .cache/wheel-check.log; \
	test $$tests = 0 && test $$types = 0 && test $$wheel = 0

# The package as a user gets it: a wheel installed into a fresh virtual environment,
# `python -m motionpatterns --help` and `motionpatterns demo` run in an empty folder.
wheel-check: $(BIN)/python
	PYTHON=$(BIN)/python .ci/wheel-check

lint: $(DEVSTAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/python -m mypy

format: $(DEVSTAMP)
	$(BIN)/ruff format src tests benchmarks
	$(BIN)/ruff check --fix src tests benchmarks

# Execute the notebooks in place, so that they are stored with their outputs and figures.
notebooks: $(DEVSTAMP)
	cd notebooks && ../$(BIN)/jupyter-execute --inplace *.ipynb

# Regenerate the embedded data set bit-identically.
data: $(STAMP)
	$(BIN)/motionpatterns simulate --out data/embedded --format netcdf

clean:
	rm -rf $(VENV) .cache .pytest_cache
