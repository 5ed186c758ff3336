"""The colour localiser (smc_ros/models/goal_evidence.py, ``evidence_localiser: colour``):
where in the image the goal is, from the near floor's colours the beam teaches, and the
learner that turns toward it by that column."""

from dataclasses import replace
import sqlite3
from types import SimpleNamespace

import numpy as np
import pytest
from test_goal_evidence import FLOOR, WALL, chosen_by_column, teach, turn_then_go
from test_posmdp import OBJECTS, sample, tree, where  # noqa: F401  (tree: a fixture)

from smc_ros.models.agent import LearnerConfig
from smc_ros.models.distributed import open_learner
from smc_ros.models.exploration import default_primitives
from smc_ros.models.goal_evidence import ColourLocaliser, GoalEvidence
from smc_ros.models.model_store import ModelFileError
from smc_ros.models.planner import Goal
from smc_ros.models.posmdp import posmdp_agent
from smc_ros.perception.floor_colour import CLASSES, COLUMNS
from smc_ros.perception.observation import AppearanceObservation

GOAL, OTHER, NEW = 40, 50, 60             # colour classes: the goal's, a decoy's, unseen
SCENERY = (1, 2, 3, 5, 7)
EPISODES, RNG = 90, 11


def floor(rng, patches=()):
    """Floor colours of a frame: scenery classes across all columns, and each
    ``(class, first grid column, last)`` patch on top; the shares sum to 1."""
    c = np.zeros((COLUMNS, CLASSES))
    for col in range(COLUMNS):
        c[col, rng.choice(SCENERY, 2, replace=False)] += 1.0
    for cls, lo, hi in patches:
        c[lo:hi + 1, cls] += 3.0
    return c / c.sum()


def grid_span(col, bins):
    """The grid columns (first, last) whose centres lie in image column ``col`` of
    ``bins``."""
    inside = [g for g in range(COLUMNS) if int((g + 0.5) * bins / COLUMNS) == col]
    return inside[0], inside[-1]


def approach(loc, rng, t, colour=GOAL):
    """5 s with a decoy colour ahead, then 1.2 s with ``colour`` ahead, then the beam."""
    mid = grid_span(2, 5)
    for _ in range(25):
        loc.observe(t, floor(rng, [(OTHER, *mid)]), False)
        t += 0.2
    for _ in range(6):
        loc.observe(t, floor(rng, [(colour, *mid)]), False)
        t += 0.2
    loc.observe(t, None, True)
    loc.end_run()
    return t + 5.0


