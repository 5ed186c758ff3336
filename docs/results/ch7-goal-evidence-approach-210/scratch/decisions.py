"""Scratch, not part of the package (docs/studies.md, "Ch.7: goal evidence", the
replication). Run from the repository root:

    python docs/results/ch7-goal-evidence-approach-210/scratch/decisions.py SEED OUT VOCABULARY

One ``ch7-posmdp`` job (policy ``smdp``) from the close start with ``goal_evidence:
override`` and ``evidence_teacher: approach``, every other default, as the study ran it;
per run, one JSON line: whether it reached the goal, the first frame's evidence and
whether it took the shared state, the first action, the decisions made in the shared
state (actions by name, and the planner's Q there at the first and the last of them),
the marker's frames and the shared state's; at the end the planner's Q at the shared
state and the departures counted from it. ``--set NAME=VALUE`` arguments after VOCABULARY
change learner parameters (as the study's ``--set learner.NAME=VALUE``).
"""

import json
import sys

import numpy as np

sys.path.insert(0, '.')
from smc_ros.models import agent as agent_mod  # noqa: E402
from smc_ros.models import posmdp  # noqa: E402
from smc_ros.studies import fast_path  # noqa: E402
from smc_ros.studies.protocol import Job, StudyConfig  # noqa: E402

ACTIONS = ('forward', 'backward', 'rotate_left', 'rotate_right')


def main(seed, out, vocabulary, *sets):
    runs, now, agents = [[]], {}, []
    decide = fast_path.FastPath.decide
    state_for, end_run = posmdp.PosmdpGraph.state_for, posmdp.PosmdpGraph.end_run
    choose = agent_mod.SMDPAgent._choose

    def decide_(self, t):
        now['label'] = self._info.get('view_label') if self._info else None
        return decide(self, t)

    def state_for_(self, observation, h, action=None, t=None):
        s, created = state_for(self, observation, h, action, t)
        p = self.evidence.p if self.evidence.ready else float('nan')
        now['graph'] = self
        runs[-1].append(('f', bool(h), now['label'] == 'marker', s in self.evident.values(), p))
        return s, created

    def choose_(self, s):
        a = choose(self, s)
        if not agents:
            agents.append(self)
        shared = s in now['graph'].evident.values()
        q = self.plan.Q[s].round(3).tolist() if shared and self.plan is not None else None
        runs[-1].append(('a', shared, a, q))
        return a

    def end_run_(self):
        runs.append([])
        return end_run(self)

    fast_path.FastPath.decide = decide_
    posmdp.PosmdpGraph.state_for = state_for_
    posmdp.PosmdpGraph.end_run = end_run_
    agent_mod.SMDPAgent._choose = choose_
    study = StudyConfig(arena='natural', start='marker_ahead', start_distance=(0.45, 0.75),
                        time_limit=60.0)
    learner = dict((('goal_evidence', 'override'), ('evidence_teacher', 'approach')))
    for item in sets:
        name, value = item.split('=', 1)
        learner[name] = float(value) if name in ('q_untried', 'epsilon', 'epoch_cost') \
            else value
    learner = tuple(sorted(learner.items()))
    rows = fast_path.run_fast_job(Job('ch7-posmdp', int(seed), 'smdp', study, out,
                                      learner=learner, vocabulary=vocabulary)).rows
    done = [r for r in runs if r]
    for k, (row, run) in enumerate(zip(rows, done), 1):
        frames = [r for r in run if r[0] == 'f' and not r[1]]
        acts = [r for r in run if r[0] == 'a']
        first = frames[0] if frames else None
        print(json.dumps({
            'seed': int(seed), 'run': k, 'reached': int(row.reached),
            'time_s': row.time_to_goal_s,
            'first_p': None if first is None or np.isnan(first[4]) else round(first[4], 3),
            'first_shared': bool(first and first[3]),
            'first_action': ACTIONS[acts[0][2]] if acts else None,
            'shared_actions': [ACTIONS[a] for _, sh, a, _ in acts if sh],
            # the planner's Q at the shared state at its first and last decision there
            'shared_q': [q for _, sh, _, q in acts if sh][:1] +
                        [q for _, sh, _, q in acts if sh][-1:],
            'frames': len(frames), 'marker': sum(r[2] for r in frames),
            'shared': sum(r[3] for r in frames),
            'shared_and_marker': sum(r[2] and r[3] for r in frames)}), flush=True)
    a = agents[0]
    g = now['graph']
    for level, s in sorted(g.evident.items()):
        q = a.replan().Q[s]
        print(json.dumps({'seed': int(seed), 'shared_level': level, 'state': s,
                          'Q': dict(zip(ACTIONS, np.round(q, 3).tolist())),
                          'departures': a.graph.counts()[s].tolist()}))


if __name__ == '__main__':
    main(*sys.argv[1:])
