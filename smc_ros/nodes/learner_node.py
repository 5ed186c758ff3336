"""Learner node: observations + IR beam -> ``cmd_vel`` at a fixed rate.

This is the loop's controller. Its policy here is exploration (random motor primitives held
for a while, ``smc_ros.exploration``). It republishes the current primitive at ``rate`` Hz
(drivers time out without a steady stream), and publishes a zero twist when an input
(``smc/observation`` or ``ir_bump``) is older than ``input_timeout`` and on shutdown.
Malformed inputs are dropped, counted and logged.
"""

from rclpy.node import Node
from geometry_msgs.msg import Twist
from sensor_msgs.msg import PointCloud2, Range

from smc_msg_bridge import qos
from smc_msg_bridge.beam import range_to_beam
from smc_msg_bridge.observation import cloud_to_observation
from smc_msg_bridge.params import declare_config
from smc_msg_bridge.runner import main_for
from smc_msg_bridge.twist import action_to_twist, zero_twist
from smc_ros.exploration import ExplorerConfig, HoldRandomPrimitive, InputWatchdog


class LearnerNode(Node):
    def __init__(self, name: str = 'learner_node', **kwargs):
        super().__init__(name, **kwargs)
        self.cfg = declare_config(self, ExplorerConfig)
        c = self.cfg
        self.policy = HoldRandomPrimitive(c.primitives(), c.hold_min, c.hold_max, c.seed)
        self.watchdog = InputWatchdog(('observation', 'ir_bump'), c.input_timeout)
        self.pub = self.create_publisher(Twist, 'cmd_vel', qos.COMMAND)
        self.create_subscription(PointCloud2, 'smc/observation', self._on_observation,
                                 qos.SENSOR_SUB)
        self.create_subscription(Range, 'ir_bump', self._on_beam, qos.SENSOR_SUB)
        self.create_timer(1.0 / c.rate, self._tick)
        self.observation = None
        self.beam = None
        self.dropped = 0
        self.action = None
        self._stale = None
        names = ', '.join(p.name for p in self.policy.primitives)
        self.get_logger().info(f'exploring with primitives [{names}] held '
                               f'{c.hold_min}-{c.hold_max} s; cmd_vel at {c.rate} Hz')

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _drop(self, what, exc):
        self.dropped += 1
        self.get_logger().warning(f'dropped {what} ({self.dropped} so far): {exc}',
                                  throttle_duration_sec=2.0)

    def _on_observation(self, msg: PointCloud2):
        try:
            self.observation = cloud_to_observation(msg)
        except ValueError as exc:
            return self._drop('observation', exc)
        self.watchdog.seen('observation', self._now())

    def _on_beam(self, msg: Range):
        try:
            self.beam = range_to_beam(msg)
        except ValueError as exc:
            return self._drop('ir_bump reading', exc)
        self.watchdog.seen('ir_bump', self._now())

    def _tick(self):
        t = self._now()
        stale = self.watchdog.stale(t)
        if stale != self._stale:
            if stale:
                self.get_logger().warning(f'inputs stale ({", ".join(stale)}): holding still')
            else:
                self.get_logger().info('inputs fresh: acting')
            self._stale = stale
        if stale:
            self.action = None
            self.pub.publish(zero_twist())
            return
        self.action = self.policy.act(t)
        self.pub.publish(action_to_twist(self.action))

    def on_shutdown(self):
        self.pub.publish(zero_twist())


main = main_for(LearnerNode)

if __name__ == '__main__':
    main()