def test_the_goals_colours_are_the_ones_ahead_before_the_break_and_placed_by_column():
    """Before a break nothing is known (the middle column); after breaks the goal's
    colour weighs, a colour ahead only longer than the horizon before a break weighs
    nothing, nor one ahead while the goal is pushed (the beam clearing and breaking again
    within the horizon), nor one never seen; the column of a frame is where the goal's colour
    lies, at 3 and 5 columns, whatever large scenery or decoy patch is elsewhere."""
    rng = np.random.default_rng(1)
    loc = ColourLocaliser(horizon=1.5)
    assert not loc.ready
    assert loc.column(floor(rng, [(GOAL, 0, 3)]), 5) == 2
    t = 0.0
    for _ in range(6):
        t = approach(loc, rng, t)
    assert loc.ready and loc.breaks == 6
    mid = grid_span(2, 5)
    loc.observe(t, floor(rng, [(GOAL, *mid)]), False)
    loc.observe(t + 0.2, None, True)                       # an approach's break, then
    for k in range(8):                                     # the goal pushed against a
        loc.observe(t + 0.4 + 0.4 * k, floor(rng, [(OTHER, *mid)]), False)   # decoy:
        loc.observe(t + 0.6 + 0.4 * k, None, True)         # the beam clears and breaks
    assert loc.breaks == 7                                 # the pushing teaches nothing
    w = loc.weights()
    assert w[GOAL] > 1.0
    assert w[OTHER] == 0.0 and w[NEW] == 0.0
    assert np.all(w[list(SCENERY)] < 0.1)
    for bins in (3, 5):
        for col in range(bins):
            lo, hi = grid_span(col, bins)
            away = (col + bins // 2 + 1) % bins
            a_lo, a_hi = grid_span(away, bins)
            patches = [(GOAL, lo, lo), (OTHER, a_lo, a_hi), (NEW, a_lo, a_hi)]
            assert loc.column(floor(rng, patches), bins) == col


def test_bad_floor_colours_and_counts_are_refused():
    loc = ColourLocaliser()
    for bad in (np.zeros((COLUMNS, CLASSES - 1)), np.zeros(CLASSES),
                np.full((COLUMNS, CLASSES), np.nan), -np.ones((COLUMNS, CLASSES))):
        with pytest.raises(ValueError, match='floor colours'):
            loc.observe(0.0, bad, False)
    with pytest.raises(ValueError, match='columns'):
        loc.column(np.zeros((COLUMNS, CLASSES)), 0)
    for row in ((CLASSES, 1.0, 1.0), (0, -1.0, 1.0), (0, 1.0, float('nan'))):
        with pytest.raises(ValueError, match='colour localiser row'):
            ColourLocaliser().restore([row])
    with pytest.raises(ValueError, match='horizon'):
        ColourLocaliser(horizon=0.0)


def goal_in(rng, col, behind, bins=3):
    """The goal's floor words (object 0) spread across the whole image, so their
    positions say nothing of where it is, a wall's (object ``behind``) above them; its
    colour in image column ``col`` of ``bins``."""
    goal, wall = sample(rng, 0), sample(rng, behind)
    w = np.r_[goal, wall]
    u = rng.random(len(w)) * 0.999
    v = np.r_[np.full(len(goal), FLOOR), np.full(len(wall), WALL)]
    return AppearanceObservation(0.0, w.astype(np.int32), u, v, np.full(len(w), 0.05),
                                 floor(rng, [(GOAL, *grid_span(col, bins))]))


def test_with_the_colour_localiser_the_learner_turns_to_the_goal_then_goes(tree):  # noqa: F811
    """The reader-column test's world (test_goal_evidence.turn_then_go), but the goal's
    words lie all across the image: only its colour tells the column. With
    ``evidence_localiser`` colour the learner learns to turn toward the goal and then
    go."""
    rng = np.random.default_rng(RNG)
    cfg = LearnerConfig(policy='smdp', epsilon=0.3, seed=2, q_untried=0.0,
                        goal_evidence='override', evidence_bearing=3,
                        evidence_localiser='colour')
    evidence = GoalEvidence(120)
    t = teach(evidence, rng)
    agent = posmdp_agent(default_primitives(), cfg, Goal('beam'), tree, evidence=evidence)
    for _ in range(3):                             # taught first, as the reader is
        t = approach(agent.graph.localiser, rng, t)

    def away(rng):                                 # the goal out of view
        w = sample(rng, 4)
        return AppearanceObservation(0.0, w.astype(np.int32), *where(rng, w),
                                     np.full(len(w), 0.05), floor(rng))
    t = turn_then_go(agent, rng, t, goal_in, away, EPISODES)
    assert agent.graph.localiser.breaks > 0
    assert sorted(agent.graph.evident) == [0, 1, 2]
    agent.cfg = replace(cfg, epsilon=0.0)
    chosen = chosen_by_column(agent, rng, t, goal_in)
    plan = agent.replan()
    assert chosen == {0: 'rotate_left', 1: 'forward', 2: 'rotate_right'}, \
        [plan.Q[agent.graph.evident[c]].round(3).tolist() for c in range(3)]


def learned_file(path, tree):  # noqa: F811
    """A POSMDP learner with the colour localiser, on a model file at ``path``, that has
    learned the goal's colour in column 1 of 3 from four approaches; (agent, store, time
    after, rng, the vocabulary and config to open the file with)."""
    rng = np.random.default_rng(8)
    vocab = SimpleNamespace(tree=tree, training_bows=None,
                            words=rng.integers(0, 256, (120, 32), dtype=np.uint8))
    cfg = LearnerConfig(model='posmdp', policy='smdp', seed=3, epsilon=0.0, q_untried=0.0,
                        goal_evidence='override', evidence_bearing=3,
                        evidence_localiser='colour')
    agent, store = open_learner(default_primitives(), cfg, Goal('beam'), path,
                                vocabulary=vocab)
    t = teach(agent.graph.evidence, rng)
    for _ in range(4):
        agent.reset_episode()
        agent.step(t, goal_in(rng, 1, 2), False)
        agent.step(t + 1.0, goal_in(rng, 1, 2), True)
        agent.step(t + 5.0, goal_in(rng, 0, 2), False)
        t += 10.0
    return agent, store, t, rng, vocab, cfg


def test_the_colours_go_on_from_the_model_file(tmp_path, tree):  # noqa: F811
    """The localiser's counts are kept in the model file and come back with it; a file
    learned with the reader's column refuses the colour localiser and the other way round,
    and a corrupt count is refused with the file left as it was."""
    path = str(tmp_path / 'posmdp.sqlite')
    agent, store, t, rng, vocab, cfg = learned_file(path, tree)
    loc = agent.graph.localiser
    assert loc.ready
    probe = goal_in(rng, 2, 1)
    store.close()

    again, store = open_learner(default_primitives(), cfg, Goal('beam'), path,
                                vocabulary=vocab)
    assert np.allclose(again.graph.localiser.goal, loc.goal)
    assert np.allclose(again.graph.localiser.seen, loc.seen)
    assert again.graph.localiser.column(probe.colours, 3) == loc.column(probe.colours, 3) == 2
    store.close()
    with pytest.raises(ModelFileError, match='goal evidence'):
        open_learner(default_primitives(), replace(cfg, evidence_localiser='reader'),
                     Goal('beam'), path, vocabulary=vocab)
    with sqlite3.connect(path) as db:
        db.execute('UPDATE posmdp_colours SET goal = -1 WHERE colour = 0')
    with pytest.raises(ModelFileError, match='colour localiser row 0'):
        open_learner(default_primitives(), cfg, Goal('beam'), path, vocabulary=vocab)
    with sqlite3.connect(path) as db:
        assert db.execute('SELECT goal FROM posmdp_colours WHERE colour = 0').fetchone() \
            == (-1.0,)

    other = str(tmp_path / 'reader.sqlite')
    _, store = open_learner(default_primitives(), replace(cfg, evidence_localiser='reader'),
                            Goal('beam'), other, vocabulary=vocab)
    store.close()
    with pytest.raises(ModelFileError, match='goal evidence'):
        open_learner(default_primitives(), cfg, Goal('beam'), other, vocabulary=vocab)


def test_colours_in_other_classes_than_the_models_are_refused_and_counted(tmp_path,
                                                                        tree):  # noqa: F811
    """The classes the counts were learned in go into the model file beside them. Frames
    whose colours are in other classes (the perception node's floor_colour_classes or
    balance changed under an old model) are refused and counted: the counts stay as they
    were and the column is the reader's, and so after the file is reopened. A file naming
    classes no perception makes is refused whole and left as it was; one written before
    the classes were kept holds counts of the classes perception had then, rgb/none."""
    path = str(tmp_path / 'posmdp.sqlite')
    agent, store, t, rng, vocab, cfg = learned_file(path, tree)

    def reopen():
        return open_learner(default_primitives(), cfg, Goal('beam'), path, vocabulary=vocab)

    assert agent.graph.localiser.classes == 'rgb/none' and agent.graph.localiser.refused == 0
    store.close()
    with sqlite3.connect(path) as db:
        assert db.execute('SELECT * FROM posmdp_colour_classes').fetchall() == [(0, 'rgb/none')]

    again, store = reopen()
    loc = again.graph.localiser
    goal, seen = loc.goal.copy(), loc.seen.copy()
    view = goal_in(rng, 0, 1)
    reader = again.graph.evidence.column(view.words, view.u, view.v, 3)
    col = (reader + 1) % 3                          # the goal's colour in another column
    view = replace(view, colours=floor(rng, [(GOAL, *grid_span(col, 3))]))
    again.reset_episode()
    again.step(t, replace(view, colour_classes='chroma/median'), False)
    assert loc.refused == 1 and again.graph.column == reader
    assert np.array_equal(loc.goal, goal) and np.array_equal(loc.seen, seen)
    again.step(t + 0.2, view, False)                # in the model's classes: read
    assert loc.refused == 1 and again.graph.column == col and loc.seen.sum() > seen.sum()
    store.close()

    with sqlite3.connect(path) as db:
        db.execute("UPDATE posmdp_colour_classes SET classes = 'hsv/none'")
    with pytest.raises(ModelFileError, match="colour localiser classes.*'hsv'"):
        reopen()
    with sqlite3.connect(path) as db:
        assert db.execute('SELECT classes FROM posmdp_colour_classes').fetchone() == \
            ('hsv/none',)
        db.execute('DELETE FROM posmdp_colour_classes')
    older, store = reopen()
    assert older.graph.localiser.classes == 'rgb/none'
    older.step(t + 10.0, replace(view, colour_classes='chroma/median'), False)
    assert older.graph.localiser.refused == 1
    store.close()
