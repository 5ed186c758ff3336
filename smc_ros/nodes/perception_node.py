"""Perception node: camera images -> observations.

``mode: colour`` (default) publishes the colour components of each image on
``smc/observation``; ``mode: appearance`` publishes MSER/ORB features quantised to
vocabulary words (the C matcher) on ``smc/words``, with the vocabulary file given by
``vocabulary``; ``mode: both`` does both. Fields of both PointCloud2 topics are in
``smc_msg_bridge.observation`` and docs/topics.md. ``smc/debug_image`` (rgb8) shows the
components (boxes) and words (circles) when something subscribes to it. Every output
carries the image's header. A malformed image is dropped, counted and logged (throttled);
frames that never arrived are counted from the gaps in the stamps; ``/diagnostics`` (1 Hz)
reports both. Images are subscribed reliable by default (``image_reliability``): best-effort
loses most large frames between processes.
"""

from dataclasses import dataclass
import time

import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import Image, PointCloud2

from smc_msg_bridge import qos
from smc_msg_bridge.graph import status_message
from smc_msg_bridge.image import array_to_image, image_to_rgb
from smc_msg_bridge.observation import (
    appearance_to_cloud,
    colours_to_cloud,
    observation_to_cloud,
)
from smc_msg_bridge.params import declare_config
from smc_msg_bridge.runner import main_for
from smc_ros.config import spec, validate_fields
from smc_ros.perception.appearance import ORB_PATCH, AppearanceConfig, AppearancePerception
from smc_ros.perception.colour import ColourConfig, find_components
from smc_ros.perception.frame_gaps import FrameGaps
from smc_ros.perception.observation import stamp_seconds


@dataclass(frozen=True)
class PerceptionNodeConfig:
    mode: str = spec('colour', 'colour, appearance or both',
                     choices=('colour', 'appearance', 'both'))
    vocabulary: str = spec('', 'vocabulary file (.npz) for the appearance mode')
    image_reliability: str = spec('reliable', 'camera/image_raw subscription: reliable (no '
                                  'large frame lost in transport) or best_effort',
                                  choices=('reliable', 'best_effort'))
    image_queue: int = spec(5, 'camera/image_raw subscription depth (frames)', 1, 100)

    def __post_init__(self):
        validate_fields(self)
        if self.mode != 'colour' and not self.vocabulary:
            raise ValueError(f'mode {self.mode!r} needs a vocabulary file (parameter '
                             f'vocabulary); make one with smc-ros train-vocabulary')


