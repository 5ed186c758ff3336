"""The sim node: the pybullet Pioneer 3-DX on ROS 2 topics, as a real base driver would be.

Publishes ``camera/image_raw`` (rgb8) and ``camera/camera_info`` at ``camera_rate``,
``ir_bump`` (Range, INFRARED, fixed distance: -inf = beam broken, +inf = clear), ``odom``
(dead-reckoned from the wheels, ``odom`` -> ``base_link``) and, when ``publish_clock``,
``/clock`` (the node then owns time: other nodes run with ``use_sim_time``), and with each
image ``sim/view_label`` (ground truth for scoring only: what is in front of the camera, in a
``std_msgs/Header``'s ``frame_id``; no learner subscribes to it). Subscribes
``cmd_vel``; stops the robot when no valid command has come for ``cmd_timeout`` seconds of
simulated time, as real Pioneer drivers do, and refuses NaN or infinite commands with a
counted, throttled warning.

Physics is paced against a steady wall clock times ``real_time_factor`` (so a slow tick
is caught up, up to ``max_catchup``), and stepped in a timer at ``control_rate`` Hz. The
node's own timer runs on the steady clock, so ``use_sim_time`` given to every node (the
``/**`` wildcard) cannot stall the clock's source.
"""

from dataclasses import dataclass, fields
import math
import time

from geometry_msgs.msg import Quaternion, Twist
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image, Range
from std_msgs.msg import Header

from smc_msg_bridge import qos
from smc_msg_bridge.beam import beam_to_range
from smc_msg_bridge.image import array_to_image
from smc_msg_bridge.params import declare_config
from smc_msg_bridge.runner import main_for
from smc_msg_bridge.twist import twist_to_velocity

from . import pioneer
from .world import PioneerWorld, WorldConfig, spec, validate_fields


@dataclass(frozen=True)
class SimNodeConfig:
    control_rate: float = spec(50.0, 'physics tick and odom/ir/clock rate (Hz)', 1.0, 1000.0)
    camera_rate: float = spec(15.0, 'camera frame rate in simulated time (Hz)', 0.1, 120.0)
    cmd_timeout: float = spec(0.5, 'stop when no cmd_vel for this long (s)', 0.01, 60.0)
    real_time_factor: float = spec(1.0, 'simulated seconds per wall second', 0.01, 100.0)
    max_catchup: float = spec(0.25, 'most simulated time stepped in one tick (s)', 0.001, 10.0)
    publish_clock: bool = spec(True, 'publish /clock from simulated time')
    seed: int = spec(0, 'seed for the initial placement of robot and objects', 0, 2 ** 31 - 1)
    odom_frame: str = spec('odom', 'frame id of the odometry pose')
    base_frame: str = spec('base_link', 'frame id of the robot body')
    camera_frame: str = spec('camera_optical_frame', 'frame id of images (optical frame)')
    beam_frame: str = spec('ir_beam_link', 'frame id of the IR beam Range')
    image_topic: str = spec('camera/image_raw', 'topic of the camera images')
    camera_info_topic: str = spec('camera/camera_info', 'topic of the camera calibration')
    beam_topic: str = spec('ir_bump', 'topic of the IR beam (sensor_msgs/Range)')
    odom_topic: str = spec('odom', 'topic of the odometry')
    cmd_vel_topic: str = spec('cmd_vel', 'topic of the velocity commands')
    view_label_topic: str = spec('sim/view_label', 'ground truth for scoring (Ch.7): per '
                                 'image, std_msgs/Header with its stamp and, in frame_id, '
                                 'what is in front of the camera')

    def __post_init__(self):
        validate_fields(self)
        for f in fields(self):
            if f.name.endswith(('_frame', '_topic')) and not getattr(self, f.name):
                raise ValueError(f'{f.name} must not be empty')


def yaw_to_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def odometry_message(o, stamp, odom_frame='odom', base_frame='base_link') -> Odometry:
    """The wheel odometry ``o`` (x, y, yaw, v, omega) as nav_msgs/Odometry, with the
    covariances the sim publishes (the node's topic and the recorded bags alike)."""
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = odom_frame
    msg.child_frame_id = base_frame
    msg.pose.pose.position.x, msg.pose.pose.position.y = o.x, o.y
    msg.pose.pose.orientation = yaw_to_quaternion(o.yaw)
    msg.twist.twist.linear.x, msg.twist.twist.angular.z = o.v, o.omega
    cov = [0.0] * 36
    cov[0] = cov[7] = 1e-3
    cov[14] = cov[21] = cov[28] = 1e6   # z, roll, pitch: not estimated
    cov[35] = 1e-2
    msg.pose.covariance = cov
    msg.twist.covariance = cov
    return msg


