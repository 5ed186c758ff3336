"""The foundation demo: sim, perception and learner nodes in one process on one executor.

Every message still crosses real ROS 2 topics (intra-process through the DDS layer). Runs
for ``--duration`` simulated seconds, then writes a run directory::

    RUN/demo.log         what happened, with the rclpy node logs in RUN/ros_log/
    RUN/trajectory.csv   t, true pose, odometry, command, beam, marker in view, per 0.1 s
    RUN/trajectory.png   the path in the arena (true and dead-reckoned), objects, beam breaks
    RUN/camera.png       camera frames over the run with the colour components found
    RUN/summary.json     counts and rates (frames, observations, commands, distance, ...)
    RUN/model.sqlite     the learned model (every decision epoch committed as it happened;
                         with ``--model FILE``, a copy of FILE learning on)
"""

import argparse
import csv
from dataclasses import astuple, dataclass, fields
import datetime
import json
import logging
import math
import os
import sys
import time


def _parse(argv):
    ap = argparse.ArgumentParser(prog='smc-ros demo', description=__doc__.split('\n')[0])
    ap.add_argument('--duration', type=float, default=60.0, help='simulated seconds (60)')
    ap.add_argument('--out', default='runs', help='parent folder of the run directory')
    ap.add_argument('--params-file', '--params', dest='params', default=None,
                    help='ROS 2 parameter file (config/sim.yaml); --params is the old spelling')
    ap.add_argument('--seed', type=int, default=None, help='override sim and learner seeds')
    ap.add_argument('--real-time-factor', type=float, default=1.0,
                    help='simulated seconds per wall second (1.0)')
    ap.add_argument('--camera-rate', type=float, default=None,
                    help='camera frames per simulated second (default: the parameter '
                    "file's); a model learned by a study acts best at the study's rate (10)")
    ap.add_argument('--model', default=None,
                    help='start from this learned model (a copy goes to RUN/model.sqlite, '
                    "the file itself is not changed), e.g. a study's models/*.sqlite")
    args = ap.parse_args(argv)
    if args.model is not None and not os.path.isfile(args.model):
        ap.error(f'--model {args.model}: no such file')
    if not (args.duration > 0 and math.isfinite(args.duration)):
        ap.error(f'--duration must be a positive number of seconds, got {args.duration}')
    return args


def find_params(explicit):
    """The parameter file: explicit, else the source tree's, else the installed share's."""
    if explicit:
        if not os.path.isfile(explicit):
            raise SystemExit(f'parameter file not found: {explicit}')
        return explicit
    candidates = [os.path.join(os.getcwd(), 'config', 'sim.yaml'),
                  os.path.join(sys.prefix, 'share', 'smc_ros', 'config', 'sim.yaml')]
    for c in candidates:
        if os.path.isfile(c):
            return c
    raise SystemExit(f'no config/sim.yaml found (looked in {candidates}); pass --params-file')


@dataclass(frozen=True)
class Sample:
    """One row of ``trajectory.csv``: the world every 0.1 s of simulated time."""

    t: float
    x: float                   # true pose in the arena frame (m, m, rad)
    y: float
    yaw: float
    odom_x: float              # the odometry the sim publishes (starts at 0, 0, 0)
    odom_y: float
    odom_yaw: float
    cmd_v: float               # the command the base is executing (m/s, rad/s)
    cmd_omega: float
    beam_broken: int
    marker_in_view: int
    action: str                # the learner's current motor primitive


class Recorder:
    """What the demo keeps while the loop runs: samples, camera frames, beam breaks."""

    SAMPLE_PERIOD = 0.1
    FRAMES = 8

    def __init__(self, world, perception_cfg, duration):
        self.world, self.perception_cfg = world, perception_cfg
        self.start_pose = world.robot_pose()
        self.objects_start = world.object_positions()
        self.samples, self.frames, self.captions = [], [], []
        self._next_sample, self._next_frame = 0.0, 0.0
        self._frame_every = duration / self.FRAMES
        self.first_goal_s = None       # simulated s when the beam was first broken

    def tick(self, action_name: str) -> None:
        from smc_ros.perception.colour import find_components
        world, t = self.world, self.world.sim_time
        if t >= self._next_sample:
            self._next_sample += self.SAMPLE_PERIOD
            x, y, yaw = world.robot_pose()
            o = world.odometry
            beam = int(world.beam())
            if beam and self.first_goal_s is None:
                self.first_goal_s = round(t, 3)
            self.samples.append(Sample(round(t, 3), x, y, yaw, o.x, o.y, o.yaw,
                                       *world.command, beam,
                                       int('marker' in world.in_view()), action_name))
        if t >= self._next_frame:
            self._next_frame += self._frame_every
            img = world.render()
            comps = find_components(img, self.perception_cfg).components
            self.frames.append(img)
            big = comps[0] if comps else None
            self.captions.append(f't={t:.0f}s ' + (
                f'{len(comps)} comp., largest hue {big.hue:.0f} at ({big.u:.2f}, {big.v:.2f})'
                if big else 'nothing coloured'))

    def true_xy(self):
        import numpy as np
        return np.array([(s.x, s.y) for s in self.samples]).reshape(-1, 2)

    def beam_xy(self):
        return [(s.x, s.y) for s in self.samples if s.beam_broken]

    def distance_m(self) -> float:
        import numpy as np
        xy = self.true_xy()
        return float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0

    def fraction(self, name) -> float:
        return sum(getattr(s, name) for s in self.samples) / len(self.samples) \
            if self.samples else 0.0


