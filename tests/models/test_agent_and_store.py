"""Experience graph, agents and the SQLite model store."""

import math
import os
import sqlite3

import numpy as np
import pytest

from smc_ros.models.agent import LearnerConfig, QLearningAgent, SMDPAgent, make_agent, sense
from smc_ros.models.experience_graph import ExperienceGraph
from smc_ros.models.exploration import default_primitives
from smc_ros.models.model_store import ModelFileError, ModelStore, read_links
from smc_ros.models.planner import Goal
from smc_ros.perception.observation import ColourComponent, ColourObservation

ACTIONS = ('forward', 'backward', 'rotate_left', 'rotate_right')


def comp(u, v):
    return ColourComponent(0, 0.0, 1.0, 1.0, u, v, 0.01, 0.05, 0.1)


def seen(u, v):
    return ColourObservation(0.0, (comp(u, v),))


def test_states_are_generated_by_nearest_prototype_per_visibility_and_beam():
    g = ExperienceGraph(ACTIONS, r_state=0.05)
    a, new_a = g.state_for(1, 0.5, 0.5, 0)
    b, new_b = g.state_for(1, 0.53, 0.5, 0)       # within r_state
    c, new_c = g.state_for(1, 0.6, 0.5, 0)        # beyond
    d, _ = g.state_for(1, 0.5, 0.5, 1)            # same place, beam broken: another state
    e, new_e = g.state_for(0, math.nan, math.nan, 0)
    f, new_f = g.state_for(0, math.nan, math.nan, 0)
    assert (new_a, new_b, new_c, new_e, new_f) == (True, False, True, True, False)
    assert a == b and len({a, c, d, e}) == 4 and e == f
    assert g.prototypes[a].x == 0.5                  # prototypes stay as created


def test_links_count_traversals_and_average_their_durations():
    g = ExperienceGraph(ACTIONS)
    s0, _ = g.state_for(0, math.nan, math.nan, 0)
    s1, _ = g.state_for(1, 0.5, 0.5, 0)
    for tau in (1.0, 2.0, 6.0):
        g.record(s0, 2, s1, tau)
    g.record(s0, 2, s0, 4.0)
    assert g.link(s0, 2, s1) == (3, pytest.approx(3.0))
    assert g.transition(s0, 2) == {s1: 0.75, s0: 0.25}
    assert g.counts()[s0, 2] == 4 and g.transition(s0, 0) == {}
    with pytest.raises(ValueError, match='transition time'):
        g.record(s0, 0, s1, math.nan)


def test_sense_takes_the_largest_component_whatever_its_colour():
    obs = ColourObservation(0.0, (comp(0.2, 0.3), comp(0.8, 0.8)))
    assert sense(obs, True) == (1, 0.2, 0.3, 1)
    assert sense(ColourObservation(0.0), False)[0] == 0


def script(agent, stream):
    """Feed (t, observation, beam) and collect the primitives chosen."""
    return [agent.step(t, o, b).name for t, o, b in stream]


def test_epochs_on_state_change_and_after_d_max():
    cfg = LearnerConfig(d_max=2.0, epsilon=0.0)
    agent = SMDPAgent(default_primitives(), cfg, Goal('beam'))
    hidden = ColourObservation(0.0)
    script(agent, [(0.0, hidden, False), (1.0, hidden, False)])
    assert agent.epochs == 0
    script(agent, [(2.0, hidden, False)])                  # d_max: a self-link
    assert agent.epochs == 1 and agent.graph.num_links == 1
    s0 = agent.current_state
    script(agent, [(2.5, seen(0.5, 0.5), False)])          # state change
    assert agent.epochs == 2
    (link,) = [k for k in range(agent.graph.num_links) if agent.graph.dst[k] != s0]
    assert agent.graph.y[link] == pytest.approx(0.5)
    assert script(agent, [(3.0, seen(0.5, 0.9), True)]) == ['stop']
    assert agent.at_goal and agent.goals_reached == 1
    assert not agent.resume_after(4.0, pause=5.0)            # still holding the goal
    assert agent.resume_after(8.0, pause=5.0)                # then a new episode
    assert not agent.at_goal and agent.s_k is None and agent.goal_time is None
    # nobody moved the robot: the marker is still between the paddles. Acting on from
    # there is not a second goal until the goal has been left
    script(agent, [(8.1, seen(0.5, 0.9), True), (9.0, seen(0.2, 0.9), True),
                   (9.5, seen(0.5, 0.9), True)])
    assert agent.goals_reached == 1 and not agent.at_goal
    script(agent, [(10.0, seen(0.5, 0.5), False), (10.5, seen(0.5, 0.9), True)])
    assert agent.goals_reached == 2 and agent.at_goal


