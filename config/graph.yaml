# The deployed node graph: what `more-ros up` starts, one OS process per enabled node, and
# what launch/more_ros.launch.py starts on a full ROS 2 install. Not a ROS parameter file.
#
# Each node runs as  <executable> --ros-args --params-file <params_file> -p name:=value ...
#   executable:  a console script of this package (looked up next to the running Python,
#                else run from its module), or a path
#   params_file: a ROS 2 parameter file; a relative name is looked up next to this file,
#                then in the package's config/ (source tree or share directory)
#   parameters:  overrides of the params file (-p name:=value; scalars or lists)
#   enabled:     false = listed but not started (options of `more-ros up` switch some on)
#
# The sim runs in real time and the others on its /clock (use_sim_time), so a sim that
# cannot keep up on a slow machine slows the whole graph down evenly.
env:  # defaults for the children's environment (a variable already set wins)
  MUJOCO_GL: egl              # headless rendering
  PYOPENGL_PLATFORM: egl
nodes:
  sim_node:
    executable: sim_node
    params_file: sim.yaml
    parameters:
      mode: realtime
      task: go_to             # --task / --seed; "" = the empty arena
      seed: 100000            # evaluation seeds start at 100000 (never trained on)
      image_width: 120        # the model's input size, as demo and eval render it
      image_height: 120
      # the robot stands until `more-ros instruct` sends an instruction, instead of
      # walking off on the scene's own one at every reset
      publish_instruction: false
  gait_controller_node:
    executable: gait_controller_node
    params_file: gait.yaml
    parameters:
      use_sim_time: true
  vla_node:                   # --no-vla leaves it out; --checkpoint sets its checkpoint
    executable: vla_node
    params_file: vla.yaml
    parameters:
      use_sim_time: true
  recorder_node:              # --record BAG_DIR starts it with bag_path:=BAG_DIR
    executable: recorder_node
    params_file: collect.yaml
    enabled: false
  expert_node:                # a scripted expert on the sim's privileged state, instead of vla_node
    executable: expert_node
    params_file: collect.yaml
    parameters:
      use_sim_time: true
    enabled: false
