"""Goal evidence (smc_ros/models/goal_evidence.py): the beam-taught reader of the near
floor's words, and the shared state it gives the POSMDP learner."""

from dataclasses import replace
import sqlite3
from types import SimpleNamespace

import numpy as np
import pytest
from test_posmdp import OBJECTS, sample, tree, where  # noqa: F401  (tree: a fixture)

from smc_ros.models.agent import LearnerConfig
from smc_ros.models.distributed import open_learner
from smc_ros.models.exploration import default_primitives
from smc_ros.models.goal_evidence import GoalEvidence
from smc_ros.models.model_store import ModelFileError
from smc_ros.models.planner import Goal
from smc_ros.models.posmdp import posmdp_agent
from smc_ros.perception.observation import AppearanceObservation

FLOOR, WALL = 0.8, 0.2          # image rows below and above the reader's 0.5


def frame(words, row):
    words = np.asarray(words, np.int64)
    return words, np.full(len(words), row)


def test_the_beam_labels_the_frames_before_it_and_a_run_without_one_teaches_none():
    ev = GoalEvidence(50, horizon=3.0)
    for t in np.arange(0.0, 10.0, 1.0):        # frames at 0..9 s, the beam breaks at 10 s
        ev.observe(t, *frame([int(t)], FLOOR), False)
    ev.observe(10.0, *frame([], FLOOR), True)
    neg, pos = ev.examples
    assert sorted(int(i[0]) for i in pos) == [7, 8, 9]          # within 3 s before the break
    assert sorted(int(i[0]) for i in neg) == [0, 1, 2, 3, 4, 5, 6]
    assert ev.ready                                               # fitted at the break
    for t in np.arange(20.0, 22.0, 1.0):                          # a run cut short
        ev.observe(t, *frame([40], FLOOR), False)
    ev.end_run()
    assert len(ev.examples[0]) == 7 and len(ev.examples[1]) == 3  # its frames dropped


def teach(ev, rng, runs=15, t=0.0):
    """Runs of clutter or bare floor for 6 s, then the goal's words (object 0) on the
    floor with a wall's (object 2) above them for 2 s, then the beam; the time after."""
    for _ in range(runs):
        for k in range(30):
            w = rng.choice(OBJECTS[1], 8, replace=False) if k % 2 else []
            ev.observe(t, *frame(w, FLOOR), False)
            t += 0.2
        for _ in range(10):
            goal = rng.choice(OBJECTS[0], 8, replace=False)
            wall = rng.choice(OBJECTS[2], 8, replace=False)
            ev.observe(t, np.r_[goal, wall], np.r_[np.full(8, FLOOR), np.full(8, WALL)],
                       False)
            t += 0.2
        ev.observe(t, *frame([], FLOOR), True)
        t += 5.0
        ev.end_run()
    return t


def test_the_reader_learns_the_near_floor_words_the_beam_follows_and_nothing_above():
    """Taught by :func:`teach`, the reader rates the goal's floor words high, the clutter
    and the bare floor below its boundary, and the wall's words not at all: they were
    above the row."""
    ev = GoalEvidence(120, lower=0.5, horizon=3.0)
    assert ev.observe(0.0, *frame(OBJECTS[0], FLOOR), False) == 0.0   # nothing taught yet
    t = teach(ev, np.random.default_rng(3))
    assert ev.observe(t, *frame(OBJECTS[0][:8], FLOOR), False) > 0.8
    # the last second of clutter before each goal was taught as a positive too
    assert ev.observe(t + 0.1, *frame(OBJECTS[1][:8], FLOOR), False) < 0.4
    on_wall = ev.observe(t + 0.2, *frame(OBJECTS[2][:8], WALL), False)
    assert on_wall == ev.observe(t + 0.3, *frame([], FLOOR), False) < 0.5


def test_bad_input_is_refused_or_dropped():
    with pytest.raises(ValueError, match='horizon'):
        GoalEvidence(10, horizon=0.0)
    with pytest.raises(ValueError, match='lower'):
        GoalEvidence(10, lower=1.0)
    ev = GoalEvidence(10)
    with pytest.raises(ValueError, match='shape'):
        ev.observe(0.0, [1, 2], [0.9], False)
    assert ev.features([3, 99, -1, 3], [0.9, 0.9, 0.9, 0.9]).tolist() == [3]


