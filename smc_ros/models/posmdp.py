"""The partially observable SMDP with FAB-MAP (thesis Ch.7; docs/algorithms.md section 11).

The states are hidden object (view) representations built from appearance alone, in open
set conditions: the robot never knows how many there are. Each state s carries a FAB-MAP
place model (generator probabilities g_s(q) = P(e_q = 1 | s), updated from every frame
assigned to it: :meth:`~smc_ros.perception.fabmap.InvertedPlaces.observe`, which OpenFABMAP,
keeping one image per place, cannot do), the beam h_s and, for the location term, the
running mean and variance of each of its words' image positions.

Per frame (:meth:`PosmdpEstimator.update`):

1. the likelihood l(s) = log p(Z | s) of the frame's bag of words Z for every state, by the
   Chow-Liu FAB-MAP of section 8, and l(new) for a state not yet seen (``new_place``:
   ``mean_field``, the average place of the training marginals, or ``sampled``, the mean
   over the vocabulary's training images); with ``location`` on, plus log p(X | Z, s), the
   words' image positions (below);
2. the prior: ``standard`` Bayes, fixed: p(new) = p_new, p(s) = (1 - p_new) / |S|;
   ``recursive`` Bayes, predicted from the last belief through the transitions learned
   under the action just executed, self-transitions included,
   prior(s') = (1 - p_new) [(1 - eps) sum_s T(s' | s, a) b(s) + eps / |S|];
3. b(s) proportional to exp(l(s)) prior(s), smoothed: b <- sigma b + (1 - sigma) / (|S| + 1);
4. the MAP state; if it is the new hypothesis a state is made from the frame (open set:
   OpenFABMAP's "new maximum only" rule), else the frame is assigned to it when its belief is
   at least ``assign_threshold`` and its generator and positions learn from the frame;
5. the frame-rate transition count n(s, a, s') from the last MAP state s under the executed
   action a is incremented, s' the state the frame's evidence favours (below; these counts
   are T; they include staying).

T(s' | s, a) = (n(s, a, s') + kappa [s' = s]) / (n(s, a) + kappa): an (s, a) never tried
predicts staying where one is. The prediction is exact for the states holding belief above
``predict_floor``; the mass of the rest (the smoothing floor) stays where it is, which is
what their T predicts until they have been tried.

**Beam.** Frames with the beam broken and clear are never the same state (as in Ch.4 and
Ch.6): a state's h is that of the frame that made it, and l(s) is -inf for a state of the
other h, so the goal (a state with h = 1) is a function of the state.

**Location term (our form).** docs/algorithms.md section 11 gives a word-wise mixture,
sum over present words seen at s of log(w N(x_q; mu_sq, Sigma_sq + sigma0^2 I) / U + 1 - w),
capped at +-``location_cap``. We change one thing, said here and in the docs: the term is
*weighted by the state's own expectation*: a word of s seen at s in only a fraction r of its
frames contributes r times its log-ratio (``location_weighting``; off gives the plain form).
Without it a state that has collected many words scores more location evidence than one with
few, for the same view, which is the size bias Ch.6's overlap rule removes; with it each word
is weighted by how reliably the state shows it there.

**Detector false positives (our choice).** OpenFABMAP's P(z = 1 | e = 0) is 0: a word a
state has never shown makes the frame near-impossible for it, so any clutter word (a
quantisation flip, a feature at an object's edge) sends the frame to the new hypothesis.
On a 300 s bag of the ``natural`` arena (3,000 frames, 13 labels) that made 146 states;
0.01 made 29, 0.02 made 20 (recursive Bayes, mean-field new place). The default is 0.02.

**T from the evidence (our choice).** T(s' | s, a) counts, after the MAP state s and the
action a, the state the frame's *evidence* favours: the argmax of the likelihood under the
fixed prior, when that is a known state and beats the new hypothesis; else the MAP state
(``transitions: evidence``). Counting the MAP state instead (``map``, docs/algorithms.md
section 11's reading) feeds the filter its own inertia: a frame the prior held on s
counts as s -> s, which makes T hold on s harder next time. On five tuning bags (seeds
11-15) the evidence rule raised mean precision per state by 0.003 without the location term
and 0.009 with it, recall unchanged; on twenty bags scored afterwards the two rules were
level (0.736 against 0.732 with the location term, 0.768 against 0.769 without;
docs/studies.md, Ch.7). It is kept as the rule without the loop.

**Teaching from the evidence (our option, ``learn: evidence``).** The recursive prior may
hold the MAP on s for a frame whose words favour another state (that is its point, for an
ambiguous view); with ``learn: map`` the frame is assigned to s and s's generator learns the
other state's words, so the filter's inertia blurs the state it holds. With ``evidence``
only a frame whose evidence alone (the state of ``transitions: evidence``) is s teaches s;
the MAP, and the score, are as before. Standard Bayes is unchanged by it. Measured on 20 bags
(docs/studies.md, Ch.7) and not the default: it helps recursive precision without the
location term only.

**Duration-aware prior** (``belief: duration``): recursive, but while the robot stays in
the MAP state s under action a for d seconds the mass kept on s is exp(-d / y(s, a)), y the
mean time spent in s under a so far, and the rest goes by T to the other states.

The estimator is the same object online (:class:`PosmdpGraph`, the learner node's
``learner.model: posmdp``) and offline (``smc-ros posmdp evaluate``, on recorded bags).
"""

