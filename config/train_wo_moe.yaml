# Ablation "w/o MoE": one LoRA per linear (no experts, no router), offline RL.
base: train_base.yaml
more_train:
  ros__parameters:
    variant: dense
