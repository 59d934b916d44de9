# Ablation "w/o RL": MoRE trained by imitation (cross-entropy) on expert data only (paper, Table II).
base: train_base.yaml
more_train:
  ros__parameters:
    objective: il
    data_filter: expert
