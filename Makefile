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

# The shipped default checkpoint, from scratch, in four stages (see more_ros/assets/MODEL_CARD.md,
# also for why the objective is imitation). Stage 1 trains MoRE on 720 expert and sub-optimal
# episodes with a constant learning rate. Then stage 1 drives 480 DAgger episodes that the
# scripted experts label, and stage 2 fine-tunes stage 1 on those plus 1,440 collected episodes
# (a superset of stage 1's: episode i is the same in both) with a cosine decay. Stages 3 and 4
# repeat that round, shorter: the previous stage drives 480 new DAgger episodes, and a fine-tune
# on those and the 1,440 episodes gives the next stage. Measured on 2 CPU cores: collecting 1,440
# episodes takes about 12 min (2 workers), 480 DAgger episodes about 10-12 min, converting 1,920
# episodes 1 min, training about 250 steps/min.
CHECKPOINT_EPISODES ?= 720
CHECKPOINT_STEPS ?= 8750
CHECKPOINT_CONFIG ?= config/train_wo_rl.yaml
DAGGER_EPISODES ?= 480
FINETUNE_EPISODES ?= 1440
FINETUNE_CONFIG ?= config/train_wo_rl_finetune.yaml
STAGE3_STEPS ?= 6000
STAGE4_STEPS ?= 3000
COLLECT := $(VENV)/bin/more-ros collect --suite config/suite_train.yaml --workers 2
# One DAgger round: $(1) drives, $(2) names the round, $(3) steps of the fine-tune from $(1).
define dagger_round
	$(COLLECT) --episodes $(DAGGER_EPISODES) --suboptimal-fraction 0 \
		--dagger runs/train/$(1)/model.safetensors --out runs/data/$(2)_dagger_bags
	$(VENV)/bin/more-ros bag2dataset runs/data/finetune_bags runs/data/$(2)_dagger_bags --out runs/data/$(2)_ds \
		--overwrite
	$(VENV)/bin/more-ros train --config $(FINETUNE_CONFIG) --data runs/data/$(2)_ds $(3) \
		--init-from runs/train/$(1)/model.safetensors --out runs/train/$(2) --threads 2
endef
checkpoint: $(STAMP)
	$(COLLECT) --episodes $(CHECKPOINT_EPISODES) --suboptimal-fraction 0.3 --out runs/data/train_bags
	$(VENV)/bin/more-ros bag2dataset runs/data/train_bags --out runs/data/train_ds --overwrite
	$(VENV)/bin/more-ros train --config $(CHECKPOINT_CONFIG) --data runs/data/train_ds \
		--out runs/train/more_stage1 --steps $(CHECKPOINT_STEPS) --threads 2
	$(COLLECT) --episodes $(FINETUNE_EPISODES) --suboptimal-fraction 0.3 --out runs/data/finetune_bags
	$(call dagger_round,more_stage1,more_stage2,)
	$(call dagger_round,more_stage2,more_stage3,--steps $(STAGE3_STEPS))
	$(call dagger_round,more_stage3,more_stage4,--steps $(STAGE4_STEPS))
	cp runs/train/more_stage4/model.safetensors more_ros/assets/more_default.safetensors

clean:
	rm -rf $(VENV) build *.egg-info runs
