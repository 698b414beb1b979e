# Parameters of the handarm_ros nodes, in the ros__parameters format:
#   ros2 run handarm_ros <node> --ros-args --params-file config/nodes.yaml
# `bringup` and launch/handarm.launch.py load this file (the installed copy,
# share/handarm_ros/config/nodes.yaml). Every parameter is declared by its node
# with a description and a range: `ros2 param describe /<node> <name>`. The
# README's "Nodes" section lists them all; what is not here has its default.
trajectory_generator:
  ros__parameters:
    rate: 200.0            # Hz, set-points per second
    loop: forth_back       # the thesis scenario forth, then back, forever
    autostart: true
    goal_law: smooth       # goals on ~/goal interpolated by (4.1)
hardware_sim:
  ros__parameters:
    rate: 200.0            # Hz, measured states per second
    dynamics: coupled      # the actuator models drive the direct dynamics of the whole robot
kinematics:
  ros__parameters:
    source: measured       # what the robot does: hardware_sim's actuator states
    marker_rate: 10.0      # Hz
inverse_dynamics:
  ros__parameters:
    source: setpoint       # the efforts the commanded motion needs (stamps: the set-points')
