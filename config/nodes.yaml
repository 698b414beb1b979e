# Parameters of the handarm_ros nodes, in the ros__parameters format:
#   ros2 run handarm_ros <node> --ros-args --params-file config/nodes.yaml
# `bringup` and launch/handarm.launch.py load this file (the installed copy,
# share/handarm_ros/config/nodes.yaml). Every parameter is declared by its node
# with a description and its range or choices (`ros2 param describe`); the
# README's "Nodes" section lists them all. What is not here has its default.
# '/**/name' matches the node in any namespace (`-r __ns:=/left`, launch's namespace:=left).
/**/trajectory_generator:
  ros__parameters:
    scenario: ""              # '' = config/scenario_thesis.yaml (section 4.5)
    rate: 200.0               # Hz, set-points per second
    loop: forth_back          # the scenario forth, then back in time, forever
    autostart: true
    goal_law: smooth          # goals on ~/goal: (4.1) between waypoints (linear: (4.2))
/**/hardware_sim:
  ros__parameters:
    dynamics: coupled         # the actuator models drive the direct dynamics of the whole robot
    rate: 200.0               # Hz, measured states per second (the plant steps at 1 kHz)
    rate_factor: 1.0          # simulated seconds per wall second
    publish_clock: false      # true: /clock from the simulated time, for use_sim_time users
    servo_voltage: 6.0        # V, servo bus (4.8 ... 7.4)
    linear_voltage: 12.0      # V, linear actuator bus (6 ... 12)
    latency: 0.0              # s, measurement delay
    fault.power_cut: false
/**/kinematics:
  ros__parameters:
    source: measured          # what the robot does: hardware_sim's actuator states
    accel_cutoff_hz: 50.0     # Hz, low-pass of the acceleration estimate
    marker_rate: 10.0         # Hz, fingertip paths and points for RViz / Foxglove
    trail_length: 200
/**/inverse_dynamics:
  ros__parameters:
    source: setpoint          # the efforts the commanded motion needs (stamps: the set-points')
    publish_reactions: true
    tip_wrench_timeout: 0.0   # s, 0 = a wrench on handarm/tip_wrench/finger_N holds until the next
    wrench_markers: false
/**/vibration_monitor:
  ros__parameters:
    field: position[8]        # finger_1_actuator, the 9th of the 13 in handarm/actuator_states
    window: 2.0               # s analysed (0.5 Hz bins, interpolated to ~0.05 Hz)
    rate: 2.0                 # analyses per second
    band_low: 0.0             # Hz; band_low = band_high = 0: no band warning (e.g. 24.2 for 8.2's finger 1)
    band_high: 0.0
    band_margin: 1.0          # Hz
