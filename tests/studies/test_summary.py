"""The study summary's learning curve by blocks of runs (`summary.json → policies.P.by_block`)
and its later runs by where the marker started (`by_start_bearing_later_half`)."""

import pytest

from smc_ros.studies.protocol import RunRecord, StudyConfig
from smc_ros.studies.summary import summarise


def _row(seed, policy, run, reached, in_view=10.0):
    return RunRecord(seed, policy, run, 5.0 if reached else 60.0, reached, 0, in_view, 3, 4)


def test_blocks_count_the_goals_of_every_seed_five_runs_at_a_time():
    # 12 runs of 2 seeds: blocks 1-5, 6-10 and a short 11-12; seed 0 reaches the goal in
    # runs 2, 7 and 12, seed 1 in runs 8 and 9; random never
    goals = {0: {2, 7, 12}, 1: {8, 9}}
    rows = [_row(s, 'smdp', r, int(r in goals[s]), in_view=float(r))
            for s in (0, 1) for r in range(1, 13)]
    rows += [_row(s, 'random', r, 0) for s in (0, 1) for r in range(1, 13)]
    out = summarise('ch6-appearance', rows, StudyConfig(runs=12))['policies']
    blocks = out['smdp']['by_block']
    assert [b['runs'] for b in blocks] == [[1, 5], [6, 10], [11, 12]]
    assert [b['reached'] for b in blocks] == [1, 3, 1]
    assert [b['of'] for b in blocks] == [10, 10, 4]
    # block 2: 3 goals at 5 s and 7 limits of 60 s over 10 rows
    assert blocks[1]['mean_time_s'] == pytest.approx((3 * 5.0 + 7 * 60.0) / 10)
    assert blocks[0]['mean_in_view_s'] == pytest.approx(3.0)     # runs 1-5, either seed
    assert [b['reached'] for b in out['random']['by_block']] == [0, 0, 0]


def test_each_block_has_the_seed_interval_of_its_reach():
    # 4 seeds, 5 runs: seeds 0-1 reach the goal in every run, seeds 2-3 in none, so the
    # pooled fraction is 0.5 and resampling seeds spans [0.25, 0.75] at least; one seed
    # alone has its own fraction at both ends
    rows = [_row(s, 'smdp', r, int(s < 2)) for s in range(4) for r in range(1, 6)]
    block, = summarise('ch6-appearance', rows, StudyConfig(runs=5))['policies']['smdp'][
        'by_block']
    lo, hi = block['reached_ci95_over_seeds']
    assert block['reached'] / block['of'] == 0.5
    assert lo <= 0.25 and hi >= 0.75 and 0.0 <= lo < 0.5 < hi <= 1.0
    one = summarise('ch6-appearance', [r for r in rows if r.seed == 0],
                    StudyConfig(runs=5))['policies']['smdp']['by_block'][0]
    assert one['reached_ci95_over_seeds'] == [1.0, 1.0]
    # the rows in another order (a Dask cluster finishes the jobs as it likes): the same
    again = summarise('ch6-appearance', rows[::-1], StudyConfig(runs=5))['policies']['smdp']
    assert again['by_block'][0]['reached_ci95_over_seeds'] == [lo, hi]


def test_the_later_half_by_how_far_off_axis_the_marker_started():
    # 10 runs of one seed: the later half (runs 6-10) started 2, -7, 12, 180 degrees off
    # and once out of view; it reached the goal from the first two only (run 9 began
    # with the marker directly behind the camera, +-180 degrees: the last bin holds it)
    starts = {6: 2.0, 7: -7.0, 8: 12.0, 9: -180.0, 10: float('nan')}
    rows = [RunRecord(0, 'smdp', r, 5.0 if r in (6, 7) else 60.0, int(r in (6, 7)), 0, 1.0,
                      3, 4, start_bearing_deg=starts.get(r, 0.0)) for r in range(1, 11)]
    p = summarise('ch6-appearance', rows, StudyConfig(runs=10))['policies']['smdp']
    assert p['by_start_bearing_later_half'] == [
        {'abs_bearing_deg': [0.0, 5.0], 'reached': 1, 'of': 1},
        {'abs_bearing_deg': [5.0, 10.0], 'reached': 1, 'of': 1},
        {'abs_bearing_deg': [10.0, 15.0], 'reached': 0, 'of': 1},
        {'abs_bearing_deg': [20.0, 180.0], 'reached': 0, 'of': 1}]
    # a study whose runs have no start bearing (random starts out of view) has no table
    blind = [RunRecord(0, 'smdp', r, 60.0, 0, 0, 1.0, 3, 4) for r in range(1, 11)]
    assert 'by_start_bearing_later_half' not in summarise(
        'ch6-appearance', blind, StudyConfig(runs=10))['policies']['smdp']


