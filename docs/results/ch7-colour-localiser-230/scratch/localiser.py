"""Scratch, not part of the package (docs/studies.md, "Ch.7: the goal placed by its
colours"). Run from the repository root:

    python docs/results/ch7-colour-localiser-230/scratch/localiser.py SEED OUT VOCABULARY \
        [NAME=VALUE ...]

One ``ch7-posmdp`` learner job (policy ``smdp``) with the test's settings
(``goal_evidence: override``, ``evidence_teacher: approach``, ``evidence_bearing`` 5,
``evidence_threshold`` 0.2, ``evidence_localiser: colour``) from the close start. Prints
one JSON line: goals by block of five runs; how often the beam went from clear to broken
and how many of those breaks taught the localiser (approaches); and, over runs 16-20's
goal-evidence frames with the marker in view, the share whose column is the marker's true
image column (from the simulator's bearing and the camera's 60 degree field; scoring
only), for the column the learner used and for the reader's. ``NAME=VALUE`` changes a
learner parameter (``evidence_localiser=reader``). Output: ``localiser-seed2.jsonl``.
"""

import json
import math
import sys

import numpy as np

sys.path.insert(0, '.')
from smc_ros.models import goal_evidence, posmdp  # noqa: E402
from smc_ros.studies import fast_path  # noqa: E402
from smc_ros.studies.protocol import Job, StudyConfig  # noqa: E402

STUDY = StudyConfig(arena='natural', start='marker_ahead', start_distance=(0.45, 0.75),
                    time_limit=60.0)
LEARNER = {'goal_evidence': 'override', 'evidence_teacher': 'approach',
           'evidence_bearing': 5, 'evidence_threshold': 0.2, 'evidence_localiser': 'colour'}
HALF_FOV = math.radians(30.0)


def true_column(bearing, bins):
    col = 0.5 - math.tan(bearing) / (2.0 * math.tan(HALF_FOV))      # 0 left, 1 right
    return int(np.clip(int(col * bins), 0, bins - 1))


def main(seed, out, vocabulary, *sets):
    now, frames, beam = {'run': 0}, [], {'edges': 0, 'last': False}
    decide, after_run = fast_path.FastPath.decide, fast_path.FastPath.after_run
    state_for = posmdp.PosmdpGraph.state_for
    observe = goal_evidence.ColourLocaliser.observe

    def decide_(self, t):
        now['bearing'] = self.marker_bearing() if self._info else None
        return decide(self, t)

    def after_run_(self):
        now['run'] += 1
        return after_run(self)

    def observe_(self, t, colours, h):
        beam['edges'] += int(bool(h) and not beam['last'])
        beam['last'] = bool(h)
        return observe(self, t, colours, h)

    def state_for_(self, observation, h, action=None, t=None):
        s, created = state_for(self, observation, h, action, t)
        b = now['bearing']
        if self.column >= 0 and b is not None:
            o = observation
            frames.append((now['run'], self.column == true_column(b, self.bearing),
                           self.evidence.column(o.words, o.u, o.v, self.bearing)
                           == true_column(b, self.bearing)))
        return s, created

    fast_path.FastPath.decide, fast_path.FastPath.after_run = decide_, after_run_
    posmdp.PosmdpGraph.state_for = state_for_
    goal_evidence.ColourLocaliser.observe = observe_
    learner = dict(LEARNER)
    for item in sets:
        name, value = item.split('=', 1)
        learner[name] = type(learner[name])(value) if name in learner else value
    localisers = []
    init = goal_evidence.ColourLocaliser.__init__

    def init_(self, *a, **k):
        init(self, *a, **k)
        localisers.append(self)
    goal_evidence.ColourLocaliser.__init__ = init_
    rows = fast_path.run_fast_job(Job('ch7-posmdp', int(seed), 'smdp', STUDY, out,
                                      learner=tuple(sorted(learner.items())),
                                      vocabulary=vocabulary)).rows
    late = [f for f in frames if f[0] >= 15]
    print(json.dumps({
        'seed': int(seed), 'learner': {k: learner[k] for k in sorted(learner)},
        'blocks': [sum(int(r.reached) for r in rows[k:k + 5]) for k in range(0, 20, 5)],
        'late_mean_time_s': round(float(np.mean([r.time_to_goal_s for r in rows[15:20]])), 1),
        'beam_breaks': beam['edges'],
        'breaks_taught': localisers[0].breaks if localisers else None,
        'late_marker_frames_located': len(late),
        'column_right': round(float(np.mean([f[1] for f in late])), 3) if late else None,
        'reader_column_right': round(float(np.mean([f[2] for f in late])), 3)
        if late else None}), flush=True)


if __name__ == '__main__':
    main(*sys.argv[1:])
