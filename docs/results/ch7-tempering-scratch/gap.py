"""Scratch: how far apart the likelihoods of the best two known states are, against the
prior's log-odds, with and without the location term (recursive Bayes, p_new 0.1)."""
from dataclasses import replace
import sys

import numpy as np

from smc_ros.models.posmdp import PosmdpConfig, PosmdpEstimator
from smc_ros.perception import bag_of_words as bow
from smc_ros.perception.fabmap import ChowLiuTree
from smc_ros.studies.posmdp_eval import load_frames

data = bow.load_vocabulary('/tmp/voc/cent.npz')
tree = ChowLiuTree.from_arrays(data)
for loc in (False, True):
    for ffile in sys.argv[1:]:
        fr = load_frames(ffile)
        cfg = replace(PosmdpConfig(), location=loc)
        est = PosmdpEstimator(tree, cfg, None, int(fr.action.max()) + 1)
        gaps, pri, over, newgap = [], [], 0, []
        orig = est.loglik
        seen = {}
        def ll_hook(present, xy, h):
            ll, l_new = orig(present, xy, h)
            seen['ll'], seen['new'] = ll, l_new
            return ll, l_new
        est.loglik = ll_hook
        orig_prior = est.prior
        def pr_hook(action, t=None):
            p, pn = orig_prior(action, t)
            seen['prior'] = p
            return p, pn
        est.prior = pr_hook
        n_known = 0
        for i in range(len(fr)):
            a = int(fr.action[i])
            r = est.update(fr.words[i], fr.u[i], fr.v[i], fr.beam[i], None if a < 0 else a,
                           float(fr.stamps[i]))
            ll = seen['ll']
            ok = np.isfinite(ll)
            if ok.sum() >= 2:
                s = np.sort(ll[ok])[::-1]
                gaps.append(s[0] - s[1])
                p = seen['prior'][ok]
                pri.append(np.log(p.max()) - np.log(p.min()))
                n_known += 1
                if not r.created and r.state != int(np.argmax(np.where(ok, ll, -np.inf))):
                    over += 1
        g = np.array(gaps)
        pr = np.array(pri)
        print(f'{ffile} loc={loc}: frames {n_known}, gap median {np.median(g):.1f} '
              f'q25 {np.percentile(g,25):.1f} q75 {np.percentile(g,75):.1f}; '
              f'prior log-range median {np.median(pr):.1f}; '
              f'gap<prior-range {np.mean(g < pr):.3f}; MAP != argmax ll {over}',
              flush=True)
