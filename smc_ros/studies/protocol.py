"""What a study is, once, for both paths: its jobs, its stages, a run, and how a run is scored.

A study (thesis Ch.4; ``docs/studies.md``) is a set of independent jobs, one per (seed,
policy). A job is one or more *stages*, each a learner with a goal (and perhaps a model
file) that runs ``runs`` episodes. A run resets the world to seed ``1000 * seed + run - 1``
(the same start poses for every policy; with ``scene`` 'fixed' the objects stay where the
seed's scene puts them and only the robot's start changes), starts a new episode of the
learner with its model kept, and steps the loop until the goal is reached or the time limit passes.

How the loop is stepped is the *path*'s business (:class:`RunPath`): the fast path steps the
world and the agent in lock-step in one process (``fast_path``); the ROS path spins the sim,
perception and learner nodes, every observation crossing their topics (``ros_path``). What
is measured is decided here, by :class:`Scorer`, the same way on both: the simulator's ground
truth (marker in view, marker touching the robot) sampled once per camera period of
simulated time. The learners never see it.
"""

from dataclasses import dataclass, field, fields, replace
import math
import os
import shutil
from typing import Optional, Protocol

import numpy as np

from ..config import spec, validate_fields
from ..models.agent import LearnerConfig
from ..models.planner import Goal
from .label_control import LABEL_POLICIES

STUDIES = ('ch4-study1', 'ch4-study2', 'ch4-study3', 'ch4-qsweep', 'ch5-distributed',
           'ch5-bootstrap', 'ch6-appearance', 'ch6-sweep', 'ch7-posmdp')
GOAL_STUDY1 = Goal('beam')
GOAL_STUDY2 = Goal('marker_at', x=0.5, y=0.85, radius=0.12)
GOAL_STUDY3 = Goal('avoid', reward=-1.0)
GOALS = {'ch4-study1': GOAL_STUDY1, 'ch4-study2': GOAL_STUDY2, 'ch4-study3': GOAL_STUDY3,
         'ch4-qsweep': GOAL_STUDY1,
         'ch5-distributed': GOAL_STUDY1, 'ch5-bootstrap': GOAL_STUDY1,
         'ch6-appearance': GOAL_STUDY1, 'ch6-sweep': GOAL_STUDY1, 'ch7-posmdp': GOAL_STUDY1}
POLICIES = {'ch4-study1': ('smdp', 'qlearning', 'qlambda', 'random'),
            'ch4-study2': ('smdp_fresh', 'smdp_reused'),
            'ch4-study3': ('smdp', 'random'),
            # the model-free baseline's own tuning: Q(lambda) on study 1 at each
            # (alpha, lambda, epsilon); the best setting is study 1's 'qlambda'
            'ch4-qsweep': tuple(f'a{a}-l{lam}-e{e}' for a in (0.1, 0.5) for lam in (0.0, 0.9)
                                for e in (0.05, 0.2)),
            'ch5-distributed': ('distributed', 'combinatorial'),
            'ch5-bootstrap': ('fresh', 'bootstrapped'),
            # categories: Ch.6 reading B, the distributed learner on appearance categories
            'ch6-appearance': ('smdp', 'categories', 'qlearning', 'random'),
            'ch7-posmdp': ('smdp', 'random'),
            # Table 6.1: every (T_I, T_matches, v) of three values each, one job per setting;
            # T_matches 2, 3, 5, not 3, 5, 10: a view of the natural arena has ~15 features
            # (median; 5 at the 10th percentile), so 10 matches would make most frames new
            'ch6-sweep': tuple(f'TI{ti}-Tm{tm}-v{v}' for ti in (1.0, 0.8, 0.6)
                               for tm in (2, 3, 5) for v in (0.0004, 0.0025, 0.01))}
