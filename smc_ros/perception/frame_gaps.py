"""Frames lost before they reached us, counted from the stamps of those that did.

A camera stream carries no sequence number (``sensor_msgs/Image`` has none since ROS 2), so
a frame dropped by the transport, an overwritten queue slot or the camera itself shows
only as a longer gap between stamps. :class:`FrameGaps` learns the stream's period as the
median of recent intervals and, for each interval of ``k`` periods (k >= 1.5), counts
``round(k) - 1`` frames lost. Losses before the first three intervals (while the period is
unknown) are not counted. Stamps going backwards (a replay restarted) start it afresh.
"""

from collections import deque

import numpy as np


class FrameGaps:
    def __init__(self, window: int = 31):
        self._dts = deque(maxlen=window)
        self._last = None
        self.lost = 0
        self.received = 0

    @property
    def period(self):
        """The stream's period (s), once three intervals have been seen; else None."""
        return float(np.median(self._dts)) if len(self._dts) >= 3 else None

    def add(self, t: float) -> int:
        """Note a frame stamped ``t`` (s); return how many frames before it were lost."""
        self.received += 1
        last, self._last = self._last, t
        if last is None or t < last:
            if last is not None:
                self._dts.clear()
            return 0
        dt = t - last
        period = self.period
        lost = 0
        if period is not None and period > 0 and dt >= 1.5 * period:
            lost = int(round(dt / period)) - 1
            self.lost += lost
        else:
            self._dts.append(dt)          # only ordinary intervals teach the period
        return lost
