"""Colour components from an RGB image: the perception of the thesis's Ch.4/5 studies.

No object is named in advance: every saturated region is reported, classed by hue into
``hue_bins`` equal sectors (class 0 centred on red), so the learner decides from experience
which of them matter (docs/algorithms.md section 5: HSV threshold, morphological opening,
connected components). Grey floor and walls have low saturation and produce nothing.

A real camera's noise splits a region into several and moves its centroid by about the
state radius (Gaussian noise of 20/255 on a 30% darker image: the marker split in 14 of 30
views, centroid off by 0.054 on average); ``blur_px: 3`` removes both (0 splits, 0.001).
The simulator's images are clean, so the studies run without it (``blur_px: 1``);
``config/robot.yaml`` turns it on.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from ..config import spec, validate_fields
from .observation import ColourComponent, ColourObservation, f32


@dataclass(frozen=True)
class ColourConfig:
    hue_bins: int = spec(12, 'hue classes (equal sectors, class 0 centred on red)', 2, 60)
    min_saturation: float = spec(0.45, 'minimum saturation of a coloured pixel', 0.0, 1.0)
    min_value: float = spec(0.2, 'minimum brightness of a coloured pixel', 0.0, 1.0)
    min_area: float = spec(0.001, 'minimum component area (fraction of the image)', 0.0, 1.0)
    max_components: int = spec(16, 'components reported per image, largest first', 1, 1000)
    opening_px: int = spec(3, 'morphological opening kernel (px, 1 = none)', 1, 31)
    blur_px: int = spec(1, 'Gaussian blur before thresholding (odd kernel, px; 1 = none); 3 '
                        'for a real, noisy camera', 1, 31)

    def __post_init__(self):
        validate_fields(self)
        if self.blur_px % 2 == 0:
            raise ValueError(f'blur_px must be odd, got {self.blur_px}')


def hue_class(hue_deg, hue_bins: int):
    """The hue class (0..hue_bins-1, class 0 centred on red) of hues in degrees."""
    sector = 360.0 / hue_bins
    return (np.floor((np.asarray(hue_deg) + sector / 2.0) / sector).astype(np.int32)) % hue_bins


def find_components(rgb: np.ndarray, config: ColourConfig = ColourConfig(),
                    stamp: float = 0.0) -> ColourObservation:
    """Every saturated connected region of ``rgb`` (H x W x 3 uint8), largest first.

    Values are rounded to float32, the precision of ``smc/observation``.
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f'expected an H x W x 3 uint8 RGB image, got {rgb.dtype} {rgb.shape}')
    h, w = rgb.shape[:2]
    if h == 0 or w == 0:
        raise ValueError('image has zero size')
    rgb = np.ascontiguousarray(rgb)
    if config.blur_px > 1:          # sensor noise would split regions and move centroids
        rgb = cv2.GaussianBlur(rgb, (config.blur_px, config.blur_px), 0)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)   # H in [0, 180)
    hue_deg = hsv[:, :, 0].astype(np.float32) * 2.0
    coloured = (hsv[:, :, 1] >= config.min_saturation * 255.0) & \
               (hsv[:, :, 2] >= config.min_value * 255.0)
    classes = hue_class(hue_deg, config.hue_bins)
    kernel = np.ones((config.opening_px, config.opening_px), np.uint8)
    min_px = max(1, int(np.ceil(config.min_area * h * w)))
    found = []
    for label in np.unique(classes[coloured]):
        mask = (coloured & (classes == label)).astype(np.uint8)
        if config.opening_px > 1:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
        n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        for i in range(1, n):
            area = int(stats[i, cv2.CC_STAT_AREA])
            if area < min_px:
                continue
            pix = labels == i
            hues = np.deg2rad(hue_deg[pix])
            mean_hue = float(np.rad2deg(np.arctan2(np.sin(hues).mean(), np.cos(hues).mean())))
            found.append(ColourComponent(
                label=int(label), hue=f32(mean_hue % 360.0),
                saturation=f32(hsv[:, :, 1][pix].mean() / 255.0),
                value=f32(hsv[:, :, 2][pix].mean() / 255.0),
                u=f32((centroids[i, 0] + 0.5) / w), v=f32((centroids[i, 1] + 0.5) / h),
                area=f32(area / float(h * w)),
                bbox_w=f32(float(stats[i, cv2.CC_STAT_WIDTH]) / w),
                bbox_h=f32(float(stats[i, cv2.CC_STAT_HEIGHT]) / h)))
    found.sort(key=lambda c: -c.area)
    return ColourObservation(stamp=stamp, components=tuple(found[:config.max_components]))
