# The two commands of the README: `make demo` and `make test`.
# Each creates .venv if missing and installs everything the project needs.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: install test demo bench clean

install: $(STAMP)

$(STAMP): setup.py setup.cfg
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip wheel setuptools
	# The CPU build of torch first: an unpinned torch would pull a multi-GB CUDA build.
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

test: $(STAMP)
	$(VENV)/bin/pytest -q test

demo: $(STAMP)
	$(VENV)/bin/more-ros demo

bench: $(STAMP)
	for b in sim gait vla convert; do $(VENV)/bin/more-ros bench $$b --json; done

clean:
	rm -rf $(VENV) build *.egg-info runs
