"""Category co-occurrence on tracked features: the data behind Ch.6's category similarity I
in its co-occurrence form (docs/algorithms.md section 10), the option beside the
word-centroid form.

One physical feature seen in two consecutive frames may be quantised to two different
vocabulary words (a slightly different view, scale or blur flips the nearest word). The
similarity this module counts is how often that happens between two words: two words are
similar when they are, in practice, the same feature. Nothing here knows what is in the
scene; the counts come from pairs of consecutive frames of the robot's own motions
(:func:`track`), and the world that renders them lives outside the core
(``smc_ros.studies.vocabulary.cooccurrence_from_arena``).

**Tracking** (:func:`track`, [choice] ours, the reconstruction names only "tracked features
across consecutive frames"): between frames a and b, the robot's motion shifts most
features alike, so first that shift is found as the displacement most pairs of a feature
of a and one of b share (a vote over cells, shifts up to ``search``); then, with it taken out, a
feature of a and one of b are the same feature when each is the other's nearest within
``radius`` and their sizes differ by at most a factor ``size_ratio``.

**Similarity** (:meth:`Cooccurrence.similarity`): with C_ab the tracked pairs whose two
words are a and b (a != b) and n_a the tracked pairs with a at either end (a pair of a with
itself counted once), I(a, b) = C_ab / sqrt(n_a n_b), in [0, 1]: 1 when a and b only ever
track into each other, 0 when they never do. I(a, a) = 1. Pairs seen fewer than
``min_count`` times are noise and give I = 0.
"""

import numpy as np


def _mutual_nearest(pa: np.ndarray, pb: np.ndarray, limit: float, allowed=None):
    """Index pairs (i, j): a's i and b's j each the other's nearest, closer than ``limit``
    (and ``allowed[i, j]`` where given)."""
    d = np.sqrt(((pa[:, None, :] - pb[None, :, :]) ** 2).sum(axis=2))
    if allowed is not None:
        d = np.where(allowed, d, np.inf)
    j = d.argmin(axis=1)
    i = d.argmin(axis=0)
    ia = np.arange(len(pa))
    keep = (i[j] == ia) & (d[ia, j] < limit)
    return ia[keep], j[keep]


