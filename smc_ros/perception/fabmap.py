"""FAB-MAP (Cummins & Newman) as OpenFABMAP implements it, docs/algorithms.md section 8,
with OpenFABMAP's notation: ``pzge`` = P(z=1|e=1), ``pzgne`` = P(z=1|e=0).

* :func:`train_chow_liu`: the Chow-Liu tree from binary training BoWs. Pairwise joint counts
  come from one matrix product B^T B, mutual information is vectorised, and the maximum
  spanning tree is Prim's algorithm on the dense MI matrix (O(V^2), no edge list to sort).
  Probabilities get OpenFABMAP's smoothing (0.98 f + 0.01, so all lie in [0.01, 0.99]).
  The root is the first word of the highest-MI edge.
* :func:`query_terms`: for a query Z, t_e[q] = p(z_q | e_q = e, z_p(q)) (the sensor-and-tree
  combination of docs/algorithms.md section 8), O(V) per query. Then for any place L with generator
  probabilities g_L, log p(Z|L) = sum_q log(t0[q] + g_L[q] (t1[q] - t0[q])).
* Place models: :func:`generator_from_observation` (OpenFABMAP's naive-Bayes inversion for
  one image) and :func:`update_generator` (the recursive per-word update for a state seen
  many times, docs/algorithms.md section 8, which OpenFABMAP lacks).
* Likelihoods of all places: dense (FabMap1, the reference) and sparse, exact: a place
  differs from a default generator row only at its listed words, so
  log p(Z|L) = base[k_L] + sum over its words of a per-word correction.
  :class:`SparsePlaces` holds places from one observation each (binary) or from many
  (continuous generator values, one default row per observation count);
  :class:`InvertedPlaces` indexes binary places by word and touches only the words a query
  changes (FabMap2-like, still exact).
* :func:`new_place_mean_field`, :func:`new_place_sampled`, :func:`posterior`.

Every C function has a numpy reference here (``*_numpy``); tests hold them equal.
"""

from dataclasses import dataclass
import math

import numpy as np

from . import _bow


@dataclass
class ChowLiuTree:
    parent: np.ndarray      # int64 [V]; the root is its own parent
    marginal: np.ndarray    # P(z_q = 1)
    cond1: np.ndarray       # P(z_q = 1 | z_p = 1)   (the root: its marginal)
    cond0: np.ndarray       # P(z_q = 1 | z_p = 0)

    @property
    def root(self) -> int:
        return int(np.flatnonzero(self.parent == np.arange(len(self.parent)))[0])

    def arrays(self) -> dict:
        return {'cl_parent': self.parent, 'cl_marginal': self.marginal,
                'cl_cond1': self.cond1, 'cl_cond0': self.cond0}

    @classmethod
    def from_arrays(cls, data) -> 'ChowLiuTree':
        return cls(np.asarray(data['cl_parent'], np.int64), np.asarray(data['cl_marginal']),
                   np.asarray(data['cl_cond1']), np.asarray(data['cl_cond0']))


def _bin(Z, name='Z'):
    Z = np.asarray(Z)
    if Z.ndim != 2:
        raise ValueError(f'{name} must be a 2-D array of word presences, got shape {Z.shape}')
    return Z.astype(bool)


def mutual_information(Z) -> np.ndarray:
    """V x V mutual information (nats) between word presences (diagonal 0), in C
    (:func:`mutual_information_numpy` is the reference)."""
    Z = _bin(Z)
    B = Z.astype(np.float32)
    n11 = B.T @ B
    _bow.mutual_information(n11, Z.sum(axis=0).astype(np.int32), len(Z), n11)
    return n11


