"""The layers of handarm_ros hold (docs/architecture.md), read from the sources with ``ast``, without
importing anything:

* ``core`` imports nothing outside ``core`` but the standard library and the numerical libraries
  (numpy, scipy, numba, yaml; PyNite, optional, for the elastic phalanges of the modal analysis): it
  runs wherever numpy does, without ROS, matplotlib or the rest of the package;
* the package root's helpers (sizing, export, plots, runs, layouts, ...) import the core and one
  another, not the bag tools;
* ``bags`` imports neither rclpy (nor any ROS Python package) nor the faces ``nodes`` and ``cli``: the
  bag tools read and write files where ROS is not installed;
* ``nodes`` and ``cli`` are the faces: nothing imports them but themselves (the console scripts reach
  them by name, through ``entry.py`` and setup.py's entry points);
* no module uses another module's private name (``from x import _y``, ``x._y``, a private module of
  another package), ours or a library's: what is private may change without notice;
* no two modules import each other, directly or around a longer cycle.

How imports count. Every import is a dependency, wherever it is written: one inside a function (there to
keep ``--help`` and node start-up light) counts as much as one at the top, for the layers and for
cycles. A lazy import hides a cycle from the interpreter, not from the reader: the two modules still
cannot be read, tested or moved one without the other. Only imports under ``if TYPE_CHECKING:`` are left
out of the cycles (they never run; they are how annotations name a type of a module that imports this
one); they still count for the layers. Importing a submodule runs its package's ``__init__`` first; that
implicit edge is not counted (it would make every ``__init__`` that re-exports its submodules a cycle).

The last tests check at run time, by importing, that the core and the bag tools never load ROS.
"""
from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# What the core may import besides itself and the standard library.
CORE_LIBRARIES = {"numpy", "scipy", "numba", "yaml", "Pynite"}
# ROS Python packages: none of them in the core or the bag tools.
ROS_PACKAGES = {"rclpy", "rosidl_runtime_py", "rosidl_parser", "rosbag2_py", "ament_index_python", "launch",
                "launch_ros", "builtin_interfaces", "diagnostic_msgs", "geometry_msgs", "lifecycle_msgs",
                "rcl_interfaces", "rosgraph_msgs", "sensor_msgs", "std_msgs", "std_srvs", "trajectory_msgs",
                "visualization_msgs"}
# The faces: nothing outside them imports them.
FACES = ("handarm_ros.nodes", "handarm_ros.cli")
# The subpackages; the other modules of handarm_ros are the root's helpers.
LAYERS = ("core", "bags", "nodes", "cli")


@dataclass(frozen=True)
class Import:
    module: str  # the importing module
    target: str  # the module imported (for `from m import name`: m.name if that is a module, else m)
    names: tuple[str, ...]  # the names taken from it (`from m import a, b`), () for `import m`
    line: int
    runs: bool  # executed (at module level or in a function), not only under `if TYPE_CHECKING:`

    def __str__(self) -> str:
        what = f"from {self.target} import {', '.join(self.names)}" if self.names else f"import {self.target}"
        return f"{self.module}:{self.line}: {what}"


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _walk(node: ast.AST, runs: bool = True) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool]]:
    """(import statement, whether it runs) for every import under node, in functions too."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.Import | ast.ImportFrom):
            yield child, runs
        elif isinstance(child, ast.If) and _is_type_checking(child):
            for stmt in child.body:
                yield from _walk(ast.Module([stmt], []), False)
            for stmt in child.orelse:
                yield from _walk(ast.Module([stmt], []), runs)
        else:
            yield from _walk(child, runs)


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _top(name: str) -> str:
    return name.split(".")[0]


def _inside(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


class Sources:
    """The modules of one tree (``root``/handarm_ros), parsed, with their imports resolved."""

    def __init__(self, root: Path):
        self.root = root
        self.modules = {self._name(p): p for p in sorted((root / "handarm_ros").rglob("*.py"))}
        self.trees = {m: ast.parse(p.read_text(), str(p)) for m, p in self.modules.items()}
        self.imports = [i for m in self.modules for i in self._imports(m)]

    def _name(self, path: Path) -> str:
        parts = list(path.relative_to(self.root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        return ".".join(parts)

    def resolve(self, module: str, node: ast.ImportFrom) -> str:
        """The absolute name of the module a `from ... import` reads from."""
        if not node.level:
            return node.module or ""
        base = module.split(".")
        if self.modules[module].name != "__init__.py":
            base = base[:-1]
        base = base[:len(base) - (node.level - 1)]
        return ".".join(base + ([node.module] if node.module else []))

    def _imports(self, module: str) -> list[Import]:
        out = []
        for node, runs in _walk(self.trees[module]):
            if isinstance(node, ast.Import):
                out += [Import(module, a.name, (), node.lineno, runs) for a in node.names]
                continue
            base = self.resolve(module, node)
            if base == "__future__":
                continue
            submodules = [a.name for a in node.names if f"{base}.{a.name}" in self.modules]
            names = tuple(a.name for a in node.names if a.name not in submodules)
            out += [Import(module, f"{base}.{n}", (), node.lineno, runs) for n in submodules]
            if names:
                out.append(Import(module, base, names, node.lineno, runs))
        return out

    def module_aliases(self, module: str) -> dict[str, str]:
        """Names bound to a module in ``module``: ``import x.y as z``, ``import numba`` (its top-level
        name), ``from p import m`` where m is a module of ours."""
        out = {}
        for node, _ in _walk(self.trees[module]):
            if isinstance(node, ast.Import):
                for a in node.names:
                    out[a.asname or _top(a.name)] = a.name if a.asname else _top(a.name)
            else:
                base = self.resolve(module, node)
                for a in node.names:
                    if f"{base}.{a.name}" in self.modules:
                        out[a.asname or a.name] = f"{base}.{a.name}"
        return out


def outside_core(src: Sources) -> list[str]:
    allowed = set(sys.stdlib_module_names) | CORE_LIBRARIES
    return [str(i) for i in src.imports if _inside(i.module, "handarm_ros.core")
            and not (_inside(i.target, "handarm_ros.core") or _top(i.target) in allowed)]


def bags_upwards(src: Sources) -> list[str]:
    return [str(i) for i in src.imports if _inside(i.module, "handarm_ros.bags")
            and (_top(i.target) in ROS_PACKAGES or any(_inside(i.target, f) for f in FACES))]


def root_downwards(src: Sources) -> list[str]:
    """Imports of the bag tools by the package root's helpers (sizing, export, plots, runs, ...)."""
    return [str(i) for i in src.imports if i.module.count(".") == 1 and i.module.split(".")[1] not in LAYERS
            and _inside(i.target, "handarm_ros.bags")]