def summarise(sim, perception, learner, recorder, wall_s) -> dict:
    """summary.json: counts and rates of the run."""
    world, agent = sim.world, learner.agent
    return {
        'simulated_s': round(world.sim_time, 3),
        'wall_s': round(wall_s, 3),
        'arena': sim.world_cfg.arena,
        'camera_frames': sim.frames,
        'camera_rate_hz': round(sim.frames / max(world.sim_time, 1e-9), 3),
        'observations': perception.frames,
        'images_dropped': perception.dropped,
        'commands_refused': sim.bad_commands,
        'decisions': learner.decisions,
        'epochs': agent.epochs if agent else None,
        'states': agent.model_size()[0] if agent else None,
        'links': agent.model_size()[1] if agent else None,
        'goals_reached': agent.goals_reached if agent else None,
        'first_goal_s': recorder.first_goal_s,
        'distance_m': round(recorder.distance_m(), 3),
        'beam_broken_fraction': round(recorder.fraction('beam_broken'), 4),
        'marker_in_view_fraction': round(recorder.fraction('marker_in_view'), 4),
        'odometry_drift_m': None,
    }


def write_run(run, summary, recorder, sim, learner) -> None:
    """trajectory.csv, trajectory.png, camera.png and summary.json in the run directory."""
    import numpy as np

    from smc_ros.studies import demo_plots
    if recorder.samples:
        odom = demo_plots.odom_in_arena(
            recorder.start_pose, [(s.odom_x, s.odom_y, s.odom_yaw) for s in recorder.samples])
        true_xy = recorder.true_xy()
        summary['odometry_drift_m'] = round(float(np.hypot(*(odom[-1] - true_xy[-1]))), 4)
        with open(os.path.join(run, 'trajectory.csv'), 'w', newline='') as f:
            w = csv.writer(f)
            w.writerow([fd.name for fd in fields(Sample)])
            w.writerows(astuple(s) for s in recorder.samples)
        demo_plots.trajectory_figure(
            os.path.join(run, 'trajectory.png'), sim.world.layout.half_size, true_xy, odom,
            recorder.objects_start, sim.world.object_positions(), recorder.beam_xy(),
            title=f'{sim.world_cfg.arena}: {summary["simulated_s"]:.0f} s, '
            f'{learner.lcfg.policy} learner')
        demo_plots.camera_sheet(os.path.join(run, 'camera.png'), recorder.frames,
                                recorder.captions)
    with open(os.path.join(run, 'summary.json'), 'w') as f:
        json.dump(summary, f, indent=2)


def _logger(run):
    log = logging.getLogger('smc_ros.demo')
    log.setLevel(logging.INFO)
    for h in (logging.FileHandler(os.path.join(run, 'demo.log')), logging.StreamHandler()):
        h.setFormatter(logging.Formatter('%(asctime)s %(message)s'))
        log.addHandler(h)
    return log


def main(argv=None):
    args = _parse(argv)
    params = find_params(args.params)
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    run = os.path.abspath(os.path.join(args.out, f'demo-{stamp}'))
    os.makedirs(run, exist_ok=True)
    os.environ.setdefault('ROS_LOG_DIR', os.path.join(run, 'ros_log'))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    log = _logger(run)

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from smc_ros.nodes.learner_node import LearnerNode
    from smc_ros.nodes.perception_node import PerceptionNode
    from smc_sim.node import SimNode

    # without rclpy's SIGINT handler: Ctrl-C raises KeyboardInterrupt with the context still
    # valid, so the learner can send its zero twist before the nodes go
    rclpy.init(args=['--ros-args', '--params-file', params],
               signal_handler_options=SignalHandlerOptions.NO)
    overrides = [Parameter('real_time_factor', value=float(args.real_time_factor))]
    if args.camera_rate is not None:
        overrides.append(Parameter('camera_rate', value=float(args.camera_rate)))
    seeds = [] if args.seed is None else [Parameter('seed', value=int(args.seed))]
    learner_seed = [] if args.seed is None else [Parameter('learner.seed', value=int(args.seed))]
    log.info(f'run directory {run}; parameters {params}; {args.duration:.0f} s simulated')
    sim = SimNode(parameter_overrides=overrides + seeds)
    perception = PerceptionNode()
    model_file = os.path.join(run, 'model.sqlite')
    if args.model:
        import shutil
        shutil.copyfile(args.model, model_file)
        log.info(f'starting from the learned model {args.model} (copied to {model_file})')
    model = [Parameter('model_path', value=model_file)]
    learner = LearnerNode(parameter_overrides=learner_seed + model)
    executor = SingleThreadedExecutor()
    for n in (sim, perception, learner):
        executor.add_node(n)

    world = sim.world
    recorder = Recorder(world, perception.cfg, args.duration)
    wall0 = time.monotonic()
    next_progress = 10.0
    try:
        while world.sim_time < args.duration and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
            recorder.tick(learner.action.name if learner.action else 'stop')
            if world.sim_time >= next_progress:
                next_progress += 10.0
                log.info(f'{world.sim_time:5.1f} s simulated ({time.monotonic() - wall0:.1f} s '
                         f'wall): {sim.frames} frames, {perception.frames} observations, action '
                         f'{recorder.samples[-1].action if recorder.samples else "stop"}')
    except KeyboardInterrupt:
        log.info('interrupted: writing what was recorded')
    finally:
        learner.on_shutdown()
        summary = summarise(sim, perception, learner, recorder, time.monotonic() - wall0)
        write_run(run, summary, recorder, sim, learner)
        log.info('summary: ' + json.dumps(summary))
        log.info(f'wrote {run}')
        for n in (learner, perception, sim):
            n.destroy_node()
        rclpy.try_shutdown()
    return run


if __name__ == '__main__':
    main()
