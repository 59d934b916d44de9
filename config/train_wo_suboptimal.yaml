# Ablation "w/o sub-optimal data": MoRE with offline RL on the expert episodes only.
base: train_base.yaml
more_train:
  ros__parameters:
    data_filter: expert
