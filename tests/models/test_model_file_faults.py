"""The model file under faults: killed while being created, odd paths, read-only files."""

import os
import random
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from smc_ros.models.model_store import ModelFileError, ModelStore, read_links

ACTIONS = ('forward', 'backward', 'rotate_left', 'rotate_right')

# a learner's first moments: create the file, then commit epochs as fast as it can
_CHILD = r"""
import sys
from smc_ros.models.experience_graph import ExperienceGraph, Prototype
from smc_ros.models.model_store import ModelStore
store, graph = ModelStore.open(sys.argv[1], %r, 0.05)
print('open', flush=True)
k = store.num_epochs()
for i in range(10 ** 6):
    s = graph.add_state(Prototype(1, (i %% 97) / 97, 0.5, 0))
    link = graph.record(0, 0, s, 0.1)
    k += 1
    store.commit_epoch(graph, link, k, 0.1 * k, 1, 0.1)
""" % (ACTIONS,)


def test_a_kill_at_any_moment_of_creation_leaves_a_usable_file(tmp_path):
    rng = random.Random(5)
    for trial in range(20):
        path = str(tmp_path / f'model{trial}.sqlite')
        child = subprocess.Popen([sys.executable, '-c', _CHILD, path],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        # the interpreter starts in ~50-100 ms: kills land before, during and after creation
        time.sleep(rng.uniform(0.02, 0.4))
        child.send_signal(signal.SIGKILL)
        child.wait(10)
        store, graph = ModelStore.open(path, ACTIONS, 0.05)   # never refused
        links = read_links(path)
        assert store.num_epochs() >= 0 and len(links) <= store.num_epochs() + 1
        store.close()
        assert not [f for f in os.listdir(tmp_path) if '.creating-' in f]


def test_a_blank_sqlite_file_from_an_interrupted_creation_is_built_afresh(tmp_path):
    path = str(tmp_path / 'm.sqlite')
    conn = sqlite3.connect(path)          # what an older version left when killed early:
    conn.execute('PRAGMA journal_mode=WAL')     # a 4096 B file with no table
    conn.close()
    assert os.path.getsize(path) > 0
    store, graph = ModelStore.open(path, ACTIONS, 0.05)
    assert graph.num_states == 0 and store.num_epochs() == 0
    store.close()


def test_a_directory_or_a_missing_folder_is_refused_by_name(tmp_path):
    with pytest.raises(ModelFileError, match='is a directory'):
        ModelStore.open(str(tmp_path), ACTIONS, 0.05)
    with pytest.raises(ModelFileError, match='does not exist'):
        ModelStore.open(str(tmp_path / 'no' / 'm.sqlite'), ACTIONS, 0.05)


def test_a_read_only_model_is_refused_at_open_not_at_the_first_epoch(tmp_path):
    path = tmp_path / 'm.sqlite'
    store, _ = ModelStore.open(str(path), ACTIONS, 0.05)
    store.close()
    before = path.read_bytes()
    if os.geteuid() == 0:       # root writes through file modes: make the file immutable
        subprocess.run(['chattr', '+i', str(path)], check=True)
    else:
        os.chmod(path, 0o444)
    try:
        with pytest.raises(ModelFileError, match='cannot be written'):
            ModelStore.open(str(path), ACTIONS, 0.05)
    finally:
        if os.geteuid() == 0:
            subprocess.run(['chattr', '-i', str(path)], check=True)
    assert path.read_bytes() == before
