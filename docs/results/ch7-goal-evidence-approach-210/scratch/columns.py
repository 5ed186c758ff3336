"""Scratch, not part of the package (docs/studies.md, "Ch.7: goal evidence", after the
replication). Run from the repository root:

    python docs/results/ch7-goal-evidence-approach-210/scratch/columns.py REC_DIR [BINS]

On the recordings of ``docs/results/ch7-marker-readers/readers.py record`` (the POSMDP
learner's own runs from the close start, seed by seed), the goal-evidence reader with the
approach teacher (the package's ``GoalEvidence``, taught online frame by frame as the
learner teaches it) on three feature sets of the near floor's words: ``words`` (the
package's: which words), ``columns`` (which word in which of BINS (3) image columns), and
``both``. Per seed and set, over runs 16-20: the reader's AUC for the marker in front, the
share of the marker's frames at p >= 0.5 and their precision, and the share of the runs'
first frames at p >= 0.5 (the starts show the marker ahead).
"""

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


class ColumnEvidence(GoalEvidence):
    """The reader on (word, image column) pairs, with or without the plain words."""

    def __init__(self, bins, plain, **kwargs):
        super().__init__(N_WORDS * (bins + int(plain)), **kwargs)
        self.bins, self.plain, self.u = bins, plain, np.zeros(0)

    def features(self, words, v):
        words = np.asarray(words, np.int64)
        v, u = np.asarray(v, float), np.asarray(self.u, float)
        keep = (v > self.lower) & (words >= 0) & (words < N_WORDS)
        col = np.clip((u[keep] * self.bins).astype(np.int64), 0, self.bins - 1)
        ids = N_WORDS * (col + int(self.plain)) + words[keep]
        if self.plain:
            ids = np.concatenate([words[keep], ids])
        return np.unique(ids)


def readers(bins):
    return {'words': lambda: GoalEvidence(N_WORDS, teacher='approach'),
            'columns': lambda: ColumnEvidence(bins, False, teacher='approach'),
            'both': lambda: ColumnEvidence(bins, True, teacher='approach')}


def main(rec_dir, bins='3'):
    for path in sorted(glob.glob(os.path.join(rec_dir, 'rec_*.pkl'))):
        seed = os.path.basename(path)[4:-4]
        with open(path, 'rb') as f:
            rec = pickle.load(f)['rec']
        for name, make in readers(int(bins)).items():
            ev = make()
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
            s, m = np.array(score), np.array(label)
            print(json.dumps({
                'seed': seed, 'features': name, 'bins': int(bins),
                'positives': len(ev.examples[1]),
                'reader_auc_16_20': round(auc(s, m), 3),
                'marker_at_0.5': round(float((s[m] >= 0.5).mean()), 3),
                'precision_at_0.5': round(float(m[s >= 0.5].mean()), 3)
                if (s >= 0.5).any() else None,
                'first_frames_at_0.5': round(float(np.mean(starts)), 3)}), flush=True)


if __name__ == '__main__':
    main(*sys.argv[1:])
