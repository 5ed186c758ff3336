"""Ch.7 offline: bags with ground truth, and the POSMDP's state estimators scored on them.

``smc-ros posmdp record``: the simulated robot in the ``natural`` arena driven by the POSMDP
learner (``--policy random``, exploring, or ``smdp``, acting toward the beam) or by a fixed
cycle of actions (``sequence``, :func:`action_sequence`, the thesis's way of collecting its
Ch.7 data), written as a
rosbag2 (MCAP) with what the robot's topics carry: ``/camera/image_raw``, ``/ir_bump``,
``/odom``, ``/cmd_vel``, ``/clock``, and ``/sim/view_label`` (``std_msgs/Header``: the
image's stamp and, in ``frame_id``, what is in front of the camera,
:meth:`smc_sim.PioneerWorld.view_label`; ground truth the learner never reads). The world is
stepped in this process (no DDS): the bag is the same whatever the machine's load.

``smc-ros posmdp evaluate BAG...``: every bag's images are perceived once (MSER + ORB words of
the given vocabulary), then each condition (standard or recursive Bayes, location term,
new-place term, p_new) runs the estimator over the same frames; a condition on a bag is a
job, run on a process pool. Scores (docs/algorithms.md section 11): per state its precision
(share of its frames with its most common label), per label its recall (the most of its
frames one state holds), the number of states against the number of labels, the frame
precision (the share of all frames whose state's most common label is theirs: the mean
per state counts a state of one frame, always pure, as much as a state of a thousand), and
pairwise frame-level precision and recall (pairs of frames in one state that share a
label, over pairs in one state / pairs sharing a label) as a check that does not depend on
the mapping. Standard and recursive Bayes are compared bag by bag too (:func:`paired`):
the mean difference, its 95% bootstrap interval and the bags where recursive is at least
standard, since five bags' means move by more than the conditions differ.
"""

from collections import Counter
import csv
from dataclasses import dataclass, replace
import fnmatch
import json
import math
import os
import sys

import numpy as np

from .blocks import mean_ci95

LABEL_TOPIC = '/sim/view_label'
TOPICS = ('/camera/image_raw', '/ir_bump', '/odom', '/cmd_vel', '/clock', LABEL_TOPIC)


# --- recording ---------------------------------------------------------------------------

POLICIES = ('random', 'smdp', 'sequence')


def action_sequence(primitives) -> list:
    """The ``sequence`` policy's cycle, (primitive index, seconds held), repeated for the
    whole bag: a full turn left, forward 2 s, a full turn right, backward 2 s.

    The thesis collects its Ch.7 datasets by "a sequence of actions" (its Fig. 7.5, whose
    content our excerpt does not give); this cycle is our reconstruction of such a
    protocol. The robot turns on two spots 0.3 m apart, one each way, so every view comes
    back once a cycle (35.4 s) under a known action from a known predecessor: the condition
    in which motor information can predict the next view, which random exploration (the
    other policies' bags) gives far less often (docs/studies.md, Ch.7). Needs the default
    primitives' names."""
    index = {p.name: i for i, p in enumerate(primitives)}
    missing = {'forward', 'backward', 'rotate_left', 'rotate_right'} - set(index)
    if missing:
        raise ValueError(f'the sequence policy needs the primitives {sorted(missing)}')
    def full_turn(name):
        return index[name], 2 * math.pi / abs(primitives[index[name]].omega)
    return [full_turn('rotate_left'), (index['forward'], 2.0), full_turn('rotate_right'),
            (index['backward'], 2.0)]


def sequence_action(cycle, t: float) -> int:
    """The primitive ``cycle`` (:func:`action_sequence`) holds at time ``t``."""
    period = sum(d for _, d in cycle)
    t = t % period
    for i, d in cycle:
        if t < d:
            return i
        t -= d
    return cycle[-1][0]


def record_bag(out, vocabulary, seed=0, duration=300.0, policy='random', arena='natural',
               camera_rate=10.0, storage='mcap', progress=None) -> dict:
    """Drive the simulated robot for ``duration`` simulated seconds and write the bag
    ``out`` (a new directory). Returns counts and the labels seen."""
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import Twist
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Header

    from smc_msg_bridge.bag import BagError, _mark_distro
    from smc_msg_bridge.beam import beam_to_range
    from smc_msg_bridge.image import array_to_image
    from smc_sim import PioneerWorld, WorldConfig
    from smc_sim.node import odometry_message

    from ..models.agent import LearnerConfig
    from ..models.exploration import default_primitives
    from ..models.planner import Goal
    from ..models.posmdp import posmdp_agent
    from ..perception.appearance import AppearancePerception
    from ..perception.observation import ros_time

    if os.path.exists(out):
        raise BagError(f'{out} exists; a bag is never overwritten')
    if policy not in POLICIES:
        raise ValueError(f'policy must be one of {list(POLICIES)}, got {policy!r}')
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f'duration must be a positive number of seconds, got {duration}')
    perception = AppearancePerception(vocabulary)
    primitives = default_primitives()
    cycle = action_sequence(primitives) if policy == 'sequence' else None
    agent = None if cycle else posmdp_agent(primitives, LearnerConfig(policy=policy, seed=seed),
                                            Goal('beam'), perception.tree,
                                            perception.training_bows)
    world = PioneerWorld(WorldConfig(arena=arena, control_dt=1.0 / camera_rate))
    typestore = get_typestore(Stores.ROS2_JAZZY)
    writer = Writer(out, version=9, storage_plugin=StoragePlugin[storage.upper()])
    types = {'/camera/image_raw': 'sensor_msgs/msg/Image', '/ir_bump': 'sensor_msgs/msg/Range',
             '/odom': 'nav_msgs/msg/Odometry', '/cmd_vel': 'geometry_msgs/msg/Twist',
             '/clock': 'rosgraph_msgs/msg/Clock', LABEL_TOPIC: 'std_msgs/msg/Header'}
    counts = {t: 0 for t in TOPICS}
    labels = {}
    writer.open()
    try:
        conns = {t: writer.add_connection(t, m, typestore=typestore) for t, m in types.items()}

        def put(topic, msg, t):
            writer.write(conns[topic], int(round(t * 1e9)), serialize_message(msg))
            counts[topic] += 1

        obs, info = world.reset(seed=seed)
        t, steps = 0.0, int(round(duration * camera_rate))
        for k in range(steps):
            sec, nsec = ros_time(t)
            stamp = Time(sec=sec, nanosec=nsec)
            put('/clock', Clock(clock=stamp), t)
            put('/camera/image_raw', array_to_image(obs['image'], 'rgb8', stamp,
                                                    'camera_link'), t)
            put(LABEL_TOPIC, Header(stamp=stamp, frame_id=info['view_label']), t)
            labels[info['view_label']] = labels.get(info['view_label'], 0) + 1
            put('/ir_bump', beam_to_range(obs['beam'], stamp, 'ir_beam_link', length=0.2), t)
            put('/odom', odometry_message(world.odometry, stamp), t)
            if cycle is not None:           # no learner: the cycle drives
                prim = primitives[sequence_action(cycle, t)]
            else:
                agent.resume_after(t, 2.0)
                prim = agent.step(t, perception.observe(obs['image'], t), obs['beam'])
            cmd = Twist()
            cmd.linear.x, cmd.angular.z = float(prim.v), float(prim.omega)
            put('/cmd_vel', cmd, t)
            obs, _, _, _, info = world.step((prim.v, prim.omega))
            t = world.sim_time
            if progress is not None:
                progress(k + 1, steps)
    finally:
        writer.close()
        _mark_distro(out)
        world.close()
    return {'counts': counts, 'labels': dict(sorted(labels.items())),   # no learner: None
            'states': agent.model_size()[0] if agent else None,
            'goals': agent.goals_reached if agent else None}


