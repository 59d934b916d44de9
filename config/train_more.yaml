# The MoRE row of the Table II ablation (config/ablation.yaml): frozen Fuyu backbone + MixLoRA,
# offline RL (paper eqs. 7-10) on expert + sub-optimal data, as it learns a usable greedy policy at
# this scale. Two departures from the paper, each named where its figures appear:
# - alpha 255: one unit of the conservative term per bin not taken (the paper's alpha = 0.5 is
#   spread over the 255 bins, alpha / 255 each; with it Q ranks states, not actions, and the
#   greedy policy stands still). Then Q(s, bin) tends to P(bin | s) x the backed-up value.
# - bc_weight 1: plus the cross-entropy of the expert-labelled frames' tokens, a combined
#   objective: "MoRE + BC". train_more_pure.yaml is the same without it.
# Time-limit ends bootstrap (truncation_bootstrap). The w/o MoE and w/o sub-optimal rows use
# these settings too.
base: train_base.yaml
more_train:
  ros__parameters:
    variant: more
    objective: rl
    data_filter: all
    alpha: 255.0
    truncation_bootstrap: true
    bc_weight: 1.0
