# The two commands of the README: `make test` and `make sweep` (a later issue).
# Each creates .venv and installs what is missing; a stamp keyed on pyproject.toml keeps reruns quick.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.coevo-installed

.PHONY: install test lint bench basis clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# CPU torch first, so nothing below pulls a CUDA build.
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check coevo tests
	$(VENV)/bin/ruff format --check coevo tests

bench: $(STAMP)
	$(VENV)/bin/coevo bench sim

basis: $(STAMP)
	$(VENV)/bin/coevo basis

clean:
	rm -rf $(VENV) .pytest_cache
