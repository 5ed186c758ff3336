"""The fast path: the world and the learner stepped in lock-step in one process.

Each step renders the camera, finds the colour components, calls ``agent.step`` with the
observation and the beam, and holds the chosen primitive for one camera period of
simulated time. The core objects are the ones the ROS nodes run
(``tests/nodes/test_learner_ros.py`` holds the two to the same decisions for the same
observation stream); no ROS graph is involved, so jobs run side by side in worker processes.
"""

from typing import Optional

from ..models.agent import WORD_MODELS
from ..models.distributed import open_learner
from ..models.exploration import default_primitives
from ..perception.colour import ColourConfig, find_components
from ..perception.observation import ros_time, stamp_seconds
from .label_control import label_agent
from .protocol import DEEP_POLICIES, Job, JobResult, Stage, run_job, world_config


class FastPath:
    """One world, reused by every stage and run of a job (:class:`protocol.RunPath`)."""

    def __init__(self, study):
        self._study = study
        self.world = self._world(study.arena)
        self.colour = ColourConfig()
        self.primitives = default_primitives()
        self.agent = self._store = self._appearance = None
        self._view_label = False
        self._obs = self._info = self._prim = None

    def _world(self, arena):
        from smc_sim import PioneerWorld
        return PioneerWorld(world_config(self._study, arena))

    def begin_stage(self, job: Job, stage: Stage, model_path: Optional[str]) -> None:
        arena = stage.arena or job.study.arena
        if arena != self.world.config.arena:
            self.world.close()
            self.world = self._world(arena)
        self._appearance = None
        self._view_label = stage.view_label
        if stage.view_label:       # the control: no perception, no model file
            self.agent, self._store = label_agent(self.primitives, stage.learner,
                                                  stage.goal), None
            return
        if stage.learner.model in WORD_MODELS:
            from ..perception.appearance import AppearanceConfig, AppearancePerception
            if not job.vocabulary:
                raise ValueError(f'learner.model {stage.learner.model} needs a vocabulary '
                                 f'file')
            self._appearance = AppearancePerception(
                job.vocabulary, AppearanceConfig(**dict(job.appearance)))
        self.agent, self._store = open_learner(
            self.primitives, stage.learner, stage.goal, model_path,
            vocabulary=self._appearance)

    def end_stage(self) -> None:
        if self._store is not None:
            self._store.close()
            self._store = None

    def reset(self, world_seed: int, scene_seed: Optional[int] = None) -> None:
        self._obs, self._info = self.world.reset(
            seed=world_seed, options=None if scene_seed is None else {'scene_seed': scene_seed})
        self.agent.reset_episode()

    def decide(self, t: float) -> None:
        if self._view_label:
            observation = self.world.view_label()
        elif self._appearance is not None:
            observation = self._appearance.observe(self._obs['image'], t)
        else:
            observation = find_components(self._obs['image'], self.colour, stamp=t)
        self._prim = self.agent.step(t, observation, self._obs['beam'])

    def advance(self) -> float:
        self._obs, _, _, _, self._info = self.world.step((self._prim.v, self._prim.omega))
        return stamp_seconds(*ros_time(self._info['sim_time']))   # as a ROS stamp carries it

    def truth(self) -> tuple:
        return 'marker' in self._info['in_view'], 'marker' in self._info['contacts']

    def marker_bearing(self) -> Optional[float]:
        if 'marker' not in self._info['in_view']:
            return None
        return self.world.bearing_to('marker')

    def view_label(self) -> str:
        return self._info['view_label']

    def beam_broken_by(self) -> str:
        return self._info.get('beam_broken_by') or ''

    def component_objects(self) -> dict:
        return component_objects(self.world.config.arena, self.colour)

    def expired(self) -> bool:
        return False

    def after_run(self) -> None:
        if self._store is not None:
            self._store.checkpoint()

    def close(self) -> None:
        self.end_stage()
        self.world.close()


def component_objects(arena: str, colour: ColourConfig = ColourConfig()) -> dict:
    """{component name: what it is in the arena} from the arena's paint (simulator truth,
    for scoring only: the learner never sees it). A class painted on several bodies names
    them all ('wall_0+wall_2')."""
    import colorsys

    from smc_sim import arenas

    from ..models.distributed import component_name
    from ..perception.colour import hue_class
    spec = arenas.layout(arena, 4.0)
    painted = [(f'wall_{i}', c) for i, c in enumerate(spec.wall_rgba)] + \
        [('floor', spec.floor_rgba)] + [(o.name, o.rgba) for o in spec.objects]
    out = {}
    for name, rgba in painted:
        h, s, v = colorsys.rgb_to_hsv(*rgba[:3])
        if s >= colour.min_saturation and v >= colour.min_value:
            k = component_name(int(hue_class(h * 360.0, colour.hue_bins)))
            out[k] = f'{out[k]}+{name}' if k in out else name
    return out


def run_fast_job(job: Job, progress=None) -> JobResult:
    """A whole job on a fresh world (what a worker process or a Dask worker runs)."""
    if job.policy in DEEP_POLICIES.get(job.study_name, ()):
        from .deep_baseline import run_job as run_deep_job
        return run_deep_job(job, progress=progress)
    path = FastPath(job.study)
    try:
        return run_job(job, path, progress=progress)
    finally:
        path.close()