def mutual_information_numpy(Z) -> np.ndarray:
    """V x V mutual information (nats) between word presences (diagonal 0).

    Counts are integers 0..N, so with T[k] = k log k tabulated once,
    N * I(a, b) = sum over the four cells of T[n_ij] - T[n_a] - T[N - n_a] - T[n_b]
    - T[N - n_b] + T[N]: no logarithm per pair, only table look-ups (I = H(a) + H(b) -
    H(a, b) in counts). The pair counts n_11 come from one matrix product B^T B.
    """
    Z = _bin(Z)
    n = len(Z)
    B = Z.astype(np.float32)
    n11 = np.rint(B.T @ B).astype(np.int32)        # exact: counts < 2^24
    c = Z.sum(axis=0).astype(np.int32)
    k = np.arange(n + 1, dtype=np.float64)
    T = np.zeros(n + 1, np.float64)     # float64: the sum cancels terms of size n ln n
    T[1:] = k[1:] * np.log(k[1:])
    marg = T[c] + T[n - c]                           # per word
    acc = T[n11]
    n10 = c[:, None] - n11
    acc += T[n10]
    n01 = c[None, :] - n11
    acc += T[n01]
    n10 += n01                                       # n00 = n - n11 - n10 - n01
    np.subtract(n - n11, n10, out=n10)
    acc += T[n10]
    del n10, n01
    acc -= marg[:, None]
    acc -= marg[None, :]
    acc += T[n]
    acc /= n
    np.maximum(acc, 0.0, out=acc)                    # rounding below zero
    np.fill_diagonal(acc, 0.0)
    return acc


def maximum_spanning_tree(W) -> np.ndarray:
    """Parent array of a maximum spanning tree of the dense weight matrix ``W`` (Prim),
    rooted at the first vertex of the heaviest edge."""
    W = np.asarray(W)
    v = len(W)
    if v == 1:
        return np.zeros(1, np.int64)
    flat = int(np.argmax(np.where(np.eye(v, dtype=bool), -np.inf, W)))
    root = flat // v
    parent = np.full(v, root, np.int64)
    in_tree = np.zeros(v, bool)
    in_tree[root] = True
    best = W[root].astype(np.float64).copy()
    best[root] = -np.inf
    for _ in range(v - 1):
        cand = np.where(in_tree, -np.inf, best)
        q = int(np.argmax(cand))
        in_tree[q] = True
        row = W[q]
        better = (~in_tree) & (row > best)
        parent[better] = q
        best[better] = row[better]
    return parent


def train_chow_liu(Z) -> ChowLiuTree:
    """The Chow-Liu tree of binary training BoWs ``Z`` (N images x V words)."""
    Z = _bin(Z)
    n, v = Z.shape
    if n < 2 or v < 2:
        raise ValueError(f'need at least 2 images and 2 words, got {n} x {v}')
    parent = maximum_spanning_tree(mutual_information(Z))
    f = Z.mean(axis=0)
    marginal = 0.98 * f + 0.01
    zp = Z[:, parent]
    n_p1 = zp.sum(axis=0)
    n_p0 = n - n_p1
    n_q1p1 = (Z & zp).sum(axis=0)
    n_q1p0 = (Z & ~zp).sum(axis=0)
    cond1 = np.where(n_p1 > 0, 0.98 * n_q1p1 / np.maximum(n_p1, 1) + 0.01, 0.01)
    cond0 = np.where(n_p0 > 0, 0.98 * n_q1p0 / np.maximum(n_p0, 1) + 0.01, 0.01)
    root = parent == np.arange(v)
    cond1[root] = marginal[root]
    cond0[root] = marginal[root]
    return ChowLiuTree(parent, marginal, cond1, cond0)


def query_terms(z, tree: ChowLiuTree, pzge=0.39, pzgne=0.0, naive_bayes=False):
    """(t0, t1): t_e[q] = p(z_q | e_q = e, z_p(q)) for the query ``z``
    (docs/algorithms.md section 8)."""
    z = np.asarray(z).astype(bool)
    if z.shape != tree.parent.shape:
        raise ValueError(f'query has {z.size} words, the tree {tree.parent.size}')
    s = z
    pz_s = np.where(s, tree.marginal, 1.0 - tree.marginal)         # P(z_q = s)
    pzp = np.where(z[tree.parent], tree.cond1, tree.cond0)           # P(z_q = 1 | z_p)
    pzp_s = np.where(s, pzp, 1.0 - pzp)                              # P(z_q = s | z_p)
    out = []
    for e_rate in (pzgne, pzge):                                     # e = 0, e = 1
        pse = np.where(s, e_rate, 1.0 - e_rate)                      # P(z_q = s | e)
        if naive_bayes:
            out.append(pse)
            continue
        beta = (1.0 - pz_s) * pse * pzp_s
        alpha = pz_s * (1.0 - pse) * (1.0 - pzp_s)
        out.append(beta / (alpha + beta))
    return out[0], out[1]


