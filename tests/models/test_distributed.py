"""The distributed SMDP over colour components, its combinatorial baseline, bootstrapping,
affordances and the model file (thesis Ch.5, docs/algorithms.md section 9)."""

import math
import os
import sqlite3
import stat

import numpy as np
import pytest

from smc_ros.models.agent import LearnerConfig
from smc_ros.models.distributed import (
    CombinatorialAgent,
    DistributedAgent,
    JointGraph,
    affordance,
    copy_graph,
    held_action,
    make_learner,
    open_learner,
    reach_probability,
    sense_components,
)
from smc_ros.models.experience_graph import ExperienceGraph
from smc_ros.models.exploration import default_primitives
from smc_ros.models.model_store import ModelFileError, ModelStore, read_links
from smc_ros.models.planner import Goal
from smc_ros.perception.observation import ColourComponent, ColourObservation

PRIMS = default_primitives()
ACTIONS = tuple(p.name for p in PRIMS)


def comp(label, u, v, area=0.01):
    return ColourComponent(label, 30.0 * label, 1.0, 1.0, u, v, area, 0.05, 0.1)


def obs(*components):
    return ColourObservation(0.0, tuple(components))


def cfg(**kw):
    base = dict(model='distributed', epsilon=0.0, q_untried=0.0)
    base.update(kw)
    return LearnerConfig(**base)


def test_each_hue_class_is_a_component_its_largest_region_the_observation():
    o = obs(comp(3, 0.2, 0.3, 0.2), comp(0, 0.5, 0.5, 0.1), comp(3, 0.9, 0.9, 0.05))
    assert sense_components(o) == {
        'hue3': (pytest.approx(0.2), pytest.approx(0.3), pytest.approx(0.2)),
        'hue0': (0.5, 0.5, pytest.approx(0.1))}
    assert sense_components(None) == {} and sense_components(obs()) == {}


def walk(agent, wall_xs, marker_xs):
    """A quarter-image region (hue2) and a 1% one (hue0) moving along x, one per second."""
    for k, (xw, xm) in enumerate(zip(wall_xs, marker_xs)):
        agent.step(float(k), obs(comp(2, xw, 0.5, 0.25), comp(0, xm, 0.5, 0.01)), False)


def test_a_large_region_makes_coarse_states_and_a_small_one_keeps_r_state():
    # r_size 0.4 (the default): a quarter of the image gives states of radius 0.2; 1% of
    # it would give 0.04, so r_state (0.05) is kept
    wall_xs, marker_xs = (0.3, 0.42, 0.48), (0.3, 0.37, 0.44)
    agent = DistributedAgent(PRIMS, cfg(epoch_trigger='any'), Goal('beam'))
    walk(agent, wall_xs, marker_xs)
    wall, marker = agent.components['hue2'].graph, agent.components['hue0'].graph
    assert wall.num_states == 1 and wall.prototypes[0].r == pytest.approx(0.2)
    assert marker.num_states == 3 and marker.prototypes[0].r == pytest.approx(0.05)
    with pytest.raises(ValueError, match='radius'):
        wall.state_for(1, 0.9, 0.9, 0, math.nan)
    fine = DistributedAgent(PRIMS, cfg(epoch_trigger='any', r_size=0.0), Goal('beam'))
    walk(fine, wall_xs, marker_xs)
    assert fine.components['hue2'].graph.num_states == 3
    assert fine.components['hue0'].graph.num_states == 3
    # the combinatorial baseline: every component within its own radius
    joint = CombinatorialAgent(PRIMS, cfg(model='combinatorial'), Goal('beam'))
    g = joint.graph
    s, _ = g.state_for({'hue2': (0.3, 0.5, 0.25), 'hue0': (0.3, 0.5, 0.01)}, 0)
    assert g.state_for({'hue2': (0.48, 0.5, 0.25), 'hue0': (0.33, 0.5, 0.01)}, 0) == (s, False)
    assert g.state_for({'hue2': (0.3, 0.5, 0.25), 'hue0': (0.37, 0.5, 0.01)}, 0)[1]


