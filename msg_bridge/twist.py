"""geometry_msgs/Twist <-> a planar (v, omega) command.

The core's actions (motor primitives) are taken by their ``v`` and ``omega`` attributes, so
this module needs nothing from the core. A non-finite component is a ValueError: a NaN must
never reach a motor.
"""

import math

from geometry_msgs.msg import Twist


def twist_to_velocity(msg: Twist) -> tuple:
    """(v [m/s], omega [rad/s]) of a planar base; ValueError if either is NaN or infinite."""
    v, omega = float(msg.linear.x), float(msg.angular.z)
    if not (math.isfinite(v) and math.isfinite(omega)):
        raise ValueError(f'twist has non-finite components: linear.x={v}, angular.z={omega}')
    return v, omega


def velocity_to_twist(v: float, omega: float) -> Twist:
    if not (math.isfinite(v) and math.isfinite(omega)):
        raise ValueError(f'refusing a non-finite command v={v}, omega={omega}')
    msg = Twist()
    msg.linear.x, msg.angular.z = float(v), float(omega)
    return msg


def action_to_twist(action) -> Twist:
    """A Twist for any object with ``v`` and ``omega`` (the core's MotorPrimitive)."""
    return velocity_to_twist(action.v, action.omega)


def zero_twist() -> Twist:
    return Twist()