def _common_shift(pa: np.ndarray, pb: np.ndarray, search: float, cell: float):
    """The displacement most feature pairs share: every pair's displacement shorter than
    ``search`` votes for its cell of side ``cell``; the cell with the most votes in it and
    its eight neighbours wins; the shift starts at the median of the votes in the
    neighbourhood's fullest cell and moves to the median of the votes within half a cell
    of it until it stays (at most 5 times). A neighbourhood three cells wide can hold two
    clusters, the features that moved and those that stay where they are (regions cut by
    the image edge, which a ``pad`` vocabulary describes), and the median of all its
    votes, as before, fell between them. None if no pair is that close. Features at
    one place vote once: MSER regions whose box spans the image put several keypoints at
    its centre in every frame, whatever the motion, and their pairs alone would outvote
    the features that moved."""
    pa, pb = np.unique(pa, axis=0), np.unique(pb, axis=0)
    d = (pb[None, :, :] - pa[:, None, :]).reshape(-1, 2)
    d = d[np.hypot(d[:, 0], d[:, 1]) < search]
    if not len(d):
        return None
    cells = np.floor(d / cell).astype(np.int64)
    span = int(np.ceil(search / cell)) + 2
    key = (cells[:, 0] + span) * (4 * span) + (cells[:, 1] + span)
    keys, counts = np.unique(key, return_counts=True)
    support = np.zeros(len(keys), np.int64)
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            k = np.searchsorted(keys, keys + dx * 4 * span + dy)
            k = np.minimum(k, len(keys) - 1)
            hit = keys[k] == keys + dx * 4 * span + dy
            support[hit] += counts[k[hit]]
    best = keys[np.argmax(support)]
    near = (np.abs(key // (4 * span) - best // (4 * span)) <= 1) & \
        (np.abs(key % (4 * span) - best % (4 * span)) <= 1)
    votes, vkeys = d[near], key[near]
    cells, counts = np.unique(vkeys, return_counts=True)
    shift = np.median(votes[vkeys == cells[np.argmax(counts)]], axis=0)
    for _ in range(5):
        close = votes[np.abs(votes - shift).max(axis=1) <= cell / 2.0]
        if not len(close):             # (a median of x and of y apart can miss every vote)
            break
        moved = np.median(close, axis=0)
        if np.allclose(moved, shift):
            break
        shift = moved
    return shift


def _positions(obs) -> np.ndarray:
    p = np.stack([np.asarray(obs.u, np.float64), np.asarray(obs.v, np.float64)], axis=1)
    if not np.isfinite(p).all():
        raise ValueError('appearance features need finite positions')
    return p


def track(a, b, search: float = 0.15, radius: float = 0.02, size_ratio: float = 1.5):
    """(words in a, words in b) of the features tracked from frame a to frame b (module
    doc); two empty int arrays when nothing tracks."""
    empty = (np.zeros(0, np.int64), np.zeros(0, np.int64))
    if len(a.words) == 0 or len(b.words) == 0:
        return empty
    pa, pb = _positions(a), _positions(b)
    shift = _common_shift(pa, pb, search, radius)
    if shift is None:
        return empty
    sa = np.asarray(a.size, np.float64)[:, None]
    sb = np.asarray(b.size, np.float64)[None, :]
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = np.maximum(sa / sb, sb / sa)
    i, j = _mutual_nearest(pa + shift, pb, radius, allowed=ratio <= size_ratio)
    return (np.asarray(a.words, np.int64)[i], np.asarray(b.words, np.int64)[j])


class Cooccurrence:
    """Counts of tracked pairs over a vocabulary of ``vocabulary_size`` words: ``totals[a]``
    the pairs with a at either end, ``pairs`` (k x 2, a < b) and ``counts`` the pairs of two
    different words. Kept in the vocabulary file (:meth:`arrays`, :meth:`from_arrays`)."""

    def __init__(self, vocabulary_size: int):
        if vocabulary_size < 1:
            raise ValueError(f'a vocabulary has at least one word, got {vocabulary_size}')
        self.vocabulary_size = int(vocabulary_size)
        self.totals = np.zeros(self.vocabulary_size, np.int64)
        self._pairs = {}
        self.frames = 0

    def add(self, wa: np.ndarray, wb: np.ndarray) -> None:
        """Count the tracked pairs (``wa[k]``, ``wb[k]``)."""
        wa = np.asarray(wa, np.int64)
        wb = np.asarray(wb, np.int64)
        if wa.shape != wb.shape:
            raise ValueError('tracked words come in pairs')
        if len(wa) and (min(wa.min(), wb.min()) < 0 or
                        max(wa.max(), wb.max()) >= self.vocabulary_size):
            raise ValueError(f'a tracked word outside the vocabulary of '
                             f'{self.vocabulary_size}')
        for x, y in zip(wa.tolist(), wb.tolist()):
            self.totals[x] += 1
            if x != y:
                self.totals[y] += 1
                key = (x, y) if x < y else (y, x)
                self._pairs[key] = self._pairs.get(key, 0) + 1

    def observe_sequence(self, observations, **track_args) -> None:
        """Count the features tracked between each frame and the next."""
        last = None
        for obs in observations:
            if last is not None:
                self.add(*track(last, obs, **track_args))
                self.frames += 1
            last = obs

    @property
    def pairs(self) -> np.ndarray:
        keys = sorted(self._pairs)
        return np.asarray(keys, np.int64).reshape(-1, 2)

    @property
    def counts(self) -> np.ndarray:
        return np.asarray([self._pairs[k] for k in sorted(self._pairs)], np.int64)

    def similarity(self, min_count: int = 3) -> tuple:
        """(pairs, I) for the word pairs tracked at least ``min_count`` times (module doc)."""
        pairs, counts = self.pairs, self.counts
        keep = counts >= min_count
        pairs, counts = pairs[keep], counts[keep]
        if not len(pairs):
            return pairs, np.zeros(0)
        n = self.totals.astype(np.float64)
        return pairs, counts / np.sqrt(n[pairs[:, 0]] * n[pairs[:, 1]])

    def similar_lists(self, t_i: float, min_count: int = 3) -> list:
        """For each word, the words with I >= ``t_i`` (itself first): the form
        ``CategorySimilarity`` takes."""
        lists = [[c] for c in range(self.vocabulary_size)]
        pairs, sim = self.similarity(min_count)
        for (x, y), s in zip(pairs.tolist(), sim.tolist()):
            if s >= t_i:
                lists[x].append(y)
                lists[y].append(x)
        return lists

    def arrays(self) -> dict:
        return {'cooc_totals': self.totals.copy(), 'cooc_pairs': self.pairs,
                'cooc_counts': self.counts, 'cooc_frames': np.int64(self.frames)}

    @classmethod
    def from_arrays(cls, data) -> 'Cooccurrence':
        """Counts as :meth:`arrays` wrote them; a clear error for arrays that do not fit."""
        totals = np.asarray(data['cooc_totals'], np.int64)
        pairs = np.asarray(data['cooc_pairs'], np.int64).reshape(-1, 2)
        counts = np.asarray(data['cooc_counts'], np.int64)
        if totals.ndim != 1 or len(pairs) != len(counts) or (counts < 1).any() or \
                (totals < 0).any() or (len(pairs) and (
                    pairs.min() < 0 or pairs.max() >= len(totals) or
                    (pairs[:, 0] >= pairs[:, 1]).any())):
            raise ValueError('the co-occurrence counts are inconsistent')
        c = cls(len(totals))
        c.totals = totals.copy()
        c._pairs = {(int(x), int(y)): int(n) for (x, y), n in zip(pairs.tolist(),
                                                                  counts.tolist())}
        c.frames = int(data.get('cooc_frames', 0))
        return c
