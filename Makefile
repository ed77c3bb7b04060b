# pmarm: every target sets up .venv itself when it is missing.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out/reproduction

.PHONY: test reproduce bench build clean

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found (Python 3.11 is required)"; exit 1; }
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

reproduce: $(STAMP)
	$(VENV)/bin/pmarm reproduce --out $(OUT)

bench: $(STAMP)
	$(PY) -m benchmarks

build: $(STAMP)
	$(VENV)/bin/pmarm build --out build/fmus

clean:
	rm -rf build out
