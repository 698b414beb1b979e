"""The nodes' parameters: declared with descriptors (ranges, choices, read-only), refused with the reason,
and the model and motion files they name."""
from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.exceptions import ParameterException, ParameterNotDeclaredException
from rclpy.node import Node
from rclpy.parameter import Parameter

if TYPE_CHECKING:  # loaded at run time only when a file is: --help and start-up stay light
    from ..core.model import Model
    from ..core.motion import Motion

_TYPED_SETS: weakref.WeakSet[Node] = weakref.WeakSet()


@dataclass(frozen=True)
class Param:
    """One declared parameter: its default, what it means, and its admissible values."""

    name: str
    default: Any
    description: str
    range: tuple[float, float] | None = None  # inclusive, numbers only
    choices: Sequence[str] | None = None  # strings only
    read_only: bool = False


def _descriptor(p: Param) -> ParameterDescriptor:
    text = p.description + (f" (one of: {', '.join(p.choices)})" if p.choices else "")
    d = ParameterDescriptor(name=p.name, description=text, read_only=p.read_only)
    if p.range is not None:
        lo, hi = p.range
        if isinstance(p.default, bool) or not isinstance(p.default, (int, float)):
            raise TypeError(f"parameter {p.name}: a range needs a numeric default")
        if isinstance(p.default, int):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


def declare(node: Node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare ``params`` with descriptors and install a check that refuses, with
    the reason, any run-time value outside its choices (ranges rclpy checks
    itself). Returns the current values by name.

    A start value (override or parameter file) outside its range or choices,
    or of the wrong type, raises ValueError naming the parameter: run() makes
    that one line and exit 2. An integer given for a double is taken as one."""
    by_name = {p.name: p for p in params}
    overrides = getattr(node, "_parameter_overrides", {})  # rclpy keeps the --ros-args / overrides here
    for p in params:
        ov = overrides.get(p.name)
        if ov is not None and _is_double(p.default):
            # `-p rate:=500` is an integer to rclpy; a double parameter takes it as 500.0
            overrides[p.name] = _as_double(ov)
        try:
            node.declare_parameter(p.name, p.default, _descriptor(p))
        except ParameterException as exc:  # an override out of range or of the wrong type
            raise ValueError(f"parameter {p.name}: {exc}") from None
        value = node.get_parameter(p.name).value
        if p.choices is not None and value not in p.choices:
            raise ValueError(f"parameter {p.name} must be one of {', '.join(p.choices)}, got {value!r}")

    def check(changes: list[Parameter]) -> SetParametersResult:
        for c in changes:
            p = by_name.get(c.name)
            if p is None:
                continue
            if p.choices is not None and c.value not in p.choices:
                return SetParametersResult(
                    successful=False, reason=f"{c.name} must be one of {', '.join(p.choices)}, got {c.value!r}")
            if c.type_ == ParameterType.PARAMETER_DOUBLE and c.value != c.value:
                return SetParametersResult(successful=False, reason=f"{c.name} must be a number, got NaN")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)
    if node not in _TYPED_SETS:  # once a node, however many declare() calls it makes
        _TYPED_SETS.add(node)
        node.add_pre_set_parameters_callback(lambda changes: _typed_sets(node, changes))
    return {p.name: node.get_parameter(p.name).value for p in params}


def _is_double(default: Any) -> bool:
    return (isinstance(default, float)
            or (isinstance(default, (list, tuple)) and len(default) > 0 and isinstance(default[0], float)))


def _as_double(prm: Parameter) -> Parameter:
    """An integer (array) value given for a double (array) parameter, as the double (array) it means."""
    if prm.type_ == Parameter.Type.INTEGER:
        return Parameter(prm.name, value=float(prm.value))
    if prm.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(prm.name, value=[float(x) for x in prm.value])
    return prm


def _typed_sets(node: Node, changes: list[Parameter]) -> list[Parameter]:
    """Run-time sets as at start: an integer for a double parameter is that double (`ros2 param set
    /node rate 500`); a name the node does not have is refused naming it (rclpy's own refusal loses
    the names)."""
    unknown = [c.name for c in changes if not node.has_parameter(c.name)]
    if unknown:
        raise ParameterNotDeclaredException(unknown)
    out = []
    for c in changes:
        kind = node.get_parameter(c.name).type_
        out.append(_as_double(c) if kind in (Parameter.Type.DOUBLE, Parameter.Type.DOUBLE_ARRAY) else c)
    return out


def load_model_param(path: str) -> Model:
    """The model of parameter ``model`` ('' = the default config/handarm.yaml)."""
    from ..core import load_model

    return load_model(path or None)


def load_motion_param(path: str) -> Motion:
    """The motion of parameter ``scenario`` ('' = the thesis scenario)."""
    from ..core import load_motion

    return load_motion(path or None)
