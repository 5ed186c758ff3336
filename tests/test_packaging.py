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
    for launch in ('sim.launch.py', 'robot.launch.py', 'replay.launch.py'):
        path = os.path.join(share, 'launch', launch)
        assert os.path.isfile(path), launch
        with open(path) as f:
            compile(f.read(), path, 'exec')          # at least valid Python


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


def test_the_rviz_config_subscribes_to_what_the_nodes_publish_with_compatible_qos():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    import yaml

    from smc_msg_bridge import qos
    from smc_ros.nodes.learner_node import GRAPH_QOS
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(repo, 'config', 'smc.rviz')) as f:
        cfg = yaml.safe_load(f)
    published = {'/smc/graph': GRAPH_QOS, '/camera/image_raw': qos.IMAGE_PUB,
                 '/smc/debug_image': qos.IMAGE_PUB, '/odom': qos.SENSOR_PUB}
    topics = {}
    for d in cfg['Visualization Manager']['Displays']:
        if 'Topic' in d:
            topics[d['Topic']['Value']] = d['Topic']
    assert set(topics) == set(published)
    for name, sub in topics.items():
        pub = published[name]
        # a reliable subscriber needs a reliable publisher; transient local needs the same
        if sub['Reliability Policy'] == 'Reliable':
            assert pub.reliability == ReliabilityPolicy.RELIABLE, name
        if sub['Durability Policy'] == 'Transient Local':
            assert pub.durability == DurabilityPolicy.TRANSIENT_LOCAL, name
    assert cfg['Visualization Manager']['Global Options']['Fixed Frame'] == 'odom'
