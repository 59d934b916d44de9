# Held-out suite (after QUART's out-of-distribution evaluation): unseen colours
# (gold, orange, pink, purple), more distractors, unseen phrasings, other start poses
# (targets further to the side, so the robot must turn), seeds disjoint from training.
suite:
  ros__parameters:
    name: heldout
    seeds: {base: 100000, count: 50}
    speeds: {slowly: 0.33, normally: 0.67, quickly: 1.0}
    gaits: {trotting: trot}
    start: {x_m: [-1.0, 1.0], y_m: [-1.0, 1.0], yaw_rad: [-3.14159, 3.14159]}
    tasks:
      go_to:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [gold, orange, pink, purple]
        templates:
          - "head over to the {colour} {object} {speed} using a {gait} gait"
          - "approach the {colour} {object}, moving {speed} with a {gait} gait"
        distractors: [2, 4]
        params: {target_bearing_rad: [-0.6, 0.6], target_distance_m: [2.2, 3.4]}
      go_avoid:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [gold, orange, pink, purple]
        templates:
          - "reach the {colour} {object} without bumping into the obstacle, {speed} with a {gait} gait"
        distractors: [1, 2]
        params: {target_bearing_rad: [-0.5, 0.5]}
      go_through:
        time_limit_s: 15.0
        objects: [rectangle, triangle]
        colours: [gold, orange, pink, purple]
        templates:
          - "pass through the {object} tunnel that is {colour} {speed} with a {gait} gait"
        distractors: [1, 2]
        params: {tunnel_bearing_rad: [-0.45, 0.45], distractor_distance_m: [1.8, 3.6], distractor_bearing_rad: [-1.2, 1.2]}
      crawl:
        time_limit_s: 20.0
        objects: [bar]
        colours: [gold, orange, pink, purple]
        templates:
          - "duck under the {colour} bar {speed} with a {gait} gait"
        params: {bar_bearing_rad: [-0.35, 0.35]}
      distinguish:
        time_limit_s: 20.0
        objects: [a, b, c, d, e]
        colours: [gold, orange, pink, purple]
        templates:
          - "find the box marked {object} and walk to it {speed} with a {gait} gait"
        distractors: [3, 4]
        params: {row_bearing_rad: [-0.35, 0.35]}
      unload:
        time_limit_s: 15.0
        objects: [traybox]
        colours: [gold, orange, pink, purple]
        templates:
          - "drop the ball into the {colour} traybox {speed} with a {gait} gait"
        distractors: [1, 2]
        params: {traybox_bearing_rad: [-0.45, 0.45], distractor_distance_m: [1.6, 3.6], distractor_bearing_rad: [-1.2, 1.2]}
