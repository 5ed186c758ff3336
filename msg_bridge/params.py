"""Declare a config dataclass's fields as ROS parameters, with descriptors, and build it.

Each field of the dataclass carries ``metadata`` with ``description`` and ``range`` (lo, hi)
or ``choices`` (the ``spec`` helpers of ``smc_sim.world`` and ``smc_ros.config`` write it).
Every parameter is declared read-only with that description and range, so
``ros2 param describe`` documents it; the dataclass's own validation then refuses a bad
value with a message naming the parameter, the value and what is accepted. An integer given
for a float parameter (``rate: 10`` in YAML) is accepted as the float.
"""

from dataclasses import MISSING, fields

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterValueException


def _descriptor(f) -> ParameterDescriptor:
    meta = f.metadata
    d = ParameterDescriptor(description=meta.get('description', ''), read_only=True,
                            dynamic_typing=True)
    lo, hi = meta.get('range', (None, None))
    default = f.default
    if lo is not None and hi is not None and not isinstance(default, bool):
        if isinstance(default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi))]
        elif isinstance(default, int):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi))]
    if meta.get('choices'):
        d.additional_constraints = 'one of: ' + ', '.join(str(c) for c in meta['choices'])
    return d


def _coerce(name, default, value):
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ValueError(f'parameter {name} must be a bool, got {value!r}')
        return value
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(default, (list, tuple)):
        return tuple(value)
    if default is not None and not isinstance(value, type(default)):
        raise ValueError(f'parameter {name} must be a {type(default).__name__}, got {value!r}')
    return value


def declare_config(node, cls, prefix: str = ''):
    """Declare ``prefix + field`` for every field of ``cls``; return ``cls(**values)``.

    Raises ValueError naming the node, parameter and value when a value is refused.
    """
    values = {}
    for f in fields(cls):
        default = f.default if f.default is not MISSING else f.default_factory()
        if isinstance(default, tuple):
            default = list(default)
        name = prefix + f.name
        try:
            value = node.declare_parameter(name, default, _descriptor(f)).value
        except InvalidParameterValueException as exc:
            raise ValueError(f'{node.get_name()}: {exc}') from None
        values[f.name] = _coerce(name, default, value)
    try:
        return cls(**values)
    except ValueError as exc:
        raise ValueError(f'{node.get_name()}: bad parameter: {exc}') from None
