"""Scratch, not part of the package (docs/studies.md, "Ch.7: where the goal evidence
lies", a control after the test). Run from the repository root:

    python docs/results/ch7-evidence-bearing-220/scratch/truth_column.py SEEDS OUT \
        VOCABULARY THRESHOLD

The held-out test's learner job (policy ``smdp``, ``evidence_bearing`` 5, the approach
teacher) on each of SEEDS (comma-separated), with ``evidence_threshold`` THRESHOLD, and
one change: the column of a goal-evidence frame is the marker's true image column (from
the simulator's bearing and the camera's 60 degree field; the middle one when the marker
is out of view) instead of where the reader's weight lies. Which frames take a
goal-evidence state is the reader's, as before. So it asks whether the reader's
detection would do if its localisation were perfect. Per seed one JSON line: goals by
block of five runs and runs 16-20's mean time.
"""

import json
import math
import sys

import numpy as np

sys.path.insert(0, '.')
from bearing import STUDY, job_learner  # noqa: E402  (this folder's)

from smc_ros.models import goal_evidence  # noqa: E402
from smc_ros.studies import fast_path  # noqa: E402
from smc_ros.studies.protocol import Job  # noqa: E402

HALF_FOV = math.radians(30.0)


def main(seeds, out, vocabulary, threshold):
    now = {}
    decide = fast_path.FastPath.decide

    def decide_(self, t):
        now['bearing'] = self.marker_bearing() if self._info else None
        return decide(self, t)

    def column_(self, words, u, v, bins):
        b = now.get('bearing')
        if b is None:
            return bins // 2
        col = 0.5 - math.tan(b) / (2.0 * math.tan(HALF_FOV))     # 0 left, 1 right
        return int(np.clip(int(col * bins), 0, bins - 1))

    fast_path.FastPath.decide = decide_
    goal_evidence.GoalEvidence.column = column_
    learner = job_learner(evidence_threshold=float(threshold))
    for seed in map(int, seeds.split(',')):
        rows = fast_path.run_fast_job(Job('ch7-posmdp', seed, 'smdp', STUDY, out,
                                          learner=learner, vocabulary=vocabulary)).rows
        print(json.dumps({'seed': seed, 'threshold': float(threshold),
                          'blocks': [sum(int(r.reached) for r in rows[k:k + 5])
                                     for k in range(0, 20, 5)],
                          'late_mean_time_s': round(float(np.mean(
                              [r.time_to_goal_s for r in rows[15:20]])), 1)}), flush=True)


if __name__ == '__main__':
    main(*sys.argv[1:])