def generator_from_observation(zl, tree: ChowLiuTree, pzge=0.39, pzgne=0.0):
    """P(e_q = 1 | L) for a place seen once as ``zl`` (OpenFABMAP's naive-Bayes inversion
    with the training marginal as prior)."""
    return update_generator(tree.marginal, zl, pzge, pzgne)


def update_generator(g, z, pzge=0.39, pzgne=0.0):
    """The recursive per-word update P(e|L, Z^k) ~ P(z^k|e) P(e|L, Z^(k-1))
    (docs/algorithms.md section 8)."""
    z = np.asarray(z).astype(bool)
    a = np.where(z, pzge, 1.0 - pzge) * g
    b = np.where(z, pzgne, 1.0 - pzgne) * (1.0 - g)
    return a / (a + b)


def absent_generators(tree: ChowLiuTree, k_max, pzge=0.39, pzgne=0.0) -> np.ndarray:
    """Row k: the generator of a word never seen in k observations (k = 0..k_max)."""
    rows = [tree.marginal.astype(np.float64)]
    zero = np.zeros_like(tree.marginal, bool)
    for _ in range(k_max):
        rows.append(update_generator(rows[-1], zero, pzge, pzgne))
    return np.asarray(rows)


# --- likelihoods of all places ----------------------------------------------------------

def loglik_dense_numpy(t0, t1, G) -> np.ndarray:
    G = np.asarray(G, np.float64)
    return np.log(t0[None, :] + G * (t1 - t0)[None, :]).sum(axis=1)


def loglik_dense(t0, t1, G) -> np.ndarray:
    """log p(Z|L) for every row of the generator matrix ``G`` (M x V), in C."""
    t0, t1 = np.ascontiguousarray(t0, np.float64), np.ascontiguousarray(t1, np.float64)
    G = np.ascontiguousarray(G, np.float64)
    if G.ndim != 2 or G.shape[1] != t0.size or t1.size != t0.size:
        raise ValueError(f'generators must be M x {t0.size}, got {G.shape}')
    if not (np.all((G >= 0) & (G <= 1))):
        raise ValueError('generator probabilities must lie in [0, 1]')
    out = np.empty(len(G))
    _bow.fabmap_dense(t0, t1, G, out)
    return out