# study 1's tuned model-free baseline: Q(lambda) at the best setting of ch4-qsweep
# (docs/studies.md has the sweep); 'qlearning' stays the untuned one-step learner
QLAMBDA = {'alpha': 0.5, 'trace_lambda': 0.9, 'epsilon': 0.2}
# policies a study runs only when asked (--policies): study 1's deep baseline, an optional
# extra (studies/deep_baseline.py), on the perceived features or on the image; and the
# Q(lambda) settings one step past the sweep's edge from its best (a0.5-l0.9-e0.2, at the
# top of every range), to see whether the grid cut the baseline short
DEEP_POLICIES = {'ch4-study1': ('dqn', 'dqn_image')}
EXTRA_POLICIES = {**DEEP_POLICIES,
                  'ch4-qsweep': ('a0.9-l0.9-e0.2', 'a0.5-l0.97-e0.2', 'a0.5-l0.9-e0.4',
                                 'a0.9-l0.97-e0.4'),
                  # a control: the SMDP and random on the simulator's view label as the
                  # state, the partition the POSMDP's states aim at (studies/label_control.py)
                  'ch7-posmdp': ('label_smdp', 'label_random', 'held_random')}
# held_random: random on the POSMDP's states with each action held U(0.5, 1.5) x this many
# seconds whatever the states (learner.random_hold), a baseline the states cannot pace. 1.2
# s is the mean sojourn of random on the goal-evidence states over seeds 180-209 (1.17-1.27
# s with the single shared state; graph_stats.csv links x mean traversals against the runs'
# time, docs/studies.md); --set learner.random_hold=X chooses another
HELD_RANDOM_HOLD = 1.2
ARENAS = {'ch5-distributed': 'multi_object', 'ch5-bootstrap': 'multi_object_cyan',
          'ch6-appearance': 'natural', 'ch6-sweep': 'natural', 'ch7-posmdp': 'natural'}
# (each study's default arena; ch5-bootstrap's stages name their own: the red marker's
# arena, then the cyan one)
STARTS = ('random', 'marker_ahead')    # the simulator's world.start (a test holds them equal)
SCENES = ('random', 'fixed')
# --camera auto: a camera left on auto exposure and auto white balance, as the simulator
# models it (sim/world.py camera_response): each image brought to one mean brightness, and
# each run a new light, each colour channel's gain drawn from U(1 - j, 1 + j)
CAMERAS = ('fixed', 'auto')
AUTO_WHITE_BALANCE_JITTER = 0.15
SCENE_FAST_ONLY = ("scene 'fixed' runs on the fast path only (the sim node's reset takes "
                   'one seed)')
SNAPSHOT_RUNS = 5          # graphs are kept after this run and the last one (seed 0)
SNAPSHOT_COMPONENTS = 8    # ... of at most this many components, those with the highest A_k


@dataclass(frozen=True)
class StudyConfig:
    runs: int = spec(20, 'runs per study', 1, 10000)
    time_limit: float = spec(120.0, 'simulated seconds per run', 1.0, 36000.0)
    camera_rate: float = spec(10.0, 'observations per simulated second', 1.0, 100.0)
    arena: str = spec('single_object', 'arena (the Ch.5 studies choose theirs)',
                      choices=('single_object', 'multi_object', 'multi_object_cyan',
                               'natural', 'natural_checker'))
    start: str = spec('random', "where each run starts the robot: 'random', or "
                      "'marker_ahead' (the marker start_distance ahead, in view: the approach "
                      "alone, docs/studies.md)", choices=STARTS)
    start_distance: tuple = spec((0.8, 1.4), "start 'marker_ahead': the marker's distance "
                                 "from the axle, drawn between the two (m; the simulator's "
                                 "world.start_distance, which checks it)")
    scene: str = spec('random', "where each run puts the objects: 'random' (anew every run), "
                      "or 'fixed' (every run of a seed in that seed's scene, only the robot's "
                      "start drawn anew; the fast path only)", choices=SCENES)
    camera: str = spec('fixed', "the camera's exposure and white balance: 'fixed' (as "
                       "rendered), or 'auto' (CAMERAS above: brightness normalised per "
                       'image, a new white balance each run)', choices=CAMERAS)

    def __post_init__(self):
        validate_fields(self)
        world_config(self)      # what the world would refuse, refused before any job runs
        object.__setattr__(self, 'start_distance', tuple(float(d) for d in self.start_distance))


