"""Scratch, not part of the package (docs/studies.md, "Ch.7: where the goal evidence
lies"). Run from the repository root:

    python docs/results/ch7-evidence-bearing-220/scratch/bearing.py SEED OUT VOCABULARY \
        [NAME=VALUE ...]

One ``ch7-posmdp`` learner job (policy ``smdp``) with the held-out test's settings
(``goal_evidence: override``, ``evidence_teacher: approach``, ``evidence_bearing`` 5,
``evidence_threshold`` 0.2) from the close start, as the study ran it. Over runs 16-20's
clear-beam frames: how many took a goal-evidence state, how many of those show the marker
(simulator truth, for scoring only), the runs' first frames taken, and per column the
frames, the share showing the marker and the marker's mean bearing (degrees, positive to
the left) there. At the end the planner's Q at each goal-evidence state. One JSON line
each. ``NAME=VALUE`` arguments change learner parameters (``evidence_threshold=0.5``).
"""

import collections
import json
import math
import sys

import numpy as np

sys.path.insert(0, '.')
from smc_ros.models import agent as agent_mod  # noqa: E402
from smc_ros.models import posmdp  # noqa: E402
from smc_ros.studies import fast_path  # noqa: E402
from smc_ros.studies.protocol import Job, StudyConfig  # noqa: E402

ACTIONS = ('forward', 'backward', 'rotate_left', 'rotate_right')
STUDY = StudyConfig(arena='natural', start='marker_ahead', start_distance=(0.45, 0.75),
                    time_limit=60.0)


def job_learner(**changes) -> tuple:
    """The held-out test's learner settings with ``changes``, as a Job's ``learner``
    (this folder's other scripts run the same job)."""
    learner = {'goal_evidence': 'override', 'evidence_teacher': 'approach',
               'evidence_bearing': 5, 'evidence_threshold': 0.2}
    learner.update(changes)
    return tuple(sorted(learner.items()))


def main(seed, out, vocabulary, *sets):
    runs, now = [[]], {}
    decide = fast_path.FastPath.decide
    state_for, end_run = posmdp.PosmdpGraph.state_for, posmdp.PosmdpGraph.end_run

    def decide_(self, t):
        b = self.marker_bearing() if self._info else None
        now['bearing'] = None if b is None else math.degrees(b)
        return decide(self, t)

    def state_for_(self, observation, h, action=None, t=None):
        s, created = state_for(self, observation, h, action, t)
        now['graph'] = self
        if not h:
            runs[-1].append((s in self.evident.values(), self.column, now['bearing']))
        return s, created

    choose, agents = agent_mod.SMDPAgent._choose, []

    def choose_(self, s):
        if not agents:
            agents.append(self)
        return choose(self, s)

    def end_run_(self):
        runs.append([])
        return end_run(self)

    fast_path.FastPath.decide = decide_
    posmdp.PosmdpGraph.state_for = state_for_
    posmdp.PosmdpGraph.end_run = end_run_
    agent_mod.SMDPAgent._choose = choose_
    base, changes = dict(job_learner()), {}
    for item in sets:
        name, value = item.split('=', 1)
        changes[name] = type(base[name])(value) if name in base else value
    job = fast_path.run_fast_job(Job('ch7-posmdp', int(seed), 'smdp', STUDY, out,
                                     learner=job_learner(**changes),
                                     vocabulary=vocabulary))
    done = [r for r in runs if r]
    late = [f for run in done[15:20] for f in run]
    firsts = [run[0] for run in done[15:20] if run]
    by_col = collections.defaultdict(list)
    for shared, col, b in late:
        if shared:
            by_col[col].append(b)
    print(json.dumps({
        'seed': int(seed), 'late_reached': sum(int(r.reached) for r in job.rows[15:20]),
        'late_frames': len(late), 'late_marker': sum(b is not None for _, _, b in late),
        'late_shared': sum(s for s, _, _ in late),
        'late_shared_marker': sum(s and b is not None for s, _, b in late),
        'first_frames_shared': sum(f[0] for f in firsts), 'first_frames': len(firsts),
        'columns': {int(c): {'frames': len(v), 'marker': sum(b is not None for b in v),
                             'mean_bearing_deg': round(float(np.mean(
                                 [b for b in v if b is not None])), 1)
                             if any(b is not None for b in v) else None}
                    for c, v in sorted(by_col.items())}}), flush=True)
    g = now['graph']
    plan = agents[0].replan()
    for key, s in sorted(g.evident.items()):
        print(json.dumps({'seed': int(seed), 'key': key, 'state': s,
                          'Q': dict(zip(ACTIONS, np.round(plan.Q[s], 3).tolist())),
                          'departures': agents[0].graph.counts()[s].tolist()}))


if __name__ == '__main__':
    main(*sys.argv[1:])