def test_the_agent_stops_exactly_in_the_states_the_planner_calls_goals():
    goal = Goal('marker_at', x=0.5, y=0.85, radius=0.12)
    agent = SMDPAgent(default_primitives(), LearnerConfig(epsilon=0.0, r_state=0.05), goal)
    agent.step(0.0, seen(0.5, 0.40), False)
    agent.step(1.0, seen(0.5, 0.74), False)      # a new state, 0.11 from the goal: a goal
    assert agent.at_goal
    agent.reset_episode()
    agent.step(2.0, seen(0.5, 0.40), False)
    # 0.15 from the goal, but within r_state of the goal state's prototype: that state
    agent.step(3.0, seen(0.5, 0.70), False)
    _, terminal = goal.rewards(*agent.graph.prototype_arrays())
    assert agent.at_goal == bool(terminal[agent.current_state]) is True
    # and the other way: an observation inside the radius (0.115 away), in a state whose
    # prototype is not (0.15 away): the planner's view wins, the robot does not stop
    agent = SMDPAgent(default_primitives(), LearnerConfig(epsilon=0.0, r_state=0.05), goal)
    agent.step(0.0, seen(0.5, 0.40), False)
    agent.step(1.0, seen(0.5, 0.70), False)
    s = agent.current_state
    agent.step(2.0, seen(0.5, 0.735), False)
    assert agent.current_state == s and not agent.at_goal


@pytest.mark.parametrize('epoch_cost', [0.0, 0.5])
def test_the_smdp_agent_exploits_what_it_learned(epoch_cost):
    """After the goal was reached once by one action, the agent chooses it again; the
    value is the discount of that one epoch: its 1 s plus the epoch cost."""
    cfg = LearnerConfig(epsilon=0.0, q_untried=0.0, epoch_cost=epoch_cost)
    agent = SMDPAgent(default_primitives(), cfg, Goal('beam'))
    near = seen(0.5, 0.9)
    first = agent.step(0.0, near, False).name
    agent.step(1.0, near, True)                            # that action reached the goal
    agent.reset_episode()
    assert agent.step(5.0, near, False).name == first
    assert agent.values()[agent.current_state] == pytest.approx(0.96 ** (1.0 + epoch_cost))


@pytest.mark.parametrize('policy', ['smdp', 'random', 'qlearning'])
def test_a_fresh_learner_reports_values_before_any_observation(policy):
    agent = make_agent(default_primitives(), LearnerConfig(policy=policy), Goal('beam'))
    assert agent.values().shape == (0,) and agent.action is None


def test_same_seed_same_decisions_and_qlearning_update():
    stream = [(0.1 * k, seen(0.3 + 0.01 * (k % 40), 0.5), False) for k in range(300)]
    a = script(make_agent(default_primitives(), LearnerConfig(seed=3), Goal('beam')), stream)
    b = script(make_agent(default_primitives(), LearnerConfig(seed=3), Goal('beam')), stream)
    assert a == b
    q = QLearningAgent(default_primitives(), LearnerConfig(alpha=0.5, epsilon=0.0,
                                                           q_untried=0.0), Goal('beam'))
    q.step(0.0, seen(0.5, 0.9), False)
    s, a0 = q.s_k, q.a_k
    q.step(2.0, seen(0.5, 0.9), True)                      # goal after 2 s: reward 1
    assert q.Q[s, a0] == pytest.approx(0.5 * 1.0)


