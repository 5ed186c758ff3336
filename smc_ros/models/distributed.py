"""The distributed SMDP over the scene's components, and its combinatorial baseline
(thesis Ch.5; docs/algorithms.md section 9).

**Components.** Perception reports every saturated region classed by hue; a *component* is
one hue class (named ``hue<k>``), its observation o^k = (v^k, x^k, y^k) the largest region
of that class (visible, centroid) and the shared beam h. Nothing names which class is the
marker, a wall or the floor: the learner finds out which one affords the goal. A class
first seen mid-run becomes a component then (open set).

**Distributed SMDP** (:class:`DistributedAgent`). One generative SMDP per component, an
:class:`~smc_ros.models.experience_graph.ExperienceGraph` on that component's (v, x, y, h),
exactly as Ch.4, except that a state's radius grows with the region it was made at
(:func:`state_radius`, ``r_size`` [choice]). Decision epochs are global [choice,
docs/algorithms.md 9]: an epoch happens when the steering component's state changes,
when any component comes into or goes out of view or the beam changes, when a component
is first seen, or after ``d_max``
(``epoch_trigger: steering``; ``any``: whenever any component's state changes, which with
six components in view means an epoch nearly every frame and a robot that never holds an
action); then every component records a link from its state at the previous epoch to its
state now (self-links included), with the same action and duration. A component made since the last
epoch records no link until the next one. Arbitration: a* = argmax_a max_k Q_k(s^k, a)
(``arbitration: max``), or argmax_a of the sum of Q_k over the visible components
(``sum``); the *winning* component, argmax_k max_a Q_k(s^k, a), is logged at every epoch;
among equals (before the first goal all are) the one whose current state it has left least
often wins, then one at random, never by name (hue class 0 is red). Among equally valued
actions the one held is kept (``persist`` [choice], :func:`agent.held_action`): exploration in
straight runs and whole turns, not a dither.
Each component plans with the Ch.4 value iteration (warm-started), the goal on its own
prototypes (the beam is in every component's state, so the goal is shared).

**Bootstrapping** (``bootstrap: best``): a new component's model starts as a copy of the
existing component with the affordance (the highest A_k, ties broken by P_k, then by the
highest V_k over its visible states; [choice] not the best V_k alone, which the aliased
states of walls and floor come close to), its counts scaled by
``bootstrap_scale`` (at least 1), so it acts on the copied policy at once and its own
experience soon outweighs the copy.

**Combinatorial SMDP** (:class:`CombinatorialAgent`, the baseline): one SMDP whose states
are joint observations: a state matches when the set of visible components and h are equal
and every visible component is within its own radius (:func:`state_radius`) of the
prototype's position.

**Affordances** (:func:`affordance`). A_k is how well component k's own states predict
the goal (:func:`goal_predictability`): over the epochs that entered a goal state from one
of k's visible states s by action a, the mean of k's estimate P(goal | s, a) =
N(s, a, goal) / (N(s, a) + 5). The marker's "low in the middle, forward" leads to the beam
most of the times it is taken; no single view of a wall or the floor does. [choice] The
design's A_k, the mean of V_k / R_G over k's visible states (:func:`mean_value`), cannot
tell them apart here: epochs and actions are shared, so a wall's states carry the same
returns as the marker's whenever the marker steers, and on ten Ch.5 models its marker/
best-other ratio was 1.00-1.49 (docs/algorithms.md section 9). The prior of 5 phantom traversals
was chosen among 0, 1 and 5 on those models (the marker over the best other at least 3x
in 9 of 10 and 5 of 5 seeds, against 9/10 and 3/5 with 1) and checked on three seeds no
choice used (2 of 3). P_k is the probability of reaching the goal within H seconds from
k's visible states under k's greedy policy on k's own model (:func:`reach_probability`,
dynamic programming over time steps of ``dt``).

**Who leads** [choice]. The affordance arbitration ranks components by A_k times
(g_k + 1) / (e_k + 1), e_k the episodes component k led (steered most of their epochs by
A_k) and g_k those of them that reached the goal. A_k alone can lock in: on a seed no
choice was made on (21), one goal entry in run 1 gave the floor A 1/6 (a view seen once)
against the marker's 1/8 (a view tried three times), and the floor led the other 19 runs,
never reaching the goal again, so no A_k changed. With the record it hands the lead back
after one such episode. The record is kept in memory (a reopened model starts it afresh).
"""

