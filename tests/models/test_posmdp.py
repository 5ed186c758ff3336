"""The POSMDP with FAB-MAP (thesis Ch.7, docs/algorithms.md section 11): states made in open
set from appearance, the belief by standard and recursive Bayes, and the scores."""

from dataclasses import replace
import sqlite3
from types import SimpleNamespace

import numpy as np
import pytest

from smc_ros.models.agent import LearnerConfig
from smc_ros.models.distributed import open_learner
from smc_ros.models.exploration import default_primitives
from smc_ros.models.model_store import MODEL_TABLES, ModelFileError, ModelStore
from smc_ros.models.planner import Goal
from smc_ros.models.posmdp import PosmdpConfig, PosmdpEstimator, posmdp_agent
from smc_ros.perception import fabmap as fm
from smc_ros.perception.observation import AppearanceObservation
from smc_ros.studies.posmdp_eval import per_state_scores, scores

V = 120
OBJECTS = {k: np.arange(20 * k, 20 * k + 20) for k in range(5)}     # disjoint word sets
# where in the image each word shows (a view puts its features in the same places, as the
# location term expects); clutter words land anywhere
WHERE = np.random.default_rng(42).random((V, 2))


def sample(rng, obj, keep=0.7, noise=1):
    """A view of ``obj``: most of its words, plus a word or two of clutter."""
    w = OBJECTS[obj][rng.random(20) < keep]
    return np.r_[w, rng.integers(100, V, noise)]


def where(rng, w, jitter=0.02):
    """(u, v) of the words ``w`` in one frame: each word's place, a little jittered."""
    xy = WHERE[np.asarray(w)] + rng.normal(0.0, jitter, (len(w), 2))
    return xy[:, 0], xy[:, 1]


@pytest.fixture(scope='module')
def tree():
    rng = np.random.default_rng(0)
    Z = np.zeros((300, V), bool)
    for i in range(300):
        Z[i, sample(rng, i % 5)] = True
    return fm.train_chow_liu(Z)


def run(est, seq, rng, action=0):
    out = []
    for obj in seq:
        w = sample(rng, obj)
        out.append(est.update(w, *where(rng, w), 0, action).state)
    return np.array(out)


@pytest.mark.parametrize('belief', ['standard', 'recursive', 'duration'])
def test_each_object_becomes_one_state_in_open_set(tree, belief):
    """Five objects the estimator was never told of, visited in runs: no two objects in
    one state, at most twice as many states as objects, most of an object's frames in one
    state."""
    rng = np.random.default_rng(1)
    seq = np.repeat(rng.permutation(np.tile(np.arange(5), 4)), 8)
    est = PosmdpEstimator(tree, PosmdpConfig(belief=belief, p_new=0.01), num_actions=1)
    states = run(est, seq, rng)
    s = scores(states, seq)
    assert 5 <= est.num_states <= 10
    assert s['precision'] >= 0.95 and s['recall'] >= 0.85


def test_the_generator_learns_from_every_frame_assigned():
    """A state seen many times has a continuous generator (OpenFABMAP keeps one image)."""
    rng = np.random.default_rng(2)
    Z = np.zeros((200, V), bool)
    for i in range(200):
        Z[i, sample(rng, i % 5)] = True
    est = PosmdpEstimator(fm.train_chow_liu(Z), PosmdpConfig(p_new=0.05))
    run(est, [0] * 30, rng)
    s = int(np.argmax(est.frames))
    g = est.places.dense()[s]
    assert est.num_states <= 2 and est.frames[s] >= 25
    # its own words are likely, more so than one view makes them; others are not
    assert g[OBJECTS[0]].min() > 0.2 and g[OBJECTS[3]].max() < 0.05
    assert g[OBJECTS[0]].mean() > est.places.g1[OBJECTS[0]].mean() + 0.1


def test_recursive_bayes_keeps_an_ambiguous_view_where_the_motion_says_it_is(tree):
    """Views mixing object 0's words and object 1's, right after the robot has been
    seeing object 0 and, under this action, staying there: the learned transitions put
    more belief on object 0's state than the fixed prior does, at every mix, and at the
    most ambiguous one enough to matter. (The prior alone: the location term, which makes
    the likelihood sharper, is off.)"""
    import copy
    belief_in_0 = {}
    for belief in ('standard', 'recursive'):
        rng = np.random.default_rng(3)
        est = PosmdpEstimator(tree, PosmdpConfig(belief=belief, p_new=0.05, location=False))
        run(est, [1] * 10, rng, action=1)
        run(est, [0] * 40, rng, action=0)          # under action 0, object 0 stays object 0
        s0 = est.map_state
        out = []
        for k in range(21):                        # k of object 0's words, 20 - k of 1's
            probe = copy.deepcopy(est)
            mixed = np.r_[OBJECTS[0][:k], OBJECTS[1][:20 - k]]
            out.append(probe.update(mixed, *where(rng, mixed, 0.0), 0, 0)
                       .belief[s0])
        belief_in_0[belief] = np.array(out)
    std, rec = belief_in_0['standard'], belief_in_0['recursive']
    assert (rec >= std - 1e-9).all()
    assert ((rec > 0.25) & (std < 0.05)).any()


