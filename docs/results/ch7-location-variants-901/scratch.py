"""Scratch, not part of the package (docs/studies.md, "Ch.7: the location term's forms and a
fixed-lag smoother, on five tuning bags"). The location term's variants need
``location_variants.diff`` applied to a checkout of 5f4a738 (``location_scale``,
``location_shift``; the plain term is unchanged by it, checked to the last digit on b901);
``lag`` is this file's own fixed-lag smoother over the unchanged estimator.

    PYTHONPATH=CHECKOUT python scratch.py '{"lag": 5}' BAG...

Perceives each bag once (BAG.frames.npz beside it; the vocabulary at VOC), runs standard
Bayes over p_new 0.05-0.9 and recursive over 0.05-0.999 with the variant, and prints (and
appends to results.jsonl) the bag-by-bag precision at equal recall and the p_new 0.1 means.
"""
from dataclasses import replace
import json
import multiprocessing as mp
import os
import sys

import numpy as np

VOC = '/tmp/voc/cent.npz'
STD = (0.05, 0.1, 0.5, 0.9)
REC = (0.05, 0.1, 0.5, 0.9, 0.99, 0.999)


def perceive(bag, out):
    from smc_ros.studies.posmdp_eval import read_frames, save_frames
    if not os.path.exists(out):
        save_frames(read_frames(bag, VOC), out)
    return out


def job(args):
    ffile, bag, belief, p, over = args
    from smc_ros.models.posmdp import PosmdpConfig
    from smc_ros.perception import bag_of_words as bow
    from smc_ros.perception.fabmap import ChowLiuTree
    from smc_ros.studies.posmdp_eval import estimate, load_frames, scores
    data = bow.load_vocabulary(VOC)
    over = dict(over)
    lag = over.pop('lag', 0)
    cfg = replace(PosmdpConfig(), belief=belief, p_new=p, **over)
    fr = load_frames(ffile)
    if lag and belief != 'standard':
        st = estimate_smoothed(fr, ChowLiuTree.from_arrays(data), cfg, lag)
    else:
        st = estimate(fr, ChowLiuTree.from_arrays(data), cfg, data.get('training_bows'))
    s = scores(st, fr.labels)
    return {'bag': bag, 'condition': f'{belief}{"+loc" if cfg.location else ""}-mean_field-p{p:g}',
            'precision': s['precision'], 'recall': s['recall'], 'states': s['states'],
            'labels': s['labels']}


def estimate_smoothed(frames, tree, cfg, lag):
    from smc_ros.models.posmdp import PosmdpEstimator
    est = PosmdpEstimator(tree, cfg, None, int(frames.action.max()) + 1)
    out = np.empty(len(frames), np.int64)
    hist = []            # per frame: (loglik over states then, belief, action, created, state)
    orig_loglik = est.loglik
    last = {}
    def loglik(present, xy, h):
        ll, l_new = orig_loglik(present, xy, h)
        last['ll'] = ll
        return ll, l_new
    est.loglik = loglik
    def smooth(t, j):
        ll_t, b_t, _, created, s_t = hist[t]
        if created:
            return s_t
        n = len(b_t)
        logbeta = np.zeros(n)
        for k in range(j, t, -1):
            ll_k, _, a_k, _, _ = hist[k]
            lk = ll_k[:n] + logbeta
            m = lk.max()
            if not np.isfinite(m):
                continue
            e = np.exp(lk - m)
            nb = np.zeros(n)
            for s in range(n):
                keys, pr = est.transition(s, a_k)
                ok = keys < n
                nb[s] = (pr[ok] * e[keys[ok]]).sum() + cfg.epsilon / n * e.sum()
            logbeta = np.log(np.maximum(nb, 1e-300)) + m
        with np.errstate(divide='ignore'):
            post = np.log(np.maximum(b_t, 1e-300)) + logbeta
        return int(np.argmax(post))
    for i in range(len(frames)):
        a = int(frames.action[i])
        r = est.update(frames.words[i], frames.u[i], frames.v[i], frames.beam[i],
                       None if a < 0 else a, float(frames.stamps[i]))
        ll = last['ll']
        belief = r.belief[:-1] if r.created else r.belief[:len(ll)]
        hist.append((ll if len(ll) else np.zeros(0), belief, a, r.created, r.state))
        out[i] = r.state
        t = i - lag
        if t >= 0:
            out[t] = smooth(t, i)
    return out


if __name__ == '__main__':
    variant = json.loads(sys.argv[1])
    bags = sys.argv[2:]
    with mp.get_context('spawn').Pool(2) as pool:
        files = pool.starmap(perceive, [(b, b.rstrip('/') + '.frames.npz') for b in bags])
        jobs = [(f, b, 'standard', p, variant) for f, b in zip(files, bags) for p in STD] + \
               [(f, b, 'recursive', p, variant) for f, b in zip(files, bags) for p in REC]
        rows = pool.map(job, jobs)
    from smc_ros.studies.posmdp_eval import equal_recall_by_bag, paired
    loc = variant.get('location', True)
    er = equal_recall_by_bag(rows, loc)
    tag = '+loc' if loc else ''
    a, b = f'recursive{tag}-mean_field-p0.1', f'standard{tag}-mean_field-p0.1'
    keys = ('mean', 'ci95', 'bags_gaining', 'points_spanned')
    out = {'variant': variant, 'equal_recall': {k: er[k] for k in keys},
           'by_point': {k: round(v['mean'], 4) for k, v in er['by_standard_p_new'].items()},
           'P_p0.1': paired(rows, a, b, 'precision'), 'R_p0.1': paired(rows, a, b, 'recall'),
           'means_p0.1': {c: [round(np.mean([r[m] for r in rows if r['condition'] == c]), 4)
                              for m in ('precision', 'recall', 'states')] for c in (a, b)}}
    print(json.dumps(out))
    with open('results.jsonl', 'a') as f:
        f.write(json.dumps(out) + '\n')
