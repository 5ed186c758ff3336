"""States made of appearance features (thesis Ch.6; docs/algorithms.md section 10).

An observation is a set of features f = (c, x): c a vocabulary word (its *category*), x its
normalised image position (``AppearanceObservation``). A state s holds a set of features
(c_j, mean position mu_j, position variance sigma_j^2 by Welford's method, count m_j) and
the beam h_s. Observation feature i matches state feature j when

* the categories are similar enough: I(c_i, c_j) >= T_I (``CategorySimilarity``; with the
  default T_I = 1 only the same word);
* the position is within the feature's spread: |x_i - mu_j| <= kappa max(sigma_j, sigma_min);
* the feature is stable: sigma_j^2 <= v (a feature seen fewer than m_min times counts as
  stable: its spread is not known yet).

Matches are one-to-one, greedy by distance. Among the states with the beam's h and at least
T_matches matches, the current state is the one with the largest *overlap*, matches over
the larger of the observation's and the state's live feature counts; if there is none (or
its overlap is under ``min_overlap``, 0 by default), the observation makes a new state.
On assignment, matched features update their mean and variance, the observation's
unmatched features join the state as candidates, features whose variance exceeds v after
m_min sightings are pruned, and so are features matched in fewer than ``persistence`` of
the state's visits since they joined (once there were m_min).

Two choices here are ours, not the reconstruction's (docs/algorithms.md section 10), made
on a measurement (2,400 frames of random driving in the ``natural`` arena, ~15 features a
frame): with candidates never pruned and the state with the *most* matches chosen, a state
that has gathered many candidates matches every view (one state took all 556 frames with
the marker in view, as well as most without), and the model cannot tell the marker from
the walls. Persistence pruning keeps a state's features to those it reliably shows;
choosing by overlap stops a large state from winning on size alone. ``score: count`` and
``persistence: 0`` give the reconstruction's rule back. This is the primary reading
(state = feature set), not reading B (each category a Ch.5 component).

Candidates are found through an index by category, so matching an observation of n features
costs what its categories' features cost, not every state's every feature.
"""

from dataclasses import dataclass
import math

import numpy as np

from ..config import spec, validate_fields
from .experience_graph import ExperienceGraph


@dataclass(frozen=True)
class AppearanceStateConfig:
    t_i: float = spec(1.0, 'category similarity threshold T_I (1 = the same word only)',
                      0.0, 1.0)
    t_matches: int = spec(2, 'feature matches an observation needs to be a known state',
                          1, 1000)
    v: float = spec(0.01, 'position variance above which a feature is unstable '
                    '(normalised units^2)', 1e-8, 1.0)
    kappa: float = spec(2.5, 'match radius in standard deviations of the feature', 0.1, 100.0)
    sigma_min: float = spec(0.05, 'smallest spread a feature is matched with (normalised)',
                            1e-4, 1.0)
    m_min: int = spec(3, 'sightings before a feature may be pruned as unstable', 1, 1000)
    persistence: float = spec(0.3, "share of its state's visits since it joined a feature "
                              'must be matched in, once the state was visited m_min times '
                              'since; else it is pruned (0: never)', 0.0, 1.0)
    score: str = spec('overlap', 'how the best state is chosen among those with T_matches '
                      'matches: overlap (matches over the larger of the two feature counts) '
                      'or count (the most matches)', choices=('overlap', 'count'))
    min_overlap: float = spec(0.0, 'overlap the best state must reach to be the current '
                              'one, else the view is a new state (0: any state with '
                              'T_matches matches)', 0.0, 1.0)

    def __post_init__(self):
        validate_fields(self)


