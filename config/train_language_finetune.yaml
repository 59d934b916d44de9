# The shipped default's last stage (config/recipe.yaml: more_language): the glyph stage's model
# and settings, fine-tuned on the language suite's episodes (every gait, speed and style word, many
# phrasings) beside the data of the earlier stages, so that the letters and colours stay learnt.
base: train_glyph_affinity.yaml
more_train:
  ros__parameters:
    steps: 4000
