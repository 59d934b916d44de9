# Language training suite: the scenes of suite_train.yaml (the same seeds), every gait and speed word,
# and eight or more phrasings per task, with and without the speed and gait clause (imperative and
# polite), some with a style phrase (step frequency, foot height, stance width, body height). A
# template that names no speed or gait means the defaults. Data for the default policy.
# A ROS 2 parameter file (one `suite` section); read by sim_bridge.suite.Suite.load.
suite:
  ros__parameters:
    name: train_language
    seeds: {base: 0, count: 200}
    # speed word -> fraction of the expert's top speed (QUARD drew 1/3, 2/3, 1)
    speeds: {slowly: 0.33, normally: 0.67, quickly: 1.0}
    # gait word -> more_ros.command.GAIT_PRESETS name
    gaits: {trotting: trot, pacing: pace, bounding: bound, pronking: pronk}
    # what a phrasing without a speed or gait word means (the robot's everyday walk)
    defaults: {speed: normally, gait: trotting}
    # held out for config/suite_heldout_locomotion.yaml: never in the training data
    speed_gait_pairs: {exclude: [[quickly, pronking], [slowly, bounding], [normally, pacing]]}
    # the phrases a {style} template draws from (more_ros.command.STYLE_PHRASES)
    styles: ["with quick steps", "with slow steps", "with high steps", "with low steps", "with a wide stance",
             "with a narrow stance", "standing tall"]
    start: {x_m: [-0.5, 0.5], y_m: [-0.5, 0.5], yaw_rad: [-0.5, 0.5]}
    tasks:
      go_to:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [red, green, blue, yellow]
        templates:
          - "go to the {colour} {object} {speed} with a {gait} gait"
          - "walk to the {colour} {object} {speed} with a {gait} gait"
          - "please go to the {colour} {object} {speed} with a {gait} gait"
          - "go to the {colour} {object} with a {gait} gait"
          - "walk to the {colour} {object} {speed}"
          - "go to the {colour} {object}"
          - "walk to the {colour} {object}"
          - "please walk to the {colour} {object}"
          - "move to the {colour} {object}"
          - "walk to the {colour} {object} {style}"
          - "go to the {colour} {object} {speed} {style}"
        distractors: [1, 2]
      go_avoid:
        time_limit_s: 20.0
        objects: [ball, cube, cylinder]
        colours: [red, green, blue, yellow]
        templates:
          - "go to the {colour} {object} and avoid the obstacle {speed} with a {gait} gait"
          - "walk to the {colour} {object} and avoid the obstacle {speed} with a {gait} gait"
          - "please go to the {colour} {object} and avoid the obstacle with a {gait} gait"
          - "go to the {colour} {object} around the obstacle {speed}"
          - "go to the {colour} {object} and avoid the obstacle"
          - "walk to the {colour} {object} and avoid the obstacle"
          - "please go to the {colour} {object} without hitting the obstacle"
          - "go around the obstacle to the {colour} {object}"
          - "go to the {colour} {object} and avoid the obstacle {style}"
        distractors: [0, 1]
      go_through:
        time_limit_s: 15.0
        objects: [rectangle, triangle]
        colours: [green, red, yellow]
        templates:
          - "go through the {colour} {object} tunnel {speed} with a {gait} gait"
          - "walk through the {colour} {object} tunnel {speed} with a {gait} gait"
          - "please go through the {colour} {object} tunnel with a {gait} gait"
          - "go through the {colour} {object} tunnel {speed}"
          - "go through the {colour} {object} tunnel"
          - "walk through the {colour} {object} tunnel"
          - "please walk through the {colour} {object} tunnel"
          - "pass through the {colour} {object} tunnel"
          - "go through the {colour} {object} tunnel {style}"
        distractors: [1, 1]
      crawl:
        time_limit_s: 20.0
        objects: [bar]
        colours: [red, green, blue, yellow]
        templates:
          - "crawl under the bar {speed} with a {gait} gait"
          - "please crawl under the bar {speed} with a {gait} gait"
          - "crawl under the bar with a {gait} gait"
          - "crawl under the bar {speed}"
          - "crawl under the bar"
          - "please crawl under the bar"
          - "get down and crawl under the bar"
          - "go under the bar"
          - "crawl under the bar {style}"
      distinguish:
        time_limit_s: 20.0
        objects: [a, b, c, d, e]
        colours: [white, yellow, cyan]
        templates:
          - "distinguish letter {object} {speed} with a {gait} gait"
          - "go to the letter {object} {speed} with a {gait} gait"
          - "please go to the letter {object} {speed} with a {gait} gait"
          - "distinguish letter {object} {speed}"
          - "distinguish letter {object}"
          - "go to the letter {object}"
          - "please go to the letter {object}"
          - "walk to the box with the letter {object}"
          - "go to the letter {object} {style}"
        distractors: [2, 3]
      unload:
        time_limit_s: 15.0
        objects: [traybox]
        colours: [red, green, yellow, blue]
        templates:
          - "unload the ball into the {colour} traybox {speed} with a {gait} gait"
          - "please unload the ball into the {colour} traybox {speed} with a {gait} gait"
          - "unload the ball into the {colour} traybox with a {gait} gait"
          - "unload the ball into the {colour} traybox {speed}"
          - "unload the ball into the {colour} traybox"
          - "please unload the ball into the {colour} traybox"
          - "put the ball into the {colour} traybox"
          - "tip the ball into the {colour} traybox"
          - "unload the ball into the {colour} traybox {style}"
        distractors: [1, 1]