class CategorySimilarity:
    """I(c_a, c_b) >= T_I as lists: for each word, the words it is similar to (itself
    included). ``identity(V)`` is T_I = 1; ``from_words`` builds
    I = exp(-d^2 / (2 s^2)) from the vocabulary's word centroids (d the Hamming distance of
    binary words or the Euclidean one of float words, s the median nearest-word distance)."""

    def __init__(self, lists):
        self.lists = [np.asarray(x, np.int64) for x in lists]

    @classmethod
    def identity(cls, vocabulary_size: int) -> 'CategorySimilarity':
        return cls([[c] for c in range(vocabulary_size)])

    @classmethod
    def from_words(cls, words: np.ndarray, t_i: float) -> 'CategorySimilarity':
        words = np.asarray(words)
        if t_i >= 1.0:
            return cls.identity(len(words))
        if words.dtype == np.uint8:        # Hamming distances a row at a time (V x B bytes)
            d2 = np.stack([np.unpackbits(np.bitwise_xor(w, words), axis=1).sum(axis=1)
                           for w in words]).astype(np.float64) ** 2
        else:
            w = words.astype(np.float64)
            d2 = ((w[:, None, :] - w[None, :, :]) ** 2).sum(axis=2)
        off = d2 + np.diag(np.full(len(words), np.inf))
        s2 = float(np.median(off.min(axis=1))) or 1.0
        sim = np.exp(-d2 / (2.0 * s2))
        return cls([np.flatnonzero(row >= t_i) for row in sim])

    @classmethod
    def from_cooccurrence(cls, cooccurrence, t_i: float) -> 'CategorySimilarity':
        """I(c_a, c_b) from how often one tracked feature fell into c_a in one frame and c_b
        in the next (:class:`~smc_ros.perception.cooccurrence.Cooccurrence`, counted on
        drives no study uses): two words are similar when they are in practice the same
        feature."""
        if t_i >= 1.0:
            return cls.identity(cooccurrence.vocabulary_size)
        return cls(cooccurrence.similar_lists(t_i))

    def similar(self, c: int) -> np.ndarray:
        return self.lists[c] if 0 <= c < len(self.lists) else np.array([c])


def category_similarity(t_i: float, kind: str = 'centroid', words=None, cooccurrence=None):
    """The similarity ``kind`` names (``centroid``: from the vocabulary's ``words``;
    ``cooccurrence``: from the vocabulary file's co-occurrence counts) at threshold T_I, or
    None at T_I = 1 (the same word only); a clear error when what it needs is missing."""
    if t_i >= 1.0:
        return None
    if kind == 'cooccurrence':
        if cooccurrence is None:
            raise ValueError('learner.similarity cooccurrence needs a vocabulary file with '
                             'co-occurrence counts (smc-ros train-cooccurrence --vocabulary '
                             'FILE adds them)')
        return CategorySimilarity.from_cooccurrence(cooccurrence, t_i)
    if kind != 'centroid':
        raise ValueError(f'category similarity is centroid or cooccurrence, got {kind!r}')
    if words is None:
        raise ValueError('T_I < 1 needs the vocabulary words for the category similarity')
    return CategorySimilarity.from_words(words, t_i)


@dataclass
class AppearanceState:
    """A state's prototype for the planner and the goal: ``v`` 1 (something is seen), no
    single position, the beam ``h``; ``features`` the ids of its live features."""

    h: int
    features: list
    v: int = 1
    x: float = math.nan
    y: float = math.nan