@dataclass
class SparsePlaces:
    """Places stored by the words where they differ from a default generator row.

    Binary form (``values`` empty): place L was seen once; its listed words were present
    (generator ``present``), all others absent (``defaults[0]``). Continuous form: place L
    was seen ``k_L`` times; words never seen have ``defaults[k_L]``, listed words have their
    own generator ``values[j]``.
    """

    indptr: np.ndarray        # int64 [M + 1]
    words: np.ndarray         # int32 [nnz]
    defaults: np.ndarray      # float64 [K, V]
    place_default: np.ndarray  # int32 [M]
    values: np.ndarray = None  # float64 [nnz] (continuous) or empty (binary)
    present: np.ndarray = None  # float64 [V] (binary: the generator of a present word)

    @property
    def num_places(self) -> int:
        return len(self.place_default)

    @property
    def continuous(self) -> bool:
        """The many-observation form (no single ``present`` generator), even when no place
        differs from its default row (``values`` then empty)."""
        return self.present is None

    @classmethod
    def from_observations(cls, Zl, tree: ChowLiuTree, pzge=0.39, pzgne=0.0):
        """One place per row of the binary matrix ``Zl`` (FabMap2's setting)."""
        Zl = _bin(Zl, 'Zl')
        rows, cols = np.nonzero(Zl)
        indptr = np.zeros(len(Zl) + 1, np.int64)
        indptr[1:] = np.cumsum(np.bincount(rows, minlength=len(Zl)))
        ones = np.ones(Zl.shape[1], bool)
        return cls(indptr, cols.astype(np.int32),
                   generator_from_observation(~ones, tree, pzge, pzgne)[None, :],
                   np.zeros(len(Zl), np.int32), np.empty(0),
                   generator_from_observation(ones, tree, pzge, pzgne))

    @classmethod
    def from_generators(cls, G, counts, tree: ChowLiuTree, pzge=0.39, pzgne=0.0, tol=1e-12):
        """States of many observations: ``G`` (M x V) their generators, ``counts`` how many
        observations each has; stored sparsely against the never-seen row for its count."""
        G = np.asarray(G, np.float64)
        counts = np.asarray(counts, np.int32)
        defaults = absent_generators(tree, int(counts.max()) if len(counts) else 0, pzge,
                                     pzgne)
        diff = np.abs(G - defaults[counts]) > tol
        rows, cols = np.nonzero(diff)
        indptr = np.zeros(len(G) + 1, np.int64)
        indptr[1:] = np.cumsum(np.bincount(rows, minlength=len(G)))
        return cls(indptr, cols.astype(np.int32), defaults, counts, G[rows, cols])

    def dense(self) -> np.ndarray:
        """The full M x V generator matrix (for the dense path and the tests)."""
        G = self.defaults[self.place_default].copy()
        rows = np.repeat(np.arange(self.num_places), np.diff(self.indptr))
        G[rows, self.words] = self.values if self.continuous else self.present[self.words]
        return G


def _sparse_inputs(t0, t1, places: SparsePlaces):
    t0, t1 = np.asarray(t0, np.float64), np.asarray(t1, np.float64)
    d = t1 - t0
    base = np.log(t0[None, :] + places.defaults * d[None, :]).sum(axis=1)
    continuous = places.continuous
    if continuous:
        delta = np.empty(0)
    else:
        delta = np.log(t0 + places.present * d) - np.log(t0 + places.defaults[0] * d)
    return t0, t1, base, delta, continuous


def loglik_sparse_numpy(t0, t1, places: SparsePlaces) -> np.ndarray:
    t0, t1, base, delta, continuous = _sparse_inputs(t0, t1, places)
    rows = np.repeat(np.arange(places.num_places), np.diff(places.indptr))
    q = places.words
    if continuous:
        k = places.place_default[rows]
        d = t1[q] - t0[q]
        corr = np.log(t0[q] + places.values * d) - np.log(t0[q] + places.defaults[k, q] * d)
    else:
        corr = delta[q]
    return base[places.place_default] + np.bincount(rows, weights=corr,
                                                    minlength=places.num_places)


def loglik_sparse(t0, t1, places: SparsePlaces) -> np.ndarray:
    """log p(Z|L) of every place from its sparse form, exactly, in C."""
    t0, t1, base, delta, continuous = _sparse_inputs(t0, t1, places)
    out = np.empty(places.num_places)
    if continuous and len(places.words) == 0:
        continuous = False            # no listed word: every place is its default row, base
        delta = np.zeros(len(t0))
    values = np.ascontiguousarray(places.values if continuous else np.empty(0), np.float64)
    defaults = np.ascontiguousarray(places.defaults if continuous else np.empty(0), np.float64)
    _bow.fabmap_sparse(np.ascontiguousarray(base), np.ascontiguousarray(delta, np.float64),
                       np.ascontiguousarray(places.place_default, np.int32),
                       np.ascontiguousarray(places.indptr, np.int64),
                       np.ascontiguousarray(places.words, np.int32), values,
                       np.ascontiguousarray(t0), np.ascontiguousarray(t1), defaults, out)
    return out


