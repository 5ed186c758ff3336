"""The foundation demo: sim, perception and learner nodes in one process on one executor.

Every message still crosses real ROS 2 topics (intra-process through the DDS layer). Runs
for ``--duration`` simulated seconds, then writes a run directory::

    RUN/demo.log         what happened, with the rclpy node logs in RUN/ros_log/
    RUN/trajectory.csv   t, true pose, odometry, command, beam, marker in view, per 0.1 s
    RUN/trajectory.png   the path in the arena (true and dead-reckoned), objects, beam breaks
    RUN/camera.png       camera frames over the run with the colour components found
    RUN/summary.json     counts and rates (frames, observations, commands, distance, ...)
    RUN/model.sqlite     the learned model (every decision epoch committed as it happened)
"""

import argparse
import csv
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
    ap.add_argument('--params', default=None, help='ROS 2 parameter file (config/sim.yaml)')
    ap.add_argument('--seed', type=int, default=None, help='override sim and learner seeds')
    ap.add_argument('--real-time-factor', type=float, default=1.0,
                    help='simulated seconds per wall second (1.0)')
    args = ap.parse_args(argv)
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
    raise SystemExit(f'no config/sim.yaml found (looked in {candidates}); pass --params')


def main(argv=None):
    args = _parse(argv)
    params = find_params(args.params)
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    run = os.path.abspath(os.path.join(args.out, f'demo-{stamp}'))
    os.makedirs(run, exist_ok=True)
    os.environ.setdefault('ROS_LOG_DIR', os.path.join(run, 'ros_log'))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    log = logging.getLogger('smc_ros.demo')
    log.setLevel(logging.INFO)
    for h in (logging.FileHandler(os.path.join(run, 'demo.log')), logging.StreamHandler()):
        h.setFormatter(logging.Formatter('%(asctime)s %(message)s'))
        log.addHandler(h)

    import numpy as np
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from smc_ros import plots
    from smc_ros.colour_perception import find_components
    from smc_ros.nodes.learner_node import LearnerNode
    from smc_ros.nodes.perception_node import PerceptionNode
    from smc_sim.node import SimNode

    ros_args = ['--ros-args', '--params-file', params]
    rclpy.init(args=ros_args)
    overrides = [Parameter('real_time_factor', value=float(args.real_time_factor))]
    seeds = [] if args.seed is None else [Parameter('seed', value=int(args.seed))]
    learner_seed = [] if args.seed is None else [Parameter('learner.seed', value=int(args.seed))]
    log.info(f'run directory {run}; parameters {params}; {args.duration:.0f} s simulated')
    sim = SimNode(parameter_overrides=overrides + seeds)
    perception = PerceptionNode()
    model = [Parameter('model_path', value=os.path.join(run, 'model.sqlite'))]
    learner = LearnerNode(parameter_overrides=learner_seed + model)
    executor = SingleThreadedExecutor()
    for n in (sim, perception, learner):
        executor.add_node(n)

    world = sim.world
    start_pose = world.robot_pose()
    objects_start = world.object_positions()
    rows, frames, captions, beam_xy = [], [], [], []
    next_sample, next_frame = 0.0, 0.0
    frame_every = args.duration / 8.0
    wall0 = time.monotonic()
    next_progress = 10.0
    try:
        while world.sim_time < args.duration and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
            t = world.sim_time
            if t >= next_sample:
                next_sample += 0.1
                x, y, yaw = world.robot_pose()
                o = world.odometry
                beam = world.beam()
                view = world.in_view()
                action = learner.action.name if learner.action else 'stop'
                rows.append([round(t, 3), x, y, yaw, o.x, o.y, o.yaw, *world.command,
                             int(beam), int('marker' in view), action])
                if beam:
                    beam_xy.append((x, y))
            if t >= next_frame:
                next_frame += frame_every
                img = world.render()
                comps = find_components(img, perception.cfg).components
                frames.append(img)
                big = comps[0] if comps else None
                captions.append(f't={t:.0f}s ' + (f'{len(comps)} comp., largest hue '
                                                  f'{big.hue:.0f} at ({big.u:.2f}, {big.v:.2f})'
                                                  if big else 'nothing coloured'))
            if t >= next_progress:
                next_progress += 10.0
                log.info(f'{t:5.1f} s simulated ({time.monotonic() - wall0:.1f} s wall): '
                         f'{sim.frames} frames, {perception.frames} observations, action '
                         f'{rows[-1][-1]}')
    except KeyboardInterrupt:
        log.info('interrupted: writing what was recorded')
    finally:
        learner.on_shutdown()
        objects_end = world.object_positions()
        summary = {
            'simulated_s': round(world.sim_time, 3),
            'wall_s': round(time.monotonic() - wall0, 3),
            'arena': sim.world_cfg.arena,
            'camera_frames': sim.frames,
            'camera_rate_hz': round(sim.frames / max(world.sim_time, 1e-9), 3),
            'observations': perception.frames,
            'images_dropped': perception.dropped,
            'commands_refused': sim.bad_commands,
            'decisions': learner.decisions,
            'epochs': learner.agent.epochs if learner.agent else None,
            'states': learner.agent.graph.num_states if learner.agent else None,
            'links': learner.agent.graph.num_links if learner.agent else None,
            'goals_reached': learner.agent.goals_reached if learner.agent else None,
            'distance_m': round(float(np.sum(np.hypot(*np.diff(np.array(
                [r[1:3] for r in rows]), axis=0).T))) if len(rows) > 1 else 0.0, 3),
            'beam_broken_fraction': round(float(np.mean([r[9] for r in rows])), 4)
            if rows else 0.0,
            'marker_in_view_fraction': round(float(np.mean([r[10] for r in rows])), 4)
            if rows else 0.0,
            'odometry_drift_m': None,
        }
        if rows:
            odom = plots.odom_in_arena(start_pose, [r[4:7] for r in rows])
            true_xy = np.array([r[1:3] for r in rows])
            summary['odometry_drift_m'] = round(float(np.hypot(*(odom[-1] - true_xy[-1]))), 4)
            with open(os.path.join(run, 'trajectory.csv'), 'w', newline='') as f:
                w = csv.writer(f)
                w.writerow(['t', 'x', 'y', 'yaw', 'odom_x', 'odom_y', 'odom_yaw', 'cmd_v',
                            'cmd_omega', 'beam_broken', 'marker_in_view', 'action'])
                w.writerows(rows)
            plots.trajectory_figure(
                os.path.join(run, 'trajectory.png'), world.layout.half_size, true_xy, odom,
                objects_start, objects_end, beam_xy,
                title=f'{sim.world_cfg.arena}: {summary["simulated_s"]:.0f} s, '
                f'{learner.lcfg.policy} learner')
            plots.camera_sheet(os.path.join(run, 'camera.png'), frames, captions)
        with open(os.path.join(run, 'summary.json'), 'w') as f:
            json.dump(summary, f, indent=2)
        log.info('summary: ' + json.dumps(summary))
        log.info(f'wrote {run}')
        for n in (learner, perception, sim):
            n.destroy_node()
        rclpy.try_shutdown()
    return run


if __name__ == '__main__':
    main()