@pytest.mark.parametrize('choice', ['map', 'qmdp'])
def test_the_posmdp_learner_acts_on_the_shared_goal_evidence_state(tree, choice):  # noqa: F811
    """The view in front of the goal is a different object each run (1, 2 or 3, on the
    wall), the goal's own words (object 0) on the floor: forward breaks the beam, anything
    else turns away to 5 s of another view. With a reader that has seen the goal's floor
    words before the beam (:func:`teach`), those frames share one state whichever wall
    is behind, and the learner, still teaching the reader, learns to go forward from it."""
    rng = np.random.default_rng(6)
    cfg = LearnerConfig(policy='smdp', epsilon=0.3, seed=1, q_untried=0.0,
                        action_choice=choice, goal_evidence='override')
    evidence = GoalEvidence(120)
    t = teach(evidence, rng)
    agent = posmdp_agent(default_primitives(), cfg, Goal('beam'), tree, evidence=evidence)
    graph = agent.graph

    def view(objs_rows):
        w = [sample(rng, o) for o, _ in objs_rows]
        rows = np.concatenate([np.full(len(x), r) for x, (_, r) in zip(w, objs_rows)])
        w = np.concatenate(w)
        return AppearanceObservation(0.0, w.astype(np.int32), where(rng, w)[0], rows,
                                     np.full(len(w), 0.05))
    states = set()
    for _ in range(40):
        agent.reset_episode()
        behind = int(rng.integers(1, 4))
        agent.step(t, view([(0, FLOOR), (behind, WALL)]), False)
        states.add(agent.current_state)
        if agent.a_k == 0:
            agent.step(t + 1.0, view([(4, FLOOR)]), True)
        else:
            for k in range(1, 6):
                agent.step(t + k, view([(1 + behind % 3, WALL)]), False)
        t += 10.0
    assert set(graph.evident) == {0} and graph.evident[0] in states
    agent.cfg = LearnerConfig(policy='smdp', epsilon=0.0, q_untried=0.0, action_choice=choice,
                              goal_evidence='override')
    for behind in (1, 2, 3):
        agent.reset_episode()
        a = agent.step(t, view([(0, FLOOR), (behind, WALL)]), False)
        assert agent.current_state == graph.evident[0] and a.name == 'forward'
        t += 10.0
    agent.reset_episode()
    agent.step(t, view([(2, WALL)]), False)                 # no goal words: a view state
    assert agent.current_state != graph.evident[0]
    assert agent.current_state in graph.view_ids


def goal_at(rng, col, behind, bins=3):
    """A frame of the goal's floor words (object 0) in image column ``col`` of ``bins``,
    a wall's (object ``behind``) above them."""
    goal, wall = sample(rng, 0), sample(rng, behind)
    u = np.r_[np.clip((col + 0.5) / bins + rng.normal(0.0, 0.04, len(goal)), 0.0, 0.999),
              where(rng, wall)[0]]
    w = np.r_[goal, wall]
    v = np.r_[np.full(len(goal), FLOOR), np.full(len(wall), WALL)]
    return AppearanceObservation(0.0, w.astype(np.int32), u, v, np.full(len(w), 0.05))


def test_the_evidence_column_is_where_the_goal_words_lie():
    """GoalEvidence.column: the column of the near floor holding the reader's positive
    weight, wherever the wall behind; the middle one before anything is learned; words
    above the row do not count; bad input refused."""
    rng = np.random.default_rng(4)
    ev = GoalEvidence(120)
    o = goal_at(rng, 0, 1)
    assert ev.column(o.words, o.u, o.v, 3) == 1                  # nothing learned yet
    teach(ev, rng)
    for bins in (3, 5):
        for col in range(bins):
            for behind in (1, 2, 3):
                o = goal_at(rng, col, behind, bins)
                assert ev.column(o.words, o.u, o.v, bins) == col
    o = goal_at(rng, 0, 1)
    assert ev.column(o.words, o.u, np.full(len(o.v), WALL), 3) == 1   # all above the row
    with pytest.raises(ValueError, match='shape'):
        ev.column([1, 2], [0.5], [0.9, 0.9], 3)


