"""Scratch, not part of the package (docs/studies.md, "Ch.7: the likelihood against the
prior"); adapted from ../ch7-location-variants-901/scratch.py. The likelihood tempered by
tau before it meets the prior (both priors).
    python temper.py '{"tau": 0.1, "location": true}' BAG...
"""
from dataclasses import replace
import json
import multiprocessing as mp
import os
import sys

import numpy as np

VOC = '/tmp/voc/cent.npz'
STD = (0.01, 0.05, 0.1, 0.5, 0.9)
REC = (0.01, 0.05, 0.1, 0.5, 0.9, 0.99, 0.999)


def perceive(bag, out):
    from smc_ros.studies.posmdp_eval import read_frames, save_frames
    if not os.path.exists(out):
        save_frames(read_frames(bag, VOC), out)
    return out


def job(args):
    ffile, bag, belief, p, over, tau = args
    from smc_ros.models import posmdp
    from smc_ros.models.posmdp import PosmdpConfig
    from smc_ros.perception import bag_of_words as bow
    from smc_ros.perception.fabmap import ChowLiuTree
    from smc_ros.studies.posmdp_eval import estimate, load_frames, scores
    orig = posmdp.PosmdpEstimator.loglik
    if not hasattr(posmdp.PosmdpEstimator, '_orig_loglik'):
        posmdp.PosmdpEstimator._orig_loglik = orig
    base = posmdp.PosmdpEstimator._orig_loglik
    def loglik(self, present, xy, h):
        ll, l_new = base(self, present, xy, h)
        return ll * tau, l_new * tau
    posmdp.PosmdpEstimator.loglik = loglik
    data = bow.load_vocabulary(VOC)
    cfg = replace(PosmdpConfig(), belief=belief, p_new=p, **over)
    fr = load_frames(ffile)
    st = estimate(fr, ChowLiuTree.from_arrays(data), cfg, data.get('training_bows'))
    s = scores(st, fr.labels)
    return {'bag': bag, 'tau': tau,
            'condition': f'{belief}{"+loc" if cfg.location else ""}-mean_field-p{p:g}',
            'precision': s['precision'], 'recall': s['recall'], 'states': s['states'],
            'labels': s['labels']}


if __name__ == '__main__':
    variant = json.loads(sys.argv[1])
    tau = variant.pop('tau', 1.0)
    std_tau = variant.pop('std_tau', tau)
    bags = sys.argv[2:]
    with mp.get_context('spawn').Pool(2) as pool:
        files = pool.starmap(perceive, [(b, b.rstrip('/') + '.frames.npz') for b in bags])
        pairs = list(zip(files, bags))
        jobs = [(f, b, 'standard', p, variant, std_tau) for f, b in pairs for p in STD] + \
               [(f, b, 'recursive', p, variant, tau) for f, b in pairs for p in REC]
        rows = pool.map(job, jobs)
    from smc_ros.studies.posmdp_eval import equal_recall_by_bag, paired
    loc = variant.get('location', True)
    er = equal_recall_by_bag(rows, loc)
    tag = '+loc' if loc else ''
    a, b = f'recursive{tag}-mean_field-p0.1', f'standard{tag}-mean_field-p0.1'
    keys = ('mean', 'ci95', 'bags_gaining', 'points_spanned')
    out = {'variant': variant, 'tau': tau, 'std_tau': std_tau,
           'bags': [os.path.basename(b) for b in bags],
           'equal_recall': {k: er[k] for k in keys},
           'by_point': {k: round(v['mean'], 4) for k, v in er['by_standard_p_new'].items()},
           'P_p0.1': paired(rows, a, b, 'precision'), 'R_p0.1': paired(rows, a, b, 'recall'),
           'means': {c: [round(np.mean([r[m] for r in rows if r['condition'] == c]), 4)
                         for m in ('precision', 'recall', 'states')]
                     for c in sorted({r['condition'] for r in rows})}}
    print(json.dumps(out))
    with open('results.jsonl', 'a') as f:
        f.write(json.dumps(out) + '\n')
    with open('rows.jsonl', 'a') as f:
        for r in rows:
            f.write(json.dumps({**r, 'variant': variant, 'std_tau': std_tau}) + '\n')