def test_each_state_keeps_its_radius_in_the_model_file_and_a_version_2_file_is_migrated(
        tmp_path):
    path = str(tmp_path / 'd.sqlite')
    agent, store = open_learner(PRIMS, cfg(epoch_trigger='any'), Goal('beam'), path)
    walk(agent, (0.3, 0.42), (0.3, 0.37))
    store.close()
    again, store2 = open_learner(PRIMS, cfg(epoch_trigger='any'), Goal('beam'), path)
    walk(again, (0.48,), (0.44,))            # the wall's one state still reaches 0.48
    assert again.components['hue2'].graph.num_states == 1
    assert again.components['hue0'].graph.num_states == 3
    store2.close()
    # the same file as version 2 wrote it: no radii, every state at r_state
    c = sqlite3.connect(path)
    c.executescript("""CREATE TABLE s2 AS SELECT component, id, v, x, y, h FROM states;
                       DROP TABLE states; ALTER TABLE s2 RENAME TO states;""")
    c.execute("UPDATE meta SET value = '2' WHERE key = 'schema_version'")
    c.commit()
    c.close()
    old, store3 = open_learner(PRIMS, cfg(epoch_trigger='any'), Goal('beam'), path)
    assert [math.isnan(p.r) for p in old.components['hue2'].graph.prototypes] == [True]
    walk(old, (0.3, 0.42), (0.3, 0.3))       # at r_state 0.42 is another of its states
    assert old.components['hue2'].graph.num_states == 2
    store3.close()
    rows = sqlite3.connect(path).execute(
        "SELECT id, r FROM states WHERE component = 'hue2' ORDER BY id").fetchall()
    assert rows == [(0, None), (1, pytest.approx(0.2))]
    assert sqlite3.connect(path).execute(
        "SELECT value FROM meta WHERE key = 'schema_version'").fetchone() == ('3',)


def test_global_epochs_every_component_records_the_same_action_and_duration():
    # any component's change is an epoch (with the default ``steering`` trigger, only the
    # steering one's: test_with_the_steering_trigger_a_bystander_moving_in_view_is_no_epoch)
    agent = DistributedAgent(PRIMS, cfg(epoch_trigger='any'), Goal('beam'))
    agent.step(0.0, obs(comp(0, 0.2, 0.5), comp(4, 0.5, 0.8)), False)
    a = agent.a_k
    # only hue0 moves: hue4 records a self-link at the same epoch, same action, same tau
    agent.step(1.5, obs(comp(0, 0.6, 0.5), comp(4, 0.5, 0.8)), False)
    g0, g4 = agent.components['hue0'].graph, agent.components['hue4'].graph
    assert agent.epochs == 1
    assert g0.link(0, a, 1) == (1, 1.5) and g4.link(0, a, 0) == (1, 1.5)
    assert g0.num_links == g4.num_links == 1
    # a class first seen now is a component from now on (open set); it records links from
    # the next epoch
    a = agent.a_k
    agent.step(2.0, obs(comp(0, 0.6, 0.5), comp(4, 0.5, 0.8), comp(8, 0.1, 0.1)), False)
    assert set(agent.components) == {'hue0', 'hue4', 'hue8'} and agent.epochs == 2
    assert agent.components['hue8'].graph.num_links == 0
    assert g0.link(1, a, 1) == (1, 0.5)            # the new class made the epoch happen
    agent.step(3.0, obs(comp(0, 0.6, 0.5), comp(4, 0.5, 0.8)), False)
    g8 = agent.components['hue8'].graph
    assert g8.num_links == 1 and g8.prototypes[1].v == 0      # hue8 went out of view
    # nothing changed for d_max: a forced epoch, self-links everywhere
    n = agent.epochs
    agent.step(3.0 + agent.cfg.d_max, obs(comp(0, 0.6, 0.5), comp(4, 0.5, 0.8)), False)
    assert agent.epochs == n + 1


def learned(agent, goal_label, steps=40, seed=0):
    """Experience of a small world: the ``goal_label`` component seen low in the middle
    (P = (0.5, 0.8)) means forward breaks the beam; seen at the left (Q = (0.1, 0.8)),
    rotate_left brings it to P; any other action loses it up-right (L, where the episode
    ends). A second component (hue9) is somewhere along the top, wherever, whatever
    happens, and out of view at L."""
    rng = np.random.default_rng(seed)

    def other():
        return comp(9, float(rng.choice([0.1, 0.5, 0.9])), 0.2)
    t = 0.0
    for k in range(steps):
        agent.reset_episode()
        where = (0.5, 0.8) if k % 2 == 0 else (0.1, 0.8)
        for _ in range(3):
            t += 1.0
            agent.step(t, obs(comp(goal_label, *where), other()), False)
            a = agent.a_k
            t += 1.0
            if where == (0.5, 0.8) and a == 0:
                agent.step(t, obs(comp(goal_label, 0.5, 0.95), other()), True)
                break
            where = (0.5, 0.8) if where == (0.1, 0.8) and a == 2 else (0.9, 0.4)
            if where == (0.9, 0.4):                   # lost: hue9 out of view too
                agent.step(t, obs(comp(goal_label, *where)), False)
                break
        t += 10.0


