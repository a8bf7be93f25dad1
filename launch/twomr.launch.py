"""Start the three twomr nodes with one params file, as `twomr bringup` does.

ros2 launch twomr twomr.launch.py [params_file:=FILE] [lockstep:=true] [controller:=ismc]

Starts plant_node, trajectory_node and controller_node with one params file, as
`twomr bringup` does (which is what to use where `ros2 launch` is not installed).
`lockstep:=true` applies the same overrides as `twomr bringup --lockstep`. The params
file and the overrides are validated by twomr_sim.system.plan, as bring-up does, before
any node starts: a bad value stops the launch with the file, the key and what is accepted.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def _nodes(context):
    from twomr_control.parameters.table import NODES
    from twomr_sim.system.plan import plan
    params = LaunchConfiguration("params_file").perform(context)
    lockstep = LaunchConfiguration("lockstep").perform(context).lower() == "true"
    controller = LaunchConfiguration("controller").perform(context)
    extra = {"controller_node": {"controller": controller}} if controller else None
    p = plan(params, lockstep=lockstep, extra=extra)     # ConfigError: nothing starts
    return [Node(package="twomr", executable=n, name=n, output="screen",
                 parameters=[params, p.overrides[n]])
            for n in NODES]


def generate_launch_description():
    default = PathJoinSubstitution([FindPackageShare("twomr"), "config", "paper_uturn.yaml"])
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default,
                              description="ROS 2 parameters file for the three nodes"),
        DeclareLaunchArgument("lockstep", default_value="false",
                              description="true: lockstep simulation on /clock"),
        DeclareLaunchArgument("controller", default_value="",
                              description="override controller_node.controller"),
        OpaqueFunction(function=_nodes),
    ])
