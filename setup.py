"""Build for both pip (``pip install .``) and colcon (ament_python on a ROS 2 install).

Metadata and dependencies are in pyproject.toml. Here: the three import packages mapped
from their folders (``sim/`` installs as ``smc_sim``, ``msg_bridge/`` as ``smc_msg_bridge``,
so neither can shadow another package), and the data files that make ``ros2 run smc_ros
<node>`` work: the ament index marker, package.xml, config, launch files, and one
executable per node in ``lib/smc_ros``. Paths are relative to this file, since colcon
builds out of tree.
"""

from glob import glob
import os
import platform

from setuptools import Extension, setup

HERE = os.path.dirname(os.path.abspath(__file__))
PKG = 'smc_ros'


def rel(pattern):
    return sorted(os.path.relpath(p, HERE) for p in glob(os.path.join(HERE, pattern)))


FLAGS = ['-O3', '-Wall', '-Wextra', '-std=c11']
if platform.machine() in ('x86_64', 'AMD64'):
    FLAGS.append('-mpopcnt')      # hardware popcount for the Hamming distances

# the core's C hot loops, each beside the Python that wraps it; smc_ros/buffer_checks.h
# holds the boundary checks both share
EXTENSIONS = [('perception', '_bow'), ('models', '_planner')]
PACKAGES = ['smc_ros', 'smc_ros.perception', 'smc_ros.models', 'smc_ros.studies',
            'smc_ros.nodes']

setup(
    ext_modules=[Extension(f'smc_ros.{sub}.{name}', sources=[os.path.relpath(
        os.path.join(HERE, 'smc_ros', sub, f'{name}.c'), os.getcwd())],
        include_dirs=[os.path.relpath(os.path.join(HERE, 'smc_ros'), os.getcwd())],
        depends=[os.path.relpath(os.path.join(HERE, 'smc_ros', 'buffer_checks.h'), os.getcwd())],
        extra_compile_args=FLAGS) for sub, name in EXTENSIONS],
    packages=PACKAGES + ['smc_sim', 'smc_msg_bridge'],
    package_dir={**{p: p.replace('.', '/') for p in PACKAGES}, 'smc_sim': 'sim',
                 'smc_msg_bridge': 'msg_bridge'},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PKG]),
        ('share/' + PKG, ['package.xml']),
        ('share/' + PKG + '/config', rel('config/*.yaml') + rel('config/*.rviz')),
        ('share/' + PKG + '/launch', rel('launch/*.launch.py')),
        ('lib/' + PKG, rel('scripts/*')),
    ],
    zip_safe=False,
)