from dataclasses import dataclass
import math

import numpy as np

from .actions import STOP
from .agent import SMDPAgent, Stalls, greedy, held_action, random_action
from .categories import representatives, sense_categories
from .experience_graph import ExperienceGraph
from .planner import value_iteration

PRODUCT_FLOOR = 1e-3        # the product arbitration's floor on a learned Q (a veto)
TRUST_EPOCHS = 50           # the affordance arbitration recomputes A_k this often
UNSEEN_EPOCHS = 100         # ... and passes over a component out of view this many epochs
PREDICTABILITY_PRIOR = 5.0  # A_k's phantom traversals behind every (state, action)


def component_name(label: int) -> str:
    return f'hue{int(label)}'


def sense_components(observation) -> dict:
    """{component name: (x, y, area)} of the visible components (the largest region of
    each hue class; components arrive largest first)."""
    seen = {}
    if observation is None:
        return seen
    for c in observation.components:
        name = component_name(c.label)
        if name not in seen:
            seen[name] = (float(c.u), float(c.v), float(c.area))
    return seen


def state_radius(cfg, seen_as) -> float:
    """The radius of a state made where a component is seen as ``seen_as`` ((x, y,
    area), or (x, y) without an area): max(r_state, r_size * sqrt(area)) [choice,
    docs/algorithms.md section 9]. A large region's centroid is a coarse cue of where the
    robot is (a wall's or the floor's moves across a 0.05 cell within a few tenths of a
    second of turning), so at ``r_state`` its states are many, each seen a few times, and
    the epochs they time too short to carry the robot anywhere; the marker, a few per
    cent of the image, keeps ``r_state``."""
    if cfg.r_size <= 0.0 or len(seen_as) < 3 or not math.isfinite(seen_as[2]):
        return cfg.r_state
    return max(cfg.r_state, cfg.r_size * math.sqrt(max(0.0, seen_as[2])))


class Component:
    """One component's SMDP: its graph, its plan, its current state."""

    def __init__(self, name: str, graph: ExperienceGraph):
        self.name = name
        self.graph = graph
        self._plans = {}           # 'plan' (optimistic) / 'known' -> (plan, graph version)
        self.last_seen = None      # the epoch count when it was last in view
        self.s = None              # state at the last epoch (the link's source)
        self.current = None        # state of the latest observation

    def visits(self) -> int:
        """Departures recorded from the current state (all actions)."""
        if self.current is None:
            return 0
        src, _, _, n, _ = self.graph.links()
        return int(n[src == self.current].sum())

    def replan(self, goal, cfg, optimistic=True):
        """The component's plan, warm-started: with untried actions valued ``q_untried``
        (``optimistic``, what exploration acts on) or 0 (what the model has learned: the
        affordance and the ``learned`` arbitration read this one)."""
        g = self.graph
        key = 'plan' if optimistic else 'known'
        plan, version = self._plans.get(key, (None, -1))
        if plan is not None and version == g.version and plan.converged:
            return plan
        R, terminal = goal.rewards(*g.prototype_arrays())
        V0 = plan.V if plan is not None else None
        plan = value_iteration(*g.links(), g.num_states, len(g.actions), R, terminal,
                               cfg.gamma, cfg.q_untried if optimistic else 0.0, V0, cfg.tol,
                               cfg.max_sweeps, cfg.epoch_cost)
        self._plans[key] = (plan, g.version)
        return plan


def copy_graph(src: ExperienceGraph, scale: float) -> ExperienceGraph:
    """A copy of ``src`` with every link count scaled by ``scale`` (at least 1), the mean
    durations kept."""
    g = ExperienceGraph(src.actions, src.r_state)
    for p in src.prototypes:
        g.add_state(p)
    for s, a, d, n, y in zip(*(x.tolist() for x in src.links())):
        g.set_link(s, a, d, max(1, int(round(n * scale))), y)
    return g


