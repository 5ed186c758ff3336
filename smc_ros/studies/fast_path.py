"""The fast path: the world and the learner stepped in lock-step in one process.

Each step renders the camera, finds the colour components, calls ``agent.step`` with the
observation and the beam, and holds the chosen primitive for one camera period of
simulated time. The core objects are the ones the ROS nodes run
(``tests/nodes/test_learner_ros.py`` holds the two to the same decisions for the same
observation stream); no ROS graph is involved, so jobs run side by side in worker processes.
"""

from typing import Optional

from ..models.agent import make_agent
from ..models.exploration import default_primitives
from ..models.model_store import ModelStore
from ..perception.colour import ColourConfig, find_components
from ..perception.observation import ros_time, stamp_seconds
from .protocol import Job, JobResult, Stage, run_job


class FastPath:
    """One world, reused by every stage and run of a job (:class:`protocol.RunPath`)."""

    def __init__(self, study):
        from smc_sim import PioneerWorld, WorldConfig
        self.world = PioneerWorld(WorldConfig(arena=study.arena,
                                              control_dt=1.0 / study.camera_rate))
        self.colour = ColourConfig()
        self.primitives = default_primitives()
        self.agent = self._store = None
        self._obs = self._info = self._prim = None

    def begin_stage(self, job: Job, stage: Stage, model_path: Optional[str]) -> None:
        graph = None
        if model_path is not None:
            self._store, graph = ModelStore.open(model_path, [p.name for p in self.primitives],
                                                 stage.learner.r_state)
        self.agent = make_agent(self.primitives, stage.learner, stage.goal, graph=graph,
                                store=self._store)

    def end_stage(self) -> None:
        if self._store is not None:
            self._store.close()
            self._store = None

    def reset(self, world_seed: int) -> None:
        self._obs, self._info = self.world.reset(seed=world_seed)
        self.agent.reset_episode()

    def decide(self, t: float) -> None:
        observation = find_components(self._obs['image'], self.colour, stamp=t)
        self._prim = self.agent.step(t, observation, self._obs['beam'])

    def advance(self) -> float:
        self._obs, _, _, _, self._info = self.world.step((self._prim.v, self._prim.omega))
        return stamp_seconds(*ros_time(self._info['sim_time']))   # as a ROS stamp carries it

    def truth(self) -> tuple:
        return 'marker' in self._info['in_view'], 'marker' in self._info['contacts']

    def expired(self) -> bool:
        return False

    def after_run(self) -> None:
        if self._store is not None:
            self._store.checkpoint()

    def close(self) -> None:
        self.end_stage()
        self.world.close()


def run_fast_job(job: Job, progress=None) -> JobResult:
    """A whole job on a fresh world (what a worker process or a Dask worker runs)."""
    path = FastPath(job.study)
    try:
        return run_job(job, path, progress=progress)
    finally:
        path.close()
