"""The one-process demo: all three nodes on one executor, leaving a readable run directory."""

import csv
import json
import os
import subprocess
import sys

from conftest import CONFIG
import pytest

pytestmark = pytest.mark.ros


def test_demo_writes_its_run_directory(tmp_path, ros_env):
    from smc_ros.models.exploration import default_primitives
    from smc_ros.models.model_store import ModelStore, read_links
    # a learned model to start from (one link); the demo learns on in a copy
    given = str(tmp_path / 'learned.sqlite')
    store, g = ModelStore.open(given, [p.name for p in default_primitives()], 0.05)
    a, _ = g.state_for(1, 0.5, 0.5, 0)
    b, _ = g.state_for(0, float('nan'), float('nan'), 0)
    store.commit_epoch(g, g.record(a, 2, b, 1.5), 1, 1.0, 1, 1.5)
    store.close()
    before = open(given, 'rb').read()
    smc = os.path.join(os.path.dirname(sys.executable), 'smc-ros')
    out = subprocess.run([smc, 'demo', '--duration', '6', '--out', str(tmp_path),
                          '--params-file', CONFIG, '--seed', '3', '--model', given],
                         env=ros_env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    (run,) = [p for p in tmp_path.iterdir() if p.name.startswith('demo-')]
    for name in ('demo.log', 'trajectory.csv', 'trajectory.png', 'camera.png', 'summary.json'):
        assert (run / name).stat().st_size > 0, name
    summary = json.loads((run / 'summary.json').read_text())
    assert summary['simulated_s'] >= 6.0
    # every frame rendered crossed the topics to the perception node
    assert summary['camera_frames'] >= 80
    assert summary['observations'] >= summary['camera_frames'] - 2
    assert summary['images_dropped'] == 0
    with open(run / 'trajectory.csv') as f:
        rows = list(csv.DictReader(f))
    assert len(rows) >= 55
    # the learner's commands reached the robot: it moved
    assert summary['distance_m'] > 0.1 or len({r['action'] for r in rows}) > 1
    assert any(float(r['cmd_v']) != 0 or float(r['cmd_omega']) != 0 for r in rows)
    assert 'wrote' in (run / 'demo.log').read_text()
    # it went on from the given model, which is left as it was
    assert read_links(str(run / 'model.sqlite'))[(a, 2, b)][0] >= 1
    assert summary['epochs'] >= 1 and open(given, 'rb').read() == before


def test_demo_refuses_a_bad_duration(tmp_path):
    smc = os.path.join(os.path.dirname(sys.executable), 'smc-ros')
    out = subprocess.run([smc, 'demo', '--duration', 'nan', '--out', str(tmp_path)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and '--duration must be a positive' in out.stderr
    out = subprocess.run([smc, 'demo', '--model', str(tmp_path / 'none.sqlite'), '--out',
                          str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and 'no such file' in out.stderr