def test_model_store_round_trip_and_continue(tmp_path):
    path = str(tmp_path / 'model.sqlite')
    prims = default_primitives()
    store, graph = ModelStore.open(path, [p.name for p in prims], 0.05)
    agent = SMDPAgent(prims, LearnerConfig(seed=1), Goal('beam'), graph=graph, store=store)
    rng = np.random.default_rng(0)
    for k in range(400):
        obs = seen(*rng.uniform(0, 1, 2)) if k % 7 else ColourObservation(0.0)
        agent.step(0.1 * k, obs, False)
    store.close()
    saved = read_links(path)
    assert len(saved) == agent.graph.num_links
    assert sum(n for n, _ in saved.values()) == agent.epochs
    store2, graph2 = ModelStore.open(path, [p.name for p in prims], 0.05)
    assert graph2.num_states == agent.graph.num_states
    for (s, a, d), (n, y) in saved.items():
        assert graph2.link(s, a, d) == (n, pytest.approx(y))
    again = SMDPAgent(prims, LearnerConfig(), Goal('marker_at'), graph=graph2, store=store2)
    assert again.epochs == agent.epochs
    for k in range(100):
        again.step(100.0 + 0.1 * k, seen(*rng.uniform(0, 1, 2)), False)
    store2.close()
    assert sum(n for n, _ in read_links(path).values()) == again.epochs > agent.epochs


def _bytes(path):
    with open(path, 'rb') as f:
        return f.read()