def test_the_component_that_predicts_the_goal_steers_toward_it():
    agent = DistributedAgent(PRIMS, cfg(epsilon=0.5, seed=3), Goal('beam'))
    learned(agent, goal_label=0)
    agent.cfg = cfg()                                    # now greedy
    agent.reset_episode()
    prim = agent.step(1000.0, obs(comp(0, 0.5, 0.8), comp(9, 0.3, 0.2)), False)
    assert prim.name == 'forward' and agent.winner == 'hue0'
    # the summed arbitration over visible components picks the same action here
    agent.cfg = cfg(arbitration='sum')
    agent.reset_episode()
    assert agent.step(2000.0, obs(comp(0, 0.5, 0.8), comp(9, 0.3, 0.2)), False).name == \
        'forward'


def test_a_new_component_bootstraps_from_the_best_one_with_scaled_counts():
    # ties at random (persist off) as when this world's experience was drawn: held
    # actions give seed 1 another history, in which the bystander hue9's A_k comes out
    # above the copy's (0.29 against 0.17) and hue9 steers the last decision
    agent = DistributedAgent(PRIMS, cfg(epsilon=0.5, seed=1, bootstrap='best',
                                        bootstrap_scale=0.1, persist=False), Goal('beam'))
    learned(agent, goal_label=0)
    src = copy_graph(agent.components['hue0'].graph, 1.0)      # as it was before
    agent.reset_episode()
    agent.step(5000.0, obs(comp(6, 0.5, 0.8), comp(9, 0.3, 0.2)), False)
    assert agent.bootstrapped == {'hue6': 'hue0'}
    new = agent.components['hue6'].graph
    assert new.prototypes[:src.num_states] == src.prototypes
    for (s, a, d, n, y) in zip(*(x.tolist() for x in src.links())):
        got = new.link(s, a, d)
        assert got[0] == max(1, round(0.1 * n)) and got[1] == pytest.approx(y)
    # and the copy is acted on at once: forward, as the marker's model learned, once the
    # red marker has been gone long enough (UNSEEN_EPOCHS) that it can no longer steer
    from smc_ros.models.distributed import UNSEEN_EPOCHS
    agent.cfg = cfg(bootstrap='best', persist=False)
    agent.reset_episode()
    agent.components['hue0'].last_seen = agent.epochs - UNSEEN_EPOCHS - 1
    assert agent.step(6000.0, obs(comp(6, 0.5, 0.8), comp(9, 0.3, 0.2)), False).name == \
        'forward'
    assert agent.winner == 'hue6'
    assert copy_graph(src, 1.0).links()[3].tolist() == src.links()[3].tolist()
    plain = DistributedAgent(PRIMS, cfg(), Goal('beam'))
    plain.step(0.0, obs(comp(6, 0.5, 0.8)), False)
    assert plain.bootstrapped == {}


def test_the_combinatorial_model_needs_a_state_per_joint_configuration():
    rng = np.random.default_rng(0)
    dist = DistributedAgent(PRIMS, cfg(epsilon=1.0), Goal('beam'))
    joint = CombinatorialAgent(PRIMS, cfg(model='combinatorial', epsilon=1.0), Goal('beam'))
    grid = [0.1, 0.3, 0.5, 0.7, 0.9]
    for k in range(400):                     # two components moving independently
        o = obs(comp(0, rng.choice(grid), 0.5), comp(4, 0.5, rng.choice(grid)))
        dist.step(float(k), o, False)
        joint.step(float(k), o, False)
    assert dist.model_size()[0] == 10 and joint.model_size()[0] == 25
    g = JointGraph(ACTIONS, 0.05)
    s, new = g.state_for({'hue0': (0.5, 0.5), 'hue4': (0.2, 0.2)}, 0)
    assert new and g.state_for({'hue0': (0.52, 0.5), 'hue4': (0.2, 0.23)}, 0) == (s, False)
    assert g.state_for({'hue0': (0.5, 0.5), 'hue4': (0.2, 0.3)}, 0)[1]     # one too far
    assert g.state_for({'hue0': (0.5, 0.5)}, 0)[1]                         # another set
    assert g.state_for({'hue0': (0.5, 0.5), 'hue4': (0.2, 0.2)}, 1)[1]     # beam differs
    with pytest.raises(ValueError, match='in memory'):
        CombinatorialAgent(PRIMS, cfg(model='combinatorial'), Goal('beam'), store=object())


