"""Appearance states (thesis Ch.6, docs/algorithms.md section 10): feature sets matched by
category, position and stability; the SMDP learning on them."""

import numpy as np
import pytest

from smc_ros.models.agent import LearnerConfig
from smc_ros.models.appearance_states import (
    AppearanceGraph,
    AppearanceStateConfig,
    CategorySimilarity,
)
from smc_ros.models.distributed import make_learner
from smc_ros.models.exploration import default_primitives
from smc_ros.models.planner import Goal
from smc_ros.perception.observation import AppearanceObservation

ACTIONS = ('forward', 'backward', 'rotate_left', 'rotate_right')


def view(words, xy, t=0.0):
    xy = np.asarray(xy, float).reshape(-1, 2)
    return AppearanceObservation(t, np.asarray(words, np.int32), xy[:, 0], xy[:, 1],
                                 np.full(len(words), 0.05))


def scene(rng, n=12, vocabulary=200):
    return rng.choice(vocabulary, n, replace=False), rng.uniform(0.05, 0.95, (n, 2))


def test_a_scene_seen_again_is_its_state_and_a_new_one_is_new():
    rng = np.random.default_rng(0)
    g = AppearanceGraph(ACTIONS, AppearanceStateConfig(t_matches=5))
    words, xy = scene(rng)
    a, created = g.state_for(view(words, xy), 0)
    assert created and len(g.features_of(a)['category']) == 12
    # again, a little moved, two features missed and two new ones: the same state
    jitter = xy + rng.normal(0, 0.005, xy.shape)
    again = view(np.r_[words[2:], [500, 501]], np.r_[jitter[2:], [[0.5, 0.5], [0.6, 0.6]]])
    assert g.state_for(again, 0) == (a, False)
    f = g.features_of(a)
    assert len(f['category']) == 14                       # the two new ones joined
    assert sorted(f['count'].tolist()) == [1] * 4 + [2] * 10
    # another scene, or the same one with the beam broken: other states
    other_words, other_xy = scene(np.random.default_rng(5), vocabulary=200)
    b, created = g.state_for(view(other_words + 1000, other_xy), 0)
    assert created and b != a
    c, created = g.state_for(view(words, xy), 1)
    assert created and c not in (a, b)
    # nothing in view: one shared state per beam value
    e, created = g.state_for(view([], []), 0)
    assert created and g.state_for(view([], []), 0) == (e, False)
    assert g.prototypes[e].v == 0 and g.prototypes[a].v == 1


def test_too_few_matches_make_a_new_state_and_far_features_do_not_match():
    rng = np.random.default_rng(1)
    words, xy = scene(rng)
    g = AppearanceGraph(ACTIONS, AppearanceStateConfig(t_matches=5))
    a, _ = g.state_for(view(words, xy), 0)
    assert g.state_for(view(words[:4], xy[:4]), 0)[1]          # 4 < T_matches
    g2 = AppearanceGraph(ACTIONS, AppearanceStateConfig(t_matches=5))
    a, _ = g2.state_for(view(words, xy), 0)
    far = np.clip(xy + 0.3, 0, 1)                               # the same words elsewhere
    assert g2.state_for(view(words, far), 0)[1]


def test_a_feature_that_will_not_stay_put_is_pruned():
    g = AppearanceGraph(ACTIONS, AppearanceStateConfig(t_matches=3, v=0.0025, m_min=3,
                                                       kappa=50.0))
    stable = [1, 2, 3, 4]
    xy = [[0.1, 0.1], [0.2, 0.2], [0.3, 0.3], [0.4, 0.4]]
    s, _ = g.state_for(view(stable + [9], xy + [[0.5, 0.5]]), 0)
    for wander in ([0.9, 0.1], [0.1, 0.9], [0.8, 0.8]):
        assert g.state_for(view(stable + [9], xy + [wander]), 0) == (s, False)
    f = g.features_of(s)
    counts = dict(zip(f['category'].tolist(), f['count'].tolist()))
    # the wanderer was pruned once its spread was known; its last sighting is a new
    # candidate (seen once), while the stable features were seen every time
    assert counts[9] == 1 and all(counts[c] == 4 for c in stable)


def test_features_a_state_does_not_reliably_show_are_pruned():
    """Persistence: a one-off feature (something glimpsed once) leaves the state once the
    state has been visited m_min times without it; with persistence 0 they pile up."""
    rng = np.random.default_rng(4)
    words, xy = scene(rng)
    sizes = {}
    for persistence in (0.3, 0.0):
        g = AppearanceGraph(ACTIONS, AppearanceStateConfig(t_matches=5, m_min=3,
                                                           persistence=persistence))
        s, _ = g.state_for(view(words, xy), 0)
        for k in range(10):                        # the scene, and two new glimpses each time
            glimpse = [1000 + 2 * k, 1001 + 2 * k]
            assert g.state_for(view(np.r_[words, glimpse],
                                    np.r_[xy, [[0.5, 0.5], [0.6, 0.4]]]), 0) == (s, False)
        f = g.features_of(s)
        assert set(words.tolist()) <= set(f['category'].tolist())     # the scene stays
        sizes[persistence] = len(f['category'])
    # pruned: all but the glimpses of the last m_min visits; kept: all 20 glimpses
    assert sizes[0.3] == 12 + 2 * 3 and sizes[0.0] == 12 + 20


