"""Strict reading of YAML mappings: every key known, every value checked, and
each refusal naming the dotted key and the reason.

:func:`read_yaml` reads a model or scenario file: at most
:data:`MAX_FILE_BYTES`, UTF-8 text, valid YAML, each key of a mapping written
once (PyYAML's own loader keeps the last of two equal keys silently, which
once flipped the sign of gravity). Angles may be written as expressions of
pi, kept small (:data:`MAX_EXPRESSION_CHARS`, :data:`MAX_EXPRESSION_NODES`).
"""
from __future__ import annotations

import ast
import math
import operator
import os
import stat
from pathlib import Path
from typing import Any
from collections.abc import Callable, Iterable

import numpy as np
import yaml

from .errors import ConfigError

_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}
# An angle is written like "-5*pi/12"; anything much longer is not an angle.
MAX_EXPRESSION_CHARS = 120
MAX_EXPRESSION_NODES = 64  # numbers, names and operators as written: 16 terms of "pi/64" are 63
# The default model is 13 kB; a scenario of thousands of waypoints stays far below.
MAX_FILE_BYTES = 16 * 2**20
# No length, mass, angle or time of a model or scenario comes near this: a bound
# that keeps every product of them finite.
MAX_MAGNITUDE = 1e15


class PlausibilityWarning(UserWarning):
    """A value that is valid but far outside what a hand-arm robot has (a
    100 m link, a 1 t body): usually a unit slip (mm for m, g for kg)."""


def _eval(node: ast.AST) -> float:
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return float(node.value)
    if isinstance(node, ast.Name) and node.id == "pi":
        return math.pi
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _eval(node.operand)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_eval(node.left), _eval(node.right))
    raise ValueError("only numbers, pi, + - * / and parentheses are allowed")


def shown(value: Any, limit: int = 60) -> str:
    """repr(value) cut to ``limit`` characters, for a one-line message."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _expression(text: str) -> float:
    """The value of a small arithmetic expression of numbers and pi."""
    if len(text) > MAX_EXPRESSION_CHARS:
        raise ValueError(f"longer than {MAX_EXPRESSION_CHARS} characters ({len(text)}): "
                         "write the value, or a short expression such as 3*pi/4")
    tree = ast.parse(text, mode="eval")
    # terms (numbers, names) and operators as written: not the parser's context nodes
    nodes = sum(isinstance(n, (ast.Constant, ast.Name, ast.BinOp, ast.UnaryOp, ast.Call, ast.Attribute,
                               ast.Subscript, ast.Compare, ast.BoolOp)) for n in ast.walk(tree))
    if nodes > MAX_EXPRESSION_NODES:
        raise ValueError(f"more than {MAX_EXPRESSION_NODES} terms and operators ({nodes}): "
                         "write the value, or a short expression such as 3*pi/4")
    return _eval(tree.body)


def number(value: Any, key: str) -> float:
    """A finite float; strings such as '3*pi/4' are accepted, as the thesis writes angles so."""
    if isinstance(value, bool):
        raise ConfigError(key, f"expected a number, got {value!r}")
    if isinstance(value, (int, float)):
        try:
            out = float(value)
        except OverflowError:  # a YAML integer of hundreds of digits
            raise ConfigError(key, f"must be finite, got an integer of {len(str(value))} digits") from None
    elif isinstance(value, str):
        try:
            out = _expression(value)
        except (SyntaxError, ValueError, ZeroDivisionError, OverflowError, RecursionError, MemoryError) as exc:
            text = value if len(value) <= 40 else value[:37] + "..."
            reason = " ".join(str(exc).split()) or type(exc).__name__
            raise ConfigError(key, f"cannot read {text!r} as a number ({reason})") from None
    else:
        raise ConfigError(key, f"expected a number, got {type(value).__name__} {shown(value)}")
    if not math.isfinite(out):
        raise ConfigError(key, f"must be finite, got {value!r}")
    if abs(out) > MAX_MAGNITUDE:
        raise ConfigError(key, f"must be at most {MAX_MAGNITUDE:g} in magnitude, got {out:g}")
    return out


def positive(value: Any, key: str) -> float:
    out = number(value, key)
    if out <= 0.0:
        raise ConfigError(key, f"must be positive, got {out!r}")
    return out


def nonneg(value: Any, key: str) -> float:
    out = number(value, key)
    if out < 0.0:
        raise ConfigError(key, f"must not be negative, got {out!r}")
    return out


def vector(value: Any, key: str, n: int) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ConfigError(key, f"expected a list of {n} numbers, got {shown(value)}")
    return np.array([number(v, f"{key}[{i}]") for i, v in enumerate(value)])


def interval(value: Any, key: str) -> np.ndarray:
    out = vector(value, key, 2)
    if not out[0] < out[1]:
        raise ConfigError(key, f"lower bound must be below upper bound, got [{out[0]:g}, {out[1]:g}]")
    return out


def mapping(value: Any, key: str, required: Iterable[str], optional: Iterable[str] = ()) -> dict:
    """The mapping itself, after checking that no key is missing or unknown."""
    if not isinstance(value, dict):
        raise ConfigError(key, f"expected a mapping, got {type(value).__name__}")
    required = list(required)
    allowed = set(required) | set(optional)
    for k in value:
        if k not in allowed:
            raise ConfigError(f"{key}.{k}" if key else str(k), f"unknown key (allowed: {', '.join(sorted(allowed))})")
    for k in required:
        if k not in value:
            raise ConfigError(f"{key}.{k}" if key else k, "missing key")
    return value


def choice(value: Any, key: str, options: Iterable[str]) -> str:
    options = list(options)
    if value not in options:
        raise ConfigError(key, f"must be one of {', '.join(map(str, options))}, got {shown(value)}")
    return value


# --------------------------------------------------------------------------- files


class DuplicateKeyError(yaml.YAMLError):
    """A key written twice in one YAML mapping."""

    def __init__(self, key: Any, first: Any, second: Any) -> None:
        self.key = key
        self.first_line, self.line = first.line + 1, second.line + 1
        where = (f"at lines {first.line + 1} and {second.line + 1}" if first.line != second.line
                 else f"at line {first.line + 1}, columns {first.column + 1} and {second.column + 1}")
        super().__init__(f"key {key!r} is written twice, {where}")


class UniqueKeyLoader(yaml.SafeLoader):
    """yaml.SafeLoader that refuses a key written twice in one mapping
    (SafeLoader keeps the last silently). Keys merged in by ``<<`` may be
    overridden, as YAML's merge rule says."""

    def construct_mapping(self, node: yaml.Node, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, Any] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    if key in seen:
                        raise DuplicateKeyError(key, seen[key], key_node.start_mark)
                    seen[key] = key_node.start_mark
                except TypeError:  # unhashable: the base class refuses it
                    continue
        return super().construct_mapping(node, deep=deep)