class PerceptionNode(Node):
    def __init__(self, name: str = 'perception_node', **kwargs):
        super().__init__(name, **kwargs)
        self.ncfg = declare_config(self, PerceptionNodeConfig)
        self.cfg = declare_config(self, ColourConfig, prefix='colour.')
        acfg = declare_config(self, AppearanceConfig, prefix='appearance.')
        self.appearance = (AppearancePerception(self.ncfg.vocabulary, acfg)
                           if self.ncfg.mode != 'colour' else None)
        self.pub = self.create_publisher(PointCloud2, 'smc/observation', qos.SENSOR_PUB)
        # smc/words exists only where words are made (appearance or both)
        self.pub_words = (self.create_publisher(PointCloud2, 'smc/words', qos.SENSOR_PUB)
                          if self.appearance is not None else None)
        # and beside them the near floor's colours, for learner.evidence_localiser: colour
        self.pub_colours = (self.create_publisher(PointCloud2, 'smc/floor_colours',
                                                  qos.SENSOR_PUB)
                            if self.appearance is not None else None)
        self.pub_debug = self.create_publisher(Image, 'smc/debug_image', qos.IMAGE_PUB)
        image_qos = qos.image_sub(self.ncfg.image_reliability, self.ncfg.image_queue)
        self.create_subscription(Image, 'camera/image_raw', self._on_image, image_qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(1.0, self._publish_diagnostics)
        self.frames = 0
        self.dropped = 0
        self.gaps = FrameGaps()
        self.frame_ms = 0.0
        what = f'colour components ({self.cfg.hue_bins} hue classes)'
        if self.appearance is not None:
            kp = self.appearance.keypoints       # the vocabulary's, as its file records
            span = (f', regions spanning more than {kp.max_span:g} of the image dropped'
                    if kp.max_span < 1.0 else '')
            if kp.border == 'pad':
                span += ', described to the image edge (the border padded)'
            if kp.patch != ORB_PATCH:
                span += f', ORB patch {kp.patch} px'
            what = (f'appearance words ({self.appearance.vocabulary_size} words from '
                    f'{self.ncfg.vocabulary}, keypoints at the region {kp.keypoint}{span})'
                    + ('' if self.ncfg.mode == 'appearance' else f' and {what}'))
        self.get_logger().info(f'perceiving {what}; images {qos.describe(image_qos)}')

    def _on_image(self, msg: Image):
        t0 = time.perf_counter()
        try:
            rgb = image_to_rgb(msg)
        except ValueError as exc:
            self.dropped += 1
            self.get_logger().warning(f'dropped image ({self.dropped} so far): {exc}',
                                      throttle_duration_sec=2.0)
            return
        stamp = stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)
        lost = self.gaps.add(stamp)
        if lost:
            self.get_logger().warning(f'{lost} camera frame(s) never arrived before the one '
                                      f'stamped {stamp:.3f} ({self.gaps.lost} so far, from '
                                      f'stamp gaps)', throttle_duration_sec=2.0)
        colour = words = None
        if self.ncfg.mode != 'appearance':
            colour = find_components(rgb, self.cfg, stamp)
            self.pub.publish(observation_to_cloud(colour, msg.header))
        if self.appearance is not None:
            words = self.appearance.observe(rgb, stamp)
            if words.colours is not None:     # first: the learner pairs words with them
                self.pub_colours.publish(colours_to_cloud(words.colours, msg.header,
                                                          words.colour_classes))
            self.pub_words.publish(appearance_to_cloud(words, msg.header))
        self.frames += 1
        self.frame_ms = (time.perf_counter() - t0) * 1e3
        if self.pub_debug.get_subscription_count():
            self.pub_debug.publish(array_to_image(debug_image(rgb, colour, words), 'rgb8',
                                                  msg.header.stamp, msg.header.frame_id))


    def _publish_diagnostics(self):
        """1 Hz: frames perceived, dropped (malformed), lost before arrival (stamp gaps)."""
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        bad = self.dropped or self.gaps.lost
        arr.status = [status_message(
            f'{self.get_name()}: perception',
            {'frames': self.frames, 'dropped': self.dropped, 'lost': self.gaps.lost,
             'frame_ms': f'{self.frame_ms:.3f}',
             'period_s': f'{self.gaps.period:.4f}' if self.gaps.period else '-'},
            DiagnosticStatus.WARN if bad else DiagnosticStatus.OK)]
        self.pub_diag.publish(arr)


def debug_image(rgb, colour=None, words=None):
    """The image with colour components boxed and appearance words circled."""
    out = rgb.copy()
    h, w = out.shape[:2]
    if words is not None:
        for u, v, s, q in zip(words.u, words.v, words.size, words.words):
            colour_q = tuple(int(c) for c in ((q * 67) % 256, (q * 151) % 256, (q * 29) % 256))
            cv2.circle(out, (int(u * w), int(v * h)), max(2, int(s * w / 2)), colour_q, 1)
    if colour is not None:
        for c in colour.components:
            x0, y0 = int((c.u - c.bbox_w / 2) * w), int((c.v - c.bbox_h / 2) * h)
            x1, y1 = int((c.u + c.bbox_w / 2) * w), int((c.v + c.bbox_h / 2) * h)
            cv2.rectangle(out, (x0, y0), (x1, y1), (255, 255, 0), 1)
    return out


main = main_for(PerceptionNode)

if __name__ == '__main__':
    main()