from dataclasses import dataclass
import math

import numpy as np

from ..config import spec, validate_fields
from ..perception.fabmap import (
    InvertedPlaces,
    SparsePlaces,
    new_place_mean_field,
    new_place_sampled,
    query_terms,
)
from ..perception.observation import RAW_COLOUR_CLASSES
from .experience_graph import ExperienceGraph
from .model_store import ModelFileError


@dataclass(frozen=True)
class PosmdpConfig:
    belief: str = spec('recursive', 'prior of the state estimate: standard (fixed), '
                       'recursive (predicted through the learned transitions) or duration '
                       '(recursive with the time spent in the state)',
                       choices=('standard', 'recursive', 'duration'))
    p_new: float = spec(0.1, 'prior probability that a frame shows a state not yet made',
                        1e-6, 0.999)
    smoothing: float = spec(0.99, 'posterior smoothing sigma (OpenFABMAP: 0.99)', 0.0, 1.0)
    epsilon: float = spec(0.05, 'recursive: share of the predicted prior spread uniformly',
                          0.0, 1.0)
    kappa: float = spec(1.0, 'recursive: pseudo-count of staying for an (s, a) seen little',
                        0.0, 1e6)
    new_place: str = spec('mean_field', 'the new-state likelihood: mean_field or sampled',
                          choices=('mean_field', 'sampled'))
    location: bool = spec(True, "add the words' image positions to the likelihood (on: "
                          'docs/studies.md, Ch.7)')
    location_weight: float = spec(0.8, 'location: weight w of the Gaussian against uniform',
                                  0.0, 1.0)
    location_sigma: float = spec(0.05, 'location: sigma0, the least position spread '
                                 '(normalised)', 1e-4, 1.0)
    location_weighting: bool = spec(True, 'location: weight each word by the share of the '
                                    "state's frames that showed it (ours; off: the plain "
                                    'mixture)')
    location_cap: float = spec(5.0, "location: bound on one word's log-ratio", 0.0, 100.0)
    assign_threshold: float = spec(0.0, 'a frame updates its MAP state only with at least '
                                   'this belief', 0.0, 1.0)
    learn: str = spec('map', 'which frames teach the MAP state: every frame assigned to '
                      'it (map), or only those whose evidence alone also favours it '
                      '(evidence; module doc)', choices=('map', 'evidence'))
    transitions: str = spec('evidence', "recursive: T counts the state the frame's "
                            'evidence alone favours (evidence; module doc) or the MAP state '
                            'after it (map)',
                            choices=('map', 'evidence'))
    predict_floor: float = spec(1e-3, "recursive: belief below which a state's mass is "
                                'not pushed through T', 0.0, 1.0)
    pzge: float = spec(0.39, 'FAB-MAP detector P(z = 1 | e = 1)', 1e-6, 1.0 - 1e-6)
    pzgne: float = spec(0.02, 'FAB-MAP detector P(z = 1 | e = 0): the chance a word is seen '
                        'that the state does not hold (OpenFABMAP: 0; module doc)', 0.0,
                        1.0 - 1e-6)

    def __post_init__(self):
        validate_fields(self)


