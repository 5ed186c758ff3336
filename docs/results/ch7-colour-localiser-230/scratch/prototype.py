"""Scratch, not part of the package: the prototype of the colour localiser, before the
package code (docs/studies.md, "Ch.7: the goal placed by its colours", "Before the package
code"). Run from the repository root:

    python docs/results/ch7-colour-localiser-230/scratch/prototype.py SEEDS OUT VOCABULARY \
        THRESHOLD pixel

The reader-column test's learner job (``evidence_bearing`` 5, the approach teacher) with
the column of a goal-evidence frame taken from a colour model the beam teaches, computed
here from the job's images: 64 colour classes of the rows below the middle; at each rise
of the beam the middle third of the last 1.5 s of frames are the goal's. Per seed one JSON
line: goals by block, runs 16-20's mean time, and over their goal-evidence frames with the
marker in view the share whose column is the marker's true one, for this pixel model
(``pixel``), a per-feature version of it (``feature``) and the reader's. It writes each
frame's (run, true column, feature, pixel, reader) to ``OUT/../log-SEED-MODE.json``.
Outputs: ``prototype-pixel-seeds0-4.jsonl``; seed 2's frame log,
``prototype-log-2-pixel.json``.
"""
import collections
import json
import os
import sys

import numpy as np

sys.path.insert(0, '.')
from localiser import LEARNER, STUDY, true_column  # noqa: E402  (this folder's)

from smc_ros.models import goal_evidence  # noqa: E402
from smc_ros.studies import fast_path  # noqa: E402
from smc_ros.studies.protocol import Job  # noqa: E402


def job_learner(**changes) -> tuple:
    """The test's learner settings without the colour localiser (the reader's column,
    which this script replaces), with ``changes``."""
    learner = {k: v for k, v in LEARNER.items() if k != 'evidence_localiser'}
    learner.update(changes)
    return tuple(sorted(learner.items()))


K = 64
LOWER = 0.5
BINS = 5


def classes(img):
    q = (img // 64).astype(np.int64)
    return q[..., 0] * 16 + q[..., 1] * 4 + q[..., 2]


def feature_colour(cls, u, v, r=3):
    h, w = cls.shape
    x = np.clip((u * w).astype(int), 0, w - 1)
    y = np.clip((v * h).astype(int), 0, h - 1)
    dx, dy = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1))
    xs = np.clip(x[:, None] + dx.ravel()[None], 0, w - 1)
    ys = np.clip(y[:, None] + dy.ravel()[None], 0, h - 1)
    c = cls[ys, xs]
    n = len(u)
    counts = np.bincount((np.arange(n)[:, None] * K + c).ravel(), minlength=n * K).reshape(n, K)
    return counts.argmax(1)


