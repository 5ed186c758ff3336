"""What 'ros2 run smc_ros <node>' needs from the install, and import-name hygiene."""

import os
import subprocess
import sys

import pytest

PREFIX = sys.prefix
NODES = ('sim_node', 'perception_node', 'learner_node', 'demo')


def test_package_is_registered_in_the_ament_index():
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    os.environ['AMENT_PREFIX_PATH'] = PREFIX
    assert os.path.realpath(get_package_prefix('smc_ros')) == os.path.realpath(PREFIX)
    share = get_package_share_directory('smc_ros')
    assert os.path.isfile(os.path.join(share, 'package.xml'))
    assert os.path.isfile(os.path.join(share, 'config', 'sim.yaml'))
    assert os.path.isfile(os.path.join(share, 'launch', 'sim.launch.py'))


@pytest.mark.parametrize('exe', NODES)
def test_one_executable_per_node_in_lib(exe):
    path = os.path.join(PREFIX, 'lib', 'smc_ros', exe)
    assert os.path.isfile(path) and os.access(path, os.X_OK)


def test_executable_starts_its_node_as_ros2_run_would(tmp_path):
    # what 'ros2 run smc_ros sim_node --ros-args ...' executes: the file in lib/smc_ros,
    # here with a bad parameter so it starts, declares its parameters, and refuses fast
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path), ROS_DOMAIN_ID='99',
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PATH='/usr/bin:/bin')
    out = subprocess.run([os.path.join(PREFIX, 'lib', 'smc_ros', 'sim_node'), '--ros-args',
                          '-p', 'camera_rate:=0.0'], env=env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    assert 'camera_rate' in out.stderr and 'sim_node' in out.stderr


def test_import_names_do_not_shadow_generic_packages():
    import smc_msg_bridge
    import smc_sim
    assert smc_sim.__file__.startswith(PREFIX) and smc_msg_bridge.__file__.startswith(PREFIX)
    for generic in ('sim', 'msg_bridge'):
        code = ('import importlib.util, sys; '
                f'sys.exit(importlib.util.find_spec("{generic}") is not None)')
        assert subprocess.run([sys.executable, '-c', code], cwd='/').returncode == 0