class InvertedPlaces:
    """Places seen once each, indexed by word (FabMap2-like, exact).

    For the "null" query (nothing seen) every term is fixed, so each place's sum
    S_L = sum over its words of delta0[q], and the null query's base, are computed once,
    when the index is built. A real query changes the terms only of the words it contains
    or whose Chow-Liu parent it contains (``affected``); the likelihood of every place is
    then base(Z) + S_L + sum over affected words q in L of (delta_Z[q] - delta0[q]), with
    base(Z) = base(0) + the affected words' change. A query costs what it touches: its
    affected words (their terms, computed for them alone) and their postings (in C, which
    checks only the lists it visits; the index is checked here, once, and then read-only).
    """

    def __init__(self, places: SparsePlaces, tree: ChowLiuTree, pzge=0.39, pzgne=0.0):
        if places.continuous:
            raise ValueError('the inverted index holds single-observation (binary) places')
        self.places, self.tree, self.pzge, self.pzgne = places, tree, pzge, pzgne
        v = len(tree.parent)
        self.g0 = np.ascontiguousarray(places.defaults[0], np.float64)
        self.g1 = np.ascontiguousarray(places.present, np.float64)
        t0, t1 = query_terms(np.zeros(v, bool), tree, pzge, pzgne)
        d0 = t1 - t0
        self.delta0 = np.log(t0 + self.g1 * d0) - np.log(t0 + self.g0 * d0)
        self.base_term0 = np.log(t0 + self.g0 * (t1 - t0))
        self.base0 = float(self.base_term0.sum())
        rows = np.repeat(np.arange(places.num_places), np.diff(places.indptr))
        self.S = np.bincount(rows, weights=self.delta0[places.words],
                             minlength=places.num_places)
        order = np.argsort(places.words, kind='stable')
        self.word_places = rows[order].astype(np.int32)
        self.word_ptr = np.zeros(v + 1, np.int64)
        self.word_ptr[1:] = np.cumsum(np.bincount(places.words, minlength=v))
        # children of each word (for the affected set of a word list), CSR
        kids = np.flatnonzero(tree.parent != np.arange(v))
        korder = np.argsort(tree.parent[kids], kind='stable')
        self.child = kids[korder].astype(np.int32)
        self.child_ptr = np.zeros(v + 1, np.int64)
        self.child_ptr[1:] = np.cumsum(np.bincount(tree.parent[kids], minlength=v))
        self._check()
        for a in (self.S, self.word_places, self.word_ptr, self.child, self.child_ptr,
                  self.delta0, self.base_term0, self.g0, self.g1):
            a.setflags(write=False)

    def _check(self):
        """The index's structure, once: lists in order, every posting a real place."""
        m, ptr = self.places.num_places, self.word_ptr
        if ptr[0] != 0 or ptr[-1] != len(self.word_places) or (np.diff(ptr) < 0).any():
            raise ValueError('inverted index lists are not in order')
        if len(self.word_places) and (self.word_places.min() < 0 or
                                      self.word_places.max() >= m):
            raise ValueError('inverted index names a place that does not exist')

    def affected(self, z) -> np.ndarray:
        """The words whose terms a query ``z`` (bool [V]) changes: present, or with a
        present parent."""
        z = np.asarray(z, bool)
        return np.flatnonzero(z | z[self.tree.parent]).astype(np.int32)

    def affected_words(self, present) -> np.ndarray:
        """The same from the present word ids alone (no V-sized work)."""
        present = np.unique(np.asarray(present, np.int64))
        if len(present) and (present[0] < 0 or present[-1] >= len(self.tree.parent)):
            raise ValueError('a present word is outside the vocabulary')
        starts = self.child_ptr[present]
        counts = self.child_ptr[present + 1] - starts
        # the children lists of the present words, gathered without a Python loop
        offsets = np.repeat(starts - np.cumsum(counts) + counts, counts) + \
            np.arange(int(counts.sum()))
        return np.union1d(present, self.child[offsets]).astype(np.int32)

    def _terms(self, aff, present_mask):
        """(t0, t1) at the affected words only, for a query whose present words among
        ``aff`` and their parents are given by ``present_mask(word ids)``."""
        tree = self.tree
        s = present_mask(aff)
        zp = present_mask(tree.parent[aff])
        marg = tree.marginal[aff]
        pz_s = np.where(s, marg, 1.0 - marg)
        pzp = np.where(zp, tree.cond1[aff], tree.cond0[aff])
        pzp_s = np.where(s, pzp, 1.0 - pzp)
        out = []
        for rate in (self.pzgne, self.pzge):
            pse = np.where(s, rate, 1.0 - rate)
            beta = (1.0 - pz_s) * pse * pzp_s
            alpha = pz_s * (1.0 - pse) * (1.0 - pzp_s)
            out.append(beta / (alpha + beta))
        return out[0], out[1]

    def _loglik(self, aff, t0a, t1a) -> np.ndarray:
        d = t1a - t0a
        base = self.base0 + float((np.log(t0a + self.g0[aff] * d)
                                   - self.base_term0[aff]).sum())
        corr = (np.log(t0a + self.g1[aff] * d) - np.log(t0a + self.g0[aff] * d)) \
            - self.delta0[aff]
        out = base + self.S
        _bow.fabmap_inverted(out, aff, np.ascontiguousarray(corr), self.word_ptr,
                             self.word_places)
        return out

    def loglik(self, z, t0=None, t1=None) -> np.ndarray:
        """log p(Z | L) of every place for the query ``z`` (bool [V])."""
        z = np.asarray(z, bool)
        aff = self.affected(z)
        if t0 is None:
            t0a, t1a = self._terms(aff, lambda q: z[q])
        else:
            t0a, t1a = np.asarray(t0)[aff], np.asarray(t1)[aff]
        return self._loglik(aff, t0a, t1a)

    def loglik_words(self, present) -> np.ndarray:
        """The same from the ids of the present words: costs what the query touches."""
        aff = self.affected_words(present)
        ids = np.unique(np.asarray(present, np.int64))

        def mask(q):
            pos = np.searchsorted(ids, q)
            return (pos < len(ids)) & (ids[np.minimum(pos, len(ids) - 1)] == q) \
                if len(ids) else np.zeros(len(q), bool)
        t0a, t1a = self._terms(aff, mask)
        return self._loglik(aff, t0a, t1a)


