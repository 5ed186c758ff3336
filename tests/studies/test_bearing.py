"""Does the learner's state tell where the marker is? The tally behind ``bearing_state`` and
``bearing_base`` in runs.csv (docs/studies.md)."""

import math

import pytest

from smc_ros.studies.protocol import AHEAD_DEG, BearingTally, bearing_bin

LEFT, AHEAD, RIGHT = math.radians(20), 0.0, math.radians(-20)


def test_bearings_fall_left_ahead_or_right_of_eight_degrees():
    assert [bearing_bin(b) for b in (LEFT, AHEAD, RIGHT)] == [0, 1, 2]
    assert bearing_bin(math.radians(AHEAD_DEG)) == 1 and \
        bearing_bin(math.radians(AHEAD_DEG + 0.1)) == 0


def _run(tally, frames):
    for s, b in frames:
        tally.frame(s, b)
    return tally.end_run()


def test_states_that_follow_the_marker_tell_its_bearing_beyond_the_base_rate():
    run = [(0, LEFT)] * 3 + [(1, AHEAD)] * 5 + [(2, RIGHT)] * 2
    tally = BearingTally()
    first, second, third = (_run(tally, run) for _ in range(3))
    assert all(math.isnan(x) for x in first)           # nothing earlier to tell from
    assert second == (1.0, 0.5) and third == (1.0, 0.5)


def test_one_state_for_every_bearing_tells_only_the_base_rate():
    run = [(0, LEFT)] * 3 + [(0, AHEAD)] * 5 + [(0, RIGHT)] * 2
    tally = BearingTally()
    _run(tally, run)
    assert _run(tally, run) == (0.5, 0.5)


def test_states_made_in_the_run_guess_the_base_however_fine_they_are():
    tally = BearingTally()
    _run(tally, [(0, LEFT), (1, AHEAD), (2, AHEAD)])
    # the new run's states 3-5 follow the marker, but no earlier run saw them
    assert _run(tally, [(3, LEFT), (4, RIGHT), (5, AHEAD)]) == (0.3333, 0.3333)
    # ... and the next run, in those states, is told
    assert _run(tally, [(3, LEFT), (4, RIGHT)]) == (1.0, 0.0)


def test_a_run_without_the_marker_in_view_is_not_scored_and_changes_nothing():
    tally = BearingTally()
    _run(tally, [(0, LEFT)])
    assert all(math.isnan(x) for x in tally.end_run())
    assert _run(tally, [(0, LEFT), (1, RIGHT)]) == (0.5, 0.5)


def test_the_summary_gives_what_the_late_states_told_beyond_the_base_seed_by_seed():
    from smc_ros.studies.protocol import RunRecord, StudyConfig
    from smc_ros.studies.summary import summarise
    nan = float('nan')
    # seed 0's late states tell 0.2 beyond the base, seed 1's 0.4; early runs and runs
    # without a score (nan) are left out
    rows = [RunRecord(seed, 'smdp', r, 60.0, 0, 0, 1.0, 5, 5,
                      bearing_state=(0.5 + 0.2 * (seed + 1)) if r > 15 else 0.0,
                      bearing_base=nan if (seed, r) == (1, 20) else 0.5)
            for seed in (0, 1) for r in range(1, 21)]
    p = summarise('ch6-appearance', rows, StudyConfig())['policies']['smdp']
    d = p['bearing_state_minus_base_last5']
    assert d['mean'] == pytest.approx(0.3) and d['seeds'] == 2
    assert d['ci95'] == [pytest.approx(0.2), pytest.approx(0.4)]
    assert p['bearing_base_runs_last5'] == 0.5
    assert p['bearing_state_runs_last5'] == pytest.approx((5 * 0.7 + 4 * 0.9) / 9, abs=1e-4)