# A number is written in a few characters; beyond these, it is not a quantity of
# this robot (and Python's int() of over 4300 digits raises, its float() of huge
# strings takes long).
MAX_NUMBER_CHARS = 64
_INT_TAG = "tag:yaml.org,2002:int"
_FLOAT_TAG = "tag:yaml.org,2002:float"


class AliasRefused(yaml.YAMLError):
    def __init__(self, mark: yaml.Mark) -> None:
        self.mark = mark
        super().__init__("anchors and aliases (&name, *name) are not accepted: write each value out "
                         "(an alias can expand a small file into gigabytes)")


class ValueRefused(yaml.YAMLError):
    """A scalar the YAML library cannot turn into a value (a date of month 13, ``!!int abc``,
    ``!!bool maybe``), or a number of too many characters: the node and the reason."""

    def __init__(self, node: yaml.Node, reason: str) -> None:
        self.node, self.reason = node, reason
        super().__init__(reason)


class StrictLoader(UniqueKeyLoader):
    """The loader of model and scenario files: UniqueKeyLoader that also
    refuses anchors and aliases at the event level, before anything is
    expanded (an alias bomb of 2 kB would expand to gigabytes), bounds the
    length of numbers, and turns any error a constructor raises outside
    PyYAML's own class (ValueError, KeyError, OverflowError ...) into a
    :class:`ValueRefused` carrying the node."""

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        if self.check_event(yaml.AliasEvent):
            raise AliasRefused(self.peek_event().start_mark)
        event = self.peek_event()
        if getattr(event, "anchor", None) is not None:
            raise AliasRefused(event.start_mark)
        return super().compose_node(parent, index)

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        if isinstance(node, yaml.ScalarNode) and node.tag in (_INT_TAG, _FLOAT_TAG) \
                and len(node.value) > MAX_NUMBER_CHARS:
            raise ValueRefused(node, f"a number of {len(node.value)} characters, more than {MAX_NUMBER_CHARS}: "
                                     f"not a quantity of this robot")
        try:
            return super().construct_object(node, deep=deep)
        except (yaml.YAMLError, RecursionError):
            raise
        except Exception:  # noqa: BLE001 - PyYAML's constructors raise bare builtins
            text = node.value if isinstance(node, yaml.ScalarNode) else ""
            shown_text = text if len(text) <= 40 else text[:37] + "..."
            tag = node.tag.rpartition(":")[2] if node.tag.startswith("tag:yaml.org,2002:") else node.tag
            raise ValueRefused(node, f"cannot read {shown_text!r} as {_article(tag)} {tag}") from None


def _article(word: str) -> str:
    return "an" if word[:1].lower() in "aeiou" else "a"


def _one_line(exc: yaml.YAMLError) -> str:
    """A PyYAML error as one line: the problem and where."""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    problem = getattr(exc, "problem", None) or getattr(exc, "context", None) or str(exc)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return " ".join(f"{problem}{where}".split())


