"""The code keeps the style the ROS linters expect (ruff, configured in pyproject.toml to
ament_flake8's 99 columns, single quotes, google import order)."""

import os
import shutil
import subprocess
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_ruff_is_clean():
    ruff = os.path.join(os.path.dirname(sys.executable), 'ruff')
    if not os.path.exists(ruff):
        ruff = shutil.which('ruff')
    if ruff is None:
        pytest.skip('ruff is not installed (pip install -e .[dev])')
    out = subprocess.run([ruff, 'check', 'smc_ros', 'sim', 'msg_bridge', 'tests', 'bench',
                          'launch', 'setup.py'], cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
