"""What a study's runs add up to: ``runs.csv``, ``summary.json`` (with the thesis's
criteria), ``graphs.json`` and the plots, written the same way whichever path or scheduler
ran the jobs. ``docs/studies.md`` explains each number."""

import csv
from dataclasses import asdict, fields
import json
import math
import os
import time

import numpy as np

from .protocol import COLUMNS, StudyConfig, policies_of


def write_csv(path, records):
    with open(path, 'w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(asdict(r) for r in records)


def write_study(study_name, results, out_dir, study: StudyConfig, seeds, first_seed, t0, path,
                learner=None) -> dict:
    """Write the study's files from its jobs' results (in any order); return the summary."""
    from . import plots
    policies = policies_of(study_name)
    rows, pretrain, snapshots = [], [], {}
    for res in results:
        rows.extend(res.rows)
        pretrain.extend(res.pretrain_rows)
        snapshots.update(res.snapshots)
    rows.sort(key=lambda r: (r.seed, policies.index(r.policy), r.run))
    os.makedirs(out_dir, exist_ok=True)
    write_csv(os.path.join(out_dir, 'runs.csv'), rows)
    if pretrain:
        write_csv(os.path.join(out_dir, 'pretrain_runs.csv'),
                  sorted(pretrain, key=lambda r: (r.seed, r.run)))
    summary = summarise(study_name, rows, study)
    summary.update(seeds=seeds, first_seed=first_seed, runs=study.runs, path=path,
                   time_limit_s=study.time_limit, wall_s=round(time.monotonic() - t0, 1))
    if learner is not None:
        summary['learner'] = {f.name: getattr(learner, f.name) for f in fields(learner)
                              if f.name not in ('policy', 'seed')}
    with open(os.path.join(out_dir, 'summary.json'), 'w') as f:
        json.dump(summary, f, indent=2)
    with open(os.path.join(out_dir, 'graphs.json'), 'w') as f:
        json.dump(dict(sorted(snapshots.items())), f)
    plots.plot_study(study_name, rows, snapshots, out_dir, study)
    return summary


def _median(values):
    return float(np.median(values)) if len(values) else math.nan


def summarise(study_name, rows, study: StudyConfig) -> dict:
    by = {}
    for r in rows:
        by.setdefault(r.policy, []).append(r)
    out = {'study': study_name, 'policies': {}}
    k = min(5, study.runs)
    for policy, rs in by.items():
        early = [r for r in rs if r.run <= k]
        late = [r for r in rs if r.run > study.runs - k]
        minutes = sum(r.time_to_goal_s for r in rs) / 60.0
        p = {
            'median_time_runs_first5_s': _median([r.time_to_goal_s for r in early]),
            'median_time_runs_last5_s': _median([r.time_to_goal_s for r in late]),
            'reached_first5': float(np.mean([r.reached for r in early])),
            'reached_last5': float(np.mean([r.reached for r in late])),
            'time_in_view_fraction':
                sum(r.time_in_view_s for r in rs) / max(minutes * 60, 1e-9),
            'collisions_per_minute': sum(r.collisions for r in rs) / max(minutes, 1e-9),
            'final_states_median': _median([r.states for r in rs if r.run == study.runs]),
            'final_links_median': _median([r.links for r in rs if r.run == study.runs]),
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
        for seed in sorted({r.seed for r in rows}):
            def first5(policy):
                return np.mean([r.time_to_goal_s for r in rows if r.seed == seed
                                and r.policy == policy and r.run <= k])
            ratios[str(seed)] = float(first5('smdp_reused') / first5('smdp_fresh'))
        good = sum(v <= 0.6 for v in ratios.values())
        out['criteria'] = {'reused_over_fresh_first5_mean_by_seed': ratios,
                           'seeds_at_most_0.60': good, 'seeds': len(ratios),
                           'median_ratio': float(np.median(list(ratios.values())))}
    if study_name == 'ch4-study3' and {'smdp', 'random'} <= set(out['policies']):
        s, rnd = out['policies']['smdp'], out['policies']['random']
        out['criteria'] = {
            'time_in_view_fraction': {'smdp': s['time_in_view_fraction'],
                                      'random': rnd['time_in_view_fraction']},
            'collisions_per_minute': {'smdp': s['collisions_per_minute'],
                                      'random': rnd['collisions_per_minute']},
            'both_below_random': s['time_in_view_fraction'] < rnd['time_in_view_fraction']
            and s['collisions_per_minute'] < rnd['collisions_per_minute']}
    return out