def test_affordance_ranks_a_component_whose_states_predict_the_goal_above_one_whose_do_not():
    goal, c = Goal('beam'), cfg()
    marker = ExperienceGraph(ACTIONS, 0.05)          # P -forward-> goal; Q -rotate-> P
    for x in (0.5, 0.1):
        marker.state_for(1, x, 0.8, 0)
    marker.state_for(1, 0.5, 0.95, 1)
    marker.set_link(0, 0, 2, 5, 1.0)
    marker.set_link(1, 2, 0, 5, 1.0)
    wall = ExperienceGraph(ACTIONS, 0.05)            # forward: the goal 1 time in 5, else
    for x in (0.2, 0.7):                             # a view nothing was learned from
        wall.state_for(1, x, 0.3, 0)
    wall.state_for(1, 0.2, 0.3, 1)
    wall.set_link(0, 0, 2, 1, 1.0)
    wall.set_link(0, 0, 1, 4, 1.0)
    from smc_ros.models.distributed import Component
    a_m, p_m = affordance(Component('m', marker), goal, c, horizon=5.0)
    a_w, p_w = affordance(Component('w', wall), goal, c, horizon=5.0)
    assert p_m == 1.0 and 0.0 < p_w < 1.0 and a_m > 3 * a_w > 0


def test_goal_predictability_by_hand_and_why_not_the_mean_value():
    from smc_ros.models.distributed import Component, goal_predictability, mean_value
    goal, c = Goal('beam'), cfg()
    # the marker low in the middle: forward reached the goal 8 times in 10
    marker = ExperienceGraph(ACTIONS, 0.05)
    marker.state_for(1, 0.5, 0.8, 0)
    marker.state_for(1, 0.3, 0.5, 0)
    marker.state_for(1, 0.5, 0.95, 1)
    marker.set_link(0, 0, 2, 8, 1.0)
    marker.set_link(0, 0, 1, 2, 1.0)
    marker.set_link(1, 2, 0, 10, 1.0)
    # a wall seen through the same epochs: one view, the marker anywhere; the same 8 goal
    # entries, now out of 50 tries of forward
    wall = ExperienceGraph(ACTIONS, 0.05)
    wall.state_for(1, 0.5, 0.3, 0)
    wall.state_for(1, 0.5, 0.3, 1)
    wall.set_link(0, 0, 1, 8, 1.0)
    wall.set_link(0, 0, 0, 42, 1.0)
    assert goal_predictability(marker, goal) == pytest.approx(8 / (10 + 5))
    assert goal_predictability(wall, goal) == pytest.approx(8 / (50 + 5))
    assert goal_predictability(ExperienceGraph(ACTIONS, 0.05), goal) == 0.0
    # the mean value hardly tells them apart: the wall's one view is worth about what the
    # marker's two are, on average
    vm, vw = (mean_value(Component(k, g), goal, c) for k, g in (('m', marker), ('w', wall)))
    assert vw > 0.5 * vm
    assert goal_predictability(marker, goal) > 3 * goal_predictability(wall, goal)


def test_a_component_that_led_episodes_to_nothing_hands_the_lead_over():
    """Held-out seed 21: one goal entry, early, gave the floor a higher A_k than the marker
    (a view seen once against one tried three times), and the floor led the next 19 runs
    without reaching the goal again. Its record of episodes led stops that."""
    def one_entry(tries):          # seen at (0.5, 0.8); forward reached the goal once
        g = ExperienceGraph(ACTIONS, 0.05)
        g.state_for(1, 0.5, 0.8, 0)
        g.state_for(1, 0.5, 0.95, 1)
        g.set_link(0, 0, 1, 1, 1.0)
        if tries > 1:
            g.set_link(0, 0, 0, tries - 1, 1.0)
        return g
    agent = DistributedAgent(PRIMS, cfg(), Goal('beam'),
                             components={'hue0': one_entry(3), 'hue1': one_entry(1)})
    view = obs(comp(0, 0.5, 0.8), comp(1, 0.5, 0.8))
    agent.step(0.0, view, False)
    assert agent.winner == 'hue1'                  # A 1/6 against the marker's 1/8
    agent.step(7.0, view, False)
    agent.reset_episode()                          # a run without the goal, hue1 leading
    assert agent.record == {'hue1': (1, 0)}
    agent.step(100.0, view, False)
    assert agent.winner == 'hue0'                  # 1/6 x 1/2 < 1/8
    agent.at_goal = True                           # (as if it had reached the goal)
    agent.reset_episode()
    assert agent.record == {'hue1': (1, 0), 'hue0': (1, 1)}