def test_the_location_term_tells_the_same_words_apart_by_where_they_are(tree):
    """Two views with the same words, one in the left of the image and one in the right:
    without positions they are one state, with them two."""
    rng = np.random.default_rng(4)
    made = {}
    for location in (False, True):
        est = PosmdpEstimator(tree, PosmdpConfig(location=location, p_new=0.2))
        for k in range(20):
            w = OBJECTS[2]
            side = 0.15 if k % 2 == 0 else 0.85
            u = np.clip(side + rng.normal(0, 0.02, 20), 0, 1)
            est.update(w, u, np.full(20, 0.5), 0, 0)
        made[location] = est.num_states
    assert made[False] == 1 and made[True] == 2


def test_a_broken_beam_is_never_the_state_of_a_clear_one(tree):
    rng = np.random.default_rng(5)
    est = PosmdpEstimator(tree, PosmdpConfig())
    w = sample(rng, 0)
    a = est.update(w, np.zeros(len(w)), np.zeros(len(w)), 0).state
    b = est.update(w, np.zeros(len(w)), np.zeros(len(w)), 1)
    assert b.created and b.state != a and est.h == [0, 1]


def test_bad_frames_are_refused(tree):
    est = PosmdpEstimator(tree)
    with pytest.raises(ValueError, match='word ids'):
        est.update([V + 3], [0.5], [0.5], 0)
    with pytest.raises(ValueError, match='finite'):
        est.update([1], [np.nan], [0.5], 0)
    with pytest.raises(ValueError, match='Chow-Liu'):
        PosmdpEstimator(None)
    with pytest.raises(ValueError, match='training'):
        PosmdpEstimator(tree, PosmdpConfig(new_place='sampled'))
    with pytest.raises(ValueError):
        PosmdpConfig(belief='magic')


def test_scores_count_what_the_definitions_say():
    # state 0: 3 frames of a, 1 of b; state 1: 2 of b; state 2: 2 of a
    states = [0, 0, 0, 0, 1, 1, 2, 2]
    labels = ['a', 'a', 'a', 'b', 'b', 'b', 'a', 'a']
    s = scores(states, labels)
    assert s['states'] == 3 and s['labels'] == 2
    assert s['precision'] == pytest.approx((3 / 4 + 1 + 1) / 3)
    assert s['recall'] == pytest.approx((3 / 5 + 2 / 3) / 2)
    # pairs in one state: 6 + 1 + 1 = 8, of which share a label 3 + 1 + 1 = 5;
    # pairs sharing a label: 10 + 3 = 13
    assert s['pairwise_precision'] == pytest.approx(5 / 8)
    assert s['pairwise_recall'] == pytest.approx(5 / 13)
    # state by state (the bars of states_<bag>.png): its label, precision, and the share
    # of that label's frames it holds
    assert per_state_scores(states, labels) == [
        (0, 4, 'a', pytest.approx(3 / 4), pytest.approx(3 / 5)),
        (1, 2, 'b', 1.0, pytest.approx(2 / 3)), (2, 2, 'a', 1.0, pytest.approx(2 / 5))]


def test_the_transitions_count_what_the_evidence_shows_not_what_the_prior_held(tree):
    """A view mostly of object 1 right after object 0's: recursive Bayes holds the MAP on
    object 0's state (the prior), but its evidence alone favours object 1's. T counts the
    move to object 1 (``transitions: evidence``), not a stay that would make the filter
    stickier next time (``map``)."""
    moved = {}
    for rule in ('map', 'evidence'):
        rng = np.random.default_rng(3)
        est = PosmdpEstimator(tree, PosmdpConfig(p_new=0.05, location=False,
                                                 transitions=rule))
        run(est, [1] * 10, rng, action=1)
        run(est, [0] * 40, rng, action=0)
        s0 = est.map_state
        s1 = 1 - s0
        mixed = np.r_[OBJECTS[0][:4], OBJECTS[1][:14]]
        assert est.update(mixed, *where(rng, mixed, 0.0), 0, 0).state == s0
        keys, p = est.transition(s0, 0)
        moved[rule] = float(p[keys == s1].sum())
    assert moved['map'] == 0.0 and moved['evidence'] > 0.0


