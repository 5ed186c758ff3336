"""Typed, validated configuration of the core, read from the same YAML the nodes load.

``config/*.yaml`` files are ROS 2 parameter files (``node: ros__parameters: ...``). The
core reads them with :func:`load_node_params` into the same dataclasses the nodes declare
as parameters, so an offline experiment and a ``--params-file`` run see the same values.
A bad value is refused on construction with the parameter's name, value and accepted range.

The twin of ``smc_sim.world.spec``/``validate_fields``: the world is kept free of the core
(docs/architecture.md), so each layer carries its own copy of these few lines, and
``tests/test_layers.py`` holds the two copies equal.
"""

from dataclasses import field, fields
import math

import yaml


def spec(default, description, lo=None, hi=None, choices=None):
    """A config field whose metadata documents and bounds it (read by the ROS parameter layer).

    A list or tuple default becomes a tuple field (each element bounded by ``lo``/``hi``).
    """
    meta = {'description': description, 'range': (lo, hi), 'choices': choices}
    if isinstance(default, (list, tuple)):
        value = tuple(default)
        return field(default_factory=lambda: value, metadata=meta)
    return field(default=default, metadata=meta)


def validate_fields(obj) -> None:
    """Check every field of a dataclass built with :func:`spec` (each element of a numeric
    tuple) against its range or choices; the error names the parameter, its value and what
    is accepted."""
    for f in fields(obj):
        value, meta = getattr(obj, f.name), f.metadata
        choices = meta.get('choices')
        lo, hi = meta.get('range', (None, None))
        if choices is not None and value not in choices:
            raise ValueError(f'{f.name} must be one of {list(choices)}, got {value!r}')
        items = value if isinstance(value, tuple) else (value,)
        for item in items:
            if isinstance(item, bool) or not isinstance(item, (int, float)):
                continue
            if not math.isfinite(item):
                raise ValueError(f'{f.name} must be finite, got {value!r}')
            if (lo is not None and item < lo) or (hi is not None and item > hi):
                raise ValueError(f'{f.name} must be in [{lo}, {hi}], got {value!r}')


def load_node_params(path: str, node_name: str) -> dict:
    """The ``ros__parameters`` of ``node_name`` in a ROS 2 parameter file, merged over ``/**``
    and ``/**/node_name``.

    Nested keys are flattened with dots, as ROS does (``planner: {gamma: 0.9}`` ->
    ``planner.gamma``).
    """
    with open(path) as f:
        doc = yaml.safe_load(f) or {}
    if not isinstance(doc, dict):
        raise ValueError(f'{path}: not a ROS 2 parameter file (top level is not a mapping)')
    merged = {}
    # '/**/NODE' applies to NODE in any namespace (the form config/*.yaml use), NODE and
    # '/NODE' to it in the root namespace; later keys win, as the more specific do in rcl
    for key in ('/**', '/**/' + node_name, node_name, '/' + node_name):
        section = doc.get(key)
        if section is None:
            continue
        params = section.get('ros__parameters') if isinstance(section, dict) else None
        if not isinstance(params, dict):
            raise ValueError(f'{path}: section {key!r} has no ros__parameters mapping')
        merged.update(_flatten(params))
    return merged


def _flatten(d, prefix=''):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f'{prefix}{k}.'))
        else:
            out[f'{prefix}{k}'] = v
    return out


def from_params(cls, params: dict, prefix: str = ''):
    """Build ``cls`` from the keys of ``params`` that start with ``prefix``; others ignored."""
    names = {f.name: f for f in fields(cls)}
    values = {}
    for key, value in params.items():
        if not key.startswith(prefix):
            continue
        name = key[len(prefix):]
        if name in names:
            default = names[name].default
            if isinstance(default, float) and isinstance(value, int):
                value = float(value)
            values[name] = tuple(value) if isinstance(value, list) else value
    return cls(**values)
