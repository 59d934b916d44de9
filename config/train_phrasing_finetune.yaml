# The shipped default's last stage (config/recipe.yaml: more_phrasing): the language stage's model
# and settings, fine-tuned for 2,000 steps on the language stage's expert data and a DAgger round
# that the language stage drives, with filler words (more_ros.model.rephrase.insert_fillers): per
# word, a chance that a word no label depends on is put before it ("go into and through the ...
# tunnel"), so that such words in a person's instruction do not change what the robot does.
base: train_language_finetune.yaml
more_train:
  ros__parameters:
    steps: 2000
    filler_words: 0.1
