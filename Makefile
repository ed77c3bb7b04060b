# pmarm: every target sets up .venv itself when it is missing.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out/reproduction

.PHONY: test reproduce bench build clean

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found (Python 3.11 is required)"; exit 1; }
	@command -v cc >/dev/null 2>&1 || { echo "error: a C compiler (cc) is needed to build the FMUs' native shim"; exit 1; }
	@# Ecos (ecospy) needs the system library libtbb12, from Debian's registry
	@ldconfig -p | grep -q 'libtbb\.so\.12' || { \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    (apt-get update -qq && apt-get install -y -qq libtbb12 >/dev/null); \
	  else echo "warning: libtbb12 missing (apt-get install libtbb12): the Ecos engine will not load"; fi; }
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
