# The two commands of the README: `make demo` and `make test`.
# Each creates .venv if missing and installs everything the project needs.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: install test demo bench checkpoint ablation lerobot-check clean

install: $(STAMP)

$(STAMP): setup.py setup.cfg
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip wheel setuptools
	# The CPU build of torch first: an unpinned torch would pull a multi-GB CUDA build.
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[dev]"
	# vla_node's ONNX graphs of the shipped checkpoint (about 15 s once; cached in ~/.cache/more_ros)
	$(PY) -c "from more_ros.model.policy import MorePolicy; MorePolicy.from_checkpoint(engine='onnx')"
	touch $(STAMP)

test: $(STAMP)
	$(VENV)/bin/pytest -q --durations=15 test

demo: $(STAMP)
	$(VENV)/bin/more-ros demo

bench: $(STAMP)
	for b in sim gait vla convert; do $(VENV)/bin/more-ros bench $$b --json; done

# The shipped default checkpoint from scratch: the stages of config/recipe.yaml (collect, convert,
# train; see more_ros/assets/MODEL_CARD.md). Resumable: a killed run goes on where it stopped, a
# finished stage is skipped; delete a stage's output under $(DATA) or $(RUNS) to redo it.
DATA ?= runs/data
RUNS ?= runs/train
RECIPE ?= config/recipe.yaml
checkpoint: $(STAMP)
	$(VENV)/bin/more-ros recipe run $(RECIPE) --data-dir $(DATA) --runs-dir $(RUNS) --ship

# The paper's Table II in our simulator: five rows trained on the same data and budget, each evaluated
# on both suites (config/ablation.yaml), then docs/results/table2.{json,md,png}. Resumable like
# `make checkpoint`; shares $(DATA)'s finetune_bags collection with it.
EVALS ?= runs/eval
RESULTS ?= docs/results
ablation: $(STAMP)
	$(VENV)/bin/more-ros recipe run config/ablation.yaml --data-dir $(DATA) --runs-dir $(RUNS) --eval-dir $(EVALS)
	$(VENV)/bin/more-ros table2 --recipe config/ablation.yaml --data-dir $(DATA) --runs-dir $(RUNS) \
	    --eval-dir $(EVALS) --out $(RESULTS)

# LeRobot's own code loads, extends and merges a converted dataset (a separate venv; not in make test).
lerobot-check:
	bash scripts/lerobot_check.sh

clean:
	rm -rf $(VENV) build *.egg-info runs
