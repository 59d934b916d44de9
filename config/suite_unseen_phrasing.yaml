# Unseen phrasings on the scenes of suite_train.yaml (the same seeds give the same scenes): two
# wordings per task that no training, selection or other evaluation suite uses, written before any
# policy was run on them and never used to choose one. Short (no speed or gait clause: normally,
# trotting), with verbs and nouns a person might type that the training templates lack. It
# measures how far a policy's language reaches beyond the phrasings it was chosen on.
# A ROS 2 parameter file (one `suite` section); read by sim_bridge.suite.Suite.load.
suite:
  ros__parameters:
    name: unseen_phrasing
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
          - "stroll up to the {colour} {object}"
          - "could you approach the {colour} {object}"
        distractors: [1, 2]
      go_avoid:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [red, green, blue, yellow]
        templates:
          - "steer around the obstacle and reach the {colour} {object}"
          - "head for the {colour} {object}, dodging the obstacle"
        distractors: [0, 1]
      go_through:
        time_limit_s: 15.0
        objects: [rectangle, triangle]
        colours: [green, red, yellow]
        templates:
          - "traverse the {colour} {object} tunnel"
          - "walk right through the {colour} tunnel shaped like a {object}"
        distractors: [1, 1]
      crawl:
        time_limit_s: 20.0
        objects: [bar]
        colours: [red, green, blue, yellow]
        templates:
          - "keep your back down and sneak beneath the bar"
          - "lower your body and creep under the bar"
      distinguish:
        time_limit_s: 20.0
        objects: [a, b, c, d, e]
        colours: [white, yellow, cyan]
        templates:
          - "go stand by the box that has {object} printed on it"
          - "the box with the letter {object} on it, walk there"
        distractors: [2, 3]
      unload:
        time_limit_s: 15.0
        objects: [traybox]
        colours: [red, green, yellow, blue]
        templates:
          - "place the ball in the {colour} traybox"
          - "deliver the ball to the {colour} traybox"
        distractors: [1, 1]
