"""The learning curve in blocks of runs (``summary.json → policies.P.by_block``, the
runs-to-goal panel of ``learning_curves.png``, the block table of ``report.html``)."""

import numpy as np


def by_block(rows, k=5) -> list:
    """The runs of one policy in blocks of ``k`` (runs 1-5, 6-10, ...; a last block short
    of ``k`` says the runs it has): how many reached the goal of how many rows (with the
    seed-bootstrap interval of that fraction), their mean time and mean time with the
    marker in view, over all seeds; the learning curve the Ch.6 sections of
    docs/studies.md tabulate and ``learning_curves.png`` draws."""
    blocks = {}
    for r in rows:
        blocks.setdefault((r.run - 1) // k, []).append(r)
    return [{'runs': [b * k + 1, max(r.run for r in rs)],
             'reached': int(sum(r.reached for r in rs)),
             'of': len(rs),
             'reached_ci95_over_seeds': _seed_interval(rs),
             'mean_time_s': round(float(np.mean([r.time_to_goal_s for r in rs])), 2),
             'mean_in_view_s': round(float(np.mean([r.time_in_view_s for r in rs])), 2)}
            for b, rs in sorted(blocks.items())]


def _seed_interval(rows, resamples=2000) -> list:
    """The 95% bootstrap interval, over seeds, of the mean of each seed's fraction of
    ``rows`` reaching the goal (percentile; the same rng and seeds in order every time,
    so the same rows in any order give the same interval; one seed: its own fraction
    twice)."""
    per_seed = {}
    for r in rows:
        per_seed.setdefault(r.seed, []).append(r.reached)
    f = np.array([np.mean(per_seed[k]) for k in sorted(per_seed)], np.float64)  # any row order
    if len(f) == 1:
        return [round(float(f[0]), 4)] * 2
    means = f[np.random.default_rng(0).integers(0, len(f), (resamples, len(f)))].mean(axis=1)
    return [round(float(x), 4) for x in np.percentile(means, [2.5, 97.5])]
