"""Scratch, not part of the package (docs/studies.md, "Ch.7: what the states know of the
marker from one run to the next"). Run from the repository root.

    python docs/results/ch7-marker-readers/readers.py record SEED OUT_DIR VOCABULARY
        [ARENA [SCENE]]
    python docs/results/ch7-marker-readers/readers.py states OUT_DIR VOCABULARY [JSON]
    python docs/results/ch7-marker-readers/readers.py words OUT_DIR [LOWER [READERS]]
    python docs/results/ch7-marker-readers/readers.py beam OUT_DIR [SECONDS [LOWER]]

``record``: one job of ``ch7-posmdp --policies smdp`` from the close start (``--start
marker_ahead --start-distance 0.45,0.75 --time-limit 60``), every default, writing
OUT_DIR/rec_SEED.pkl: per frame what the POSMDP estimator was given (words, positions, beam,
action, stamp), the simulator's view label and the MAP state; a mark at each run's reset.

``states``: replays the recorded frames through a fresh estimator (the PosmdpConfig
overrides in JSON; ``{}`` gives the recorded states again, checked) and scores, frame by
frame, each clear-beam frame by the marker's share of the frames its state had held in the
runs before this one: what earlier runs taught the state about the marker. The AUC of that
score against "the marker is in front" (0.5: the state says nothing; the view-label
control's state: 1), and the within-run version (every earlier frame, this run's too).

``words``: how far a reader given the labels can tell the marker from a frame's words in
scenes it has not seen: seed by seed held out, a logistic regression and a one-layer
network on the frame's binary bag of words, and the 25 nearest frames by Jaccard
similarity of the words (what a view state's matching amounts to).

With LOWER (a row, 0-1 from the top; ``{"lower": 0.5}`` in ``states``' JSON) each reads
only the words below that row.

``beam``: the same logistic reader, seed by seed held out, taught not by the labels but by
the robot's own beam: a clear-beam frame is a positive if the beam broke within SECONDS
(3) after it in its run, and the reader is scored against the label as before; then the
learner's own case, each seed's runs 1-15 teaching and its runs 16-20 read. LOWER as
above (the near floor: the camera is 0.30 m up and pitched 12 degrees down, so the row 0.5
meets the floor about 1.4 m ahead). Prints also the share of the beam's positives the label
calls the marker.
"""

import collections
from dataclasses import replace
import glob
import json
import os
import pickle
import sys

import numpy as np

sys.path.insert(0, '.')
from smc_ros.studies.protocol import auc  # noqa: E402  (the study's own, ties sharing a rank)

BASE_RATE_PRIOR = 0.076      # the marker's share of the natural recordings' clear-beam frames,
#                              one constant for every scene (it only places unseen states)


def record(seed, out, vocabulary, arena='natural', scene='random'):
    from smc_ros.models import posmdp
    from smc_ros.studies import fast_path
    from smc_ros.studies.protocol import Job, StudyConfig
    rec, now = [], {}
    decide, update, reset = (fast_path.FastPath.decide, posmdp.PosmdpEstimator.update,
                             posmdp.PosmdpEstimator.reset)

    def decide_(self, t):
        now['label'] = self._info.get('view_label') if self._info else None
        return decide(self, t)

    def update_(self, words, u, v, h, action=None, t=None):
        e = update(self, words, u, v, h, action, t)
        rec.append(('f', np.asarray(words, np.int32), np.asarray(u, np.float32),
                    np.asarray(v, np.float32), int(bool(h)), action, t, now['label'],
                    e.state))
        return e

    def reset_(self):
        rec.append(('r',))
        return reset(self)
    fast_path.FastPath.decide = decide_
    posmdp.PosmdpEstimator.update = update_
    posmdp.PosmdpEstimator.reset = reset_
    study = StudyConfig(start='marker_ahead', start_distance=(0.45, 0.75), time_limit=60.0,
                        arena=arena, scene=scene)
    rows = fast_path.run_fast_job(Job('ch7-posmdp', seed, 'smdp', study, out,
                                      vocabulary=vocabulary)).rows
    print(seed, ''.join(str(int(r.reached)) for r in rows), rows[-1].states, flush=True)
    with open(os.path.join(out, f'rec_{seed}.pkl'), 'wb') as f:
        pickle.dump({'rec': rec, 'reached': [r.reached for r in rows]}, f)


