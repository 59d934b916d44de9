# Grounding suite (training data): the paired-target suite's scenes (`suite_paired.yaml`), cut
# short at 2.5 s, so most frames are the ones where only the instruction says which way to turn.
# Go to has 1-3 distractors and targets up to ±0.6 rad to the side; some of those start outside
# the camera's view (±0.51 rad), where the expert's turn cannot be read from the image.
# Seeds from 800000, apart from every other suite's. Measured in session 11 (MODEL_CARD.md):
# 4,000 episodes (about 105k frames) with c5's data and colour affinity (a1). Not part of
# `make checkpoint`.
# A ROS 2 parameter file (one `suite` section); read by sim_bridge.suite.Suite.load.
suite:
  ros__parameters:
    name: grounding
    seeds: {base: 800000, count: 8000}
    speeds: {slowly: 0.33, normally: 0.67, quickly: 1.0}
    gaits: {trotting: trot}
    start: {x_m: [-0.5, 0.5], y_m: [-0.5, 0.5], yaw_rad: [-0.5, 0.5]}
    tasks:
      go_to:
        time_limit_s: 2.5
        objects: [ball, cube, cylinder]
        colours: [red, green, blue, yellow, white, black, cyan, brown, magenta]
        templates:
          - "go to the {colour} {object} {speed} with a {gait} gait"
          - "walk to the {colour} {object} {speed} with a {gait} gait"
        distractors: [1, 3]
        params: {paired_targets: 1, target_bearing_rad: [-0.6, 0.6]}
      distinguish:
        time_limit_s: 2.5
        objects: [a, b, c, d, e]
        colours: [red, green, blue, yellow, white, cyan, brown, magenta]
        templates:
          - "distinguish letter {object} {speed} with a {gait} gait"
        distractors: [2, 3]
        params: {paired_targets: 1}
