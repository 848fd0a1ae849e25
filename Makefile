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

run: $(STAMP)
	$(VENV)/bin/batchlfd pipeline --scenario thesis --output out

test: $(STAMP)
	$(PY) -m pytest

clean:
	rm -rf out .pytest_cache