def world_config(study, arena: Optional[str] = None):
    """The simulator's WorldConfig for ``study`` (in ``arena``, default the study's): the
    camera period, the start and the marker-ahead distance; a ValueError names a world
    parameter the study's settings make invalid."""
    from smc_sim import WorldConfig
    auto = getattr(study, 'camera', 'fixed') == 'auto'
    return WorldConfig(arena=arena or study.arena, control_dt=1.0 / study.camera_rate,
                       start=study.start, start_distance=study.start_distance,
                       auto_exposure=auto,
                       white_balance_jitter=AUTO_WHITE_BALANCE_JITTER if auto else 0.0)


@dataclass(frozen=True)
class RunRecord:
    """One row of ``runs.csv``: a run of one policy, scored from ground truth."""

    seed: int
    policy: str
    run: int
    time_to_goal_s: float      # simulated s until the goal (or the time limit)
    reached: int               # 1 if the goal was reached (0 for the non-terminal study 3)
    collisions: int            # times the marker began to touch the robot
    time_in_view_s: float      # simulated s with the marker in the camera's view
    states: int                # model size after the run (summed over components)
    links: int
    steered: str = ''          # distributed: the component that won most epochs of the run
    beam_by: str = ''          # what broke the beam at the goal (simulator truth, for scoring)
    recurrent: float = float('nan')   # share of the run's frames in states made before the
    #                                   run (one-graph learners; nan: not measured)
    bearing_state: float = float('nan')   # share of the run's marker-in-view frames whose
    #                       bearing (left / ahead / right) the state's earlier runs told
    #                       (:class:`BearingTally`; nan: not measured, or no earlier frames)
    bearing_base: float = float('nan')    # the same share told by the earlier runs'
    #                       commonest bearing alone, whatever the state
    start_bearing_deg: float = float('nan')   # the marker's bearing from the camera at the
    #                       run's start, degrees, left positive (simulator truth, for
    #                       scoring; nan: the marker out of view at the start)
    marker_state_auc: float = float('nan')    # does the state say the marker is in front,
    #                       from the earlier runs alone? AUC over the run's frames
    #                       (:class:`MarkerStateTally`; nan: not measured, or the run's
    #                       frames all of one kind, or no earlier frames)

    @property
    def bearing_scored(self) -> bool:
        """Whether the run has a bearing score (both columns finite)."""
        return math.isfinite(self.bearing_state) and math.isfinite(self.bearing_base)


COLUMNS = tuple(f.name for f in fields(RunRecord))


def policies_of(study_name, extras=False):
    """The study's policies (with ``extras``, also those it runs only when asked)."""
    if study_name not in POLICIES:
        raise ValueError(f'study must be one of {STUDIES}, got {study_name!r}')
    return POLICIES[study_name] + (EXTRA_POLICIES.get(study_name, ()) if extras else ())


def learner_config(overrides=None, seed=0) -> LearnerConfig:
    """The learner of a study: the defaults with ``overrides`` (LearnerConfig field names;
    not ``policy`` or ``seed``, which the study sets), validated."""
    overrides = dict(overrides or {})
    fixed = sorted({'policy', 'seed'} & set(overrides))
    if fixed:
        raise ValueError(f'a study sets {fixed} itself; they cannot be overridden')
    known = {f.name for f in fields(LearnerConfig)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f'unknown learner parameter(s) {unknown}; known: {sorted(known)}')
    return replace(LearnerConfig(seed=seed), **overrides)


@dataclass(frozen=True)
class Job:
    """One (seed, policy) of a study: independent of every other job, so any worker runs it."""

    study_name: str
    seed: int
    policy: str
    study: StudyConfig
    out_dir: str
    learner: tuple = ()        # LearnerConfig overrides as sorted (name, value) pairs
    pretrained: str = ''       # ch5-bootstrap: a ch5-distributed output directory whose
    #                            models/ch5-seed<s>.sqlite replace the pretraining stage
    vocabulary: str = ''       # ch6: the vocabulary file appearance perception uses
    appearance: tuple = ()     # AppearanceConfig overrides as sorted (name, value) pairs


