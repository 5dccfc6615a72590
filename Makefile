# armcal: two commands do everything on a fresh machine.
#   make run    -- create .venv, install armcal, run the main job on the built-in default scenario
#   make test   -- create .venv, install armcal with test extras, run the fast test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= out

.PHONY: run test test-slow mutate bench lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test,dev]'
	@# an editable install leaves armcal's sources uncompiled: byte-compile them once, as pip
	@# does for an installed package (every command then starts ~0.2 s sooner where
	@# PYTHONDONTWRITEBYTECODE is set; a changed file is recompiled, never run stale)
	$(BIN)/python -m compileall -q $(CURDIR)/calib $(CURDIR)/models $(CURDIR)/sim \
	    $(CURDIR)/scenarios $(CURDIR)/src $(CURDIR)/benchmarks
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/armcal demo --out $(OUT)

# the fast tests on two processes (pytest-xdist; TEST_WORKERS=1 for one)
TEST_WORKERS ?= 2
test: $(STAMP)
	OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 $(BIN)/python -m pytest -n $(TEST_WORKERS)

test-slow: $(STAMP)
	OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 $(BIN)/python -m pytest -m slow

# applies the mutations of tools/mutations.py one by one to a copy of the package, each against
# the fast tests that must catch it; last line "mutations: N, survived: S" (docs/testing.md)
mutate: $(STAMP)
	$(BIN)/python -m tools.mutate

bench: $(STAMP)
	$(BIN)/python -m benchmarks

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) $(OUT) build *.egg-info