TURN = {'rotate_left': 1, 'rotate_right': -1, 'backward': 0}   # the goal's column moves


def turn_then_go(agent, rng, t, view, away, episodes=90):
    """The world of the bearing tests: ``view(rng, col, behind)`` shows the goal in image
    column ``col`` of 3, a wall of object ``behind`` above; forward breaks the beam only
    from the middle column, drives past the goal from the side (``away(rng)``'s frames for
    3 s); turning moves the goal one column, out of view beyond the edge. ``episodes``
    episodes, starting in each column in turn; the time after."""
    def gone(t):
        for _ in range(3):
            agent.step(t, away(rng), False)
            t += 1.0
        return t

    def episode(t, col):
        agent.reset_episode()
        behind = int(rng.integers(1, 4))
        for _ in range(6):
            a = agent.step(t, view(rng, col, behind), False).name
            t += 1.0
            if a == 'forward':
                if col == 1:
                    agent.step(t, view(rng, 1, behind), True)
                    return t + 5.0
                return gone(t) + 5.0
            col += TURN[a]
            if not 0 <= col <= 2:
                return gone(t) + 5.0
        return t + 5.0
    for k in range(episodes):
        t = episode(t, k % 3)
    return t


def chosen_by_column(agent, rng, t, view) -> dict:
    """The greedy choice from the goal in each column (its shared state checked)."""
    chosen = {}
    for col in (0, 1, 2):
        agent.reset_episode()
        chosen[col] = agent.step(t, view(rng, col, 1 + col), False).name
        assert agent.graph.column == col
        assert agent.current_state == agent.graph.evident[col]
        t += 10.0
    return chosen


def test_with_bearing_the_learner_turns_to_the_goal_then_goes(tree):  # noqa: F811
    """The goal's floor words in the left, middle or right third of the image, a wall
    of any object behind (:func:`turn_then_go`). With ``evidence_bearing`` 3 the three
    columns are three shared states, and the learner learns to turn toward the goal and
    then go, which one shared state could not tell apart."""
    rng = np.random.default_rng(11)
    cfg = LearnerConfig(policy='smdp', epsilon=0.3, seed=2, q_untried=0.0,
                        goal_evidence='override', evidence_bearing=3)
    evidence = GoalEvidence(120)
    t = teach(evidence, rng)
    agent = posmdp_agent(default_primitives(), cfg, Goal('beam'), tree, evidence=evidence)

    def away(rng):                                 # the goal out of view
        w = sample(rng, 4)
        return AppearanceObservation(0.0, w.astype(np.int32), *where(rng, w),
                                     np.full(len(w), 0.05))
    t = turn_then_go(agent, rng, t, goal_at, away)
    assert sorted(agent.graph.evident) == [0, 1, 2]
    agent.cfg = replace(cfg, epsilon=0.0)
    chosen = chosen_by_column(agent, rng, t, goal_at)
    assert chosen == {0: 'rotate_left', 1: 'forward', 2: 'rotate_right'}


