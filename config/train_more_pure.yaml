# The MoRE row's offline RL without the added cross-entropy (bc_weight 0): the pure form of the
# objective (paper eq. 10), with train_more.yaml's conservative weight and truncation bootstrap.
base: train_more.yaml
more_train:
  ros__parameters:
    bc_weight: 0.0
