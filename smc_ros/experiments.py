"""The thesis's Ch.4 studies, reproduced in simulation on the fast path.

The fast path steps the world and the learner in lock-step in one process: render, find
colour components, ``agent.step``, hold the primitive for one camera period. It uses the
same core objects as the ROS nodes (``tests/test_fast_path_matches_ros.py`` shows the two
make the same decisions for the same observation stream).

* ``ch4-study1``: reach the grasp position (goal: IR beam broken) over ``runs`` runs from
  an empty model; policies ``smdp``, ``qlearning`` and ``random`` from the same start poses.
* ``ch4-study2``: a second goal (marker centred low in the image: the pre-grasp view),
  learned from an empty model (``smdp_fresh``) against the study-1 model reopened from its
  SQLite file with the new goal (``smdp_reused``).
* ``ch4-study3``: avoidance (penalty on entering states with the marker in view or the
  beam broken; nothing terminal), ``smdp`` against ``random``; runs last the time limit.

Each seed is one whole study; run r of seed k starts from world seed ``1000 * k + r`` for
every policy. Ground truth (marker in view, contacts) is read from the world for scoring
only: the learners never see it.
"""

import csv
from dataclasses import dataclass, fields, replace
import json
import math
import os
import shutil
import sys
import time

import numpy as np

from .actions import primitives_from_lists
from .agent import LearnerConfig, make_agent
from .colour_perception import ColourConfig, find_components
from .config import spec, validate_fields
from .exploration import ExplorerConfig
from .model_store import ModelStore
from .observation import ros_time, stamp_seconds
from .planner import Goal

STUDIES = ('ch4-study1', 'ch4-study2', 'ch4-study3')
COLUMNS = ('seed', 'policy', 'run', 'time_to_goal_s', 'reached', 'collisions',
           'time_in_view_s', 'states', 'links')
GOAL_STUDY1 = Goal('beam')
GOAL_STUDY2 = Goal('marker_at', x=0.5, y=0.85, radius=0.12)
GOAL_STUDY3 = Goal('avoid', reward=-1.0)


@dataclass(frozen=True)
class StudyConfig:
    runs: int = spec(20, 'runs per study', 1, 10000)
    time_limit: float = spec(120.0, 'simulated seconds per run', 1.0, 36000.0)
    camera_rate: float = spec(10.0, 'observations per simulated second', 1.0, 100.0)
    arena: str = spec('single_object', 'arena', choices=('single_object', 'multi_object'))

    def __post_init__(self):
        validate_fields(self)


def default_primitives():
    c = ExplorerConfig()
    return primitives_from_lists(c.primitive_names, c.primitive_v, c.primitive_omega)


def run_episode(world, agent, world_seed, study: StudyConfig, colour: ColourConfig,
                stop_at_goal=True) -> dict:
    """One run: reset the world, act until the goal (or the time limit); return metrics."""
    obs, info = world.reset(seed=world_seed)
    agent.reset_episode()
    dt = 1.0 / study.camera_rate
    t, in_view, collisions, touching = 0.0, 0.0, 0, False
    reached = False
    while t < study.time_limit - 1e-9:
        observation = find_components(obs['image'], colour, stamp=t)
        prim = agent.step(t, observation, obs['beam'])
        if agent.at_goal and stop_at_goal:
            reached = True
            break
        obs, _, _, _, info = world.step((prim.v, prim.omega))
        t = stamp_seconds(*ros_time(info['sim_time']))     # as a ROS stamp would carry it
        if 'marker' in info['in_view']:
            in_view += dt
        now = 'marker' in info['contacts']
        collisions += int(now and not touching)
        touching = now
    return {'time_to_goal_s': round(t, 3), 'reached': int(reached),
            'collisions': collisions, 'time_in_view_s': round(in_view, 3),
            'states': agent.graph.num_states, 'links': agent.graph.num_links}


