"""The core reads the nodes' ROS 2 parameter files into validated dataclasses."""

from conftest import CONFIG
import pytest

from smc_ros.config import from_params, load_node_params
from smc_ros.models.exploration import ExplorerConfig
from smc_ros.perception.colour import ColourConfig


def test_the_core_reads_a_nodes_parameter_file(tmp_path):
    # values that differ from every default, so only reading the file can produce them
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    use_sim_time: true\n    rate: 4.0\n'
                 'learner_node:\n  ros__parameters:\n    rate: 7\n    hold_max: 9.5\n'
                 '    primitive_names: [a, b]\n    primitive_v: [0.1, -0.1]\n'
                 '    primitive_omega: [0.0, 0.0]\n'
                 'perception_node:\n  ros__parameters:\n    colour:\n      hue_bins: 9\n')
    params = load_node_params(str(f), 'learner_node')
    assert params['use_sim_time'] is True and params['rate'] == 7      # node over /**
    cfg = from_params(ExplorerConfig, params)
    assert (cfg.rate, cfg.hold_max) == (7.0, 9.5) and isinstance(cfg.rate, float)
    assert [p.name for p in cfg.primitives()] == ['a', 'b']
    assert ExplorerConfig().rate != 7.0 and ExplorerConfig().hold_max != 9.5
    colour = from_params(ColourConfig, load_node_params(str(f), 'perception_node'), 'colour.')
    assert colour.hue_bins == 9 != ColourConfig().hue_bins
    assert load_node_params(str(f), 'sim_node')['rate'] == 4.0          # /** alone


def test_the_shipped_parameter_files_make_valid_configurations():
    for node, cls, prefix in (('learner_node', ExplorerConfig, ''),
                              ('perception_node', ColourConfig, 'colour.')):
        from_params(cls, load_node_params(CONFIG, node), prefix)    # raises if invalid


def test_a_broken_parameter_file_is_a_clear_error(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('learner_node:\n  rate: 3\n')
    with pytest.raises(ValueError, match='no ros__parameters'):
        load_node_params(str(bad), 'learner_node')
