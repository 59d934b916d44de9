# Ablation "w/o MoE": one LoRA per linear (no experts, no router), the MoRE row's objective.
base: train_more.yaml
more_train:
  ros__parameters:
    variant: dense