def graph_snapshot(agent) -> dict:
    g = agent.graph
    v, x, y, h = g.prototype_arrays()
    src, act, dst, n, yy = g.links()
    return {'v': v.tolist(), 'x': np.nan_to_num(x, nan=-1).tolist(),
            'y': np.nan_to_num(y, nan=-1).tolist(), 'h': h.tolist(),
            'value': agent.values().tolist(), 'src': src.tolist(), 'dst': dst.tolist(),
            'act': act.tolist(), 'n': n.tolist()}


def learner_config(overrides=None, seed=0) -> LearnerConfig:
    """The learner of a study: the defaults with ``overrides`` (LearnerConfig field names;
    not ``policy`` or ``seed``, which the study sets), validated."""
    overrides = dict(overrides or {})
    fixed = sorted({'policy', 'seed'} & set(overrides))
    if fixed:
        raise ValueError(f'a study sets {fixed} itself; they cannot be overridden')
    known = {f.name for f in fields(LearnerConfig)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f'unknown learner parameter(s) {unknown}; known: {sorted(known)}')
    return replace(LearnerConfig(seed=seed), **overrides)


def _job(args):
    """One (seed, policy) of a study, in its own process: returns rows, the rows of the
    study-2 pre-training (the study-1 runs that made the reused model) and snapshots."""
    study_name, seed, policy, study, out_dir, overrides = args
    from smc_sim import PioneerWorld, WorldConfig
    world = PioneerWorld(WorldConfig(arena=study.arena, control_dt=1.0 / study.camera_rate))
    colour = ColourConfig()
    prims = default_primitives()
    base = learner_config(overrides, seed)
    rows, snapshots = [], {}
    pretrain_rows = []
    models = os.path.join(out_dir, 'models')
    os.makedirs(models, exist_ok=True)

    def learn(label, cfg, goal, store=None, graph=None, stop_at_goal=True):
        agent = make_agent(prims, cfg, goal, graph=graph, store=store)
        for r in range(study.runs):
            m = run_episode(world, agent, 1000 * seed + r, study, colour, stop_at_goal)
            rows.append({'seed': seed, 'policy': label, 'run': r + 1, **m})
            if store is not None:
                store.checkpoint()
            if r + 1 in (5, study.runs) and seed == 0:
                snapshots[f'{label}_run{r + 1}'] = graph_snapshot(agent)
            _progress()
        return agent

    try:
        if study_name == 'ch4-study1':
            cfg = replace(base, policy=policy)
            store = graph = None
            if policy == 'smdp':
                path = os.path.join(models, f'study1-seed{seed}.sqlite')
                if os.path.exists(path):
                    os.remove(path)
                store, graph = ModelStore.open(path, [p.name for p in prims], cfg.r_state)
            learn(policy, cfg, GOAL_STUDY1, store=store, graph=graph)
            if store is not None:
                store.close()
        elif study_name == 'ch4-study2':
            if policy == 'smdp_fresh':
                learn(policy, base, GOAL_STUDY2)
            else:
                trained = os.path.join(models, f'study2-pretrain-seed{seed}.sqlite')
                if os.path.exists(trained):
                    os.remove(trained)
                store, graph = ModelStore.open(trained, [p.name for p in prims], base.r_state)
                saved = list(rows)
                learn('pretrain', base, GOAL_STUDY1, store=store, graph=graph)
                store.close()
                pretrain_rows = rows[len(saved):]
                rows[:] = saved
                reused = os.path.join(models, f'study2-reused-seed{seed}.sqlite')
                shutil.copyfile(trained, reused)
                store, graph = ModelStore.open(reused, [p.name for p in prims], base.r_state)
                learn(policy, base, GOAL_STUDY2, store=store, graph=graph)
                store.close()
        else:
            cfg = replace(base, policy='smdp' if policy == 'smdp' else 'random', q_untried=0.0)
            learn(policy, cfg, GOAL_STUDY3, stop_at_goal=False)
    finally:
        world.close()
    return rows, pretrain_rows, snapshots