class SimNode(Node):
    def __init__(self, name: str = 'sim_node', **kwargs):
        super().__init__(name, **kwargs)
        self.cfg = declare_config(self, SimNodeConfig)
        self.world_cfg = declare_config(self, WorldConfig, prefix='world.')
        self.world = PioneerWorld(self.world_cfg)
        self.world.reset(seed=self.cfg.seed)
        c = self.cfg
        self.pub_image = self.create_publisher(Image, c.image_topic, qos.IMAGE_PUB)
        self.pub_info = self.create_publisher(CameraInfo, c.camera_info_topic, qos.IMAGE_PUB)
        self.pub_beam = self.create_publisher(Range, c.beam_topic, qos.SENSOR_PUB)
        self.pub_odom = self.create_publisher(Odometry, c.odom_topic, qos.SENSOR_PUB)
        self.pub_label = self.create_publisher(Header, c.view_label_topic, qos.SENSOR_PUB)
        self.pub_clock = (self.create_publisher(ClockMsg, '/clock', qos.CLOCK_PUB)
                          if c.publish_clock else None)
        self.create_subscription(Twist, c.cmd_vel_topic, self._on_cmd_vel, qos.COMMAND)
        self.bad_commands = 0
        self.frames = 0
        self.lag_events = 0
        self._last_cmd_time = -math.inf
        self._timed_out = True
        self._next_frame = 0.0
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._wall0 = time.monotonic()
        self._sim0 = self.world.sim_time
        self._clock_offset = 0.0     # keeps /clock monotonic across world resets
        self.create_timer(1.0 / c.control_rate, self._tick, clock=self._steady)
        self.get_logger().info(
            f'arena {self.world_cfg.arena}, camera {self.world_cfg.image_width}x'
            f'{self.world_cfg.image_height} at {c.camera_rate} Hz, physics tick {c.control_rate}'
            f' Hz, cmd_timeout {c.cmd_timeout} s, real-time factor {c.real_time_factor}; '
            f'images {qos.describe(qos.IMAGE_PUB)}, sensors {qos.describe(qos.SENSOR_PUB)}')

    def sim_clock(self) -> float:
        """The simulated time published on /clock (s): monotonic across resets."""
        return self._clock_offset + self.world.sim_time

    def reset_world(self, seed: int):
        """Start a new episode: the world re-placed for ``seed``, the robot stopped, and the
        clock carried on (one simulated second later) rather than set back to zero."""
        self._clock_offset += self.world.sim_time + 1.0
        self.world.reset(seed=seed)
        self._wall0, self._sim0 = time.monotonic(), 0.0
        self._next_frame = 0.0
        self._last_cmd_time = -math.inf
        self._timed_out = True

    def _stamp(self):
        if self.cfg.publish_clock:
            return Time(nanoseconds=int(round(self.sim_clock() * 1e9))).to_msg()
        return self.get_clock().now().to_msg()

    def _on_cmd_vel(self, msg: Twist):
        try:
            v, omega = twist_to_velocity(msg)
        except ValueError as exc:
            self.bad_commands += 1
            self.get_logger().warning(f'refused cmd_vel ({self.bad_commands} so far): {exc}',
                                      throttle_duration_sec=1.0)
            return
        applied = self.world.set_command(v, omega)
        if applied != (v, omega):
            self.get_logger().warning(
                f'cmd_vel ({v:.3f} m/s, {omega:.3f} rad/s) clamped to ({applied[0]:.3f}, '
                f'{applied[1]:.3f}) (Pioneer limits 1.4 m/s, 300 deg/s)',
                throttle_duration_sec=5.0)
        self._last_cmd_time = self.world.sim_time
        if self._timed_out:
            self.get_logger().info('cmd_vel received: driving')
            self._timed_out = False

    def _tick(self):
        c = self.cfg
        owed = (time.monotonic() - self._wall0) * c.real_time_factor - (self.world.sim_time
                                                                         - self._sim0)
        if owed > c.max_catchup:
            self.lag_events += 1
            self.get_logger().warning(
                f'simulation behind the wall clock by {owed:.3f} s ({self.lag_events} times '
                f'so far): running slower than real_time_factor {c.real_time_factor}',
                throttle_duration_sec=5.0)
            self._wall0 += (owed - c.max_catchup) / c.real_time_factor
            owed = c.max_catchup
        # stop on the command timeout before stepping on
        if not self._timed_out and self.world.sim_time - self._last_cmd_time > c.cmd_timeout:
            self.world.set_command(0.0, 0.0)
            self._timed_out = True
            self.get_logger().warning(f'no cmd_vel for {c.cmd_timeout} s: robot stopped')
        if self.world.advance(owed) == 0:
            return
        stamp = self._stamp()
        if self.pub_clock is not None:
            self.pub_clock.publish(ClockMsg(clock=stamp))
        self._publish_odom(stamp)
        self.pub_beam.publish(beam_to_range(self.world.beam(), stamp, c.beam_frame,
                                            length=pioneer.GRIPPER_OPENING))
        if self.world.sim_time + 1e-9 >= self._next_frame:
            period = 1.0 / c.camera_rate
            self._next_frame = max(self._next_frame + period, self.world.sim_time + period / 2)
            self._publish_camera(stamp)

    def _publish_odom(self, stamp):
        self.pub_odom.publish(odometry_message(self.world.odometry, stamp,
                                               self.cfg.odom_frame, self.cfg.base_frame))

    def _publish_camera(self, stamp):
        img = self.world.render()
        self.pub_image.publish(array_to_image(img, 'rgb8', stamp, self.cfg.camera_frame))
        self.pub_info.publish(self.camera_info(stamp))
        self.pub_label.publish(Header(stamp=stamp, frame_id=self.world.view_label()))
        self.frames += 1

    def camera_info(self, stamp) -> CameraInfo:
        w = self.world_cfg
        fx, fy, cx, cy = w.intrinsics()
        msg = CameraInfo()
        msg.header.stamp = stamp
        msg.header.frame_id = self.cfg.camera_frame
        msg.width, msg.height = w.image_width, w.image_height
        msg.distortion_model = 'plumb_bob'
        msg.d = [0.0] * 5
        msg.k = [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
        msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        msg.p = [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
        return msg

    def on_shutdown(self):
        self.world.set_command(0.0, 0.0)

    def destroy_node(self):
        self.world.close()
        return super().destroy_node()


main = main_for(SimNode)

if __name__ == '__main__':
    main()
