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
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import yaml

from .errors import ConfigError

_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}
# An angle is written like "-5*pi/12"; anything much longer is not an angle.
MAX_EXPRESSION_CHARS = 120
MAX_EXPRESSION_NODES = 40
# The default model is 13 kB; a scenario of thousands of waypoints stays far below.
MAX_FILE_BYTES = 16 * 2**20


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
    nodes = sum(1 for _ in ast.walk(tree))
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

    def __init__(self, key: Any, first_line: int, line: int):
        self.key, self.first_line, self.line = key, first_line, line
        super().__init__(f"key {key!r} is written twice, at lines {first_line} and {line}")


class UniqueKeyLoader(yaml.SafeLoader):
    """yaml.SafeLoader that refuses a key written twice in one mapping
    (SafeLoader keeps the last silently). Keys merged in by ``<<`` may be
    overridden, as YAML's merge rule says."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    if key in seen:
                        raise DuplicateKeyError(key, seen[key], key_node.start_mark.line + 1)
                    seen[key] = key_node.start_mark.line + 1
                except TypeError:  # unhashable: the base class refuses it
                    continue
        return super().construct_mapping(node, deep=deep)


def _one_line(exc: yaml.YAMLError) -> str:
    """A PyYAML error as one line: the problem and where."""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    problem = getattr(exc, "problem", None) or getattr(exc, "context", None) or str(exc)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return " ".join(f"{problem}{where}".split())


def read_yaml(path: str | Path, what: str) -> Any:
    """The data of a YAML file, or a one-line ConfigError naming the file:
    unreadable, larger than MAX_FILE_BYTES, not UTF-8 text, not valid YAML,
    or a key written twice in one mapping."""
    path = Path(path)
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
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        column = exc.start - (raw.rfind(b"\n", 0, exc.start) + 1) + 1
        raise ConfigError("", f"{path} is not UTF-8 text: byte 0x{raw[exc.start]:02x} at line {line}, "
                              f"column {column} (save the {what} as UTF-8)") from None
    try:
        return yaml.load(text, Loader=UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except DuplicateKeyError as exc:
        raise ConfigError("", f"{path}: {exc} (each key may appear once; PyYAML would keep the last "
                              "silently)") from None
    except yaml.YAMLError as exc:
        raise ConfigError("", f"{path} is not valid YAML: {_one_line(exc)}") from None
    except RecursionError:
        raise ConfigError("", f"{path} is not valid YAML: nested too deeply") from None