class DistributedAgent:
    """The distributed SMDP learner (module doc); the interface of the Ch.4 agents:
    ``step(t, observation, beam)``, ``reset_episode()``, ``interrupt()``,
    ``resume_after(t, pause)``, ``at_goal``, ``goals_reached``, ``epochs``."""

    # an epoch when any component comes into or goes out of view (epoch_trigger steering);
    # the category learner, whose words flicker in and out frame by frame, sets it False
    visibility_epochs = True

    def __init__(self, primitives, config, goal, components=None, store=None):
        if not primitives:
            raise ValueError('need at least one motor primitive')
        self.primitives = tuple(primitives)
        self.cfg = config
        self.goal = goal
        self.store = store
        self.names = tuple(p.name for p in self.primitives)
        self.components = {}
        for name, graph in (components or {}).items():
            if graph.actions != self.names:
                raise ValueError(f'component {name} was learned with actions '
                                 f'{list(graph.actions)}, this learner has {list(self.names)}')
            self.components[name] = Component(name, graph)
        self.rng = np.random.default_rng(config.seed)
        self.epochs = 0 if store is None else store.num_epochs()
        self.goals_reached = 0
        self.episode = 0
        self.winner = None              # the component that chose the last action
        self.steered = {}               # component -> epochs it won (this episode)
        self.bootstrapped = {}          # component -> the one it was copied from
        self.record = {}                # component -> (episodes it led most by A_k, goals)
        self._led = {}                  # component -> epochs it steered by A_k (episode)
        self._trust_cache, self._trust_at, self._trust_episode = {}, {}, None
        self.reset_episode()

    # --- the Ch.4 agents' interface ------------------------------------------------------

    def reset_episode(self):
        if self._led:                     # the episode ending: who led it by A_k, and how
            k = max(sorted(self._led), key=self._led.get)
            trials, goals = self.record.get(k, (0, 0))
            self.record[k] = (trials + 1, goals + int(self.at_goal))
        self._led = {}
        for c in self.components.values():
            c.s = c.current = None
        self.a_k = None
        self.t_k = None
        self.at_goal = False
        self.goal_time = None
        self.last_observation = None
        self.steered = {}
        self._goal_left = True
        self._stalls = Stalls(len(self.primitives), self.cfg.stall_retry and
                              self.cfg.policy != 'random' and self.goal.terminal,
                              self.cfg.stall_time)
        self._exclude = ()
        self.episode += 1

    def interrupt(self):
        for c in self.components.values():
            c.s = None
        self.a_k = None
        self.t_k = None
        self._exclude = ()

    def resume_after(self, t: float, pause: float) -> bool:
        if self.at_goal and t - self.goal_time >= pause:
            self.reset_episode()
            self._goal_left = False        # as the Ch.4 agents: one goal until it is left
            return True
        return False

    @property
    def action(self):
        return None if self.a_k is None or self.at_goal else self.primitives[self.a_k]

    @property
    def current_state(self):
        """{component: current state} (for status)."""
        return {k: c.current for k, c in self.components.items()}

    def model_size(self) -> tuple:
        """(states, links) summed over the components."""
        return (sum(c.graph.num_states for c in self.components.values()),
                sum(c.graph.num_links for c in self.components.values()))

    # --- one observation -----------------------------------------------------------------

    def _seen(self, observation) -> dict:
        """{component name: (x, y)} of the components this observation shows."""
        return sense_components(observation)

    def _component(self, name):
        c = self.components.get(name)
        if c is None:
            graph = None
            if self.cfg.bootstrap == 'best' and self.components:
                # [choice] the source is the component with the affordance: the highest
                # A_k (its states predict the goal), then P_k (likeliest to reach it
                # within 30 s from its views), then its best value. The best value alone
                # picked a wall or the floor in 2 of 10 seeds, whose aliased states all
                # look as good as the best view of the marker; A_k ranked the marker first
                # on all 18 Ch.5 models we have, P_k on 15 of 15, but P_k can favour a
                # component that is out of view wherever the robot gets lost
                scores = {k: (*affordance(x, self.goal, self.cfg),
                              best_value(x, self.goal, self.cfg))
                          for k, x in self.components.items()}
                best = max(sorted(scores), key=lambda k: scores[k])
                if scores[best][2] > 0:
                    graph = copy_graph(self.components[best].graph, self.cfg.bootstrap_scale)
                    self.bootstrapped[name] = best
            if graph is None:
                graph = ExperienceGraph(self.names, self.cfg.r_state)
            c = self.components[name] = Component(name, graph)
            if self.store is not None:
                self.store.add_component(name, graph)
        return c

    def step(self, t: float, observation, beam: bool):
        """The primitive to execute now, given the observation stamped ``t`` (s)."""
        if not math.isfinite(t):
            raise ValueError(f'observation time must be finite, got {t}')
        if self.at_goal:
            return STOP
        seen = self._seen(observation)
        h = int(bool(beam))
        self.last_observation = (seen, h)
        for name in sorted(seen):
            self._component(name)
        changed = False
        steering_only = self.cfg.epoch_trigger == 'steering' and self.winner is not None
        for name, c in self.components.items():
            o = seen.get(name)
            if o is None:
                s, _ = c.graph.state_for(0, math.nan, math.nan, h)
            else:
                s, _ = c.graph.state_for(1, o[0], o[1], h, state_radius(self.cfg, o))
            c.current = s
            if name in seen:
                c.last_seen = self.epochs
            if c.s is None or s == c.s:
                continue
            if not steering_only or name == self.winner:
                changed = True
            elif self.visibility_epochs:  # a component came into or went out of view
                p, q = c.graph.prototypes[c.s], c.graph.prototypes[s]
                changed |= p.v != q.v or p.h != q.h
        if not self._goal_left and self.components:
            self._goal_left = not self._goal_now()
        if self.t_k is None:                      # the first observation of an epoch chain
            self._begin(t)
            return self.primitives[self.a_k]
        if t < self.t_k:
            raise ValueError(f'observation time went backwards ({t} < {self.t_k})')
        d = t - self.t_k
        if not changed and d < self.cfg.d_max and \
                all(c.s is not None for c in self.components.values()):
            return self.primitives[self.a_k]
        # a decision epoch: every component with a state at the last epoch records a link
        links = {}
        for name, c in self.components.items():
            if c.s is not None:
                links[name] = c.graph.record(c.s, self.a_k, c.current, d)
        self.epochs += 1
        if self.store is not None:
            self.store.commit_epochs(self, links, self.epochs, t, self.episode, d)
        if self._goal_now() and self._goal_left:
            self.goals_reached += 1
            self.at_goal = True
            self.goal_time = t
            for c in self.components.values():
                c.s = c.current
            return STOP
        # a stall (d_max with nothing changed), as the Ch.4 agents (LearnerConfig.stall_retry)
        self._exclude = self._stalls.update(not changed and d >= self.cfg.d_max, self.a_k, d)
        self._begin(t)
        return self.primitives[self.a_k]

    def _goal_now(self) -> bool:
        # the goal as the planner sees it: on the prototypes of the current states
        for c in self.components.values():
            p = c.graph.prototypes[c.current]
            if self.goal.reached(p.v, p.x, p.y, p.h):
                return True
        return False

    def _begin(self, t):
        for c in self.components.values():
            c.s = c.current
        self.t_k = t
        self.a_k = self._choose()

    def _choose(self) -> int:
        cfg = self.cfg
        if cfg.policy == 'random' or not self.components:
            self.winner = None
            return int(self.rng.integers(len(self.primitives)))
        names = sorted(self.components)
        if cfg.arbitration == 'product':
            return self._product(names, cfg)
        if cfg.arbitration == 'affordance':
            # only the steering component's plan is needed: the others are planned when
            # they steer (or are read), warm-started from where they were left
            # a component out of view for UNSEEN_EPOCHS knows nothing of where the robot is
            # now (a marker taken away, one of another colour in its place): it cannot steer
            trust = {k: a for k, a in self._trust().items()
                     if self.components[k].last_seen is not None
                     and self.epochs - self.components[k].last_seen <= UNSEEN_EPOCHS}
            best_t = max(trust.values(), default=0.0)
            if best_t > 0:
                self.winner = self._one_of([k for k in names if trust.get(k, 0.0) == best_t])
                self.steered[self.winner] = self.steered.get(self.winner, 0) + 1
                self._led[self.winner] = self._led.get(self.winner, 0) + 1
                if self.rng.random() < cfg.epsilon:
                    return self._random_action()
                return self._greedy(self.components[self.winner].replan(self.goal, cfg).Q[
                    self.components[self.winner].current])
        Q = np.asarray([self.components[k].replan(self.goal, cfg).Q[
            self.components[k].current] for k in names])
        if cfg.arbitration == 'learned':
            known = np.asarray([self.components[k].replan(self.goal, cfg, False).Q[
                self.components[k].current].max() for k in names])
            # nothing learned anywhere yet: explore on every component's optimism
            best_k = greedy(self.rng, known) if known.max() > 0 else self._novel(names, Q)
        else:
            best_k = self._novel(names, Q)
        self.winner = names[best_k]
        self.steered[self.winner] = self.steered.get(self.winner, 0) + 1
        if self.rng.random() < cfg.epsilon:
            return self._random_action()
        if cfg.arbitration == 'learned' and known.max() > 0:
            q = Q[best_k]
        elif cfg.arbitration == 'sum':
            seen = self.last_observation[0] if self.last_observation else {}
            rows = [i for i, k in enumerate(names) if k in seen] or list(range(len(names)))
            q = Q[rows].sum(axis=0)
        else:
            q = Q.max(axis=0)
        return self._greedy(q)

    def _random_action(self) -> int:
        return random_action(self.rng, len(self.primitives), self._exclude)

    def _novel(self, names, Q) -> int:
        """The index of the winning component: the highest max_a Q_k, and among equals the
        one least familiar with where it is now (fewest departures recorded from its current
        state), then at random [choice]. Before the first goal every component's untried
        actions look alike; the one that has seen its present view least steers (and times
        the epochs), as count-based exploration would have it: a wall or the floor, always
        in view and aliased, has been in its current state often, an object just come into
        view has not."""
        m = Q.max(axis=1)
        tied = np.flatnonzero(m >= m.max() - 1e-12)
        if len(tied) > 1:
            visits = np.asarray([self.components[names[i]].visits() for i in tied])
            tied = tied[visits == visits.min()]
        return int(tied[0]) if len(tied) == 1 else int(self.rng.choice(tied))

    def _one_of(self, tied: list) -> str:
        """One of equally ranked components, at random [choice]: by name (as before) the
        first in sorted order won every tie, and since hue class 0 is red, a red marker
        steered (and with ``epoch_trigger: steering`` timed the epochs of) every decision
        before the first goal, when every component's untried actions look alike."""
        return tied[0] if len(tied) == 1 else tied[int(self.rng.integers(len(tied)))]

    def _greedy(self, q) -> int:
        return greedy(self.rng, q, self._exclude, held_action(self))

    def _trust(self) -> dict:
        """Each component's affordance A_k (its learned values over its visible states):
        how far each model has learned to predict the goal. All are computed at the start
        of every episode; within one, a component's A_k is recomputed once it is
        ``TRUST_EPOCHS`` epochs old (a new component at once), at most one per epoch, the
        oldest first, so no decision pays for every component's plan at once."""
        def compute(k):
            self._trust_cache[k] = self._affordance(self.components[k])
            self._trust_at[k] = self.epochs
        if self._trust_episode != self.episode:
            self._trust_cache, self._trust_at = {}, {}
            for k in self.components:
                compute(k)
            self._trust_episode = self.episode
            return self._trust_cache
        for k in self.components:
            if k not in self._trust_cache:
                compute(k)
        oldest = min(sorted(self._trust_at), key=self._trust_at.get, default=None)
        if oldest is not None and self.epochs - self._trust_at[oldest] >= TRUST_EPOCHS:
            compute(oldest)
        return self._trust_cache

    def _affordance(self, component) -> float:
        """What the affordance arbitration ranks components by: A_k, times (goals + 1) /
        (episodes + 1) over the episodes it led, steering most of their epochs by A_k
        (module doc)."""
        trials, goals = self.record.get(component.name, (0, 0))
        return affordance(component, self.goal, self.cfg, horizon=0.0)[0] * \
            (goals + 1) / (trials + 1)

    def _product(self, names, cfg) -> int:
        """Product of experts: each component's learned Q(s_k, .) read as evidence about
        the return, combined as if independent: argmax_a sum_k log Q_k(s_k, a) (learned
        values, untried actions 0, floored at ``PRODUCT_FLOOR``). A component whose
        actions all look alike adds the same to every action and so does not sway the
        choice; one that knows an action is hopeless vetoes it. Nothing learned anywhere:
        a random action. The winner logged is the component that prefers the chosen action
        most over its next best."""
        L = np.log(np.maximum(np.asarray([
            self.components[k].replan(self.goal, cfg, False).Q[self.components[k].current]
            for k in names]), PRODUCT_FLOOR))
        if L.max() <= math.log(PRODUCT_FLOOR) or self.rng.random() < cfg.epsilon:
            self.winner = None
            return self._random_action()
        a = self._greedy(L.sum(axis=0))
        others = np.delete(L, a, axis=1)
        margin = L[:, a] - (others.max(axis=1) if others.shape[1] else 0.0)
        self.winner = names[int(np.argmax(margin))]
        self.steered[self.winner] = self.steered.get(self.winner, 0) + 1
        return a

    def values(self) -> dict:
        """{component: V over its states}."""
        return {k: c.replan(self.goal, self.cfg).V for k, c in self.components.items()}