def _key_path(root: yaml.Node, target: yaml.Node) -> str | None:
    """The dotted key of ``target`` in the composed tree ``root`` (the
    builders' spelling: ``parameters.arm_joint_1.waypoints[1][1]``), or None."""
    stack = [(root, "")]
    while stack:
        node, key = stack.pop()
        if node is target:
            return key
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                name = k.value if isinstance(k, yaml.ScalarNode) else "?"
                if k is target:
                    return f"{key}.{name}" if key else name
                stack.append((v, f"{key}.{name}" if key else name))
        elif isinstance(node, yaml.SequenceNode):
            stack.extend((v, f"{key}[{i}]") for i, v in enumerate(node.value))
    return None


def key_lines(root: yaml.Node) -> dict[str, int]:
    """The 1-based line of every dotted key of a composed tree."""
    out: dict[str, int] = {}
    stack = [(root, "")]
    while stack:
        node, key = stack.pop()
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                name = k.value if isinstance(k, yaml.ScalarNode) else "?"
                path = f"{key}.{name}" if key else name
                out.setdefault(path, k.start_mark.line + 1)
                stack.append((v, path))
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                path = f"{key}[{i}]"
                out.setdefault(path, v.start_mark.line + 1)
                stack.append((v, path))
    return out


def _file_error(path: Path, what: str, reason: str) -> ConfigError:
    return ConfigError("", f"{what} {path}: {reason}")


def _read_text(path: Path, what: str) -> str:
    try:
        mode = os.stat(path).st_mode  # stat never blocks, even on a FIFO
    except OSError as exc:
        raise ConfigError("", f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(mode):
        kind = ("a directory" if stat.S_ISDIR(mode) else "a FIFO (named pipe)" if stat.S_ISFIFO(mode)
                else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
                else "a socket" if stat.S_ISSOCK(mode) else "a special file")
        raise ConfigError("", f"cannot read {what} {path}: {kind}, not a regular file")
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError("", f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError("", f"{path} is larger than {MAX_FILE_BYTES // 2**20} MiB: not a {what}")
    if b"\0" in raw[:65536]:
        raise ConfigError("", f"{path} is a binary file, not a YAML {what}")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        column = exc.start - (raw.rfind(b"\n", 0, exc.start) + 1) + 1
        raise ConfigError("", f"{path} is not UTF-8 text: byte 0x{raw[exc.start]:02x} at line {line}, "
                              f"column {column} (save the {what} as UTF-8)") from None


def read_yaml_lines(path: str | Path, what: str) -> tuple[Any, dict[str, int]]:
    """The data of a YAML file and the line of each dotted key, or a one-line
    ConfigError naming the file, its role (``what``), the line and the key:
    not a regular file (a FIFO, a device, a directory), unreadable, larger than
    MAX_FILE_BYTES, not UTF-8 text, not valid YAML, empty, an anchor or alias,
    a key written twice in one mapping, or a value the YAML library cannot
    construct."""
    path = Path(path)
    text = _read_text(path, what)
    try:
        loader = StrictLoader(text)  # its reader refuses control characters here already
    except yaml.reader.ReaderError as exc:
        line = text.count("\n", 0, exc.position) + 1
        raise _file_error(path, what, f"line {line}: character 0x{exc.character:02x} is not allowed in YAML "
                                      f"(a control character: a binary file?)") from None
    try:
        root = loader.get_single_node()
        if root is None:
            raise _file_error(path, what, "empty (no YAML mapping: only blanks or comments)")
        try:
            data = loader.construct_document(root)
        except ValueRefused as exc:
            key = _key_path(root, exc.node)
            where = f"line {exc.node.start_mark.line + 1}" + (f", {key}" if key else "")
            raise _file_error(path, what, f"{where}: {exc.reason}") from None
        return data, key_lines(root)
    except AliasRefused as exc:
        raise _file_error(path, what, f"line {exc.mark.line + 1}: {exc}") from None
    except DuplicateKeyError as exc:
        raise ConfigError("", f"{what} {path}: {exc} (each key may appear once; PyYAML would keep the last "
                              "silently)") from None
    except yaml.YAMLError as exc:
        raise ConfigError("", f"{what} {path} is not valid YAML: {_one_line(exc)}") from None
    except RecursionError:
        raise ConfigError("", f"{what} {path} is not valid YAML: nested too deeply") from None
    finally:
        loader.dispose()


def read_yaml(path: str | Path, what: str) -> Any:
    """The data of a YAML file (:func:`read_yaml_lines` without the lines)."""
    return read_yaml_lines(path, what)[0]


def load_file(path: str | Path, what: str, build: Callable[..., Any]) -> Any:
    """``build(data, source=path)`` of a YAML file, any ConfigError it raises
    prefixed with the file, its role and the line of the key."""
    data, lines = read_yaml_lines(path, what)
    try:
        return build(data, source=str(path))
    except ConfigError as exc:
        key, line = exc.key, None
        probe = key
        while probe and line is None:
            line = lines.get(probe)
            probe = probe.rpartition("[")[0] if probe.endswith("]") else probe.rpartition(".")[0]
        where = f"line {line}, " if line is not None else ""
        refused = ConfigError("", f"{what} {path}: {where}{exc}")
        refused.key, refused.reason = key, exc.reason
        raise refused from None