class _Positions:
    """Per word, the states that have seen it: counts and Welford mean/M2 of its image
    position, in growable arrays (a query touches only its present words)."""

    def __init__(self):
        self._rows = {}        # word -> dict(state -> row), and arrays

    def update(self, s, words, xy):
        for q, x in zip(words.tolist(), xy):
            entry = self._rows.get(q)
            if entry is None:
                entry = self._rows[q] = {'index': {}, 'state': [], 'n': [], 'mean': [],
                                         'm2': []}
            r = entry['index'].get(s)
            if r is None:
                entry['index'][s] = len(entry['state'])
                entry['state'].append(s)
                entry['n'].append(1)
                entry['mean'].append(np.array(x, np.float64))
                entry['m2'].append(np.zeros(2))
            else:
                entry['n'][r] += 1
                d = x - entry['mean'][r]
                entry['mean'][r] = entry['mean'][r] + d / entry['n'][r]
                entry['m2'][r] = entry['m2'][r] + d * (x - entry['mean'][r])
            entry.pop('arrays', None)

    def row(self, q, s) -> tuple:
        """(n, mean x, mean y, M2 x, M2 y) of word q at state s."""
        entry = self._rows[q]
        r = entry['index'][s]
        m, m2 = entry['mean'][r], entry['m2'][r]
        return entry['n'][r], float(m[0]), float(m[1]), float(m2[0]), float(m2[1])

    def restore(self, q, s, n, mean, m2):
        """Word q at state s as :meth:`row` gave it (a model file)."""
        entry = self._rows.setdefault(q, {'index': {}, 'state': [], 'n': [], 'mean': [],
                                          'm2': []})
        if s in entry['index'] or n < 1:
            raise ValueError(f'word {q} at state {s}: a second or empty position record')
        entry['index'][s] = len(entry['state'])
        entry['state'].append(s)
        entry['n'].append(int(n))
        entry['mean'].append(np.array(mean, np.float64))
        entry['m2'].append(np.array(m2, np.float64))
        entry.pop('arrays', None)

    def arrays(self, q):
        entry = self._rows.get(q)
        if entry is None:
            return None
        a = entry.get('arrays')
        if a is None:
            n = np.asarray(entry['n'], np.float64)
            a = entry['arrays'] = (np.asarray(entry['state'], np.int64), n,
                                   np.asarray(entry['mean']), np.asarray(entry['m2']))
        return a


@dataclass
class Estimate:
    """One frame's outcome: the MAP state, whether it was made now, the belief over the
    states (after any new one), and the new hypothesis's posterior."""

    state: int
    created: bool
    belief: np.ndarray
    p_new: float