# --- reading -----------------------------------------------------------------------------

@dataclass
class Frames:
    """A bag's frames as the estimators take them."""

    stamps: np.ndarray
    words: list            # per frame: word ids (int32, repeats kept)
    u: list
    v: list
    beam: np.ndarray       # int
    action: np.ndarray     # the primitive executed before the frame (-1: none yet)
    labels: list           # ground truth per frame

    def __len__(self):
        return len(self.stamps)


def read_frames(bag, vocabulary, progress=None) -> Frames:
    """The bag's camera frames perceived with ``vocabulary``, each with the beam reading,
    the last command before it (as a primitive index) and its ground-truth label."""
    from geometry_msgs.msg import Twist
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Image, Range
    from std_msgs.msg import Header

    from smc_msg_bridge.bag import BagError, read
    from smc_msg_bridge.beam import range_to_beam
    from smc_msg_bridge.image import image_to_rgb

    from ..models.exploration import default_primitives
    from ..perception.appearance import AppearancePerception
    from ..perception.observation import stamp_seconds

    perception = AppearancePerception(vocabulary)
    prims = default_primitives()
    pv = np.array([[p.v, p.omega] for p in prims])
    labels_by_stamp, beams, images, commands = {}, [], [], []
    for topic, _, t_ns, data in read(bag, TOPICS[:4] + (LABEL_TOPIC,)):
        if topic == LABEL_TOPIC:
            h = deserialize_message(data, Header)
            labels_by_stamp[(h.stamp.sec, h.stamp.nanosec)] = h.frame_id
        elif topic == '/ir_bump':
            m = deserialize_message(data, Range)
            beams.append((stamp_seconds(m.header.stamp.sec, m.header.stamp.nanosec),
                          range_to_beam(m)))
        elif topic == '/cmd_vel':
            m = deserialize_message(data, Twist)
            commands.append((t_ns * 1e-9, float(m.linear.x), float(m.angular.z)))
        elif topic == '/camera/image_raw':
            images.append(data)
    beam_at = dict(beams)
    frames = Frames(np.zeros(len(images)), [], [], [], np.zeros(len(images), int),
                    np.full(len(images), -1), [])
    cmd_t = np.array([c[0] for c in commands]) if commands else np.zeros(0)
    for i, data in enumerate(images):
        m = deserialize_message(data, Image)
        key = (m.header.stamp.sec, m.header.stamp.nanosec)
        if key not in labels_by_stamp:
            raise BagError(f'{bag}: image at {key} has no {LABEL_TOPIC} label; record with '
                           f'smc-ros posmdp record')
        t = stamp_seconds(*key)
        o = perception.observe(image_to_rgb(m), t)
        frames.stamps[i] = t
        frames.words.append(o.words)
        frames.u.append(o.u)
        frames.v.append(o.v)
        frames.beam[i] = int(beam_at.get(t, False))
        j = int(np.searchsorted(cmd_t, t - 1e-9)) - 1      # the last command before it
        if j >= 0:
            _, cv, cw = commands[j]
            frames.action[i] = int(np.argmin(((pv - [cv, cw]) ** 2).sum(axis=1)))
        frames.labels.append(labels_by_stamp[key])
        if progress is not None:
            progress(i + 1, len(images))
    return frames


# --- scoring -----------------------------------------------------------------------------

def contingency(states, labels) -> tuple:
    """(state ids, label names, table): table[j, l] is the number of frames of state j
    with label l."""
    names, lab = np.unique(np.asarray(labels), return_inverse=True)
    ids, st = np.unique(np.asarray(states), return_inverse=True)
    table = np.zeros((len(ids), len(names)), np.int64)
    np.add.at(table, (st, lab), 1)
    return ids, names, table


def scores(states, labels) -> dict:
    """Precision per state, recall per label, pairwise P/R (module doc), and per label how
    the states hold its frames (:func:`per_label_scores`)."""
    ids, names, table = contingency(states, labels)
    per_state = table.max(axis=1) / table.sum(axis=1)
    per_label = table.max(axis=0) / table.sum(axis=0)
    figures = per_label_scores(ids, names, table)
    pairs = lambda x: (x * (x - 1) / 2.0).sum()                 # noqa: E731
    same_both = pairs(table.astype(np.float64))
    same_state = pairs(table.sum(axis=1).astype(np.float64))
    same_label = pairs(table.sum(axis=0).astype(np.float64))
    return {'states': int(len(ids)), 'labels': int(len(names)),
            'precision': float(per_state.mean()), 'recall': float(per_label.mean()),
            # each frame counted once (a state of 1 frame is pure and weighs 1 frame here,
            # one state's worth in 'precision')
            'frame_precision': float(table.max(axis=1).sum() / table.sum()),
            'pairwise_precision': float(same_both / same_state) if same_state else 1.0,
            'pairwise_recall': float(same_both / same_label) if same_label else 1.0,
            'per_label_recall': {k: f['recall'] for k, f in figures.items()},
            'per_label': figures}