_QUEUE = None


def _progress():
    if _QUEUE is not None:
        _QUEUE.put(1)


def _init_worker(queue):
    global _QUEUE
    _QUEUE = queue


def policies_of(study_name):
    return {'ch4-study1': ('smdp', 'qlearning', 'random'),
            'ch4-study2': ('smdp_fresh', 'smdp_reused'),
            'ch4-study3': ('smdp', 'random')}[study_name]


def run_study(study_name, seeds, out_dir, study=StudyConfig(), workers=None,
              first_seed=0, ros_real_time_factor=None, learner=None) -> dict:
    """Run ``seeds`` whole studies; write runs.csv, plots and summary.json to ``out_dir``.

    ``learner`` overrides LearnerConfig defaults (see :func:`learner_config`); the summary
    records the learner configuration used. Study 2 also writes ``pretrain_runs.csv``: the
    study-1 runs that built each seed's reused model.

    With ``ros_real_time_factor`` the runs go through the ROS nodes (``ros_study``), one
    after another in this process; otherwise on the fast path, spread over ``workers``.
    """
    import multiprocessing as mp

    from tqdm import tqdm
    if study_name not in STUDIES:
        raise ValueError(f'study must be one of {STUDIES}, got {study_name!r}')
    if seeds < 1:
        raise ValueError(f'--seeds must be at least 1, got {seeds}')
    learner_config(learner)          # refuse a bad override before any work
    os.makedirs(out_dir, exist_ok=True)
    policies = policies_of(study_name)
    if ros_real_time_factor is not None:
        if learner:
            raise ValueError('learner overrides are for the fast path; the ROS path reads '
                             'the learner node parameters')
        from .ros_study import run_study_ros
        t0 = time.monotonic()
        total = study.runs * seeds * (len(policies) + (study_name == 'ch4-study2'))
        with tqdm(total=total, desc=f'{study_name} (ros)', unit='run', file=sys.stderr) as bar:
            rows = run_study_ros(study_name, seeds, out_dir, study, ros_real_time_factor,
                                 first_seed, log=lambda _: bar.update(1))
        return _write_study(study_name, rows, {}, out_dir, study, seeds, first_seed, t0,
                            policies, path='ros')
    jobs = [(study_name, s, p, study, out_dir, dict(learner or {}))
            for s in range(first_seed, first_seed + seeds) for p in policies]
    total = study.runs * len(jobs) + (study.runs * seeds if study_name == 'ch4-study2' else 0)
    workers = workers or min(len(jobs), os.cpu_count() or 1)
    t0 = time.monotonic()
    ctx = mp.get_context('spawn')
    queue = ctx.Queue()
    rows, pretrain, snapshots = [], [], {}
    with ctx.Pool(workers, initializer=_init_worker, initargs=(queue,)) as pool:
        pending = pool.map_async(_job, jobs)
        with tqdm(total=total, desc=study_name, unit='run', file=sys.stderr) as bar:
            while not pending.ready() or not queue.empty():
                try:
                    bar.update(queue.get(timeout=0.5))
                except Exception:
                    pass
        for r, pre, snap in pending.get():
            rows.extend(r)
            pretrain.extend(pre)
            snapshots.update(snap)
    if study_name == 'ch4-study2':
        _write_csv(os.path.join(out_dir, 'pretrain_runs.csv'),
                   sorted(pretrain, key=lambda r: (r['seed'], r['run'])))
    return _write_study(study_name, rows, snapshots, out_dir, study, seeds, first_seed, t0,
                        policies, path='fast', learner=learner_config(learner))


