# Session 11's a1 (not shipped): the session-9 default's recipe (train_colours_finetune.yaml) with
# two parts added to it by --init-from: a learnt position embedding per image patch and the
# colour affinity feature (more_ros.model.colours.PatchColourAffinity). a1 was
#   more-ros train --threads 2 --config config/train_colour_affinity.yaml --data DS \
#     --init-from C5 --out runs/ground11/train_a1
# (C5: the session-9 default, `git show 268a422:more_ros/assets/more_default.safetensors`)
# with DS the session-10 paired dataset's bags plus 4,000 episodes of suite_grounding.yaml.
# a1 predates colour affinity's where-in-view summary (session 12): this config now trains both.
more_train:
  ros__parameters:
    model_config: model_small.yaml
    variant: more
    objective: il            # rl | il
    data_filter: expert      # all | expert
    steps: 4000
    batch_size: 16           # per process
    lr: 0.0003
    lr_schedule: cosine     # constant | cosine
    warmup_steps: 200
    min_lr: 0.00001
    init_from: ""           # set by --init-from (the policy that gains colour grounding)
    weight_decay: 0.0
    grad_clip: 1.0
    target_tau: 0.01         # Polyak rate of the EMA target network
    gamma: 0.98
    alpha: 0.5               # conservative term (paper)
    invalid_weight: 0.5      # suppression of invalid tokens
    beta: 0.002              # load balancing (paper)
    monte_carlo_bound: true
    checkpoint_every: 250
    keep_checkpoints: 3
    log_every: 10
    seed: 0
    mixed_precision: auto    # bf16 autocast on CUDA, off on CPU
    threads: 0
    unseen_word_replace: 0.15
    unseen_word_insert: 0.15
    colour_grounding: true
    colour_fit_words: [red, green, blue, yellow]  # the colours the train suite's instructions name
    colour_affinity: true
    patch_positions: true