class AppearanceGraph(ExperienceGraph):
    """The Ch.4 graph's links on appearance states (module doc)."""

    def __init__(self, actions, config: AppearanceStateConfig = AppearanceStateConfig(),
                 similarity: CategorySimilarity = None):
        super().__init__(actions, 0.05)
        self.cfg = config
        self.similarity = similarity
        # the feature table: state, category, mean (2), Welford M2 (2), count, alive
        self._fs = np.zeros(64, np.int64)
        self._fc = np.zeros(64, np.int64)
        self._mean = np.zeros((64, 2))
        self._m2 = np.zeros((64, 2))
        self._n = np.zeros(64, np.int64)
        self._alive = np.zeros(64, bool)
        self._born = np.zeros(64, np.int64)  # the state's visits when the feature joined
        self.num_features = 0
        self._dead = 0                     # pruned features still in the category index
        self._visits = []                  # each state's assignments
        self._live = []                    # each state's live features
        self._dirty_f, self._dirty_s = set(), set()   # changed since the model file's commit
        self._by_cat = {}                  # category -> list of feature ids
        self._h = []                       # each state's beam

    # --- features ------------------------------------------------------------------------

    def _grow(self, k):
        need = self.num_features + k
        if need <= len(self._fs):
            return
        size = max(2 * len(self._fs), need)
        for name in ('_fs', '_fc', '_mean', '_m2', '_n', '_alive', '_born'):
            old = getattr(self, name)
            new = np.zeros((size,) + old.shape[1:], old.dtype)
            new[:len(old)] = old
            setattr(self, name, new)

    def _add_features(self, s, cats, xy):
        k = len(cats)
        self._grow(k)
        ids = np.arange(self.num_features, self.num_features + k)
        self._fs[ids], self._fc[ids] = s, cats
        self._mean[ids], self._m2[ids], self._n[ids], self._alive[ids] = xy, 0.0, 1, True
        self._born[ids] = self._visits[s]
        self._live[s] += k
        self._dirty_f.update(ids.tolist())
        self.num_features += k
        for f, c in zip(ids.tolist(), cats.tolist()):
            self._by_cat.setdefault(c, []).append(f)
        self.prototypes[s].features.extend(ids.tolist())

    def _prune(self, ids):
        ids = ids[self._alive[ids]]
        if not len(ids):
            return
        self._alive[ids] = False
        self._dirty_f.update(ids.tolist())
        for st in self._fs[ids].tolist():
            self._live[st] -= 1
        self._dead += len(ids)
        if self._dead > self.num_features // 2 + 64:      # drop the dead from the index
            for c, lst in list(self._by_cat.items()):
                alive = [f for f in lst if self._alive[f]]
                if alive:
                    self._by_cat[c] = alive
                else:
                    del self._by_cat[c]
            for p in self.prototypes:
                p.features = [f for f in p.features if self._alive[f]]
            self._dead = 0

    def features_of(self, s) -> dict:
        """State ``s``'s live features: category, mean, variance (per axis), count."""
        ids = np.asarray([f for f in self.prototypes[s].features if self._alive[f]], np.int64)
        var = self._m2[ids] / np.maximum(self._n[ids] - 1, 1)[:, None]
        return {'category': self._fc[ids], 'mean': self._mean[ids], 'variance': var,
                'count': self._n[ids]}

    # --- states --------------------------------------------------------------------------

    def _matches(self, cats, xy, h):
        """{state: [(obs feature, state feature), ...]} one-to-one, greedy by distance."""
        cfg = self.cfg
        obs_i, feat_j = [], []
        for i, c in enumerate(cats.tolist()):
            similar = self.similarity.similar(c) if self.similarity is not None else (c,)
            for cc in np.atleast_1d(similar).tolist():
                ids = self._by_cat.get(cc)
                if ids:
                    feat_j.extend(ids)
                    obs_i.extend([i] * len(ids))
        if not feat_j:
            return {}
        obs_i, feat_j = np.asarray(obs_i), np.asarray(feat_j)
        keep = self._alive[feat_j]
        states = self._fs[feat_j]
        keep &= np.asarray(self._h, np.int64)[states] == h
        n = self._n[feat_j]
        var = (self._m2[feat_j] / np.maximum(n - 1, 1)[:, None]).mean(axis=1)
        keep &= (n < cfg.m_min) | (var <= cfg.v)
        dist = np.hypot(*(xy[obs_i] - self._mean[feat_j]).T)
        radius = cfg.kappa * np.maximum(np.sqrt(var), cfg.sigma_min)
        keep &= dist <= radius
        obs_i, feat_j, states, dist = obs_i[keep], feat_j[keep], states[keep], dist[keep]
        out = {}
        for k in np.argsort(dist, kind='stable').tolist():
            s = int(states[k])
            used = out.setdefault(s, ([], set(), set()))
            i, j = int(obs_i[k]), int(feat_j[k])
            if i in used[1] or j in used[2]:
                continue
            used[0].append((i, j))
            used[1].add(i)
            used[2].add(j)
        return {s: pairs for s, (pairs, _, _) in out.items()}

    def state_for(self, observation, h) -> tuple:
        """(state, created) for an ``AppearanceObservation`` and the beam ``h``; the state's
        features are updated as the module doc says."""
        h = int(bool(h))
        cats = np.asarray(observation.words, np.int64) if observation is not None else \
            np.zeros(0, np.int64)
        xy = np.column_stack([np.asarray(observation.u, np.float64),
                              np.asarray(observation.v, np.float64)]) \
            if observation is not None else np.zeros((0, 2))
        if len(cats) and not np.isfinite(xy).all():
            raise ValueError('appearance features need finite positions')
        matches = self._matches(cats, xy, h) if len(cats) else {}
        matches = {s: m for s, m in matches.items() if len(m) >= self.cfg.t_matches}

        def overlap(s):
            return len(matches[s]) / max(len(cats), self._live[s], 1)
        if self.cfg.score == 'overlap':
            best = max(matches, key=lambda s: (overlap(s), -s), default=None)
        else:
            best = max(matches, key=lambda s: (len(matches[s]), -s), default=None)
        if best is not None and overlap(best) < self.cfg.min_overlap:
            best = None
        if best is None:
            # an empty view (or one matching nothing) with this beam: one shared state
            if not len(cats):
                for s, p in enumerate(self.prototypes):
                    if p.h == h and not p.features:
                        return s, False
            s = self.add_state(AppearanceState(h, [], v=int(len(cats) > 0)))
            if len(cats):
                self._add_features(s, cats, xy)
            return s, True
        s = best
        pairs = matches[s]
        i = np.asarray([p[0] for p in pairs])
        j = np.asarray([p[1] for p in pairs])
        self._visits[s] += 1
        self._dirty_s.add(s)
        self._dirty_f.update(j.tolist())
        self._n[j] += 1
        delta = xy[i] - self._mean[j]
        self._mean[j] += delta / self._n[j][:, None]
        self._m2[j] += delta * (xy[i] - self._mean[j])
        var = (self._m2[j] / np.maximum(self._n[j] - 1, 1)[:, None]).mean(axis=1)
        unstable = (self._n[j] >= self.cfg.m_min) & (var > self.cfg.v)
        self._prune(j[unstable])
        if self.cfg.persistence > 0.0:     # features the state does not reliably show
            own = np.asarray(self.prototypes[s].features, np.int64)
            own = own[self._alive[own]]
            age = self._visits[s] - self._born[own]
            rare = (age >= self.cfg.m_min) & \
                (self._n[own] - 1 < self.cfg.persistence * age)
            self._prune(own[rare])
        new = np.setdiff1d(np.arange(len(cats)), i)
        if len(new):
            self._add_features(s, cats[new], xy[new])
        # (the features changed, not the SMDP: no version bump, no replanning)
        return s, False

    def add_state(self, proto) -> int:
        s = len(self.prototypes)
        self.prototypes.append(proto)
        self._h.append(int(proto.h))
        self._visits.append(0)
        self._live.append(0)
        self.version += 1
        return s

    def prototype_arrays(self):
        m = self.num_states
        v = np.fromiter((p.v for p in self.prototypes), int, m)
        h = np.fromiter((p.h for p in self.prototypes), int, m)
        return v, np.full(m, math.nan), np.full(m, math.nan), h

    # --- the model file ------------------------------------------------------------------

    def store_rows(self) -> dict:
        """{table: rows}: the features and visit counts changed since :meth:`stored` (the
        model store writes them with each epoch)."""
        ids = sorted(self._dirty_f)
        feats = [(f, int(self._fs[f]), int(self._fc[f]), float(self._mean[f, 0]),
                  float(self._mean[f, 1]), float(self._m2[f, 0]), float(self._m2[f, 1]),
                  int(self._n[f]), int(self._alive[f]), int(self._born[f])) for f in ids]
        return {'features': feats,
                'state_visits': [(s, int(self._visits[s])) for s in sorted(self._dirty_s)]}

    def stored(self):
        self._dirty_f.clear()
        self._dirty_s.clear()

    @classmethod
    def from_store(cls, actions, config, similarity, graph, features, visits):
        """The graph a model file held: ``graph`` its states and links (an
        ExperienceGraph), ``features`` and ``visits`` from ModelStore.read_features."""
        g = cls(actions, config, similarity)
        for p in graph.prototypes:
            g.add_state(AppearanceState(int(p.h), [], v=int(p.v)))
        k = len(features)
        g._grow(k)
        if k:
            arr = np.asarray(features, np.float64)
            if arr[:, 1].max() >= g.num_states:
                raise ValueError('a stored feature belongs to no stored state')
            g._fs[:k], g._fc[:k] = arr[:, 1].astype(np.int64), arr[:, 2].astype(np.int64)
            g._mean[:k], g._m2[:k] = arr[:, 3:5], arr[:, 5:7]
            g._n[:k], g._alive[:k] = arr[:, 7].astype(np.int64), arr[:, 8] > 0
            g._born[:k] = arr[:, 9].astype(np.int64)
        g.num_features = k
        for f in np.flatnonzero(g._alive[:k]).tolist():
            s = int(g._fs[f])
            g._by_cat.setdefault(int(g._fc[f]), []).append(f)
            g.prototypes[s].features.append(f)
            g._live[s] += 1
        for s, n in visits.items():
            if 0 <= s < g.num_states:
                g._visits[s] = int(n)
        src, act, dst, n, y = graph.links()
        for row in zip(src.tolist(), act.tolist(), dst.tolist(), n.tolist(), y.tolist()):
            g.set_link(*row)
        g.stored()
        return g


