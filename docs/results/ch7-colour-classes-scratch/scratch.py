"""Scratch (docs/studies.md, "Ch.7: the colour localiser under a camera left on auto"):
class schemes for the floor colours, scored on rendered frames as the median balance was.

For each world seed 0-29 (natural arena, close start 0.45-0.75 m) two frames: at the start
and after 1.5 s forward at 0.15 m/s, each kept if the marker covers at least 50 pixels.
Per scheme and camera: the marker's class histogram against itself in the other frames
(mean overlap, the sum of minima, over pairs of frames of different seeds), the
marker's mean histogram against the rest of each image's, and one seed's two frames
against each other (the marker as it grows in the view on the approach). Run from the repo root:
    PYTHONPATH=. .venv/bin/python docs/results/ch7-colour-classes-scratch/scratch.py
"""
import itertools
import json

import numpy as np

from smc_ros.perception.floor_colour import colour_classes
from smc_sim import PioneerWorld, WorldConfig

CLASSES = 64


def chroma_classes(rgb, dark=24):
    """8 x 8 bins of (r, g) = (R, G) / (R + G + B), which no exposure moves; a pixel whose
    brightest channel is below ``dark`` has no reliable chromaticity: class 63."""
    x = rgb.astype(np.float32)
    s = x.sum(axis=2) + 1e-6
    r = np.minimum((x[..., 0] / s * 8).astype(np.int32), 7)
    g = np.minimum((x[..., 1] / s * 8).astype(np.int32), 7)
    cls = r * 8 + g
    cls[x.max(axis=2) < dark] = 63
    return cls


def chroma_grey_classes(rgb):
    """chroma after each channel's median is scaled to the common level (grey world by the
    median): the white balance taken out, then the exposure."""
    x = rgb.astype(np.float32)
    med = np.maximum(np.median(x.reshape(-1, 3), axis=0), 1.0)
    return chroma_classes(np.clip(x * (med.mean() / med), 0, 255).astype(np.uint8))


SCHEMES = {
    'rgb': lambda im: colour_classes(im),
    'rgb_median': lambda im: colour_classes(im, 'median'),
    'chroma': chroma_classes,
    'chroma_median': chroma_grey_classes,
}


def frames(auto):
    cfg = WorldConfig(arena='natural', start='marker_ahead', start_distance=(0.45, 0.75),
                      auto_exposure=auto, white_balance_jitter=0.15 if auto else 0.0)
    world = PioneerWorld(cfg)
    out = []
    try:
        for seed in range(30):
            obs, _ = world.reset(seed=seed)
            mid = world._bodies['marker']
            for k in range(2):
                if k:
                    world.set_command(0.15, 0.0)
                    world.advance(1.5)
                    world.set_command(0.0, 0.0)
                    obs = {'image': world.render()}
                mask = (world._last_mask & ((1 << 24) - 1)) == mid
                if mask.sum() >= 50:
                    out.append((seed, obs['image'], mask))
    finally:
        world.close()
    return out


def hist(cls, mask):
    h = np.bincount(cls[mask], minlength=CLASSES).astype(float)
    return h / max(h.sum(), 1.0)


def score(fr, scheme):
    f = SCHEMES[scheme]
    mk, rest = [], []
    for seed, im, mask in fr:
        cls = f(im)
        mk.append((seed, hist(cls, mask)))
        rest.append(hist(cls, ~mask))
    self_ov = [np.minimum(a, b).sum() for (sa, a), (sb, b) in itertools.combinations(mk, 2)
               if sa != sb]
    mean_mk = np.mean([h for _, h in mk], axis=0)
    rest_ov = [np.minimum(mean_mk, r).sum() for r in rest]
    # one seed's two frames, 0.2 m apart on the approach: the marker's own classes as it
    # grows in the view (the frames that teach the goal's colours are of this kind)
    near_ov = [np.minimum(a, b).sum() for (sa, a), (sb, b) in zip(mk, mk[1:]) if sa == sb]
    return (round(float(np.mean(self_ov)), 3), round(float(np.mean(rest_ov)), 3),
            round(float(np.mean(near_ov)), 3))


if __name__ == '__main__':
    fixed, auto = frames(False), frames(True)
    rows = []
    for scheme in SCHEMES:
        row = {'scheme': scheme, 'frames': [len(fixed), len(auto)],
               'fixed': score(fixed, scheme), 'auto': score(auto, scheme)}
        # the same frames under the two cameras, class by class (the pixels that agree)
        agree = [float(np.mean(SCHEMES[scheme](a[1]) == SCHEMES[scheme](b[1])))
                 for a, b in zip(fixed, auto) if a[0] == b[0]]
        row['classes_kept_fixed_to_auto'] = round(float(np.mean(agree)), 3)
        rows.append(row)
        print(json.dumps(row))