def into_faces(src: Sources) -> list[str]:
    return [str(i) for i in src.imports for face in FACES if _inside(i.target, face) and not _inside(i.module, face)]


def _private_module_owner(target: str) -> str | None:
    """The package a private module belongs to (``a.b._c`` -> ``a.b``), None if no part is private."""
    parts = target.split(".")
    for k, p in enumerate(parts):
        if _private(p):
            return ".".join(parts[:k])
    return None


def private_uses(src: Sources) -> list[str]:
    bad = []
    for i in src.imports:
        owner = _private_module_owner(i.target)
        if owner is not None and not _inside(i.module, owner):
            bad.append(f"{i} (a private module of {owner})")
        if i.target != i.module:
            bad += [f"{i} (private name {n})" for n in i.names if _private(n)]
    for m, t in src.trees.items():
        aliases = src.module_aliases(m)
        for node in ast.walk(t):
            if not (isinstance(node, ast.Attribute) and _private(node.attr)):
                continue
            # down a chain of public attributes to the name it starts from (numba.core.caching._x -> numba);
            # a chain through a private attribute is reported at that one (fast._dyn._cache: at fast._dyn)
            base = node.value
            while isinstance(base, ast.Attribute) and not _private(base.attr):
                base = base.value
            if isinstance(base, ast.Name) and base.id in aliases and aliases[base.id] != m:
                bad.append(f"{m}:{node.lineno}: {ast.unparse(node)} (private attribute of {aliases[base.id]})")
    return sorted(set(bad))


