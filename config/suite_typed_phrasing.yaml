# Typed phrasings on the scenes of suite_train.yaml (the same seeds give the same scenes): two
# instructions per task as a person types them to a robot (capitals, punctuation, "please",
# questions, words of their own), that no training, selection or other evaluation suite uses.
# Written on 2026-12-24 before any policy was run on them and never used to choose one: evaluation
# seeds only. Short (no speed or gait clause: normally, trotting).
# A ROS 2 parameter file (one `suite` section); read by sim_bridge.suite.Suite.load.
suite:
  ros__parameters:
    name: typed_phrasing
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
          - "Hey robot, go over to the {colour} {object}."
          - "I want you at the {colour} {object}, please"
        distractors: [1, 2]
      go_avoid:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [red, green, blue, yellow]
        templates:
          - "Get to the {colour} {object} without bumping into the obstacle."
          - "Make your way to the {colour} {object}; stay away from the obstacle"
        distractors: [0, 1]
      go_through:
        time_limit_s: 15.0
        objects: [rectangle, triangle]
        colours: [green, red, yellow]
        templates:
          - "Can you get through the {colour} {object} tunnel?"
          - "Your goal: the {colour} {object} tunnel. Go through it!"
        distractors: [1, 1]
      crawl:
        time_limit_s: 20.0
        objects: [bar]
        colours: [red, green, blue, yellow]
        templates:
          - "Crawl under that bar over there."
          - "Can you squeeze under the bar?"
      distinguish:
        time_limit_s: 20.0
        objects: [a, b, c, d, e]
        colours: [white, yellow, cyan]
        templates:
          - "Find the box marked {object}, please."
          - "Which box says {object}? Go to it."
        distractors: [2, 3]
      unload:
        time_limit_s: 15.0
        objects: [traybox]
        colours: [red, green, yellow, blue]
        templates:
          - "Put the ball into the {colour} traybox, thanks!"
          - "Bring the ball over to the {colour} traybox and let it go."
        distractors: [1, 1]
