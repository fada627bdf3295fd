"""ParameterDescriptors from parameter declarations (constants.ParamSpec), for both nodes.

A shared ROS helper: it imports nothing but the declaration type, so the plant's node uses it
without the guidance's configuration. rcl_interfaces is imported by `descriptor` only.
"""
from __future__ import annotations

from deorbit_guidance.constants import ParamSpec


def describe(spec: ParamSpec) -> str:
    """The one-line description: text, unit, range and choices."""
    unit = f" [{spec.unit}]" if spec.unit else ""
    return f"{spec.description}{unit}{'; ' + allowed(spec) if allowed(spec) else ''}"


def allowed(spec: ParamSpec) -> str:
    """What values are allowed, in words ('' when any value of the type is)."""
    if spec.choices:
        return "one of " + ", ".join(spec.choices)
    if spec.choices_text:
        return "one of " + spec.choices_text
    if spec.low is not None and spec.high is not None:
        return f"in [{spec.low:.10g}, {spec.high:.10g}]"
    return ""


def descriptor(spec: ParamSpec, dynamic_typing: bool = False):
    """The rclpy ParameterDescriptor of one declared parameter (range, choices, read-only).

    dynamic_typing: declared without a type (GuidanceNode: so that a parameter given is
    told from one not given, and an integer given for a float parameter is taken; the node
    checks the type itself)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    d = ParameterDescriptor(description=describe(spec), read_only=spec.read_only,
                            dynamic_typing=dynamic_typing)
    if spec.choices or spec.choices_text:
        d.additional_constraints = allowed(spec)
    if spec.low is not None and spec.high is not None:
        if spec.kind is float:
            d.floating_point_range = [FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high),
                                                         step=0.0)]
        elif spec.kind is int:
            d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)]
    return d


def type_problem(spec: ParamSpec, value) -> str | None:
    """Why `value` is not of the declared type (an integer is a float's), or None."""
    kind = spec.kind
    ok = (isinstance(value, (int, float)) and not isinstance(value, bool) if kind is float
          else isinstance(value, kind) and (kind is bool or not isinstance(value, bool)))
    return None if ok else f"{spec.name} must be a {kind.__name__}, got {value!r}"
