# A DAgger round of the shipped recipe (config/recipe.yaml): "w/o RL" fine-tuned from the previous
# stage's checkpoint (--init-from) on expert-labelled frames (expert episodes and DAgger-relabelled
# ones), with a cosine learning-rate decay.
base: train_wo_rl.yaml
more_train:
  ros__parameters:
    steps: 11000
    lr_schedule: cosine
    warmup_steps: 200
    min_lr: 0.00001
