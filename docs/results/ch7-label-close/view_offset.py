"""Scratch, not part of the package (docs/studies.md, "Ch.7: what a perfect view partition is
worth"): the SMDP on (POSMDP MAP view state, the frame's horizontal offset against that
state's mean word positions, binned), by patching ``PosmdpGraph.state_for``. Run against
commit b88310c from the repository root:

    python docs/results/ch7-label-close/view_offset.py SEED smdp|random OUT_DIR VOCABULARY

Writes OUT_DIR/off0.1_pz0.02_<policy>_<seed>.json (the rows of
view-offset-heldout-140-149.csv).
"""

import json
import sys

import numpy as np

sys.path.insert(0, '.')

from smc_ros.models import posmdp as P  # noqa: E402
from smc_ros.studies.fast_path import run_fast_job  # noqa: E402
from smc_ros.studies.protocol import Job, StudyConfig  # noqa: E402

WIDTH = 0.1      # bin width, image widths (6 degrees of the 60-degree camera)
BINS = 3         # clipped at +-BINS


def offset(est, s, words, u):
    """Median over the frame's words of u minus state s's mean u of that word (words the
    state has shown at least twice); None under two such words."""
    dx = []
    for q, x in zip(words.tolist(), u.tolist()):
        a = est.positions.arrays(q)
        if a is None:
            continue
        r = np.flatnonzero(a[0] == s)
        if len(r) and a[1][r[0]] >= 2:
            dx.append(x - a[2][r[0]][0])
    return float(np.median(dx)) if len(dx) >= 2 else None


def state_for(self, observation, h, action=None, t=None):
    if observation is None:
        words, u, v = np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    else:
        words, u, v = observation.words, observation.u, observation.v
    est = self.estimator.update(words, u, v, h, action, t)
    if not hasattr(self, 'ids'):
        self.ids = {}
    d = offset(self.estimator, est.state, words, u)
    b = 'none' if d is None else int(max(-BINS, min(BINS, round(d / WIDTH))))
    key = (est.state, b)
    if key not in self.ids:
        self.ids[key] = self.add_state(P.PosmdpState(self.estimator.h[est.state]))
        return self.ids[key], True
    return self.ids[key], False


def main(seed, policy, out, vocabulary):
    P.PosmdpGraph.state_for = state_for
    study = StudyConfig(start='marker_ahead', start_distance=(0.45, 0.75), time_limit=60.0,
                        arena='natural')
    rows = run_fast_job(Job('ch7-posmdp', seed, policy, study, out, (), '', vocabulary)).rows
    with open(f'{out}/off{WIDTH}_pz0.02_{policy}_{seed}.json', 'w') as f:
        json.dump({'reached': [r.reached for r in rows], 't': [r.time_to_goal_s for r in rows],
                   'states': [r.states for r in rows], 'recurrent': [r.recurrent for r in rows],
                   'bs': [r.bearing_state for r in rows], 'bb': [r.bearing_base for r in rows]},
                  f)
    print(seed, policy, sum(r.reached for r in rows), rows[-1].states)


if __name__ == '__main__':
    main(int(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4])
