# The shipped default's second stage: "w/o RL" (imitation on expert-labelled frames: expert episodes
# and DAgger-relabelled ones) fine-tuned from the first stage's checkpoint (train_wo_rl.yaml,
# 8,750 steps) on more episodes, with a cosine learning-rate decay. See `make checkpoint`.
more_train:
  ros__parameters:
    model_config: model_small.yaml
    variant: more
    objective: il            # rl | il
    data_filter: expert      # all | expert
    steps: 11000
    batch_size: 16           # per process
    lr: 0.0003
    lr_schedule: cosine     # constant | cosine
    warmup_steps: 200
    min_lr: 0.00001
    init_from: ""           # set by --init-from (the first stage's model.safetensors)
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