@pytest.mark.parametrize('levels, bearing', [(1, 0), (4, 0), (1, 3)])
def test_the_goal_evidence_goes_on_from_the_model_file(tmp_path, tree, levels,  # noqa: F811
                                                        bearing):
    """Stopped after the shared state was made and acted on, the learner opened on its
    file has the same examples, the same shared states and the same choice there; a file
    with a shared state opened without goal evidence, or with another near-floor row,
    number of levels or of columns, is refused and left as it was."""
    rng = np.random.default_rng(8)
    vocab = SimpleNamespace(tree=tree, training_bows=None,
                            words=rng.integers(0, 256, (120, 32), dtype=np.uint8))
    cfg = LearnerConfig(model='posmdp', policy='smdp', seed=3, epsilon=0.0, q_untried=0.0,
                        goal_evidence='override', evidence_levels=levels,
                        evidence_threshold=0.5 if levels == 1 else 0.2,
                        evidence_bearing=bearing)
    path = str(tmp_path / 'posmdp.sqlite')
    agent, store = open_learner(default_primitives(), cfg, Goal('beam'), path,
                                vocabulary=vocab)
    t = teach(agent.graph.evidence, rng)           # taught before the file's first epoch

    def goal_view():
        w = np.r_[sample(rng, 0), sample(rng, 2)]
        rows = np.where(np.isin(w, OBJECTS[0]), FLOOR, WALL)
        return AppearanceObservation(0.0, w.astype(np.int32), where(rng, w)[0], rows,
                                     np.full(len(w), 0.05))
    for _ in range(5):
        agent.reset_episode()
        agent.step(t, goal_view(), False)
        agent.step(t + 1.0, goal_view(), agent.a_k == 0)      # forward breaks the beam
        agent.step(t + 5.0, goal_view(), False)
        t += 10.0
    g = agent.graph
    assert len(g.evident) >= 1 and agent.epochs >= 5
    agent.reset_episode()
    choice = agent.step(t, goal_view(), False).name
    assert agent.current_state in g.evident.values()
    store.close()

    again, store = open_learner(default_primitives(), cfg, Goal('beam'), path,
                                vocabulary=vocab)
    h = again.graph
    assert h.evident == g.evident and h.view_ids == g.view_ids
    for y in (0, 1):
        assert [e.tolist() for e in h.evidence.examples[y]] == \
            [e.tolist() for e in g.evidence.examples[y]]
    assert h.evidence.ready and h.num_links == g.num_links
    assert again.step(t + 10.0, goal_view(), False).name == choice
    assert again.current_state in h.evident.values()
    store.close()

    with sqlite3.connect(path) as db:
        kept = db.execute('SELECT COUNT(*) FROM posmdp_evidence').fetchone()[0]
    assert kept == sum(len(e) for e in h.evidence.examples)
    with pytest.raises(ModelFileError, match='goal_evidence override'):
        open_learner(default_primitives(), replace(cfg, goal_evidence='off'), Goal('beam'),
                     path, vocabulary=vocab)
    for other in (dict(evidence_lower=0.3), dict(evidence_levels=levels + 1),
                  dict(evidence_bearing=bearing + 2)):
        with pytest.raises(ModelFileError, match='goal evidence'):
            open_learner(default_primitives(), replace(cfg, **other), Goal('beam'),
                         path, vocabulary=vocab)
    with sqlite3.connect(path) as db:
        assert db.execute('SELECT COUNT(*) FROM posmdp_evidence').fetchone()[0] == kept


def test_a_posmdp_file_from_before_goal_evidence_opens_with_it(tmp_path, tree):  # noqa: F811
    """A POSMDP model file written before the goal-evidence tables existed opens with
    goal evidence on, and the tables are added to it."""
    vocab = SimpleNamespace(tree=tree, training_bows=None,
                            words=np.zeros((120, 32), np.uint8))
    path = str(tmp_path / 'old.sqlite')
    cfg = LearnerConfig(model='posmdp', policy='smdp')
    _, store = open_learner(default_primitives(), cfg, Goal('beam'), path, vocabulary=vocab)
    store.close()
    with sqlite3.connect(path) as db:
        db.execute('DROP TABLE posmdp_evidence')
        db.execute('DROP TABLE posmdp_evident')
    agent, store = open_learner(default_primitives(), replace(cfg, goal_evidence='override'),
                                Goal('beam'), path, vocabulary=vocab)
    store.close()
    assert agent.graph.evidence is not None and not agent.graph.evidence.ready
    with sqlite3.connect(path) as db:
        assert db.execute("SELECT COUNT(*) FROM sqlite_master WHERE name IN "
                          "('posmdp_evidence', 'posmdp_evident')").fetchone()[0] == 2


