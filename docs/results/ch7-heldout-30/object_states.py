"""Scratch, not part of the package (docs/studies.md, "Ch.7: the proposed online figure on
held-out seeds"): how the estimators' states hold each object's frames, from the
``assignments.csv`` that ``smc-ros posmdp evaluate`` writes beside its results.

    python docs/results/ch7-heldout-30/object_states.py OUT.csv EVAL_DIR...

For each bag, object and kept condition (recursive and standard Bayes with the location
term, mean-field, p_new 0.1): the object's frames, the share of them whose state's
commonest label is that object, and the object's share of all the frames of the states that
hold any of them (``posmdp evaluate`` now reports these itself, per label, as ``per_label``
and ``objects`` in its ``summary.json``; this reads them from older evaluations' frames).
Objects with fewer than 5 frames in a bag are left out.
"""

import collections
import csv
import os
import sys

sys.path.insert(0, '.')

from smc_ros.studies.posmdp_eval import LABEL_MIN_FRAMES, scores  # noqa: E402

OBJECTS = ('marker', 'drum', 'crate', 'panel')
CONDITIONS = ('recursive+loc-mean_field-p0.1', 'standard+loc-mean_field-p0.1')


def rows_of(eval_dir):
    by_bag = collections.defaultdict(list)
    with open(os.path.join(eval_dir, 'assignments.csv')) as f:
        for r in csv.DictReader(f):
            by_bag[r['bag']].append(r)
    for bag, frames in by_bag.items():
        labels = [r['label'] for r in frames]
        for cond in CONDITIONS:
            figures = scores([int(r[cond]) for r in frames], labels)['per_label']
            for obj in OBJECTS:
                f = figures.get(obj)
                if f is None or f['frames'] < LABEL_MIN_FRAMES:
                    continue
                yield (os.path.basename(bag), cond, obj, f['frames'], f['in_own_state'],
                       f['share_of_states'])


def main(out, eval_dirs):
    with open(out, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['bag', 'condition', 'object', 'frames', 'in_own_state', 'share_of_states'])
        for d in eval_dirs:
            w.writerows(rows_of(d))


if __name__ == '__main__':
    main(sys.argv[1], sys.argv[2:])
