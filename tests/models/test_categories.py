"""Ch.6 reading B: appearance categories as the distributed learner's components
(smc_ros/models/categories.py, docs/algorithms.md section 10)."""

import numpy as np
import pytest

from smc_ros.models.agent import LearnerConfig
from smc_ros.models.appearance_states import CategorySimilarity
from smc_ros.models.categories import representatives, sense_categories
from smc_ros.models.distributed import CategoryAgent, open_learner
from smc_ros.models.exploration import default_primitives
from smc_ros.models.model_store import ModelFileError
from smc_ros.models.planner import Goal
from smc_ros.perception.observation import AppearanceObservation

PRIMS = default_primitives()


def words(*features, t=0.0):
    """An AppearanceObservation of (word, u, v) features."""
    w = np.array([f[0] for f in features], np.int32)
    u = np.array([f[1] for f in features], np.float32)
    v = np.array([f[2] for f in features], np.float32)
    return AppearanceObservation(t, w, u, v, np.full(len(features), 0.05, np.float32))


def cfg(**kw):
    base = dict(model='categories', epsilon=0.0, q_untried=0.0)
    base.update(kw)
    return LearnerConfig(**base)


def test_a_category_is_seen_where_its_features_agree_and_not_where_they_scatter():
    o = words((3, 0.1, 0.5), (3, 0.12, 0.52), (5, 0.5, 0.5), (7, 0.1, 0.1), (7, 0.9, 0.9))
    seen = sense_categories(o, v_max=0.01)
    assert set(seen) == {'word3', 'word5'}                # word7 is at two far places
    assert seen['word3'] == (pytest.approx(0.11), pytest.approx(0.51))
    assert set(sense_categories(o, v_max=1.0)) == {'word3', 'word5', 'word7'}
    assert sense_categories(None, 0.01) == {} and sense_categories(words(), 0.01) == {}
    with pytest.raises(ValueError, match='finite'):
        sense_categories(words((1, float('nan'), 0.5)), 0.01)


def test_similar_words_are_one_category_named_by_the_lowest_of_them():
    sim = CategorySimilarity([[0, 2], [1], [0, 2, 3], [2, 3]])
    rep = representatives(sim, 4)
    assert rep.tolist() == [0, 1, 0, 2]
    assert representatives(None, 3).tolist() == [0, 1, 2]
    seen = sense_categories(words((2, 0.3, 0.3), (0, 0.31, 0.3), (1, 0.8, 0.8)), 0.01, rep)
    assert set(seen) == {'word0', 'word1'}


def learned(agent, steps=40, seed=0):
    """A small world: word 7 seen low in the middle (P) means forward breaks the beam; at
    the left (Q) rotate_left brings it to P; any other action loses it up-right, where the
    episode ends. Words 20-29 flicker in and out of view anywhere, frame by frame, as MSER
    regions of walls do."""
    rng = np.random.default_rng(seed)

    def clutter():
        return [(int(w), float(rng.uniform(0.0, 1.0)), float(rng.uniform(0.0, 0.4)))
                for w in rng.choice(np.arange(20, 30), int(rng.integers(0, 5)), replace=False)]
    t = 0.0
    for k in range(steps):
        agent.reset_episode()
        where = (0.5, 0.8) if k % 2 == 0 else (0.1, 0.8)
        for _ in range(3):
            t += 1.0
            agent.step(t, words((7, *where), *clutter()), False)
            a = agent.a_k
            t += 1.0
            if where == (0.5, 0.8) and a == 0:
                agent.step(t, words((7, 0.5, 0.95), *clutter()), True)
                break
            where = (0.5, 0.8) if where == (0.1, 0.8) and a == 2 else (0.9, 0.4)
            if where == (0.9, 0.4):
                agent.step(t, words((7, *where)), False)
                break
        t += 10.0


def test_the_category_that_predicts_the_goal_steers_toward_it():
    agent = CategoryAgent(PRIMS, cfg(epsilon=0.5, seed=3), Goal('beam'))
    learned(agent)
    assert 'word7' in agent.components and len(agent.components) > 5
    agent.cfg = cfg()
    agent.reset_episode()
    assert agent.step(1000.0, words((7, 0.5, 0.8), (21, 0.3, 0.2)), False).name == 'forward'
    assert agent.winner == 'word7'
    agent.reset_episode()
    assert agent.step(2000.0, words((7, 0.1, 0.8), (25, 0.7, 0.1)), False).name == \
        'rotate_left'


def test_words_flickering_in_and_out_of_view_make_no_epoch():
    agent = CategoryAgent(PRIMS, cfg(), Goal('beam'))
    # every word seen once (a word first seen is an epoch, as a new hue class is); with
    # nothing learned one of them, drawn at random, steers
    where = {7: (0.5, 0.5), 80: (0.2, 0.2), 81: (0.8, 0.1), 82: (0.4, 0.3)}
    agent.step(0.0, words(*((c, *p) for c, p in where.items())), False)
    agent.step(0.1, words(*((c, *p) for c, p in where.items())), False)
    steering = int(agent.winner.removeprefix('word'))
    others = sorted(set(where) - {steering})
    held = agent.epochs
    for k in range(20):                  # clutter comes and goes; the steering word holds still
        extra = [(others[k % 3], 0.9, 0.1)] if k % 2 else []
        agent.step(0.2 + 0.1 * k, words((steering, *where[steering]), *extra), False)
    assert agent.epochs == held
    # the beam changing is an epoch
    agent.step(2.5, words((steering, *where[steering])), True)
    assert agent.epochs == held + 1


def test_a_categories_model_file_keeps_its_components_and_its_vocabulary(tmp_path):
    path = str(tmp_path / 'categories.sqlite')
    vocab = np.random.default_rng(0).integers(0, 256, (30, 32), dtype=np.uint8)
    agent, store = open_learner(PRIMS, cfg(epsilon=0.5, seed=3), Goal('beam'), path,
                                words=vocab)
    learned(agent, steps=10)
    def learned_links(a):      # what experience taught (states made since the last epoch
        return {k: [x.tolist() for x in c.graph.links()]   # have no link yet)
                for k, c in a.components.items()}
    before = learned_links(agent)
    store.close()
    again, store = open_learner(PRIMS, cfg(), Goal('beam'), path, words=vocab)
    assert isinstance(again, CategoryAgent)
    assert learned_links(again) == before and again.epochs == agent.epochs
    store.close()
    other = np.random.default_rng(1).integers(0, 256, (30, 32), dtype=np.uint8)
    with pytest.raises(ModelFileError, match='another vocabulary'):
        open_learner(PRIMS, cfg(), Goal('beam'), path, words=other)
    with pytest.raises(ModelFileError, match="'categories' model"):
        open_learner(PRIMS, cfg(model='distributed'), Goal('beam'), path)
