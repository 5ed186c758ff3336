"""Scratch, not part of the package (docs/studies.md, "Ch.7: where the goal evidence
lies", after the true-column control). Run from the repository root:

    python docs/results/ch7-evidence-bearing-220/scratch/break_localiser.py SEEDS OUT \
        VOCABULARY THRESHOLD

The held-out test's learner job (``evidence_bearing`` 5, the approach teacher) on each of
SEEDS with ``evidence_threshold`` THRESHOLD, the column of a goal-evidence frame found by
another localiser, taught by the beam alone. When the beam breaks the marker is straight
ahead, between the paddles; so the words seen in the image's middle (|u - 0.5| < 0.1),
below the row, in the last NEAR (1.5) s before a break are taken as the goal's. Each word's
weight is its lift there: log P(in the middle before a break) - log P(below the row in any
clear-beam frame), counts smoothed by 1, kept where positive. The column is where a
frame's near-floor word instances hold most of that weight (the middle one where none
does). The reader still decides which frames take a goal-evidence state. Per seed one JSON
line: goals by block of five runs, runs 16-20's mean time, and over runs 16-20's
goal-evidence frames with the marker in view the share whose column is the marker's true
one (the simulator's bearing, for scoring only) against the reader's column.
"""

import collections
import json
import math
import sys

import numpy as np

sys.path.insert(0, '.')
from bearing import STUDY, job_learner  # noqa: E402  (this folder's)

from smc_ros.models import goal_evidence  # noqa: E402
from smc_ros.studies import fast_path  # noqa: E402
from smc_ros.studies.protocol import Job  # noqa: E402

HALF_FOV, NEAR, MIDDLE = math.radians(30.0), 1.5, 0.1
Reader = goal_evidence.GoalEvidence


class BreakLocaliser(Reader):
    """The package's reader, with the break-taught localiser beside it."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.c_mid, self.c_all = np.zeros(self.n_words), np.zeros(self.n_words)
        self.n_mid = self.n_all = 0
        self.recent = collections.deque()
        self.u = np.zeros(0)

    def observe(self, t, words, v, beam, action=None):
        w, v, u = np.asarray(words, np.int64), np.asarray(v, float), np.asarray(self.u, float)
        if beam and not self._beam:
            for tf, mid in self.recent:
                if tf >= t - NEAR:
                    self.c_mid[mid] += 1
                    self.n_mid += 1
            self.recent.clear()
        elif not beam:
            keep = (v > self.lower) & (w >= 0) & (w < self.n_words)
            self.c_all[np.unique(w[keep])] += 1
            self.n_all += 1
            mid = np.unique(w[keep & (np.abs(u - 0.5) < MIDDLE)])
            self.recent.append((float(t), mid))
            while self.recent and self.recent[0][0] < t - NEAR:
                self.recent.popleft()
        return super().observe(t, words, v, beam, action)

    def lift(self):
        if not self.n_mid:
            return np.zeros(self.n_words)
        return np.maximum(np.log((self.c_mid + 1) / (self.n_mid + 2))
                          - np.log((self.c_all + 1) / (self.n_all + 2)), 0.0)

    def column(self, words, u, v, bins):
        words, u, v = np.asarray(words, np.int64), np.asarray(u, float), np.asarray(v, float)
        keep = (v > self.lower) & (words >= 0) & (words < self.n_words)
        col = np.clip((u[keep] * bins).astype(np.int64), 0, bins - 1)
        mass = np.bincount(col, self.lift()[words[keep]], bins)
        now['reader_column'] = Reader.column(self, words, u, v, bins)
        return int(np.argmax(mass)) if mass.max(initial=0.0) > 0 else bins // 2


now = {}


def main(seeds, out, vocabulary, threshold):
    decide = fast_path.FastPath.decide
    tally = []

    def decide_(self, t):
        now['bearing'] = self.marker_bearing() if self._info else None
        return decide(self, t)

    from smc_ros.models import posmdp
    state_for = posmdp.PosmdpGraph.state_for

    def state_for_(self, observation, h, action=None, t=None):
        if observation is not None:
            self.evidence.u = observation.u
        now['reader_column'] = None
        s, created = state_for(self, observation, h, action, t)
        b = now.get('bearing')
        if self.column >= 0 and b is not None:
            true = int(np.clip(int((0.5 - math.tan(b) / (2 * math.tan(HALF_FOV))) * 5), 0, 4))
            tally.append((now['run'], self.column == true, now['reader_column'] == true))
        return s, created

    end_run = posmdp.PosmdpGraph.end_run

    def end_run_(self):
        now['run'] = now.get('run', 0) + 1
        return end_run(self)

    fast_path.FastPath.decide = decide_
    posmdp.PosmdpGraph.state_for = state_for_
    posmdp.PosmdpGraph.end_run = end_run_
    goal_evidence.GoalEvidence = BreakLocaliser
    learner = job_learner(evidence_threshold=float(threshold))
    for seed in map(int, seeds.split(',')):
        tally.clear()
        now['run'] = 0
        rows = fast_path.run_fast_job(Job('ch7-posmdp', seed, 'smdp', STUDY, out,
                                          learner=learner, vocabulary=vocabulary)).rows
        last = max((r for r, _, _ in tally), default=0)
        late = [(a, b) for r, a, b in tally if r > last - 5]
        print(json.dumps({
            'seed': seed, 'threshold': float(threshold),
            'blocks': [sum(int(r.reached) for r in rows[k:k + 5]) for k in range(0, 20, 5)],
            'late_mean_time_s': round(float(np.mean([r.time_to_goal_s for r in rows[15:20]])),
                                      1),
            'late_marker_frames': len(late),
            'column_right': round(float(np.mean([a for a, _ in late])), 3) if late else None,
            'reader_column_right': round(float(np.mean([b for _, b in late])), 3)
            if late else None}), flush=True)


if __name__ == '__main__':
    main(*sys.argv[1:])