def test_levels_of_evidence_are_states_of_their_own(tree):  # noqa: F811
    """With levels, [threshold, 1) is split evenly and each level is one shared state;
    below the threshold, or with the beam broken, the frame keeps its view state."""
    from smc_ros.models.posmdp import PosmdpEstimator, PosmdpGraph

    class Told:                    # the evidence a frame is given, to test the graph's rule
        ready, p = True, 0.0

        def observe(self, t, words, v, beam, action=None):
            return self.p
    told = Told()
    graph = PosmdpGraph(tuple(p.name for p in default_primitives()), PosmdpEstimator(tree),
                        told, threshold=0.2, levels=4)
    assert graph.thresholds.tolist() == pytest.approx([0.2, 0.4, 0.6, 0.8])
    rng = np.random.default_rng(1)
    seen = {}
    for p in (0.1, 0.25, 0.45, 0.59, 0.61, 0.95, 1.0, 0.3):
        told.p = p
        w = sample(rng, 1)
        obs = AppearanceObservation(0.0, w.astype(np.int32), *where(rng, w),
                                    np.full(len(w), 0.05))
        seen[p] = graph.state_for(obs, 0, 0, 1.0)[0]
    assert seen[0.1] in graph.view_ids
    assert seen[0.25] == seen[0.3] == graph.evident[0]
    assert seen[0.45] == seen[0.59] == graph.evident[1]
    assert seen[0.61] == graph.evident[2] and seen[0.95] == seen[1.0] == graph.evident[3]
    assert len(set(seen.values())) == 5
    w = sample(rng, 4)
    s, _ = graph.state_for(AppearanceObservation(0.0, w.astype(np.int32), *where(rng, w),
                                                 np.full(len(w), 0.05)), 1, 0, 2.0)
    assert s in graph.view_ids                             # the beam broken: a view state


def test_the_sparse_fit_takes_the_dense_reference_steps():
    """GoalEvidence.fit works on the examples' words; goal_evidence.fit_dense on the dense
    matrix: the same weights, first fit and warm-started, empty frames included."""
    from smc_ros.models.goal_evidence import fit_dense
    rng = np.random.default_rng(5)
    ev = GoalEvidence(60, iters=20)
    for k in range(300):
        n = int(rng.integers(0, 8))
        ev.examples[int(rng.random() < 0.2)].append(np.unique(rng.integers(0, 60, n)))
    w0, b0 = ev.w.copy(), ev.b
    assert ev.fit()
    w, b = fit_dense(ev.examples, 60, w0, b0, 60)
    assert np.allclose(ev.w, w, rtol=1e-10, atol=1e-12) and ev.b == pytest.approx(b, 1e-10)
    ev.examples[1].append(np.array([3, 4]))
    w1, b1 = ev.w.copy(), ev.b
    ev.fit()
    w, b = fit_dense(ev.examples, 60, w1, b1, 20)
    assert np.allclose(ev.w, w, rtol=1e-10, atol=1e-12) and ev.b == pytest.approx(b, 1e-10)


def test_the_approach_teacher_learns_from_whole_approaches_and_not_from_turning_away():
    """Forward (action 0) for 6 s into the beam: every frame a positive, the horizon's and
    the ones before it. Forward for 5 s then a turn: the frames more than 3 s before the
    turn negatives, the last ones dropped. Frames seen turning, with no break after them:
    dropped, never negatives (the horizon teacher makes them negatives)."""
    ev = GoalEvidence(50, horizon=3.0, teacher='approach', forward=(0,))
    for k in range(6):                                      # 0..5 s forward, the beam at 6
        ev.observe(float(k), *frame([k], FLOOR), False, 0)
    ev.observe(6.0, *frame([], FLOOR), True, 0)
    assert sorted(int(i[0]) for i in ev.examples[1]) == [0, 1, 2, 3, 4, 5]
    assert not ev.examples[0]
    ev.end_run()
    for k in range(5):                                      # 10..14 s forward, then a turn
        ev.observe(10.0 + k, *frame([10 + k], FLOOR), False, 0)
    for k in range(8):                                      # 15..22 s turning
        ev.observe(15.0 + k, *frame([20 + k], FLOOR), False, 2)
    ev.end_run()
    assert sorted(int(i[0]) for i in ev.examples[0]) == [10, 11]    # before 15 - 3 s
    assert len(ev.examples[1]) == 6
    horizon = GoalEvidence(50, horizon=3.0)                 # the same frames, the default
    for k in range(8):
        horizon.observe(15.0 + k, *frame([20 + k], FLOOR), False, 2)
    assert len(horizon.examples[0]) == 4                    # turning frames as negatives
    with pytest.raises(ValueError, match='teacher'):
        GoalEvidence(50, teacher='labels')
