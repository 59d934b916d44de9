# Paired-target suite (training data): Go to and Distinguish with `paired_targets`, so seeds 2k
# and 2k + 1 show one scene and name two different props of it as the target. The first frame
# alone cannot tell the two episodes apart; the instruction must. Wording, start poses, bearings
# and distractor counts are the training suite's; Go to has the colour suite's nine colours and
# Distinguish's boxes every training colour but black (its letters are black). None of the
# held-out suite's colours is here, and the seeds are apart from every other suite's.
# Measured (docs/experiments.md, "Grounding probe and paired-target data"): 1,200 such episodes
# did not make the policy follow the named prop. Not part of `make checkpoint`.
# A ROS 2 parameter file (one `suite` section); read by sim_bridge.suite.Suite.load.
suite:
  ros__parameters:
    name: paired
    seeds: {base: 700000, count: 2000}
    speeds: {slowly: 0.33, normally: 0.67, quickly: 1.0}
    gaits: {trotting: trot}
    start: {x_m: [-0.5, 0.5], y_m: [-0.5, 0.5], yaw_rad: [-0.5, 0.5]}
    tasks:
      go_to:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [red, green, blue, yellow, white, black, cyan, brown, magenta]
        templates:
          - "go to the {colour} {object} {speed} with a {gait} gait"
          - "walk to the {colour} {object} {speed} with a {gait} gait"
        distractors: [1, 2]
        params: {paired_targets: 1}
      distinguish:
        time_limit_s: 20.0
        objects: [a, b, c, d, e]
        colours: [red, green, blue, yellow, white, cyan, brown, magenta]
        templates:
          - "distinguish letter {object} {speed} with a {gait} gait"
        distractors: [2, 3]
        params: {paired_targets: 1}
