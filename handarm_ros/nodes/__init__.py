"""The ROS 2 node suite: one module per node, each a thin translator between
messages/parameters and calls into :mod:`handarm_ros.core`.

* :mod:`.messages`: message <-> array conversion (the only place a layout is defined);
* :mod:`.qos`, :mod:`.params`, :mod:`.diagnostics`, :mod:`.runner`: QoS and topic names, parameter
  declaration, diagnostics, the main() body.
"""
