"""config/nodes.yaml is what the nodes declare: loaded through rclpy's own
--params-file parsing, every key is a declared parameter of its node and
takes the file's value (a typo or a stale name would otherwise be ignored
silently by rclpy)."""
from pathlib import Path

import pytest
import yaml

from handarm_ros.nodes.hardware_sim import HardwareSimNode
from handarm_ros.nodes.inverse_dynamics import InverseDynamicsNode
from handarm_ros.nodes.kinematics import KinematicsNode
from handarm_ros.nodes.trajectory_generator import TrajectoryGeneratorNode
from handarm_ros.nodes.vibration_monitor import VibrationMonitorNode

NODES_YAML = Path(__file__).resolve().parents[1] / "config" / "nodes.yaml"
CLASSES = {"trajectory_generator": TrajectoryGeneratorNode, "hardware_sim": HardwareSimNode,
           "kinematics": KinematicsNode, "inverse_dynamics": InverseDynamicsNode,
           "vibration_monitor": VibrationMonitorNode}


@pytest.mark.parametrize("namespace", ["", "/left"])
def test_every_key_of_nodes_yaml_is_declared_and_applied(ros, namespace):
    data = {k.removeprefix("/**/"): v for k, v in yaml.safe_load(NODES_YAML.read_text()).items()}
    assert set(data) == set(CLASSES)
    for name, cls in CLASSES.items():
        node = ros.add(cls(context=ros.context, namespace=namespace,
                           cli_args=["--ros-args", "--params-file", str(NODES_YAML)]))
        for key, value in data[name]["ros__parameters"].items():
            assert node.has_parameter(key), f"{name}: {key} is not a parameter of the node"
            assert node.get_parameter(key).value == value, (name, key)