def test_with_learn_evidence_a_frame_the_prior_held_does_not_teach_the_state(tree):
    """The same mostly-object-1 view after object 0's: the prior holds the MAP on object
    0's state either way. With ``learn: map`` the frame is assigned there and object 0's
    generator takes object 1's words; with ``learn: evidence`` (its evidence favours object
    1's state) it teaches nothing, and object 0's state stays what it saw."""
    taught = {}
    for rule in ('map', 'evidence'):
        rng = np.random.default_rng(3)
        est = PosmdpEstimator(tree, PosmdpConfig(p_new=0.05, location=False, learn=rule))
        run(est, [1] * 10, rng, action=1)
        run(est, [0] * 40, rng, action=0)
        s0 = est.map_state
        frames, g = est.frames[s0], est.places.dense()[s0][OBJECTS[1][:14]].mean()
        mixed = np.r_[OBJECTS[0][:4], OBJECTS[1][:14]]
        assert est.update(mixed, *where(rng, mixed, 0.0), 0, 0).state == s0
        taught[rule] = (est.frames[s0] - frames,
                        est.places.dense()[s0][OBJECTS[1][:14]].mean() - g)
    assert taught['map'][0] == 1 and taught['map'][1] > 0.0
    assert taught['evidence'] == (0, 0.0)


@pytest.mark.parametrize('choice', ['map', 'qmdp'])
def test_the_learner_on_the_posmdp_goes_for_what_broke_the_beam(tree, choice):
    """Object 0 in view: forward breaks the beam (object 4 comes into the gripper);
    anything else turns to object 3. The SMDP on the MAP states learns forward."""
    rng = np.random.default_rng(6)
    cfg = LearnerConfig(policy='smdp', epsilon=0.3, seed=1, q_untried=0.0,
                        action_choice=choice)
    agent = posmdp_agent(default_primitives(), cfg, Goal('beam'), tree)

    def view(obj):
        w = sample(rng, obj)
        return AppearanceObservation(0.0, w.astype(np.int32), *where(rng, w),
                                     np.full(len(w), 0.05))
    t = 0.0
    for _ in range(40):
        agent.reset_episode()
        agent.step(t, view(0), False)
        beam = agent.a_k == 0
        agent.step(t + 1.0, view(4) if beam else view(3), beam)
        t += 10.0
    agent.cfg = LearnerConfig(policy='smdp', epsilon=0.0, q_untried=0.0, action_choice=choice)
    agent.reset_episode()
    assert agent.step(t, view(0), False).name == 'forward'
    assert agent.model_size()[0] >= 3


