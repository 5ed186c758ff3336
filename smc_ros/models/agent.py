"""The online learners: the generative SMDP agent (thesis Ch.4) and its baselines.

Every agent has one interface: ``step(t, observation, beam) -> MotorPrimitive`` called at
camera rate with the observation's stamp ``t`` (seconds), and ``reset_episode()`` between
runs. They share the state generation and the decision-epoch rule (docs/algorithms.md 2-3):

* the observation is o = (v, x, y, h): v = 1 when any coloured component is in view
  (none is named in advance), (x, y) the largest one's centroid, h the IR beam;
* an epoch happens when the generated state changes, or when ``d_max`` seconds passed in
  the same state (a self-link, which teaches the model that the action was slow there);
* at an epoch the link (s_k, a_k, s) is updated with tau = d, the goal is checked, and a
  new action is chosen; between epochs the action is held.

:class:`SMDPAgent` plans with semi-Markov value iteration (``smc_ros.models.planner``) after every
epoch (warm-started; each epoch charged ``epoch_cost`` seconds on top of its duration, a
choice of ours that the thesis does not make: without it the learned policy dithers
between neighbouring states; docs/learner.md has the measurement), explores with
optimism for untried actions fed through the iteration plus epsilon-greedy, or optionally
"random until the first success"; ``policy='random'`` makes it the random baseline on the
same epochs. :class:`QLearningAgent` is tabular Q-learning on the same states and epochs
(the SMDP form of the update, discount gamma^(tau + epoch_cost)).

An optional ``store`` (``smc_ros.models.model_store.ModelStore``) receives every epoch in one
transaction, so a crash loses nothing learned before it.
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass
import math

import numpy as np

from ..config import spec, validate_fields
from .actions import STOP
from .experience_graph import ExperienceGraph
from .planner import Goal, value_iteration

POLICIES = ('smdp', 'random', 'qlearning', 'explore')
EXPLORATION = ('optimistic', 'random_until_success')
MODELS = ('single', 'distributed', 'combinatorial', 'appearance', 'categories', 'posmdp')
WORD_MODELS = ('appearance', 'categories', 'posmdp')     # the learners on smc/words


@dataclass(frozen=True)
class LearnerConfig:
    policy: str = spec('smdp', 'smdp; baselines random, qlearning; explore = model-free held '
                       'random primitives (no learning)', choices=POLICIES)
    exploration: str = spec('optimistic', 'optimistic (+ epsilon-greedy) or '
                            'random_until_success', choices=EXPLORATION)
    r_state: float = spec(0.05, 'state radius in normalised image units', 0.001, 1.0)
    r_size: float = spec(0.4, 'distributed, combinatorial: a state made at a region of '
                         'area A (fraction of the image) has radius max(r_state, r_size * '
                         'sqrt(A)); 0 = r_state for every state', 0.0, 10.0)
    d_max: float = spec(6.0, 'longest sojourn before a forced epoch (s)', 0.1, 600.0)
    persist: bool = spec(True, 'distributed, combinatorial: among equally valued actions '
                         '(before the first goal, every untried one) keep the one held, so '
                         'exploration runs in straight lines and whole turns, not a dither '
                         '(docs/algorithms.md section 9); false = ties at random')
    gamma: float = spec(0.96, 'discount per second', 0.01, 0.9999)
    epoch_cost: float = spec(0.5, 'seconds charged per decision epoch in the discount '
                             'gamma^(tau + epoch_cost); > 0 stops chains of short hops '
                             'looking free (0 = the plain form)', 0.0, 60.0)
    q_untried: float = spec(0.5, 'optimistic value of an untried action', -100.0, 100.0)
    epsilon: float = spec(0.05, 'probability of a random action at an epoch', 0.0, 1.0)
    random_hold: float = spec(0.0, 'policy random: 0 = a new action at every decision '
                              "epoch (the thesis's baseline, paced by the states); > 0 = "
                              'each action held U(0.5, 1.5) x random_hold seconds whatever '
                              'the states (a baseline the states cannot pace; models '
                              'single, appearance, posmdp)', 0.0, 600.0)
    tol: float = spec(1e-4, 'value iteration stops when max |dV| < tol', 1e-12, 1.0)
    max_sweeps: int = spec(500, 'value iteration sweep limit', 1, 100000)
    alpha: float = spec(0.2, 'qlearning: learning rate', 0.0001, 1.0)
    trace_lambda: float = spec(0.0, 'qlearning: eligibility-trace decay per epoch (Watkins '
                               'Q(lambda), replacing traces; 0 = one-step Q-learning)',
                               0.0, 1.0)
    seed: int = spec(0, 'seed of the action choices', 0, 2 ** 31 - 1)
    model: str = spec('single', 'single (Ch.4: the largest component); distributed (Ch.5: '
                      'one SMDP per colour component); combinatorial (Ch.5 baseline: one SMDP '
                      'over the joint observation); appearance (Ch.6: states are sets of '
                      'appearance features, on smc/words); categories (Ch.6 reading B: '
                      'the distributed learner, one component per appearance category, on '
                      'smc/words); posmdp (Ch.7: hidden states with FAB-MAP models, the '
                      'belief over them, on smc/words)',
                      choices=MODELS)
    arbitration: str = spec('affordance', 'distributed: the action of the component '
                            'promising most (max: argmax_a max_k Q_k), of the summed Q over '
                            'visible '
                            'components (sum), of the component whose model has learned the '
                            'most value (learned: untried actions not counted in choosing '
                            'it; it then explores its own), or of the product of every '
                            "component's learned Q (product: evidence combined as if "
                            'independent), or of the component with the highest '
                            'affordance A_k (affordance: the model that has learned to '
                            'predict the goal steers, from any of its states)',
                            choices=('max', 'sum', 'learned', 'product', 'affordance'))
    epoch_trigger: str = spec('steering', 'distributed: an epoch when the steering '
                              'component changes state, any component enters or leaves view '
                              'or the beam changes (steering), or when any component changes '
                              'state (any)', choices=('steering', 'any'))
    bootstrap: str = spec('none', 'distributed: a new component starts from a copy of the '
                          'component with the highest affordance (best) or empty (none)',
                          choices=('none', 'best'))
    t_i: float = spec(1.0, 'appearance: category similarity threshold T_I (1 = the same '
                      'word only)', 0.0, 1.0)
    similarity: str = spec('centroid', 'appearance, categories: the category similarity '
                           'I under T_I < 1, from the word centroids (centroid) or from how '
                           'often a tracked feature changes word between frames '
                           '(cooccurrence: counts in the vocabulary file)',
                           choices=('centroid', 'cooccurrence'))
    t_matches: int = spec(2, 'appearance: feature matches an observation needs to be a '
                          'known state', 1, 1000)
    v_feature: float = spec(0.01, 'appearance: position variance above which a feature is '
                            'unstable (normalised units^2)', 1e-8, 1.0)
    min_overlap: float = spec(0.0, 'appearance: overlap (matches over the larger feature '
                              'count) a known state needs, else a new state (0: none)',
                              0.0, 1.0)
    belief: str = spec('recursive', 'posmdp: prior of the state estimate, standard (fixed), '
                       'recursive (through the learned transitions) or duration',
                       choices=('standard', 'recursive', 'duration'))
    p_new: float = spec(0.1, 'posmdp: prior probability of a state not yet made', 1e-6, 0.999)
    location_term: bool = spec(True, "posmdp: the words' image positions in the likelihood")
    pzgne: float = spec(0.02, 'posmdp: FAB-MAP detector P(z = 1 | e = 0), the chance a '
                        'state shows a word it does not hold; higher makes fewer, coarser '
                        'view states (docs/studies.md, "Ch.7: the learner\'s first '
                        'decisions")', 0.0, 1.0 - 1e-6)
    action_choice: str = spec('map', 'posmdp: act on the MAP state (map) or by QMDP, '
                              'argmax_a sum_s b(s) Q(s, a) (qmdp)', choices=('map', 'qmdp'))
    goal_evidence: str = spec('off', 'posmdp: override gives a clear-beam frame whose '
                              'near-floor words predict the beam (a reader the beam teaches '
                              'online) one shared state in place of its view state '
                              '(smc_ros/models/goal_evidence.py; docs/studies.md, "Ch.7: '
                              'goal evidence")', choices=('off', 'override'))
    evidence_threshold: float = spec(0.5, 'goal_evidence: the evidence at which a frame '
                                     "takes the shared state (0.5: the balanced reader's "
                                     'boundary)', 0.0, 1.0)
    evidence_levels: int = spec(1, 'goal_evidence: shared states, one per level of '
                                '[evidence_threshold, 1) split evenly', 1, 10)
    evidence_bearing: int = spec(0, 'goal_evidence: with B > 0 each shared state is split '
                                 'into B, by the image column (of B) of the near floor that '
                                 'holds most of the positive reader weight: where the goal '
                                 'is (smc_ros/models/goal_evidence.py)', 0, 15)
    evidence_localiser: str = spec('reader', 'evidence_bearing: the column from the '
                                   "reader's word weight (reader) or from the colours the "
                                   "beam teaches (colour: the near floor's colours on "
                                   'smc/floor_colours; smc_ros/models/goal_evidence.py)',
                                   choices=('reader', 'colour'))
    evidence_colour_horizon: float = spec(1.5, 'evidence_localiser colour: the colours '
                                          'ahead in this many seconds before a break are '
                                          "the goal's", 0.1, 60.0)
    evidence_teacher: str = spec('horizon', 'goal_evidence: horizon (a frame teaches the '
                                 'goal if the beam breaks within evidence_horizon) or '
                                 'approach (every frame of a forward sojourn that ended in '
                                 'the beam; negatives only from forward sojourns that did '
                                 'not)', choices=('horizon', 'approach'))
    evidence_lower: float = spec(0.5, 'goal_evidence: only words below this image row '
                                 '(0 top, 1 bottom) are read', 0.0, 0.99)
    evidence_horizon: float = spec(3.0, 'goal_evidence: a frame is a positive if the beam '
                                   'breaks within this many seconds after it', 0.1, 60.0)
    bootstrap_scale: float = spec(0.1, 'distributed: link counts of a bootstrapped copy are '
                                  'scaled by this (at least 1)', 0.0, 1.0)
    stall_retry: bool = spec(True, 'toward a terminal goal, an action held in one state for '
                             'stall_time without a change of state (self-links forced by '
                             'd_max) is left out of the next choices until every action has '
                             'been (docs/learner.md)')
    stall_time: float = spec(16.0, 'stall_retry: seconds of stalling before an action is '
                             'left out (16: one turn of the rotate primitives, 15.7 s)',
                             0.0, 3600.0)

    def __post_init__(self):
        validate_fields(self)
        if self.model in ('distributed', 'combinatorial', 'categories') and \
                self.policy not in ('smdp', 'random'):
            raise ValueError(f'model {self.model!r} runs with policy smdp or random, got '
                             f'{self.policy!r}')
        if self.random_hold > 0 and (self.policy != 'random' or self.model in
                                     ('distributed', 'combinatorial', 'categories')):
            raise ValueError(f'random_hold applies to policy random on models single, '
                             f'appearance or posmdp, got policy {self.policy!r}, model '
                             f'{self.model!r}')


def sense(observation, beam: bool) -> tuple:
    """(v, x, y, h) from a ColourObservation and the beam state."""
    c = observation.largest() if observation is not None else None
    if c is None:
        return 0, math.nan, math.nan, int(bool(beam))
    return 1, float(c.u), float(c.v), int(bool(beam))


def random_action(rng, n: int, exclude=()) -> int:
    """A uniformly random action index of ``n``, none of ``exclude`` (unless that is all)."""
    allowed = [a for a in range(n) if a not in exclude] if exclude else ()
    if exclude and 0 < len(allowed) < n:
        return allowed[int(rng.integers(len(allowed)))]
    return int(rng.integers(n))


def greedy(rng, q, exclude=(), keep=None) -> int:
    """The index of the largest of ``q``, none of ``exclude`` (unless that is all); among
    equals ``keep`` (the action held) if it is one of them, else one at random."""
    if exclude and len(exclude) < len(q):
        q = np.array(q, dtype=float)
        q[list(exclude)] = -np.inf
    best = np.flatnonzero(q >= q.max() - 1e-12)
    if len(best) == 1:
        return int(best[0])
    if keep is not None and keep in best:
        return int(keep)
    return int(rng.choice(best))


PERSIST_MODELS = ('distributed', 'combinatorial')   # LearnerConfig.persist applies to these


def held_action(agent):
    """The action ``agent`` holds, which its next choice keeps among equally valued ones
    (``persist`` [choice], the Ch.5 models only; None: ties at random). Before the first
    goal every untried action is worth the same ``q_untried``, and at random among them a
    robot turns a little, backs a little, turns back: a dither about where it stands
    (one of four directions is forward), so a marker in view is met by the run of forward
    choices an approach needs only by chance. Keeping the held action while it ties
    explores in whole runs, temporally extended exploration in the manner of Dabney et
    al.'s ez-greedy (2021): forward until a state it has left before or a stall, a turn
    through the whole view. Measured on docs/studies.md's Ch.5 runs; a stalled (left out)
    action is not kept."""
    cfg = agent.cfg
    if not cfg.persist or cfg.model not in PERSIST_MODELS or agent.a_k is None or \
            agent.a_k in agent._exclude:
        return None
    return agent.a_k


class Stalls:
    """The actions that changed nothing from the current state for long enough to give up
    on (``LearnerConfig.stall_retry``, ``stall_time``).

    A stall is an epoch that ``d_max`` forced with the state unchanged: the action held
    did nothing the robot could see. That may be a search that needs longer (one turn of
    the rotate primitives takes 2 pi / 0.4 = 15.7 s, more than ``d_max``) or an action
    that can do nothing here (backing into a wall, rotating in a corner). The state may be
    aliased (every out-of-view pose is one state), so its learned values say what an
    action does *on average* there, not here. So an action that has stalled for
    ``stall_time`` seconds in all since the state last changed is left out of the next
    choices, until every action has been, and then they start over (from the last). A
    change of state forgets them.
    """

    def __init__(self, n_actions: int, enabled: bool, limit: float):
        self.n, self.enabled, self.limit = n_actions, enabled, limit
        self.stalled = {}            # action -> seconds it stalled since the state changed

    def update(self, stalled: bool, action, d: float) -> tuple:
        """After an epoch of ``d`` seconds with ``action`` held (``stalled``: forced by
        d_max in the same state): the actions the next choice leaves out."""
        if not (self.enabled and stalled):
            self.stalled = {}
            return ()
        self.stalled[action] = self.stalled.get(action, 0.0) + d
        out = {a for a, s in self.stalled.items() if s >= self.limit - 1e-9}
        if len(out) >= self.n:
            self.stalled = {action: self.stalled[action]}
            out = {action}
        return tuple(sorted(out))


class _EpochAgent(ABC):
    """State generation and decision epochs shared by every learner."""

    def __init__(self, primitives, config: LearnerConfig, goal: Goal, graph=None, store=None):
        if not primitives:
            raise ValueError('need at least one motor primitive')
        self.primitives = tuple(primitives)
        self.cfg = config
        self.goal = goal
        names = tuple(p.name for p in self.primitives)
        if graph is None:
            graph = ExperienceGraph(names, config.r_state)
        elif graph.actions != names:
            raise ValueError(f'the model was learned with actions {list(graph.actions)}, '
                             f'this learner has {list(names)}')
        self.graph = graph
        self.store = store
        self.rng = np.random.default_rng(config.seed)
        self.epochs = 0 if store is None else store.num_epochs()
        self.goals_reached = 0
        self.episode = 0
        self._t = None                    # the time of the frame being stepped (s)
        self.reset_episode()

    def reset_episode(self):
        """Forget the current state (the robot was moved); the model is kept."""
        self.s_k = None
        self.a_k = None
        self.t_k = None
        self.at_goal = False
        self.goal_time = None
        self.current_state = None
        self.last_observation = None
        self._goal_left = True
        self._stalls = Stalls(len(self.primitives), self.cfg.stall_retry and
                              self.cfg.policy != 'random' and self.goal.terminal,
                              self.cfg.stall_time)
        self._exclude = ()
        self._hold_until = None
        self.episode += 1

    def interrupt(self):
        """The epoch in progress was not executed as chosen (the robot was held still: an
        input went stale, or the base was stopped by something else): drop it without
        recording a link, so no transition is credited to an action that did not run. The
        next observation starts a fresh epoch in whatever state it shows; the episode, the
        goal and the model are kept."""
        self.s_k = None
        self.a_k = None
        self.t_k = None
        self._exclude = ()

    def step(self, t: float, observation, beam: bool):
        """The primitive to execute now, given the observation stamped ``t`` (s)."""
        if not math.isfinite(t):
            raise ValueError(f'observation time must be finite, got {t}')
        if self.at_goal:
            return STOP
        self._t = t
        o = self._sense(observation, beam)
        self.last_observation = o
        s, created = self.graph.state_for(*o)
        self.current_state = s
        if not self._goal_left:
            p = self.graph.prototypes[s]
            self._goal_left = not self.goal.reached(p.v, p.x, p.y, p.h)
        if self.s_k is None:
            if created and self.store is not None:
                self.store.commit_epoch(self.graph, None, self.epochs, t, self.episode)
            self.s_k, self.t_k = s, t
            self.a_k = self._choose(s)
            return self.primitives[self.a_k]
        if t < self.t_k:
            raise ValueError(f'observation time went backwards ({t} < {self.t_k})')
        d = t - self.t_k
        if s == self.s_k and d < self.cfg.d_max and not self._hold_over(t):
            return self.primitives[self.a_k]
        # a decision epoch
        link = self.graph.record(self.s_k, self.a_k, s, d)
        self.epochs += 1
        self._learn(self.s_k, self.a_k, s, d)
        if self.store is not None:
            self.store.commit_epoch(self.graph, link, self.epochs, t, self.episode, d)
        # the goal is a function of the state, as the planner sees it (its prototype), not
        # of this observation: otherwise a state near the goal's edge is a goal in one and
        # not in the other, and the planner never credits the link that reached it
        p = self.graph.prototypes[s]
        if self.goal.reached(p.v, p.x, p.y, p.h) and self._goal_left:
            self.goals_reached += 1
            self.at_goal = True
            self.goal_time = t
            self.s_k = s
            return STOP
        self._exclude = self._stalls.update(s == self.s_k and d >= self.cfg.d_max, self.a_k, d)
        self.s_k, self.t_k = s, t
        self.a_k = self._choose(s)
        return self.primitives[self.a_k]

    def resume_after(self, t: float, pause: float) -> bool:
        """Start a new episode if the goal was reached at least ``pause`` seconds before
        ``t`` (a robot nobody resets carries on); True when it did."""
        if self.at_goal and t - self.goal_time >= pause:
            self.reset_episode()
            # the robot was not moved: the goal counts again only once it has been left
            # (a marker held between the paddles is one goal, not one per pause)
            self._goal_left = False
            return True
        return False

    @property
    def action(self):
        return None if self.a_k is None or self.at_goal else self.primitives[self.a_k]

    def _sense(self, observation, beam) -> tuple:
        """What the graph's states are made of (Ch.4: the largest component and the beam)."""
        return sense(observation, beam)

    def model_size(self) -> tuple:
        """(states, links) of the learned model."""
        return self.graph.num_states, self.graph.num_links

    def _random_action(self) -> int:
        return random_action(self.rng, len(self.primitives), self._exclude)

    def _hold_over(self, t: float) -> bool:
        """``random_hold``: the held random action's time is up at ``t`` (an epoch is
        forced then, so every link keeps the one action that ran through it)."""
        return self._hold_until is not None and t >= self._hold_until

    def _held_random(self) -> int:
        """The random baseline's action (``policy='random'``): a new one at every epoch, or
        with ``random_hold`` > 0 the one held until its time is up, whatever the state
        (so the states the robot makes cannot pace it: random on a finer partition makes
        more epochs and, drawn at each, turns back and forth more, docs/studies.md)."""
        hold = self.cfg.random_hold
        if hold <= 0:
            return self._random_action()
        if self.a_k is not None and self._hold_until is not None and \
                self._t < self._hold_until:
            return self.a_k
        self._hold_until = self._t + hold * float(self.rng.uniform(0.5, 1.5))
        return self._random_action()

    def _greedy(self, q) -> int:
        return greedy(self.rng, q, self._exclude, held_action(self))

    def _learn(self, s, a, s2, tau):
        pass

    @abstractmethod
    def _choose(self, s) -> int:
        """The action index to take from state ``s`` at an epoch."""

    def values(self) -> np.ndarray:
        return np.zeros(self.graph.num_states)


