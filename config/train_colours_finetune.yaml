# Colour grounding added to a trained "w/o RL" policy (--init-from): colour words embed as a learnt
# map of their sRGB (more_ros.model.colours), trained on the policy's own data plus the
# colour-augmentation suite, with unseen-word noise: words replaced by (never a colour word) and
# inserted as words no training instruction has, so the policy acts on the words it knows and the image.
base: train_wo_rl_finetune.yaml
more_train:
  ros__parameters:
    steps: 4000
    unseen_word_replace: 0.15
    unseen_word_insert: 0.15
    colour_grounding: true
    colour_fit_words: [red, green, blue, yellow]  # the colours the train suite's instructions name