def _frames(rng, n):
    """n frames of a robot among the five objects: (words, u, v, action), the object
    changing every few frames, the actions all four."""
    seq = np.repeat(rng.integers(0, 5, n // 4 + 1), 4)[:n]
    out = []
    for obj in seq:
        w = sample(rng, int(obj))
        out.append((w, *where(rng, w), int(rng.integers(4))))
    return out


def test_a_higher_learner_pzgne_makes_coarser_view_states(tree):
    """``learner.pzgne``, the detector's chance of a word the state does not hold, is the
    learner's grain: on the same stream of views (five objects, clutter words in every
    frame) the learner at 0.1 makes fewer states than at the default."""
    made = {}
    for pz in (LearnerConfig().pzgne, 0.1):
        rng = np.random.default_rng(5)
        vocab = SimpleNamespace(tree=tree, training_bows=None,
                                words=rng.integers(0, 256, (V, 32), dtype=np.uint8))
        agent, _ = open_learner(default_primitives(),
                                LearnerConfig(model='posmdp', seed=1, pzgne=pz),
                                Goal('beam'), None, vocabulary=vocab)
        assert agent.graph.estimator.cfg.pzgne == pz
        t = 0.0
        for obj in np.repeat(rng.integers(0, 5, 60), 5):
            w = sample(rng, int(obj), keep=0.6, noise=3)
            agent.step(t, AppearanceObservation(t, w.astype(np.int32), *where(rng, w),
                                                np.full(len(w), 0.05)), False)
            t += 0.1
        made[pz] = agent.graph.num_states
    assert made[0.1] < made[LearnerConfig().pzgne] >= 5, made


def test_the_posmdp_kept_in_rows_comes_back_as_the_same_estimator(tree):
    """What the model file keeps (the rows of every epoch, later rows over earlier ones, as
    SQLite's INSERT OR REPLACE has it) rebuilds the estimator exactly: fed the same frames
    afterwards, the rebuilt one and the one that never stopped make the same states with the
    same belief."""
    rng = np.random.default_rng(11)
    cfg = PosmdpConfig(belief='duration', p_new=0.05)
    first = PosmdpEstimator(tree, cfg, num_actions=4)
    kept = {table: {} for table in MODEL_TABLES['posmdp']}
    key = {'posmdp_places': 1, 'posmdp_positions': 2, 'posmdp_transitions': 3,
           'posmdp_dwell': 2}
    for k, (w, u, v, a) in enumerate(_frames(rng, 300)):
        first.update(w, u, v, int(k % 50 == 49), a if k else None, t=0.1 * k)
        if k % 7 == 6:                                   # an epoch: the store takes them
            for table, rows in first.store_rows().items():
                kept[table].update({r[:key[table]]: r for r in rows})
            first.stored()
    for table, rows in first.store_rows().items():
        kept[table].update({r[:key[table]]: r for r in rows})
    again = PosmdpEstimator(tree, cfg, num_actions=4)
    again.restore(*[[kept[t][k] for k in sorted(kept[t])] for t in
                    ('posmdp_places', 'posmdp_positions', 'posmdp_transitions',
                     'posmdp_dwell')])
    assert again.num_states == first.num_states >= 5
    assert again.frames == first.frames and again.h == first.h
    assert np.array_equal(again.places.dense(), first.places.dense())
    assert again._counts == first._counts and again._dwell == first._dwell
    first.reset()                                        # a restart begins a new belief
    for k, (w, u, v, a) in enumerate(_frames(rng, 200)):
        t = 100.0 + 0.1 * k
        e1 = first.update(w, u, v, 0, a if k else None, t=t)
        e2 = again.update(w, u, v, 0, a if k else None, t=t)
        assert e1.state == e2.state and e1.created == e2.created
        assert np.allclose(e1.belief, e2.belief, rtol=1e-9, atol=1e-12)


def test_a_posmdp_learner_goes_on_from_its_model_file(tmp_path, tree):
    """The learner node's POSMDP with a model file: stopped and reopened, it has its
    states, links and generators back and learns on; a file of another vocabulary or FAB-MAP
    detector model is refused, and left as it was."""
    rng = np.random.default_rng(12)
    words = rng.integers(0, 256, (V, 32), dtype=np.uint8)
    vocab = SimpleNamespace(tree=tree, training_bows=None, words=words)
    cfg = LearnerConfig(model='posmdp', policy='smdp', seed=3)
    path = str(tmp_path / 'posmdp.sqlite')
    agent, store = open_learner(default_primitives(), cfg, Goal('beam'), path,
                                vocabulary=vocab)

    def view(w, u, v):
        return AppearanceObservation(0.0, w.astype(np.int32), u, v, np.full(len(w), 0.05))
    t = 0.0
    frames = _frames(rng, 121)
    for w, u, v, _ in frames[:-1]:
        agent.step(t, view(w, u, v), False)
        t += 0.1
    # a sojourn of d_max ends in an epoch, whose commit takes everything learned so far
    t += cfg.d_max
    epochs = agent.epochs
    agent.step(t, view(*frames[-1][:3]), False)
    assert agent.epochs == epochs + 1
    before = agent.graph
    store.close()
    again, store = open_learner(default_primitives(), cfg, Goal('beam'), path,
                                vocabulary=vocab)
    g = again.graph
    assert g.num_states == g.estimator.num_states == before.num_states >= 3
    assert g.num_links == before.num_links and again.epochs == agent.epochs
    assert np.array_equal(g.estimator.places.dense(), before.estimator.places.dense())
    assert g.estimator.frames == before.estimator.frames
    assert g.estimator._counts == before.estimator._counts
    again.step(t + 0.1, view(*frames[0][:3]), False)        # and it learns on
    store.close()

    def learned():
        with sqlite3.connect(path) as db:
            return [db.execute(f'SELECT * FROM {table} ORDER BY 1, 2').fetchall() for table
                    in ('states', 'links', 'posmdp_places', 'posmdp_transitions')]
    kept = learned()
    other = SimpleNamespace(tree=tree, training_bows=None,
                            words=rng.integers(0, 256, (V, 32), dtype=np.uint8))
    with pytest.raises(ModelFileError, match='vocabulary'):
        open_learner(default_primitives(), cfg, Goal('beam'), path, vocabulary=other)
    store, graph = ModelStore.open(path, [p.name for p in default_primitives()], 0.05,
                                   model='posmdp')
    with pytest.raises(ModelFileError, match='detector'):
        posmdp_agent(default_primitives(), cfg, Goal('beam'), tree,
                     posmdp_config=PosmdpConfig(pzgne=0.01), store=store, words=words,
                     graph=graph)
    store.close()
    with pytest.raises(ModelFileError, match='detector'):     # the parameter a user sets
        open_learner(default_primitives(), replace(cfg, pzgne=0.1), Goal('beam'), path,
                     vocabulary=vocab)
    assert learned() == kept
    with sqlite3.connect(path) as db:          # a generator cut short: refused, not guessed
        db.execute("UPDATE posmdp_places SET gen = x'00' WHERE gen IS NOT NULL")
    with pytest.raises(ModelFileError, match='generator values'):
        open_learner(default_primitives(), cfg, Goal('beam'), path, vocabulary=vocab)
