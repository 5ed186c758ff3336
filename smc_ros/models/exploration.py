"""Exploration without a model: random motor primitives, each held for a random while.

The policy of the foundation loop and the "random" baseline of the Ch.4 studies. Time
comes from the caller (message stamps or the node clock), never from the wall, so a replay
or a lock-step run behaves the same as a live one for the same seed.
"""

from dataclasses import dataclass

import numpy as np

from ..config import spec, validate_fields
from .actions import primitives_from_lists


class HoldRandomPrimitive:
    """Pick a primitive uniformly at random and hold it for U(hold_min, hold_max) seconds."""

    def __init__(self, primitives, hold_min: float = 1.0, hold_max: float = 3.0, seed=None):
        if not primitives:
            raise ValueError('need at least one primitive')
        if not (0.0 < hold_min <= hold_max):
            raise ValueError(f'need 0 < hold_min <= hold_max, got {hold_min}, {hold_max}')
        self.primitives = tuple(primitives)
        self.hold_min, self.hold_max = float(hold_min), float(hold_max)
        self._rng = np.random.default_rng(seed)
        self._current = None
        self._until = -np.inf

    def act(self, t: float):
        """The primitive to execute at time ``t`` (s)."""
        if self._current is None or t >= self._until:
            self._current = self.primitives[int(self._rng.integers(len(self.primitives)))]
            self._until = t + float(self._rng.uniform(self.hold_min, self.hold_max))
        return self._current


class InputWatchdog:
    """Which named inputs have gone unheard for longer than ``timeout`` seconds."""

    def __init__(self, names, timeout: float):
        if timeout <= 0.0:
            raise ValueError(f'input timeout must be positive, got {timeout}')
        self.timeout = float(timeout)
        self._last = {n: None for n in names}

    def seen(self, name: str, t: float) -> None:
        self._last[name] = t

    def stale(self, t: float) -> list:
        """Inputs never heard, or last heard more than ``timeout`` before ``t``."""
        return [n for n, last in self._last.items()
                if last is None or t - last > self.timeout]


class StaleGate:
    """The rule a learner keeps while its inputs are stale: the robot holds still and
    nothing is learned, and going stale interrupts the epoch in progress (the robot stops,
    so what it sees next is not the outcome of the action it chose). ``agent`` is anything
    with ``interrupt()``, or None for a learner without a model."""

    def __init__(self, watchdog: InputWatchdog, agent=None):
        self.watchdog, self.agent = watchdog, agent
        self.stale = None             # the stale inputs at the last check (None: never checked)

    def check(self, t: float) -> tuple:
        """(stale inputs at ``t``, whether that changed since the last check)."""
        stale = self.watchdog.stale(t)
        changed = stale != self.stale
        if changed and stale and self.agent is not None:
            self.agent.interrupt()
        self.stale = stale
        return stale, changed


@dataclass(frozen=True)
class ExplorerConfig:
    """The learner node's loop: command rate, input timeout, motor primitives, and the
    hold times of the model-free exploring policy (``learner.policy: explore``)."""

    rate: float = spec(10.0, 'cmd_vel publication rate (Hz)', 1.0, 200.0)
    input_timeout: float = spec(1.0, 'stop when an input is older than this (s)', 0.05, 60.0)
    hold_min: float = spec(1.0, 'shortest hold of a primitive (s)', 0.01, 600.0)
    hold_max: float = spec(3.0, 'longest hold of a primitive (s)', 0.01, 600.0)
    primitive_names: tuple = spec(('forward', 'backward', 'rotate_left', 'rotate_right'),
                                  'names of the motor primitives')
    primitive_v: tuple = spec((0.15, -0.15, 0.0, 0.0), 'linear velocity of each (m/s)',
                              -1.4, 1.4)
    primitive_omega: tuple = spec((0.0, 0.0, 0.4, -0.4), 'angular velocity of each (rad/s)',
                                  -5.24, 5.24)

    def __post_init__(self):
        validate_fields(self)
        if self.hold_min > self.hold_max:
            raise ValueError(f'hold_min ({self.hold_min}) must not exceed hold_max '
                             f'({self.hold_max})')
        primitives_from_lists(self.primitive_names, self.primitive_v, self.primitive_omega)

    def primitives(self) -> tuple:
        return primitives_from_lists(self.primitive_names, self.primitive_v, self.primitive_omega)


def default_primitives() -> tuple:
    """The motor primitives of the default configuration (the studies' and the node's)."""
    return ExplorerConfig().primitives()
