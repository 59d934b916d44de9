# The paper's Table II in our simulator: `make ablation` (more-ros recipe run config/ablation.yaml,
# then more-ros table2). A recipe like config/recipe.yaml: resumable, a finished stage is skipped.
#
# Every row trains on the same offline dataset (suite_train, 1,440 episodes: scripted experts and
# 30 % sub-optimal policies; no DAgger data, as in the paper's setting), for the same number of
# steps with the same seed, batch and learning rate, from the same architecture as the shipped
# default, and holds out the same episodes (every 40th) for the Q diagnostics. Each row is then
# evaluated 25 episodes per task on both suites, in-process (--direct: tick for tick the graph),
# the instructions as typed (raw_instructions: the model's own reading, not vla_node's normalised one).
# The rows differ only in what the paper's rows differ in: objective, experts (MixLoRA / one LoRA /
# full fine-tuning) and data filter. The RL rows' settings are train_more.yaml's ("MoRE + BC": see
# there); MoRE (pure RL) is the MoRE row without the cross-entropy term, and the two rows after it
# the MoRE row with that term weighted 0.3 and 0.1 instead of 1 (a sweep, not a row of the paper's:
# `more-ros table2 --update` adds rows run later to a finished table); the last row imitates every
# logged action weighted by the pure row's Q-values (train_critic_weighted.yaml), the next by the
# logged return against that Q-function's state value (AWR), and their control imitates the same
# actions unweighted; the last row is the pure row with SARSA backups (one-step RL's critic, acting
# greedy on it). Every row:
# 4,000 steps of batch 16, lr warm-up 200 steps then cosine to 1e-5 (QUART-like peaks at 1e-4).
# Measured on 2 CPU cores: collection 14 min, an evaluation 1-2.5 min per suite; on 2026-12-25
# (the training step 1.3-1.5x faster than before) the RL objective about 190 steps per min (three
# forward passes a step), critic-weighted imitation about 240; imitation about 300 before it.
recipe:
  ros__parameters:
    tiny: {episodes: 2, max_episode_s: 1.5, steps: 2, batch_size: 4, workers: 1, eval_episodes: 1,
           eval_tasks: [go_through]}
    table:
      rows: {more: table2_more, wo_rl: table2_wo_rl, wo_moe: table2_wo_moe, wo_suboptimal: table2_wo_suboptimal,
             quart_like: table2_quart_like, more_pure: table2_more_pure, more_bc03: table2_more_bc03,
             more_bc01: table2_more_bc01, more_critic: table2_more_critic, more_awr: table2_more_awr,
             il_all: table2_il_all, more_sarsa: table2_more_sarsa,
             more_critic_dims: table2_more_critic_dims, il_success: table2_il_success,
             more_outcome: sel_more_success_t03, more_outcome_g1: sel_more_outcome_g1, more_iql: sel_more_iql_t003}
      labels: {more: MoRE + BC, wo_rl: w/o RL, wo_moe: w/o MoE, wo_suboptimal: w/o sub-optimal,
               quart_like: QUART-like, more_pure: MoRE (pure RL), more_bc03: MoRE + BC (bc_weight 0.3),
               more_bc01: MoRE + BC (bc_weight 0.1), more_critic: MoRE critic-weighted (one-step RL),
               more_awr: MoRE critic-weighted by return (AWR), il_all: imitation of expert + sub-optimal,
               more_sarsa: MoRE (pure RL) with SARSA backups (one-step RL),
               more_critic_dims: MoRE critic-weighted per dimension on the SARSA critic (one-step RL),
               il_success: imitation of the successful episodes (filtered BC),
               more_outcome: MoRE critic-weighted by outcome (AWR; one-step RL),
               more_outcome_g1: MoRE critic-weighted by outcome on an undiscounted critic (AWR; one-step RL),
               more_iql: MoRE critic-weighted by an IQL critic on the w/o RL row's frozen features (one-step RL)}
    stages:
      # the same collection as config/recipe.yaml's finetune_bags: one DATA dir serves both
      - {name: finetune_bags, collect: {suite: suite_train.yaml, episodes: 1440, suboptimal_fraction: 0.3}}
      - {name: table2_ds, convert: [finetune_bags]}
      # the rows, the most telling pairs first (a run stopped half-way has them)
      - name: table2_more
        train: {config: train_more.yaml, data: table2_ds, steps: 4000,
                set: &budget {holdout_every: 40, diagnostic_every: 500, lr_schedule: cosine, warmup_steps: 200,
                              min_lr: 1.0e-5}}
      - {name: table2_more_train, eval: {checkpoint: table2_more, suite: suite_train.yaml, raw_instructions: true}}
      - {name: table2_more_heldout, eval: {checkpoint: table2_more, suite: suite_heldout.yaml, raw_instructions: true}}
      - {name: table2_wo_rl, train: {config: train_wo_rl.yaml, data: table2_ds, steps: 4000, set: *budget}}
      - {name: table2_wo_rl_train, eval: {checkpoint: table2_wo_rl, suite: suite_train.yaml, raw_instructions: true}}
      - {name: table2_wo_rl_heldout, eval: {checkpoint: table2_wo_rl, suite: suite_heldout.yaml, raw_instructions: true}}
      - {name: table2_wo_suboptimal, train: {config: train_wo_suboptimal.yaml, data: table2_ds, steps: 4000,
                                             set: *budget}}
      - {name: table2_wo_suboptimal_train, eval: {checkpoint: table2_wo_suboptimal, suite: suite_train.yaml, raw_instructions: true}}
      - {name: table2_wo_suboptimal_heldout, eval: {checkpoint: table2_wo_suboptimal, suite: suite_heldout.yaml, raw_instructions: true}}
      - {name: table2_wo_moe, train: {config: train_wo_moe.yaml, data: table2_ds, steps: 4000, set: *budget}}
      - {name: table2_wo_moe_train, eval: {checkpoint: table2_wo_moe, suite: suite_train.yaml, raw_instructions: true}}
      - {name: table2_wo_moe_heldout, eval: {checkpoint: table2_wo_moe, suite: suite_heldout.yaml, raw_instructions: true}}
      - {name: table2_quart_like, train: {config: train_quart_like.yaml, data: table2_ds, steps: 4000,
                                          set: *budget}}
      - {name: table2_quart_like_train, eval: {checkpoint: table2_quart_like, suite: suite_train.yaml, raw_instructions: true}}
      - {name: table2_quart_like_heldout, eval: {checkpoint: table2_quart_like, suite: suite_heldout.yaml, raw_instructions: true}}
      # the objective's pure form (no cross-entropy term), last
      - {name: table2_more_pure, train: {config: train_more_pure.yaml, data: table2_ds, steps: 4000, set: *budget}}
      - {name: table2_more_pure_train, eval: {checkpoint: table2_more_pure, suite: suite_train.yaml, raw_instructions: true}}
      - {name: table2_more_pure_heldout, eval: {checkpoint: table2_more_pure, suite: suite_heldout.yaml, raw_instructions: true}}
      # the cross-entropy's weight between the two: does a smaller one let the RL terms rank the bins?
      - {name: table2_more_bc03, train: {config: train_more.yaml, data: table2_ds, steps: 4000,
                                         set: {<<: *budget, bc_weight: 0.3}}}
      - {name: table2_more_bc03_train, eval: {checkpoint: table2_more_bc03, suite: suite_train.yaml, raw_instructions: true}}
      - {name: table2_more_bc03_heldout, eval: {checkpoint: table2_more_bc03, suite: suite_heldout.yaml, raw_instructions: true}}
      - {name: table2_more_bc01, train: {config: train_more.yaml, data: table2_ds, steps: 4000,
                                         set: {<<: *budget, bc_weight: 0.1}}}
      - {name: table2_more_bc01_train, eval: {checkpoint: table2_more_bc01, suite: suite_train.yaml, raw_instructions: true}}
      - {name: table2_more_bc01_heldout, eval: {checkpoint: table2_more_bc01, suite: suite_heldout.yaml, raw_instructions: true}}
      # critic-weighted imitation (one-step offline RL, not the paper's method): MoRE (pure RL)'s
      # Q-function, frozen, weighs the imitation of every logged action, expert and sub-optimal
      - {name: table2_more_critic, train: {config: train_critic_weighted.yaml, data: table2_ds, steps: 4000,
                                           critic: table2_more_pure, set: *budget}}
      - {name: table2_more_critic_train, eval: {checkpoint: table2_more_critic, suite: suite_train.yaml, raw_instructions: true}}
      - {name: table2_more_critic_heldout, eval: {checkpoint: table2_more_critic, suite: suite_heldout.yaml, raw_instructions: true}}
      # AWR's form of it: the logged return against the critic's state value
      - {name: table2_more_awr, train: {config: train_critic_weighted.yaml, data: table2_ds, steps: 4000,
                                        critic: table2_more_pure,
                                        set: {<<: *budget, awr_advantage: return, awr_temperature: 0.4}}}
      - {name: table2_more_awr_train, eval: {checkpoint: table2_more_awr, suite: suite_train.yaml, raw_instructions: true}}
      - {name: table2_more_awr_heldout, eval: {checkpoint: table2_more_awr, suite: suite_heldout.yaml, raw_instructions: true}}
      # their control: the same logged actions imitated unweighted (what the critic's weights add)
      - {name: table2_il_all, train: {config: train_wo_rl.yaml, data: table2_ds, steps: 4000,
                                      set: {<<: *budget, data_filter: all}}}
      - {name: table2_il_all_train, eval: {checkpoint: table2_il_all, suite: suite_train.yaml, raw_instructions: true}}
      - {name: table2_il_all_heldout, eval: {checkpoint: table2_il_all, suite: suite_heldout.yaml, raw_instructions: true}}
      # one-step RL's own critic: the pure row with SARSA backups (each max replaced by the bin the
      # data took: the behaviour policy's Q-function), the policy greedy on it (not the paper's method)
      - {name: table2_more_sarsa, train: {config: train_more_pure.yaml, data: table2_ds, steps: 4000,
                                          set: {<<: *budget, backup: sarsa}}}
      - {name: table2_more_sarsa_train, eval: {checkpoint: table2_more_sarsa, suite: suite_train.yaml,
                                               raw_instructions: true}}
      - {name: table2_more_sarsa_heldout, eval: {checkpoint: table2_more_sarsa, suite: suite_heldout.yaml,
                                                 raw_instructions: true}}
      # critic-weighted imitation with that critic, each token weighted by what its bin adds to the
      # Q of the bins before it (the advantage over the data's bin there; not the paper's method).
      # T = 0.2: the advantages' standard deviation over 40 training batches, as for the other rows
      - {name: table2_more_critic_dims, train: {config: train_critic_weighted.yaml, data: table2_ds, steps: 4000,
                                                critic: table2_more_sarsa,
                                                set: {<<: *budget, awr_advantage: per_dimension, awr_temperature: 0.2}}}
      - {name: table2_more_critic_dims_train, eval: {checkpoint: table2_more_critic_dims, suite: suite_train.yaml,
                                                     raw_instructions: true}}
      - {name: table2_more_critic_dims_heldout, eval: {checkpoint: table2_more_critic_dims, suite: suite_heldout.yaml,
                                                       raw_instructions: true}}
      # what an oracle filter of the data gives imitation: every episode that reached its goal,
      # expert or sub-optimal (filtered behaviour cloning, %BC; no Q-function, not RL): the most a
      # method that only sorts the logged actions by their outcome could take from this data
      # (--tiny: its toy episodes never reach their goal, so the toy run imitates them all)
      - {name: table2_il_success, train: {config: train_wo_rl.yaml, data: table2_ds, steps: 4000,
                                          set: {<<: *budget, data_filter: success}, tiny_set: {data_filter: all}}}
      - {name: table2_il_success_train, eval: {checkpoint: table2_il_success, suite: suite_train.yaml,
                                               raw_instructions: true}}
      - {name: table2_il_success_heldout, eval: {checkpoint: table2_il_success, suite: suite_heldout.yaml,
                                                 raw_instructions: true}}
      # critic-weighted by the episode's outcome: two temperatures, the one kept chosen on the selection
      # seeds (seed_base 200000) before the evaluation seeds are run
      - {name: sel_more_success_t01, train: {config: train_critic_weighted.yaml, data: table2_ds, steps: 4000,
                                             critic: table2_more_sarsa,
                                             set: {<<: *budget, awr_advantage: success, awr_temperature: 0.1}}}
      - {name: sel_more_success_t01_train, eval: {checkpoint: sel_more_success_t01, suite: suite_train.yaml,
                                                  raw_instructions: true, seed_base: 200000}}
      - {name: sel_more_success_t01_heldout, eval: {checkpoint: sel_more_success_t01, suite: suite_heldout.yaml,
                                                    raw_instructions: true, seed_base: 200000}}
      - {name: sel_more_success_t03, train: {config: train_critic_weighted.yaml, data: table2_ds, steps: 4000,
                                             critic: table2_more_sarsa,
                                             set: {<<: *budget, awr_advantage: success, awr_temperature: 0.3}}}
      - {name: sel_more_success_t03_train, eval: {checkpoint: sel_more_success_t03, suite: suite_train.yaml,
                                                  raw_instructions: true, seed_base: 200000}}
      - {name: sel_more_success_t03_heldout, eval: {checkpoint: sel_more_success_t03, suite: suite_heldout.yaml,
                                                    raw_instructions: true, seed_base: 200000}}
      # the candidate chosen (T 0.3: 0.567 / 0.280 on the selection seeds, T 0.1 0.520 / 0.253), a row
      - {name: table2_more_outcome_train, eval: {checkpoint: sel_more_success_t03, suite: suite_train.yaml,
                                                 raw_instructions: true}}
      - {name: table2_more_outcome_heldout, eval: {checkpoint: sel_more_success_t03, suite: suite_heldout.yaml,
                                                   raw_instructions: true}}
      # the same weighting against a critic of the undiscounted outcome: the SARSA row's critic
      # trained with gamma 1, whose V(s) is then the chance of reaching the goal from s (the
      # discounted critic's V on a successful episode's frames falls from 0.53 in its last 10 to
      # 0.22 at 50-150 frames out, against the outcome's 1); T 0.3, the outcome row's choice, not
      # chosen again; evaluated on the selection seeds, then on the evaluation seeds as a row
      - {name: table2_more_sarsa_g1, train: {config: train_more_pure.yaml, data: table2_ds, steps: 4000,
                                             set: {<<: *budget, backup: sarsa, gamma: 1.0}}}
      - {name: sel_more_outcome_g1, train: {config: train_critic_weighted.yaml, data: table2_ds, steps: 4000,
                                            critic: table2_more_sarsa_g1,
                                            set: {<<: *budget, awr_advantage: success, awr_temperature: 0.3}}}
      - {name: sel_more_outcome_g1_train, eval: {checkpoint: sel_more_outcome_g1, suite: suite_train.yaml,
                                                 raw_instructions: true, seed_base: 200000}}
      - {name: sel_more_outcome_g1_heldout, eval: {checkpoint: sel_more_outcome_g1, suite: suite_heldout.yaml,
                                                   raw_instructions: true, seed_base: 200000}}
      - {name: table2_more_outcome_g1_train, eval: {checkpoint: sel_more_outcome_g1, suite: suite_train.yaml,
                                                    raw_instructions: true}}
      - {name: table2_more_outcome_g1_heldout, eval: {checkpoint: sel_more_outcome_g1, suite: suite_heldout.yaml,
                                                      raw_instructions: true}}
      # a critic that sees more passes than the 4,000 steps give the ones above: IQL (expectile V, twin Q,
      # no max over bins) fitted on the w/o RL policy's frozen features of every frame (more-ros critic,
      # rl/feature_critic.py; not the paper's method), its per-frame advantages weighing the imitation
      # of every logged action. Each frame's advantage is cross-fitted (2 folds of episodes: scored by
      # the critic that did not fit its episode). Two temperatures: 0.09, the advantages' standard
      # deviation over the training frames (critic.json: 0.0907), as the other rows' were set, and a
      # third of it; the one kept chosen on the selection seeds before the evaluation seeds are run
      - {name: table2_iql_critic, critic: {policy: table2_wo_rl, data: table2_ds}}
      - {name: sel_more_iql_t009, train: {config: train_critic_weighted.yaml, data: table2_ds, steps: 4000,
                                          critic: table2_iql_critic,
                                          set: {<<: *budget, awr_advantage: frame, awr_temperature: 0.09}}}
      - {name: sel_more_iql_t009_train, eval: {checkpoint: sel_more_iql_t009, suite: suite_train.yaml,
                                               raw_instructions: true, seed_base: 200000}}
      - {name: sel_more_iql_t009_heldout, eval: {checkpoint: sel_more_iql_t009, suite: suite_heldout.yaml,
                                                 raw_instructions: true, seed_base: 200000}}
      - {name: sel_more_iql_t003, train: {config: train_critic_weighted.yaml, data: table2_ds, steps: 4000,
                                          critic: table2_iql_critic,
                                          set: {<<: *budget, awr_advantage: frame, awr_temperature: 0.03}}}
      - {name: sel_more_iql_t003_train, eval: {checkpoint: sel_more_iql_t003, suite: suite_train.yaml,
                                               raw_instructions: true, seed_base: 200000}}
      - {name: sel_more_iql_t003_heldout, eval: {checkpoint: sel_more_iql_t003, suite: suite_heldout.yaml,
                                                 raw_instructions: true, seed_base: 200000}}
      # the candidate chosen (T 0.03: 0.593 / 0.300 on the selection seeds, T 0.09 0.427 / 0.293), a row
      - {name: table2_more_iql_train, eval: {checkpoint: sel_more_iql_t003, suite: suite_train.yaml,
                                             raw_instructions: true}}
      - {name: table2_more_iql_heldout, eval: {checkpoint: sel_more_iql_t003, suite: suite_heldout.yaml,
                                               raw_instructions: true}}