def import_cycles(src: Sources) -> list[list[str]]:
    """The strongly connected components (Tarjan) of more than one module in the graph of the imports
    that run, between the tree's modules."""
    graph: dict[str, set[str]] = {m: set() for m in src.modules}
    for i in src.imports:
        if i.runs and i.target in graph and i.target != i.module:
            graph[i.module].add(i.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


@pytest.fixture(scope="module")
def src():
    return Sources(ROOT)


def test_the_sources_were_found(src):
    assert {"handarm_ros.core.model", "handarm_ros.core.rating", "handarm_ros.sizing", "handarm_ros.nodes.qos",
            "handarm_ros.cli", "handarm_ros.bags.reader"} <= set(src.modules)
    assert len(src.imports) > 300


def test_core_imports_only_the_core_and_numerical_libraries(src):
    bad = outside_core(src)
    assert not bad, "the core imports outside the core:\n" + "\n".join(bad)


def test_bags_import_neither_ros_nor_the_faces(src):
    bad = bags_upwards(src)
    assert not bad, "the bag tools import ROS or a face:\n" + "\n".join(bad)


def test_root_helpers_do_not_import_the_bag_tools(src):
    bad = root_downwards(src)
    assert not bad, "a root helper imports the bag tools (a layer above it):\n" + "\n".join(bad)


def test_nothing_imports_a_face_but_itself(src):
    bad = into_faces(src)
    assert not bad, "a face is imported from outside it:\n" + "\n".join(bad)


def test_no_module_uses_another_modules_private_names(src):
    bad = private_uses(src)
    assert not bad, "private names used across modules:\n" + "\n".join(bad)


def test_no_import_cycle(src):
    cycles = import_cycles(src)
    assert not cycles, "modules that import each other:\n" + "\n".join(" <-> ".join(c) for c in cycles)


# One fault of each kind, and what is allowed beside it.
PLANTED = {
    "__init__.py": "",
    "core/__init__.py": "from .a import f\n",
    "core/a.py": "import numpy\nimport rclpy\nfrom .. import sizing\n\n\ndef f():\n    from . import b\n"
                 "    return b.g\n",
    "core/b.py": "from typing import TYPE_CHECKING\nfrom .a import f, _hidden\nfrom . import c\n"
                 "if TYPE_CHECKING:\n    from ..nodes import qos\nx = c._y\n",
    "core/c.py": "import numba.core.caching\nz = numba.core.caching._CacheLocator\n",
    "sizing.py": "from .core import a\n\n\ndef f():\n    from .bags.reader import read\n",
    "bags/__init__.py": "",
    "bags/reader.py": "def read():\n    import rclpy.serialization\n    from ..cli import _common\n",
    "cli/__init__.py": "from . import _common\n",
    "cli/_common.py": "from ..nodes import qos\n",
    "nodes/__init__.py": "",
    "nodes/qos.py": "from ..core import c\n",
}


def test_the_checks_find_planted_faults(tmp_path):
    """Each rule, on a small tree with faults of each kind, finds exactly those: none passes vacuously."""
    for name, text in PLANTED.items():
        path = tmp_path / "handarm_ros" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    planted = Sources(tmp_path)
    assert outside_core(planted) == ["handarm_ros.core.a:2: import rclpy",
                                     "handarm_ros.core.a:3: import handarm_ros.sizing",
                                     "handarm_ros.core.b:5: import handarm_ros.nodes.qos"]
    assert bags_upwards(planted) == ["handarm_ros.bags.reader:2: import rclpy.serialization",
                                     "handarm_ros.bags.reader:3: import handarm_ros.cli._common"]
    assert root_downwards(planted) == ["handarm_ros.sizing:5: from handarm_ros.bags.reader import read"]
    assert into_faces(planted) == ["handarm_ros.bags.reader:3: import handarm_ros.cli._common",
                                   "handarm_ros.cli._common:1: import handarm_ros.nodes.qos",
                                   "handarm_ros.core.b:5: import handarm_ros.nodes.qos"]
    assert private_uses(planted) == [
        "handarm_ros.bags.reader:3: import handarm_ros.cli._common (a private module of handarm_ros.cli)",
        "handarm_ros.core.b:2: from handarm_ros.core.a import f, _hidden (private name _hidden)",
        "handarm_ros.core.b:6: c._y (private attribute of handarm_ros.core.c)",
        "handarm_ros.core.c:2: numba.core.caching._CacheLocator (private attribute of numba)"]
    # a -> b is lazy and counts; sizing <-> a at module level; b -> nodes.qos runs only under
    # TYPE_CHECKING, so nodes.qos -> c -> ... closes no cycle through it
    assert import_cycles(planted) == [["handarm_ros.core.a", "handarm_ros.core.b", "handarm_ros.sizing"]]


# ---------------------------------------------------------------------------------------------- at run time


def _loaded_ros(code: str) -> str:
    """The ROS modules loaded after running code in a fresh interpreter."""
    code += (f"\nimport sys\nprint(','.join(sorted(m for m in sys.modules if m.split('.')[0] in "
             f"{sorted(ROS_PACKAGES)!r})))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_core_never_loads_ros(src):
    core = sorted(m for m in src.modules if _inside(m, "handarm_ros.core"))
    assert len(core) >= 10
    code = f"import importlib\nfor m in {core!r}:\n    importlib.import_module(m)\n" \
           "import handarm_ros.cli, handarm_ros.sizing, handarm_ros.export\n"
    assert _loaded_ros(code) == "", "the core loaded ROS"


def test_bag_tools_never_load_ros():
    """Writing, reading and inspecting bags works where ROS is not installed."""
    assert _loaded_ros("import handarm_ros.bags, handarm_ros.cli.info\nfrom handarm_ros.bags import bag_info\n") \
        == "", "the bag tools loaded ROS"


def test_the_model_imports_no_algorithm(src):
    """core.model holds data and its layouts only (core.packed, the layout of the kernels' arrays,
    core.elements, the data of the compensation elements a model carries, and core.rotations): building
    a model (core.loader) may use the kinematics, the model module never imports an algorithm.
    core.elements is plain data: it imports nothing of the core."""
    ours = {i.target for i in src.imports if i.module == "handarm_ros.core.model" and _inside(i.target, "handarm_ros")}
    assert ours <= {"handarm_ros.core.rotations", "handarm_ros.core.packed", "handarm_ros.core.elements"}, ours
    assert not [i for i in src.imports if i.module == "handarm_ros.core.elements" and _inside(i.target, "handarm_ros")]
