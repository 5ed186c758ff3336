"""Scratch, not part of the package (docs/studies.md, "Ch.7: goal evidence"). Run from the
repository root.

    S=docs/results/ch7-goal-evidence-180/scratch/evidence.py
    python $S replay REC_DIR THRESHOLDS [HORIZON]
    python $S teach REC_DIR HORIZON AHEAD
    python $S diag SEED OUT_DIR VOCABULARY

``replay``: the recordings of ``docs/results/ch7-marker-readers/readers.py record`` (the
POSMDP learner's own runs, seed by seed) through :class:`GoalEvidence` frame by frame; per
seed the reader's AUC for the marker in front over runs 16-20, and the study's state check
(runs 16-20) on the states the override would give, THRESHOLDS (comma-separated) making one
shared state per level, beside the view states' own.

``teach``: teacher variants on the same recordings: HORIZON seconds, and AHEAD 1 to take
negatives only from frames the forward action followed (``approach``: the package's
``teacher: approach``, whole approaches); per seed the reader's AUC over
runs 16-20, the share of the marker's frames at p >= 0.5 and their precision, and the
share of the late runs' first frames at p >= 0.5.

``diag``: one ``ch7-posmdp`` job from the close start with ``goal_evidence: override``
(every other default), per run: the clear-beam frames, the marker's, the shared state's,
both, and the actions taken in the shared state.
"""

import glob
import json
import os
import pickle
import sys

import numpy as np

sys.path.insert(0, '.')
from smc_ros.models.goal_evidence import GoalEvidence  # noqa: E402
from smc_ros.studies.protocol import MarkerStateTally, auc  # noqa: E402


def recordings(rec_dir):
    for path in sorted(glob.glob(os.path.join(rec_dir, 'rec_*.pkl'))):
        with open(path, 'rb') as f:
            yield os.path.basename(path)[4:-4], pickle.load(f)['rec']


def replay(rec_dir, thresholds, horizon='3'):
    thresholds = [float(x) for x in thresholds.split(',')]
    for seed, rec in recordings(rec_dir):
        ev = GoalEvidence(500, horizon=float(horizon))
        shared, view = MarkerStateTally(), MarkerStateTally()
        run, score, label, aucs, view_aucs = 0, [], [], [], []
        for r in rec:
            if r[0] == 'r':
                if run:
                    aucs.append(shared.end_run())
                    view_aucs.append(view.end_run())
                ev.end_run()
                run += 1
                continue
            p = ev.observe(r[6], r[1], r[3], r[4])
            if r[4]:
                continue
            marker = r[7] == 'marker'
            level = sum(p >= x for x in thresholds)
            shared.frame(-level if level else r[8], marker)
            view.frame(r[8], marker)
            if run > 15:
                score.append(p)
                label.append(marker)
        aucs.append(shared.end_run())
        view_aucs.append(view.end_run())
        print(json.dumps({'seed': seed, 'thresholds': thresholds, 'horizon': float(horizon),
                          'reader_auc_16_20': round(auc(score, label), 3),
                          'state_auc_16_20': round(float(np.nanmean(aucs[15:])), 3),
                          'view_state_auc_16_20': round(float(np.nanmean(view_aucs[15:])),
                                                        3)}), flush=True)


class AheadEvidence(GoalEvidence):
    """The reader with a teacher that, with ``ahead``, takes negatives only from the frames
    the forward action (index 0) followed."""

    ahead = False

    def observe(self, t, words, v, beam, action=None):
        beam = bool(beam)
        while self._pending and self._pending[0][0] < t - self.horizon:
            _, idx, a = self._pending.popleft()
            if not self.ahead or a == 0:
                self._label(idx, 0)
        if beam:
            if not self._beam and self._pending:
                for _, idx, _ in self._pending:
                    self._label(idx, 1)
                self._pending.clear()
                self.fit()
            self._beam = True
            self.p = 0.0
            return self.p
        self._beam = False
        idx = self.features(words, v)
        self._pending.append((float(t), idx, action))
        self.p = self.score(idx)
        return self.p


