"""Ch.7 offline and in the loop: a bag with ground truth recorded from the simulated robot,
the estimators scored on it by the command a user runs, and the ch7 study."""

import csv
import json
import os

import pytest

from smc_ros.cli import main
from smc_ros.studies.posmdp_eval import scores


@pytest.fixture(scope='module')
def vocabulary(tmp_path_factory):
    from smc_ros.studies.vocabulary import train_from_arena
    path = str(tmp_path_factory.mktemp('vocab') / 'vocabulary.npz')
    train_from_arena(path, n_images=6, n_words=96)
    return path


def test_a_recorded_bag_carries_a_label_per_frame_and_the_robots_topics(tmp_path,
                                                                        vocabulary):
    from smc_msg_bridge.bag import read
    from smc_ros.studies.posmdp_eval import LABEL_TOPIC, read_frames
    bag = str(tmp_path / 'bag')
    assert main(['posmdp', 'record', '--out', bag, '--vocabulary', vocabulary,
                 '--seed', '3', '--duration', '6']) == 0
    topics = {}
    for topic, msgtype, _, _ in read(bag):
        topics[topic] = msgtype
    assert topics[LABEL_TOPIC] == 'std_msgs/msg/Header'
    assert {'/camera/image_raw', '/ir_bump', '/odom', '/cmd_vel', '/clock'} <= set(topics)
    frames = read_frames(bag, vocabulary)
    assert len(frames) == 60 and len(frames.labels) == 60
    assert all(lab.startswith(('wall_', 'marker', 'crate', 'drum', 'panel'))
               for lab in frames.labels)
    assert (frames.action[1:] >= 0).all()          # a command came before every frame
    # a bag is never overwritten
    assert main(['posmdp', 'record', '--out', bag, '--vocabulary', vocabulary,
                 '--duration', '1']) == 1


def test_a_sequence_bag_turns_the_robot_full_circle_each_way_and_back(tmp_path, vocabulary):
    import math

    from nav_msgs.msg import Odometry
    import numpy as np
    from rclpy.serialization import deserialize_message

    from smc_msg_bridge.bag import read
    from smc_ros.models.exploration import default_primitives
    from smc_ros.studies.posmdp_eval import action_sequence, read_frames
    prims = default_primitives()
    cycle = action_sequence(prims)
    names = [prims[i].name for i, _ in cycle]
    assert names == ['rotate_left', 'forward', 'rotate_right', 'backward']
    period = sum(d for _, d in cycle)
    bag = str(tmp_path / 'seq')
    assert main(['posmdp', 'record', '--out', bag, '--vocabulary', vocabulary, '--seed', '4',
                 '--duration', f'{period + 1.0:.1f}', '--policy', 'sequence']) == 0
    frames = read_frames(bag, vocabulary)
    held = [prims[a].name for a in frames.action[1:]]
    # the commands follow the cycle, in its order, each for as long as it says
    runs = [held[0]]
    for name in held[1:]:
        if name != runs[-1]:
            runs.append(name)
    assert runs == names + ['rotate_left']
    assert abs(held.count('forward') / 10.0 - 2.0) <= 0.2
    yaw, xy = [], []
    for topic, _, _, data in read(bag, ['/odom']):
        m = deserialize_message(data, Odometry)
        q = m.pose.pose.orientation
        yaw.append(2 * math.atan2(q.z, q.w))
        xy.append((m.pose.pose.position.x, m.pose.pose.position.y))
    turned = np.unwrap(yaw)
    # a full turn one way, then the other, and back where it began (within the slip)
    assert turned.max() - turned[0] > 1.8 * math.pi
    assert abs(turned[int(period * 10) - 2] - turned[0]) < 0.5
    assert math.dist(xy[0], xy[int(period * 10) - 2]) < 0.1
    with pytest.raises(SystemExit):
        main(['posmdp', 'record', '--out', str(tmp_path / 'x'), '--vocabulary', vocabulary,
              '--policy', 'loop'])


