"""The ROS path: a study through the sim, perception and learner nodes.

The three nodes run in this process on one executor, and every observation and command
crosses their topics, as in the field. Between runs the world is re-placed through
:meth:`SimNode.reset_world` (the clock carries on) and the learner starts a new episode with
its model kept; each stage is a new learner node with the stage's parameters. The sim runs
``real_time_factor`` times faster than the wall clock; the learner's durations come from
message stamps, so its model does not depend on that factor. Runs, stages and scoring are
``protocol``'s, as on the fast path; jobs run one after another (one ROS graph).
"""

import os
import sys
import time
from typing import Optional

from .protocol import SCENE_FAST_ONLY, Job, Stage, run_job, world_config

PREFIX = 'ros-'            # model files of this path: models/ros-study1-seed0.sqlite, ...


def learner_parameters(stage: Stage, model_path: Optional[str]) -> list:
    """The learner node's parameter overrides for a stage."""
    from rclpy.parameter import Parameter
    goal, cfg = stage.goal, stage.learner
    return [Parameter('learner.policy', value=cfg.policy),
            Parameter('learner.seed', value=int(cfg.seed)),
            Parameter('learner.q_untried', value=float(cfg.q_untried)),
            Parameter('learner.alpha', value=float(cfg.alpha)),
            Parameter('learner.trace_lambda', value=float(cfg.trace_lambda)),
            Parameter('learner.epsilon', value=float(cfg.epsilon)),
            Parameter('learner.model', value=cfg.model),
            Parameter('learner.arbitration', value=cfg.arbitration),
            Parameter('learner.bootstrap', value=cfg.bootstrap),
            Parameter('goal.kind', value=goal.kind), Parameter('goal.x', value=goal.x),
            Parameter('goal.y', value=goal.y), Parameter('goal.radius', value=goal.radius),
            Parameter('goal.reward', value=goal.reward),
            Parameter('goal_pause', value=3600.0),
            Parameter('model_path', value=model_path or '')]


class RosPath:
    """The nodes on one executor (:class:`protocol.RunPath`); ``with RosPath(...) as p``."""

    def __init__(self, study, real_time_factor=4.0):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter

        from smc_sim.node import SimNode

        from ..nodes.perception_node import PerceptionNode
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self.study = study
        rclpy.init(args=['--ros-args', '-p', 'use_sim_time:=true'])
        world = world_config(study)
        self.sim = SimNode(parameter_overrides=[
            Parameter('use_sim_time', value=False),
            Parameter('real_time_factor', value=float(real_time_factor)),
            Parameter('camera_rate', value=float(study.camera_rate)),
            Parameter('world.arena', value=study.arena),
            Parameter('world.start', value=study.start),
            Parameter('world.start_distance', value=list(study.start_distance)),
            Parameter('world.auto_exposure', value=world.auto_exposure),
            Parameter('world.white_balance_jitter', value=world.white_balance_jitter)])
        self.perception = PerceptionNode()
        self.executor = SingleThreadedExecutor()
        for n in (self.sim, self.perception):
            self.executor.add_node(n)
        self.learner = self.agent = None
        self._wall_limit = 0.0
        self._world_seed = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def begin_stage(self, job: Job, stage: Stage, model_path: Optional[str]) -> None:
        from ..nodes.learner_node import LearnerNode
        if (stage.arena or job.study.arena) != self.study.arena:
            raise ValueError(f'stage {stage.label} runs in {stage.arena}, the sim node in '
                             f'{self.study.arena}: run this study on the fast path')
        self.learner = LearnerNode(parameter_overrides=learner_parameters(stage, model_path))
        self.executor.add_node(self.learner)
        self.agent = self.learner.agent

    def end_stage(self) -> None:
        if self.learner is not None:
            self.executor.remove_node(self.learner)
            self.learner.destroy_node()
            self.learner = None

    def reset(self, world_seed: int, scene_seed: Optional[int] = None) -> None:
        if scene_seed is not None:
            raise ValueError(SCENE_FAST_ONLY)
        self.sim.reset_world(world_seed)
        self.agent.reset_episode()
        self.learner.action = None
        self._world_seed = world_seed
        self._wall_limit = (time.monotonic() + 10.0
                            + 3.0 * self.study.time_limit / self.sim.cfg.real_time_factor)

    def decide(self, t: float) -> None:
        pass                   # the learner node decides in its own callbacks

    def advance(self) -> float:
        self.executor.spin_once(timeout_sec=0.05)
        return self.sim.world.sim_time

    def truth(self) -> tuple:
        world = self.sim.world
        return 'marker' in world.in_view(), 'marker' in world.contacts()

    def marker_bearing(self) -> Optional[float]:
        world = self.sim.world
        if 'marker' not in world.in_view():
            return None
        return world.bearing_to('marker')

    def view_label(self) -> str:
        return self.sim.world.view_label()

    def beam_broken_by(self) -> str:
        return self.sim.world.beam_broken_by() or ''

    def component_objects(self) -> dict:
        from .fast_path import component_objects
        return component_objects(self.study.arena, self.perception.cfg)

    def expired(self) -> bool:
        if time.monotonic() < self._wall_limit:
            return False
        print(f'run {self._world_seed}: the simulation fell behind the wall-clock limit',
              file=sys.stderr)
        return True

    def after_run(self) -> None:
        pass                   # the learner node commits every decision epoch itself

    def close(self) -> None:
        import rclpy
        self.end_stage()
        for n in (self.perception, self.sim):
            self.executor.remove_node(n)
            n.destroy_node()
        rclpy.try_shutdown()


def run_jobs_ros(jobs, study, real_time_factor=4.0, progress=None, on_done=None) -> list:
    """Every job through the nodes, one after another; their :class:`JobResult` in order;
    ``on_done(job, result)`` as each one ends."""
    results = []
    with RosPath(study, real_time_factor) as path:
        for job in jobs:
            results.append(run_job(job, path, prefix=PREFIX, progress=progress))
            if on_done is not None:
                on_done(job, results[-1])
    return results
