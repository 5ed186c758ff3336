"""Do the learner's states say the marker is in front, from what earlier runs saw in them?
The tally behind ``marker_state_auc`` in runs.csv, and the check the ch7 summary proposes
(docs/studies.md, "Ch.7: what the states know of the marker from one run to the next")."""

import itertools
import math

import numpy as np
import pytest

from smc_ros.studies.protocol import MarkerStateTally, RunRecord, StudyConfig, auc
from smc_ros.studies.summary import PROPOSED_STATE_AUC, summarise


def pairwise_auc(score, positive):
    """The reference: the share of (positive, other) pairs the positive scores above, a
    tie counting half."""
    pos = [s for s, p in zip(score, positive) if p]
    neg = [s for s, p in zip(score, positive) if not p]
    wins = sum((a > b) + 0.5 * (a == b) for a, b in itertools.product(pos, neg))
    return wins / (len(pos) * len(neg))


def test_the_auc_is_the_share_of_pairs_the_marker_frames_score_above_with_ties_halved():
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(2, 40))
        score = rng.integers(0, 5, n) / 4.0                      # many ties
        positive = rng.random(n) < 0.3
        if positive.all() or not positive.any():
            assert math.isnan(auc(score, positive))
        else:
            assert auc(score, positive) == pytest.approx(pairwise_auc(score, positive))
    assert auc([0.1, 0.9], [False, True]) == 1.0 and auc([0.9, 0.1], [False, True]) == 0.0


def _run(tally, frames):
    for s, m in frames:
        tally.frame(s, m)
    return tally.end_run()


def test_a_state_that_held_the_marker_before_says_so_in_the_next_run():
    tally = MarkerStateTally()
    run = [(0, True)] * 4 + [(1, False)] * 6
    assert math.isnan(_run(tally, run))              # nothing earlier to tell from
    assert _run(tally, run) == 1.0
    # a state that held both says less: state 0 now holds wall frames too
    assert _run(tally, [(0, True)] * 2 + [(0, False)] * 6 + [(1, False)] * 2) == 0.625


def test_states_made_anew_every_run_carry_nothing_from_run_to_run():
    tally = MarkerStateTally()
    # within each run the states split the marker's frames from the rest perfectly, but
    # no state comes back: every frame of a run scores the earlier runs' base rate
    aucs = [_run(tally, [(2 * k, True)] * 3 + [(2 * k + 1, False)] * 7) for k in range(5)]
    assert math.isnan(aucs[0]) and aucs[1:] == [0.5] * 4


def test_a_state_that_swaps_its_object_between_runs_scores_below_chance():
    tally = MarkerStateTally()
    _run(tally, [(0, True)] * 5 + [(1, False)] * 5)
    assert _run(tally, [(0, False)] * 5 + [(1, True)] * 5) == 0.0


def test_a_run_of_one_kind_of_frame_is_not_scored_but_teaches_the_next():
    tally = MarkerStateTally()
    _run(tally, [(0, True)] * 3 + [(1, False)] * 3)
    assert math.isnan(_run(tally, [(0, False)] * 4))           # no marker frame in it
    assert math.isnan(tally.end_run())                          # no frame at all
    # state 0 has held 3 marker frames of 7 now, state 1 none of 3
    assert _run(tally, [(0, True), (1, False)]) == 1.0


def _rows(policy, auc_of):
    nan = float('nan')
    return [RunRecord(seed, policy, r, 60.0, 0, 0, 1.0, 5, 5,
                      marker_state_auc=auc_of(seed, r) if r > 1 else nan)
            for seed in (0, 1) for r in range(1, 21)]


def test_the_ch7_summary_reads_the_late_runs_aucs_seed_by_seed_against_the_proposed_check():
    nan = float('nan')
    # seed 0's late states tell the marker at 0.9, seed 1's at 0.7 (one late run unscored);
    # random's states are the same estimator's and carry nothing
    rows = _rows('smdp', lambda s, r: (0.9 if s == 0 else 0.7) if r > 15 else 0.5) + \
        _rows('random', lambda s, r: 0.5)
    assert (rows[39].policy, rows[39].seed, rows[39].run) == ('smdp', 1, 20)
    rows[39] = RunRecord(1, 'smdp', 20, 60.0, 0, 0, 1.0, 5, 5, marker_state_auc=nan)
    out = summarise('ch7-posmdp', rows, StudyConfig())
    a = out['policies']['smdp']['marker_state_auc_last5']
    assert a['mean'] == pytest.approx(0.8) and a['seeds'] == 2 and a['runs'] == 9
    assert a['ci95'] == [pytest.approx(0.7), pytest.approx(0.9)]
    check = out['criteria']['proposed_state_check']
    assert check['marker_state_auc_last5'] == a
    assert check[f'at_least_{PROPOSED_STATE_AUC:g}'] is True
    chance = summarise('ch7-posmdp', _rows('smdp', lambda s, r: 0.55) +
                       _rows('random', lambda s, r: 0.5), StudyConfig())
    assert chance['criteria']['proposed_state_check'][
        f'at_least_{PROPOSED_STATE_AUC:g}'] is False
    alone = summarise('ch7-posmdp', _rows('smdp', lambda s, r: 0.55), StudyConfig())
    assert alone['criteria']['proposed_state_check']['marker_state_auc_last5']['mean'] == 0.55
