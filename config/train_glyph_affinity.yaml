# The shipped default's last stage: the colour stage (train_colours_finetune.yaml) with two parts
# added by --init-from: a learnt position embedding per image patch and glyph affinity
# (more_ros.model.letters.PatchGlyphAffinity: per patch, whether it shows the letter the
# instruction names, and where in view that letter is). config/recipe.yaml runs it last.
base: train_colours_finetune.yaml
more_train:
  ros__parameters:
    patch_positions: true
    glyph_affinity: true
