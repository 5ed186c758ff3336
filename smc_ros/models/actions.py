"""Motor primitives: the SMDP's actions, each a constant twist held until the next epoch.

The default set is docs/algorithms.md section 2's {forward, backward, rotate left, rotate
right} at 0.15 m/s and 0.4 rad/s; configuration may give any other set.
"""

from dataclasses import dataclass
import math


@dataclass(frozen=True)
class MotorPrimitive:
    name: str
    v: float        # m/s, forward positive (REP 103)
    omega: float    # rad/s, counter-clockwise positive

    def __post_init__(self):
        if not self.name:
            raise ValueError('a motor primitive needs a name')
        if not (math.isfinite(self.v) and math.isfinite(self.omega)):
            raise ValueError(f'primitive {self.name!r} has a non-finite velocity '
                             f'({self.v}, {self.omega})')


STOP = MotorPrimitive('stop', 0.0, 0.0)


def primitives_from_lists(names, v, omega) -> tuple:
    """Primitives from three parallel lists (the form ROS parameters take)."""
    if not (len(names) == len(v) == len(omega)):
        raise ValueError(f'primitive_names, primitive_v and primitive_omega must have the same '
                         f'length, got {len(names)}, {len(v)}, {len(omega)}')
    if len(names) == 0:
        raise ValueError('at least one motor primitive is needed')
    if len(set(names)) != len(names):
        raise ValueError(f'primitive names must be unique, got {list(names)}')
    return tuple(MotorPrimitive(str(n), float(a), float(b)) for n, a, b in zip(names, v, omega))