def test_the_evaluation_reports_every_condition_side_by_side(tmp_path, vocabulary, capsys):
    bags = []
    for seed in (1, 2):
        bag = str(tmp_path / f'bag{seed}')
        assert main(['posmdp', 'record', '--out', bag, '--vocabulary', vocabulary,
                     '--seed', str(seed), '--duration', '8']) == 0
        bags.append(bag)
    out = tmp_path / 'eval'
    capsys.readouterr()
    assert main(['posmdp', 'evaluate', *bags, '--vocabulary', vocabulary, '--out', str(out),
                 '--workers', '2']) == 0
    with open(out / 'conditions.csv') as f:
        rows = list(csv.DictReader(f))
    names = {r['condition'] for r in rows}
    assert {'standard-mean_field-p0.1', 'recursive-mean_field-p0.1',
            'standard+loc-sampled-p0.1', 'recursive+loc-mean_field-p0.1',
            'recursive-mean_field-p0.9', 'recursive+loc-mean_field-p0.9',
            'recursive-mapT-mean_field-p0.1', 'duration-mean_field-p0.1',
            'recursive-learnE-mean_field-p0.1', 'recursive+loc-learnE-mean_field-p0.1',
            'duration+loc-mean_field-p0.1'} <= names
    assert len(rows) == 2 * len(names)
    for r in rows:
        assert 0.0 < float(r['precision']) <= 1.0 and 0.0 < float(r['recall']) <= 1.0
        assert int(r['frames']) == 80 and int(r['states']) >= 1
        assert 0.0 < float(r['frame_precision']) <= 1.0
    summary = json.loads((out / 'summary.json').read_text())
    crit = summary['criteria']['recursive_ge_standard_mean_field']
    # the difference bag by bag, with its interval, beside the means
    paired = crit['paired']['precision']
    assert paired['bags'] == 2 and paired['ci95'][0] <= paired['mean'] <= paired['ci95'][1]
    assert summary['default_condition'] == 'recursive+loc-mean_field-p0.1'
    assert 'recursive_precision_at_equal_recall_loc' in summary['criteria']
    assert summary['criteria']['duration_minus_recursive_loc']['recall']['bags'] == 2
    assert summary['criteria']['learn_evidence_minus_map']['states']['bags'] == 2
    assert 'states_within_twice_the_labels' in summary['criteria']
    assert (out / 'precision_recall.png').stat().st_size > 10_000
    assert (out / 'p_new.png').stat().st_size > 10_000
    assert summary['vocabulary']['keypoint'] == 'centroid'     # what the frames were made with
    # the state of every frame under standard Bayes and the default, which score as the
    # table says, and a figure of the states per bag
    with open(out / 'assignments.csv') as f:
        frames = list(csv.DictReader(f))
    kept = ('standard+loc-mean_field-p0.1', 'recursive+loc-mean_field-p0.1')
    assert len(frames) == 160 and set(kept) <= set(frames[0])
    for bag in {r['bag'] for r in frames}:
        mine = [r for r in frames if r['bag'] == bag]
        assert [int(r['frame']) for r in mine] == list(range(80))
        for cond in kept:
            row = next(r for r in rows if r['bag'] == bag and r['condition'] == cond)
            got = scores([int(r[cond]) for r in mine], [r['label'] for r in mine])
            assert got['precision'] == pytest.approx(float(row['precision']), abs=1e-6)
            assert got['states'] == int(row['states'])
    for seed in (1, 2):
        assert (out / f'states_bag{seed}.png').stat().st_size > 10_000
    # how the states hold each label, bag by bag, as the frames' states say
    for cond in kept:
        for bag in {r['bag'] for r in frames}:
            mine = [r for r in frames if r['bag'] == bag]
            assert summary['per_label'][cond][bag] == scores(
                [int(r[cond]) for r in mine], [r['label'] for r in mine])['per_label']
        pooled = summary['objects'][cond]
        assert pooled and all(0.0 <= f['in_own_state'] <= 1.0 and f['frames'] >= 5
                              for f in pooled.values())
    assert (out / 'objects.png').stat().st_size > 10_000
    assert json.loads(capsys.readouterr().out)['objects'] == summary['objects']
    _compare_pairs_bags(tmp_path, out, rows, capsys)


