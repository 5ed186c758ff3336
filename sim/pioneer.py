"""The Pioneer 3-DX as a pybullet multibody: geometry, differential drive, odometry, IR beam.

Geometry follows the Pioneer 3 Operations Manual (Appendix C): body 44.5 x 39.3 x 23.7 cm,
9 kg, two drive wheels of 195.3 mm diameter and a rear caster of 75 mm. The wheel track is
not in the manual; the issue fixes it at about 0.33 m (p2os2's URDF uses 0.316-0.32 m).
Commands are clamped to the manual's limits, 1.4 m/s and 300 deg/s.

The robot carries a forward camera and an infrared break-beam across the opening of a
gripper at the front (the Pioneer 2-DOF gripper's paddles, fixed open here: gripping is a
reflex outside the learned model, docs/algorithms.md section 2). The beam is a ray between the
paddle tips; it is broken when any body other than the robot crosses it.
"""

from dataclasses import dataclass
import math

import numpy as np

# Manual values (SI units).
BODY_LENGTH = 0.445
BODY_WIDTH = 0.393
BODY_HEIGHT = 0.237          # top of the body above the floor
MASS_TOTAL = 9.0
WHEEL_RADIUS = 0.1953 / 2.0
WHEEL_WIDTH = 0.0474
WHEEL_SEPARATION = 0.33
CASTER_RADIUS = 0.075 / 2.0
MAX_LINEAR = 1.4                          # m/s
MAX_ANGULAR = math.radians(300.0)         # rad/s

# Layout chosen for this model (not in the manual): axle under the body centre, the body
# shifted 4 cm back so its mass sits between the axle and the caster.
BODY_X = -0.04
BODY_BOTTOM = 0.05
CASTER_X = -0.19
FRONT_X = BODY_X + BODY_LENGTH / 2.0      # 0.1825 m ahead of the axle

# Gripper: two paddles ahead of the front bumper, 0.20 m apart, beam 8 cm ahead of the front.
GRIPPER_OPENING = 0.20
PADDLE_LENGTH = 0.12
PADDLE_THICKNESS = 0.015
PADDLE_HEIGHT = 0.08
PADDLE_BOTTOM = 0.02
BEAM_X = FRONT_X + 0.08
BEAM_Z = 0.06

WHEEL_MAX_TORQUE = 6.0                     # N m per wheel at the wheel (after the 38.3:1 gear)


def clamp_command(v: float, omega: float) -> tuple:
    """Clamp a (v [m/s], omega [rad/s]) command to the Pioneer's limits; refuse NaN or inf."""
    if not (math.isfinite(v) and math.isfinite(omega)):
        raise ValueError(f'command must be finite, got v={v!r}, omega={omega!r}')
    return (min(max(v, -MAX_LINEAR), MAX_LINEAR), min(max(omega, -MAX_ANGULAR), MAX_ANGULAR))


def wheel_speeds(v: float, omega: float) -> tuple:
    """Differential-drive inverse kinematics: (left, right) wheel angular speeds in rad/s."""
    half = WHEEL_SEPARATION / 2.0
    return ((v - omega * half) / WHEEL_RADIUS, (v + omega * half) / WHEEL_RADIUS)


def _box_inertia(m, x, y, z):
    return (m * (y * y + z * z) / 12.0, m * (x * x + z * z) / 12.0, m * (x * x + y * y) / 12.0)


def _inertial(mass, ixx, iyy, izz, xyz='0 0 0'):
    return (f'<inertial><origin xyz="{xyz}"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx:.6g}" iyy="{iyy:.6g}" izz="{izz:.6g}" ixy="0" ixz="0" iyz="0"/>'
            '</inertial>')