class SMDPAgent(_EpochAgent):
    """The generative SMDP learner (or, with ``policy='random'``, the random baseline)."""

    def __init__(self, *args, **kwargs):
        self.plan = None
        self._planned_version = -1
        super().__init__(*args, **kwargs)

    def replan(self):
        """Value iteration on the current graph, warm-started from the last values.

        At most ``max_sweeps`` sweeps per call: a plan cut short is continued (warm) at the
        next call even when the graph has not changed, so planning is anytime and bounded
        per decision.
        """
        g = self.graph
        if self.plan is not None and self._planned_version == g.version and \
                self.plan.converged:
            return self.plan
        R, terminal = self.goal.rewards(*g.prototype_arrays())
        V0 = self.plan.V if self.plan is not None else None
        self.plan = value_iteration(*g.links(), g.num_states, len(g.actions), R, terminal,
                                    self.cfg.gamma, self.cfg.q_untried, V0, self.cfg.tol,
                                    self.cfg.max_sweeps, self.cfg.epoch_cost)
        self._planned_version = g.version
        return self.plan

    def _choose(self, s) -> int:
        c = self.cfg
        if c.policy == 'random':
            return self._held_random()
        if c.exploration == 'random_until_success' and self.goals_reached == 0 \
                and self.goal.terminal:
            return self._random_action()
        plan = self.replan()        # plan every epoch, so values and status stay current
        if self.rng.random() < c.epsilon:
            return self._random_action()
        return self._greedy(plan.Q[s])

    def values(self) -> np.ndarray:
        if self.cfg.policy == 'random':
            return np.zeros(self.graph.num_states)
        return self.replan().V