def per_label_scores(ids, names, table) -> dict:
    """Per label, how the states hold its frames (an object small in the image can be
    recalled by a state that is mostly the view behind it; these tell): ``frames``;
    ``recall`` (the most of them one state holds); ``in_own_state``, the share of them in a
    state whose commonest label is this one; ``share_of_states``, their share of all the
    frames of the states that hold any of them."""
    own = np.zeros(len(names))
    commonest = table.argmax(axis=1)
    np.add.at(own, commonest, table[np.arange(len(ids)), commonest])
    of = table.sum(axis=0)
    out = {}
    for k, name in enumerate(names.tolist()):
        holding = table[:, k] > 0
        out[name] = {'frames': int(of[k]), 'recall': round(float(table[:, k].max() / of[k]), 4),
                     'in_own_state': round(float(own[k] / of[k]), 4),
                     'share_of_states': round(float(of[k] / table[holding].sum()), 4)}
    return out


def estimate(frames: Frames, tree, config, training_bows=None) -> np.ndarray:
    """The MAP state of every frame under ``config`` (a PosmdpConfig)."""
    from ..models.posmdp import PosmdpEstimator
    est = PosmdpEstimator(tree, config, training_bows, int(frames.action.max()) + 1)
    out = np.empty(len(frames), np.int64)
    for i in range(len(frames)):
        a = int(frames.action[i])
        out[i] = est.update(frames.words[i], frames.u[i], frames.v[i], frames.beam[i],
                            None if a < 0 else a, float(frames.stamps[i])).state
    return out


# --- the conditions ----------------------------------------------------------------------

P_NEW_SWEEP = (0.05, 0.1, 0.5, 0.9)
# recursive Bayes makes far fewer states at one p_new (48 at 0.9 where standard makes
# 468, 20 bags), so its sweep goes on until its curve spans standard's recalls
RECURSIVE_SWEEP_EXTRA = (0.99, 0.999)


def condition_name(belief, location, new_place='mean_field', p_new=None, tag='') -> str:
    from ..models.posmdp import PosmdpConfig
    p = PosmdpConfig().p_new if p_new is None else p_new
    return f'{belief}{"+loc" if location else ""}{tag}-{new_place}-p{p:g}'


def conditions(p_new_sweep=P_NEW_SWEEP) -> list:
    """(name, PosmdpConfig overrides): standard vs recursive, each with and without the
    location term and with either new-place term, at the default p_new; recursive with T
    counted between MAP states (``-mapT``, the rule before ``transitions: evidence``),
    recursive with the generators taught only by frames their evidence favours
    (``-learnE``, ``learn: evidence``) and the duration-aware recursive prior (``belief:
    duration``); then
    p_new swept for standard and recursive (recursive further, to 0.999), with and without
    the location term."""
    from ..models.posmdp import PosmdpConfig
    base = PosmdpConfig()
    out = []
    for belief in ('standard', 'recursive'):
        for location in (False, True):
            for new_place in ('mean_field', 'sampled'):
                out.append((condition_name(belief, location, new_place),
                            {'belief': belief, 'location': location,
                             'new_place': new_place}))
    for location in (False, True):
        out.append((condition_name('recursive', location, tag='-mapT'),
                    {'belief': 'recursive', 'location': location, 'transitions': 'map'}))
        out.append((condition_name('recursive', location, tag='-learnE'),
                    {'belief': 'recursive', 'location': location, 'learn': 'evidence'}))
        out.append((condition_name('duration', location),
                    {'belief': 'duration', 'location': location}))
    for location in (False, True):
        for belief in ('standard', 'recursive'):
            extra = RECURSIVE_SWEEP_EXTRA if belief == 'recursive' and p_new_sweep else ()
            for p in tuple(p_new_sweep) + extra:
                if p != base.p_new:
                    out.append((condition_name(belief, location, p_new=p),
                                {'belief': belief, 'location': location, 'p_new': p}))
    return out


def select_conditions(patterns, p_new_sweep=P_NEW_SWEEP) -> list:
    """The :func:`conditions` whose names match any of the shell-style ``patterns`` (all of
    them for none), in their usual order. A pattern that matches no condition is refused
    with the names it could have matched, so a typo does not silently score less."""
    every = conditions(p_new_sweep)
    if not patterns:
        return every
    names = [n for n, _ in every]
    for pat in patterns:
        if not any(fnmatch.fnmatchcase(n, pat) for n in names):
            raise ValueError(f'--conditions {pat!r} matches no condition; they are: '
                             + ', '.join(names))
    return [(n, o) for n, o in every if any(fnmatch.fnmatchcase(n, p) for p in patterns)]


def default_condition() -> str:
    """The name of the condition the learner node runs by default (PosmdpConfig's)."""
    from ..models.posmdp import PosmdpConfig
    c = PosmdpConfig()
    return condition_name(c.belief, c.location, c.new_place)


def paired(rows, a, b, metric, resamples=10_000, seed=0) -> dict:
    """Per bag, ``metric`` of condition ``a`` minus that of ``b``: the mean, a 95% bootstrap
    interval over bags (percentile, ``resamples`` draws, seeded), and how many bags have
    ``a`` at least ``b``. The bags differ far more from each other than the conditions do
    on one bag, so the pairing is what makes a difference of 0.01 readable."""
    by_bag = {}
    for r in rows:
        if r['condition'] in (a, b):
            by_bag.setdefault(r['bag'], {})[r['condition']] = r[metric]
    d = np.array([v[a] - v[b] for v in by_bag.values() if a in v and b in v])
    if not len(d):
        return {}
    mean, ci = mean_ci95(d, resamples, seed)
    return {'mean': mean, 'ci95': ci, 'bags_at_least': int((d >= 0).sum()), 'bags': int(len(d))}