def test_reach_probability_by_hand():
    g = ExperienceGraph(ACTIONS, 0.05)
    for v, x, y, h in ((1, 0.5, 0.5, 0), (1, 0.2, 0.2, 0), (1, 0.5, 0.9, 1)):
        g.state_for(v, x, y, h)
    g.set_link(0, 0, 2, 1, 2.0)        # forward from 0: the goal in 2 s, half the time
    g.set_link(0, 0, 1, 1, 1.0)        # ... or state 1 in 1 s
    g.set_link(1, 1, 2, 3, 4.0)        # backward from 1: the goal in 4 s
    goal = Goal('beam')

    class Plan:                        # the greedy policy: forward in 0, backward in 1
        Q = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 0]], float)
    for horizon, expect in ((1.0, 0.0), (2.0, 0.5), (4.5, 0.5), (5.0, 1.0)):
        p = reach_probability(g, Plan, goal, horizon, dt=0.5)
        assert p[0] == pytest.approx(expect) and p[2] == 1.0, horizon


def test_distributed_model_file_round_trip_and_refusals(tmp_path):
    path = str(tmp_path / 'd.sqlite')
    agent, store = open_learner(PRIMS, cfg(epsilon=0.5, seed=2), Goal('beam'), path)
    learned(agent, goal_label=0, steps=10)
    store.close()
    again, store2 = open_learner(PRIMS, cfg(), Goal('beam'), path)
    assert set(again.components) == {'hue0', 'hue9'}
    for name, c in agent.components.items():
        assert read_links(path, name) == {
            (s, a, d): (n, y) for s, a, d, n, y in zip(*(x.tolist() for x in c.graph.links()))}
        assert again.components[name].graph.num_states == c.graph.num_states
    assert again.epochs == agent.epochs
    winners = sqlite3.connect(path).execute('SELECT COUNT(*), COUNT(DISTINCT winner) FROM '
                                            'decisions').fetchone()
    assert winners[0] == agent.epochs and winners[1] >= 1
    store2.close()
    with pytest.raises(ModelFileError, match="holds a 'distributed' model"):
        ModelStore.open(path, ACTIONS, 0.05)                       # a single learner
    with pytest.raises(ModelFileError, match='not kept in a file'):
        ModelStore.open(path, ACTIONS, 0.05, model='combinatorial')   # the baseline


def v1_file(path):
    """A model file as smc_ros wrote it before components existed (schema version 1)."""
    c = sqlite3.connect(path)
    c.executescript("""
        CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
        CREATE TABLE states(id INTEGER PRIMARY KEY, v INTEGER NOT NULL, x REAL, y REAL,
                            h INTEGER NOT NULL);
        CREATE TABLE links(src INTEGER NOT NULL, action INTEGER NOT NULL, dst INTEGER NOT NULL,
                           n INTEGER NOT NULL, y REAL NOT NULL, PRIMARY KEY (src, action, dst));
        CREATE TABLE epochs(k INTEGER PRIMARY KEY, t REAL NOT NULL, episode INTEGER NOT NULL,
                            src INTEGER, action INTEGER, dst INTEGER, tau REAL);
        INSERT INTO states VALUES (0, 1, 0.5, 0.5, 0), (1, 0, NULL, NULL, 0);
        INSERT INTO links VALUES (0, 2, 1, 3, 1.25);
        INSERT INTO epochs VALUES (1, 1.0, 1, 0, 2, 1, 1.0), (2, 2.0, 1, 0, 2, 1, 1.5),
                                  (3, 3.0, 1, 0, 2, 1, 1.25);
    """)
    c.executemany('INSERT INTO meta VALUES (?, ?)', [
        ('schema_version', '1'), ('kind', 'smc_ros.generative_smdp'),
        ('actions', '["forward", "backward", "rotate_left", "rotate_right"]'),
        ('r_state', '0.05')])
    c.commit()
    c.close()


