"""The learners improve with experience, on a world small enough to solve by hand.

A corridor of ten places seen as a coloured component at ten image positions; ``forward``
and ``backward`` move one place per 0.5 s, the rotations stay; the beam breaks at the far
end (the goal). The shortest run takes 9 moves, 4.5 s. Ten seeds, fifteen episodes each,
every episode from the near end. (The studies in the physics simulator are the real test:
docs/studies.md; this one runs in a second and fails if learning stops working.)
"""

import numpy as np
import pytest

from smc_ros.models.agent import LearnerConfig, make_agent
from smc_ros.models.exploration import default_primitives
from smc_ros.models.planner import Goal
from smc_ros.perception.observation import ColourComponent, ColourObservation

PLACES, DT, LIMIT, SHORTEST = 10, 0.5, 200.0, 4.5


def _episode(agent, t0):
    x, t = 0, t0
    agent.reset_episode()
    while t - t0 < LIMIT:
        u = 0.05 + 0.9 * x / (PLACES - 1)
        obs = ColourObservation(t, (ColourComponent(0, 0.0, 0.9, 0.8, u, 0.5, 0.02, 0.1, 0.1),))
        prim = agent.step(t, obs, x == PLACES - 1)
        if agent.at_goal:
            return t - t0, t
        x = min(PLACES - 1, max(0, x + {'forward': 1, 'backward': -1}.get(prim.name, 0)))
        t += DT
    return LIMIT, t


def _times(policy, seeds=10, episodes=15):
    out = []
    for seed in range(seeds):
        agent = make_agent(default_primitives(), LearnerConfig(policy=policy, seed=seed),
                           Goal('beam'))
        t, times = 0.0, []
        for _ in range(episodes):
            d, t = _episode(agent, t + 10.0)
            times.append(d)
        out.append(times)
    return np.array(out)


@pytest.fixture(scope='module')
def times():
    return {p: _times(p) for p in ('smdp', 'qlearning', 'random')}


def test_the_smdp_learner_drives_the_shortest_way_once_it_has_learned(times):
    late = times['smdp'][:, -3:]
    assert np.median(late) <= 1.5 * SHORTEST and late.max() < LIMIT


def test_q_learning_improves_and_the_smdp_learner_beats_it_early(times):
    q, s = times['qlearning'], times['smdp']
    assert np.median(q[:, -3:]) < 0.3 * np.median(q[:, :3])
    assert np.median(s[:, :3]) < np.median(q[:, :3])


def test_a_random_policy_does_not_learn(times):
    r = times['random']
    assert np.median(r[:, -3:]) > 10 * SHORTEST
