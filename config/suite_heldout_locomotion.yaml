# Held-out locomotion suite: the gait and speed pairs the language training suite
# (suite_train_language.yaml) leaves out, in phrasings no training suite uses, on the scenes of
# suite_heldout.yaml's seeds (disjoint from training). Gait and speed compliance are its figures.
suite:
  ros__parameters:
    name: heldout_locomotion
    seeds: {base: 100000, count: 50}
    speeds: {slowly: 0.33, normally: 0.67, quickly: 1.0}
    gaits: {trotting: trot, pacing: pace, bounding: bound, pronking: pronk}
    defaults: {speed: normally, gait: trotting}
    speed_gait_pairs: {only: [[quickly, pronking], [slowly, bounding], [normally, pacing]]}
    start: {x_m: [-0.5, 0.5], y_m: [-0.5, 0.5], yaw_rad: [-0.5, 0.5]}
    tasks:
      go_to:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [red, green, blue, yellow]
        templates:
          - "make your way to the {colour} {object} {speed}, {gait}"
          - "you should reach the {colour} {object} {speed} in a {gait} gait"
        distractors: [1, 2]
      go_avoid:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [red, green, blue, yellow]
        templates:
          - "steer clear of the obstacle and reach the {colour} {object} {speed}, {gait}"
        distractors: [0, 1]
      go_through:
        time_limit_s: 15.0
        objects: [rectangle, triangle]
        colours: [green, red, yellow]
        templates:
          - "get through the {colour} {object} tunnel {speed}, {gait}"
        distractors: [1, 1]
      crawl:
        time_limit_s: 20.0
        objects: [bar]
        colours: [red, green, blue, yellow]
        templates:
          - "stay low and pass beneath the bar {speed}, {gait}"
      distinguish:
        time_limit_s: 20.0
        objects: [a, b, c, d, e]
        colours: [white, yellow, cyan]
        templates:
          - "head for the box showing letter {object} {speed}, {gait}"
        distractors: [2, 3]
      unload:
        time_limit_s: 15.0
        objects: [traybox]
        colours: [red, green, yellow, blue]
        templates:
          - "drop off the ball in the {colour} traybox {speed}, {gait}"
        distractors: [1, 1]