@dataclass(frozen=True)
class EvalJob:
    frames_file: str       # an .npz of a bag's perceived frames
    bag: str
    condition: str
    overrides: tuple
    vocabulary: str


def save_frames(frames: Frames, path):
    lens = np.array([len(w) for w in frames.words], np.int64)
    np.savez_compressed(path, stamps=frames.stamps, lens=lens,
                        words=np.concatenate(frames.words) if len(frames) else np.zeros(0),
                        u=np.concatenate(frames.u) if len(frames) else np.zeros(0),
                        v=np.concatenate(frames.v) if len(frames) else np.zeros(0),
                        beam=frames.beam, action=frames.action,
                        labels=np.array(frames.labels, dtype=str))


def load_frames(path) -> Frames:
    d = np.load(path, allow_pickle=False)
    cut = np.cumsum(d['lens'])[:-1]
    return Frames(d['stamps'], np.split(d['words'], cut), np.split(d['u'], cut),
                  np.split(d['v'], cut), d['beam'], d['action'], d['labels'].tolist())


def _perceive_job(args) -> str:
    """A pool's job: perceive one bag (``(bag, vocabulary, frames file)``) into its file."""
    bag, vocabulary, path = args
    save_frames(read_frames(bag, vocabulary), path)
    return path


def run_eval_job(job: EvalJob) -> dict:
    from ..models.posmdp import PosmdpConfig
    from ..perception import bag_of_words as bow
    from ..perception.fabmap import ChowLiuTree
    data = bow.load_vocabulary(job.vocabulary)
    cfg = replace(PosmdpConfig(), **dict(job.overrides))
    frames = load_frames(job.frames_file)
    states = estimate(frames, ChowLiuTree.from_arrays(data), cfg, data.get('training_bows'))
    out = scores(states, frames.labels)
    out.update({'bag': job.bag, 'condition': job.condition, 'frames': len(frames)})
    if job.condition in per_state_conditions():
        out['assignments'] = states.tolist()
    return out


def per_state_conditions() -> tuple:
    """The conditions whose state of every frame is kept (``assignments.csv``) and drawn
    state by state (``states_<bag>.png``): standard Bayes and the default, recursive,
    everything else as in the default."""
    from ..models.posmdp import PosmdpConfig
    c = PosmdpConfig()
    return (condition_name('standard', c.location, c.new_place), default_condition())


def per_state_scores(states, labels) -> list:
    """Per state, in the order made: (state, frames, its most common label, precision =
    the share of its frames with that label, recall = the share of that label's frames it
    holds): the bars of the thesis's Figs. 7.10-7.11."""
    ids, names, table = contingency(states, labels)
    best = table.argmax(axis=1)
    held = table[np.arange(len(ids)), best]
    return [(int(s), int(n), str(names[b]), float(h / n), float(h / of))
            for s, n, b, h, of in zip(ids, table.sum(axis=1), best, held,
                                      table.sum(axis=0)[best])]


def write_assignments(rows, bag_frames, out_dir, log=print):
    """``assignments.csv`` (bag, frame, stamp, label, then the state each kept condition
    gave the frame) and a ``states_<bag>.png`` per bag, from ``bag_frames`` [(bag, its
    frames file)]; the rows lose their assignments."""
    kept = per_state_conditions()
    by_bag = {}
    for r in rows:
        if 'assignments' in r:
            by_bag.setdefault(r['bag'], {})[r['condition']] = r.pop('assignments')
    if not by_bag:
        return
    with open(os.path.join(out_dir, 'assignments.csv'), 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['bag', 'frame', 'stamp', 'label', *kept])
        for bag, path in bag_frames:
            got = by_bag[bag]
            frames = load_frames(path)
            for i, (t, lab) in enumerate(zip(frames.stamps, frames.labels)):
                w.writerow([bag, i, f'{float(t):.3f}', lab, *(got[c][i] for c in kept)])
            try:
                plot_states(os.path.basename(os.path.normpath(bag)), frames, got, out_dir)
            except Exception as exc:        # a plot failing must not lose the numbers
                log(f'states plot of {bag} not written: {exc!r}')


