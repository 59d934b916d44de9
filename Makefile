# The two commands of the README: `make demo` and `make test`.
# Each creates .venv if missing and installs everything the project needs.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: install test demo bench checkpoint clean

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

# The shipped default checkpoint, from scratch: collect expert + sub-optimal runs, convert, train MoRE.
# Measured on 2 CPU cores: collect 720 episodes 14.5 min, convert 25 s, training CHECKPOINT_STEPS steps
# at ~0.8 steps/s on one thread (see more_ros/assets/MODEL_CARD.md).
CHECKPOINT_EPISODES ?= 720
CHECKPOINT_STEPS ?= 1750
checkpoint: $(STAMP)
	$(VENV)/bin/more-ros collect --suite config/suite_train.yaml --episodes $(CHECKPOINT_EPISODES) \
		--suboptimal-fraction 0.3 --out runs/data/train_bags
	$(VENV)/bin/more-ros bag2dataset runs/data/train_bags --out runs/data/train_ds --overwrite
	$(VENV)/bin/more-ros train --config config/train_more.yaml --data runs/data/train_ds \
		--out runs/train/more_default --steps $(CHECKPOINT_STEPS) --threads 2
	cp runs/train/more_default/model.safetensors more_ros/assets/more_default.safetensors

clean:
	rm -rf $(VENV) build *.egg-info runs
