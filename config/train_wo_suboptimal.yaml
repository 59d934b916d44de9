# Ablation "w/o sub-optimal data": the MoRE row's objective on the expert episodes only.
base: train_more.yaml
more_train:
  ros__parameters:
    data_filter: expert
