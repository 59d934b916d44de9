# Critic-weighted imitation: one step of offline policy improvement on a Q-function trained before
# by the objective "rl" (Brandfonbrener et al. 2021; the weighting of AWR and CRR). Not the paper's
# method, which acts greedily from the Q-function: here the Q-function (`critic`, frozen) only
# weighs the cross-entropy of every logged action, expert and sub-optimal, by exp(A / T) with
# A = Q(s, a) - max_a' Q(s, a'), and the policy acts from its own logits, as imitation does.
base: train_base.yaml
more_train:
  ros__parameters:
    variant: more
    objective: critic_weighted
    data_filter: all
    critic: ""               # the policy file of an "rl" run on the same data (--critic; a recipe's critic: STAGE)
    # T: the standard deviation of the advantages over 40 training batches, to one significant
    # figure (measured on the Table II data with the Table II critic: 0.16 -> 0.2; with
    # awr_advantage "return" 0.35 -> 0.4); the trainer logs it as advantage_std
    awr_temperature: 0.2
    # q: Q(s, a) - V(s) | return: the logged return - V(s) (AWR) | success: the episode's outcome,
    # undiscounted, - V(s) | per_dimension: per token, what its bin adds to the Q of the bins before it
    awr_advantage: q
    awr_max_weight: 8.0      # a frame's weight at most 8 batch means