# --- Ch.6 reading B: appearance categories as the components ------------------------------

class CategoryAgent(DistributedAgent):
    """The distributed SMDP with appearance categories as its components
    (:mod:`smc_ros.models.categories`); the observation is an ``AppearanceObservation``."""

    visibility_epochs = False

    def __init__(self, primitives, config, goal, components=None, store=None, groups=None):
        self.groups = groups
        super().__init__(primitives, config, goal, components=components, store=store)

    def _seen(self, observation) -> dict:
        return sense_categories(observation, self.cfg.v_feature, self.groups)


def category_agent(primitives, config, goal, words=None, store=None, components=None,
                   cooccurrence=None):
    """The reading-B learner; with T_I < 1 the similarity ``config.similarity`` names (from
    the vocabulary's ``words`` or its ``cooccurrence`` counts) gives the groups; a model
    file is bound to the vocabulary, as the appearance states' file is."""
    from .appearance_states import category_similarity, vocabulary_fingerprint
    groups = None
    similarity = category_similarity(config.t_i, config.similarity, words, cooccurrence)
    if similarity is not None:
        size = len(words) if words is not None else cooccurrence.vocabulary_size
        groups = representatives(similarity, size)
    if store is not None:
        if words is None:
            raise ValueError('a categories model file needs the vocabulary its components '
                             'are words of (learner_node: vocabulary)')
        store.bind('vocabulary', vocabulary_fingerprint(words), 'vocabulary')
    return CategoryAgent(primitives, config, goal, components=components, store=store,
                         groups=groups)


