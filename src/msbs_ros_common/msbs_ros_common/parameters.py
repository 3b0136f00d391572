"""
ROS parameters generated from the core's :class:`~msbs_core.parameter_spec.ParameterSpec` tables.

A node declares its table with :func:`declare_parameters` (one ``ParameterDescriptor`` per
spec: type, description, ``FloatingPointRange`` / ``IntegerRange``, read-only, the choices of
a string in ``additional_constraints``) and starts its on-set callback with
:func:`rejection`, which refuses a wrong type, a non-finite number, a value out of its range or
a string outside its choices with a reason naming the parameter. rclpy already enforces type,
range and read-only from the descriptors on ``set_parameters``; the same check runs on the
start-up values (a parameter file or ``-p``), which rclpy checks against the range only.
"""

from typing import Iterable, Mapping, Optional

from msbs_core.parameter_spec import first_violation, ParameterSpec, spec_table
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult)

__all__ = ['ParameterValueError', 'declare_parameters', 'descriptor', 'rejection']

_TYPES = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
          str: ParameterType.PARAMETER_STRING, bool: ParameterType.PARAMETER_BOOL}


class ParameterValueError(ValueError):
    """A start-up parameter value is invalid; the message names the parameter."""


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """Return the ``ParameterDescriptor`` of ``spec``."""
    result = ParameterDescriptor(name=spec.name, type=_TYPES[spec.kind],
                                 description=spec.description, read_only=spec.read_only)
    if spec.choices:
        result.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    if spec.bounds is not None:
        low, high = spec.bounds
        if spec.kind is int:
            result.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                 step=1)]
        else:
            result.floating_point_range = [FloatingPointRange(
                from_value=float(low), to_value=float(high), step=0.0)]
    return result


def declare_parameters(node, specs: Iterable[ParameterSpec]) -> Mapping[str, ParameterSpec]:
    """
    Declare every spec on ``node`` (default and descriptor) and check the values it starts with.

    Returns
    -------
    dict
        ``{name: spec}``, the table :func:`rejection` takes.

    Raises
    ------
    ParameterValueError
        A start-up value is not valid for its spec.

    """
    table = spec_table(specs)
    for spec in table.values():
        node.declare_parameter(spec.name, spec.default, descriptor(spec))
    reason = first_violation(table, {name: node.get_parameter(name).value for name in table})
    if reason is not None:
        raise ParameterValueError(reason)
    return table


def rejection(table: Mapping[str, ParameterSpec], parameters) -> Optional[SetParametersResult]:
    """
    Return the refusal of ``parameters`` (rclpy ``Parameter`` s) by their specs, or None.

    Parameters
    ----------
    table : mapping
        ``{name: spec}`` from :func:`declare_parameters`.
    parameters : sequence of rclpy.parameter.Parameter
        What the on-set callback received; names not in ``table`` are not checked here.

    Returns
    -------
    SetParametersResult or None
        ``successful=False`` with the reason, or None when every value fits its spec.

    """
    reason = first_violation(table, {p.name: p.value for p in parameters})
    if reason is None:
        return None
    return SetParametersResult(successful=False, reason=reason)
