# synth: the two commands of README.md, plus maintenance targets.
#   make demo   - set up, generate and simulate the paper's example, write figures (results/paper/)
#   make test   - set up and run the test suite but its slow tests (the development default)
#   make test-all - set up, build the docs and run the whole test suite (what CI runs, through .ci/run)
#   make docs   - build the documentation site in docs/_build/html, warnings as errors
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: all demo test test-all lint docs generate bench clean

all: test

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@# An editable install leaves synth's own modules uncompiled; where PYTHONDONTWRITEBYTECODE is
	@# set, every run compiled them again (0.3 s of CPU a command, measured).
	$(PY) -m compileall -q synth synth_launcher.py > /dev/null
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/synth --plant specs/paper.yaml --out results/paper_code --force
	$(VENV)/bin/synth bounds --plant specs/paper.yaml
	$(VENV)/bin/synth simulate --plant specs/paper.yaml --case all --out results/paper

# The tests run in JOBS processes (pytest-xdist), each test file whole in one of them
# (--dist loadfile: a file's module fixtures are made once, and a file's tests that watch the
# machine's processes see no other test of their file run beside them). JOBS=0 runs them all in
# this process. Three on two cores: many tests wait (timeouts, QEMU, DDS, child processes), and a
# third process fills those waits (measured: 514 s against 594 s of pytest for the same tree, at
# load 3; docs/test-durations.md).
JOBS ?= 3
# pytest exits 5 when it collected no test (or deselected every one): that is a failure here.
define pytest
	$(PY) -m pytest -q -n $(JOBS) --dist loadfile --durations=30 $(1); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "no tests were collected"; exit 1; fi; exit $$rc
endef

# The tests marked slow (pyproject.toml) are left out here; test-all runs every test.
test: $(STAMP) lint
	$(call pytest,-m "not slow")

test-all: $(STAMP) lint docs
	$(call pytest,)

# The documentation site (docs/_build/html). Warnings are errors (-W), every one is reported
# (--keep-going), and -E rereads every page so that a warning of an unchanged page is not hidden
# by the cache. The references of docs/ are written from synth's tables during the build.
docs: $(STAMP)
	$(VENV)/bin/sphinx-build -W --keep-going -E -q -b html docs docs/_build/html

# Rewrite generated/ from specs/ (each folder's manifest names its spec and order).
# ruff and mypy, configured in pyproject.toml; part of `make test`.
lint: $(STAMP)
	$(VENV)/bin/ruff check synth tests benchmarks synth_launcher.py
	$(VENV)/bin/mypy

generate: $(STAMP)
	$(PY) -m pytest -q tests/test_golden.py --update-golden

bench: $(STAMP)
	$(PY) benchmarks/derive.py
	$(PY) benchmarks/codegen.py
	$(PY) benchmarks/simulate.py
	$(PY) benchmarks/sampled.py

clean:
	rm -rf results build dist *.egg-info .pytest_cache docs/_build docs/_generated