@dataclass(frozen=True)
class Stage:
    """A learner that runs ``study.runs`` episodes toward ``goal`` within a job.

    ``label`` names its rows (``pretrain`` rows go to ``pretrain_runs.csv``);
    ``model_file`` (a name under ``out_dir/models``), if any, is created afresh, or copied
    from ``copy_from`` first (study 2 reuses the study-1 model of the same seed)."""

    label: str
    goal: Goal
    learner: LearnerConfig
    model_file: Optional[str] = None
    copy_from: Optional[str] = None
    arena: Optional[str] = None     # the study's arena unless given
    runs: Optional[int] = None      # the study's runs unless given
    view_label: bool = False        # states from the simulator's view label (a control)

    @property
    def scored(self) -> bool:
        return self.label != 'pretrain'


def stages_of(job: Job, prefix: str = '') -> list:
    """The stages of a job. ``prefix`` distinguishes the model files of the two paths."""
    base = learner_config(dict(job.learner), job.seed)
    s, k = job.seed, job.study_name
    if k == 'ch4-study1' and job.policy in EXTRA_POLICIES[k]:      # not an epoch learner
        return [Stage(job.policy, GOAL_STUDY1, base)]
    if k == 'ch4-study1':
        model = f'{prefix}study1-seed{s}.sqlite' if job.policy == 'smdp' else None
        cfg = replace(base, policy='qlearning', **QLAMBDA) if job.policy == 'qlambda' \
            else replace(base, policy=job.policy)
        return [Stage(job.policy, GOAL_STUDY1, cfg, model)]
    if k == 'ch4-qsweep':
        alpha, lam, eps = (float(x[1:]) for x in job.policy.split('-'))
        cfg = replace(base, policy='qlearning', alpha=alpha, trace_lambda=lam, epsilon=eps)
        return [Stage(job.policy, GOAL_STUDY1, cfg)]
    if k == 'ch4-study2':
        smdp = replace(base, policy='smdp')
        if job.policy == 'smdp_fresh':
            return [Stage('smdp_fresh', GOAL_STUDY2, smdp)]
        pre = f'{prefix}study2-pretrain-seed{s}.sqlite'
        return [Stage('pretrain', GOAL_STUDY1, smdp, pre),
                Stage('smdp_reused', GOAL_STUDY2, smdp, f'{prefix}study2-reused-seed{s}.sqlite',
                      copy_from=pre)]
    if k == 'ch4-study3':          # nothing terminal: untried actions are not optimistic
        cfg = replace(base, policy='smdp' if job.policy == 'smdp' else 'random', q_untried=0.0)
        return [Stage(job.policy, GOAL_STUDY3, cfg)]
    if k == 'ch5-distributed':
        cfg = replace(base, policy='smdp', model=job.policy)
        model = f'{prefix}ch5-seed{s}.sqlite' if job.policy == 'distributed' else None
        return [Stage(job.policy, GOAL_STUDY1, cfg, model)]
    if k == 'ch5-bootstrap':       # a marker of a new colour, from nothing or from the red one
        cfg = replace(base, policy='smdp', model='distributed')
        first = min(5, job.study.runs)     # the figure is about the new marker's first runs
        if job.policy == 'fresh':
            return [Stage('fresh', GOAL_STUDY1, cfg, arena='multi_object_cyan', runs=first)]
        boot = replace(cfg, bootstrap='best')
        if job.pretrained:
            given = os.path.join(os.path.abspath(job.pretrained), 'models',
                                 f'{prefix}ch5-seed{s}.sqlite')
            return [Stage('bootstrapped', GOAL_STUDY1, boot,
                          f'{prefix}ch5-bootstrapped-seed{s}.sqlite', copy_from=given,
                          arena='multi_object_cyan', runs=first)]
        pre = f'{prefix}ch5-pretrain-seed{s}.sqlite'
        return [Stage('pretrain', GOAL_STUDY1, cfg, pre, arena='multi_object'),
                Stage('bootstrapped', GOAL_STUDY1, replace(cfg, bootstrap='best'),
                      f'{prefix}ch5-bootstrapped-seed{s}.sqlite', copy_from=pre,
                      arena='multi_object_cyan', runs=first)]
    if k == 'ch6-appearance':      # appearance states in the natural arena, beam goal
        cfg = replace(base, policy='smdp', model='categories') \
            if job.policy == 'categories' else \
            replace(base, policy=job.policy, model='appearance')
        return [Stage(job.policy, GOAL_STUDY1, cfg)]
    if k == 'ch7-posmdp' and job.policy in LABEL_POLICIES:     # the view-label control
        cfg = replace(base, policy=LABEL_POLICIES[job.policy], model='single')
        return [Stage(job.policy, GOAL_STUDY1, cfg, view_label=True)]
    if k == 'ch7-posmdp' and job.policy == 'held_random':
        cfg = replace(base, policy='random', model='posmdp',
                      random_hold=base.random_hold or HELD_RANDOM_HOLD)
        return [Stage(job.policy, GOAL_STUDY1, cfg)]
    if k == 'ch7-posmdp':          # the POSMDP's MAP states in the natural arena, beam goal
        cfg = replace(base, policy=job.policy, model='posmdp')
        return [Stage(job.policy, GOAL_STUDY1, cfg)]
    if k == 'ch6-sweep':           # the SMDP on appearance states at one setting
        ti, tm, v = (x[2:] if x.startswith(('TI', 'Tm')) else x[1:]
                     for x in job.policy.split('-'))
        cfg = replace(base, policy='smdp', model='appearance', t_i=float(ti),
                      t_matches=int(tm), v_feature=float(v))
        return [Stage(job.policy, GOAL_STUDY1, cfg)]
    raise ValueError(f'study must be one of {STUDIES}, got {k!r}')


