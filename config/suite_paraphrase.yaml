# Selection paraphrases: short phrasings used by neither training nor evaluation suites, for
# choosing between language methods on selection seeds (more-ros eval --direct --seed-base 200000).
# A ROS 2 parameter file (one `suite` section); read by sim_bridge.suite.Suite.load.
suite:
  ros__parameters:
    name: paraphrase
    seeds: {base: 0, count: 200}
    # speed word -> fraction of the expert's top speed (QUARD drew 1/3, 2/3, 1)
    speeds: {slowly: 0.33, normally: 0.67, quickly: 1.0}
    # gait word -> more_ros.command.GAIT_PRESETS name
    gaits: {trotting: trot}
    defaults: {speed: normally, gait: trotting}
    start: {x_m: [-0.5, 0.5], y_m: [-0.5, 0.5], yaw_rad: [-0.5, 0.5]}
    tasks:
      go_to:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [red, green, blue, yellow]
        templates:
          - "proceed to the {colour} {object}"
          - "approach the {colour} {object} now"
        distractors: [1, 2]
      go_avoid:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [red, green, blue, yellow]
        templates:
          - "go to the {colour} {object}, avoiding the obstacle on the way"
          - "reach the {colour} {object} and dodge the obstacle"
        distractors: [0, 1]
      go_through:
        time_limit_s: 15.0
        objects: [rectangle, triangle]
        colours: [green, red, yellow]
        templates:
          - "cross through the {colour} {object} tunnel"
          - "pass the {colour} {object} tunnel"
        distractors: [1, 1]
      crawl:
        time_limit_s: 20.0
        objects: [bar]
        colours: [red, green, blue, yellow]
        templates:
          - "crouch and go beneath the bar"
          - "sneak under the bar"
      distinguish:
        time_limit_s: 20.0
        objects: [a, b, c, d, e]
        colours: [white, yellow, cyan]
        templates:
          - "locate letter {object}"
          - "move to the box with letter {object} on it"
        distractors: [2, 3]
      unload:
        time_limit_s: 15.0
        objects: [traybox]
        colours: [red, green, yellow, blue]
        templates:
          - "deposit the ball in the {colour} traybox"
          - "release the ball into the {colour} traybox"
        distractors: [1, 1]