def main(seeds, out, vocabulary, threshold, mode='feature'):
    st = {}

    def reset_model():
        st.update(pos=np.zeros(K), bg=np.zeros(K), pos_px=np.zeros(K), bg_px=np.zeros(K),
                  ring=collections.deque(), beam=False, now=None, log=[], run=0)

    decide = fast_path.FastPath.decide
    end_run = fast_path.FastPath.after_run

    def decide_(self, t):
        b = self.marker_bearing() if self._info else None
        st['bearing'], st['t'] = b, t
        beam = bool(self._obs['beam'])
        if beam and not st['beam']:
            for (tt, fc, fu, pc) in st['ring']:
                if tt >= t - 1.5:
                    st['pos'] += np.bincount(fc[(fu > 0.33) & (fu < 0.67)], minlength=K)
                    st['pos_px'] += pc
            st['ring'].clear()
        st['beam'] = beam
        return decide(self, t)

    def observe_(self, rgb, stamp=0.0):
        obs = observe(self, rgb, stamp)
        u, v = np.asarray(obs.u, float), np.asarray(obs.v, float)
        keep = (v > LOWER) & np.isfinite(u)
        cls = classes(rgb)
        fc = feature_colour(cls, u[keep], v[keep]) if keep.any() else np.zeros(0, int)
        fu = u[keep]
        h, w = cls.shape
        low = cls[h // 2:]
        st['fc'], st['fu'], st['low'] = fc, fu, low
        if not st['beam']:
            pc = np.bincount(low[:, w // 3: 2 * w // 3].ravel(), minlength=K)
            st['ring'].append((stamp, fc, fu, pc))
            while st['ring'] and st['ring'][0][0] < stamp - 1.5:
                st['ring'].popleft()
            st['bg'] += np.bincount(fc, minlength=K)
            st['bg_px'] += np.bincount(low.ravel(), minlength=K)
        return obs

    def column_(self, words, u, v, bins):
        fc, fu, low = st['fc'], st['fu'], st['low']
        w = low.shape[1]
        def lift(pos, bg):
            return np.log((pos + 1) / (pos.sum() + K)) - np.log((bg + 1) / (bg.sum() + K))
        # feature column
        if st['pos'].sum() > 0 and len(fc):
            wgt = np.maximum(lift(st['pos'], st['bg']), 0)[fc]
            col = np.clip((fu * bins).astype(int), 0, bins - 1)
            mass = np.bincount(col, wgt, bins)
            c_feat = int(np.argmax(mass)) if mass.max() > 0 else bins // 2
        else:
            c_feat = bins // 2
        if st['pos_px'].sum() > 0:
            wp = np.maximum(lift(st['pos_px'], st['bg_px']), 0)[low]
            mass = wp.reshape(low.shape[0], bins, -1).sum(axis=(0, 2)) if w % bins == 0 else \
                np.array([wp[:, int(k * w / bins):int((k + 1) * w / bins)].sum()
                          for k in range(bins)])
            c_px = int(np.argmax(mass)) if mass.max() > 0 else bins // 2
        else:
            c_px = bins // 2
        b = st['bearing']
        if b is None:
            c_true = None
        else:
            c_true = true_column(b, bins)
        c_reader = goal_evidence_column(self, words, u, v, bins)
        st['log'].append((st['run'], c_true, c_feat, c_px, c_reader))
        return {'feature': c_feat, 'pixel': c_px}[mode]

    def after_run_(self):
        st['run'] += 1
        return end_run(self)

    from smc_ros.perception.appearance import AppearancePerception
    observe = AppearancePerception.observe
    AppearancePerception.observe = observe_
    goal_evidence_column = goal_evidence.GoalEvidence.column
    fast_path.FastPath.decide = decide_
    fast_path.FastPath.after_run = after_run_
    goal_evidence.GoalEvidence.column = column_
    learner = job_learner(evidence_threshold=float(threshold))
    for seed in map(int, seeds.split(',')):
        reset_model()
        rows = fast_path.run_fast_job(Job('ch7-posmdp', seed, 'smdp', STUDY, out,
                                          learner=learner, vocabulary=vocabulary)).rows
        lg = [x for x in st['log'] if x[0] >= 15 and x[1] is not None]
        with open(os.path.join(os.path.dirname(os.path.abspath(out)),
                               f'log-{seed}-{mode}.json'), 'w') as f:
            json.dump(st['log'], f)
        acc = {k: round(float(np.mean([x[i] == x[1] for x in lg])), 3) if lg else None
               for i, k in ((2, 'feature'), (3, 'pixel'), (4, 'reader'))}
        print(json.dumps({'seed': seed, 'mode': mode, 'threshold': float(threshold),
                          'blocks': [sum(int(r.reached) for r in rows[k:k + 5])
                                     for k in range(0, 20, 5)],
                          'late_mean_time_s': round(float(np.mean(
                              [r.time_to_goal_s for r in rows[15:20]])), 1),
                          'late_evidence_frames_marker': len(lg),
                          'column_right': acc,
                          'pos_features': int(st['pos'].sum()),
                          'pos_px': int(st['pos_px'].sum())}), flush=True)


if __name__ == '__main__':
    main(*sys.argv[1:])