# --- the new-place term and the posterior -----------------------------------------------

def new_place_mean_field(t0, t1, tree: ChowLiuTree) -> float:
    """log p(Z | L_avg): an average place whose generators are the training marginals."""
    return float(loglik_dense_numpy(t0, t1, tree.marginal[None, :])[0])


def new_place_sampled(t0, t1, training_places: SparsePlaces, n_samples=None, seed=0):
    """log of the mean of p(Z | L_u) over training places (all, or ``n_samples`` drawn with
    replacement from a fixed seed), by log-sum-exp."""
    ll = loglik_sparse(t0, t1, training_places)
    if n_samples:
        ll = ll[np.random.default_rng(seed).integers(0, len(ll), n_samples)]
    m = ll.max()
    return float(m + math.log(np.exp(ll - m).mean()))


def posterior(loglik_places, loglik_new, p_new=None, smoothing=0.99):
    """Normalised posterior over [new place, place 1..N], smoothed as OpenFABMAP does:
    p <- sigma p + (1 - sigma) / (N + 1). A uniform prior unless ``p_new`` is given."""
    ll = np.concatenate([[loglik_new], np.asarray(loglik_places, np.float64)])
    if p_new is not None:
        if not 0.0 < p_new < 1.0:
            raise ValueError(f'p_new must be in (0, 1), got {p_new}')
        n = len(ll) - 1
        prior = np.concatenate([[p_new], np.full(n, (1.0 - p_new) / max(n, 1))])
        ll = ll + np.log(prior)
    p = np.exp(ll - ll.max())
    p /= p.sum()
    return smoothing * p + (1.0 - smoothing) / len(p)
