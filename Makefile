# The two set-up commands: `make run` (main job) and `make test` (test suite).
# Both create .venv when it is missing and install the project into it.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.batchlfd-installed

.PHONY: run test clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	@touch $(STAMP)

# Learn + plan the three goals, then batch statistics sized for a 2-core CPU (a few minutes).
run: $(STAMP)
	$(VENV)/bin/batchlfd pipeline --scenario thesis --output out
	$(VENV)/bin/batchlfd stats --scenario thesis --goal goal1,goal2,goal3 --worlds 2 \
		--perturb default --seed 0 --out out/stats.json --force

test: $(STAMP)
	$(VENV)/bin/ruff check batchlfd kernels tui tests benchmarks
	$(PY) -m pytest

clean:
	rm -rf out .pytest_cache