def test_a_version_1_model_is_migrated_and_a_read_only_one_left_alone(tmp_path):
    path = str(tmp_path / 'old.sqlite')
    v1_file(path)
    store, graph = ModelStore.open(path, ACTIONS, 0.05)
    assert graph.num_states == 2 and graph.link(0, 2, 1) == (3, 1.25)
    assert store.num_epochs() == 3
    store.close()
    assert read_links(path) == {(0, 2, 1): (3, 1.25)}
    ro = str(tmp_path / 'ro.sqlite')
    v1_file(ro)
    before = open(ro, 'rb').read()
    os.chmod(ro, stat.S_IRUSR)
    os.chmod(tmp_path, stat.S_IRUSR | stat.S_IXUSR)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip('running as a user who can write read-only files (root)')
        with pytest.raises(ModelFileError, match='version-1 model'):
            ModelStore.open(ro, ACTIONS, 0.05)
    finally:
        os.chmod(tmp_path, stat.S_IRWXU)
        os.chmod(ro, stat.S_IRUSR | stat.S_IWUSR)
    assert open(ro, 'rb').read() == before


def test_a_migration_that_fails_half_way_leaves_the_version_1_file_as_it_was(tmp_path):
    path = str(tmp_path / 'old.sqlite')
    v1_file(path)
    c = sqlite3.connect(path)          # something in the way of the version-2 tables
    c.execute('CREATE TABLE decisions(x)')
    c.commit()
    c.close()
    dump = '\n'.join(sqlite3.connect(path).iterdump())
    with pytest.raises(ModelFileError, match='version-1 model.*unchanged'):
        ModelStore.open(path, ACTIONS, 0.05)
    assert '\n'.join(sqlite3.connect(path).iterdump()) == dump


def two_models():
    """A component whose every view leads to the goal (hue0: forward from low-centre,
    rotate_left when out of view) and one that predicts it once in five (hue9)."""
    marker = ExperienceGraph(ACTIONS, 0.05)
    for p in ((1, 0.5, 0.8, 0), (1, 0.5, 0.95, 1), (0, float('nan'), float('nan'), 0)):
        marker.state_for(*p)
    marker.set_link(0, 0, 1, 5, 1.0)
    marker.set_link(2, 2, 0, 5, 1.0)
    wall = ExperienceGraph(ACTIONS, 0.05)
    for p in ((1, 0.5, 0.2, 0), (1, 0.5, 0.2, 1), (1, 0.9, 0.2, 0)):
        wall.state_for(*p)
    wall.set_link(0, 0, 1, 1, 1.0)
    wall.set_link(0, 0, 2, 4, 1.0)
    return {'hue0': marker, 'hue9': wall}


def test_the_affordance_arbitration_lets_the_predictive_component_steer_even_out_of_view():
    agent = DistributedAgent(PRIMS, cfg(arbitration='affordance'), Goal('beam'),
                             components=two_models())
    trust = agent._trust()
    assert trust['hue0'] > 3 * trust['hue9'] > 0
    # hue0 seen, then out of view with hue9 in view: hue0's model decides, from its
    # out-of-view state
    agent.step(0.0, obs(comp(0, 0.5, 0.8), comp(9, 0.5, 0.2)), False)
    assert agent.step(1.0, obs(comp(9, 0.5, 0.2)), False).name == 'rotate_left'
    assert agent.winner == 'hue0'
    # ... but not for ever: out of view for more than UNSEEN_EPOCHS epochs (it was taken
    # away), it knows nothing of where the robot is, and the one in view steers
    from smc_ros.models.distributed import UNSEEN_EPOCHS
    t = 1.0
    while agent.epochs <= UNSEEN_EPOCHS + 1:
        t += agent.cfg.d_max + 0.1
        agent.step(t, obs(comp(9, 0.5, 0.2)), False)
    assert agent.winner == 'hue9'


def test_with_the_steering_trigger_a_bystander_moving_in_view_is_no_epoch():
    agent = DistributedAgent(PRIMS, cfg(arbitration='affordance'), Goal('beam'),
                             components=two_models())
    agent.step(0.0, obs(comp(0, 0.5, 0.8), comp(9, 0.5, 0.2)), False)
    assert agent.winner == 'hue0' and agent.epochs == 0
    agent.step(0.5, obs(comp(0, 0.5, 0.8), comp(9, 0.9, 0.2)), False)     # hue9 moved
    assert agent.epochs == 0
    agent.step(1.0, obs(comp(0, 0.5, 0.8)), False)                        # hue9 left view
    assert agent.epochs == 1
    agent.cfg = cfg(arbitration='affordance', epoch_trigger='any')
    agent.step(1.5, obs(comp(0, 0.5, 0.8), comp(9, 0.5, 0.2)), False)
    agent.step(2.0, obs(comp(0, 0.5, 0.8), comp(9, 0.9, 0.2)), False)
    assert agent.epochs == 3


