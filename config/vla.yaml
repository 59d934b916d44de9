vla_node:
  ros__parameters:
    checkpoint: ""          # empty: the shipped default (more_ros/assets/more_default.safetensors)
    rate_hz: 5.0            # actions per second on the latest image
    image_topic: /camera/image_raw
    # raw: sensor_msgs/Image (rgb8, bgr8, rgba8, bgra8) on image_topic; compressed: sensor_msgs/CompressedImage
    # (JPEG or PNG) on image_topic + /compressed, as image_transport's compressed plugin publishes
    image_transport: raw
    instruction_topic: /instruction
    command_topic: /more/command
    cmd_vel_topic: /cmd_vel
    # 1: in the graph the sim and the gait controller take the other cores' time, and a second
    # torch thread then waits on them (soak, 2 cores: command age p99 171 ms with 1, 820 ms with 2)
    num_threads: 1
    # onnx: the decode's guess and recheck passes as ONNX Runtime graphs (exported on the first start
    # of a checkpoint, about 15 s, then cached in ~/.cache/more_ros/onnx); torch: eager. The same
    # bins either way (the last action is the guess each decode checks).
    inference_engine: onnx
    terminal_confirmations: 3  # consecutive T = 1 steps that end an episode (1: the first one)
    # true: an instruction is said again in the training templates' words before the model reads it
    # ("Can you squeeze under the bar?" -> "crawl under the bar normally with a trotting gait";
    # more_ros/model/normalise.py, `more-ros read`), unless its words leave a doubt; false: as typed
    normalise_instructions: true