class PosmdpEstimator:
    """States from appearance in open-set conditions and the belief over them (module doc).

    ``tree`` is the vocabulary's Chow-Liu tree; ``training_bows`` (the vocabulary's
    training images) are needed for ``new_place: sampled``."""

    def __init__(self, tree, config: PosmdpConfig = PosmdpConfig(), training_bows=None,
                 num_actions: int = 1):
        if tree is None:
            raise ValueError('the POSMDP needs a vocabulary with a Chow-Liu tree '
                             '(smc-ros train-vocabulary makes one)')
        self.cfg = config
        self.tree = tree
        self.v = len(tree.parent)
        self.places = InvertedPlaces(tree=tree, pzge=config.pzge, pzgne=config.pzgne)
        self._training = None
        if config.new_place == 'sampled':
            if training_bows is None or not len(training_bows):
                raise ValueError('new_place: sampled needs the training BoWs')
            self._training = SparsePlaces.from_observations(
                np.asarray(training_bows, bool), tree, config.pzge, config.pzgne)
        self.num_actions = int(num_actions)
        self.h = []                           # each state's beam
        self.frames = []                      # frames assigned to each state
        self.positions = _Positions()
        self.belief = np.zeros(0)
        self.map_state = None
        self._counts = {}                     # (s, a) -> {s': n}
        self._totals = {}                     # (s, a) -> n
        self._dwell = {}                      # (s, a) -> (total seconds, visits)
        self._stay_t0 = None                  # when the current MAP stay began
        # what changed since the model file last took it (store_rows)
        self._dirty = {'places': set(), 'positions': set(), 'T': set(), 'dwell': set()}

    @property
    def num_states(self) -> int:
        return len(self.h)

    def reset(self):
        """The robot was moved: the belief restarts (the states and T are kept)."""
        self.belief = np.zeros(0)
        self.map_state = None
        self._stay_t0 = None

    # --- the terms ----------------------------------------------------------------------

    def loglik(self, present, xy, h):
        """(l over states, l(new)) for the present word ids (unique) and their positions."""
        cfg = self.cfg
        z = np.zeros(self.v, bool)
        z[present] = True
        t0, t1 = query_terms(z, self.tree, cfg.pzge, cfg.pzgne)
        if self._training is not None:
            l_new = new_place_sampled(t0, t1, self._training)
        else:
            l_new = new_place_mean_field(t0, t1, self.tree)
        n = self.num_states
        ll = self.places.loglik_words(present) if n else np.zeros(0)
        if cfg.location and n and len(present):
            ll = ll + self.location_term(present, xy)
        if n:
            ll = np.where(np.asarray(self.h) == h, ll, -np.inf)
        return ll, l_new

    def location_term(self, present, xy):
        """sum over present words seen at s of r_sq * clip(log(w N / U + 1 - w)), with
        r_sq = (times s saw q) / (frames of s), or 1 without ``location_weighting`` (module
        doc); ``xy`` per present word: the
        position of each instance, the nearest to the state's mean used."""
        cfg = self.cfg
        out = np.zeros(self.num_states)
        frames = np.maximum(np.asarray(self.frames, np.float64), 1.0)
        s0 = cfg.location_sigma ** 2
        for q, inst in zip(present.tolist(), xy):
            a = self.positions.arrays(q)
            if a is None:
                continue
            states, n, mean, m2 = a
            var = m2 / np.maximum(n - 1.0, 1.0)[:, None] + s0          # per axis
            inst = np.asarray(inst, np.float64).reshape(-1, 2)
            d2 = ((inst[None, :, :] - mean[:, None, :]) ** 2 / var[:, None, :]).sum(axis=2)
            d2 = d2.min(axis=1)
            dens = np.exp(-0.5 * d2) / (2.0 * math.pi * np.sqrt(var.prod(axis=1)))
            ratio = np.log(cfg.location_weight * dens + 1.0 - cfg.location_weight)
            ratio = np.clip(ratio, -cfg.location_cap, cfg.location_cap)
            if cfg.location_weighting:
                ratio = np.minimum(n / frames[states], 1.0) * ratio
            out[states] += ratio
        return out

    def transition(self, s, a) -> tuple:
        """(next states, probabilities) of T(. | s, a), staying included."""
        counts = self._counts.get((s, a), {})
        total = self._totals.get((s, a), 0) + self.cfg.kappa
        nxt = dict(counts)
        nxt[s] = nxt.get(s, 0) + self.cfg.kappa
        if total <= 0:
            return np.array([s]), np.array([1.0])
        keys = np.fromiter(nxt.keys(), np.int64, len(nxt))
        return keys, np.fromiter(nxt.values(), np.float64, len(nxt)) / total

    def prior(self, action, t=None):
        """(prior over states, prior of new) for the frame after ``action`` was executed."""
        cfg = self.cfg
        n = self.num_states
        if n == 0:
            return np.zeros(0), 1.0
        if cfg.belief == 'standard' or action is None or len(self.belief) != n:
            return np.full(n, (1.0 - cfg.p_new) / n), cfg.p_new
        b = self.belief / self.belief.sum()
        pred = b.copy()                        # the low-belief mass stays
        for s in np.flatnonzero(b >= cfg.predict_floor).tolist():
            mass = b[s]
            pred[s] -= mass
            keys, p = self.transition(s, action)
            if cfg.belief == 'duration' and s == self.map_state and t is not None \
                    and self._stay_t0 is not None:
                stay = self._p_stay(s, action, t - self._stay_t0)
                move = keys != s
                rest = p[move].sum()
                pred[s] += mass * stay
                if rest > 0:
                    np.add.at(pred, keys[move], mass * (1.0 - stay) * p[move] / rest)
                else:
                    pred[s] += mass * (1.0 - stay)
                continue
            np.add.at(pred, keys, mass * p)
        pred = (1.0 - cfg.epsilon) * pred + cfg.epsilon / n
        return (1.0 - cfg.p_new) * pred, cfg.p_new

    def _p_stay(self, s, a, d):
        total, visits = self._dwell.get((s, a), (0.0, 0))
        if visits == 0 or total <= 0:
            return 1.0 - 1.0 / (self._totals.get((s, a), 0) + 2.0)
        return math.exp(-max(d, 0.0) / (total / visits))

    # --- one frame ----------------------------------------------------------------------

    def update(self, words, u, v, h, action=None, t=None) -> Estimate:
        """One frame: the words (ids, with repeats) at positions (u, v), the beam, and the
        action executed since the last frame (an index, or None after a reset)."""
        cfg = self.cfg
        words = np.asarray(words, np.int64)
        if len(words) and (words.min() < 0 or words.max() >= self.v):
            raise ValueError(f'word ids must be in [0, {self.v}), got {words.min()}..'
                             f'{words.max()}')
        xy_all = np.column_stack([np.asarray(u, np.float64), np.asarray(v, np.float64)]) \
            if len(words) else np.zeros((0, 2))
        if len(words) and not np.isfinite(xy_all).all():
            raise ValueError('word positions must be finite')
        h = int(bool(h))
        present, inverse = np.unique(words, return_inverse=True)
        xy = [xy_all[inverse == k] for k in range(len(present))]
        ll, l_new = self.loglik(present, xy, h)
        prior, prior_new = self.prior(action, t)
        with np.errstate(divide='ignore'):
            logp = np.concatenate([[l_new + math.log(prior_new)], ll + np.log(prior)])
        logp -= logp.max()
        post = np.exp(logp)
        post /= post.sum()
        post = cfg.smoothing * post + (1.0 - cfg.smoothing) / len(post)
        k = int(np.argmax(post))
        created = k == 0
        prev = self.map_state
        e = self._evidence_state(ll, l_new) if not created else None
        if created:
            s = self._new_state(present, xy, h)
            belief = np.append(post[1:], post[0])
        else:
            s = k - 1
            belief = post[1:]
            if belief[s] >= cfg.assign_threshold and (cfg.learn == 'map' or e == s):
                self.places.observe(s, present)
                self.positions.update(s, present, self._nearest(s, present, xy))
                self.frames[s] += 1
                self._touched(s, present)
        if prev is not None and action is not None:
            key = (prev, int(action))
            row = self._counts.setdefault(key, {})
            nxt = s
            if cfg.transitions == 'evidence' and e is not None:
                nxt = e
            row[nxt] = row.get(nxt, 0) + 1
            self._totals[key] = self._totals.get(key, 0) + 1
            self._dirty['T'].add((*key, nxt))
            if t is not None and s != prev and self._stay_t0 is not None:
                total, visits = self._dwell.get(key, (0.0, 0))
                self._dwell[key] = (total + t - self._stay_t0, visits + 1)
                self._dirty['dwell'].add(key)
        if s != prev or self._stay_t0 is None:
            self._stay_t0 = t
        self.map_state = s
        self.belief = belief
        return Estimate(s, created, belief, float(post[0]))

    def _evidence_state(self, ll, l_new):
        """The known state the frame's evidence alone favours (the argmax of the likelihood
        under the fixed prior), or None when the new hypothesis beats it."""
        if not len(ll):
            return None
        e = int(np.argmax(ll))
        if ll[e] + math.log((1.0 - self.cfg.p_new) / len(ll)) >= \
                l_new + math.log(self.cfg.p_new):
            return e
        return None

    def _new_state(self, present, xy, h):
        s = self.places.add(present)
        assert s == self.num_states
        self.h.append(h)
        self.frames.append(1)
        self.positions.update(s, present, np.array([x[0] for x in xy]).reshape(-1, 2))
        self._touched(s, present)
        return s

    def _touched(self, s, present):
        self._dirty['places'].add(s)
        self._dirty['positions'].update((q, s) for q in present.tolist())

    # --- the model file (smc_ros.models.model_store: the posmdp tables) ------------------

    def store_rows(self) -> dict:
        """{table: rows} of what changed since :meth:`stored`: each changed state's beam,
        frame count and FAB-MAP generator (its listed words as int32 bytes, their values as
        float64 bytes; none for a state seen once), its words' positions, the transition
        counts and dwell times. With these the estimator is rebuilt exactly
        (:meth:`restore`)."""
        d = self._dirty
        places = []
        for s in sorted(d['places']):
            count, words, values = self.places.place_model(s)
            places.append((s, int(self.h[s]), int(self.frames[s]), count,
                           np.asarray(words, '<i4').tobytes(),
                           None if values is None else np.asarray(values, '<f8').tobytes()))
        return {
            'posmdp_places': places,
            'posmdp_positions': [(q, s, *self.positions.row(q, s))
                                 for q, s in sorted(d['positions'])],
            'posmdp_transitions': [(s, a, s2, self._counts[(s, a)][s2])
                                   for s, a, s2 in sorted(d['T'])],
            'posmdp_dwell': [(s, a, *self._dwell[(s, a)]) for s, a in sorted(d['dwell'])],
        }

    def stored(self):
        for v in self._dirty.values():
            v.clear()

    def restore(self, places, positions, transitions, dwell):
        """Rebuild the learned model from a model file's rows (ordered by state; by word
        and state; any order): the states, generators, positions, T and dwell times as
        they were when last stored. The belief starts afresh (as after :meth:`reset`)."""
        if self.num_states:
            raise ValueError('restore needs an estimator that has learned nothing yet')
        for k, (s, h, frames, count, words, gen) in enumerate(places):
            if s != k or frames < 1 or count < 1 or h not in (0, 1):
                raise ValueError(f'stored POSMDP state {s} is out of order or invalid')
            if len(words) % 4 or (gen is not None and len(gen) % 8):
                raise ValueError(f'stored POSMDP state {s}: its words or generator values '
                                 f'are cut short')
            w = np.frombuffer(words, '<i4').astype(np.int64)
            vals = None if gen is None else np.frombuffer(gen, '<f8')
            if vals is not None and len(vals) != len(w):
                raise ValueError(f'stored POSMDP state {s}: {len(w)} words, '
                                 f'{len(vals)} generator values')
            if self.places.add_model(count, w, vals) != s:
                raise ValueError(f'stored POSMDP state {s} did not rebuild in order')
            self.h.append(int(h))
            self.frames.append(int(frames))
        n = self.num_states
        for q, s, count, mx, my, m2x, m2y in positions:
            if not (0 <= s < n and 0 <= q < self.v):
                raise ValueError(f'a stored word position ({q}, {s}) names no state or word')
            self.positions.restore(q, s, count, (mx, my), (m2x, m2y))
        for s, a, s2, count in transitions:
            if not (0 <= s < n and 0 <= s2 < n and 0 <= a < self.num_actions and count > 0):
                raise ValueError(f'an invalid stored transition ({s}, {a}, {s2}, n={count})')
            self._counts.setdefault((s, a), {})[s2] = int(count)
            self._totals[(s, a)] = self._totals.get((s, a), 0) + int(count)
        for s, a, total, visits in dwell:
            if not (0 <= s < n and 0 <= a < self.num_actions):
                raise ValueError(f'an invalid stored dwell time ({s}, {a})')
            self._dwell[(s, a)] = (float(total), int(visits))
        self.stored()
        self.reset()

    def _nearest(self, s, present, xy):
        """Per present word, the instance nearest to state s's mean position of it."""
        out = np.empty((len(present), 2))
        for k, (q, inst) in enumerate(zip(present.tolist(), xy)):
            out[k] = inst[0]
            if len(inst) > 1:
                a = self.positions.arrays(q)
                if a is not None:
                    r = np.flatnonzero(a[0] == s)
                    if len(r):
                        out[k] = inst[np.argmin(((inst - a[2][r[0]]) ** 2).sum(axis=1))]
        return out


