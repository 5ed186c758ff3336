"""The ROS-free core of the foundation: colour perception, exploration, configuration."""

import itertools

from conftest import CONFIG
import numpy as np
import pytest

from smc_ros.actions import primitives_from_lists
from smc_ros.colour_perception import ColourConfig, find_components
from smc_ros.config import from_params, load_node_params
from smc_ros.exploration import ExplorerConfig, HoldRandomPrimitive, InputWatchdog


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


def test_exploration_holds_each_primitive_then_switches_reproducibly():
    prims = ExplorerConfig().primitives()
    def trace(seed):
        pol = HoldRandomPrimitive(prims, 1.0, 2.0, seed)
        return [pol.act(t * 0.1).name for t in range(300)]
    a, b = trace(4), trace(4)
    assert a == b and a != trace(5)
    runs = [len(list(g)) for _, g in itertools.groupby(a)]
    assert set(a) == {p.name for p in prims}
    # consecutive holds of the same primitive may merge; a single hold lasts 1-2 s
    assert min(runs[:-1]) >= 10


def test_watchdog_reports_stale_inputs():
    wd = InputWatchdog(('observation', 'ir_bump'), 1.0)
    assert wd.stale(0.0) == ['observation', 'ir_bump']
    wd.seen('observation', 0.0)
    wd.seen('ir_bump', 0.5)
    assert wd.stale(0.9) == []
    assert wd.stale(1.2) == ['observation']


def test_primitive_lists_are_checked():
    with pytest.raises(ValueError, match='same length'):
        primitives_from_lists(['a', 'b'], [0.1], [0.0, 0.0])
    with pytest.raises(ValueError, match='unique'):
        primitives_from_lists(['a', 'a'], [0.1, 0.1], [0.0, 0.0])
    with pytest.raises(ValueError, match='hold_min'):
        ExplorerConfig(hold_min=3.0, hold_max=1.0)
    with pytest.raises(ValueError, match='primitive_v must be in'):
        ExplorerConfig(primitive_v=(0.1, 9.0, 0.0, 0.0))


def test_the_core_reads_the_nodes_parameter_file():
    params = load_node_params(CONFIG, 'learner_node')
    assert params['use_sim_time'] is True and params['rate'] == 10.0
    cfg = from_params(ExplorerConfig, params)
    assert cfg.rate == 10.0 and cfg.hold_max == 3.0
    colour = from_params(ColourConfig, load_node_params(CONFIG, 'perception_node'), 'colour.')
    assert colour.hue_bins == 12


def test_a_broken_parameter_file_is_a_clear_error(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('learner_node:\n  rate: 3\n')
    with pytest.raises(ValueError, match='no ros__parameters'):
        load_node_params(str(bad), 'learner_node')