def _compare_pairs_bags(tmp_path, out, rows, capsys):
    """`posmdp compare` on the evaluation and a copy whose first bag scored 0.1 higher in
    precision and one state more under one condition: the differences are those, per bag."""
    other = tmp_path / 'eval-other'
    other.mkdir()
    cond, first = 'recursive+loc-mean_field-p0.1', rows[0]['bag']
    changed = []
    for r in rows:
        r = dict(r)
        if r['bag'] == first and r['condition'] == cond:
            r['precision'] = str(float(r['precision']) - 0.1)
            r['states'] = str(int(r['states']) + 1)
        changed.append(r)
    with open(other / 'conditions.csv', 'w', newline='') as f:
        w = csv.DictWriter(f, list(rows[0]))
        w.writeheader()
        w.writerows(changed)
    result = tmp_path / 'compare.json'
    assert main(['posmdp', 'compare', '--base', str(other), '--new', str(out),
                 '--out', str(result)]) == 0
    cmp_ = json.loads(result.read_text())
    assert cmp_['bags'] == 2 and cmp_['only_base'] == cmp_['only_new'] == []
    assert cmp_['new']['vocabulary'][0]['keypoint'] == 'centroid'
    diff = cmp_['new_minus_base'][cond]
    assert diff['precision']['mean'] == pytest.approx(0.05, abs=1e-5)   # +0.1 on one of two
    assert diff['precision']['bags_at_least'] == 2 and diff['states']['mean'] == -0.5
    assert cmp_['new_minus_base']['standard-mean_field-p0.1']['recall']['mean'] == 0.0
    capsys.readouterr()
    assert main(['posmdp', 'compare', '--base', str(tmp_path), '--new', str(out)]) == 1
    assert 'no evaluation here' in capsys.readouterr().err


def test_an_object_recalled_whole_by_the_state_of_the_wall_behind_it_has_no_state_of_its_own():
    """The per-label figures tell what recall hides: three of the marker's four frames in
    one state (recall 0.75) that is mostly the wall, the fourth in the drum's: none in a
    state of its own."""
    states = [0] * 8 + [1] * 2 + [2] * 3
    labels = ['wall'] * 5 + ['marker'] * 3 + ['drum'] * 2 + ['marker'] * 1 + ['drum'] * 2
    got = scores(states, labels)['per_label']
    assert got['marker'] == {'frames': 4, 'recall': 0.75, 'in_own_state': 0.0,
                             'share_of_states': round(4 / 11, 4)}
    assert got['wall'] == {'frames': 5, 'recall': 1.0, 'in_own_state': 1.0,
                           'share_of_states': round(5 / 8, 4)}
    assert got['drum']['in_own_state'] == 1.0 and got['drum']['share_of_states'] == 0.8
    # over bags, each bag weighing the same; a bag with fewer than 5 frames of a label is
    # left out
    from smc_ros.studies.posmdp_eval import label_figures
    pooled = label_figures({
        'b1': {'marker': {'frames': 10, 'in_own_state': 0.2, 'share_of_states': 0.1}},
        'b2': {'marker': {'frames': 30, 'in_own_state': 0.6, 'share_of_states': 0.5},
               'drum': {'frames': 4, 'in_own_state': 1.0, 'share_of_states': 1.0}}})
    assert pooled == {'marker': {'bags': 2, 'frames': 40, 'in_own_state': 0.4,
                                 'share_of_states': 0.3}}


def test_precision_is_compared_at_equal_recall_along_each_priors_sweep():
    """Recursive Bayes's precision read off its own p_new sweep at each recall standard
    Bayes reached: between its two nearest settings, and not at all outside its range."""
    from smc_ros.studies.posmdp_eval import precision_at_equal_recall
    means = {'standard-mean_field-p0.1': {'recall': 0.55, 'precision': 0.70, 'states': 30},
             'standard-mean_field-p0.9': {'recall': 0.40, 'precision': 0.95, 'states': 400},
             'recursive-mean_field-p0.1': {'recall': 0.60, 'precision': 0.70, 'states': 25},
             'recursive-mean_field-p0.5': {'recall': 0.50, 'precision': 0.80, 'states': 40},
             'recursive+loc-mean_field-p0.5': {'recall': 0.55, 'precision': 0.1,
                                               'states': 9}}
    points = {p['standard_p_new']: p for p in precision_at_equal_recall(means, False)}
    assert points[0.1]['recursive_precision'] == pytest.approx(0.75)
    assert points[0.1]['gain'] == pytest.approx(0.05)
    assert points[0.9]['recursive_precision'] is None and points[0.9]['gain'] is None


def _sweep_rows(bag, standard, recursive, loc=''):
    """conditions rows of one bag: {p_new: (recall, precision)} for each prior's sweep."""
    rows = []
    for belief, sweep in (('standard', standard), ('recursive', recursive)):
        for p_new, (recall, precision) in sweep.items():
            rows.append({'bag': bag, 'condition': f'{belief}{loc}-mean_field-p{p_new}',
                         'frames': 100.0, 'states': 10.0, 'labels': 5.0,
                         'precision': precision, 'recall': recall,
                         'frame_precision': precision, 'pairwise_precision': precision,
                         'pairwise_recall': recall})
    return rows


