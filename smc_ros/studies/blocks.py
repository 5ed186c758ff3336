"""The learning curve in blocks of runs (``summary.json → policies.P.by_block``, the
runs-to-goal panel of ``learning_curves.png``, the block table of ``report.html``), and the
seeded bootstrap interval it and the summary's other intervals share."""

import numpy as np


def mean_ci95(diffs, resamples=10_000, seed=0):
    """The mean of paired differences ``diffs`` and its 95% percentile bootstrap interval
    (``resamples`` draws of len(diffs), seeded, so a summary is the same on every rerun)."""
    d = np.asarray(diffs, dtype=float)
    draws = np.random.default_rng(seed).choice(d, (resamples, len(d))).mean(axis=1)
    lo, hi = np.percentile(draws, [2.5, 97.5])
    return round(float(d.mean()), 4), [round(float(lo), 4), round(float(hi), 4)]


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


def _seed_interval(rows) -> list:
    """The 95% bootstrap interval over seeds (:func:`mean_ci95`) of the mean of each seed's
    fraction of ``rows`` reaching the goal; seeds in order, so the same rows in any order
    give the same interval; one seed: its own fraction twice."""
    per_seed = {}
    for r in rows:
        per_seed.setdefault(r.seed, []).append(r.reached)
    f = [float(np.mean(per_seed[k])) for k in sorted(per_seed)]
    if len(f) == 1:
        return [round(f[0], 4)] * 2
    return mean_ci95(f)[1]
