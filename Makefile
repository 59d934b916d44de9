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
# (a superset of stage 1's: episode i is the same in both) with a cosine decay. Stage 3 repeats
# that round, shorter: stage 2 drives 480 new DAgger episodes, and a fine-tune on those and the
# 1,440 episodes gives the next stage. The last stage (more_colours) is that round once more,
# driven by stage 3, with colour grounding and 960 episodes of the colour-augmentation suite.
# The shipped stage (more_glyphs) adds glyph affinity and patch positions to more_colours, on
# its data plus 1,200 paired-target episodes, 600 letter episodes and 480 letter DAgger episodes
# driven by more_colours (about 40 min more: 10, 4 and 6 min of collection, 2 of conversion, 16 of training).
# Measured on 2 CPU cores: collecting 1,440 episodes takes about 12 min (2 workers), 480 DAgger
# episodes about 10-12 min, converting 1,920 episodes 1 min, training about 250 steps/min.
CHECKPOINT_EPISODES ?= 720
CHECKPOINT_STEPS ?= 8750
CHECKPOINT_CONFIG ?= config/train_wo_rl.yaml
DAGGER_EPISODES ?= 480
FINETUNE_EPISODES ?= 1440
FINETUNE_CONFIG ?= config/train_wo_rl_finetune.yaml
STAGE3_STEPS ?= 6000
STAGE4_STEPS ?= 3000
COLOUR_EPISODES ?= 960
COLOUR_CONFIG ?= config/train_colours_finetune.yaml
PAIRED_EPISODES ?= 1200
LETTER_EPISODES ?= 600
LETTER_DAGGER_EPISODES ?= 480
GLYPH_CONFIG ?= config/train_glyph_affinity.yaml
COLLECT_FROM := $(VENV)/bin/more-ros collect --workers 2 --suite
COLLECT := $(COLLECT_FROM) config/suite_train.yaml
CONVERT := $(VENV)/bin/more-ros bag2dataset
TRAIN := $(VENV)/bin/more-ros train --threads 2
DATA := runs/data
RUNS := runs/train
# Every step's output is a make target, so a killed `make checkpoint` goes on where it stopped:
# a collection is done when its .done stamp exists (a partial one is deleted and collected again),
# a conversion replaces its dataset in one rename, and training resumes from its last checkpoint
# and writes model.safetensors only at the end. To redo a step (and those after it), delete its
# output: `rm -rf runs/data/train_bags.done` redoes everything.
$(DATA)/train_bags.done: | $(STAMP)
	rm -rf $(DATA)/train_bags
	$(COLLECT) --episodes $(CHECKPOINT_EPISODES) --suboptimal-fraction 0.3 --out $(DATA)/train_bags
	touch $@
$(DATA)/train_ds/meta/info.json: $(DATA)/train_bags.done
	$(CONVERT) $(DATA)/train_bags --out $(DATA)/train_ds --overwrite
$(RUNS)/more_stage1/model.safetensors: $(DATA)/train_ds/meta/info.json
	$(TRAIN) --config $(CHECKPOINT_CONFIG) --data $(DATA)/train_ds --out $(RUNS)/more_stage1 \
		--steps $(CHECKPOINT_STEPS)
$(DATA)/finetune_bags.done: | $(STAMP)
	rm -rf $(DATA)/finetune_bags
	$(COLLECT) --episodes $(FINETUNE_EPISODES) --suboptimal-fraction 0.3 --out $(DATA)/finetune_bags
	touch $@
# One DAgger round: $(1) drives, $(2) names the round, $(3) steps of the fine-tune from $(1).
define dagger_round
$(DATA)/$(2)_dagger_bags.done: $(RUNS)/$(1)/model.safetensors
	rm -rf $(DATA)/$(2)_dagger_bags
	$(COLLECT) --episodes $(DAGGER_EPISODES) --suboptimal-fraction 0 \
		--dagger $(RUNS)/$(1)/model.safetensors --out $(DATA)/$(2)_dagger_bags
	touch $$@
$(DATA)/$(2)_ds/meta/info.json: $(DATA)/finetune_bags.done $(DATA)/$(2)_dagger_bags.done
	$(CONVERT) $(DATA)/finetune_bags $(DATA)/$(2)_dagger_bags --out $(DATA)/$(2)_ds --overwrite
