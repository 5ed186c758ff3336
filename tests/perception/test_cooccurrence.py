"""Category co-occurrence on tracked features (smc_ros/perception/cooccurrence.py) and the
similarity I the appearance learners take from it (learner.similarity: cooccurrence,
docs/algorithms.md section 10)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from smc_ros.models.agent import LearnerConfig
from smc_ros.models.appearance_states import category_similarity
from smc_ros.models.distributed import make_learner
from smc_ros.models.exploration import default_primitives
from smc_ros.models.planner import Goal
from smc_ros.perception import bag_of_words as bow
from smc_ros.perception.appearance import VocabularyFile, write_cooccurrence
from smc_ros.perception.cooccurrence import Cooccurrence, track
from smc_ros.perception.observation import AppearanceObservation


def frame(words, xy, size=0.05):
    xy = np.asarray(xy, float).reshape(-1, 2)
    return AppearanceObservation(0.0, np.asarray(words, np.int32), xy[:, 0], xy[:, 1],
                                 np.broadcast_to(np.float32(size), (len(words),)).copy())


def test_features_are_tracked_through_the_robots_shift_and_a_changed_word_is_kept():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0.1, 0.7, (12, 2))
    xy = xy[np.argsort(xy[:, 0])]
    while np.min(np.abs(np.diff(xy[:, 0]))) < 0.02:          # well apart, so each is unique
        xy = np.sort(rng.uniform(0.1, 0.7, (12, 2)), axis=0)
    words = np.arange(12) + 100
    a = frame(words, xy)
    # the robot turned: everything moved 0.12 to the right; feature 3 fell into another
    # word, feature 5 left the view, and a new one came in
    moved = xy + [0.12, 0.0]
    wb = words.copy()
    wb[3] = 400
    b = frame(np.r_[np.delete(wb, 5), [401]], np.r_[np.delete(moved, 5, axis=0), [[0.95, 0.1]]])
    ta, tb = track(a, b)
    pairs = set(zip(ta.tolist(), tb.tolist()))
    assert (103, 400) in pairs                              # the same feature, another word
    assert all(x == y for x, y in pairs - {(103, 400)})      # the others kept their words
    assert len(pairs) == 11 and 105 not in ta and 401 not in tb
    # without taking the shift out, 0.12 is far beyond the 0.02 radius: nothing would track
    assert len(track(a, b, search=0.01)[0]) == 0
    # a feature whose size changed threefold is not the same feature
    big = frame(b.words, np.c_[b.u, b.v], size=0.05)
    big.size[0] = 0.15
    assert len(track(a, big)[0]) == 10
    assert len(track(a, frame([], []))[0]) == 0


def test_similarity_is_the_share_of_tracked_pairs_two_words_have_in_common():
    c = Cooccurrence(6)
    c.add([1] * 6 + [2] * 4 + [4], [1] * 2 + [2] * 4 + [2] * 4 + [5])
    # word 1: 2 pairs with itself, 4 with word 2 -> n_1 = 6; word 2: 4 with 1, 4 with
    # itself -> n_2 = 8; I(1, 2) = 4 / sqrt(48); the one 4-5 pair is under min_count
    pairs, sim = c.similarity(min_count=3)
    assert pairs.tolist() == [[1, 2]]
    assert sim[0] == pytest.approx(4 / np.sqrt(6 * 8))
    assert c.similar_lists(0.5)[1] == [1, 2] and c.similar_lists(0.5)[2] == [2, 1]
    assert c.similar_lists(0.6)[1] == [1]                    # 0.577 < 0.6
    assert c.similarity(min_count=1)[0].tolist() == [[1, 2], [4, 5]]
    back = Cooccurrence.from_arrays(c.arrays())
    assert back.similarity()[1].tolist() == sim.tolist()
    with pytest.raises(ValueError, match='outside the vocabulary'):
        c.add([6], [1])
    bad = c.arrays()
    bad['cooc_pairs'] = np.array([[2, 1]])
    with pytest.raises(ValueError, match='inconsistent'):
        Cooccurrence.from_arrays(bad)


def _vocabulary(tmp_path, n_words=8):
    path = str(tmp_path / 'v.npz')
    words = np.random.default_rng(1).integers(0, 256, (n_words, 32), dtype=np.uint8)
    words[5] = 255 - words[3]              # as far apart as binary words can be
    bow.save_vocabulary(path, words)
    return path


def test_counts_live_in_the_vocabulary_file_and_a_learner_without_them_is_refused(tmp_path):
    path = _vocabulary(tmp_path)
    assert VocabularyFile.load(path).cooccurrence is None
    cfg = LearnerConfig(model='appearance', t_i=0.5, similarity='cooccurrence')
    with pytest.raises(ValueError, match='train-cooccurrence'):
        make_learner(default_primitives(), cfg, Goal('beam'),
                     vocabulary=VocabularyFile.load(path))
    c = Cooccurrence(8)
    c.add([1] * 5, [2] * 5)
    write_cooccurrence(path, c)
    v = VocabularyFile.load(path)
    assert v.cooccurrence.similar_lists(0.5)[1] == [1, 2]
    assert v.words.shape == (8, 32)                          # the words are untouched
    with pytest.raises(ValueError, match='for 9 words'):
        write_cooccurrence(path, Cooccurrence(9))
    assert category_similarity(1.0, 'cooccurrence') is None  # T_I = 1: the same word only
    # a file whose counts do not fit its words, or are broken, is refused by name
    data = bow.load_vocabulary(path)
    for key, value in (('cooc_totals', np.zeros(9, np.int64)),
                       ('cooc_counts', np.array([-4]))):
        broken = str(tmp_path / f'broken_{key}.npz')
        bow.save_vocabulary(broken, **{**data, key: value})
        with pytest.raises(ValueError, match='broken_'):
            VocabularyFile.load(broken)


def test_a_study_asking_for_cooccurrence_of_a_vocabulary_without_it_is_refused_up_front(
        tmp_path):
    from smc_ros.studies.protocol import StudyConfig
    from smc_ros.studies.runner import run_study
    path = _vocabulary(tmp_path)
    with pytest.raises(ValueError, match='no co-occurrence counts'):
        run_study('ch6-appearance', 1, str(tmp_path / 'out'), StudyConfig(runs=1),
                  learner={'similarity': 'cooccurrence', 't_i': 0.1}, vocabulary=path)
    assert not os.path.exists(tmp_path / 'out' / 'jobs')


@pytest.mark.parametrize('model', ['appearance', 'categories'])
def test_words_one_feature_flips_between_are_one_category_for_the_learners(tmp_path, model):
    path = _vocabulary(tmp_path)
    c = Cooccurrence(8)
    c.add([3] * 6 + [4] * 6, [5] * 6 + [4] * 6)              # 3 and 5: one feature; 4 steady
    write_cooccurrence(path, c)
    vocabulary = VocabularyFile.load(path)

    def learner(similarity):
        cfg = LearnerConfig(model=model, t_i=0.5, t_matches=1, similarity=similarity,
                            epsilon=0.0)
        return make_learner(default_primitives(), cfg, Goal('beam'), vocabulary=vocabulary)
    if model == 'appearance':
        for similarity, same in (('cooccurrence', True), ('centroid', False)):
            g = learner(similarity).graph
            s, _ = g.state_for(frame([3], [[0.4, 0.6]]), 0)
            assert (g.state_for(frame([5], [[0.4, 0.6]]), 0)[0] == s) is same
    else:
        agent = learner('cooccurrence')
        assert agent.groups[5] == 3 and agent.groups[4] == 4
        assert set(agent._seen(frame([5, 4], [[0.4, 0.6], [0.8, 0.2]]))) == {'word3', 'word4'}


def test_on_real_views_the_tracker_finds_a_known_shift_and_the_shift_alone_flips_words(
        tmp_path):
    """The check docs/studies.md reports over 40 views: two crops of one rendered image,
    4 pixels apart (no new viewpoint, nothing rendered anew), perceived apart."""
    from smc_ros.perception.appearance import AppearancePerception
    from smc_ros.perception.cooccurrence import _common_shift, _positions
    from smc_ros.studies.vocabulary import train_from_arena
    from smc_sim import PioneerWorld, WorldConfig
    path = str(tmp_path / 'vocabulary.npz')
    train_from_arena(path, n_images=10, n_words=100)
    perception = AppearancePerception(path)
    world = PioneerWorld(WorldConfig(arena='natural'))
    shifts, tracked, changed = [], 0, 0
    try:
        for k in range(5):
            image = world.reset(seed=30_000_500 + k)[0]['image']
            a = perception.observe(np.ascontiguousarray(image[:, 4:160]))
            b = perception.observe(np.ascontiguousarray(image[:, 0:156]))
            shifts.append(_common_shift(_positions(a), _positions(b), 0.15, 0.02)[0] * 156)
            ta, tb = track(a, b)
            tracked += len(ta)
            changed += int((ta != tb).sum())
    finally:
        world.close()
    assert np.median(shifts) == pytest.approx(4.0, abs=0.5)   # pixels, as cropped
    assert tracked >= 20 and 0 < changed < tracked / 2


def test_the_common_shift_is_one_of_two_neighbouring_clusters_never_between_them():
    """Features that stay put (regions cut by the image edge) beside as many that moved
    0.025, one cell and a bit: both clusters fall in the winning three-cell neighbourhood,
    and the median of its votes was halfway (0.0125), a shift nothing made."""
    from smc_ros.perception.cooccurrence import _common_shift
    grid = np.array([(x, y) for x in (0.1, 0.3, 0.5, 0.7) for y in (0.1, 0.3, 0.5, 0.7)])
    moved, still = grid[::2], grid[1::2]            # 8 and 8, 0.2 apart: no cross votes
    pa = np.vstack([moved, still])
    pb = np.vstack([moved + [0.025, 0.0], still])
    assert _common_shift(pa, pb, 0.15, 0.02)[0] in (pytest.approx(0.0), pytest.approx(0.025))
    pb = np.vstack([moved + [0.025, 0.0], still[:-2] + [0.0, 0.0], still[-2:] + [0.025, 0]])
    assert _common_shift(pa, pb, 0.15, 0.02) == pytest.approx([0.025, 0.0])   # 10 to 6


@pytest.mark.timeout(300)
def test_train_cooccurrence_counts_the_arenas_drives_into_the_vocabulary_file(tmp_path):
    from smc_ros.studies.vocabulary import train_from_arena
    path = str(tmp_path / 'vocabulary.npz')
    train_from_arena(path, n_images=4, n_words=64)
    before = bow.load_vocabulary(path)
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    out = subprocess.run([sys.executable, '-m', 'smc_ros.cli', 'train-cooccurrence',
                          '--vocabulary', path, '--drives', '3', '--frames', '4'],
                         capture_output=True, text=True, env=env, timeout=240)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary['drives'] == 3 and summary['frame_pairs'] == 9
    assert summary['tracked_features'] > 0 and 0.0 <= summary['changed_word'] <= 1.0
    assert set(summary['changed_word_by_primitive']) == {'rotate_left', 'rotate_right',
                                                         'forward'}
    after = bow.load_vocabulary(path)
    assert np.array_equal(after['words'], before['words'])
    assert VocabularyFile.load(path).cooccurrence.frames == 9
    bad = subprocess.run([sys.executable, '-m', 'smc_ros.cli', 'train-cooccurrence',
                          '--vocabulary', str(tmp_path / 'none.npz')],
                         capture_output=True, text=True, env=env, timeout=60)
    assert bad.returncode == 2 and 'no vocabulary file' in bad.stderr
