"""Perception node: camera images -> colour components on ``smc/observation``.

Subscribes ``camera/image_raw`` (best-effort, keep-last 2) and publishes one PointCloud2 per
image (fields documented in ``smc_msg_bridge.observation`` and README) with the image's
header. A malformed image is dropped, counted and logged (throttled), never a crash.
"""

from rclpy.node import Node
from sensor_msgs.msg import Image, PointCloud2

from smc_msg_bridge import qos
from smc_msg_bridge.image import image_to_rgb
from smc_msg_bridge.observation import observation_to_cloud
from smc_msg_bridge.params import declare_config
from smc_msg_bridge.runner import main_for
from smc_ros.colour_perception import ColourConfig, find_components
from smc_ros.observation import stamp_seconds


class PerceptionNode(Node):
    def __init__(self, name: str = 'perception_node', **kwargs):
        super().__init__(name, **kwargs)
        self.cfg = declare_config(self, ColourConfig, prefix='colour.')
        self.pub = self.create_publisher(PointCloud2, 'smc/observation', qos.SENSOR_PUB)
        self.create_subscription(Image, 'camera/image_raw', self._on_image, qos.IMAGE_SUB)
        self.frames = 0
        self.dropped = 0
        self.get_logger().info(f'colour components: {self.cfg.hue_bins} hue classes, '
                               f'min area {self.cfg.min_area:.4f} of the image')

    def _on_image(self, msg: Image):
        try:
            rgb = image_to_rgb(msg)
        except ValueError as exc:
            self.dropped += 1
            self.get_logger().warning(f'dropped image ({self.dropped} so far): {exc}',
                                      throttle_duration_sec=2.0)
            return
        stamp = stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)
        obs = find_components(rgb, self.cfg, stamp)
        self.pub.publish(observation_to_cloud(obs, msg.header))
        self.frames += 1


main = main_for(PerceptionNode)

if __name__ == '__main__':
    main()