def test_precision_at_equal_recall_is_paired_bag_by_bag_with_an_interval():
    """Each bag's recursive sweep read at that bag's standard recalls: the bag's gain is the
    mean over the points its sweep spans, the interval is over bags, and a point outside
    the sweep is counted as not spanned, not scored."""
    from smc_ros.studies.posmdp_eval import equal_recall_by_bag
    standard = {0.1: (0.55, 0.70), 0.9: (0.30, 0.95)}
    # b1: +0.05 at recall 0.55 (0.75 between 0.60/0.70 and 0.50/0.80); 0.30 not spanned
    rows = _sweep_rows('b1', standard, {0.1: (0.60, 0.70), 0.5: (0.50, 0.80)})
    # b2: +0.10 and +0.02 -> +0.06
    rows += _sweep_rows('b2', standard, {0.1: (0.60, 0.75), 0.5: (0.55, 0.80),
                                         0.999: (0.30, 0.97)})
    got = equal_recall_by_bag(rows, False)
    assert got['mean'] == pytest.approx(0.055, abs=1e-4)
    assert got['bags'] == 2 and got['bags_gaining'] == 2
    assert got['points_spanned'] == [3, 4]
    assert got['by_standard_p_new']['0.9'] == {'mean': 0.02, 'ci95': [0.02, 0.02], 'bags': 1,
                                              'bags_gaining': 1}
    assert got['met'] is True
    # a third bag losing at both points takes the interval below zero
    rows += _sweep_rows('b3', standard, {0.1: (0.60, 0.40), 0.999: (0.20, 0.60)})
    got = equal_recall_by_bag(rows, False)
    assert got['bags'] == 3 and got['bags_gaining'] == 2
    assert got['ci95'][0] < 0 and got['met'] is False
    # the location term's sweeps are their own: none here
    assert equal_recall_by_bag(rows, True) == {}


def test_evaluations_of_different_bags_pool_into_one(tmp_path, capsys):
    """`posmdp pool`: two evaluations of different bags scored as one; a bag in both, or
    two vocabularies, is refused with the reason."""
    from smc_ros.studies.posmdp_eval import read_conditions, write_results
    standard = {0.1: (0.55, 0.70), 0.9: (0.30, 0.95)}
    a, b = tmp_path / 'a', tmp_path / 'b'
    for d, bags, gain in ((a, ('b1', 'b2'), 0.05), (b, ('b3',), -0.02)):
        d.mkdir()
        rows = [r for bag in bags for r in _sweep_rows(
            bag, standard, {0.1: (0.60, 0.70 + gain), 0.5: (0.50, 0.70 + gain)})]
        default = dict(rows[0], condition='recursive+loc-mean_field-p0.1',
                       per_label_recall={'drum': 0.5 + gain},
                       per_label={'drum': {'frames': 10, 'recall': 0.5 + gain,
                                           'in_own_state': 0.5 + gain,
                                           'share_of_states': 0.5}})
        write_results(rows + [default], str(d), vocabulary={'words': '96x32:abc'})
    out = tmp_path / 'pooled'
    assert main(['posmdp', 'pool', str(a), str(b), '--out', str(out)]) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert [s['bags'] for s in summary['pooled_from']] == [2, 1]
    assert summary['conditions']['recursive-mean_field-p0.1']['bags'] == 3
    got = summary['criteria']['recursive_precision_at_equal_recall_by_bag']
    assert got['bags'] == 3 and got['bags_gaining'] == 2
    assert got['mean'] == pytest.approx((0.05 + 0.05 - 0.02) / 3, abs=1e-4)
    assert len(read_conditions(str(out))) == 14
    # the recall per label each evaluation kept for the default condition comes along
    assert summary['per_label_recall'] == {'b1': {'drum': 0.55}, 'b3': {'drum': 0.48}}
    # and how its states held each label, pooled over the bags of both
    assert summary['objects']['recursive+loc-mean_field-p0.1'] == {
        'drum': {'bags': 2, 'frames': 20, 'in_own_state': 0.515, 'share_of_states': 0.5}}
    assert (out / 'pr_curve.png').stat().st_size > 10_000
    capsys.readouterr()
    assert main(['posmdp', 'pool', str(a), str(a), '--out', str(tmp_path / 'x')]) == 1
    assert 'b1' in capsys.readouterr().err
    kept = (a / 'conditions.csv').read_text()
    assert main(['posmdp', 'pool', str(a), str(b), '--out', str(a)]) == 1
    assert 'output folder' in capsys.readouterr().err
    assert (a / 'conditions.csv').read_text() == kept      # an evaluation is not overwritten
    summary_b = json.loads((b / 'summary.json').read_text())
    summary_b['vocabulary'] = {'words': '500x32:def'}
    (b / 'summary.json').write_text(json.dumps(summary_b))
    assert main(['posmdp', 'pool', str(a), str(b), '--out', str(tmp_path / 'y')]) == 1
    assert 'different vocabularies' in capsys.readouterr().err


