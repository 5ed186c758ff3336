"""The QoS profiles of every topic, in one place (ECOSYSTEM.md B5, REP 2003).

Sensor producers publish reliable (so ``ros2 bag record`` and RViz connect with defaults),
sensor consumers subscribe best-effort (``qos_profile_sensor_data``), which connects to
either kind of publisher. Images keep the last 2 only. ``cmd_vel`` is reliable both ways.
"""

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

SENSOR_PUB = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)
IMAGE_PUB = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST)
SENSOR_SUB = qos_profile_sensor_data
IMAGE_SUB = QoSProfile(depth=2, reliability=ReliabilityPolicy.BEST_EFFORT,
                       history=HistoryPolicy.KEEP_LAST)


def image_sub(reliability: str, depth: int) -> QoSProfile:
    """The perception node's image subscription. Best-effort loses large frames between
    processes (a 640x480 rgb8 frame is 60 fragments; one lost fragment loses the frame), so
    the node subscribes reliable by default: it then needs a reliable publisher, as every
    camera driver and our sim are."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE if reliability == 'reliable'
                      else ReliabilityPolicy.BEST_EFFORT)
COMMAND = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
CLOCK_PUB = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST)


def describe(profile: QoSProfile) -> str:
    """One line for the start-up log."""
    return f'{profile.reliability.name.lower()}, keep-last {profile.depth}'
