"""Sample efficiency in robot time: how many runs, and how many simulated robot minutes, a
learner needs before its rolling median time to the goal reaches the SMDP's late median
(study 1, issue: baselines; docs/studies.md)."""

import numpy as np


def median(values):
    return float(np.median(values)) if len(values) else float('nan')


def rolling_medians(rows, policy, window=5):
    """[(run r, pooled median time to goal over runs r-window+1..r of every seed, mean
    simulated robot minutes per seed up to and including run r)] for r >= window."""
    rs = [r for r in rows if r.policy == policy]
    runs = sorted({r.run for r in rs})
    seeds = sorted({r.seed for r in rs})
    out = []
    for r in runs:
        if r < window:
            continue
        pool = [x.time_to_goal_s for x in rs if r - window < x.run <= r]
        minutes = sum(x.time_to_goal_s for x in rs if x.run <= r) / 60.0 / len(seeds)
        out.append((r, median(pool), round(minutes, 3)))
    return out


def sample_efficiency(rows, reference='smdp', window=5) -> dict:
    """For each policy: the first run (and the robot minutes, per seed, up to it) at which
    its rolling median time to the goal (``window`` runs, pooled over seeds) is at or below
    the reference's median over runs 16-20; the ratio of those minutes to the reference's
    own. A policy that never gets there: ``reached_at_run`` None and its best rolling
    median."""
    ref = [r.time_to_goal_s for r in rows if r.policy == reference and 16 <= r.run <= 20]
    if not ref:
        return {}
    target = median(ref)
    out = {'target_median_s': target, 'window_runs': window, 'policies': {}}
    for policy in sorted({r.policy for r in rows}):
        curve = rolling_medians(rows, policy, window)
        hit = next(((r, m) for r, med, m in curve if med <= target), None)
        out['policies'][policy] = {
            'runs': max((r.run for r in rows if r.policy == policy), default=0),
            'reached_at_run': hit[0] if hit else None,
            'robot_minutes': hit[1] if hit else None,
            'best_rolling_median_s': min((med for _, med, _ in curve), default=None)}
    mine = out['policies'].get(reference, {}).get('robot_minutes')
    for p in out['policies'].values():
        p['minutes_over_reference'] = round(p['robot_minutes'] / mine, 3) \
            if mine and p['robot_minutes'] is not None else None
    return out
