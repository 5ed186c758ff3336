"""Scratch, not part of the package (docs/studies.md, "Ch.7: where the goal evidence
lies", after the test). Run from the repository root:

    python docs/results/ch7-evidence-bearing-220/scratch/reader_variants.py REC_DIR \
        HALF LOWER L2 [NEAR]

On the recordings of ``docs/results/ch7-marker-readers/readers.py record`` (the POSMDP
learner's own runs from the close start; tuning seeds 0-6), the package's goal-evidence
reader with the approach teacher, taught online frame by frame as the learner teaches it,
on the near floor's words (below row LOWER) within HALF of the image's middle column
(0.5: the whole width), with L2 penalty L2 (the package's 0.01). With NEAR the positives
are only the frames within NEAR seconds before the break, the rest of the approach
dropped (default: all of it, the package's teacher). Each argument may be a
comma-separated list. Per variant, over runs 16-20 and the seeds: the reader's AUC for the
marker in front (per seed and the mean), the share of the marker's frames at p >= 0.5,
their precision, and the share of the runs' first frames at p >= 0.5. One JSON line each.
"""

from collections import deque
import glob
import json
import os
import pickle
import sys

import numpy as np

sys.path.insert(0, '.')
from smc_ros.models.goal_evidence import GoalEvidence  # noqa: E402
from smc_ros.studies.protocol import auc  # noqa: E402

N_WORDS = 500


class Band(GoalEvidence):
    """The reader on the near floor's words within ``half`` of the middle column."""

    def __init__(self, half, near=float('inf'), **kwargs):
        super().__init__(N_WORDS, **kwargs)
        self.half, self.near, self.u = half, near, np.zeros(0)

    def observe(self, t, words, v, beam, action=None):
        if beam and not self._beam:          # the break: keep the positives near it only
            self._sojourn = [(tf, i) for tf, i in self._sojourn if tf >= t - self.near]
            self._pending = deque((tf, i) for tf, i in self._pending if tf >= t - self.near)
        return super().observe(t, words, v, beam, action)

    def features(self, words, v):
        words, v = np.asarray(words, np.int64), np.asarray(v, float)
        keep = (v > self.lower) & (words >= 0) & (words < N_WORDS) & \
            (np.abs(np.asarray(self.u, float) - 0.5) < self.half)
        return np.unique(words[keep])


def late_scores(rec, ev):
    """Runs 16-20: (scores, marker labels, first frames at p >= 0.5)."""
    run, first, score, label, starts = 0, True, [], [], []
    for r in rec:
        if r[0] == 'r':
            ev.end_run()
            run, first = run + 1, True
            continue
        _, w, u, v, h, action, t, view_label, _ = r
        ev.u = u
        p = ev.observe(t, w, v, h, action)
        if h or run <= 15:
            first = first and not h
            continue
        if first:
            starts.append(p >= 0.5)
            first = False
        score.append(p)
        label.append(view_label == 'marker')
    return np.array(score), np.array(label), starts


def main(rec_dir, halves, lowers, l2s, nears='inf'):
    recs = []
    for path in sorted(glob.glob(os.path.join(rec_dir, 'rec_*.pkl'))):
        with open(path, 'rb') as f:
            recs.append(pickle.load(f)['rec'])
    for half in map(float, halves.split(',')):
        for lower in map(float, lowers.split(',')):
            for l2, near in [(a, b) for a in map(float, l2s.split(','))
                             for b in map(float, nears.split(','))]:
                out = []
                for rec in recs:
                    s, m, starts = late_scores(rec, Band(half, near, lower=lower, l2=l2,
                                                         teacher='approach'))
                    out.append((auc(s, m), (s[m] >= 0.5).mean(),
                                m[s >= 0.5].mean() if (s >= 0.5).any() else np.nan,
                                np.mean(starts)))
                o = np.array(out, float)
                print(json.dumps({'half': half, 'lower': lower, 'l2': l2, 'near': near,
                                  'auc': o[:, 0].round(3).tolist(),
                                  'mean_auc': round(float(o[:, 0].mean()), 3),
                                  'marker_at_0.5': round(float(o[:, 1].mean()), 3),
                                  'precision_at_0.5': round(float(np.nanmean(o[:, 2])), 3),
                                  'first_frames_at_0.5': round(float(o[:, 3].mean()), 3)}),
                      flush=True)


if __name__ == '__main__':
    main(*sys.argv[1:])