def prepare_model_file(job: Job, stage: Stage) -> Optional[str]:
    """The stage's model path under ``out_dir/models``: removed if left from an earlier run,
    or copied from the stage it reuses; None for a stage that keeps its model in memory."""
    if stage.model_file is None:
        return None
    models = os.path.join(job.out_dir, 'models')
    os.makedirs(models, exist_ok=True)
    path = os.path.join(models, stage.model_file)
    if os.path.exists(path):
        os.remove(path)
    if stage.copy_from:
        source = os.path.join(models, stage.copy_from)     # an absolute path stays itself
        if not os.path.isfile(source):
            raise FileNotFoundError(f'stage {stage.label} starts from {source}, which does '
                                    f'not exist')
        shutil.copyfile(source, path)
    return path


class RunPath(Protocol):
    """How a path steps the loop; the run itself is :func:`run_episode`."""

    agent: object              # the learner's agent (at_goal, graph, values())

    def begin_stage(self, job: Job, stage: Stage, model_path: Optional[str]) -> None: ...

    def end_stage(self) -> None: ...

    def reset(self, world_seed: int, scene_seed: Optional[int] = None) -> None:
        """Place the world for this seed and start a new episode (the model is kept); with
        ``scene_seed`` the objects are placed from it and only the robot from ``world_seed``."""

    def decide(self, t: float) -> None:
        """Let the learner act on what it senses at time ``t`` (a no-op where it runs by
        itself, as the learner node does)."""

    def advance(self) -> float:
        """Move the loop on; return the simulated time now."""

    def truth(self) -> tuple:
        """(marker in view, marker touching the robot) from the simulator, for scoring."""

    def marker_bearing(self) -> Optional[float]:
        """The marker's bearing from the camera (radians, positive to the left) when it is
        in view now, else None: simulator truth (``PioneerWorld.bearing_to``), for scoring
        only."""

    def view_label(self) -> str:
        """What is in front of the camera now (``PioneerWorld.view_label``: simulator
        truth, for scoring only)."""

    def beam_broken_by(self) -> str:
        """The simulator's name of what is across the beam now ('' when clear), for
        scoring only."""

    def component_objects(self) -> dict:
        """{component name: arena body} from the simulator's paint, for scoring only."""

    def expired(self) -> bool:
        """True if the run must end early (the ROS path's wall-clock bound)."""

    def after_run(self) -> None:
        """Make the run durable (checkpoint the model file)."""


AHEAD_DEG = 8.0      # |bearing| up to this is 'ahead' (docs/studies.md: from within 8
#                      degrees, driving forward at once took the marker between the paddles)


def bearing_bin(bearing: float) -> int:
    """0 left, 1 ahead (within :data:`AHEAD_DEG`), 2 right."""
    d = math.degrees(bearing)
    return 1 if abs(d) <= AHEAD_DEG else (0 if d > 0 else 2)


