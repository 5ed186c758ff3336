"""Scratch (see scratch.py): on one bag's perceived frames, how many frames standard and
recursive Bayes (location term on, p_new 0.1) place wrong (a frame is right when its label
is its state's commonest), and how many the fixed-lag smoother changes.

    PYTHONPATH=CHECKOUT:. python diag.py BAG.frames.npz 5 20
"""
from dataclasses import replace
import sys

import numpy as np
from scratch import estimate_smoothed

from smc_ros.models.posmdp import PosmdpConfig
from smc_ros.perception import bag_of_words as bow
from smc_ros.perception.fabmap import ChowLiuTree
from smc_ros.studies.posmdp_eval import contingency, estimate, load_frames, scores

data = bow.load_vocabulary('/tmp/voc/cent.npz')
tree = ChowLiuTree.from_arrays(data)
fr = load_frames(sys.argv[1])
lab = np.array(fr.labels)
cfg = replace(PosmdpConfig(), p_new=0.1)
f = estimate(fr, tree, cfg)


def right(st):
    ids, names, table = contingency(st, lab)
    com = {i: names[table[k].argmax()] for k, i in enumerate(ids)}
    return np.array([com[s] == name for s, name in zip(st, lab)])



std = estimate(fr, tree, replace(cfg, belief='standard'))
rs, rf = right(std), right(f)
print('std wrong', (~rs).sum(), 'rec wrong', (~rf).sum(), 'mends', (~rs & rf).sum(),
      'breaks', (rs & ~rf).sum())
for L in (int(x) for x in sys.argv[2:]):
    s = estimate_smoothed(fr, tree, cfg, L)
    print(L, 'changed', (s != f).sum(), 'wrong', (~right(s)).sum(),
          scores(s, lab)['precision'], scores(s, lab)['recall'])
