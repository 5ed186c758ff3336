"""The core reads the nodes' ROS 2 parameter files into validated dataclasses."""

from conftest import CONFIG
import pytest

from smc_ros.config import from_params, load_node_params
from smc_ros.models.exploration import ExplorerConfig
from smc_ros.perception.colour import ColourConfig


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
