"""Scratch: the figures of docs/studies.md ("Ch.7: the likelihood against the prior") from
``rows.jsonl``. ``temper.py`` also swept standard Bayes at p_new 0.01, which the printed
``results.jsonl`` includes; the criterion reads standard's four points (0.05-0.9), so
those rows are left out here.

    python points4.py
"""
import json

from smc_ros.studies.posmdp_eval import equal_recall_by_bag

rows = [json.loads(line) for line in open('rows.jsonl')]
for tau in sorted({r['tau'] for r in rows}, reverse=True):
    mine = [r for r in rows if r['tau'] == tau and not r['condition'].endswith('-p0.01')]
    er = equal_recall_by_bag(mine, True)
    print(tau, round(er['mean'], 4), er['ci95'], er['bags_gaining'], er['points_spanned'])
