# Two entry points: `make demo` (AFTI-16 closed loop + report) and `make test` (the whole suite).
# `make mutation` (hours; never part of `make test` or CI) runs the mutation tests of docs/testing.md.
# Both create .venv when missing and reinstall only when pyproject.toml changes.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
HASH := $(shell sha1sum pyproject.toml | cut -c1-12)
RUNTIME_STAMP := $(VENV)/.runtime-$(HASH)
TEST_STAMP := $(VENV)/.test-$(HASH)
BENCH_STAMP := $(VENV)/.bench-$(HASH)
MUTATION_STAMP := $(VENV)/.mutation-$(HASH)
OUT ?= out

.PHONY: demo test bench mutation clean

$(BIN)/python:
	$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "recede needs Python >= 3.11"'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(RUNTIME_STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(TEST_STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(RUNTIME_STAMP) $@

demo: $(RUNTIME_STAMP)
	$(BIN)/recede run examples/afti16.toml --out $(OUT)/afti16
	@echo "report: $(OUT)/afti16/report.html"

# The numerically sensitive tests (marker `numerics`) once more on other numerical paths of this machine:
# OpenBLAS's Sandybridge kernels (no FMA) on one thread, NumPy without its AVX2/FMA3 loops (docs/testing.md).
ifeq ($(shell uname -m),x86_64)
NUMERICS_ENV ?= NPY_DISABLE_CPU_FEATURES=X86_V3 OPENBLAS_CORETYPE=Sandybridge OPENBLAS_NUM_THREADS=1
else
NUMERICS_ENV ?= OPENBLAS_NUM_THREADS=1
endif

test: $(TEST_STAMP)
	$(BIN)/lint-imports
	$(BIN)/python -m mypy src/recede
	$(BIN)/python -m pytest -q
	env $(NUMERICS_ENV) $(BIN)/python -m pytest -q -m numerics

$(BENCH_STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	touch $(RUNTIME_STAMP) $(TEST_STAMP) $@

bench: $(BENCH_STAMP)
	$(BIN)/recede bench --json $(OUT)/bench.json

$(MUTATION_STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[test,mutation]'
	touch $(RUNTIME_STAMP) $(TEST_STAMP) $@

# Mutation testing with mutmut over the groups of mutation.toml (results in $(OUT)/mutation/<group>).
# GROUPS="formulation tube" runs some groups only; FRESH=1 discards earlier results instead of resuming.
mutation: $(MUTATION_STAMP)
	$(BIN)/python tests/mutation/run.py $(GROUPS) --out $(OUT)/mutation $(if $(FRESH),--fresh)

clean:
	rm -rf $(VENV) $(OUT) build src/*.egg-info
