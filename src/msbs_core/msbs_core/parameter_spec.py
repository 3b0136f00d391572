"""
Specification of a node parameter: name, type, default, bounds, description (no ROS).

Every ROS parameter of the msbs nodes is written once, as a :class:`ParameterSpec` in the table
of its node (:data:`msbs_core.sensor_params.SENSOR_NODE_PARAMETERS`,
:data:`msbs_core.node_parameters.PLANT_NODE_PARAMETERS`,
:data:`msbs_core.node_parameters.CONTROLLER_NODE_PARAMETERS`). The nodes generate their
``ParameterDescriptor`` s and the first stage of their on-set validation from these tables
(``msbs_ros_common.parameters``); the core validates its own structures against the same
bounds (:class:`msbs_core.sensor_params.SensorParams`). Bounds are closed intervals, as a ROS
``FloatingPointRange`` / ``IntegerRange`` with step 0 / 1.
"""

import math
import operator
from typing import Iterable, Mapping, NamedTuple, Optional, Tuple, Union

__all__ = ['MAX_RECORD_BATCH_STEPS', 'ParameterSpec', 'RECORD_BATCH_STEPS', 'check_value',
           'first_violation', 'spec_table']

Scalar = Union[float, int, str]


class ParameterSpec(NamedTuple):
    """
    One node parameter.

    Attributes
    ----------
    name : str
        ROS parameter name (dotted for grouped values).
    default : float, int or str
        Default value; its Python type is the parameter's type (double, integer, string).
    description : str
        One-line description with the unit in brackets.
    bounds : tuple, optional
        Closed interval (low, high) of a number [unit of the parameter]; None: any finite value.
    choices : tuple of str
        Valid values of a string parameter (empty: any string).
    read_only : bool
        Set only at start-up (a parameter file or ``--ros-args -p``).

    """

    name: str
    default: Scalar
    description: str
    bounds: Optional[Tuple[Scalar, Scalar]] = None
    choices: Tuple[str, ...] = ()
    read_only: bool = False

    @property
    def kind(self) -> type:
        """Return the parameter's type: float, int or str."""
        return type(self.default)


#: Largest ``record_batch_steps``.
MAX_RECORD_BATCH_STEPS = 1000
#: The record tap of every loop node (``msbs_ros_common.record_tap``; in each node's table).
RECORD_BATCH_STEPS = ParameterSpec(
    'record_batch_steps', 20, 'steps of the recorded messages per RecordBatch on the node\'s '
    'record tap msbs/record/<node name>, the way every message of its per-step topics '
    'reaches the recorder', (1, MAX_RECORD_BATCH_STEPS), read_only=True)


def check_value(spec: ParameterSpec, value) -> Optional[str]:
    """
    Return why ``value`` is not valid for ``spec`` (type, finiteness, bounds, choices), or None.

    An integer is accepted for a float parameter (it is a real number); a bool never is a
    number.

    Parameters
    ----------
    spec : ParameterSpec
        The parameter.
    value : object
        Candidate value.

    Returns
    -------
    str or None
        The reason, naming neither the parameter nor the node (the caller prefixes the name).

    """
    kind = spec.kind
    if kind is str:
        if not isinstance(value, str):
            return f'must be a string, got {value!r}'
        if spec.choices and value not in spec.choices:
            return f'must be one of {", ".join(spec.choices)}, got {value!r}'
        return None
    if isinstance(value, bool):
        return f'must be a number, got {value!r}'
    if kind is int:
        try:
            value = operator.index(value)
        except TypeError:
            return f'must be an integer, got {value!r}'
    else:
        try:
            value = float(value)
        except (TypeError, ValueError):
            return f'must be a real number, got {value!r}'
        if not math.isfinite(value):
            return f'must be finite, got {value!r}'
    if spec.bounds is not None:
        low, high = spec.bounds
        if not low <= value <= high:
            return f'must be in [{low!r}, {high!r}], got {value!r}'
    return None


def spec_table(specs: Iterable[ParameterSpec]) -> Mapping[str, ParameterSpec]:
    """Return ``{name: spec}``; raise ValueError on a name given twice."""
    table = {}
    for spec in specs:
        if spec.name in table:
            raise ValueError(f'parameter {spec.name} specified twice')
        table[spec.name] = spec
    return table


def first_violation(table: Mapping[str, ParameterSpec],
                    values: Mapping[str, object]) -> Optional[str]:
    """
    Return ``'<name>: <reason>'`` for the first invalid value of ``values``, or None.

    Names not in ``table`` are left to their owner (e.g. ``use_sim_time``).
    """
    for name, value in values.items():
        spec = table.get(name)
        if spec is None:
            continue
        reason = check_value(spec, value)
        if reason is not None:
            return f'{name}: {reason}'
    return None
