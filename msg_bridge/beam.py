"""sensor_msgs/Range <-> the gripper's IR break-beam state.

The beam is a fixed-distance sensor in the sense of REP 117 as written in ``Range.msg``:
``min_range == max_range`` (the beam's length), ``range = -inf`` when something is detected
(beam broken) and ``+inf`` when nothing is. A NaN or a finite reading is refused: a
fixed-distance sensor has no other values.
"""

import math

from sensor_msgs.msg import Range


def beam_to_range(broken: bool, stamp=None, frame_id: str = 'ir_beam_link',
                  length: float = 0.2, field_of_view: float = 0.01) -> Range:
    msg = Range()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.radiation_type = Range.INFRARED
    msg.field_of_view = float(field_of_view)
    msg.min_range = msg.max_range = float(length)
    msg.range = -math.inf if broken else math.inf
    return msg


def range_to_beam(msg: Range) -> bool:
    """True when the beam is broken; ValueError on anything but +-inf, or on limits that
    are not a fixed-distance sensor's (``min_range == max_range``, finite, positive)."""
    lo, hi = float(msg.min_range), float(msg.max_range)
    if not (math.isfinite(lo) and lo > 0.0 and lo == hi):
        raise ValueError(f'IR beam must be a fixed-distance Range (min_range == max_range > 0),'
                         f' got min_range {lo}, max_range {hi}')
    r = float(msg.range)
    if r == -math.inf:
        return True
    if r == math.inf:
        return False
    raise ValueError(f'IR beam range must be -inf (broken) or +inf (clear), got {r}')
