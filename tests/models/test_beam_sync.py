"""Pairing each observation with the IR beam reading of its own time (BeamSync)."""

import pytest

from smc_ros.models.beam_sync import BeamSync, stamp_problem


def test_an_observation_waits_for_the_reading_of_its_time():
    s = BeamSync(slop=0.2)
    assert s.add_beam(0.00, False) == []
    assert s.add_observation(0.05, 'a') == []          # a reading for 0.05 may still come
    assert s.add_beam(0.04, True) == []                # not yet past 0.05
    assert s.add_beam(0.06, False) == [(0.05, 'a', True)]   # the latest at or before 0.05


def test_never_paired_with_a_later_reading():
    s = BeamSync(slop=0.2)
    assert s.add_observation(1.0, 'first') == []
    # the first reading comes after the observation: it says nothing of time 1.0
    assert s.add_beam(1.02, True) == []
    assert s.unpaired == 1
    assert s.add_observation(1.1, 'b') == []
    assert s.add_beam(1.12, False) == [(1.1, 'b', True)]


def test_a_silent_beam_neither_pairs_stale_readings_nor_grows_the_queue():
    s = BeamSync(slop=0.2, max_age=1.0, max_pending=10)
    s.add_beam(0.0, False)
    released = []
    for k in range(1, 200):                # 20 s of images, no reading after t = 0
        released += s.add_observation(0.1 * k, k)
    # only images within max_age of the last reading were released (slop later)
    assert [o for _, o, _ in released] == list(range(1, 11))
    assert s.stale == 199 - 10 - s.pending and s.pending <= 10
    assert s.overflow == 0                 # released by slop before the bound was needed


def test_the_queue_is_bounded_when_nothing_releases_it():
    s = BeamSync(slop=100.0, max_pending=8)
    for k in range(50):
        s.add_observation(0.1 * k, k)
    assert s.pending == 8 and s.overflow == 42


def test_an_observation_from_the_future_does_not_block_later_ones():
    s = BeamSync(slop=0.2)
    s.add_beam(0.0, False)
    assert s.add_observation(2.0 ** 31, 'future') == []
    # time going back from the outlier drops it; the stream goes on
    out = []
    for k in range(1, 6):
        out += s.add_observation(0.1 * k, k)
        out += s.add_beam(0.1 * k + 0.01, False)
    assert [o for _, o, _ in out] == [1, 2, 3, 4, 5] and s.unpaired == 1


def test_a_replay_restarting_starts_afresh():
    s = BeamSync(slop=0.2)
    s.add_beam(10.0, True)
    s.add_observation(10.05, 'x')
    assert s.add_beam(10.1, True) == [(10.05, 'x', True)]
    s.add_beam(0.0, False)                 # stamps went back: old readings forgotten
    s.add_observation(0.05, 'y')
    assert s.add_beam(0.1, False) == [(0.05, 'y', False)]


@pytest.mark.parametrize('t, now, problem', [
    (10.0, 10.0, None), (10.4, 10.0, None), (9.2, 10.0, None),
    (13.0, 10.0, 'in the future'), (2.0 ** 31 - 1, 10.0, 'in the future'),
    (5.0, 10.0, 'in the past'), (float('nan'), 10.0, 'not finite'),
    (99.0, 0.0, None),                     # no clock yet (use_sim_time before /clock)
])
def test_stamp_problems(t, now, problem):
    got = stamp_problem(t, now, future=0.5, past=1.0)
    assert (got is None) if problem is None else (problem in got)


def test_bad_settings_are_refused():
    for kwargs in ({'slop': -1}, {'max_age': 0}, {'max_pending': 0}):
        with pytest.raises(ValueError):
            BeamSync(**kwargs)