def _close(seeds, hits_ahead, hits_random, runs=10):
    """``seeds`` seeds of ``runs`` runs of 'categories' and 'random' from the marker ahead:
    odd runs start 4 degrees off the axis, even ones 25; the learner reaches the goal from
    the later half's ahead starts when ``hits_ahead`` and random from them when
    ``hits_random``; neither from the side or the first half."""
    rows = []
    for s in range(seeds):
        for policy, hit in (('categories', hits_ahead), ('random', hits_random)):
            for r in range(1, runs + 1):
                ahead = r % 2 == 1
                won = hit and ahead and r > runs // 2
                rows.append(RunRecord(s, policy, r, 5.0 if won else 60.0, int(won), 0, 1.0,
                                      3, 4, start_bearing_deg=4.0 if ahead else -25.0))
    return rows


def test_the_summary_checks_the_figure_proposed_for_the_close_start():
    # nine seeds: the later half's ahead starts (runs 7 and 9, 4 degrees off) all reached,
    # random's none, and the side starts (runs 6, 8, 10) not; so the last five runs are
    # 2 of 5 above random on every seed
    out = summarise('ch6-appearance', _close(9, True, False), StudyConfig(runs=10))
    fig = out['criteria']['proposed_close_start']['categories']
    assert fig['ahead_later_half'] == {'within_deg': 10.0, 'reached': 18, 'of': 18,
                                       'random_reached': 0, 'random_of': 18,
                                       'minus_random': 1.0}
    assert fig['last5_minus_random']['mean'] == pytest.approx(0.4)
    assert fig['last5_interval_above_zero'] and fig['seeds_at_least_9'] and fig['met']
    # eight seeds are too few, whatever they show
    few = summarise('ch6-appearance', _close(8, True, False), StudyConfig(runs=10))
    assert not few['criteria']['proposed_close_start']['categories']['met']
    # random as good from the ahead starts: no margin, no interval above zero
    level = summarise('ch6-appearance', _close(9, True, True), StudyConfig(runs=10))
    fig = level['criteria']['proposed_close_start']['categories']
    assert fig['ahead_later_half']['minus_random'] == 0.0
    assert not fig['ahead_at_least_0.3_above_random'] and not fig['met']
    # runs without a start bearing (random starts) have no such figure
    blind = [RunRecord(r.seed, r.policy, r.run, r.time_to_goal_s, r.reached, 0, 1.0, 3, 4)
             for r in _close(9, True, False)]
    assert 'proposed_close_start' not in summarise(
        'ch6-appearance', blind, StudyConfig(runs=10)).get('criteria', {})


def test_the_ch7_summary_pairs_the_learner_with_held_random_seed_by_seed():
    # three seeds of 10 runs; over the last five the learner reaches the goal in 3, 2 and
    # 1 runs, random on the states in none, held random in 1, 1 and 1
    wins = {0: 3, 1: 2, 2: 1}
    rows = []
    for s in range(3):
        rows += [_row(s, 'smdp', r, int(r > 10 - wins[s])) for r in range(1, 11)]
        rows += [_row(s, 'random', r, 0) for r in range(1, 11)]
        rows += [_row(s, 'held_random', r, int(r == 10)) for r in range(1, 11)]
    out = summarise('ch7-posmdp', rows, StudyConfig(runs=10))
    held = out['last5_minus_held_random']
    assert set(held) == {'smdp'}               # the random baselines are not paired
    assert held['smdp']['reached']['mean'] == pytest.approx((2 + 1 + 0) / 3 / 5)
    assert held['smdp']['reached']['seeds'] == 3
    # each goal 5 s against a miss's 60 s: 55 s less a run the learner won and held did not
    assert held['smdp']['time_s']['mean'] == pytest.approx(-55.0 * (2 + 1 + 0) / 3 / 5)
    assert held['smdp']['time_s']['ci95'][1] <= 0.0
    # random on the states is still the pairing against random: the share, and the time
    assert out['reached_last5_minus_random']['smdp']['mean'] == pytest.approx(6 / 3 / 5)
    paired = out['last5_minus_random']['smdp']
    assert paired['against'] == 'random'
    assert paired['reached']['mean'] == out['reached_last5_minus_random']['smdp']['mean']
    assert paired['time_s']['mean'] == pytest.approx(-55.0 * 6 / 3 / 5)
    assert 'last5_minus_held_random' not in summarise(
        'ch7-posmdp', [r for r in rows if r.policy != 'held_random'], StudyConfig(runs=10))