def teach(rec_dir, horizon, ahead):
    for seed, rec in recordings(rec_dir):
        if ahead == 'approach':           # the package's teacher, on the frame's action
            ev = GoalEvidence(500, horizon=float(horizon), teacher='approach')
        else:
            ev = AheadEvidence(500, horizon=float(horizon))
            ev.ahead = ahead == '1'
        run, first, score, label, starts = 0, True, [], [], []
        for i, r in enumerate(rec):
            if r[0] == 'r':
                ev.end_run()
                run += 1
                first = True
                continue
            after = rec[i + 1] if i + 1 < len(rec) and rec[i + 1][0] == 'f' else r
            # the action that followed the frame; the approach teacher, as the learner
            # gives it, the one the frame was seen under
            p = ev.observe(r[6], r[1], r[3], r[4], r[5] if ahead == 'approach' else after[5])
            if r[4] or run <= 15:
                first = first and not r[4]
                continue
            if first:
                starts.append(p >= 0.5)
                first = False
            score.append(p)
            label.append(r[7] == 'marker')
        s, m = np.array(score), np.array(label)
        print(json.dumps({'seed': seed, 'horizon': float(horizon), 'teacher': ahead,
                          'positives': len(ev.examples[1]), 'negatives': len(ev.examples[0]),
                          'reader_auc_16_20': round(auc(s, m), 3),
                          'marker_at_0.5': round(float((s[m] >= 0.5).mean()), 3),
                          'precision_at_0.5': round(float(m[s >= 0.5].mean()), 3)
                          if (s >= 0.5).any() else None,
                          'first_frames_at_0.5': round(float(np.mean(starts)), 3)}),
              flush=True)


def diag(seed, out, vocabulary):
    from smc_ros.models import posmdp
    from smc_ros.studies import fast_path
    from smc_ros.studies.protocol import Job, StudyConfig
    rec, now = [], {}
    decide, state_for, end_run = (fast_path.FastPath.decide, posmdp.PosmdpGraph.state_for,
                                  posmdp.PosmdpGraph.end_run)

    def decide_(self, t):
        now['label'] = self._info.get('view_label') if self._info else None
        return decide(self, t)

    def state_for_(self, observation, h, action=None, t=None):
        s, created = state_for(self, observation, h, action, t)
        rec.append((bool(h), now['label'] == 'marker', s in self.evident.values(), action))
        return s, created

    def end_run_(self):
        rec.append(None)
        return end_run(self)
    fast_path.FastPath.decide = decide_
    posmdp.PosmdpGraph.state_for = state_for_
    posmdp.PosmdpGraph.end_run = end_run_
    # the study's arena (a StudyConfig's own default is single_object; the CLI gives
    # ch7-posmdp natural)
    study = StudyConfig(arena='natural', start='marker_ahead', start_distance=(0.45, 0.75),
                        time_limit=60.0)
    rows = fast_path.run_fast_job(Job('ch7-posmdp', int(seed), 'smdp', study, out,
                                      learner=(('goal_evidence', 'override'),),
                                      vocabulary=vocabulary)).rows
    runs = [[]]
    for r in rec:
        if r is None:
            runs.append([])
        else:
            runs[-1].append(r)
    for k, (row, run) in enumerate(zip(rows, [r for r in runs if r]), 1):
        clear = [r for r in run if not r[0]]
        marker = np.array([r[1] for r in clear])
        shared = np.array([r[2] for r in clear])
        acts = np.bincount([r[3] for r in clear if r[2] and r[3] is not None], minlength=4)
        print(k, int(row.reached), len(clear), 'marker', int(marker.sum()), 'E',
              int(shared.sum()), 'E&marker', int((shared & marker).sum()), 'E actions',
              acts.tolist(), flush=True)


if __name__ == '__main__':
    {'replay': replay, 'teach': teach, 'diag': diag}[sys.argv[1]](*sys.argv[2:])
