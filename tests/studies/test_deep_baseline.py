"""Study 1's deep baseline (stable-baselines3 DQN on the same world, primitives and perceived
features): the environment keeps Gymnasium's contract and the study's start poses, and a
study runs it beside the SMDP. Needs the baselines extra (make test-baselines)."""

import csv

import numpy as np
import pytest

pytest.importorskip('stable_baselines3')
pytest.importorskip('gymnasium')

from smc_ros.studies.deep_baseline import make_env  # noqa: E402
from smc_ros.studies.protocol import StudyConfig  # noqa: E402
from smc_ros.studies.runner import run_study  # noqa: E402


@pytest.mark.parametrize('observation', ['features', 'image'])
def test_the_environment_keeps_gymnasiums_contract_and_the_studys_starts(observation):
    from gymnasium.utils.env_checker import check_env
    env = make_env(3, StudyConfig(time_limit=2.0), observation)
    try:
        check_env(env, skip_render_check=True)
        o, _ = env.reset(seed=3)
        assert env.run == 1
        assert env.observation_space.contains(o)
        # episode r of seed 3 starts where the study's run r does: world seed 3000 + r - 1
        assert env.world.robot_pose() == pytest.approx(_start_pose(3000 + env.run - 1))
        done, steps = False, 0
        while not done:
            o, r, term, trunc, _ = env.step(0)
            done, steps = term or trunc, steps + 1
        assert steps == 4 and env.records[-1]['time_to_goal_s'] == pytest.approx(2.0)
    finally:
        env.close()


def _start_pose(world_seed):
    from smc_sim import PioneerWorld, WorldConfig
    w = PioneerWorld(WorldConfig(control_dt=0.1))
    try:
        _, info = w.reset(seed=world_seed)
        return info['robot_pose']
    finally:
        w.close()


def test_the_features_are_what_the_smdp_senses():
    env = make_env(0, StudyConfig(time_limit=5.0), 'features')
    try:
        for _ in range(3):
            o, _ = env.reset()
            v, x, y, h = o
            assert v in (0.0, 1.0) and h in (0.0, 1.0)
            assert (x == -1.0 and y == -1.0) if v == 0 else (0 <= x <= 1 and 0 <= y <= 1)
    finally:
        env.close()


def test_a_study_runs_the_dqn_beside_the_smdp(tmp_path):
    summary = run_study('ch4-study1', 1, str(tmp_path), StudyConfig(runs=3, time_limit=4.0),
                        workers=2, policies=('smdp', 'dqn'))
    with open(tmp_path / 'runs.csv') as f:
        rows = list(csv.DictReader(f))
    assert [(r['policy'], r['run']) for r in rows] == \
        [('smdp', '1'), ('smdp', '2'), ('smdp', '3'), ('dqn', '1'), ('dqn', '2'), ('dqn', '3')]
    assert all(0 < float(r['time_to_goal_s']) <= 4.0 + 1e-6 for r in rows)
    assert set(summary['policies']) == {'smdp', 'dqn'}
    assert np.isfinite(summary['policies']['dqn']['median_time_runs_first5_s'])
    assert (tmp_path / 'sample_efficiency.png').stat().st_size > 10_000
