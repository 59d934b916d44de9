# QUART-like baseline: full fine-tuning (no adapters) by imitation on expert data (paper, Table II).
base: train_base.yaml
more_train:
  ros__parameters:
    variant: full
    objective: il
    data_filter: expert
    lr: 0.0001
