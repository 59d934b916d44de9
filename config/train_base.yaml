# What every training config shares; each train_*.yaml states only what differs (`base:`).
# These are the paper's MoRE settings at our scale: frozen backbone + MixLoRA, the offline-RL
# objective (eqs. 7-10) on expert and sub-optimal data. `more-ros train --help` explains each flag.
more_train:
  ros__parameters:
    model_config: model_small.yaml
    variant: more            # more (MixLoRA) | dense (one LoRA) | full (full fine-tuning)
    objective: rl            # rl | il | critic_weighted
    data_filter: all         # all | expert | success (the episodes that reached their goal)
    steps: 3000
    batch_size: 16           # per process
    lr: 0.0003
    lr_schedule: constant    # constant | cosine (warm-up, then cosine to min_lr)
    warmup_steps: 0
    min_lr: 0.0
    init_from: ""            # a policy checkpoint to start from (--init-from)
    weight_decay: 0.0
    grad_clip: 1.0
    target_tau: 0.01         # Polyak rate of the EMA target network
    gamma: 0.98
    alpha: 0.5               # conservative term (paper: alpha / 255 per bin not taken)
    invalid_weight: 0.5      # suppression of invalid tokens
    beta: 0.002              # load balancing (paper)
    monte_carlo_bound: true
    checkpoint_every: 250
    keep_checkpoints: 3
    log_every: 10
    seed: 0
    mixed_precision: auto    # bf16 autocast on CUDA, off on CPU
    threads: 0