class BearingTally:
    """Does the learner's state tell where the marker is? Over one learner's runs (a stage).

    Each frame with the marker in view is tallied as (the learner's state, the marker's
    bearing bin: left, ahead or right, :func:`bearing_bin`). At the end of a run, each of its
    frames is *told* if the commonest bearing of its state over the earlier runs' frames is
    the frame's (a state the earlier runs never saw with the marker guesses the earlier
    runs' commonest bearing; ties go to the commoner bearing overall); the *base* guesses
    that commonest bearing for every frame. ``bearing_state`` minus ``bearing_base`` is what
    the states carry about the marker's bearing beyond its base rate, counted only on what
    the learner could have known before the run: a state made in the run, or one too coarse
    to follow the marker across the image, scores the base. This is the quantity a learner
    acting on its state needs to turn toward the marker (docs/studies.md, "Does the state
    tell the marker's bearing?")."""

    def __init__(self):
        self.by_state = {}                 # state -> counts per bin over earlier runs
        self.overall = np.zeros(3)
        self._run = []

    def frame(self, state: int, bearing: float) -> None:
        self._run.append((int(state), bearing_bin(bearing)))

    def end_run(self) -> tuple:
        """(bearing_state, bearing_base) of the run just ended (nan, nan without frames or
        earlier frames); its frames then join the earlier runs'."""
        frames, self._run = self._run, []
        out = (float('nan'), float('nan'))
        if frames and self.overall.sum() > 0:
            base = int(np.argmax(self.overall))
            weight = self.overall.sum() + 1.0      # the state's counts first, then overall
            told = sum(int(np.argmax(self.by_state[s] * weight + self.overall)) == b
                       if s in self.by_state else base == b for s, b in frames)
            out = (round(told / len(frames), 4),
                   round(sum(base == b for _, b in frames) / len(frames), 4))
        for s, b in frames:
            self.by_state.setdefault(s, np.zeros(3))[b] += 1
            self.overall[b] += 1
        return out


def auc(score, positive) -> float:
    """The area under the ROC curve of ``score`` for telling ``positive`` frames from the
    rest (Mann-Whitney; tied scores share their rank): 0.5 when the score says nothing,
    1 when every positive scores above every other; nan without both kinds."""
    score, positive = np.asarray(score, float), np.asarray(positive, bool)
    n1, n = int(positive.sum()), len(score)
    if n1 == 0 or n1 == n:
        return float('nan')
    _, inverse, counts = np.unique(score, return_inverse=True, return_counts=True)
    mid = np.cumsum(counts) - (counts - 1) / 2.0          # each distinct score's mean rank
    return float((mid[inverse][positive].sum() - n1 * (n1 + 1) / 2.0) / (n1 * (n - n1)))


class MarkerStateTally:
    """Does the learner's state say the marker is in front, from what earlier runs saw in
    it? Over one learner's runs (a stage); the check docs/studies.md proposes before an
    online figure for states learned from appearance ("Ch.7: what the states know of the
    marker from one run to the next").

    Each frame the learner decides on is tallied as (its state, whether the simulator's
    view label is the marker). At the end of a run each of its frames is scored by the
    marker's share of the frames its state held in the earlier runs, with the earlier
    runs' share over every state as one pseudo-frame (a state the earlier runs never saw
    scores that share); ``end_run`` gives the AUC of that score against the marker being in
    front over the run's frames. 0.5: the states carry nothing from run to run about the
    marker (what a state made anew each run scores); 1: a state held only marker frames
    before. Only what the learner could have known before the run is counted: a state's
    frames in this run join its tally after the run is scored."""

    def __init__(self):
        self.by_state = {}                 # state -> [marker frames, frames], earlier runs
        self.marker = self.frames = 0
        self._run = []

    def frame(self, state: int, marker_in_front: bool) -> None:
        self._run.append((int(state), bool(marker_in_front)))

    def end_run(self) -> float:
        """The AUC of the run just ended (nan without earlier frames or without frames of
        both kinds); its frames then join the earlier runs'."""
        frames, self._run = self._run, []
        out = float('nan')
        if frames and self.frames:
            base = self.marker / self.frames
            score = [(self.by_state[s][0] + base) / (self.by_state[s][1] + 1.0)
                     if s in self.by_state else base for s, _ in frames]
            out = auc(score, [m for _, m in frames])
            out = round(out, 4) if math.isfinite(out) else out
        for s, m in frames:
            c = self.by_state.setdefault(s, [0, 0])
            c[0] += m
            c[1] += 1
            self.marker += m
            self.frames += 1
        return out