# --- the combinatorial baseline ----------------------------------------------------------

@dataclass(frozen=True)
class JointPrototype:
    """A joint state's prototype: the visible components and their positions, the beam.
    ``v`` is 1 when anything is visible; ``x``, ``y`` are NaN (no single position)."""

    visible: tuple            # component names, sorted
    xy: tuple                 # their (x, y), in the same order
    h: int
    r: tuple                  # their radii (:func:`state_radius`), in the same order

    @property
    def v(self) -> int:
        return int(bool(self.visible))

    x = math.nan
    y = math.nan


class JointGraph(ExperienceGraph):
    """States over the joint observation (module doc); links as in Ch.4."""

    def __init__(self, actions, r_state: float = 0.05, config=None):
        super().__init__(actions, r_state)
        self.config = config       # its r_state and r_size set each component's radius
        self._by_key = {}          # (visible, h) -> (state ids, [n, k, 3]: x, y, radius)

    def add_state(self, proto) -> int:
        s = len(self.prototypes)
        self.prototypes.append(proto)
        ids, pos = self._by_key.get((proto.visible, proto.h), ([], None))
        k = len(proto.visible)
        row = np.concatenate([np.asarray(proto.xy, np.float64).reshape(k, 2),
                              np.asarray(proto.r, np.float64).reshape(k, 1)], axis=1)[None]
        self._by_key[(proto.visible, proto.h)] = (
            ids + [s], row if pos is None else np.concatenate([pos, row]))
        self.version += 1
        return s

    def state_for(self, seen: dict, h: int) -> tuple:
        """(state, created) for the visible components ``seen`` ({name: (x, y[, area])}):
        a joint state matches when every visible component is within its own radius of
        the prototype's; the nearest by the largest of those distances."""
        h = int(bool(h))
        visible = tuple(sorted(seen))
        xy = tuple(tuple(seen[k][:2]) for k in visible)
        if not all(math.isfinite(c) for p in xy for c in p):
            raise ValueError('a visible component needs a finite position')
        ids, pos = self._by_key.get((visible, h), ([], None))
        if ids:
            if not visible:
                return ids[0], False
            d = np.sqrt(((pos[:, :, :2] - np.asarray(xy)[None]) ** 2).sum(axis=2))
            worst = np.where((d <= pos[:, :, 2]).all(axis=1), d.max(axis=1), np.inf)
            k = int(np.argmin(worst))
            if worst[k] < np.inf:
                return ids[k], False
        r = tuple(self.r_state if self.config is None else state_radius(self.config, seen[k])
                  for k in visible)
        return self.add_state(JointPrototype(visible, xy, h, r)), True

    def prototype_arrays(self):
        m = self.num_states
        v = np.fromiter((p.v for p in self.prototypes), int, m)
        h = np.fromiter((p.h for p in self.prototypes), int, m)
        return v, np.full(m, math.nan), np.full(m, math.nan), h


