# OPTIMA developer commands. Every target installs what is missing first.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
BUDGET ?= 60m

.PHONY: install test train bench clean

install: $(STAMP)

# requirements.lock pins every package for this machine (torch 2.13.0, the CPU build on local disk);
# pyproject.toml declares the looser ranges users install against.
$(STAMP): requirements.lock pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.lock
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

test: install
	$(PY) -m pytest -q

train: install
	$(PY) -m optima.cli train --budget $(BUDGET)

bench: install
	$(PY) -m optima.cli bench sim --json
	$(PY) -m optima.cli bench pipeline --json

clean:
	rm -rf $(VENV) runs .pytest_cache