def test_a_corrupt_or_foreign_file_is_refused_and_left_untouched(tmp_path):
    junk = tmp_path / 'junk.sqlite'
    junk.write_bytes(b'not a database at all' * 100)
    with pytest.raises(ModelFileError, match='not an SQLite database'):
        ModelStore.open(str(junk), ACTIONS, 0.05)
    assert junk.read_bytes() == b'not a database at all' * 100
    foreign = tmp_path / 'foreign.sqlite'
    c = sqlite3.connect(foreign)
    c.execute('CREATE TABLE t(x)')
    c.commit()
    c.close()
    before = _bytes(foreign)
    with pytest.raises(ModelFileError, match='not an smc_ros model'):
        ModelStore.open(str(foreign), ACTIONS, 0.05)
    assert _bytes(foreign) == before
    # a model truncated half-way through its pages
    good = str(tmp_path / 'good.sqlite')
    store, graph = ModelStore.open(good, ACTIONS, 0.05)
    agent = SMDPAgent(default_primitives(), LearnerConfig(), Goal('beam'), graph=graph,
                      store=store)
    for k in range(3000):
        agent.step(0.1 * k, seen((k * 0.137) % 1, (k * 0.311) % 1), False)
    store.close()
    data = _bytes(good)
    broken = tmp_path / 'broken.sqlite'
    broken.write_bytes(data[:len(data) // 2] + bytes(len(data) - len(data) // 2))
    with pytest.raises(ModelFileError):
        ModelStore.open(str(broken), ACTIONS, 0.05)


def test_incompatible_models_are_refused(tmp_path):
    path = str(tmp_path / 'm.sqlite')
    ModelStore.open(path, ACTIONS, 0.05)[0].close()
    with pytest.raises(ModelFileError, match='learned with actions'):
        ModelStore.open(path, ('forward', 'jump'), 0.05)
    c = sqlite3.connect(path)
    c.execute("UPDATE meta SET value = '99' WHERE key = 'schema_version'")
    c.commit()
    c.close()
    with pytest.raises(ModelFileError, match='schema version 99'):
        ModelStore.open(path, ACTIONS, 0.05)
    assert os.path.getsize(path) > 0


def _backing_pays(cfg, to_goal=True):
    """A model in which 'backward' from out of view is the greedy action by far: it has
    always led straight to the goal (or, for an avoid goal, kept the robot out of view)."""
    g = ExperienceGraph(ACTIONS, cfg.r_state)
    out, _ = g.state_for(0, math.nan, math.nan, 0)
    goal, _ = g.state_for(1, 0.5, 0.9, 1)
    for _ in range(50):
        g.record(out, ACTIONS.index('backward'), goal if to_goal else out, 1.0)
    return g


@pytest.mark.parametrize('policy', ['smdp', 'qlearning'])
def test_an_action_that_changed_nothing_for_d_max_is_not_held_again(policy):
    """The robot backs into a wall out of view: the state never changes. After d_max of it
    (a self-link) the next choice is another action, however good the model thinks
    backing is; with stall_retry off it backs on, and toward a goal that is not terminal
    (avoidance: staying put out of view is what it wants) too."""
    hidden = ColourObservation(0.0)
    for retry, goal, expect_other in ((True, Goal('beam'), True),
                                      (False, Goal('beam'), False),
                                      (True, Goal('avoid', reward=-1.0), False)):
        reach = goal.terminal
        cfg = LearnerConfig(policy=policy, epsilon=0.0, d_max=2.0, stall_retry=retry,
                            stall_time=2.0, q_untried=0.5 if reach else -0.5)
        agent = make_agent(default_primitives(), cfg, goal, graph=_backing_pays(cfg, reach))
        if policy == 'qlearning':           # its table learned the same lesson
            agent._grow()
            agent.Q[0, ACTIONS.index('backward')] = 5.0
        chosen = script(agent, [(0.0, hidden, False), (1.0, hidden, False),
                                (2.0, hidden, False)])
        assert chosen[:2] == ['backward', 'backward'], (retry, goal.kind)
        assert agent.epochs == 1                           # the stall's self-link
        assert (chosen[2] != 'backward') is expect_other, (retry, goal.kind)


def test_in_a_corner_every_action_that_stalled_long_enough_is_left_out_until_all_have():
    """Backed into a corner out of view, backward and rotate_left both change nothing; the
    model prefers them (on average, out of view, they paid). Each is held on until it has
    stalled for stall_time (a turn takes longer than d_max: giving up at once would undo
    every search), then left out; once all four have been, the choice starts over."""
    cfg = LearnerConfig(epsilon=0.0, d_max=2.0, stall_time=4.0)
    g = _backing_pays(cfg)
    out, goal = 0, 1
    for _ in range(30):
        g.record(out, ACTIONS.index('rotate_left'), goal, 2.0)
    agent = SMDPAgent(default_primitives(), cfg, Goal('beam'), graph=g)
    hidden = ColourObservation(0.0)
    held = [agent.step(2.0 * k, hidden, False).name for k in range(10)]  # an epoch each
    assert held[:4] == ['backward', 'backward', 'rotate_left', 'rotate_left']
    assert sorted(held[4:8]) == ['forward', 'forward', 'rotate_right', 'rotate_right']
    assert held[8] != held[7]                                      # starting over
    # seeing something forgets the stalls
    agent.step(21.0, seen(0.5, 0.5), False)
    assert agent._exclude == ()


def test_a_stall_leaves_the_held_actions_out_of_the_random_choice_too():
    from smc_ros.models.agent import random_action
    rng = np.random.default_rng(0)
    assert {random_action(rng, 4, exclude=(1,)) for _ in range(400)} == {0, 2, 3}
    assert {random_action(rng, 4, exclude=(1, 2)) for _ in range(400)} == {0, 3}
    assert random_action(rng, 1, exclude=(0,)) == 0        # nothing else to take


def test_q_lambda_carries_the_goal_back_along_the_path_in_one_episode():
    """A corridor of three states to the goal, walked once: one-step Q-learning credits
    only the last step; Q(lambda) credits every step taken, each by the discounted,
    lambda-decayed trace of the epochs since."""
    path = [seen(0.1, 0.5), seen(0.3, 0.5), seen(0.5, 0.5)]
    results = {}
    for lam in (0.0, 0.9):
        cfg = LearnerConfig(policy='qlearning', epsilon=0.0, q_untried=0.0, alpha=0.5,
                            trace_lambda=lam, epoch_cost=0.0)
        agent = QLearningAgent(default_primitives(), cfg, Goal('beam'))
        actions = [agent.step(float(t), o, False) for t, o in enumerate(path)]
        agent.step(3.0, seen(0.5, 0.9), True)
        assert agent.at_goal
        a = [default_primitives().index(p) for p in actions]
        results[lam] = [agent.Q[s, a[s]] for s in range(3)]
    one, lam = results[0.0], results[0.9]
    assert one[0] == one[1] == 0.0 and one[2] == pytest.approx(0.5)
    # the goal's TD error is 1 (R = 1, nothing after): each earlier pair takes
    # alpha * 1 * (gamma * lambda)^k, k epochs back
    decay = 0.96 * 0.9
    assert lam == pytest.approx([0.5 * decay ** 2, 0.5 * decay, 0.5])
    assert agent.traces == {}                   # cut at the goal


def test_q_lambda_cuts_its_traces_when_it_explores():
    cfg = LearnerConfig(policy='qlearning', epsilon=1.0, trace_lambda=0.9, seed=3)
    agent = QLearningAgent(default_primitives(), cfg, Goal('beam'))
    agent._grow()
    agent.step(0.0, seen(0.1, 0.5), False)
    agent.Q[0] = [1.0, 0.0, 0.0, 0.0]
    agent.traces = {(0, 1): 0.5}
    agent.a_k = 1
    agent.s_k, agent.t_k = 0, 0.0
    cuts = 0
    for t in range(1, 30):                     # random actions: some are the greedy one
        agent.step(float(t), seen(0.1 + 0.1 * (t % 2), 0.5), False)
        s = agent.s_k
        if agent.Q[s, agent.a_k] < agent.Q[s].max() - 1e-12:     # an exploring action
            assert agent.traces == {}
            cuts += 1
        else:
            assert agent.traces                 # the pair just left keeps its trace
    assert cuts >= 3


def test_held_random_changes_action_at_its_own_pace_not_at_each_new_state():
    """random_hold: the baseline the states cannot pace. On a stream whose state changes at
    every frame, random at every epoch draws anew at every frame; held random keeps each
    action 0.5-1.5 x random_hold seconds, and every link still carries the one action that
    ran through it."""
    frames = [(0.1 * i, seen(0.1 + 0.08 * (i % 10), 0.5), False) for i in range(200)]

    def switches(cfg):
        agent = SMDPAgent(default_primitives(), cfg, Goal('beam'))
        names = script(agent, frames)
        return sum(a != b for a, b in zip(names, names[1:])), agent

    paced, _ = switches(LearnerConfig(policy='random', seed=3))
    held, agent = switches(LearnerConfig(policy='random', random_hold=2.0, seed=3))
    # 19.9 s held 1-3 s at a time: at most 20 draws (a draw may repeat the last action)
    assert held <= 20 and paced > 100
    assert agent.graph.num_links > 0            # the states are still made and linked
    with pytest.raises(ValueError, match='random_hold'):
        LearnerConfig(policy='smdp', random_hold=1.0)
    with pytest.raises(ValueError, match='random_hold'):
        LearnerConfig(policy='random', model='distributed', random_hold=1.0)


def test_held_random_draws_again_when_its_time_is_up_in_an_unchanging_state():
    cfg = LearnerConfig(policy='random', random_hold=1.0, d_max=6.0, seed=1)
    agent = SMDPAgent(default_primitives(), cfg, Goal('beam'))
    hidden = ColourObservation(0.0)
    names = script(agent, [(0.05 * i, hidden, False) for i in range(400)])   # 20 s
    changes = sum(a != b for a, b in zip(names, names[1:]))
    # holds of 0.5-1.5 s over 20 s: 13-40 draws, three in four of them a change
    assert 6 <= changes <= 40
    # each epoch ended when the hold ran out, well before d_max
    assert agent.epochs >= 13
