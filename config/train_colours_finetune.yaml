# The shipped default's last stage: colour grounding (more_ros.model.colours) added to a trained
# "w/o RL" policy. A fine-tune from it (--init-from) with colour words embedded by their sRGB, on
# its own data plus the colour-augmentation suite (suite_colours.yaml), with unseen-word noise:
# words replaced by (never a colour word) and inserted as words no training instruction has, so the
# policy learns to act on the words it knows and the image. See `make checkpoint`.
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