class CombinatorialAgent(SMDPAgent):
    """The Ch.4 SMDP agent on joint states (:class:`JointGraph`)."""

    def __init__(self, primitives, config, goal, store=None):
        if store is not None:
            raise ValueError('the combinatorial baseline keeps its model in memory; '
                             'leave model_path empty')
        graph = JointGraph(tuple(p.name for p in primitives), config.r_state, config)
        super().__init__(primitives, config, goal, graph=graph)

    def _sense(self, observation, beam) -> tuple:
        return sense_components(observation), int(bool(beam))


# --- affordances -------------------------------------------------------------------------

def reach_probability(graph: ExperienceGraph, plan, goal, horizon: float, dt: float = 0.5):
    """P(reach a goal state within ``horizon`` s) from every state, following the greedy
    policy of ``plan`` on the graph's transition estimates, each link taking its mean
    duration (rounded up to steps of ``dt``, at least one)."""
    m = graph.num_states
    if m == 0:
        return np.zeros(0)
    R, terminal = goal.rewards(*graph.prototype_arrays())
    src, act, dst, n, y = graph.links()
    greedy = np.argmax(plan.Q, axis=1)
    use = act == greedy[src]
    src, dst, n, y = src[use], dst[use], n[use].astype(float), y[use]
    N = np.bincount(src, weights=n, minlength=m)
    T = n / np.where(N[src] > 0, N[src], 1.0)
    k = np.maximum(1, np.ceil(y / dt - 1e-9)).astype(int)
    steps = int(math.ceil(horizon / dt))
    P = np.zeros((steps + 1, m))             # P[t, s]: within t steps
    P[:, terminal] = 1.0
    for t in range(1, steps + 1):
        before = t - k
        ok = before >= 0
        val = np.zeros(len(src))
        val[ok] = T[ok] * P[before[ok], dst[ok]]
        P[t] = np.where(terminal, 1.0, np.bincount(src, weights=val, minlength=m))
    return P[steps]


