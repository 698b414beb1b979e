"""launch/handarm.launch.py, without a ROS install: `launch` and `launch_ros` are
not installable here, so the file is executed against recording stand-ins of
the few names it imports, and what it would start is checked against what the
package installs: each executable a console script of setup.py whose module
exists, each parameter file a file of config/."""
import ast
import importlib
import importlib.util
import sys
import types
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
LAUNCH = REPO / "launch" / "handarm.launch.py"


class _Rec:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _stub_modules(monkeypatch):
    def mod(name, **attrs):
        m = types.ModuleType(name)
        m.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, m)

    class LaunchDescription(_Rec):
        pass

    class DeclareLaunchArgument(_Rec):
        pass

    class LaunchConfiguration(_Rec):
        pass

    class PathJoinSubstitution(_Rec):
        pass

    class Node(_Rec):
        pass

    class FindPackageShare(_Rec):
        pass

    mod("launch", LaunchDescription=LaunchDescription)
    mod("launch.actions", DeclareLaunchArgument=DeclareLaunchArgument)
    mod("launch.substitutions", LaunchConfiguration=LaunchConfiguration, PathJoinSubstitution=PathJoinSubstitution)
    mod("launch_ros")
    mod("launch_ros.actions", Node=Node)
    mod("launch_ros.substitutions", FindPackageShare=FindPackageShare)
    return Node, DeclareLaunchArgument, PathJoinSubstitution


def _console_scripts():
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "CONSOLE_SCRIPTS":
            entries = [ast.literal_eval(e) for e in node.value.elts]
            return {e.split("=")[0].strip(): e.split("=")[1].strip() for e in entries}
    raise AssertionError("setup.py has no CONSOLE_SCRIPTS")


def test_launch_file_starts_only_installed_executables_with_existing_config(monkeypatch):
    Node, Declare, PathJoin = _stub_modules(monkeypatch)
    spec = importlib.util.spec_from_file_location("handarm_launch", LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    ld = module.generate_launch_description()
    entities = ld.args[0]
    nodes = [e for e in entities if isinstance(e, Node)]
    scripts = _console_scripts()
    assert sorted(n.kwargs["executable"] for n in nodes) == sorted(
        ["trajectory_generator", "hardware_sim", "kinematics", "inverse_dynamics"])
    for n in nodes:
        assert n.kwargs["package"] == "handarm_ros"
        target = scripts[n.kwargs["executable"]]
        mod, func = target.split(":")
        assert importlib.util.find_spec(mod) is not None, target
        assert callable(getattr(importlib.import_module(mod), func))
    # the default parameter file: share/handarm_ros/config/nodes.yaml, from config/nodes.yaml
    declared = {d.args[0]: d.kwargs["default_value"] for d in entities if isinstance(d, Declare)}
    default = declared["params_file"]
    assert isinstance(default, PathJoin)
    parts = default.args[0][1:]
    assert (REPO / Path(*parts)).is_file(), parts
    assert set(declared) == {"namespace", "params_file", "use_sim_time", "sched_fifo"}
    # the real-time priority reaches every node as the environment its runner reads, off by default
    from handarm_ros.nodes.runner import SCHED_FIFO_ENV

    assert declared["sched_fifo"] == ""
    for n in nodes:
        (key, value), = n.kwargs["additional_env"].items()
        assert key == SCHED_FIFO_ENV and value.args == ("sched_fifo",)


def test_nodes_yaml_sections_name_the_nodes():
    data = {k.removeprefix("/**/"): v for k, v in yaml.safe_load((REPO / "config" / "nodes.yaml").read_text()).items()}
    # the four of the launch file, and vibration_monitor, started on its own where a signal is to watch
    assert set(data) == {"trajectory_generator", "hardware_sim", "kinematics", "inverse_dynamics", "vibration_monitor"}
    for name, section in data.items():
        assert set(section) == {"ros__parameters"}, name
