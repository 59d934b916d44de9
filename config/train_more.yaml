# MoRE: frozen Fuyu backbone + MixLoRA, offline RL (paper eqs. 7-10) on expert + sub-optimal data.
base: train_base.yaml
more_train:
  ros__parameters:
    variant: more
    objective: rl
    data_filter: all
