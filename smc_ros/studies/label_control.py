"""A control for the Ch.7 study: the Ch.4 SMDP on the simulator's view label as its state.

The POSMDP's states aim at a partition of the frames by what is in front of the camera (an
object, or a stretch of wall), found from appearance alone. The control hands the learner
that partition whole: its state is (the simulator's view label, the beam), the label the
bags' ground truth and ``posmdp evaluate`` score against (``sim/world.py``,
``PioneerWorld.view_label``). So it measures what a perfect partition of that kind is
worth to the SMDP acting toward the goal, which the POSMDP's own states can at best reach
(docs/studies.md, "Ch.7: what a perfect view partition is worth").

It is simulator truth, for studies only: the policies ``label_smdp`` and ``label_random``
of ``ch7-posmdp``, run on the fast path; the learner node has no such input.
"""

import math

from ..models.agent import SMDPAgent
from ..models.experience_graph import ExperienceGraph, Prototype

# the policies of ch7-posmdp that run on the view label, and the learner policy of each
LABEL_POLICIES = {'label_smdp': 'smdp', 'label_random': 'random'}


class LabelGraph(ExperienceGraph):
    """The Ch.4 graph over states keyed by (view label, beam): one state per pair met,
    made the first time it is met; links between them as for any state generator."""

    def __init__(self, actions):
        super().__init__(actions, 0.05)
        self._ids = {}

    def state_for(self, label, h) -> tuple:
        if not isinstance(label, str) or not label:
            raise ValueError(f'a view label must be a non-empty string, got {label!r}')
        key = (label, int(bool(h)))
        s = self._ids.get(key)
        if s is not None:
            return s, False
        s = self.add_state(Prototype(1, math.nan, math.nan, key[1]))
        self._ids[key] = s
        return s, True

    @property
    def labels(self) -> list:
        """The (label, beam) of each state, in state order."""
        return list(self._ids)


class LabelAgent(SMDPAgent):
    """The SMDP (or, with ``policy='random'``, the random baseline) whose observation is
    the view label."""

    def _sense(self, observation, beam) -> tuple:
        return observation, int(bool(beam))


def label_agent(primitives, config, goal) -> LabelAgent:
    if config.policy not in ('smdp', 'random'):
        raise ValueError(f'the view-label control runs smdp or random, got {config.policy!r}')
    return LabelAgent(primitives, config, goal,
                      graph=LabelGraph(tuple(p.name for p in primitives)))
