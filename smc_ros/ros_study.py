"""The Ch.4 studies through the ROS nodes (the "ROS path").

The sim, perception and learner nodes run in this process on one executor, and every
observation and command crosses their topics, as in the field. Between runs the world is
re-placed through :meth:`SimNode.reset_world` (the clock carries on) and the learner starts
a new episode with its model kept. Scoring reads the simulator's ground truth, as on the
fast path, and rows have the same columns. The sim runs ``real_time_factor`` times faster
than the wall clock; the learner's durations come from message stamps, so its model does
not depend on that factor.
"""

import os
import shutil
import sys
import time

from .experiments import GOAL_STUDY1, GOAL_STUDY2, GOAL_STUDY3, policies_of


def _learner_params(policy, goal, seed, model_path):
    from rclpy.parameter import Parameter
    learner_policy = {'smdp_fresh': 'smdp', 'smdp_reused': 'smdp'}.get(policy, policy)
    params = [Parameter('learner.policy', value=learner_policy),
              Parameter('learner.seed', value=int(seed)),
              Parameter('goal.kind', value=goal.kind), Parameter('goal.x', value=goal.x),
              Parameter('goal.y', value=goal.y), Parameter('goal.radius', value=goal.radius),
              Parameter('goal.reward', value=goal.reward),
              Parameter('goal_pause', value=3600.0),
              Parameter('model_path', value=model_path or '')]
    if goal.kind == 'avoid':
        params.append(Parameter('learner.q_untried', value=0.0))
    return params


def run_study_ros(study_name, seeds, out_dir, study, real_time_factor=4.0, first_seed=0,
                  log=print):
    """Run the study through the nodes; return the rows (as the fast path's)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from smc_sim.node import SimNode

    from .nodes.learner_node import LearnerNode
    from .nodes.perception_node import PerceptionNode

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    models = os.path.join(out_dir, 'models')
    os.makedirs(models, exist_ok=True)
    goal = {'ch4-study1': GOAL_STUDY1, 'ch4-study2': GOAL_STUDY2,
            'ch4-study3': GOAL_STUDY3}[study_name]
    rows = []
    rclpy.init(args=['--ros-args', '-p', 'use_sim_time:=true'])
    sim = SimNode(parameter_overrides=[
        Parameter('use_sim_time', value=False),
        Parameter('real_time_factor', value=float(real_time_factor)),
        Parameter('camera_rate', value=float(study.camera_rate)),
        Parameter('world.arena', value=study.arena)])
    perception = PerceptionNode()
    executor = SingleThreadedExecutor()
    executor.add_node(sim)
    executor.add_node(perception)
    try:
        for seed in range(first_seed, first_seed + seeds):
            for policy in policies_of(study_name):
                plan = [(policy, goal, None)]
                if policy == 'smdp' and study_name == 'ch4-study1':
                    plan = [(policy, goal, os.path.join(models, f'ros-study1-seed{seed}.sqlite'))]
                if policy == 'smdp_reused':
                    pre = os.path.join(models, f'ros-study2-pretrain-seed{seed}.sqlite')
                    reused = os.path.join(models, f'ros-study2-reused-seed{seed}.sqlite')
                    plan = [('pretrain', GOAL_STUDY1, pre), (policy, goal, reused)]
                for label, g, path in plan:
                    if path and os.path.exists(path):
                        os.remove(path)
                    if label == 'smdp_reused':
                        shutil.copyfile(plan[0][2], path)
                    learner = LearnerNode(parameter_overrides=_learner_params(
                        'smdp' if label == 'pretrain' else label, g, seed, path))
                    executor.add_node(learner)
                    try:
                        for r in range(study.runs):
                            m = _episode(executor, sim, learner, 1000 * seed + r, study,
                                         stop_at_goal=g.terminal)
                            if label != 'pretrain':
                                rows.append({'seed': seed, 'policy': label, 'run': r + 1, **m})
                            log(f'{study_name} seed {seed} {label} run {r + 1}: {m}')
                    finally:
                        executor.remove_node(learner)
                        learner.destroy_node()
    finally:
        for n in (perception, sim):
            executor.remove_node(n)
            n.destroy_node()
        rclpy.try_shutdown()
    return rows


def _episode(executor, sim, learner, world_seed, study, stop_at_goal=True) -> dict:
    sim.reset_world(world_seed)
    agent = learner.agent
    agent.reset_episode()
    learner.action = None
    world = sim.world
    dt_sample, next_sample = 0.1, 0.1
    in_view, collisions, touching = 0.0, 0, False
    wall_limit = time.monotonic() + 10.0 + 3.0 * study.time_limit / sim.cfg.real_time_factor
    while world.sim_time < study.time_limit and time.monotonic() < wall_limit:
        executor.spin_once(timeout_sec=0.05)
        if stop_at_goal and agent.at_goal:
            break
        if world.sim_time >= next_sample:
            next_sample += dt_sample
            if 'marker' in world.in_view():
                in_view += dt_sample
            now = 'marker' in world.contacts()
            collisions += int(now and not touching)
            touching = now
    if time.monotonic() >= wall_limit:
        print(f'run {world_seed}: the simulation fell behind the wall-clock limit',
              file=sys.stderr)
    reached = bool(stop_at_goal and agent.at_goal)
    return {'time_to_goal_s': round(min(world.sim_time, study.time_limit), 3),
            'reached': int(reached), 'collisions': collisions,
            'time_in_view_s': round(in_view, 3), 'states': agent.graph.num_states,
            'links': agent.graph.num_links}
