"""Scratch, not part of the package (docs/studies.md, "Ch.7: the proposed online figure on
held-out seeds"): the view-label control with its labels degraded toward the POSMDP's
states, by patching ``PioneerWorld.view_label``. Run from the repository root:

    python docs/results/ch7-heldout-160/degrade.py MODE SEED OUT_DIR

MODE ``splitK``: the label with the camera's world heading in K equal sectors, so each label
is split in K states whose sectors say nothing from run to run once the objects have moved
(fragmentation alone). MODE ``flickerP``: on each frame, with probability P, the label is
replaced by one of the labels met so far, drawn at random (MAP errors alone).

Prints the seed's 20 outcomes and writes OUT_DIR/MODE_SEED.json.
"""

import json
import math
import sys

import numpy as np

sys.path.insert(0, '.')

from smc_ros.studies.fast_path import run_fast_job  # noqa: E402
from smc_ros.studies.protocol import Job, StudyConfig  # noqa: E402
import smc_sim  # noqa: E402


def degraded(view_label, mode, rng):
    seen = []

    def label(world):
        truth = view_label(world)
        if mode.startswith('split'):
            k = int(mode[len('split'):])
            yaw = world.camera_pose()[2] % (2 * math.pi)
            return f'{truth}|{int(yaw // (2 * math.pi / k)) % k}'
        if truth not in seen:
            seen.append(truth)
        if rng.random() < float(mode[len('flicker'):]):
            return seen[int(rng.integers(len(seen)))]
        return truth
    return label


def main(mode, seed, out):
    smc_sim.PioneerWorld.view_label = degraded(smc_sim.PioneerWorld.view_label, mode,
                                               np.random.default_rng(1000 + seed))
    study = StudyConfig(start='marker_ahead', start_distance=(0.45, 0.75), time_limit=60.0,
                        arena='natural')
    rows = run_fast_job(Job('ch7-posmdp', seed, 'label_smdp', study, out)).rows
    with open(f'{out}/{mode}_{seed}.json', 'w') as f:
        json.dump({'reached': [r.reached for r in rows], 't': [r.time_to_goal_s for r in rows],
                   'states': [r.states for r in rows]}, f)
    print(mode, seed, ''.join(str(r.reached) for r in rows), rows[-1].states, flush=True)


if __name__ == '__main__':
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
