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


def mutual_information(Z, rows=None) -> np.ndarray:
    """Mutual information (nats) between word presences (diagonal 0), in C
    (:func:`mutual_information_numpy` is the reference): V x V, or, for ``rows = (i0, i1)``,
    the block of words i0..i1-1 against every word (float32)."""
    Z = _bin(Z)
    i0, i1 = rows if rows is not None else (0, Z.shape[1])
    B = Z.astype(np.float32)
    n11 = B[:, i0:i1].T @ B
    _bow.mutual_information(n11, Z.sum(axis=0).astype(np.int32), len(Z), n11, i0)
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
    """Parent array of a maximum spanning tree of the dense weight matrix ``W`` (Prim, in C,
    O(V^2) with no V x V temporary), rooted at the first vertex of the heaviest edge;
    :func:`maximum_spanning_tree_numpy` is the reference."""
    W = np.asarray(W)
    if W.ndim != 2 or W.shape[0] != W.shape[1] or W.shape[0] < 1:
        raise ValueError(f'weights must be a square matrix, got shape {W.shape}')
    if W.dtype != np.float32:
        W = W.astype(np.float64)
    parent = np.empty(len(W), np.int64)
    _bow.max_spanning_tree(np.ascontiguousarray(W), parent)
    return parent


def maximum_spanning_tree_numpy(W) -> np.ndarray:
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


def pruned_spanning_tree(Z, lower_bound, block=1024) -> np.ndarray:
    """A maximum spanning tree from only the word pairs whose mutual information is at least
    ``lower_bound`` nats, with memory of one block of rows (``block`` x V) plus the kept edges.

    Kruskal over the kept edges (heaviest first, ties by (i, j)), then oriented from the
    first word of the heaviest edge, the root the dense form picks (Kruskal's union-find in
    C). [Choice] A component the kept edges leave apart from the root's (nothing above the
    bound links it) hangs from the root by its lowest word; OpenFABMAP refuses such a tree,
    but a robot with an unlucky vocabulary is better served by a tree whose weak links join
    (near-)independent words.
    With every edge kept the tree is the dense tree whenever the heaviest edges are unique.
    """
    Z = _bin(Z)
    v = Z.shape[1]
    ei, ej, ew = [], [], []
    for i0 in range(0, v, block):
        mi = mutual_information(Z, (i0, min(v, i0 + block)))
        r, c = np.nonzero(mi >= lower_bound)
        r += i0
        keep = c > r                                 # each pair once
        ei.append(r[keep])
        ej.append(c[keep])
        ew.append(mi[r[keep] - i0, c[keep]])
        del mi
    ei, ej, ew = (np.concatenate(x) for x in (ei, ej, ew))
    order = np.lexsort((ej, ei, -ew.astype(np.float64)))
    ei, ej = ei[order].astype(np.int32), ej[order].astype(np.int32)
    keep = np.zeros(len(ei), np.uint8)
    _bow.kruskal_forest(ei, ej, keep, v)            # union-find in C
    ei, ej = ei[keep.view(bool)], ej[keep.view(bool)]
    root = int(ei[0]) if len(ei) else 0
    # orient the forest from the root, then each other component from its lowest word
    ends = np.concatenate([ei, ej])
    other = np.concatenate([ej, ei])
    order = np.argsort(ends, kind='stable')
    nbr, ptr = other[order], np.zeros(v + 1, np.int64)
    ptr[1:] = np.cumsum(np.bincount(ends, minlength=v))
    parent = np.full(v, root, np.int64)
    seen = np.zeros(v, bool)
    for start in [root] + list(range(v)):
        if seen[start]:
            continue
        seen[start] = True
        stack = [start]
        while stack:
            x = stack.pop()
            for y in nbr[ptr[x]:ptr[x + 1]].tolist():
                if not seen[y]:
                    seen[y] = True
                    parent[y] = x
                    stack.append(y)
    return parent


def train_chow_liu(Z, lower_bound=None, block=1024) -> ChowLiuTree:
    """The Chow-Liu tree of binary training BoWs ``Z`` (N images x V words).

    By default the dense V x V mutual information (float32: 400 MB at V = 10,000) and Prim
    in C. With ``lower_bound`` (nats), OpenFABMAP's LowerInfoBound: pairs below it are
    dropped while the information is computed block by block, so memory is one block plus
    the kept edges (:func:`pruned_spanning_tree`).
    """
    Z = _bin(Z)
    n, v = Z.shape
    if n < 2 or v < 2:
        raise ValueError(f'need at least 2 images and 2 words, got {n} x {v}')
    if lower_bound is None:
        parent = maximum_spanning_tree(mutual_information(Z))
    else:
        if not lower_bound >= 0:
            raise ValueError(f'lower_bound must be >= 0 nats, got {lower_bound}')
        parent = pruned_spanning_tree(Z, lower_bound, block)
    return _tables(Z, parent)