def plot_states(name, frames, by_condition, out_dir):
    """``states_<name>.png``, a row per kept condition: each state's precision and recall
    as bars (the thesis's Figs. 7.10-7.11), and the state of every frame against time,
    coloured by what the simulator says was in front of the camera (Figs. 7.12, 7.16-7.17:
    when a state held and what it held)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    labels = np.asarray(frames.labels)
    names = sorted(set(labels.tolist()))
    colour = {n: plt.get_cmap('tab20')(k % 20) for k, n in enumerate(names)}
    t = np.asarray(frames.stamps, np.float64) - float(frames.stamps[0])
    fig, axes = plt.subplots(len(by_condition), 2, figsize=(13, 3.6 * len(by_condition)),
                             squeeze=False, gridspec_kw={'width_ratios': [1, 1.6]})
    for row, (cond, states) in zip(axes, by_condition.items()):
        per = per_state_scores(states, labels)
        s = scores(states, labels)
        x = np.arange(len(per))
        row[0].bar(x - 0.2, [q[3] for q in per], 0.4, label='precision',
                   color=[colour[q[2]] for q in per], edgecolor='k', lw=0.4)
        row[0].bar(x + 0.2, [q[4] for q in per], 0.4, label='recall of its label',
                   color='lightgrey', edgecolor='k', lw=0.4)
        row[0].set_ylim(0, 1.05)
        row[0].set_xlabel("state (in the order made; precision bar in its label's colour)")
        row[0].set_title(f'{cond}: P {s["precision"]:.3f}, R {s["recall"]:.3f}, '
                         f'{s["states"]} states / {s["labels"]} labels', fontsize=9)
        row[0].legend(fontsize=7)
        row[1].scatter(t, states, c=[colour[lab] for lab in labels], s=3, marker='|')
        row[1].set_xlabel('time in the bag (s)')
        row[1].set_ylabel('MAP state')
        row[1].set_title('the state of each frame, coloured by the ground-truth label',
                         fontsize=9)
    handles = [plt.Line2D([], [], color=colour[n], marker='s', ls='', label=n) for n in names]
    fig.legend(handles=handles, loc='lower center', ncol=min(len(names), 8), fontsize=7)
    fig.suptitle(f"{name}: the POSMDP's states against ground truth")
    fig.tight_layout(rect=(0, 0.07, 1, 0.97))
    fig.savefig(os.path.join(out_dir, f'states_{name}.png'), dpi=100)
    plt.close(fig)


def evaluate_bags(bags, vocabulary, out_dir, workers=None, p_new_sweep=P_NEW_SWEEP,
                  log=print, patterns=()) -> dict:
    """Every condition (or those ``patterns`` select: :func:`select_conditions`) on every
    bag; writes ``conditions.csv`` (a row per bag and
    condition), ``summary.json`` (means over bags per condition, and the criteria),
    ``assignments.csv`` (the state of every frame under :func:`per_state_conditions`) and the
    plots, with a ``states_<bag>.png`` per bag, into ``out_dir``; the summary records the
    vocabulary (its words' digest and keypoint placement), so :func:`compare_evaluations`
    can say what two evaluations of the same bags differ in."""
    import multiprocessing as mp

    from tqdm import tqdm

    from .runner import describe_vocabulary
    described = describe_vocabulary(vocabulary)      # a broken file refused before any bag
    chosen = select_conditions(patterns, p_new_sweep)  # and a selection matching nothing
    os.makedirs(out_dir, exist_ok=True)
    files = [os.path.join(out_dir, f'frames_{k}.npz') for k in range(len(bags))]
    jobs = [EvalJob(f, os.path.abspath(b), name, tuple(sorted(o.items())),
                    os.path.abspath(vocabulary))
            for f, b in zip(files, bags) for name, o in chosen]
    workers = min(workers or os.cpu_count() or 1, len(jobs))
    side_by_side = workers > 1 and len(bags) > 1
    if not side_by_side:
        for bag, path in zip(bags, files):      # one at a time, with a bar over its frames
            with tqdm(desc=f'perceiving {os.path.basename(os.path.normpath(bag))}',
                      unit='frame', file=sys.stderr) as bar:
                def tick(i, n):
                    bar.total = n
                    bar.update(i - bar.n)
                save_frames(read_frames(bag, vocabulary, tick), path)
    if workers == 1:
        rows = []
        for j in tqdm(jobs, desc='posmdp conditions', unit='job', file=sys.stderr):
            rows.append(run_eval_job(j))
    else:
        from .runner import die_with_parent
        with mp.get_context('spawn').Pool(workers, initializer=die_with_parent) as pool:
            if side_by_side:
                perceive = [(b, vocabulary, f) for b, f in zip(bags, files)]
                for _ in tqdm(pool.imap_unordered(_perceive_job, perceive), total=len(bags),
                              desc='perceiving bags', unit='bag', file=sys.stderr):
                    pass
            rows = list(tqdm(pool.imap(run_eval_job, jobs), total=len(jobs),
                             desc='posmdp conditions', unit='job', file=sys.stderr))
    write_assignments(rows, [(os.path.abspath(b), f) for b, f in zip(bags, files)],
                      out_dir, log)
    return write_results(rows, out_dir, log, vocabulary=described)


def read_conditions(out_dir) -> list:
    """The rows of an evaluation's ``conditions.csv`` (numbers as floats)."""
    path = os.path.join(out_dir, 'conditions.csv')
    try:
        with open(path, newline='') as f:
            rows = list(csv.DictReader(f))
    except OSError as exc:
        raise ValueError(f'{out_dir}: no evaluation here ({exc.strerror}: {path})') from None
    if not rows or not set(FIELDS) <= set(rows[0]):
        raise ValueError(f'{path} is not a conditions table of smc-ros posmdp evaluate')
    return [{k: (v if k in ('bag', 'condition') else float(v)) for k, v in r.items()}
            for r in rows]


def _summary_of(out_dir) -> dict:
    """An evaluation's ``summary.json``, or {} where it has none readable."""
    try:
        with open(os.path.join(out_dir, 'summary.json')) as f:
            return json.load(f)
    except (OSError, ValueError):
        return {}


def _vocabulary_of(out_dir):
    return _summary_of(out_dir).get('vocabulary')


COMPARED = ('precision', 'recall', 'states')


def _evaluations(dirs) -> list:
    """The ``conditions.csv`` rows of each of several evaluation folders (a list per
    folder), refused when one bag is scored under one condition more than once among them."""
    per_dir = [read_conditions(d) for d in dirs]
    counts = Counter((r['bag'], r['condition']) for rows in per_dir for r in rows)
    twice = sorted({bag for (bag, _), n in counts.items() if n > 1})
    if twice:
        raise ValueError(f'{", ".join(dirs)}: bag scored more than once: {", ".join(twice)}')
    return per_dir


def compare_evaluations(base_dirs, new_dirs, resamples=10_000, seed=0) -> dict:
    """Two evaluations of the same bags (say, perceived with two vocabularies): per
    condition and metric, ``new`` minus ``base`` bag by bag, with the mean, a 95% bootstrap
    interval over bags and how many bags have ``new`` at least ``base`` (:func:`paired`).
    Each side may pool several evaluation folders; bags are matched by path, and only bags
    both sides scored are compared."""
    sides = [[r for rows in _evaluations(dirs) for r in rows]
             for dirs in (base_dirs, new_dirs)]
    bags = sorted({r['bag'] for r in sides[0]} & {r['bag'] for r in sides[1]})
    if not bags:
        raise ValueError('the two sides share no bag: compare evaluations of the same bags')
    merged = [dict(r, condition=(side, r['condition']))
              for side, rows in zip(('base', 'new'), sides) for r in rows if r['bag'] in bags]
    common = [c for c in dict.fromkeys(r['condition'] for r in sides[0])
              if c in {r['condition'] for r in sides[1]}]
    out = {'bags': len(bags),
           'only_base': sorted({r['bag'] for r in sides[0]} - set(bags)),
           'only_new': sorted({r['bag'] for r in sides[1]} - set(bags)),
           'base': {'dirs': [os.path.abspath(d) for d in base_dirs],
                    'vocabulary': [_vocabulary_of(d) for d in base_dirs]},
           'new': {'dirs': [os.path.abspath(d) for d in new_dirs],
                   'vocabulary': [_vocabulary_of(d) for d in new_dirs]},
           'new_minus_base': {c: {m: paired(merged, ('new', c), ('base', c), m, resamples,
                                            seed) for m in COMPARED} for c in common}}
    return out


def pool_evaluations(dirs, out_dir, log=print) -> dict:
    """Several evaluations of different bags as one: their ``conditions.csv`` rows scored
    together (``write_results``: the means, every criterion with its interval over all the
    bags, and the plots) into ``out_dir``, with ``pooled_from`` naming the folders. The bags
    must have been perceived with one vocabulary, and no bag may be scored twice."""
    out_abs = os.path.abspath(out_dir)
    if out_abs in (os.path.abspath(d) for d in dirs):
        raise ValueError(f'{out_dir}: the output folder is one of the evaluations pooled')
    per_dir = _evaluations(dirs)
    summaries = [_summary_of(d) for d in dirs]
    vocabularies = [s.get('vocabulary') or {} for s in summaries]
    known = {v['words'] for v in vocabularies if v.get('words')}
    if len(known) > 1:
        raise ValueError('the evaluations were perceived with different vocabularies ('
                         + ', '.join(sorted(known)) + '): pool like with like')
    sources, recall_per_label, per_label = [], {}, {}
    for d, mine, summary, vocab in zip(dirs, per_dir, summaries, vocabularies):
        sources.append({'dir': os.path.abspath(d), 'bags': len({r['bag'] for r in mine}),
                        'vocabulary': vocab.get('words')})
        if not vocab.get('words'):         # evaluations older than the record of it
            log(f'{d}: its vocabulary is not recorded; pooled as given')
        recall_per_label.update(summary.get('per_label_recall') or {})
        for c, by_bag in (summary.get('per_label') or {}).items():
            per_label.setdefault(c, {}).update(by_bag)
    rows = [r for mine in per_dir for r in mine]
    default = default_condition()
    for r in rows:                        # the default's recall per label, bag by bag
        if r['condition'] == default and r['bag'] in recall_per_label:
            r['per_label_recall'] = recall_per_label[r['bag']]
        if r['bag'] in per_label.get(r['condition'], {}):
            r['per_label'] = per_label[r['condition']][r['bag']]
    vocabulary = next((v for v in vocabularies if v.get('words')), None)
    os.makedirs(out_dir, exist_ok=True)
    return write_results(rows, out_dir, log, vocabulary=vocabulary, pooled_from=sources)


FIELDS = ('bag', 'condition', 'frames', 'states', 'labels', 'precision', 'recall',
          'frame_precision', 'pairwise_precision', 'pairwise_recall')


def sweep_p_new(condition, belief, location):
    """The p_new of ``condition`` when it is a point of ``belief``'s mean-field p_new sweep
    with the location term on or off (a name of :func:`condition_name` without a tag), else
    None."""
    head = f'{belief}{"+loc" if location else ""}-mean_field-p'
    tail = condition[len(head):]
    return float(tail) if condition.startswith(head) and tail.replace('.', '', 1).isdigit() \
        else None


def sweep_curve(means, belief, location) -> list:
    """[(mean recall, p_new, mean precision, states)] of the mean-field p_new sweep of one
    prior, in order of recall."""
    return sorted((m['recall'], p, m['precision'], m['states']) for n, m in means.items()
                  if (p := sweep_p_new(n, belief, location)) is not None)


def _precision_at(curve, recall):
    """The precision of a sweep ``curve`` [(recall, precision)] in order of recall at
    ``recall``: linear between its two nearest points, None outside its range."""
    for (r0, p0), (r1, p1) in zip(curve, curve[1:]):
        if r0 <= recall <= r1:
            return p0 if r1 == r0 else p0 + (p1 - p0) * (recall - r0) / (r1 - r0)
    return None


def precision_at_equal_recall(means, location) -> list:
    """For each point of standard Bayes's p_new sweep, recursive Bayes's precision at the
    same recall, read off its own sweep (linear between its two nearest settings; None
    outside its range), and the gain. p_new sets how many states either prior makes, and
    recursive makes fewer at the same p_new (its prior puts the predicted state far above
    (1 - p_new) / |S|), so at one p_new the two sit at different points of the
    precision-recall trade-off; at one recall they do not."""
    rec = [(q[0], q[2]) for q in sweep_curve(means, 'recursive', location)]
    out = []
    for r, p_new, precision, states in sweep_curve(means, 'standard', location):
        at = _precision_at(rec, r)
        out.append({'standard_p_new': p_new, 'recall': round(r, 4),
                    'standard_precision': round(precision, 4),
                    'recursive_precision': None if at is None else round(at, 4),
                    'gain': None if at is None else round(at - precision, 4)})
    return out


def equal_recall_by_bag(rows, location, resamples=10_000, seed=0) -> dict:
    """:func:`precision_at_equal_recall` bag by bag: on each bag, recursive Bayes's
    precision read off its own mean-field p_new sweep at each recall standard Bayes's sweep
    reached there, minus standard's, and the bag's gain the mean over the points its
    recursive sweep spans. Reported: the mean gain over bags with its 95% bootstrap interval
    (bags resampled), how many bags gained, the same per point of standard's sweep, and how
    many of the bags' points were spanned; ``met`` when the interval lies above zero.

    Why bag by bag: the means' curves average bags whose recall differs by more than the
    priors do, so a gain read off them has no interval; paired on each bag it has one, and
    the bags are what varies from one recording to the next (docs/studies.md, "Ch.7:
    precision at equal recall, bag by bag")."""
    curves = {}
    for r in rows:
        for belief in ('standard', 'recursive'):
            p_new = sweep_p_new(r['condition'], belief, location)
            if p_new is not None:
                curves.setdefault(r['bag'], {}).setdefault(belief, []).append(
                    (r['recall'], p_new, r['precision']))
    gains, by_point, spanned, points = [], {}, 0, 0
    for bag in sorted(curves):
        c = curves[bag]
        if 'standard' not in c or len(c.get('recursive', ())) < 2:
            continue
        rec = sorted((q[0], q[2]) for q in c['recursive'])
        mine = []
        for recall, p_new, precision in sorted(c['standard'], key=lambda q: q[1]):
            points += 1
            at = _precision_at(rec, recall)
            if at is not None:
                spanned += 1
                mine.append(at - precision)
                by_point.setdefault(p_new, []).append(at - precision)
        if mine:
            gains.append(float(np.mean(mine)))
    if not gains:
        return {}
    mean, ci = mean_ci95(gains, resamples, seed)
    per_point = {}
    for p_new in sorted(by_point):
        m, interval = mean_ci95(by_point[p_new], resamples, seed)
        per_point[f'{p_new:g}'] = {'mean': m, 'ci95': interval, 'bags': len(by_point[p_new]),
                                   'bags_gaining': int((np.array(by_point[p_new]) > 0).sum())}
    return {'mean': mean, 'ci95': ci, 'bags': len(gains),
            'bags_gaining': int((np.array(gains) > 0).sum()),
            'points_spanned': [spanned, points], 'by_standard_p_new': per_point,
            'met': bool(ci[0] > 0.0)}


def write_results(rows, out_dir, log=print, vocabulary=None, pooled_from=None) -> dict:
    with open(os.path.join(out_dir, 'conditions.csv'), 'w', newline='') as f:
        w = csv.DictWriter(f, FIELDS, extrasaction='ignore')
        w.writeheader()
        for r in rows:
            w.writerow({k: (round(r[k], 6) if isinstance(r[k], float) else r[k])
                        for k in FIELDS})
    means = {}
    for name in dict.fromkeys(r['condition'] for r in rows):
        rs = [r for r in rows if r['condition'] == name]
        means[name] = {k: round(float(np.mean([r[k] for r in rs])), 4)
                       for k in ('states', 'labels', 'precision', 'recall',
                                 'frame_precision', 'pairwise_precision',
                                 'pairwise_recall')}
        means[name]['bags'] = len(rs)
    criteria = {}
    for loc in (False, True):
        for new_place in ('mean_field', 'sampled'):
            sn = condition_name('standard', loc, new_place)
            rn = condition_name('recursive', loc, new_place)
            s, r = means.get(sn), means.get(rn)
            if s and r:
                key = f'recursive_ge_standard{"_loc" if loc else ""}_{new_place}'
                criteria[key] = {'standard': [s['precision'], s['recall']],
                                 'recursive': [r['precision'], r['recall']],
                                 'met': bool(r['precision'] >= s['precision'] and
                                             r['recall'] >= s['recall']),
                                 # recursive minus standard, bag by bag
                                 'paired': {m: paired(rows, rn, sn, m) for m in
                                            ('precision', 'recall', 'frame_precision')}}
    for loc in (False, True):
        dn, rn = condition_name('duration', loc), condition_name('recursive', loc)
        if dn in means and rn in means:
            # the duration-aware prior against the plain recursive one, bag by bag
            criteria[f'duration_minus_recursive{"_loc" if loc else ""}'] = {
                m: paired(rows, dn, rn, m) for m in ('precision', 'recall')}
    for loc in (False, True):
        en = condition_name('recursive', loc, tag='-learnE')
        rn = condition_name('recursive', loc)
        if en in means and rn in means:
            # the generators taught only by frames their evidence favours, against every
            # frame the MAP gives them, bag by bag
            criteria[f'learn_evidence_minus_map{"_loc" if loc else ""}'] = {
                m: paired(rows, en, rn, m) for m in ('precision', 'recall', 'states')}
    for loc in (False, True):
        points = precision_at_equal_recall(means, loc)
        gains = [q['gain'] for q in points if q['gain'] is not None]
        criteria[f'recursive_precision_at_equal_recall{"_loc" if loc else ""}'] = {
            'points': points, 'met': bool(gains) and min(gains) >= 0.0}
        by_bag = equal_recall_by_bag(rows, loc)
        if by_bag:
            criteria[f'recursive_precision_at_equal_recall_by_bag{"_loc" if loc else ""}'] \
                = by_bag
    default = default_condition()
    per_bag = {}
    for r in rows:
        if r['condition'] == default:
            per_bag[r['bag']] = {'states': r['states'], 'labels': r['labels'],
                                 'within_twice': bool(r['states'] <= 2 * r['labels'])}
    criteria['states_within_twice_the_labels'] = {
        'condition': default,
        'per_bag': per_bag, 'met': bool(per_bag) and all(v['within_twice']
                                                        for v in per_bag.values())}
    per_label = {c: {r['bag']: r['per_label'] for r in rows
                     if r['condition'] == c and 'per_label' in r}
                 for c in per_state_conditions()}
    summary = {'vocabulary': vocabulary,
               'conditions': means, 'criteria': criteria, 'default_condition': default,
               'per_label_recall': {r['bag']: r['per_label_recall'] for r in rows
                                    if r['condition'] == default and 'per_label_recall' in r},
               'objects': {c: label_figures(by_bag) for c, by_bag in per_label.items()
                           if by_bag},
               'per_label': per_label}
    if pooled_from is not None:
        summary['pooled_from'] = pooled_from
    with open(os.path.join(out_dir, 'summary.json'), 'w') as f:
        json.dump(summary, f, indent=2)
    try:
        plot_results(rows, means, out_dir)
        if summary['objects']:
            plot_objects(summary['objects'], out_dir)
    except Exception as exc:            # a plot failing must not lose the numbers
        log(f'plots not written: {exc!r}')
    return summary


def plot_objects(objects, out_dir, most=16):
    """objects.png: per label (the ``most`` with the most frames), the share of its frames
    in a state mostly its own (bars) and its share of the frames of the states holding
    them (dots), one colour per kept condition."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    conds = list(objects)
    labels = list(dict.fromkeys(lab for c in conds for lab in objects[c]))
    labels = sorted(labels, key=lambda lab: -max(objects[c].get(lab, {}).get('frames', 0)
                                                 for c in conds))[:most]
    fig, ax = plt.subplots(figsize=(10, 4.5))
    x = np.arange(len(labels))
    width = 0.8 / len(conds)
    for k, (c, colour) in enumerate(zip(conds, ('tab:blue', 'tab:green', 'tab:red'))):
        off = x + (k - (len(conds) - 1) / 2) * width
        own = [objects[c].get(lab, {}).get('in_own_state', np.nan) for lab in labels]
        share = [objects[c].get(lab, {}).get('share_of_states', np.nan) for lab in labels]
        ax.bar(off, own, width, color=colour, alpha=0.75, label=f'{c}: in a state mostly its own')
        ax.plot(off, share, 'o', color=colour, mec='k', ms=5,
                label=f'{c}: its share of the states holding it')
    frames = [max(objects[c].get(lab, {}).get('frames', 0) for c in conds) for lab in labels]
    ax.set_xticks(x, [f'{lab}\n({n})' for lab, n in zip(labels, frames)], rotation=45,
                  ha='right', fontsize=7)
    ax.set_ylim(0, 1)
    ax.set_ylabel("share of the label's frames")
    ax.set_title('how the states hold each label (frames in brackets)')
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, 'objects.png'), dpi=110)
    plt.close(fig)


LABEL_MIN_FRAMES = 5      # a label with fewer frames in a bag is left out of its figures


def label_figures(by_bag, min_frames=LABEL_MIN_FRAMES) -> dict:
    """Per label, over the bags with at least ``min_frames`` of it ({bag: the per_label of
    :func:`scores`}): the bags, the frames, and the means over those bags of
    ``in_own_state`` and ``share_of_states`` (each bag weighs the same, as the means of
    precision and recall do: one bag full of an object does not speak for the rest),
    sorted by frames, most first."""
    acc = {}
    for figures in by_bag.values():
        for label, f in figures.items():
            if f['frames'] < min_frames:
                continue
            a = acc.setdefault(label, [0, 0, 0.0, 0.0])
            a[0] += 1
            a[1] += f['frames']
            a[2] += f['in_own_state']
            a[3] += f['share_of_states']
    return {label: {'bags': b, 'frames': n, 'in_own_state': round(own / b, 4),
                    'share_of_states': round(share / b, 4)}
            for label, (b, n, own, share) in sorted(acc.items(), key=lambda kv: -kv[1][1])}


def plot_results(rows, means, out_dir):
    """precision_recall.png: mean P and R per condition (bars, the bags as dots);
    p_new.png: P, R and states against p_new for standard and recursive Bayes;
    pr_curve.png: precision against recall as p_new varies, one curve per prior."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    names = [n for n in means if n.endswith('-p0.1')]
    fig, ax = plt.subplots(figsize=(10, 4.5))
    x = np.arange(len(names))
    for k, (metric, colour) in enumerate((('precision', 'tab:blue'), ('recall', 'tab:orange'))):
        ax.bar(x + (k - 0.5) * 0.38, [means[n][metric] for n in names], 0.38, label=metric,
               color=colour, alpha=0.8)
        for i, n in enumerate(names):
            ys = [r[metric] for r in rows if r['condition'] == n]
            ax.plot(np.full(len(ys), i + (k - 0.5) * 0.38), ys, 'k.', ms=3)
    ax.set_xticks(x, names, rotation=30, ha='right', fontsize=8)
    ax.set_ylim(0, 1)
    ax.set_ylabel('mean over states / labels')
    ax.set_title('POSMDP state estimation against ground truth (p_new 0.1)')
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, 'precision_recall.png'), dpi=110)
    plt.close(fig)
    curves = [(b, loc, style, colour)
              for loc, colour in ((False, 'tab:blue'), (True, 'tab:green'))
              for b, style in (('standard', 'o--'), ('recursive', 's-'))]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    for belief, loc, style, colour in curves:
        curve = belief + ('+loc' if loc else '')
        ps, keys = [], []
        for n in means:
            if (p := sweep_p_new(n, belief, loc)) is not None:
                ps.append(p)
                keys.append(n)
        order = np.argsort(ps)
        for ax, metric in zip(axes, ('precision', 'recall', 'states')):
            ax.plot(np.array(ps)[order], [means[keys[i]][metric] for i in order], style,
                    color=colour, label=curve)
            ax.set_xscale('logit')          # spreads 0.05 ... 0.999 evenly
            ax.set_xlabel('p_new')
            ax.set_title(metric)
    axes[2].axhline(np.mean([r['labels'] for r in rows]), color='grey', lw=0.8,
                    label='labels')
    axes[2].axhline(2 * np.mean([r['labels'] for r in rows]), color='grey', ls=':', lw=0.8,
                    label='2 x labels')
    axes[0].legend()
    axes[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, 'p_new.png'), dpi=110)
    plt.close(fig)
    # the trade-off p_new sets, one curve per prior: a curve above and right of another
    # is better at every setting, whatever the number of states
    fig, ax = plt.subplots(figsize=(6, 4.8))
    for belief, loc, style, colour in curves:
        pts = sweep_curve(means, belief, loc)
        ax.plot([q[0] for q in pts], [q[2] for q in pts], style, color=colour,
                label=belief + ('+loc' if loc else ''))
        for recall, p_new, precision, states in pts:
            ax.annotate(f'{p_new:g} ({states:.0f})', (recall, precision),
                        fontsize=7, xytext=(3, 3), textcoords='offset points')
    ax.set_xlabel('mean recall per label')
    ax.set_ylabel('mean precision per state')
    ax.set_title('precision-recall over p_new (states)')
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, 'pr_curve.png'), dpi=110)
    plt.close(fig)
