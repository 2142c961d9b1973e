# Every target creates/uses .venv and installs what it needs; nothing is downloaded at run time.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
PIP     := $(BIN)/python -m pip
STAMP_CORE := $(VENV)/.stamp-core
STAMP_TEST := $(VENV)/.stamp-test
# Test folders, the longest first (seconds on the quiet 2-core VM, two at a time, 2026-12-25:
# esns 772, analysis 624, ksmg 370, search 342, codegen 255, kin 206, cases 187, task 106, the rest
# ≤ 100), so that two at a time do not end with one long folder running alone (the schedule of
# these times ends at 1628 s, as measured: 1629 s; moving codegen up would not shorten it).
LONG_DIRS  := esns analysis ksmg search kin cases task
ALL_DIRS   := $(sort $(dir $(wildcard tests/*/test_*.py)))
FIRST_DIRS := $(foreach d,$(LONG_DIRS),$(filter tests/$(d)/,$(ALL_DIRS)))
TEST_DIRS  := $(FIRST_DIRS) $(filter-out $(FIRST_DIRS),$(ALL_DIRS))

.PHONY: demo test test-all coverage bench lint install install-test clean gpu-bundle docs notebooks c-example

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip

$(STAMP_CORE): pyproject.toml | $(BIN)/python
	$(PIP) install --quiet -e '.[plan,view]'
	touch $@

# torch is pinned and installed first so pytorch-kinematics does not pull a CUDA build. The viewer
# test drives Debian's headless Chromium (chromium + chromium-driver): installed with apt-get when
# missing (CI runs as root on a fresh machine; elsewhere through sudo -n, or a note to install them).
BROWSER_PKGS := chromium chromium-driver
$(STAMP_TEST): pyproject.toml | $(BIN)/python
	@if ! command -v chromium >/dev/null || ! command -v chromedriver >/dev/null; then \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; elif sudo -n true 2>/dev/null; then SUDO="sudo -n"; else SUDO=none; fi; \
	  if [ "$$SUDO" = none ]; then echo "make: apt-get install $(BROWSER_PKGS) (as root) for tests/viewer"; \
	  else $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq \
	    --no-install-recommends $(BROWSER_PKGS); fi; \
	fi
	$(PIP) install --quiet torch==2.13.0
	$(PIP) install --quiet -e '.[test,bench]'
	touch $@ $(STAMP_CORE)

install: $(STAMP_CORE)
install-test: $(STAMP_TEST)

demo: $(STAMP_CORE)
	MPLBACKEND=Agg $(BIN)/jcbp demo --out demo_out

# One pytest process per test folder: a single process that had compiled every folder's functions
# once died in XLA's CPU compiler (segfault compiling MJX's box-box collision, jaxlib 0.10.2) after
# ~20 min; the same tests pass in their own process. Two folders run at a time (JAX compilation,
# which dominates, is mostly single-threaded): each folder's output is printed when it ends, and
# the target fails if any folder fails.
JOBS ?= 2
PYTEST ?= $(BIN)/python -m pytest
RUN_DIRS = printf '%s\n' $(TEST_DIRS) | xargs -P $(JOBS) -I{} sh -c \
	'log=$$(mktemp); $(PYTEST) $(1) -q {} > $$log 2>&1; rc=$$?; echo "== {} (exit $$rc)"; cat $$log; rm -f $$log; exit $$rc'

test: $(STAMP_TEST)
	@$(call RUN_DIRS,-m "not slow")

test-all: export JCBP_TEST_XLA_DEFAULT = 1
test-all: $(STAMP_TEST)
	@$(call RUN_DIRS,)

# Line coverage of `make test` ([tool.coverage] in pyproject.toml; child processes included):
# the total is printed, the per-file table is build/coverage/report.txt
coverage: export COVERAGE_FILE = $(abspath build/coverage/.coverage)
coverage: $(STAMP_TEST)
	rm -rf build/coverage && mkdir -p build/coverage
	-@$(MAKE) --no-print-directory test PYTEST="$(abspath $(BIN))/python -m coverage run -m pytest"
	$(BIN)/python -m coverage combine -q
	$(BIN)/python -m coverage report > build/coverage/report.txt; tail -n 1 build/coverage/report.txt

# ruff check and ruff format --check over the tree ([tool.ruff] in pyproject.toml)
lint: $(STAMP_TEST)
	$(BIN)/python -m ruff check jcbp tests benchmarks examples
	$(BIN)/python -m ruff format --check jcbp tests benchmarks examples

# The documentation site (Sphinx + furo + MyST + myst-nb) into docs/_build/html, every warning an
# error; the notebooks are rendered from their stored outputs (`make notebooks` refreshes them,
# the tests check they are current). tests/docs/test_site.py runs the same build in `make test`.
docs: $(STAMP_TEST)
	$(BIN)/python -m sphinx -W --keep-going -b html docs docs/_build/html
	@echo "open docs/_build/html/index.html"

notebooks: $(STAMP_TEST)
	$(BIN)/python docs/execute_notebooks.py

# The iiwa star controller of 4.3.5-A as a C program (examples/c_controller): jcbp.codegen writes
# the control step's C, gcc builds it with MuJoCo C (the wheel's libmujoco, for M(q)), it runs
# 10 s at 1 kHz against an integrating plant, and compare.py prints JAX's closed loop beside it.
C_OUT := build/c_controller
c-example: $(STAMP_CORE)
	$(BIN)/python examples/c_controller/generate.py --out $(C_OUT)
	$(MAKE) --no-print-directory -C examples/c_controller run OUT=$(CURDIR)/$(C_OUT) \
	  MUJOCO_FLAGS="$$($(BIN)/python examples/c_controller/generate.py --flags)"
	$(BIN)/python examples/c_controller/compare.py $(C_OUT)/summary.json

bench: $(STAMP_TEST)
	$(BIN)/python benchmarks/kin_fk_jacobian.py
	taskset -c 0 $(BIN)/python benchmarks/esns_solve.py

# The wheels that benchmarks/gpu/run.sh carries to a device machine (CPython 3.12, x86-64), into
# the git-ignored .gpu/whl; benchmarks/gpu/README.md says where the two fetched peer sources go.
GPU_PLATFORMS := manylinux_2_28_x86_64 manylinux_2_27_x86_64 manylinux_2_17_x86_64 manylinux2014_x86_64 \
	manylinux1_x86_64 manylinux_2_5_x86_64 any
gpu-bundle: | $(BIN)/python
	mkdir -p .gpu/whl .gpu/src
	grep -v '^#' benchmarks/gpu/wheels.txt | sed 's/ *#.*//' | grep . > .gpu/wheels.txt
	$(PIP) download --quiet --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
	  $(foreach p,$(GPU_PLATFORMS),--platform $(p)) -d .gpu/whl -r .gpu/wheels.txt
	@du -sh .gpu/whl
	@for s in pyroki jaxls; do [ -d .gpu/src/$$s ] || echo "gpu-bundle: .gpu/src/$$s is missing (benchmarks/gpu/README.md): PyRoki will be skipped"; done

clean:
	rm -rf $(VENV) demo_out .pytest_cache .jax_cache docs/_build docs/_notebooks docs/api
