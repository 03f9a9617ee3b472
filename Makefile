# The user-facing commands. Set-up on a fresh machine is one of:
#   make demo   -- the main job (regenerate if stale, build, simulate, compare, report)
#   make test   -- the test suite (what CI runs)
# Both bootstrap .venv (PyPI) and Debian packages when missing, and are quick
# when already set up.

VENV   := .venv
PY     := $(VENV)/bin/python
BUILD  := build
# The API reference: HTML from the docstrings, every warning an error (tests/test_docs_build.py runs this target).
SPHINXFLAGS := -b html -W --keep-going -q
# FROZEN=1: stop on drift instead of regenerating (default in CI).
FROZEN ?= $(if $(CI),1,0)

.PHONY: all bootstrap demo test generate check harness harness-rig lint bench docs clean help

all: demo

help:
	@echo "make demo      main job: regenerate if stale, build, simulate the paper scenario, compare, report"
	@echo "make test      run the test suite (what CI runs)"
	@echo "make generate  regenerate generated/ from models/"
	@echo "make check     fail if generated/ does not match models/"
	@echo "make harness   build the C harness (equivalence and rig builds) under build/"
	@echo "make lint      ruff over the Python sources"
	@echo "make bench     benchmarks -> BENCHMARKS.md"
	@echo "make docs      the API reference (Sphinx, numpydoc) -> build/docs/index.html"
	@echo "make clean     remove build/ and out/"

bootstrap:
	@tools/bootstrap.sh

generate: bootstrap
	$(PY) -m heli_ptc.codegen generate

check: bootstrap
	$(PY) -m heli_ptc.codegen check

harness: bootstrap
	$(PY) -m heli_ptc.tools.heli build

lint: bootstrap
	$(VENV)/bin/ruff check heli_ptc models codegen tools tests

# Two runs: everything but the real-time tests on every CPU (whole files per worker, long files first), then
# the real-time tests (heli_rig against the wall clock) in one process, alone. Both always run; the first
# failure's exit status is make's.
test: bootstrap
	@rc=0; \
	$(PY) -m pytest -n auto --dist loadfile --no-loadscope-reorder -m "not realtime" || rc=$$?; \
	$(PY) -m pytest -m realtime || { r=$$?; [ $$rc -ne 0 ] || rc=$$r; }; \
	exit $$rc

demo: bootstrap
	$(PY) -m heli_ptc.tools.heli demo $(if $(filter 1,$(FROZEN)),--frozen,)

bench: bootstrap
	$(PY) -m heli_ptc.tools.heli bench

docs: bootstrap
	$(PY) -m sphinx $(SPHINXFLAGS) docs $(BUILD)/docs
	@echo "docs: $(BUILD)/docs/index.html"

clean:
	rm -rf $(BUILD) out