class QLearningAgent(_EpochAgent):
    """Tabular Q-learning on the generated states, updated at the same epochs:
    delta = R(s') + gamma^(tau + epoch_cost) * max_a' Q(s',a') [non-terminal s'] - Q(s,a),
    Q(s,a) += alpha * delta.

    With ``trace_lambda`` > 0 it is Watkins's Q(lambda) in its semi-Markov form: every pair
    with a trace e takes Q += alpha * delta * e; the pair just left gets e = 1 (replacing
    traces); traces decay by gamma^(tau + epoch_cost) * lambda per epoch and are cut when a
    non-greedy (exploring) action is taken, at the goal and at a new episode. Traces below
    1e-4 are dropped, so an update touches a few dozen pairs, not the table."""

    TRACE_FLOOR = 1e-4

    def __init__(self, *args, **kwargs):
        self.Q = np.zeros((0, 0))
        self.traces = {}
        super().__init__(*args, **kwargs)

    def reset_episode(self):
        super().reset_episode()
        self.traces = {}

    def interrupt(self):
        super().interrupt()
        self.traces = {}

    def _grow(self):
        m, a = self.graph.num_states, len(self.primitives)
        if self.Q.shape[0] < m:
            Q = np.full((max(m, 2 * self.Q.shape[0]), a), self.cfg.q_untried)
            Q[:self.Q.shape[0], :self.Q.shape[1]] = self.Q
            self.Q = Q

    def _learn(self, s, a, s2, tau):
        self._grow()
        p = self.graph.prototypes[s2]
        r, terminal = self.goal.rewards([p.v], [p.x], [p.y], [p.h])
        future = 0.0 if terminal[0] else self.Q[s2].max()
        discount = self.cfg.gamma ** (tau + self.cfg.epoch_cost)
        delta = r[0] + discount * future - self.Q[s, a]
        lam = self.cfg.trace_lambda
        if lam <= 0.0:
            self.Q[s, a] += self.cfg.alpha * delta
            return
        self.traces[(s, a)] = 1.0
        for (si, ai), e in self.traces.items():
            self.Q[si, ai] += self.cfg.alpha * delta * e
        if terminal[0]:
            self.traces = {}
            return
        decay = discount * lam
        self.traces = {k: e * decay for k, e in self.traces.items()
                       if e * decay >= self.TRACE_FLOOR}

    def _choose(self, s) -> int:
        self._grow()
        if self.rng.random() < self.cfg.epsilon:
            a = self._random_action()
            q = self.Q[s]
            if q[a] < q.max() - 1e-12:         # exploring: Watkins cuts the traces
                self.traces = {}
            return a
        return self._greedy(self.Q[s])

    def values(self) -> np.ndarray:
        self._grow()
        if self.graph.num_states == 0:
            return np.zeros(0)
        return self.Q[:self.graph.num_states].max(axis=1)


def make_agent(primitives, config: LearnerConfig, goal: Goal, graph=None, store=None):
    if config.policy == 'explore':
        raise ValueError("policy 'explore' has no model: use exploration.HoldRandomPrimitive")
    cls = QLearningAgent if config.policy == 'qlearning' else SMDPAgent
    return cls(primitives, config, goal, graph=graph, store=store)
