# OPTIMA developer commands. Every target installs what is missing first.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
BUDGET ?= 60m

IMAGE ?= optima:latest
ENGINE ?= $(shell command -v docker >/dev/null && docker info >/dev/null 2>&1 && echo docker || echo podman)

.PHONY: install test test-experiments test-compose image train bench soak clean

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

# Every catalog experiment at a tiny budget through the real services (`make test` runs two of them).
test-experiments: install
	OPTIMA_TEST_EXPERIMENTS=all $(PY) -m pytest -q -k tiny_run tests/test_experiments.py

# The service image (Dockerfile): torch's CPU build staged from this machine's wheels, then `pip install .`.
image:
	@ls deploy/wheelhouse/torch-*.whl >/dev/null 2>&1 || $(PYTHON) -m pip download --quiet --no-deps \
	  -d deploy/wheelhouse "torch==2.13.0+cpu"
	$(ENGINE) build --build-arg SOURCES=$$(tools/sources_digest.sh) -t $(IMAGE) .

# The image, `compose up` of the local profile and the fault drills in it (tests/compose/; needs a container
# engine: ../shared/tools/container-engine.sh sets up podman here).
test-compose: install
	OPTIMA_TEST_COMPOSE=1 $(PY) -m pytest -q -s -p no:cacheprovider tests/compose

train: install
	$(PY) -m optima.cli train --budget $(BUDGET)

bench: install
	$(PY) -m optima.cli bench sim --json
	$(PY) -m optima.cli bench learner --json
	$(PY) -m optima.cli bench inference --json
	$(PY) -m optima.cli bench pipeline --json

# The chaos soak (not in CI): the default run for 60 minutes, a random service killed -9 every 5, a fuzzer
# throughout; runs/soak/soak.json says which checks held (tools/soak.py).
soak: install
	$(PY) tools/soak.py --minutes $(or $(SOAK_MINUTES),60) --every $(or $(SOAK_EVERY),5) --out runs/soak

clean:
	rm -rf $(VENV) runs .pytest_cache
