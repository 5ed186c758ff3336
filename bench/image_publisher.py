"""Bench helper: publish W x H rgb8 images at RATE Hz for SECONDS, stamped with system time."""

import sys
import time

import numpy as np
import rclpy
from sensor_msgs.msg import Image

from smc_msg_bridge import qos
from smc_msg_bridge.image import array_to_image


def main():
    w, h = int(sys.argv[1]), int(sys.argv[2])
    rate, seconds = float(sys.argv[3]), float(sys.argv[4])
    rclpy.init()
    node = rclpy.create_node('bench_image_publisher')
    pub = node.create_publisher(Image, 'bench/image', qos.IMAGE_PUB)
    img = np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)
    deadline = time.monotonic() + 20.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)

    def tick():
        pub.publish(array_to_image(img, 'rgb8', node.get_clock().now().to_msg(), 'cam'))

    node.create_timer(1.0 / rate, tick)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.01)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == '__main__':
    main()
