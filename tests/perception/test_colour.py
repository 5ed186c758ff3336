"""Colour components (thesis Ch.4/5 features) on synthetic and simulated images."""

import numpy as np
import pytest

from smc_ros.perception.colour import ColourConfig, find_components


def _scene():
    img = np.full((120, 160, 3), 110, np.uint8)                # grey, unsaturated
    img[80:100, 30:50] = (230, 20, 20)                          # red blob, 400 px
    img[10:20, 120:150] = (20, 40, 230)                         # blue blob, 300 px
    return img


def test_finds_coloured_components_largest_first():
    obs = find_components(_scene(), stamp=3.0)
    assert obs.stamp == 3.0 and len(obs.components) == 2
    red, blue = obs.components
    assert red.label == 0 and (red.hue < 10 or red.hue > 350)
    assert red.u == pytest.approx(40 / 160, abs=0.01)
    assert red.v == pytest.approx(90 / 120, abs=0.01)
    assert red.area == pytest.approx(400 / (160 * 120), rel=0.05)
    assert red.bbox_w == pytest.approx(20 / 160) and red.bbox_h == pytest.approx(20 / 120)
    assert 200 < blue.hue < 250 and blue.label != red.label
    assert obs.largest(label=blue.label) is blue


def test_grey_scene_and_specks_give_nothing():
    img = np.full((120, 160, 3), 110, np.uint8)
    img[5, 5] = (255, 0, 0)                                     # one pixel: below min area
    assert find_components(img).components == ()


def test_perception_refuses_non_images():
    with pytest.raises(ValueError, match='H x W x 3 uint8'):
        find_components(np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError, match='hue_bins must be in'):
        ColourConfig(hue_bins=1)


def test_perceives_the_simulated_marker():
    from smc_sim import PioneerWorld, WorldConfig
    w = PioneerWorld(WorldConfig())
    try:
        ahead = {'robot_pose': (0, 0, 0), 'objects': {'marker': (1.0, 0)}}
        obs, _ = w.reset(seed=0, options=ahead)
        comps = find_components(obs['image']).components
        assert len(comps) == 1 and comps[0].label == 0
        assert comps[0].u == pytest.approx(0.5, abs=0.05)
        obs, _ = w.reset(seed=0, options={'robot_pose': (0, 0, 0), 'objects': {'marker': (-1, 0)}})
        assert find_components(obs['image']).components == ()
    finally:
        w.close()


def test_a_blur_keeps_a_noisy_darker_marker_whole_and_in_place():
    rng = np.random.default_rng(4)
    img = np.full((120, 160, 3), 110, np.uint8)
    img[50:70, 70:86] = (230, 20, 20)                            # the marker, 320 px
    clean = find_components(img).components[0]
    hits, shifts = 0, []
    for _ in range(20):
        noisy = np.clip(img * 0.7 + rng.normal(0, 20, img.shape), 0, 255).astype(np.uint8)
        raw = [c for c in find_components(noisy).components if c.label == 0]
        blurred = [c for c in find_components(noisy, ColourConfig(blur_px=3)).components
                   if c.label == 0]
        hits += len(blurred) == 1
        shifts.append(np.hypot(blurred[0].u - clean.u, blurred[0].v - clean.v))
        assert len(raw) >= 1
    assert hits == 20 and max(shifts) < 0.01
    with pytest.raises(ValueError, match='odd'):
        ColourConfig(blur_px=4)