def _write_csv(path, rows):
    with open(path, 'w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)


def _write_study(study_name, rows, snapshots, out_dir, study, seeds, first_seed, t0, policies,
                 path, learner=None):
    rows.sort(key=lambda r: (r['seed'], policies.index(r['policy']), r['run']))
    _write_csv(os.path.join(out_dir, 'runs.csv'), rows)
    summary = summarise(study_name, rows, study)
    summary.update(seeds=seeds, first_seed=first_seed, runs=study.runs, path=path,
                   time_limit_s=study.time_limit, wall_s=round(time.monotonic() - t0, 1))
    if learner is not None:
        summary['learner'] = {f.name: getattr(learner, f.name) for f in fields(learner)
                              if f.name not in ('policy', 'seed')}
    with open(os.path.join(out_dir, 'summary.json'), 'w') as f:
        json.dump(summary, f, indent=2)
    with open(os.path.join(out_dir, 'graphs.json'), 'w') as f:
        json.dump(snapshots, f)
    from . import study_plots
    study_plots.plot_study(study_name, rows, snapshots, out_dir, study)
    return summary


def _median(values):
    return float(np.median(values)) if len(values) else math.nan


def summarise(study_name, rows, study: StudyConfig) -> dict:
    by = {}
    for r in rows:
        by.setdefault(r['policy'], []).append(r)
    out = {'study': study_name, 'policies': {}}
    k = min(5, study.runs)
    for policy, rs in by.items():
        early = [r for r in rs if r['run'] <= k]
        late = [r for r in rs if r['run'] > study.runs - k]
        minutes = sum(r['time_to_goal_s'] for r in rs) / 60.0
        p = {
            'median_time_runs_first5_s': _median([r['time_to_goal_s'] for r in early]),
            'median_time_runs_last5_s': _median([r['time_to_goal_s'] for r in late]),
            'reached_first5': float(np.mean([r['reached'] for r in early])),
            'reached_last5': float(np.mean([r['reached'] for r in late])),
            'time_in_view_fraction': sum(r['time_in_view_s'] for r in rs) / max(minutes * 60,
                                                                                1e-9),
            'collisions_per_minute': sum(r['collisions'] for r in rs) / max(minutes, 1e-9),
            'final_states_median': _median([r['states'] for r in rs if r['run'] == study.runs]),
            'final_links_median': _median([r['links'] for r in rs if r['run'] == study.runs]),
        }
        p['late_over_early_median_ratio'] = p['median_time_runs_last5_s'] / \
            p['median_time_runs_first5_s']
        out['policies'][policy] = p
    if study_name == 'ch4-study1' and 'smdp' in out['policies']:
        s = out['policies']['smdp']
        out['criteria'] = {
            'late_over_early_median_ratio': s['late_over_early_median_ratio'],
            'ratio_at_most_0.30': s['late_over_early_median_ratio'] <= 0.30,
            'reached_last5': s['reached_last5'], 'reached_last5_at_least_0.90':
                s['reached_last5'] >= 0.90}
    if study_name == 'ch4-study2':
        ratios = {}
        for seed in sorted({r['seed'] for r in rows}):
            def first5(policy):
                return np.mean([r['time_to_goal_s'] for r in rows if r['seed'] == seed
                                and r['policy'] == policy and r['run'] <= k])
            ratios[str(seed)] = float(first5('smdp_reused') / first5('smdp_fresh'))
        good = sum(v <= 0.6 for v in ratios.values())
        out['criteria'] = {'reused_over_fresh_first5_mean_by_seed': ratios,
                           'seeds_at_most_0.60': good, 'seeds': len(ratios),
                           'median_ratio': float(np.median(list(ratios.values())))}
    if study_name == 'ch4-study3' and {'smdp', 'random'} <= set(out['policies']):
        s, r = out['policies']['smdp'], out['policies']['random']
        out['criteria'] = {
            'time_in_view_fraction': {'smdp': s['time_in_view_fraction'],
                                      'random': r['time_in_view_fraction']},
            'collisions_per_minute': {'smdp': s['collisions_per_minute'],
                                      'random': r['collisions_per_minute']},
            'both_below_random': s['time_in_view_fraction'] < r['time_in_view_fraction']
            and s['collisions_per_minute'] < r['collisions_per_minute']}
    return out
