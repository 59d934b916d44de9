"""The deployed node graph on a full ROS 2 install: what ``more-ros up`` starts, as a launch file.

    ros2 launch more_ros more_ros.launch.py
    ros2 launch more_ros more_ros.launch.py checkpoint:=/path/model.safetensors task:=crawl seed:=100003 \
        record:=/path/bags/run1 use_vla:=false

The nodes, their params files and fixed parameters come from the installed
share/more_ros/config/graph.yaml (read with the same loader as ``more-ros up``), so both
ways of starting the graph stay alike; the launch arguments override what ``up``'s
options override. ROS_DOMAIN_ID comes from the environment, as for any launch.
"""
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import EnvironmentVariable, LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from launch import LaunchDescription
from more_ros.deploy.up import RECORDER, SIM, VLA, load_graph

PACKAGE = "more_ros"


def generate_launch_description() -> LaunchDescription:
    graph = load_graph(Path(get_package_share_directory(PACKAGE)) / "config" / "graph.yaml")
    sim = graph.nodes[SIM].parameters
    checkpoint = LaunchConfiguration("checkpoint")
    record = LaunchConfiguration("record")
    actions = [
        DeclareLaunchArgument("checkpoint", default_value=str(graph.nodes[VLA].parameters.get("checkpoint", "")),
                              description="MoRE checkpoint for vla_node ('' = the shipped default)"),
        DeclareLaunchArgument("task", default_value=str(sim.get("task", "")),
                              description="sim_node's task scene ('' = the empty arena)"),
        DeclareLaunchArgument("seed", default_value=str(sim.get("seed", 0)), description="sim_node's scene seed"),
        DeclareLaunchArgument("record", default_value="",
                              description="a new rosbag2 directory: also start recorder_node writing it there"),
        DeclareLaunchArgument("use_vla", default_value=str(graph.nodes[VLA].enabled).lower(),
                              description="start vla_node"),
    ]
    # like `up`: a variable the caller has set wins over the graph file's default
    actions += [SetEnvironmentVariable(name, EnvironmentVariable(name, default_value=value))
                for name, value in graph.env.items()]
    overrides = {
        SIM: {"task": ParameterValue(LaunchConfiguration("task"), value_type=str),
              "seed": ParameterValue(LaunchConfiguration("seed"), value_type=int)},
        VLA: {"checkpoint": ParameterValue(checkpoint, value_type=str)},
        RECORDER: {"bag_path": ParameterValue(record, value_type=str)},
    }
    conditions = {
        VLA: IfCondition(LaunchConfiguration("use_vla")),
        RECORDER: IfCondition(PythonExpression(["'", record, "' != ''"])),
    }
    for name, spec in graph.nodes.items():
        if name not in conditions and not spec.enabled:
            continue
        parameters = ([str(spec.params_file)] if spec.params_file else []) + \
            [{**spec.parameters, **overrides.get(name, {})}]
        actions.append(Node(package=PACKAGE, executable=spec.executable, output="screen", emulate_tty=True,
                            parameters=parameters, condition=conditions.get(name)))
    return LaunchDescription(actions)
