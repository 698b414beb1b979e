"""The layout's promise: the core never imports rclpy, so it runs where numpy does."""
import subprocess
import sys
from pathlib import Path

CORE = Path(__file__).resolve().parents[1] / "handarm_ros" / "core"


def test_core_never_imports_rclpy():
    modules = sorted(p.stem for p in CORE.glob("*.py") if p.stem != "__init__")
    code = (
        "import sys, importlib\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module('handarm_ros.core.' + m)\n"
        "import handarm_ros.cli, handarm_ros.sizing, handarm_ros.export\n"
        "bad = sorted(m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.'))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"the core imported {out.stdout.strip()}"
    assert len(modules) >= 10  # the glob found the core


def test_core_sources_do_not_mention_rclpy_imports():
    for p in CORE.glob("*.py"):
        for line in p.read_text().splitlines():
            s = line.strip()
            assert not (s.startswith("import rclpy") or s.startswith("from rclpy")), f"{p.name}: {s}"


def test_the_model_imports_no_algorithm():
    """core.model holds data and its layouts only (it may import core.packed, the layout of the kernels'
    arrays, core.elements, the data of the compensation elements a model carries,
    and core.rotations): building a model (core.loader) may use the kinematics, the model module never
    imports an algorithm, so the two cannot import each other."""
    src = (CORE / "model.py").read_text()
    imports = {line.split()[1] for line in src.splitlines() if line.strip().startswith("from .") and " . " not in line}
    imports |= {line.split()[3] for line in src.splitlines() if line.strip().startswith("from . import")}
    assert imports <= {".rotations", "packed", ".elements"}, imports
    # core.elements (the compensation elements a model carries) is plain data: it imports nothing of the core
    elements = (CORE / "elements.py").read_text()
    assert not [ln for ln in elements.splitlines() if ln.strip().startswith("from .")]


def test_bag_tools_never_import_rclpy():
    """Writing, reading and inspecting bags works where ROS is not installed."""
    code = ("import sys, handarm_ros.bags, handarm_ros.cli.info\n"
            "from handarm_ros.bags import bag_info\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py', 'sensor_msgs'))\n"
            "print(','.join(bad))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"the bag tools imported {out.stdout.strip()}"