def _visible_non_goal(graph, goal):
    R, terminal = goal.rewards(*graph.prototype_arrays())
    return np.flatnonzero((graph.prototype_arrays()[0] == 1) & ~terminal)


def best_value(component: Component, goal, cfg) -> float:
    """max V_k over the component's visible non-goal states (0 when it has none)."""
    vis = _visible_non_goal(component.graph, goal)
    if len(vis) == 0:
        return 0.0
    return float(component.replan(goal, cfg, optimistic=False).V[vis].max())


def mean_value(component: Component, goal, cfg) -> float:
    """The mean of V_k / R_G over the component's visible non-goal states (0 when it has
    none): the design's first A_k, which does not tell the marker from a wall here (module
    doc)."""
    vis = _visible_non_goal(component.graph, goal)
    if len(vis) == 0 or goal.reward <= 0:
        return 0.0
    return float(np.mean(component.replan(goal, cfg, optimistic=False).V[vis]) / goal.reward)


def goal_predictability(graph: ExperienceGraph, goal, prior: float = PREDICTABILITY_PRIOR) \
        -> float:
    """A_k: over the epochs that entered a goal state from one of the component's visible
    non-goal states s by action a, the mean of P(goal | s, a) = N(s, a, goal) /
    (N(s, a) + ``prior``), the component's own estimate that s and a lead to the goal
    (0 before any such entry). ``prior`` phantom traversals that led elsewhere keep a
    state seen once, just before the goal, from counting as certain."""
    m = graph.num_states
    if m == 0:
        return 0.0
    _, terminal = goal.rewards(*graph.prototype_arrays())
    src, act, dst, n, _ = graph.links()
    k = len(graph.actions)
    counts = np.bincount(src * k + act, weights=n, minlength=m * k)
    hit = terminal[dst] & ~terminal[src]
    vis = graph.prototype_arrays()[0] == 1
    hit &= vis[src]
    into = np.bincount(src[hit] * k + act[hit], weights=n[hit], minlength=m * k)
    total = into.sum()
    if total <= 0:
        return 0.0
    return float((into * into / (counts + prior)).sum() / total)