$(RUNS)/$(2)/model.safetensors: $(DATA)/$(2)_ds/meta/info.json
	$(TRAIN) --config $(FINETUNE_CONFIG) --data $(DATA)/$(2)_ds $(3) \
		--init-from $(RUNS)/$(1)/model.safetensors --out $(RUNS)/$(2)
endef
$(eval $(call dagger_round,more_stage1,more_stage2,))
$(eval $(call dagger_round,more_stage2,more_stage3,--steps $(STAGE3_STEPS)))
$(eval $(call dagger_round,more_stage3,more_stage4,--steps $(STAGE4_STEPS)))
# The shipped stage: colour grounding added to stage 3, fine-tuned on stage 4's data (its DAgger
# round, driven by stage 3) plus the colour-augmentation suite. Stage 4 itself is its ungrounded
# sibling, compared in the model card: `make $(RUNS)/more_stage4/model.safetensors` trains it.
$(DATA)/colour_bags.done: | $(STAMP)
	rm -rf $(DATA)/colour_bags
	$(COLLECT_FROM) config/suite_colours.yaml --episodes $(COLOUR_EPISODES) --suboptimal-fraction 0.3 \
		--out $(DATA)/colour_bags
	touch $@
$(DATA)/more_colours_ds/meta/info.json: $(DATA)/finetune_bags.done $(DATA)/more_stage4_dagger_bags.done \
		$(DATA)/colour_bags.done
	$(CONVERT) $(DATA)/finetune_bags $(DATA)/more_stage4_dagger_bags $(DATA)/colour_bags \
		--out $(DATA)/more_colours_ds --overwrite
$(RUNS)/more_colours/model.safetensors: $(DATA)/more_colours_ds/meta/info.json
	$(TRAIN) --config $(COLOUR_CONFIG) --data $(DATA)/more_colours_ds \
		--init-from $(RUNS)/more_stage3/model.safetensors --out $(RUNS)/more_colours
# The shipped stage: glyph affinity and patch positions added to more_colours, fine-tuned on its
# data plus paired-target scenes (suite_paired.yaml) and letter scenes (suite_letters.yaml),
# collected and DAgger-driven by more_colours.
$(DATA)/paired_bags.done: | $(STAMP)
	rm -rf $(DATA)/paired_bags
	$(COLLECT_FROM) config/suite_paired.yaml --episodes $(PAIRED_EPISODES) --suboptimal-fraction 0 \
		--out $(DATA)/paired_bags
	touch $@
$(DATA)/letter_bags.done: | $(STAMP)
	rm -rf $(DATA)/letter_bags
	$(COLLECT_FROM) config/suite_letters.yaml --episodes $(LETTER_EPISODES) --suboptimal-fraction 0.3 \
		--out $(DATA)/letter_bags
	touch $@
$(DATA)/letter_dagger_bags.done: $(RUNS)/more_colours/model.safetensors
	rm -rf $(DATA)/letter_dagger_bags
	$(COLLECT_FROM) config/suite_letters.yaml --episodes $(LETTER_DAGGER_EPISODES) --suboptimal-fraction 0 \
		--dagger $(RUNS)/more_colours/model.safetensors --out $(DATA)/letter_dagger_bags
	touch $@
$(DATA)/more_glyphs_ds/meta/info.json: $(DATA)/finetune_bags.done $(DATA)/more_stage4_dagger_bags.done \
		$(DATA)/colour_bags.done $(DATA)/paired_bags.done $(DATA)/letter_bags.done $(DATA)/letter_dagger_bags.done
	$(CONVERT) $(DATA)/finetune_bags $(DATA)/more_stage4_dagger_bags $(DATA)/colour_bags $(DATA)/paired_bags \
		$(DATA)/letter_bags $(DATA)/letter_dagger_bags --out $(DATA)/more_glyphs_ds --overwrite
$(RUNS)/more_glyphs/model.safetensors: $(DATA)/more_glyphs_ds/meta/info.json
	$(TRAIN) --config $(GLYPH_CONFIG) --data $(DATA)/more_glyphs_ds \
		--init-from $(RUNS)/more_colours/model.safetensors --out $(RUNS)/more_glyphs
checkpoint: $(RUNS)/more_glyphs/model.safetensors
	cp $< more_ros/assets/more_default.safetensors

clean:
	rm -rf $(VENV) build *.egg-info runs