@dataclass
class PosmdpState:
    """A state's prototype for the planner and the goal (as :class:`AppearanceState`)."""

    h: int
    v: int = 1
    x: float = math.nan
    y: float = math.nan


class PosmdpGraph(ExperienceGraph):
    """The Ch.4 graph's links between MAP states of a :class:`PosmdpEstimator`: what the
    SMDP plans on; ``state_for`` is one frame of the estimator.

    With ``evidence`` (a :class:`~smc_ros.models.goal_evidence.GoalEvidence`, the learner's
    ``goal_evidence: override``), a clear-beam frame whose goal evidence is at least
    ``threshold`` takes a planner state shared by every such frame instead of its MAP view
    state: one, or with ``levels`` > 1 one per level, [threshold, 1) split evenly (each
    made the first time it is needed). With ``bearing`` B > 0 each level is split again
    into B, by the image column the evidence lies in (:meth:`GoalEvidence.column`).
    ``view_ids[s]`` is the planner state of the estimator's state s, ``evident`` {key:
    shared planner state}, the key the level (0 the lowest), or level x B + column."""

    def __init__(self, actions, estimator: PosmdpEstimator, evidence=None,
                 threshold: float = 0.5, levels: int = 1, bearing: int = 0, localiser=None):
        super().__init__(actions, 0.05)
        if levels < 1:
            raise ValueError(f'goal evidence needs at least one level, got {levels}')
        if bearing < 0:
            raise ValueError(f'goal evidence bearing needs 0 or more columns, got {bearing}')
        self.bearing = int(bearing)
        self.column = -1                   # the last frame's column (-1: a view state)
        self.estimator = estimator
        self.evidence = evidence
        # evidence_localiser colour: the column from the colours the beam teaches
        self.localiser = localiser if evidence is not None and self.bearing else None
        self.thresholds = np.array([threshold + (1.0 - threshold) * k / levels
                                    for k in range(levels)])
        self.view_ids = []
        self.evident = {}
        self._evident_stored = set()

    def state_for(self, observation, h, action=None, t=None) -> tuple:
        if observation is None:
            words, u, v = np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
        else:
            words, u, v = observation.words, observation.u, observation.v
        est = self.estimator.update(words, u, v, h, action, t)
        while len(self.view_ids) < self.estimator.num_states:
            self.view_ids.append(
                self.add_state(PosmdpState(self.estimator.h[len(self.view_ids)])))
        s, created = self.view_ids[est.state], est.created
        if self.evidence is not None:
            if t is None:
                raise ValueError("goal evidence needs each frame's time")
            p = self.evidence.observe(t, words, v, h, action)
            colours = getattr(observation, 'colours', None)
            if self.localiser is not None:
                if colours is not None and not self.localiser.admit(
                        getattr(observation, 'colour_classes', RAW_COLOUR_CLASSES)):
                    colours = None        # in other classes than the counts: refused
                self.localiser.observe(t, colours, h)
            level = int(np.searchsorted(self.thresholds, p, side='right')) - 1
            self.column = -1
            if not h and level >= 0 and self.evidence.ready:
                key = level
                if self.bearing:
                    located = self.localiser is not None and self.localiser.ready and \
                        colours is not None
                    self.column = self.localiser.column(colours, self.bearing) if located \
                        else self.evidence.column(words, u, v, self.bearing)
                    key = level * self.bearing + self.column
                if key not in self.evident:
                    self.evident[key] = self.add_state(PosmdpState(0))
                    created = True
                s = self.evident[key]
        return s, created

    def end_run(self):
        """The robot was moved: the estimator forgets its belief, the evidence its pending
        frames."""
        self.estimator.reset()
        if self.evidence is not None:
            self.evidence.end_run()
        if self.localiser is not None:
            self.localiser.end_run()

    def add_state(self, proto) -> int:
        s = len(self.prototypes)
        self.prototypes.append(proto)
        self.version += 1
        return s

    def prototype_arrays(self):
        m = self.num_states
        h = np.fromiter((p.h for p in self.prototypes), int, m)
        return np.ones(m, int), np.full(m, math.nan), np.full(m, math.nan), h

    def store_rows(self) -> dict:
        rows = self.estimator.store_rows()
        if self.evidence is not None:
            rows['posmdp_evidence'] = self.evidence.store_rows()
            rows['posmdp_evident'] = [(k, s) for k, s in sorted(self.evident.items())
                                      if k not in self._evident_stored]
        if self.localiser is not None:
            rows.update(self.localiser.store_rows())
        return rows

    def stored(self):
        self.estimator.stored()
        if self.evidence is not None:
            self.evidence.stored()
            self._evident_stored = set(self.evident)
        if self.localiser is not None:
            self.localiser.stored()

    @classmethod
    def from_store(cls, actions, estimator, graph, store, evidence=None, threshold=0.5,
                   levels=1, bearing=0, localiser=None):
        """The graph and estimator a model file held: ``graph`` its states and links (an
        ExperienceGraph from ModelStore.open), the estimator's rows (and the goal
        evidence's, with ``evidence``) from ``store``."""
        estimator.restore(store.read_table('posmdp_places', 'state'),
                          store.read_table('posmdp_positions', 'word, state'),
                          store.read_table('posmdp_transitions', 'src, action, dst'),
                          store.read_table('posmdp_dwell', 'src, action'))
        evident = dict(store.read_table('posmdp_evident', 'level'))
        if evident and evidence is None:
            raise ValueError('the model file was learned with learner.goal_evidence '
                             f'override (its shared states are planner states '
                             f'{sorted(evident.values())}); open it with the same setting')
        keys = levels * max(1, bearing)
        if any(not 0 <= k < keys for k in evident) or \
                any(not 0 <= s < graph.num_states for s in evident.values()):
            raise ValueError(f'the goal-evidence states {evident} are not levels of '
                             f'{levels} (x {bearing} columns) and planner states of '
                             f'{graph.num_states}')
        if graph.num_states - len(evident) != estimator.num_states:
            raise ValueError(f'the model file holds {graph.num_states} planner states and '
                             f'{estimator.num_states} POSMDP states')
        if evidence is not None:
            evidence.restore(store.read_table('posmdp_evidence', 'k'))
        g = cls(actions, estimator, evidence, threshold, levels, bearing, localiser)
        if g.localiser is not None:
            g.localiser.restore(store.read_table('posmdp_colours', 'colour'),
                                store.read_table('posmdp_colour_classes', 'id'))
        shared = {s: k for k, s in evident.items()}
        for s, p in enumerate(graph.prototypes):
            if s in shared:
                if int(p.h) != 0:
                    raise ValueError(f'the goal-evidence state {s} has the beam broken')
                g.evident[shared[s]] = g.add_state(PosmdpState(0))
                continue
            e = len(g.view_ids)
            if int(p.h) != estimator.h[e]:
                raise ValueError(f'state {s} has beam {p.h} in the graph and '
                                 f'{estimator.h[e]} in the POSMDP')
            g.view_ids.append(g.add_state(PosmdpState(int(p.h))))
        g._evident_stored = set(g.evident)
        src, act, dst, n, y = graph.links()
        for row in zip(src.tolist(), act.tolist(), dst.tolist(), n.tolist(), y.tolist()):
            g.set_link(*row)
        return g