def test_a_state_that_has_gathered_many_features_does_not_win_on_size():
    """Overlap: a view matches the state made of just it over a bigger state holding it
    and more; the most-matches rule (score: count) takes the bigger, older one."""
    from dataclasses import replace
    rng = np.random.default_rng(6)
    x_w, x_xy = scene(rng)
    y_w, y_xy = scene(rng, vocabulary=200)
    y_w = y_w + 300
    for score, expect_big in (('overlap', False), ('count', True)):
        cfg = AppearanceStateConfig(t_matches=5, score=score)
        g = AppearanceGraph(ACTIONS, cfg)
        big, _ = g.state_for(view(np.r_[x_w, y_w], np.r_[x_xy, y_xy]), 0)
        g.cfg = replace(cfg, t_matches=20)         # force the view of X alone to be new
        small, created = g.state_for(view(x_w, x_xy), 0)
        assert created
        g.cfg = cfg
        assert g.state_for(view(x_w, x_xy), 0) == (big if expect_big else small, False)



def test_a_view_sharing_too_little_of_its_best_state_is_a_new_one():
    """min_overlap: with T_matches met, a view whose matches are under that share of the
    larger feature count is new; with 0 (the default) it is the state."""
    rng = np.random.default_rng(8)
    words, xy = scene(rng)                                   # 12 features
    part = view(np.r_[words[:4], np.arange(900, 908)],      # 4 of them, and 8 new ones
                np.r_[xy[:4], rng.uniform(0.05, 0.95, (8, 2))])
    for min_overlap, expect_new in ((0.0, False), (0.3, False), (0.5, True)):
        g = AppearanceGraph(ACTIONS, AppearanceStateConfig(t_matches=3,
                                                           min_overlap=min_overlap))
        a, _ = g.state_for(view(words, xy), 0)
        s, created = g.state_for(part, 0)                    # overlap 4 / 12
        assert created == expect_new and (s != a) == expect_new


def test_similar_categories_match_when_t_i_allows():
    rng = np.random.default_rng(2)
    words = rng.integers(0, 256, (6, 32), dtype=np.uint8)
    words[1] = words[0]
    words[1, 0] ^= 1                                           # one bit from word 0
    exact = CategorySimilarity.from_words(words, 1.0)
    assert exact.similar(0).tolist() == [0]
    loose = CategorySimilarity.from_words(words, 0.5)
    assert 1 in loose.similar(0).tolist() and 2 not in loose.similar(0).tolist()
    g = AppearanceGraph(ACTIONS, AppearanceStateConfig(t_matches=1), loose)
    s, _ = g.state_for(view([0], [[0.5, 0.5]]), 0)
    assert g.state_for(view([1], [[0.5, 0.5]]), 0) == (s, False)


@pytest.mark.parametrize('policy', ['smdp', 'qlearning'])
def test_the_learner_on_appearance_states_goes_for_what_broke_the_beam(policy):
    rng = np.random.default_rng(3)
    near_w, near_xy = scene(rng)
    far_w, far_xy = scene(rng, vocabulary=200)
    far_w = far_w + 300
    goal_w, goal_xy = near_w, near_xy * 0.9
    cfg = LearnerConfig(model='appearance', policy=policy, epsilon=0.3, seed=1, q_untried=0.0,
                        alpha=0.5)
    agent = make_learner(default_primitives(), cfg, Goal('beam'))
    t = 0.0
    for _ in range(60):               # near: forward breaks the beam; anything else: far
        agent.reset_episode()
        agent.step(t, view(near_w, near_xy), False)
        beam = agent.a_k == 0
        agent.step(t + 1.0, view(goal_w, goal_xy) if beam else view(far_w, far_xy), beam)
        t += 10.0
    agent.cfg = LearnerConfig(model='appearance', policy=policy, epsilon=0.0, q_untried=0.0)
    agent.reset_episode()
    assert agent.step(t, view(near_w, near_xy), False).name == 'forward'
    assert agent.model_size()[0] >= 3


def test_appearance_states_are_kept_in_the_model_file_and_come_back(tmp_path):
    """Learn on three views with a model file, reopen it: the same states, features, visit
    counts and links, and learning goes on from them; another vocabulary is refused."""
    from smc_ros.models.distributed import open_learner
    from smc_ros.models.model_store import ModelFileError
    rng = np.random.default_rng(7)
    words = rng.integers(0, 256, (200, 32), dtype=np.uint8)
    scenes = [scene(rng) for _ in range(3)]
    cfg = LearnerConfig(model='appearance', policy='smdp', seed=2)
    path = str(tmp_path / 'appearance.sqlite')
    agent, store = open_learner(default_primitives(), cfg, Goal('beam'), path, words=words)
    t = 0.0
    for k in range(40):
        w, xy = scenes[(k // 4) % 3]
        agent.step(t, view(w, xy + rng.normal(0, 0.004, xy.shape), t), False)
        t += 0.5
    before = agent.graph
    agent.step(t, view(*scenes[1], t), False)      # an epoch (a new view) commits the lot
    store.close()
    again, store = open_learner(default_primitives(), cfg, Goal('beam'), path, words=words)
    g = again.graph
    assert g.num_states == before.num_states >= 3
    assert g.num_links == before.num_links
    for s in range(g.num_states):
        a, b = g.features_of(s), before.features_of(s)
        assert sorted(a['category'].tolist()) == sorted(b['category'].tolist())
        assert np.allclose(np.sort(a['mean'], axis=0), np.sort(b['mean'], axis=0))
    assert g._visits == before._visits
    # the views are known states again, and learning goes on
    assert again.step(t + 1.0, view(*scenes[2], t + 1.0), False) is not None
    assert again.graph.num_states == before.num_states
    store.close()
    other = rng.integers(0, 256, (200, 32), dtype=np.uint8)
    with pytest.raises(ModelFileError, match='vocabulary'):
        open_learner(default_primitives(), cfg, Goal('beam'), path, words=other)
    with pytest.raises(ValueError, match='vocabulary'):
        open_learner(default_primitives(), cfg, Goal('beam'), path)
