"""The deep model-free baseline of study 1: a DQN from stable-baselines3 on the same world,
the same motor primitives and the same perceived features as the SMDP learner (or, as a
second variant, the camera image). An optional extra: ``pip install ".[baselines]"``
(stable-baselines3, gymnasium, torch; on these machines ``pip install torch==2.13.0`` first
takes a CPU build from the local disk).

:class:`PerceivedEnv` is a Gymnasium environment over :class:`smc_sim.PioneerWorld`:

* an action is one of the motor primitives, held for ``hold`` seconds (0.5 s: five camera
  periods; [choice] the SMDP's epochs last 0.1-6 s, a fixed step is what DQN needs);
* the observation is what the SMDP learner's states are made of, (v, x, y, h) of
  ``smc_ros.models.agent.sense`` (x, y = -1 with nothing in view), from the same colour
  perception on the same rendered image; with ``observation='image'`` it is the camera image
  at 64 x 48 and the beam;
* the reward is 1 when the beam is broken (the episode ends there), else 0; the discount per
  step is 0.96 ** hold, the SMDP's 0.96 per second;
* episode r of seed k starts from world seed 1000 k + r - 1, the start poses every policy
  of the study meets, and lasts at most the study's time limit.

Learning runs for as many episodes as the study has runs (a callback stops it); every
episode is a row of ``runs.csv`` scored from ground truth as the other policies' runs are
(:class:`~.protocol.Scorer`). The DQN settings are SB3's with the sizes scaled to a budget
of 200 runs (``DQN_SETTINGS``): a reasoned setting, not a tuned one.

A job trains on one thread (``torch.set_num_threads(1)``) [choice]: the study runner
already runs one job per core, and torch's default of one thread per core made each
gradient step of the image variant's CNN 5x slower with two jobs on two cores (31 ms
against 162 ms a step of 64 images, measured on this 2-core machine under load).
"""

import math

import numpy as np

from ..models.agent import sense
from ..models.exploration import default_primitives
from ..perception.colour import ColourConfig, find_components
from .protocol import Job, JobResult, RunRecord, Scorer, world_config

HOLD_S = 0.5
IMAGE_SHAPE = (48, 64, 3)
DQN_SETTINGS = dict(learning_rate=5e-4, buffer_size=50_000, learning_starts=1000,
                    batch_size=64, train_freq=4, target_update_interval=1000,
                    exploration_fraction=0.2, exploration_final_eps=0.05)


MISSING = ('the deep baseline (policies dqn, dqn_image) needs the baselines extra: pip '
           'install torch==2.13.0 && pip install ".[baselines]"')


def available() -> bool:
    """True when the extra (stable-baselines3 and gymnasium) is installed."""
    try:
        import gymnasium  # noqa: F401
        import stable_baselines3  # noqa: F401
    except ImportError:
        return False
    return True


def _require():
    if not available():
        raise RuntimeError(MISSING)


