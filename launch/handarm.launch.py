"""Start the handarm_ros node suite, one process per node, with config/nodes.yaml.

    ros2 launch handarm_ros handarm.launch.py [namespace:=left] [params_file:=my_nodes.yaml]
        [use_sim_time:=true] [sched_fifo:=50]

The same nodes and parameters as the `bringup` executable (which runs them in
one process, with a status line); here each node is its own process, so one
can be restarted alone. robot_state_publisher is not started: the kinematics
node already publishes /robot_description (latched) and /joint_states of every
URDF joint, so add robot_state_publisher (with its robot_description taken
from the topic) when TF is wanted.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

NODES = ("trajectory_generator", "hardware_sim", "kinematics", "inverse_dynamics")


def generate_launch_description():
    namespace = LaunchConfiguration("namespace")
    params_file = LaunchConfiguration("params_file")
    use_sim_time = LaunchConfiguration("use_sim_time")
    sched_fifo = LaunchConfiguration("sched_fifo")
    default_params = PathJoinSubstitution([FindPackageShare("handarm_ros"), "config", "nodes.yaml"])
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="", description="namespace of every node and topic"),
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="the nodes' parameters (ros__parameters format)"),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="follow /clock (set hardware_sim's publish_clock too)"),
        DeclareLaunchArgument("sched_fifo", default_value="",
                              description="real-time priority 1-98 of every node's threads (SCHED_FIFO, needs "
                                          "CAP_SYS_NICE or an rtprio limit); empty: the default scheduler"),
        *[Node(package="handarm_ros", executable=name, name=name, namespace=namespace, output="screen",
               parameters=[params_file, {"use_sim_time": use_sim_time}],
               additional_env={"HANDARM_SCHED_FIFO": sched_fifo})
          for name in NODES],
    ])