def test_the_distributed_learner_does_not_hold_an_action_that_changed_nothing_for_d_max():
    g = ExperienceGraph(ACTIONS, 0.05)
    out, _ = g.state_for(0, float('nan'), float('nan'), 0)
    goal, _ = g.state_for(1, 0.5, 0.9, 1)
    for _ in range(50):
        g.record(out, ACTIONS.index('backward'), goal, 1.0)
    for retry in (True, False):
        agent = DistributedAgent(PRIMS, cfg(arbitration='max', d_max=2.0, stall_retry=retry,
                                     stall_time=2.0),
                                 Goal('beam'), components={'hue0': copy_graph(g, 1.0)})
        chosen = [agent.step(t, obs(), False).name for t in (0.0, 1.0, 2.0)]
        assert chosen[:2] == ['backward', 'backward'] and agent.epochs == 1
        assert (chosen[2] != 'backward') is retry


def test_bootstrapping_copies_the_component_likeliest_to_reach_the_goal_not_the_best_view():
    """A wall-like component: one view led to the goal at once (its best value beats the
    marker's), four never did. The marker-like one reaches the goal from every view in
    1 s. The new class starts from the marker's model."""
    fwd = ACTIONS.index('forward')
    marker, wall = ExperienceGraph(ACTIONS, 0.05), ExperienceGraph(ACTIONS, 0.05)
    mg, _ = marker.state_for(1, 0.5, 0.9, 1)
    for i in range(3):
        s, _ = marker.state_for(1, 0.2 + 0.2 * i, 0.5, 0)
        for _ in range(5):
            marker.record(s, fwd, mg, 1.0)
    wg, _ = wall.state_for(1, 0.5, 0.1, 1)
    quick, _ = wall.state_for(1, 0.5, 0.3, 0)
    for _ in range(5):
        wall.record(quick, fwd, wg, 0.1)
    for i in range(4):
        s, _ = wall.state_for(1, 0.1 + 0.2 * i, 0.6, 0)
        for a in range(len(ACTIONS)):
            wall.record(s, a, s, 6.0)
    agent = DistributedAgent(PRIMS, cfg(bootstrap='best'), Goal('beam'),
                             components={'hue0': marker, 'hue9': wall})
    from smc_ros.models.distributed import best_value
    c = agent.components
    assert best_value(c['hue9'], agent.goal, agent.cfg) > \
        best_value(c['hue0'], agent.goal, agent.cfg)
    agent.step(0.0, obs(comp(6, 0.5, 0.5)), False)
    assert agent.bootstrapped == {'hue6': 'hue0'}


def test_affordances_are_refreshed_one_component_per_epoch_never_all_at_once(monkeypatch):
    """Every component's A_k at an episode's start; within it, each one once it is
    TRUST_EPOCHS old, the oldest first and at most one per decision (so no decision pays for
    every component's plan: the bench's p99)."""
    import smc_ros.models.distributed as D
    models = two_models()
    models['hue4'] = copy_graph(models['hue9'], 1.0)
    agent = DistributedAgent(PRIMS, cfg(arbitration='affordance', d_max=1.0), Goal('beam'),
                             components=models)
    calls = []
    real = D.affordance
    monkeypatch.setattr(D, 'affordance', lambda c, *a, **k: calls.append(c.name) or
                        real(c, *a, **k))
    seen = obs(comp(0, 0.5, 0.8), comp(4, 0.5, 0.2), comp(9, 0.5, 0.2))
    per_step, t = [], 0.0
    agent.step(t, seen, False)
    assert sorted(calls) == ['hue0', 'hue4', 'hue9']           # the episode's start
    for _ in range(3 * D.TRUST_EPOCHS):
        calls.clear()
        t += 1.0                                                 # d_max: an epoch each
        agent.step(t, seen, False)
        per_step.append(list(calls))
    assert max(len(c) for c in per_step) == 1
    refreshed = [c[0] for c in per_step if c]
    assert refreshed[:3] == ['hue0', 'hue4', 'hue9'] and len(refreshed) >= 6
    assert all(agent.epochs - at <= D.TRUST_EPOCHS for at in agent._trust_at.values())