class _AppearanceSense:
    def _sense(self, observation, beam) -> tuple:
        return observation, int(bool(beam))


def vocabulary_fingerprint(words) -> str:
    """A short digest of a vocabulary's words: a model file's categories are its words."""
    import hashlib
    w = np.ascontiguousarray(words)
    return f'{w.shape[0]}x{w.shape[1]}:{hashlib.sha256(w.tobytes()).hexdigest()[:16]}'


def bind_vocabulary(store, words, model: str):
    """Tie a model file of ``model`` (states made of words) to the vocabulary ``words``, or
    refuse one learned with another."""
    if words is None:
        raise ValueError(f'a {model} model file needs the vocabulary its states are words '
                         f'of (learner_node: vocabulary)')
    store.bind('vocabulary', vocabulary_fingerprint(words), 'vocabulary')


def appearance_agent(primitives, config, goal, state_config=None, similarity=None,
                     store=None, words=None, graph=None, cooccurrence=None):
    """The Ch.4 learner (``config.policy``: smdp, random or qlearning) on appearance states;
    T_I, T_matches and v from ``config`` (``t_i``, ``t_matches``, ``v_feature``) unless a
    ``state_config`` is given; with T_I < 1 the similarity ``config.similarity`` names, from
    the vocabulary's ``words`` or its ``cooccurrence`` counts."""
    from .agent import QLearningAgent, SMDPAgent
    if state_config is None:
        state_config = AppearanceStateConfig(t_i=config.t_i, t_matches=config.t_matches,
                                             v=config.v_feature,
                                             min_overlap=config.min_overlap)
    if similarity is None:
        similarity = category_similarity(state_config.t_i, config.similarity, words,
                                         cooccurrence)
    actions = tuple(p.name for p in primitives)
    if store is not None:
        bind_vocabulary(store, words, 'appearance')
        if graph is not None and graph.actions != actions:
            raise ValueError(f'the model was learned with actions {list(graph.actions)}, '
                             f'this learner has {list(actions)}')
        feats, visits = store.read_features()
        graph = AppearanceGraph.from_store(actions, state_config, similarity, graph, feats,
                                           visits)
    else:
        graph = AppearanceGraph(actions, state_config, similarity)
    base = QLearningAgent if config.policy == 'qlearning' else SMDPAgent
    cls = type(f'Appearance{base.__name__}', (_AppearanceSense, base), {})
    return cls(primitives, config, goal, graph=graph, store=store)