def _tables(Z, parent) -> ChowLiuTree:
    n, v = Z.shape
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


def _sorted_unique(x):
    x = np.sort(x)
    return x[np.concatenate(([True], x[1:] != x[:-1]))] if len(x) else x


class _Grow:
    """A 1-D array that grows by doubling (``view`` is the used part)."""

    def __init__(self, dtype, data=None):
        data = np.zeros(0, dtype) if data is None else np.asarray(data, dtype)
        self.buf, self.n = data.copy() if len(data) else np.zeros(16, dtype), len(data)

    @property
    def view(self):
        return self.buf[:self.n]

    def push(self, values, k=None):
        """Append ``values`` (an array, or a scalar repeated ``k`` times)."""
        k = len(values) if k is None else k
        sl = self.extend(k)
        self.buf[sl] = values

    def extend(self, k):
        """Make room for ``k`` more and return the new part's slice."""
        if self.n + k > len(self.buf):
            grown = np.zeros(max(2 * len(self.buf), self.n + k), self.buf.dtype)
            grown[:self.n] = self.buf[:self.n]
            self.buf = grown
        sl = slice(self.n, self.n + k)
        self.n += k
        return sl


class _Postings:
    """Per-word posting lists as chains of blocks in one pool, so a posting never moves
    once written: a list grows by a new block (at least as long as the list so far, so a
    list of n postings has O(log n) blocks), a posting is removed by writing place -1.
    ``fields`` name the float64 columns kept beside the place (none for binary places)."""

    MIN_BLOCK = 8

    def __init__(self, v, fields=()):
        self.v, self.fields = v, fields
        self.head = np.full(v, -1, np.int64)
        self.tail = np.full(v, -1, np.int64)
        self.length = np.zeros(v, np.int64)
        self.blk_start, self.blk_fill = _Grow(np.int64), _Grow(np.int64)
        self.blk_cap, self.blk_next = _Grow(np.int64), _Grow(np.int64)
        self.place = _Grow(np.int32)
        self.cols = {f: _Grow(np.float64) for f in fields}
        self.dead = self.live = 0

    def bulk(self, words, places, cols=None):
        """Fill an empty pool: one block per word, postings in the given order."""
        order = np.argsort(words, kind='stable')
        counts = np.bincount(words, minlength=self.v).astype(np.int64)
        used = np.flatnonzero(counts)
        nb = len(used)
        starts = np.cumsum(counts[used]) - counts[used]
        for g, val in ((self.blk_start, starts), (self.blk_fill, counts[used]),
                       (self.blk_cap, counts[used]), (self.blk_next, np.full(nb, -1))):
            g.push(val, nb)
        self.head[used] = self.tail[used] = np.arange(nb)
        self.length[:] = counts
        self.place.push(places[order], len(words))
        self.live += len(words)
        for f in self.fields:
            self.cols[f].push(cols[f][order])
        return np.argsort(order)                     # posting position of each input entry

    def append(self, words, place, cols=None):
        """One place's postings at its (distinct) ``words``; returns their positions."""
        words = np.asarray(words, np.int64)
        tails = self.tail[words]
        nb0 = self.blk_start.n
        fill = np.where(tails >= 0, self.blk_fill.buf[np.maximum(tails, 0)], 0)
        cap = np.where(tails >= 0, self.blk_cap.buf[np.maximum(tails, 0)], 0)
        full = np.flatnonzero(fill >= cap)
        if len(full):
            qs = words[full]
            caps = np.maximum(self.MIN_BLOCK, self.length[qs])
            pos0 = self.place.n
            self.place.extend(int(caps.sum()))
            for f in self.fields:
                self.cols[f].extend(int(caps.sum()))
            ids = np.arange(nb0, nb0 + len(full))
            for g, val in ((self.blk_start, pos0 + np.cumsum(caps) - caps),
                           (self.blk_fill, 0), (self.blk_cap, caps), (self.blk_next, -1)):
                g.push(val, len(full))
            old = tails[full]
            linked = old >= 0
            self.blk_next.buf[old[linked]] = ids[linked]
            self.head[qs[~linked]] = ids[~linked]
            self.tail[qs] = ids
            tails = self.tail[words]
        pos = self.blk_start.buf[tails] + self.blk_fill.buf[tails]
        self.blk_fill.buf[tails] += 1
        self.length[words] += 1
        self.place.buf[pos] = place
        self.live += len(pos)
        for f in self.fields:
            self.cols[f].buf[pos] = cols[f]
        return pos

    def remove(self, pos):
        self.place.buf[pos] = -1
        self.dead += len(pos)
        self.live -= len(pos)

    def find(self, word, place) -> int:
        """The position of ``place``'s posting in ``word``'s list (a scan of the list: used
        once per word when a place seen once becomes a many-observation state)."""
        b = int(self.head[word])
        while b >= 0:
            s, f = int(self.blk_start.buf[b]), int(self.blk_fill.buf[b])
            hit = np.flatnonzero(self.place.buf[s:s + f] == place)
            if len(hit):
                return s + int(hit[0])
            b = int(self.blk_next.buf[b])
        raise KeyError((word, place))

    def accumulate(self, out, aff, a0, a1=None):
        empty = np.empty(0)
        cont = bool(self.fields)
        _bow.fabmap_postings(out, aff, np.ascontiguousarray(a0),
                             np.ascontiguousarray(a1) if cont else empty, self.head,
                             self.blk_start.view, self.blk_fill.view, self.blk_next.view,
                             self.place.view,
                             *(self.cols[f].view if cont else empty for f in ('value', 'dflt',
                                                                                'c0')))

    def nbytes(self) -> int:
        return sum(int(a.nbytes) for a in (self.head, self.tail, self.length)) + sum(
            g.buf.nbytes for g in (self.blk_start, self.blk_fill, self.blk_cap,
                                   self.blk_next, self.place, *self.cols.values()))


