# The scenes and instructions of suite_train.yaml in QUART's full prompt form ("What action should
# the legged robot take to {instruction} {speed} with a {gait} gait?"; FACTS.md), the form the
# paper's models were prompted with. Six words the small model does not know come first: 42-48
# tokens spelled out, so the layout shortens them to fit its 24 text slots. Evaluation seeds.
# A ROS 2 parameter file (one `suite` section); read by sim_bridge.suite.Suite.load.
suite:
  ros__parameters:
    name: quart_prompt
    seeds: {base: 0, count: 200}
    # speed word -> fraction of the expert's top speed (QUARD drew 1/3, 2/3, 1)
    speeds: {slowly: 0.33, normally: 0.67, quickly: 1.0}
    # gait word -> more_ros.command.GAIT_PRESETS name
    gaits: {trotting: trot}
    start: {x_m: [-0.5, 0.5], y_m: [-0.5, 0.5], yaw_rad: [-0.5, 0.5]}
    tasks:
      go_to:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [red, green, blue, yellow]
        templates:
          - "What action should the legged robot take to go to the {colour} {object} {speed} with a {gait} gait?"
          - "What action should the legged robot take to walk to the {colour} {object} {speed} with a {gait} gait?"
        distractors: [1, 2]
      go_avoid:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [red, green, blue, yellow]
        templates:
          - "What action should the legged robot take to go to the {colour} {object} and avoid the obstacle {speed} with a {gait} gait?"
        distractors: [0, 1]
      go_through:
        time_limit_s: 15.0
        objects: [rectangle, triangle]
        colours: [green, red, yellow]
        templates:
          - "What action should the legged robot take to go through the {colour} {object} tunnel {speed} with a {gait} gait?"
        distractors: [1, 1]
      crawl:
        time_limit_s: 20.0
        objects: [bar]
        colours: [red, green, blue, yellow]
        templates:
          - "What action should the legged robot take to crawl under the bar {speed} with a {gait} gait?"
      distinguish:
        time_limit_s: 20.0
        objects: [a, b, c, d, e]
        colours: [white, yellow, cyan]
        templates:
          - "What action should the legged robot take to distinguish letter {object} {speed} with a {gait} gait?"
        distractors: [2, 3]
      unload:
        time_limit_s: 15.0
        objects: [traybox]
        colours: [red, green, yellow, blue]
        templates:
          - "What action should the legged robot take to unload the ball into the {colour} traybox {speed} with a {gait} gait?"
        distractors: [1, 1]
