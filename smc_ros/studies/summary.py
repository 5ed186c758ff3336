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

from .blocks import by_block, mean_ci95
from .efficiency import median as _median
from .efficiency import sample_efficiency
from .protocol import COLUMNS, StudyConfig, policies_of


def random_for(policy, policies):
    """The random baseline ``policy`` is paired with: random on its own states when the
    study ran it (``label_smdp`` with ``label_random``), else ``random``; None for a random
    baseline itself."""
    if policy == 'random' or policy.endswith('_random'):
        return None
    own = policy.rsplit('_', 1)[0] + '_random'
    return own if '_' in policy and own in policies else 'random'


def paired_late(rows, k, base=None) -> dict:
    """Per policy other than the random baselines, over the last ``k`` runs seed by seed
    against ``base`` (the same starts; None: each policy's own random, :func:`random_for`):
    the share reaching the goal minus the base's and the mean time to the goal (a miss
    counts the time limit) minus the base's, each with its mean over seeds, 95% bootstrap
    interval and number of seeds."""
    last = {}
    for r in rows:
        last[r.policy] = max(last.get(r.policy, 0), r.run)
    late = {}
    for r in rows:
        if r.run > last[r.policy] - k:
            late.setdefault(r.policy, {}).setdefault(r.seed, []).append(r)
    out = {}
    for policy, by_seed in sorted(late.items()):
        own = random_for(policy, late)
        if policy == base or own is None:
            continue
        against = base or own
        seeds = sorted(set(by_seed) & set(late.get(against, ())))
        if not seeds:
            continue
        p = {} if base else {'against': against}
        for name, f in (('reached', lambda r: r.reached), ('time_s', lambda r: r.time_to_goal_s)):
            mean, ci = mean_ci95([np.mean([f(r) for r in by_seed[s]]) -
                                  np.mean([f(r) for r in late[against][s]]) for s in seeds])
            p[name] = {'mean': mean, 'ci95': ci, 'seeds': len(seeds)}
        out[policy] = p
    return out