class Scorer:
    """The in-view time and the collisions of a run, from ground truth sampled once per
    ``period`` of simulated time (the camera period). A sample credits one period of
    in-view time if the marker is in view; a collision is the marker beginning to touch.
    Where the loop moves on by more than a period between samples (the ROS path may), each
    period passed is credited with what is true now."""

    def __init__(self, period: float):
        self.period = float(period)
        self._next = self.period
        self.in_view_s = 0.0
        self.collisions = 0
        self._touching = False

    def sample(self, t: float, marker_in_view: bool, touching: bool) -> None:
        while t >= self._next - 1e-6:
            self._next += self.period
            if marker_in_view:
                self.in_view_s += self.period
            self.collisions += int(touching and not self._touching)
            self._touching = touching


def run_episode(path: RunPath, world_seed: int, study: StudyConfig, stop_at_goal: bool,
                scene_seed: Optional[int] = None,
                bearings: Optional[BearingTally] = None,
                marker_states: Optional[MarkerStateTally] = None) -> dict:
    """One run: reset, decide and advance until the goal or the time limit; the scored
    fields of a :class:`RunRecord`. ``scene_seed``: the objects' places (``scene`` 'fixed');
    ``bearings``: the stage's tally of state against the marker's bearing;
    ``marker_states``: its tally of state against the marker in front."""
    path.reset(world_seed, scene_seed)
    b0 = path.marker_bearing()
    scorer = Scorer(1.0 / study.camera_rate)
    t, reached = 0.0, False
    graph = getattr(path.agent, 'graph', None)
    known = graph.num_states if graph is not None else None   # states made before this run
    frames = old = 0
    while t < study.time_limit - 1e-9 and not path.expired():
        path.decide(t)
        s = getattr(path.agent, 'current_state', None)
        tallied = known is not None and isinstance(s, (int, np.integer))   # one graph's
        if tallied:
            frames += 1
            old += int(s < known)
            if bearings is not None:
                b = path.marker_bearing()
                if b is not None:
                    bearings.frame(s, b)
        if stop_at_goal and path.agent.at_goal:
            reached = True
            break
        if tallied and marker_states is not None:     # the goal's frame itself not counted
            marker_states.frame(s, path.view_label() == 'marker')
        t = path.advance()
        scorer.sample(t, *path.truth())
    states, links = path.agent.model_size()
    steered = getattr(path.agent, 'steered', {})
    told, base = bearings.end_run() if bearings is not None else (float('nan'),) * 2
    marker_auc = marker_states.end_run() if marker_states is not None else float('nan')
    return {'time_to_goal_s': round(min(t, study.time_limit), 3), 'reached': int(reached),
            'collisions': scorer.collisions, 'time_in_view_s': round(scorer.in_view_s, 3),
            'states': states, 'links': links,
            'steered': max(sorted(steered), key=steered.get) if steered else '',
            'beam_by': path.beam_broken_by() if reached else '',
            'recurrent': round(old / frames, 4) if frames else float('nan'),
            'bearing_state': told, 'bearing_base': base, 'marker_state_auc': marker_auc,
            'start_bearing_deg': float('nan') if b0 is None else round(math.degrees(b0), 2)}


def _snapshot(g, values) -> dict:
    v, x, y, h = g.prototype_arrays()
    src, act, dst, n, _ = g.links()
    return {'v': v.tolist(), 'x': np.nan_to_num(x, nan=-1).tolist(),
            'y': np.nan_to_num(y, nan=-1).tolist(), 'h': h.tolist(),
            'value': values.tolist(), 'src': src.tolist(), 'dst': dst.tolist(),
            'act': act.tolist(), 'n': n.tolist()}


