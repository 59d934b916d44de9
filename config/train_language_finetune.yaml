# The shipped default's last stage (config/recipe.yaml: more_language): the glyph stage's model
# and settings, fine-tuned on the language suite's episodes (every gait, speed and style word, many
# phrasings) beside the data of the earlier stages, so that the letters and colours stay learnt.
# Half of the frames say their locomotion clause another way (more_ros.model.rephrase), and frames
# are drawn gait-balanced (weight n_gait ** -0.5), so the rarer gaits are followed in unseen
# wordings too (docs/experiments.md, "Then rephrasing with gait balance").
base: train_glyph_affinity.yaml
more_train:
  ros__parameters:
    steps: 4000
    rephrase: 0.5
    gait_balance: 0.5