def posmdp_agent(primitives, config, goal, tree, training_bows=None, posmdp_config=None,
                 store=None, words=None, graph=None, evidence=None):
    """The Ch.4 learner (``config.policy``: smdp, random or qlearning) acting on the MAP
    state of the POSMDP; ``config.action_choice`` ``qmdp`` chooses
    argmax_a sum_s b(s) Q(s, a) instead (smdp only). With a ``store`` (and the ``graph``
    it opened) the model continues from its file, bound to the vocabulary (``words``) and
    the FAB-MAP detector model its generators were learned under. ``evidence`` (a
    GoalEvidence) adds the shared goal-evidence state (:class:`PosmdpGraph`), kept in the
    file with its examples and bound to its ``lower`` and ``horizon``."""
    from .agent import QLearningAgent, SMDPAgent
    pcfg = posmdp_config or PosmdpConfig()
    base = QLearningAgent if config.policy == 'qlearning' else SMDPAgent
    actions = tuple(p.name for p in primitives)
    estimator = PosmdpEstimator(tree, pcfg, training_bows, len(primitives))
    threshold = getattr(config, 'evidence_threshold', 0.5)
    levels = getattr(config, 'evidence_levels', 1)
    bearing = getattr(config, 'evidence_bearing', 0)
    localiser = None
    if evidence is not None and bearing and \
            getattr(config, 'evidence_localiser', 'reader') == 'colour':
        from .goal_evidence import ColourLocaliser
        localiser = ColourLocaliser(getattr(config, 'evidence_colour_horizon', 1.5))
    if store is not None:
        from .appearance_states import bind_vocabulary
        bind_vocabulary(store, words, 'posmdp')
        store.bind('posmdp_detector', f'pzge={pcfg.pzge!r} pzgne={pcfg.pzgne!r}',
                   'FAB-MAP detector model (posmdp pzge, pzgne)')
        if evidence is not None:
            store.bind('posmdp_goal_evidence',
                       f'lower={evidence.lower!r} horizon={evidence.horizon!r} '
                       f'threshold={float(threshold)!r} levels={int(levels)}'
                       + ('' if evidence.teacher == 'horizon' else
                          f' teacher={evidence.teacher}')
                       + (f' bearing={int(bearing)}' if bearing else '')
                       + ('' if localiser is None else
                          f' localiser=colour horizon={localiser.horizon!r}'),
                       'goal evidence (learner.evidence_lower, evidence_horizon, '
                       'evidence_threshold, evidence_levels, evidence_teacher, '
                       'evidence_bearing, evidence_localiser, evidence_colour_horizon)')
        try:
            graph = PosmdpGraph.from_store(actions, estimator,
                                           graph or ExperienceGraph(actions), store,
                                           evidence, threshold, levels, bearing, localiser)
        except ValueError as exc:
            raise ModelFileError(f'{store.path}: {exc}; the file is left as it was') from None
    else:
        graph = PosmdpGraph(actions, estimator, evidence, threshold, levels, bearing,
                            localiser)

    class PosmdpAgent(base):
        def _sense(self, observation, beam):       # step() has set the frame's time _t
            return observation, int(bool(beam)), self.a_k, self._t

        def reset_episode(self):
            super().reset_episode()
            graph.end_run()

        def _choose(self, s):
            if getattr(self.cfg, 'action_choice', 'map') != 'qmdp' or \
                    self.cfg.policy != 'smdp':
                return super()._choose(s)
            if self.rng.random() < self.cfg.epsilon:
                return self._random_action()
            plan = self.replan()
            if s in graph.evident.values():
                return self._greedy(plan.Q[s])
            b = graph.estimator.belief
            ids = np.asarray(graph.view_ids[:len(b)], int)
            return self._greedy(b[:len(ids)] @ plan.Q[ids])

    PosmdpAgent.__name__ = f'Posmdp{base.__name__}'
    return PosmdpAgent(primitives, config, goal, graph=graph, store=store)