def recordings(out):
    for path in sorted(glob.glob(os.path.join(out, 'rec_*.pkl'))):
        with open(path, 'rb') as f:
            yield int(path.rsplit('_', 1)[1][:-4]), pickle.load(f)['rec']


def states(out, vocabulary, overrides='{}'):
    from smc_ros.models.posmdp import PosmdpConfig, PosmdpEstimator
    from smc_ros.perception import bag_of_words as bow
    from smc_ros.perception.fabmap import ChowLiuTree
    over = json.loads(overrides)
    lower = over.pop('lower', None)          # not a setting: read only the words below it
    data = bow.load_vocabulary(vocabulary)
    tree = ChowLiuTree.from_arrays(data)
    for seed, rec in recordings(out):
        est = PosmdpEstimator(tree, replace(PosmdpConfig(), **over),
                              data.get('training_bows'), 8)
        count = collections.defaultdict(lambda: [0, 0])
        before, score, within, y, same, frames = {}, [], [], [], 0, 0
        for r in rec:
            if r[0] == 'r':
                est.reset()
                before = {s: tuple(c) for s, c in count.items()}
                continue
            _, w, u, v, h, a, t, label, recorded = r
            if lower is not None:
                w, u, v = w[v > lower], u[v > lower], v[v > lower]
            s = est.update(w, u, v, h, a, t).state
            same += s == recorded
            frames += 1
            if h:
                continue
            m = label == 'marker'
            c0, c = before.get(s, (0, 0)), count[s]
            score.append((c0[0] + BASE_RATE_PRIOR) / (c0[1] + 1))
            within.append((c[0] + BASE_RATE_PRIOR) / (c[1] + 1))
            y.append(m)
            c[0] += m
            c[1] += 1
        y, score = np.array(y, float), np.array(score)
        chosen = score >= np.quantile(score[y > 0], 0.5)      # half the marker frames
        print(json.dumps({'seed': seed, 'overrides': over, 'lower': lower,
                          'states': est.num_states,
                          'same_as_recorded': round(same / frames, 4),
                          'marker_share': round(float(y.mean()), 4),
                          'auc_from_earlier_runs': round(auc(score, y), 4),
                          'precision_at_recall_0.5': round(float(y[chosen].mean()), 4),
                          'auc_within_run': round(auc(np.array(within), y), 4)}), flush=True)


def bags_of_words(out, lower=None, v=500):
    x, y, g = [], [], []
    for seed, rec in recordings(out):
        for r in rec:
            if r[0] == 'f' and not r[4]:
                row = np.zeros(v, np.float32)
                row[r[1] if lower is None else r[1][r[3] > lower]] = 1.0
                x.append(row)
                y.append(r[7] == 'marker')
                g.append(seed)
    return np.array(x), np.array(y, float), np.array(g)


def logistic(xtr, ytr, xte, l2=1e-2, iters=300, lr=0.5):
    w, b = np.zeros(xtr.shape[1]), 0.0
    weight = np.where(ytr > 0, 0.5 / ytr.mean(), 0.5 / (1 - ytr.mean()))   # balanced
    for _ in range(iters):
        grad = (1 / (1 + np.exp(-(xtr @ w + b))) - ytr) * weight
        w -= lr * (xtr.T @ grad / len(ytr) + l2 * w)
        b -= lr * grad.mean()
    return xte @ w + b


def network(xtr, ytr, xte, hidden=64, epochs=30, lr=3e-3, seed=0):
    rng = np.random.default_rng(seed)
    p = [rng.normal(0, xtr.shape[1] ** -0.5, (xtr.shape[1], hidden)), np.zeros(hidden),
         rng.normal(0, hidden ** -0.5, hidden), np.zeros(())]
    m1, m2 = [np.zeros_like(q) for q in p], [np.zeros_like(q) for q in p]
    weight = np.where(ytr > 0, 0.5 / ytr.mean(), 0.5 / (1 - ytr.mean()))
    step = 0
    for _ in range(epochs):
        order = rng.permutation(len(ytr))
        for k in range(0, len(order), 256):
            j = order[k:k + 256]
            a = np.maximum(xtr[j] @ p[0] + p[1], 0)
            gz = (1 / (1 + np.exp(-(a @ p[2] + p[3]))) - ytr[j]) * weight[j] / len(j)
            ga = np.outer(gz, p[2]) * (a > 0)
            grads = (xtr[j].T @ ga + 1e-4 * p[0], ga.sum(0), a.T @ gz, gz.sum())
            step += 1
            for i, gr in enumerate(grads):                            # Adam
                m1[i] = 0.9 * m1[i] + 0.1 * gr
                m2[i] = 0.999 * m2[i] + 0.001 * gr * gr
                p[i] = p[i] - lr * (m1[i] / (1 - 0.9 ** step)) / (
                    np.sqrt(m2[i] / (1 - 0.999 ** step)) + 1e-8)
    return np.maximum(xte @ p[0] + p[1], 0) @ p[2] + p[3]