def test_before_any_goal_no_component_wins_the_ties_by_its_name():
    """Untried actions look alike in every component before the first goal; the one that
    steers (and times the epochs) is then drawn among them, so hue class 0 (red, the
    marker's colour in the studies) is not favoured for its name."""
    rng = np.random.default_rng(3)
    agent = DistributedAgent(PRIMS, cfg(q_untried=1.0), Goal('beam'))
    winners = []
    for i in range(60):
        u = rng.uniform(0.05, 0.95, 3)
        agent.step(0.5 * i, obs(comp(0, u[0], 0.5), comp(4, u[1], 0.7), comp(8, u[2], 0.2)),
                   False)
        winners.append(agent.winner)
    counts = {k: winners.count(k) for k in ('hue0', 'hue4', 'hue8')}
    assert all(n >= 10 for n in counts.values()), counts


def test_before_any_goal_the_component_least_familiar_with_its_view_steers():
    """hue0 (red) sits still where it has been many times; hue4 is somewhere new at every
    step: with nothing learned, hue4 steers."""
    rng = np.random.default_rng(5)
    agent = DistributedAgent(PRIMS, cfg(q_untried=1.0), Goal('beam'))
    winners = []
    for i in range(40):
        u, v = rng.uniform(0.05, 0.95, 2)
        agent.step(0.5 * i, obs(comp(0, 0.5, 0.8), comp(4, u, v)), False)
        winners.append(agent.winner)
    assert winners[10:].count('hue4') >= 27, winners


def actions_in_new_places(agent, steps=30, seed=7):
    """The actions chosen when every observation puts the marker somewhere new (every
    state new, every action untried: all tie): the points of a 6 x 5 grid 0.15 apart, in
    a random order."""
    grid = [(0.1 + 0.15 * (i % 6), 0.1 + 0.15 * (i // 6)) for i in range(steps)]
    chosen = []
    for i, k in enumerate(np.random.default_rng(seed).permutation(steps)):
        chosen.append(agent.step(0.5 * i, obs(comp(0, *grid[k])), False).name)
    return chosen


@pytest.mark.parametrize('model', ['distributed', 'combinatorial'])
def test_before_any_goal_the_held_action_is_kept_while_it_ties(model):
    """persist: the robot keeps going (one action through 30 new views) where ties at
    random dither among all four; the single (Ch.4) model keeps its ties at random."""
    def learner(**kw):
        return make_learner(PRIMS, cfg(q_untried=1.0, model=model, **kw), Goal('beam'))
    held = actions_in_new_places(learner())
    assert len(set(held)) == 1, held
    dither = actions_in_new_places(learner(persist=False))
    assert len(set(dither)) == 4 and max(map(dither.count, set(dither))) < 20, dither
    single = actions_in_new_places(make_learner(
        PRIMS, cfg(q_untried=1.0, model='single'), Goal('beam')))
    assert len(set(single)) >= 3, single


def test_the_held_action_gives_way_to_one_valued_higher_and_to_a_stall():
    """A learned way to the goal outranks the held action; so does the stall rule."""
    agent = DistributedAgent(PRIMS, cfg(q_untried=0.0), Goal('beam'))
    start, near = obs(comp(0, 0.5, 0.5)), obs(comp(0, 0.5, 0.9))
    forward = ACTIONS.index('forward')
    for k in range(3):                   # forward from the start reaches the beam
        agent.reset_episode()
        agent.step(10.0 * k, start, False)
        agent.a_k = forward
        agent.step(10.0 * k + 1.0, near, True)
        assert agent.at_goal
    agent.reset_episode()
    agent.step(100.0, obs(comp(0, 0.1, 0.1)), False)
    agent.a_k = ACTIONS.index('rotate_left')       # held, and ties at 0 with the others
    assert agent.step(101.0, start, False).name == 'forward'
    assert held_action(agent) == ACTIONS.index('forward')     # what it holds now
    rotate = ACTIONS.index('rotate_left')
    agent.a_k, agent._exclude = rotate, (rotate,)        # it stalled: left out, not kept
    assert held_action(agent) is None
    assert {agent._greedy(np.zeros(len(ACTIONS))) for _ in range(60)} == \
        set(range(len(ACTIONS))) - {rotate}