def urdf() -> str:
    """The robot as URDF text. The root link's origin is on the wheel axle, midway."""
    r = WHEEL_RADIUS
    body_h = BODY_HEIGHT - BODY_BOTTOM
    body_z = BODY_BOTTOM + body_h / 2.0 - r
    m_wheel, m_caster, m_paddle = 0.6, 0.2, 0.1
    m_body = MASS_TOTAL - 2 * m_wheel - m_caster - 2 * m_paddle
    bi = _box_inertia(m_body, BODY_LENGTH, BODY_WIDTH, body_h)
    wi = (m_wheel * (3 * r * r + WHEEL_WIDTH ** 2) / 12.0, m_wheel * r * r / 2.0,
          m_wheel * (3 * r * r + WHEEL_WIDTH ** 2) / 12.0)
    ci = 2.0 / 5.0 * m_caster * CASTER_RADIUS ** 2
    pi = _box_inertia(m_paddle, PADDLE_LENGTH, PADDLE_THICKNESS, PADDLE_HEIGHT)
    body_xyz = f'{BODY_X} 0 {body_z}'
    red = '<material name="red"><color rgba="0.75 0.1 0.1 1"/></material>'
    black = '<material name="black"><color rgba="0.1 0.1 0.1 1"/></material>'
    grey = '<material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>'
    parts = [
        '<?xml version="1.0"?>', '<robot name="pioneer3dx">',
        '<link name="base_link">',
        _inertial(m_body, *bi, xyz=body_xyz),
        f'<visual><origin xyz="{body_xyz}"/><geometry>'
        f'<box size="{BODY_LENGTH} {BODY_WIDTH} {body_h}"/></geometry>{red}</visual>',
        f'<collision><origin xyz="{body_xyz}"/><geometry>'
        f'<box size="{BODY_LENGTH} {BODY_WIDTH} {body_h}"/></geometry></collision>',
        '</link>',
    ]
    for side, y in (('left', WHEEL_SEPARATION / 2.0), ('right', -WHEEL_SEPARATION / 2.0)):
        parts += [
            f'<link name="{side}_wheel">', _inertial(m_wheel, *wi),
            f'<visual><origin rpy="{math.pi / 2} 0 0"/><geometry><cylinder radius="{r}" '
            f'length="{WHEEL_WIDTH}"/></geometry>{black}</visual>',
            f'<collision><origin rpy="{math.pi / 2} 0 0"/><geometry><cylinder radius="{r}" '
            f'length="{WHEEL_WIDTH}"/></geometry></collision>',
            '</link>',
            f'<joint name="{side}_wheel_joint" type="continuous"><parent link="base_link"/>'
            f'<child link="{side}_wheel"/><origin xyz="0 {y} 0"/><axis xyz="0 1 0"/></joint>',
        ]
    cz = CASTER_RADIUS - r
    parts += [
        '<link name="caster">', _inertial(m_caster, ci, ci, ci),
        f'<visual><geometry><sphere radius="{CASTER_RADIUS}"/></geometry>{black}</visual>',
        f'<collision><geometry><sphere radius="{CASTER_RADIUS}"/></geometry></collision>',
        '</link>',
        '<joint name="caster_joint" type="fixed"><parent link="base_link"/><child link="caster"/>'
        f'<origin xyz="{CASTER_X} 0 {cz}"/></joint>',
    ]
    pz = PADDLE_BOTTOM + PADDLE_HEIGHT / 2.0 - r
    px = FRONT_X + PADDLE_LENGTH / 2.0
    for side, y in (('left', GRIPPER_OPENING / 2.0 + PADDLE_THICKNESS / 2.0),
                    ('right', -GRIPPER_OPENING / 2.0 - PADDLE_THICKNESS / 2.0)):
        size = f'{PADDLE_LENGTH} {PADDLE_THICKNESS} {PADDLE_HEIGHT}'
        parts += [
            f'<link name="{side}_paddle">', _inertial(m_paddle, *pi),
            f'<visual><geometry><box size="{size}"/></geometry>{grey}</visual>',
            f'<collision><geometry><box size="{size}"/></geometry></collision>',
            '</link>',
            f'<joint name="{side}_paddle_joint" type="fixed"><parent link="base_link"/>'
            f'<child link="{side}_paddle"/><origin xyz="{px} {y} {pz}"/></joint>',
        ]
    parts.append('</robot>')
    return '\n'.join(parts)


@dataclass
class Odometry:
    """Dead-reckoned pose from wheel rotation, as the Pioneer's encoders give it (drifts)."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    v: float = 0.0
    omega: float = 0.0

    def integrate(self, d_left: float, d_right: float, dt: float) -> None:
        """Advance by wheel rotations d_left, d_right [rad] over dt [s] (midpoint rule)."""
        ds = WHEEL_RADIUS * (d_left + d_right) / 2.0
        dyaw = WHEEL_RADIUS * (d_right - d_left) / WHEEL_SEPARATION
        mid = self.yaw + dyaw / 2.0
        self.x += ds * math.cos(mid)
        self.y += ds * math.sin(mid)
        self.yaw = math.atan2(math.sin(self.yaw + dyaw), math.cos(self.yaw + dyaw))
        if dt > 0.0:
            self.v, self.omega = ds / dt, dyaw / dt

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.yaw, self.v, self.omega])