def nearest(xtr, ytr, xte, k=25):
    out, ntr = np.empty(len(xte)), xtr.sum(1)
    for i in range(0, len(xte), 2000):
        inter = xte[i:i + 2000] @ xtr.T
        jac = inter / np.maximum(xte[i:i + 2000].sum(1)[:, None] + ntr[None, :] - inter, 1)
        out[i:i + 2000] = ytr[np.argpartition(-jac, k, axis=1)[:, :k]].mean(1)
    return out


def words(out, lower=None, readers='logistic,network,nearest25'):
    lower = None if lower is None else float(lower)
    x, y, g = bags_of_words(out, lower)
    known = {'logistic': logistic, 'network': network, 'nearest25': nearest}
    for name, reader in ((n, known[n]) for n in readers.split(',')):
        for seed in np.unique(g).tolist():
            test = g == seed
            score = reader(x[~test], y[~test], x[test])
            yt = y[test]
            chosen = score >= np.quantile(score[yt > 0], 0.5)       # half the marker frames
            print(json.dumps({'reader': name, 'lower': lower, 'held_out_seed': seed,
                              'auc': round(auc(score, yt), 4),
                              'precision_at_recall_0.5': round(float(yt[chosen].mean()), 4),
                              'marker_share': round(float(yt.mean()), 4)}), flush=True)


def beam(out, seconds='3', lower=None, v=500):
    seconds, lower = float(seconds), None if lower is None else float(lower)
    x, y, p, g, k = [], [], [], [], []
    for seed, rec in recordings(out):
        runs = [[]]
        for r in rec:
            if r[0] == 'r':
                runs.append([])
            else:
                runs[-1].append(r)
        for n, run in enumerate(runs):
            broke = [r[6] for r in run if r[4]]
            first = min(broke) if broke else None
            for r in run:
                if r[4]:
                    continue
                row = np.zeros(v, np.float32)
                row[r[1] if lower is None else r[1][r[3] > lower]] = 1.0
                x.append(row)
                y.append(r[7] == 'marker')
                p.append(first is not None and first - seconds <= r[6] < first)
                g.append(seed)
                k.append(n)
    x, y, p, g, k = (np.array(x), np.array(y, float), np.array(p, float), np.array(g),
                     np.array(k))
    print(json.dumps({'seconds': seconds, 'lower': lower, 'beam_positives': int(p.sum()),
                      'marker_share_of_beam_positives': round(float(y[p > 0].mean()), 4),
                      'marker_share': round(float(y.mean()), 4)}), flush=True)
    for seed in np.unique(g).tolist():
        test = g == seed
        score = logistic(x[~test], p[~test], x[test])
        yt = y[test]
        chosen = score >= np.quantile(score[yt > 0], 0.5)
        print(json.dumps({'reader': 'logistic_beam', 'seconds': seconds, 'lower': lower,
                          'held_out_seed': seed, 'auc': round(auc(score, yt), 4),
                          'precision_at_recall_0.5': round(float(yt[chosen].mean()), 4)}),
              flush=True)
    for seed in np.unique(g).tolist():      # the learner's own case: its runs 1-15 teach
        mine, late = g == seed, k > 15      # (k counts from 1: a reset opens each run)
        train, test = mine & ~late, mine & late
        score = logistic(x[train], p[train], x[test])
        print(json.dumps({'reader': 'logistic_beam_runs_1_15', 'seconds': seconds,
                          'lower': lower, 'seed': seed, 'beam_positives':
                          int(p[train].sum()), 'auc_runs_16_20': round(auc(score, y[test]),
                                                                      4)}), flush=True)


if __name__ == '__main__':
    cmd, args = sys.argv[1], sys.argv[2:]
    if cmd == 'record':
        record(int(args[0]), *args[1:])
    elif cmd == 'states':
        states(*args)
    elif cmd == 'beam':
        beam(*args)
    else:
        words(*args)
