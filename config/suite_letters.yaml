# Letter-reading augmentation suite: the training suite's Distinguish task alone, its own seeds,
# and boxes in any training colour but black (the letters are black), so box colour is no cue.
# The held-out suite's box colours (gold, orange, pink, purple), phrasing, row bearings and
# distractor counts stay unseen. Measured (docs/experiments.md, "Grounding probe and
# paired-target data"): 1,080 more letter episodes did not lift Distinguish. Not part of
# `make checkpoint`.
# A ROS 2 parameter file (one `suite` section); read by sim_bridge.suite.Suite.load.
suite:
  ros__parameters:
    name: letters
    seeds: {base: 600000, count: 1000}
    speeds: {slowly: 0.33, normally: 0.67, quickly: 1.0}
    gaits: {trotting: trot}
    start: {x_m: [-0.5, 0.5], y_m: [-0.5, 0.5], yaw_rad: [-0.5, 0.5]}
    tasks:
      distinguish:
        time_limit_s: 20.0
        objects: [a, b, c, d, e]
        colours: [red, green, blue, yellow, white, cyan, brown, magenta]
        templates:
          - "distinguish letter {object} {speed} with a {gait} gait"
        distractors: [2, 3]
