"""Pair each observation with the IR beam state at its own time.

The camera and the beam are separate topics; the learner must not pair an image with a
beam reading from later or much earlier (a replay, a slow link, a silent sensor).
:class:`BeamSync` keeps recent beam readings. An observation stamped t is released with the
latest reading stamped at or before t:

* as soon as a reading stamped at or after t has arrived (none in between can still come);
* or, failing that, once ``slop`` seconds of newer observations have passed.

It is never paired with a reading from after t, nor with one more than ``max_age`` seconds
before t: such an observation is dropped and counted (``unpaired``: no reading at or before
it; ``stale``: the reading is too old), so a silent beam cannot feed the learner a state
that is no longer true. At most ``max_pending`` observations wait; the oldest is dropped
beyond that (``overflow``). Stamps going backwards (a replay restarted) on either input
start the pairing afresh. Stamps are message stamps, so a replay pairs as the live run did.
Observations stamped in the node clock's future are the node's to refuse before they get
here (:func:`stamp_problem`).
"""

from collections import deque
import math


class BeamSync:
    def __init__(self, slop: float = 0.2, max_age: float = 1.0, history: int = 256,
                 max_pending: int = 64):
        if not (slop >= 0 and math.isfinite(slop)):
            raise ValueError(f'slop must be >= 0, got {slop}')
        if not (max_age > 0 and math.isfinite(max_age)):
            raise ValueError(f'max_age must be > 0, got {max_age}')
        if max_pending < 1:
            raise ValueError(f'max_pending must be >= 1, got {max_pending}')
        self.slop, self.max_age = float(slop), float(max_age)
        self.max_pending = int(max_pending)
        self._beam = deque(maxlen=history)
        self._pending = deque()
        self.unpaired = self.stale = self.overflow = 0

    @property
    def dropped(self) -> int:
        return self.unpaired + self.stale + self.overflow

    @property
    def pending(self) -> int:
        return len(self._pending)

    def add_beam(self, t: float, broken: bool) -> list:
        """Record a reading; return the observations it releases as [(t, obs, beam)]."""
        if self._beam and t < self._beam[-1][0]:
            self._beam.clear()                  # time went back (a new replay): start over
        self._beam.append((t, bool(broken)))
        return self._release()

    def add_observation(self, t: float, obs) -> list:
        if self._pending and t < self._pending[-1][0]:
            self.unpaired += len(self._pending)     # time went back: those can never pair
            self._pending.clear()
        self._pending.append((t, obs))
        if len(self._pending) > self.max_pending:
            self._pending.popleft()
            self.overflow += 1
        return self._release()

    def _at(self, t):
        """(stamp, state) of the latest reading at or before ``t``, or None."""
        found = None
        for ts, b in self._beam:
            if ts <= t + 1e-9:
                found = (ts, b)
            else:
                break
        return found

    def _release(self) -> list:
        out = []
        while self._pending:
            t, obs = self._pending[0]
            newest_beam = self._beam[-1][0] if self._beam else None
            newest_obs = self._pending[-1][0]
            settled = newest_beam is not None and newest_beam >= t - 1e-9
            if not settled and newest_obs - t < self.slop:
                break                            # a reading for t may still come
            self._pending.popleft()
            reading = self._at(t)
            if reading is None:
                self.unpaired += 1
            elif t - reading[0] > self.max_age:
                self.stale += 1
            else:
                out.append((t, obs, reading[1]))
        return out


def stamp_problem(t: float, now: float, future: float, past: float):
    """Why a message stamped ``t`` cannot be taken at node time ``now`` (None if it can):
    more than ``future`` seconds ahead of the clock, or more than ``past`` behind it. A
    clock still at 0 (use_sim_time before the first /clock) checks nothing."""
    if not math.isfinite(t):
        return f'stamp {t} is not finite'
    if now <= 0.0:
        return None
    if t > now + future:
        return f'stamped {t - now:.3f} s in the future of the node clock ({now:.3f} s)'
    if t < now - past:
        return f'stamped {now - t:.3f} s in the past of the node clock ({now:.3f} s)'
    return None