def make_env(seed: int, study, observation: str = 'features', hold: float = HOLD_S):
    """A :class:`PerceivedEnv` for ``seed`` under ``study`` (a StudyConfig)."""
    _require()
    import gymnasium
    from gymnasium import spaces

    from smc_sim import PioneerWorld

    if observation not in ('features', 'image'):
        raise ValueError(f"observation must be 'features' or 'image', got {observation!r}")
    if not (hold > 0 and math.isfinite(hold)):
        raise ValueError(f'hold must be a positive number of seconds, got {hold}')

    job_seed_ = seed

    class PerceivedEnv(gymnasium.Env):
        metadata = {'render_modes': []}

        def __init__(self):
            self.study = study
            self.world = PioneerWorld(world_config(study))
            self.colour = ColourConfig()
            self.primitives = default_primitives()
            self.action_space = spaces.Discrete(len(self.primitives))
            if observation == 'features':
                self.observation_space = spaces.Box(
                    np.array([0, -1, -1, 0], np.float32), np.ones(4, np.float32))
            else:
                self.observation_space = spaces.Dict({
                    'image': spaces.Box(0, 255, IMAGE_SHAPE, np.uint8),
                    'beam': spaces.Box(0.0, 1.0, (1,), np.float32)})
            self.periods = max(1, round(hold * study.camera_rate))
            self.records = []
            self.base_seed, self.run = job_seed_, 0
            self._obs = self._info = None
            self._scorer = None
            self._t = 0.0

        def _observe(self):
            beam = bool(self._obs['beam'])
            if observation == 'image':
                import cv2
                small = cv2.resize(self._obs['image'], IMAGE_SHAPE[1::-1],
                                   interpolation=cv2.INTER_AREA)
                return {'image': small, 'beam': np.array([float(beam)], np.float32)}
            c = find_components(self._obs['image'], self.colour, stamp=self._t)
            v, x, y, h = sense(c, beam)
            return np.array([v, x if v else -1.0, y if v else -1.0, h], np.float32)

        def reset(self, seed=None, options=None):
            # episode r after reset(seed=k) starts from world seed 1000 k + r - 1, as run r
            # of the study's seed k does (SB3 passes the model's seed at the first reset)
            super().reset(seed=seed)
            if seed is not None:
                self.base_seed, self.run = int(seed), 0
            self.run += 1
            fixed = {'scene_seed': self.base_seed} if study.scene == 'fixed' else None
            self._obs, self._info = self.world.reset(seed=1000 * self.base_seed + self.run - 1,
                                                     options=fixed)
            self._scorer = Scorer(1.0 / study.camera_rate)
            self._t = 0.0
            return self._observe(), {}

        def step(self, action):
            prim = self.primitives[int(action)]
            reached = False
            for _ in range(self.periods):
                self._obs, _, _, _, self._info = self.world.step((prim.v, prim.omega))
                self._t = self._info['sim_time']
                self._scorer.sample(self._t, 'marker' in self._info['in_view'],
                                    'marker' in self._info['contacts'])
                if self._obs['beam']:
                    reached = True
                    break
                if self._t >= study.time_limit - 1e-9:
                    break
            truncated = not reached and self._t >= study.time_limit - 1e-9
            if reached or truncated:
                self.records.append(dict(
                    run=self.run, time_to_goal_s=round(min(self._t, study.time_limit), 3),
                    reached=int(reached), collisions=self._scorer.collisions,
                    time_in_view_s=round(self._scorer.in_view_s, 3),
                    beam_by=(self._info.get('beam_broken_by') or '') if reached else ''))
            return self._observe(), float(reached), reached, truncated, {}

        def close(self):
            self.world.close()

    return PerceivedEnv()


def run_job(job: Job, progress=None) -> JobResult:
    """One seed of the deep baseline: DQN learning over ``job.study.runs`` episodes; a row
    per episode."""
    _require()
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback
    import torch

    torch.set_num_threads(1)          # one job per core (module doc)

    observation = 'image' if job.policy == 'dqn_image' else 'features'
    env = make_env(job.seed, job.study, observation)
    runs = job.study.runs

    class Stop(BaseCallback):
        seen = 0

        def _on_step(self) -> bool:
            while self.seen < len(env.records):
                self.seen += 1
                if progress is not None:
                    progress()
            return len(env.records) < runs

    steps = runs * int(math.ceil(job.study.time_limit / HOLD_S)) + 1
    try:
        model = DQN('MlpPolicy' if observation == 'features' else 'MultiInputPolicy', env,
                    gamma=0.96 ** HOLD_S, seed=job.seed, device='cpu', verbose=0,
                    policy_kwargs=dict(net_arch=[64, 64]) if observation == 'features'
                    else None, **DQN_SETTINGS)
        model.learn(total_timesteps=steps, callback=Stop())
    finally:
        env.close()
    rows = [RunRecord(job.seed, job.policy, r['run'], r['time_to_goal_s'], r['reached'],
                      r['collisions'], r['time_in_view_s'], 0, 0, beam_by=r['beam_by'])
            for r in env.records[:runs]]
    return JobResult(rows, [], {})
