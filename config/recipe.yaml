# The shipped default checkpoint from scratch: `make checkpoint` (more-ros recipe run config/recipe.yaml).
#
# Each stage makes one output: `collect` a folder of bags (DATA/NAME), `convert` a dataset
# (DATA/NAME) from the bags of earlier stages, `train` a run (RUNS/NAME/model.safetensors),
# optionally from an earlier run's weights. A stage is skipped when its output exists and is newer
# than its inputs; a killed run goes on where it stopped (a collection keeps its complete bags,
# a conversion replaces its dataset in one rename, training resumes from its last checkpoint).
# Delete an output (and its NAME.done stamp) to redo it and what follows.
#
# The recipe: imitation ("w/o RL") on expert and sub-optimal episodes, then three DAgger rounds
# (the last policy drives, the scripted expert labels every frame), then colour grounding with the
# colour-augmentation suite, then glyph affinity with paired-target and letter scenes, then
# locomotion in the language: every gait, speed and style word and many phrasings
# (suite_train_language.yaml), with a DAgger round that the glyph stage drives.
# Measured on 2 CPU cores: collecting 1,440 episodes takes about 12 min (2 workers), 480 DAgger
# episodes 10-12 min, converting 1,920 episodes 1 min, training about 250 steps/min.
recipe:
  ros__parameters:
    ship: more_language        # the stage whose model.safetensors becomes the shipped default
    # `--tiny`: the same stages at toy scale, so that `make test` runs the whole recipe
    tiny: {episodes: 2, max_episode_s: 1.5, steps: 2, batch_size: 4, workers: 1}
    stages:
      - {name: train_bags, collect: {suite: suite_train.yaml, episodes: 720, suboptimal_fraction: 0.3}}
      - {name: train_ds, convert: [train_bags]}
      - {name: more_stage1, train: {config: train_wo_rl.yaml, data: train_ds, steps: 8750}}
      - {name: finetune_bags, collect: {suite: suite_train.yaml, episodes: 1440, suboptimal_fraction: 0.3}}
      # three DAgger rounds: the previous stage drives 480 episodes, a fine-tune from it follows
      - {name: more_stage2_dagger_bags, collect: {suite: suite_train.yaml, episodes: 480, dagger: more_stage1}}
      - {name: more_stage2_ds, convert: [finetune_bags, more_stage2_dagger_bags]}
      - name: more_stage2
        train: {config: train_wo_rl_finetune.yaml, data: more_stage2_ds, init_from: more_stage1}
      - {name: more_stage3_dagger_bags, collect: {suite: suite_train.yaml, episodes: 480, dagger: more_stage2}}
      - {name: more_stage3_ds, convert: [finetune_bags, more_stage3_dagger_bags]}
      - name: more_stage3
        train: {config: train_wo_rl_finetune.yaml, data: more_stage3_ds, init_from: more_stage2, steps: 6000}
      # the fourth round's data, with colour grounding on top of stage 3
      - {name: more_stage4_dagger_bags, collect: {suite: suite_train.yaml, episodes: 480, dagger: more_stage3}}
      - {name: colour_bags, collect: {suite: suite_colours.yaml, episodes: 960, suboptimal_fraction: 0.3}}
      - {name: more_colours_ds, convert: [finetune_bags, more_stage4_dagger_bags, colour_bags]}
      - name: more_colours
        train: {config: train_colours_finetune.yaml, data: more_colours_ds, init_from: more_stage3}
      # glyph affinity and patch positions on top of the colour stage
      - {name: paired_bags, collect: {suite: suite_paired.yaml, episodes: 1200}}
      - {name: letter_bags, collect: {suite: suite_letters.yaml, episodes: 600, suboptimal_fraction: 0.3}}
      - {name: letter_dagger_bags, collect: {suite: suite_letters.yaml, episodes: 480, dagger: more_colours}}
      - name: more_glyphs_ds
        convert: [finetune_bags, more_stage4_dagger_bags, colour_bags, paired_bags, letter_bags, letter_dagger_bags]
      - name: more_glyphs
        train: {config: train_glyph_affinity.yaml, data: more_glyphs_ds, init_from: more_colours}
      # locomotion in the language on top of the glyph stage, beside the data of the earlier stages
      # (`--from language_bags` runs only these, given the shipped weights as RUNS/more_glyphs)
      - {name: language_bags, collect: {suite: suite_train_language.yaml, episodes: 1440, suboptimal_fraction: 0.3}}
      - {name: language_dagger_bags, collect: {suite: suite_train_language.yaml, episodes: 480, dagger: more_glyphs}}
      - name: more_language_ds
        convert: [finetune_bags, colour_bags, paired_bags, letter_bags, language_bags, language_dagger_bags]
      - name: more_language
        train: {config: train_language_finetune.yaml, data: more_language_ds, init_from: more_glyphs}
