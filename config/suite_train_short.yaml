# Short natural phrasings on the scenes of suite_train.yaml (the same seeds give the same scenes):
# no speed or gait clause (so: normally, trotting) and words no training suite uses. Evaluated on
# the evaluation seeds beside suite_train.yaml to measure what the short form costs.
# A ROS 2 parameter file (one `suite` section); read by sim_bridge.suite.Suite.load.
suite:
  ros__parameters:
    name: train_short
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
          - "walk over to the {colour} {object}"
          - "head to the {colour} {object}"
        distractors: [1, 2]
      go_avoid:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [red, green, blue, yellow]
        templates:
          - "reach the {colour} {object} but keep clear of the obstacle"
          - "get to the {colour} {object} avoiding the obstacle"
        distractors: [0, 1]
      go_through:
        time_limit_s: 15.0
        objects: [rectangle, triangle]
        colours: [green, red, yellow]
        templates:
          - "walk through the tunnel shaped like a {object}, the {colour} one"
          - "go into and through the {colour} {object} tunnel"
        distractors: [1, 1]
      crawl:
        time_limit_s: 20.0
        objects: [bar]
        colours: [red, green, blue, yellow]
        templates:
          - "get low and crawl beneath the bar"
          - "duck below the bar"
      distinguish:
        time_limit_s: 20.0
        objects: [a, b, c, d, e]
        colours: [white, yellow, cyan]
        templates:
          - "find letter {object}"
          - "walk up to the box that shows {object}"
        distractors: [2, 3]
      unload:
        time_limit_s: 15.0
        objects: [traybox]
        colours: [red, green, yellow, blue]
        templates:
          - "drop the ball in the {colour} traybox"
          - "empty the ball into the {colour} traybox"
        distractors: [1, 1]
