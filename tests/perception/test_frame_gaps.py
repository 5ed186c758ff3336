"""Counting the camera frames that never arrived, from the stamps of those that did."""

from smc_ros.perception.frame_gaps import FrameGaps


def test_a_steady_stream_loses_nothing():
    g = FrameGaps()
    assert sum(g.add(k / 30) for k in range(300)) == 0 and g.received == 300
    assert abs(g.period - 1 / 30) < 1e-9


def test_missing_frames_are_counted_from_the_gaps():
    g = FrameGaps()
    # two of every seven lost, once the period is known (three intervals in)
    kept = [k for k in range(300) if k < 10 or k % 7 not in (3, 4)]
    for k in kept:
        g.add(k / 30 + (0.002 if k % 2 else -0.002))            # with stamp jitter
    assert g.lost == (kept[-1] - kept[0] + 1) - len(kept) == 84


def test_a_restarted_stream_starts_afresh():
    g = FrameGaps()
    for k in range(30):
        g.add(100 + k / 15)
    for k in range(30):
        g.add(k / 15)
    assert g.lost == 0