def graph_snapshot(agent) -> dict:
    """The learned graph as plain lists (graphs.json, the graph figures); the distributed
    model's as {'components': {name: graph}} with each component's affordance."""
    if hasattr(agent, 'components'):
        from ..models.distributed import affordance, goal_predictability
        names = sorted(agent.components)
        if len(names) > SNAPSHOT_COMPONENTS:   # the categories learner: the likeliest few
            names = sorted(names, key=lambda k: -goal_predictability(
                agent.components[k].graph, agent.goal))[:SNAPSHOT_COMPONENTS]
        out = {}
        for name in names:
            c = agent.components[name]
            snap = _snapshot(c.graph, c.replan(agent.goal, agent.cfg).V)
            snap['affordance'], snap['reach_probability'] = affordance(c, agent.goal,
                                                                       agent.cfg)
            out[name] = snap
        return {'components': out}
    return _snapshot(agent.graph, agent.values())


@dataclass
class JobResult:
    rows: list                 # RunRecords of the scored stages
    pretrain_rows: list        # RunRecords of study 2's pre-training stage
    snapshots: dict            # '{label}_run{r}' -> graph_snapshot (seed 0 only)
    components: list = field(default_factory=list)   # distributed: affordances at the end
    graph_stats: list = field(default_factory=list)  # the model's links at the end (Table 6.1)


def graph_stats_row(job: Job, stage: Stage, agent) -> dict:
    """Nodes, links and how often the links were traversed, after a stage."""
    n = agent.graph.links()[3] if hasattr(agent, 'graph') else np.zeros(0)
    return {'seed': job.seed, 'policy': stage.label, 'nodes': agent.model_size()[0],
            'links': agent.model_size()[1],
            'mean_traversals': round(float(n.mean()), 4) if len(n) else 0.0,
            'median_traversals': float(np.median(n)) if len(n) else 0.0,
            'links_traversed_once_pct': round(100.0 * float(np.mean(n == 1)), 3)
            if len(n) else 0.0}


def component_rows(job: Job, stage: Stage, agent, objects: dict) -> list:
    """One row per component of a distributed learner after its stage (components.csv):
    its size, affordance A_k, probability of the goal within 30 s, mean value (the design's
    first A_k, for comparison), and what it is in the
    arena (``objects``, simulator truth, for scoring only)."""
    from ..models.distributed import affordance, mean_value
    rows = []
    for name, c in sorted(agent.components.items()):
        a, p = affordance(c, agent.goal, agent.cfg)
        rows.append({'seed': job.seed, 'policy': stage.label, 'component': name,
                     'object': objects.get(name, ''), 'states': c.graph.num_states,
                     'links': c.graph.num_links, 'affordance': round(a, 6),
                     'reach_probability_30s': round(p, 6),
                     'mean_value': round(mean_value(c, agent.goal, agent.cfg), 6),
                     'bootstrapped_from': agent.bootstrapped.get(name, '')})
    return rows


def run_job(job: Job, path: RunPath, prefix: str = '', progress=None) -> JobResult:
    """Every stage of ``job`` on ``path``; ``progress()`` is called after each run."""
    result = JobResult([], [], {})
    for stage in stages_of(job, prefix):
        runs = stage.runs or job.study.runs
        path.begin_stage(job, stage, prepare_model_file(job, stage))
        bearings = BearingTally()
        marker_states = MarkerStateTally()
        try:
            for r in range(1, runs + 1):
                m = run_episode(path, 1000 * job.seed + r - 1, job.study, stage.goal.terminal,
                                job.seed if job.study.scene == 'fixed' else None, bearings,
                                marker_states)
                path.after_run()
                rec = RunRecord(job.seed, stage.label, r, **m)
                (result.rows if stage.scored else result.pretrain_rows).append(rec)
                if job.seed == 0 and r in (SNAPSHOT_RUNS, runs):
                    result.snapshots[f'{stage.label}_run{r}'] = graph_snapshot(path.agent)
                if progress is not None:
                    progress()
            if stage.scored and hasattr(path.agent, 'graph'):
                result.graph_stats.append(graph_stats_row(job, stage, path.agent))
            if stage.scored and hasattr(path.agent, 'components'):
                result.components.extend(component_rows(job, stage, path.agent,
                                                        path.component_objects()))
        finally:
            path.end_stage()
    return result


def runs_per_job(job: Job) -> int:
    """Runs a job makes (for a progress bar)."""
    return sum(stage.runs or job.study.runs for stage in stages_of(job))

