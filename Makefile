# synth: the two commands of README.md, plus maintenance targets.
#   make demo   - set up, generate and simulate the paper's example, write figures (results/paper/)
#   make test   - set up and run the test suite
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: all demo test lint generate bench clean

all: test

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/synth --plant specs/paper.yaml --out results/paper_code --force
	$(VENV)/bin/synth bounds --plant specs/paper.yaml
	$(VENV)/bin/synth simulate --plant specs/paper.yaml --case all --out results/paper

# pytest exits 5 when it collected no test: that is a failure here.
test: $(STAMP) lint
	$(PY) -m pytest -q; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "no tests were collected"; exit 1; fi; exit $$rc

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
	rm -rf results build dist *.egg-info .pytest_cache
