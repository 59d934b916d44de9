# Selection locomotion suite: the held-out gait and speed pairs of suite_heldout_locomotion.yaml in
# other phrasings that no training or evaluation suite uses (nor more_ros.model.rephrase's forms),
# for choosing between language methods on selection seeds (more-ros eval --direct --seed-base 200000).
# The scenes are suite_heldout.yaml's kinds (disjoint from training); gait and speed compliance
# are its figures.
suite:
  ros__parameters:
    name: locomotion_selection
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
          - "proceed to the {colour} {object} {gait} {speed}"
          - "approach the {colour} {object} {speed} and keep {gait}"
        distractors: [1, 2]
      go_avoid:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [red, green, blue, yellow]
        templates:
          - "reach the {colour} {object} and dodge the obstacle, {gait} {speed}"
        distractors: [0, 1]
      go_through:
        time_limit_s: 15.0
        objects: [rectangle, triangle]
        colours: [green, red, yellow]
        templates:
          - "cross through the {colour} {object} tunnel {speed} and {gait}"
        distractors: [1, 1]
      crawl:
        time_limit_s: 20.0
        objects: [bar]
        colours: [red, green, blue, yellow]
        templates:
          - "sneak under the bar {gait} {speed}"
      distinguish:
        time_limit_s: 20.0
        objects: [a, b, c, d, e]
        colours: [white, yellow, cyan]
        templates:
          - "locate letter {object} and go there {speed} while you keep {gait}"
        distractors: [2, 3]
      unload:
        time_limit_s: 15.0
        objects: [traybox]
        colours: [red, green, yellow, blue]
        templates:
          - "deposit the ball in the {colour} traybox {gait} {speed}"
        distractors: [1, 1]