def test_an_evaluation_can_score_only_the_conditions_it_is_asked_for(tmp_path, vocabulary,
                                                                     capsys):
    bag = str(tmp_path / 'bag')
    assert main(['posmdp', 'record', '--out', bag, '--vocabulary', vocabulary, '--seed', '3',
                 '--duration', '5']) == 0
    out = tmp_path / 'eval'
    capsys.readouterr()
    assert main(['posmdp', 'evaluate', bag, '--vocabulary', vocabulary, '--out', str(out),
                 '--workers', '1', '--conditions',
                 'standard+loc-mean_field-*, recursive+loc-mean_field-*']) == 0
    with open(out / 'conditions.csv') as f:
        names = [r['condition'] for r in csv.DictReader(f)]
    # the sweep with the location term, both priors, and nothing else (no duration, no tags)
    assert sorted(names) == sorted(
        [f'standard+loc-mean_field-p{p:g}' for p in (0.05, 0.1, 0.5, 0.9)]
        + [f'recursive+loc-mean_field-p{p:g}' for p in (0.05, 0.1, 0.5, 0.9, 0.99, 0.999)])
    criteria = json.loads((out / 'summary.json').read_text())['criteria']
    assert 'recursive_precision_at_equal_recall_loc' in criteria
    assert 'recursive_ge_standard_loc_mean_field' in criteria
    assert 'duration_minus_recursive_loc' not in criteria
    # a pattern that matches nothing is refused before any bag is perceived
    capsys.readouterr()
    assert main(['posmdp', 'evaluate', bag, '--vocabulary', vocabulary, '--out',
                 str(tmp_path / 'typo'), '--conditions', 'recursive+lco-*']) == 1
    err = capsys.readouterr().err
    assert "'recursive+lco-*' matches no condition" in err and 'standard-mean_field-p0.1' in err
    assert not (tmp_path / 'typo').exists()


def test_a_bag_without_labels_is_refused_with_the_reason(tmp_path, vocabulary):
    from smc_msg_bridge.bag import BagError
    from smc_ros.studies.posmdp_eval import read_frames
    with pytest.raises(BagError):
        read_frames(str(tmp_path / 'nothing-here'), vocabulary)
    assert main(['posmdp', 'evaluate', str(tmp_path / 'nothing-here'), '--vocabulary',
                 vocabulary, '--out', str(tmp_path / 'o')]) == 1


def test_the_ch7_study_acts_on_the_posmdp_in_the_natural_arena(tmp_path, vocabulary, capsys):
    from smc_ros.studies.protocol import StudyConfig
    from smc_ros.studies.runner import run_study
    out = tmp_path / 'ch7'
    summary = run_study('ch7-posmdp', 1, str(out),
                        StudyConfig(runs=2, time_limit=6.0, arena='natural'), workers=2,
                        vocabulary=vocabulary, policies=('smdp', 'random', 'held_random'),
                        appearance={'floor_colour_balance': 'none'})
    # what was set, and the floor-colour setting left at its default (chroma since
    # 2026-12-25), so the summary says what the learners saw
    assert summary['appearance'] == {'floor_colour_balance': 'none',
                                     'floor_colour_classes': 'chroma'}
    with open(out / 'runs.csv') as f:
        rows = list(csv.DictReader(f))
    assert {r['policy'] for r in rows} == {'smdp', 'random', 'held_random'}
    assert len(rows) == 6 and all(int(r['states']) >= 1 for r in rows)
    assert 'late_mean_below_random' in summary['criteria']
    # the baseline the states cannot pace is paired with the learner, not with random
    assert set(summary['last5_minus_held_random']) == {'smdp'}
    assert os.path.exists(out / 'learning_curves.png')
    # a perception setting the study cannot take is refused before anything runs
    for bad, match in (('appearance.floor_colour_balance=grey', 'must be one of'),
                       ('appearance.colour=1', 'unknown appearance parameter')):
        with pytest.raises(SystemExit) as refused:
            main(['experiment', 'ch7-posmdp', '--vocabulary', vocabulary, '--set', bad,
                  '--out', str(tmp_path / 'bad')])
        assert refused.value.code == 2 and not (tmp_path / 'bad').exists()
        assert match in capsys.readouterr().err