def affordance(component: Component, goal, cfg, horizon: float = 30.0) -> tuple:
    """(A_k, P_k): the goal predictability of the component's states
    (:func:`goal_predictability`) and the mean probability of reaching the goal within
    ``horizon`` s from its visible non-goal states (0, 0 when it has none)."""
    g = component.graph
    # [choice] goal states are left out: the episode ends there, and they would count for
    # or against the component that reaches them most
    vis = _visible_non_goal(g, goal)
    if len(vis) == 0 or goal.reward <= 0:
        return 0.0, 0.0
    a = goal_predictability(g, goal)
    if horizon <= 0:
        return a, 0.0
    plan = component.replan(goal, cfg, optimistic=False)
    return a, float(np.mean(reach_probability(g, plan, goal, horizon)[vis]))


def make_learner(primitives, config, goal, graph=None, store=None, components=None,
                 words=None, vocabulary=None):
    """The learner ``config.model`` names: ``single`` (Ch.4's agents), ``distributed``,
    ``combinatorial``, ``appearance`` (Ch.6) or ``posmdp`` (Ch.7), the last two on
    ``AppearanceObservation`` s; ``vocabulary`` (an ``AppearancePerception``) gives the
    words, the Chow-Liu tree and the training BoWs."""
    if vocabulary is not None and words is None:
        words = vocabulary.words
    cooccurrence = getattr(vocabulary, 'cooccurrence', None)
    if config.model == 'posmdp':
        from .posmdp import PosmdpConfig, posmdp_agent
        if vocabulary is None:
            raise ValueError('learner.model posmdp needs the vocabulary (its Chow-Liu tree)')
        pcfg = PosmdpConfig(belief=config.belief, p_new=config.p_new,
                            location=config.location_term, pzgne=config.pzgne)
        evidence = None
        if config.goal_evidence != 'off':
            from .goal_evidence import GoalEvidence
            evidence = GoalEvidence(len(vocabulary.words), config.evidence_lower,
                                    config.evidence_horizon, teacher=config.evidence_teacher,
                                    forward=[k for k, p in enumerate(primitives) if p.v > 0])
        return posmdp_agent(primitives, config, goal, vocabulary.tree,
                            vocabulary.training_bows, pcfg, store=store, words=words,
                            graph=graph, evidence=evidence)
    if config.model == 'distributed':
        return DistributedAgent(primitives, config, goal, components=components, store=store)
    if config.model == 'categories':
        return category_agent(primitives, config, goal, words=words, store=store,
                              components=components, cooccurrence=cooccurrence)
    if config.model == 'combinatorial':
        return CombinatorialAgent(primitives, config, goal, store=store)
    if config.model == 'appearance':
        from .appearance_states import appearance_agent
        return appearance_agent(primitives, config, goal, store=store, words=words,
                                graph=graph, cooccurrence=cooccurrence)
    from .agent import make_agent
    return make_agent(primitives, config, goal, graph=graph, store=store)



def open_learner(primitives, config, goal, model_path=None, words=None, vocabulary=None):
    """(learner, store): the learner ``config.model`` names, with its model read from (and
    every epoch written to) ``model_path`` when given."""
    from .model_store import ModelStore
    store = contents = None
    if model_path:
        store, contents = ModelStore.open(model_path, [p.name for p in primitives],
                                          config.r_state, model=config.model)
    try:
        if config.model in ('distributed', 'categories'):
            return make_learner(primitives, config, goal, store=store,
                                components=contents, words=words,
                                vocabulary=vocabulary), store
        return make_learner(primitives, config, goal, graph=contents, store=store,
                            words=words, vocabulary=vocabulary), store
    except BaseException:
        if store is not None:
            store.close()
        raise