class InvertedPlaces:
    """Places indexed by word (FabMap2-like, exact), built in bulk or one place at a time,
    for places seen once (binary) and for states seen many times (continuous generators).

    A place L seen k_L times has generator D[k_L, q] (the never-seen row for its count,
    :func:`absent_generators`) at every word except its listed words, whose generator is
    its own (binary places: the single-observation "present" value). For the "null" query
    (nothing seen) every term is fixed, so per count k the null base B0[k] = sum_q
    log(t0 + D[k, q] d), and per place S_L = the sum over its listed words of their null
    corrections, are kept up to date as places come and change. A real query changes the
    terms only of the words it contains or whose Chow-Liu parent it contains (the affected
    words A); then

        log p(Z | L) = B0[k_L] + (the change of the base row k_L over A) + S_L
                       + sum over q in A listed in L of (correction_Z(q) - correction_0(q)).

    Binary places' corrections are one constant per word; continuous places' postings carry
    their value, their default and their null correction, and the C loop takes two
    logarithms per visited posting. A query costs what it touches: A (its terms computed for
    A alone), one base change per count in use, and A's postings (in C, which checks only
    the blocks it visits).

    Growth: a posting never moves (block chains, :class:`_Postings`), so :meth:`add` writes
    only the new place's postings and :meth:`observe` (a state's generator gains an
    observation) removes its old postings and writes new ones: O(words of the place).
    Removed postings are reclaimed by rebuilding the continuous pool when they outnumber
    the live ones.
    """

    def __init__(self, places: SparsePlaces = None, tree: ChowLiuTree = None, pzge=0.39,
                 pzgne=0.0):
        if tree is None:
            raise ValueError('InvertedPlaces needs the Chow-Liu tree')
        self.tree, self.pzge, self.pzgne = tree, pzge, pzgne
        v = self.v = len(tree.parent)
        t0, t1 = query_terms(np.zeros(v, bool), tree, pzge, pzgne)
        self.t0_null, self.d_null = t0, t1 - t0
        self.g1 = generator_from_observation(np.ones(v, bool), tree, pzge, pzgne)
        self._rows = [tree.marginal.astype(np.float64)]      # D[k], k = 0..
        self._base_terms = [np.log(t0 + self._rows[0] * self.d_null)]
        self._base_sums = [float(self._base_terms[0].sum())]
        self._tallies = {}            # count k -> how many places have it
        self._ensure_count(1)
        self.g0 = self._rows[1]
        self.delta0 = np.log(t0 + self.g1 * self.d_null) - self._base_terms[1]
        self.count, self.S = _Grow(np.int64), _Grow(np.float64)
        self.binary = _Grow(np.bool_)
        self._bin = _Postings(v)
        self._cont = _Postings(v, ('value', 'dflt', 'c0'))
        self._bin_words = {}          # binary place -> its words (places added one by one)
        self._bulk = None             # (indptr, words) of the binary places built in bulk
        self._state = {}              # continuous place -> (words, values, positions)
        self.compactions = 0          # times the continuous pool was rebuilt
        # children of each word (for the affected set of a word list), CSR
        kids = np.flatnonzero(tree.parent != np.arange(v))
        korder = np.argsort(tree.parent[kids], kind='stable')
        self.child = kids[korder].astype(np.int32)
        self.child_ptr = np.zeros(v + 1, np.int64)
        self.child_ptr[1:] = np.cumsum(np.bincount(tree.parent[kids], minlength=v))
        self._mark = np.zeros(v, bool)
        if places is not None:
            self._bulk_add(places)

    # --- building ------------------------------------------------------------------------

    @property
    def num_places(self) -> int:
        return self.count.n

    def _ensure_count(self, k):
        while len(self._rows) <= k:
            self._rows.append(update_generator(self._rows[-1], np.zeros(self.v, bool),
                                               self.pzge, self.pzgne))
            self._base_terms.append(np.log(self.t0_null + self._rows[-1] * self.d_null))
            self._base_sums.append(float(self._base_terms[-1].sum()))

    def _tally(self, k, change):
        n = self._tallies.get(k, 0) + change
        if n:
            self._tallies[k] = n
        else:
            self._tallies.pop(k, None)

    def _null_corr(self, words, values, k):
        t0, d = self.t0_null[words], self.d_null[words]
        return np.log(t0 + values * d) - np.log(t0 + self._rows[k][words] * d)

    def _words(self, present):
        w = np.asarray(present, np.int64).ravel()
        if len(w) > 1 and not (w[1:] > w[:-1]).all():
            w = _sorted_unique(w)
        if len(w) and (w[0] < 0 or w[-1] >= self.v):
            raise ValueError('a present word is outside the vocabulary')
        return w

    def _bulk_add(self, places: SparsePlaces):
        if places.defaults.shape[1] != self.v:
            raise ValueError(f'places have {places.defaults.shape[1]} words, the tree {self.v}')
        m = places.num_places
        rows = np.repeat(np.arange(m), np.diff(places.indptr))
        words = np.asarray(places.words, np.int64)
        if len(words) and (words.min() < 0 or words.max() >= self.v):
            raise ValueError('a place lists a word outside the vocabulary')
        if not places.continuous:
            self._bin.bulk(words, rows.astype(np.int32))
            self.count.push(1, m)
            self.S.push(np.bincount(rows, weights=self.delta0[words], minlength=m), m)
            self.binary.push(True, m)
            self._bulk = (np.asarray(places.indptr), words)
            self._tally(1, m)
            return
        k = np.asarray(places.place_default, np.int64)
        self._ensure_count(int(k.max()) if m else 0)
        rows_d = np.asarray(self._rows)
        vals = np.asarray(places.values, np.float64)
        dflt = rows_d[k[rows], words]
        c0 = np.log(self.t0_null[words] + vals * self.d_null[words]) - \
            np.log(self.t0_null[words] + dflt * self.d_null[words])
        pos = self._cont.bulk(words, rows.astype(np.int32),
                              {'value': vals, 'dflt': dflt, 'c0': c0})
        self.count.push(k, m)
        self.S.push(np.bincount(rows, weights=c0, minlength=m), m)
        self.binary.push(False, m)
        for kk, n in zip(*np.unique(k, return_counts=True)):
            self._tally(int(kk), int(n))
        for i in range(m):
            sl = slice(places.indptr[i], places.indptr[i + 1])
            self._state[i] = (words[sl], vals[sl], pos[sl])

    def add(self, present) -> int:
        """A new place seen once, from its present word ids; returns its index."""
        w = self._words(present)
        L = self.num_places
        self._bin.append(w, L)
        self._bin_words[L] = w
        self.count.push(1, 1)
        self.S.push(self.delta0[w].sum(), 1)
        self.binary.push(True, 1)
        self._tally(1, +1)
        return L

    def add_generator(self, g, count) -> int:
        """A new state of ``count`` observations with generator ``g`` (float [V]); words
        equal to the never-seen row for its count are not listed."""
        g = np.asarray(g, np.float64)
        if g.shape != (self.v,) or not np.all((g >= 0) & (g <= 1)):
            raise ValueError(f'a generator is {self.v} probabilities in [0, 1]')
        if int(count) < 1:
            raise ValueError(f'a state has at least one observation, got {count}')
        self._ensure_count(int(count))
        w = np.flatnonzero(np.abs(g - self._rows[int(count)]) > 1e-12)
        return self._add_listed(w, g[w], int(count))

    def _add_listed(self, words, values, count) -> int:
        L = self.num_places
        for grow, val in ((self.count, count), (self.S, 0.0), (self.binary, False)):
            grow.push(val, 1)
        self._tally(count, +1)
        self._relist(L, words, values, count)
        return L

    def place_model(self, place) -> tuple:
        """(count, listed words, their generator values) of a place added one at a time:
        what :meth:`add_model` rebuilds it from (a model file). A place seen once lists its
        present words and has no values (None)."""
        L = int(place)
        if not 0 <= L < self.num_places:
            raise IndexError(f'no place {place} (there are {self.num_places})')
        k = int(self.count.buf[L])
        if self.binary.buf[L]:
            if L not in self._bin_words:
                raise ValueError('a place built in bulk has no model of its own to save')
            return k, self._bin_words[L].copy(), None
        w, vals, _ = self._state[L]
        return k, w.copy(), vals.copy()

    def add_model(self, count, words, values=None) -> int:
        """A new place as :meth:`place_model` gave it: seen once (``values`` None, ``words``
        the present ones, as :meth:`add`) or ``count`` times with these generator values at
        the listed words and the never-seen row for its count elsewhere."""
        if values is None:
            if int(count) != 1:
                raise ValueError(f'a place seen {count} times needs its generator values')
            return self.add(words)
        w = np.asarray(words, np.int64)
        vals = np.asarray(values, np.float64)
        if int(count) < 2 or w.shape != vals.shape or w.ndim != 1:
            raise ValueError('a place seen more than once needs as many values as words')
        if len(w) and (w.min() < 0 or w.max() >= self.v or len(np.unique(w)) != len(w)):
            raise ValueError('listed words must be distinct and in the vocabulary')
        if not np.all((vals >= 0) & (vals <= 1)):
            raise ValueError('generator values are probabilities in [0, 1]')
        self._ensure_count(int(count))
        return self._add_listed(w, vals, int(count))

    def observe(self, place, present):
        """Place ``place``'s generator gains an observation (its present word ids): the
        recursive per-word update of :func:`update_generator`, in O(words of the place)."""
        L = int(place)
        if not 0 <= L < self.num_places:
            raise IndexError(f'no place {place} (there are {self.num_places})')
        p = self._words(present)
        k = int(self.count.buf[L])
        if self.binary.buf[L]:                   # becomes a many-observation state
            w = self._bin_words.pop(L) if L in self._bin_words else \
                self._bulk[1][self._bulk[0][L]:self._bulk[0][L + 1]]
            self._bin.remove(np.array([self._bin.find(q, L) for q in w], np.int64))
            self.binary.buf[L] = False
            vals, pos = self.g1[w], None
        else:
            w, vals, pos = self._state[L]
            self._cont.remove(pos)
        mark = self._mark                 # scratch: the listed words, then the present ones
        mark[w] = True
        new = p[~mark[p]]
        mark[w] = False
        mark[p] = True
        seen = np.concatenate([mark[w], np.ones(len(new), bool)])
        mark[p] = False
        allw = np.concatenate([w, new])
        g = np.concatenate([vals, self._rows[k][new]])
        a = np.where(seen, self.pzge, 1.0 - self.pzge) * g
        b = np.where(seen, self.pzgne, 1.0 - self.pzgne) * (1.0 - g)
        self._ensure_count(k + 1)
        self.count.buf[L] = k + 1
        self._tally(k, -1)
        self._tally(k + 1, +1)
        self._relist(L, allw, a / (a + b), k + 1)
        if self._cont.dead > max(4096, self._cont.live):
            self._compact()

    def _relist(self, L, words, values, k):
        words = np.asarray(words, np.int64)
        dflt = self._rows[k][words]
        c0 = self._null_corr(words, values, k)
        pos = self._cont.append(words, L, {'value': values, 'dflt': dflt, 'c0': c0})
        self.S.buf[L] = c0.sum()
        self._state[L] = (words, values, pos)

    def _compact(self):
        pool = _Postings(self.v, self._cont.fields)
        items = sorted(self._state.items())
        if items:
            words = np.concatenate([w for _, (w, _, _) in items])
            places = np.concatenate([np.full(len(w), L, np.int32) for L, (w, _, _) in items])
            cols = {f: np.concatenate([self._cont.cols[f].buf[pos] for _, (_, _, pos) in items])
                    for f in pool.fields}
            pos = pool.bulk(words, places, cols)
            at = 0
            for L, (w, vals, _) in items:
                self._state[L] = (w, vals, pos[at:at + len(w)])
                at += len(w)
        self._cont = pool
        self.compactions += 1

    def dense(self) -> np.ndarray:
        """The full M x V generator matrix (for the tests)."""
        self._ensure_count(int(self.count.view.max()) if self.num_places else 0)
        G = np.asarray(self._rows)[self.count.view]
        for L in range(self.num_places):
            if self.binary.buf[L]:
                w = self._bin_words.get(L)
                if w is None:
                    w = self._bulk[1][self._bulk[0][L]:self._bulk[0][L + 1]]
                G[L, w] = self.g1[w]
            else:
                w, vals, _ = self._state[L]
                G[L, w] = vals
        return G

    def nbytes(self) -> int:
        """Bytes the index holds for its places (postings, blocks, per-place sums)."""
        n = self._bin.nbytes() + self._cont.nbytes() + sum(
            g.buf.nbytes for g in (self.count, self.S, self.binary))
        return n + sum(w.nbytes for w in self._bin_words.values()) + sum(
            w.nbytes + x.nbytes + p.nbytes for w, x, p in self._state.values())

    # --- queries -------------------------------------------------------------------------

    def affected(self, z) -> np.ndarray:
        """The words whose terms a query ``z`` (bool [V]) changes: present, or with a
        present parent."""
        z = np.asarray(z, bool)
        return np.flatnonzero(z | z[self.tree.parent]).astype(np.int32)

    def affected_words(self, present) -> np.ndarray:
        """The same from the present word ids alone (no V-sized work)."""
        present = self._words(present)
        starts = self.child_ptr[present]
        counts = self.child_ptr[present + 1] - starts
        # the children lists of the present words, gathered without a Python loop
        offsets = np.repeat(starts - np.cumsum(counts) + counts, counts) + \
            np.arange(int(counts.sum()))
        return _sorted_unique(np.concatenate([present, self.child[offsets]])).astype(np.int32)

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
        def base(k):
            return self._base_sums[k] + float((np.log(t0a + self._rows[k][aff] * d)
                                               - self._base_terms[k][aff]).sum())
        ks = list(self._tallies)
        if len(ks) == 1:
            out = base(ks[0]) + self.S.view
        else:
            per = np.zeros(max(ks, default=0) + 1)
            for k in ks:
                per[k] = base(k)
            out = per[self.count.view] + self.S.view
        if self._bin.place.n:
            corr = np.log(t0a + self.g1[aff] * d) - np.log(t0a + self.g0[aff] * d) \
                - self.delta0[aff]
            self._bin.accumulate(out, aff, corr)
        if self._cont.place.n:
            self._cont.accumulate(out, aff, t0a, d)
        return out

    def loglik(self, z, t0=None, t1=None) -> np.ndarray:
        """log p(Z | L) of every place for the query ``z`` (bool [V])."""
        z = np.asarray(z, bool)
        if z.shape != (self.v,):
            raise ValueError(f'query has {z.size} words, the tree {self.v}')
        aff = self.affected(z)
        if t0 is None:
            t0a, t1a = self._terms(aff, lambda q: z[q])
        else:
            t0a, t1a = np.asarray(t0)[aff], np.asarray(t1)[aff]
        return self._loglik(aff, t0a, t1a)

    def loglik_words(self, present) -> np.ndarray:
        """The same from the ids of the present words: costs what the query touches."""
        ids = self._words(present)
        aff = self.affected_words(ids)
        mark = self._mark                 # a scratch mask: set for this query, then cleared
        mark[ids] = True
        try:
            t0a, t1a = self._terms(aff, mark.__getitem__)
        finally:
            mark[ids] = False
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
