"""Pair each observation with the IR beam state at its own time.

The camera and the beam are separate topics; the learner must not pair an image with a
beam reading from later or much earlier (a replay, a slow link). :class:`BeamSync` keeps
recent beam readings; an observation stamped t is released with the latest reading stamped
at or before t as soon as a reading stamped at or after t has arrived (so none in between
can still come), or, failing that, once ``slop`` seconds of newer observations have passed
(then with the latest reading there is). Stamps are message stamps, so a replay pairs as
the live run did.
"""

from collections import deque


class BeamSync:
    def __init__(self, slop: float = 0.2, history: int = 256):
        if slop < 0:
            raise ValueError(f'slop must be >= 0, got {slop}')
        self.slop = float(slop)
        self._beam = deque(maxlen=history)
        self._pending = deque()

    def add_beam(self, t: float, broken: bool) -> list:
        """Record a reading; return the observations it releases as [(t, obs, beam)]."""
        if self._beam and t < self._beam[-1][0]:
            self._beam.clear()                  # time went back (a new replay): start over
        self._beam.append((t, bool(broken)))
        return self._release()

    def add_observation(self, t: float, obs) -> list:
        self._pending.append((t, obs))
        return self._release()

    def _at(self, t):
        value = None
        for ts, b in self._beam:
            if ts <= t + 1e-9:
                value = b
            else:
                break
        if value is None and self._beam:
            value = self._beam[0][1]
        return value

    def _release(self) -> list:
        out = []
        while self._pending:
            t, obs = self._pending[0]
            newest_beam = self._beam[-1][0] if self._beam else None
            newest_obs = self._pending[-1][0]
            if newest_beam is not None and newest_beam >= t - 1e-9:
                out.append((t, obs, self._at(t)))
            elif newest_obs - t >= self.slop and newest_beam is not None:
                out.append((t, obs, self._beam[-1][1]))
            else:
                break
            self._pending.popleft()
        return out