def write_csv(path, records):
    with open(path, 'w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(asdict(r) for r in records)


def write_tables(out_dir, components, stats):
    """``components.csv`` and ``graph_stats.csv`` (rows as dicts), each only if it has rows."""
    for name, table in (('components.csv', components), ('graph_stats.csv', stats)):
        if table:
            with open(os.path.join(out_dir, name), 'w', newline='') as f:
                w = csv.DictWriter(f, fieldnames=list(table[0]))
                w.writeheader()
                w.writerows(table)


def row_order(study_name):
    """The order of a study's rows in ``runs.csv``: seed, the study's policy order (a policy
    it does not have, as a merged directory may hold, after its own, by name), run."""
    policies = policies_of(study_name, extras=True)
    return lambda r: (r.seed, policies.index(r.policy) if r.policy in policies
                      else len(policies), r.policy, r.run)


def write_study(study_name, results, out_dir, study: StudyConfig, seeds, first_seed, t0, path,
                learner=None, resumed=0, vocabulary=None, appearance=None) -> dict:
    """Write the study's files from its jobs' results (in any order); return the summary.
    ``resumed``: how many of the jobs were taken from an earlier, interrupted run (their
    wall time is not in ``wall_s``)."""
    from . import plots
    policies = policies_of(study_name, extras=True)
    rows, pretrain, snapshots, components, stats = [], [], {}, [], []
    for res in results:
        rows.extend(res.rows)
        pretrain.extend(res.pretrain_rows)
        snapshots.update(res.snapshots)
        components.extend(res.components)
        stats.extend(res.graph_stats)
    stats.sort(key=lambda c: (c['seed'], policies.index(c['policy'])))
    components.sort(key=lambda c: (c['seed'], c['policy'], c['component']))
    rows.sort(key=row_order(study_name))
    os.makedirs(out_dir, exist_ok=True)
    write_csv(os.path.join(out_dir, 'runs.csv'), rows)
    if pretrain:
        write_csv(os.path.join(out_dir, 'pretrain_runs.csv'),
                  sorted(pretrain, key=lambda r: (r.seed, r.run)))
    write_tables(out_dir, components, stats)
    summary = summarise(study_name, rows, study, components)
    if study_name == 'ch6-sweep':
        summary['table_6_1'] = table_6_1(rows, stats, policies)
    summary.update(seeds=seeds, first_seed=first_seed, runs=study.runs, path=path,
                   time_limit_s=study.time_limit, arena=study.arena, start=study.start,
                   start_distance=list(study.start_distance), scene=study.scene,
                   camera=study.camera,
                   wall_s=round(time.monotonic() - t0, 1))
    if resumed:
        summary['resumed_jobs'] = resumed
    if vocabulary is not None:
        summary['vocabulary'] = vocabulary
    if appearance:
        summary['appearance'] = dict(sorted(appearance.items()))
    if learner is not None:
        summary['learner'] = {f.name: getattr(learner, f.name) for f in fields(learner)
                              if f.name not in ('policy', 'seed')}
    with open(os.path.join(out_dir, 'summary.json'), 'w') as f:
        json.dump(summary, f, indent=2)
    with open(os.path.join(out_dir, 'graphs.json'), 'w') as f:
        json.dump(dict(sorted(snapshots.items())), f)
    plots.plot_study(study_name, rows, snapshots, out_dir, study)
    if components:
        plots.affordance_figure(components, os.path.join(out_dir, 'affordances.png'),
                                study_name)
    final = {k: v for k, v in snapshots.items() if k.endswith(f'_run{study.runs}')
             and 'n' in v and k.startswith(('smdp', 'distributed'))}
    for name, snap in final.items():
        plots.traversal_figure(snap, os.path.join(out_dir, f'traversals_{name}.png'),
                               f'{study_name} seed 0, {name.replace("_run", " after run ")}')
    return summary


START_BEARING_BINS = (0.0, 5.0, 10.0, 15.0, 20.0, 180.0)    # degrees off the camera's axis


def by_start_bearing(rows) -> list:
    """The runs whose start had the marker in view, by how far off the camera's axis it
    was (``start_bearing_deg``, either side; bins of :data:`START_BEARING_BINS`): how many
    reached the goal of how many. Empty when no run has a start bearing."""
    rs = [r for r in rows if math.isfinite(r.start_bearing_deg)]
    out = []
    last = START_BEARING_BINS[-1]
    for lo, hi in zip(START_BEARING_BINS[:-1], START_BEARING_BINS[1:]):
        b = [r for r in rs if lo <= abs(r.start_bearing_deg) < hi
             or (hi == last and abs(r.start_bearing_deg) == last)]   # directly behind
        if b:
            out.append({'abs_bearing_deg': [lo, hi], 'reached': int(sum(r.reached for r in b)),
                        'of': len(b)})
    return out


# the figure docs/studies.md proposes for a learner from the close start (issue 13's note):
# over at least PROPOSED_SEEDS seeds, runs 36-40 (the last five) above random with the seed
# interval above zero, and the later half's starts within PROPOSED_BEARING_DEG degrees of
# the camera's axis reached at least PROPOSED_MARGIN more often than random's
PROPOSED_SEEDS = 9
PROPOSED_BEARING_DEG = 10.0
PROPOSED_MARGIN = 0.3
assert PROPOSED_BEARING_DEG in START_BEARING_BINS     # read off the later half's table


# Ch.7: before an online figure, the states must say the goal object is in front from what
# earlier runs saw in them: the mean over seeds of runs 16-20's ``marker_state_auc`` at least
# this (near the 0.79 of a reader given the labels; docs/studies.md, "Ch.7: what the states
# know of the marker from one run to the next")
PROPOSED_STATE_AUC = 0.75


def proposed_close_start(policies, policy, vs_random) -> dict:
    """``policy`` against the figure proposed for the close start (the constants above;
    docs/studies.md, "Ch.6: reading B's proposed figure on nine seeds no study had used"),
    read off the summary's ``by_start_bearing_later_half`` tables of ``policy`` and random
    (their bins up to the bearing) and its interval against random; {} when the study has
    no start bearings or no random runs on the same seeds."""
    def ahead(p):
        bins = [b for b in policies.get(p, {}).get('by_start_bearing_later_half', ())
                if b['abs_bearing_deg'][1] <= PROPOSED_BEARING_DEG]
        return sum(b['reached'] for b in bins), sum(b['of'] for b in bins)
    (hit, of), (hit_random, of_random) = ahead(policy), ahead('random')
    late = vs_random.get(policy)
    if not of or not of_random or late is None:
        return {}
    share, share_random = hit / of, hit_random / of_random
    out = {'seeds': late['seeds'], f'seeds_at_least_{PROPOSED_SEEDS}':
           late['seeds'] >= PROPOSED_SEEDS,
           'last5_minus_random': late, 'last5_interval_above_zero': late['ci95'][0] > 0,
           'ahead_later_half': {'within_deg': PROPOSED_BEARING_DEG,
                                'reached': hit, 'of': of, 'random_reached': hit_random,
                                'random_of': of_random,
                                'minus_random': round(share - share_random, 4)},
           f'ahead_at_least_{PROPOSED_MARGIN:g}_above_random':
               share - share_random >= PROPOSED_MARGIN}
    out['met'] = bool(out[f'seeds_at_least_{PROPOSED_SEEDS}'] and
                      out['last5_interval_above_zero'] and
                      out[f'ahead_at_least_{PROPOSED_MARGIN:g}_above_random'])
    return out


def seed_means(rows, value) -> dict:
    """``value`` of the rows averaged seed by seed: the mean over seeds, its 95% bootstrap
    interval over seeds and the number of seeds."""
    by_seed = {}
    for r in rows:
        by_seed.setdefault(r.seed, []).append(value(r))
    mean, ci = mean_ci95([np.mean(v) for _, v in sorted(by_seed.items())])
    return {'mean': mean, 'ci95': ci, 'seeds': len(by_seed)}


def summarise(study_name, rows, study: StudyConfig, components=()) -> dict:
    by = {}
    for r in rows:
        by.setdefault(r.policy, []).append(r)
    out = {'study': study_name, 'policies': {}}
    k = min(5, study.runs)
    for policy, rs in by.items():
        last = max(r.run for r in rs)          # a stage may run fewer than study.runs
        early = [r for r in rs if r.run <= k]
        late = [r for r in rs if r.run > last - k]
        minutes = sum(r.time_to_goal_s for r in rs) / 60.0
        p = {
            'median_time_runs_first5_s': _median([r.time_to_goal_s for r in early]),
            'median_time_runs_last5_s': _median([r.time_to_goal_s for r in late]),
            'reached_first5': float(np.mean([r.reached for r in early])),
            'reached_last5': float(np.mean([r.reached for r in late])),
            'time_in_view_fraction':
                sum(r.time_in_view_s for r in rs) / max(minutes * 60, 1e-9),
            'collisions_per_minute': sum(r.collisions for r in rs) / max(minutes, 1e-9),
            'final_states_median': _median([r.states for r in rs if r.run == last]),
            'final_links_median': _median([r.links for r in rs if r.run == last]),
        }
        p['late_over_early_median_ratio'] = p['median_time_runs_last5_s'] / \
            p['median_time_runs_first5_s']
        p['by_block'] = by_block(rs, k)
        recurrent = [r.recurrent for r in late if np.isfinite(r.recurrent)]
        if recurrent:      # do the late runs revisit what earlier runs learned?
            p['recurrent_runs_last5'] = round(float(np.mean(recurrent)), 4)
        told = [r for r in late if r.bearing_scored]
        if told:           # do the late runs' states tell where the marker is?
            p['bearing_state_runs_last5'] = round(float(np.mean([r.bearing_state
                                                                 for r in told])), 4)
            p['bearing_base_runs_last5'] = round(float(np.mean([r.bearing_base
                                                                for r in told])), 4)
            p['bearing_state_minus_base_last5'] = seed_means(
                told, lambda r: r.bearing_state - r.bearing_base)
        aucs = [r for r in late if math.isfinite(r.marker_state_auc)]
        if aucs:           # do the late runs' states say the marker is in front?
            p['marker_state_auc_last5'] = dict(seed_means(aucs, lambda r: r.marker_state_auc),
                                               runs=len(aucs))
        by_bearing = by_start_bearing([r for r in rs if r.run > last // 2])
        if by_bearing:     # which starts does the later half reach the goal from?
            p['by_start_bearing_later_half'] = by_bearing
        out['policies'][policy] = p
    # the share and the mean time over the last k runs, each against random seed by seed;
    # the share alone as well, under the name the criteria and earlier summaries read.
    # An interval holding 0 is a difference these seeds cannot tell from chance
    paired = paired_late(rows, k)
    vs_random = {policy: v['reached'] for policy, v in paired.items()}
    if paired:
        out['reached_last5_minus_random'] = vs_random
        out['last5_minus_random'] = paired
    if 'held_random' in out['policies']:    # the baseline the states cannot pace
        out['last5_minus_held_random'] = paired_late(rows, k, 'held_random')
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
    if study_name == 'ch5-distributed' and {'distributed', 'combinatorial'} <= \
            set(out['policies']):
        out['criteria'] = ch5_criteria(rows, study, out['policies'], components)
    if study_name == 'ch5-bootstrap':
        def pooled_mean(policy):
            return float(np.mean([r.time_to_goal_s for r in rows
                                  if r.policy == policy and r.run <= k]))
        ratio = pooled_mean('bootstrapped') / pooled_mean('fresh')
        out['criteria'] = {'bootstrapped_over_fresh_first5_pooled_mean': ratio,
                           'ratio_at_most_0.60': ratio <= 0.60}
    if study_name == 'ch6-appearance' and 'random' in out['policies']:
        # the figure for each reading: appearance states (smdp) and categories (reading B)
        rnd = out['policies']['random']

        def ch6(sm):
            return {'late_over_early_median_ratio': sm['late_over_early_median_ratio'],
                    'ratio_at_most_0.50': sm['late_over_early_median_ratio'] <= 0.50,
                    'late_median_below_random': sm['median_time_runs_last5_s'] <
                    rnd['median_time_runs_last5_s'],
                    'reached_last5': sm['reached_last5'],
                    'reached_last5_at_least_0.70': sm['reached_last5'] >= 0.70}
        if 'smdp' in out['policies']:
            out['criteria'] = ch6(out['policies']['smdp'])
        if 'categories' in out['policies']:
            out.setdefault('criteria', {})['categories'] = ch6(out['policies']['categories'])
        proposed = {p: proposed_close_start(out['policies'], p, vs_random)
                    for p in out['policies']
                    if p != 'random'}
        proposed = {p: v for p, v in proposed.items() if v}
        if proposed:       # the runs started with the marker ahead: the proposed figure
            out.setdefault('criteria', {})['proposed_close_start'] = proposed
    if study_name == 'ch7-posmdp' and {'smdp', 'random'} <= set(out['policies']):
        sm, rnd = out['policies']['smdp'], out['policies']['random']
        out['criteria'] = {
            'late_median_s': {'smdp': sm['median_time_runs_last5_s'],
                              'random': rnd['median_time_runs_last5_s']},
            'late_mean_s': {p: float(np.mean([r.time_to_goal_s for r in rows
                                              if r.policy == p and r.run > study.runs - 5]))
                            for p in ('smdp', 'random')},
            'reached_last5': {'smdp': sm['reached_last5'], 'random': rnd['reached_last5']},
            'late_mean_below_random': bool(
                np.mean([r.time_to_goal_s for r in rows
                         if r.policy == 'smdp' and r.run > study.runs - 5]) <
                np.mean([r.time_to_goal_s for r in rows
                         if r.policy == 'random' and r.run > study.runs - 5]))}
    check = out['policies'].get('smdp', {}).get('marker_state_auc_last5')
    if study_name == 'ch7-posmdp' and check:
        # the check proposed before an online figure (docs/studies.md), random or not
        out.setdefault('criteria', {})['proposed_state_check'] = {
            'marker_state_auc_last5': check,
            f'at_least_{PROPOSED_STATE_AUC:g}': check['mean'] >= PROPOSED_STATE_AUC}
    if study_name == 'ch4-study1' and 'smdp' in out['policies']:
        out['sample_efficiency'] = sample_efficiency(rows)
    if study_name == 'ch4-qsweep':
        out['sweep'] = {p: second_half(rs) for p, rs in by.items()}
        out['best'] = min(sorted(out['sweep']),
                          key=lambda p: out['sweep'][p]['mean_time_second_half_s'])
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


def second_half(rs) -> dict:
    """A sweep setting's runs in the second half of the study (the ones it learned for):
    mean and median time to the goal, the fraction reaching it."""
    last = max(r.run for r in rs)
    half = [r for r in rs if r.run > last // 2]
    return {'mean_time_second_half_s': round(float(np.mean([r.time_to_goal_s
                                                             for r in half])), 3),
            'median_time_second_half_s': _median([r.time_to_goal_s for r in half]),
            'reached_second_half': round(float(np.mean([r.reached for r in half])), 4)}


def ch5_criteria(rows, study, policies, components) -> dict:
    """The Ch.5 figures: learning, the marker breaking the beam, model sizes, affordances."""
    k = min(5, study.runs)
    d, c = policies['distributed'], policies['combinatorial']
    late = [r for r in rows if r.policy == 'distributed' and r.run > study.runs - k]
    by_marker = float(np.mean([r.reached and r.beam_by == 'marker' for r in late]))

    def median_first10(policy):
        return _median([r.time_to_goal_s for r in rows if r.policy == policy
                        and r.run <= min(10, study.runs)])
    def first10(policy, key):
        return float(np.mean([getattr(r, key) for r in rows if r.policy == policy
                              and r.run <= min(10, study.runs)]))
    size = c['final_states_median'] / max(d['final_states_median'], 1e-9)
    seeds_ok, ratios, p_highest, v_ratios, a_highest = 0, {}, 0, {}, 0
    for seed in sorted({x['seed'] for x in components}):
        mine = [x for x in components if x['seed'] == seed and x['policy'] == 'distributed']
        marker = [x for x in mine if x['object'] == 'marker']
        others = [x for x in mine if x['object'] and x['object'] != 'marker']
        if marker and others:
            ratio = marker[0]['affordance'] / max(max(x['affordance'] for x in others), 1e-12)
            ratios[str(seed)] = round(ratio, 3)
            seeds_ok += ratio >= 3.0
            a_highest += ratio > 1.0
            p_highest += marker[0]['reach_probability_30s'] > \
                max(x['reach_probability_30s'] for x in others)
            if 'mean_value' in marker[0]:      # the design's first A_k, for comparison
                v_ratios[str(seed)] = round(marker[0]['mean_value'] / max(
                    max(x['mean_value'] for x in others), 1e-12), 3)
    return {
        'late_over_early_median_ratio': d['late_over_early_median_ratio'],
        'ratio_at_most_0.30': d['late_over_early_median_ratio'] <= 0.30,
        'reached_last5_by_the_marker': by_marker,
        'reached_last5_by_the_marker_at_least_0.90': by_marker >= 0.90,
        'combinatorial_over_distributed_final_states': size,
        'states_at_least_3x': size >= 3.0,
        'median_time_runs_first10_s': {'distributed': median_first10('distributed'),
                                       'combinatorial': median_first10('combinatorial')},
        'combinatorial_slower_first10':
            median_first10('combinatorial') > median_first10('distributed'),
        'marker_affordance_over_best_other_by_seed': ratios,
        'seeds_marker_at_least_3x_every_other': seeds_ok,
        # the figures proposed where the issue's cannot separate the models (docs/studies.md)
        'mean_time_runs_first10_s': {p: round(first10(p, 'time_to_goal_s'), 3)
                                     for p in ('distributed', 'combinatorial')},
        'reached_runs_first10': {p: round(first10(p, 'reached'), 4)
                                 for p in ('distributed', 'combinatorial')},
        'seeds_marker_reach_probability_highest': p_highest,
        # the figure proposed for the 3x one, which measures how much of the floor the
        # marker hides as much as the marker's affordance (docs/studies.md, Ch.5)
        'seeds_marker_affordance_highest': a_highest,
        'marker_mean_value_over_best_other_by_seed': v_ratios,
    }


def table_6_1(rows, stats, settings) -> list:
    """One row per (T_I, T_matches, v) setting: the model's nodes and links after the last
    run, link traversals (mean, median, % traversed once), each a mean over seeds, the
    median time to goal over every run and seed; and over the last five runs, the share of
    frames in states made before the run (``recurrent``) and the marker's bearing the states
    told beyond the base rate (``bearing_state`` minus ``bearing_base``), the two sides of
    resolution against recurrence (docs/studies.md), None where not measured."""
    out = []
    for setting in settings:
        mine = [x for x in stats if x['policy'] == setting]
        times = [r.time_to_goal_s for r in rows if r.policy == setting]
        if not mine:
            continue
        row = {'setting': setting}
        for key in ('nodes', 'links', 'mean_traversals', 'median_traversals',
                    'links_traversed_once_pct'):
            row[key] = round(float(np.mean([x[key] for x in mine])), 3)
        row['median_time_to_goal_s'] = _median(times)
        row['reached'] = float(np.mean([r.reached for r in rows if r.policy == setting]))
        last = max((r.run for r in rows if r.policy == setting), default=0)
        late = [r for r in rows if r.policy == setting and r.run > last - 5]
        rec = [r.recurrent for r in late if np.isfinite(r.recurrent)]
        told = [r.bearing_state - r.bearing_base for r in late if r.bearing_scored]
        row['recurrent_last5'] = round(float(np.mean(rec)), 4) if rec else None
        row['bearing_state_minus_base_last5'] = round(float(np.mean(told)), 4) if told \
            else None
        out.append(row)
    return out
